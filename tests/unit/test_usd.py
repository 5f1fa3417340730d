# SPDX-License-Identifier: Apache-2.0
"""USD schema, import, export and round trip (issue: USD scene authoring, import, time-sampled export)."""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt  # noqa: E402

import newton_nonlocal as nn  # noqa: E402
from newton_nonlocal.usd import SceneExporter, SceneRunner, UsdSceneError, import_usd, schema  # noqa: E402
from newton_nonlocal.usd.authoring import (  # noqa: E402
    apply_particle_body,
    define_particle_material,
    define_physics_scene,
)


# ------------------------------------------------------------------------------------------------ schema
def test_shipped_schema_files_match_the_tables():
    with open(os.path.join(schema.SCHEMA_DIR, "generatedSchema.usda")) as fh:
        assert fh.read() == schema.generated_schema_usda(), "run python -m newton_nonlocal.usd.schema --write"
    with open(os.path.join(schema.SCHEMA_DIR, "plugInfo.json")) as fh:
        assert json.load(fh) == schema.plug_info()


def test_schema_registered_with_fallbacks_equal_to_the_python_defaults():
    reg = Usd.SchemaRegistry()
    scene_def = reg.FindAppliedAPIPrimDefinition("NonlocalSceneAPI")
    assert scene_def is not None
    cfg_sph, cfg_pd = nn.SolverNonlocalSPH.Config(), nn.SolverProjectivePeridynamics.Config()
    for a in schema.SCENE_ATTRS:
        fb = scene_def.GetAttributeFallbackValue(a.full_name)
        assert fb == pytest.approx(a.fallback) if not isinstance(a.fallback, str) else fb == a.fallback
        if a.name.startswith("sph:") or a.name.startswith("pd:"):
            prefix, camel = a.name.split(":")
            field = "".join("_" + c.lower() if c.isupper() else c for c in camel)
            cfg = cfg_sph if prefix == "sph" else cfg_pd
            assert getattr(cfg, field) == pytest.approx(a.fallback) if not isinstance(a.fallback, str) \
                else getattr(cfg, field) == a.fallback, a.name
    mat_def = reg.FindAppliedAPIPrimDefinition("NonlocalParticleMaterialAPI")
    el, fl = nn.ElasticMaterial(), nn.FluidMaterial()
    pairs = {"density": el.density, "youngsModulus": el.youngs_modulus, "poissonsRatio": el.poisson_ratio,
             "damping": el.damping, "deviatoricFraction": el.deviatoric_fraction, "friction": el.friction,
             "viscosity": fl.viscosity, "surfaceTension": fl.surface_tension}
    for name, v in pairs.items():
        assert mat_def.GetAttributeFallbackValue(f"nonlocal:{name}") == pytest.approx(v, rel=1e-6), name
    assert fl.density == el.density
    tokens = mat_def.GetSchemaAttributeSpec("nonlocal:model").GetInfo("allowedTokens")
    assert list(tokens) == list(schema.MATERIAL_MODELS)


# ------------------------------------------------------------------------------------------------ helpers
def _new_stage(path, up="Z"):
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, up)
    UsdGeom.SetStageMetersPerUnit(st, 1.0)
    st.SetDefaultPrim(UsdGeom.Xform.Define(st, "/World").GetPrim())
    return st


def _water(st, **kw):
    return define_particle_material(st, "/World/Looks/Water", "fluid", **{"density": 1000.0, "viscosity": 1.0e-3, **kw})


def _cube_body(st, path, material, center, size, **params):
    c = UsdGeom.Cube.Define(st, path)
    c.CreateSizeAttr(float(size))
    UsdGeom.XformCommonAPI(c).SetTranslate(Gf.Vec3d(*center))
    apply_particle_body(c.GetPrim(), material, **params)
    return c


