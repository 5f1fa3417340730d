# SPDX-License-Identifier: Apache-2.0
"""Phase change of SolverProjectivePeridynamics (issue 5; thesis fig. 55, the elastic -> plastic switch): particles
change material at run time through the model (``model.pd.material``) and
``solver.notify_model_changed(newton_nonlocal.PARTICLE_MATERIALS)``.

Scene: the unconfined column of tests/validation/test_plasticity.py (0.1 x 0.1 x 0.4 m, 2 cm spacing, 525 particles,
E = 50 kPa, nu = 0.3, rough floor, frames of 1/60 s). Its plastic version (phi = 30 deg, cohesion set so that the
column is twice its Mohr-Coulomb critical height H_c = 2 c cos(phi) / ((1 - sin(phi)) rho g)) collapses (top at
0.523 / 0.521 H0 after 45 / 80 frames), the elastic one stands (>= 0.93 H0). Measured 2026-12-15 (CPU, with the
non-compounding return mapping and the unbiased rest-state F of ``kernels.shape_inverse``): switched elastic ->
plastic after 20 frames, the column collapses to 0.559 H0 60 frames later; switched plastic -> elastic after 20
frames (at 0.726 H0), it keeps its permanent shortening and oscillates elastically between 0.720 and 0.739 H0 for
the last 30 frames (the plastic run goes on to 0.52; an elastic rest shape would give 0.94). (With the rest-state
bias of F: 0.564, 0.611, 0.740, 0.70-0.77; before that, with the return compounded over the iterations: 0.453,
0.806, 0.74-0.84, 0.42.)
"""

import math
import warnings

import numpy as np
import pytest

import newton
import newton_nonlocal as nn

RHO, G = 1000.0, 9.81
ELASTIC = nn.ElasticMaterial(youngs_modulus=5.0e4, poisson_ratio=0.3, density=RHO, friction=0.8)


def _plastic(phi=30.0, ratio=2.0, H=0.4):
    hc_per_c = 2.0 * math.cos(math.radians(phi)) / ((1.0 - math.sin(math.radians(phi))) * RHO * G)
    return nn.PlasticMaterial(youngs_modulus=5.0e4, poisson_ratio=0.3, density=RHO, friction_angle=phi,
                              cohesion=H / (ratio * hc_per_c), friction=0.8)


def _column(first, second):
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.1, 0.1, 0.4), spacing=0.02, material=first)
    row = nn.elastic_material_row(b, second)
    b.add_ground_plane()
    m = b.finalize("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plastic-substeps advice
        s = nn.SolverProjectivePeridynamics(m)
    return m, s, row


def _switch(m, s, row):
    mat = m.pd.material.numpy()
    mat[mat >= 0] = row
    m.pd.material.assign(mat)
    s.notify_model_changed(nn.PARTICLE_MATERIALS)


def _heights(m, s, st, frames):
    h0 = 0.4 - 0.5 * 0.02  # top particle row at rest
    out = []
    for _ in range(frames):
        s.step(st, st, None, None, 1.0 / 60.0)
        out.append(float(st.particle_q.numpy()[:, 2].max()) / h0)
    assert s.stats()["nan"] == 0
    return np.array(out)


def test_elastic_to_plastic_collapses_and_starts_the_effect_on_demand():
    m, s, row = _column(ELASTIC, _plastic())
    st = m.state()
    before = _heights(m, s, st, 20)
    assert before.min() > 0.9, before.min()  # elastic: stands
    assert "plasticity" not in s.active_effects and s.pipeline.launch_counts["plasticity"] == 0
    _switch(m, s, row)
    assert "plasticity" in s.active_effects
    after = _heights(m, s, st, 60)
    assert s.pipeline.launch_counts["plasticity"] > 0
    assert after[-1] < 0.7, after[-1]  # measured 0.559 (the plastic column from the start: 0.523 after 45 frames)


def test_elastic_to_plastic_collapses_below_the_earlier_bound():
    """The bound this test had before 2026-12-15 (a strict xfail at 0.611 H0 while F carried the rest-state bias;
    measured now 0.559)."""
    m, s, row = _column(ELASTIC, _plastic())
    st = m.state()
    _heights(m, s, st, 20)
    _switch(m, s, row)
    after = _heights(m, s, st, 60)
    assert after[-1] < 0.6, after[-1]


def test_plastic_to_elastic_keeps_its_permanent_deformation():
    m, s, row = _column(_plastic(), ELASTIC)
    st = m.state()
    before = _heights(m, s, st, 20)
    assert before[-1] < 0.85, before[-1]  # flowing (measured 0.726)
    _switch(m, s, row)
    after = _heights(m, s, st, 60)
    late = after[30:]
    # neither springs back to the elastic rest height (0.94) nor goes on collapsing (plastic: 0.52);
    # measured 0.720-0.739
    assert late.max() < 0.9 and late.min() > 0.65, (late.min(), late.max())


def test_notify_without_a_change_changes_nothing():
    def run(notify):
        m, s, row = _column(ELASTIC, ELASTIC)
        st = m.state()
        for k in range(6):
            if notify and k == 3:
                s.notify_model_changed(nn.PARTICLE_MATERIALS)
                s.notify_model_changed(newton.ModelFlags.SHAPE_PROPERTIES)  # not ours: ignored
            s.step(st, st, None, None, 1.0 / 60.0)
        return st.particle_q.numpy()

    np.testing.assert_array_equal(run(True), run(False))


def test_mass_follows_density_and_fracture_starts_on_demand():
    heavy = nn.ElasticMaterial(youngs_modulus=5.0e4, poisson_ratio=0.3, density=2.0 * RHO, friction=0.8,
                               critical_stretch=0.5)
    m, s, row = _column(ELASTIC, heavy)
    pm = m.particle_mass.numpy()
    pm[0] = 0.0  # a kinematic particle stays kinematic
    m.particle_mass.assign(pm)
    mass0 = m.particle_mass.numpy().copy()
    assert "fracture" not in s.active_effects
    _switch(m, s, row)
    mass1 = m.particle_mass.numpy()
    assert mass1[0] == 0.0
    np.testing.assert_allclose(mass1[1:], 2.0 * mass0[1:], rtol=1e-6)
    assert "fracture" in s.active_effects
    st = m.state()
    _heights(m, s, st, 3)


def test_bad_phase_changes_are_refused_by_name():
    m, s, _ = _column(ELASTIC, ELASTIC)
    mat = m.pd.material.numpy()
    mat[5] = 17
    m.pd.material.assign(mat)
    with pytest.raises(ValueError, match="particle 5 has pd:material 17"):
        s.notify_model_changed(nn.PARTICLE_MATERIALS)

    m, s, row = _column(ELASTIC, nn.SAND)
    mat = m.pd.material.numpy()
    mat[3] = row
    m.pd.material.assign(mat)
    with pytest.raises(ValueError, match="particle 3 would enter a GranularMaterial"):
        s.notify_model_changed(newton.ModelFlags.ALL)


def test_fluid_material_change_is_refused():
    b = newton.ModelBuilder()
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.05, 0.05, 0.05), spacing=0.01, material=nn.WATER)
    s = nn.SolverNonlocalSPH(b.finalize("cpu"))
    s.notify_model_changed(newton.ModelFlags.SHAPE_PROPERTIES)  # nothing to do
    with pytest.raises(ValueError, match="changing fluid materials at run time"):
        s.notify_model_changed(nn.PARTICLE_MATERIALS)
