# SPDX-License-Identifier: Apache-2.0
"""Both solvers inside Newton's own coupler, ``newton.solvers.experimental.coupled.SolverCoupledProxy`` (issue 6,
the second coupling path; hooks in ``newton_nonlocal/core/coupler.py``, docs/peridynamics.md "Newton's couplers").

One model holds the particles and the bodies; a Newton rigid solver owns the bodies, ours the particles, and the
bodies are proxies of our solver. References: the lagged loop of ``newton_nonlocal.scenes.lagged_rigid_step``
(tested in test_pd_body_coupling.py; with two proxy passes a coupler step is that loop), conservation of linear
momentum in a collision without gravity, and a restarted proxy pass that must repeat the first one exactly.
"""

import warnings

import numpy as np
import pytest
import warp as wp

import newton
import newton_nonlocal as nn
from newton.solvers.experimental.coupled import SolverCoupledProxy
from newton_nonlocal.scenes import box_on_pad, run_lagged, sand_bed_with_plate, sand_dp_column


def _semi(view):
    return newton.solvers.SolverSemiImplicit(view, angular_damping=0.0)


def _pd(**config):
    return lambda view: nn.SolverProjectivePeridynamics(view, nn.SolverProjectivePeridynamics.Config(**config))


def _run(model, particles, frames: int, fps: float, passes: int):
    coupler = nn.couple_with_rigid(model, particles, _semi, iterations=passes)
    s0, s1 = model.state(), model.state()
    hist = []
    for _ in range(frames):
        coupler.step(s0, s1, None, None, 1.0 / fps)
        s0, s1 = s1, s0
        hist.append((s0.body_q.numpy()[0].copy(), s0.body_qd.numpy()[0].copy()))
    return coupler, s0, hist


