# SPDX-License-Identifier: Apache-2.0
"""Two-way coupling of SolverProjectivePeridynamics with Newton rigid bodies (issue 6; docs/peridynamics.md,
"Rigid bodies").

The lagged loop of Newton's MPM coupling example: the particle step sees the bodies at their start-of-step pose
and twist, its contact impulses (minus what each dynamic body's shape did to the particles) are handed to the
rigid solver as a wrench for its next step. References: a body at rest on a support feels its weight
(statics); in a collision without gravity the total linear momentum of body and particles is conserved.
"""

import numpy as np
import pytest
import warp as wp

import newton
import newton_nonlocal as nn
from newton_nonlocal.scenes import PAD, box_on_pad, run_lagged, sand_bed_with_plate

G = 9.81
def test_box_rests_on_an_elastic_pad_and_feels_its_weight():
    """A 0.25 kg box released 1 mm above a rubber pad (E = 1e5 Pa, 20 x 20 x 4 particles on the ground), frames of
    1/240 s: it comes to rest (|v| < 1 mm/s over the last 0.1 s; measured 5e-6 m/s from 0.33 s on) on the pad's
    top (within half a spacing; measured 0.5 mm into it) and the wrench handed back averages its weight within
    1 % over the last 0.25 s (measured 1.000 Mg). Held at its start-of-step pose instead of the predicted one, the
    box kept a 12 mm/s heave at 1 s (docs/peridynamics.md)."""
    mp, mr = box_on_pad(0.04 + 0.025 + 0.001, 500.0)
    pd, sp, hist = run_lagged(mp, mr, 240, 240.0)
    assert pd.active_effects[-1] == "body_reaction"
    M = float(mr.body_mass.numpy()[0])
    q = hist[-1][0]
    assert np.all(np.isfinite(sp.particle_q.numpy()))
    assert np.max(np.abs([h[1][2] for h in hist[-24:]])) < 1.0e-3
    assert abs(q[2] - 0.065) < 0.005, q[2]
    fz = np.array([h[2][2] for h in hist[-60:]])
    assert np.mean(fz) == pytest.approx(M * G, rel=0.01), np.mean(fz) / (M * G)
    assert np.max(np.abs([h[2][3:] for h in hist[-60:]])) < 1.0e-3 * M * G * 0.05  # symmetric: no torque


def test_collision_without_gravity_conserves_momentum():
    """A 0.25 kg box at 0.5 m/s hits a free 0.5 kg rubber block (no gravity, exact global solve): the total
    linear momentum of box and particles stays within 1 % of the box's initial momentum through the impact,
    and the block is pushed."""
    mp, mr = box_on_pad(0.1, 500.0, gravity=False, pad=False, block_x=0.16, box_v=(0.5, 0.0, 0.0))
    M = float(mr.body_mass.numpy()[0])
    m = mp.particle_mass.numpy()
    p0 = M * 0.5
    pd, sp, hist = run_lagged(mp, mr, 60, 240.0, solver="cg", iterations=10)
    v = sp.particle_qd.numpy()
    p_box = M * hist[-1][1][0]
    p_particles = float(np.sum(m * v[:, 0]))
    assert p_particles > 0.2 * p0  # the block was pushed
    assert (p_box + p_particles) == pytest.approx(p0, rel=0.01), (p_box, p_particles, p0)


def test_body_reaction_only_with_dynamic_bodies_and_bad_input():
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.05, 0.05, 0.05), spacing=0.01, material=PAD)
    b.add_ground_plane()
    s = nn.SolverProjectivePeridynamics(b.finalize("cpu"))
    assert "body_reaction" not in s.active_effects and s.collect_body_wrenches() is None
    mp, _ = box_on_pad(0.1, 500.0)
    s = nn.SolverProjectivePeridynamics(mp, nn.SolverProjectivePeridynamics.Config(body_coupling="none"))
    assert "body_reaction" not in s.active_effects
    with pytest.raises(ValueError, match="body_coupling"):
        nn.SolverProjectivePeridynamics(mp, nn.SolverProjectivePeridynamics.Config(body_coupling="implicit"))


def _sand_bed(box_density: float, particles: bool):
    return sand_bed_with_plate(plate_density=box_density, particles=particles).finalize("cpu")


