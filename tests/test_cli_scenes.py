# SPDX-License-Identifier: Apache-2.0
"""The command-line player on every bundled scene (tiny sizes, CPU) and an export killed mid-run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("pxr")
from pxr import Sdf, Usd, UsdGeom  # noqa: E402

from newton_nonlocal.cli import main  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = os.path.join(ROOT, "examples", "scenes")
BUNDLED = sorted(f for f in os.listdir(SCENES) if f.endswith(".usda"))


def test_bundled_scenes_are_there():
    assert {"dam_break.usda", "dam_break_crates.usda", "elastic_bunny.usda", "cloth_and_rod.usda", "water_on_cloth.usda",
            "robot_in_sand.usda"} <= set(BUNDLED)


@pytest.mark.parametrize("name", BUNDLED)
def test_info_lists_bodies_solvers_and_effects(name, capsys):
    assert main(["info", os.path.join(SCENES, name), "--spacing-scale", "2"]) == 0
    out = capsys.readouterr().out
    assert "body /World/" in out and "solvers:" in out and "effects of" in out


@pytest.mark.parametrize("name", BUNDLED)
def test_run_each_bundled_scene_tiny(name, tmp_path, capsys):
    out = tmp_path / (os.path.splitext(name)[0] + ".anim.usda")
    rc = main(["run", os.path.join(SCENES, name), "-o", str(out), "--frames", "2", "--spacing-scale", "2",
               "--device", "cpu", "--quiet"] + ([] if name.startswith("dam_break") else ["--no-surface"]))
    assert rc == 0
    st = Usd.Stage.Open(str(out))
    assert (st.GetStartTimeCode(), st.GetEndTimeCode()) == (0.0, 2.0)
    n_pts = 0
    for p in st.Traverse():
        if p.IsA(UsdGeom.Points):
            a = UsdGeom.Points(p).GetPointsAttr()
            if a.GetNumTimeSamples():
                assert a.GetTimeSamples() == [0.0, 1.0, 2.0]
                x = np.array(a.Get(2.0))
                assert len(x) and np.all(np.isfinite(x))
                n_pts += 1
    assert n_pts >= 1
    assert os.path.exists(str(out).replace(".usda", ".json"))
    if name == "drop_into_pool.usda":  # capillary waves: the wave heights are exported per particle and frame
        pv = UsdGeom.PrimvarsAPI(UsdGeom.Points(st.GetPrimAtPath("/World/Pool_particles")))
        assert pv.GetPrimvar("nonlocal:wave").GetAttr().GetTimeSamples() == [0.0, 1.0, 2.0]
    if name == "water_on_cloth.usda":  # the cloth is exported on its own Mesh prim, the water as Points
        pts = UsdGeom.Mesh(st.GetPrimAtPath("/World/Cloth")).GetPointsAttr()
        assert pts.GetTimeSamples() == [0.0, 1.0, 2.0] and len(pts.Get(2.0)) == 31 * 31
    if name == "robot_in_sand.usda":  # the robot's links are written back on the asset's prim paths
        op = UsdGeom.Xformable(st.GetPrimAtPath("/World/Ant/front_left_foot")).GetOrderedXformOps()[0]
        assert op.GetAttr().GetTimeSamples() == [0.0, 1.0, 2.0]
    if name.startswith("dam_break"):
        surf = UsdGeom.Mesh(st.GetPrimAtPath("/World/WaterColumn_surface"))
        assert len(surf.GetFaceVertexIndicesAttr().Get(2.0)) > 0
    if name == "dam_break_crates.usda":  # the crates rest on the floor (exported poses), the surge is still far
        for t in (0, 2):
            z = UsdGeom.Xformable(st.GetPrimAtPath("/World/Crate0")).ComputeLocalToWorldTransform(t).ExtractTranslation()
            assert abs(z[2] - 0.06) < 0.01, (t, z)


def test_run_reports_a_bad_scene_without_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.usda"
    bad.write_text("not usd")
    assert main(["run", str(bad), "-o", str(tmp_path / "o.usda")]) == 2
    assert "not a readable USD file" in capsys.readouterr().err


def test_export_killed_mid_run_reopens_with_the_frames_written(tmp_path):
    out = tmp_path / "killed.usda"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "newton_nonlocal", "run", os.path.join(SCENES, "cloth_and_rod.usda"), "-o", str(out),
           "--frames", "100000", "--device", "cpu", "--quiet"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 600
        end = -1.0
        while time.time() < deadline and proc.poll() is None:
            time.sleep(0.5)
            if out.exists():
                try:
                    layer = Sdf.Layer.OpenAsAnonymous(str(out))
                    end = layer.endTimeCode if layer is not None else -1.0
                except Exception:  # noqa: BLE001 - a half-visible file would be a failure below, not here
                    end = -1.0
                if end >= 3:
                    break
        assert proc.poll() is None, proc.stderr.read().decode()
        assert end >= 3, "no frames appeared within the deadline"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    st = Usd.Stage.Open(str(out))
    end = st.GetEndTimeCode()
    assert end >= 3
    attr = UsdGeom.Mesh(st.GetPrimAtPath("/World/Cloth")).GetPointsAttr()
    samples = attr.GetTimeSamples()
    assert samples[0] == 0.0 and samples[-1] >= end and len(samples) >= end + 1
    for t in range(int(end) + 1):
        assert np.all(np.isfinite(np.array(attr.Get(float(t)))))


def _crate_run(path: str, frames: int) -> dict:
    """A dam break with two dynamic crates through the player: crate x at the start and after 25 frames, the
    fastest particle, whether any is NaN, and the share of the water inside the tank at the end."""
    from newton_nonlocal.usd import SceneRunner, import_usd

    runner = SceneRunner(import_usd(path), "cpu")
    assert "body_reaction" in runner.effects["sph"]
    out = {"x0": runner.state.body_q.numpy()[:, 0].copy(), "vmax": 0.0, "nan": 0}
    for f in range(frames):
        runner.step()
        out["vmax"] = max(out["vmax"], float(np.max(np.linalg.norm(runner.state.particle_qd.numpy(), axis=1))))
        out["nan"] = max(out["nan"], runner.nan_particles())
        if f == 24:
            out["x25"] = runner.state.body_q.numpy()[:, 0].copy()
    q = runner.state.particle_q.numpy()
    out["inside"] = float(np.mean((q[:, 0] > -0.01) & (q[:, 0] < 1.61) & (q[:, 1] > -0.01) & (q[:, 1] < 0.61)
                                  & (q[:, 2] > -0.01)))
    out["x_end"] = runner.state.body_q.numpy()[:, 0].copy()
    return out


FRONT_BOUND = 2.0 * 2.0 * np.sqrt(9.81 * 0.6)  # twice the front speed scale 2 sqrt(g H) of the 0.6 m column [m/s]


def test_dam_break_pushes_the_resting_crates_and_stays_bounded():
    """``dam_break_crates.usda`` as bundled, its 60 frames at 30 fps through the player: two boxes of 1200 kg/m^3
    resting on the floor at x = 1.3 m are pushed toward the far wall by the surge (it reaches them at ~0.4 s), with
    no NaN, no particle faster than twice the front speed scale (9.7 m/s) and the water inside the tank.
    Measured 2026-12-25 (CPU): crates at x = 1.43 / 1.47 m after 25 frames and 1.465 / 1.530 m after 60 (the far
    wall's inner face is at 1.6 m, minus their half sizes 0.06 / 0.05 m); fastest particle 5.8 m/s. With 400 kg/m^3
    boxes at the same place the surge floats them into the far wall and the fluid squeezed between box and wall
    reached 11.0 m/s at frame 19 (no blow-up over 60 frames)."""
    r = _crate_run(os.path.join(SCENES, "dam_break_crates.usda"), 60)
    assert r["nan"] == 0
    assert np.all(r["x25"] > r["x0"] + 0.1), f"crates at {r['x25']} (from {r['x0']})"
    assert np.all(r["x_end"] < 1.6 - 0.05 + 1e-3), r["x_end"]  # not through the far wall
    assert r["vmax"] < FRONT_BOUND, r["vmax"]
    assert r["inside"] >= 0.99, r["inside"]


@pytest.mark.xfail(strict=True, reason="explicit coupling of light crates dropped into the flow is unstable: fastest "
                                       "particle 19.6 m/s by frame 35, 62 m/s by 40 with body_motion='advance' (with "
                                       "'hold': 21 m/s at frame 33, 1.5e7 m/s at 34; docs/sph.md, issue 6)")
def test_dam_break_with_falling_light_crates_stays_bounded(tmp_path):
    """The bundled crates scene before 2026-12-25: boxes of 400 kg/m^3 dropped from 0.45 / 0.65 m into the flow
    (``make_scenes.dam_break(crates="falling", crate_density=400)``), 40 frames. No particle faster than 9.7 m/s.
    KNOWN FAILURE: with the explicit (lagged) coupling the crates spin at up to ~50 rad/s; the fastest particle is
    at 6.2 m/s by frame 18 and blows up at frame 33-34 (21 m/s, then 1.5e7 m/s). Where it blows up is chaotic: at
    frame 23-24 before the float32 fix of the velocity update changed its rounding, later with the old HashGrid
    summation order; crates of 2500 kg/m^3 were thrown 14 m with particles at 1,376 m/s: fluid squeezed between a
    falling crate and the floor pushes back one frame late. Coupling at 120 Hz instead of 30 (fps 120, measured
    once) stayed below 9.1 m/s for 40 frames; at 240 Hz a particle reached 25 m/s: not a fix."""
    sys.path.insert(0, SCENES)
    try:
        import make_scenes
    finally:
        sys.path.remove(SCENES)
    path = str(tmp_path / "falling_crates.usda")
    make_scenes.dam_break(path, crates="falling", crate_density=400.0)
    assert _crate_run(path, 40)["vmax"] < FRONT_BOUND


@pytest.mark.parametrize("cg_slots", [
    pytest.param("sequential", marks=pytest.mark.xfail(strict=True, reason=(
        "the fastest spray particle is a chaotic sample (5.5, 8.65 m/s sequential and 6.17 m/s with partial sums "
        "before 2026-12-25): with the Morris viscosity and no-slip walls the sequential run's reached 10.9 m/s "
        "(10.55 with free slip) against the 9.7 m/s bound; no NaN, all water in the tank (measured 2026-12-25)"))),
    "2048 partial sums"])
def test_default_scene_runs_its_60_frames_bounded(cg_slots, monkeypatch):
    """The README's main job (``dam_break.usda``, 60 frames at 30 fps, no dynamic bodies): no NaN, no particle faster
    than twice the front speed scale 2 sqrt(g H) (9.7 m/s), and the water stays in the tank. Also run with the CUDA
    default of 2,048 partial sums in the CG: only the round-off of the sums differs (7e-9 m after one frame), a
    second sample of the splash. Measured 2026-12-24 with the floor of the pressure moment (MOMENT_FLOOR in
    solvers/sph/kernels.py): fastest 8.65 m/s sequential, 6.17 m/s with partial sums, all water inside. Before it,
    the partial-sum run threw a particle pinned on the wall x = 1.6 at +144 / -96 m/s in single substeps (a film
    one particle thick on the wall, squeezed so that its density sum showed no air: no pairs normal to it, and
    the moment inverse amplified the gradient 1000x); the sequential run was at 5.5 m/s, one spray particle of
    2,250 over the wall."""
    from newton_nonlocal.core import pcg
    from newton_nonlocal.usd import SceneRunner, import_usd

    if cg_slots != "sequential":
        rs = pcg.reduction_slots
        monkeypatch.setattr(pcg, "reduction_slots", lambda n, device=None, cap=2048: rs(n, None, cap))
    runner = SceneRunner(import_usd(os.path.join(SCENES, "dam_break.usda")), "cpu")
    assert runner.rigid_solver is None or runner.model.body_count == 0
    assert runner.solvers["sph"].pipeline.get("pressure").cg.slots == (1 if cg_slots == "sequential" else 2048)
    vmax = 0.0
    for _ in range(int(runner.scene.settings["frames"])):
        st = runner.step()["sph"]
        assert st["nan_particles"] == 0
        vmax = max(vmax, float(np.max(np.linalg.norm(runner.state.particle_qd.numpy(), axis=1))))
    q = runner.state.particle_q.numpy()
    inside = (q[:, 0] > -0.01) & (q[:, 0] < 1.61) & (q[:, 1] > -0.01) & (q[:, 1] < 0.61) & (q[:, 2] > -0.01)
    assert inside.mean() >= 0.99, inside.mean()
    assert vmax < FRONT_BOUND, vmax


def _lowest_collider_point(model, body_q: np.ndarray) -> float:
    """Lowest point [m] of the dynamic bodies' particle-colliding spheres and capsules (Newton capsules lie along
    their local z, ``scale = (radius, half height)``)."""
    import warp as wp
    from newton import GeoType, ShapeFlags

    low = np.inf
    for s in range(model.shape_count):
        b = int(model.shape_body.numpy()[s])
        if b < 0 or not (int(model.shape_flags.numpy()[s]) & int(ShapeFlags.COLLIDE_PARTICLES)):
            continue
        tb, ts = wp.transform(*body_q[b]), wp.transform(*model.shape_transform.numpy()[s])
        x = wp.transform_multiply(tb, ts)
        c, q = np.array(wp.transform_get_translation(x)), wp.transform_get_rotation(x)
        r, h = model.shape_scale.numpy()[s][:2]
        half = abs(float(wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))[2])) * h if model.shape_type.numpy()[s] == GeoType.CAPSULE else 0.0
        low = min(low, c[2] - half - r)
    return float(low)


def test_robot_in_sand_is_carried_by_the_sand():
    """``robot_in_sand.usda`` (Newton's ant, 45.5 kg, Featherstone, on a 16 cm Drucker-Prager sand bed) at twice the
    authored spacing (8 cm, 2 layers) for 0.6 s: the robot, ankles at 55 deg (its authored joint state), drops 2 cm
    onto the sand and comes to rest standing on it.

    - Only the sand holds it: the rigid model has its own ground at z = 0, so a foot through the bed would be held
      there. Over frames 48-144 the sand's impulse on the robot (its ``collect_body_wrenches`` times dt), gravity's
      and the robot's momentum change balance to 1 % of m g T (measured 1.4e-5: no other force acts).
    - It comes to rest: over the last 0.2 s the mean push is m g within 5 % (measured 1.006; single frames
      0.95-1.10 m g; before the joint state was read, the ankles started outside their limits, were snapped in and
      the robot hopped: 0.6-2.0 m g).
    - The feet stay on the bed (lowest point measured 0.146 m, ~1.4 cm into the top surface at 0.16 m), no NaN,
      no grain faster than 3 m/s (measured 1.25 m/s)."""
    import warp as wp

    from newton_nonlocal.usd import SceneRunner, import_usd

    runner = SceneRunner(import_usd(os.path.join(SCENES, "robot_in_sand.usda"), spacing_scale=2.0), "cpu")
    rm = runner.rigid_model
    ankles = [v for k, v in runner.initial_joint_positions.items() if k.endswith("_foot")]
    assert len(ankles) == 4 and np.allclose(np.abs(ankles), np.radians(55.0), atol=1e-6), ankles  # joint state read
    m = rm.body_mass.numpy()
    weight, dt = float(m.sum()) * 9.81, runner.dt
    wrench = wp.zeros(rm.body_count, dtype=wp.spatial_vector, device="cpu")
    push, pz, vmax = [], [], 0.0
    for f in range(144):
        runner.step()
        assert runner.nan_particles() == 0, f"NaN at frame {f}"
        vmax = max(vmax, float(np.max(np.linalg.norm(runner.state.particle_qd.numpy(), axis=1))))
        wrench.zero_()
        runner.solvers["pd"].collect_body_wrenches(wrench)  # what this frame's rigid step applied
        push.append(float(wrench.numpy()[:, 2].sum()))
        pz.append(float((m * runner.state.body_qd.numpy()[:, 2]).sum()))
    push = np.array(push)
    T = 96 * dt
    residual = (push[48:144].sum() * dt - weight * T - (pz[143] - pz[47])) / (weight * T)
    assert abs(residual) < 0.01, residual
    assert abs(push[96:].mean() / weight - 1.0) < 0.05, push[96:].mean() / weight
    assert _lowest_collider_point(rm, runner.state.body_q.numpy()) > 0.1
    assert vmax < 3.0, vmax


def test_replicated_robot_in_sand_worlds_match_one_world():
    """Issue 6's replicated worlds through the player: ``SceneRunner(scene, worlds=2)`` holds two copies of
    ``robot_in_sand.usda`` (twice the spacing) in the *same* place, each in its own world; after 72 frames (the ant
    has landed and pressed the sand by ~9 mm) each world's sand and robot equal the one-world run (measured: 6e-8 m for particles,
    0 for bodies; copies that interacted would collide and blow up)."""
    from newton_nonlocal.usd import SceneRunner, import_usd

    out = {}
    for worlds in (1, 2):
        r = SceneRunner(import_usd(os.path.join(SCENES, "robot_in_sand.usda"), spacing_scale=2.0), "cpu", worlds=worlds)
        for _ in range(72):
            r.step()
        out[worlds] = (r.state.particle_q.numpy(), r.state.body_q.numpy(), r.model.world_count,
                       r.model.particle_q.numpy())
    (q1, b1, _, x1), (q2, b2, nw, _) = out[1], out[2]
    n, nb = len(q1), len(b1)
    assert nw == 2 and len(q2) == 2 * n and len(b2) == 2 * nb
    assert np.abs(q1 - x1).max() > 1e-3  # landed: the feet have pushed the sand
    for w in range(2):
        np.testing.assert_allclose(q2[w * n:(w + 1) * n], q1, atol=1e-5)
        np.testing.assert_allclose(b2[w * nb:(w + 1) * nb], b1, atol=1e-5)
    with pytest.raises(ValueError, match="worlds"):
        SceneRunner(import_usd(os.path.join(SCENES, "robot_in_sand.usda"), spacing_scale=2.0), "cpu", worlds=0)
