# SPDX-License-Identifier: Apache-2.0
"""Built-in scenes used by the examples, tests and benchmarks (one place, so all three agree)."""

from __future__ import annotations

import csv
import math
import time
import warnings
from importlib import resources

import numpy as np
import warp as wp

import newton

from .authoring import (add_cloth_grid, add_elastic_box, add_fluid_box, add_fluid_particles, add_fluid_sphere,
                        pin_particles)
from .materials import ElasticMaterial, FluidMaterial, GranularMaterial, PlasticMaterial, ViscoelasticMaterial
from .solvers.sph.solver_nonlocal_sph import SolverNonlocalSPH

__all__ = [
    "closed_box_2d",
    "rest_jacobian_eigenvalues",
    "Cantilever",
    "Drop",
    "cantilever",
    "drop",
    "oscillation_period",
    "run_drop",
    "dam_break_2d",
    "dam_break_3d",
    "water_on_cloth",
    "tank_walls",
    "fluid_around_box",
    "submerged_block",
    "elastica_reference",
    "front_position",
    "hydrostatic_tank_2d",
    "inverted_tube_2d",
    "fluid_pair_2d",
    "interface_profile",
    "run_fick",
    "held_shear",
    "viscoelastic_slump",
    "run_wave_pulse",
    "run_wave_pool",
    "wave_pool_2d",
    "sand_bed_with_plate",
    "lagged_rigid_step",
    "box_on_pad",
    "run_lagged",
    "stiff_on_soft_stack",
    "min_gap",
    "cloth_over_sphere",
    "sand_in_box",
    "load_reference_csv",
]

WATER_INVISCID = FluidMaterial(density=1000.0, viscosity=1.0e-3, name="water")


def _wall(builder, center, half, label):
    builder.add_shape_box(-1, xform=wp.transform(center, wp.quat_identity()), hx=half[0], hy=half[1], hz=half[2],
                          label=label)


def dam_break_2d(*, L: float = 0.146, spacing: float | None = None, resolution: int = 25, material=WATER_INVISCID):
    """Koshizuka & Oka (1996) 2D dam break (validation card 1a): column L x 2L at the left wall of a 4L tank.

    Returns ``(builder, info)``; the simulation plane is x-z (``plane_axis=1``), gravity -z.
    """
    dx = spacing or L / resolution
    b = newton.ModelBuilder()
    add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(L, 0.5 * dx, 2.0 * L), spacing=dx, material=material,
                  dimension=2)
    b.add_ground_plane()
    t = 0.05
    _wall(b, (-t, 0.0, 2.0 * L), (t, 0.5, 2.0 * L), "left_wall")
    _wall(b, (4.0 * L + t, 0.0, 2.0 * L), (t, 0.5, 2.0 * L), "right_wall")
    return b, {"L": L, "H": 2.0 * L, "spacing": dx, "tank": 4.0 * L}


def hydrostatic_tank_2d(*, W: float = 1.0, H: float = 0.5, resolution: int = 40, material=WATER_INVISCID):
    """Validation card 2: tank width W, water depth H at rest, spacing H / resolution (2D, x-z plane)."""
    dx = H / resolution
    b = newton.ModelBuilder()
    add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(W, 0.5 * dx, H), spacing=dx, material=material, dimension=2)
    b.add_ground_plane()
    t = 0.05
    _wall(b, (-t, 0.0, H), (t, 0.5, H), "left_wall")
    _wall(b, (W + t, 0.0, H), (t, 0.5, H), "right_wall")
    return b, {"W": W, "H": H, "spacing": dx}


def closed_box_2d(*, W: float = 0.4, H: float = 0.2, resolution: int = 10, periodic_x: bool = False,
                  material=WATER_INVISCID):
    """A 2D box W x H full of fluid at rest (spacing H / resolution, x-z plane): floor, lid and, unless
    ``periodic_x``, two side walls; no air (run it with ``Config.free_surface=False``, and with
    ``Config.periodic=((0, W), None, None)`` when ``periodic_x``). Card 2's tank without its free surface: the bulk
    and the walls alone (docs/sph.md, "Tank at rest"). Returns ``(builder, info)``."""
    dx = H / resolution
    b = newton.ModelBuilder()
    add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(W, 0.5 * dx, H), spacing=dx, material=material, dimension=2)
    b.add_ground_plane()
    t = 0.05
    if not periodic_x:
        _wall(b, (-t, 0.0, H), (t, 0.5, H), "left_wall")
        _wall(b, (W + t, 0.0, H), (t, 0.5, H), "right_wall")
    _wall(b, (0.5 * W, 0.0, H + t), (0.5 * W + 2.0 * t, 0.5, t), "lid")
    return b, {"W": W, "H": H, "spacing": dx}


def rest_jacobian_eigenvalues(*, gravity_potential: bool, dt: float = 0.005, resolution: int = 10,
                              position_step: float = 1.0e-2, velocity_step: float = 0.1) -> np.ndarray:
    """Eigenvalues of the linearised substep at rest: the finite-difference Jacobian of one substep of
    :class:`SolverNonlocalSPH` with respect to the in-plane positions and velocities, on a closed slab periodic in x
    (``closed_box_2d(W=H, periodic_x=True)``, resolution x resolution particles, floor and lid, no air), with exact
    solves, no warm start and no density feedback so that the substep is a function of the state alone. |lambda| > 1
    is a mode that grows at ``ln |lambda| / dt`` per second. Central differences of ``position_step`` spacings and
    ``velocity_step`` g dt (float32 needs steps this large for a clean difference; 1e-4 gave noise of ~3e-3 in
    lambda). Cost: 8 resolution^2 substeps (10: ~5 s on the CPU)."""
    H = 0.02 * resolution
    b, info = closed_box_2d(W=H, H=H, resolution=resolution, periodic_x=True)
    m = b.finalize("cpu")
    cfg = SolverNonlocalSPH.Config(dimension=2, free_surface=False, periodic=((0.0, H), None, None),
                                   density_feedback=0.0, warm_start=False, relative_tolerance=0.0,
                                   density_tolerance=1e-9, max_pressure_iterations=2000, max_substeps=1, cfl=1.0,
                                   cavitation_threshold=None, gravity_potential=gravity_potential)
    solver = SolverNonlocalSPH(m, cfg)
    s0, s1 = m.state(), m.state()
    q0 = m.particle_q.numpy().copy()
    n, dx, g = len(q0), info["spacing"], 9.81

    def step(y):
        q = q0.copy()
        q[:, 0], q[:, 2] = y[:n], y[n : 2 * n]
        v = np.zeros((n, 3), np.float32)
        v[:, 0], v[:, 2] = y[2 * n : 3 * n], y[3 * n :]
        s0.particle_q.assign(q.astype(np.float32))
        s0.particle_qd.assign(v)
        solver.step(s0, s1, None, None, dt)
        q1, v1 = s1.particle_q.numpy(), s1.particle_qd.numpy()
        return np.concatenate([q1[:, 0] - y[:n], q1[:, 2] - y[n : 2 * n], v1[:, 0], v1[:, 2]]).astype(np.float64)

    y0 = np.concatenate([q0[:, 0], q0[:, 2], np.zeros(2 * n)]).astype(np.float64)
    J = np.zeros((4 * n, 4 * n))
    for k in range(4 * n):
        e = position_step * dx if k < 2 * n else velocity_step * g * dt
        yp, ym = y0.copy(), y0.copy()
        yp[k] += e
        ym[k] -= e
        J[:, k] = (step(yp) - step(ym)) / (2.0 * e)
    J[: 2 * n, : 2 * n] += np.eye(2 * n)  # step() returns the displacement
    return np.linalg.eigvals(J)


def inverted_tube_2d(*, W: float = 0.04, H: float = 0.1, resolution: int = 20, top: float = 0.3,
                     material=WATER_INVISCID):
    """A 2D tube of width W sealed at the top (z = ``top``) and open at the bottom, full of water to depth H
    (spacing W / resolution): the air's pressure holds the column while ``rho g H`` is below it (a drinking straw
    closed by a finger; Torricelli). Returns ``(builder, info)``."""
    dx = W / resolution
    b = newton.ModelBuilder()
    add_fluid_box(b, lower=(0.0, -0.5 * dx, top - H), upper=(W, 0.5 * dx, top), spacing=dx, material=material,
                  dimension=2)
    t = 0.05
    _wall(b, (-t, 0.0, top), (t, 0.5, H + 0.1), "left_wall")
    _wall(b, (W + t, 0.0, top), (t, 0.5, H + 0.1), "right_wall")
    _wall(b, (0.5 * W, 0.0, top + t), (0.5 * W + 2.0 * t, 0.5, t), "cap")
    return b, {"W": W, "H": H, "spacing": dx, "top": top}


