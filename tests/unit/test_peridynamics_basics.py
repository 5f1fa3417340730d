# SPDX-License-Identifier: Apache-2.0
"""SolverProjectivePeridynamics: bad input, effects on demand, conservation, graph capture, calibration."""

import numpy as np
import pytest
import warp as wp

import newton
import newton_nonlocal as nn
from newton_nonlocal.solvers.peridynamics.calibration import KIND_SOLID, calibrate

SOFT = nn.ElasticMaterial(youngs_modulus=1.0e5, poisson_ratio=0.3, density=1000.0, name="soft")


def _box(material=SOFT, n=4, dx=0.02, gravity=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), lower=(0.0, 0.0, 0.1)):
    b = newton.ModelBuilder(gravity=gravity)
    lo = np.asarray(lower)
    nn.add_elastic_box(b, lower=lo, upper=lo + n * dx, spacing=dx, material=material, velocity=velocity)
    return b


# ------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(youngs_modulus=-1.0), "youngs_modulus"),
        (dict(youngs_modulus=0.5), "below 1 Pa"),
        (dict(poisson_ratio=0.5), "poisson_ratio"),
        (dict(poisson_ratio=-1.2), "poisson_ratio"),
        (dict(density=1.0e6), "density"),
        (dict(damping=-0.1), "damping"),
        (dict(deviatoric_fraction=1.5), "deviatoric_fraction"),
        (dict(youngs_modulus=float("nan")), "finite"),
    ],
)
def test_bad_material_names_the_field(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        nn.ElasticMaterial(**kwargs)


def test_bad_authoring_and_models():
    b = newton.ModelBuilder()
    with pytest.raises(ValueError, match="empty body"):
        nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.001, 0.001, 0.001), spacing=0.01, material=SOFT)
    with pytest.raises(TypeError, match="ElasticMaterial"):
        nn.add_elastic_box(b, lower=(0, 0, 0), upper=(1, 1, 1), spacing=0.5, material=nn.WATER)
    with pytest.raises(ValueError, match="spacing"):
        nn.add_elastic_box(b, lower=(0, 0, 0), upper=(1, 1, 1), spacing=-0.1, material=SOFT)
    with pytest.raises(ValueError, match="not finite"):
        nn.add_elastic_particles(b, [[0, 0, float("nan")]], spacing=0.1, material=SOFT)
    # a model without peridynamic particles
    m = newton.ModelBuilder()
    nn.SolverProjectivePeridynamics.register_custom_attributes(m)
    m.add_particle((0, 0, 0), (0, 0, 0), 1.0, 0.1)
    with pytest.raises(ValueError, match="no peridynamic particles"):
        nn.SolverProjectivePeridynamics(m.finalize("cpu"))
    with pytest.raises(ValueError, match="no 'pd' attributes"):
        nn.SolverProjectivePeridynamics(newton.ModelBuilder().finalize("cpu"))
    # particles without bonds: two particles farther apart than the horizon
    b2 = newton.ModelBuilder()
    nn.add_elastic_particles(b2, [[0, 0, 0], [1, 0, 0]], spacing=0.1, material=SOFT)
    with pytest.raises(ValueError, match="no bond"):
        nn.SolverProjectivePeridynamics(b2.finalize("cpu"))
    # config
    with pytest.raises(ValueError, match="iterations"):
        nn.SolverProjectivePeridynamics.Config(iterations=0).validate()
    with pytest.raises(ValueError, match="solver"):
        nn.SolverProjectivePeridynamics.Config(solver="newton").validate()


def test_nan_state_and_dt_are_rejected():
    m = _box().finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    s0 = m.state()
    with pytest.raises(ValueError, match="dt"):
        s.step(s0, s0, None, None, float("nan"))
    b = _box()
    b.particle_q[3] = (float("nan"), 0.0, 0.0)
    with pytest.raises(ValueError, match="particle 3 has a non-finite position"):
        nn.SolverProjectivePeridynamics(b.finalize("cpu"))


def test_shell_poisson_ratio_is_reported_as_not_representable():
    b = newton.ModelBuilder()
    nn.add_cloth_grid(b, center=(0, 0, 1), size=(0.2, 0.2), spacing=0.02, thickness=1e-3,
                      material=nn.ElasticMaterial(poisson_ratio=0.45))
    with pytest.warns(UserWarning, match="can only represent"):
        nn.SolverProjectivePeridynamics(b.finalize("cpu"))


