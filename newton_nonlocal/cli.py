# SPDX-License-Identifier: Apache-2.0
"""The ``newton-nonlocal`` command line (also ``python3 -m newton_nonlocal``).

- ``run SCENE.usda -o OUT.usda [--frames N] [--fps F] [--device D] ...``: import a USD scene, simulate it with the
  solvers it needs, write time-sampled USD next to it (sublayering the scene), with a progress bar, a JSON log and
  optionally a PNG preview.
- ``info SCENE.usda``: what the scene holds (bodies, materials, particles, rigid bodies) and which solvers and
  effects will run.
- ``demo``: ``run`` on the bundled default scene (``examples/scenes/dam_break.usda``) into ``out/``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

DEFAULT_SCENE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples", "scenes",
                             "dam_break.usda")


def _body_points(model, body_q, n: int = 200):
    """Surface samples [m] (K, 3) of the dynamic bodies' spheres, capsules and boxes at poses ``body_q`` (the
    preview's outline of rigid bodies and robots; other shape types are left out)."""
    import numpy as np
    from newton import GeoType

    from .core.kernels import quat_to_matrix_np

    rng = np.random.default_rng(0)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    out = []
    sb, st, sx, ss = (model.shape_body.numpy(), model.shape_type.numpy(), model.shape_transform.numpy(),
                      model.shape_scale.numpy())
    for s in range(model.shape_count):
        b = int(sb[s])
        if b < 0:
            continue
        r, h = float(ss[s][0]), float(ss[s][1])
        if st[s] == GeoType.SPHERE:
            p = r * u
        elif st[s] == GeoType.CAPSULE:
            th, z = 2.0 * np.pi * rng.random(n), h * (2.0 * rng.random(n) - 1.0)
            p = np.concatenate([r * u + np.outer(np.sign(u[:, 2]) * h, (0.0, 0.0, 1.0)),  # caps, then the side
                                np.stack([r * np.cos(th), r * np.sin(th), z], axis=1)])
        elif st[s] == GeoType.BOX:
            p = u / np.abs(u).max(axis=1, keepdims=True) * ss[s][:3]
        else:
            continue
        p = p @ quat_to_matrix_np(sx[s][3:]).T + sx[s][:3]
        out.append(p @ quat_to_matrix_np(body_q[b][3:]).T + body_q[b][:3])
    return np.concatenate(out) if out else np.zeros((0, 3))


