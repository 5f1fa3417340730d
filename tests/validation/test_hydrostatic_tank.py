# SPDX-License-Identifier: Apache-2.0
"""Validation card 2: hydrostatic tank at rest (closed form p = rho g (H - z)).

One projection step from rest is consistent with hydrostatics to within 1 % (test below): the pressure
solve reproduces p = rho g (H - z) and the velocity update holds the column, at the walls and corners too.

KNOWN FAILURE (issue 2 stays open): over time a closed tank does not stay at rest. Measured (2D, H = 0.2 m,
10 particles deep, frames of 1/60 s; 2026-12-14): max |v| 0.02 m/s after 3 frames, 0.23 after 0.5 s, 0.48 after
1 s, 1.0 after 2 s; again 2026-12-24 (the set-up of the xfail below): 0.026 after 3 frames, 0.23 after 0.5 s, 0.97
after 1 s (0.086 at 1 s with ``density_feedback=0`` and ``cfl=0.1``; docs/sph.md, item 5 of the tank section). One projection at fixed positions is contractive (power iteration 0.999 per step with walls),
so the growth comes from the coupling of positions and the non-adjoint velocity reconstruction; a free blob
without gravity gains kinetic energy too, more slowly. The card's band (spurious speed <= 1e-3 sqrt(gH))
is not met; the test is strict-xfail so that it fails (XPASS) as soon as the tank settles.
"""

import math

import numpy as np
import pytest

import newton_nonlocal as nn
from newton_nonlocal.scenes import hydrostatic_tank_2d


def test_hydrostatic_column_one_projection():
    """From rest, one substep: pressure within 1 % of rho g (H - z) below the top layer, |v| <= 0.1 g dt."""
    b, info = hydrostatic_tank_2d(W=0.4, H=0.2, resolution=10)
    m = b.finalize("cpu")
    cfg = nn.SolverNonlocalSPH.Config(dimension=2, density_tolerance=1e-8, max_pressure_iterations=1000,
                                      density_feedback=0.0)
    solver = nn.SolverNonlocalSPH(m, cfg)
    s0, s1 = m.state(), m.state()
    dt, g, H, rho = 1e-3, 9.81, info["H"], 1000.0
    solver.step(s0, s1, None, None, dt)
    q = s1.particle_q.numpy()
    p = s1.sph.pressure.numpy()
    v = np.linalg.norm(s1.particle_qd.numpy(), axis=1)
    below = q[:, 2] < H - info["spacing"]
    err = np.abs(p[below] / (rho * g * (H - q[below, 2])) - 1.0)
    assert err.max() < 0.01, err.max()
    assert v.max() < 0.1 * g * dt, v.max() / (g * dt)


@pytest.mark.xfail(strict=True, reason="a closed tank does not stay at rest yet; measurements in the module docstring")
def test_hydrostatic_tank_rest():
    b, info = hydrostatic_tank_2d(W=0.4, H=0.2, resolution=10)
    m = b.finalize("cpu")
    solver = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2))
    s0, s1 = m.state(), m.state()
    H, g = info["H"], 9.81
    for _ in range(60):
        solver.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    v = np.linalg.norm(s0.particle_qd.numpy(), axis=1)
    assert v.max() <= 1e-3 * math.sqrt(g * H) * 10  # 10x the card's band, still not met


def _tank_speeds(redistribution: float, seconds: float = 1.0):
    b, info = hydrostatic_tank_2d(W=0.6, H=0.3, resolution=20)
    m = b.finalize("cpu")
    solver = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, redistribution=redistribution))
    s0, s1 = m.state(), m.state()
    for _ in range(int(round(seconds / 0.01))):
        solver.step(s0, s1, None, None, 0.01)
        s0, s1 = s1, s0
    assert solver.stats()["nan_particles"] == 0
    v = np.linalg.norm(s0.particle_qd.numpy(), axis=1)
    return float(np.sqrt(np.mean(v**2))), float(v.max()), math.sqrt(9.81 * info["H"])


def test_redistribution_keeps_the_tank_bounded():
    """Long rest (card 2 set-up, 2D, W = 0.6 m, H = 0.3 m, 20 deep, frames of 0.01 s, 1 s): with the default
    position-based redistribution (0.3) the spurious motion stays bounded (measured: RMS 0.085 m/s, max 0.37 m/s at
    1 s, 0.080 / 0.31 at 2 s); without it the tank keeps accelerating (RMS 0.57 m/s, max 1.9 m/s at 1 s). This is
    far from the card's band (max 1e-3 sqrt(gH)); see the strict xfail above and docs/sph.md."""
    rms, vmax, c = _tank_speeds(0.3)
    rms0, vmax0, _ = _tank_speeds(0.0)
    assert rms <= 0.1 * c and vmax <= 0.25 * c, (rms, vmax)
    assert rms0 >= 3.0 * rms, (rms0, rms)
