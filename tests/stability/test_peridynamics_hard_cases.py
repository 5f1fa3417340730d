# SPDX-License-Identifier: Apache-2.0
"""Hard cases of SolverProjectivePeridynamics (issue 4): extreme squash and scrambling with recovery, large steps
with stiff materials, 1000x stiffness contrast in contact, long rest, cloth draping over a sphere, rod twist.
Every case asserts a physical bound that a broken solver would trip."""

import numpy as np
import pytest
import warp as wp

import newton
import newton_nonlocal as nn
from newton_nonlocal.scenes import cloth_over_sphere, min_gap, sliding_stack, stiff_on_soft_stack

DX = 0.02


def _run(model, solver, steps, dt, state=None, record=None):
    s0, s1 = (state if state is not None else model.state()), model.state()
    for k in range(steps):
        solver.step(s0, s1, None, None, dt)
        s0, s1 = s1, s0
        if record is not None:
            record(k, s0)
    return s0


def _kabsch_error(x, X):
    """Largest distance between X and x after the best rigid alignment of x onto X [m], and det of the best
    affine fit (volume ratio)."""
    xc, Xc = x - x.mean(0), X - X.mean(0)
    H = xc.T @ Xc
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1, 1, d]) @ U.T
    err = np.linalg.norm(xc @ R.T - Xc, axis=1).max()
    A = np.linalg.lstsq(Xc, xc, rcond=None)[0]
    return err, abs(np.linalg.det(A))


@pytest.mark.parametrize("mode", ["crushed_flat", "inverted", "scrambled"])
def test_body_recovers_from_extreme_deformation(mode):
    """A cube crushed to 2 % of its height, turned inside out (mirrored) or with scrambled particles recovers its
    volume within 1 % and its shape within 1 % of its diagonal (thesis fig. 38)."""
    mat = nn.ElasticMaterial(youngs_modulus=2.0e4, poisson_ratio=0.3, density=1000.0, damping=0.02)
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(6 * DX, 6 * DX, 6 * DX), spacing=DX, material=mat)
    m = b.finalize("cpu")
    X = m.particle_q.numpy().astype(np.float64)
    c = X.mean(0)
    if mode == "crushed_flat":
        x = X.copy()
        x[:, 2] = c[2] + 0.02 * (X[:, 2] - c[2])
    elif mode == "inverted":
        x = X.copy()
        x[:, 2] = c[2] - (X[:, 2] - c[2])
    else:
        x = c + np.random.default_rng(1).uniform(-1.5 * DX, 1.5 * DX, X.shape)
    st = m.state()
    st.particle_q.assign(x.astype(np.float32))
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=20))
    st = _run(m, s, 240, 1 / 60, state=st)
    err, vol = _kabsch_error(st.particle_q.numpy().astype(np.float64), X)
    diag = np.linalg.norm(X.max(0) - X.min(0))
    assert s.stats()["nan"] == 0
    assert abs(vol - 1.0) < 0.01, vol
    assert err < 0.01 * diag, (err, diag)


def _energy(model, solver, st):
    v = st.particle_qd.numpy()
    mass = model.particle_mass.numpy()
    z = st.particle_q.numpy()[:, 2]
    return 0.5 * np.sum(mass * np.sum(v * v, 1)) + np.sum(mass * 9.81 * z) + solver.elastic_energy(st)


def _impact(record_energy, solver="cg"):
    mat = nn.ElasticMaterial(youngs_modulus=1.0e8, poisson_ratio=0.3, density=1000.0, damping=1.0e-3)
    b = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81))
    nn.add_elastic_box(b, lower=(0, 0, 0.05), upper=(4 * DX, 4 * DX, 0.05 + 4 * DX), spacing=DX, material=mat,
                       velocity=(0.0, 0.0, -5.0))
    b.add_ground_plane()
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(solver=solver, iterations=5))
    st = m.state()
    e0 = _energy(m, s, st)
    es, zmin = [], []
    st = _run(m, s, 45, 1 / 30, state=st,
              record=lambda k, st: (es.append(_energy(m, s, st)), zmin.append(st.particle_q.numpy()[:, 2].min())))
    return m, s, st, e0, es, zmin


def test_stiff_fast_impact_at_dt_1_30_is_stable():
    """A stiff block (E = 100 MPa) hits the ground at 5 m/s with dt = 1/30 s (it travels 2x its size per step):
    no NaN and never through the ground."""
    m, s, st, e0, es, zmin = _impact(True)
    assert s.stats()["nan"] == 0
    assert np.all(np.isfinite(st.particle_q.numpy()))
    assert min(zmin) > 0.25 * DX


