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
    assert {"dam_break.usda", "elastic_bunny.usda", "cloth_and_rod.usda"} <= set(BUNDLED)


@pytest.mark.parametrize("name", BUNDLED)
def test_info_lists_bodies_solvers_and_effects(name, capsys):
    assert main(["info", os.path.join(SCENES, name), "--spacing-scale", "2"]) == 0
    out = capsys.readouterr().out
    assert "body /World/" in out and "solvers:" in out and "effects of" in out


@pytest.mark.parametrize("name", BUNDLED)
def test_run_each_bundled_scene_tiny(name, tmp_path, capsys):
    out = tmp_path / (os.path.splitext(name)[0] + ".anim.usda")
    rc = main(["run", os.path.join(SCENES, name), "-o", str(out), "--frames", "2", "--spacing-scale", "2",
               "--device", "cpu", "--quiet"] + ([] if name == "dam_break.usda" else ["--no-surface"]))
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
    if name == "dam_break.usda":
        surf = UsdGeom.Mesh(st.GetPrimAtPath("/World/WaterColumn_surface"))
        assert len(surf.GetFaceVertexIndicesAttr().Get(2.0)) > 0
        # the crates fall (one-way coupling: the water does not push them yet)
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


def test_dam_break_water_pushes_the_crates():
    """Two-way coupling through the player: the crates of the bundled dam break are pushed toward the far wall
    once the surge reaches them (x = 1.3 m at ~0.5 s), and the coupled flow stays bounded (no particle faster than
    twice the front speed scale 2 sqrt(g H) = 4.9 m/s). At the scene's spacing (4 cm; measured: crates at x = 1.54 /
    1.55 m after 25 frames, fastest particle 6.2 m/s; with ``redistribution=0.3`` the crates were thrown out, see
    docs/sph.md). At 8 cm the light crates are kicked back out (explicit
    coupling of light bodies, docs/sph.md)."""
    from newton_nonlocal.usd import SceneRunner, import_usd

    scene = import_usd(os.path.join(SCENES, "dam_break.usda"))
    runner = SceneRunner(scene, "cpu")
    assert "body_reaction" in runner.effects["sph"]
    x0 = runner.state.body_q.numpy()[:, 0].copy()
    vmax = 0.0
    for _ in range(25):
        runner.step()
        vmax = max(vmax, float(np.max(np.linalg.norm(runner.state.particle_qd.numpy(), axis=1))))
    x1 = runner.state.body_q.numpy()[:, 0]
    assert np.all(x1 > x0 + 0.15), f"crates at {x1} (from {x0})"
    assert np.all(x1 < 1.6)  # the far wall's inner face
    assert vmax < 2.0 * 2.0 * np.sqrt(9.81 * 0.6)
