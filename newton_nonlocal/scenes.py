# SPDX-License-Identifier: Apache-2.0
"""Built-in scenes used by the examples, tests and benchmarks (one place, so all three agree)."""

from __future__ import annotations

import csv
import math
from importlib import resources

import numpy as np
import warp as wp

import newton

from .authoring import add_elastic_box, add_fluid_box, pin_particles
from .materials import ElasticMaterial, FluidMaterial

__all__ = [
    "Cantilever",
    "cantilever",
    "dam_break_2d",
    "dam_break_3d",
    "elastica_reference",
    "front_position",
    "hydrostatic_tank_2d",
    "load_reference_csv",
]

WATER_INVISCID = FluidMaterial(density=1000.0, viscosity=1.0e-3, name="water")


def _wall(builder, center, half, label):
    builder.add_shape_box(-1, xform=wp.transform(center, wp.quat_identity()), hx=half[0], hy=half[1], hz=half[2],
                          label=label)


def dam_break_2d(*, L: float = 0.146, spacing: float | None = None, resolution: int = 25, material=WATER_INVISCID):
    """Koshizuka & Oka (1996) 2D dam break (validation card 1a): column L x 2L at the left wall of a 4L tank.

    Returns ``(builder, info)``; the simulation plane is x-z (``plane_axis=1``), gravity -z.
    """
    dx = spacing or L / resolution
    b = newton.ModelBuilder()
    add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(L, 0.5 * dx, 2.0 * L), spacing=dx, material=material,
                  dimension=2)
    b.add_ground_plane()
    t = 0.05
    _wall(b, (-t, 0.0, 2.0 * L), (t, 0.5, 2.0 * L), "left_wall")
    _wall(b, (4.0 * L + t, 0.0, 2.0 * L), (t, 0.5, 2.0 * L), "right_wall")
    return b, {"L": L, "H": 2.0 * L, "spacing": dx, "tank": 4.0 * L}


def hydrostatic_tank_2d(*, W: float = 1.0, H: float = 0.5, resolution: int = 40, material=WATER_INVISCID):
    """Validation card 2: tank width W, water depth H at rest, spacing H / resolution (2D, x-z plane)."""
    dx = H / resolution
    b = newton.ModelBuilder()
    add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(W, 0.5 * dx, H), spacing=dx, material=material, dimension=2)
    b.add_ground_plane()
    t = 0.05
    _wall(b, (-t, 0.0, H), (t, 0.5, H), "left_wall")
    _wall(b, (W + t, 0.0, H), (t, 0.5, H), "right_wall")
    return b, {"W": W, "H": H, "spacing": dx}


def dam_break_3d(*, spacing: float = 0.04, material=WATER_INVISCID, obstacle: bool = True):
    """The default scene: a 3D dam break in a 1.6 x 0.6 x 0.8 m tank against a fixed box obstacle."""
    b = newton.ModelBuilder()
    add_fluid_box(b, lower=(0.0, 0.0, 0.0), upper=(0.4, 0.6, 0.6), spacing=spacing, material=material)
    b.add_ground_plane()
    t = 0.05
    _wall(b, (-t, 0.3, 0.4), (t, 0.3 + 2 * t, 0.4), "wall_x0")
    _wall(b, (1.6 + t, 0.3, 0.4), (t, 0.3 + 2 * t, 0.4), "wall_x1")
    _wall(b, (0.8, -t, 0.4), (0.8 + 2 * t, t, 0.4), "wall_y0")
    _wall(b, (0.8, 0.6 + t, 0.4), (0.8 + 2 * t, t, 0.4), "wall_y1")
    if obstacle:
        _wall(b, (1.0, 0.3, 0.1), (0.06, 0.1, 0.1), "obstacle")
    return b, {"spacing": spacing, "tank": (1.6, 0.6, 0.8)}


def front_position(q: np.ndarray, spacing: float, floor: float = 0.0) -> float:
    """Card 1a front: the rightmost fluid particle within one spacing of the floor [m]."""
    near = q[:, 2] <= floor + spacing
    return float(q[near, 0].max()) if np.any(near) else float("nan")


def load_reference_csv(name: str) -> np.ndarray:
    """Bundled validation data (``dam_break_koshizuka_oka_1996.csv`` ...) as a float array (header skipped)."""
    text = resources.files("newton_nonlocal").joinpath("data", name).read_text()
    rows = [r for r in csv.reader(line for line in text.splitlines() if line and not line.startswith("#"))]
    return np.array([[float(x) for x in r] for r in rows[1:]])


