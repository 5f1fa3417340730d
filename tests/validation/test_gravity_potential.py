# SPDX-License-Identifier: Apache-2.0
"""``SolverNonlocalSPH.Config.gravity_potential``: gravity carried by the pressure unknown (card 2, tank at rest).

With the option the solver solves for the modified pressure ``p' = p - rho_ref g . (x - x_ref)`` and gravity enters
through the free surface; a fluid at rest is then an exact discrete equilibrium for any particle arrangement (a
constant ``p'`` has no pair gradient and no Laplacian). Without it, ``g dt`` is added to every velocity and the
pressure must cancel it through the compact Laplacian, which is not consistent on a perturbed lattice: the
linearised rest state of a closed box has growing modes (measured 2026-12-25 by the finite-difference Jacobian of
one substep below: largest |lambda| 1.0199 per 5 ms substep, 3.9 /s, a mode of horizontal overturning cells;
with the potential 1.00002, finite-difference noise). Measurements: docs/sph.md, "Tank at rest".

The card's band for the spurious speed is 1e-3 sqrt(g H). A closed, full 2D box (walls, floor and lid, no air,
``density_feedback = 0``) meets it with the potential (measured 2.2e-4 m/s after 1 s; the band is 1.4e-3 m/s); the
default formulation does not (0.25 m/s); the strict xfail below turns into a failure once it does. The open tank
(a free surface) does not meet it with either (docs/sph.md).
"""

import math

import numpy as np
import pytest

import newton
import newton_nonlocal as nn
from newton_nonlocal import add_fluid_box
from newton_nonlocal.materials import FluidMaterial
from newton_nonlocal.scenes import WATER_INVISCID, closed_box_2d, hydrostatic_tank_2d, rest_jacobian_eigenvalues

G = 9.81


def _closed_box_speed(gravity_potential: bool, seconds: float = 1.0):
    b, _ = closed_box_2d()
    m = b.finalize("cpu")
    solver = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, free_surface=False, density_feedback=0.0,
                                                                 gravity_potential=gravity_potential))
    s0, s1 = m.state(), m.state()
    for _ in range(int(round(seconds * 60))):
        solver.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    assert solver.stats()["nan_particles"] == 0
    return float(np.linalg.norm(s0.particle_qd.numpy(), axis=1).max())


def test_closed_box_stays_at_rest_with_the_potential():
    """Card 2's band (max spurious speed <= 1e-3 sqrt(g H)) on a closed, full 2D box for 1 s (measured 2.2e-4 m/s)."""
    vmax = _closed_box_speed(True)
    assert vmax <= 1e-3 * math.sqrt(G * 0.2), vmax


@pytest.mark.xfail(strict=True, reason="the default formulation (gravity as a velocity increment) lets the closed box "
                   "drift: 0.25 m/s after 1 s (measured 2026-12-25), against the band 1.4e-3 m/s")
def test_closed_box_stays_at_rest_by_default():
    vmax = _closed_box_speed(False)
    assert vmax <= 1e-3 * math.sqrt(G * 0.2), vmax


def _largest_growth(gravity_potential: bool) -> float:
    return float(np.abs(rest_jacobian_eigenvalues(gravity_potential=gravity_potential, dt=0.005)).max())


@pytest.mark.slow
def test_linearised_rest_has_no_growing_mode_with_the_potential():
    """With the potential no mode of the resting slab grows (measured largest |lambda| 1.00002 per 5 ms substep,
    finite-difference noise; the default formulation's 1.0199, below)."""
    lam = _largest_growth(True)
    assert lam <= 1.0 + 2e-4, lam


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="gravity as a velocity increment: the resting slab has growing modes, largest "
                   "|lambda| 1.0199 per 5 ms substep (3.9 /s; 1.8 /s at 2.5 ms, 6.4 /s at 10 ms; measured 2026-12-25)")
def test_linearised_rest_has_no_growing_mode_by_default():
    lam = _largest_growth(False)
    assert lam <= 1.0 + 2e-4, lam


