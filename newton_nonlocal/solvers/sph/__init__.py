# SPDX-License-Identifier: Apache-2.0
from .solver_nonlocal_sph import SolverNonlocalSPH

__all__ = ["SolverNonlocalSPH"]
