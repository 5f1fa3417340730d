# SPDX-License-Identifier: Apache-2.0
"""Where the bytes per particle go: Newton's model, the released search structures, two states, our solver.

Builds the scaling scenes (SPH: the 3D dam break of ``gpu_scaling.py``; PD: the elastic block of
``pd_gpu_scaling.py``) under Warp's allocation tracker (``wp.ScopedMemoryTracker``, which intercepts every
native allocation, BVH and hash grid included) and reads the live bytes after each stage:

    finalize -> free_unused_model_buffers -> solver -> two states -> first step

The tracker counts what is allocated, on any device (so this runs on the CPU too); on a GPU the drop of free
memory adds the CUDA allocator's granularity (``gpu_scaling.py`` reports that figure).

    python3 benchmarks/memory_profile.py --solver sph pd --size 1e6 --out out/benchmarks

Writes memory_profile.json / .csv / .png under ``--out``.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import tempfile
import sys
from pathlib import Path

import warp as wp

sys.path.insert(0, os.path.dirname(__file__))
from _common import live_bytes, machine_info, print_table, write_csv, write_json  # noqa: E402

def profile(which: str, size: float, device: str) -> dict:
    import newton_nonlocal as nn

    import gpu_scaling
    import pd_gpu_scaling

    gc.collect()
    wp.synchronize()
    with wp.ScopedMemoryTracker("profile", print=False) as tr:
        base = live_bytes(tr, device)
        if which == "sph":
            b, _ = gpu_scaling.build(int(size), device)
        else:
            b = pd_gpu_scaling.build(int(size))
        model = b.finalize(device)
        wp.synchronize()
        stages = [("model (Newton finalize)", live_bytes(tr, device) - base)]
        mark = live_bytes(tr, device)
        nn.free_unused_model_buffers(model)
        wp.synchronize()
        stages.append(("free_unused_model_buffers", live_bytes(tr, device) - mark))
        mark = live_bytes(tr, device)
        if which == "sph":
            solver = nn.SolverNonlocalSPH(model)
            dt = 1.0 / 600.0
        else:
            solver = nn.SolverProjectivePeridynamics(model, nn.SolverProjectivePeridynamics.Config(iterations=10))
            dt = 1.0 / 60.0
        wp.synchronize()
        stages.append(("solver", live_bytes(tr, device) - mark))
        mark = live_bytes(tr, device)
        s0, s1 = model.state(), model.state()
        wp.synchronize()
        stages.append(("two states", live_bytes(tr, device) - mark))
        mark = live_bytes(tr, device)
        solver.step(s0, s1, None, None, dt)
        wp.synchronize()
        stages.append(("first step", live_bytes(tr, device) - mark))
        total = live_bytes(tr, device) - base
    n = model.particle_count
    own = solver.memory_bytes()
    rows = [{"solver": which, "stage": s, "bytes": int(v), "bytes_per_particle": v / n} for s, v in stages]
    rows.append({"solver": which, "stage": "total", "bytes": int(total), "bytes_per_particle": total / n})
    return {"solver": which, "particles": n, "rows": rows, "solver_own_accounting_B_per_particle": own["per_particle"],
            "solver_effects_bytes": own["effects"], "largest_scene_80GB": int(80e9 / (total / n))}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--solver", nargs="+", choices=["sph", "pd"], default=["sph", "pd"])
    ap.add_argument("--size", type=float, default=1e5, help="target particle count")
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default=os.environ.get("OUT", "out/benchmarks"))
    ap.add_argument("--quiet", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    device = a.device or ("cuda:0" if wp.get_cuda_device_count() else "cpu")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if len(a.solver) == 1:
        results = [profile(a.solver[0], a.size, device)]
    else:
        # one fresh process per solver: in one process the tracker's counts of a later solver moved by tens of
        # MB per stage with what the earlier one left to the garbage collector (measured: pd "model" -178 B/p)
        results = []
        for w in a.solver:
            with tempfile.TemporaryDirectory() as tmp:
                subprocess.run([sys.executable, __file__, "--solver", w, "--size", str(a.size), "--device", device,
                                "--out", tmp, "--quiet"], check=True)
                results += json.loads((Path(tmp) / "memory_profile.json").read_text())["results"]
    rows = [r for res in results for r in res["rows"]]
    info = machine_info()
    info["device"] = str(wp.get_device(device).name)
    write_json(out / "memory_profile.json", {"machine": info, "size": a.size, "results": results})
    if a.quiet:
        return
    print_table(rows, [("solver", "solver", "s"), ("stage", "stage", "s"), ("bytes", "bytes", "d"),
                       ("bytes_per_particle", "B / particle", ".1f")])
    for res in results:
        print(f"{res['solver']}: {res['particles']} particles, total "
              f"{res['rows'][-1]['bytes_per_particle']:.0f} B/p (solver's own accounting "
              f"{res['solver_own_accounting_B_per_particle']:.0f} B/p); largest scene in 80 GB ~ "
              f"{res['largest_scene_80GB'] / 1e6:.0f} M particles", flush=True)
    write_csv(out / "memory_profile.csv", rows, list(rows[0].keys()))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        for k, res in enumerate(results):
            bottom = 0.0
            for r in res["rows"][:-1]:
                v = r["bytes_per_particle"]
                ax.bar(k, v, bottom=bottom, label=r["stage"] if k == 0 else None,
                       color=f"C{res['rows'].index(r)}", hatch="//" if v < 0 else None, alpha=0.85)
                bottom += v
            ax.text(k, max(bottom, 0) + 10, f"{bottom:.0f} B", ha="center")
        ax.set_xticks(range(len(results)), [f"{r['solver']} ({r['particles']:,} p)" for r in results])
        ax.set_ylabel("live bytes per particle")
        ax.axhline(512, color="k", lw=0.8, ls="--")
        ax.legend(fontsize=7)
        ax.set_title(f"memory per particle ({info['device']})")
        fig.tight_layout()
        fig.savefig(out / "memory_profile.png", dpi=120)
    except ImportError:
        print("matplotlib not installed: no plot")


if __name__ == "__main__":
    main()
