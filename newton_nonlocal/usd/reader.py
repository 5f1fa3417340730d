# SPDX-License-Identifier: Apache-2.0
"""Read a USD stage authored with the newton-nonlocal schema into a ``newton.ModelBuilder``.

:func:`import_usd` lets Newton's ``ModelBuilder.add_usd`` import the rigid bodies, articulations and colliders
(with our particle-body prims kept out of it), then samples every ``NonlocalParticleBodyAPI`` prim into particles
of its bound ``NonlocalParticleMaterialAPI`` material. It returns an :class:`ImportedScene` that says which
solvers (and, once built, which effects) the scene needs. Every bad input raises ``UsdSceneError`` naming the
prim and attribute.
"""

from __future__ import annotations

import copy
import difflib
import math
import os
import re
from dataclasses import dataclass, field, fields

import numpy as np

from ..core.kernels import quat_to_matrix_np
from . import schema as S

__all__ = ["ImportedScene", "ParticleBody", "UsdSceneError", "import_usd"]


class UsdSceneError(ValueError):
    """A USD scene cannot be imported; the message names the prim and the attribute."""


@dataclass
class ParticleBody:
    """One imported particle body.

    Attributes:
        path: prim path of the authored body.
        prim_type: its USD type name (Points, Mesh, Cube, Sphere, BasisCurves).
        material_path, model: bound material prim and its ``nonlocal:model`` token.
        solver: "sph" or "pd".
        sampling: the sampling actually used (points, volume, surface, curve).
        particles: the body's particle indices in the builder.
        spacing: particle spacing [m].
        render_mesh: ``(vertices (V, 3) [m] in Newton's world frame, triangles (F, 3))`` of the surface the body
            was sampled from (volume bodies), else None.
        centerline: for rods, the number of centre-line particles (the first ones of ``particles``).
    """

    path: str
    prim_type: str
    material_path: str
    model: str
    solver: str
    sampling: str
    particles: range
    spacing: float
    render_mesh: tuple | None = None
    centerline: int = 0


@dataclass
class ImportedScene:
    """What :func:`import_usd` found and built.

    Attributes:
        builder: the ModelBuilder with Newton's bodies and shapes plus our particles (not finalized).
        rigid_builder: a copy of ``builder`` taken before particles were added (None without bodies or with
            ``rigidSolver = none``); the rigid solver runs on its model so that it never touches our particles.
        bodies: the particle bodies in stage order.
        settings: resolved ``NonlocalSceneAPI`` values keyed by attribute name without prefix (fps, frames, ...).
        sph_config / pd_config: solver configs (None when that solver is not needed).
        path_body_map: Newton's prim path -> body index map from ``add_usd``.
        source: path of the authored layer (None for an anonymous in-memory stage).
        stage: the composed ``Usd.Stage``.
        up_rotation: ``(3, 3)`` rotation from the stage's world axes into Newton's (identity for a Z-up stage).
    """

    builder: object
    rigid_builder: object | None
    bodies: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    sph_config: object | None = None
    pd_config: object | None = None
    path_body_map: dict = field(default_factory=dict)
    source: str | None = None
    stage: object = None
    up_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    @property
    def solvers(self) -> tuple[str, ...]:
        """Solvers the scene needs, in stepping order: "rigid" (Newton), "sph", "pd"."""
        out = []
        if self.rigid_builder is not None:
            out.append("rigid")
        if self.sph_config is not None:
            out.append("sph")
        if self.pd_config is not None:
            out.append("pd")
        return tuple(out)

    @property
    def particle_count(self) -> int:
        return int(self.builder.particle_count)


# ----------------------------------------------------------------------------------------------------- helpers
_SOLVER_OF_MODEL = {"fluid": "sph", "elastic": "pd", "cloth": "pd", "rod": "pd", "plastic": "pd", "granular": "pd",
                    "viscoelastic": "pd"}
_BODY_TYPES = S.BODY_PRIM_TYPES


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def _has_api(prim, name: str) -> bool:
    return name in prim.GetAppliedSchemas()