def _round_trip_stage(path):
    st = _new_stage(path)
    define_physics_scene(st, fps=30.0, frames=3, rigidSubsteps=10)
    water = _water(st)
    rubber = define_particle_material(st, "/World/Looks/Rubber", "elastic", youngsModulus=2.0e5, poissonsRatio=0.3,
                                      density=1000.0)
    # explicit fluid points with authored velocities, inside a translated parent
    parent = UsdGeom.Xform.Define(st, "/World/Emitter")
    UsdGeom.XformCommonAPI(parent).SetTranslate(Gf.Vec3d(0.0, 0.0, 0.2))
    g = np.stack(np.meshgrid(*[np.arange(4) * 0.05] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.025
    pts = UsdGeom.Points.Define(st, "/World/Emitter/Drop")
    pts.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(g.astype(np.float32)))
    pts.CreateVelocitiesAttr(Vt.Vec3fArray.FromNumpy(np.tile([0.5, 0.0, 0.0], (len(g), 1)).astype(np.float32)))
    pts.CreateWidthsAttr(Vt.FloatArray([0.05] * len(g)))
    apply_particle_body(pts.GetPrim(), water)
    _cube_body(st, "/World/Jelly", rubber, (0.8, 0.0, 0.3), 0.2, spacing=0.05,
               initialVelocity=Gf.Vec3f(0.0, 0.0, -0.5))
    ground = UsdGeom.Plane.Define(st, "/World/Ground")
    ground.CreateAxisAttr("Z")
    UsdPhysics.CollisionAPI.Apply(ground.GetPrim())
    box = UsdGeom.Cube.Define(st, "/World/Box")
    box.CreateSizeAttr(0.1)
    UsdGeom.XformCommonAPI(box).SetTranslate(Gf.Vec3d(-0.6, 0.0, 1.0))
    UsdPhysics.RigidBodyAPI.Apply(box.GetPrim())
    UsdPhysics.CollisionAPI.Apply(box.GetPrim())
    UsdPhysics.MassAPI.Apply(box.GetPrim()).CreateDensityAttr(500.0)
    st.GetRootLayer().Save()
    return g


def _sha(path):
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


# ------------------------------------------------------------------------------------------------ round trip
def test_round_trip_author_import_simulate_export_reopen(tmp_path):
    src = tmp_path / "scene.usda"
    g = _round_trip_stage(src)
    sha = _sha(src)
    scene = import_usd(str(src))
    assert scene.solvers == ("rigid", "sph", "pd")
    drop, jelly = scene.bodies
    assert (drop.path, drop.sampling, len(drop.particles)) == ("/World/Emitter/Drop", "points", 64)
    assert (jelly.path, jelly.sampling, len(jelly.particles)) == ("/World/Jelly", "volume", 64)  # 0.2 m / 0.05 m
    q = np.array(scene.builder.particle_q)
    np.testing.assert_allclose(q[drop.particles.start:drop.particles.stop], g + [0.0, 0.0, 0.2], atol=1e-6)
    qd = np.array(scene.builder.particle_qd)
    np.testing.assert_allclose(qd[drop.particles.start:drop.particles.stop], np.tile([0.5, 0, 0], (64, 1)), atol=1e-6)
    np.testing.assert_allclose(qd[jelly.particles.start:jelly.particles.stop], np.tile([0, 0, -0.5], (64, 1)))
    assert scene.path_body_map["/World/Box"] == 0
    assert "/World/Jelly" not in scene.path_body_map  # our prims are kept out of Newton's importer

    runner = SceneRunner(scene, "cpu")
    assert set(runner.effects) == {"sph", "pd"}
    assert runner.model.bvh_particles is None and runner.model.particle_grid is None  # released, unread
    out = tmp_path / "anim" / "out.usda"
    ex = SceneExporter(scene, runner, str(out))
    ex.write_frame()
    for _ in range(3):
        runner.step()
        ex.write_frame()
    ex.close()
    assert _sha(src) == sha, "export must not touch the authored file"

    o = Usd.Stage.Open(str(out))
    assert list(o.GetRootLayer().subLayerPaths) == [os.path.relpath(src, out.parent)]
    assert (o.GetStartTimeCode(), o.GetEndTimeCode(), o.GetTimeCodesPerSecond()) == (0.0, 3.0, 30.0)
    assert o.GetPrimAtPath("/World/Looks/Rubber").HasAPI("NonlocalParticleMaterialAPI")  # authored prims present
    p_drop = UsdGeom.Points(o.GetPrimAtPath("/World/Emitter/Drop"))
    assert p_drop.GetPointsAttr().GetTimeSamples() == [0.0, 1.0, 2.0, 3.0]
    qf = runner.state.particle_q.numpy()
    np.testing.assert_allclose(np.array(p_drop.GetPointsAttr().Get(3.0)), qf[drop.particles.start:drop.particles.stop],
                               atol=1e-6)
    np.testing.assert_allclose(np.array(p_drop.GetPointsAttr().Get(0.0)), g + [0.0, 0.0, 0.2], atol=1e-6)
    assert list(p_drop.GetIdsAttr().Get()) == list(drop.particles)
    pv = UsdGeom.PrimvarsAPI(p_drop)
    assert len(pv.GetPrimvar("nonlocal:pressure").Get(3.0)) == 64
    assert np.all(np.array(pv.GetPrimvar("nonlocal:density").Get(3.0)) > 0.0)
    # the elastic cube: hidden source, particles and a deformed surface mesh beside it
    assert UsdGeom.Imageable(o.GetPrimAtPath("/World/Jelly")).ComputeVisibility(3.0) == UsdGeom.Tokens.invisible
    surf = UsdGeom.Mesh(o.GetPrimAtPath("/World/Jelly_surface"))
    v3 = np.array(surf.GetPointsAttr().Get(3.0))
    zj = qf[jelly.particles.start:jelly.particles.stop, 2]
    assert abs(v3[:, 2].mean() - zj.mean()) < 0.02  # the skin follows the body
    # the rigid box falls freely on its own prim path: after n = 30 semi-implicit Euler substeps of h = 1/300 s
    # (3 frames x rigidSubsteps 10), z = 1 - g h^2 n (n + 1) / 2 exactly (the continuum value is 0.95095 m)
    box = UsdGeom.Xformable(o.GetPrimAtPath("/World/Box"))
    z = box.ComputeLocalToWorldTransform(3.0).ExtractTranslation()[2]
    n, h = 30, 1.0 / 300.0
    assert z == pytest.approx(1.0 - 9.81 * h * h * n * (n + 1) / 2, abs=1e-5)
    assert box.ComputeLocalToWorldTransform(0.0).ExtractTranslation()[2] == pytest.approx(1.0, abs=1e-6)


def test_y_up_stage_is_rotated_in_and_back_out(tmp_path):
    src = tmp_path / "yup.usda"
    st = _new_stage(src, up="Y")
    water = _water(st)
    g = np.array([[0.0, 0.5, 0.0], [0.1, 0.5, 0.0], [0.0, 0.6, 0.0], [0.0, 0.5, 0.1]])
    pts = UsdGeom.Points.Define(st, "/World/P")
    pts.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(g.astype(np.float32)))
    apply_particle_body(pts.GetPrim(), water, spacing=0.1)
    st.GetRootLayer().Save()
    scene = import_usd(str(src))
    q = np.array(scene.builder.particle_q)
    np.testing.assert_allclose(q[:, 2], g[:, 1], atol=1e-6)  # stage +Y is Newton's +Z
    runner = SceneRunner(scene, "cpu")
    ex = SceneExporter(scene, runner, str(tmp_path / "out.usda"), surface=False)
    ex.write_frame()
    ex.close()
    o = Usd.Stage.Open(str(tmp_path / "out.usda"))
    assert UsdGeom.GetStageUpAxis(o) == "Y"
    np.testing.assert_allclose(np.array(UsdGeom.Points(o.GetPrimAtPath("/World/P")).GetPointsAttr().Get(0.0)), g,
                               atol=1e-6)