@pytest.mark.parametrize("solver", [
    "cg",
    pytest.param("jacobi_chebyshev", marks=pytest.mark.xfail(strict=True, reason=(
        "measured: with 5 Jacobi-Chebyshev sweeps the 100 MPa block's contact layer is still flattened in the "
        "impact substep (elastic energy peak 18050 J vs 6.85 J initial): a sweep moves information one bond per "
        "sweep and the block's stiffness is 3e5 x its inertia term at this step; use solver='cg' (or many more "
        "iterations) for stiff impacts"))),
])
def test_stiff_fast_impact_keeps_energy_bounded(solver):
    """... and the total energy (kinetic + gravity + elastic) never exceeds its initial value: the substeps are
    shortened so that no particle moves more than a spacing per substep (Config.max_displacement). Without
    that (one substep per 1/30 s) every particle's own path crossed the ground in the impact step and the
    elastic energy peaked at ~6500x the initial total energy (measured)."""
    m, s, st, e0, es, zmin = _impact(True, solver)
    assert max(es) <= 1.01 * e0 and es[-1] < e0


def _stack(spacing=DX, **cfg):
    """A stiff block (1e8 Pa) dropped 2 mm onto a soft one (1e5 Pa) on the ground (``scenes.stiff_on_soft_stack``)."""
    return stiff_on_soft_stack(spacing, **cfg)


@pytest.mark.parametrize("in_solve", [
    True,
    pytest.param(False, marks=pytest.mark.xfail(strict=True, reason=(
        "body-body contact only after the solve (contact_in_solve=False, the only mode before 2026-12-24): the stiff "
        "block keeps bouncing on the soft one (its mean vz +-0.06-0.10 m/s between 1 and 4 s, airborne at times): "
        "the passes after the solve push the contact layers apart and the next solve's elasticity puts them back "
        "(overlap 0.5-0.8 radius sums at the first pass, measured)"))),
])
def test_stiffness_contrast_1000x_comes_to_rest(in_solve):
    """The stack comes to rest: after 4 s no particle is faster than 5 mm/s. Measured 2026-12-24 with the body-body
    contact in the solve (default): fastest particle < 1 mm/s from 1 s on, the stiff block's centre at 0.1195 m
    (the soft block's 0.8 % strain under the stiff one's weight predicts 0.1194 m)."""
    m, s, a, bb = _stack(contact_in_solve=in_solve)
    st = _run(m, s, 240, 1 / 60)
    assert np.abs(st.particle_qd.numpy()).max() < 5e-3


def test_stiffness_contrast_1000x_in_contact_and_long_rest():
    """The stack above: no NaN, the bodies do not interpenetrate, the motion stays bounded and the stack does not
    creep (measured 2026-12-24 with the contact in the solve: gap never below the radius sum, fastest particle 8e-5
    m/s, creep 0.007 mm over the last second; with the contact only after the solve, before: 0.085 m/s and 0.5 mm)."""
    m, s, a, bb = _stack()
    assert "self_contact" in s.active_effects
    gaps = []

    def rec(k, st):
        x = st.particle_q.numpy()
        d = np.linalg.norm(x[a][:, None, :] - x[bb][None, :, :], axis=2).min()
        gaps.append(d)

    st = _run(m, s, 180, 1 / 60, record=rec)
    com1 = st.particle_q.numpy().mean(0)
    st = _run(m, s, 60, 1 / 60, state=st)
    com2 = st.particle_q.numpy().mean(0)
    vmax = float(np.abs(st.particle_qd.numpy()).max())
    creep = float(np.linalg.norm(com2 - com1))
    print("min gap / DX", min(gaps) / DX, "vmax", vmax, "creep", creep)
    assert s.stats()["nan"] == 0
    assert min(gaps) > 0.9 * DX, min(gaps)  # radius sum DX (measured 1.000 DX)
    assert vmax < 0.15, vmax
    assert creep < 1e-3 * DX / 0.01, creep  # less than 0.1 mm/s of creep over the last second


