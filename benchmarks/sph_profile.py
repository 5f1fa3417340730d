# SPDX-License-Identifier: Apache-2.0
"""Kernel-by-kernel GPU profile of one SolverNonlocalSPH frame (the 3D dam break of ``gpu_scaling.py``).

After ``--warmup`` frames (kernel compilation, the first substep choice), one frame of 1/60 s is stepped with
eager launches under Warp's activity timer (``wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)``: CUDA events around
every kernel), and the kernel times are summed by kernel name. Printed: each kernel's share of the frame's kernel
time, its launches and ms per substep; written: ``sph_profile.json`` / ``.csv`` and a bar chart
``sph_profile.png`` under ``--out``. The eager frame's wall time and, on CUDA, the frame time of the same step
captured as a CUDA graph are reported next to the kernel sum (the difference is launch overhead and host work).

    python3 benchmarks/sph_profile.py --size 1e6 --out out/benchmarks

Absolute times hold only for the card named in the JSON; on the CPU the timer sees no kernels (CUDA only).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import time
from collections import defaultdict

import warp as wp

import newton
import newton_nonlocal as nn

from _common import source_fingerprint  # noqa: E402
from gpu_scaling import build  # noqa: E402


def _short(name: str) -> str:
    # Warp names kernel activities "forward kernel <key>"; keep the kernel's own name
    name = name.split(" kernel ")[-1]
    return name.split("_")[0] if name.startswith("wp_") else name


def profile(n_target: int, warmup: int, device) -> dict:
    dev = wp.get_device(device)
    b, dx = build(n_target, device)
    model = b.finalize(device)
    nn.free_unused_model_buffers(model)
    solver = nn.SolverNonlocalSPH(model)
    s0, s1 = model.state(), model.state()
    dt = 1.0 / 60.0
    t0 = time.perf_counter()
    for k in range(warmup):
        solver.step(s0, s1, None, None, dt)
        s0, s1 = s1, s0
        print(f"  warm-up frame {k + 1}/{warmup}: {solver.stats()['substeps']} substeps", flush=True)
    wp.synchronize()
    warm_s = time.perf_counter() - t0

    graph_ms = float("nan")
    if dev.is_cuda:  # the same frame as one graph, for the launch-overhead comparison (state not advanced twice)
        sa, sb = model.state(), model.state()
        wp.copy(sa.particle_q, s0.particle_q)
        wp.copy(sa.particle_qd, s0.particle_qd)
        with wp.ScopedCapture(device=dev) as cap:
            solver.step(sa, sb, None, None, dt)
        wp.capture_launch(cap.graph)  # warm
        wp.copy(sa.particle_q, s0.particle_q)
        wp.copy(sa.particle_qd, s0.particle_qd)
        wp.synchronize()
        t = time.perf_counter()
        wp.capture_launch(cap.graph)
        wp.synchronize()
        graph_ms = 1e3 * (time.perf_counter() - t)
        graph_substeps = solver.stats()["substeps"]
        del cap, sa, sb

    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    t = time.perf_counter()
    solver.step(s0, s1, None, None, dt)
    wp.synchronize()
    eager_ms = 1e3 * (time.perf_counter() - t)
    results = wp.timing_end()
    st = solver.stats()
    subs = max(st["substeps"], 1)
    by = defaultdict(lambda: [0.0, 0])
    for r in results:
        e = by[_short(r.name)]
        e[0] += r.elapsed
        e[1] += 1
    total = sum(v[0] for v in by.values())
    rows = [{"kernel": k, "ms_frame": v[0], "launches": v[1], "ms_per_substep": v[0] / subs,
             "share_percent": 100.0 * v[0] / total if total > 0 else float("nan")}
            for k, v in sorted(by.items(), key=lambda kv: -kv[1][0])]
    return {
        "particles": model.particle_count,
        "spacing_m": dx,
        "warmup_frames": warmup,
        "warmup_s": warm_s,
        "substeps": st["substeps"],
        "cg_iterations_per_substep": st["pressure_iterations"] / subs,
        "neighbors_mean": st["neighbors_mean"],
        "mean_density_error": st["mean_density_error"],
        "nan": st["nan_particles"],
        "kernel_ms_frame": total,
        "eager_ms_frame": eager_ms,
        "graph_ms_frame": graph_ms,
        "graph_substeps": graph_substeps if dev.is_cuda else 0,
        "kernels": rows,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=float, default=1e6)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default=os.environ.get("OUT", "out/benchmarks"))
    ap.add_argument("--name", default="sph_profile")
    a = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    device = a.device or ("cuda:0" if wp.get_cuda_device_count() else "cpu")
    os.makedirs(a.out, exist_ok=True)
    r = profile(int(a.size), a.warmup, device)
    dev = wp.get_device(device)
    subs = max(r["substeps"], 1)
    print(f"{r['particles']:,d} particles, {r['substeps']} substeps, {r['cg_iterations_per_substep']:.1f} CG it/substep, "
          f"{r['neighbors_mean']:.1f} neighbours, density err {100 * r['mean_density_error']:.3f} %")
    print(f"kernel time {r['kernel_ms_frame']:.1f} ms/frame ({r['kernel_ms_frame'] / subs:.2f} ms/substep); eager wall "
          f"{r['eager_ms_frame']:.1f} ms; graph {r['graph_ms_frame']:.1f} ms ({r['graph_substeps']} substeps)")
    print(f"{'kernel':<34} {'ms/frame':>9} {'launches':>9} {'ms/substep':>11} {'share':>7}")
    for k in r["kernels"]:
        print(f"{k['kernel']:<34} {k['ms_frame']:9.2f} {k['launches']:9d} {k['ms_per_substep']:11.3f} "
              f"{k['share_percent']:6.1f}%")
    meta = {"device": dev.name, "warp": wp.__version__, "newton": newton.__version__, "platform": platform.platform(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S"), "source": source_fingerprint()}
    with open(os.path.join(a.out, f"{a.name}.json"), "w") as fh:
        json.dump({"meta": meta, "run": r}, fh, indent=1)
    with open(os.path.join(a.out, f"{a.name}.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(r["kernels"][0].keys()) if r["kernels"] else ["kernel"])
        w.writeheader()
        w.writerows(r["kernels"])
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        ks = r["kernels"][:14]
        fig, ax = plt.subplots(figsize=(8, 0.35 * len(ks) + 1.2))
        ax.barh([k["kernel"] for k in ks][::-1], [k["ms_per_substep"] for k in ks][::-1])
        ax.set_xlabel("ms per substep (sum over launches)")
        ax.set_title(f"SPH {r['particles']:,d} particles, {meta['device']}")
        fig.tight_layout()
        fig.savefig(os.path.join(a.out, f"{a.name}.png"), dpi=120)
    except ImportError:
        pass
    print(json.dumps(meta))


if __name__ == "__main__":
    main()
