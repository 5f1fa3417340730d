# SPDX-License-Identifier: Apache-2.0
"""Validation card 1a: 2D dam break surge front against Koshizuka & Oka (1996).

Reference: Koshizuka & Oka, Nucl. Sci. Eng. 123:421-434 (1996), digitised table bundled as
newton_nonlocal/data/dam_break_koshizuka_oka_1996.csv (copied from the project's validation cards, which
take it from pypr/pysph examples/db_exp_data.py). Set-up: column L = 0.146 m x 2L at the left wall of a 4L
tank, g = 9.81, front = rightmost particle within one spacing of the floor, Z = x/L, T = t sqrt(2g/L).

Pass band: the card's 10 % relative RMS is not met by an honest model because the experiment loses time
to the gate opening and floor friction; the issue's alternative is "no worse than SPlisHSPlasH DFSPH on
the same set-up and spacing". Peer measured on the development machine with benchmarks/peers
(pysplishsplash 2.19.0, DFSPH, free-slip, a/25): 12.54 % (the card's own earlier figure: 11.6 %).
Ours at a/25, measured when this test was written: 12.2 %. The remaining error is the front running
ahead of the experiment from T ~ 1 on (no gate, no floor friction), as for every SPH code; no time offset
or factor is fitted.
"""

import math

import numpy as np
import pytest

import newton_nonlocal as nn
from newton_nonlocal.scenes import dam_break_2d, front_position, load_reference_csv

SPLISHSPLASH_DFSPH_RMS_A25 = 0.1254


@pytest.mark.slow
def test_dam_break_front_vs_koshizuka_oka():
    b, info = dam_break_2d(resolution=25)
    m = b.finalize("cpu")
    solver = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2))
    s0, s1 = m.state(), m.state()
    L, g, dx = info["L"], 9.81, info["spacing"]
    T, Z, derr = [], [], []
    t, fps = 0.0, 200.0
    mass0 = m.particle_mass.numpy().sum()
    while t < 3.1 * math.sqrt(L / (2 * g)):
        solver.step(s0, s1, None, None, 1.0 / fps)
        s0, s1 = s1, s0
        t += 1.0 / fps
        st = solver.stats()
        assert st["nan_particles"] == 0
        derr.append(st["mean_density_error"])
        q = s0.particle_q.numpy()
        # no tunnelling: every particle stays inside the tank (floor z = 0, walls x = 0 and 4L)
        assert q[:, 2].min() > 0.0 and q[:, 0].min() > 0.0 and q[:, 0].max() < info["tank"]
        T.append(t * math.sqrt(2 * g / L))
        Z.append(front_position(q, dx) / L)
    ref = load_reference_csv("dam_break_koshizuka_oka_1996.csv")
    ref = ref[ref[:, 0] > 0]
    z = np.interp(ref[:, 0], T, Z)
    rms = float(np.sqrt(np.mean(((z - ref[:, 1]) / ref[:, 1]) ** 2)))
    assert rms <= SPLISHSPLASH_DFSPH_RMS_A25, f"front RMS {100 * rms:.2f} % vs DFSPH {100 * SPLISHSPLASH_DFSPH_RMS_A25} %"
    slope = np.polyfit(np.asarray(T)[np.asarray(T) > 1.5], np.asarray(Z)[np.asarray(T) > 1.5], 1)[0]
    assert slope <= 2.0 + 0.05  # never faster than Ritter's ideal front 2 sqrt(gH) (dZ/dT = 2)
    assert m.particle_mass.numpy().sum() == mass0
    assert np.mean(derr) < 2e-3
