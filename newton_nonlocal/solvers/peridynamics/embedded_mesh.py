# SPDX-License-Identifier: Apache-2.0
"""Render meshes embedded in a peridynamic body: vertices follow the particles and their deformation gradients."""

from __future__ import annotations

import numpy as np
import warp as wp

from . import kernels

__all__ = ["EmbeddedMesh"]


class EmbeddedMesh:
    """A triangle mesh (e.g. the surface a body was sampled from) carried by one body of a solver.

    Each vertex is bound at construction to the body's particles within ``radius`` (default: the horizon) in the
    rest configuration, with weights ``(1 - d / radius)^2``; :meth:`update` places it at
    ``sum_k w_k (x_k + F_k (v0 - X_k))``, so rigid motion and homogeneous strain are reproduced exactly.

    Args:
        solver: a :class:`~newton_nonlocal.SolverProjectivePeridynamics`.
        vertices: ``(V, 3)`` rest vertex positions [m] (world frame, where the body was authored).
        indices: ``(F, 3)`` triangle indices (kept for export; not used by the deformation).
        particles: any particle index of the body (the body is the one this particle belongs to).
        radius: binding radius [m]; ``max_particles``: particles per vertex.

    Attributes:
        points: ``(V,)`` ``wp.vec3`` deformed vertices after :meth:`update`.
    """

    def __init__(self, solver, vertices, indices, *, particle: int, radius: float | None = None,
                 max_particles: int = 8):
        dev = solver.device
        self.solver = solver
        v = np.asarray(vertices, dtype=np.float32).reshape(-1, 3)
        if len(v) == 0 or not np.all(np.isfinite(v)):
            raise ValueError("EmbeddedMesh: vertices must be a non-empty (V, 3) array of finite positions [m]")
        self.indices = np.asarray(indices, dtype=np.int32).reshape(-1, 3)
        body = solver._body.numpy()
        if not (0 <= int(particle) < solver._n) or body[int(particle)] < 0:
            raise ValueError(f"EmbeddedMesh: particle {particle} is not a peridynamic particle")
        self.body_id = int(body[int(particle)])
        r = float(radius) if radius is not None else float(solver.config.horizon_ratio * solver.spacing_min)
        self.k = int(max_particles)
        self.verts0 = wp.array(v, dtype=wp.vec3, device=dev)
        self.points = wp.zeros(len(v), dtype=wp.vec3, device=dev)
        self.nbr = wp.zeros((len(v), self.k), dtype=wp.int32, device=dev)
        self.wgt = wp.zeros((len(v), self.k), dtype=float, device=dev)
        grid = wp.HashGrid(64, 64, 64, device=dev)
        grid.build(solver.rest_q, 2.0 * r)
        # query wide enough to find a nearest particle for vertices just outside the sampled volume
        wp.launch(kernels.embed_vertices, dim=len(v),
                  inputs=[grid.id, solver.rest_q, solver._body, solver._active, self.verts0, self.body_id, r, self.k],
                  outputs=[self.nbr, self.wgt], device=dev)

    def update(self, state) -> wp.array:
        """Deform the mesh to ``state.particle_q`` (computes the particles' deformation gradients there)."""
        F = self.solver.deformation_gradients(state)
        wp.launch(kernels.deform_vertices, dim=self.points.shape[0],
                  inputs=[state.particle_q, self.solver.rest_q, F, self.verts0, self.nbr, self.wgt, self.k],
                  outputs=[self.points], device=self.solver.device)
        return self.points
