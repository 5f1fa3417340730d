# SPDX-License-Identifier: Apache-2.0
"""Drucker-Prager plasticity of SolverProjectivePeridynamics (issue 5; thesis ch. 5.4, eq. 117-122).

Reference: an unconfined column of a Mohr-Coulomb material (cohesion c, friction angle phi) carries its own weight
while the stress at its base, rho g H, stays below the uniaxial compressive strength 2 c cos(phi) / (1 - sin(phi))
(closed form; our Drucker-Prager cone is matched to Mohr-Coulomb on the compression meridian, so it has the same
uniaxial strength): ``H_c = 2 c cos(phi) / ((1 - sin(phi)) rho g)``. This is the unconfined counterpart of card 16
(the vertical cut, which is confined laterally and not run here).

Measured (column 0.1 x 0.1 x 0.4 m, spacing 2 cm, 525 particles, E = 50 kPa, nu = 0.3, rough floor, released
under gravity at t = 0 and run 0.75 s; final top height / initial):

    H / H_c     0.5    0.7    0.85   1.0    1.2    1.5    2.0
    phi = 0     0.941  0.926  0.687  0.398  0.411  0.409  0.418
    phi = 30    0.942  0.937  0.926  0.909  0.829  0.652  0.420

so, at the default 20 iterations per step, the observed critical height lies between 0.7 and 1.0 H_c at phi = 0
and between 1.0 and 1.5 H_c at phi = 30. These are NOT converged in iterations: the plastic flow per step grows
with the iterations (benchmarks/pd_plastic_cost.py: a 1.2 H_c column ends at 0.87 / 0.41 / 0.12 / 0.038 H0 with
5 / 20 / 80 x 4 substeps / 160 x 4 substeps), and with 80 x 4 the column at 0.8 H_c collapses (0.12 H0) while
0.5 H_c stands (0.965):
the converged critical height is 0.5-0.8 H_c (the sudden release under gravity overshoots the static stress).
The tests below therefore only assert outcomes that hold at both settings. A collapsed column
stops at ~0.4 H0 because the plastic stretch is bounded to [0.5, 2]. With a stiff material (E = 1 MPa) the flow is
slow: the plastic strain per iteration is bounded by the elastic trial strain, so a 6x overloaded column shortened
only 6.5 % in 0.5 s (docs/peridynamics.md).
"""

import math

import numpy as np
import pytest

import newton
import newton_nonlocal as nn

RHO, G = 1000.0, 9.81


def _column(material, H=0.4, frames=45):
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.1, 0.1, H), spacing=0.02, material=material)
    b.add_ground_plane()
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    s0, s1 = m.state(), m.state()
    h0 = float(s0.particle_q.numpy()[:, 2].max())
    for _ in range(frames):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    st = s.stats()
    assert st["nan"] == 0
    return float(s0.particle_q.numpy()[:, 2].max()) / h0, s


def _plastic(phi, ratio, H=0.4):
    hc_per_c = 2.0 * math.cos(math.radians(phi)) / ((1.0 - math.sin(math.radians(phi))) * RHO * G)
    return nn.PlasticMaterial(youngs_modulus=5.0e4, poisson_ratio=0.3, density=RHO, friction_angle=phi,
                              cohesion=H / (ratio * hc_per_c), friction=0.8)


@pytest.mark.parametrize("phi", [0.0, 30.0])
def test_column_stands_below_and_collapses_above_its_critical_height(phi):
    stand, s = _column(_plastic(phi, 0.5))
    assert "plasticity" in s.active_effects
    fall, _ = _column(_plastic(phi, 2.0))
    assert stand >= 0.9, stand  # elastic sag only (rho g H / E ~ 8 %, dynamic)
    assert fall <= 0.6, fall


def test_doubling_the_cohesion_doubles_the_height_that_stands():
    """phi = 0: the column that collapses with c (H = 1.2 H_c) stands with 2 c (H = 0.6 H_c). Both outcomes hold
    at the default 20 iterations and converged (80 iterations x 4 substeps)."""
    weak = _plastic(0.0, 1.2)
    strong = nn.PlasticMaterial(youngs_modulus=5.0e4, poisson_ratio=0.3, density=RHO, friction_angle=0.0,
                                cohesion=2.0 * weak.cohesion, friction=0.8)
    h_weak, _ = _column(weak)
    h_strong, _ = _column(strong)
    assert h_weak <= 0.6 and h_strong >= 0.9, (h_weak, h_strong)


def _drop(material):
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0.3), upper=(0.1, 0.1, 0.4), spacing=0.02, material=material)
    b.add_ground_plane()
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    s0, s1 = m.state(), m.state()
    for _ in range(90):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    q = s0.particle_q.numpy()
    return float(np.ptp(q[:, 2])), s


def test_dropped_block_keeps_a_dent_and_springs_back_below_yield():
    """A 0.1 m block dropped from 0.3 m: the plastic one stays shorter; one that never reaches its yield
    stress behaves exactly like the elastic one (the plasticity effect changes nothing below yield)."""
    kw = dict(youngs_modulus=2.0e5, poisson_ratio=0.3, density=1000.0, damping=2.0e-3)
    h_el, s_el = _drop(nn.ElasticMaterial(**kw))
    h_pl, s_pl = _drop(nn.PlasticMaterial(**kw, friction_angle=20.0, cohesion=1.0e3))
    h_hi, s_hi = _drop(nn.PlasticMaterial(**kw, friction_angle=20.0, cohesion=1.0e6))
    assert "plasticity" not in s_el.active_effects and s_el.pipeline.get("plasticity") is None
    assert s_el._fp.shape[0] == 1  # nothing allocated per particle without a plastic material
    assert abs(h_el / 0.08 - 1.0) < 0.01, h_el  # springs back to its lattice height
    assert h_hi == pytest.approx(h_el, rel=1e-6)
    assert h_pl < 0.95 * h_el, (h_pl, h_el)  # measured 0.0655 vs 0.0798 m (an 18 % dent)


