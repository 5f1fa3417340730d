# SPDX-License-Identifier: Apache-2.0
"""``newton-nonlocal demo``: the default scene (3D dam break against a fixed box) to USD + PNG under out/."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def _preview(path, q, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].scatter(q[:, 0], q[:, 2], s=1, c=q[:, 1], cmap="Blues")
    ax[0].set_xlabel("x [m]"), ax[0].set_ylabel("z [m]"), ax[0].set_aspect("equal"), ax[0].set_title("side")
    ax[1].scatter(q[:, 0], q[:, 1], s=1, c=q[:, 2], cmap="Blues")
    ax[1].set_xlabel("x [m]"), ax[1].set_ylabel("y [m]"), ax[1].set_aspect("equal"), ax[1].set_title("top")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def demo(argv=None) -> int:
    p = argparse.ArgumentParser(prog="newton-nonlocal demo", description=__doc__)
    p.add_argument("--device", default=None, help="warp device (default: cuda if present, else cpu)")
    p.add_argument("--spacing", type=float, default=0.04, help="particle spacing [m]")
    p.add_argument("--frames", type=int, default=60, help="frames of 1/30 s")
    p.add_argument("--out", default="out", help="output folder")
    a = p.parse_args(argv)

    import warp as wp

    wp.config.quiet = True
    import newton_nonlocal as nn
    from newton_nonlocal.scenes import dam_break_3d
    from newton_nonlocal.usd import ParticleUsdWriter

    device = a.device or ("cuda" if wp.get_cuda_device_count() else "cpu")
    builder, info = dam_break_3d(spacing=a.spacing)
    model = builder.finalize(device)
    solver = nn.SolverNonlocalSPH(model)
    s0, s1 = model.state(), model.state()
    os.makedirs(a.out, exist_ok=True)
    usd = ParticleUsdWriter(os.path.join(a.out, "dam_break.usda"), fps=30, radius=0.5 * a.spacing)
    usd.add_box("obstacle", (1.0, 0.3, 0.1), (0.06, 0.1, 0.1))
    usd.write(s0.particle_q.numpy())
    print(f"dam break 3D: {model.particle_count} particles, spacing {a.spacing} m, device {device}, "
          f"effects {', '.join(solver.active_effects)}", flush=True)
    t0 = time.perf_counter()
    log = []
    for f in range(a.frames):
        solver.step(s0, s1, None, None, 1.0 / 30.0)
        s0, s1 = s1, s0
        st = solver.stats()
        q = s0.particle_q.numpy()
        usd.write(q)
        log.append(st)
        print(f"  frame {f + 1:3d}/{a.frames}  t={((f + 1) / 30):.3f} s  substeps {st['substeps']:2d}  "
              f"CG iters {st['pressure_iterations']:4d}  density err {100 * st['mean_density_error']:.3f} %  "
              f"wall {time.perf_counter() - t0:.1f} s", flush=True)
        if st["nan_particles"]:
            print("  NaN detected: stopping", file=sys.stderr)
            break
    usd.close()
    png = os.path.join(a.out, "dam_break.png")
    _preview(png, s0.particle_q.numpy(), f"dam break, t = {len(log) / 30:.2f} s")
    with open(os.path.join(a.out, "dam_break_log.json"), "w") as fh:
        json.dump({"particles": model.particle_count, "spacing": a.spacing, "frames": log}, fh, indent=1)
    print(f"wrote {usd.path}, {png}")
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: newton-nonlocal demo [--device D] [--spacing m] [--frames N] [--out DIR]")
        return 0
    if argv[0] == "demo":
        return demo(argv[1:])
    print(f"unknown command {argv[0]!r}; try 'newton-nonlocal demo'", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
