# SPDX-License-Identifier: Apache-2.0
"""USD for newton-nonlocal: the codeless schema, scene import, running and time-sampled export.

Importing this package registers the schema (``NonlocalSceneAPI``, ``NonlocalParticleMaterialAPI``,
``NonlocalParticleBodyAPI``) with USD. See docs/usd.md for every attribute.
"""

from . import schema
from .reader import ImportedScene, ParticleBody, UsdSceneError, import_usd
from .runner import SceneRunner
from .writer import SceneExporter

schema.register()

__all__ = [
    "ImportedScene",
    "ParticleBody",
    "SceneExporter",
    "SceneRunner",
    "UsdSceneError",
    "import_usd",
]
