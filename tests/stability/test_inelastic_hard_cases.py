# SPDX-License-Identifier: Apache-2.0
"""Hard cases of the inelastic peridynamics (issue 5): a plastic pile at rest does not creep, a collapsing column gains
no energy, a fast impact of a plastic and of a breakable block at dt = 1/30 s stays finite with bounded energy, bonds never break at rest; the
(experimental) granular material: a fast impact on sand at dt = 1/30 s stays bounded with ``cg`` and with the default
Jacobi-Chebyshev (sand at rest in a box for 3 s, the long rest, is in tests/unit/test_granular.py, which shares its
run with two shorter checks)."""

import numpy as np
import pytest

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


def test_collapsing_column_gains_no_energy():
    """Energy balance of a plastic collapse: a column at 1.2 x its critical height (0.1 x 0.1 x 0.4 m, E = 50 kPa,
    phi = 0, rough floor; tests/validation/test_plasticity.py) falls under gravity for 0.75 s at 20 iterations x 4
    substeps. Kinetic plus elastic energy can never exceed the potential energy released (plastic work and friction
    only dissipate). Measured 2026-12-15: at most 0.89 of it in a frame, 0.22 J stored of 3.94 J released at the
    end (top at 0.494 H0). With the return mapping compounded over the iterations and the plastic stretches clamped
    one by one (before that day) the same run crushed its neighbourhoods from frame 35 on and ended with 251 J of
    elastic energy after 7.3 J released (80x the released energy in its worst frame, measured: this test fails)."""
    rho, g, H = 1000.0, 9.81, 0.4
    mat = nn.PlasticMaterial(youngs_modulus=5.0e4, poisson_ratio=0.3, density=rho, friction_angle=0.0,
                             cohesion=H * rho * g / (1.2 * 2.0), friction=0.8)
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.1, 0.1, H), spacing=0.02, material=mat)
    b.add_ground_plane()
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=20, substeps=4))
    s0, s1 = m.state(), m.state()
    mass = m.particle_mass.numpy()
    pe0 = g * float(np.sum(mass * s0.particle_q.numpy()[:, 2]))
    worst = 0.0
    for _ in range(45):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
        released = pe0 - g * float(np.sum(mass * s0.particle_q.numpy()[:, 2]))
        gained = _kinetic(m, s0) + s.elastic_energy(s0)
        worst = max(worst, gained / max(released, 1e-3))
    assert s.stats()["nan"] == 0
    assert worst < 1.0, worst
    assert s0.particle_q.numpy()[:, 2].max() / (H - 0.01) < 0.8  # it did collapse


def test_no_bond_breaks_at_rest():
    m, s = _block(nn.ElasticMaterial(youngs_modulus=2e5, density=1000.0, damping=5e-3, critical_stretch=0.05))
    s0, s1 = m.state(), m.state()
    for _ in range(120):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    assert s.damage().max() == 0.0


def _sand_impact(**cfg):
    """A 4 cm rubber cube hits a 10 x 10 x 4 cm sand bed at 5 m/s, frames of 1/30 s (2 substeps), 1 s."""
    import warnings

    b = newton.ModelBuilder()
    nn.SolverProjectivePeridynamics.register_custom_attributes(b)
    nn.add_elastic_box(b, lower=(-0.05, -0.05, 0.0), upper=(0.05, 0.05, 0.04), spacing=0.01, material=nn.SAND)
    nn.add_elastic_box(b, lower=(-0.02, -0.02, 0.06), upper=(0.02, 0.02, 0.10), spacing=0.01, material=nn.RUBBER,
                       velocity=(0.0, 0.0, -5.0))
    b.add_ground_plane()
    m = b.finalize("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(substeps=2, self_collision=True,
                                                                                      **cfg))
    st, s1 = m.state(), m.state()
    q0 = m.particle_q.numpy()
    e0 = _kinetic(m, st)
    for _ in range(30):
        s.step(st, s1, None, None, 1.0 / 30.0)
        st, s1 = s1, st
    q = st.particle_q.numpy()
    return e0, _kinetic(m, st), float(np.linalg.norm(q - q0, axis=1).max() / 0.01), bool(np.all(np.isfinite(q)))


