# SPDX-License-Identifier: Apache-2.0
"""Two-way coupling of SolverNonlocalSPH with the model's other particles (issue 6; effect ``particle_solids``):
peridynamic bodies and cloth are moving solid samples of the fluid, and the fluid's push comes back through
``collect_particle_forces`` into ``state.particle_f`` for the other solver (a lagged loop, like Newton's MPM
example for rigid bodies):

    sph.step(state, state, None, None, dt)
    state.particle_f.zero_(); sph.collect_particle_forces(state.particle_f)
    pd.step(state, state, None, None, dt)

Checks (CPU, measured 2026-12-15; numbers in each test): a pinned block under water feels the Archimedes force
(card 9 b's set-up, one projection), converging with resolution; water resting on a cloth stretched across a tank
loads it with its weight and does not pass through; a light elastic block floats near its Archimedes draft; a
fluid blob hitting a free block hands over its momentum; water dropped on a granular sand bed stays on it; absent
other particles, nothing runs.
"""

import warnings

import numpy as np
import pytest
import warp as wp

import newton
import newton_nonlocal as nn
from newton_nonlocal.scenes import fluid_around_box, submerged_block, tank_walls

WATER = nn.FluidMaterial(density=1000.0, viscosity=1.0e-3)


def _coupled_step(sph, other, st, dt):
    sph.step(st, st, None, None, dt)
    st.particle_f.zero_()
    sph.collect_particle_forces(st.particle_f)
    other.step(st, st, None, None, dt)


def _submerged_push(dx):
    """Fluid push on a pinned 0.1 m cube (centre 0.15 m deep) in a 0.3 m tank after one tight projection, over
    rho g V (``scenes.submerged_block``, also used by benchmarks/particle_coupling.py)."""
    b, info = submerged_block(dx)
    blk, H = info["block"], info["depth"]
    m = b.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(density_tolerance=1e-7, max_pressure_iterations=2000,
                                                           density_feedback=0.0, relative_tolerance=0.0))
    assert "particle_solids" in s.active_effects
    st = m.state()
    s.step(st, st, None, None, 1.0e-3)
    f = wp.zeros(m.particle_count, dtype=wp.vec3, device=m.device)
    s.collect_particle_forces(f)
    F = f.numpy()[blk].sum(0)
    q = st.particle_q.numpy()
    fluid = s._active.numpy() == 1
    p = st.sph.pressure.numpy()[fluid]
    z = q[fluid, 2]
    near = np.linalg.norm(q[fluid][:, None, :] - q[blk][None, :, :], axis=2).min(1) < 1.5 * dx
    hydro = p[near] / (1000.0 * 9.81 * (H - z[near]))
    return F[2] / (1000.0 * 9.81 * info["volume"]), float(np.mean(hydro)), abs(F[0]) + abs(F[1])


def test_submerged_block_feels_archimedes_converging_with_resolution():
    """Card 9 b's set-up with a peridynamic block (pinned): the pressure beside the block stays hydrostatic and the
    push is rho g V to first order in the spacing. Measured: 0.918 / 0.954 x rho g V at 5 / 10 spacings across the
    block (the edges' smeared areas; extrapolating along the interface normal instead gave 1.108 / 1.064), the
    fluid's pressure beside it 1.000 x rho g (H - z); no sideways push."""
    r5, h5, side5 = _submerged_push(0.02)
    r10, h10, side10 = _submerged_push(0.01)
    assert h5 == pytest.approx(1.0, abs=0.01) and h10 == pytest.approx(1.0, abs=0.01), (h5, h10)
    assert 0.88 < r5 < 0.96, r5
    assert 0.93 < r10 < 1.0, r10
    assert abs(1.0 - r10) < abs(1.0 - r5)
    assert side5 < 1e-3 * r5 * 1000.0 * 9.81 * 1e-3