@pytest.mark.parametrize("cfg", [
    {},
    {"contact_iterations": 2},
    {"contact_in_solve": False},
    pytest.param({"contact_in_solve": False, "contact_iterations": 2}, marks=pytest.mark.xfail(strict=True, reason=(
        "measured 2026-12-24: with the contact only after the solve and 2 passes per substep (the fixed count before "
        "the passes became adaptive) the stiff block, which falls g dt^2 = 0.27 spacing per 1/60 s substep at 1 cm, "
        "settles into the soft block's top layer (nearest gap 0.649 spacing, 91 of 180 frames below 0.9; the same "
        "stack at 2 cm keeps 1.000)"))),
], ids=["default", "2_passes", "after_solve", "after_solve_2_passes"])
def test_stiffness_contrast_at_finer_spacing_keeps_the_bodies_apart(cfg):
    """The stack at 1 cm (1,024 particles; found by the soak run of benchmarks/stability_soak.py): 3 s, the bodies
    never come closer than 0.9 spacing (the radius sum is 1 spacing), no NaN. Measured 2026-12-24 (180 frames):
    default (contact in the solve, adaptive passes after it): nearest gap 1.000 spacing, 1.0 pass per substep (the
    first pass finds no overlap above 1 %); the same with at most 2 passes: 1.000; contact only after the solve with
    adaptive passes: 0.991, 6.2 passes per substep on average, 26 at most."""
    dx = 0.5 * DX
    m, s, a, bb = _stack(spacing=dx, **cfg)
    gaps = []
    _run(m, s, 180, 1 / 60, record=lambda k, st: gaps.append(min_gap(st.particle_q.numpy(), a, bb, dx)))
    assert s.stats()["nan"] == 0
    assert min(gaps) > 0.9, min(gaps)


def _drape():
    """A 40 cm cloth (E = 0.1 MPa, 1 mm) dropped on a 10 cm sphere, 90 frames of 1/60 s: (solver, rest, final)."""
    m = cloth_over_sphere(0.02)
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=20, substeps=2))
    X = m.particle_q.numpy()
    return s, X, _run(m, s, 90, 1 / 60).particle_q.numpy()


def test_cloth_drapes_over_a_sphere_without_tunnelling():
    """A cloth dropped on a sphere drapes over it: no particle inside the sphere, centre on top, edges hanging."""
    s, X, x = _drape()
    assert s.stats()["nan"] == 0
    assert np.linalg.norm(x, axis=1).min() > 0.1  # outside the sphere (radius 0.01 clearance)
    assert x[:, 2].max() > 0.09 and x[:, 2].min() < 0.05  # draped: centre on top, edges hang down


@pytest.mark.xfail(strict=True, reason="the draped cloth's largest nearest-neighbour stretch is 6.95 % after 1.5 s "
                   "(its weight strains it by ~6e-3 at E = 0.1 MPa): the 20 Jacobi sweeps leave the hanging edges "
                   "stretched; measured 2026-12-24 with friction in the solve (the patch on the sphere sticks while "
                   "the edges pull), 5.12 % before it, since 2026-12-15 when the coarse translation correction let the "
                   "cloth fall at g (before that it fell at a few per cent of g and stayed below 5 %)")
def test_draped_cloth_is_not_overstretched():
    s, X, x = _drape()
    d0 = np.linalg.norm(X[:, None] - X[None], axis=2)
    nb = (d0 > 0) & (d0 < 1.01 * 0.02)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    strain = (d[nb] / d0[nb]) - 1.0
    assert strain.max() < 0.05, strain.max()


def test_rod_resists_twist():
    """A rod clamped at one end with its free half spun about its axis swings back: the twist angle of the tip
    reaches a maximum and returns (elastic torsion through the virtual rows of thesis fig. 43). A rod whose
    virtual rows were missing would keep spinning."""
    L, dx, r = 0.3, 0.01, 0.005
    mat = nn.ElasticMaterial(youngs_modulus=1e6, poisson_ratio=0.3, density=1000.0, damping=2e-3)
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    rod = nn.add_rod(b, [(0, 0, 0.5), (L, 0, 0.5)], spacing=dx, radius=r, material=mat)
    q0 = np.array(b.particle_q)
    idx = np.array(list(rod))
    nn.pin_particles(b, [i for i in idx if q0[i, 0] < 1.5 * dx])
    axis_c = np.array([0.0, 0.0, 0.5])
    w = 20.0  # rad/s about +x at the tip, linear along the rod
    vel = []
    for i in range(b.particle_count):
        p = q0[i] - axis_c
        om = np.array([w * q0[i, 0] / L, 0.0, 0.0])
        vel.append(tuple(np.cross(om, p)) if q0[i, 0] >= 1.5 * dx else (0.0, 0.0, 0.0))
    b.particle_qd = vel
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=20, substeps=4))
    m_c = len(idx) // 3
    tip_c, tip_v = idx[m_c - 1], idx[2 * m_c - 1]  # centre and first virtual particle of the last section
    angles = []

    def rec(k, st):
        x = st.particle_q.numpy()
        d = x[tip_v] - x[tip_c]
        angles.append(np.arctan2(d[2], d[1]))

    _run(m, s, 90, 1 / 60, record=rec)
    a = np.unwrap(np.array(angles))
    a = a - a[0]
    a = a if a.max() >= -a.min() else -a
    assert s.stats()["nan"] == 0
    peak = a.max()
    assert peak > 0.05  # it did twist
    assert a[np.argmax(a):].min() < 0.5 * peak  # and came back
    assert peak < np.pi  # bounded: the rod did not spin freely


