# SPDX-License-Identifier: Apache-2.0
"""Small pxr helpers to author newton-nonlocal scenes in Python (what the bundled scenes are made with).

Keyword arguments are the schema's attribute names without ``nonlocal:`` (camelCase, as in USD); each is
checked against :mod:`newton_nonlocal.usd.schema` so a typo raises at authoring time.
"""

from __future__ import annotations

from . import schema as S

__all__ = ["apply_particle_body", "define_particle_material", "define_physics_scene"]


def _set(prim, attrs, values: dict, api: str):
    from pxr import Sdf

    table = {a.name: a for a in attrs}
    for k, v in values.items():
        a = table.get(k)
        if a is None:
            if api == "NonlocalSceneAPI" and k.split(":")[0] in S.SCENE_SOLVER_PREFIXES and ":" in k:
                tn = {bool: Sdf.ValueTypeNames.Bool, int: Sdf.ValueTypeNames.Int, float: Sdf.ValueTypeNames.Double,
                      str: Sdf.ValueTypeNames.Token}[type(v)]
                prim.CreateAttribute(f"nonlocal:{k}", tn, custom=False, variability=Sdf.VariabilityUniform).Set(v)
                continue
            raise KeyError(f"{api} has no attribute 'nonlocal:{k}' (known: {sorted(table)})")
        attr = prim.GetAttribute(a.full_name)
        if not attr:
            attr = prim.CreateAttribute(a.full_name, getattr(Sdf.ValueTypeNames, _TYPE[a.usd_type]))
        attr.Set(v)


_TYPE = {"float": "Float", "double": "Double", "int": "Int", "bool": "Bool", "token": "Token", "int[]": "IntArray",
         "float3": "Float3", "vector3f": "Vector3f"}


def define_physics_scene(stage, path: str = "/World/PhysicsScene", *, gravity=(0.0, 0.0, -1.0), g: float = 9.81,
                         **settings):
    """Define (or reuse) the PhysicsScene with ``NonlocalSceneAPI`` and set ``settings`` (e.g. ``fps=30``,
    ``frames=60``, ``**{"sph:densityTolerance": 1e-3}``)."""
    from pxr import Gf, UsdPhysics

    S.register()
    sc = UsdPhysics.Scene.Define(stage, path)
    sc.CreateGravityDirectionAttr(Gf.Vec3f(*gravity))
    sc.CreateGravityMagnitudeAttr(float(g))
    prim = sc.GetPrim()
    prim.ApplyAPI("NonlocalSceneAPI")
    _set(prim, S.SCENE_ATTRS, settings, "NonlocalSceneAPI")
    return prim


def define_particle_material(stage, path: str, model: str, **params):
    """Define a ``UsdShade.Material`` with ``NonlocalParticleMaterialAPI``; ``model`` is a ``nonlocal:model`` token
    and ``params`` are SI values (``density=1000, viscosity=1e-3`` / ``youngsModulus=..., poissonsRatio=...``)."""
    from pxr import UsdShade

    S.register()
    if model not in S.MATERIAL_MODELS:
        raise ValueError(f"unknown material model {model!r}; one of {list(S.MATERIAL_MODELS)}")
    mat = UsdShade.Material.Define(stage, path)
    prim = mat.GetPrim()
    prim.ApplyAPI("NonlocalParticleMaterialAPI")
    _set(prim, S.MATERIAL_ATTRS, {"model": model, **params}, "NonlocalParticleMaterialAPI")
    return prim


def apply_particle_body(prim, material, **params):
    """Apply ``NonlocalParticleBodyAPI`` to a Points / Mesh / Cube / Sphere / BasisCurves prim, bind ``material``
    (a prim or path) with ``material:binding:physics`` and set ``params`` (``spacing=0.02``, ...)."""
    from pxr import Sdf, UsdShade

    S.register()
    prim.ApplyAPI("NonlocalParticleBodyAPI")
    mpath = material.GetPath() if hasattr(material, "GetPath") else Sdf.Path(str(material))
    UsdShade.MaterialBindingAPI.Apply(prim)
    prim.CreateRelationship("material:binding:physics").SetTargets([mpath])
    _set(prim, S.BODY_ATTRS, params, "NonlocalParticleBodyAPI")
    return prim