def _check_unknown(prim, attrs, what: str):
    """Raise on a ``nonlocal:`` attribute the schema does not know (a typo would otherwise be ignored)."""
    known = {a.full_name for a in attrs}
    for a in prim.GetAttributes():
        n = a.GetName()
        if n.startswith("nonlocal:") and n not in known and a.HasAuthoredValue():
            close = difflib.get_close_matches(n, sorted(known), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise UsdSceneError(f"{prim.GetPath()}: unknown attribute {n!r} for {what}{hint}")


def _get(prim, a: S.SchemaAttr, *, required: bool = False):
    attr = prim.GetAttribute(a.full_name)
    v = attr.Get() if attr and attr.HasAuthoredValue() else None
    if v is None:
        if required:
            raise UsdSceneError(f"{prim.GetPath()}: required attribute {a.full_name!r} is not authored "
                                f"(expected {a.usd_type} [{a.unit}]: {a.doc})")
        return a.fallback
    if a.tokens and str(v) not in a.tokens:
        raise UsdSceneError(f"{prim.GetPath()}: {a.full_name} = {str(v)!r} is not one of {list(a.tokens)}")
    if a.usd_type in ("float", "double"):
        if not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise UsdSceneError(f"{prim.GetPath()}: {a.full_name} must be a finite number [{a.unit}], got {v!r}")
        # float attributes come back as the nearest double of a float32: round to 7 digits so that an authored
        # 0.05 m is 0.05 m in messages and computations
        return float(f"{float(v):.7g}") if a.usd_type == "float" else float(v)
    if a.usd_type == "int":
        return int(v)
    if a.usd_type in ("vector3f", "float3"):
        out = tuple(float(c) for c in v)
        if not all(math.isfinite(c) for c in out):
            raise UsdSceneError(f"{prim.GetPath()}: {a.full_name} must be finite [{a.unit}], got {out}")
        return out
    if a.usd_type == "int[]":
        return [int(c) for c in v]
    if a.usd_type == "token":
        return str(v)
    return v


def _attr_map(attrs):
    return {a.name: a for a in attrs}


_SCENE = _attr_map(S.SCENE_ATTRS)
_MAT = _attr_map(S.MATERIAL_ATTRS)
_BODY = _attr_map(S.BODY_ATTRS)


def _world_matrix(cache, prim) -> np.ndarray:
    """4x4 local-to-world matrix, USD row-vector convention (p_world = [p, 1] @ M)."""
    return np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64).reshape(4, 4)


def _apply(M: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ M[:3, :3] + M[3, :3]


def _triangulate(counts, indices, where: str) -> np.ndarray:
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    if np.any(counts < 3):
        raise UsdSceneError(f"{where}: faceVertexCounts has a face with fewer than 3 vertices")
    if counts.sum() != len(indices):
        raise UsdSceneError(f"{where}: faceVertexCounts sum {int(counts.sum())} != len(faceVertexIndices) "
                            f"{len(indices)}")
    tris = []
    start = 0
    for c in counts:
        f = indices[start:start + c]
        for k in range(1, c - 1):
            tris.append((f[0], f[k], f[k + 1]))
        start += c
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def _check_closed(tri: np.ndarray, where: str) -> None:
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    _, cnt = np.unique(e, axis=0, return_counts=True)
    bad = int(np.count_nonzero(cnt != 2))
    if bad:
        raise UsdSceneError(f"{where}: the mesh is not closed ({bad} edges are not shared by exactly two triangles); "
                            "volume sampling needs a watertight mesh (use sampling = 'surface' for a cloth, or close it)")


def _cube_mesh(size: float):
    h = 0.5 * size
    v = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)], dtype=np.float64)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tri = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return v, np.asarray(tri, dtype=np.int64)


def _sphere_mesh(radius: float, n_lat: int = 16, n_lon: int = 32):
    v = [[0.0, 0.0, radius]]
    for i in range(1, n_lat):
        th = math.pi * i / n_lat
        for j in range(n_lon):
            ph = 2.0 * math.pi * j / n_lon
            v.append([radius * math.sin(th) * math.cos(ph), radius * math.sin(th) * math.sin(ph), radius * math.cos(th)])
    v.append([0.0, 0.0, -radius])
    tri = []
    last = len(v) - 1
    for j in range(n_lon):
        tri.append((0, 1 + j, 1 + (j + 1) % n_lon))
    for i in range(n_lat - 2):
        a, b = 1 + i * n_lon, 1 + (i + 1) * n_lon
        for j in range(n_lon):
            j1 = (j + 1) % n_lon
            tri += [(a + j, b + j, b + j1), (a + j, b + j1, a + j1)]
    base = 1 + (n_lat - 2) * n_lon
    for j in range(n_lon):
        tri.append((last, base + (j + 1) % n_lon, base + j))
    return np.asarray(v), np.asarray(tri, dtype=np.int64)