def test_cloth_rod_and_pins_from_usd(tmp_path):
    src = tmp_path / "cloth.usda"
    st = _new_stage(src)
    define_physics_scene(st, **{"pd:solver": "cg", "pd:iterations": 5})
    cloth = define_particle_material(st, "/World/Looks/Cloth", "cloth", youngsModulus=1e6, poissonsRatio=0.2,
                                     density=300.0)
    rod = define_particle_material(st, "/World/Looks/Rod", "rod", youngsModulus=1e6, density=1000.0)
    n = 5
    pts = np.array([[0.05 * i, 0.05 * j, 0.5] for i in range(n) for j in range(n)])
    quads = [(i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1) for i in range(n - 1) for j in range(n - 1)]
    m = UsdGeom.Mesh.Define(st, "/World/Cloth")
    m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    m.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    m.CreateFaceVertexIndicesAttr(Vt.IntArray([k for q in quads for k in q]))
    apply_particle_body(m.GetPrim(), cloth, thickness=1e-3, pinnedIndices=Vt.IntArray([0, n - 1]))
    c = UsdGeom.BasisCurves.Define(st, "/World/Rod")
    c.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(1, 0, 1), Gf.Vec3f(1, 0, 0.8)]))
    c.CreateCurveVertexCountsAttr(Vt.IntArray([2]))
    apply_particle_body(c.GetPrim(), rod, spacing=0.02, pinBoxMin=Gf.Vec3f(0.9, -0.1, 0.99),
                        pinBoxMax=Gf.Vec3f(1.1, 0.1, 1.1))
    st.GetRootLayer().Save()
    scene = import_usd(str(src))
    assert scene.pd_config.solver == "cg" and scene.pd_config.iterations == 5
    cl, rd = scene.bodies
    assert (cl.sampling, len(cl.particles)) == ("surface", n * n)
    assert rd.sampling == "curve" and rd.centerline == 11 and len(rd.particles) == 33
    mass = np.array(scene.builder.particle_mass)
    assert mass[cl.particles.start] == 0.0 and mass[cl.particles.start + n - 1] == 0.0 and mass[cl.particles.start + 1] > 0
    assert mass[rd.particles.start] == 0.0 and mass[rd.particles.start + 1] > 0.0  # top of the rod only
    runner = SceneRunner(scene, "cpu")
    ex = SceneExporter(scene, runner, str(tmp_path / "out.usda"))
    ex.write_frame()
    runner.step()
    ex.write_frame()
    ex.close()
    o = Usd.Stage.Open(str(tmp_path / "out.usda"))
    cloth_pts = np.array(UsdGeom.Mesh(o.GetPrimAtPath("/World/Cloth")).GetPointsAttr().Get(1.0))
    qf = runner.state.particle_q.numpy()
    np.testing.assert_allclose(cloth_pts, qf[cl.particles.start:cl.particles.stop], atol=1e-6)
    np.testing.assert_allclose(cloth_pts[0], pts[0], atol=1e-6)  # pinned
    assert cloth_pts[n * n - 1, 2] < 0.5  # free corner falls
    assert len(UsdGeom.BasisCurves(o.GetPrimAtPath("/World/Rod_centerline")).GetPointsAttr().Get(1.0)) == 11