def test_two_proxy_passes_are_the_lagged_loop():
    """The 0.36 kg plate released on the sand bed (test_pd_body_coupling.py), 48 frames of 1/240 s, once through the
    lagged loop on two models and once through SolverCoupledProxy (SolverSemiImplicit owns the plate) with two
    proxy passes: the plate's height agrees to 1e-5 m in every frame (measured 1.6e-6 m over 120 frames; the plate
    then rests 1.35 mm deep at 1e-4 m/s like the lagged loop). With one pass the push reaches the rigid solver a
    step later and the plate kept bouncing at 0.15 m/s after 0.5 s (measured, docs/peridynamics.md)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plasticity substeps advice
        _, _, lagged = run_lagged(sand_bed_with_plate(plate_density=5000.0).finalize("cpu"),
                                  sand_bed_with_plate(plate_density=5000.0, particles=False).finalize("cpu"), 48, 240.0)
        coupler, st, hist = _run(sand_bed_with_plate(plate_density=5000.0).finalize("cpu"), _pd(), 48, 240.0, 2)
    pd = coupler.solver("particles")
    assert "body_reaction" in pd.active_effects
    dz = np.array([abs(a[0][2] - b[0][2]) for a, b in zip(lagged, hist)])
    assert np.all(np.isfinite(st.particle_q.numpy()))
    assert dz.max() < 1.0e-5, dz.max()
    assert abs(hist[0][1][2] - lagged[0][1][2]) < 1.0e-5  # the sand pushes from the first step on


def test_coupler_collision_without_gravity_conserves_momentum():
    """A 0.25 kg box at 0.5 m/s hits a free 0.5 kg rubber block (no gravity, exact global solve) through the coupler,
    two passes: box + particles keep the box's initial momentum within 1 % (measured 6e-6) and the block is pushed
    (measured: it takes 92 % of it)."""
    mp, _ = box_on_pad(0.1, 500.0, gravity=False, pad=False, block_x=0.16, box_v=(0.5, 0.0, 0.0))
    M = float(mp.body_mass.numpy()[0])
    p0 = M * 0.5
    _, st, hist = _run(mp, _pd(solver="cg", iterations=10), 60, 240.0, 2)
    p_particles = float(np.sum(mp.particle_mass.numpy() * st.particle_qd.numpy()[:, 0]))
    assert p_particles > 0.5 * p0
    assert (M * hist[-1][1][0] + p_particles) == pytest.approx(p0, rel=0.01)


def test_fluid_pushes_a_light_box_through_the_coupler():
    """The 2D blob hit of test_fluid_body_coupling.py (40 kg of water at 1 m/s, a free 4 kg box, no gravity, 80
    frames of 1/200 s) through the coupler with two passes: the box is pushed along below the blob's speed
    (measured 0.82 m/s) and the momentum is kept within 5 % (measured 1.8 % lost, 3.9 % in the lagged loop; the
    card's 1 % is the strict xfail there: the push is the wall pressure times area). One pass drove the box to
    2.3 m/s, faster than the water that pushes it (measured)."""
    dx = 0.01
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    body = b.add_body(xform=wp.transform((0.45, 0.0, 0.1), wp.quat_identity()))
    b.add_shape_box(body, hx=0.05, hy=0.5, hz=0.1, cfg=newton.ModelBuilder.ShapeConfig(density=200.0))
    ax = (np.arange(20) + 0.5) * dx
    X, Z = np.meshgrid(ax, ax, indexing="ij")
    pts = np.stack([X.ravel() + 0.1, np.zeros(X.size), Z.ravel()], 1)
    nn.add_fluid_particles(b, pts, spacing=dx, material=nn.FluidMaterial(viscosity=1e-3),
                           velocities=np.tile([1.0, 0.0, 0.0], (len(pts), 1)), dimension=2)
    m = b.finalize("cpu")
    mass, M = m.particle_mass.numpy(), float(m.body_mass.numpy()[0])
    sph = lambda v: nn.SolverNonlocalSPH(v, nn.SolverNonlocalSPH.Config(dimension=2))  # noqa: E731
    coupler = nn.couple_with_rigid(m, sph, _semi, iterations=2)
    s0, s1 = m.state(), m.state()

    def momentum(s):
        return float((mass * s.particle_qd.numpy()[:, 0]).sum() + M * s.body_qd.numpy()[0, 0])

    p0 = momentum(s0)
    for _ in range(80):
        coupler.step(s0, s1, None, None, 1.0 / 200.0)
        s0, s1 = s1, s0
    vbox = float(s0.body_qd.numpy()[0, 0])
    assert coupler.solver("particles").stats()["nan_particles"] == 0
    assert 0.3 < vbox < 1.0, vbox
    assert abs(momentum(s0) / p0 - 1.0) < 0.05


def test_restarted_passes_repeat_the_first_one():
    """With 3 proxy passes the coupler restarts each step twice from its input state; the solver puts its own
    history back (here the plastic reference positions of a collapsing sand column) so the particles end exactly
    where one pass puts them (10 frames of 1/60 s; a body far away, so the push is 0 in both). Without the restore
    they were 3.9 mm off (measured)."""
    def build():
        b = sand_dp_column()
        body = b.add_body(xform=wp.transform((0.5, 0.0, 0.3), wp.quat_identity()))
        b.add_shape_box(body, hx=0.03, hy=0.03, hz=0.01)
        return b.finalize("cpu")

    out = []
    for passes in (1, 3):
        _, st, _ = _run(build(), _pd(substeps=2), 10, 60.0, passes)
        out.append(st.particle_q.numpy())
    moved = np.abs(out[0] - build().particle_q.numpy()).max()
    assert moved > 5e-3  # the column does collapse
    np.testing.assert_array_equal(out[0], out[1])


def test_coupler_bad_input():
    """An entry of our solver without its particles, a model without particles or bodies: clear errors."""
    m, _ = box_on_pad(0.1, 500.0)
    entries = [SolverCoupledProxy.Entry(name="rigid", solver=_semi, bodies=[0]),
               SolverCoupledProxy.Entry(name="pd", solver=_pd(), particles=[])]
    cfg = SolverCoupledProxy.Config(proxies=[SolverCoupledProxy.Proxy(source="rigid", destination="pd", bodies=[0])])
    with pytest.raises(ValueError, match=r"no peridynamic particles.*Entry\(particles=\.\.\.\)"):
        SolverCoupledProxy(model=m, entries=entries, coupling=cfg)
    _, rigid_only = box_on_pad(0.1, 500.0)
    with pytest.raises(ValueError, match="no particles"):
        nn.couple_with_rigid(rigid_only, _pd(), _semi)
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.03, 0.03, 0.03), spacing=0.01, material=nn.RUBBER)
    with pytest.raises(ValueError, match="no rigid bodies"):
        nn.couple_with_rigid(b.finalize("cpu"), _pd(), _semi)


def test_robot_in_sand_through_the_coupler_follows_the_player():
    """An articulated robot through the coupler: the bundled ant scene (``robot_in_sand.usda`` at twice its spacing,
    800 grains; Featherstone with the scene's 4 substeps owns the 9 links and 8 joints, our solver the sand) against
    the USD player's lagged loop, 96 frames of 1/240 s of landing: the torso's height agrees within 3 mm every frame
    (measured 1.5 mm) and neither run collapses (benchmarks/robot_in_sand_vs_mpm.py runs both to rest)."""
    from pathlib import Path

    from newton_nonlocal.usd import SceneRunner, import_usd
    from newton_nonlocal.usd.runner import apply_authored_joint_positions

    scene_path = str(Path(__file__).resolve().parents[2] / "examples" / "scenes" / "robot_in_sand.usda")

    def imported():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the plasticity substeps advice
            return import_usd(scene_path, spacing_scale=2.0)

    def torso(model):
        return next(i for i, lab in enumerate(model.body_label) if lab.endswith("torso"))

    scene = imported()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        runner = SceneRunner(scene, "cpu")
    k = torso(runner.rigid_model)
    z_player = []
    for _ in range(96):
        runner.step()
        z_player.append(float(runner.state.body_q.numpy()[k][2]))

    scene = imported()
    model = scene.builder.finalize("cpu")
    apply_authored_joint_positions(scene.stage, model)
    cfg = scene.pd_config
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        coupler = nn.couple_with_rigid(model, lambda v: nn.SolverProjectivePeridynamics(v, cfg),
                                       lambda v: newton.solvers.SolverFeatherstone(v),
                                       rigid_substeps=int(scene.settings["rigidSubsteps"]))
    s0, s1 = model.state(), model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, s0)
    control = model.control()
    pipeline = newton.CollisionPipeline(model, soft_contact_max=0)
    contacts = pipeline.contacts()
    k = torso(model)
    z_coupler = []
    for _ in range(96):
        s0.clear_forces()
        pipeline.collide(s0, contacts)
        coupler.step(s0, s1, control, contacts, 1.0 / 240.0)
        s0, s1 = s1, s0
        z_coupler.append(float(s0.body_q.numpy()[k][2]))
    assert np.all(np.isfinite(s0.particle_q.numpy()))
    dz = np.abs(np.array(z_player) - np.array(z_coupler))
    assert dz.max() < 3.0e-3, dz.max()
    assert min(z_coupler) > 0.6 and min(z_player) > 0.6


def test_harvest_sets_zero_feedback_without_the_effect():
    """A solver without the effect that measures a push (a fluid without other particles, no dynamic body) sets the
    proxies' feedback to 0 (the coupler's lagged value must not survive) and leaves unmapped rows alone."""
    b = newton.ModelBuilder()
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.1, 0.1, 0.1), spacing=0.02, material=nn.WATER)
    s = nn.SolverNonlocalSPH(b.finalize("cpu"))
    assert "particle_solids" not in s.active_effects and "body_reaction" not in s.active_effects
    f = wp.array(np.ones((3, 3), np.float32), dtype=wp.vec3, device="cpu")
    s.coupling_harvest_proxy_particle_forces(wp.array([2, -1, 0], dtype=int, device="cpu"), f, particle_qd_before=None,
                                             state=None, state_out=None, contacts=None, dt=0.01)
    np.testing.assert_array_equal(f.numpy(), [[0, 0, 0], [1, 1, 1], [0, 0, 0]])
    w = wp.array(np.ones((2, 6), np.float32), dtype=wp.spatial_vector, device="cpu")
    s.coupling_harvest_proxy_wrenches(wp.array([1], dtype=int, device="cpu"), w, body_qd_before=None, state=None,
                                      state_out=None, contacts=None, dt=0.01)
    np.testing.assert_array_equal(w.numpy(), [[1] * 6, [0] * 6])