@pytest.mark.xfail(strict=True, reason="measured 2026-12-24, since friction against solids is part of the solve: the "
                   "sand bed may slip on the floor under the impact (its particles share the bed's mean normal load, "
                   "so those under the cube get far too little friction) and throw the cube sideways: the cube slides "
                   "41.2 spacings with cg x 10 and 48.2 with cg x 12 (KE after 1 s 9.4e-4 / 9.7e-4 J, bounded). "
                   "Round-off decides it: with the CG's dot products summed in 2,048 partial sums (the CUDA "
                   "default) on the CPU, x 10 stayed (9.9 spacings, 6.0e-6 J) and x 12 slid (40.5). Per-contact "
                   "normal forces are the fix (not built)")
def test_fast_impact_on_sand_stays_bounded_with_cg():
    """Fast impact on (experimental) sand at dt = 1/30 s with ``cg`` x 10 and x 12 (two iteration counts, so that
    the outcome does not hang on round-off). Measured with the earlier friction (each contact particle bounded by
    its own blocked motion, 2026-12-15): KE after 1 s 5.2e-6 J of the 0.88 J released, largest displacement 6.0
    spacings (the cube sinks in); 5.5e-5 J and 7.7 spacings before 2026-12-15, when granular particles had their
    own return mapping."""
    for it in (10, 12):
        e0, e1, disp, finite = _sand_impact(solver="cg", iterations=it)
        assert finite and e1 < 0.01 * e0 and disp < 20.0, (it, e0, e1, disp)


def test_fast_impact_on_sand_stays_bounded_with_the_default_solver():
    """The same impact with the default Jacobi-Chebyshev x 20: measured KE after 1 s 7.5e-7 J, largest displacement
    9.5 spacings (x 80: 6.0e-5 J, 10.4). A strict xfail until 2026-12-15: with the granular particles' own,
    compounding return mapping and the rest-state bias of F the bed's KE grew to 9.7 J and grains were thrown 15 m."""
    e0, e1, disp, finite = _sand_impact()
    assert finite and e1 < 0.01 * e0 and disp < 20.0, (e0, e1, disp)


def _maxwell_impact(**cfg):
    """A 10 cm viscoelastic block (E = 1e6 Pa, eta = 100 Pa s, tau = 0.26 ms) hits the floor at 10 m/s, frames of
    1/30 s, 2 substeps: (finite and above the floor throughout, kinetic energy after 1 s / energy at release)."""
    import warnings

    mat = nn.ViscoelasticMaterial(youngs_modulus=1e6, poisson_ratio=0.3, density=1000.0, viscosity=100.0)
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0.3), upper=(0.1, 0.1, 0.4), spacing=0.02, material=mat,
                       velocity=(0.0, 0.0, -10.0))
    b.add_ground_plane()
    m = b.finalize("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(substeps=2, **cfg))
    s0, s1 = m.state(), m.state()
    e0 = _kinetic(m, s0) + float(np.sum(m.particle_mass.numpy() * 9.81 * (s0.particle_q.numpy()[:, 2])))
    ok = True
    for _ in range(30):
        s.step(s0, s1, None, None, 1.0 / 30.0)
        s0, s1 = s1, s0
        q = s0.particle_q.numpy()
        ok = ok and bool(np.all(np.isfinite(q))) and q[:, 2].min() > -1e-3
    return ok, _kinetic(m, s0) / e0


def test_fast_impact_of_a_viscoelastic_block_stays_bounded_with_cg():
    """Measured: the block splats (12 cm wide, 5.5 cm high) and comes to rest, kinetic energy 1.5e-7 of the release
    energy after 1 s."""
    ok, ratio = _maxwell_impact(solver="cg")
    assert ok and ratio < 0.01, ratio


def test_fast_impact_of_a_viscoelastic_block_stays_bounded_with_the_default_solver():
    """The same with the default Jacobi-Chebyshev x 20. It gained energy (kinetic 1.5 / 2.2 / 3.0 x the release
    energy at 1/6, 1/3, 1/2 s, scattered over 60 m; a strict xfail) until the coarse translation correction
    (``Config.conserve_momentum``, on since 2026-12-15) made the sweeps move free bodies as an exact solve does."""
    ok, ratio = _maxwell_impact()
    print("KE after 1 s / release energy", ratio)
    assert ok and ratio < 0.1, ratio
