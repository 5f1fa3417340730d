# SPDX-License-Identifier: Apache-2.0
"""Card 10 (cantilever under self weight and under a tip load; Bisshopp & Drucker 1945, Mattiasson 1981; table
copied into ``newton_nonlocal/data/cantilever_elastica.csv``) through ``SolverProjectivePeridynamics.relax_static``:
the static equilibrium of the discrete model, which the local/global iteration of ``step`` reaches too slowly on a
slender beam to be checked in CI (docs/peridynamics.md).

Beam: ``scenes.cantilever`` (L = 0.2 m, 0.01 m square section, 3 clamped layers), 2 particles across (172
particles; 4 in the large-deflection check), ``deviatoric_fraction = 0`` (the relaxation needs an energy; see
``relax_static``)."""

import numpy as np
import pytest

import newton
import newton_nonlocal as nn
from newton_nonlocal.scenes import cantilever, elastica_reference


def _beam(b=1.0, cells=2, **kw):
    c = cantilever(b=b, cells_across=cells, deviatoric_fraction=0.0, **kw)
    m = c.builder.finalize("cpu")
    # cg: the step() checks below need a solver that moves a slender beam (truncated Jacobi sweeps hardly do)
    return c, m, nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(solver="cg", iterations=3))


def _tip(c, q):
    """Tip deflection v/L and shortening u/L of the mean tip cross-section."""
    return c.tip_deflection(q)


def _relax_within_large_band(c, m, s, st, load, param):
    """Relax ``st`` and check card 10's large-deflection bands against the elastica row ``(load, param)``: v/L
    within 5 %, u/L within 10 %."""
    info = s.relax_static(st)
    assert info["converged"], info
    v, u = _tip(c, st.particle_q.numpy())
    ref_v, ref_u, _ = elastica_reference(load)[param]
    assert abs(v / ref_v - 1.0) < 0.05, v
    assert abs(u / ref_u - 1.0) < 0.10, u


def _bend(c, st, scale):
    """Bend the beam into ``scale`` x the Euler-Bernoulli self-weight shape (tip at ``scale b / 8``)."""
    q = st.particle_q.numpy()
    x = np.clip(q[:, 0], 0.0, None) / c.L
    q[:, 2] -= scale * c.L * c.b / 8.0 * x**2 * (6.0 - 4.0 * x + x**2) / 3.0
    st.particle_q.assign(q)


@pytest.fixture(scope="module")
def relaxed():
    c, m, s = _beam()
    st = m.state()
    info = s.relax_static(st)
    return c, m, s, st, info


def test_relaxed_beam_is_the_solvers_rest_state(relaxed):
    """The relaxation converges, and ``step`` keeps the relaxed beam where it is (a static equilibrium of the
    solver's own force balance), while the straight beam released the same way falls (so the check can fail)."""
    c, m, s, st, info = relaxed
    assert info["converged"], info
    v0, _ = _tip(c, st.particle_q.numpy())
    assert 0.08 < v0 < 0.2  # sagged under its weight (b / 8 = 0.125 in Euler-Bernoulli)

    def run(state, steps=10, dt=1.0 / 240.0):
        s1 = m.state()
        for _ in range(steps):
            s.step(state, s1, None, None, dt)
            state, s1 = s1, state
        return _tip(c, state.particle_q.numpy())[0]

    v_rest = run(st)
    assert abs(v_rest - v0) < 0.01 * v0, (v0, v_rest)
    v_fall = run(m.state())
    assert v_fall > 0.05 * v0  # the straight beam moves by more than 5x the relaxed one's tolerance


def test_relaxation_does_not_depend_on_the_start(relaxed):
    """From straight and from 1.3 x the Euler-Bernoulli shape the relaxation ends at the same sag (within
    0.3 %; measured 2026-12-25: 0.137371 after 21,000 iterations and 0.137373 after 18,000; both 0.13737 after
    300,000). Kinetic damping alone stalled: from the bent start it stayed 22 % away on a 4-across beam."""
    c, m, s, st, _ = relaxed
    v_straight, u_straight = _tip(c, st.particle_q.numpy())
    bent = m.state()
    _bend(c, bent, 1.3)
    info = s.relax_static(bent)
    assert info["converged"], info
    v_bent, u_bent = _tip(c, bent.particle_q.numpy())
    assert abs(v_bent - v_straight) < 3.0e-3 * v_straight, (v_straight, v_bent)
    assert abs(u_bent - u_straight) < 1.0e-2 * u_straight, (u_straight, u_bent)


