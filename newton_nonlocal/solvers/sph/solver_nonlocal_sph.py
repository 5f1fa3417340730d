# SPDX-License-Identifier: Apache-2.0
"""Nonlocal incompressible SPH (He 2017, thesis ch. 4.3): the :class:`SolverNonlocalSPH` class."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import warp as wp
from newton import Model, ModelBuilder
from newton.solvers import SolverBase

from ...core.boundary import build_shape_set, prototype_tables, touches_dynamic_body, viscosity_scale, wall_viscosity_table
from ...core.kernels import pair_weight_np
from ...core.coupler import CouplerHooks, entry_hint
from ...core.effects import Effect, Pipeline, solver_memory
from ...core.neighbors import NeighborList, periodic_cells
from ...core.pcg import PCG, world_groups
from . import kernels

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

__all__ = ["SolverNonlocalSPH"]

NAMESPACE = "sph"


class _Mixing(Effect):
    """Miscible fluids (enabled only if some fluid material has ``diffusivity > 0``; thesis 4.6, see docs/sph.md,
    "Several fluids").

    Every fluid particle carries the volume fractions ``phi[i, k]`` of the fluid material rows ``k`` (one column
    per row of ``sph:material``, initialised to its own material). Each substep, first in the pipeline, the
    fractions diffuse by Fick's law between particles whose fluids are both miscible
    (:func:`kernels.mix_diffuse`), then each particle's rest density, viscosity, diffusivity and mass become the
    volume-fraction averages (:func:`kernels.mix_commit`). The other effects read these per-particle properties
    through a per-particle material table: while this effect runs, the solver's material index of particle
    ``i`` is ``i`` (``model.sph.material`` keeps the authored rows). Velocities are not changed by the exchange.
    Arrays: K + 5 floats and one int per particle (K = number of fluid material rows).
    """

    name = "mixing"

    def __init__(self, solver, rows_density, rows_viscosity, rows_diffusivity, material, fluid):
        super().__init__(solver)
        n, dev = solver._n, solver.device
        K = len(rows_density)
        self.volume = solver.spacing ** solver.config.dimension
        phi = np.zeros((n, K), np.float32)
        idx = np.where(fluid)[0]
        phi[idx, material[idx]] = 1.0
        self.phi = wp.array(phi, dtype=float, device=dev)
        self.phi_new = wp.array(phi, dtype=float, device=dev)
        self.rows_density = wp.array(np.asarray(rows_density, np.float32), dtype=float, device=dev)
        self.rows_viscosity = wp.array(np.asarray(rows_viscosity, np.float32), dtype=float, device=dev)
        self.rows_diffusivity = wp.array(np.asarray(rows_diffusivity, np.float32), dtype=float, device=dev)
        m = np.where(fluid, material, 0)
        self.density = wp.array(np.where(fluid, rows_density[m], 0.0).astype(np.float32), dtype=float, device=dev)
        self.viscosity = wp.array(np.where(fluid, rows_viscosity[m], 0.0).astype(np.float32), dtype=float,
                                  device=dev)
        self.diffusivity = wp.array(np.where(fluid, rows_diffusivity[m], 0.0).astype(np.float32), dtype=float,
                                    device=dev)
        self.row = wp.array(np.arange(n, dtype=np.int32), dtype=wp.int32, device=dev)
        self.mass = wp.clone(solver.model.particle_mass)
        self.inv_mass = wp.clone(solver.model.particle_inv_mass)
        dim = solver.config.dimension
        proto = solver._proto
        used = np.unique(material[fluid])
        # rate of the explicit diffusion's stiffest mode: sum_j c D w / r^2 on the prototype lattice
        self.rate = 2.0 * dim * float(np.max(rows_diffusivity[used])) * proto.A0 / proto.alpha0

    def apply(self, ctx):
        s = self.solver
        nl = s.neighbors
        self.launch(kernels.mix_diffuse, dim=s._n,
                    inputs=[ctx.x, nl.nbr, nl.n, nl.start, s._active, self.phi, self.diffusivity, s._proto,
                            s._timer], outputs=[self.phi_new], device=s.device)
        self.launch(kernels.mix_commit, dim=s._n,
                    inputs=[s._active, self.phi_new, self.rows_density, self.rows_viscosity, self.rows_diffusivity,
                            self.volume, s.model.particle_inv_mass],
                    outputs=[self.phi, self.density, self.viscosity, self.diffusivity, self.mass, self.inv_mass],
                    device=s.device)


class _Forces(Effect):
    """Gravity of the particle's world and external forces ``state.particle_f`` (always on)."""

    name = "forces"

    def apply(self, ctx):
        s = self.solver
        self.launch(
            kernels.external_forces,
            dim=s._n,
            inputs=[ctx.v, ctx.f, s._inv_mass, s._world, s.model.gravity, s._active, s._material, s._mat_density,
                    s._proto, s._timer],
            outputs=[s._v_star],
            device=s.device,
        )


class _Viscosity(Effect):
    """Explicit pair viscosity (Morris form, calibrated on the prototype lattice) and, with ``Config.no_slip`` and
    solids present, the no-slip wall term (kernels.wall_viscosity); enabled only if some fluid material has
    ``viscosity > 0``."""

    name = "viscosity"

    def apply(self, ctx):
        s = self.solver
        nl = s.neighbors
        self.launch(
            kernels.viscosity_forces,
            dim=s._n,
            inputs=[
                ctx.x, ctx.v, nl.nbr, nl.n, nl.start, s._active, s._material, s._mat_viscosity,
                s._mass, s._proto, s._timer,
            ],
            outputs=[s._v_star],
            device=s.device,
        )
        if s.config.no_slip and s._shapes.count > 0:
            br = s.pipeline.get("body_reaction")
            imp = (br.impulse, br.sub_impulse) if br is not None else (s._no_impulse, s._no_impulse)
            self.launch(kernels.wall_viscosity, dim=s._n,
                        inputs=[ctx.x, s._active, s._world, s._material, s._mat_viscosity, s._mass, s._shapes,
                                s._proto, s.pipeline.get("pressure").a_air, s._timer, int(br is not None), *imp],
                        outputs=[s._v_star], device=s.device)


class _SurfaceTension(Effect):
    """Surface tension as the Young-Laplace jump at the free surface (enabled only if some fluid material has
    ``surface_tension > 0``; thesis 4.4, see docs/surface.md).

    The surface particles are those the pressure solve sees air at (weights ramp with the missing air fraction,
    kernels.SURFACE_AIR_MIN); their outward normals come from the colour gradient of eq. (96); the curvature
    from the positions of the surface neighbours (the surface Laplacian of the position,
    kernels.surface_curvature). The air ghosts of the pressure solve then carry ``sigma kappa`` instead of 0 (a
    ghost-fluid Dirichlet condition), so the jump needs no calibration constant and adds no body force that the
    projection would have to cancel. Users set sigma [N/m]. The surface layer's viscosity is raised to
    ``Config.surface_damping * sqrt(rho sigma dx)`` (kernels.surface_viscosity), a numerical stabiliser. Arrays: a
    vec3 and three floats per particle (24 B).
    """

    name = "surface_tension"

    def __init__(self, solver, sigma: np.ndarray, density: np.ndarray):
        super().__init__(solver)
        n, dev = solver._n, solver.device
        self.sigma = wp.array(np.asarray(sigma, np.float32), dtype=float, device=dev)
        c = solver.config.surface_damping
        mu_s = c * np.sqrt(np.asarray(density, np.float64) * np.asarray(sigma, np.float64) * solver.spacing)
        self.damping = c > 0.0
        self.mu_surface = wp.array(mu_s.astype(np.float32), dtype=float, device=dev)
        warnings.warn(
            "SolverNonlocalSPH: surface tension is experimental. Measured (docs/surface.md): a drop's Laplace jump "
            "holds within 2 % and its mode-2 period within 2-5 % at 10-20 spacings per radius, drops stay together "
            "for 4 periods or 20 ms at rest; but the corners of a lattice block (a square or cube of water) shoot "
            "particles out within 1 ms, the oscillation decays about twice as fast as water's viscosity alone makes "
            "it, and parasitic currents are ~1 % of the capillary speed. Sample drops with add_fluid_sphere.",
            stacklevel=3)
        self.normal = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.weight = wp.zeros(n, dtype=float, device=dev)
        self.curvature = wp.zeros(n, dtype=float, device=dev)
        self.air_pressure = wp.zeros(n, dtype=float, device=dev)

    def apply(self, ctx):
        s = self.solver
        nl = s.neighbors
        dev = s.device
        pressure = s.pipeline.get("pressure")
        pressure.weights(ctx)  # this substep's air coefficients (the pressure effect reuses them)
        self.launch(kernels.surface_normals, dim=s._n,
                    inputs=[ctx.x, nl.nbr, nl.n, nl.start, s._active, pressure.a_air, s._proto],
                    outputs=[self.normal, self.weight], device=dev)
        self.launch(kernels.surface_curvature, dim=s._n,
                    inputs=[ctx.x, nl.nbr, nl.n, nl.start, s._active, self.weight, self.normal, 1.0 / s.spacing,
                            s._proto],
                    outputs=[self.curvature], device=dev)
        self.launch(kernels.surface_pressure, dim=s._n,
                    inputs=[ctx.x, nl.nbr, nl.n, nl.start, s._active, s._material, self.sigma, self.weight,
                            self.curvature, s._proto],
                    outputs=[self.air_pressure], device=dev)
        if self.damping:
            self.launch(kernels.surface_viscosity, dim=s._n,
                        inputs=[ctx.x, ctx.v, nl.nbr, nl.n, nl.start, s._active, s._material, s._mat_viscosity,
                                self.mu_surface, self.weight, s._mass, s._proto, s._timer],
                        outputs=[s._v_star], device=dev)


