# SPDX-License-Identifier: Apache-2.0
"""newton-nonlocal: nonlocal particle solvers (He 2017) for the Newton physics engine.

Public surface: solvers, materials and authoring helpers.
"""

from .authoring import add_fluid_box, add_fluid_mesh, add_fluid_particles
from .materials import WATER, FluidMaterial
from .solvers import SolverNonlocalSPH

__version__ = "0.1.0"

__all__ = [
    "WATER",
    "FluidMaterial",
    "SolverNonlocalSPH",
    "__version__",
    "add_fluid_box",
    "add_fluid_mesh",
    "add_fluid_particles",
]
