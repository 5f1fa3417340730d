# SPDX-License-Identifier: Apache-2.0
"""Regenerate the bundled example scenes (``python3 examples/scenes/make_scenes.py``).

Each scene is plain USD authored with pxr and newton-nonlocal's schema helpers
(:mod:`newton_nonlocal.usd.authoring`); open the ``.usda`` files to see the attributes.

- ``dam_break.usda`` (the README's default scene): a water column in a tank with a fixed obstacle.
- ``dam_break_crates.usda``: the same with two dynamic boxes (1200 kg/m^3) on the floor in the surge's path, which
  pushes them toward the far wall (two-way coupling, explicit). Light boxes dropped into the flow are not stable
  with the explicit coupling (``dam_break(crates="falling", crate_density=400)``, docs/sph.md).
- ``elastic_bunny.usda``: Newton's bundled Stanford bunny (``assets/bunny.usdc``, copied from the newton wheel's
  ``examples/assets/bunny.usd``, scaled to 0.3 m and turned Z-up) filled with rubber, dropped on a ramp.
- ``cloth_and_rod.usda``: a cloth Mesh pinned at two corners and a hanging rod (BasisCurves) beside a sphere.
- ``drop_into_pool.usda``: a water drop falls into a pool (surface tension, capillary waves).
- ``water_on_cloth.usda``: a water column falls onto a peridynamic cloth pinned along its edges (the fluid pushes
  the cloth's particles, the cloth sags and holds the water).
- ``robot_in_sand.usda``: Newton's ant (``assets/ant.usda``, copied from the newton wheel's ``examples/assets``)
  dropped onto a bed of Drucker-Prager sand in a box, Featherstone for the robot.
"""

from __future__ import annotations

import os

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt

from newton_nonlocal.usd.authoring import apply_particle_body, define_particle_material, define_physics_scene

HERE = os.path.dirname(os.path.abspath(__file__))


def _stage(name: str):
    path = name if os.path.isabs(name) else os.path.join(HERE, name)
    if os.path.exists(path):
        os.remove(path)
    st = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(st, 1.0)
    UsdPhysics.SetStageKilogramsPerUnit(st, 1.0)
    st.SetDefaultPrim(UsdGeom.Xform.Define(st, "/World").GetPrim())
    return st


def _collider_box(st, path, center, half, *, rigid: bool = False, density: float = 500.0):
    c = UsdGeom.Cube.Define(st, path)
    c.CreateSizeAttr(2.0)
    x = UsdGeom.XformCommonAPI(c)
    x.SetTranslate(Gf.Vec3d(*center))
    x.SetScale(Gf.Vec3f(*half))
    UsdPhysics.CollisionAPI.Apply(c.GetPrim())
    if rigid:
        UsdPhysics.RigidBodyAPI.Apply(c.GetPrim())
        UsdPhysics.MassAPI.Apply(c.GetPrim()).CreateDensityAttr(density)
    return c


def _grid_mesh(st, path: str, xs: np.ndarray, z: float, color):
    """A flat square quad Mesh with vertices ``(x, y, z)`` for x, y in ``xs`` [m] (vertex ``i n + j`` at
    ``(xs[i], xs[j])``), for cloth bodies."""
    n = len(xs)
    pts = np.array([[x, y, z] for x in xs for y in xs])
    quads = [(i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1) for i in range(n - 1) for j in range(n - 1)]
    m = UsdGeom.Mesh.Define(st, path)
    m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    m.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    m.CreateFaceVertexIndicesAttr(Vt.IntArray([k for q in quads for k in q]))
    m.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    m.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*color)]))
    return m


def _ground(st):
    g = UsdGeom.Plane.Define(st, "/World/Ground")
    g.CreateAxisAttr(UsdGeom.Tokens.z)
    UsdPhysics.CollisionAPI.Apply(g.GetPrim())


