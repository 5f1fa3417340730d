# SPDX-License-Identifier: Apache-2.0
"""Scene authoring helpers: fluid volumes on a Newton :class:`~newton.ModelBuilder` (SI units).

Every helper samples a regular lattice of the given ``spacing`` [m] (particle radius = spacing / 2,
mass = rho0 * spacing^dim), registers the material as an ``sph:material`` row of the builder and
tags the particles with it. ``dimension=2`` samples one layer in the plane ``axis = plane_y`` normal to
``plane_axis`` for :class:`SolverNonlocalSPH` in 2D mode (mass per unit thickness).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import warp as wp

from .materials import FluidMaterial
from .solvers.sph.solver_nonlocal_sph import NAMESPACE, SolverNonlocalSPH

__all__ = ["add_fluid_box", "add_fluid_mesh", "add_fluid_particles", "fluid_material_row"]


def _check_spacing(spacing, where: str) -> float:
    try:
        s = float(spacing)
    except (TypeError, ValueError):
        raise TypeError(f"{where}: spacing must be a length in m, got {spacing!r}") from None
    if not (math.isfinite(s) and s > 0.0):
        raise ValueError(f"{where}: spacing must be a positive finite length in m, got {spacing!r}")
    return s


def _check_material(material, where: str) -> FluidMaterial:
    if not isinstance(material, FluidMaterial):
        raise TypeError(
            f"{where}: material must be a newton_nonlocal.FluidMaterial, got {type(material).__name__} ({material!r})"
        )
    return material


def _vec3(v, name: str, where: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: {name} must be 3 finite numbers [m], got {v!r}")
    return a


def fluid_material_row(builder, material: FluidMaterial) -> int:
    """Row of ``material`` in the builder's ``sph:material`` table (added once per builder)."""
    SolverNonlocalSPH.register_custom_attributes(builder)
    rows = builder.__dict__.setdefault("_newton_nonlocal_fluid_rows", {})
    key = (material.density, material.viscosity, material.name)
    if key not in rows:
        r = builder.add_custom_values(
            **{f"{NAMESPACE}:material_density": material.density, f"{NAMESPACE}:material_viscosity": material.viscosity}
        )
        rows[key] = int(r[f"{NAMESPACE}:material_density"])
    return rows[key]


def add_fluid_particles(
    builder,
    positions,
    *,
    spacing: float,
    material: FluidMaterial,
    velocities=None,
    dimension: int = 3,
) -> range:
    """Add fluid particles at arbitrary ``positions`` (shape ``(N, 3)`` [m]) sampled at ``spacing`` [m].

    Returns:
        the range of new particle indices.
    """
    where = "add_fluid_particles"
    dx = _check_spacing(spacing, where)
    _check_material(material, where)
    if dimension not in (2, 3):
        raise ValueError(f"{where}: dimension must be 2 or 3, got {dimension!r}")
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"{where}: positions must have shape (N, 3), got {pos.shape}")
    if len(pos) == 0:
        raise ValueError(f"{where}: no positions given (empty fluid)")
    bad = np.where(~np.all(np.isfinite(pos), axis=1))[0]
    if len(bad):
        raise ValueError(f"{where}: position {int(bad[0])} is not finite: {pos[bad[0]]}")
    if velocities is None:
        vel = np.zeros_like(pos)
    else:
        vel = np.broadcast_to(np.asarray(velocities, dtype=np.float64), pos.shape)
        if not np.all(np.isfinite(vel)):
            raise ValueError(f"{where}: velocities must be finite [m/s]")
    row = fluid_material_row(builder, material)
    mass = material.density * dx**dimension
    start = builder.particle_count
    builder.add_particles(
        pos=[tuple(p) for p in pos],
        vel=[tuple(v) for v in vel],
        mass=[mass] * len(pos),
        radius=[0.5 * dx] * len(pos),
        custom_attributes={f"{NAMESPACE}:material": [row] * len(pos)},
    )
    return range(start, builder.particle_count)


