# SPDX-License-Identifier: Apache-2.0
from .embedded_mesh import EmbeddedMesh
from .solver_projective_peridynamics import SolverProjectivePeridynamics

__all__ = ["EmbeddedMesh", "SolverProjectivePeridynamics"]