# ------------------------------------------------------------------------------------------- calibration
@pytest.mark.parametrize("nu", [-0.3, 0.0, 0.215, 0.3, 0.45])
def test_calibration_reproduces_E_and_nu_on_the_lattice(nu):
    """The homogeneous-strain stiffness of the discrete prototype (computed independently from the bond sums
    here) has the requested Young's modulus and Poisson ratio along the lattice axes."""
    from newton_nonlocal.solvers.peridynamics.calibration import prototype_offsets

    E, V, ratio = 2.0e6, 1.0e-6, 2.1
    c, kv, kd, nu_model = calibrate(KIND_SOLID, E, nu, V, ratio)
    p = prototype_offsets(KIND_SOLID, ratio)[0]
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    C = 2.0 * c * V * np.einsum("bi,bj,bk,bl->ijkl", n, n, n, n)
    W0 = len(p) * V
    I = np.eye(3)
    lam = 2.0 * kv * W0 / 9.0 - 2.0 * kd * W0 / 9.0
    mu = kd * W0 / 3.0
    C += lam * np.einsum("ij,kl->ijkl", I, I) + mu * (np.einsum("ik,jl->ijkl", I, I) + np.einsum("il,jk->ijkl", I, I))
    S = np.linalg.inv(np.array([[C[0, 0, 0, 0], C[0, 0, 1, 1], C[0, 0, 2, 2]],
                                [C[1, 1, 0, 0], C[1, 1, 1, 1], C[1, 1, 2, 2]],
                                [C[2, 2, 0, 0], C[2, 2, 1, 1], C[2, 2, 2, 2]]]))
    assert 1.0 / S[0, 0] == pytest.approx(E, rel=1e-6)
    assert -S[0, 1] / S[0, 0] == pytest.approx(nu, abs=1e-6)
    assert nu_model == pytest.approx(nu, abs=1e-6)


def _bar_strain(n_t: int) -> float:
    """Strain in the middle of a 0.2 m bar of n_t x n_t particles across, pulled quasi-statically to 1 %."""
    E, Lb, width = 1.0e5, 0.2, 0.04
    dx = width / n_t
    mat = nn.ElasticMaterial(youngs_modulus=E, poisson_ratio=0.25, density=100.0)
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    r = nn.add_elastic_box(b, lower=(0, 0, 0), upper=(Lb, width, width), spacing=dx, material=mat)
    q0 = np.array(b.particle_q)
    nn.pin_particles(b, [i for i in r if q0[i, 0] < dx])
    right = np.array([i for i in r if q0[i, 0] > Lb - dx])
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(solver="cg", iterations=4,
                                                                                  drag=200.0))
    s0, s1 = m.state(), m.state()
    f = np.zeros((m.particle_count, 3), np.float32)
    f[right, 0] = 0.01 * E * width * width / len(right)
    for st in (s0, s1):
        st.particle_f.assign(f)
    for _ in range(150):
        s.step(s0, s1, None, None, 2e-3)
        s0, s1 = s1, s0
    x = s0.particle_q.numpy()
    a, c = 0.25 * Lb, 0.75 * Lb
    ia = np.abs(q0[:, 0] - a) < 0.51 * dx
    ic = np.abs(q0[:, 0] - c) < 0.51 * dx
    return float((x[ic, 0].mean() - x[ia, 0].mean()) / (q0[ic, 0].mean() - q0[ia, 0].mean()) - 1.0)


def test_uniaxial_stretch_of_a_bar_gives_E_and_converges_with_resolution():
    """A bar pulled quasi-statically by a known force stretches by F L / (E A), measured in its middle (away from
    the loaded and clamped ends). At 4 x 4 particles across the bar is softer than E because its surface
    particles miss bonds (measured 1.124 % for 1 %; 1.079 % at 6 x 6); the error must shrink at 6 x 6. A mis-calibrated modulus
    (e.g. the 2D or the isotropic-average constant, 10-50 % off) trips the bands."""
    e4 = _bar_strain(4) / 0.01 - 1.0
    e6 = _bar_strain(6) / 0.01 - 1.0
    assert 0.0 < e4 < 0.15, e4
    assert abs(e6) < abs(e4), (e4, e6)


# ------------------------------------------------------------------------------------------- effects on demand
def test_effects_on_demand():
    m = _box().finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    assert s.active_effects == ("inertia", "elasticity", "finalize")
    s0, s1 = m.state(), m.state()
    s.step(s0, s1, None, None, 1 / 60)
    assert s.pipeline.launch_counts.get("self_contact", 0) == 0
    # two bodies in one world: contact appears
    b = _box()
    nn.add_elastic_box(b, lower=(0, 0, 0.3), upper=(0.08, 0.08, 0.38), spacing=0.02, material=SOFT)
    s2 = nn.SolverProjectivePeridynamics(b.finalize("cpu"))
    assert "self_contact" in s2.active_effects
    s3 = nn.SolverProjectivePeridynamics(b.finalize("cpu"), nn.SolverProjectivePeridynamics.Config(self_collision=False))
    assert "self_contact" not in s3.active_effects


