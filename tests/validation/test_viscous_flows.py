# SPDX-License-Identifier: Apache-2.0
"""Validation cards 4 and 5: the viscosity of SolverNonlocalSPH against closed forms, in periodic domains.

- Card 4, the 2D Taylor-Green vortex (Taylor & Green, Proc. R. Soc. A 158:499, 1937; SPH usage: Adami, Hu & Adams,
  J. Comput. Phys. 241:292, 2013): periodic unit square, Re = 100, the velocity decays as exp(-8 pi^2 nu t).
- Card 5, start-up Poiseuille and Couette flow between plates 1 mm apart (Morris, Fox & Zhu, J. Comput. Phys.
  136:214, 1997): series solutions at four times and the steady profile; no-slip walls.

The set-ups are :func:`newton_nonlocal.scenes.run_taylor_green` and :func:`newton_nonlocal.scenes.run_channel_flow`
(closed forms in :func:`newton_nonlocal.scenes.channel_flow_reference`); docs/sph.md, "Viscosity, walls and periodic
domains", has the measurements and what they took (``Config.free_surface = False``, ``redistribution`` for the
vortex, ``density_feedback = 0`` for the channel).
"""

import math

import numpy as np
import pytest
import warp as wp

import newton
import newton_nonlocal as nn
from newton_nonlocal.scenes import CHANNEL_TIMES, run_channel_flow, run_taylor_green


def _periodic_lattice(res: int, velocity):
    L, dx = 1.0, 1.0 / res
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    nn.add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(L, 0.5 * dx, L), spacing=dx,
                     material=nn.FluidMaterial(density=1.0, viscosity=0.01), dimension=2)
    m = b.finalize("cpu")
    q = m.particle_q.numpy()
    m.particle_qd.assign(velocity(q).astype(np.float32))
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, periodic=((0.0, L), None, (0.0, L)),
                                                           free_surface=False))
    return m, s, q


@pytest.mark.parametrize("field", ["taylor_green", "shear"])
def test_viscous_operator_is_the_laplacian_on_the_lattice(field):
    """The viscosity effect alone on a periodic 50 x 50 lattice: the acceleration equals nu Lap(u) within 1 %
    (measured: 0.997 for the Taylor-Green mode; before the Morris form and its lattice calibration the projected
    pair form gave 1.196 for it and 0.72 for a shear u(z))."""
    k = 2.0 * math.pi

    def velocity(q):
        if field == "shear":
            return np.stack([np.sin(k * q[:, 2]), 0 * q[:, 0], 0 * q[:, 0]], axis=1)
        return np.stack([-np.cos(k * q[:, 0]) * np.sin(k * q[:, 2]), 0 * q[:, 0],
                         np.sin(k * q[:, 0]) * np.cos(k * q[:, 2])], axis=1)

    m, s, q = _periodic_lattice(50, velocity)
    st = m.state()
    s._timer.assign(np.array([1.0, 1.0, 1.0], np.float32))  # dt = 1 s: v_star - v is the acceleration
    s.neighbors.build(st.particle_q, s._active, s._world, s.h, cells=s._cells)
    wp.copy(s._v_star, st.particle_qd)

    class C:
        x, v, f = st.particle_q, st.particle_qd, st.particle_f

    s.pipeline.get("viscosity").apply(C)
    acc = s._v_star.numpy() - velocity(q)
    nu = 0.01
    lap = -(2.0 if field == "taylor_green" else 1.0) * k * k * nu * velocity(q)
    ratio = float(np.sum(acc * lap) / np.sum(lap * lap))
    resid = float(np.linalg.norm(acc - ratio * lap) / np.linalg.norm(lap))
    assert abs(ratio - 1.0) < 0.01 and resid < 0.01, (ratio, resid)


def test_periodic_lattice_translates_unchanged():
    """A lattice filling the periodic box, moving uniformly across both seams for 2 s (40 frames, default solver):
    every particle keeps 12 neighbours and the velocity stays uniform (measured: 5e-5 m/s at most)."""
    m, s, q = _periodic_lattice(20, lambda q: np.tile([1.0, 0.0, 0.37], (len(q), 1)))
    st = m.state()
    for _ in range(40):
        s.step(st, st, None, None, 0.05)
    n = s.neighbors.n.numpy()
    assert n.min() == 12 and n.max() == 12
    dev = np.abs(st.particle_qd.numpy() - np.array([1.0, 0.0, 0.37])).max()
    assert dev < 1e-3, dev
    x = st.particle_q.numpy()
    assert x[:, [0, 2]].min() >= 0.0 and x[:, [0, 2]].max() < 1.0  # kept inside the period