# ------------------------------------------------------------------------------------------------ bad input
def _minimal(tmp_path, edit=None, *, name="bad.usda", material_kw=None, body_kw=None, model="fluid"):
    src = tmp_path / name
    st = _new_stage(src)
    define_physics_scene(st)
    if model == "fluid":
        mat = _water(st, **(material_kw or {}))
    else:
        mat = define_particle_material(st, "/World/Looks/M", model, **(material_kw or {}))
    kw = {"spacing": 0.05} if body_kw is None else body_kw
    c = _cube_body(st, "/World/Body", mat, (0.0, 0.0, 0.3), 0.2, **kw)
    if edit is not None:
        edit(st, c.GetPrim())
    st.GetRootLayer().Save()
    return str(src)


def test_missing_spacing_names_prim_and_attribute(tmp_path):
    with pytest.raises(UsdSceneError, match=r"/World/Body: volume sampling needs nonlocal:spacing"):
        import_usd(_minimal(tmp_path, body_kw={}))


def test_mistyped_attribute_is_reported_with_a_suggestion(tmp_path):
    def typo(st, prim):
        prim.CreateAttribute("nonlocal:spacng", Sdf.ValueTypeNames.Float).Set(0.05)

    with pytest.raises(UsdSceneError, match=r"/World/Body: unknown attribute 'nonlocal:spacng'.*did you mean "
                                            r"'nonlocal:spacing'"):
        import_usd(_minimal(tmp_path, typo))


def test_wrongly_typed_attribute(tmp_path):
    src = _minimal(tmp_path, body_kw={})
    rel = "custom rel material:binding:physics = </World/Looks/Water>"
    text = open(src).read().replace(rel, rel + '\n        string nonlocal:spacing = "five cm"', 1)
    open(src, "w").write(text)
    with pytest.raises(UsdSceneError, match=r"/World/Body: nonlocal:spacing must be a finite number \[m\]"):
        import_usd(src)


def test_unknown_material_model_token(tmp_path):
    def bad(st, prim):
        st.GetPrimAtPath("/World/Looks/Water").GetAttribute("nonlocal:model").Set("honey")

    with pytest.raises(UsdSceneError, match=r"/World/Looks/Water: nonlocal:model = 'honey' is not one of"):
        import_usd(_minimal(tmp_path, bad))