def dam_break(name: str = "dam_break.usda", crates: str | None = None, crate_density: float = 1200.0):
    """The README's dam break; ``crates = "resting"``: two dynamic boxes of ``crate_density`` [kg/m^3] on the floor
    in the surge's path; ``"falling"``: the same boxes dropped into the flow from 0.4-0.6 m (with light boxes, 400
    kg/m^3, the explicit coupling blows up: the strict xfail of tests/test_cli_scenes.py)."""
    if crates not in (None, "resting", "falling"):
        raise ValueError(f"crates must be None, 'resting' or 'falling', got {crates!r}")
    st = _stage(name)
    define_physics_scene(st, fps=30.0, frames=60, rigidSolver="xpbd")
    water = define_particle_material(st, "/World/Looks/Water", "fluid", density=1000.0, viscosity=1.0e-3)
    col = UsdGeom.Cube.Define(st, "/World/WaterColumn")
    col.CreateSizeAttr(1.0)
    UsdGeom.XformCommonAPI(col).SetTranslate(Gf.Vec3d(0.2, 0.3, 0.3))
    UsdGeom.XformCommonAPI(col).SetScale(Gf.Vec3f(0.4, 0.6, 0.6))
    col.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.2, 0.4, 0.9)]))
    apply_particle_body(col.GetPrim(), water, spacing=0.04)
    _ground(st)
    t = 0.05
    UsdGeom.Scope.Define(st, "/World/Tank")
    # walls 1.6 m tall: the run-up along the far wall reaches ~1.4 m (2.3 x the column height)
    _collider_box(st, "/World/Tank/WallX0", (-t, 0.3, 0.8), (t, 0.3 + 2 * t, 0.8))
    _collider_box(st, "/World/Tank/WallX1", (1.6 + t, 0.3, 0.8), (t, 0.3 + 2 * t, 0.8))
    _collider_box(st, "/World/Tank/WallY0", (0.8, -t, 0.8), (0.8 + 2 * t, t, 0.8))
    _collider_box(st, "/World/Tank/WallY1", (0.8, 0.6 + t, 0.8), (0.8 + 2 * t, t, 0.8))
    _collider_box(st, "/World/Obstacle", (1.0, 0.3, 0.1), (0.06, 0.1, 0.1))
    if crates:
        z0, z1 = (0.06, 0.05) if crates == "resting" else (0.45, 0.65)
        _collider_box(st, "/World/Crate0", (1.3, 0.2, z0), (0.06, 0.06, 0.06), rigid=True, density=crate_density)
        _collider_box(st, "/World/Crate1", (1.3, 0.42, z1), (0.05, 0.05, 0.05), rigid=True, density=crate_density)
    st.GetRootLayer().Save()


def _bunny_asset() -> str:
    """Copy the bunny mesh of the newton wheel into assets/bunny.usdc (Z-up, 0.3 m tall, resting on z = 0)."""
    import newton.examples

    src = Usd.Stage.Open(newton.examples.get_asset("bunny.usd"))
    mesh = UsdGeom.Mesh(next(p for p in src.Traverse() if p.GetTypeName() == "Mesh"))
    v = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
    v = v[:, [0, 2, 1]] * np.array([1.0, -1.0, 1.0])  # Y-up -> Z-up (rotate +90 deg about x)
    v *= 0.3 / np.ptp(v[:, 2])
    v -= np.array([v[:, 0].mean(), v[:, 1].mean(), v[:, 2].min()])
    path = os.path.join(HERE, "assets", "bunny.usdc")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    if os.path.exists(path):
        os.remove(path)
    a = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(a, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(a, 1.0)
    m = UsdGeom.Mesh.Define(a, "/bunny")
    m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v.astype(np.float32)))
    m.CreateFaceVertexCountsAttr(mesh.GetFaceVertexCountsAttr().Get())
    m.CreateFaceVertexIndicesAttr(mesh.GetFaceVertexIndicesAttr().Get())  # (x, z, -y) is a rotation: winding kept
    m.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    a.SetDefaultPrim(m.GetPrim())
    a.GetRootLayer().Save()
    return "./assets/bunny.usdc"


