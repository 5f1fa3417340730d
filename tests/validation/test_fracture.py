# SPDX-License-Identifier: Apache-2.0
"""Fracture of SolverProjectivePeridynamics by critical bond stretch (issue 5; Silling & Askari, Comput. Struct.
83:1526, 2005: a bond breaks for good once its stretch |y_j - y_i| / |xi| - 1 exceeds s_c).

1. Exact: a lattice stretched uniformly along x by kinematic particles breaks exactly the bonds whose geometric
   stretch ``sqrt((1 + e)^2 cos^2 + sin^2) - 1`` exceeds s_c (counted from the rest bonds).
2. A notched bar pulled at both ends breaks at the notch and separates; pulled to a quarter of s_c (nominal) no bond
   breaks. Measured (0.2 x 0.04 x 0.04 m, 1 cm spacing, notch one spacing wide through the upper half,
   E = 1 MPa, s_c = 2 %, pulled for 0.5 s): damaged particles only at x = 0.085-0.115 m (notch at 0.1 m), the
   halves 2 cm apart (lattice gap 1 cm); an unnotched bar pulled the same way breaks over x = 0.045-0.145 m.
"""

import numpy as np
import pytest

import newton
import newton_nonlocal as nn


def _lattice(L, a, dx):
    ax = (np.arange(int(round(L / dx))) + 0.5) * dx
    aa = (np.arange(int(round(a / dx))) + 0.5) * dx
    X, Y, Z = np.meshgrid(ax, aa, aa, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)


def test_bonds_break_exactly_beyond_the_critical_stretch():
    sc, e, dx = 0.02, 0.03, 0.01
    pts = _lattice(0.1, 0.05, dx)
    T = 0.1
    vel = np.zeros_like(pts)
    vel[:, 0] = (e / T) * pts[:, 0]  # uniform stretch rate along x
    b = newton.ModelBuilder()
    b.gravity = (0.0, 0.0, 0.0)
    mat = nn.ElasticMaterial(youngs_modulus=1e6, poisson_ratio=0.25, critical_stretch=sc)
    nn.add_elastic_particles(b, pts, spacing=dx, material=mat, velocities=vel)
    nn.pin_particles(b, range(len(pts)))  # kinematic: they follow their velocity exactly
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    assert "fracture" in s.active_effects
    start, bj = s._bond_start.numpy().copy(), s._bond_j.numpy().copy()
    ii = np.repeat(np.arange(len(pts)), np.diff(start))
    xi = pts[bj] - pts[ii]
    stretched = xi * np.array([1.0 + e, 1.0, 1.0])
    expect = np.linalg.norm(stretched, axis=1) > (1.0 + sc) * np.linalg.norm(xi, axis=1)
    s0, s1 = m.state(), m.state()
    for _ in range(10):
        s.step(s0, s1, None, None, T / 10)
        s0, s1 = s1, s0
    broken = s._bond_j.numpy() == ii
    assert expect.sum() > 0 and (~expect).sum() > 0
    assert np.array_equal(broken, expect), (broken.sum(), expect.sum())


def _pull(strain, notch=True, sc=0.02, dx=0.01, L=0.2, a=0.04, T=0.5):
    pts = _lattice(L, a, dx)
    if notch:
        pts = pts[~((np.abs(pts[:, 0] - L / 2) < 0.6 * dx) & (pts[:, 2] > a / 2))]
    right = pts[:, 0] > L - 2 * dx
    vel = np.zeros_like(pts)
    vel[right, 0] = strain * L / T
    b = newton.ModelBuilder()
    b.gravity = (0.0, 0.0, 0.0)
    mat = nn.ElasticMaterial(youngs_modulus=1e6, poisson_ratio=0.25, damping=2e-3, critical_stretch=sc)
    nn.add_elastic_particles(b, pts, spacing=dx, material=mat, velocities=vel)
    nn.pin_particles(b, np.nonzero((pts[:, 0] < 2 * dx) | right)[0])  # the grips
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    s0, s1 = m.state(), m.state()
    for _ in range(int(T * 120)):
        s.step(s0, s1, None, None, 1.0 / 120.0)
        s0, s1 = s1, s0
    assert s.stats()["nan"] == 0
    return pts, s0.particle_q.numpy(), s.damage()


def test_notched_bar_breaks_at_the_notch_and_not_below_the_critical_load():
    pts, q, d = _pull(0.005)  # a quarter of s_c, nominal
    assert d.max() == 0.0
    pts, q, d = _pull(0.05)
    hit = d > 0.0
    assert hit.any()
    assert np.all(np.abs(pts[hit, 0] - 0.1) <= 0.016), pts[hit, 0]  # within 1.5 spacings of the notch
    left = pts[:, 0] < 0.1
    assert q[~left, 0].min() - q[left, 0].max() > 0.015  # separated (lattice gap 0.01 m)


def test_fracture_runs_only_when_a_material_asks_for_it():
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.06, 0.06, 0.06), spacing=0.02, material=nn.RUBBER)
    s = nn.SolverProjectivePeridynamics(b.finalize("cpu"))
    assert "fracture" not in s.active_effects and s.pipeline.get("fracture") is None
    assert not hasattr(s, "_critical_stretch")


@pytest.mark.parametrize("value, culprit", [(-0.01, "critical_stretch"), (25.0, "relative elongation")])
def test_bad_critical_stretch_names_the_culprit(value, culprit):
    with pytest.raises(ValueError, match=culprit):
        nn.ElasticMaterial(critical_stretch=value)


def test_critical_stretch_from_fracture_energy():
    """Silling & Askari 2005: s_c = sqrt(5 G_c / (9 K delta)); glass-like G_c = 10 J/m^2, E = 70 GPa, nu = 0.25."""
    sc = nn.ElasticMaterial.critical_stretch_from_fracture_energy(10.0, 70e9, 0.25, 2.1e-3)
    k = 70e9 / (3 * 0.5)
    assert sc == pytest.approx(np.sqrt(5 * 10.0 / (9 * k * 2.1e-3)))