def test_missing_material_model(tmp_path):
    def bad(st, prim):
        st.GetPrimAtPath("/World/Looks/Water").GetAttribute("nonlocal:model").Clear()

    with pytest.raises(UsdSceneError, match=r"/World/Looks/Water: required attribute 'nonlocal:model' is not authored"):
        import_usd(_minimal(tmp_path, bad))


def test_granular_material_from_usd(tmp_path):
    """nonlocal:model = granular reaches GranularMaterial (experimental; released in USD 2026-12-15, refused by name
    before): the solver runs the plasticity and granular effects on it with the authored cone and steps without NaN;
    fracture is refused naming the prim."""
    import warnings

    from newton_nonlocal.usd import SceneRunner

    kw = {"youngsModulus": 3.5e5, "poissonsRatio": 0.3, "density": 1600.0, "frictionAngle": 35.0, "friction": 0.6}
    scene = import_usd(_minimal(tmp_path, model="granular", material_kw=kw))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the experimental-material warning
        runner = SceneRunner(scene, "cpu")
    pd = runner.solvers["pd"]
    assert {"granular", "plasticity"} <= set(pd.active_effects)
    assert pd.pipeline.get("plasticity").maxwell == 0
    runner.step()
    assert pd.stats()["nan"] == 0
    assert pd._granular_mask.all()
    with pytest.raises(UsdSceneError, match=r"/World/Looks/M: .*critical_stretch"):
        import_usd(_minimal(tmp_path, name="frac.usda", model="granular", material_kw=dict(kw, criticalStretch=0.1)))


@pytest.mark.parametrize("spacing", [0.0, -0.01])
def test_zero_or_negative_spacing(tmp_path, spacing):
    with pytest.raises(UsdSceneError, match=r"/World/Body: nonlocal:spacing must be > 0 \[m\]"):
        import_usd(_minimal(tmp_path, body_kw={"spacing": spacing}))


def test_material_value_out_of_range_names_the_material(tmp_path):
    with pytest.raises(UsdSceneError, match=r"/World/Looks/Water: FluidMaterial\('Water'\)\.density = 0\.5 kg/m\^3"):
        import_usd(_minimal(tmp_path, material_kw={"density": 0.5}))