def test_water_rests_on_a_cloth_with_its_weight_and_does_not_pass_through():
    """A 10 x 10 cm peridynamic cloth (1 mm, E = 1 MPa, edges pinned) spans a tank; 3 cm of water rests on it (243
    particles of 1 cm). Over 1 s no fluid particle gets below the cloth, the cloth sags a few millimetres, and its
    push averaged over the second half second equals the water's weight (measured 1.0007 W; sag 2-4 mm)."""
    dx, W, zc, Hw = 0.01, 0.1, 0.1, 0.03
    b = newton.ModelBuilder()
    cl = list(nn.add_cloth_grid(b, center=(W / 2, W / 2, zc), size=(W, W), spacing=dx, thickness=1e-3,
                                material=nn.ElasticMaterial(youngs_modulus=1e6, poisson_ratio=0.2, density=1000.0,
                                                            damping=0.02)))
    q = np.array(b.particle_q)[cl]
    nn.pin_particles(b, [i for i, p in zip(cl, q) if min(p[0], p[1], W - p[0], W - p[1]) < 0.5 * dx])
    nn.add_fluid_box(b, lower=(0.5 * dx, 0.5 * dx, zc + 0.5 * dx), upper=(W - 0.5 * dx, W - 0.5 * dx, zc + 0.5 * dx + Hw),
                     spacing=dx, material=WATER)
    b.add_ground_plane()
    tank_walls(b, W, zc, inset=0.5 * dx, thickness=0.02)
    m = b.finalize("cpu")
    sph = nn.SolverNonlocalSPH(m)
    pd = nn.SolverProjectivePeridynamics(m)
    st = m.state()
    fluid = sph._active.numpy() == 1
    weight = sph.fluid_count * 1000.0 * dx**3 * 9.81
    push, sag = [], []
    for _ in range(60):
        _coupled_step(sph, pd, st, 1.0 / 60.0)
        x = st.particle_q.numpy()
        zcl = x[cl, 2]
        assert np.sum(x[fluid, 2] < zcl.min() - 0.25 * dx) == 0
        push.append(float(st.particle_f.numpy()[cl, 2].sum()) / weight)
        sag.append(zc - float(zcl.min()))
    assert np.all(np.isfinite(st.particle_q.numpy()))
    assert np.mean(push[30:]) == pytest.approx(-1.0, abs=0.03), np.mean(push[30:])
    assert 0.0 < np.mean(sag[30:]) < 0.01, np.mean(sag[30:])


def test_light_elastic_block_floats_near_its_draft():
    """A 10 cm elastic cube of 500 kg/m^3 (E = 0.2 MPa, 125 particles of 2 cm) placed at its Archimedes draft in a
    0.4 x 0.4 m tank, 20 cm deep, for 1 s: it floats, bobbing (draft 0.90-1.34 of Archimedes', measured; the
    buoyancy is 8 % short at this resolution, see the test above, so the mean sits deeper), never sinks nor
    jumps out, no NaN."""
    dx, L, H, a, rho_b = 0.02, 0.4, 0.2, 0.1, 500.0
    draft = rho_b / 1000.0 * a
    lo = np.array([0.15, 0.15, H - draft])
    hi = lo + a
    b = newton.ModelBuilder()
    blk = np.array(list(nn.add_elastic_box(
        b, lower=lo, upper=hi, spacing=dx,
        material=nn.ElasticMaterial(youngs_modulus=2e5, poisson_ratio=0.3, density=rho_b, damping=0.01))))
    fluid_around_box(b, L, H, dx, lo, hi, gap=0.5 * dx, material=WATER)
    b.add_ground_plane()
    tank_walls(b, L, H)
    m = b.finalize("cpu")
    sph = nn.SolverNonlocalSPH(m)
    pd = nn.SolverProjectivePeridynamics(m)
    st = m.state()
    drafts = []
    for _ in range(60):
        _coupled_step(sph, pd, st, 1.0 / 60.0)
        drafts.append((H - (st.particle_q.numpy()[blk, 2].min() - 0.5 * dx)) / draft)
    assert np.all(np.isfinite(st.particle_q.numpy()))
    d = np.array(drafts)
    assert d.min() > 0.7 and d.max() < 1.6, (d.min(), d.max())
    assert 0.9 < d.mean() < 1.35, d.mean()


