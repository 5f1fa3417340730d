# SPDX-License-Identifier: Apache-2.0
"""GPU scaling of SolverNonlocalSPH: 3D dam break from 10 k to 1 M particles on one device.

For each size: ms per frame step (dt = 1/60 s, CFL substeps inside, captured in one CUDA graph),
substeps and CG iterations per substep, mean density error, device memory per particle (measured as
the drop of free device memory while the model, two states and the solver are created), and the
achieved bandwidth of one pressure matvec (bytes that must be read at least once per matvec divided by
its time; see ``_matvec_bytes``).

    python3 benchmarks/gpu_scaling.py --sizes 1e4 1e5 1e6 --out out/benchmarks

Writes gpu_scaling.json / .csv / .png under ``--out``. Absolute times hold only for the card named in
the JSON.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import time

import numpy as np
import warp as wp

import newton
import newton_nonlocal as nn

from _common import live_bytes  # noqa: E402


def build(n_target: int, device):
    # fluid block of aspect 1 : 1 : 2 against the -x wall of a 4 x 1 x 2.5 (block units) tank
    a = 0.5  # block width [m]
    dx = (a * a * 2 * a / n_target) ** (1.0 / 3.0)
    b = newton.ModelBuilder()
    nn.add_fluid_box(b, lower=(0.0, 0.0, 0.0), upper=(a, a, 2 * a), spacing=dx, material=nn.WATER)
    b.add_ground_plane()
    t = 0.05
    for c, h in [((-t, 0.5 * a, a), (t, a, 2 * a)), ((4 * a + t, 0.5 * a, a), (t, a, 2 * a)),
                 ((2 * a, -t, a), (2 * a, t, 2 * a)), ((2 * a, a + t, a), (2 * a, t, 2 * a))]:
        b.add_shape_box(-1, xform=wp.transform(c, wp.quat_identity()), hx=h[0], hy=h[1], hz=h[2])
    return b, dx


def _matvec_bytes(solver) -> float:
    """Lower bound of bytes a matvec must read/write: neighbour ids and counts, positions, b_inv, a_air and
    s of every particle once, y and z once (caches absorb the repeated neighbour reads)."""
    n = solver.model.particle_count
    nl = solver.neighbors
    nbr_used = float(np.sum(nl.n.numpy())) * 4.0
    return nbr_used + n * (4 + 12 + 4 + 4 + 4 + 4 + 4)


def run_size(n_target: int, frames: int, device) -> dict:
    dev = wp.get_device(device)
    free0 = dev.free_memory if dev.is_cuda else 0
    t0 = time.perf_counter()
    with wp.ScopedMemoryTracker("build", print=False) as tracker:
        b, dx = build(n_target, device)
        model = b.finalize(device)
        nn.free_unused_model_buffers(model)  # Newton's particle BVH and hash grid (no solver here reads them)
        solver = nn.SolverNonlocalSPH(model)
        s0, s1 = model.state(), model.state()
        wp.synchronize()
        allocated = live_bytes(tracker, str(dev))
    build_s = time.perf_counter() - t0
    free1 = dev.free_memory if dev.is_cuda else 0
    n = model.particle_count
    dt = 1.0 / 60.0
    # warm-up (compiles kernels, settles the first substep choice)
    for _ in range(2):
        solver.step(s0, s1, None, None, dt)
        s0, s1 = s1, s0
    solver.stats()
    graph = None
    graph_error = None
    if dev.is_cuda:
        try:  # a failed instantiation only shows at the first launch
            with wp.ScopedCapture(device=dev) as cap:
                solver.step(s0, s1, None, None, dt)
                solver.step(s1, s0, None, None, dt)
            graph = cap.graph
            wp.capture_launch(graph)
        except RuntimeError as e:
            graph, graph_error = None, str(e)
            print(f"  CUDA graph failed ({graph_error[:80]}...); stepping without a graph", flush=True)
    wp.synchronize()
    per_frame, subs, iters, derr = [], [], [], []
    for f in range(frames // 2):
        t = time.perf_counter()
        if graph is not None:
            wp.capture_launch(graph)
        else:
            solver.step(s0, s1, None, None, dt)
            solver.step(s1, s0, None, None, dt)
        wp.synchronize()
        per_frame.append((time.perf_counter() - t) / 2.0)
        st = solver.stats()  # stats of the second step of the pair
        subs.append(st["substeps"])
        iters.append(st["pressure_iterations"] / max(st["substeps"], 1))
        derr.append(st["mean_density_error"])
        if st["nan_particles"]:
            break
    # pressure matvec bandwidth
    pe = solver.pipeline.get("pressure")
    x = wp.clone(pe.s)
    z = wp.zeros_like(pe.s)
    for _ in range(3):
        pe._matvec(x, z, z, 1.0, 0.0)
    wp.synchronize()
    reps = 50
    t = time.perf_counter()
    for _ in range(reps):
        pe._matvec(x, z, z, 1.0, 0.0)
    wp.synchronize()
    mv_s = (time.perf_counter() - t) / reps
    mem = solver.memory_bytes()
    return {
        "particles": n,
        "cuda_graph": graph is not None,
        "graph_error": graph_error,
        "spacing_m": dx,
        "build_s": build_s,
        "ms_per_frame_median": 1e3 * float(np.median(per_frame)),
        "ms_per_frame_mean": 1e3 * float(np.mean(per_frame)),
        "substeps_per_frame": float(np.mean(subs)),
        "ms_per_substep": 1e3 * float(np.median(per_frame)) / max(float(np.mean(subs)), 1.0),
        "cg_iterations_per_substep": float(np.mean(iters)),
        "mean_density_error": float(np.mean(derr)),
        "matvec_ms": 1e3 * mv_s,
        "matvec_GBps": _matvec_bytes(solver) / mv_s / 1e9,
        "device_bytes_per_particle": (free0 - free1) / n if dev.is_cuda else float("nan"),
        "allocated_bytes_per_particle": allocated / n,
        "solver_bytes_per_particle": mem["per_particle"],
        "frames_timed": len(per_frame) * 2,
        "nan": int(solver.stats()["nan_particles"]),
        "graph_captured": graph is not None,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default=os.environ.get("OUT", "out/benchmarks"))
    a = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    device = a.device or ("cuda:0" if wp.get_cuda_device_count() else "cpu")
    os.makedirs(a.out, exist_ok=True)
    rows = []
    for s in a.sizes:
        r = run_size(int(s), a.frames, device)
        rows.append(r)
        print(f"{r['particles']:>9,d} particles  {r['ms_per_frame_median']:8.2f} ms/frame  "
              f"{r['substeps_per_frame']:4.1f} substeps  {r['ms_per_substep']:7.2f} ms/substep  "
              f"{r['cg_iterations_per_substep']:5.1f} CG it/substep  density err {100 * r['mean_density_error']:.3f} %  "
              f"matvec {r['matvec_ms']:.3f} ms = {r['matvec_GBps']:.0f} GB/s  "
              f"{r['device_bytes_per_particle']:.0f} B/particle (device)  {r['allocated_bytes_per_particle']:.0f} B "
              f"(allocated)  {r['solver_bytes_per_particle']:.0f} B (solver)",
              flush=True)
    dev = wp.get_device(device)
    meta = {"device": dev.name, "device_alias": dev.alias, "total_memory": getattr(dev, "total_memory", 0),
            "warp": wp.__version__, "newton": newton.__version__, "platform": platform.platform(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    if rows and rows[-1]["device_bytes_per_particle"] == rows[-1]["device_bytes_per_particle"]:
        bpp = rows[-1]["device_bytes_per_particle"]
        meta["largest_scene_80GB_estimate"] = int(80e9 / bpp)
    with open(os.path.join(a.out, "gpu_scaling.json"), "w") as fh:
        json.dump({"meta": meta, "rows": rows}, fh, indent=1)
    with open(os.path.join(a.out, "gpu_scaling.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        n = [r["particles"] for r in rows]
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        ax[0].loglog(n, [r["ms_per_frame_median"] for r in rows], "o-", label="ms per frame (1/60 s)")
        ax[0].loglog(n, [r["ms_per_substep"] for r in rows], "s--", label="ms per substep")
        ax[0].axhline(33.0, color="gray", lw=0.8, ls=":", label="33 ms")
        ax[0].set_xlabel("particles"), ax[0].set_ylabel("ms"), ax[0].legend(), ax[0].set_title(meta["device"])
        ax[1].semilogx(n, [r["matvec_GBps"] for r in rows], "o-")
        ax[1].set_xlabel("particles"), ax[1].set_ylabel("matvec GB/s (lower bound of bytes)")
        fig.tight_layout()
        fig.savefig(os.path.join(a.out, "gpu_scaling.png"), dpi=120)
    except ImportError:
        pass
    print(json.dumps(meta))


if __name__ == "__main__":
    main()
