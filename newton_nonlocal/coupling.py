# SPDX-License-Identifier: Apache-2.0
"""Coupling the fluid with particles that live in another Newton model (e.g. a cloth run by Newton's
``SolverVBD`` or ``SolverXPBD``).

Those solvers integrate every active particle of their model, so a fluid cannot share their model (its particles
would be integrated twice). :class:`ParticleMirror` adds a kinematic copy of the other model's particles to the
fluid's builder; every step the copies take the other model's positions and velocities (:meth:`ParticleMirror.pull`),
the fluid sees them as moving solid samples (effect ``particle_solids`` of :class:`~newton_nonlocal.SolverNonlocalSPH`)
and its push goes back into the other state's ``particle_f`` (:meth:`ParticleMirror.push`)::

    mirror = ParticleMirror.add(fluid_builder, cloth_model)
    ...
    mirror.pull(cloth_state, fluid_state)
    sph.step(fluid_state, fluid_state, None, None, dt)
    cloth_state.clear_forces()
    mirror.push(sph, cloth_state)
    vbd.step(cloth_state, cloth_next, control, contacts, dt)

Rigid bodies and robots go either through the lagged loop (:func:`newton_nonlocal.scenes.lagged_rigid_step`: two
models, ``collect_body_wrenches``) or through Newton's own coupler, :class:`SolverCoupledProxy`, on one model
(:func:`couple_with_rigid` builds it; the hooks are in :mod:`newton_nonlocal.core.coupler`).

Peridynamic bodies need none of this: :class:`~newton_nonlocal.SolverProjectivePeridynamics` moves only its own
particles, so it shares the fluid's model (docs/sph.md, "Particles of other solvers").
"""

from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

__all__ = ["ParticleMirror", "couple_with_rigid"]


@wp.kernel
def _pull(src_q: wp.array[wp.vec3], src_qd: wp.array[wp.vec3], src: wp.array[wp.int32], dst: wp.array[wp.int32],
          dst_q: wp.array[wp.vec3], dst_qd: wp.array[wp.vec3]):
    k = wp.tid()
    dst_q[dst[k]] = src_q[src[k]]
    dst_qd[dst[k]] = src_qd[src[k]]


@wp.kernel
def _push(dst_f: wp.array[wp.vec3], src: wp.array[wp.int32], dst: wp.array[wp.int32], src_f: wp.array[wp.vec3]):
    k = wp.tid()
    src_f[src[k]] = src_f[src[k]] + dst_f[dst[k]]


class ParticleMirror:
    """Kinematic copies, in the fluid's model, of particles of another model (see the module docstring).

    Attributes:
        source: ``(k,)`` int32, the particles' indices in the other model.
        target: ``(k,)`` int32, their copies' indices in the fluid's model.
    """

    def __init__(self, source: np.ndarray, target: np.ndarray):
        self._source_np = np.asarray(source, np.int32)
        self._target_np = np.asarray(target, np.int32)
        self.source = None
        self.target = None
        self._forces = None

    @classmethod
    def add(cls, builder, other, indices=None) -> ParticleMirror:
        """Add kinematic copies (mass 0, the other particles' radii) of ``other``'s particles ``indices`` (default:
        all) to ``builder``, at their current positions. ``other`` is a finalized ``newton.Model`` or a
        ``newton.ModelBuilder``. Call before ``builder.finalize``."""
        if hasattr(other, "particle_count") and not isinstance(other.particle_q, list):
            q = other.particle_q.numpy()
            r = other.particle_radius.numpy()
        else:
            q = np.asarray(other.particle_q, np.float64).reshape(-1, 3)
            r = np.asarray(other.particle_radius, np.float64)
        n = len(q)
        idx = np.arange(n) if indices is None else np.asarray(list(indices), np.int64)
        if len(idx) == 0:
            raise ValueError("ParticleMirror.add: no particles to mirror (the other model has none, or indices is "
                             "empty)")
        if np.any((idx < 0) | (idx >= n)):
            raise ValueError(f"ParticleMirror.add: indices must lie in [0, {n}) (the other model's particles)")
        if not np.all(np.isfinite(q[idx])):
            raise ValueError("ParticleMirror.add: a mirrored particle has a non-finite position")
        start = len(builder.particle_q)
        for i in idx:
            builder.add_particle(wp.vec3(*(float(c) for c in q[i])), wp.vec3(0.0), 0.0, radius=float(r[i]))
        return cls(idx, np.arange(start, start + len(idx)))

    @property
    def source_indices(self) -> np.ndarray:
        """The mirrored particles' indices in the other model (NumPy)."""
        return self._source_np

    @property
    def target_indices(self) -> np.ndarray:
        """Their copies' indices in the fluid's model (NumPy)."""
        return self._target_np

    def _bind(self, device):
        if self.source is None or self.source.device != device:
            self.source = wp.array(self._source_np, dtype=wp.int32, device=device)
            self.target = wp.array(self._target_np, dtype=wp.int32, device=device)

    def pull(self, other_state, fluid_state) -> None:
        """Copy the other model's positions and velocities onto the copies (device-side, capturable)."""
        dev = fluid_state.particle_q.device
        self._bind(dev)
        wp.launch(_pull, dim=len(self._source_np),
                  inputs=[other_state.particle_q, other_state.particle_qd, self.source, self.target],
                  outputs=[fluid_state.particle_q, fluid_state.particle_qd], device=dev)

    def push(self, fluid_solver, other_state) -> None:
        """Add the fluid's push on the copies over its last step (:meth:`SolverNonlocalSPH.collect_particle_forces`,
        mean force [N]) into ``other_state.particle_f``."""
        dev = other_state.particle_q.device
        self._bind(dev)
        n = fluid_solver.model.particle_count
        if self._forces is None or self._forces.shape[0] != n:
            self._forces = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._forces.zero_()
        if fluid_solver.collect_particle_forces(self._forces) is None:
            raise ValueError("ParticleMirror.push: the fluid solver does not see the copies (its particle_solids "
                             "effect is off: Config.particle_coupling = False, or a 2D fluid)")
        wp.launch(_push, dim=len(self._source_np), inputs=[self._forces, self.source, self.target],
                  outputs=[other_state.particle_f], device=dev)