def test_surface_tension_from_usd_switches_the_effect_on(tmp_path):
    """nonlocal:surfaceTension on a fluid material reaches FluidMaterial and the solver runs surface_tension; a
    value in mN/m by mistake is refused naming the material."""
    import warnings

    from newton_nonlocal.usd import SceneRunner

    scene = import_usd(_minimal(tmp_path, material_kw={"surfaceTension": 0.0728}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the experimental-effect warning
        runner = SceneRunner(scene, "cpu")
    assert "surface_tension" in runner.solvers["sph"].active_effects
    with pytest.raises(UsdSceneError, match=r"/World/Looks/Water: .*surface_tension = 72\.8 N/m"):
        import_usd(_minimal(tmp_path, name="mn.usda", material_kw={"surfaceTension": 72.8}))


def test_diffusivity_from_usd_switches_mixing_on(tmp_path):
    """nonlocal:diffusivity on a fluid material reaches FluidMaterial and the solver mixes; a negative value is
    refused naming the material."""
    from newton_nonlocal.usd import SceneRunner

    scene = import_usd(_minimal(tmp_path, material_kw={"diffusivity": 1.0e-5}))
    runner = SceneRunner(scene, "cpu")
    assert runner.solvers["sph"].active_effects[0] == "mixing"
    with pytest.raises(UsdSceneError, match=r"/World/Looks/Water: .*diffusivity"):
        import_usd(_minimal(tmp_path, name="neg.usda", material_kw={"diffusivity": -1.0}))


def test_miscible_fractions_are_exported_per_material(tmp_path):
    """Two miscible fluid bodies (dye beside water, no gravity): the export carries nonlocal:fraction:<material> per
    particle and frame, starting at 1 / 0 and summing to 1."""
    src = tmp_path / "mix.usda"
    st = _new_stage(src)
    define_physics_scene(st, fps=30.0, frames=2, gravity=(0.0, 0.0, -1.0), g=0.0)
    dye = define_particle_material(st, "/World/Looks/Dye", "fluid", density=1000.0, diffusivity=1.0e-3)
    water = define_particle_material(st, "/World/Looks/Water", "fluid", density=1000.0, diffusivity=1.0e-3)
    _cube_body(st, "/World/A", dye, (0.0, 0.0, 0.5), 0.2, spacing=0.05)
    _cube_body(st, "/World/B", water, (0.2, 0.0, 0.5), 0.2, spacing=0.05)
    st.GetRootLayer().Save()
    scene = import_usd(str(src))
    runner = SceneRunner(scene, "cpu")
    assert runner.solvers["sph"].active_effects[0] == "mixing"
    out = tmp_path / "mix_out.usda"
    with SceneExporter(scene, runner, str(out), surface=False) as ex:
        ex.write_frame()
        for _ in range(2):
            runner.step()
            ex.write_frame()
    o = Usd.Stage.Open(str(out))
    pv = UsdGeom.PrimvarsAPI(UsdGeom.Points(o.GetPrimAtPath("/World/A_particles")))
    fd, fw = pv.GetPrimvar("nonlocal:fraction:Dye"), pv.GetPrimvar("nonlocal:fraction:Water")
    assert fd and fw and fd.GetAttr().GetTimeSamples() == [0.0, 1.0, 2.0]
    np.testing.assert_allclose(np.array(fd.Get(0.0)), 1.0)
    d2, w2 = np.array(fd.Get(2.0)), np.array(fw.Get(2.0))
    np.testing.assert_allclose(d2 + w2, 1.0, atol=1e-5)
    assert d2.min() < 1.0 - 1.0e-3  # water has diffused into the dye body's face next to it


def test_open_mesh_cannot_be_volume_sampled(tmp_path):
    src = tmp_path / "open.usda"
    st = _new_stage(src)
    water = _water(st)
    m = UsdGeom.Mesh.Define(st, "/World/Bowl")  # a cube with its top face missing
    v = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4)]
    m.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in v]))
    m.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(faces)))
    m.CreateFaceVertexIndicesAttr(Vt.IntArray([k for f in faces for k in f]))
    apply_particle_body(m.GetPrim(), water, spacing=0.1)
    st.GetRootLayer().Save()
    with pytest.raises(UsdSceneError, match=r"/World/Bowl: the mesh is not closed \(4 edges"):
        import_usd(str(src))


def test_particle_budget_is_enforced_and_overridable(tmp_path):
    src = _minimal(tmp_path, body_kw={"spacing": 0.02})  # 0.2 m cube: 1000 particles
    with pytest.raises(UsdSceneError, match=r"/World/Body: 1000 particles .* over the particle budget of 500"):
        import_usd(src, particle_budget=500)
    assert import_usd(src, particle_budget=1000).particle_count == 1000

    def budget(st, prim):
        st.GetPrimAtPath("/World/PhysicsScene").GetAttribute("nonlocal:particleBudget").Set(100)

    with pytest.raises(UsdSceneError, match=r"over the particle budget of 100"):
        import_usd(_minimal(tmp_path, budget, name="b2.usda", body_kw={"spacing": 0.02}))


def test_not_a_usd_file(tmp_path):
    p = tmp_path / "scene.usda"
    p.write_text("this is not USD\n")
    with pytest.raises(UsdSceneError, match=r"scene\.usda: not a readable USD file"):
        import_usd(str(p))
    q = tmp_path / "scene.txt"
    q.write_text("#usda 1.0\n")
    with pytest.raises(UsdSceneError, match=r"scene\.txt: not a USD file"):
        import_usd(str(q))
    with pytest.raises(UsdSceneError, match=r"missing\.usda: no such file"):
        import_usd(str(tmp_path / "missing.usda"))


def test_missing_material_binding(tmp_path):
    def unbind(st, prim):
        prim.GetRelationship("material:binding:physics").ClearTargets(True)

    with pytest.raises(UsdSceneError, match=r"/World/Body: no physics material bound"):
        import_usd(_minimal(tmp_path, unbind))


def test_stage_in_centimeters_is_refused(tmp_path):
    def cm(st, prim):
        UsdGeom.SetStageMetersPerUnit(st, 0.01)

    with pytest.raises(UsdSceneError, match=r"metersPerUnit = 0\.01"):
        import_usd(_minimal(tmp_path, cm))