# ------------------------------------------------------------------------------------------- conservation
@pytest.mark.parametrize("solver", ["cg", "jacobi_chebyshev"])
def test_momentum_is_conserved_without_external_forces(solver):
    """Internal bond forces are pairwise equal and opposite: a free, spinning, deforming body keeps its linear
    momentum: CG up to its residual (displacement form; measured 2.7e-6 of the momentum scale in 20 steps, it was
    2.5e-2 when solving for absolute positions), truncated Jacobi sweeps through the per-body momentum
    restoration, now the per-sweep coarse translation correction (measured 9.5e-7; 7.4e-6 with the earlier
    after-the-loop shift; 8.7e-2 without either)."""
    b = _box(material=nn.ElasticMaterial(youngs_modulus=1e5, poisson_ratio=0.3, density=1000.0, damping=0.01))
    rng = np.random.default_rng(0)
    b.particle_qd = [tuple(v) for v in rng.normal(0.0, 0.2, (len(b.particle_qd), 3))]
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(
        solver=solver, iterations=5, cg_tolerance=1e-7, conserve_momentum=True))
    s0, s1 = m.state(), m.state()
    mass = m.particle_mass.numpy()[:, None]

    def P(st):
        return (mass * st.particle_qd.numpy()).sum(0)

    p0 = P(s0)
    for _ in range(20):
        s.step(s0, s1, None, None, 1 / 60)
        s0, s1 = s1, s0
    scale = np.abs(mass * s0.particle_qd.numpy()).sum()
    assert np.abs(P(s0) - p0).max() < 1e-4 * scale
    assert s.stats()["nan"] == 0


def test_a_large_free_body_falls_at_g_with_slotted_sums():
    """The coarse translation correction of the Jacobi solvers sums each body's residual over partial sums (one per
    1,024 particles, up to 256) so that a large body does not put all its particles' atomics on one address (the
    1 M-particle block of benchmarks/pd_gpu_scaling.py took 4x the step time with one). A 2,197-particle block (2
    slots) in free fall with the default 20 sweeps moves as backward Euler's closed form: v = g h N after N steps."""
    b = _box(material=nn.ElasticMaterial(youngs_modulus=2e5, poisson_ratio=0.3, density=1000.0), n=13, dx=0.01,
             gravity=(0.0, 0.0, -9.81))
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    assert s._coarse_slots == 2
    s0, s1 = m.state(), m.state()
    for _ in range(6):
        s.step(s0, s1, None, None, 1 / 60)
        s0, s1 = s1, s0
    vz = s0.particle_qd.numpy()[:, 2]
    assert abs(vz.mean() / (-9.81 * 6 / 60) - 1.0) < 1e-3, vz.mean()
    assert s.stats()["nan"] == 0


# ------------------------------------------------------------------------------------------- graph capture
def test_step_replays_from_a_graph(device):
    def run(capture):
        m = _box(gravity=(0, 0, -9.81), velocity=(0.5, 0, 0)).finalize(device)
        s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=5))
        s0, s1 = m.state(), m.state()
        s.step(s0, s1, None, None, 1 / 60)
        s0, s1 = s1, s0
        if capture:
            with wp.ScopedCapture(device=device) as cap:
                s.step(s0, s1, None, None, 1 / 60)
                s.step(s1, s0, None, None, 1 / 60)
            for _ in range(3):
                wp.capture_launch(cap.graph)
        else:
            for _ in range(3):
                s.step(s0, s1, None, None, 1 / 60)
                s.step(s1, s0, None, None, 1 / 60)
        return s0.particle_q.numpy()

    np.testing.assert_allclose(run(True), run(False), atol=1e-6)


def test_memory_per_particle_is_within_budget():
    m = _box(n=8).finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    mem = s.memory_bytes()
    assert mem["per_particle"] < 2048, mem


