# SPDX-License-Identifier: Apache-2.0
"""Drucker-Prager plasticity of SolverProjectivePeridynamics (issue 5; thesis ch. 5.4, eq. 117-122).

Reference: an unconfined column of a Mohr-Coulomb material (cohesion c, friction angle phi) carries its own weight
while the stress at its base, rho g H, stays below the uniaxial compressive strength 2 c cos(phi) / (1 - sin(phi))
(closed form; our Drucker-Prager cone is matched to Mohr-Coulomb on the compression meridian, so it has the same
uniaxial strength): ``H_c = 2 c cos(phi) / ((1 - sin(phi)) rho g)``. This is the unconfined counterpart of card 16
(the vertical cut, which is confined laterally and not run here).

Measured 2026-12-15 (column 0.1 x 0.1 x 0.4 m, spacing 2 cm, 525 particles, E = 50 kPa, nu = 0.3, rough floor,
released under gravity at t = 0 and run 0.75 s; final top height / initial), at the default 20 iterations x 1
substep and converged (80 x 4), after the rest-state fix of ``kernels.shape_inverse``
(``python3 benchmarks/pd_critical_height.py``):

    H / H_c           0.5    0.7    0.85   1.0    1.2    1.5    2.0
    phi = 0,  20x1    0.959  0.957  0.934  0.610  0.488  0.486  0.453
    phi = 0,  80x4    0.965  0.925  0.680  0.598  0.495  0.498  0.500
    phi = 30, 20x1    0.959  0.958  0.951  0.937  0.904  0.814  0.523
    phi = 30, 80x4    0.966  0.953  0.930  0.888  0.791  0.603  0.491

so the observed critical height lies between 0.7 and 0.85 H_c at phi = 0 converged (0.85-1.0 at 20 x 1) and
between 1.0 and 1.5 H_c at phi = 30 (the sudden release under gravity overshoots the static stress at phi = 0).
A collapsed column stops near 0.5 H0 because the plastic stretch is bounded (vertical 0.5; docs/peridynamics.md).
Before 2026-12-15 the return mapping compounded over the iterations and the flow grew with the iteration count
without converging (0.87 / 0.41 / 0.038 H0 at 5 / 20 / 160 x 4 iterations for the 1.2 H_c column, the last an
energy-violating state). The tests below assert outcomes that hold at both settings. A stiff material (E = 1 MPa,
6x overloaded) still needs many iterations: it shortened 7.9 % in 0.5 s at 20 x 1, 24.6 % at 20 x 2 and 48.9 %
(the bound) at 80 x 4 (docs/peridynamics.md).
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


def test_column_at_its_critical_height_collapses_below_0_6():
    """A phi = 0 column at 1.0 H_c collapses. Measured 2026-12-24 (friction in the solve): 0.598 H0 at the default
    settings, on a frictionless floor 0.608; with the contact patch held as a whole it stood at 0.900 (cg 40 x 2:
    0.886). Strict xfail before (0.610 with the earlier friction)."""
    h, _ = _column(_plastic(0.0, 1.0))
    assert h <= 0.6, h


def _sand_dp_column(**cfg):
    """Final top height / initial of a 6 x 6 x 15 cm column of ``scenes.SAND_DP`` released on the floor, after 1 s."""
    from newton_nonlocal.scenes import sand_dp_column

    m = sand_dp_column().finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(**cfg))
    s0, s1 = m.state(), m.state()
    h0 = float(s0.particle_q.numpy()[:, 2].max())
    for _ in range(60):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    assert s.stats()["nan"] == 0
    return float(s0.particle_q.numpy()[:, 2].max()) / h0


@pytest.mark.benchmark
def test_cohesionless_column_does_not_stand():
    """Sand without cohesion cannot hold a vertical face: the column must slump well below its height within 1 s.
    Measured 2026-12-15 with ``cg`` x 40, 2 substeps: 0.514 H0 (0.513 on 2026-12-24) (Jacobi-Chebyshev 80 x 4: 0.525;
    ``benchmarks/pd_critical_height.py``). Until the rest-state bias of F was removed (``kernels.shape_inverse``) it
    stood at 0.90-0.91 H0: the bias was a confining pressure. A benchmark since 2026-12-25 (~2 min on the CPU): CI
    runs the same column at the default iterations (next test)."""
    assert _sand_dp_column(solver="cg", iterations=40, substeps=2) < 0.8


def test_cohesionless_column_does_not_stand_at_the_default_iterations():
    """At the default 20 Jacobi-Chebyshev iterations x 2 substeps. Measured 2026-12-24 (friction in the solve): 0.533
    H0 (converged: 0.51-0.53). Strict xfail before, at 0.812: the earlier friction's contact constraint also held
    particles tangentially, a hidden base friction that plastic flow at few iterations could not overcome."""
    assert _sand_dp_column(substeps=2) < 0.8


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
    assert h_pl < 0.95 * h_el, (h_pl, h_el)  # measured 0.0450 vs 0.0797 m (0.0456 / 0.0655 earlier on 2026-12-15)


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
# plane strain, 0.75 s. "Stands" = the free face moved less than 0.1 H. Measured 2026-12-15 after the rest-state fix
# of kernels.shape_inverse (face displacement / H; `python3 benchmarks/pd_critical_height.py --parts cut`):
#
#     H / H_c          0.5    0.67   0.8    0.9    1.0    1.3    2.0
#     phi = 0,  20x1   0.024  0.047  0.077  0.115  0.160  0.278  0.446
#     phi = 30, 20x1   0.015  0.027  0.047  0.062  0.077  0.117  0.177
#     phi = 0,  40x2   0.060  0.138  0.393  0.947  1.148  1.512  1.725
#     phi = 30, 40x2   0.033  0.045  0.058  0.074  0.092  0.163  0.429
#
# i.e. at 40 x 2 the phi = 0 wall fails below the band and the phi = 30 wall stands at Rankine's height (too
# strong). So card 16 is NOT passed.

def _cut(phi, cohesion, H=0.4, dx=0.04, frames=45, iterations=20, substeps=1):
    from newton_nonlocal.scenes import vertical_cut

    b, info = vertical_cut(phi, cohesion, H=H, spacing=dx)
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=iterations,
                                                                                  substeps=substeps))
    s0, s1 = m.state(), m.state()
    q0 = s0.particle_q.numpy().copy()
    for _ in range(frames):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    assert s.stats()["nan"] == 0
    face = q0[:, 0] > info["face"]
    return float(np.max(s0.particle_q.numpy()[face, 0] - q0[face, 0])) / H


def _rankine_c(phi, ratio, H=0.4):
    """Cohesion for which H = ratio x Rankine's critical height."""
    return H * RHO * G / (ratio * 4.0 * math.tan(math.radians(45.0 + phi / 2.0)))


@pytest.mark.xfail(strict=True, reason="converged in iterations the phi = 0 cut fails below card 16's band "
                                       "(0.138 H at 0.67 H_c with 40 x 2; see the comment above)")
def test_vertical_cut_critical_height_in_the_card_16_band():
    """phi = 0, 40 iterations x 2 substeps (close to converged; 80 x 4 fails earlier still)."""
    assert _cut(0.0, _rankine_c(0.0, 0.67), iterations=40, substeps=2) < 0.1  # stands at the band's lower edge
    assert _cut(0.0, _rankine_c(0.0, 1.0), iterations=40, substeps=2) > 0.1  # fails at Rankine's height


def test_dry_sand_cut_collapses():
    """c = 0, phi = 30 deg: the face slumps (0.302 H at the default iterations; 0.334 before the rest-state fix of
    ``kernels.shape_inverse`` and 0.61 before the return-mapping fixes, both 2026-12-15)."""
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