def fluid_pair_2d(first: FluidMaterial, second: FluidMaterial, *, W: float = 0.2, H: float = 0.2, resolution: int = 20,
                  split: str = "z", tank: bool = True, gravity: float = 9.81):
    """Two fluids side by side in a 2D box W x H (x-z plane), spacing H / resolution: ``first`` fills the lower
    (``split="z"``) or left (``split="x"``) half, ``second`` the other. ``tank``: a floor and two side walls (open
    top); otherwise the fluid floats free. Used by the multi-fluid tests and example (docs/sph.md, "Several
    fluids"). Returns ``(builder, info)``; ``info["interface"]`` is the initial interface coordinate [m]."""
    if split not in ("x", "z"):
        raise ValueError(f"fluid_pair_2d: split must be 'x' or 'z', got {split!r}")
    dx = H / resolution
    b = newton.ModelBuilder(gravity=(0.0, 0.0, -gravity))
    a = 0 if split == "x" else 2
    mid = 0.5 * (W if a == 0 else H)
    hi1 = [W, 0.5 * dx, H]
    hi1[a] = mid
    lo2 = [0.0, -0.5 * dx, 0.0]
    lo2[a] = mid
    add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=tuple(hi1), spacing=dx, material=first, dimension=2)
    add_fluid_box(b, lower=tuple(lo2), upper=(W, 0.5 * dx, H), spacing=dx, material=second, dimension=2)
    if tank:
        b.add_ground_plane()
        t = 0.05
        _wall(b, (-t, 0.0, H), (t, 0.5, H), "left_wall")
        _wall(b, (W + t, 0.0, H), (t, 0.5, H), "right_wall")
    return b, {"W": W, "H": H, "spacing": dx, "interface": mid, "axis": a}


def interface_profile(q: np.ndarray, lower: np.ndarray, spacing: float) -> tuple[float, float, float]:
    """Layering of two fluids in a 2D x-z tank from positions ``q`` and the mask ``lower`` of the particles that
    belong below: ``(misplaced, mean, std)``, the fraction of particles on the wrong side of the level that splits
    the particle count as the layers would, and the mean and standard deviation [m] over the columns of the
    highest ``lower`` particle."""
    z = q[:, 2]
    level = np.sort(z)[int(np.count_nonzero(lower)) - 1] if np.any(lower) else 0.0
    misplaced = float(np.mean((lower & (z > level + 0.5 * spacing)) | (~lower & (z < level - 0.5 * spacing))))
    col = np.round(q[:, 0] / spacing).astype(np.int64)
    tops = [z[(col == c) & lower].max() for c in np.unique(col) if np.any((col == c) & lower)]
    return misplaced, float(np.mean(tops)), float(np.std(tops))


def run_fick(*, resolution: int = 20, diffusivity: float = 1.0e-4, seconds: float = 2.0, frame_dt: float = 0.05,
             device="cpu") -> dict:
    """Fick's law from a sharp interface: two miscible fluids (equal density, no gravity) side by side in a free
    0.2 x 0.1 m 2D slab, ``resolution`` spacings across 0.2 m. Returns the RMS error of the first fluid's volume
    fraction against the closed form ``erfc((x - x0) / (2 sqrt(D t))) / 2`` (Crank 1975, eq. 2.14) after
    ``seconds``, the wall time, the particle count, and the solver, state and fractions (start and end)."""
    a = FluidMaterial(1000.0, 1.0e-3, diffusivity=diffusivity, name="dye")
    b = FluidMaterial(1000.0, 1.0e-3, diffusivity=diffusivity, name="water")
    bld, info = fluid_pair_2d(a, b, W=0.2, H=0.1, resolution=max(resolution // 2, 1), split="x", tank=False,
                              gravity=0.0)
    m = bld.finalize(device)
    s = SolverNonlocalSPH(m, SolverNonlocalSPH.Config(dimension=2))
    st = m.state()
    phi0 = s.volume_fractions().numpy().copy()
    s.step(st, st, None, None, frame_dt)  # compiles; part of the run
    wp.synchronize()
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / frame_dt)) - 1):
        s.step(st, st, None, None, frame_dt)
    wp.synchronize()
    wall = time.perf_counter() - t0
    phi = s.volume_fractions().numpy()
    x = st.particle_q.numpy()[:, 0]
    ref = np.array([0.5 * math.erfc((xi - info["interface"]) / (2.0 * math.sqrt(diffusivity * seconds))) for xi in x])
    return {"rms_error": float(np.sqrt(np.mean((phi[:, 0] - ref) ** 2))), "wall_s": wall,
            "wall_s_per_sim_s": wall / (seconds - frame_dt), "particles": m.particle_count,
            "substeps_per_frame": s.stats()["substeps"], "solver": s, "state": st, "phi0": phi0, "phi": phi}


def run_taylor_green(*, resolution: int = 50, reynolds: float = 100.0, seconds: float = 1.0,
                     frame_dt: float | None = None, device="cpu", **config) -> dict:
    """Validation card 4: the 2D Taylor-Green vortex (Taylor & Green 1937) in the periodic unit square (x-z plane,
    ``Config.periodic`` on both axes), rho = 1 kg/m^3, U = 1 m/s, nu = 1 / ``reynolds``, no gravity, particles on a
    ``resolution`` x ``resolution`` lattice, the closed-form velocity at t = 0 and no initial pressure (the solver
    finds it). The closed form decays as ``exp(b t)``, ``b = -8 pi^2 nu``. Returns per frame the time, the
    largest speed and the kinetic energy (arrays), the decay rate of the largest speed fitted over ``t >= 0.2 s``
    (``rate``, [1/s]; card 4's measure), that of the vortex's amplitude (the least-squares projection of the
    velocities on the closed-form mode, ``amplitude_rate``; spurious motion does not enter it), the RMS speed of what
    is not the mode at the end (``noise``, [m/s]), the L1 error of the speed against the closed form at the end relative to its mean
    (``l1``), its closed-form values, wall time and substeps. ``config``: :class:`SolverNonlocalSPH.Config`
    fields. Frames of ``frame_dt`` [s] (default: 0.05 s, or 40 viscous substep limits 0.1 dx^2 / nu if shorter, so
    that the substep cap is not reached)."""
    L, U = 1.0, 1.0
    nu = U * L / reynolds
    dx = L / resolution
    if frame_dt is None:
        frame_dt = min(0.05, 40.0 * 0.1 * dx * dx / nu)
    fluid = FluidMaterial(density=1.0, viscosity=nu, name="tg")
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(L, 0.5 * dx, L), spacing=dx, material=fluid, dimension=2)
    m = b.finalize(device)
    q = m.particle_q.numpy()
    k = 2.0 * math.pi / L

    def exact(q, t):
        e = math.exp(-8.0 * math.pi**2 * nu * t / L**2)
        u = -U * e * np.cos(k * q[:, 0]) * np.sin(k * q[:, 2])
        w = U * e * np.sin(k * q[:, 0]) * np.cos(k * q[:, 2])
        return np.stack([u, np.zeros_like(u), w], axis=1)

    m.particle_qd.assign(exact(q, 0.0).astype(np.float32))
    cfg = SolverNonlocalSPH.Config(dimension=2, periodic=((0.0, L), None, (0.0, L)), **config)
    s = SolverNonlocalSPH(m, cfg)
    st = m.state()
    mass = m.particle_mass.numpy()
    def measure(v, q):
        mode = exact(q, 0.0)  # the vortex's shape at the particles' positions
        return (float(np.max(np.linalg.norm(v, axis=1))), float(0.5 * np.sum(mass * np.sum(v**2, axis=1))),
                float(np.sum(v * mode) / np.sum(mode * mode)))

    t, rows, subs = [0.0], [measure(st.particle_qd.numpy(), q)], 0
    frames = int(round(seconds / frame_dt))
    wall = 0.0
    for f in range(frames):
        t0 = time.perf_counter()
        s.step(st, st, None, None, frame_dt)
        v = st.particle_qd.numpy()
        wall += time.perf_counter() - t0
        subs += s.stats()["substeps"]
        t.append((f + 1) * frame_dt)
        rows.append(measure(v, st.particle_q.numpy()))
    t = np.array(t)
    vmax, ek, amp = (np.array(c) for c in zip(*rows))
    sel = t >= min(0.2, 0.5 * seconds)
    rate = float(np.polyfit(t[sel], np.log(vmax[sel]), 1)[0])
    amp_rate = float(np.polyfit(t[sel], np.log(np.maximum(amp[sel], 1e-30)), 1)[0])
    q1 = st.particle_q.numpy()
    sp, sp_ex = np.linalg.norm(st.particle_qd.numpy(), axis=1), np.linalg.norm(exact(q1, t[-1]), axis=1)
    return {"t": t, "vmax": vmax, "ek": ek, "amplitude": amp, "rate": rate, "amplitude_rate": amp_rate,
            "noise": float(np.sqrt(max(2.0 * ek[-1] / np.sum(mass) - amp[-1] ** 2 * 0.5, 0.0))),
            "rate_exact": -8.0 * math.pi**2 * nu / L**2,
            "l1": float(np.mean(np.abs(sp - sp_ex)) / np.mean(sp_ex)),
            "ek_ratio_exact": float(math.exp(-16.0 * math.pi**2 * nu * t[-1] / L**2)),
            "wall_s": wall, "wall_s_per_sim_s": wall / seconds, "particles": m.particle_count,
            "substeps": subs, "solver": s, "state": st}