# ============================================================================ cantilever (validation card 10)


class Cantilever:
    """A clamped-free square beam (validation card 10) and what its checks need.

    Attributes:
        builder: the Newton builder (call ``finalize``).
        E [Pa], I [m^4], A [m^2], q [N/m] (self weight), L, t [m], spacing [m], omega1 [rad/s] (Euler-Bernoulli
        first bending mode), tip (indices of the particles of the last cross-section), clamp (pinned particles).
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def mode1_velocity(self, q: np.ndarray, amplitude: float) -> np.ndarray:
        """``(N, 3)`` velocities [m/s] along +z in the shape of the first clamped-free bending mode (Euler-Bernoulli),
        ``amplitude`` at the tip; zero in the clamp."""
        k1 = 1.8751
        s = np.clip(q[:, 0] / self.L, 0.0, None)
        phi = (np.cosh(k1 * s) - np.cos(k1 * s)) - (np.cosh(k1) + np.cos(k1)) / (np.sinh(k1) + np.sin(k1)) * (
            np.sinh(k1 * s) - np.sin(k1 * s))
        phi[q[:, 0] < 0.0] = 0.0
        v = np.zeros_like(q)
        v[:, 2] = amplitude * phi / np.max(np.abs(phi))
        return v

    def tip_deflection(self, q: np.ndarray) -> tuple[float, float]:
        """(v/L, u/L): downward deflection and shortening of the tip cross-section's centre from positions ``q``."""
        x = q[self.tip]
        return (float(-(x[:, 2].mean() - 0.5 * self.t) / self.L),
                float((self.x_tip0 - x[:, 0].mean()) / self.L))


def cantilever(*, b: float = 1.0, cells_across: int = 4, length: float = 0.2, thickness: float = 0.01,
               density: float = 1000.0, poisson_ratio: float = 0.25, clamp_layers: int = 3, gravity: bool = True,
               damping: float = 0.0, deviatoric_fraction: float = 2.0 / 3.0) -> Cantilever:
    """Card 10: a beam of length ``length`` and square section ``thickness`` along +x from a clamp at x = 0 (the
    ``clamp_layers`` cross-sections at x < 0 are pinned), loaded by its own weight, with the modulus chosen so
    that ``b = q L^3 / (E I)`` (b = 1: linear regime, b = 10: large deflection)."""
    L, t = float(length), float(thickness)
    I, A = t**4 / 12.0, t * t
    q = density * 9.81 * A
    E = q * L**3 / (b * I)
    dx = t / cells_across
    mat = ElasticMaterial(youngs_modulus=E, poisson_ratio=poisson_ratio, density=density, damping=damping,
                          deviatoric_fraction=deviatoric_fraction, name=f"cantilever b={b:g}")
    bld = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81 if gravity else 0.0))
    r = add_elastic_box(bld, lower=(-clamp_layers * dx, 0.0, 0.0), upper=(L, t, t), spacing=dx, material=mat)
    q0 = np.asarray(bld.particle_q, dtype=np.float64)
    clamp = [i for i in r if q0[i, 0] < 0.0]
    pin_particles(bld, clamp)
    tip = np.array([i for i in r if q0[i, 0] > L - dx], dtype=np.int64)
    omega1 = 1.8751**2 * math.sqrt(E * I / (density * A * L**4))
    return Cantilever(builder=bld, E=E, I=I, A=A, q=q, L=L, t=t, spacing=dx, omega1=omega1, tip=tip, clamp=clamp,
                      x_tip0=float(q0[tip, 0].mean()), material=mat, b=b)


def elastica_reference(load: str = "self_weight") -> dict[float, tuple[float, float, float]]:
    """Card 10 elastica table: ``{parameter: (v/L, u/L, tip slope [rad])}`` for ``load`` = ``"self_weight"``
    (b = q L^3 / EI) or ``"tip"`` (a = P L^2 / EI). Source: Bisshopp & Drucker 1945; Mattiasson 1981."""
    out = {}
    with resources.files("newton_nonlocal.data").joinpath("cantilever_elastica.csv").open() as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))]
    for r in rows[1:]:
        if r[0] == load:
            out[float(r[1])] = (float(r[2]), float(r[3]), float(r[4]))
    return out