@pytest.mark.parametrize("kw, culprit", [
    (dict(friction_angle=75.0), "friction_angle"),
    (dict(friction_angle=-5.0), "friction_angle"),
    (dict(cohesion=-1.0), "cohesion"),
    (dict(friction_angle=0.0, cohesion=0.0), "no strength"),
    (dict(cohesion=float("nan")), "cohesion"),
])
def test_bad_plastic_material_names_the_culprit(kw, culprit):
    with pytest.raises(ValueError, match=culprit):
        nn.PlasticMaterial(**kw)


# ------------------------------------------------------------------ card 16: unsupported vertical cut
# Card 16 (Rankine 1857, Terzaghi 1943, Taylor 1948): a vertical wall of cohesive soil on a rough base, soil behind
# it, the face released at t = 0. Rankine's critical height H_c = 4 c / gamma tan(45 deg + phi / 2); pass band of
# the card: the largest standing wall lies in [2.67, 4.0] (c / gamma) tan(45 + phi / 2) = [0.67, 1.0] H_c, and
# doubles with c. Set-up here: a 0.8 x 0.12 x 0.4 m block (spacing 4 cm, 600 particles, E = 50 kPa, nu = 0.3)
# against a back wall, between two frictionless side walls (plane strain), rough floor (friction 1), cone matched in
# plane strain, 0.75 s. "Stands" = the free face moved less than 0.1 H. Measured (face displacement / H):
#
#     H / H_c     0.5    0.67   0.8    0.9    1.0    1.3    2.0
#     phi = 0     0.030  0.057  0.109  0.221  0.344  0.711  -
#     phi = 30    0.024  0.044  0.069  -      0.121  0.205  0.332
#
# at the default 20 iterations per step. Converged in iterations (80 x 4 substeps; 160 x 4 gives the same) the
# phi = 0 wall moves 0.107 H at 0.5 H_c and 0.31 H at 0.67 H_c, i.e. it fails below the band (40 x 2: 0.064 /
# 0.163); phi = 30 at 80 x 4: 0.074 / 0.103 / 0.133 / 0.232 at 0.5 / 0.67 / 0.8 / 1.0 H_c. So card 16 is NOT
# passed: the default iterations made the wall look strong enough. With the compression-meridian cone the phi = 30
# wall stood at 1.3 H_c (0.037 H, default iterations).

def _cut(phi, cohesion, H=0.4, dx=0.04, frames=45, iterations=20, substeps=1):
    import warp as wp

    mat = nn.PlasticMaterial(youngs_modulus=5.0e4, poisson_ratio=0.3, density=RHO, friction_angle=phi,
                             cohesion=cohesion, friction=1.0, match="plane_strain")
    b = newton.ModelBuilder()
    L, W, t = 2.0 * H, 3 * dx, 0.05
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(L, W, H), spacing=dx, material=mat)
    b.add_ground_plane()
    for c, h in [((-t, W / 2, H), (t, W, H)), ((L / 2, -t, H), (L, t, H)), ((L / 2, W + t, H), (L, t, H))]:
        b.add_shape_box(-1, xform=wp.transform(c, wp.quat_identity()), hx=h[0], hy=h[1], hz=h[2])
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=iterations,
                                                                                  substeps=substeps))
    s0, s1 = m.state(), m.state()
    q0 = s0.particle_q.numpy().copy()
    for _ in range(frames):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    assert s.stats()["nan"] == 0
    face = q0[:, 0] > L - dx
    return float(np.max(s0.particle_q.numpy()[face, 0] - q0[face, 0])) / H


def _rankine_c(phi, ratio, H=0.4):
    """Cohesion for which H = ratio x Rankine's critical height."""
    return H * RHO * G / (ratio * 4.0 * math.tan(math.radians(45.0 + phi / 2.0)))


@pytest.mark.xfail(strict=True, reason="converged in iterations the phi = 0 cut fails below card 16's band "
                                       "(0.163 H at 0.67 H_c with 40 x 2; see the comment above)")
def test_vertical_cut_critical_height_in_the_card_16_band():
    """phi = 0, 40 iterations x 2 substeps (close to converged; 80 x 4 fails earlier still)."""
    assert _cut(0.0, _rankine_c(0.0, 0.67), iterations=40, substeps=2) < 0.1  # stands at the band's lower edge
    assert _cut(0.0, _rankine_c(0.0, 1.0), iterations=40, substeps=2) > 0.1  # fails at Rankine's height


def test_dry_sand_cut_collapses():
    """c = 0, phi = 30 deg: the face slumps (0.61 H at the default iterations)."""
    assert _cut(30.0, 0.0) > 0.2


def test_single_substep_plasticity_warns():
    """The measured under-resolution of plastic flow at one substep is reported at construction."""
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.06, 0.06, 0.06), spacing=0.02,
                       material=nn.PlasticMaterial(cohesion=100.0))
    m = b.finalize("cpu")
    with pytest.warns(UserWarning, match="substeps >= 2"):
        nn.SolverProjectivePeridynamics(m)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(substeps=2))