CHANNEL_TIMES = (0.0225, 0.045, 0.1125, 0.225)
"""Card 5's sample times [s] of the start-up flows (Morris, Fox & Zhu 1997)."""


def channel_flow_reference(kind: str, y: np.ndarray, t: float, *, L: float = 1.0e-3, nu: float = 1.0e-6,
                           F: float = 1.0e-4, V0: float = 1.25e-5, terms: int = 200) -> np.ndarray:
    """Card 5's series solutions [m/s] at heights ``y`` [m] between plates at 0 and ``L`` and time ``t`` [s]
    (``t = inf``: steady): Poiseuille start-up under the body force ``F`` [m/s^2], or Couette start-up with the top
    plate at ``V0`` [m/s] (Morris, Fox & Zhu 1997, eq. 21-22)."""
    y = np.asarray(y, dtype=np.float64)
    if kind == "poiseuille":
        u = F / (2.0 * nu) * y * (L - y)
        if math.isfinite(t):
            for n in range(terms):
                m = 2 * n + 1
                u -= (4.0 * F * L**2 / (nu * math.pi**3 * m**3) * np.sin(m * math.pi * y / L)
                      * math.exp(-(m**2) * math.pi**2 * nu * t / L**2))
        return u
    if kind == "couette":
        u = V0 * y / L
        if math.isfinite(t):
            for n in range(1, terms):
                u += (2.0 * V0 / (n * math.pi) * (-1) ** n * np.sin(n * math.pi * y / L)
                      * math.exp(-nu * n**2 * math.pi**2 * t / L**2))
        return u
    raise ValueError(f"channel_flow_reference: kind must be 'poiseuille' or 'couette', got {kind!r}")


def run_channel_flow(kind: str = "poiseuille", *, resolution: int = 20, seconds: float = 0.5,
                     times=CHANNEL_TIMES, frame_dt: float | None = None, device="cpu", **config) -> dict:
    """Validation card 5 (Morris, Fox & Zhu 1997): 2D flow between plates at z = 0 and z = L = 1 mm (static boxes,
    the top one kinematic and moving at V0 = 1.25e-5 m/s for ``kind="couette"``), periodic in x over L,
    ``resolution`` particles across, water (rho = 1000 kg/m^3, nu = 1e-6 m^2/s), at rest at t = 0;
    ``"poiseuille"`` is driven by a body force F = 1e-4 m/s^2 along x (as gravity). Channel full of fluid:
    ``Config.free_surface = False``. Returns the centreline speed (mean over the particles within 0.75 spacings
    of z = L / 2) at ``times`` and at the end, the closed forms there (:func:`channel_flow_reference`), the
    profile error at the end (``linf``: the largest |u - u_ref| over all particles relative to the closed form's
    peak, with u_ref at ``seconds``), the slip (the wall-nearest layer's speed against the closed form there,
    extrapolated to the wall: ``slip`` relative to the peak), wall time and substeps. Frames of at most ``frame_dt``
    [s] (default: 7.5 ms, or 40 viscous substep limits 0.1 dx^2 / nu if shorter: the substeps follow that limit, at
    most ``max_substeps`` per frame). ``config``:
    :class:`SolverNonlocalSPH.Config` fields."""
    if kind not in ("poiseuille", "couette"):
        raise ValueError(f"run_channel_flow: kind must be 'poiseuille' or 'couette', got {kind!r}")
    L, nu, F, V0 = 1.0e-3, 1.0e-6, 1.0e-4, 1.25e-5
    dx = L / resolution
    if frame_dt is None:
        frame_dt = min(0.0075, 40.0 * 0.1 * dx * dx / nu)
    b = newton.ModelBuilder(gravity=(F if kind == "poiseuille" else 0.0, 0.0, 0.0))
    add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(L, 0.5 * dx, L), spacing=dx,
                  material=FluidMaterial(density=1000.0, viscosity=1000.0 * nu, name="water"), dimension=2)
    half = (2.0 * L, 0.5, 0.25 * L)
    _wall(b, (0.5 * L, 0.0, -half[2]), half, "bottom_plate")
    top = b.add_body(xform=wp.transform((0.5 * L, 0.0, L + half[2]), wp.quat_identity()), is_kinematic=True,
                     label="top_plate")
    b.add_shape_box(top, hx=half[0], hy=half[1], hz=half[2], cfg=newton.ModelBuilder.ShapeConfig(density=0.0))
    m = b.finalize(device)
    cfg = SolverNonlocalSPH.Config(dimension=2, periodic=((0.0, L), None, None), free_surface=False, **config)
    s = SolverNonlocalSPH(m, cfg)
    st = m.state()
    if kind == "couette":
        qd = st.body_qd.numpy()
        qd[top] = (V0, 0.0, 0.0, 0.0, 0.0, 0.0)
        st.body_qd.assign(qd)
    peak = F * L**2 / (8.0 * nu) if kind == "poiseuille" else V0
    marks = sorted(float(t) for t in times if t < seconds) + [float(seconds)]
    t, wall, subs, centre = 0.0, 0.0, 0, []
    z0 = m.particle_q.numpy()[:, 2]
    mid = np.abs(z0 - 0.5 * L) < 0.75 * dx  # the layer(s) nearest the centreline
    for tm in marks:
        frames = max(int(math.ceil((tm - t) / frame_dt - 1e-9)), 1)
        t0 = time.perf_counter()
        for _ in range(frames):
            s.step(st, st, None, None, (tm - t) / frames)
            subs += s.stats()["substeps"]
        wp.synchronize()
        wall += time.perf_counter() - t0
        t = tm
        centre.append(float(np.mean(st.particle_qd.numpy()[mid, 0])))
    q, v = st.particle_q.numpy(), st.particle_qd.numpy()
    ref = channel_flow_reference(kind, q[:, 2], seconds, L=L, nu=nu, F=F, V0=V0)
    low = z0 < dx
    slip = float(np.mean(v[low, 0] - ref[low])) / peak
    return {"times": np.array(marks), "centre": np.array(centre),
            "centre_ref": np.array([float(channel_flow_reference(kind, np.array([0.5 * L]), tm, L=L, nu=nu, F=F,
                                                                   V0=V0)[0]) for tm in marks]),
            "linf": float(np.max(np.abs(v[:, 0] - ref)) / peak), "slip": slip, "peak": peak,
            "z": q[:, 2], "u": v[:, 0], "u_ref": ref, "max_vz": float(np.max(np.abs(v[:, 2]))),
            "wall_s": wall, "wall_s_per_sim_s": wall / seconds, "particles": m.particle_count, "substeps": subs,
            "solver": s, "state": st}


WATER = FluidMaterial(density=1000.0, viscosity=1.0e-3, surface_tension=0.0728, name="water")
"""Water with its surface tension (0.0728 N/m at 20 C)."""