@pytest.mark.xfail(strict=True, reason=(
    "measured 2026-12-25 with relax_static (deviatoric_fraction 0): v/L = 0.1374 at 2 particles across "
    "(+11.3 % against the elastica's 0.12347) and 0.1353 at 4 (+9.6 %), u/L +23 % / +20 % (8 across on an H100: "
    "+7.7 %, 2026-12-25); the beam is too "
    "soft in bending (a 4 x 4 bar is ~12 % too soft in tension, docs/peridynamics.md: the peridynamic skin "
    "effect, surface particles miss bonds). The card's band needs a skin correction that works for bending "
    "(Config.surface_correction overshoots). Earlier reports of +4.5 % at 4 across were a relaxation that had "
    "not converged."))
def test_card10_small_deflection_within_the_band(relaxed):
    """Card 10, b = q L^3 / EI = 1: tip deflection within 3 % of the inextensible elastica."""
    c, m, s, st, _ = relaxed
    v, _ = _tip(c, st.particle_q.numpy())
    assert abs(v / elastica_reference("self_weight")[1.0][0] - 1.0) < 0.03


@pytest.mark.benchmark
def test_card10_large_deflection_within_the_band():
    """Card 10, b = 10 (large deflection), 4 particles across (1,328 particles): v/L within 5 % and u/L within
    10 % of the inextensible elastica (0.70020, 0.34365). Measured 2026-12-25: v/L 0.72517 (+3.6 %), u/L 0.37335
    (+8.6 %); at 2 across +4.5 % / +10.1 % (``benchmarks/pd_cantilever.py --relax``). ~2-3 min on a 2-core CPU:
    a benchmark since 2026-12-25 (CI time); CI checks the band on the tip-loaded beam below."""
    c, m, s = _beam(b=10.0, cells=4)
    _relax_within_large_band(c, m, s, m.state(), "self_weight", 10.0)


def test_card10_tip_load_large_deflection_within_the_band():
    """Card 10, tip load a = P L^2 / EI = 5 (large deflection), 2 particles across, no gravity: v/L within 5 % and
    u/L within 10 % of the inextensible elastica (0.71379, 0.38763). The force acts on the last cross-section, so L
    is its distance from the clamp (``scenes.cantilever``). Measured 2026-12-25: v/L 0.74569 (+4.5 %), u/L 0.41873
    (+8.0 %) after 17,000 iterations; a = 1: +9.4 % / +17.6 %, the bending deficit of the self-weight beam
    (``benchmarks/pd_cantilever.py --relax --as 1 5``). A dead load: the force keeps its direction."""
    c = cantilever(b=1.0, cells_across=2, deviatoric_fraction=0.0, tip_load=5.0)
    m = c.builder.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    st = m.state()
    c.apply_tip_load(st)
    assert np.isclose(-st.particle_f.numpy()[:, 2].sum(), 5.0 * c.E * c.I / c.x_tip0**2, rtol=1e-5)
    _relax_within_large_band(c, m, s, st, "tip", 5.0)


def test_relax_static_rejects_what_it_cannot_relax():
    c, m, s = _beam()
    st = m.state()
    for kw in ({"iterations": 0}, {"check_every": 0}, {"tolerance": -1.0}, {"tolerance": float("nan")}):
        with pytest.raises(ValueError, match="relax_static"):
            s.relax_static(st, **kw)
    # the thesis' deviatoric term is not the gradient of an energy: named, not run
    c2 = cantilever(b=1.0, cells_across=2)  # default deviatoric_fraction 2/3
    s2 = nn.SolverProjectivePeridynamics(c2.builder.finalize("cpu"))
    with pytest.raises(ValueError, match="deviatoric_fraction"):
        s2.relax_static(s2.model.state())
    # contact is not part of the relaxation
    c3 = cantilever(b=1.0, cells_across=2, deviatoric_fraction=0.0)
    c3.builder.add_ground_plane()
    m3 = c3.builder.finalize("cpu")
    s3 = nn.SolverProjectivePeridynamics(m3)
    with pytest.raises(ValueError, match="contact"):
        s3.relax_static(m3.state())
    # NaN positions
    st4 = m.state()
    q = st4.particle_q.numpy()
    q[5] = np.nan
    st4.particle_q.assign(q)
    with pytest.raises(ValueError, match="NaN"):
        s.relax_static(st4)
    assert newton  # the builder API used by scenes.cantilever