def elastic_bunny():
    asset = _bunny_asset()
    st = _stage("elastic_bunny.usda")
    define_physics_scene(st, fps=60.0, frames=90, **{"pd:solver": "cg", "pd:iterations": 10, "pd:andersonDepth": 2})
    rubber = define_particle_material(st, "/World/Looks/Rubber", "elastic", youngsModulus=2.0e5, poissonsRatio=0.3,
                                      density=1100.0, damping=2.0e-3, friction=0.6)
    b = UsdGeom.Mesh.Define(st, "/World/Bunny")
    b.GetPrim().GetReferences().AddReference(asset)
    UsdGeom.XformCommonAPI(b).SetTranslate(Gf.Vec3d(0.0, 0.0, 0.35))
    b.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.85, 0.55, 0.4)]))
    apply_particle_body(b.GetPrim(), rubber, spacing=0.02, initialVelocity=Gf.Vec3f(0.0, 0.0, -1.0))
    _ground(st)
    ramp = _collider_box(st, "/World/Ramp", (0.0, 0.0, 0.05), (0.3, 0.3, 0.02))
    UsdGeom.XformCommonAPI(ramp).SetRotate(Gf.Vec3f(0.0, 15.0, 0.0))
    st.GetRootLayer().Save()


def cloth_and_rod():
    st = _stage("cloth_and_rod.usda")
    define_physics_scene(st, fps=60.0, frames=60, **{"pd:solver": "cg", "pd:iterations": 10})
    cloth = define_particle_material(st, "/World/Looks/Cloth", "cloth", youngsModulus=2.0e6, poissonsRatio=0.2,
                                     density=300.0, damping=2.0e-3, deviatoricFraction=0.1)
    rod = define_particle_material(st, "/World/Looks/Rod", "rod", youngsModulus=1.0e6, poissonsRatio=0.3,
                                   density=1000.0, damping=1.0e-3)
    n, L = 16, 0.6
    m = _grid_mesh(st, "/World/Cloth", np.linspace(-0.5 * L, 0.5 * L, n), 0.8, (0.8, 0.2, 0.2))
    apply_particle_body(m.GetPrim(), cloth, thickness=1.0e-3, pinnedIndices=Vt.IntArray([0, n * (n - 1)]))
    c = UsdGeom.BasisCurves.Define(st, "/World/Rod")
    c.CreateTypeAttr(UsdGeom.Tokens.linear)
    c.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(0.6, 0.0, 0.9), Gf.Vec3f(0.6, 0.0, 0.5)]))
    c.CreateCurveVertexCountsAttr(Vt.IntArray([2]))
    apply_particle_body(c.GetPrim(), rod, spacing=0.02, radius=0.01, pinBoxMin=Gf.Vec3f(0.55, -0.05, 0.885),
                        pinBoxMax=Gf.Vec3f(0.65, 0.05, 0.95))
    s = UsdGeom.Sphere.Define(st, "/World/Ball")
    s.CreateRadiusAttr(0.15)
    UsdGeom.XformCommonAPI(s).SetTranslate(Gf.Vec3d(0.1, 0.0, 0.45))
    UsdPhysics.CollisionAPI.Apply(s.GetPrim())
    _ground(st)
    st.GetRootLayer().Save()