def test_one_projection_holds_the_column_with_the_potential():
    """The hydrostatic one-step check of test_hydrostatic_tank.py with the potential: the reported (physical)
    pressure within 1 % of rho g (H - z) below the top layer (measured 0.56 %), |v| <= 0.1 g dt (measured 0.058, at
    the top corners)."""
    b, info = hydrostatic_tank_2d(W=0.4, H=0.2, resolution=10)
    m = b.finalize("cpu")
    cfg = nn.SolverNonlocalSPH.Config(dimension=2, density_tolerance=1e-8, max_pressure_iterations=1000,
                                      density_feedback=0.0, gravity_potential=True)
    solver = nn.SolverNonlocalSPH(m, cfg)
    s0, s1 = m.state(), m.state()
    dt, H = 1e-3, info["H"]
    solver.step(s0, s1, None, None, dt)
    q = s1.particle_q.numpy()
    p = s1.sph.pressure.numpy()
    v = np.linalg.norm(s1.particle_qd.numpy(), axis=1)
    below = q[:, 2] < H - info["spacing"]
    err = np.abs(p[below] / (1000.0 * G * (H - q[below, 2])) - 1.0)
    assert err.max() < 0.01, err.max()
    assert v.max() < 0.1 * G * dt, v.max() / (G * dt)


@pytest.mark.parametrize("gravity_potential", [False, True])
def test_a_free_blob_falls_at_g(gravity_potential):
    """A 2D blob without walls falls at g with either formulation (with the potential, gravity reaches an isolated
    region only through its air ghosts: their moment times grad(phi)); its pressure stays near zero."""
    dx = 0.01
    b = newton.ModelBuilder()
    add_fluid_box(b, lower=(0.0, -0.5 * dx, 1.0), upper=(0.06, 0.5 * dx, 1.06), spacing=dx, material=WATER_INVISCID,
                  dimension=2)
    m = b.finalize("cpu")
    solver = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, gravity_potential=gravity_potential))
    s0, s1 = m.state(), m.state()
    for _ in range(10):
        solver.step(s0, s1, None, None, 0.01)
        s0, s1 = s1, s0
    vz = s0.particle_qd.numpy()[:, 2]
    assert np.mean(vz) == pytest.approx(-G * 0.1, rel=0.01), np.mean(vz)
    assert np.abs(s0.sph.pressure.numpy()).max() < 0.05 * 1000.0 * G * 0.06


def test_two_layers_one_projection_with_the_potential():
    """Oil (800 kg/m^3) over water: the lighter layer keeps (1 - rho_ref / rho) g as a body force (rho_ref: the
    commoner fluid). One substep from rest: the pressure within 1.5 % of the two-layer closed form below the top
    layer and away from the interface (measured: 0.61 %; the default formulation 0.59 %)."""
    from newton_nonlocal.scenes import fluid_pair_2d

    oil = FluidMaterial(density=800.0, viscosity=0.0)
    errs = {}
    for gp in (False, True):
        b, info = fluid_pair_2d(WATER_INVISCID, oil, W=0.2, H=0.2, resolution=20)
        m = b.finalize("cpu")
        solver = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(
            dimension=2, density_tolerance=1e-8, max_pressure_iterations=2000, density_feedback=0.0,
            gravity_potential=gp))
        s0, s1 = m.state(), m.state()
        solver.step(s0, s1, None, None, 1e-3)
        q, p = s1.particle_q.numpy(), s1.sph.pressure.numpy()
        z, H, zi, dx = q[:, 2], 0.2, info["interface"], info["spacing"]
        ref = np.where(z >= zi, 800.0 * G * (H - z), 800.0 * G * (H - zi) + 1000.0 * G * (zi - z))
        sel = (z < H - dx) & (np.abs(z - zi) > dx)
        errs[gp] = float(np.max(np.abs(p[sel] / ref[sel] - 1.0)))
    assert errs[True] < 0.015 and errs[False] < 0.015, errs


def test_the_potential_runs_only_when_asked_and_where_it_can():
    b, info = hydrostatic_tank_2d(W=0.4, H=0.2, resolution=10)
    m = b.finalize("cpu")
    off = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2))
    assert off._proto.rho_ref == 0.0 and off.pipeline.get("pressure").phi.shape[0] == 1  # nothing allocated
    on = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, gravity_potential=True))
    assert on._proto.rho_ref == 1000.0 and on.pipeline.get("pressure").phi.shape[0] == m.particle_count
    per = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, gravity_potential=True,
                                                              periodic=((0.0, 0.4), None, None)))
    assert tuple(per._proto.gmask) == (0.0, 1.0, 1.0)  # a periodic axis keeps its gravity as a body force
    imp = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, gravity_potential=True,
                                                              body_coupling="implicit"))
    assert imp._proto.rho_ref == 0.0
    with pytest.raises(ValueError, match="feedback_time"):
        nn.SolverNonlocalSPH.Config(feedback_time="frame").validate()
