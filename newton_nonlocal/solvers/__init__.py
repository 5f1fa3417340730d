# SPDX-License-Identifier: Apache-2.0
"""Solvers of newton-nonlocal (plug into Newton's ``solver.step(state_in, state_out, control, contacts, dt)``)."""

from .peridynamics import PARTICLE_MATERIALS, EmbeddedMesh, SolverProjectivePeridynamics
from .sph import SolverNonlocalSPH

__all__ = ["PARTICLE_MATERIALS", "EmbeddedMesh", "SolverNonlocalSPH", "SolverProjectivePeridynamics"]
