# SPDX-License-Identifier: Apache-2.0
"""Hard cases of the inelastic peridynamics (issue 5): a plastic pile at rest does not creep, a fast impact of a
plastic and of a breakable block at dt = 1/30 s stays finite with bounded energy, and bonds never break at rest."""

import numpy as np

import newton
import newton_nonlocal as nn


def _block(material, z=0.0, v=0.0, a=0.1, dx=0.02, substeps=2):
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, z), upper=(a, a, z + a), spacing=dx, material=material,
                       velocity=(0.0, 0.0, v))
    b.add_ground_plane()
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(substeps=substeps))
    return m, s


def _kinetic(m, st):
    v = st.particle_qd.numpy()
    return 0.5 * float(np.sum(m.particle_mass.numpy() * np.sum(v * v, axis=1)))


def test_plastic_block_at_rest_does_not_creep():
    """Below yield under its own weight (rho g a = 1 kPa, yield 2 c = 4 kPa): 3 s on the floor, the height changes
    by less than 1 % after settling and the block comes to rest."""
    mat = nn.PlasticMaterial(youngs_modulus=2e5, poisson_ratio=0.3, density=1000.0, damping=5e-3, friction_angle=0.0,
                             cohesion=2.0e3)
    m, s = _block(mat)
    s0, s1 = m.state(), m.state()
    hs = []
    for f in range(180):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
        if f in (59, 179):
            hs.append(float(np.ptp(s0.particle_q.numpy()[:, 2])))
    assert s.stats()["nan"] == 0
    assert abs(hs[1] / hs[0] - 1.0) < 0.01, hs
    assert np.abs(s0.particle_qd.numpy()).max() < 0.01


def test_fast_impacts_of_inelastic_blocks_stay_bounded():
    """10 m/s onto the floor at dt = 1/30 s: no NaN, no particle below the floor, and after 1 s the kinetic energy is
    below 10 % of the energy at release (measured 0.17 % for both; the breakable block shatters: damage 1 at the
    impact face)."""
    for mat in (nn.PlasticMaterial(youngs_modulus=1e6, poisson_ratio=0.3, density=1000.0, friction_angle=30.0,
                                   cohesion=1.0e3),
                nn.ElasticMaterial(youngs_modulus=1e6, poisson_ratio=0.3, density=1000.0, critical_stretch=0.05)):
        m, s = _block(mat, z=0.3, v=-10.0)
        s0, s1 = m.state(), m.state()
        e0 = _kinetic(m, s0) + float(np.sum(m.particle_mass.numpy() * 9.81 * (s0.particle_q.numpy()[:, 2])))
        for _ in range(30):
            s.step(s0, s1, None, None, 1.0 / 30.0)
            s0, s1 = s1, s0
            q = s0.particle_q.numpy()
            assert np.all(np.isfinite(q)) and q[:, 2].min() > -1e-3
        assert _kinetic(m, s0) < 0.1 * e0, (type(mat).__name__, _kinetic(m, s0), e0)


def test_no_bond_breaks_at_rest():
    m, s = _block(nn.ElasticMaterial(youngs_modulus=2e5, density=1000.0, damping=5e-3, critical_stretch=0.05))
    s0, s1 = m.state(), m.state()
    for _ in range(120):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    assert s.damage().max() == 0.0