def test_a_fluid_blob_hands_its_momentum_to_a_free_block():
    """No gravity: a 2 kg water blob at 1 m/s hits a free 1 kg elastic block. The block is pushed (0.52 N s after
    0.4 s) and the total momentum stays within 5 % of the blob's (measured -2.9 % at 0.33 s: the push is the wall
    pressure times area, as for rigid bodies, not the exact opposite of the fluid's momentum change)."""
    dx = 0.02
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    blk = list(nn.add_elastic_box(b, lower=(0.2, -0.05, -0.05), upper=(0.3, 0.05, 0.05), spacing=dx,
                                  material=nn.ElasticMaterial(youngs_modulus=2e5, poisson_ratio=0.3, density=1000.0)))
    nn.add_fluid_box(b, lower=(-0.1, -0.05, -0.05), upper=(0.1, 0.05, 0.05), spacing=dx, velocity=(1.0, 0.0, 0.0),
                     material=WATER)
    m = b.finalize("cpu")
    sph = nn.SolverNonlocalSPH(m)
    pd = nn.SolverProjectivePeridynamics(m)
    st = m.state()
    mass = m.particle_mass.numpy()
    fluid = sph._active.numpy() == 1
    p0 = float((mass * st.particle_qd.numpy()[:, 0])[fluid].sum())
    worst = 0.0
    for _ in range(24):
        _coupled_step(sph, pd, st, 1.0 / 60.0)
        px = mass * st.particle_qd.numpy()[:, 0]
        worst = max(worst, abs(float(px.sum()) / p0 - 1.0))
    assert float(px[blk].sum()) > 0.2 * p0
    assert worst < 0.05, worst


def test_water_dropped_on_a_sand_bed_stays_on_it():
    """A 10 x 6 x 10 cm water column dropped 10 cm onto a 4 cm bed of granular sand (``nn.SAND``, 1 cm grains, ``cg``
    x 20 x 2) between walls, 0.5 s: no fluid particle gets into the bed, nothing blows up, and the sand stays put
    (measured 2026-12-15: lowest fluid particle 4.25 cm, fastest 1.45 m/s, largest grain displacement 0.006
    spacing; the fluid pushes the samples only normally - free slip - so it cannot drag or erode the bed,
    docs/sph.md)."""
    dx = 0.01
    b = newton.ModelBuilder()
    sand = list(nn.add_elastic_box(b, lower=(0.0, 0.0, 0.0), upper=(0.3, 0.06, 0.04), spacing=dx, material=nn.SAND))
    nn.add_fluid_box(b, lower=(0.1, 0.0, 0.14), upper=(0.2, 0.06, 0.24), spacing=dx, material=WATER)
    b.add_ground_plane()
    for c, h in [((-0.05, 0.03, 0.15), (0.05, 0.08, 0.15)), ((0.35, 0.03, 0.15), (0.05, 0.08, 0.15)),
                 ((0.15, -0.05, 0.15), (0.25, 0.05, 0.15)), ((0.15, 0.11, 0.15), (0.25, 0.05, 0.15))]:
        b.add_shape_box(-1, xform=wp.transform(c, wp.quat_identity()), hx=h[0], hy=h[1], hz=h[2])
    m = b.finalize("cpu")
    sph = nn.SolverNonlocalSPH(m)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # GranularMaterial is experimental
        pd = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(substeps=2, solver="cg",
                                                                                      iterations=20))
    assert "particle_solids" in sph.active_effects and "granular" in pd.active_effects
    st = m.state()
    q0 = st.particle_q.numpy().copy()
    fluid = sph._active.numpy() == 1
    lowest = np.inf
    for _ in range(30):
        _coupled_step(sph, pd, st, 1.0 / 60.0)
        q = st.particle_q.numpy()
        assert np.all(np.isfinite(q))
        lowest = min(lowest, float(q[fluid, 2].min()))
    v = np.linalg.norm(st.particle_qd.numpy(), axis=1)
    assert lowest > 0.04, lowest  # the bed's top layer of samples is at 0.035 m
    assert v[fluid].max() < 5.0, v[fluid].max()  # released from 0.1 m: impact at 1.4 m/s
    assert np.linalg.norm(q[sand] - q0[sand], axis=1).max() < 0.5 * dx