@pytest.mark.xfail(strict=True, reason=(
    "measured: the card-10 beam (b = 10) with 8 substeps of a 1/60 s step, 10 Jacobi sweeps and chebyshev_rho = "
    "0.99 diverges (tip at ~100 beam lengths after 0.25 s; 4 substeps stay bounded). A fixed rho that "
    "overestimates the spectral radius of a shorter, better-conditioned substep is unstable. A safeguard (plain "
    "sweeps once a sweep moves more than twice the first sweep's distance) stopped it but also tripped on contact "
    "substeps of the cloth drape and broke that test's stretch bound, so it was not kept. Fix: estimate rho per "
    "substep (e.g. a few power iterations) instead of a constant."))
def test_chebyshev_with_an_overestimated_rho_stays_bounded():
    from newton_nonlocal.scenes import cantilever

    c = cantilever(b=10.0)
    m = c.builder.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(
        iterations=10, substeps=8, chebyshev_rho=0.99, max_displacement=0.0))
    st = _run(m, s, 15, 1 / 60)
    x = st.particle_q.numpy()
    assert np.all(np.isfinite(x)) and np.abs(x).max() < 1.0


def _box_drop(fps: float):
    from newton_nonlocal.scenes import box_on_pad as _models
    from newton_nonlocal.scenes import run_lagged as _run

    G = 9.81
    z0 = 0.04 + 0.025 + 0.005
    mp, mr = _models(z0, 500.0, box_v=(0.0, 0.0, -2.0))
    M = float(mr.body_mass.numpy()[0])
    e0 = 0.5 * M * 4.0 + M * G * (z0 - 0.065)
    pd, sp, hist = _run(mp, mr, int(0.5 * fps), fps)
    z = np.array([h[0][2] for h in hist])
    vz = np.array([h[1][2] for h in hist])
    assert np.all(np.isfinite(z)) and np.all(np.isfinite(sp.particle_q.numpy()))
    q = sp.particle_q.numpy()
    c = hist[-1][0][:3]
    inside = np.all(np.abs(q - c) < np.array([0.05, 0.05, 0.025]), axis=1)
    e_box = 0.5 * M * vz**2 + M * G * (z - 0.065)
    return z, e_box, e0, int(np.count_nonzero(inside))


def test_box_dropped_on_a_pad_neither_tunnels_nor_gains_energy():
    """Coupled hard case (issue 6): a 0.25 kg box hits the rubber pad of tests/unit/test_pd_body_coupling.py at
    2 m/s (frames of 1/240 s, lagged coupling with predicted body poses): it indents the 4 cm pad (measured 7.0 mm;
    the elastic estimate v sqrt(m / k), k = E A / t, is 6.3 mm) but never reaches its bottom layer, no particle ends
    inside the box, and the box's mechanical energy never exceeds its energy at release (measured max 0.72 of it;
    it comes to rest on the pad). Held at its start-of-step pose, the box gained 54 % energy here."""
    z, e_box, e0, inside = _box_drop(240.0)
    assert z.min() - 0.025 > 0.015, z.min()  # the box's bottom stays above the pad's bottom layer (0.005-0.015 m)
    assert inside == 0
    assert e_box.max() <= 1.01 * e0, (e_box.max(), e0)


@pytest.mark.xfail(strict=True, reason="the lagged PD-rigid coupling at frames of 1/60 s blows up in a 2 m/s impact "
                   "(measured: box energy 4,000x its energy at release, thrown 61 m); 1/120 s and 1/240 s hold")