class _ParticleSolids(Effect):
    """The model's other particles (peridynamic bodies, Newton cloth: every active particle that is not a fluid
    particle and collides) as moving solid samples of the fluid (``Config.particle_coupling``; docs/sph.md,
    "Particles of other solvers"). Each substep, before anything reads the neighbourhoods, the samples within the
    support of each fluid particle are listed (a second neighbour list: grid over the samples, queried by the fluid).
    The samples fill the neighbourhood like fluid, weighted by their sampling volume ``psi = (2 r / dx)^3`` (``r``:
    half the distance to the nearest fellow sample at set-up, at least the particle radius: a cloth closes the gaps
    of its grid; no false free surface beside a body), enter the divergence as ghosts moving with their own velocity (like the
    walls, no pressure unknown), and the fluid keeps ``boundary_clearance`` spacings plus the sample's radius from
    their centres (free slip). The reaction - the pressure push on each sample and the momentum the contact removes -
    is summed over the step and handed over by :meth:`SolverNonlocalSPH.collect_particle_forces` (lagged: the other
    solver applies it in its next step). Arrays: the sample list pool (``Config.max_solid_neighbors`` entries per
    particle), a weight and a force per particle.
    """

    name = "particle_solids"

    def __init__(self, solver, mask: np.ndarray):
        super().__init__(solver)
        n, dev, cfg = solver._n, solver.device, solver.config
        dx, dim = solver.spacing, cfg.dimension
        self.mask = wp.array(mask.astype(np.int32), dtype=wp.int32, device=dev)
        self.neighbors = NeighborList(n, cfg.max_solid_neighbors, dev)
        # each sample stands for the cell of its own lattice: half the distance to its nearest fellow sample (a cloth
        # particle's radius is its thickness; as a wall of samples it must close the gaps of its grid), at least its
        # radius
        near = NeighborList(n, 32, dev)
        near.build(solver.model.particle_q, self.mask, solver._world, 2.0 * dx)
        nd = wp.zeros(n, dtype=float, device=dev)
        wp.launch(kernels.nearest_distance, dim=n, inputs=[solver.model.particle_q, self.mask, near.nbr, near.n,
                                                            near.start], outputs=[nd], device=dev)
        radius = np.maximum(solver.model.particle_radius.numpy(), 0.5 * nd.numpy())
        self.sample_radius = wp.array(np.where(mask, radius, 0.0).astype(np.float32), dtype=float, device=dev)
        psi = np.where(mask, (2.0 * radius / dx) ** dim, 0.0)
        st = kernels.SolidSamples()
        st.count = int(np.count_nonzero(mask))
        st.nbr, st.start, st.n = self.neighbors.nbr, self.neighbors.start, self.neighbors.n
        st.psi = wp.array(psi.astype(np.float32), dtype=float, device=dev)
        st.radius = self.sample_radius
        self.samples = st
        self.reaction = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.area_scale = dx ** (dim - 1) / self._planar_sum(dx, solver.h, dim)

    @staticmethod
    def _planar_sum(dx: float, h: float, dim: int) -> float:
        """G: the normal pair sums ``sum_j w_ij (d_ij . n) / r_ij^2`` of one column of fluid lattice layers
        (heights dx, 2 dx, ...) over a half-space of samples (heights 0, -dx, ...), same spacing."""
        m = int(math.ceil(h / dx)) + 1
        g = np.arange(-m, m + 1) * dx
        if dim == 3:
            X, Y, Z = np.meshgrid(g, g, -np.arange(0, m + 1) * dx, indexing="ij")
        else:
            X, Z = np.meshgrid(g, -np.arange(0, m + 1) * dx, indexing="ij")
            Y = np.zeros_like(X)
        pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
        total = 0.0
        for k in range(1, m + 1):
            d = pts - np.array([0.0, 0.0, k * dx])
            r = np.linalg.norm(d, axis=1)
            w = pair_weight_np(r, h, dim)
            total += float(np.sum(w / r**2 * -d[:, 2]))
        return total

    def apply(self, ctx):
        s = self.solver
        self.neighbors.build(ctx.x, self.mask, s._world, s.h, launch=s.pipeline.launcher(self.name), query=s._active)

    def react(self, ctx):
        """After the pressure solve: the pressure push on the samples."""
        s = self.solver
        self.launch(kernels.solid_sample_reaction, dim=s._n,
                    inputs=[ctx.x, s._active, s._world, s._material, s._mat_density, s.model.gravity, s._pressure,
                            self.samples, s._proto, self.area_scale, s._timer],
                    outputs=[self.reaction], device=s.device)

    def collide(self, ctx):
        """After the advection: keep the fluid out of the samples."""
        s = self.solver
        self.launch(kernels.collide_solid_samples, dim=s._n,
                    inputs=[s._active, s._mass, self.samples, s._clearance, ctx.v],
                    outputs=[ctx.x, ctx.v, self.reaction], device=s.device)


class _Pressure(Effect):
    """Variational pressure projection (eq. 79-94), matrix-free Jacobi-preconditioned CG (:class:`~newton_nonlocal.core.pcg.PCG`, always on)."""

    name = "pressure"

    def __init__(self, solver):
        super().__init__(solver)
        n, dev = solver._n, solver.device
        self.alpha_hat = wp.zeros(n, dtype=float, device=dev)
        self.a_air = wp.zeros(n, dtype=float, device=dev)
        self.b_inv = wp.zeros(n, dtype=float, device=dev)
        self.rhs = wp.zeros(n, dtype=float, device=dev)
        self.diag_inv = wp.ones(n, dtype=float, device=dev)
        self.s = wp.zeros(n, dtype=float, device=dev)
        cfg = solver.config
        self.atol = cfg.density_tolerance * math.sqrt(max(solver.fluid_count, 1)) / cfg.dimension
        self.coupling = None  # the body_reaction effect, when the fluid pushes dynamic bodies
        self.air_pressure = wp.zeros(1, dtype=float, device=dev)  # placeholder; surface_tension links its own
        # Config.gravity_potential: the potential at each particle and at its free surface [Pa]
        m = n if solver._proto.rho_ref > 0.0 else 1
        self.phi = wp.zeros(m, dtype=float, device=dev)
        self.air_phi = wp.zeros(m, dtype=float, device=dev)
        self.has_air_pressure = 0
        self._weights_done = False
        groups, ngroups = world_groups(solver.model)  # one CG per world: worlds never see each other
        # without air (Config.free_surface = False) a constant pressure per world is in the operator's null space
        self.gauge = None
        if not cfg.free_surface:
            self.gauge = wp.zeros(ngroups, dtype=wp.vec2, device=dev)
            self._groups = groups if groups is not None else wp.zeros(1, dtype=wp.int32, device=dev)
            self._has_groups = 0 if groups is None else 1
        self.cg = PCG(n, dev, self._matvec, self.diag_inv, self.atol, cfg.max_pressure_iterations,
                      launch=solver.pipeline.launcher(self.name), rtol=cfg.relative_tolerance,
                      floor=1.0e-3 * self.atol, groups=groups, ngroups=ngroups)

    def _matvec(self, x, y, z, alpha, beta):
        s = self.solver
        nl = s.neighbors
        self.launch(
            kernels.pressure_matvec,
            dim=s._n,
            inputs=[s._x_ref, nl.nbr, nl.n, nl.start, s._active, s._proto, self.a_air, self.b_inv, x, y, z,
                    float(alpha), float(beta)],
            device=s.device,
        )
        if self.coupling is not None:
            self.coupling.matvec_add(x, z, alpha)

    def _remove_mean(self, v):
        s = self.solver
        self.gauge.zero_()
        self.launch(kernels.gauge_sum, dim=s._n, inputs=[s._active, self._groups, self._has_groups, v],
                    outputs=[self.gauge], device=s.device)
        self.launch(kernels.gauge_remove, dim=s._n, inputs=[s._active, self._groups, self._has_groups, self.gauge],
                    outputs=[v], device=s.device)

    def weights(self, ctx):
        """alpha_hat, the air coefficients and the density of this substep (once; the surface_tension effect,
        which runs first, needs the air coefficients too)."""
        if self._weights_done:
            return
        s = self.solver
        nl = s.neighbors
        self.launch(
            kernels.compute_weights,
            dim=s._n,
            inputs=[ctx.x, nl.nbr, nl.n, nl.start, s._active, s._world, s._material, s._mat_density, s._shapes,
                    s._proto, s._samples, s.model.gravity],
            outputs=[self.alpha_hat, self.a_air, self.b_inv, s._density, self.phi, self.air_phi, s._stats],
            device=s.device,
        )
        self._weights_done = True

    def apply(self, ctx):
        s = self.solver
        nl = s.neighbors
        dev = s.device
        self.weights(ctx)
        self._weights_done = False  # the next substep computes them again
        if self.coupling is not None:
            s._x_ref = ctx.x
            self.coupling.pre_rhs(self)
        self.launch(
            kernels.compute_rhs,
            dim=s._n,
            inputs=[ctx.x, s._v_star, nl.nbr, nl.n, nl.start, s._active, s._world, s._material, s._mat_density,
                    s._shapes, s._proto, self.alpha_hat, self.a_air, self.b_inv, s._density, s._pressure,
                    s._density_feedback, 1 if s.config.feedback_time == "cfl" else 0, float(s.config.warm_start),
                    self.air_pressure, self.has_air_pressure,
                    self.phi, self.air_phi, s._samples, s._timer],
            outputs=[self.rhs, self.diag_inv, self.s],
            device=dev,
        )
        s._x_ref = ctx.x
        if self.coupling is not None:
            self.coupling.pre_solve(self)
        if self.gauge is not None:
            self._remove_mean(self.rhs)
        self.cg.solve(self.rhs, self.s)
        if self.gauge is not None:
            self._remove_mean(self.s)
        self.launch(kernels.accumulate_iterations, dim=1, inputs=[self.cg.scalars, self.cg.iteration_slot, s._stats],
                    device=dev)
        if s.config.cavitation_threshold is not None and s.config.free_surface:
            self.launch(kernels.cavitate, dim=s._n,
                        inputs=[s._active, s._density, s._material, s._mat_density, float(s.config.cavitation_threshold),
                                self.air_pressure, self.has_air_pressure, self.phi, s._proto, s._timer],
                        outputs=[self.s], device=dev)
        self.launch(
            kernels.apply_pressure,
            dim=s._n,
            inputs=[ctx.x, s._v_star, nl.nbr, nl.n, nl.start, s._active, s._world, s._shapes, s._proto,
                    self.alpha_hat, self.a_air, self.b_inv, self.s, self.air_pressure, self.has_air_pressure,
                    self.phi, s.model.gravity, s._plane_axis, s._samples, s._timer],
            outputs=[ctx.v, s._pressure],
            device=dev,
        )
        ps = s.pipeline.get("particle_solids")
        if ps is not None:
            ps.react(ctx)