def run_wave_pulse(*, spacing: float = 0.005, length: float = 0.3, depth: float = 0.05, wave_speed: float = 0.5,
                   amplitude: float = 0.1, width: float = 3.0, seconds: float = 0.4, frame_dt: float = 0.005,
                   probes=(0.1, 0.15, 0.2), x0: float = 0.05, dimension: int = 2, channel: float = 0.03,
                   device="cpu", **config) -> dict:
    """A capillary-wave pulse on a resting 2D pool of water (``hydrostatic_tank_2d``, length x depth; with
    ``dimension=3`` a channel ``channel`` [m] wide between walls, the waves running along it; gravity on,
    surface tension on, ``Config.capillary_waves`` with ``wave_source = 0`` unless given): a Gaussian bump of the
    relative wave density (``amplitude``, half-width ``width`` spacings) at ``x0`` on the surface layer at t = 0;
    the time at which the radius change of the surface particles nearest each probe ``x`` peaks (first peak, the
    direct wave; parabolic interpolation between frames) gives the measured speed (least-squares slope of probe distance against arrival time). Also returns the
    largest |wave height| off the surface layer relative to the surface's (``interior_ratio``), the peak height at
    the last probe relative to the first (``retention``), wall time and substeps."""
    config = {"wave_source": 0.0, **config}
    if dimension == 2:
        b, info = hydrostatic_tank_2d(W=length, H=depth, resolution=max(int(round(depth / spacing)), 1),
                                      material=WATER)
        dx = info["spacing"]
    else:
        dx = spacing
        b = newton.ModelBuilder()
        add_fluid_box(b, lower=(0.0, 0.0, 0.0), upper=(length, channel, depth), spacing=dx, material=WATER)
        b.add_ground_plane()
        t = 0.05
        _wall(b, (-t, 0.5 * channel, depth), (t, channel, depth), "end0")
        _wall(b, (length + t, 0.5 * channel, depth), (t, channel, depth), "end1")
        _wall(b, (0.5 * length, -t, depth), (length, t, depth), "side0")
        _wall(b, (0.5 * length, channel + t, depth), (length, t, depth), "side1")
    m = b.finalize(device)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # surface tension is experimental (documented)
        s = SolverNonlocalSPH(m, SolverNonlocalSPH.Config(dimension=dimension, capillary_waves=True,
                                                          wave_speed=wave_speed, **config))
    st = m.state()
    s.step(st, st, None, None, 1.0e-4)  # sets the surface layer and the equilibrium u = s; compiles
    u, _ = s.wave_state()
    surf = s.pipeline.get("surface_tension").weight.numpy() > 0.0
    q = st.particle_q.numpy()
    pulse = amplitude * np.exp(-(((q[:, 0] - x0) / (width * dx)) ** 2)) * surf
    u.assign((u.numpy() + pulse).astype(np.float32))
    frames = int(round(seconds / frame_dt))
    probes = np.asarray(probes, dtype=np.float64)
    hist = np.zeros((frames, len(probes)))
    interior = 0.0
    surface = 0.0
    wp.synchronize()
    t0 = time.perf_counter()
    substeps = 0
    for f in range(frames):
        s.step(st, st, None, None, frame_dt)
        substeps += s.stats()["substeps"]
        q = st.particle_q.numpy()
        h = np.abs(s.wave_heights().numpy())
        on = s.pipeline.get("surface_tension").weight.numpy() > 0.0
        surface = max(surface, float(h[on].max()) if on.any() else 0.0)
        interior = max(interior, float(h[~on].max()) if (~on).any() else 0.0)
        for k, xp in enumerate(probes):
            near = on & (np.abs(q[:, 0] - xp) < 0.75 * dx)
            hist[f, k] = h[near].max() if near.any() else 0.0
    wall = time.perf_counter() - t0
    t = frame_dt * (1 + np.arange(frames))
    arrival = []
    for k in range(len(probes)):
        y = hist[:, k]
        thr = 0.5 * y.max()
        f = int(np.argmax(y > thr))  # first frame above half the largest peak: the direct wave
        while f + 1 < frames and y[f + 1] >= y[f]:
            f += 1
        tf = t[f]
        if 0 < f < frames - 1:  # vertex of the parabola through the peak frame and its neighbours
            den = y[f - 1] - 2.0 * y[f] + y[f + 1]
            if den < 0.0:
                tf += 0.5 * frame_dt * (y[f - 1] - y[f + 1]) / den
        arrival.append(tf)
    arrival = np.asarray(arrival)
    speed = float(np.polyfit(arrival, probes - x0, 1)[0]) if len(probes) > 1 else float((probes[0] - x0) / arrival[0])
    return {"speed": speed, "wave_speed": float(s.pipeline.get("capillary_waves").c0), "arrival": arrival,
            "interior_ratio": interior / max(surface, 1e-30), "retention": float(hist[:, -1].max() / hist[:, 0].max()),
            "wall_s": wall, "substeps": substeps, "particles": m.particle_count, "spacing": dx, "solver": s,
            "state": st, "history": hist}


def wave_pool_2d(*, drop: bool = True, spacing: float = 0.005):
    """A 2D pool of :data:`WATER` 0.3 x 0.05 m (``hydrostatic_tank_2d``) and, with ``drop``, a 2 x 2 cm blob 2 cm
    above it at x = 5 cm: the capillary-wave scene of the test, benchmark and example. Returns ``(builder,
    info)``."""
    b, info = hydrostatic_tank_2d(W=0.3, H=0.05, resolution=max(int(round(0.05 / spacing)), 1), material=WATER)
    dx = info["spacing"]
    if drop:
        add_fluid_box(b, lower=(0.04, -0.5 * dx, 0.07), upper=(0.06, 0.5 * dx, 0.09), spacing=dx, material=WATER,
                      dimension=2)
    return b, info


def run_wave_pool(*, drop: bool = True, seconds: float = 0.6, frame_dt: float = 0.01, probes=(0.1, 0.2),
                  device="cpu", **config) -> dict:
    """Capillary waves made by the solver's own source (eq. 108-109) on :func:`wave_pool_2d` (spacing 5 mm,
    gravity, surface tension, ``capillary_waves`` with the physical wave speed, ``redistribution = 0.3``), at rest
    or hit by the blob (``drop``). Returns the largest |wave height| [m] of the surface particles within 1 cm of
    each probe ``x`` per frame (``history``, frames x probes), the times, and the solver and state."""
    config = {"redistribution": 0.3, **config}
    b, info = wave_pool_2d(drop=drop)
    dx = info["spacing"]
    m = b.finalize(device)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # surface tension is experimental (documented)
        s = SolverNonlocalSPH(m, SolverNonlocalSPH.Config(dimension=2, capillary_waves=True, **config))
    st = m.state()
    frames = int(round(seconds / frame_dt))
    hist = np.zeros((frames, len(probes)))
    for f in range(frames):
        s.step(st, st, None, None, frame_dt)
        q = st.particle_q.numpy()
        h = np.abs(s.wave_heights().numpy())
        on = s.pipeline.get("surface_tension").weight.numpy() > 0.0
        for k, xp in enumerate(probes):
            near = on & (np.abs(q[:, 0] - xp) < 2.0 * dx)
            hist[f, k] = h[near].max() if near.any() else 0.0
    return {"history": hist, "t": frame_dt * (1 + np.arange(frames)), "solver": s, "state": st}


def _pd_solver(model, **cfg):
    from .solvers.peridynamics.solver_projective_peridynamics import SolverProjectivePeridynamics

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # experimental material (the tests check the warning)
        return SolverProjectivePeridynamics(model, SolverProjectivePeridynamics.Config(**cfg))


def held_shear(viscosity: float = 1.0, shear: float = 0.05, device="cpu", **cfg):
    """Maxwell relaxation case (issue 5): a 6 cm cube of :class:`ViscoelasticMaterial` (E = 1e4 Pa, nu 0.3,
    1000 kg/m^3, 1 cm spacing) with every particle pinned, sheared by ``shear`` at t = 0 (the references stay), no
    gravity. Returns ``(solver, state, tau)``; the elastic energy then decays as exp(-2 t / tau)."""
    mat = ViscoelasticMaterial(youngs_modulus=1.0e4, poisson_ratio=0.3, density=1000.0, viscosity=viscosity)
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    r = add_elastic_box(b, lower=(0, 0, 0), upper=(0.06, 0.06, 0.06), spacing=0.01, material=mat)
    pin_particles(b, r)
    m = b.finalize(device)
    s = _pd_solver(m, **cfg)
    st = m.state()
    q = st.particle_q.numpy()
    q[:, 0] += shear * q[:, 2]
    st.particle_q.assign(q)
    return s, st, mat.relaxation_time


def viscoelastic_slump(viscosity: float, frames: int = 36, youngs_modulus: float = 1.0e5, material_cls=None,
                       device="cpu"):
    """An 8 cm cube (1 cm spacing, rho 1400, nu 0.3, friction 0.5) of :class:`ViscoelasticMaterial` (or
    ``material_cls``, e.g. ElasticMaterial, without the viscosity) released on the floor, stepped ``frames``
    frames of 1/120 s in 2 substeps. Returns ``(tops [m] per frame, state, solver)``."""
    kw = dict(youngs_modulus=youngs_modulus, poisson_ratio=0.3, density=1400.0, friction=0.5)
    mat = ViscoelasticMaterial(viscosity=viscosity, **kw) if material_cls is None else material_cls(**kw)
    b = newton.ModelBuilder()
    add_elastic_box(b, lower=(0, 0, 0), upper=(0.08, 0.08, 0.08), spacing=0.01, material=mat)
    b.add_ground_plane()
    m = b.finalize(device)
    s = _pd_solver(m, substeps=2)
    st = m.state()
    tops = []
    for _ in range(frames):
        s.step(st, st, None, None, 1.0 / 120.0)
        tops.append(float(st.particle_q.numpy()[:, 2].max()))
    return np.array(tops), st, s


SAND_DP = PlasticMaterial(youngs_modulus=3.5e5, poisson_ratio=0.3, density=1600.0, friction_angle=30.0, cohesion=0.0,
                          friction=0.6, name="sand")
