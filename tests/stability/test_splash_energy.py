# SPDX-License-Identifier: Apache-2.0
"""Hard case: a splashing 3D dam break (the default scene's flow) must not gain energy.

Energy can only leave a dam break (viscosity, inelastic impacts, pressure projection); a gain means the solver
injects it. Before ``cavitation_threshold`` existed, particles in the spray at the far-wall impact were pulled
apart at up to -280 kPa and shot out at 15-36 m/s, and the total mechanical energy rose to 1.87 E0 by t = 1 s
(measured at spacing 4 cm). The bound below leaves room for the measured +3.3 % transient of the first frames
(the released column, before any splash).
"""

import numpy as np

import newton_nonlocal as nn
from newton_nonlocal.scenes import dam_break_3d


def _run(cavitation_threshold, frames=45):
    b, _ = dam_break_3d(spacing=0.04)
    m = b.finalize("cpu")
    mass = m.particle_mass.numpy()
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(cavitation_threshold=cavitation_threshold))
    s0, s1 = m.state(), m.state()

    def energy(st):
        q, v = st.particle_q.numpy(), st.particle_qd.numpy()
        return float(np.sum(mass * (0.5 * np.sum(v * v, axis=1) + 9.81 * q[:, 2])))

    e0 = energy(s0)
    worst, vmax = 0.0, 0.0
    for _ in range(frames):
        s.step(s0, s1, None, None, 1.0 / 30.0)
        s0, s1 = s1, s0
        worst = max(worst, energy(s0) / e0 - 1.0)
        vmax = max(vmax, float(np.max(np.linalg.norm(s0.particle_qd.numpy(), axis=1))))
        assert np.all(np.isfinite(s0.particle_q.numpy()))
    return worst, vmax


def test_splashing_dam_break_does_not_gain_energy():
    worst, vmax = _run(0.15)
    assert worst < 0.05, f"mechanical energy rose to {1 + worst:.3f} E0"
    # front speed ~ 2 sqrt(g H) = 4.9 m/s for H = 0.6 m; a jet may exceed it, a shot particle at 15 m/s may not
    assert vmax < 2.0 * 2.0 * np.sqrt(9.81 * 0.6), f"a particle reached {vmax:.1f} m/s"