class _BodyReaction(Effect):
    """Two-way coupling with dynamic bodies (enabled only if a shape the fluid collides with belongs to a body with
    mass; ``Config.body_coupling``).

    Every substep the fluid's push on each body (wall pressure over wall area) is summed into the step's impulse,
    handed to the rigid solver by :meth:`SolverNonlocalSPH.collect_body_wrenches`. In the explicit mode (default)
    the bodies keep their twist during the step and, with ``Config.body_motion = "advance"`` (default), move with
    it: each substep sees them at the pose they reach at its end (kernels.bodies_at_substep_end). In the implicit mode a body on which only gravity acted in the
    last step moves, as the fluid sees it, with a proxy twist: it starts at ``body_qd``, gains the acceleration of
    the other forces every substep (estimated from the last step) and the fluid's impulse after every solve, and
    the pressure solve includes the body's response (implicit added mass: a light body yields instead of being
    kicked). In the implicit mode poses stay at the start of the step.
    """

    name = "body_reaction"

    def __init__(self, solver, implicit: bool):
        super().__init__(solver)
        self.implicit = implicit
        dev = solver.device
        nb = max(solver.model.body_count, 1)
        n = solver._n
        self.impulse = wp.zeros(nb, dtype=wp.spatial_vector, device=dev)
        self.sub_impulse = wp.zeros(nb, dtype=wp.spatial_vector, device=dev)
        self.advance = (not implicit) and solver.config.body_motion == "advance"
        self.pose = wp.zeros(nb, dtype=wp.transform, device=dev) if self.advance else None
        self.proxy_qd = wp.zeros(nb, dtype=wp.spatial_vector, device=dev)
        self.Y = wp.zeros(nb, dtype=wp.spatial_vector, device=dev)
        self.accel = wp.zeros(nb, dtype=wp.spatial_vector, device=dev)  # other forces / mass (estimated)
        # 1: the body yields inside the solve (implicit mode and nothing but gravity acted on it last step)
        self.free = wp.zeros(nb, dtype=wp.int32, device=dev)
        self.qd_prev = wp.zeros(nb, dtype=wp.spatial_vector, device=dev)
        self.impulse_prev = wp.zeros(nb, dtype=wp.spatial_vector, device=dev)
        self.step_prev = wp.zeros(1, dtype=float, device=dev)
        self.qd_start = wp.zeros(nb, dtype=wp.spatial_vector, device=dev)
        self.cb = wp.full(n, -1, dtype=wp.int32, device=dev)
        self.cn = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.crn = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.cw = wp.zeros(n, dtype=wp.vec2, device=dev)
        dx, dim = solver.spacing, solver.config.dimension
        t = solver._proto_table_np
        ds = np.linspace(0.0, solver.h, len(t))
        G = float(sum(np.interp((k + 0.5) * dx, ds, t[:, 2], right=0.0) for k in range(int(solver.h / dx) + 2)))
        self.area_scale = dx ** (dim - 1) / G

    def pre_rhs(self, pressure):
        """After the weights, before the right-hand side sees the bodies' velocities: the other forces of the
        substep and the pressure-independent part of the fluid's push on the proxies; per-particle coupling data."""
        s = self.solver
        m = s.model
        nl = s.neighbors
        if self.implicit:
            self.launch(kernels.proxy_accelerate, dim=m.body_count, inputs=[self.accel, self.free, s._timer],
                        outputs=[self.proxy_qd], device=s.device)
        self.launch(kernels.coupling_setup, dim=s._n,
                    inputs=[s._x_ref, nl.nbr, nl.n, nl.start, s._active, s._world, s._shapes, s._proto,
                            pressure.alpha_hat, pressure.a_air, m.body_inv_mass, s._material, s._mat_density,
                            m.gravity, self.area_scale, s._timer],
                    outputs=[self.cb, self.cn, self.crn, self.cw, self.impulse, self.sub_impulse], device=s.device)
        self._to_proxy()

    def pre_solve(self, pressure):
        """After the right-hand side: the body term of the Jacobi preconditioner."""
        if not self.implicit:
            return
        s = self.solver
        m = s.model
        self.launch(kernels.coupling_diag, dim=s._n,
                    inputs=[self.cb, self.crn, self.cw, self.free, m.body_inv_mass, m.body_inv_inertia, s._shapes],
                    outputs=[pressure.diag_inv], device=s.device)

    def _to_proxy(self):
        s = self.solver
        m = s.model
        if not self.implicit:
            self.sub_impulse.zero_()
            return
        self.launch(kernels.proxy_impulse, dim=m.body_count,
                    inputs=[m.body_inv_mass, m.body_inv_inertia, s._shapes, self.free, self.sub_impulse],
                    outputs=[self.proxy_qd], device=s.device)

    def matvec_add(self, x, z, alpha):
        if not self.implicit:
            return
        s = self.solver
        m = s.model
        self.Y.zero_()
        self.launch(kernels.coupling_reduce, dim=s._n, inputs=[x, self.cb, self.cn, self.crn, self.cw, self.free],
                    outputs=[self.Y], device=s.device)
        self.launch(kernels.coupling_matvec_add, dim=s._n,
                    inputs=[self.Y, self.cb, self.cn, self.crn, self.cw, self.free, m.body_inv_mass,
                            m.body_inv_inertia, s._shapes, float(alpha)], outputs=[z], device=s.device)

    def apply(self, ctx):
        s = self.solver
        self.launch(kernels.coupling_impulse, dim=s._n,
                    inputs=[s._pressure, self.cb, self.cn, self.crn, self.cw, s._timer],
                    outputs=[self.impulse, self.sub_impulse], device=s.device)
        self._to_proxy()


class _CapillaryWaves(Effect):
    """Capillary waves on the fluid surface (``Config.capillary_waves``; thesis 4.5, eq. 102-109; docs/surface.md,
    "Capillary waves"). Needs surface tension: its surface layer, normals and sigma.

    A relative wave density ``u`` (the thesis' rho_hat / rho) obeys the damped wave equation of eq. (102)-(103),
    ``u'' = c0^2 Lap_s (u - s) + nu Lap_s u'``, integrated with the implicit Newmark scheme of eq. (105)-(107)
    (unconditionally stable; one SPD solve per substep, matrix-free CG). Unlike the thesis, which solves it in the
    whole volume and smooths the interior strongly (eq. 103-104), ``Lap_s`` is the surface Laplacian on the surface
    layer (kernels.wave_prepare): measured, the volume version let the interior reach the surface amplitude within
    0.1 s, and a stronger interior smoothing turned the wave into diffusion (docs/surface.md). The source ``s`` is
    the particle's surface free energy per volume over ``rho c0^2`` (eq. 108, from the physical sigma): where the
    surface grows (particles join the layer) waves leave (eq. 109). The waves do not move particles; they displace
    the rendered surface (:meth:`SolverNonlocalSPH.wave_heights`, :meth:`SolverNonlocalSPH.surface_mesh`, eq. 135).
    Arrays: five floats per particle (20 B); the right-hand side, preconditioner and CG work arrays are borrowed from
    the pressure solve, whose values are dead by then.
    """

    name = "capillary_waves"

    def __init__(self, solver, surface, c0: float):
        super().__init__(solver)
        n, dev, cfg = solver._n, solver.device, solver.config
        self.c0 = float(c0)
        self.nu = float(cfg.wave_damping) * self.c0 * solver.spacing
        self.surface = surface
        self.u = wp.zeros(n, dtype=float, device=dev)
        self.u_dot = wp.zeros(n, dtype=float, device=dev)
        self.y = wp.zeros(n, dtype=float, device=dev)
        self.mass = wp.ones(n, dtype=float, device=dev)
        self.source = wp.zeros(n, dtype=float, device=dev)
        self.init = wp.zeros(1, dtype=wp.int32, device=dev)
        pressure = solver.pipeline.get("pressure")
        self.rhs, self.diag_inv = pressure.rhs, pressure.diag_inv
        self.cg = PCG(n, dev, self._matvec, self.diag_inv, 1.0e18, cfg.max_wave_iterations,
                      launch=solver.pipeline.launcher(self.name), rtol=cfg.wave_tolerance, btol=1.0e-6,
                      share=pressure.cg, groups=pressure.cg.groups if pressure.cg.ngroups > 1 else None,
                      ngroups=pressure.cg.ngroups)

    def _matvec(self, x, y, z, alpha, beta):
        s = self.solver
        nl = s.neighbors
        self.launch(kernels.wave_matvec, dim=s._n,
                    inputs=[s._x_ref, nl.nbr, nl.n, nl.start, s._active, self.surface.weight, self.mass, self.c0,
                            self.nu, s._proto, s._timer, x, y, float(alpha), float(beta)],
                    outputs=[z], device=s.device)

    def apply(self, ctx):
        s = self.solver
        nl = s.neighbors
        dev = s.device
        st = self.surface
        s._x_ref = ctx.x
        self.launch(kernels.wave_prepare, dim=s._n,
                    inputs=[ctx.x, nl.nbr, nl.n, nl.start, s._active, st.weight, st.normal, s._material,
                            s._mat_density, st.sigma, self.c0, float(s.config.wave_source), s._proto, self.init],
                    outputs=[self.mass, self.source, self.u], device=dev)
        self.launch(kernels.wave_rhs, dim=s._n,
                    inputs=[ctx.x, nl.nbr, nl.n, nl.start, s._active, st.weight, self.mass, self.source, self.u,
                            self.u_dot, self.c0, self.nu, s._proto, s._timer],
                    outputs=[self.rhs, self.diag_inv], device=dev)
        wp.copy(self.y, self.u_dot)
        self.cg.solve(self.rhs, self.y)
        self.launch(kernels.wave_commit, dim=s._n, inputs=[s._active, st.weight, self.y, s._timer],
                    outputs=[self.u, self.u_dot, self.init], device=dev)