"""Cohesionless Drucker-Prager sand (phi 30 deg) for the coupling scenes (the elastic-plastic model of issue 5,
not the experimental granular one)."""


def vertical_cut(phi: float, cohesion: float, *, H: float = 0.4, spacing: float = 0.04,
                 youngs_modulus: float = 5.0e4, density: float = 1000.0):
    """Card 16's unsupported vertical cut: a ``2 H`` x 3 spacings x ``H`` [m] block of a Drucker-Prager
    :class:`PlasticMaterial` (friction angle ``phi`` [deg], ``cohesion`` [Pa], plane-strain matching, floor friction 1)
    against a back wall at x = 0 between two frictionless side walls (plane strain), on the ground; its face at
    x = 2 H is free. Returns ``(builder, info)`` with ``info["face"]``: the x above which a particle belongs to the
    face (``tests/validation/test_plasticity.py``, ``benchmarks/pd_critical_height.py``)."""
    mat = PlasticMaterial(youngs_modulus=youngs_modulus, poisson_ratio=0.3, density=density, friction_angle=phi,
                          cohesion=cohesion, friction=1.0, match="plane_strain", name="cut")
    b = newton.ModelBuilder()
    dx = float(spacing)
    L, W, t = 2.0 * H, 3 * dx, 0.05
    add_elastic_box(b, lower=(0, 0, 0), upper=(L, W, H), spacing=dx, material=mat)
    b.add_ground_plane()
    for c, h in [((-t, W / 2, H), (t, W, H)), ((L / 2, -t, H), (L, t, H)), ((L / 2, W + t, H), (L, t, H))]:
        b.add_shape_box(-1, xform=wp.transform(c, wp.quat_identity()), hx=h[0], hy=h[1], hz=h[2])
    return b, {"face": L - dx, "H": H, "spacing": dx}


def sand_dp_column():
    """A 6 x 6 x 15 cm column of :data:`SAND_DP` (540 particles at 1 cm) standing on the ground, to be released: a
    cohesionless material must not keep its vertical faces (``tests/validation/test_plasticity.py``,
    ``benchmarks/pd_critical_height.py``). Returns the unfinalized builder."""
    b = newton.ModelBuilder()
    add_elastic_box(b, lower=(-0.03, -0.03, 0), upper=(0.03, 0.03, 0.15), spacing=0.01, material=SAND_DP)
    b.add_ground_plane()
    return b


def sand_bed_with_plate(*, plate_density: float = 5000.0, drop: float = 0.0005, velocity: float = 0.0,
                        particles: bool = True, spacing: float = 0.01):
    """A 0.2 x 0.2 x 0.06 m bed of :data:`SAND_DP` (2,400 particles at 1 cm) in a box on the ground and a
    6 x 6 x 2 cm plate ``drop`` [m] above it, moving down at ``velocity`` [m/s]. ``particles=False``: the plate alone
    (the model a rigid solver steps in the lagged loop). Returns the unfinalized builder."""
    b = newton.ModelBuilder()
    body = b.add_body(xform=wp.transform((0.1, 0.1, 0.06 + 0.01 + drop), wp.quat_identity()))
    b.add_shape_box(body, hx=0.03, hy=0.03, hz=0.01, cfg=newton.ModelBuilder.ShapeConfig(density=plate_density))
    b.body_qd[body] = (0.0, 0.0, -velocity, 0.0, 0.0, 0.0)
    if particles:
        add_elastic_box(b, lower=(0, 0, 0), upper=(0.2, 0.2, 0.06), spacing=spacing, material=SAND_DP)
        b.add_ground_plane()
        for c, hx, hy in (((-0.05, 0.1, 0.05), 0.05, 0.15), ((0.25, 0.1, 0.05), 0.05, 0.15),
                          ((0.1, -0.05, 0.05), 0.15, 0.05), ((0.1, 0.25, 0.05), 0.15, 0.05)):
            b.add_shape_box(-1, xform=wp.transform(c, wp.quat_identity()), hx=hx, hy=hy, hz=0.05)
    return b


SCOOP_HALF = 0.04
"""Half the inner width and length of the scoop of :func:`add_scoop` [m]."""


def add_scoop(builder, position, *, wall_height: float = 0.04, thickness: float = 0.008, open_front: bool = False):
    """A kinematic scoop of box primitives (``is_kinematic``, massless shapes): a bottom plate whose top face is at
    ``position`` [m] (its centre), walls ``wall_height`` [m] tall and ``thickness`` [m] thick around a
    ``2 SCOOP_HALF`` square, open at the top and, with ``open_front``, at its +x side. The caller drives the body's
    pose and twist. Returns the body index."""
    a, t, hw = SCOOP_HALF, 0.5 * thickness, 0.5 * wall_height
    x, y, z = (float(c) for c in position)
    body = builder.add_body(xform=wp.transform((x, y, z - t), wp.quat_identity()), is_kinematic=True,
                            label="scoop")
    cfg = newton.ModelBuilder.ShapeConfig(density=0.0)
    boxes = [((0.0, 0.0, 0.0), (a + 2 * t, a + 2 * t, t)), ((-a - t, 0.0, t + hw), (t, a + 2 * t, hw)),
             ((0.0, -a - t, t + hw), (a, t, hw)), ((0.0, a + t, t + hw), (a, t, hw))]
    if not open_front:
        boxes.append(((a + t, 0.0, t + hw), (t, a + 2 * t, hw)))
    for c, h in boxes:
        builder.add_shape_box(body, xform=wp.transform(c, wp.quat_identity()), hx=h[0], hy=h[1], hz=h[2], cfg=cfg)
    return body


def tank_with_scoop(*, spacing: float = 0.01, depth: float = 0.06, width: float = 0.24):
    """Water ``depth`` [m] deep in a ``width`` x 0.12 m tank (the ground and four walls) and a closed scoop
    (:func:`add_scoop`) above its centre, the bottom plate's top 2 cm above the water. Returns ``(builder, scoop
    body)`` (examples/example_scoop.py)."""
    b = newton.ModelBuilder()
    W, D = float(width), 0.12
    body = add_scoop(b, (0.5 * W, 0.5 * D, depth + 0.02))
    add_fluid_box(b, lower=(0.0, 0.0, 0.0), upper=(W, D, depth), spacing=spacing, material=WATER_INVISCID)
    b.add_ground_plane()
    t = 0.02
    _wall(b, (-t, 0.5 * D, depth), (t, 0.5 * D + 2 * t, depth + 0.05), "wall_x0")
    _wall(b, (W + t, 0.5 * D, depth), (t, 0.5 * D + 2 * t, depth + 0.05), "wall_x1")
    _wall(b, (0.5 * W, -t, depth), (0.5 * W, t, depth + 0.05), "wall_y0")
    _wall(b, (0.5 * W, D + t, depth), (0.5 * W, t, depth + 0.05), "wall_y1")
    return b, body


def lagged_rigid_step(particle_solver, rigid_solver, particle_state, rigid_states, control, wrench, dt: float):
    """One step of the lagged two-way loop (Newton's MPM coupling example): the particle solver steps (bodies at
    their twist), its push on the bodies goes into ``wrench``, the rigid solver steps with it, and the new body
    poses and twists are copied into ``particle_state``. ``rigid_states`` = [state, scratch] of the rigid model
    (swapped in place)."""
    particle_solver.step(particle_state, particle_state, None, None, dt)
    wrench.zero_()
    particle_solver.collect_body_wrenches(wrench)
    rigid_states[0].clear_forces()
    wp.copy(rigid_states[0].body_f, wrench)
    rigid_solver.step(rigid_states[0], rigid_states[1], control, None, dt)
    rigid_states.reverse()
    wp.copy(particle_state.body_q, rigid_states[0].body_q)
    wp.copy(particle_state.body_qd, rigid_states[0].body_qd)


PAD = ElasticMaterial(youngs_modulus=1.0e5, poisson_ratio=0.3, density=1000.0, name="pad")
"""The soft rubber of the coupling scenes' pad and block."""


def box_on_pad(box_z: float, box_density: float, *, gravity: bool = True, pad: bool = True,
               block_x: float | None = None, box_v=(0.0, 0.0, 0.0)):
    """Coupling scene (issue 6): a 10 x 10 x 5 cm box (centre height ``box_z`` [m], twist ``box_v`` [m/s]) above a
    0.2 x 0.2 x 0.04 m :data:`PAD` on the ground (``pad``), or beside a free 10 cm block at ``block_x`` [m]
    (``pad=False``). Returns the finalized CPU models ``(particle model, rigid model)``: the first holds the
    particles, the ground and the box as a collider, the second the box only (what the rigid solver steps)."""
    def builder(particles):
        b = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81 if gravity else 0.0))
        body = b.add_body(xform=wp.transform((0.1, 0.1, box_z), wp.quat_identity()))
        b.add_shape_box(body, hx=0.05, hy=0.05, hz=0.025, cfg=newton.ModelBuilder.ShapeConfig(density=box_density))
        b.body_qd[body] = (*box_v, 0.0, 0.0, 0.0)
        if particles:
            if pad:
                add_elastic_box(b, lower=(0, 0, 0), upper=(0.2, 0.2, 0.04), spacing=0.01, material=PAD)
                b.add_ground_plane()
            else:
                add_elastic_box(b, lower=(block_x, 0.05, 0.075), upper=(block_x + 0.1, 0.15, 0.125), spacing=0.01,
                                material=PAD)
        return b

    return builder(True).finalize("cpu"), builder(False).finalize("cpu")


