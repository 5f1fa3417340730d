# SPDX-License-Identifier: Apache-2.0
"""Solvers of newton-nonlocal (plug into Newton's ``solver.step(state_in, state_out, control, contacts, dt)``)."""

from .peridynamics import EmbeddedMesh, SolverProjectivePeridynamics
from .sph import SolverNonlocalSPH

__all__ = ["EmbeddedMesh", "SolverNonlocalSPH", "SolverProjectivePeridynamics"]
