# SPDX-License-Identifier: Apache-2.0
from .embedded_mesh import EmbeddedMesh
from .solver_projective_peridynamics import PARTICLE_MATERIALS, SolverProjectivePeridynamics

__all__ = ["PARTICLE_MATERIALS", "EmbeddedMesh", "SolverProjectivePeridynamics"]