def stiff_on_soft_stack(spacing: float = 0.02, device="cpu", **config):
    """Hard case of body-body contact (1000x stiffness contrast): a stiff 8 cm cube (E = 100 MPa) dropped 2 mm onto a
    soft one (E = 0.1 MPa) on the ground, both sampled at ``spacing`` [m]. ``config``: fields of
    ``SolverProjectivePeridynamics.Config``. Returns ``(model, solver, soft indices, stiff indices)``."""
    from .solvers.peridynamics.solver_projective_peridynamics import SolverProjectivePeridynamics

    soft = ElasticMaterial(youngs_modulus=1.0e5, poisson_ratio=0.3, density=1000.0, damping=5e-3, name="soft")
    stiff = ElasticMaterial(youngs_modulus=1.0e8, poisson_ratio=0.3, density=1000.0, damping=1e-4, name="stiff")
    b = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81))
    L = 0.08
    ra = add_elastic_box(b, lower=(0, 0, 0), upper=(L, L, L), spacing=spacing, material=soft)
    rb = add_elastic_box(b, lower=(0, 0, L + 0.002), upper=(L, L, 2 * L + 0.002), spacing=spacing, material=stiff)
    b.add_ground_plane()
    m = b.finalize(device)
    s = SolverProjectivePeridynamics(m, SolverProjectivePeridynamics.Config(**config))
    return m, s, np.array(list(ra)), np.array(list(rb))


def sliding_stack(device="cpu", **config):
    """Hard case of body-body friction: two 5 cm blocks (E = 0.2 MPa, 1 cm spacing), one on the other, sliding together
    at 1 m/s on the ground; the lower one's friction 0.3 (against the ground: 0.3), the upper one's 0.9 (between the
    blocks: the mean, 0.6). Coulomb: the pair stops after v^2 / (2 * 0.3 g) = 0.170 m. ``config``: fields of
    ``SolverProjectivePeridynamics.Config`` (``substeps`` defaults to 2). Returns ``(model, solver, lower indices,
    upper indices)``."""
    from .solvers.peridynamics.solver_projective_peridynamics import SolverProjectivePeridynamics

    mats = [ElasticMaterial(youngs_modulus=2e5, poisson_ratio=0.3, density=1000.0, friction=mu, name=f"mu{mu}")
            for mu in (0.3, 0.9)]
    b = newton.ModelBuilder()
    ra = add_elastic_box(b, lower=(0, 0, 0), upper=(0.05, 0.05, 0.05), spacing=0.01, material=mats[0],
                         velocity=(1.0, 0.0, 0.0))
    rb = add_elastic_box(b, lower=(0, 0, 0.05), upper=(0.05, 0.05, 0.10), spacing=0.01, material=mats[1],
                         velocity=(1.0, 0.0, 0.0))
    b.add_ground_plane()
    m = b.finalize(device)
    s = SolverProjectivePeridynamics(m, SolverProjectivePeridynamics.Config(**{"substeps": 2, **config}))
    return m, s, np.array(list(ra)), np.array(list(rb))


def cloth_over_sphere(spacing: float = 0.02, device="cpu"):
    """Hard case of thin sheets: a 40 cm cloth (E = 0.1 MPa, 1 mm thick, sampled at ``spacing`` [m]) 16 cm above the
    centre of a 10 cm sphere, the ground at -0.12 m. Returns the finalized model."""
    cloth = ElasticMaterial(youngs_modulus=1e5, poisson_ratio=0.2, density=300.0, damping=1e-3,
                            deviatoric_fraction=0.05, name="soft cloth")
    b = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81))
    add_cloth_grid(b, center=(0, 0, 0.16), size=(0.4, 0.4), spacing=spacing, thickness=1e-3, material=cloth)
    b.add_shape_sphere(-1, xform=wp.transform((0.0, 0.0, 0.0), wp.quat_identity()), radius=0.1)
    b.add_ground_plane(height=-0.12)
    return b.finalize(device)


def sand_in_box(spacing: float = 0.01, device="cpu"):
    """Granular rest (card 15's 'a pile at rest does not creep'): a 10 x 10 x 8 cm block of ``GranularMaterial(friction
    = 1.0)`` grains (``spacing`` [m]) on the ground inside four walls. Returns the finalized model."""
    from .solvers.peridynamics.solver_projective_peridynamics import SolverProjectivePeridynamics

    b = newton.ModelBuilder()
    SolverProjectivePeridynamics.register_custom_attributes(b)
    add_elastic_box(b, lower=(-0.05, -0.05, 0.0), upper=(0.05, 0.05, 0.08), spacing=spacing,
                    material=GranularMaterial(friction=1.0))
    b.add_ground_plane()
    for c, h in [((-0.06, 0, 0.05), (0.01, 0.07, 0.05)), ((0.06, 0, 0.05), (0.01, 0.07, 0.05)),
                 ((0, -0.06, 0.05), (0.07, 0.01, 0.05)), ((0, 0.06, 0.05), (0.07, 0.01, 0.05))]:
        b.add_shape_box(-1, xform=wp.transform(c, wp.quat_identity()), hx=h[0], hy=h[1], hz=h[2])
    return b.finalize(device)


def min_gap(x: np.ndarray, a: np.ndarray, b: np.ndarray, spacing: float) -> float:
    """Nearest distance between the particles ``a`` and ``b`` of two bodies stacked along z (``b`` on top) in units of
    ``spacing`` (only ``a``'s particles within two spacings below ``b``'s lowest are compared)."""
    near = a[x[a][:, 2] > x[b][:, 2].min() - 2.0 * spacing]
    if len(near) == 0:
        return float("inf")
    d = float("inf")
    for k in range(0, len(b), 256):
        d = min(d, float(np.linalg.norm(x[near][:, None, :] - x[b[k:k + 256]][None, :, :], axis=2).min()))
    return d / spacing


def run_lagged(particle_model, rigid_model, frames: int, fps: float, **config):
    """Run the lagged loop (:func:`lagged_rigid_step`) of a peridynamic model and Newton's ``SolverSemiImplicit``
    on its rigid twin for ``frames`` steps of ``1 / fps`` s. Returns ``(solver, particle state, history)`` with one
    ``(body_q, body_qd, wrench)`` of body 0 per step (NumPy copies)."""
    from .solvers import SolverProjectivePeridynamics

    pd = SolverProjectivePeridynamics(particle_model, SolverProjectivePeridynamics.Config(**config))
    rig = newton.solvers.SolverSemiImplicit(rigid_model)
    sp, rs, ctrl = particle_model.state(), [rigid_model.state(), rigid_model.state()], rigid_model.control()
    wp.copy(sp.body_qd, rs[0].body_qd)
    w = wp.zeros(rigid_model.body_count, dtype=wp.spatial_vector, device=particle_model.device)
    hist = []
    for _ in range(frames):
        lagged_rigid_step(pd, rig, sp, rs, ctrl, w, 1.0 / fps)
        hist.append((rs[0].body_q.numpy()[0].copy(), rs[0].body_qd.numpy()[0].copy(), w.numpy()[0].copy()))
    return pd, sp, hist


def tank_walls(builder, size, height: float, *, inset: float = 0.0, thickness: float = 0.05) -> None:
    """Four static walls around the square ``[0, size] x [0, size]`` [m] (x-y), ``height`` [m] tall, their inner faces
    ``inset`` [m] outside it (the floor is the caller's ground plane)."""
    L, H, t, o = float(size), float(height), float(thickness), float(inset)
    _wall(builder, (-t - o, L / 2, H), (t, L / 2 + t, H), "wall_x0")
    _wall(builder, (L + t + o, L / 2, H), (t, L / 2 + t, H), "wall_x1")
    _wall(builder, (L / 2, -t - o, H), (L / 2 + t, t, H), "wall_y0")
    _wall(builder, (L / 2, L + t + o, H), (L / 2 + t, t, H), "wall_y1")