def test_particle_solids_run_only_when_the_model_has_other_particles():
    """Effects on demand and clear errors: a fluid-only model runs no ``particle_solids`` kernel and
    ``collect_particle_forces`` returns None; ``particle_coupling=False`` switches it off; a 2D fluid with
    peridynamic particles in the model is refused by name; a rod's virtual particles (``pd:collide = 0``) are not
    samples."""
    b = newton.ModelBuilder()
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.1, 0.1, 0.1), spacing=0.02, material=WATER)
    s = nn.SolverNonlocalSPH(b.finalize("cpu"))
    assert "particle_solids" not in s.active_effects and s.collect_particle_forces() is None

    def with_block(**cfg):
        b = newton.ModelBuilder()
        nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.1, 0.1, 0.1), spacing=0.02, material=WATER)
        nn.add_elastic_box(b, lower=(0.2, 0, 0), upper=(0.3, 0.1, 0.1), spacing=0.02, material=nn.RUBBER)
        return nn.SolverNonlocalSPH(b.finalize("cpu"), nn.SolverNonlocalSPH.Config(**cfg))

    assert "particle_solids" in with_block().active_effects
    assert "particle_solids" not in with_block(particle_coupling=False).active_effects
    assert with_block().memory_bytes()["effects"]["particle_solids"] > 0

    b = newton.ModelBuilder()
    nn.add_fluid_box(b, lower=(0, -0.01, 0), upper=(0.1, 0.01, 0.1), spacing=0.02, material=WATER, dimension=2)
    nn.add_elastic_box(b, lower=(0.2, -0.01, 0), upper=(0.3, 0.01, 0.1), spacing=0.02, material=nn.RUBBER)
    with pytest.raises(ValueError, match="particle coupling needs dimension=3"):
        nn.SolverNonlocalSPH(b.finalize("cpu"), nn.SolverNonlocalSPH.Config(dimension=2))

    b = newton.ModelBuilder()
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.1, 0.1, 0.1), spacing=0.02, material=WATER)
    rod = list(nn.add_rod(b, [(0.2, 0.0, 0.05), (0.4, 0.0, 0.05)], spacing=0.02, radius=0.005,
                          material=nn.RUBBER))
    m = b.finalize("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = nn.SolverNonlocalSPH(m)
    mask = s.pipeline.get("particle_solids").mask.numpy()
    collide = m.pd.collide.numpy()
    assert np.all(mask[rod] == (collide[rod] != 0)) and np.any(collide[rod] == 0)


def test_particle_mirror_copies_states_and_returns_the_push():
    """:class:`newton_nonlocal.coupling.ParticleMirror`: kinematic copies of another model's particles follow its
    state (pull) and the fluid's push on them lands on the right particles of the other state (push)."""
    from newton_nonlocal.coupling import ParticleMirror

    ob = newton.ModelBuilder()
    for k in range(3):
        ob.add_particle(wp.vec3(0.3 + 0.02 * k, 0.05, 0.05), wp.vec3(0.0), 1.0, radius=0.01)
    other = ob.finalize("cpu")
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    nn.add_fluid_box(b, lower=(0.0, 0.0, 0.0), upper=(0.1, 0.1, 0.1), spacing=0.02, material=WATER,
                     velocity=(1.0, 0.0, 0.0))
    mirror = ParticleMirror.add(b, other, indices=[2, 0])
    m = b.finalize("cpu")
    assert np.all(m.particle_mass.numpy()[mirror.target_indices] == 0.0)
    sph = nn.SolverNonlocalSPH(m)
    assert "particle_solids" in sph.active_effects
    os_, fs = other.state(), m.state()
    q = os_.particle_q.numpy()
    q[:, 0] -= 0.17  # move the other particles in front of the blob
    os_.particle_q.assign(q)
    os_.particle_qd.assign(np.tile([0.0, 0.0, 0.5], (3, 1)).astype(np.float32))
    mirror.pull(os_, fs)
    np.testing.assert_allclose(fs.particle_q.numpy()[mirror.target_indices], q[[2, 0]], atol=1e-7)
    np.testing.assert_allclose(fs.particle_qd.numpy()[mirror.target_indices, 2], 0.5)
    for _ in range(6):
        sph.step(fs, fs, None, None, 1.0 / 60.0)
    os_.particle_f.zero_()
    mirror.push(sph, os_)
    f = os_.particle_f.numpy()
    assert f[1].tolist() == [0.0, 0.0, 0.0]  # not mirrored
    assert f[0, 0] > 0.0 or f[2, 0] > 0.0  # pushed along the blob's motion
    with pytest.raises(ValueError, match="no particles to mirror"):
        ParticleMirror.add(newton.ModelBuilder(), other, indices=[])


@pytest.mark.xfail(strict=True, reason="a light Newton cloth (SolverVBD, 0.012 kg) under 0.24 kg of water flaps: the "
                   "lagged force exchange is the partitioned added-mass instability (sag 1.6 / 0.1 / 1.9 / 0 cm in "
                   "the first frames, 3-21 fluid particles through, mean push 0.76-0.95 W; measured 2026-12-15); the "
                   "stiff peridynamic cloth of the test above carries it. Inside Newton's SolverCoupledProxy (the "
                   "cloth particles as proxies of the fluid, 2026-12-25) it flaps too: 59 / 35 / 22 particles through "
                   "in 30 frames with 1 / 2 / 4 (Aitken) proxy passes")
def test_water_rests_on_a_newton_vbd_cloth():
    from newton_nonlocal.coupling import ParticleMirror

    dx, W, zc, Hw, fps, sub = 0.01, 0.1, 0.1, 0.03, 60, 10
    cb = newton.ModelBuilder()
    n = int(round(W / dx))
    cb.add_cloth_grid(pos=wp.vec3(0.0, 0.0, zc), rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=n, dim_y=n,
                      cell_x=dx, cell_y=dx, mass=1000.0 * 1e-3 * dx * dx, fix_left=True, fix_right=True, fix_top=True,
                      fix_bottom=True, tri_ke=1e3, tri_ka=1e3, tri_kd=1e-3, edge_ke=1e-2, particle_radius=0.5 * dx)
    cb.color()
    cm = cb.finalize("cpu")
    vbd = newton.solvers.SolverVBD(cm, iterations=10)
    b = newton.ModelBuilder()
    mirror = ParticleMirror.add(b, cm)
    nn.add_fluid_box(b, lower=(0.5 * dx, 0.5 * dx, zc + 0.5 * dx), upper=(W - 0.5 * dx, W - 0.5 * dx, zc + 0.5 * dx + Hw),
                     spacing=dx, material=WATER)
    b.add_ground_plane()
    tank_walls(b, W, zc, inset=0.5 * dx, thickness=0.02)
    m = b.finalize("cpu")
    sph = nn.SolverNonlocalSPH(m)
    fs, c0, c1, ctrl = m.state(), cm.state(), cm.state(), cm.control()
    fluid = sph._active.numpy() == 1
    weight = sph.fluid_count * 1000.0 * dx**3 * 9.81
    push, through = [], 0
    for _ in range(30):
        mirror.pull(c0, fs)
        sph.step(fs, fs, None, None, 1.0 / fps)
        c0.clear_forces()
        mirror.push(sph, c0)
        push.append(float(c0.particle_f.numpy()[:, 2].sum()) / weight)
        f_step = wp.clone(c0.particle_f)
        for _ in range(sub):
            vbd.step(c0, c1, ctrl, None, 1.0 / fps / sub)
            c0, c1 = c1, c0
            wp.copy(c0.particle_f, f_step)
        zmin = float(c0.particle_q.numpy()[:, 2].min())
        through = max(through, int(np.sum(fs.particle_q.numpy()[fluid, 2] < zmin - 0.25 * dx)))
    assert through == 0, through
    assert np.mean(push[15:]) == pytest.approx(-1.0, abs=0.05), np.mean(push[15:])