def test_cloth_material_on_a_cube_and_rigid_api_on_a_body(tmp_path):
    with pytest.raises(UsdSceneError, match=r"/World/Body: nonlocal:sampling = 'surface' needs a Mesh prim, not Cube"):
        import_usd(_minimal(tmp_path, model="cloth"))

    def rigid(st, prim):
        UsdPhysics.RigidBodyAPI.Apply(prim)

    with pytest.raises(UsdSceneError, match=r"/World/Body: a particle body must not also have PhysicsRigidBodyAPI"):
        import_usd(_minimal(tmp_path, rigid, name="r.usda"))


def test_fluid_bodies_must_share_one_spacing(tmp_path):
    def second(st, prim):
        _cube_body(st, "/World/Body2", "/World/Looks/Water", (1.0, 0.0, 0.3), 0.2, spacing=0.04)

    with pytest.raises(UsdSceneError, match=r"/World/Body2: nonlocal:spacing = 0\.04 m differs from /World/Body\'s 0\.05 m"):
        import_usd(_minimal(tmp_path, second))


def test_unknown_solver_setting_on_the_scene(tmp_path):
    def bad(st, prim):
        st.GetPrimAtPath("/World/PhysicsScene").CreateAttribute("nonlocal:sph:densityTolerence",
                                                                  Sdf.ValueTypeNames.Double).Set(1e-3)

    with pytest.raises(UsdSceneError, match=r"'nonlocal:sph:densityTolerence' is not a field of "
                                            r"SolverNonlocalSPH.Config \(did you mean 'density_tolerance'\?\)"):
        import_usd(_minimal(tmp_path, bad))


def test_scene_without_particle_bodies(tmp_path):
    src = tmp_path / "empty.usda"
    st = _new_stage(src)
    st.GetRootLayer().Save()
    with pytest.raises(UsdSceneError, match=r"empty scene"):
        import_usd(str(src))


def test_docs_attribute_reference_is_current():
    docs = os.path.join(os.path.dirname(__file__), "..", "..", "docs", "usd.md")
    text = open(docs).read()
    a, b = text.index(schema.DOCS_BEGIN) + len(schema.DOCS_BEGIN), text.index(schema.DOCS_END)
    assert text[a:b].strip() == schema.markdown_tables().strip(), "run python -m newton_nonlocal.usd.schema --write"
    for attrs in (schema.SCENE_ATTRS, schema.MATERIAL_ATTRS, schema.BODY_ATTRS):
        for at in attrs:
            assert f"`{at.full_name}`" in text


def test_plastic_material_from_usd(tmp_path):
    """nonlocal:model = "plastic" with frictionAngle and cohesion becomes a PlasticMaterial: the peridynamics
    solver runs the plasticity effect."""
    src = _minimal(tmp_path, model="plastic", material_kw={"youngsModulus": 5.0e4, "frictionAngle": 25.0,
                                                           "cohesion": 800.0, "dpMatch": "plane_strain"})
    scene = import_usd(src)
    (body,) = scene.bodies
    assert body.solver == "pd"
    runner = SceneRunner(scene, "cpu")
    assert "plasticity" in runner.effects["pd"]
    dp = runner.solvers["pd"]._dp.numpy()
    a, bb = nn.PlasticMaterial(youngs_modulus=5.0e4, friction_angle=25.0, cohesion=800.0,
                               match="plane_strain").drucker_prager
    assert dp[0, 0] == pytest.approx(a, rel=1e-5) and dp[0, 1] == pytest.approx(bb, rel=1e-5)


def test_bad_plastic_material_in_usd_names_prim_and_field(tmp_path):
    with pytest.raises(UsdSceneError, match=r"/World/Looks/M: PlasticMaterial\('M'\)\.friction_angle = 95\.0 deg"):
        import_usd(_minimal(tmp_path, model="plastic", material_kw={"frictionAngle": 95.0}))


