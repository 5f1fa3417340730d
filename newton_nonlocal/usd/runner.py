# SPDX-License-Identifier: Apache-2.0
"""Run an :class:`~newton_nonlocal.usd.reader.ImportedScene`: Newton's rigid solver, then our particle solvers.

One frame (``1 / fps`` s):

1. the particle solvers step, in order ``sph`` then ``pd``, each only on its own particles, seeing the bodies at
   their start-of-frame pose as moving solids (the fluid also sees the peridynamic particles, and its push on them
   goes into ``state.particle_f`` before ``pd`` steps: effect ``particle_solids``); each hands back its push on
   every dynamic body it touches
   (``collect_body_wrenches`` of both solvers; explicit and lagged by default; with the fluid's experimental
   implicit coupling the pressure solve already lets the bodies yield);
2. the rigid solver (``nonlocal:rigidSolver``) advances the bodies on a model that holds no particles (so it never
   integrates ours), with Newton's collision pipeline, ``rigidSubsteps`` substeps, the fluid's wrench applied;
3. the new body poses are copied into the particle state.

The lagged coupling needs frames short against the contact's own period (docs/peridynamics.md, "Rigid bodies":
a 0.25 kg box settles on a rubber pad at 240 fps, not at 60).
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

__all__ = ["SceneRunner", "apply_authored_joint_positions"]


class SceneRunner:
    """Finalize the models of an imported scene, build only the solvers it needs, and step frames.

    Args:
        scene: an :class:`~newton_nonlocal.usd.reader.ImportedScene`.
        device: Warp device (default: Warp's default device).
        worlds: copies of the scene, each in its own Newton world (``ModelBuilder.replicate``, all at the same place:
            worlds never interact), e.g. for learning workloads; world ``w`` holds particles
            ``[w n, (w + 1) n)`` and bodies ``[w b, (w + 1) b)`` of the scene's ``n`` particles and ``b`` bodies.
            The exporter writes world 0.

    Attributes:
        model: the Newton model with our particles; ``state``: the current state (after :meth:`step`).
        control: the rigid model's ``newton.Control`` (None without a rigid solver): set joint targets
            (``control.joint_target_q``, ``joint_target_qd``) or joint forces between frames.
        solvers: ``{"sph": SolverNonlocalSPH, "pd": SolverProjectivePeridynamics}`` (only those needed).
        rigid_solver: the Newton solver of the bodies, or None.
        frame, time: frames stepped and simulated time [s].
    """

    def __init__(self, scene, device=None, worlds: int = 1):
        import newton

        from ..core.effects import free_unused_model_buffers
        from ..solvers import SolverNonlocalSPH, SolverProjectivePeridynamics

        self.scene = scene
        self.device = wp.get_device(device)
        self.fps = float(scene.settings["fps"])
        self.dt = 1.0 / self.fps
        if not (isinstance(worlds, int) and worlds >= 1):
            raise ValueError(f"SceneRunner: worlds must be an int >= 1, got {worlds!r}")
        self.worlds = worlds
        self.model = self._replicated(scene.builder, worlds).finalize(self.device)
        free_unused_model_buffers(self.model)  # Newton's particle BVH and hash grid: no solver here reads them
        self.solvers = {}
        if scene.sph_config is not None:
            self.solvers["sph"] = SolverNonlocalSPH(self.model, scene.sph_config)
        if scene.pd_config is not None:
            self.solvers["pd"] = SolverProjectivePeridynamics(self.model, scene.pd_config)
        self.state = self.model.state()  # the particle solvers step it in place (one CUDA graph per frame)
        self._graph = None
        self.use_graph = self.device.is_cuda
        self.rigid_solver = None
        self.control = None
        if scene.rigid_builder is not None:
            self.rigid_model = self._replicated(scene.rigid_builder, worlds).finalize(self.device)
            kind = scene.settings["rigidSolver"]
            if kind == "xpbd":
                self.rigid_solver = newton.solvers.SolverXPBD(self.rigid_model, iterations=4)
            elif kind == "featherstone":
                self.rigid_solver = newton.solvers.SolverFeatherstone(self.rigid_model)
            else:
                self.rigid_solver = newton.solvers.SolverSemiImplicit(self.rigid_model)
            self.initial_joint_positions = self._authored_joint_positions()  # before the states copy joint_q
            self._rs0, self._rs1 = self.rigid_model.state(), self.rigid_model.state()
            newton.eval_fk(self.rigid_model, self.rigid_model.joint_q, self.rigid_model.joint_qd, self._rs0)
            self.control = self.rigid_model.control()
            self._wrench = wp.zeros(self.rigid_model.body_count, dtype=wp.spatial_vector, device=self.device)
            self._pipeline = newton.CollisionPipeline(self.rigid_model)
            self._contacts = self._pipeline.contacts()
            wp.copy(self.state.body_q, self._rs0.body_q)
            wp.copy(self.state.body_qd, self._rs0.body_qd)
        self.frame = 0
        self.time = 0.0
        self.wall = 0.0

    def _authored_joint_positions(self) -> dict:
        """Initial joint positions authored with ``PhysicsJointStateAPI`` (:func:`apply_authored_joint_positions`),
        applied to the rigid model."""
        return apply_authored_joint_positions(self.scene.stage, self.rigid_model)

    @staticmethod
    def _replicated(builder, worlds: int):
        if worlds == 1:
            return builder
        import newton

        b = newton.ModelBuilder(up_axis=builder.up_axis, gravity=builder.gravity)
        b.replicate(builder, worlds)
        return b

    @property
    def effects(self) -> dict[str, tuple[str, ...]]:
        """The effects each particle solver runs (only what the scene's materials ask for)."""
        return {name: s.active_effects for name, s in self.solvers.items()}

    def _rigid_frame(self):
        n = int(self.scene.settings["rigidSubsteps"])
        h = self.dt / max(n, 1)
        for _ in range(max(n, 1)):
            self._rs0.clear_forces()
            wp.copy(self._rs0.body_f, self._wrench)
            self._pipeline.collide(self._rs0, self._contacts)
            self.rigid_solver.step(self._rs0, self._rs1, self.control, self._contacts, h)
            self._rs0, self._rs1 = self._rs1, self._rs0

    def _particle_frame(self):
        sph = self.solvers.get("sph")
        for name, s in self.solvers.items():
            if name == "pd" and sph is not None:  # the fluid's push on the bodies' particles (lagged)
                self.state.particle_f.zero_()
                sph.collect_particle_forces(self.state.particle_f)
            s.step(self.state, self.state, None, None, self.dt)
        if self.rigid_solver is not None:
            self._wrench.zero_()
            for solver in self.solvers.values():  # each adds its push on the dynamic bodies it touches
                solver.collect_body_wrenches(self._wrench)

    def step(self) -> dict:
        """Advance one frame; returns per-solver ``stats()`` (reads the device).

        On CUDA the particle solvers' frame is captured once as a graph (their substep loops are device-side
        ``capture_while``) and replayed; a capture failure falls back to plain launches with a warning.
        """
        t0 = time.perf_counter()
        ran = False
        if self.use_graph and self._graph is None:
            # capture the frame's launches; a graph that cannot be instantiated only fails at its first launch
            # (measured: wp.HashGrid.build inside capture_while, PD self-contact), before anything ran
            try:
                with wp.ScopedCapture(device=self.device) as cap:
                    self._particle_frame()
                wp.capture_launch(cap.graph)
                self._graph = cap.graph
                ran = True
            except Exception as e:  # noqa: BLE001 - report and run without a graph
                import warnings

                warnings.warn(f"SceneRunner: CUDA graph capture failed ({e}); stepping without a graph", stacklevel=2)
                self.use_graph = False
        if not ran:
            if self._graph is not None:
                wp.capture_launch(self._graph)
            else:
                self._particle_frame()
        if self.rigid_solver is not None:  # the particles saw the start-of-frame poses; now the new ones
            self._rigid_frame()
            wp.copy(self.state.body_q, self._rs0.body_q)
            wp.copy(self.state.body_qd, self._rs0.body_qd)
        self.frame += 1
        self.time += self.dt
        stats = {name: s.stats() for name, s in self.solvers.items()}
        self.wall += time.perf_counter() - t0
        return stats

    def nan_particles(self) -> int:
        q = self.state.particle_q.numpy()
        return int(np.count_nonzero(~np.all(np.isfinite(q), axis=1)))


def apply_authored_joint_positions(stage, model) -> dict:
    """Initial positions of revolute and prismatic joints from ``PhysicsJointStateAPI``
    (``state:angular:physics:position`` [deg], ``state:linear:physics:position`` [m]) on their USD prims, which
    Newton's ``add_usd`` leaves at 0 (an ankle authored at 55 deg with limits 30-100 deg would otherwise start
    outside its limits and be snapped in). Sets ``model.joint_q`` (every world; joints are matched by their
    ``joint_label``, the prim path) and returns ``{joint prim path: value}`` [rad or m]."""
    import math

    import newton

    labels = list(getattr(model, "joint_label", []) or [])
    if stage is None or not labels:
        return {}
    types = model.joint_type.numpy()
    q_start = model.joint_q_start.numpy()
    q = model.joint_q.numpy()
    found = {}
    for j, path in enumerate(labels):
        if int(types[j]) not in (int(newton.JointType.REVOLUTE), int(newton.JointType.PRISMATIC)):
            continue
        prim = stage.GetPrimAtPath(path) if isinstance(path, str) and path.startswith("/") else None
        if prim is None or not prim.IsValid():
            continue
        angular = int(types[j]) == int(newton.JointType.REVOLUTE)
        attr = prim.GetAttribute("state:angular:physics:position" if angular else "state:linear:physics:position")
        if not attr or not attr.HasAuthoredValue():
            continue
        v = float(attr.Get())
        v = math.radians(v) if angular else v
        if not math.isfinite(v):
            raise ValueError(f"{path}: {attr.GetName()} = {attr.Get()!r} is not finite")
        q[q_start[j]] = v
        found[path] = v
    if found:
        model.joint_q.assign(q)
    return found