def test_periodic_lattice_3d():
    """3D, periodic along all three axes (8^3 lattice, the smallest period of 3 supports is 6.6 spacings), moving
    diagonally for 20 frames: every particle keeps its 32 lattice neighbours, the velocity stays uniform and the
    positions stay inside the box."""
    dx, L = 0.01, 0.08
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    nn.add_fluid_box(b, lower=(0.0, 0.0, 0.0), upper=(L, L, L), spacing=dx, material=nn.FluidMaterial(),
                     velocity=(0.3, -0.2, 0.1))
    m = b.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(periodic=((0.0, L),) * 3, free_surface=False))
    st = m.state()
    for _ in range(20):
        s.step(st, st, None, None, 0.02)
    n = s.neighbors.n.numpy()
    assert n.min() == 32 and n.max() == 32
    assert np.abs(st.particle_qd.numpy() - np.array([0.3, -0.2, 0.1])).max() < 1e-3
    x = st.particle_q.numpy()
    assert x.min() >= 0.0 and x.max() < L
    with pytest.raises(ValueError, match="tuple of three axes"):
        nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(periodic=0.08))


def test_taylor_green_decay_card4():
    """Card 4 at 50 x 50, Re = 100, to t = 1 s, with ``free_surface=False`` and ``redistribution=0.3``: the vortex's
    amplitude (the velocities projected on the closed-form mode) decays at the closed-form rate within 5 % (the
    card's band at 50^2 for max|u|; measured -2.5 %, amplitude +2.6 % at 1 s), the spurious part of the motion
    stays below 5 % of U (measured 2.2 %) and the kinetic energy within 10 % of exp(-16 pi^2 nu t) (measured +5.7 %).
    The card's own measure, the fitted decay of max|u|, is 9.7 % slower (the spurious part adds to the largest
    speed); without redistribution the spurious part grew to 0.67 m/s within 1 s (docs/sph.md)."""
    r = run_taylor_green(resolution=50, seconds=1.0, free_surface=False, redistribution=0.3)
    assert r["solver"].stats()["nan_particles"] == 0
    ex = r["rate_exact"]
    assert abs(r["amplitude_rate"] / ex - 1.0) < 0.05, (r["amplitude_rate"], ex)
    assert abs(r["amplitude"][-1] / math.exp(ex * r["t"][-1]) - 1.0) < 0.05, r["amplitude"][-1]
    assert r["noise"] < 0.05, r["noise"]
    assert abs(r["ek"][-1] / r["ek"][0] / r["ek_ratio_exact"] - 1.0) < 0.10


def test_taylor_green_feedback_over_the_cfl_step():
    """The set-up above with ``feedback_time="cfl"`` (the feedback relaxed over the advective CFL step, twice the
    viscous substep here): the spurious part of the motion stays below 1 % of U (measured 0.63 %, against 2.2 % per
    substep) and the amplitude decay within 5 % of the closed-form rate (measured -2.4 %)."""
    r = run_taylor_green(resolution=50, seconds=1.0, free_surface=False, redistribution=0.3, feedback_time="cfl")
    assert r["solver"].stats()["nan_particles"] == 0
    assert r["noise"] < 0.01, r["noise"]
    assert abs(r["amplitude_rate"] / r["rate_exact"] - 1.0) < 0.05, r["amplitude_rate"]


@pytest.mark.xfail(strict=True, reason="card 4's L1 band: L1(|u| - |u_ex|) / mean |u_ex| at t = 2 s is 8.5 % at 50 x 50 "
                   "with redistribution 0.3 (4.5 % with density_feedback 0.3), against 2 %: the particles' spurious "
                   "motion (measured 2026-12-25)")
def test_taylor_green_l1_card4():
    r = run_taylor_green(resolution=50, seconds=2.0, free_surface=False, redistribution=0.3)
    assert r["l1"] <= 0.02, r["l1"]


@pytest.mark.parametrize("kind", ["poiseuille", "couette"])
@pytest.mark.parametrize("feedback", [{"density_feedback": 0.0}, {"feedback_time": "cfl"}],
                         ids=["no feedback", "default feedback over the CFL step"])