def test_capillary_waves_from_usd_are_exported(tmp_path):
    """nonlocal:sph:capillaryWaves on the PhysicsScene switches the effect on; the export carries the per-particle
    wave heights (nonlocal:wave) and a fluid surface mesh, every frame."""
    import warnings

    src = tmp_path / "waves.usda"
    st = _new_stage(src)
    define_physics_scene(st, fps=100.0, frames=2, g=0.0, **{"sph:capillaryWaves": True, "sph:waveSpeed": 0.5})
    water = _water(st, surfaceTension=0.0728)
    _cube_body(st, "/World/Body", water, (0.0, 0.0, 0.3), 0.1, spacing=0.025)
    st.GetRootLayer().Save()
    scene = import_usd(str(src))
    assert scene.sph_config.capillary_waves and scene.sph_config.wave_speed == 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the experimental-effect warning
        runner = SceneRunner(scene, "cpu")
    assert "capillary_waves" in runner.solvers["sph"].active_effects
    out = tmp_path / "waves_out.usda"
    with SceneExporter(scene, runner, str(out), surface=True) as ex:
        ex.write_frame()
        runner.step()
        ex.write_frame()
    o = Usd.Stage.Open(str(out))
    pv = UsdGeom.PrimvarsAPI(UsdGeom.Points(o.GetPrimAtPath("/World/Body_particles")))
    w = pv.GetPrimvar("nonlocal:wave")
    assert w and w.GetAttr().GetTimeSamples() == [0.0, 1.0]
    assert np.all(np.isfinite(np.array(w.Get(1.0))))
    mesh = UsdGeom.Mesh(o.GetPrimAtPath("/World/Body_surface"))
    assert len(mesh.GetPointsAttr().Get(1.0)) > 0


def test_viscoelastic_material_from_usd(tmp_path):
    """nonlocal:model = viscoelastic with its viscosity reaches ViscoelasticMaterial (Maxwell relaxation in the
    plasticity effect, bonds renewed); without an authored viscosity it is refused naming the attribute."""
    import warnings

    from newton_nonlocal.usd import SceneRunner

    kw = {"youngsModulus": 1.0e5, "poissonsRatio": 0.3, "density": 1400.0, "viscosity": 100.0}
    scene = import_usd(_minimal(tmp_path, model="viscoelastic", material_kw=kw))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the experimental-material warning
        runner = SceneRunner(scene, "cpu")
    pd = runner.solvers["pd"]
    assert pd.pipeline.get("plasticity").maxwell == 1 and "granular" in pd.active_effects
    kw.pop("viscosity")
    with pytest.raises(UsdSceneError, match=r"/World/Looks/M: required attribute 'nonlocal:viscosity'"):
        import_usd(_minimal(tmp_path, name="nov.usda", model="viscoelastic", material_kw=kw))


def test_fluid_pushes_an_elastic_body_of_the_scene(tmp_path):
    """A USD scene with water resting on a jelly cube: the runner hands the fluid's push on the jelly's particles
    to the peridynamic solver (effect ``particle_solids``): after 4 frames the push on the jelly points down, 1.42 x
    the water's weight as the sheet lands (measured; zero if the runner did not hand it over)."""
    src = tmp_path / "water_on_jelly.usda"
    st = _new_stage(src)
    define_physics_scene(st, fps=60.0, frames=4)
    water = _water(st)
    rubber = define_particle_material(st, "/World/Looks/Rubber", "elastic", youngsModulus=2.0e5, poissonsRatio=0.3,
                                      density=1000.0)
    _cube_body(st, "/World/Jelly", rubber, (0.0, 0.0, 0.1), 0.2, spacing=0.05)
    g = np.stack(np.meshgrid(*[np.arange(4) * 0.05] * 2, [0.0], indexing="ij"), -1).reshape(-1, 3)
    pts = UsdGeom.Points.Define(st, "/World/Puddle")
    pts.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((g + [-0.075, -0.075, 0.225]).astype(np.float32)))
    pts.CreateWidthsAttr(Vt.FloatArray([0.05] * len(g)))
    apply_particle_body(pts.GetPrim(), water)
    ground = UsdGeom.Plane.Define(st, "/World/Ground")
    ground.CreateAxisAttr("Z")
    UsdPhysics.CollisionAPI.Apply(ground.GetPrim())
    st.GetRootLayer().Save()
    scene = import_usd(str(src))
    runner = SceneRunner(scene, "cpu")
    assert "particle_solids" in runner.effects["sph"]
    puddle, jelly = scene.bodies if scene.bodies[0].path == "/World/Puddle" else scene.bodies[::-1]
    for _ in range(4):
        runner.step()
    f = runner.state.particle_f.numpy()[jelly.particles.start:jelly.particles.stop]
    weight = len(g) * 1000.0 * 0.05**3 * 9.81
    assert f[:, 2].sum() < -0.3 * weight, (f[:, 2].sum(), weight)
