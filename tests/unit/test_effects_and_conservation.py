# SPDX-License-Identifier: Apache-2.0
"""Effects on demand, mass conservation, and antisymmetry of the pair forces (thesis eq. 53)."""

import numpy as np
import warp as wp

import newton
import newton_nonlocal as nn


def _blob(viscosity, device="cpu", seed=0):
    b = newton.ModelBuilder()
    b.gravity = (0.0, 0.0, 0.0)
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.2, 0.2, 0.2), spacing=0.025, jitter=0.1, seed=seed,
                     material=nn.FluidMaterial(viscosity=viscosity))
    m = b.finalize(device)
    rng = np.random.default_rng(seed)
    m.particle_qd.assign(rng.normal(scale=0.05, size=(m.particle_count, 3)).astype(np.float32))
    return m


def test_viscosity_runs_only_when_asked(device):
    m = _blob(0.0, device)
    s = nn.SolverNonlocalSPH(m)
    assert "viscosity" not in s.active_effects
    st0, st1 = m.state(), m.state()
    s.step(st0, st1, None, None, 1e-3)
    assert s.pipeline.launch_counts["viscosity"] == 0
    assert s.pipeline.get("viscosity") is None  # never constructed: allocates nothing
    m2 = _blob(1.0e-3, device)
    s2 = nn.SolverNonlocalSPH(m2)
    assert s2.active_effects == ("forces", "viscosity", "pressure", "advect")
    s2.step(m2.state(), m2.state(), None, None, 1e-3)
    subs = s2.stats()["substeps"]
    assert s2.pipeline.launch_counts["viscosity"] == subs  # one launch per substep, nothing else added
    for name in ("forces", "pressure", "advect"):
        assert s2.pipeline.launch_counts[name] >= subs


def test_redistribution_runs_only_when_asked(device):
    """Position-based redistribution (off by default): never built with 0; two launches per substep with 0.3."""
    m = _blob(0.0, device)
    s = nn.SolverNonlocalSPH(m)
    assert "redistribution" not in s.active_effects and s.pipeline.get("redistribution") is None
    s.step(m.state(), m.state(), None, None, 1e-3)
    assert s.pipeline.launch_counts["redistribution"] == 0
    s2 = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(redistribution=0.3))
    assert s2.active_effects[-1] == "redistribution"
    s2.step(m.state(), m.state(), None, None, 1e-3)
    assert s2.pipeline.launch_counts["redistribution"] == 2 * s2.stats()["substeps"]


def test_viscous_pair_forces_conserve_momentum(device):
    """The viscosity effect alone: sum_i m_i dv_i = 0 to float32 round-off (antisymmetric pair forces)."""
    m = _blob(5.0e-2, device, seed=3)
    s = nn.SolverNonlocalSPH(m)
    st = m.state()
    s._timer.assign(np.array([1e-3, 1e-3, 1e-3], np.float32))
    s.neighbors.build(st.particle_q, s._active, s._world, s.h)
    wp.copy(s._v_star, st.particle_qd)
    v0 = s._v_star.numpy().copy()

    class C:
        x, v, f = st.particle_q, st.particle_qd, st.particle_f

    s.pipeline.get("viscosity").apply(C)
    dv = s._v_star.numpy() - v0
    mass = m.particle_mass.numpy()[:, None]
    p = (mass * dv).sum(axis=0)
    scale = (mass * np.abs(dv)).sum(axis=0)
    assert np.all(scale > 0)
    assert np.all(np.abs(p) <= 1e-5 * scale), (p, scale)


def test_mass_is_constant_and_no_nan(device):
    m = _blob(1.0e-3, device)
    s = nn.SolverNonlocalSPH(m)
    st0, st1 = m.state(), m.state()
    mass0 = m.particle_mass.numpy().sum()
    for _ in range(5):
        s.step(st0, st1, None, None, 1.0 / 60.0)
        st0, st1 = st1, st0
    assert np.all(np.isfinite(st0.particle_q.numpy()))
    assert m.particle_mass.numpy().sum() == mass0
    assert s.stats()["nan_particles"] == 0


def test_replicated_worlds_do_not_interact():
    sub = newton.ModelBuilder()
    nn.add_fluid_box(sub, lower=(0, 0, 0), upper=(0.1, 0.1, 0.1), spacing=0.025, material=nn.WATER)
    scene = newton.ModelBuilder()
    scene.replicate(sub, 2, spacing=(0.0, 0.0, 0.0))  # overlapping on purpose
    m = scene.finalize("cpu")
    s = nn.SolverNonlocalSPH(m)
    s.neighbors.build(m.particle_q, s._active, s._world, s.h)
    n = s.neighbors.n.numpy()
    nbr, start = s.neighbors.nbr.numpy(), s.neighbors.start.numpy()
    w = m.particle_world.numpy()
    for i in range(m.particle_count):
        assert np.all(w[nbr[start[i]: start[i] + n[i]]] == w[i])
    assert n.max() <= 32  # within 2.2 spacings a lattice point has 32 neighbours; two overlapping worlds would give 65


def test_released_newton_particle_buffers_change_nothing(device):
    """``free_unused_model_buffers`` drops Newton's particle BVH (camera sensor only) and particle hash grid
    (Newton's particle-particle contacts); neither solver reads them, so a step is bit-identical without them."""
    ref, freed = _blob(1.0e-3, device), _blob(1.0e-3, device)
    assert freed.bvh_particles is not None and freed.particle_grid is not None
    assert nn.free_unused_model_buffers(freed) == ("bvh_particles", "bvh_particles_group_roots", "particle_grid")
    assert freed.bvh_particles is None and freed.particle_grid is None
    assert nn.free_unused_model_buffers(freed) == ()  # nothing left to release
    kept = _blob(0.0, device)
    assert nn.free_unused_model_buffers(kept, keep_particle_grid=True, keep_particle_bvh=True) == ()
    out = []
    for m in (ref, freed):
        s = nn.SolverNonlocalSPH(m)
        st0, st1 = m.state(), m.state()
        for _ in range(2):
            s.step(st0, st1, None, None, 1e-3)
            st0, st1 = st1, st0
        out.append(st0.particle_q.numpy())
    np.testing.assert_array_equal(out[0], out[1])
    # the peridynamics solver steps without them too
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0.1), upper=(0.04, 0.04, 0.14), spacing=0.01, material=nn.ElasticMaterial())
    b.add_ground_plane()
    m = b.finalize(device)
    nn.free_unused_model_buffers(m)
    s = nn.SolverProjectivePeridynamics(m)
    st0, st1 = m.state(), m.state()
    s.step(st0, st1, m.control(), None, 1.0 / 60.0)
    assert s.stats()["nan"] == 0 and np.isfinite(st1.particle_q.numpy()).all()
