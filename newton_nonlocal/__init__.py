# SPDX-License-Identifier: Apache-2.0
"""newton-nonlocal: nonlocal particle solvers (He 2017) for the Newton physics engine.

Public surface: solvers, materials and authoring helpers.
"""

from .authoring import (
    add_bonds,
    add_cloth_grid,
    add_cloth_mesh,
    add_elastic_box,
    add_elastic_mesh,
    add_elastic_particles,
    add_fluid_box,
    add_fluid_mesh,
    add_fluid_particles,
    add_fluid_sphere,
    add_rod,
    attach_particles,
    elastic_material_row,
    pin_particles,
)
from .core.effects import free_unused_model_buffers
from .coupling import ParticleMirror, couple_with_rigid
from .materials import (
    CLOTH,
    RUBBER,
    SAND,
    WATER,
    ElasticMaterial,
    FluidMaterial,
    GranularMaterial,
    PlasticMaterial,
    ViscoelasticMaterial,
)
from .solvers import PARTICLE_MATERIALS, EmbeddedMesh, SolverNonlocalSPH, SolverProjectivePeridynamics

__version__ = "0.1.0"

__all__ = [
    "CLOTH",
    "PARTICLE_MATERIALS",
    "ParticleMirror",
    "couple_with_rigid",
    "RUBBER",
    "SAND",
    "WATER",
    "ElasticMaterial",
    "EmbeddedMesh",
    "FluidMaterial",
    "GranularMaterial",
    "PlasticMaterial",
    "SolverNonlocalSPH",
    "SolverProjectivePeridynamics",
    "ViscoelasticMaterial",
    "__version__",
    "add_bonds",
    "add_cloth_grid",
    "add_cloth_mesh",
    "add_elastic_box",
    "add_elastic_mesh",
    "add_elastic_particles",
    "add_fluid_box",
    "add_fluid_mesh",
    "add_fluid_particles",
    "add_fluid_sphere",
    "add_rod",
    "attach_particles",
    "elastic_material_row",
    "free_unused_model_buffers",
    "pin_particles",
]