def test_box_dropped_on_a_pad_at_60_fps_does_not_gain_energy():
    z, e_box, e0, inside = _box_drop(60.0)
    assert e_box.max() <= 1.01 * e0


def _slide(solver: str) -> tuple[float, float]:
    """A 5 x 5 x 5 cm block (E = 0.2 MPa, Coulomb friction 0.6 against the ground) resting on the ground, sliding at
    1 m/s; distance [m] travelled by its centre in 1 s (2 substeps of 1/60 s) and its largest particle speed then
    [m/s]."""
    mat = nn.ElasticMaterial(youngs_modulus=2e5, poisson_ratio=0.3, density=1000.0, friction=0.6)
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.05, 0.05, 0.05), spacing=0.01, material=mat,
                       velocity=(1.0, 0.0, 0.0))
    b.add_ground_plane()
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(solver=solver, substeps=2))
    x0 = m.particle_q.numpy()[:, 0].mean()
    st = _run(m, s, 60, 1.0 / 60.0)
    assert s.stats()["nan"] == 0
    return float(st.particle_q.numpy()[:, 0].mean() - x0), float(np.abs(st.particle_qd.numpy()).max())


@pytest.mark.parametrize("solver", ["jacobi_chebyshev", "cg"])
def test_sliding_block_stops_at_the_coulomb_distance(solver):
    """Coulomb: v^2 / (2 mu g) = 0.0849 m in 0.17 s. Friction is part of the solve, under each free body's
    measured contact load (shared by its contact particles), so the whole block feels mu times its weight;
    measured 0.0872 m (Jacobi-Chebyshev) and 0.0875 m (cg), +3 %: the load lags one substep, so the first substep
    bounds friction by each contact particle's own weight; at rest at 1 s (largest particle speed 1.4 mm/s with
    Jacobi-Chebyshev, per-particle stick decisions at rest on flat ground; 0 with cg; with Jacobi-Chebyshev the
    block rocks elastically at up to 5 cm/s for ~0.3 s after it stops).
    Before (friction bounded by each contact particle's own weight, tangentially sticky contact constraint) the
    block slid 0.130 m."""
    d, vmax = _slide(solver)
    assert abs(d / (1.0 / (2 * 0.6 * 9.81)) - 1.0) < 0.1, d
    assert vmax < 0.005, vmax  # stopped, no stick-slip dither


def _slide_stack(**cfg) -> tuple[float, float, float]:
    """The sliding stack of ``scenes.sliding_stack`` (floor friction 0.3, between the blocks 0.6), 1 s of 1/60 s
    frames (2 substeps). Returns the travel of the lower and the upper block's centres [m] and the upper block's mean
    height [m] at the end."""
    m, s, a, bb = sliding_stack(**cfg)
    x0 = m.particle_q.numpy()
    x = _run(m, s, 60, 1.0 / 60.0).particle_q.numpy()
    assert s.stats()["nan"] == 0
    return float((x[a, 0] - x0[a, 0]).mean()), float((x[bb, 0] - x0[bb, 0]).mean()), float(x[bb, 2].mean())


@pytest.mark.parametrize("cfg", [
    {},
    pytest.param({"contact_in_solve": False}, marks=pytest.mark.xfail(strict=True, reason=(
        "measured 2026-12-24: with the body-body contact only after the solve the bodies in contact were left out of "
        "the coarse translation correction, and the Jacobi sweeps pass the floor's friction through the stack one "
        "bond per sweep: the pair slid 0.92 m in 1 s"))),
    pytest.param({"solver": "cg"}, marks=pytest.mark.xfail(strict=True, reason=(
        "measured 2026-12-24: with cg x 20 the floor stops the lower block after 0.155 m, but the upper one slides "
        "off it (0.281 m): the friction between bodies in the solve is bounded by the contact penalty's normal force "
        "at the iterate, which carries only part of the load (the passes after the solve carry the rest); the same "
        "with the contact only after the solve (0.113 / 0.213 m). Per-contact normal forces are the fix (not built)"))),
], ids=["default", "after_solve", "cg"])
def test_sliding_stack_stops_together_at_the_coulomb_distance(cfg):
    """Coulomb: the floor carries both blocks, so the pair stops after v^2 / (2 mu g) = 0.170 m (mu = 0.3); the upper
    block needs 0.3 g of the 0.6 g its friction on the lower one allows, so it rides along. Measured 2026-12-24
    (default): 0.150 m (-12 %) and 0.1505 m, the upper block still on top."""
    da, db, zb = _slide_stack(**cfg)
    assert abs(da / (1.0 / (2 * 0.3 * 9.81)) - 1.0) < 0.15, da
    assert abs(db - da) < 0.01, (da, db)  # rides along
    assert zb > 0.07, zb  # still on top (its centre starts at 0.075 m)