class _Advect(Effect):
    """Position update and solid projection with swept (sphere-traced) collision (always on)."""

    name = "advect"

    def apply(self, ctx):
        s = self.solver
        self.launch(
            kernels.advect_and_collide,
            dim=s._n,
            inputs=[s._active, s._world, s._shapes, s._proto, s._clearance, s._plane_axis, s._timer],
            outputs=[ctx.x, ctx.v, s._stats],
            device=s.device,
        )
        ps = s.pipeline.get("particle_solids")
        if ps is not None:
            ps.collide(ctx)


class _Redistribution(Effect):
    """Position-based particle redistribution after the advection (``Config.redistribution > 0``; thesis remark
    after fig. 22): particles move down the asymmetry of their neighbourhood, tangentially at free surfaces."""

    name = "redistribution"

    def __init__(self, solver):
        super().__init__(solver)
        self.shift = wp.zeros(solver._n, dtype=wp.vec3, device=solver.device)

    def apply(self, ctx):
        s = self.solver
        nl = s.neighbors
        pr = s.pipeline.get("pressure")
        self.launch(kernels.redistribution_shift, dim=s._n,
                    inputs=[ctx.x, nl.nbr, nl.n, nl.start, s._active, s._world, s._shapes, s._proto, pr.a_air,
                            float(s.config.redistribution), s._plane_axis, s._samples],
                    outputs=[self.shift], device=s.device)
        self.launch(kernels.apply_shift, dim=s._n,
                    inputs=[s._active, s._world, s._shapes, s._proto, s._clearance, self.shift],
                    outputs=[ctx.x, ctx.v], device=s.device)


@dataclass
class _Ctx:
    x: wp.array
    v: wp.array
    f: wp.array