def couple_with_rigid(model, particles, rigid, *, bodies=None, joints=None, iterations: int = 2,
                      rigid_substeps: int = 1, relaxation: float = 1.0, in_place: bool = False):
    """Newton's :class:`~newton.solvers.experimental.coupled.SolverCoupledProxy` over one ``model`` that holds
    particles and rigid bodies: the entry ``"rigid"`` (factory ``rigid(view)``, e.g.
    ``lambda v: newton.solvers.SolverFeatherstone(v)``) owns ``bodies`` and ``joints`` (default: all), the entry
    ``"particles"`` (factory ``particles(view)`` returning a solver of this package, or any particle solver the
    coupler supports, e.g. Newton's ``SolverImplicitMPM`` with ``in_place=True`` as in Newton's own coupled MPM
    example) owns every particle, and the bodies are proxies of the particle solver (lagged mode; the particle solver
    gets no proxy contacts: ours see the bodies through their signed distances). ``rigid_substeps``: substeps of
    the rigid entry per step.

    ``iterations`` proxy passes per step (default 2): the rigid solver steps with the particles' push of the last
    pass, the particles step against the bodies, and their push is harvested (``relaxation``: the coupler's fixed
    under-relaxation of that push). With 2 passes a step is the lagged loop of
    :func:`newton_nonlocal.scenes.lagged_rigid_step` (measured: the plate on sand follows it to 1e-6 m); with 1 the
    push reaches the rigid solver one step later (the plate keeps bouncing at +-0.1 m/s; docs/peridynamics.md,
    "Newton's couplers"). Step it like any solver: ``coupler.step(state_0, state_1, control, contacts, dt)`` with
    the rigid solver's contacts (e.g. ``newton.CollisionPipeline(model, soft_contact_max=0)``).
    """
    from newton.solvers.experimental.coupled import SolverCoupledProxy

    bodies = list(range(model.body_count)) if bodies is None else [int(b) for b in bodies]
    joints = list(range(model.joint_count)) if joints is None else [int(j) for j in joints]
    if model.particle_count == 0:
        raise ValueError("couple_with_rigid: the model has no particles (the particle solver's entry would be "
                         "empty)")
    if not bodies:
        raise ValueError("couple_with_rigid: the model has no rigid bodies to couple")
    return SolverCoupledProxy(
        model=model,
        entries=[
            SolverCoupledProxy.Entry(name="rigid", solver=rigid, bodies=bodies, joints=joints,
                                     substeps=int(rigid_substeps)),
            SolverCoupledProxy.Entry(name="particles", solver=particles,
                                     particles=list(range(model.particle_count)), in_place=bool(in_place)),
        ],
        coupling=SolverCoupledProxy.Config(
            proxies=[SolverCoupledProxy.Proxy(source="rigid", destination="particles", bodies=bodies, mode="lagged",
                                              proxy_relaxation=float(relaxation),
                                              collision_pipeline=lambda _view: None)],
            iterations=int(iterations)),
    )
