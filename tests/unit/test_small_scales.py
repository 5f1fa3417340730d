# SPDX-License-Identifier: Apache-2.0
"""Both solvers at sub-millimetre spacings (float32 range of their 3x3 inverses).

Found with the 3D drop of card 6 at R = 20 dx (dx = 50 um): the SPH velocity update inverted the pair moment
matrix in SI units, whose determinant (~dx^-9) overflows float32, so the velocity update silently did nothing
(the drop stayed frozen, velocities exactly 0) or returned NaN (a tank column at 20 um). The peridynamic shape matrix K = sum V xi xi^T (determinant ~dx^15)
underflows the same way. Both are now inverted in units of their own scale; these tests would fail without it.
"""

from __future__ import annotations

import numpy as np
import warp as wp

import newton
import newton_nonlocal as nn

wp.config.log_level = wp.LOG_WARNING


def _tank_column(dx):
    b = newton.ModelBuilder()
    W, H = 6 * dx, 10 * dx
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(W, W, H), spacing=dx, material=nn.WATER)
    b.add_ground_plane()
    t = 2 * dx
    for c, hh in [((-t, W / 2, H), (t, W / 2 + 2 * t, H)), ((W + t, W / 2, H), (t, W / 2 + 2 * t, H)),
                  ((W / 2, -t, H), (W / 2 + 2 * t, t, H)), ((W / 2, W + t, H), (W / 2 + 2 * t, t, H))]:
        b.add_shape_box(-1, xform=wp.transform(c, wp.quat_identity()), hx=hh[0], hy=hh[1], hz=hh[2])
    return b.finalize("cpu"), H


def test_sph_column_at_20_micrometre_spacing_matches_the_millimetre_one():
    """A 3D water column in a tank (6 x 6 x 10 particles), one step from rest with dt proportional to dx: the
    projection holds it the same way at dx = 2 mm and 20 um (measured at both: mean v_z 0.0018 g dt, top
    pressure 0.953 rho g H); before the fix the 20 um column came out NaN. Free-slip walls: with the no-slip walls
    (default since 2026-12-25) water's viscosity holds the 20 um column at its walls (the wall term's rate 2 nu T
    times dt is 0.048 half a spacing from a wall there, 0.00048 at 2 mm) and the top pressure is 0.928 instead of 0.953 rho g H, which is physics
    (viscosity does not scale with dx), not the projection this test checks."""
    out = []
    for dx in (2.0e-3, 2.0e-5):
        m, H = _tank_column(dx)
        s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(density_tolerance=1e-7, relative_tolerance=0.0,
                                                                density_feedback=0.0, max_pressure_iterations=400,
                                                                no_slip=False))
        s0, s1 = m.state(), m.state()
        dt = 0.5 * dx
        s.step(s0, s1, None, None, dt)
        v = s1.particle_qd.numpy()
        assert np.all(np.isfinite(v)), dx
        out.append((v[:, 2].mean() / (9.81 * dt), s1.sph.pressure.numpy().max() / (1000.0 * 9.81 * H)))
    for vz, p in out:
        assert abs(vz) < 0.05 and abs(p - 1.0) < 0.1, out
    assert abs(out[0][1] - out[1][1]) < 1e-3, out


def test_peridynamics_block_at_0_2_mm_spacing_is_finite_and_at_rest():
    """An elastic cube (dx = 0.2 mm) without gravity stays at rest and finite for a few steps."""
    dx = 2.0e-4
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(5 * dx, 5 * dx, 5 * dx), spacing=dx, material=nn.RUBBER)
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    s0, s1 = m.state(), m.state()
    q0 = s0.particle_q.numpy().copy()
    for _ in range(3):
        s.step(s0, s1, None, None, 1.0e-4)
        s0, s1 = s1, s0
    q = s0.particle_q.numpy()
    assert np.all(np.isfinite(q))
    assert np.abs(q - q0).max() < 1.0e-3 * dx