def _preview(path, q, title, bodies=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    if bodies is not None and len(bodies):
        ax[0].scatter(bodies[:, 0], bodies[:, 2], s=1, c="0.45")
        ax[1].scatter(bodies[:, 0], bodies[:, 1], s=1, c="0.45")
    ax[0].scatter(q[:, 0], q[:, 2], s=1, c=q[:, 1], cmap="Blues")
    ax[0].set_xlabel("x [m]"), ax[0].set_ylabel("z [m]"), ax[0].set_aspect("equal"), ax[0].set_title("side")
    ax[1].scatter(q[:, 0], q[:, 1], s=1, c=q[:, 2], cmap="Blues")
    ax[1].set_xlabel("x [m]"), ax[1].set_ylabel("y [m]"), ax[1].set_aspect("equal"), ax[1].set_title("top")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _add_scene_args(p):
    p.add_argument("scene", help="USD scene (.usd/.usda/.usdc/.usdz) authored with the newton-nonlocal schema")
    p.add_argument("--particle-budget", type=int, default=None, help="override nonlocal:particleBudget")
    p.add_argument("--spacing-scale", type=float, default=1.0,
                   help="multiply every authored nonlocal:spacing (e.g. 2 for a quick coarse run)")


def _import(a):
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from .usd import import_usd

    return import_usd(a.scene, particle_budget=a.particle_budget, spacing_scale=a.spacing_scale)


def _describe(scene, runner=None) -> list[str]:
    lines = [f"scene {scene.source or '<in-memory>'}: {scene.particle_count} particles, "
             f"{scene.builder.body_count} rigid bodies, {scene.builder.shape_count} shapes; fps {scene.settings['fps']}, "
             f"frames {scene.settings['frames']}"]
    for b in scene.bodies:
        lines.append(f"  body {b.path} ({b.prim_type}, {b.sampling}): {len(b.particles)} particles at "
                     f"{b.spacing:.4g} m, material {b.material_path} ({b.model}) -> {b.solver}")
    lines.append(f"  solvers: {', '.join(scene.solvers)}"
                 + (f" (rigid: {scene.settings['rigidSolver']})" if "rigid" in scene.solvers else ""))
    if runner is not None:
        for name, eff in runner.effects.items():
            lines.append(f"  effects of {name}: {', '.join(eff)}")
    return lines


def info(argv=None) -> int:
    p = argparse.ArgumentParser(prog="newton-nonlocal info", description="List what a USD scene holds and which "
                                "solvers and effects will run.")
    _add_scene_args(p)
    p.add_argument("--device", default="cpu", help="device used to build the solvers (default cpu)")
    a = p.parse_args(argv)
    from .usd import SceneRunner, UsdSceneError

    try:
        scene = _import(a)
        runner = SceneRunner(scene, a.device)
    except UsdSceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("\n".join(_describe(scene, runner)))
    return 0


def run(argv=None, *, prog="newton-nonlocal run") -> int:
    p = argparse.ArgumentParser(prog=prog, description="Simulate a USD scene and write time-sampled USD.")
    _add_scene_args(p)
    p.add_argument("-o", "--output", required=True, help="output .usda/.usdc (sublayers the scene)")
    p.add_argument("--frames", type=int, default=None, help="frames to simulate (default: nonlocal:frames)")
    p.add_argument("--fps", type=float, default=None, help="frames per second (default: nonlocal:fps)")
    p.add_argument("--device", default=None, help="warp device (default: cuda if present, else cpu)")
    p.add_argument("--save-every", type=int, default=None,
                   help="save the output every N frames (default: adaptive, saving at most 10%% of the run time)")
    p.add_argument("--no-surface", action="store_true", help="do not export fluid surface meshes")
    p.add_argument("--preview", default=None, help="write a PNG preview of the last frame here")
    p.add_argument("--log", default=None, help="JSON log of per-frame solver stats (default: OUTPUT with .json)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)

    import warp as wp
    from tqdm import tqdm

    from .usd import SceneExporter, SceneRunner, UsdSceneError

    try:
        scene = _import(a)
    except UsdSceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if a.fps is not None:
        if not (a.fps > 0):
            print(f"error: --fps must be > 0, got {a.fps}", file=sys.stderr)
            return 2
        scene.settings["fps"] = float(a.fps)
    frames = int(scene.settings["frames"] if a.frames is None else a.frames)
    if frames < 0:
        print(f"error: --frames must be >= 0, got {frames}", file=sys.stderr)
        return 2
    device = a.device or ("cuda" if wp.get_cuda_device_count() else "cpu")
    runner = SceneRunner(scene, device)
    for line in _describe(scene, runner):
        print(line, flush=True)
    exporter = SceneExporter(scene, runner, a.output, save_every=a.save_every,
                             surface=False if a.no_surface else None)
    exporter.write_frame()
    log = []
    t0 = time.perf_counter()
    bar = tqdm(total=frames, unit="frame", disable=a.quiet, file=sys.stdout, dynamic_ncols=True)
    status = 0
    try:
        for _ in range(frames):
            stats = runner.step()
            exporter.write_frame()
            log.append({"frame": runner.frame, "time": runner.time, **stats})
            post = {}
            if "sph" in stats:
                post["dens_err"] = f"{100 * stats['sph']['mean_density_error']:.2f}%"
                post["cg"] = stats["sph"]["pressure_iterations"]
            if "pd" in stats:
                post["pd_sub"] = stats["pd"].get("substeps", 0)
            bar.set_postfix(post, refresh=False)
            bar.update(1)
            bad = runner.nan_particles()
            if bad:
                bar.close()
                print(f"error: {bad} particles became NaN at frame {runner.frame}; stopping (frames so far are saved)",
                      file=sys.stderr)
                status = 3
                break
    finally:
        bar.close()
        exporter.close()
    wall = time.perf_counter() - t0
    log_path = a.log or os.path.splitext(a.output)[0] + ".json"
    with open(log_path, "w") as fh:
        json.dump({"scene": scene.source, "device": str(runner.device), "particles": scene.particle_count,
                   "solvers": list(scene.solvers), "effects": {k: list(v) for k, v in runner.effects.items()},
                   "frames": log, "wall_s": wall}, fh, indent=1, default=float)
    if a.preview:
        q = runner.state.particle_q.numpy()
        bodies = _body_points(runner.model, runner.state.body_q.numpy()) if runner.model.body_count else None
        _preview(a.preview, q, f"{os.path.basename(a.scene)}, t = {runner.time:.2f} s", bodies)
    print(f"wrote {exporter.path} ({exporter.frames_written} time samples, {exporter.saves} saves), {log_path}"
          + (f", {a.preview}" if a.preview else "") + f"; {runner.frame} frames in {wall:.1f} s", flush=True)
    return status


def demo(argv=None) -> int:
    """``run`` on the bundled dam break into out/ (with a PNG preview)."""
    argv = list(argv or [])
    out = "out"
    if "--out" in argv:
        k = argv.index("--out")
        out = argv[k + 1]
        del argv[k:k + 2]
    os.makedirs(out, exist_ok=True)
    return run([DEFAULT_SCENE, "-o", os.path.join(out, "dam_break.usda"), "--preview",
                os.path.join(out, "dam_break.png"), *argv], prog="newton-nonlocal demo")


USAGE = """usage: newton-nonlocal COMMAND ...

commands:
  run SCENE.usda -o OUT.usda [--frames N] [--fps F] [--device D]   simulate a USD scene, write time-sampled USD
  info SCENE.usda                                                  list bodies, solvers and effects of a scene
  demo [--out DIR] [run options]                                   run the bundled dam break into out/
"""


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0
    cmd = {"run": run, "info": info, "demo": demo}.get(argv[0])
    if cmd is None:
        print(f"unknown command {argv[0]!r}\n{USAGE}", file=sys.stderr)
        return 2
    return cmd(argv[1:])


if __name__ == "__main__":
    sys.exit(main())
