# SPDX-License-Identifier: Apache-2.0
"""A whole step (adaptive substeps, neighbour build, PCG with device-side convergence) is graph-capturable:
replaying a captured pair of steps gives exactly the same particles as stepping directly."""

import numpy as np
import warp as wp

import newton_nonlocal as nn
from newton_nonlocal.scenes import dam_break_2d


def _run(device, capture: bool):
    b, _ = dam_break_2d(resolution=10)
    m = b.finalize(device)
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2))
    s0, s1 = m.state(), m.state()
    s.step(s0, s1, None, None, 1.0 / 100.0)  # compile and allocate outside the capture
    s0, s1 = s1, s0
    start = s0.particle_q.numpy().copy()
    if capture:
        with wp.ScopedCapture(device=device) as cap:
            s.step(s0, s1, None, None, 1.0 / 100.0)
            s.step(s1, s0, None, None, 1.0 / 100.0)
        for _ in range(4):
            wp.capture_launch(cap.graph)
    else:
        for _ in range(4):
            s.step(s0, s1, None, None, 1.0 / 100.0)
            s.step(s1, s0, None, None, 1.0 / 100.0)
    return start, s0.particle_q.numpy(), s.stats()


def test_step_replays_from_a_graph(device):
    start, direct, _ = _run(device, capture=False)
    _, replayed, st = _run(device, capture=True)
    assert np.abs(direct - start).max() > 1e-3  # the fluid moved
    np.testing.assert_allclose(replayed, direct, atol=1e-5)
    assert st["substeps"] >= 1 and st["nan_particles"] == 0