def drop_into_pool():
    """A 2 cm water drop falls into a 4 cm deep pool: surface tension with capillary waves (issue 3), exported
    with the wave heights (nonlocal:wave) and the wave-displaced surface mesh."""
    st = _stage("drop_into_pool.usda")
    define_physics_scene(st, fps=60.0, frames=45, **{"sph:capillaryWaves": True, "sph:redistribution": 0.3})
    water = define_particle_material(st, "/World/Looks/Water", "fluid", density=1000.0, viscosity=1.0e-3,
                                     surfaceTension=0.0728)
    pool = UsdGeom.Cube.Define(st, "/World/Pool")
    pool.CreateSizeAttr(1.0)
    UsdGeom.XformCommonAPI(pool).SetTranslate(Gf.Vec3d(0.1, 0.1, 0.02))
    UsdGeom.XformCommonAPI(pool).SetScale(Gf.Vec3f(0.2, 0.2, 0.04))
    pool.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.2, 0.4, 0.9)]))
    apply_particle_body(pool.GetPrim(), water, spacing=0.005)
    drop = UsdGeom.Sphere.Define(st, "/World/Drop")
    drop.CreateRadiusAttr(0.02)
    UsdGeom.XformCommonAPI(drop).SetTranslate(Gf.Vec3d(0.1, 0.1, 0.08))
    apply_particle_body(drop.GetPrim(), water, spacing=0.005, initialVelocity=Gf.Vec3f(0.0, 0.0, -0.5))
    _ground(st)
    t = 0.02
    UsdGeom.Scope.Define(st, "/World/Tank")
    _collider_box(st, "/World/Tank/WallX0", (-t, 0.1, 0.06), (t, 0.1 + 2 * t, 0.06))
    _collider_box(st, "/World/Tank/WallX1", (0.2 + t, 0.1, 0.06), (t, 0.1 + 2 * t, 0.06))
    _collider_box(st, "/World/Tank/WallY0", (0.1, -t, 0.06), (0.1 + 2 * t, t, 0.06))
    _collider_box(st, "/World/Tank/WallY1", (0.1, 0.2 + t, 0.06), (0.1 + 2 * t, t, 0.06))
    st.GetRootLayer().Save()


def water_on_cloth(name: str = "water_on_cloth.usda", size: float = 0.3, modulus: float = 2.0e5):
    """``examples/example_water_on_cloth.py`` in USD with a wider, softer cloth that holds the water: a
    6 x 6 x 8 cm water column 1 cm above a ``size`` = 30 cm cloth (1 mm, E = ``modulus`` = 0.2 MPa, edges pinned)
    0.1 m above the ground. Measured (60 frames, CPU): the cloth sags 6.5 cm and holds 276 of the 288 fluid
    particles; with the example's 20 cm, 1 MPa cloth (2 cm sag) most of the water runs over the edges."""
    st = _stage(name)
    define_physics_scene(st, fps=60.0, frames=60)
    water = define_particle_material(st, "/World/Looks/Water", "fluid", density=1000.0, viscosity=1.0e-3)
    cloth = define_particle_material(st, "/World/Looks/Cloth", "cloth", youngsModulus=modulus, poissonsRatio=0.2,
                                     density=1000.0, damping=0.01)
    dx, zc = 0.01, 0.1
    n = int(round(size / dx)) + 1
    m = _grid_mesh(st, "/World/Cloth", np.linspace(0.0, size, n), zc, (0.85, 0.75, 0.3))
    edge = [i * n + j for i in range(n) for j in range(n) if i in (0, n - 1) or j in (0, n - 1)]
    apply_particle_body(m.GetPrim(), cloth, thickness=1.0e-3, pinnedIndices=Vt.IntArray(edge))
    cx, cy, cz = 0.06, 0.06, 0.08
    col = UsdGeom.Cube.Define(st, "/World/WaterColumn")
    col.CreateSizeAttr(1.0)
    UsdGeom.XformCommonAPI(col).SetTranslate(Gf.Vec3d(0.5 * size, 0.5 * size, zc + dx + 0.5 * cz))
    UsdGeom.XformCommonAPI(col).SetScale(Gf.Vec3f(cx, cy, cz))
    col.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.2, 0.4, 0.9)]))
    apply_particle_body(col.GetPrim(), water, spacing=dx)
    _ground(st)
    st.GetRootLayer().Save()


