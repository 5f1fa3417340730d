# SPDX-License-Identifier: Apache-2.0
"""Replicated robot-in-sand worlds (issue 6's learning workload): ``examples/scenes/robot_in_sand.usda`` (Newton's
ant on a Drucker-Prager sand bed, 6,400 grains at the authored 4 cm) copied into N Newton worlds with
``SceneRunner(scene, worlds=N)`` and stepped through the player (the particle frame captured as one CUDA graph
on a GPU; Featherstone for the robots, 4 rigid substeps per frame, 240 frames per second).

For each N: wall time per frame after warm-up (the frames of the landing, ~0.1-0.2 s, are inside the timed
window), grain-steps per second, GPU memory in use (Warp's memory pool, high-water mark) per particle, and whether
the worlds stay identical (largest distance of any world's grains and links from world 0's; every world starts
the same, and one CG per world keeps them from seeing each other).

    python3 benchmarks/robot_in_sand_worlds.py --device cuda:0 [--worlds 1 16 64] [--frames 48] [--warmup 24]
    python3 benchmarks/robot_in_sand_worlds.py --device cuda:0 --worlds 16 64 --all-shapes  # the old shape loop
    python3 benchmarks/robot_in_sand_worlds.py --from-json docs/data/robot_in_sand_worlds_h100_20261225.json

Writes ``robot_in_sand_worlds.json`` (after each N), ``.csv`` and ``.png`` under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings
from pathlib import Path

import numpy as np
import warp as wp

from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json

SCENE = REPO_ROOT / "examples" / "scenes" / "robot_in_sand.usda"
COLS = [("worlds", "worlds", "d"), ("particles", "grains", "d"), ("ms_per_frame", "ms / frame", ".2f"),
        ("grain_steps_per_s", "grain-steps / s", ".3g"), ("pool_bytes_per_particle", "pool B / grain", ".0f"),
        ("max_world_dev_m", "max dev from world 0 [m]", ".2g"), ("torso_z_m", "torso z [m]", ".3f"),
        ("nan", "NaN", "d")]


def run(worlds: int, frames: int, warmup: int, device: str, spacing_scale: float) -> dict:
    from newton_nonlocal.usd import SceneRunner, import_usd

    dev = wp.get_device(device)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plasticity substeps advice
        runner = SceneRunner(import_usd(SCENE, spacing_scale=spacing_scale), dev, worlds=worlds)
    for _ in range(warmup):
        runner.step()
    wp.synchronize_device(dev)
    t0 = time.perf_counter()
    for _ in range(frames):
        runner.step()  # reads the solvers' stats (one small device read per frame, as the player does)
    wp.synchronize_device(dev)
    wall = time.perf_counter() - t0
    n = runner.model.particle_count // worlds
    nb = runner.model.body_count // worlds
    q = runner.state.particle_q.numpy().reshape(worlds, n, 3)
    b = runner.state.body_q.numpy().reshape(worlds, nb, 7)
    dev_q = float(np.abs(q - q[:1]).max()) if worlds > 1 else 0.0
    dev_b = float(np.abs(b[:, :, :3] - b[:1, :, :3]).max()) if worlds > 1 else 0.0
    pool = int(wp.get_mempool_used_mem_high(dev)) if dev.is_cuda and wp.is_mempool_enabled(dev) else 0
    return {"worlds": worlds, "particles": runner.model.particle_count, "bodies": runner.model.body_count,
            "frames": frames, "warmup": warmup, "wall_s": wall, "ms_per_frame": 1e3 * wall / frames,
            "grain_steps_per_s": runner.model.particle_count * frames / wall,
            "pool_bytes_high": pool, "pool_bytes_per_particle": pool / max(runner.model.particle_count, 1),
            "max_world_dev_m": max(dev_q, dev_b), "torso_z_m": float(b[0, 0, 2]), "nan": runner.nan_particles(),
            "graph": runner._graph is not None}


def visit_all_shapes():
    """Diagnostic (``--all-shapes``): every particle visits every world's shapes, as before the per-world shape
    slots of ``core.boundary`` (same kernels; the slots' world grouping switched off)."""
    import newton_nonlocal.core.boundary as B
    import newton_nonlocal.solvers.peridynamics.solver_projective_peridynamics as P

    orig = B.build_shape_set

    def every_shape(model, *, solver_name):
        ss, ids = orig(model, solver_name=solver_name)
        ss.grouped = 0
        return ss, ids

    P.build_shape_set = every_shape


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = [r["worlds"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    ax[0].plot(w, [r["ms_per_frame"] for r in rows], "o-")
    ax[0].set_xscale("log"), ax[0].set_xlabel("worlds"), ax[0].set_ylabel("ms per frame (1/240 s)")
    ax[1].plot(w, [r["grain_steps_per_s"] for r in rows], "o-")
    ax[1].set_xscale("log"), ax[1].set_yscale("log"), ax[1].set_xlabel("worlds"), ax[1].set_ylabel("grain-steps / s")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--worlds", type=int, nargs="+", default=[1, 16, 64])
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--warmup", type=int, default=24, help="frames before the timed window (the graph capture)")
    ap.add_argument("--spacing-scale", type=float, default=1.0)
    ap.add_argument("--out", default=os.environ.get("OUT", "out/benchmarks"))
    ap.add_argument("--from-json", default=None, help="print the table and plot of an earlier run")
    ap.add_argument("--all-shapes", action="store_true", help="diagnostic: the old loop over every world's shapes")
    a = ap.parse_args()
    if a.all_shapes:
        visit_all_shapes()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.from_json:
        res = json.loads(Path(a.from_json).read_text())
    else:
        res = {"machine": machine_info(), "scene": str(SCENE.relative_to(REPO_ROOT)), "all_shapes": a.all_shapes,
               "rows": []}
        device = a.device or str(wp.get_device())
        res["machine"]["device"] = wp.get_device(device).name
        for w in a.worlds:
            print(f"[robot_in_sand_worlds] {w} worlds on {device} ...", flush=True)
            res["rows"].append(run(w, a.frames, a.warmup, device, a.spacing_scale))
            write_json(out / "robot_in_sand_worlds.json", res)
    rows = res["rows"]
    print_table(rows, COLS)
    write_csv(out / "robot_in_sand_worlds.csv", rows, [c[0] for c in COLS])
    plot(rows, out / "robot_in_sand_worlds.png", f"robot in sand, replicated worlds ({res['machine']['device']})")


if __name__ == "__main__":
    main()
