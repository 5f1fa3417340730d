# SPDX-License-Identifier: Apache-2.0
"""The README's main job (``examples/scenes/dam_break.usda``, 60 frames at 30 fps) on any device, several runs.

On CUDA the CG's dot products add into 2,048 partial sums with atomics, so runs are not bit-reproducible and each
run is another sample of the splash; the test ``tests/test_cli_scenes.py::test_default_scene_runs_its_60_frames_bounded``
checks the CPU's sequential sums and 2,048 partial sums in a fixed order. Per run: the fastest particle and the
frame it was seen, NaN particles, the fraction of water inside the tank, wall time. Bound of the test: 9.7 m/s
(twice the front speed scale 2 sqrt(g H)), 99 % inside. Printed as a table; written as
``default_scene_bounds.json`` and a plot of the fastest particle per frame (``default_scene_bounds.png``, with
matplotlib) under ``--out``.

    python3 benchmarks/default_scene_bounds.py --device cuda:0 --runs 3 --out out/benchmarks
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import warp as wp

from _common import source_fingerprint  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
BOUND = 2.0 * 2.0 * np.sqrt(9.81 * 0.6)


def run_once(device: str) -> dict:
    from newton_nonlocal.usd import SceneRunner, import_usd

    runner = SceneRunner(import_usd(os.path.join(ROOT, "examples", "scenes", "dam_break.usda")), device)
    slots = runner.solvers["sph"].pipeline.get("pressure").cg.slots
    per_frame, nan = [], 0
    t0 = time.perf_counter()
    for _ in range(int(runner.scene.settings["frames"])):
        st = runner.step()["sph"]
        nan = max(nan, int(st["nan_particles"]))
        per_frame.append(float(np.max(np.linalg.norm(runner.state.particle_qd.numpy(), axis=1))))
    wall = time.perf_counter() - t0
    q = runner.state.particle_q.numpy()
    inside = (q[:, 0] > -0.01) & (q[:, 0] < 1.61) & (q[:, 1] > -0.01) & (q[:, 1] < 0.61) & (q[:, 2] > -0.01)
    return dict(vmax=max(per_frame), frame=int(np.argmax(per_frame)), nan=nan, inside=float(inside.mean()),
                wall_s=wall, cg_slots=slots, vmax_per_frame=per_frame)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--out", default=os.environ.get("OUT", "out/benchmarks"))
    args = ap.parse_args()
    dev = wp.get_device(args.device)
    os.makedirs(args.out, exist_ok=True)
    runs = []
    print(f"device {dev.name} ({dev.alias}); bound {BOUND:.2f} m/s, >= 99 % inside")
    print("| run | fastest [m/s] | at frame | NaN | inside | wall [s] | CG slots |")
    print("|---|---|---|---|---|---|---|")
    for k in range(args.runs):
        r = run_once(dev.alias)
        runs.append(r)
        print(f"| {k} | {r['vmax']:.2f} | {r['frame']} | {r['nan']} | {100 * r['inside']:.2f} % | {r['wall_s']:.1f} | "
              f"{r['cg_slots']} |", flush=True)
    res = dict(device=dev.name, alias=dev.alias, warp=wp.__version__, source=source_fingerprint(), bound=BOUND,
               runs=runs, all_bounded=bool(all(r["vmax"] < BOUND and r["nan"] == 0 and r["inside"] >= 0.99
                                               for r in runs)))
    with open(os.path.join(args.out, "default_scene_bounds.json"), "w") as fh:
        json.dump(res, fh, indent=1)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.5))
        for k, r in enumerate(runs):
            ax.plot(r["vmax_per_frame"], label=f"run {k}")
        ax.axhline(BOUND, color="k", ls="--", lw=0.8, label="test bound")
        ax.set_xlabel("frame (1/30 s)")
        ax.set_ylabel("fastest particle [m/s]")
        ax.set_title(f"dam_break.usda on {dev.name}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(os.path.join(args.out, "default_scene_bounds.png"), dpi=120)
    except ImportError:
        print("matplotlib not installed: no plot")
    print("all bounded:", res["all_bounded"])


if __name__ == "__main__":
    main()