def add_fluid_box(
    builder,
    *,
    lower: Sequence[float],
    upper: Sequence[float],
    spacing: float,
    material: FluidMaterial,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
    dimension: int = 3,
    plane_axis: int = 1,
    jitter: float = 0.0,
    seed: int = 0,
) -> range:
    """Fill the axis-aligned box ``[lower, upper]`` [m] with fluid on a cell-centred lattice.

    Particles sit half a spacing inside the box faces, so a box that touches a wall leaves the
    particles at rest ``spacing / 2`` from it. ``jitter`` [spacings] perturbs positions (seeded).
    In 2D the layer lies at the middle of the box along ``plane_axis``.
    """
    where = "add_fluid_box"
    dx = _check_spacing(spacing, where)
    lo, hi = _vec3(lower, "lower", where), _vec3(upper, "upper", where)
    counts = np.floor((hi - lo) / dx + 1e-6).astype(int)
    if dimension == 2:
        counts[plane_axis] = 1
    if np.any(counts < 1):
        raise ValueError(
            f"{where}: box {lo.tolist()}..{hi.tolist()} m holds no particle at spacing {dx} m (empty fluid)"
        )
    axes = []
    for a in range(3):
        if dimension == 2 and a == plane_axis:
            axes.append(np.array([0.5 * (lo[a] + hi[a])]))
        else:
            c = lo[a] + 0.5 * ((hi[a] - lo[a]) - counts[a] * dx)  # centre the lattice in the box
            axes.append(c + (np.arange(counts[a]) + 0.5) * dx)
    pos = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if jitter:
        rng = np.random.default_rng(seed)
        j = rng.uniform(-jitter * dx, jitter * dx, pos.shape)
        if dimension == 2:
            j[:, plane_axis] = 0.0
        pos = pos + j
    return add_fluid_particles(builder, pos, spacing=dx, material=material, velocities=velocity, dimension=dimension)


@wp.kernel
def _inside_mesh(mesh: wp.uint64, pts: wp.array[wp.vec3], out: wp.array[wp.int32]):
    i = wp.tid()
    q = wp.mesh_query_point_sign_winding_number(mesh, pts[i], 1.0e6, 2.0, 0.5)
    out[i] = 0
    if q.result and q.sign < 0.0:
        out[i] = 1


def add_fluid_mesh(
    builder,
    vertices,
    indices,
    *,
    spacing: float,
    material: FluidMaterial,
    xform: wp.transform | None = None,
    scale: float = 1.0,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
) -> range:
    """Fill the inside of a closed triangle mesh with fluid sampled on a lattice of ``spacing`` [m].

    Args:
        vertices: ``(V, 3)`` mesh vertices [m] in the mesh frame.
        indices: ``(F, 3)`` or flat triangle indices; the mesh must be closed (winding-number inside test).
        xform: placement of the mesh frame in the world.
        scale: uniform scale applied to the vertices before ``xform``.
    """
    where = "add_fluid_mesh"
    dx = _check_spacing(spacing, where)
    _check_material(material, where)
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3) * float(scale)
    idx = np.asarray(indices, dtype=np.int32).reshape(-1)
    if len(v) < 4 or len(idx) < 12:
        raise ValueError(f"{where}: a closed mesh needs at least 4 vertices and 4 triangles")
    lo, hi = v.min(axis=0), v.max(axis=0)
    counts = np.floor((hi - lo) / dx).astype(int)
    axes = [lo[a] + 0.5 * ((hi[a] - lo[a]) - counts[a] * dx) + (np.arange(max(counts[a], 0)) + 0.5) * dx for a in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if len(pts) == 0:
        raise ValueError(f"{where}: the mesh is smaller than one spacing ({dx} m): empty fluid")
    mesh = wp.Mesh(points=wp.array(v, dtype=wp.vec3, device="cpu"), indices=wp.array(idx, dtype=int, device="cpu"),
                   support_winding_number=True)
    inside = wp.zeros(len(pts), dtype=wp.int32, device="cpu")
    wp.launch(_inside_mesh, dim=len(pts), inputs=[mesh.id, wp.array(pts, dtype=wp.vec3, device="cpu"), inside],
              device="cpu")
    pts = pts[inside.numpy() == 1]
    if len(pts) == 0:
        raise ValueError(f"{where}: no lattice point at spacing {dx} m lies inside the mesh (open or tiny mesh?)")
    if xform is not None:
        t = np.array(xform.p, dtype=np.float64)
        qx, qy, qz, qw = (float(c) for c in xform.q)
        R = np.array(
            [
                [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
            ]
        )
        pts = pts @ R.T + t
    return add_fluid_particles(builder, pts, spacing=dx, material=material, velocities=velocity)
