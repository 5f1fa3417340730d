# SPDX-License-Identifier: Apache-2.0
"""Validation card 2: hydrostatic tank at rest (closed form p = rho g (H - z)).

KNOWN FAILURE (issue 2 stays open): in a tank closed by two side walls the solver injects energy at
the bottom corners. Measured: a power iteration of one projection step on a 2D tank gives a velocity
gain of 1.04-1.07 per step localised at the corner particle, and a tank that starts at rest reaches
|v| ~ 1 m/s within 1 s. The card's band (spurious speed <= 1e-3 sqrt(gH)) is therefore not met. The
test is strict-xfail so that it starts failing (XPASS) the moment the corner treatment is fixed.
"""

import math

import numpy as np
import pytest

import newton_nonlocal as nn
from newton_nonlocal.scenes import hydrostatic_tank_2d


@pytest.mark.xfail(strict=True, reason="energy injection at solid corners, see module docstring and issue 2")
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
