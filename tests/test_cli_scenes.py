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
    assert {"dam_break.usda", "dam_break_crates.usda", "elastic_bunny.usda", "cloth_and_rod.usda"} <= set(BUNDLED)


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
    if name.startswith("dam_break"):
        surf = UsdGeom.Mesh(st.GetPrimAtPath("/World/WaterColumn_surface"))
        assert len(surf.GetFaceVertexIndicesAttr().Get(2.0)) > 0
    if name == "dam_break_crates.usda":  # the crates fall before the surge reaches them
        z0 = UsdGeom.Xformable(st.GetPrimAtPath("/World/Crate0")).ComputeLocalToWorldTransform(0).ExtractTranslation()
        z2 = UsdGeom.Xformable(st.GetPrimAtPath("/World/Crate0")).ComputeLocalToWorldTransform(2).ExtractTranslation()
        assert z2[2] < z0[2]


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


_CRATES = {}


def _crate_run():
    """``dam_break_crates.usda`` for 40 frames through the player: crate x before and after 25 frames, and the
    fastest particle over the 40 frames."""
    if not _CRATES:
        from newton_nonlocal.usd import SceneRunner, import_usd

        scene = import_usd(os.path.join(SCENES, "dam_break_crates.usda"))
        runner = SceneRunner(scene, "cpu")
        assert "body_reaction" in runner.effects["sph"]
        x0 = runner.state.body_q.numpy()[:, 0].copy()
        vmax = 0.0
        for f in range(40):
            runner.step()
            vmax = max(vmax, float(np.max(np.linalg.norm(runner.state.particle_qd.numpy(), axis=1))))
            if f == 24:
                _CRATES.update(x1=runner.state.body_q.numpy()[:, 0].copy())
        _CRATES.update(x0=x0, vmax=vmax)
    return _CRATES


def test_dam_break_water_pushes_the_crates():
    """Two-way coupling through the player: the crates of ``dam_break_crates.usda`` are pushed toward the far wall
    once the surge reaches them (x = 1.3 m at ~0.5 s). Measured at the scene's spacing (4 cm): crates at x = 1.45 /
    1.53 m after 25 frames. Their path is chaotic: changing only the order of the neighbour sums (a new neighbour
    grid) moved them from 1.54 / 1.55 to 1.45 / 1.53 m, so the bound is 0.1 m of push, not a position."""
    r = _crate_run()
    assert np.all(r["x1"] > r["x0"] + 0.1), f"crates at {r['x1']} (from {r['x0']})"
    assert np.all(r["x1"] < 1.6)  # the far wall's inner face


@pytest.mark.xfail(strict=True, reason="explicit coupling of the light crates is unstable: fastest particle 19.6 m/s "
                                       "by frame 35, 62 m/s by 40 with body_motion='advance' (with 'hold': 21 m/s "
                                       "at frame 33, 1.5e7 m/s at 34; docs/sph.md, issue 6)")
def test_dam_break_with_crates_stays_bounded():
    """No particle faster than twice the front speed scale 2 sqrt(g H) = 4.9 m/s over 40 frames. KNOWN FAILURE:
    with the explicit (lagged) coupling the crates spin at up to ~50 rad/s; the fastest particle is at 6.2 m/s by
    frame 18 and blows up at frame 33-34 (21 m/s, then 1.5e7 m/s). Where it blows up is chaotic: at frame 23-24
    before the float32 fix of the velocity update changed its rounding, later with the old HashGrid summation
    order; crates of 2500 kg/m^3 were thrown 14 m with particles at 1,376 m/s: fluid squeezed between a falling
    crate and the floor pushes back one frame late."""
    assert _crate_run()["vmax"] < 2.0 * 2.0 * np.sqrt(9.81 * 0.6)


@pytest.mark.parametrize("cg_slots", ["sequential", "2048 partial sums"])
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
    assert vmax < 2.0 * 2.0 * np.sqrt(9.81 * 0.6), vmax
    assert inside.mean() >= 0.99, inside.mean()
