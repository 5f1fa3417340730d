# SPDX-License-Identifier: Apache-2.0
"""Projective peridynamics (He 2017, thesis ch. 5.3): the :class:`SolverProjectivePeridynamics` class."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import newton
import numpy as np
import warp as wp
from newton import Model, ModelBuilder
from newton.solvers import SolverBase

from ...core.boundary import add_wrench, build_shape_set, predict_body_poses, touches_dynamic_body
from ...core.coupler import CouplerHooks, entry_hint
from ...core.effects import Effect, Pipeline, solver_memory
from ...core.neighbors import CellGrid
from ...materials import drucker_prager_constants
from ...core.kernels import speed_max
from ...core.pcg import PCG, world_groups
from . import kernels
from .calibration import KIND_ROD, KIND_SHELL, KIND_SOLID, calibrate, prototype_offsets

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

__all__ = ["PARTICLE_MATERIALS", "SolverProjectivePeridynamics"]

NAMESPACE = "pd"

PARTICLE_MATERIALS = 1 << 20
"""Bit for :meth:`SolverProjectivePeridynamics.notify_model_changed`: the particles' ``pd:material`` rows or the
rows' values changed (phase change). Outside the bits of :class:`newton.ModelFlags`; ``ModelFlags.ALL`` implies
it."""
KIND_NAMES = {KIND_SOLID: "solid", KIND_SHELL: "shell", KIND_ROD: "rod"}


class _Predict(Effect):
    """Inertial prediction (gravity of the particle's world, ``state.particle_f``); always on."""

    name = "inertia"

    def apply(self, ctx):
        s = self.solver
        self.launch(
            kernels.predict,
            dim=s._n,
            inputs=[ctx.x, ctx.v, ctx.f, s.model.particle_inv_mass, s._world, s.model.gravity, s._active,
                    s._attach_body, s._attach_offset, ctx.body_q, int(s._has_attach), s._timer],
            outputs=[s._x_n, s._y_star, s._y0],
            device=s.device,
        )


class _Elasticity(Effect):
    """Local/global projective iterations of eq. 116 (Jacobi + Chebyshev, Jacobi, or CG); always on."""

    name = "elasticity"

    def __init__(self, solver):
        super().__init__(solver)
        cfg = solver.config
        n, dev = solver._n, solver.device
        self.F = wp.zeros(n, dtype=wp.mat33, device=dev)
        self.G = wp.zeros(n, dtype=wp.mat33, device=dev)
        self.c_target = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.c_weight = wp.zeros(n, dtype=float, device=dev)
        self.c_normal = wp.zeros(n, dtype=wp.vec3, device=dev)
        # friction against solids: tangential (sticking) weight of the contact and sliding force [N]; one zero
        # entry each without friction (kernels.friction_entry reads entry 0 then, nothing writes it)
        nf = n if solver._friction_on else 1
        self.c_tw = wp.zeros(n if solver._friction_on or solver._contact_in_solve else 1, dtype=float, device=dev)
        self.c_force = wp.zeros(nf, dtype=wp.vec3, device=dev)
        # particles whose contact slot holds a body-body contact (kernels.body_contact_targets); one zero entry without
        self.bc_flag = wp.zeros(n if solver._contact_in_solve else 1, dtype=wp.int32, device=dev)
        self.y_buf = wp.zeros((3, n), dtype=wp.vec3, device=dev)
        self.scal = wp.zeros(4, dtype=float, device=dev)
        self.flag = wp.zeros(1, dtype=wp.int32, device=dev)
        self.cg = None
        if cfg.solver.startswith("cg"):
            self.b = wp.zeros(3 * n, dtype=float, device=dev)
            self.xf = wp.zeros(3 * n, dtype=float, device=dev)
            self.diag_inv = wp.ones(3 * n, dtype=float, device=dev)
            groups, ngroups = world_groups(solver.model, 3)  # one CG per world: worlds never see each other
            self.cg = PCG(3 * n, dev, self._matvec, self.diag_inv, 0.0, cfg.cg_max_iterations,
                          launch=solver.pipeline.launcher(self.name), rtol=cfg.cg_tolerance, btol=1.0e-6,
                          groups=groups, ngroups=ngroups)
        self.aa_depth = int(cfg.anderson_depth)
        if self.aa_depth:
            self.f_prev = wp.zeros(n, dtype=wp.vec3, device=dev)
            self.g_prev = wp.zeros(n, dtype=wp.vec3, device=dev)
            self.dF = wp.zeros((self.aa_depth, n), dtype=wp.vec3, device=dev)
            self.dG = wp.zeros((self.aa_depth, n), dtype=wp.vec3, device=dev)
            self.aa_sums = wp.zeros(kernels.AA_MAX * kernels.AA_MAX + kernels.AA_MAX, dtype=float, device=dev)
            self.aa_gamma = wp.zeros(kernels.AA_MAX, dtype=float, device=dev)
            self.aa_chunk = 256
            self.aa_blocks = (n + self.aa_chunk - 1) // self.aa_chunk

    def _coarse_correction(self):
        """After each sweep: shift every free body so that its translational residual vanishes (the two-level
        correction of the Jacobi iteration's slowest mode; ``Config.conserve_momentum``)."""
        s = self.solver
        s._body_sum.zero_()
        s._body_den.zero_()
        self.launch(kernels.momentum_error, dim=s._n,
                    inputs=[self.y_buf, self.scal, s._y_star, self.c_target, self.c_weight, self.c_normal, self.c_tw, self.c_force,
                            s.model.particle_mass, s._active, s._body, s._body_free, s._timer, s._coarse_slots,
                            self.bc_flag],
                    outputs=[s._body_sum, s._body_den], device=s.device)
        if s._coarse_slots > 1:
            self.launch(kernels.slot_reduce, dim=s._body_free.shape[0],
                        inputs=[s._coarse_slots], outputs=[s._body_sum, s._body_den], device=s.device)
        grouped = int(s._contact_in_solve)
        if grouped:
            s._group_sum.zero_()
            s._group_den.zero_()
            self.launch(kernels.group_reduce, dim=s._body_free.shape[0],
                        inputs=[s._body_sum, s._body_den, s._body_free, s._coarse_skip, s._body_contact, s._body_group,
                                s._coarse_slots], outputs=[s._group_sum, s._group_den], device=s.device)
        self.launch(kernels.momentum_fix, dim=s._n,
                    inputs=[self.y_buf, self.scal, s._active, s._body, s._body_free, s._body_sum, s._body_den,
                            s._coarse_skip, s._body_contact, s._coarse_slots, grouped, s._body_group, s._group_sum,
                            s._group_den], device=s.device)

    def _anderson(self):
        s = self.solver
        dev, d = s.device, self.aa_depth
        self.launch(kernels.aa_record, dim=s._n,
                    inputs=[self.y_buf, self.scal, d, self.f_prev, self.g_prev, self.dF, self.dG], device=dev)
        self.launch(kernels.aa_dots, dim=self.aa_blocks,
                    inputs=[self.scal, d, s._n, self.aa_chunk, self.f_prev, self.dF, self.aa_sums], device=dev)
        self.launch(kernels.aa_solve, dim=1, inputs=[self.scal, d, self.aa_sums, self.aa_gamma], device=dev)
        self.launch(kernels.aa_update, dim=s._n, inputs=[self.scal, d, self.aa_gamma, self.dG, self.y_buf],
                    device=dev)

    def _matvec(self, x, y, z, alpha, beta):
        s = self.solver
        self.launch(kernels.global_matvec, dim=s._n,
                    inputs=[s._bond_start, s._bond_j, s._bond_xi, s._vol, s._coef, s._damp, self.c_weight, self.c_normal, self.c_tw, self.c_force,
                            s.model.particle_mass, s.model.particle_inv_mass, s._active, s._timer, x, y, z,
                            float(alpha), float(beta)],
                    device=s.device)

    def local(self):
        s = self.solver
        self.launch(kernels.local_step, dim=s._n,
                    inputs=[self.y_buf, self.scal, s._bond_start, s._bond_j, s._bond_xi, s._vol, s._kinv, s._kind,
                            s._coef, s._active, s.config.inversion_floor, s._x_n, s.model.particle_mass,
                            s.model.particle_inv_mass, s._collide, s._radius, s._world, s._damp, s._shapes, s._eps,
                            s._timer, s.config.contact_weight, 1.0e-3 if s._coarse else 0.0, s._fp, s._plastic,
                            s._couple, s.model.body_mass, s._body, s._coarse, s._fric, s._y_star, s._f_load,
                            s._f_count, s._f_free, s._f_slots],
                    outputs=[self.F, self.G, self.c_target, self.c_weight, self.c_normal, self.c_tw, self.c_force,
                             s._coarse_skip, s._stats], device=s.device)

    def _iterate(self, ctx):
        s = self.solver
        cfg = s.config
        dev = s.device
        if s._plastic:
            s.pipeline.get("plasticity").project()
        if s._coarse:
            s._coarse_skip.zero_()
        self.local()
        if s._contact_in_solve:
            s.pipeline.get("self_contact").targets()
        if self.cg is None:
            self.launch(kernels.jacobi_step, dim=s._n,
                        inputs=[self.y_buf, self.scal, s._x_n, s._y_star, s._bond_start, s._bond_j, s._bond_xi,
                                s._vol, s._coef, s._damp, self.F, self.G, self.c_target, self.c_weight,
                                self.c_normal, self.c_tw, self.c_force, s.model.particle_mass, s.model.particle_inv_mass, s._active, s._timer, s._fp,
                                s._plastic, s._gamma, s._stats], device=dev)
        else:
            self.launch(kernels.global_rhs, dim=s._n,
                        inputs=[self.y_buf, self.scal, s._x_n, s._y_star, s._bond_start, s._bond_j, s._bond_xi,
                                s._vol, s._coef, s._damp, self.F, self.G, self.c_target, self.c_weight,
                                self.c_normal, self.c_tw, self.c_force, s.model.particle_mass, s.model.particle_inv_mass, s._active, s._timer, s._fp,
                                s._plastic],
                        outputs=[self.b, self.xf, self.diag_inv], device=dev)
            self.cg.solve(self.b, self.xf)
            self.launch(kernels.unflatten_to_next, dim=s._n,
                        inputs=[self.xf, self.scal, s._gamma], outputs=[self.y_buf, s._stats], device=dev)
        if s._coarse:
            self._coarse_correction()
        if self.aa_depth:
            self._anderson()
        use_cheb = 1 if cfg.solver in ("jacobi_chebyshev", "cg_chebyshev") and not self.aa_depth else 0
        self.launch(kernels.next_iteration, dim=1,
                    inputs=[self.scal, cfg.chebyshev_rho, cfg.chebyshev_start, use_cheb, cfg.iterations,
                            cfg.tolerance * s.spacing_min, s._stats, self.flag], device=dev)

    def apply(self, ctx):
        s = self.solver
        if s._plastic:
            s.pipeline.get("plasticity").begin_substep()
        self.launch(kernels.start_iterations, dim=s._n, inputs=[s._y0, self.scal, self.y_buf], device=s.device)
        self.flag.fill_(1)
        wp.capture_while(self.flag, self._iterate, ctx=ctx)


class _SelfContact(Effect):
    """Contact between different bodies, with friction: constraints of every local/global iteration
    (:meth:`targets`, with ``Config.contact_in_solve``) and position passes after the solve (:meth:`apply`); on when
    a world holds more than one body and ``Config.self_collision`` is set."""

    name = "self_contact"

    def __init__(self, solver):
        super().__init__(solver)
        n, dev = solver._n, solver.device
        # linked cells of 2 r_max (wp.HashGrid.build cannot be captured inside the substep's capture_while)
        self.cells = CellGrid(n, dev)
        self.inv_cell = 1.0 / (2.0 * solver._r_max)
        self.tmp = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.y = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.pen_max = wp.zeros(1, dtype=float, device=dev)
        self.passes = wp.zeros(2, dtype=wp.int32, device=dev)  # this substep's passes, this step's passes
        self.flag = wp.zeros(1, dtype=wp.int32, device=dev)

    def apply(self, ctx):
        s = self.solver
        e = s.pipeline.get("elasticity")
        dev = s.device
        self.launch(_copy_current, dim=s._n, inputs=[e.y_buf, e.scal, self.y], device=dev)
        if s._coarse:
            s._body_contact.zero_()  # this substep's body-body contacts, read by the next substep's sweeps
        self.passes[0:1].zero_()
        self.pen_max.zero_()
        self.flag.fill_(1)
        wp.capture_while(self.flag, self._pass)  # until no pair overlaps more than contact_tolerance (capped)
        self.launch(_write_current, dim=s._n, inputs=[self.y, e.scal, e.y_buf], device=dev)

    def targets(self):
        """Inside each local/global iteration, after the local step: the body-body contact constraints at the
        current iterate (:func:`kernels.body_contact_targets`; ``Config.contact_in_solve``)."""
        s = self.solver
        e = s.pipeline.get("elasticity")
        dev = s.device
        c = self.cells
        self.launch(_copy_current, dim=s._n, inputs=[e.y_buf, e.scal, self.y], device=dev)
        c.build(self.y, s._active, s._world, self.inv_cell, launch=s.pipeline.launcher(self.name))
        self.launch(kernels.body_contact_targets, dim=s._n,
                    inputs=[c.head, c.next, c.mask, self.inv_cell, self.y, s._x_n, s._body, s._active, s._collide,
                            s.model.particle_inv_mass, s.model.particle_mass, s._radius, s._fric, s._world,
                            s._bond_start, s._bond_j, s._bond_xi, s._vol, s._coef, s._damp, s._timer,
                            s.config.contact_weight, e.c_force, s._coarse],
                    outputs=[e.c_target, e.c_weight, e.c_normal, e.c_tw, s._body_contact, e.bc_flag], device=dev)

    def _pass(self):
        s = self.solver
        dev = s.device
        c = self.cells
        c.build(self.y, s._active, s._world, self.inv_cell, launch=s.pipeline.launcher(self.name))
        self.launch(kernels.self_contact, dim=s._n,
                    inputs=[c.head, c.next, c.mask, self.inv_cell, self.y, s._x_n, s._body, s._active, s._collide,
                            s.model.particle_inv_mass, s._radius, s._fric, s._world, s._r_max, s._stats,
                            s._coarse],
                    outputs=[self.tmp, s._body_contact, self.pen_max], device=dev)
        self.launch(_copy_back, dim=s._n, inputs=[self.tmp, self.y], device=dev)
        self.launch(kernels.contact_continue, dim=1,
                    inputs=[self.pen_max, self.passes, int(s.config.contact_iterations),
                            float(s.config.contact_tolerance)], outputs=[self.flag], device=dev)


class _Fracture(Effect):
    """Bond breaking by critical stretch after each substep, then the shape matrices of the intact bonds; on when some
    material has ``critical_stretch > 0``."""

    name = "fracture"

    def __init__(self, solver):
        super().__init__(solver)
        self.w0 = wp.zeros(solver._n, dtype=float, device=solver.device)

    def apply(self, ctx):
        s = self.solver
        self.launch(kernels.break_bonds, dim=s._n,
                    inputs=[ctx.x, s._bond_start, s._bond_j, s._bond_xi, s._active, s._critical_stretch],
                    outputs=[s._stats], device=s.device)
        self.launch(kernels.shape_matrices, dim=s._n,
                    inputs=[s.rest_q, s._bond_start, s._bond_j, s._vol, s.config.regularization],
                    outputs=[s._bond_xi, s._kinv, self.w0], device=s.device)


class _Finalize(Effect):
    """Swept collision against solids, friction and the velocity update; always on."""

    name = "finalize"

    def apply(self, ctx):
        s = self.solver
        e = s.pipeline.get("elasticity")
        self.launch(kernels.finalize, dim=s._n,
                    inputs=[e.y_buf, e.scal, s._x_n, s._y_star, s._active, s._collide, s.model.particle_inv_mass,
                            s._radius, s._fric, e.c_tw, s._world, s._shapes, s._eps, s._timer, s.config.drag,
                            s._couple, s.model.particle_mass, s.model.body_mass],
                    outputs=[ctx.x, ctx.v, s._stats, s._impulse], device=s.device)


class _FrictionLoad(Effect):
    """The solve's part of each free body's contact load (:func:`kernels.friction_load_solve`), before
    ``self_contact``; on with ``friction``."""

    name = "friction_load"

    def apply(self, ctx):
        s = self.solver
        e = s.pipeline.get("elasticity")
        s._f_load.zero_()
        s._f_count.zero_()
        self.launch(kernels.friction_load_solve, dim=s._n,
                    inputs=[e.y_buf, e.scal, s._y_star, s.model.particle_mass, s._active, s._body, s._f_free,
                            s._timer, s._f_slots, e.c_target, e.c_weight, e.c_normal, e.c_tw, e.bc_flag],
                    outputs=[s._f_load], device=s.device)


class _Friction(Effect):
    """Coulomb friction against solids, inside the solve (:func:`kernels.contact_friction`): this effect measures
    each free body's contact load for the next substep (:func:`kernels.friction_load_contacts`); on when some
    material of the solver has friction > 0 and some shape collides with its particles (else the local steps get
    zero friction coefficients and this launches nothing)."""

    name = "friction"

    def apply(self, ctx):
        s = self.solver
        e = s.pipeline.get("elasticity")
        self.launch(kernels.friction_load_contacts, dim=s._n,
                    inputs=[e.y_buf, e.scal, ctx.x, s._active, s._collide, s.model.particle_inv_mass, s._radius,
                            s._world, s._shapes, s._eps, s.model.particle_mass, s._body, s._f_free, s._timer,
                            s._f_slots],
                    outputs=[s._f_load, s._f_count], device=s.device)
        if s._f_slots > 1:
            self.launch(kernels.slot_reduce, dim=s._f_free.shape[0], inputs=[s._f_slots],
                        outputs=[s._f_load, s._f_count], device=s.device)


class _Plasticity(Effect):
    """Drucker-Prager return mapping and plastic reference update (thesis eq. 117-122) before every local step of
    the elasticity iterations (:meth:`project`, called by ``elasticity``); on when some material is a
    :class:`~newton_nonlocal.PlasticMaterial` or a :class:`~newton_nonlocal.ViscoelasticMaterial`. For the latter
    the same update relaxes the deviatoric elastic strain by ``1 / (1 + h / tau)`` from the start-of-substep
    reference (kept in ``fp0``; a Maxwell fluid, thesis 5.5), so that repeating it in every iteration does not
    compound it."""

    name = "plasticity"

    def __init__(self, solver, tau: np.ndarray | None):
        super().__init__(solver)
        dev = solver.device
        self.tau = wp.array(tau.astype(np.float32), dtype=float, device=dev) if tau is not None else wp.zeros(
            1, dtype=float, device=dev)
        self.fp0 = wp.zeros(solver._n, dtype=wp.mat33, device=dev)
        self.maxwell = int(tau is not None)

    def begin_substep(self):
        wp.copy(self.fp0, self.solver._fp)

    def project(self):
        s = self.solver
        e = s.pipeline.get("elasticity")
        self.launch(kernels.plastic_update, dim=s._n,
                    inputs=[e.y_buf, e.scal, s._bond_start, s._bond_j, s._bond_xi, s._vol, s._kinv, s._active,
                            s._dp, s.config.inversion_floor, self.maxwell, self.tau, self.fp0, s._timer],
                    outputs=[s._fp, s._stats], device=s.device)

    def apply(self, ctx):
        pass  # runs inside the elasticity iterations (project); F_p and the yield constants belong to the solver


class _Granular(Effect):
    """Neighbour renewal of granular particles at the start of every substep (thesis eq. 127), in fixed
    per-particle slots (``Config.granular_bonds``): bonds whose ends separated beyond the horizon are dropped, the
    others keep their reference, and particles that came within the horizon are bonded with a reference mapped back
    through both ends' deformation (:func:`~.kernels.granular_renew_bonds`). On when some material is a
    :class:`~newton_nonlocal.GranularMaterial`; the plastic flow is the ``plasticity`` effect's."""

    name = "granular"

    def __init__(self, solver, mask: np.ndarray, spacing: np.ndarray):
        super().__init__(solver)
        n, dev = solver._n, solver.device
        self.granular = wp.array(mask.astype(np.int32), dtype=wp.int32, device=dev)
        horizon = solver.config.horizon_ratio * spacing
        self.horizon = wp.array(horizon.astype(np.float32), dtype=float, device=dev)
        self.spacing = wp.array(spacing.astype(np.float32), dtype=float, device=dev)
        self.fe = wp.zeros(n, dtype=wp.mat33, device=dev)
        self.grid = CellGrid(n, dev)
        self.inv_cell = 1.0 / float(np.max(horizon[mask]))
        self.overflow = wp.zeros(1, dtype=wp.int32, device=dev)

    def renew(self, x: wp.array):
        s = self.solver
        dev = s.device
        self.launch(kernels.granular_state, dim=s._n,
                    inputs=[x, s._bond_start, s._bond_j, s._bond_xi, s._vol, s._kinv, self.granular,
                            float(kernels.PLASTIC_STRETCH_MIN), s._fp],
                    outputs=[self.fe], device=dev)
        self.grid.build(x, self.granular, s._world, self.inv_cell, launch=s.pipeline.launcher(self.name))
        self.launch(kernels.granular_renew_bonds, dim=s._n,
                    inputs=[self.grid.head, self.grid.next, self.grid.mask, self.inv_cell, x, self.granular, s._world,
                            self.horizon, self.spacing, s._vol, s.config.regularization, self.fe, s._fp,
                            s._bond_start],
                    outputs=[s._bond_j, s._bond_xi, s._kinv, self.overflow], device=dev)

    def apply(self, ctx):
        self.renew(ctx.x)


class _BodyReaction(Effect):
    """Two-way coupling with dynamic bodies (enabled only if a shape the particles collide with belongs to a body
    with mass; ``Config.body_coupling``). The contact with such a shape is left to the ``finalize`` pass (not the
    global step's implicit contact constraint), and what its projection and friction do to a particle, ``m dy /
    h``, is added with the opposite sign to the body's impulse (:func:`~.kernels.push_body`): momentum is exchanged
    pairwise and the body is only ever pushed. The impulses are summed over the step and handed to the rigid
    solver by :meth:`SolverProjectivePeridynamics.collect_body_wrenches` (the lagged loop of Newton's MPM coupling
    example). During the step the particles see each dynamic body at the pose its twist takes it to by the end of
    the step (:func:`~newton_nonlocal.core.boundary.predict_body_poses`), where the rigid solver's next step,
    with this reaction, moves it: held at its start pose instead, a box on a pad kept bouncing and a 2 m/s impact
    gained 54 % energy at 240 steps/s (docs/peridynamics.md). Arrays: one spatial vector and one transform per
    body."""

    name = "body_reaction"

    def __init__(self, solver):
        super().__init__(solver)
        self.impulse = solver._impulse

    def apply(self, ctx):
        pass  # accumulated by the finalize pass


def build_bond_lists(rest: wp.array, world: wp.array, body: wp.array, active: wp.array, horizon: np.ndarray, device):
    """Bonds within ``max(delta_i, delta_j)`` [m] of the same world and body, on ``device``: returns the per-particle
    counts (NumPy) and ``fill(start, total) -> wp.array`` of neighbour ids (CSR order). Shared by the solver and
    :func:`newton_nonlocal.add_bonds`."""
    n = rest.shape[0]
    h = wp.array(horizon, dtype=float, device=device)
    max_h = float(np.max(horizon)) if len(horizon) else 0.0
    grid = wp.HashGrid(128, 128, 128, device=device)
    grid.reserve(n, with_groups=True)
    grid.build(rest, max(max_h, 1e-9), groups=world)
    count = wp.zeros(n, dtype=wp.int32, device=device)
    wp.launch(kernels.count_bonds, dim=n, inputs=[grid.id, rest, world, body, h, active, max_h], outputs=[count],
              device=device)

    def fill(start: wp.array, total: int) -> wp.array:
        bj = wp.zeros(max(total, 1), dtype=wp.int32, device=device)
        wp.launch(kernels.fill_bonds, dim=n, inputs=[grid.id, rest, world, body, h, active, max_h, start],
                  outputs=[bj], device=device)
        return bj

    return count.numpy(), fill


@wp.kernel
def _copy_current(y_buf: wp.array2d[wp.vec3], scal: wp.array[float], y: wp.array[wp.vec3]):
    i = wp.tid()
    y[i] = y_buf[int(scal[0]) % 3, i]


@wp.kernel
def _write_current(y: wp.array[wp.vec3], scal: wp.array[float], y_buf: wp.array2d[wp.vec3]):
    i = wp.tid()
    y_buf[int(scal[0]) % 3, i] = y[i]


@wp.kernel
def _copy_back(src: wp.array[wp.vec3], dst: wp.array[wp.vec3]):
    i = wp.tid()
    dst[i] = src[i]


@dataclass
class _Ctx:
    x: wp.array
    v: wp.array
    f: wp.array
    body_q: wp.array


class SolverProjectivePeridynamics(SolverBase, CouplerHooks):
    """Elastic solids, shells (cloth) and rods with the projective peridynamics of He 2017, ch. 5.3.

    The elastic energy is stored on particle pairs of a horizon (eq. 112): a deviatoric part that compares each
    bond with the direction ``F xi`` of its neighbourhood's deformation (eq. 114) and an isotropic part that
    compares it with its own direction (eq. 115), so no rotation is ever extracted. Implicit Euler (eq. 116) is
    solved projective-dynamics style: the *local step* computes the target directions, the *global step* is a
    constant symmetric positive definite linear system, solved by Jacobi sweeps with Chebyshev acceleration
    (default; Wang 2015), plain Jacobi, or conjugate gradients to a tolerance (the exact reference).

    Particles belong to *bodies* (``pd:body``) made by the authoring helpers
    (:func:`newton_nonlocal.add_elastic_box`, :func:`~newton_nonlocal.add_cloth_grid`,
    :func:`~newton_nonlocal.add_rod` ...); bonds join particles of one body and world within
    ``horizon_ratio`` spacings of each other in the *rest* configuration, which is the model's particle
    positions when the solver is created. Particles with zero mass are kinematic (move with their velocity);
    particles with ``pd:attach_body >= 0`` follow that Newton body.

    Per :meth:`step` (``Config.substeps`` times): ``inertia`` -> ``elasticity`` -> [``self_contact``] ->
    ``finalize`` -> [``fracture``], with [``plasticity``] inside the elasticity iterations; see
    :attr:`active_effects`. The step launches a fixed kernel sequence (graph-capturable);
    with ``tolerance > 0`` the iteration count is decided on the device.

    Args:
        model: the Newton model (after :meth:`register_custom_attributes` and authoring).
        config: solver options, see :class:`SolverProjectivePeridynamics.Config`.

    Raises:
        ValueError: no peridynamic particles, a particle without bonds, NaN positions, an unknown material row,
            an unsupported colliding shape, invalid config values - each message names the culprit.
    """

    @dataclass
    class Config:
        """Options of :class:`SolverProjectivePeridynamics` (accuracy knobs are marked)."""

        iterations: int = 20
        """Accuracy knob: local/global iterations per substep (the cap, when ``tolerance > 0``)."""
        solver: str = "jacobi_chebyshev"
        """Global step: ``"jacobi_chebyshev"`` (default: one Jacobi sweep per local step, Chebyshev-accelerated,
        Wang 2015), ``"jacobi"``, ``"cg"`` (the global system solved to ``cg_tolerance`` after every local step:
        the exact reference of the convergence study) or ``"cg_chebyshev"`` (the same with the Chebyshev weights
        on the local/global iterates; for stiff, slender, quasi-static bodies)."""
        tolerance: float = 0.0
        """Accuracy knob: stop the iterations when no particle moved more than ``tolerance`` spacings in the
        last sweep (0: always run ``iterations``)."""
        substeps: int = 1
        """Accuracy knob: the least number of substeps per :meth:`step` (the thesis runs dt = 1/30 s in one)."""
        max_displacement: float = 1.0
        """Accuracy knob: substeps are shortened (on the device) so that no particle moves more than this many
        spacings per substep (0: off). Fast impacts then meet contacts a layer at a time instead of every
        particle's own path crossing the solid in one substep."""
        max_substeps: int = 64
        """Cap on substeps per :meth:`step`; at the cap the remaining time is split evenly (reported)."""
        horizon_ratio: float = 2.1
        """Accuracy knob (set-up): bond horizon in spacings (2.1: 32 bonds per interior solid particle)."""
        chebyshev_rho: float = 0.95
        """Estimated spectral radius of the Jacobi iteration for the Chebyshev weights (Wang 2015)."""
        chebyshev_start: int = 3
        """Plain Jacobi sweeps before the Chebyshev acceleration starts."""
        relaxation: float = 0.9
        """Under-relaxation gamma of every sweep (1: none)."""
        cg_tolerance: float = 1.0e-6
        """``solver="cg"`` only: relative residual of each global solve."""
        cg_max_iterations: int = 500
        """``solver="cg"`` only: CG iteration cap per global solve."""
        inversion_floor: float = 0.1
        """Inversion recovery: singular values of ``F`` are clamped to at least this (thesis fig. 38)."""
        surface_correction: bool = False
        """Scale the bond stiffness of particles with fewer bonds than the prototype by the ratio of bond volumes
        (the peridynamic 'volume' skin correction). Off by default: measured on a 4 x 4 particle bar in tension it
        overshoots to 28 % too stiff (12 % too soft without it), and it stiffens the card-10 cantilever further,
        because surface particles keep most of the bonds that carry axial loads."""
        self_collision: bool = True
        """Contact between different bodies of one world (only runs if a world holds two or more bodies)."""
        contact_iterations: int = 64
        """Accuracy knob: cap on the Jacobi passes of the body-body contact per substep (the passes stop earlier, once no
        pair overlaps by more than ``contact_tolerance``; the count is in :meth:`stats`, ``contact_passes``). Until
        2026-12-24 a fixed 2 passes: a 100 MPa block on a 0.1 MPa one at 1 cm spacing sank to 0.65 spacing (radius
        sum 1); measured in tests/stability/test_peridynamics_hard_cases.py. Without ``contact_in_solve`` the passes
        stalled above the tolerance in two rubber blocks dropped on each other and ran to the cap (58.3 per substep);
        with it they run 1.0-1.2 per substep there (docs/peridynamics.md)."""
        contact_in_solve: bool = True
        """Body-body contact as constraints of the local/global iteration (:func:`kernels.body_contact_targets`,
        rebuilt at every iteration), so that the solve pushes the bodies apart against their elasticity and inertia;
        the passes after the solve then only remove what is left. Off: contact only after the solve (before
        2026-12-24): a stiff block kept bouncing on a soft one and a stack sliding on a floor slid 0.92 m instead of
        0.15 m (Coulomb 0.17); on, a small stack whose passes converged anyway costs ~30 % more (docs/peridynamics.md)."""
        contact_tolerance: float = 0.01
        """Accuracy knob: the body-body contact passes of a substep stop when no pair overlaps by more than this
        fraction of its radius sum."""
        anderson_depth: int = 0
        """Anderson acceleration of the local/global iteration (Walker & Ni 2011; Peng et al. 2018 for projective
        dynamics) with this many previous iterates, 1..6 (0: off; replaces the Chebyshev weights). For stiff,
        slender, quasi-static bodies, where the plain iteration contracts by ~1 - c (t/L)^2 per iteration."""
        conserve_momentum: bool = True
        """Jacobi solvers: after every sweep, a coarse (two-level) correction shifts each free body (no kinematic or
        attached particle) so that its translational residual - inertia, external forces and its contact
        constraints - vanishes, as an exact solve's does. The rigid translation is the Jacobi iteration's slowest
        mode: without the correction a free-falling stiff block (E = 2e5 Pa, 2 cm spacing, 1/60 s) fell at 7 % of g
        with the default 20 sweeps, and fluid forces on a floating body were applied at a few per cent (measured,
        2026-12-15; a free body's momentum drifted 8.7e-2 of its scale in 20 steps of 5 sweeps, 7.4e-6 with it).
        Cost: two kernels per sweep with one atomic per particle into its body's sums. Off: the earlier behaviour."""
        contact_weight: float = 10.0
        """Weight of a contact constraint relative to the particle's own diagonal in the global step (larger:
        harder contact, slower Jacobi convergence). Non-penetration is enforced exactly after the solve."""
        drag: float = 0.0
        """Mass-proportional velocity damping [1/s] (0: off). It damps rigid motion too; meant for quasi-static
        relaxation (e.g. ``2 omega_1`` critically damps the first mode), not for physical damping (use the
        material's ``damping``)."""
        granular_bonds: int = 48
        """Bond slots per granular particle (:class:`~newton_nonlocal.GranularMaterial`, renewed every substep; 32
        bonds at rest at the default horizon); neighbours beyond it are dropped and reported
        (``stats()["granular_overflow"]``)."""
        regularization: float = 1.0e-4
        """Tikhonov regulariser of the shape matrix K (relative to its trace); needed by shells and rods."""
        body_coupling: str = "explicit"
        """How the particles push dynamic bodies (effect ``body_reaction``, only where a shape they collide with
        belongs to a body with mass; see :meth:`collect_body_wrenches`): ``"explicit"`` (default): bodies are held
        at their twist during the step, seen at the pose that twist takes them to by its end, and the reaction is
        handed back (lagged coupling);
        ``"none"``: bodies push the particles, the particles do not push back."""

        def validate(self):
            def bad(name, msg):
                raise ValueError(f"SolverProjectivePeridynamics.Config.{name} = {getattr(self, name)!r}: {msg}")

            if not (isinstance(self.iterations, int) and self.iterations >= 1):
                bad("iterations", "must be an integer >= 1")
            if self.solver not in ("jacobi_chebyshev", "jacobi", "cg", "cg_chebyshev"):
                bad("solver", "must be 'jacobi_chebyshev', 'jacobi', 'cg' or 'cg_chebyshev'")
            if self.body_coupling not in ("explicit", "none"):
                bad("body_coupling", "must be 'explicit' or 'none'")
            if not (self.tolerance >= 0.0 and math.isfinite(self.tolerance)):
                bad("tolerance", "must be >= 0 spacings")
            if not (isinstance(self.substeps, int) and self.substeps >= 1):
                bad("substeps", "must be an integer >= 1")
            if not (self.max_displacement >= 0.0 and math.isfinite(self.max_displacement)):
                bad("max_displacement", "must be >= 0 spacings")
            if not (isinstance(self.max_substeps, int) and self.max_substeps >= self.substeps):
                bad("max_substeps", "must be an integer >= substeps")
            if not (isinstance(self.granular_bonds, int) and self.granular_bonds >= 8):
                bad("granular_bonds", "must be an integer >= 8")
            if not (1.0 < self.horizon_ratio <= 4.0):
                bad("horizon_ratio", "must be in (1, 4] spacings")
            if not (0.0 < self.chebyshev_rho < 1.0):
                bad("chebyshev_rho", "must be in (0, 1)")
            if self.chebyshev_start < 1:
                bad("chebyshev_start", "must be >= 1")
            if not (0.0 < self.relaxation <= 1.0):
                bad("relaxation", "must be in (0, 1]")
            if not (0.0 < self.cg_tolerance < 1.0):
                bad("cg_tolerance", "must be in (0, 1)")
            if self.cg_max_iterations < 1:
                bad("cg_max_iterations", "must be >= 1")
            if not (0.0 < self.inversion_floor <= 1.0):
                bad("inversion_floor", "must be in (0, 1]")
            if not (isinstance(self.anderson_depth, int) and 0 <= self.anderson_depth <= 6):
                bad("anderson_depth", "must be an integer in [0, 6]")
            if self.contact_iterations < 1:
                bad("contact_iterations", "must be >= 1")
            if not (0.0 < self.contact_tolerance < 1.0):
                bad("contact_tolerance", "must be a fraction of the radius sum in (0, 1), e.g. 0.01")
            if not (self.drag >= 0.0 and math.isfinite(self.drag)):
                bad("drag", "must be >= 0 [1/s]")
            if not (0.0 < self.regularization < 0.1):
                bad("regularization", "must be in (0, 0.1)")

    # ------------------------------------------------------------------ attributes
    @classmethod
    def register_custom_attributes(cls, builder: ModelBuilder) -> None:
        """Declare the ``pd`` namespace on ``builder`` (idempotent). Call before adding bodies.

        - frequency ``pd:material``: ``material_youngs_modulus`` [Pa], ``material_poisson_ratio`` [-],
          ``material_density`` [kg/m^3], ``material_damping`` [s], ``material_deviatoric_fraction`` [-],
          ``material_friction`` [-], ``material_friction_angle`` [deg] and ``material_cohesion`` [Pa] (Drucker-Prager
          plasticity; a negative friction angle, the default, marks an elastic row), ``material_dp_match`` (0 compression
          meridian, 1 plane strain), ``material_critical_stretch`` [-] (fracture; 0 = unbreakable), ``material_granular``
          (1: a :class:`~newton_nonlocal.GranularMaterial` or :class:`~newton_nonlocal.ViscoelasticMaterial` row, its
          particles renew their bonds every substep), ``material_viscosity`` [Pa s] (Maxwell relaxation of a
          :class:`~newton_nonlocal.ViscoelasticMaterial`; 0 = none);
        - frequency ``pd:body``: ``body_kind`` (3 solid, 2 shell, 1 rod), ``body_spacing`` [m], ``body_horizon``
          (horizon in spacings its bonds were authored with, 0 = the solver builds them);
        - frequency ``pd:bond``: ``bond_a``, ``bond_b`` (particle indices of an unordered bond, offset by
          ``replicate``), written by :func:`newton_nonlocal.add_bonds`;
        - per particle: ``pd:material`` and ``pd:body`` (int32 rows, -1 = not a peridynamic particle, offset by
          ``replicate``), ``pd:volume`` [m^3], ``pd:collide`` (0 for a rod's virtual particles),
          ``pd:attach_body`` (Newton body the particle follows, -1 none) and ``pd:attach_offset`` [m] (its
          position in that body's frame).
        """
        if f"{NAMESPACE}:material" in builder.custom_attributes:
            return
        CA = ModelBuilder.CustomAttribute
        F = Model.AttributeFrequency
        builder.add_custom_frequency(ModelBuilder.CustomFrequency(name="material", namespace=NAMESPACE))
        builder.add_custom_frequency(ModelBuilder.CustomFrequency(name="body", namespace=NAMESPACE))
        for name in ("youngs_modulus", "poisson_ratio", "density", "damping", "deviatoric_fraction", "friction",
                     "cohesion", "critical_stretch", "viscosity"):
            builder.add_custom_attribute(CA(name=f"material_{name}", frequency=f"{NAMESPACE}:material",
                                            dtype=wp.float32, namespace=NAMESPACE))
        builder.add_custom_attribute(CA(name="material_friction_angle", frequency=f"{NAMESPACE}:material",
                                        dtype=wp.float32, namespace=NAMESPACE, default=-1.0))
        builder.add_custom_attribute(CA(name="material_dp_match", frequency=f"{NAMESPACE}:material",
                                        dtype=wp.int32, namespace=NAMESPACE, default=0))
        builder.add_custom_attribute(CA(name="material_granular", frequency=f"{NAMESPACE}:material",
                                        dtype=wp.int32, namespace=NAMESPACE, default=0))
        builder.add_custom_attribute(CA(name="body_kind", frequency=f"{NAMESPACE}:body", dtype=wp.int32,
                                        namespace=NAMESPACE))
        builder.add_custom_attribute(CA(name="body_spacing", frequency=f"{NAMESPACE}:body", dtype=wp.float32,
                                        namespace=NAMESPACE))
        builder.add_custom_attribute(CA(name="body_horizon", frequency=f"{NAMESPACE}:body", dtype=wp.float32,
                                        namespace=NAMESPACE, default=0.0))
        builder.add_custom_frequency(ModelBuilder.CustomFrequency(name="bond", namespace=NAMESPACE))
        for end in ("a", "b"):
            builder.add_custom_attribute(CA(name=f"bond_{end}", frequency=f"{NAMESPACE}:bond", dtype=wp.int32,
                                            namespace=NAMESPACE, references=F.PARTICLE))
        builder.add_custom_attribute(CA(name="material", frequency=F.PARTICLE, dtype=wp.int32, namespace=NAMESPACE,
                                        default=-1, references=f"{NAMESPACE}:material"))
        builder.add_custom_attribute(CA(name="body", frequency=F.PARTICLE, dtype=wp.int32, namespace=NAMESPACE,
                                        default=-1, references=f"{NAMESPACE}:body"))
        builder.add_custom_attribute(CA(name="volume", frequency=F.PARTICLE, dtype=wp.float32, namespace=NAMESPACE,
                                        default=0.0))
        builder.add_custom_attribute(CA(name="collide", frequency=F.PARTICLE, dtype=wp.int32, namespace=NAMESPACE,
                                        default=1))
        builder.add_custom_attribute(CA(name="attach_body", frequency=F.PARTICLE, dtype=wp.int32, namespace=NAMESPACE,
                                        default=-1, references=F.BODY))
        builder.add_custom_attribute(CA(name="attach_offset", frequency=F.PARTICLE, dtype=wp.vec3,
                                        namespace=NAMESPACE, default=wp.vec3(0.0)))

    # ------------------------------------------------------------------ set-up
    def __init__(self, model: Model, config: SolverProjectivePeridynamics.Config | None = None):
        super().__init__(model)
        self.config = cfg = config if config is not None else SolverProjectivePeridynamics.Config()
        cfg.validate()
        ns = getattr(model, NAMESPACE, None)
        if ns is None or not hasattr(ns, "material"):
            raise ValueError(
                "SolverProjectivePeridynamics: the model has no 'pd' attributes; call "
                "SolverProjectivePeridynamics.register_custom_attributes(builder) and add bodies with "
                "newton_nonlocal.add_elastic_box(...) (or another authoring helper)"
            )
        dev = self.device
        self._n = n = model.particle_count
        material = ns.material.numpy() if n else np.zeros(0, np.int32)
        body = ns.body.numpy() if n else np.zeros(0, np.int32)
        flags = model.particle_flags.numpy() if n else np.zeros(0, np.int32)
        pd = (material >= 0) & (body >= 0) & ((flags & 1) != 0)
        self.particle_count = int(np.count_nonzero(pd))
        if self.particle_count == 0:
            raise ValueError(
                "SolverProjectivePeridynamics: the model has no peridynamic particles; add a body with "
                "newton_nonlocal.add_elastic_box(...), add_elastic_mesh, add_cloth_grid or add_rod" + entry_hint(model)
            )
        q = model.particle_q.numpy()
        bad = np.where(pd & ~np.all(np.isfinite(q), axis=1))[0]
        if len(bad):
            raise ValueError(
                f"SolverProjectivePeridynamics: particle {int(bad[0])} has a non-finite position {q[bad[0]]}")
        qd = model.particle_qd.numpy()
        bad = np.where(pd & ~np.all(np.isfinite(qd), axis=1))[0]
        if len(bad):
            raise ValueError(
                f"SolverProjectivePeridynamics: particle {int(bad[0])} has a non-finite velocity {qd[bad[0]]}")
        E = ns.material_youngs_modulus.numpy()
        nmat = len(E)
        if np.any(material[pd] >= nmat):
            raise ValueError("SolverProjectivePeridynamics: a particle references an unknown pd material row")
        tables = self._material_tables()
        damping, friction, crit, gran_rows = tables["damping"], tables["friction"], tables["crit"], tables["granular"]
        kinds = ns.body_kind.numpy()
        spacings = ns.body_spacing.numpy()
        if np.any(body[pd] >= len(kinds)):
            raise ValueError("SolverProjectivePeridynamics: a particle references an unknown pd body row")
        vol = ns.volume.numpy().astype(np.float64)
        badv = np.where(pd & ~(vol > 0.0))[0]
        if len(badv):
            raise ValueError(
                f"SolverProjectivePeridynamics: particle {int(badv[0])} has no volume (pd:volume = {vol[badv[0]]}); "
                "author bodies with the newton_nonlocal helpers")
        self.body_count = int(len(np.unique(body[pd])))

        # per-particle coefficients from the calibration of each (body kind, material)
        pkind = np.zeros(n, np.int32)
        pspacing = np.zeros(n, np.float64)
        pkind[pd] = kinds[body[pd]]
        pspacing[pd] = spacings[body[pd]]
        self.spacing_min = float(np.min(pspacing[pd]))
        ratio = cfg.horizon_ratio
        self._pd_mask, self._pd_body, self._pd_vol = pd, body, vol
        self.calibration = {}
        coef, proto_w0 = self._coefficients(material)
        self._active = wp.array(pd.astype(np.int32), dtype=wp.int32, device=dev)
        self._world = model.particle_world
        self._body = ns.body
        self._kind = wp.array(pkind, dtype=wp.int32, device=dev)
        self._vol = wp.array(vol.astype(np.float32), dtype=float, device=dev)
        self._collide = ns.collide
        self._attach_body = ns.attach_body
        self._attach_offset = ns.attach_offset
        self._has_attach = bool(np.any(ns.attach_body.numpy()[pd] >= 0)) if model.body_count else False
        # free bodies (no kinematic or attached particle): the coarse translation correction moves them
        nbody = len(kinds)
        pmass = model.particle_mass.numpy()
        attached = ns.attach_body.numpy() >= 0
        free = np.ones(nbody, np.int32)
        for bid in np.unique(body[pd]):
            sel = pd & (body == bid)
            if np.any(pmass[sel] <= 0.0) or np.any(attached[sel]):
                free[bid] = 0
        self._any_free_body = bool(np.any(free[np.unique(body[pd])] == 1))
        # per-body buffers of the coarse translation correction, only when it runs (Jacobi solvers, option on, a free
        # body)
        self._coarse = int(cfg.conserve_momentum and not cfg.solver.startswith("cg") and self._any_free_body)
        nb = nbody if self._coarse else 1
        # each body's sum is spread over `_coarse_slots` partial sums (particle i adds into slot i % slots) and reduced
        # by a second kernel: one address per body took a million same-address atomics per sweep on a 1 M block
        # (measured on an H100: 129.7 ms per step against 32.1 before the correction existed)
        largest = int(np.max(np.bincount(body[pd]))) if self._coarse else 1
        self._coarse_slots = int(min(256, max(1, largest // 1024)))
        self._body_free = wp.array(free[:nb], dtype=wp.int32, device=dev)
        self._body_sum = wp.zeros(nb * self._coarse_slots, dtype=wp.vec3, device=dev)
        self._body_den = wp.zeros(nb * self._coarse_slots, dtype=wp.mat33, device=dev)
        self._coarse_skip = wp.zeros(nb, dtype=wp.int32, device=dev)
        self._body_contact = wp.zeros(nb, dtype=wp.int32, device=dev)
        if np.any(ns.attach_body.numpy()[pd] >= max(model.body_count, 0)):
            raise ValueError("SolverProjectivePeridynamics: a particle is attached to a body index the model lacks")
        radius = model.particle_radius.numpy()
        self._radius = model.particle_radius
        self._r_max = float(np.max(radius[pd]))
        self._eps = 0.01 * self.spacing_min
        mat_p = np.where(pd, material, 0)
        self._damp = wp.array(np.where(pd, damping[mat_p], 0.0).astype(np.float32), dtype=float, device=dev)
        self._fric = wp.array(np.where(pd, friction[mat_p], 0.0).astype(np.float32), dtype=float, device=dev)
        self._gamma = float(cfg.relaxation)
        # Drucker-Prager plasticity (PlasticMaterial rows: friction angle >= 0): per-particle (A, B, mu, lambda) and
        # the plastic reference F_p, allocated only when some particle is plastic
        # ViscoelasticMaterial rows (viscosity > 0) share the machinery: F = F_e F_p, with a Maxwell relaxation of
        # the deviatoric elastic strain instead of a yield surface (relaxation time tau per particle)
        dp, tau, plastic_p, visco_p = self._yield_constants(material)
        self._plastic = int(np.any(plastic_p | visco_p))
        self._viscoelastic = bool(np.any(visco_p))
        if self._plastic:
            self._dp = wp.array(dp.astype(np.float32), dtype=wp.vec4, device=dev)
            self._fp = wp.array(np.tile(np.eye(3, dtype=np.float32), (n, 1, 1)), dtype=wp.mat33, device=dev)
        else:
            self._fp = wp.zeros(1, dtype=wp.mat33, device=dev)  # never read (plastic = 0)

        # granular particles (GranularMaterial rows) renew their bonds every substep in fixed slots
        gmask = pd & (gran_rows[mat_p] == 1)
        self._granular_mask, self._visco_mask = gmask, visco_p
        self._granular = bool(np.any(gmask))
        sand = gmask & ~visco_p

        # bonds: authored in the model (pd:bond rows, add_bonds) or built here on the device
        self.rest_q = wp.clone(model.particle_q)
        authored = self._authored_bonds(ns, pd, body, n)
        if authored is not None and self._granular:
            raise ValueError("SolverProjectivePeridynamics: granular bodies build their own bonds (renewed every "
                             "substep); remove the pd:bond rows (add_bonds) of the scene or use an ElasticMaterial")
        if authored is not None:
            start, bj = authored
            cnt = np.diff(start)
        else:
            cnt, fill = build_bond_lists(self.rest_q, self._world, self._body, self._active,
                                         (ratio * pspacing).astype(np.float32), dev)
        lonely = np.where(pd & (cnt == 0))[0]
        if len(lonely):
            raise ValueError(
                f"SolverProjectivePeridynamics: {len(lonely)} particles have no bond (e.g. particle {int(lonely[0])} "
                f"of body row {int(body[lonely[0]])} at {q[lonely[0]]}); every particle needs a neighbour of its own "
                f"body within horizon_ratio ({ratio}) x spacing")
        if authored is None:
            slots = cnt
            if self._granular:
                cap = cfg.granular_bonds
                if int(np.max(cnt[gmask])) > cap:
                    raise ValueError(
                        f"SolverProjectivePeridynamics: a granular particle has {int(np.max(cnt[gmask]))} neighbours at "
                        f"rest, more than Config.granular_bonds = {cap}; raise granular_bonds or lower horizon_ratio")
                slots = np.where(gmask, cap, cnt)
            start = np.zeros(n + 1, np.int32)
            start[1:] = np.cumsum(slots)
            self._bond_start = wp.array(start, dtype=wp.int32, device=dev)
            self._bond_j = fill(self._bond_start, int(start[-1]))
            if self._granular:  # the unused granular slots point to their own particle (like broken bonds)
                bj = self._bond_j.numpy()
                for i in np.where(gmask & (cnt < slots))[0]:
                    bj[start[i] + cnt[i]:start[i + 1]] = i
                self._bond_j = wp.array(bj, dtype=wp.int32, device=dev)
        else:
            self._bond_start = wp.array(start, dtype=wp.int32, device=dev)
            self._bond_j = wp.array(bj if len(bj) else np.zeros(1, np.int32), dtype=wp.int32, device=dev)
        self.bond_count = int(start[-1])
        self._bond_xi = wp.zeros(max(self.bond_count, 1), dtype=wp.vec3, device=dev)
        self._kinv = wp.zeros(n, dtype=wp.mat33, device=dev)
        w0 = wp.zeros(n, dtype=float, device=dev)
        wp.launch(kernels.shape_matrices, dim=n,
                  inputs=[self.rest_q, self._bond_start, self._bond_j, self._vol, cfg.regularization],
                  outputs=[self._bond_xi, self._kinv, w0], device=dev)
        corr = np.ones(n)
        if cfg.surface_correction:
            w0n = w0.numpy().astype(np.float64)
            corr[pd] = np.clip(proto_w0[pd] / np.maximum(w0n[pd], 1e-30), 1.0, 4.0)
            coef *= corr[:, None]
        self._corr = corr
        self._coef = wp.array(coef.astype(np.float32), dtype=wp.vec4, device=dev)
        self._shapes, self._shape_ids = build_shape_set(model, solver_name="SolverProjectivePeridynamics")
        # Coulomb friction against solids: only if some material row has friction and some shape collides; the
        # per-body contact load it needs is spread over slots like the coarse correction's sums
        fr = self._fric.numpy()
        self._friction_on = bool(np.any(fr > 0.0) and self._shapes.count > 0 and np.any(self._collide.numpy()[pd] != 0))
        if self._friction_on:
            nbf = len(kinds)
            self._f_slots = int(min(256, max(1, int(np.max(np.bincount(body[pd]))) // 1024)))
            self._f_free = wp.array(free.astype(np.int32), dtype=wp.int32, device=dev)
        else:  # f_slots = 0 tells the local step that there is no friction against solids
            nbf, self._f_slots = 1, 0
            self._f_free = wp.zeros(1, dtype=wp.int32, device=dev)
        self._f_load = wp.zeros(nbf * max(self._f_slots, 1), dtype=wp.vec3, device=dev)
        self._f_count = wp.zeros(nbf * max(self._f_slots, 1), dtype=wp.vec3, device=dev)
        couple = (cfg.body_coupling != "none" and self._shapes.count > 0
                  and touches_dynamic_body(model, self._shape_ids))
        self._couple = int(couple)
        self._impulse = wp.zeros(max(model.body_count, 1) if couple else 1, dtype=wp.spatial_vector, device=dev)
        self._body_q_pred = wp.zeros(model.body_count if couple else 0, dtype=wp.transform, device=dev)

        # step buffers
        self._x_n = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._y_star = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._y0 = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._stats = wp.zeros(8, dtype=float, device=dev)
        self._timer = wp.zeros(4, dtype=float, device=dev)
        self._vmax = wp.zeros(1, dtype=float, device=dev)
        self._continue = wp.zeros(1, dtype=wp.int32, device=dev)
        g = model.gravity.numpy()
        self._g_mag = float(np.max(np.linalg.norm(g, axis=1))) if len(g) else 0.0
        self._out = wp.zeros(2, dtype=float, device=dev)
        self._last_h = None

        self.pipeline = Pipeline()
        if self._viscoelastic:
            warnings.warn(
                "SolverProjectivePeridynamics: ViscoelasticMaterial is experimental: the Maxwell relaxation is checked "
                "against its closed form and the fluid flows and renews its neighbours, but the thesis' uniform-"
                "spacing constraint (eq. 123-126) is not implemented, and with the default Jacobi-Chebyshev x 20 a "
                "10 m/s impact at dt = 1/30 s gained energy (3x): use solver='cg' for impacts (docs/peridynamics.md, "
                "'Viscoelastic fluid')",
                stacklevel=2)
        if self._granular and np.any(sand):
            warnings.warn(
                "SolverProjectivePeridynamics: GranularMaterial is experimental: neighbour renewal works (grains "
                "separate and re-bond, sand at rest in a box stays at rest, a tall column collapses), but piles do "
                "not yet come to rest at their angle of repose (validation card 15 fails: squat cohesionless columns "
                "stand), plastic flow depends strongly on the iteration count, and the default Jacobi-Chebyshev x 20 "
                "gained energy in a fast impact on sand (use solver='cg' or >= 80 iterations; docs/peridynamics.md, "
                "'Granular')",
                stacklevel=2)
        if self._granular:
            self.pipeline.add(_Granular(self, gmask, pspacing))
        bodies_per_world = self._bodies_per_world(body, pd)
        self._contact_in_solve = bool(cfg.self_collision and bodies_per_world > 1 and cfg.contact_in_solve)
        # the coarse correction of bodies in contact: one group per world (index world + 1), only when both run
        ng, nbg = 1, 1
        bgroup = np.zeros(1, np.int32)
        if self._coarse and self._contact_in_solve:
            pw = model.particle_world.numpy()
            bgroup = np.zeros(nbody, np.int32)
            bgroup[body[pd]] = np.maximum(pw[pd], -1) + 1
            ng, nbg = int(bgroup.max()) + 1, bgroup.shape[0]
        self._body_group = wp.array(bgroup[:nbg], dtype=wp.int32, device=dev)
        self._group_sum = wp.zeros(ng, dtype=wp.vec3, device=dev)
        self._group_den = wp.zeros(ng, dtype=wp.mat33, device=dev)
        self.pipeline.add(_Predict(self))
        self.pipeline.add(_Elasticity(self))
        if self._plastic:
            self.pipeline.add(_Plasticity(self, np.where(visco_p, tau, 0.0) if self._viscoelastic else None))
            if np.any(plastic_p) and cfg.substeps < 2 and cfg.tolerance <= 0.0:
                warnings.warn(
                    "SolverProjectivePeridynamics: plastic materials with Config.substeps = 1 are far from converged "
                    "near their collapse load: measured, a column at 0.85 x its critical height stood at 0.93 H0 "
                    "with 20 iterations x 1 substep, collapsed to 0.72 H0 with 20 x 2 and to 0.68 H0 converged "
                    "(80 x 4; docs/peridynamics.md); use substeps >= 2 where collapse loads matter",
                    stacklevel=2)
        if self._friction_on:
            self.pipeline.add(_FrictionLoad(self))
        if cfg.self_collision and bodies_per_world > 1:
            self.pipeline.add(_SelfContact(self))
        self.pipeline.add(_Finalize(self))
        if self._friction_on:
            self.pipeline.add(_Friction(self))
        if couple:
            self.pipeline.add(_BodyReaction(self))
        sc = np.where(pd, crit[np.where(pd, material, 0)], 0.0)
        self._fracture = bool(np.any(sc > 0.0))
        if self._fracture and self._granular:
            raise ValueError("SolverProjectivePeridynamics: fracture (a material with critical_stretch > 0) and a "
                             "GranularMaterial cannot share a solver yet (fracture rebuilds every shape matrix from "
                             "the rest state); simulate them with two solvers")
        if self._fracture:
            self._critical_stretch = wp.array(sc.astype(np.float32), dtype=float, device=dev)
            self.pipeline.add(_Fracture(self))

    def notify_model_changed(self, flags) -> None:
        """Take up changed particle materials (phase change; thesis fig. 55): call with :data:`PARTICLE_MATERIALS`
        (or ``newton.ModelFlags.ALL``) after writing new rows into ``model.pd.material`` (per particle) or new
        values into the ``pd:material_*`` rows. Other flags are ignored (shapes and bodies are read every step).

        What changes: the bond coefficients (calibrated again per body and material), damping, friction, the
        Drucker-Prager constants and the critical stretch; particle masses follow the new density
        (``model.particle_mass``, kinematic particles stay kinematic). What is kept: positions, velocities, bonds,
        broken bonds and the plastic reference ``F_p`` - a plastic body switched to an elastic material keeps its
        permanent deformation as its new rest shape; an elastic body switched to a plastic one starts from
        ``F_p = I``. Effects follow on demand: the first plastic (or breakable) row allocates and starts the
        ``plasticity`` (``fracture``) effect; it then stays (its state is kept). Rows for the materials a body
        will switch to are made at authoring time with :func:`newton_nonlocal.elastic_material_row`. Not
        supported (ValueError): particles entering or leaving a :class:`~newton_nonlocal.GranularMaterial` or
        :class:`~newton_nonlocal.ViscoelasticMaterial` (their bond slots are laid out when the solver is made),
        rows the model does not have. A CUDA graph captured before the call must be captured again when an
        effect was added. Host-side (reads and writes the model); not for inside a captured step."""
        f = int(flags)
        full = int(newton.ModelFlags.ALL)
        if not (f & PARTICLE_MATERIALS or (f & full) == full):
            return
        self._update_materials()

    def _update_materials(self) -> None:
        ns = getattr(self.model, NAMESPACE)
        pd, n, dev = self._pd_mask, self._n, self.device
        material = ns.material.numpy()
        t = self._material_tables()
        nmat = len(t["E"])
        bad = np.where(pd & ((material < 0) | (material >= nmat)))[0]
        if len(bad):
            i = int(bad[0])
            raise ValueError(
                f"SolverProjectivePeridynamics.notify_model_changed: particle {i} has pd:material {int(material[i])}, "
                f"not one of the model's {nmat} pd material rows; make the rows a body will switch to before "
                "finalize with newton_nonlocal.elastic_material_row(builder, material)")
        mat_p = np.where(pd, material, 0)
        gmask = pd & (t["granular"][mat_p] == 1)
        dp, tau, plastic_p, visco_p = self._yield_constants(material)
        for mask, old, what in ((gmask, self._granular_mask, "GranularMaterial or ViscoelasticMaterial"),
                                (visco_p, self._visco_mask, "ViscoelasticMaterial")):
            moved = np.where(mask != old)[0]
            if len(moved):
                i = int(moved[0])
                raise ValueError(
                    f"SolverProjectivePeridynamics.notify_model_changed: particle {i} would "
                    f"{'enter' if mask[i] else 'leave'} a {what} row ({len(moved)} particles in all); switching into or "
                    "out of renewing materials at run time is not supported (their bond slots are laid out when the "
                    "solver is made): make a new solver from the model")
        coef, _ = self._coefficients(material)
        self._coef.assign((coef * self._corr[:, None]).astype(np.float32))
        self._damp.assign(np.where(pd, t["damping"][mat_p], 0.0).astype(np.float32))
        self._fric.assign(np.where(pd, t["friction"][mat_p], 0.0).astype(np.float32))
        mass = self.model.particle_mass.numpy().astype(np.float64)
        new_mass = np.where(pd & (mass > 0.0), t["density"][mat_p].astype(np.float64) * self._pd_vol, mass)
        self.model.particle_mass.assign(new_mass.astype(np.float32))
        self.model.particle_inv_mass.assign(
            np.where(new_mass > 0.0, 1.0 / np.maximum(new_mass, 1e-30), 0.0).astype(np.float32))
        if np.any(plastic_p | visco_p) and not self._plastic:
            self._dp = wp.array(dp.astype(np.float32), dtype=wp.vec4, device=dev)
            self._fp = wp.array(np.tile(np.eye(3, dtype=np.float32), (n, 1, 1)), dtype=wp.mat33, device=dev)
            self._plastic = 1
            self.pipeline.add(_Plasticity(self, None))
        elif self._plastic:
            self._dp.assign(dp.astype(np.float32))
        sc = np.where(pd, t["crit"][mat_p], 0.0).astype(np.float32)
        if np.any(sc > 0.0) and not self._fracture:
            if self._granular:
                raise ValueError("SolverProjectivePeridynamics.notify_model_changed: fracture (critical_stretch > 0) "
                                 "and a GranularMaterial cannot share a solver yet; simulate them with two solvers")
            self._critical_stretch = wp.array(sc, dtype=float, device=dev)
            self._fracture = True
            self.pipeline.add(_Fracture(self))
        elif self._fracture:
            self._critical_stretch.assign(sc)

    def _material_tables(self) -> dict:
        """The ``pd:material`` rows of the model as NumPy arrays (defaults where an attribute is absent)."""
        ns = getattr(self.model, NAMESPACE)
        E = ns.material_youngs_modulus.numpy()
        k = len(E)

        def get(name, default, dtype=np.float32):
            return getattr(ns, name).numpy() if hasattr(ns, name) else np.full(k, default, dtype)

        return {"E": E, "nu": ns.material_poisson_ratio.numpy(), "density": get("material_density", 1000.0),
                "damping": ns.material_damping.numpy(), "beta": ns.material_deviatoric_fraction.numpy(),
                "friction": ns.material_friction.numpy(), "phi": get("material_friction_angle", -1.0),
                "cohesion": get("material_cohesion", 0.0), "crit": get("material_critical_stretch", 0.0),
                "dp_match": get("material_dp_match", 0, np.int32), "granular": get("material_granular", 0, np.int32),
                "viscosity": get("material_viscosity", 0.0)}

    def _coefficients(self, material: np.ndarray):
        """Per-particle bond coefficients ``(n, 4)`` of the calibration of each (body kind, material) and the
        prototype neighbourhood volume of each particle (before the surface correction); fills
        :attr:`calibration`."""
        ns = getattr(self.model, NAMESPACE)
        t = self._material_tables()
        E, nu, beta = t["E"], t["nu"], t["beta"]
        pd, body, vol = self._pd_mask, self._pd_body, self._pd_vol
        kinds = ns.body_kind.numpy()
        spacings = ns.body_spacing.numpy()
        horizons = ns.body_horizon.numpy() if hasattr(ns, "body_horizon") else np.zeros(len(kinds))
        ratio = self.config.horizon_ratio
        n = self._n
        coef = np.zeros((n, 4), np.float64)
        proto_w0 = np.zeros(n, np.float64)
        for bid in np.unique(body[pd]):
            sel = pd & (body == bid)
            mats = np.unique(material[sel])
            k = int(kinds[bid])
            dx = float(spacings[bid])
            v_ref = float(np.median(vol[sel]))
            b_ratio = float(horizons[bid]) if horizons[bid] > 0.0 else ratio
            offs = prototype_offsets(k, b_ratio)
            w0_proto = float(np.mean([len(o) for o in offs])) * v_ref
            for m in mats:
                c, kv, kd, nu_model = calibrate(k, float(E[m]), float(nu[m]), v_ref, b_ratio)
                if k == KIND_SHELL and abs(nu_model - float(nu[m])) > 0.01:
                    key = ("shell_nu", int(m))
                    if key not in self.calibration:
                        warnings.warn(
                            f"SolverProjectivePeridynamics: material row {int(m)} asks for poisson_ratio {nu[m]:.3g}; "
                            f"a one-layer shell can only represent its lattice's {nu_model:.3g} in-plane (thesis "
                            "bond energy); the Young's modulus is matched, the Poisson ratio is not",
                            stacklevel=3)
                self.calibration[(int(bid), int(m))] = {"kind": KIND_NAMES[k], "c": c, "kv": kv, "kd": kd,
                                                        "poisson_ratio_model": nu_model, "spacing": dx}
                sm = sel & (material == m)
                b_ = float(beta[m])
                coef[sm, 0] = b_ * c
                coef[sm, 1] = 2.0 * (1.0 - b_) * c
                coef[sm, 2] = kv
                coef[sm, 3] = kd
            proto_w0[sel] = w0_proto
        return coef, proto_w0

    def _yield_constants(self, material: np.ndarray):
        """Per-particle Drucker-Prager constants ``(n, 4)`` = (A, B, mu, lambda) (A < 0: elastic; A = 3e38: a Maxwell
        fluid that never yields), the Maxwell relaxation time tau [s] (0: none) and the plastic / viscoelastic
        masks."""
        t = self._material_tables()
        E, nu, phi, visc = t["E"], t["nu"], t["phi"], t["viscosity"]
        pd = self._pd_mask
        n = self._n
        plastic_rows = np.where(phi >= 0.0)[0]
        visco_rows = np.where(visc > 0.0)[0]
        plastic_p = pd & np.isin(material, plastic_rows)
        visco_p = pd & np.isin(material, visco_rows)
        dp = np.zeros((n, 4), np.float64)
        dp[:, 0] = -1.0
        tau = np.zeros(n, np.float64)
        for m in set(plastic_rows.tolist()) | set(visco_rows.tolist()):
            e_, nu_ = float(E[m]), float(nu[m])
            mu_, lam_ = e_ / (2.0 * (1.0 + nu_)), e_ * nu_ / ((1.0 + nu_) * (1.0 - 2.0 * nu_))
            if visc[m] > 0.0:
                sel = visco_p & (material == m)
                dp[sel] = (3.0e38, 0.0, mu_, lam_)  # never yields: the flow is the Maxwell relaxation
                tau[sel] = float(visc[m]) / mu_
                continue
            sel = plastic_p & (material == m)
            a_, b_ = drucker_prager_constants(float(phi[m]), float(t["cohesion"][m]),
                                              "plane_strain" if t["dp_match"][m] == 1 else "compression")
            dp[sel] = (a_, b_, mu_, lam_)
        return dp, tau, plastic_p, visco_p

    def _authored_bonds(self, ns, pd, body, n):
        """CSR ``(start, j)`` of the bonds authored as ``pd:bond`` rows (both directions), or None."""
        a = ns.bond_a.numpy() if hasattr(ns, "bond_a") else np.zeros(0, np.int32)
        if len(a) == 0:
            return None
        b = ns.bond_b.numpy()
        horizons = ns.body_horizon.numpy()
        missing = [int(x) for x in np.unique(body[pd]) if horizons[x] <= 0.0]
        if missing:
            raise ValueError(
                f"SolverProjectivePeridynamics: the model has authored bonds, but body row(s) {missing[:5]} have none; "
                "call newton_nonlocal.add_bonds(builder) after adding every body (or author no bonds at all)")
        ok = (a >= 0) & (b >= 0) & (a < n) & (b < n)
        a, b = a[ok], b[ok]
        ii = np.concatenate([a, b])
        jj = np.concatenate([b, a])
        order = np.lexsort((jj, ii))
        ii, jj = ii[order], jj[order]
        start = np.zeros(n + 1, np.int32)
        start[1:] = np.cumsum(np.bincount(ii, minlength=n))
        return start, jj.astype(np.int32)

    def _bodies_per_world(self, body, pd) -> int:
        w = self.model.particle_world.numpy()
        best = 0
        for wi in np.unique(w[pd]):
            best = max(best, len(np.unique(body[pd & (w == wi)])))
        return best

    def _bind_bodies(self, body_q, body_qd):
        if self.model.body_count:
            self._shapes.body_q = body_q
            self._shapes.body_qd = body_qd if body_qd is not None else wp.zeros(
                self.model.body_count, dtype=wp.spatial_vector, device=self.device)

    # ------------------------------------------------------------------ stepping
    @property
    def active_effects(self) -> tuple[str, ...]:
        """Names of the effects this solver runs per substep, in order."""
        return self.pipeline.active

    def collect_body_wrenches(self, body_f: wp.array | None = None) -> wp.array | None:
        """The particles' push on each dynamic body over the last :meth:`step`, as a wrench [N, N m] (world frame,
        torque about the body's centre of mass) averaged over the step: added into ``body_f`` (``(body_count,)``
        ``spatial_vector``, e.g. the rigid solver's ``state.body_f``) and returned. Device-side (capturable).

        Returns None (and adds nothing) when no dynamic body is touched by a shape the particles collide with (the
        ``body_reaction`` effect is then not in :attr:`active_effects`). The coupling is lagged: the rigid solver
        applies the wrench of the particle step before; see docs/peridynamics.md, "Rigid bodies".
        """
        eff = self.pipeline.get("body_reaction")
        if eff is None:
            return None
        if body_f is None:
            body_f = wp.zeros(self.model.body_count, dtype=wp.spatial_vector, device=self.device)
        wp.launch(add_wrench, dim=self.model.body_count, inputs=[eff.impulse, self._timer], outputs=[body_f],
                  device=self.device)
        return body_f

    def step(self, state_in, state_out, control, contacts, dt: float, *, observables=None):
        """Advance ``state_in`` by ``dt`` [s] into ``state_out`` (may be the same object).

        ``contacts`` is not used (solids are seen through their signed distances). ``state_in.particle_f`` [N]
        is applied. Bodies are not integrated: their pose and twist are read from ``state_in`` and copied.
        """
        self.validate_observables(observables, contacts)
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"SolverProjectivePeridynamics.step: dt must be a positive finite time [s], got {dt!r}")
        self._coupler_begin_step()
        if state_out is not state_in:
            wp.copy(state_out.particle_q, state_in.particle_q)
            wp.copy(state_out.particle_qd, state_in.particle_qd)
            if self.model.body_count:
                wp.copy(state_out.body_q, state_in.body_q)
                wp.copy(state_out.body_qd, state_in.body_qd)
        self._bind_bodies(state_in.body_q, state_in.body_qd)
        self._stats.zero_()
        sc = self.pipeline.get("self_contact")
        if sc is not None:
            sc.passes.zero_()
        eff = self.pipeline.get("body_reaction")
        if eff is not None:
            eff.impulse.zero_()
            # the particles see the dynamic bodies at their pose predicted to the end of the step
            wp.launch(predict_body_poses, dim=self.model.body_count,
                      inputs=[state_in.body_q, state_in.body_qd, self.model.body_mass, self.model.body_com,
                              float(dt)], outputs=[self._body_q_pred], device=self.device)
            self._shapes.body_q = self._body_q_pred
        self._last_h = float(dt) / self.config.substeps
        body_q = state_in.body_q if self.model.body_count else self._shapes.body_q
        ctx = _Ctx(state_out.particle_q, state_out.particle_qd, state_in.particle_f, body_q)
        dev = self.device
        pl = self.pipeline
        pl.launch("step", kernels.init_step, dim=1, inputs=[float(dt), self._timer, self._vmax], device=dev)
        self._continue.fill_(1)
        wp.capture_while(self._continue, self._substep, ctx=ctx)

    def _substep(self, ctx):
        cfg = self.config
        dev = self.device
        pl = self.pipeline
        pl.launch("step", speed_max, dim=self._n, inputs=[ctx.v, self._active, self._vmax], device=dev)
        pl.launch("step", kernels.choose_substep, dim=1,
                  inputs=[self._vmax, self._g_mag, cfg.max_displacement * self.spacing_min, cfg.substeps,
                          cfg.max_substeps, self._timer], device=dev)
        pl.run(ctx)
        pl.launch("step", kernels.finish_substep, dim=1, inputs=[self._timer, self._stats, self._continue],
                  device=dev)

    # ------------------------------------------------------------------ diagnostics
    def stats(self) -> dict:
        """Diagnostics of the last :meth:`step` (reads the device).

        Keys: ``iterations`` (total over substeps), ``last_update`` (largest particle move of the last sweep,
        in spacings), ``inverted`` (particle-iterations that met a reflected neighbourhood and were recovered),
        ``nan`` (non-finite positions met), ``contacts`` (body-body contact pairs), ``substeps``, ``plastic``
        (particle-iterations that yielded; 0 without plastic materials), ``broken`` (bond directions broken in
        the last step; fracture), ``granular_overflow`` (granular particles only: the largest neighbour count that
        did not fit ``Config.granular_bonds`` since the solver was made, 0 if none); ``contact_passes`` (body-body contact passes run in the step, all substeps).
        """
        st = self._stats.numpy()
        gr = self.pipeline.get("granular")
        sc = self.pipeline.get("self_contact")
        return {
            "granular_overflow": int(gr.overflow.numpy()[0]) if gr is not None else 0,
            "iterations": int(st[kernels.ST_ITER]),
            "last_update": float(st[kernels.ST_UPDATE]) / self.spacing_min,
            "inverted": int(st[kernels.ST_INVERTED]),
            "nan": int(st[kernels.ST_NAN]),
            "contacts": int(st[kernels.ST_CONTACTS]),
            "substeps": int(st[kernels.ST_SUBSTEPS]),
            "plastic": int(st[kernels.ST_PLASTIC]),
            "broken": int(st[kernels.ST_BROKEN]),
            "contact_passes": int(sc.passes.numpy()[1]) if sc is not None else 0,
        }

    def _evaluate(self, y: wp.array | None, h: float):
        """Local step at ``y`` (or at the last step's final iterate) and the residual/energy sums."""
        e = self.pipeline.get("elasticity")
        dev = self.device
        self._timer[1:2].fill_(float(h))
        if y is not None:
            e.scal.zero_()
            wp.copy(e.y_buf[0], y)
        e.local()
        self._out.zero_()
        wp.launch(kernels.residual_and_energy, dim=self._n,
                  inputs=[e.y_buf, e.scal, self._x_n, self._y_star, self._bond_start, self._bond_j, self._bond_xi,
                          self._vol, self._coef, self._damp, e.F, e.G, e.c_target, e.c_weight, e.c_normal, e.c_tw, e.c_force,
                          self.model.particle_mass, self.model.particle_inv_mass, self._active, self._timer,
                          self._fp, self._plastic],
                  outputs=[self._out], device=dev)
        return self._out.numpy()

    def damage(self) -> np.ndarray:
        """``(n,)`` fraction of each particle's bonds that have broken (0 intact, 1 detached; reads the device)."""
        d = wp.zeros(self._n, dtype=float, device=self.device)
        wp.launch(kernels.bond_damage, dim=self._n, inputs=[self._bond_start, self._bond_j], outputs=[d],
                  device=self.device)
        return d.numpy()

    def deformation_gradients(self, state) -> wp.array:
        """``(n,)`` ``wp.mat33`` nonlocal deformation gradients of ``state.particle_q`` (after inversion recovery; the
        elastic part ``F F_p^-1`` for plastic particles); overwrites the last step's iteration buffers (call outside
        the hot loop)."""
        self._evaluate(state.particle_q, self._last_h or 1.0)
        return self.pipeline.get("elasticity").F

    def last_step_residual(self) -> float:
        """Norm [N] of the nonlinear residual of eq. 116 at the final iterate of the last substep (the system
        with the local-step targets of that iterate). Zero means the implicit step was solved exactly."""
        if self._last_h is None:
            raise RuntimeError("SolverProjectivePeridynamics.last_step_residual: no step taken yet")
        return float(math.sqrt(max(self._evaluate(None, self._last_h)[0], 0.0)))

    def elastic_energy(self, state) -> float:
        """Elastic energy [J] of ``state.particle_q`` (eq. 112 with the correction terms)."""
        out = self._evaluate(state.particle_q, self._last_h or 1.0)
        return float(out[1])

    def relax_static(self, state, *, iterations: int = 200_000, tolerance: float = 1.0e-4,
                     check_every: int = 1000, callback=None) -> dict:
        """Move ``state`` to the static equilibrium of its elastic bodies under gravity and ``state.particle_f``
        [N], by dynamic relaxation (Jacobi mass scaling: each particle's fictitious mass is its own bond stiffness
        ``sum_j K_ij``, so that a unit step is stable), viscously damped at the rate that is critical for the slowest
        mode the load excites, which a probe measures first (the quarter period to the first kinetic-energy
        peak under the load alone; :func:`kernels.relax_decide`).

        The force balance is the solver's own: the global step's right-hand side of eq. 116 at the targets of a
        local step, without inertia and damping; its fixed point is the state a converged :meth:`step` keeps at
        rest. Meant for quasi-static set-ups (a beam's sag, a pre-loaded body) and for validating the discrete
        model against static closed forms (card 10: ``benchmarks/pd_cantilever.py --relax``), where the
        local/global iteration converges too slowly (docs/peridynamics.md: 300 exact-CG iterations reach a few
        per cent of a slender beam's sag). The iterations cost one local step and one bond pass each; their
        number grows like ``L^2 / (t dx)`` for a beam of length L and thickness t (docs/peridynamics.md).
        Host reads happen every ``check_every`` iterations only; the iterations in between are captured in a CUDA
        graph on a GPU. Positions are summed with Kahan compensation (the last creep of a slender body is made of
        moves below the float32 resolution of its positions); the float32 round-off of the bond forces still
        leaves an uncertainty of the equilibrium (measured on card 10 in docs/peridynamics.md).

        Args:
            state: positions are read and overwritten; velocities of the relaxed particles are set to 0.
                Kinematic (mass 0) and attached particles stay where they are.
            iterations: cap on relaxation iterations.
            tolerance: stop when no particle moved more than ``tolerance`` spacings over the last
                ``check_every`` iterations. The float32 round-off sets a floor under that motion that grows with
                resolution (card 10 at 8 particles across: ~3.4e-4 spacings per 1,000 iterations while the tip
                moved less than 2e-6 of the beam's length, so ``converged`` stayed False at the default); for
                large bodies pass a looser tolerance or watch the quantity of interest through ``callback``.
            check_every: iterations between two convergence checks.
            callback: called after every check as ``callback(iterations_done, motion, positions)`` (motion in
                spacings over the window, ``positions`` the current ``(n,)`` ``wp.vec3`` iterate, read-only), e.g.
                for progress output.

        Returns:
            ``{"iterations", "damping" (viscous damping per iteration of the second phase), "motion" (largest
            displacement over the last check window, in spacings), "converged"}``.

        Raises:
            ValueError: a material with ``deviatoric_fraction > 0`` (its bond targets are not the gradient of
                an energy: the relaxation pumps energy and diverges, measured on the card-10 beam), plasticity,
                viscoelastic or granular materials, particles that collide with shapes (contact is not part of
                the relaxation), or invalid arguments.
        """
        name = "SolverProjectivePeridynamics.relax_static"
        if not (isinstance(iterations, int) and iterations >= 1):
            raise ValueError(f"{name}: iterations = {iterations!r} must be an integer >= 1")
        if not (isinstance(check_every, int) and check_every >= 1):
            raise ValueError(f"{name}: check_every = {check_every!r} must be an integer >= 1")
        if not (tolerance >= 0.0 and math.isfinite(tolerance)):
            raise ValueError(f"{name}: tolerance = {tolerance!r} must be >= 0 spacings")
        if self._plastic or self._granular:
            raise ValueError(f"{name}: plastic, viscoelastic and granular materials are not supported (their "
                             "reference state changes with the load); relax the elastic scene, or use step()")
        pd = self._pd_mask
        coef = self._coef.numpy()
        ns = getattr(self.model, NAMESPACE)
        material = ns.material.numpy()
        dev_rows = sorted({int(m) for m in material[pd & (coef[:, 0] > 0.0)]})
        if dev_rows:
            raise ValueError(
                f"{name}: material row(s) {dev_rows} have deviatoric_fraction > 0; the thesis' deviatoric target "
                "Dir(F xi) is not the gradient of an energy, and the relaxation pumps energy into it (measured: the "
                "card-10 beam diverges at 2/3). Use deviatoric_fraction = 0 for static checks, or step() with drag")
        collide = self._collide.numpy()
        if self._shapes.count > 0 and np.any(collide[pd] != 0):
            raise ValueError(f"{name}: particles collide with {self._shapes.count} shape(s); contact is not part "
                             "of the static relaxation yet (relax without the shapes, or use step() with drag)")
        if not np.all(np.isfinite(state.particle_q.numpy()[pd])):
            raise ValueError(f"{name}: state.particle_q holds NaN or inf")
        dev = self.device
        n = self._n
        inv_mass = self.model.particle_inv_mass.numpy()
        free_np = pd & self._active.numpy().astype(bool) & (inv_mass > 0.0)
        if self._has_attach:
            free_np &= self._attach_body.numpy() < 0
        free = wp.array(free_np.astype(np.int32), dtype=wp.int32, device=dev)
        e = self.pipeline.get("elasticity")
        e.scal.zero_()
        wp.copy(e.y_buf[0], self.rest_q)  # the probe runs from the rest configuration (kernels.relax_decide)
        wp.copy(self._x_n, state.particle_q)
        self._timer[1:2].fill_(1.0)
        vel = wp.zeros(n, dtype=wp.vec3, device=dev)
        comp = wp.zeros(n, dtype=wp.vec3, device=dev)
        start = wp.clone(state.particle_q)
        snap = wp.clone(state.particle_q)
        offset = wp.zeros(n, dtype=wp.vec3, device=dev)
        rx = wp.zeros(6, dtype=float, device=dev)
        flag = wp.zeros(1, dtype=wp.int32, device=dev)
        f_ext = state.particle_f if state.particle_f is not None else wp.zeros(n, dtype=wp.vec3, device=dev)
        bonds = [e.y_buf, self._bond_start, self._bond_j, self._bond_xi, self._vol, self._coef, self._damp, e.F, e.G,
                 self._fp, self._plastic]
        e.local()
        wp.launch(kernels.relax_offset, dim=n, inputs=[*bonds, free, offset], device=dev)

        def one():
            e.local()
            wp.launch(kernels.relax_velocity, dim=n,
                      inputs=[*bonds, self.model.particle_mass, free, self._world, self.model.gravity, f_ext, offset,
                              vel, rx], device=dev)
            wp.launch(kernels.relax_decide, dim=1, inputs=[rx, flag], device=dev)
            wp.launch(kernels.relax_move, dim=n, inputs=[e.y_buf, free, flag, vel, comp, start], device=dev)

        def block(k):
            for _ in range(k):
                one()

        graph = None
        chunk = min(check_every, iterations)
        if wp.get_device(dev).is_cuda:
            with wp.ScopedCapture(device=dev) as cap:
                block(chunk)
            graph = cap.graph
        done, motion, converged = 0, float("inf"), False
        scale = float(self.spacing_min)
        while done < iterations:
            k = min(chunk, iterations - done)
            if graph is not None and k == chunk:
                wp.capture_launch(graph)
            else:
                block(k)
            done += k
            rx[kernels.RX_MOTION : kernels.RX_MOTION + 1].fill_(0.0)
            wp.launch(kernels.relax_motion, dim=n, inputs=[e.y_buf, free, snap, rx], device=dev)
            vals = rx.numpy()
            motion = float(vals[kernels.RX_MOTION]) / scale
            if not math.isfinite(motion):
                raise ValueError(f"{name}: the relaxation produced NaN after {done} iterations")
            if callback is not None:
                callback(done, motion, e.y_buf[0])
            if vals[kernels.RX_PHASE] > 0.0 and motion <= tolerance:
                converged = True
                break
        wp.copy(state.particle_q, e.y_buf[0])
        qd = state.particle_qd.numpy()
        qd[free_np] = 0.0
        state.particle_qd.assign(qd)
        damp = float(rx.numpy()[kernels.RX_DAMP])
        return {"iterations": done, "damping": damp, "motion": motion, "converged": converged}

    def memory_bytes(self) -> dict:
        """Device bytes held by this solver and its effects, and per peridynamic particle."""
        out = solver_memory(self, self.pipeline, self.model, self.particle_count)
        out["bonds"] = self.bond_count
        return out
