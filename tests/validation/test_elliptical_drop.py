# SPDX-License-Identifier: Apache-2.0
"""Validation card 3 (bonus): Monaghan's elliptical drop, an exact free-surface flow.

Source: J. J. Monaghan, "Simulating free surface flows with SPH", J. Comput. Phys. 110:399-406 (1994); exact
semi-axes from the ODE A' = A^2 (a^4 - 1) / (a^4 + 1), a' = -a A, A(0) = 100 /s, a(0) = 1 (as in pypr/pysph,
examples/elliptical_drop.py); values copied from ../shared/validation/README.md, card 3:
t = 2 ms: 0.8208 / 1.2183; 4 ms: 0.6827 / 1.4648; 7.6 ms: 0.5143 / 1.9445 (semi-minor / semi-major).
Pass band of the card: semi-major axis within 2 % of 1.9445 at 7.6 ms.

Set-up: unit circle of inviscid water on a lattice of 40 particles across (1,264 particles), 2D (x-z plane),
no gravity, u = -100 x, w = +100 z. Semi-axes from the second moments of the particle positions
(2 sqrt(<x^2>) for a uniformly filled ellipse). Measured: semi-major +0.82 % at 7.6 ms (n = 80: +0.75 %);
semi-minor +0.47 % at 4 ms, but +3.7 % at 7.6 ms (n = 80: +7 %; +4.2 % / +0.91 % with
redistribution=0.3): the drop's area grows by 4-7 % late in
the stretch, where the mean density error (compression only) stays below 0.1 %: the solver corrects
compression, not expansion. Recorded as a strict xfail.
"""

import numpy as np
import pytest

import newton
import newton_nonlocal as nn


@pytest.fixture(scope="module")
def drop_axes():
    n = 40
    dx = 2.0 / n
    ax = (np.arange(n) + 0.5) * dx - 1.0
    X, Z = np.meshgrid(ax, ax, indexing="ij")
    keep = X**2 + Z**2 < 1.0
    pts = np.stack([X[keep], np.zeros(keep.sum()), Z[keep]], 1)
    vel = np.stack([-100.0 * pts[:, 0], np.zeros(len(pts)), 100.0 * pts[:, 2]], 1)
    b = newton.ModelBuilder()
    b.gravity = (0.0, 0.0, 0.0)
    nn.add_fluid_particles(b, pts, spacing=dx, material=nn.FluidMaterial(viscosity=0.0), velocities=vel, dimension=2)
    m = b.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, max_substeps=256))
    s0, s1 = m.state(), m.state()
    out = {}
    h = 0.2e-3
    for k in range(1, 39):
        s.step(s0, s1, None, None, h)
        s0, s1 = s1, s0
        q = s0.particle_q.numpy()
        assert np.all(np.isfinite(q))
        out[round(k * h * 1e3, 1)] = (2.0 * np.sqrt(np.mean(q[:, 0] ** 2)), 2.0 * np.sqrt(np.mean(q[:, 2] ** 2)))
    return out


def test_semi_major_axis_at_7_6_ms_within_the_card_band(drop_axes):
    assert drop_axes[7.6][1] == pytest.approx(1.9445, rel=0.02)


@pytest.mark.parametrize("t_ms, a_ref, b_ref", [(2.0, 0.8208, 1.2183), (4.0, 0.6827, 1.4648)])
def test_both_axes_early_in_the_stretch(drop_axes, t_ms, a_ref, b_ref):
    a, b = drop_axes[t_ms]
    assert a == pytest.approx(a_ref, rel=0.02) and b == pytest.approx(b_ref, rel=0.02)


@pytest.mark.xfail(strict=True, reason="area grows 4-7 % late in the stretch (semi-minor +3.7 % at 7.6 ms); "
                   "expansion is not corrected (docs/sph.md)")
def test_semi_minor_axis_at_7_6_ms(drop_axes):
    assert drop_axes[7.6][0] == pytest.approx(0.5143, rel=0.02)