def _open_stage(source):
    from pxr import Sdf, Tf, Usd

    if isinstance(source, Usd.Stage):
        return source, (None if source.GetRootLayer().anonymous else source.GetRootLayer().realPath)
    path = os.fspath(source)
    if not os.path.isfile(path):
        raise UsdSceneError(f"{path}: no such file")
    if Sdf.FileFormat.FindByExtension(os.path.splitext(path)[1].lstrip(".")) is None:
        raise UsdSceneError(f"{path}: not a USD file (extension must be .usd, .usda, .usdc or .usdz)")
    try:
        stage = Usd.Stage.Open(path)
    except Tf.ErrorException as e:
        raise UsdSceneError(f"{path}: not a readable USD file ({str(e).strip().splitlines()[-1]})") from None
    if stage is None:
        raise UsdSceneError(f"{path}: not a readable USD file")
    return stage, os.path.abspath(path)


def _solver_config(scene_prim, prefix: str, cls, overrides: dict):
    """Config of a solver from the schema's ``nonlocal:<prefix>:*`` attributes plus any other Config field."""
    cfg = cls.Config()
    names = {f.name for f in fields(cfg)}
    if scene_prim is not None:
        for a in scene_prim.GetAttributes():
            n = a.GetName()
            if not n.startswith(f"nonlocal:{prefix}:") or not a.HasAuthoredValue():
                continue
            key = _snake(n.split(":", 2)[2])
            if key not in names:
                close = difflib.get_close_matches(key, sorted(names), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise UsdSceneError(f"{scene_prim.GetPath()}: {n!r} is not a field of {cls.__name__}.Config{hint}")
            v = a.Get()
            sa = _SCENE.get(n[len("nonlocal:"):])
            if sa is not None:
                v = _get(scene_prim, sa)
            cur = getattr(cfg, key)
            try:
                v = type(cur)(v) if cur is not None and not isinstance(cur, bool) else (bool(v) if isinstance(cur, bool) else v)
            except (TypeError, ValueError):
                raise UsdSceneError(f"{scene_prim.GetPath()}: {n} = {v!r} cannot be read as {type(cur).__name__}") from None
            setattr(cfg, key, v)
    for k, v in overrides.items():
        setattr(cfg, k, v)
    try:
        cfg.validate()
    except (ValueError, TypeError) as e:
        where = scene_prim.GetPath() if scene_prim is not None else "scene"
        raise UsdSceneError(f"{where}: invalid {cls.__name__} settings: {e}") from None
    return cfg


def _make_material(prim, model: str):
    from ..materials import ElasticMaterial, FluidMaterial, GranularMaterial, PlasticMaterial, ViscoelasticMaterial

    name = prim.GetName()
    try:
        if model == "fluid":
            return FluidMaterial(density=_get(prim, _MAT["density"]), viscosity=_get(prim, _MAT["viscosity"]),
                                 surface_tension=_get(prim, _MAT["surfaceTension"]),
                                 diffusivity=_get(prim, _MAT["diffusivity"]), name=name)
        kw = dict(youngs_modulus=_get(prim, _MAT["youngsModulus"]), poisson_ratio=_get(prim, _MAT["poissonsRatio"]),
                  density=_get(prim, _MAT["density"]), damping=_get(prim, _MAT["damping"]),
                  deviatoric_fraction=_get(prim, _MAT["deviatoricFraction"]), friction=_get(prim, _MAT["friction"]),
                  critical_stretch=_get(prim, _MAT["criticalStretch"]), name=name)
        if model in ("plastic", "granular"):
            cls = PlasticMaterial if model == "plastic" else GranularMaterial
            return cls(**kw, friction_angle=_get(prim, _MAT["frictionAngle"]), cohesion=_get(prim, _MAT["cohesion"]),
                       match=_get(prim, _MAT["dpMatch"]))
        if model == "viscoelastic":
            return ViscoelasticMaterial(**kw, viscosity=_get(prim, _MAT["viscosity"], required=True))
        return ElasticMaterial(**kw)
    except (ValueError, TypeError) as e:
        raise UsdSceneError(f"{prim.GetPath()}: {e}") from None


# ----------------------------------------------------------------------------------------------------- import
def import_usd(source, builder=None, *, particle_budget: int | None = None, rigid_solver: str | None = None,
               sph_config: dict | None = None, pd_config: dict | None = None, spacing_scale: float = 1.0,
               verbose: bool = False) -> ImportedScene:
    """Import a newton-nonlocal USD scene.

    Args:
        source: path of a ``.usd/.usda/.usdc/.usdz`` file or a ``pxr.Usd.Stage``.
        builder: a ``newton.ModelBuilder`` to add to (default: a new Z-up one). Its up axis is kept; a Y-up stage
            is rotated into it (as Newton's ``add_usd`` does with its bodies).
        particle_budget: refuse scenes with more particles (default: the scene's ``nonlocal:particleBudget``).
        rigid_solver: override ``nonlocal:rigidSolver``.
        sph_config / pd_config: field overrides of the solvers' ``Config`` (snake_case keys).
        spacing_scale: multiplies the authored ``nonlocal:spacing`` of volume and curve bodies (a quick coarse
            preview: 2.0 gives about 8x fewer particles); Points and cloth meshes keep their own.
        verbose: passed to ``add_usd``.

    Returns:
        :class:`ImportedScene`. Raises :class:`UsdSceneError` naming the prim and attribute on bad input.
    """
    import newton
    from pxr import Usd, UsdGeom, UsdPhysics

    from .. import authoring as au
    from ..solvers import SolverNonlocalSPH, SolverProjectivePeridynamics

    S.register()
    if not (isinstance(spacing_scale, (int, float)) and math.isfinite(spacing_scale) and spacing_scale > 0):
        raise UsdSceneError(f"spacing_scale must be a positive number, got {spacing_scale!r}")
    stage, src_path = _open_stage(source)
    where_stage = src_path or "<in-memory stage>"
    mpu = UsdGeom.GetStageMetersPerUnit(stage)
    if abs(mpu - 1.0) > 1e-9:
        raise UsdSceneError(f"{where_stage}: metersPerUnit = {mpu}; newton-nonlocal scenes are authored in meters "
                            "(set metersPerUnit = 1 and author lengths in m)")
    kpu = UsdPhysics.GetStageKilogramsPerUnit(stage)
    if abs(float(kpu) - 1.0) > 1e-9:
        raise UsdSceneError(f"{where_stage}: kilogramsPerUnit = {kpu}; author masses and densities in kg")

    # ---- scene prim
    scenes = [p for p in stage.Traverse() if p.IsA(UsdPhysics.Scene)]
    tagged = [p for p in scenes if _has_api(p, "NonlocalSceneAPI")]
    scene_prim = tagged[0] if tagged else None
    for p in stage.Traverse():
        if _has_api(p, "NonlocalSceneAPI") and not p.IsA(UsdPhysics.Scene):
            raise UsdSceneError(f"{p.GetPath()}: NonlocalSceneAPI applies to a PhysicsScene prim, not a {p.GetTypeName()}")
    if len(tagged) > 1:
        raise UsdSceneError(f"{tagged[1].GetPath()}: a second PhysicsScene with NonlocalSceneAPI (Newton uses one scene)")
    settings = {}
    for a in S.SCENE_ATTRS:
        if ":" in a.name:
            continue
        settings[a.name] = _get(scene_prim, a) if scene_prim is not None else a.fallback
    if scene_prim is not None:
        for a in scene_prim.GetAttributes():
            n = a.GetName()
            if n.startswith("nonlocal:") and a.HasAuthoredValue() and n.count(":") == 1 and n[9:] not in _SCENE:
                close = difflib.get_close_matches(n[9:], [k for k in _SCENE if ":" not in k], n=1)
                hint = f" (did you mean 'nonlocal:{close[0]}'?)" if close else ""
                raise UsdSceneError(f"{scene_prim.GetPath()}: unknown attribute {n!r} for NonlocalSceneAPI{hint}")
    if not (settings["fps"] > 0):
        raise UsdSceneError(f"{scene_prim.GetPath()}: nonlocal:fps must be > 0 [Hz], got {settings['fps']}")
    if settings["frames"] < 0:
        raise UsdSceneError(f"{scene_prim.GetPath()}: nonlocal:frames must be >= 0, got {settings['frames']}")
    if not (settings["surfaceCell"] > 0):
        raise UsdSceneError(f"{scene_prim.GetPath()}: nonlocal:surfaceCell must be > 0 [spacings]")
    if rigid_solver is not None:
        if rigid_solver not in _SCENE["rigidSolver"].tokens:
            raise UsdSceneError(f"rigid_solver = {rigid_solver!r} is not one of {list(_SCENE['rigidSolver'].tokens)}")
        settings["rigidSolver"] = rigid_solver
    budget = int(particle_budget if particle_budget is not None else settings["particleBudget"])

    # ---- particle bodies and their materials
    body_prims = []
    for p in stage.Traverse():
        if not _has_api(p, "NonlocalParticleBodyAPI"):
            _check_unknown_api_attrs(p)
            continue
        if p.GetTypeName() not in _BODY_TYPES:
            raise UsdSceneError(f"{p.GetPath()}: NonlocalParticleBodyAPI applies to {', '.join(_BODY_TYPES)}, "
                                f"not {p.GetTypeName() or 'a typeless prim'}")
        for api in p.GetAppliedSchemas():
            if api in ("PhysicsRigidBodyAPI", "PhysicsCollisionAPI", "PhysicsMeshCollisionAPI") or \
                    "Deformable" in api or api.startswith("NewtonPointsDeformable"):
                raise UsdSceneError(f"{p.GetPath()}: a particle body must not also have {api} (Newton's importer "
                                    "would claim the prim); remove one of the two")
        _check_unknown(p, S.BODY_ATTRS, "NonlocalParticleBodyAPI")
        if _get(p, _BODY["enabled"]):
            body_prims.append(p)
    materials = {}
    for p in body_prims:
        rel = p.GetRelationship("material:binding:physics")
        targets = rel.GetTargets() if rel else []
        if not targets:
            raise UsdSceneError(f"{p.GetPath()}: no physics material bound (author rel material:binding:physics = "
                                "<a Material with NonlocalParticleMaterialAPI>)")
        m = stage.GetPrimAtPath(targets[0])
        if not m or not m.IsValid():
            raise UsdSceneError(f"{p.GetPath()}: material:binding:physics targets {targets[0]}, which does not exist")
        if not _has_api(m, "NonlocalParticleMaterialAPI"):
            raise UsdSceneError(f"{m.GetPath()}: bound to {p.GetPath()} as its physics material but has no "
                                "NonlocalParticleMaterialAPI")
        if str(m.GetPath()) not in materials:
            _check_unknown(m, S.MATERIAL_ATTRS, "NonlocalParticleMaterialAPI")
            model = _get(m, _MAT["model"], required=True)
            materials[str(m.GetPath())] = (model, _make_material(m, model))

    # ---- Newton imports bodies, joints and colliders; our prims are kept out
    if builder is None:
        builder = newton.ModelBuilder()
    ignore = [re.escape(str(p.GetPath())) + "(/.*)?$" for p in body_prims]
    ignore += [re.escape(str(p.GetPath())) + "(/.*)?$" for p in stage.Traverse()
               if _has_api(p, "NonlocalParticleBodyAPI") and p not in body_prims]
    result = builder.add_usd(stage, ignore_paths=ignore or None, verbose=verbose)
    path_body_map = dict(result.get("path_body_map", {}))
    stage_up = UsdGeom.GetStageUpAxis(stage)
    up_q = newton.math.quat_between_axes(newton.Axis.from_any(str(stage_up)), builder.up_axis)
    R = quat_to_matrix_np(up_q)
    rigid_builder = None
    if builder.body_count > 0 and settings["rigidSolver"] != "none":
        rigid_builder = copy.deepcopy(builder)

    solvers_needed = {_SOLVER_OF_MODEL[m] for m, _ in materials.values()}
    if "sph" in solvers_needed:
        SolverNonlocalSPH.register_custom_attributes(builder)
    if "pd" in solvers_needed:
        SolverProjectivePeridynamics.register_custom_attributes(builder)

    # ---- sample the bodies
    cache = UsdGeom.XformCache(Usd.TimeCode.Default())
    bodies = []
    fluid_spacing = None
    for p in body_prims:
        mpath = str(p.GetRelationship("material:binding:physics").GetTargets()[0])
        model, mat = materials[mpath]
        b = _sample_body(p, model, mat, mpath, builder, cache, R, budget, au, float(spacing_scale))
        if b.solver == "sph":
            if fluid_spacing is not None and abs(b.spacing - fluid_spacing[0]) > 1e-6 * fluid_spacing[0]:
                raise UsdSceneError(f"{p.GetPath()}: nonlocal:spacing = {b.spacing} m differs from {fluid_spacing[1]}'s "
                                    f"{fluid_spacing[0]} m; all fluid bodies of a scene share one spacing")
            fluid_spacing = fluid_spacing or (b.spacing, str(p.GetPath()))
        bodies.append(b)
        if builder.particle_count > budget:
            raise UsdSceneError(f"{p.GetPath()}: the scene now has {builder.particle_count} particles, more than the "
                                f"budget of {budget} (nonlocal:particleBudget on the PhysicsScene, or --particle-budget)")
    if scene_prim is None and not bodies and builder.body_count == 0 and builder.shape_count == 0:
        raise UsdSceneError(f"{where_stage}: empty scene: no PhysicsScene, no particle bodies, no rigid bodies or shapes")
    if not bodies:
        raise UsdSceneError(f"{where_stage}: no prim with NonlocalParticleBodyAPI (nothing for newton-nonlocal to "
                            "simulate)")

    sph_cfg = _solver_config(scene_prim, "sph", SolverNonlocalSPH, sph_config or {}) if "sph" in solvers_needed else None
    pd_cfg = (_solver_config(scene_prim, "pd", SolverProjectivePeridynamics, pd_config or {})
              if "pd" in solvers_needed else None)
    return ImportedScene(builder=builder, rigid_builder=rigid_builder, bodies=bodies, settings=settings,
                         sph_config=sph_cfg, pd_config=pd_cfg, path_body_map=path_body_map, source=src_path,
                         stage=stage, up_rotation=R)


def _check_unknown_api_attrs(prim):
    """A prim carrying ``nonlocal:`` attributes without the API that declares them is likely a mistake."""
    if _has_api(prim, "NonlocalSceneAPI") or _has_api(prim, "NonlocalParticleMaterialAPI"):
        return
    for a in prim.GetAttributes():
        n = a.GetName()
        if n.startswith("nonlocal:") and a.HasAuthoredValue() and not n.startswith("nonlocal:sph:") \
                and not n.startswith("nonlocal:pd:") and prim.GetTypeName() != "PhysicsScene":
            raise UsdSceneError(f"{prim.GetPath()}: has {n!r} but no NonlocalParticleBodyAPI / "
                                "NonlocalParticleMaterialAPI applied (add it to apiSchemas)")


def _sample_body(p, model, mat, mpath, builder, cache, R, budget, au, spacing_scale=1.0) -> ParticleBody:
    from pxr import UsdGeom

    where = str(p.GetPath())
    t = p.GetTypeName()
    sampling = _get(p, _BODY["sampling"])
    if sampling == "auto":
        sampling = {"Points": "points", "BasisCurves": "curve"}.get(t, "surface" if model == "cloth" else "volume")
    allowed = {"points": ("Points",), "volume": ("Mesh", "Cube", "Sphere"), "surface": ("Mesh",),
               "curve": ("BasisCurves",)}[sampling]
    if t not in allowed:
        raise UsdSceneError(f"{where}: nonlocal:sampling = {sampling!r} needs a {' or '.join(allowed)} prim, not {t}")
    if model == "cloth" and sampling != "surface":
        raise UsdSceneError(f"{where}: material {mpath} is a cloth; a cloth body is a Mesh sampled as 'surface'")
    if model == "rod" and sampling != "curve":
        raise UsdSceneError(f"{where}: material {mpath} is a rod; a rod body is BasisCurves sampled as 'curve'")
    if sampling in ("surface", "curve") and model not in ("cloth", "rod"):
        raise UsdSceneError(f"{where}: sampling = {sampling!r} is for cloth / rod materials, but {mpath} is {model!r}")
    M = _world_matrix(cache, p)
    A = M[:3, :3] @ R.T  # stage local -> Newton world (row vectors)
    off = M[3, :3] @ R.T

    def to_world(x):
        return np.asarray(x, dtype=np.float64).reshape(-1, 3) @ A + off

    v0 = np.asarray(_get(p, _BODY["initialVelocity"]), dtype=np.float64) @ R.T
    spacing = _get(p, _BODY["spacing"])
    if spacing is not None and not (spacing > 0.0):
        raise UsdSceneError(f"{where}: nonlocal:spacing must be > 0 [m], got {spacing}")
    if spacing is not None and sampling in ("volume", "curve"):
        spacing *= spacing_scale
    solver = _SOLVER_OF_MODEL[model]
    render = None
    centre = 0
    start = builder.particle_count
    if sampling == "points":
        g = UsdGeom.Points(p)
        pts = g.GetPointsAttr().Get()
        if pts is None or len(pts) == 0:
            raise UsdSceneError(f"{where}: Points prim has no 'points' authored (empty body)")
        x = to_world(np.array(pts))
        if spacing is None:
            w = g.GetWidthsAttr().Get()
            if w is None or len(w) == 0:
                raise UsdSceneError(f"{where}: neither nonlocal:spacing nor widths is authored; the particle spacing "
                                    "[m] is needed")
            spacing = float(np.max(np.asarray(w))) * float(np.linalg.norm(A[0]))
            if not (spacing > 0):
                raise UsdSceneError(f"{where}: widths must be > 0 [m] (they give the spacing)")
        vel = g.GetVelocitiesAttr().Get()
        vv = np.array(vel, dtype=np.float64).reshape(-1, 3) @ A if vel is not None and len(vel) else None
        if vv is not None and len(vv) != len(x):
            raise UsdSceneError(f"{where}: {len(vv)} velocities for {len(x)} points")
        if vv is None:
            vv = np.tile(v0, (len(x), 1))
        if len(x) > budget:
            raise UsdSceneError(f"{where}: {len(x)} points exceed the particle budget of {budget}")
        try:
            if solver == "sph":
                au.add_fluid_particles(builder, x, spacing=spacing, material=mat, velocities=vv)
            else:
                au.add_elastic_particles(builder, x, spacing=spacing, material=mat, velocities=vv)
        except (ValueError, TypeError) as e:
            raise UsdSceneError(f"{where}: {e}") from None
    elif sampling == "volume":
        if spacing is None:
            raise UsdSceneError(f"{where}: volume sampling needs nonlocal:spacing [m] (not authored)")
        if t == "Mesh":
            mg = UsdGeom.Mesh(p)
            pts = mg.GetPointsAttr().Get()
            if pts is None or len(pts) < 4:
                raise UsdSceneError(f"{where}: Mesh has fewer than 4 points")
            tri = _triangulate(mg.GetFaceVertexCountsAttr().Get() or [], mg.GetFaceVertexIndicesAttr().Get() or [],
                               where)
            if len(tri) == 0 or tri.max() >= len(pts) or tri.min() < 0:
                raise UsdSceneError(f"{where}: faceVertexIndices out of range of {len(pts)} points")
            _check_closed(tri, where)
            vl = np.array(pts, dtype=np.float64)
        elif t == "Cube":
            vl, tri = _cube_mesh(float(UsdGeom.Cube(p).GetSizeAttr().Get()))
        else:
            vl, tri = _sphere_mesh(float(UsdGeom.Sphere(p).GetRadiusAttr().Get()))
        vw = to_world(vl)
        ext = vw.max(0) - vw.min(0)
        est = float(np.prod(np.maximum(ext, spacing)) / spacing**3)
        if est > 4.0 * budget:
            raise UsdSceneError(f"{where}: about {est:.3g} particles at spacing {spacing} m, over the particle budget "
                                f"of {budget} (nonlocal:particleBudget / --particle-budget)")
        try:
            x = au.sample_mesh_interior(vw, tri.reshape(-1).astype(np.int32), spacing, None, where)
        except ValueError as e:
            raise UsdSceneError(str(e)) from None
        if builder.particle_count + len(x) > budget:
            raise UsdSceneError(f"{where}: {len(x)} particles at spacing {spacing} m would bring the scene to "
                                f"{builder.particle_count + len(x)}, over the particle budget of {budget} "
                                "(nonlocal:particleBudget / --particle-budget)")
        try:
            if solver == "sph":
                au.add_fluid_particles(builder, x, spacing=spacing, material=mat, velocities=np.tile(v0, (len(x), 1)))
            else:
                au.add_elastic_particles(builder, x, spacing=spacing, material=mat, velocities=np.tile(v0, (len(x), 1)))
        except (ValueError, TypeError) as e:
            raise UsdSceneError(f"{where}: {e}") from None
        render = (vw, tri)
    elif sampling == "surface":
        mg = UsdGeom.Mesh(p)
        pts = mg.GetPointsAttr().Get()
        if pts is None or len(pts) < 3:
            raise UsdSceneError(f"{where}: Mesh has fewer than 3 points")
        tri = _triangulate(mg.GetFaceVertexCountsAttr().Get() or [], mg.GetFaceVertexIndicesAttr().Get() or [], where)
        if len(tri) == 0 or tri.max() >= len(pts) or tri.min() < 0:
            raise UsdSceneError(f"{where}: faceVertexIndices out of range of {len(pts)} points")
        thick = _get(p, _BODY["thickness"])
        if not (thick > 0):
            raise UsdSceneError(f"{where}: nonlocal:thickness must be > 0 [m], got {thick}")
        vw = to_world(np.array(pts))
        if len(vw) > budget:
            raise UsdSceneError(f"{where}: {len(vw)} vertices exceed the particle budget of {budget}")
        try:
            r = au.add_cloth_mesh(builder, vw, tri, thickness=thick, material=mat, velocity=tuple(v0))
        except (ValueError, TypeError) as e:
            raise UsdSceneError(f"{where}: {e}") from None
        spacing = float(2.0 * builder.particle_radius[r.start])
    else:  # curve
        if spacing is None:
            raise UsdSceneError(f"{where}: curve sampling needs nonlocal:spacing [m] (not authored)")
        cg = UsdGeom.BasisCurves(p)
        pts = cg.GetPointsAttr().Get()
        counts = cg.GetCurveVertexCountsAttr().Get()
        if pts is None or len(pts) < 2:
            raise UsdSceneError(f"{where}: BasisCurves has fewer than 2 points")
        counts = list(counts) if counts else [len(pts)]
        if sum(counts) != len(pts):
            raise UsdSceneError(f"{where}: curveVertexCounts sum {sum(counts)} != {len(pts)} points")
        if len(counts) != 1:
            raise UsdSceneError(f"{where}: a rod body is one curve; this prim has {len(counts)} (split them into prims)")
        radius = _get(p, _BODY["radius"])
        radius = 0.5 * spacing if radius is None else radius
        if not (radius > 0):
            raise UsdSceneError(f"{where}: nonlocal:radius must be > 0 [m], got {radius}")
        xw = to_world(np.array(pts))
        try:
            r = au.add_rod(builder, xw, spacing=spacing, radius=radius, material=mat, velocity=tuple(v0))
        except (ValueError, TypeError) as e:
            raise UsdSceneError(f"{where}: {e}") from None
        centre = len(r) // 3
    parts = range(start, builder.particle_count)
    # ---- pinned parts
    pins = set()
    idx = _get(p, _BODY["pinnedIndices"])
    if idx:
        bad = [i for i in idx if not (0 <= i < len(parts))]
        if bad:
            raise UsdSceneError(f"{where}: nonlocal:pinnedIndices has {bad[0]}, outside this body's {len(parts)} "
                                "particles")
        pins.update(parts.start + i for i in idx)
    lo, hi = _get(p, _BODY["pinBoxMin"]), _get(p, _BODY["pinBoxMax"])
    if (lo is None) != (hi is None):
        raise UsdSceneError(f"{where}: author both nonlocal:pinBoxMin and nonlocal:pinBoxMax (world axes, m) or neither")
    if lo is not None:
        lo_n, hi_n = np.asarray(lo) @ R.T, np.asarray(hi) @ R.T
        lo_n, hi_n = np.minimum(lo_n, hi_n), np.maximum(lo_n, hi_n)
        q = np.asarray(builder.particle_q[parts.start:parts.stop], dtype=np.float64)
        inside = np.all((q >= lo_n) & (q <= hi_n), axis=1)
        if not inside.any():
            raise UsdSceneError(f"{where}: the pin box {lo}..{hi} m contains none of the body's particles")
        pins.update(parts.start + int(i) for i in np.nonzero(inside)[0])
    if pins:
        if solver == "sph":
            raise UsdSceneError(f"{where}: pinned particles are for peridynamic bodies, not fluids")
        au.pin_particles(builder, sorted(pins))
    return ParticleBody(path=where, prim_type=t, material_path=mpath, model=model, solver=solver, sampling=sampling,
                        particles=parts, spacing=float(spacing), render_mesh=render, centerline=centre)