def _incline(theta_deg: float, mu: float, solver: str, T: float = 0.5):
    """The 5 cm block of :func:`_slide` (friction ``mu``) released at rest on a static box tilted by ``theta_deg``
    about y (a tilted contact normal: every axis of the contact terms couples). Returns the centre's travel down
    the slope [m], its mean downhill speed [m/s] and the largest particle speed relative to the mean [m/s] after
    ``T`` s of 1/60 s steps (2 substeps)."""
    th = np.radians(theta_deg)
    n, t, yv = np.array([np.sin(th), 0, np.cos(th)]), np.array([np.cos(th), 0, -np.sin(th)]), np.array([0, 1.0, 0])
    ax = (np.arange(5) + 0.5) * 0.01
    U, V, W = np.meshgrid(ax - 0.025, ax - 0.025, ax, indexing="ij")
    pos = U.reshape(-1, 1) * t + V.reshape(-1, 1) * yv + W.reshape(-1, 1) * n
    b = newton.ModelBuilder()
    nn.add_elastic_particles(b, pos, spacing=0.01, material=nn.ElasticMaterial(
        youngs_modulus=2e5, poisson_ratio=0.3, density=1000.0, friction=mu))
    b.add_shape_box(body=-1, xform=wp.transform(wp.vec3(*(-0.05 * n)), wp.quat_from_axis_angle(wp.vec3(0, 1, 0), float(th))),
                    hx=1.0, hy=1.0, hz=0.05)
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(solver=solver, substeps=2))
    x0 = m.particle_q.numpy().mean(0)
    st = _run(m, s, int(round(T * 60)), 1.0 / 60.0)
    assert s.stats()["nan"] == 0
    x, v = st.particle_q.numpy(), st.particle_qd.numpy()
    return float((x.mean(0) - x0) @ t), float(v.mean(0) @ t), float(np.abs(v - v.mean(0)).max())


@pytest.mark.parametrize("solver", ["jacobi_chebyshev", "cg"])
@pytest.mark.parametrize("theta, mu", [(20.0, 0.0), (30.0, 0.2)])
def test_block_slides_down_an_incline_at_coulombs_acceleration(theta, mu, solver):
    """Released on a slope steeper than its friction angle the block accelerates at g (sin theta - mu cos theta):
    0.419 m and 1.678 m/s after 0.5 s at 20 degrees without friction, 0.401 m and 1.603 m/s at 30 degrees with mu =
    0.2. Measured (2026-12-24, both solvers): 0.426 m / 1.678 m/s and 0.413 m / 1.614 m/s (the travel is +1.7 % from
    the explicit position update over 60 substeps, +3 % with friction, whose first substep has only each contact
    particle's own weight as normal force), rigid (no particle off the mean by 1 mm/s). Before friction moved into the solve, the frictionless block slid 0.023 m: the
    contact constraint held particles tangentially too, a hidden friction."""
    d, v, dv = _incline(theta, mu, solver)
    th = np.radians(theta)
    a = 9.81 * (np.sin(th) - mu * np.cos(th))
    assert abs(d / (0.5 * a * 0.25) - 1.0) < 0.05, d
    assert abs(v / (a * 0.5) - 1.0) < 0.02, v
    assert dv < 0.005, dv


@pytest.mark.parametrize("solver", ["jacobi_chebyshev", "cg"])
def test_block_rests_on_an_incline_within_its_friction_cone(solver):
    """tan 20 deg = 0.36 < mu = 0.6: the block stays put. Measured (2026-12-24): 0.2 mm of creep in the first
    substep (a body's contact load is measured one substep late; its first substep in contact bounds friction by each
    contact particle's own weight), then at rest, with both solvers. Sticking particles keep sticking while the
    body's load is inside the cone: decided per particle from the penalty force of the truncated Jacobi-Chebyshev
    iteration, the block crept 0.037 m and tipped onto its front edge."""
    d, v, dv = _incline(20.0, 0.6, solver)
    assert abs(d) < 0.002, d
    assert abs(v) < 0.002 and dv < 0.002, (v, dv)