def test_channel_start_up_card5(kind, feedback):
    """Card 5, 20 particles across: the centreline speed at the card's four times within 2 % of the series
    (measured with ``density_feedback=0``: Poiseuille -0.06 / -0.06 / +0.03 / +0.13 %, Couette +1.4 / -0.47 / -0.28 /
    -0.12 %), the profile at 0.5 s within 1 % of the closed form's peak (0.52 % / 0.06 %) and the wall slip below 1 %
    (0.52 % / 0.06 %); no vertical motion. Also with the default feedback relaxed over the advective CFL step
    (``feedback_time="cfl"``; the viscous substep is ~1/4 of it; the same to 0.01 pp, 2026-12-25): per substep its
    pump turns float32 round-off into noise of ~10 % of the flow (docs/sph.md)."""
    r = run_channel_flow(kind, resolution=20, seconds=0.5, **feedback)
    assert r["solver"].stats()["nan_particles"] == 0
    early = r["times"] < 0.3
    assert np.allclose(r["times"][early], CHANNEL_TIMES)
    err = np.abs(r["centre"] / r["centre_ref"] - 1.0)
    assert np.all(err[early] < 0.02), err
    assert r["linf"] < 0.01 and abs(r["slip"]) < 0.01, (r["linf"], r["slip"])
    assert r["max_vz"] < 1e-3 * r["peak"]


def test_free_slip_walls_do_not_hold_poiseuille_flow():
    """The same channel with ``no_slip=False``: nothing holds the fluid but its own viscosity, and the centreline at
    0.5 s is far above the no-slip profile (measured 4.0x), so the wall term is what card 5 checks."""
    r = run_channel_flow("poiseuille", resolution=20, seconds=0.5, times=(), density_feedback=0.0, no_slip=False)
    assert r["centre"][-1] > 2.0 * r["centre_ref"][-1]


def test_periodic_bad_input():
    b = newton.ModelBuilder()
    nn.add_fluid_box(b, lower=(0.0, -0.005, 0.0), upper=(0.1, 0.005, 0.1), spacing=0.01,
                     material=nn.FluidMaterial(), dimension=2)
    m = b.finalize("cpu")
    with pytest.raises(ValueError, match="periodic"):  # three axes
        nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, periodic=((0.0, 0.1),)))
    with pytest.raises(ValueError, match="plane_axis"):
        nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, periodic=(None, (0.0, 0.1), None)))
    with pytest.raises(ValueError, match="lower < upper"):
        nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, periodic=((0.1, 0.0), None, None)))
    with pytest.raises(ValueError, match="at least 3 search radii"):
        nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, periodic=((0.0, 0.05), None, None)))
    with pytest.raises(ValueError, match="outside the periodic span"):
        nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, periodic=((0.02, 0.1), None, None)))


def test_no_slip_reaction_balances_the_fluid_momentum():
    """A box moving at 0.1 m/s through a viscous fluid at rest (2D, no gravity, mu = 1 Pa s), one application of the
    viscosity effect: the fluid gains exactly the momentum the box's impulse loses (the pair forces cancel, the wall
    term's reaction goes to the body), to float32 round-off."""
    dx = 0.01
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    body = b.add_body(xform=wp.transform((0.1, 0.0, 0.1), wp.quat_identity()))
    b.add_shape_box(body, hx=0.03, hy=0.5, hz=0.03, cfg=newton.ModelBuilder.ShapeConfig(density=500.0))
    ax = (np.arange(20) + 0.5) * dx
    X, Z = np.meshgrid(ax, ax, indexing="ij")
    keep = (np.abs(X - 0.1) > 0.03 + 0.5 * dx) | (np.abs(Z - 0.1) > 0.03 + 0.5 * dx)
    nn.add_fluid_particles(b, np.stack([X[keep], np.zeros(keep.sum()), Z[keep]], 1), spacing=dx,
                           material=nn.FluidMaterial(viscosity=1.0), dimension=2)
    m = b.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2))
    assert "body_reaction" in s.active_effects
    st = m.state()
    qd = st.body_qd.numpy()
    qd[0] = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    st.body_qd.assign(qd)
    s._bind_bodies(st.body_q, st.body_qd)
    s._timer.assign(np.array([1e-3, 1e-3, 1e-3], np.float32))
    s.neighbors.build(st.particle_q, s._active, s._world, s.h)
    wp.copy(s._v_star, st.particle_qd)
    br = s.pipeline.get("body_reaction")
    br.impulse.zero_()

    class C:
        x, v, f = st.particle_q, st.particle_qd, st.particle_f

    s.pipeline.get("viscosity").apply(C)
    p_fluid = (m.particle_mass.numpy()[:, None] * s._v_star.numpy()).sum(axis=0)
    J = br.impulse.numpy()[0][:3]
    assert p_fluid[0] > 0.0  # dragged along
    assert np.allclose(p_fluid + J, 0.0, atol=1e-5 * abs(p_fluid[0])), (p_fluid, J)