def fluid_around_box(builder, size: float, depth: float, spacing: float, lower, upper, *, gap: float, material=None):
    """Fill ``[0, size]^2 x [0, depth]`` [m] with fluid on a cell-centred lattice of ``spacing`` [m], leaving out the box
    ``[lower, upper]`` grown by ``gap`` [m] (a body's place). Returns the fluid's particle range."""
    dx = float(spacing)
    lo, hi = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    g = (np.arange(int(round(size / dx))) + 0.5) * dx
    gz = (np.arange(int(round(depth / dx))) + 0.5) * dx
    P = np.stack(np.meshgrid(g, g, gz, indexing="ij"), -1).reshape(-1, 3)
    inside = np.all((P > lo - gap + 1e-9) & (P < hi + gap - 1e-9), axis=1)
    mat = material if material is not None else FluidMaterial(density=1000.0, viscosity=1.0e-3, name="water")
    return add_fluid_particles(builder, P[~inside], spacing=dx, material=mat)


def submerged_block(spacing: float, *, body: str = "particles", lower=(0.1, 0.1, 0.1), upper=(0.2, 0.2, 0.2),
                    size: float = 0.3, depth: float = 0.3):
    """Card 9 b's set-up for the fluid's particle coupling: a box ``[lower, upper]`` [m] under water in a ``size`` x
    ``size`` tank filled to ``depth``; ``body = "particles"``: a pinned peridynamic block (the fluid's solid samples,
    one spacing of clearance), ``"shape"``: a static Newton box (the SDF boundary, half a spacing). Returns
    ``(builder, info)`` with the block's particle indices in ``info["block"]`` (empty for a shape)."""
    if body not in ("particles", "shape"):
        raise ValueError(f"submerged_block: body must be 'particles' or 'shape', got {body!r}")
    dx = float(spacing)
    lo, hi = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    b = newton.ModelBuilder()
    block = []
    if body == "particles":
        block = list(add_elastic_box(b, lower=lo, upper=hi, spacing=dx, material=ElasticMaterial(
            youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0, name="block")))
        pin_particles(b, block)
    else:
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
        b.add_shape_box(-1, xform=wp.transform(wp.vec3(*c), wp.quat_identity()), hx=h[0], hy=h[1], hz=h[2],
                        label="block")
    fluid_around_box(b, size, depth, dx, lo, hi, gap=0.5 * dx if body == "particles" else 0.0)
    b.add_ground_plane()
    tank_walls(b, size, depth)
    return b, {"block": block, "volume": float(np.prod(hi - lo)), "depth": depth, "spacing": dx}


def water_on_cloth(*, spacing: float = 0.01, size: float = 0.2, column=(0.06, 0.06, 0.08), drop: float = 0.01,
                   cloth_modulus: float = 1.0e6):
    """A column of water (``column`` [m], its base ``drop`` above the cloth) falls onto a square peridynamic cloth
    (``size`` [m], 1 mm thick, E = ``cloth_modulus`` [Pa], edges pinned) 0.1 m above the ground: the fluid's
    ``particle_solids`` effect and the lagged loop of docs/sph.md. Returns ``(builder, info)`` with the cloth's
    particle indices in ``info["cloth"]``."""
    dx = float(spacing)
    b = newton.ModelBuilder()
    zc = 0.1
    cloth = list(add_cloth_grid(b, center=(0.5 * size, 0.5 * size, zc), size=(size, size), spacing=dx, thickness=1e-3,
                                material=ElasticMaterial(youngs_modulus=cloth_modulus, poisson_ratio=0.3,
                                                         density=1000.0, damping=0.01, name="cloth")))
    q = np.array(b.particle_q)[cloth]
    pin_particles(b, [i for i, p in zip(cloth, q) if min(p[0], p[1], size - p[0], size - p[1]) < 0.6 * dx])
    cx, cy, cz = column
    add_fluid_box(b, lower=(0.5 * (size - cx), 0.5 * (size - cy), zc + drop),
                  upper=(0.5 * (size + cx), 0.5 * (size + cy), zc + drop + cz), spacing=dx,
                  material=FluidMaterial(density=1000.0, viscosity=1.0e-3, name="water"))
    b.add_ground_plane()
    return b, {"cloth": cloth, "spacing": dx, "height": zc, "size": size}


def dam_break_3d(*, spacing: float = 0.04, material=WATER_INVISCID, obstacle: bool = True):
    """The default scene: a 3D dam break in a 1.6 x 0.6 x 0.8 m tank against a fixed box obstacle."""
    b = newton.ModelBuilder()
    add_fluid_box(b, lower=(0.0, 0.0, 0.0), upper=(0.4, 0.6, 0.6), spacing=spacing, material=material)
    b.add_ground_plane()
    t = 0.05
    _wall(b, (-t, 0.3, 0.4), (t, 0.3 + 2 * t, 0.4), "wall_x0")
    _wall(b, (1.6 + t, 0.3, 0.4), (t, 0.3 + 2 * t, 0.4), "wall_x1")
    _wall(b, (0.8, -t, 0.4), (0.8 + 2 * t, t, 0.4), "wall_y0")
    _wall(b, (0.8, 0.6 + t, 0.4), (0.8 + 2 * t, t, 0.4), "wall_y1")
    if obstacle:
        _wall(b, (1.0, 0.3, 0.1), (0.06, 0.1, 0.1), "obstacle")
    return b, {"spacing": spacing, "tank": (1.6, 0.6, 0.8)}


def front_position(q: np.ndarray, spacing: float, floor: float = 0.0) -> float:
    """Card 1a front: the rightmost fluid particle within one spacing of the floor [m]."""
    near = q[:, 2] <= floor + spacing
    return float(q[near, 0].max()) if np.any(near) else float("nan")


def load_reference_csv(name: str) -> np.ndarray:
    """Bundled validation data (``dam_break_koshizuka_oka_1996.csv`` ...) as a float array (header skipped)."""
    text = resources.files("newton_nonlocal").joinpath("data", name).read_text()
    rows = [r for r in csv.reader(line for line in text.splitlines() if line and not line.startswith("#"))]
    return np.array([[float(x) for x in r] for r in rows[1:]])


# ============================================================================ cantilever (validation card 10)