def test_friction_runs_and_allocates_only_when_asked():
    """Promise 3: Coulomb friction against solids runs only if some material has friction > 0 and some shape
    collides with its particles; without it the contact's tangential weight and sliding force (16 B per particle)
    are one entry long and the friction effects are absent. The same block at rest on the ground settles alike."""
    def run(mu):
        mat = nn.ElasticMaterial(youngs_modulus=1.0e5, poisson_ratio=0.3, density=1000.0, friction=mu)
        b = _box(material=mat, n=4, gravity=(0.0, 0.0, -9.81), lower=(0.0, 0.0, 0.0))
        b.add_ground_plane()
        m = b.finalize("cpu")
        s = nn.SolverProjectivePeridynamics(m)
        s0, s1 = m.state(), m.state()
        for _ in range(10):
            s.step(s0, s1, None, None, 1 / 60)
            s0, s1 = s1, s0
        assert s.stats()["nan"] == 0
        return s, s0.particle_q.numpy()

    s_off, x_off = run(0.0)
    s_on, x_on = run(0.6)
    e_off, e_on = s_off.pipeline.get("elasticity"), s_on.pipeline.get("elasticity")
    assert "friction" not in s_off.active_effects and "friction_load" not in s_off.active_effects
    assert "friction" in s_on.active_effects
    assert e_off.c_tw.shape[0] == 1 and e_off.c_force.shape[0] == 1
    assert e_on.c_tw.shape[0] == _n_particles(s_on) and e_on.c_force.shape[0] == _n_particles(s_on)
    saved = s_on.memory_bytes()["effects"]["elasticity"] - s_off.memory_bytes()["effects"]["elasticity"]
    assert saved == 16 * (_n_particles(s_on) - 1), saved
    # a block resting on flat ground: friction has nothing to hold, both settle to the same heights
    np.testing.assert_allclose(x_on[:, 2], x_off[:, 2], atol=2e-4)


def _n_particles(s):
    return s.model.particle_count


# ------------------------------------------------------------------------------------------- embedded mesh
def test_embedded_mesh_follows_rigid_motion_and_homogeneous_strain():
    """Vertices of an embedded mesh (the box's corners and face centres, inside and just outside the particles)
    follow a rigid rotation + translation and a homogeneous stretch exactly (to float32 round-off)."""
    b = _box(n=5)
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    X = m.particle_q.numpy().astype(np.float64)
    lo, hi = X.min(0) - 0.005, X.max(0) + 0.005
    verts = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
                     + [0.5 * (lo + hi)])
    mesh = nn.EmbeddedMesh(s, verts, [[0, 1, 2]], particle=0)
    c = X.mean(0)
    ang = 0.5
    R = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    S = np.diag([1.1, 0.95, 1.0])
    for A, t in [(R, np.array([0.3, -0.1, 0.2])), (S, np.zeros(3)), (R @ S, np.array([0.0, 0.0, 0.1]))]:
        st = m.state()
        st.particle_q.assign(((X - c) @ A.T + c + t).astype(np.float32))
        out = mesh.update(st).numpy()
        np.testing.assert_allclose(out, (verts - c) @ A.T + c + t, atol=2e-5)


# ------------------------------------------------------------------------------------------- authored bonds
def test_authored_bonds_match_solver_bonds_and_replicate():
    """Bonds written into the model (pd:bond rows, add_bonds) are the ones the solver would build, survive
    ModelBuilder.replicate (one copy per world, offset with the particles) and step identically per world."""
    def body_builder(bonds: bool):
        b = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81))
        nn.add_elastic_box(b, lower=(0, 0, 0.1), upper=(0.08, 0.06, 0.18), spacing=0.02, material=SOFT)
        if bonds:
            assert nn.add_bonds(b) > 0
            assert nn.add_bonds(b) == 0  # idempotent: every body is bonded
        return b

    ref = nn.SolverProjectivePeridynamics(body_builder(False).finalize("cpu"))
    main = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81))
    main.replicate(body_builder(True), 2)
    m = main.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m)
    assert s.bond_count == 2 * ref.bond_count
    n1 = ref.model.particle_count
    start = s._bond_start.numpy()
    j = s._bond_j.numpy()
    rs, rj = ref._bond_start.numpy(), ref._bond_j.numpy()
    for i in range(n1):
        assert sorted(rj[rs[i]:rs[i + 1]]) == sorted(j[start[i]:start[i + 1]])
        assert sorted(rj[rs[i]:rs[i + 1]] + n1) == sorted(j[start[i + n1]:start[i + n1 + 1]])
    s0, s1 = m.state(), m.state()
    for _ in range(5):
        s.step(s0, s1, None, None, 1 / 60)
        s0, s1 = s1, s0
    q = s0.particle_q.numpy()
    off = m.particle_q.numpy()[n1:] - m.particle_q.numpy()[:n1]
    np.testing.assert_allclose(q[n1:] - off, q[:n1], atol=1e-5)
