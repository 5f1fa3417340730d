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
Ours at a/25, measured 2026-12-14 with the solver of this commit: 13.3 % (mean density error 0.19 %; 13.2 % with
the earlier HashGrid neighbour order: the front is sensitive to the order of the sums at the 0.2 pp level);
an earlier version of the solver, whose hydrostatic pressure was wrong by up to 3.9x near the free
surface, gave 12.2 %. The front runs ahead of the experiment from T ~ 1 on (no gate, no floor friction),
as for every SPH code, and ours runs about 1 % further ahead than DFSPH. No time offset or factor is
fitted. The issue's criterion is therefore NOT met yet: ``test_front_no_worse_than_dfsph`` is a strict
expected failure that turns into a failure (XPASS) once it is met.
"""

import math

import numpy as np
import pytest

import newton_nonlocal as nn
from newton_nonlocal.scenes import dam_break_2d, front_position, load_reference_csv

SPLISHSPLASH_DFSPH_RMS_A25 = 0.1254


def _run_dam_break():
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
    return np.asarray(T), np.asarray(Z), rms, derr, m, mass0


_CACHE = {}


def _result():
    if "r" not in _CACHE:
        _CACHE["r"] = _run_dam_break()
    return _CACHE["r"]


@pytest.mark.slow
def test_front_physics_and_invariants():
    """No NaN, no tunnelling (asserted every frame), mass constant, front ahead of the experiment but never
    faster than Ritter's ideal dam-break front (dZ/dT = 2), density error bounded."""
    T, Z, rms, derr, m, mass0 = _result()
    slope = np.polyfit(T[T > 1.5], Z[T > 1.5], 1)[0]
    assert 1.0 < slope <= 2.0
    assert np.all(np.diff(Z) > -0.05)  # the front does not jump back
    assert m.particle_mass.numpy().sum() == mass0
    assert np.mean(derr) < 5e-3
    assert rms < 0.25  # a sanity bound only; the real criterion is the test below


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="front RMS 13.3 % vs SPlisHSPlasH DFSPH 12.5 % at a/25 (see module docstring)")
def test_front_no_worse_than_dfsph():
    T, Z, rms, derr, m, mass0 = _result()
    assert rms <= SPLISHSPLASH_DFSPH_RMS_A25, f"front RMS {100 * rms:.2f} % vs DFSPH {100 * SPLISHSPLASH_DFSPH_RMS_A25} %"