class Cantilever:
    """A clamped-free square beam (validation card 10) and what its checks need.

    Attributes:
        builder: the Newton builder (call ``finalize``).
        E [Pa], I [m^4], A [m^2], q [N/m] (self weight), L, t [m], spacing [m], omega1 [rad/s] (Euler-Bernoulli
        first bending mode), tip (indices of the particles of the last cross-section), clamp (pinned particles),
        b (the self-weight parameter that set E), a (``P x_tip0^2 / EI`` of a tip-loaded beam, else None), tip_force
        [N], span [m] (what :meth:`tip_deflection` divides by: ``L``, or ``x_tip0`` under a tip load).
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def mode1_velocity(self, q: np.ndarray, amplitude: float) -> np.ndarray:
        """``(N, 3)`` velocities [m/s] along +z in the shape of the first clamped-free bending mode (Euler-Bernoulli),
        ``amplitude`` at the tip; zero in the clamp."""
        k1 = 1.8751
        s = np.clip(q[:, 0] / self.L, 0.0, None)
        phi = (np.cosh(k1 * s) - np.cos(k1 * s)) - (np.cosh(k1) + np.cos(k1)) / (np.sinh(k1) + np.sin(k1)) * (
            np.sinh(k1 * s) - np.sin(k1 * s))
        phi[q[:, 0] < 0.0] = 0.0
        v = np.zeros_like(q)
        v[:, 2] = amplitude * phi / np.max(np.abs(phi))
        return v

    def tip_deflection(self, q: np.ndarray) -> tuple[float, float]:
        """(v/L, u/L): downward deflection and shortening of the tip cross-section's centre from positions ``q``,
        over the span (``L`` under self weight; the loaded length ``x_tip0`` under a tip load)."""
        x = q[self.tip]
        return (float(-(x[:, 2].mean() - 0.5 * self.t) / self.span),
                float((self.x_tip0 - x[:, 0].mean()) / self.span))

    def apply_tip_load(self, state) -> None:
        """Write the tip load (``tip_force`` [N] along -z, a dead load shared evenly by the particles of the last
        cross-section) into ``state.particle_f``; a no-op for a self-weight beam (``tip_force = 0``)."""
        f = np.zeros((state.particle_count, 3), dtype=np.float32)
        f[self.tip, 2] = -self.tip_force / len(self.tip)
        state.particle_f.assign(f)


def cantilever(*, b: float = 1.0, cells_across: int = 4, length: float = 0.2, thickness: float = 0.01,
               density: float = 1000.0, poisson_ratio: float = 0.25, clamp_layers: int = 3, gravity: bool = True,
               damping: float = 0.0, deviatoric_fraction: float = 2.0 / 3.0, tip_load: float | None = None
               ) -> Cantilever:
    """Card 10: a beam of length ``length`` and square section ``thickness`` along +x from a clamp at x = 0 (the
    ``clamp_layers`` cross-sections at x < 0 are pinned), loaded by its own weight, with the modulus chosen so
    that ``b = q L^3 / (E I)`` (b = 1: linear regime, b = 10: large deflection).

    With ``tip_load = a`` the beam is loaded instead by a dead tip force ``P = a E I / x_tip0^2`` [N] (card 10's
    tip-load table, ``a = P L^2 / EI`` with the loaded length ``x_tip0 = L - dx / 2`` of the last cross-section,
    which carries the force; a = 1 is about linear, a = 5 large), without gravity; ``b`` then only sets the
    modulus. Write the force with :meth:`Cantilever.apply_tip_load` (``state.particle_f``, which
    ``relax_static`` and ``step`` read as an external load)."""
    L, t = float(length), float(thickness)
    I, A = t**4 / 12.0, t * t
    q = density * 9.81 * A
    E = q * L**3 / (b * I)
    if tip_load is not None:
        if not (math.isfinite(tip_load) and tip_load > 0.0):
            raise ValueError(f"cantilever: tip_load a = P L^2 / EI must be a positive number, got {tip_load!r}")
        gravity = False
    dx = t / cells_across
    mat = ElasticMaterial(youngs_modulus=E, poisson_ratio=poisson_ratio, density=density, damping=damping,
                          deviatoric_fraction=deviatoric_fraction, name=f"cantilever b={b:g}")
    bld = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81 if gravity else 0.0))
    r = add_elastic_box(bld, lower=(-clamp_layers * dx, 0.0, 0.0), upper=(L, t, t), spacing=dx, material=mat)
    q0 = np.asarray(bld.particle_q, dtype=np.float64)
    clamp = [i for i in r if q0[i, 0] < 0.0]
    pin_particles(bld, clamp)
    tip = np.array([i for i in r if q0[i, 0] > L - dx], dtype=np.int64)
    x_tip0 = float(q0[tip, 0].mean())
    # A tip load acts on the last cross-section, at x_tip0 = L - dx / 2: the beam it bends is x_tip0 long (the half
    # cell beyond carries no load), so a = P x_tip0^2 / EI and the deflections are over x_tip0 (with L instead, the
    # lever arm would be short by dx / 2, v by 3 dx / 2L: -3.75 % at 2 across).
    tip_force = 0.0 if tip_load is None else float(tip_load) * E * I / x_tip0**2
    omega1 = 1.8751**2 * math.sqrt(E * I / (density * A * L**4))
    return Cantilever(builder=bld, E=E, I=I, A=A, q=q, L=L, t=t, spacing=dx, omega1=omega1, tip=tip, clamp=clamp,
                      x_tip0=x_tip0, material=mat, b=b, a=tip_load, tip_force=tip_force,
                      span=L if tip_load is None else x_tip0)


def elastica_reference(load: str = "self_weight") -> dict[float, tuple[float, float, float]]:
    """Card 10 elastica table: ``{parameter: (v/L, u/L, tip slope [rad])}`` for ``load`` = ``"self_weight"``
    (b = q L^3 / EI) or ``"tip"`` (a = P L^2 / EI). Source: Bisshopp & Drucker 1945; Mattiasson 1981."""
    out = {}
    with resources.files("newton_nonlocal.data").joinpath("cantilever_elastica.csv").open() as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))]
    for r in rows[1:]:
        if r[0] == load:
            out[float(r[1])] = (float(r[2]), float(r[3]), float(r[4]))
    return out


# ============================================================================ drops (validation card 6)


class Drop:
    """A free drop without gravity (validation card 6) and what its checks need.

    Attributes:
        builder, dimension, spacing [m], radius [m] (of the sampled volume: ``(N V / pi)^(1/2)`` in 2D,
        ``(3 N V / 4 pi)^(1/3)`` in 3D), sigma [N/m], density [kg/m^3], laplace [Pa] (``(dim - 1) sigma / R``),
        capillary_speed [m/s] (``sqrt(sigma / (rho R))``), period [s] (inviscid mode 2: 2D
        ``2 pi / sqrt(6 sigma / (rho R^3))``, 3D Rayleigh ``2 pi / sqrt(8 sigma / (rho R^3))``).
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def measure(self, state) -> dict:
        """Interior pressure (mean over ``r < R / 2``) over the Laplace jump, fastest particle over the capillary
        speed, centre-of-mass speed over the capillary speed, and the semi-axis along x over R."""
        q = state.particle_q.numpy()
        v = state.particle_qd.numpy()
        p = state.sph.pressure.numpy()
        c = q.mean(0)
        r = np.linalg.norm(q - c, axis=1)
        inner = r < 0.5 * self.radius
        return {
            "pressure": float(p[inner].mean() / self.laplace) if np.any(inner) else float("nan"),
            "vmax": float(np.linalg.norm(v, axis=1).max() / self.capillary_speed),
            "drift": float(np.linalg.norm(v.mean(0)) / self.capillary_speed),
            "semi_axis": float((q[:, 0].max() - q[:, 0].min() + self.spacing) / (2.0 * self.radius)),
        }


def drop(*, radius: float = 1.0e-3, cells: float = 20.0, dimension: int = 2, elongation: float = 0.0,
         sigma: float = 0.0728, density: float = 1000.0, viscosity: float = 1.0e-3) -> Drop:
    """Card 6: a water drop of ``radius`` [m] sampled at ``radius / cells`` in concentric shells
    (:func:`~newton_nonlocal.add_fluid_sphere`), in the x-z plane in 2D, stretched along x by ``1 + elongation``
    (volume kept) to excite mode 2."""
    dx = float(radius) / float(cells)
    e = 1.0 + float(elongation)
    axes = (e, 1.0, 1.0 / e) if dimension == 2 else (e, 1.0 / math.sqrt(e), 1.0 / math.sqrt(e))
    mat = FluidMaterial(density=density, viscosity=viscosity, surface_tension=sigma, name="water")
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    r = add_fluid_sphere(b, center=(0.0, 0.0, 0.0), radius=radius, spacing=dx, material=mat, dimension=dimension,
                         axes=axes)
    n = len(r)
    R = math.sqrt(n * dx * dx / math.pi) if dimension == 2 else (3.0 * n * dx**3 / (4.0 * math.pi)) ** (1.0 / 3.0)
    w2 = (6.0 if dimension == 2 else 8.0) * sigma / (density * R**3)
    return Drop(builder=b, dimension=dimension, spacing=dx, radius=R, sigma=sigma, density=density,
                laplace=(dimension - 1) * sigma / R, capillary_speed=math.sqrt(sigma / (density * R)) or 1.0,
                period=2.0 * math.pi / math.sqrt(w2) if w2 > 0.0 else math.inf)


def oscillation_period(t: np.ndarray, a: np.ndarray) -> float:
    """Period [s] of the signal ``a(t)`` from its crossings of the mean (linear interpolation; mean spacing of
    every other crossing). NaN if fewer than three crossings."""
    t = np.asarray(t, dtype=np.float64)
    d = np.asarray(a, dtype=np.float64) - np.mean(a)
    k = np.where(np.sign(d[:-1]) * np.sign(d[1:]) < 0)[0]
    if len(k) < 3:
        return float("nan")
    tc = t[k] - d[k] * (t[k + 1] - t[k]) / (d[k + 1] - d[k])
    return float(2.0 * np.mean(np.diff(tc)))


def run_drop(d: Drop, *, periods: float = 0.0, ms: float = 0.0, frames_per_period: int = 100, device="cpu",
             **config) -> tuple[list[dict], float, object]:
    """Step the drop ``d`` for ``periods`` mode-2 periods (or ``ms`` milliseconds) in frames of
    ``period / frames_per_period`` with ``SolverNonlocalSPH.Config(dimension=d.dimension, **config)``.

    Returns ``(rows, period_ratio, solver)``: :meth:`Drop.measure` of every frame (plus ``t`` [s]), the measured
    mode-2 period over the reference (NaN without ``periods``), and the solver. The experimental-effect warning
    of surface tension is silenced here (the tests check it separately)."""
    m = d.builder.finalize(device)
    config.setdefault("max_substeps", 256)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = SolverNonlocalSPH(m, SolverNonlocalSPH.Config(dimension=d.dimension, **config))
    s0, s1 = m.state(), m.state()
    frame = d.period / frames_per_period
    n = int(round(periods * frames_per_period)) if periods else int(round(ms * 1.0e-3 / frame))
    rows = []
    for k in range(n):
        s.step(s0, s1, None, None, frame)
        s0, s1 = s1, s0
        rows.append(dict(d.measure(s0), t=(k + 1) * frame))
    period = float("nan")
    if periods:
        period = oscillation_period(np.array([r["t"] for r in rows]), np.array([r["semi_axis"] for r in rows]))
        period /= d.period
    return rows, period, s