def test_plate_pushed_into_sand_feels_a_force_that_grows_with_depth():
    """Issue 6: a 6 x 6 cm plate driven into the sand bed at 5 cm/s (frames of 1/240 s; its pose is set every frame,
    the wrench read back). The force grows with depth (measured 2026-12-15: 5.6 / 19.5 / 33.8 N at 2 / 7 / 12 mm,
    interpolated; 4.9 / 18.8 / 31.7 before the rest-state fix of the plastic F) and at 12 mm lies within a factor 2
    of Terzaghi's (1943) bearing capacity of a square footing,
    ``A (1.3 c N_c + gamma D N_q + 0.4 gamma B N_gamma)`` with N_q = 18.4, N_gamma = 15.7 (Meyerhof) for phi = 30
    deg: 34 N (measured 1.00 of it; 0.94 before). An order-of-magnitude check (the bed is only one plate width deep), not a
    validation card."""
    import warnings

    m = _sand_bed(1000.0, True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plasticity substeps advice
        s = nn.SolverProjectivePeridynamics(m)
    st = m.state()
    w = wp.zeros(1, dtype=wp.spatial_vector, device="cpu")
    qd = np.zeros((1, 6), np.float32)
    qd[0, 2] = -0.05
    depth, force = [], []
    for _ in range(60):
        st.body_qd.assign(qd)
        s.step(st, st, None, None, 1.0 / 240.0)
        w.zero_()
        s.collect_body_wrenches(w)
        q = st.body_q.numpy()
        q[0, 2] -= 0.05 / 240.0
        st.body_q.assign(q)
        depth.append(0.06 - (q[0, 2] - 0.01))
        force.append(float(w.numpy()[0][2]))
    d, f = np.array(depth), np.array(force)
    assert np.all(np.isfinite(f))
    means = [f[(d > a) & (d <= a + 0.004)].mean() for a in (0.0, 0.004, 0.008)]
    assert means[0] < means[1] < means[2], means
    gamma, B, D = 1600.0 * G, 0.06, float(d[-1])
    q_ult = gamma * D * 18.4 + 0.4 * gamma * B * 15.7
    assert 0.5 < f[-1] / (q_ult * B * B) < 2.0, (f[-1], q_ult * B * B, D)


def test_plate_standing_on_sand_comes_to_rest():
    """Issue 6: a 0.36 kg plate (1 kPa on the sand) released on the bed sinks to a steady depth and stays (|v| < 1
    mm/s over the last 0.1 s of 0.5 s; measured 1.1e-4 m/s, 1.31 mm deep; 1.35 mm before the rest-state fix). Held at its start-of-step pose it kept
    bouncing at +-0.05-0.09 m/s for 1 s (docs/peridynamics.md)."""
    import warnings

    mp, mr = _sand_bed(5000.0, True), _sand_bed(5000.0, False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pd, sp, hist = run_lagged(mp, mr, 120, 240.0)
    vz = np.array([h[1][2] for h in hist[-24:]])
    depth = 0.06 - (hist[-1][0][2] - 0.01)
    assert np.abs(vz).max() < 1.0e-3, vz
    assert 0.0 < depth < 0.005, depth


def test_replicated_worlds_of_plate_on_sand_do_not_interact():
    """Issue 6's replicated worlds: two copies of the plate-on-sand scene placed in the *same* place as separate
    worlds (``ModelBuilder.replicate``, zero spacing) step exactly like one world alone: the sand, the plate and its
    push never see the other world (overlapping copies would collide and blow up if they did). The lagged loop at
    240 steps/s, 0.2 s."""
    import warnings

    def models(copies):
        out = []
        for particles in (True, False):
            one = sand_bed_with_plate(plate_density=5000.0, particles=particles)
            if copies == 1:
                out.append(one.finalize("cpu"))
            else:
                b = newton.ModelBuilder()
                b.replicate(one, copies)
                out.append(b.finalize("cpu"))
        return out

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plasticity substeps advice
        pd1, sp1, _ = run_lagged(*models(1), 48, 240.0)
        pd2, sp2, _ = run_lagged(*models(2), 48, 240.0)
    n = sp1.particle_q.shape[0]
    q1, q2 = sp1.particle_q.numpy(), sp2.particle_q.numpy()
    assert sp2.particle_q.shape[0] == 2 * n and pd2.stats()["nan"] == 0
    b1, b2 = sp1.body_q.numpy(), sp2.body_q.numpy()
    assert abs(b1[0, 2] - 0.07) < 0.01  # the plate rests on the bed's top (0.06 m + half its 2 cm)
    for w in range(2):
        np.testing.assert_allclose(q2[w * n:(w + 1) * n], q1, atol=1e-6)
        np.testing.assert_allclose(b2[w], b1[0], atol=1e-6)


def test_a_world_does_not_depend_on_what_another_world_holds():
    """Replicated worlds for learning workloads (issue 6): world 0 (a 5000 kg/m^3 plate on sand, 2 cm grains) next
    to a world 1 that holds a 9000 kg/m^3 plate steps bit for bit like world 0 alone, with the ``cg`` global step
    (10 iterations): the conjugate gradient runs one CG per world (``core.pcg.PCG(groups=...)``). Measured with
    one CG over both worlds: world 0's sand 6.0e-6 m and its plate 3.8e-6 m off the lone run after 24 steps (the
    step lengths mixed both worlds' residuals). Lagged loop at 240 steps/s, CPU."""
    import warnings

    def models(densities):
        out = []
        for particles in (True, False):
            b = newton.ModelBuilder()
            for d in densities:
                b.replicate(sand_bed_with_plate(plate_density=d, particles=particles, spacing=0.02), 1)
            out.append(b.finalize("cpu"))
        return out

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plasticity substeps advice
        _, sp1, _ = run_lagged(*models([5000.0]), 24, 240.0, solver="cg", iterations=10)
        pd2, sp2, _ = run_lagged(*models([5000.0, 9000.0]), 24, 240.0, solver="cg", iterations=10)
    n = sp1.particle_q.shape[0]
    q1, q2 = sp1.particle_q.numpy(), sp2.particle_q.numpy()
    assert pd2.model.world_count == 2 and pd2.pipeline.get("elasticity").cg.ngroups == 3
    assert np.abs(q2[n:] - q2[:n]).max() > 1e-4  # the worlds do differ (the heavier plate sinks deeper)
    np.testing.assert_array_equal(q2[:n], q1)
    np.testing.assert_array_equal(sp2.body_q.numpy()[0], sp1.body_q.numpy()[0])