def robot_in_sand(density: float = 250.0, stiffness: float = 5.0, damping: float = 0.5, rigid: str = "featherstone",
                  fps: float = 240.0, spacing: float = 0.04, drop: float = 0.02):
    """Newton's ant (``assets/ant.usda``, copied from the newton wheel's ``examples/assets``; 9 bodies, 8 driven
    revolute joints) dropped onto a 16 cm bed of Drucker-Prager sand (phi = 30 deg, no cohesion) in a box.

    The asset's links have a density of 1 kg/m^3 and drives of 0.04 N m/deg; this layer overrides them (``over``
    prims, the asset itself is unchanged) with ``density`` [kg/m^3] and drive ``stiffness`` / ``damping`` per
    degree so that the robot weighs ~45 kg and holds its pose, and starts the ankles at 55 deg (``PhysicsJointStateAPI``;
    the asset's 0 deg lies outside their 30-100 deg limits), the feet ``drop`` [m] above the bed."""
    st = _stage("robot_in_sand.usda")
    define_physics_scene(st, fps=fps, frames=int(fps), rigidSolver=rigid, rigidSubsteps=4,
                         **{"pd:solver": "cg", "pd:iterations": 10})
    sand = define_particle_material(st, "/World/Looks/Sand", "plastic", youngsModulus=3.5e5, poissonsRatio=0.3,
                                    density=1600.0, frictionAngle=30.0, cohesion=0.0, friction=0.6)
    L, depth, t = 1.6, 0.16, 0.05
    bed = UsdGeom.Cube.Define(st, "/World/SandBed")
    bed.CreateSizeAttr(1.0)
    UsdGeom.XformCommonAPI(bed).SetTranslate(Gf.Vec3d(0.0, 0.0, 0.5 * depth))
    UsdGeom.XformCommonAPI(bed).SetScale(Gf.Vec3f(L, L, depth))
    bed.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.85, 0.7, 0.45)]))
    apply_particle_body(bed.GetPrim(), sand, spacing=spacing)
    _ground(st)
    UsdGeom.Scope.Define(st, "/World/Box")
    h = 0.15
    _collider_box(st, "/World/Box/WallX0", (-0.5 * L - t, 0.0, h), (t, 0.5 * L + 2 * t, h))
    _collider_box(st, "/World/Box/WallX1", (0.5 * L + t, 0.0, h), (t, 0.5 * L + 2 * t, h))
    _collider_box(st, "/World/Box/WallY0", (0.0, -0.5 * L - t, h), (0.5 * L, t, h))
    _collider_box(st, "/World/Box/WallY1", (0.0, 0.5 * L + t, h), (0.5 * L, t, h))
    ant = st.DefinePrim("/World/Ant", "Xform")
    ant.GetReferences().AddReference("./assets/ant.usda", "/ant")
    # torso 0.543 m above the feet's lowest point with the ankles at 55 deg: the feet start ``drop`` above the bed
    UsdGeom.XformCommonAPI(ant).SetTranslate(Gf.Vec3d(0.0, 0.0, depth + drop + 0.543))
    ref = Usd.Stage.Open(os.path.join(HERE, "assets", "ant.usda"))
    for p in ref.GetPrimAtPath("/ant").GetAllChildren():
        if p.HasAPI(UsdPhysics.RigidBodyAPI):
            st.OverridePrim(f"/World/Ant/{p.GetName()}").CreateAttribute(
                "physics:density", Sdf.ValueTypeNames.Float).Set(float(density))
    for p in ref.GetPrimAtPath("/ant/joints").GetAllChildren():
        o = st.OverridePrim(f"/World/Ant/joints/{p.GetName()}")
        o.CreateAttribute("drive:angular:physics:stiffness", Sdf.ValueTypeNames.Float).Set(float(stiffness))
        o.CreateAttribute("drive:angular:physics:damping", Sdf.ValueTypeNames.Float).Set(float(damping))
        lo, hi = p.GetAttribute("physics:lowerLimit").Get(), p.GetAttribute("physics:upperLimit").Get()
        if lo > 0.0 or hi < 0.0:  # the ankles: the asset's 0 deg lies outside their limits; start and hold at 55 deg
            ankle = 55.0 if lo > 0.0 else -55.0
            o.CreateAttribute("state:angular:physics:position", Sdf.ValueTypeNames.Float).Set(ankle)
            o.CreateAttribute("drive:angular:physics:targetPosition", Sdf.ValueTypeNames.Float).Set(ankle)
    st.GetRootLayer().Save()


if __name__ == "__main__":
    dam_break()
    dam_break("dam_break_crates.usda", crates="resting")
    elastic_bunny()
    cloth_and_rod()
    drop_into_pool()
    water_on_cloth()
    robot_in_sand()
    print("wrote", ", ".join(sorted(f for f in os.listdir(HERE) if f.endswith(".usda"))))