class SolverNonlocalSPH(SolverBase, CouplerHooks):
    """Incompressible SPH with the nonlocal (pair-staggered) variational pressure projection.

    Implements He 2017, ch. 4.3: mass and velocity are redistributed onto particle pairs (eq. 79-82), the
    pressure projection minimises the kinetic energy of the pairs (eq. 81) and gives a symmetric positive
    definite system (eq. 83-84) that is solved matrix-free with Jacobi-preconditioned CG. Free surfaces are
    handled semi-analytically with a prototype particle (eq. 84-85) and solid boundaries through the signed
    distance of every Newton shape that collides with particles (eq. 86-94) - no boundary or air particles.

    Each :meth:`step` advances one *frame* ``dt`` in CFL-limited substeps chosen on the device (no host
    round trip; the whole step can be captured in a CUDA graph). Per substep the pipeline runs
    :attr:`active_effects` in order: [``mixing``] -> ``forces`` -> [``viscosity``] -> [``surface_tension``] ->
    ``pressure`` -> [``body_reaction``] -> [``capillary_waves``] -> ``advect`` -> [``redistribution``].

    Several fluids can share a scene: each particle has its material's rest density and viscosity (immiscible:
    the default, interfaces stay sharp), and fluids whose materials both have ``diffusivity > 0`` mix by Fick's
    law (effect ``mixing``; :meth:`volume_fractions`).

    Fluid particles are the model particles with a material (``model.sph.material >= 0``), created by the
    authoring helpers (:func:`newton_nonlocal.add_fluid_box` ...). Spacing is twice the particle radius.

    Args:
        model: the Newton model (after :meth:`register_custom_attributes` and authoring).
        config: solver options, see :class:`SolverNonlocalSPH.Config`.

    Raises:
        ValueError: no fluid particles, non-uniform spacing, NaN positions, fluid inside a solid, unsupported
            colliding shape type, invalid config values - each message names the culprit.
    """

    @dataclass
    class Config:
        """Options of :class:`SolverNonlocalSPH` (accuracy knobs are marked; see docs/accuracy.md)."""

        dimension: int = 3
        """3, or 2 for a planar simulation in the plane normal to ``plane_axis`` (2D kernel normalisation)."""
        plane_axis: int = 1
        """2D only: the axis (0, 1, 2 = x, y, z) normal to the simulation plane; that velocity stays zero."""
        periodic: tuple | None = None
        """Periodic domain: per axis (x, y, z) either ``(lower, upper)`` [m], along which the fluid wraps around
        (pairs across the seam interact at their nearest image; positions are kept in ``[lower, upper)``), or None
        (open). E.g. ``((0.0, 1.0), None, None)``: a channel periodic in x. A period must hold at least 3 kernel
        supports, and a lattice fills it without a seam when the period is a whole number of spacings. Solids are
        not wrapped (author them over the whole period), and particle coupling (effect ``particle_solids``)
        does not support it. None: open along every axis (default)."""
        no_slip: bool = True
        """Viscous fluids stick to solids: each solid within the support adds the viscous pull of ghosts behind it
        that carry the velocity extrapolated through the wall (Morris, Fox & Zhu 1997; kernels.wall_viscosity),
        so the fluid's velocity meets the solid's at its surface (validated by Poiseuille and Couette flow, card 5).
        The push on dynamic bodies is part of their reaction. False: free slip (only the pressure acts at walls).
        Nothing runs without a material with ``viscosity > 0``."""
        free_surface: bool = True
        """Whether the fluid may meet air: a particle whose neighbourhood is not filled by fluid and solids misses
        that part to air (the p = 0 Dirichlet condition of eq. 84). False: the fluid fills its domain (a periodic box,
        a channel full between walls, a closed full container), so no particle sees air; a sparse neighbourhood is
        then only a sparse neighbourhood. Measured on the Taylor-Green vortex (card 4, docs/sph.md): with air, the
        1 % neighbourhood deficits of a stretched interior lattice acted as air, and the vortex blew up within 0.2 s;
        without (and with ``redistribution=0.3``) its amplitude decays within 2.5 % of the closed-form rate. Without
        air a constant pressure per world solves the homogeneous problem: the solver removes the right-hand side's
        mean per world before each solve and the pressure's after it, and cavitation is off."""
        support_ratio: float = 2.2
        """Accuracy knob: kernel support radius h divided by the particle spacing."""
        density_tolerance: float = 1.0e-3
        """Accuracy knob: the pressure solve stops when the RMS predicted relative density error of the substep
        is below this. A systematic error smaller than this per substep (a column at rest in its first substep,
        the slow expansion of a rotating patch) is not corrected until it has accumulated to the tolerance;
        use 1e-5 or less for scenes at rest or in tension (measured, docs/sph.md and docs/benchmarks.md)."""
        relative_tolerance: float = 0.1
        """Accuracy knob: the solve also reduces its initial residual by this factor (0: off), whichever of the
        two criteria is tighter (never below 1e-3 x the absolute one). Catches systematic errors smaller than
        ``density_tolerance`` per substep (a resting column's first substep, a rotating patch)."""
        max_pressure_iterations: int = 100
        """Accuracy knob: cap on CG iterations per substep."""
        gravity_potential: bool = False
        """Solve for the modified pressure ``p' = p - rho_ref g . (x - x_ref)`` (``rho_ref``: the density of the most
        common fluid; ``x_ref``: the fluid's initial centroid) instead of adding ``g dt`` to every velocity: gravity
        then enters where the air is (each air ghost of the mirrored Dirichlet carries the potential at its
        midpoint), and a fluid at rest is an exact discrete equilibrium for any particle arrangement (a constant
        ``p'`` has no pair gradient). Measured (docs/sph.md, "Tank at rest", item 6): a closed 2D box full of water
        stays at 2.2e-4 m/s after 1 s (default formulation: 0.25 m/s); the linearised substep at rest has no growing
        mode (default: 3.9 /s at 5 ms). It does not hold an open tank at rest (the free surface keeps the growth),
        and with it as the default three coupling and wave tests left their bands, so it is opt-in. Fluids of other
        densities keep ``(1 - rho_ref / rho) g`` as a body force; periodic axes keep their gravity (a potential would
        jump across the period); with ``body_coupling = "implicit"`` or without gravity it is off. The reported
        pressure is always the physical one. Cost: one more float per particle stored twice (8 B) and, for surface
        particles, the solids' gradient sum once more per substep."""
        density_feedback: float | None = None
        """Fraction of the measured compression removed per substep (0: divergence-free projection only; with
        ``feedback_time = "cfl"`` per advective CFL step). None (default): 1.0, or 0.0 when surface tension runs: its
        capillary substeps are far shorter than the CFL step, and removing a drop's sampling compression in one of
        them kicks with compression x dx / dt (measured on a 2D water drop, docs/surface.md)."""
        feedback_time: str = "substep"
        """Over what time ``density_feedback`` removes its fraction of the compression. ``"substep"`` (default): each
        substep. ``"cfl"``: the advective CFL step ``cfl dx / (|v|max + sqrt(g dx))``, a substep of length ``dt``
        removing the share ``dt / dt_cfl``, so the correction's velocity (about ``compression x dx / dt_cfl``) does not
        grow when viscosity, mixing or capillary waves make the substep shorter. Measured (docs/sph.md, "Tank at
        rest", item 7): a creeping channel flow (card 5) runs within its bands with the default feedback only with
        ``"cfl"`` (per substep the pump turns float32 round-off into noise of ~10 % of the flow); the Taylor-Green
        vortex's spurious speed drops from 0.022 to 0.006 m/s, but with ``density_feedback = 0.3`` or without
        redistribution its compression is no longer held and it reaches NaN at 50 across (finite per substep)."""
        cavitation_threshold: float | None = 0.15
        """A particle whose density estimate is more than this fraction below rest (spray, a fragmenting sheet: the
        fluid is no longer a continuum there; also the outermost free-surface layer, whose kernel sum the air cuts
        and whose pressure the air Dirichlet condition holds near 0 anyway) holds no tension: its pressure is
        clamped to >= 0 after the solve. Tension in coherent fluid (density near rest) is kept, as the thesis
        requires; the one-step hydrostatic check is unchanged to all digits. Without it (None), a splashing 3D dam
        break pulls such particles apart at up to -280 kPa and shoots them out at 15-36 m/s (front speed ~5 m/s;
        measured, docs/sph.md); with 0.15 the fastest particle stays at 5.5 m/s."""
        redistribution: float = 0.0
        """Strength of the position-based particle redistribution after each substep (effect ``redistribution``;
        0: off, the default): each particle moves by ``-redistribution (S_b + S_s) / A_0`` (its neighbourhood's
        asymmetry, tangentially near free surfaces, at most 0.1 spacing per substep); velocities are unchanged.
        0.3 keeps a tank at rest bounded (2D, 20 deep: RMS 0.085 m/s at 1 s instead of 0.57 m/s and growing);
        not the default because the bundled dam break's light crates (explicit coupling) were thrown out with it
        (measured, docs/sph.md)."""
        warm_start: bool = True
        """Start each pressure solve from the previous substep's pressure."""
        cfl: float = 0.4
        """Accuracy knob: substep dt <= cfl * spacing / (|v|max + sqrt(|g| spacing))."""
        surface_damping: float = 0.08
        """Stability knob (surface tension only): the viscosity of pairs in the surface layer is raised to at least
        ``surface_damping * sqrt(rho sigma dx)`` [Pa s], i.e. the Ohnesorge number of the shortest resolved
        capillary wave is kept at or above this (0: off). Measured on a 2D water drop, R = 20 dx, 1.6 periods
        (``benchmarks/surface_tension.py``): 0 and 0.02 burst; 0.04 / 0.08 / 0.16 give period errors of 3.7 / 2.5
        / 2.1 %. Its price: the drop's oscillation decays about twice as fast as water's viscosity alone makes it
        (docs/surface.md)."""
        capillary_cfl: float = 0.5
        """Accuracy knob (surface tension only): substep dt <= capillary_cfl * sqrt(rho dx^3 / (2 pi sigma)), the
        period of the shortest capillary wave the particles resolve (Brackbill et al. 1992 use 1). Measured on the
        same drop: 0.125 / 0.25 / 0.5 / 1 give period errors of 5.6 / 3.5 / 2.5 / 2.0 % and Laplace errors of
        0.3 / 1.1 / 1.5 / 1.8 % at 1379 / 770 / 417 / 256 wall s per simulated s (2-core CPU); with
        ``surface_damping = 0.04`` a shorter substep burst earlier (docs/surface.md)."""
        capillary_waves: bool = False
        """Run the ``capillary_waves`` effect (thesis 4.5, eq. 102-109): a wave density on the particles, excited
        where the surface free energy changes, travelling along the surface at ``wave_speed``; it displaces the
        rendered surface (:meth:`SolverNonlocalSPH.wave_heights`, :meth:`SolverNonlocalSPH.surface_mesh`), not the
        particles. Needs a fluid material with ``surface_tension > 0`` (the source is its surface energy)."""
        wave_speed: float | None = None
        """Capillary waves: propagation speed c0 [m/s] of eq. (102). None: the phase speed of the shortest capillary
        wave the particles resolve, ``sqrt(2 pi sigma / (rho lambda))`` at ``lambda = 4 spacings`` (largest
        ``sigma / rho`` of the materials). Real capillary waves are dispersive (longer ones are slower); the thesis'
        model, and this one, give all wavelengths one speed."""
        wave_damping: float = 0.02
        """Capillary waves: the smoothing ``nu`` of eq. (103) on the surface, in units of ``wave_speed * spacing``
        [m^2/s] (a wave of 10 spacings loses about 4 % per period with 0.02)."""
        wave_source: float = 1.0
        """Capillary waves: gain on the source (the surface free energy per volume, eq. 108-109); 0: waves only from
        an initial wave field."""
        wave_tolerance: float = 1.0e-3
        """Accuracy knob (capillary waves): the wave solve reduces its residual by this factor each substep."""
        max_wave_iterations: int = 50
        """Cap on CG iterations of the wave solve per substep."""
        max_substeps: int = 64
        """Cap on substeps per step; at the cap the remaining frame time is split evenly (reported)."""
        boundary_clearance: float = 0.5
        """Distance, in spacings, that particle centres keep from solid surfaces."""
        body_coupling: str = "explicit"
        """How the fluid pushes dynamic bodies (effect ``body_reaction``; see :meth:`collect_body_wrenches`):
        ``"explicit"`` (default): bodies keep their twist during the step (and move with it, ``body_motion``) and the
        reaction is handed back (the lagged loop of Newton's MPM coupling example); right for bodies that rest on something, are pressed
        against walls or held by joints; a light free body held at its pose (``body_motion="hold"``) is kicked out
        (measured: a 4 kg box hit by a 40 kg blob reached 12 m/s; moving with ``"advance"``: 1.21 m/s, 3.9 % of the
        momentum lost). ``"implicit"`` (experimental): a body on which
        nothing but gravity acted in the last step yields inside the pressure solve (implicit added mass): stable
        for free floating and falling bodies, but crates jammed against a wall in the bundled dam break were
        thrown out after ~1.5 s. ``"none"``: bodies push the fluid, the fluid does not push back."""
        body_motion: str = "advance"
        """Explicit coupling only: where the fluid sees a dynamic body during a step. ``"advance"`` (default): moving
        at its start-of-step twist, at the pose of the end of each substep; ``"hold"``: at its start-of-step pose
        (with its twist as the wall velocity), which let light free bodies be kicked out (measured, docs/sph.md,
        "Two-way coupling")."""
        particle_coupling: bool = True
        """See the model's other particles (peridynamic bodies, Newton cloth: active, colliding particles that are not
        fluid) as moving solid samples and push them back (effect ``particle_solids``; the reaction is handed over by
        :meth:`SolverNonlocalSPH.collect_particle_forces`). 3D only. Off: the fluid ignores them."""
        max_solid_neighbors: int = 16
        """Pool capacity of the solid-sample lists, as the largest *mean* count per model particle (a fluid particle
        beside a body sees up to ~24 samples of its own spacing; most see none)."""
        max_neighbors: int | None = None
        """Neighbour pool capacity, as the largest *mean* neighbour count per particle (default 48 in 3D, 18 in
        2D: 1.5x the 32 / 12 lattice neighbours at the default support_ratio 2.2, scaled by (support_ratio / 2.2)^dim
        otherwise); a particle may hold more as long as the mean fits. Entries that did not fit are reported
        (``stats()["neighbor_overflow"]``). Before the shared pool, fixed per-particle lists of 48 overflowed
        in a splashing 3D dam break at support_ratio 2.2: up to 54 neighbours, see docs/benchmarks.md)."""

        def validate(self):
            def bad(name, msg):
                raise ValueError(f"SolverNonlocalSPH.Config.{name} = {getattr(self, name)!r}: {msg}")

            if self.dimension not in (2, 3):
                bad("dimension", "must be 2 or 3")
            if self.plane_axis not in (0, 1, 2):
                bad("plane_axis", "must be 0, 1 or 2")
            if not (1.5 <= self.support_ratio <= 4.0):
                bad("support_ratio", "must be in [1.5, 4] spacings")
            if not (self.density_tolerance > 0.0 and math.isfinite(self.density_tolerance)):
                bad("density_tolerance", "must be a positive relative density error (e.g. 1e-3 = 0.1 %)")
            if not (0.0 <= self.relative_tolerance < 1.0):
                bad("relative_tolerance", "must be in [0, 1) (0 switches it off)")
            if self.max_pressure_iterations < 1:
                bad("max_pressure_iterations", "must be >= 1")
            if self.density_feedback is not None and not (0.0 <= self.density_feedback <= 1.0):
                bad("density_feedback", "must be in [0, 1]")
            if self.feedback_time not in ("substep", "cfl"):
                bad("feedback_time", 'must be "substep" or "cfl"')
            if self.cavitation_threshold is not None and not (0.0 < self.cavitation_threshold < 1.0):
                bad("cavitation_threshold", "must be in (0, 1) (a relative under-density) or None")
            if not (0.0 < self.cfl <= 1.0):
                bad("cfl", "must be in (0, 1]")
            if not (0.0 <= self.surface_damping <= 1.0):
                bad("surface_damping", "must be in [0, 1] (a grid-scale Ohnesorge number; 0 switches it off)")
            if not (0.0 < self.capillary_cfl <= 1.0):
                bad("capillary_cfl", "must be in (0, 1]")
            if self.wave_speed is not None and not (self.wave_speed > 0.0 and math.isfinite(self.wave_speed)):
                bad("wave_speed", "must be a positive speed [m/s] or None (the capillary speed at 4 spacings)")
            if not (0.0 <= self.wave_damping <= 100.0):
                bad("wave_damping", "must be in [0, 100], in units of wave_speed x spacing")
            if not (0.0 <= self.wave_source <= 1.0e3):
                bad("wave_source", "must be in [0, 1000] (a gain; 1 = the surface free energy itself)")
            if not (0.0 < self.wave_tolerance < 1.0):
                bad("wave_tolerance", "must be in (0, 1) (a residual reduction factor)")
            if self.max_wave_iterations < 1:
                bad("max_wave_iterations", "must be >= 1")
            if self.max_substeps < 1:
                bad("max_substeps", "must be >= 1")
            if not (0.0 < self.boundary_clearance <= 1.0):
                bad("boundary_clearance", "must be in (0, 1] spacings")
            if self.body_coupling not in ("implicit", "explicit", "none"):
                bad("body_coupling", "must be 'implicit', 'explicit' or 'none'")
            if self.body_motion not in ("hold", "advance"):
                bad("body_motion", "must be 'hold' or 'advance'")
            if not (0.0 <= self.redistribution <= 1.0):
                bad("redistribution", "must be in [0, 1] (0 switches it off)")
            if self.max_solid_neighbors < 1:
                bad("max_solid_neighbors", "must be >= 1")
            if self.max_neighbors is not None and self.max_neighbors < 4:
                bad("max_neighbors", "must be >= 4")
            if self.periodic is not None:
                if not isinstance(self.periodic, (tuple, list)):
                    bad("periodic", "must be a tuple of three axes (x, y, z), each (lower, upper) [m] or None")
                spans = tuple(self.periodic)
                if len(spans) != 3:
                    bad("periodic", "must give three axes (x, y, z), each (lower, upper) [m] or None")
                for a, span in enumerate(spans):
                    if span is None:
                        continue
                    if (not isinstance(span, (tuple, list)) or len(span) != 2
                            or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in span)
                            or not span[1] > span[0]):
                        bad("periodic", f"axis {a}: must be (lower, upper) with finite lower < upper [m], or None")
                    if self.dimension == 2 and a == self.plane_axis:
                        bad("periodic", f"axis {a} is the 2D plane's normal (plane_axis); it cannot be periodic")

    # ------------------------------------------------------------------ attributes
    @classmethod
    def register_custom_attributes(cls, builder: ModelBuilder) -> None:
        """Declare the ``sph`` namespace on ``builder`` (idempotent). Call before adding fluid.

        - frequency ``sph:material`` with ``sph:material_density`` [kg/m^3], ``sph:material_viscosity`` [Pa s],
          ``sph:material_surface_tension`` [N/m] and ``sph:material_diffusivity`` [m^2/s];
        - per particle ``sph:material`` (int32, -1 = not a fluid particle, offset by ``replicate``);
        - per particle state outputs ``sph:density`` [kg/m^3] and ``sph:pressure`` [Pa].
        """
        if f"{NAMESPACE}:material" in builder.custom_attributes:
            return
        CA = ModelBuilder.CustomAttribute
        F = Model.AttributeFrequency
        A = Model.AttributeAssignment
        builder.add_custom_frequency(ModelBuilder.CustomFrequency(name="material", namespace=NAMESPACE))
        builder.add_custom_attribute(
            CA(name="material_density", frequency=f"{NAMESPACE}:material", dtype=wp.float32, namespace=NAMESPACE)
        )
        builder.add_custom_attribute(
            CA(name="material_viscosity", frequency=f"{NAMESPACE}:material", dtype=wp.float32, namespace=NAMESPACE)
        )
        builder.add_custom_attribute(
            CA(name="material_surface_tension", frequency=f"{NAMESPACE}:material", dtype=wp.float32,
               namespace=NAMESPACE)
        )
        builder.add_custom_attribute(
            CA(name="material_diffusivity", frequency=f"{NAMESPACE}:material", dtype=wp.float32, namespace=NAMESPACE)
        )
        builder.add_custom_attribute(
            CA(name="material", frequency=F.PARTICLE, dtype=wp.int32, namespace=NAMESPACE, default=-1,
               references=f"{NAMESPACE}:material")
        )
        for name in ("density", "pressure"):
            builder.add_custom_attribute(
                CA(name=name, frequency=F.PARTICLE, dtype=wp.float32, namespace=NAMESPACE, assignment=A.STATE)
            )

    # ------------------------------------------------------------------ set-up
    def __init__(self, model: Model, config: SolverNonlocalSPH.Config | None = None):
        super().__init__(model)
        self.config = cfg = config if config is not None else SolverNonlocalSPH.Config()
        cfg.validate()
        ns = getattr(model, NAMESPACE, None)
        if ns is None or not hasattr(ns, "material"):
            raise ValueError(
                "SolverNonlocalSPH: the model has no 'sph' attributes; call "
                "SolverNonlocalSPH.register_custom_attributes(builder) before adding fluid"
            )
        dev = self.device
        self._n = n = model.particle_count
        material = ns.material.numpy() if n else np.zeros(0, np.int32)
        flags = model.particle_flags.numpy() if n else np.zeros(0, np.int32)
        fluid = (material >= 0) & ((flags & 1) != 0)
        self.fluid_count = int(np.count_nonzero(fluid))
        if self.fluid_count == 0:
            raise ValueError(
                "SolverNonlocalSPH: the model has no fluid particles; add fluid with newton_nonlocal.add_fluid_box(...)"
                + entry_hint(model)
            )
        q = model.particle_q.numpy()
        bad = np.where(fluid & ~np.all(np.isfinite(q), axis=1))[0]
        if len(bad):
            raise ValueError(f"SolverNonlocalSPH: fluid particle {int(bad[0])} has a non-finite position {q[bad[0]]}")
        qd = model.particle_qd.numpy()
        bad = np.where(fluid & ~np.all(np.isfinite(qd), axis=1))[0]
        if len(bad):
            raise ValueError(f"SolverNonlocalSPH: fluid particle {int(bad[0])} has a non-finite velocity {qd[bad[0]]}")
        radius = model.particle_radius.numpy()[fluid]
        self.spacing = dx = float(2.0 * np.max(radius))
        if not (dx > 0.0) or np.min(radius) < 0.999 * np.max(radius):
            raise ValueError(
                f"SolverNonlocalSPH: fluid particles must share one spacing (2 x radius); radii span "
                f"[{np.min(radius)}, {np.max(radius)}] m"
            )
        mat_density = ns.material_density.numpy()
        mat_visc = ns.material_viscosity.numpy()
        used = np.unique(material[fluid])
        if np.any(used >= len(mat_density)):
            raise ValueError("SolverNonlocalSPH: a particle references an unknown sph material row")
        if cfg.dimension == 2:
            ys = q[fluid, cfg.plane_axis]
            if np.ptp(ys) > 1e-6 * max(dx, 1.0):
                raise ValueError(
                    f"SolverNonlocalSPH: 2D mode needs every fluid particle in one plane normal to axis "
                    f"{cfg.plane_axis}; coordinates span {np.ptp(ys)} m (author with dimension=2)"
                )
        elif int(np.sum(fluid)) > 1:
            flat = [a for a in range(3) if np.ptp(q[fluid, a]) <= 1e-6 * max(dx, 1.0)]
            if flat:
                warnings.warn(
                    f"SolverNonlocalSPH: every fluid particle lies in one plane normal to axis {flat[0]} (a 2D "
                    "lattice?) but Config.dimension = 3: a one-layer 3D fluid has no pressure support across that "
                    "plane (measured: the 2D tank of scenes.hydrostatic_tank_2d falls freely); for a 2D scene set "
                    "Config(dimension=2)", stacklevel=2)
        self.h = h = cfg.support_ratio * dx
        alpha0, A0, w0, table = prototype_tables(dx, h, cfg.dimension)
        proto = kernels.Prototype()
        proto.h, proto.dx, proto.dim = h, dx, cfg.dimension
        proto.alpha0, proto.A0, proto.w0 = alpha0, A0, w0
        proto.table = wp.array(table.astype(np.float32), dtype=wp.vec4, device=dev)
        self._proto_table_np = table
        proto.eps = 0.01 * dx
        proto.free_surface = 1 if cfg.free_surface else 0
        proto.visc_scale = viscosity_scale(dx, h, cfg.dimension)
        has_visc = bool(np.any(mat_visc[used] > 0.0))
        proto.visc_table = wp.array((wall_viscosity_table(dx, h, cfg.dimension) if has_visc and cfg.no_slip
                                     else np.zeros(2)).astype(np.float32), dtype=float, device=dev)
        self._cells = None  # open domain
        proto.period, proto.lo, proto.periodic = wp.vec3(0.0), wp.vec3(0.0), 0
        proto.rho_ref, proto.gmask, proto.xref = 0.0, wp.vec3(0.0), wp.vec3(0.0)
        if cfg.periodic is not None and any(span is not None for span in cfg.periodic):
            try:
                self._cells = periodic_cells(h, cfg.periodic)
            except ValueError as e:
                raise ValueError(f"SolverNonlocalSPH.Config.periodic = {cfg.periodic!r}: {e} (h = support_ratio x "
                                 "spacing)") from None
            proto.period, proto.lo, proto.periodic = self._cells.period, self._cells.lo, 1
            for a, span in enumerate(cfg.periodic):
                if span is None:
                    continue
                out = np.where(fluid & ((q[:, a] < span[0]) | (q[:, a] >= span[1])))[0]
                if len(out):
                    raise ValueError(
                        f"SolverNonlocalSPH: fluid particle {int(out[0])} at {q[out[0]]} lies outside the periodic "
                        f"span {tuple(span)} of axis {a} (Config.periodic); author the fluid inside [lower, upper)")
        self._proto = proto
        self._shapes, self._shape_ids = build_shape_set(model, solver_name="SolverNonlocalSPH")
        g = model.gravity.numpy()
        self._g_mag = float(np.max(np.linalg.norm(g, axis=1))) if len(g) else 0.0
        if cfg.gravity_potential and cfg.body_coupling != "implicit" and self._g_mag > 0.0:
            # the hydrostatic pressure of the most common fluid moves into the unknown (Config.gravity_potential)
            counts = np.bincount(material[fluid])
            proto.rho_ref = float(mat_density[int(np.argmax(counts))])
            mask = [0.0 if (cfg.periodic is not None and cfg.periodic[a] is not None) else 1.0 for a in range(3)]
            proto.gmask = wp.vec3(*mask)
            proto.xref = wp.vec3(*np.mean(q[fluid], axis=0).astype(np.float64))
        nu = mat_visc[used] / mat_density[used]
        self._nu_max = float(np.max(nu)) if len(nu) else 0.0
        mat_sigma = (ns.material_surface_tension.numpy() if hasattr(ns, "material_surface_tension")
                     else np.zeros(len(mat_density), np.float32))
        self._st_max = float(np.max(mat_sigma[used] / mat_density[used])) if len(used) else 0.0
        fb = cfg.density_feedback
        self._density_feedback = float(fb) if fb is not None else (0.0 if self._st_max > 0.0 else 1.0)
        self._clearance = cfg.boundary_clearance * dx
        self._plane_axis = cfg.plane_axis if cfg.dimension == 2 else -1

        # device buffers shared by the effects
        self._active = wp.array(fluid.astype(np.int32), dtype=wp.int32, device=dev)
        self._world = model.particle_world
        self._material = ns.material
        self._mat_density = ns.material_density
        self._mat_viscosity = ns.material_viscosity
        self._mass = model.particle_mass
        self._inv_mass = model.particle_inv_mass
        self._v_star = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._no_impulse = wp.zeros(1, dtype=wp.spatial_vector, device=dev)
        self._density = wp.zeros(n, dtype=float, device=dev)
        self._pressure = wp.zeros(n, dtype=float, device=dev)
        self._timer = wp.zeros(4, dtype=float, device=dev)
        self._counters = wp.zeros(1, dtype=wp.int32, device=dev)
        self._continue = wp.zeros(1, dtype=wp.int32, device=dev)
        self._vmax = wp.zeros(1, dtype=float, device=dev)
        self._stats = wp.zeros(8, dtype=float, device=dev)
        self._x_ref = model.particle_q
        cap = cfg.max_neighbors or int(math.ceil((48 if cfg.dimension == 3 else 18)
                                                   * (cfg.support_ratio / 2.2) ** cfg.dimension))
        self.neighbors = NeighborList(n, cap, dev)

        self.pipeline = Pipeline()
        mat_diff = (ns.material_diffusivity.numpy() if hasattr(ns, "material_diffusivity")
                    else np.zeros(len(mat_density), np.float32))
        self._mix_rate = 0.0
        if np.any(mat_diff[used] > 0.0):
            if self._st_max > 0.0:
                raise ValueError(
                    "SolverNonlocalSPH: miscible fluids (a material with diffusivity > 0) and surface tension in one "
                    "scene are not supported yet; set surface_tension = 0 or diffusivity = 0")
            mix = self.pipeline.add(_Mixing(self, mat_density.astype(np.float64), mat_visc.astype(np.float64),
                                            mat_diff.astype(np.float64), material, fluid))
            self._material, self._mat_density, self._mat_viscosity = mix.row, mix.density, mix.viscosity
            self._mass, self._inv_mass = mix.mass, mix.inv_mass
            self._mix_rate = mix.rate
        self.pipeline.add(_Forces(self))
        self._samples = kernels.SolidSamples()
        self._samples.count = 0
        one_i = wp.zeros(1, dtype=wp.int32, device=dev)
        self._samples.nbr, self._samples.start, self._samples.n = one_i, one_i, one_i
        self._samples.psi = self._samples.radius = wp.zeros(1, dtype=float, device=dev)
        others = (flags & 1 != 0) & (material < 0)
        pd_ns = getattr(model, "pd", None)
        if pd_ns is not None and hasattr(pd_ns, "collide") and n:
            others &= pd_ns.collide.numpy() != 0
        if cfg.particle_coupling and np.any(others):
            if self._cells is not None:
                raise ValueError(
                    f"SolverNonlocalSPH: the model has {int(np.count_nonzero(others))} non-fluid particles and "
                    "Config.periodic is set: particle coupling does not wrap around periodic axes; set "
                    "Config.particle_coupling = False or remove the periodic axes")
            if cfg.dimension != 3:
                raise ValueError(
                    f"SolverNonlocalSPH: the model has {int(np.count_nonzero(others))} non-fluid particles (e.g. "
                    f"particle {int(np.where(others)[0][0])}) and particle coupling needs dimension=3; set "
                    "Config.particle_coupling = False to let a 2D fluid ignore them")
            ps = self.pipeline.add(_ParticleSolids(self, others))
            self._samples = ps.samples
        if np.any(mat_visc[used] > 0.0):
            self.pipeline.add(_Viscosity(self))
        st = self.pipeline.add(_SurfaceTension(self, mat_sigma, mat_density)) if self._st_max > 0.0 else None
        pressure = self.pipeline.add(_Pressure(self))
        if st is not None:
            pressure.air_pressure, pressure.has_air_pressure = st.air_pressure, 1
        if cfg.body_coupling != "none" and self._shapes.count and touches_dynamic_body(model, self._shape_ids):
            self.pipeline.get("pressure").coupling = self.pipeline.add(_BodyReaction(self, cfg.body_coupling == "implicit"))
        if cfg.capillary_waves:
            if st is None:
                raise ValueError(
                    "SolverNonlocalSPH.Config.capillary_waves = True: capillary waves need a surface: their source is "
                    "the surface free energy (thesis eq. 108); give a fluid material surface_tension > 0 [N/m]")
            c0 = cfg.wave_speed
            if c0 is None:
                c0 = math.sqrt(2.0 * math.pi * self._st_max / (4.0 * dx))
            self.pipeline.add(_CapillaryWaves(self, st, c0))
        self.pipeline.add(_Advect(self))
        if cfg.redistribution > 0.0:
            self.pipeline.add(_Redistribution(self))
        self._check_clear_of_solids(model.particle_q, model.body_q)

    def notify_model_changed(self, flags) -> None:
        """Shapes, bodies and gravity are read every step, so most model changes need no call. Fluid materials
        changing at run time (``newton_nonlocal.PARTICLE_MATERIALS``) are not supported yet: refused with a
        ValueError rather than ignored (make a new solver from the model)."""
        from ..peridynamics import PARTICLE_MATERIALS

        if int(flags) & PARTICLE_MATERIALS:
            raise ValueError("SolverNonlocalSPH.notify_model_changed: changing fluid materials at run time is not "
                             "supported yet (the effects and their arrays follow the materials the solver was made "
                             "with); make a new SolverNonlocalSPH from the model")

    def collect_particle_forces(self, particle_f: wp.array | None = None) -> wp.array | None:
        """The fluid's push on the model's other particles (peridynamic bodies, Newton cloth) over the last
        :meth:`step`, as a mean force [N] per particle (``(particle_count,)`` vec3; fluid particles get none): added
        into ``particle_f`` (e.g. ``state.particle_f`` before the other solver's step, which applies it) and
        returned. Lagged like :meth:`collect_body_wrenches`; device-side (capturable). Returns None when the
        ``particle_solids`` effect does not run."""
        ps = self.pipeline.get("particle_solids")
        if ps is None:
            return None
        if particle_f is None:
            particle_f = wp.zeros(self._n, dtype=wp.vec3, device=self.device)
        wp.launch(kernels.add_particle_reaction, dim=self._n, inputs=[ps.reaction, self._timer],
                  outputs=[particle_f], device=self.device)
        return particle_f

    def collect_body_wrenches(self, body_f: wp.array | None = None) -> wp.array | None:
        """The fluid's push on each dynamic body over the last :meth:`step`, as a wrench [N, N m] (world frame,
        torque about the body's centre of mass) averaged over the step: added into ``body_f`` (``(body_count,)``
        ``spatial_vector``, e.g. the rigid solver's ``state.body_f``) and returned. Device-side (capturable).

        Returns None (and adds nothing) when the scene has no dynamic body the fluid touches (the
        ``body_reaction`` effect is then not in :attr:`active_effects`). The coupling is lagged: the rigid solver
        applies the wrench of the fluid step before.
        """
        eff = self.pipeline.get("body_reaction")
        if eff is None:
            return None
        if body_f is None:
            body_f = wp.zeros(self.model.body_count, dtype=wp.spatial_vector, device=self.device)
        wp.launch(kernels.add_wrench, dim=self.model.body_count, inputs=[eff.impulse, self._timer], outputs=[body_f],
                  device=self.device)
        return body_f

    def _check_clear_of_solids(self, x, body_q):
        if self._shapes.count == 0:
            return
        self._bind_bodies(body_q, None)
        dmin = wp.zeros(self._n, dtype=float, device=self.device)
        which = wp.zeros(self._n, dtype=wp.int32, device=self.device)
        wp.launch(kernels.min_wall_distance, dim=self._n,
                  inputs=[x, self._active, self._world, self._shapes, self._proto], outputs=[dmin, which],
                  device=self.device)
        d = dmin.numpy()
        inside = np.where(d < -0.25 * self.spacing)[0]
        if len(inside):
            s = int(which.numpy()[inside[0]])
            labels = getattr(self.model, "shape_label", None)
            name = labels[s] if labels is not None and s < len(labels) else f"#{s}"
            raise ValueError(
                f"SolverNonlocalSPH: {len(inside)} fluid particles start inside solid shape {name!r} "
                f"(e.g. particle {int(inside[0])}, {d[inside[0]]:.4g} m deep); move the fluid or the shape"
            )

    def _bind_bodies(self, body_q, body_qd):
        dev = self.device
        if self.model.body_count:
            self._shapes.body_q = body_q
            self._shapes.body_qd = body_qd if body_qd is not None else wp.zeros(
                self.model.body_count, dtype=wp.spatial_vector, device=dev)

    # ------------------------------------------------------------------ stepping
    @property
    def active_effects(self) -> tuple[str, ...]:
        """Names of the effects this solver runs per substep, in order."""
        return self.pipeline.active

    def wave_state(self) -> tuple[wp.array, wp.array] | None:
        """The capillary-wave field ``(u, du/dt)``, ``(particle_count,)`` float device arrays [1, 1/s] held by the
        solver (the relative wave density of eq. 102 and its rate; writable, e.g. to start from a pulse); None when
        ``Config.capillary_waves`` is off. At rest ``u`` equals the particle's source (its surface energy term), so
        write a pulse as an offset to the current values."""
        eff = self.pipeline.get("capillary_waves")
        return None if eff is None else (eff.u, eff.u_dot)

    def wave_heights(self) -> wp.array | None:
        """Radius change of each particle from its capillary waves [m], ``(particle_count,)`` float (thesis eq.
        135's ``dr_i``; 0 on a surface at rest, positive = the surface moves out); None without capillary waves.
        Computed on demand (one launch), not during :meth:`step`."""
        eff = self.pipeline.get("capillary_waves")
        if eff is None:
            return None
        if getattr(self, "_wave_heights", None) is None:
            self._wave_heights = wp.zeros(self._n, dtype=float, device=self.device)
        wp.launch(kernels.wave_heights, dim=self._n,
                  inputs=[self._active, eff.u, eff.source, self.spacing, self.config.dimension],
                  outputs=[self._wave_heights], device=self.device)
        return self._wave_heights

    def surface_mesh(self, state, *, voxel_size: float | None = None, wave_scale: float = 1.0,
                     wave_exponent: float = 1.0, **extract_kwargs):
        """Triangle mesh of the fluid surface (3D only), with Newton's particle-surface extraction
        (:func:`newton.geometry.extract_particle_surface`, marching cubes on a density field) and, when capillary
        waves run, its vertices displaced by them (thesis eq. 135: ``dx_l = wave_scale sgn(a) |a|^wave_exponent
        n_l``, ``a`` the kernel average of :meth:`wave_heights` around the vertex).

        Args:
            state: the state whose fluid particles to mesh.
            voxel_size: marching-cubes cell [m]; default half the particle spacing.
            wave_scale, wave_exponent: the thesis' delta and gamma (eq. 135); ignored without waves.
            **extract_kwargs: passed on to ``extract_particle_surface`` (``threshold``, ``smooth_lambda``, ...).

        Returns:
            ``(vertices (V, 3), indices (T, 3), normals (V, 3))`` NumPy arrays [m].
        """
        from newton.geometry import extract_particle_surface

        if self.config.dimension != 3:
            raise ValueError("SolverNonlocalSPH.surface_mesh: the fluid surface mesh is for 3D scenes (dimension=3)")
        if not (wave_scale >= 0.0 and wave_exponent > 0.0):
            raise ValueError(f"SolverNonlocalSPH.surface_mesh: wave_scale = {wave_scale} must be >= 0 and "
                             f"wave_exponent = {wave_exponent} > 0")
        vox = 0.5 * self.spacing if voxel_size is None else float(voxel_size)
        if not vox > 0.0:
            raise ValueError(f"SolverNonlocalSPH.surface_mesh: voxel_size must be > 0 [m], got {voxel_size}")
        x = state.particle_q
        radii = wp.full(self._n, 0.5 * self.spacing, dtype=float, device=self.device)
        extract_kwargs.setdefault("kernel_radius", self.h)
        mesh = extract_particle_surface(x, radii, vox, particle_flags=self._active, **extract_kwargs)
        verts, idx, normals = mesh.to_arrays()
        if verts is None or len(verts) == 0:
            return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32), np.zeros((0, 3), np.float32)
        self.displace_by_waves(x, verts, normals, wave_scale=wave_scale, wave_exponent=wave_exponent)
        return verts.numpy(), idx.numpy().reshape(-1, 3), normals.numpy()

    def displace_by_waves(self, x: wp.array, vertices: wp.array, normals: wp.array, *, wave_scale: float = 1.0,
                          wave_exponent: float = 1.0) -> bool:
        """Move surface-mesh ``vertices`` (``(V,)`` vec3 device array [m], in place) along their ``normals`` by the
        capillary waves of the fluid particles at positions ``x`` (thesis eq. 135, see :meth:`surface_mesh`).
        Returns False (and leaves the vertices) when ``Config.capillary_waves`` is off or ``wave_scale`` is 0."""
        dr = self.wave_heights()
        if dr is None or wave_scale <= 0.0 or len(vertices) == 0:
            return False
        if getattr(self, "_mesh_grid", None) is None:  # made once, rebuilt per call (outside the step)
            self._mesh_grid = wp.HashGrid(128, 128, 128, device=self.device)
        grid = self._mesh_grid
        grid.build(x, self.h)
        wp.launch(kernels.mesh_wave_displace, dim=len(vertices),
                  inputs=[grid.id, x, self._active, dr, self.h, self.config.dimension, float(wave_scale),
                          float(wave_exponent), normals],
                  outputs=[vertices], device=self.device)
        return True

    def volume_fractions(self) -> wp.array | None:
        """Volume fraction of each fluid material row in each particle, ``(particle_count, material rows)`` float
        (device array held by the solver, updated every substep; rows of ``sph:material``); None when no fluids mix
        (effect ``mixing`` not active). Particle ``i`` of material row ``k`` starts at ``phi[i, k] = 1``."""
        eff = self.pipeline.get("mixing")
        return None if eff is None else eff.phi

    def step(self, state_in, state_out, control, contacts, dt: float, *, observables=None):
        """Advance ``state_in`` by the frame step ``dt`` [s] into ``state_out`` (may be the same object).

        ``contacts`` is not used: solids are seen through their signed distances. ``state_in.particle_f``
        [N] is applied to fluid particles. Bodies are not integrated; their pose and twist are read from
        ``state_in`` and copied to ``state_out``.
        """
        self.validate_observables(observables, contacts)
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"SolverNonlocalSPH.step: dt must be a positive finite time [s], got {dt!r}")
        self._coupler_begin_step()
        dev = self.device
        if state_out is not state_in:
            wp.copy(state_out.particle_q, state_in.particle_q)
            wp.copy(state_out.particle_qd, state_in.particle_qd)
            if self.model.body_count:
                wp.copy(state_out.body_q, state_in.body_q)
                wp.copy(state_out.body_qd, state_in.body_qd)
        self._bind_bodies(state_in.body_q, state_in.body_qd)
        self._stats.zero_()
        self.neighbors.overflow.zero_()
        ps = self.pipeline.get("particle_solids")
        if ps is not None:
            ps.reaction.zero_()
            ps.neighbors.overflow.zero_()
        eff = self.pipeline.get("body_reaction")
        if eff is not None:
            eff.impulse.zero_()
            eff.sub_impulse.zero_()
            wp.copy(eff.proxy_qd, state_in.body_qd)
            wp.copy(eff.qd_start, state_in.body_qd)
            m = self.model
            if eff.implicit:  # the proxy's estimate of the other forces (explicit mode holds the bodies)
                wp.launch(kernels.proxy_other_accel, dim=m.body_count,
                          inputs=[state_in.body_qd, eff.qd_prev, eff.impulse_prev, eff.step_prev, state_in.body_q,
                                  m.body_inv_mass, m.body_inv_inertia, m.body_world, m.gravity],
                          outputs=[eff.accel, eff.free], device=dev)
            self._bind_bodies(eff.pose if eff.advance else state_in.body_q, eff.proxy_qd)
            self._body_q0 = state_in.body_q
        self.pipeline.launch("step", kernels.init_frame, dim=1, inputs=[float(dt), self._timer, self._counters],
                             device=dev)
        self._continue.fill_(1)
        ctx = _Ctx(state_out.particle_q, state_out.particle_qd, state_in.particle_f)
        wp.capture_while(self._continue, self._substep, ctx=ctx)
        if eff is not None and eff.implicit:
            wp.launch(kernels.remember_step, dim=self.model.body_count,
                      inputs=[eff.qd_start, eff.impulse, self._timer],
                      outputs=[eff.qd_prev, eff.impulse_prev, eff.step_prev], device=dev)
        ns = getattr(state_out, NAMESPACE, None)
        if ns is not None:
            if hasattr(ns, "density"):
                wp.copy(ns.density, self._density)
            if hasattr(ns, "pressure"):
                wp.copy(ns.pressure, self._pressure)

    def _substep(self, ctx: _Ctx):
        s = self
        dev = s.device
        cfg = s.config
        pl = s.pipeline
        pl.launch("step", kernels.speed_max, dim=s._n, inputs=[ctx.v, s._active, s._vmax], device=dev)
        pl.launch("step", kernels.choose_substep, dim=1,
                  inputs=[s._vmax, cfg.cfl, s.spacing, s._g_mag, s._nu_max, s._st_max, cfg.capillary_cfl, s._mix_rate, cfg.max_substeps, s._timer,
                          s._counters, s._stats], device=dev)
        br = pl.get("body_reaction")
        if br is not None and br.advance:
            m = s.model
            pl.launch("body_reaction", kernels.bodies_at_substep_end, dim=m.body_count,
                      inputs=[s._body_q0, br.proxy_qd, m.body_mass, m.body_com, s._timer], outputs=[br.pose],
                      device=dev)
        s.neighbors.build(ctx.x, s._active, s._world, s.h, launch=pl.launcher("neighbors"), cells=s._cells)
        pl.run(ctx)
        pl.launch("step", kernels.finish_substep, dim=1,
                  inputs=[cfg.max_substeps, s._timer, s._counters, s._stats], device=dev)
        pl.launch("step", _set_continue, dim=1, inputs=[s._timer, s._counters, cfg.max_substeps, s._continue],
                  device=dev)

    # ------------------------------------------------------------------ reporting
    def stats(self) -> dict:
        """Diagnostics of the last :meth:`step` (reads the device: call outside the hot loop).

        Keys: ``substeps``; ``pressure_iterations`` (total) and ``max_pressure_iterations`` (per substep);
        ``max_cfl`` (|v|max dt / spacing actually used); ``mean_density_error`` (mean over substeps and fluid
        particles of max(rho/rho0 - 1, 0)); ``max_density_error``; ``nan_particles``; ``neighbor_overflow``
        (neighbour entries dropped for lack of pool space during the step, 0 if none); ``neighbors_mean`` (mean
        neighbour count of the fluid particles at the last neighbour build).
        """
        st = self._stats.numpy()
        sub = max(int(round(st[0])), 1)
        it_total = st[1]
        it_max = st[3]
        return {
            "substeps": int(round(st[0])),
            "pressure_iterations": int(it_total),
            "max_pressure_iterations": int(it_max),
            "max_cfl": float(st[2]),
            "mean_density_error": float(st[4] / (sub * self.fluid_count)),
            "max_density_error": float(st[5]),
            "nan_particles": int(st[6]),
            "neighbor_overflow": int(self.neighbors.overflow.numpy()[0]),
            "neighbors_mean": float(self.neighbors.used.numpy()[0]) / max(self.fluid_count, 1),
        }

    def memory_bytes(self) -> dict:
        """Device bytes held by this solver and its effects, and per model particle (Newton's own model and
        state arrays are not included; benchmarks/gpu_scaling.py measures everything on the device)."""
        return solver_memory(self, self.pipeline, self.model, self._n, refs=(self._x_ref,))


@wp.kernel
def _set_continue(timer: wp.array[float], counters: wp.array[wp.int32], max_substeps: int, flag: wp.array[wp.int32]):
    if timer[0] > 0.0 and counters[0] < max_substeps:
        flag[0] = 1
    else:
        flag[0] = 0
