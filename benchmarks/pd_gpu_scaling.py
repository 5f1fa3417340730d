# SPDX-License-Identifier: Apache-2.0
"""GPU scaling of SolverProjectivePeridynamics: an elastic block dropped on the ground, 10 k to 1 M particles.

For each size: ms per step (dt = 1/60 s, ``--iterations`` local/global iterations, Jacobi + Chebyshev, captured in
one CUDA graph), device memory per particle (drop of free device memory while model, two states and solver are
created) and the solver's own count, and the achieved bandwidth of one Jacobi sweep (bytes that must move at
least once per sweep - bonds, the particle arrays it reads and writes - divided by its time).

    python3 benchmarks/pd_gpu_scaling.py --sizes 1e4 1e5 1e6 --out out/benchmarks

Writes pd_gpu_scaling.json / .csv / .png under ``--out``. Absolute times hold only for the card in the JSON.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import warp as wp

import newton
import newton_nonlocal as nn

from _common import live_bytes, machine_info, print_table, write_csv, write_json  # noqa: E402


def build(n_target: int):
    side = max(int(round(n_target ** (1.0 / 3.0))), 2)
    dx = 0.01
    mat = nn.ElasticMaterial(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0, damping=1e-3)
    b = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81))
    nn.add_elastic_box(b, lower=(0.0, 0.0, 0.05), upper=(side * dx, side * dx, 0.05 + side * dx), spacing=dx,
                       material=mat)
    b.add_ground_plane()
    return b


def _sweep_bytes(solver) -> float:
    n = solver.particle_count
    # bonds: j (4) + xi (12); per particle: y, y_prev, x_n, y*, out (5 x 12), F, G (72), coef (16), contact (16),
    # vol, damp, mass, inv_mass, active (20)
    return solver.bond_count * 16.0 + n * (60 + 72 + 16 + 16 + 20)


def run_size(n_target: int, frames: int, iterations: int, device) -> dict:
    dev = wp.get_device(device)
    free0 = dev.free_memory if dev.is_cuda else 0
    t0 = time.perf_counter()
    with wp.ScopedMemoryTracker("build", print=False) as tracker:
        model = build(n_target).finalize(device)
        nn.free_unused_model_buffers(model)  # Newton's particle BVH and hash grid (no solver here reads them)
        solver = nn.SolverProjectivePeridynamics(model,
                                                 nn.SolverProjectivePeridynamics.Config(iterations=iterations))
        s0, s1 = model.state(), model.state()
        wp.synchronize()
        allocated = live_bytes(tracker, str(dev))
    build_s = time.perf_counter() - t0
    free1 = dev.free_memory if dev.is_cuda else 0
    dt = 1.0 / 60.0
    for _ in range(2):
        solver.step(s0, s1, None, None, dt)
        s0, s1 = s1, s0
    graph = None
    if dev.is_cuda:
        with wp.ScopedCapture(device=dev) as cap:
            solver.step(s0, s1, None, None, dt)
            solver.step(s1, s0, None, None, dt)
        graph = cap.graph
    wp.synchronize()
    per_step = []
    for _ in range(max(frames // 2, 1)):
        t = time.perf_counter()
        if graph is not None:
            wp.capture_launch(graph)
        else:
            solver.step(s0, s1, None, None, dt)
            solver.step(s1, s0, None, None, dt)
        wp.synchronize()
        per_step.append((time.perf_counter() - t) / 2.0)
    st = solver.stats()
    e = solver.pipeline.get("elasticity")
    args = dict(dim=solver._n, device=dev,
                inputs=[e.y_buf, e.scal, solver._x_n, solver._y_star, solver._bond_start, solver._bond_j,
                        solver._bond_xi, solver._vol, solver._coef, solver._damp, e.F, e.G, e.c_target, e.c_weight,
                        e.c_normal, e.c_tw, e.c_force,
                        model.particle_mass, model.particle_inv_mass, solver._active, solver._timer, solver._fp,
                        solver._plastic, solver._gamma, solver._stats])
    from newton_nonlocal.solvers.peridynamics import kernels as K

    for _ in range(3):
        wp.launch(K.jacobi_step, **args)
    wp.synchronize()
    reps = 20
    t = time.perf_counter()
    for _ in range(reps):
        wp.launch(K.jacobi_step, **args)
    wp.synchronize()
    sweep_s = (time.perf_counter() - t) / reps
    mem = solver.memory_bytes()
    n = solver.particle_count
    return {
        "particles": n,
        "bonds_per_particle": solver.bond_count / n,
        "iterations": iterations,
        "build_s": build_s,
        "ms_per_step_median": 1e3 * float(np.median(per_step)),
        "jacobi_sweep_ms": 1e3 * sweep_s,
        "jacobi_sweep_GBps": _sweep_bytes(solver) / sweep_s / 1e9,
        "device_bytes_per_particle": (free0 - free1) / n if dev.is_cuda else float("nan"),
        "allocated_bytes_per_particle": allocated / n,
        "solver_bytes_per_particle": mem["per_particle"],
        "nan": st["nan"],
        "graph_captured": graph is not None,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default=os.environ.get("OUT", "out/benchmarks"))
    a = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    device = a.device or ("cuda:0" if wp.get_cuda_device_count() else "cpu")
    os.makedirs(a.out, exist_ok=True)
    rows = []
    for n in a.sizes:
        r = run_size(int(n), a.frames, a.iterations, device)
        rows.append(r)
        print(f"{r['particles']:>9d} particles: {r['ms_per_step_median']:.3f} ms/step", flush=True)
    cols = [("particles", "particles", "d"), ("bonds_per_particle", "bonds/p", ".1f"),
            ("ms_per_step_median", "ms/step", ".3f"), ("jacobi_sweep_ms", "sweep ms", ".3f"),
            ("jacobi_sweep_GBps", "sweep GB/s", ".0f"), ("device_bytes_per_particle", "dev B/p", ".0f"),
            ("allocated_bytes_per_particle", "alloc B/p", ".0f"),
            ("solver_bytes_per_particle", "solver B/p", ".0f")]
    print_table(rows, cols)
    info = machine_info()
    info["device"] = str(wp.get_device(device).name)
    out = Path(a.out)
    write_json(out / "pd_gpu_scaling.json", {"machine": info, "rows": rows})
    write_csv(out / "pd_gpu_scaling.csv", rows, list(rows[0].keys()))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.loglog([r["particles"] for r in rows], [r["ms_per_step_median"] for r in rows], "o-")
        ax.set_xlabel("particles")
        ax.set_ylabel(f"ms per step ({a.iterations} iterations)")
        ax.set_title(f"SolverProjectivePeridynamics on {info['device']}")
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(os.path.join(a.out, "pd_gpu_scaling.png"), dpi=120)
    except ImportError:
        pass


if __name__ == "__main__":
    main()
