# SPDX-License-Identifier: Apache-2.0
from .solver_projective_peridynamics import SolverProjectivePeridynamics

__all__ = ["SolverProjectivePeridynamics"]
