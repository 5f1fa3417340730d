# SPDX-License-Identifier: Apache-2.0
"""Accuracy against cost of the (experimental) surface tension of SolverNonlocalSPH, validation card 6.

Case: a free water drop (R = 1 mm, sigma = 0.0728 N/m, mu = 1 mPa s, no gravity), sampled in shells, elongated 5 %
along x and run for 1.6 mode-2 periods in frames of T / 100 (``newton_nonlocal.scenes.drop`` / ``run_drop``).
Errors: |interior pressure / Laplace jump - 1| (mean over the second half), |period / inviscid reference - 1|
(crossings of the semi-axis), and whether the drop burst (fastest particle above one capillary speed
sqrt(sigma / (rho R))). Knobs, one at a time from the default (2D, 20 spacings per radius): spacing (10, 15, 20
per radius; 3D at 10), ``capillary_cfl`` (default 0.5) and ``surface_damping`` (default 0.08). Cost: wall seconds per simulated second on this
machine (CPU: ratios between rows only).

    python3 benchmarks/surface_tension.py [--out out/benchmarks] [--3d-fine]

Writes ``surface_tension.{csv,json,png}``. ``--3d-fine`` adds 3D at 20 spacings (33 k particles; GPU-sized).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info, print_table, write_csv, write_json  # noqa: E402

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from newton_nonlocal.scenes import drop, run_drop  # noqa: E402

wp.config.log_level = wp.LOG_WARNING


def point(dim: int = 2, cells: int = 20, **config) -> dict:
    d = drop(cells=cells, dimension=dim, elongation=0.05)
    t0 = time.perf_counter()
    rows, period, s = run_drop(d, periods=1.6, **config)
    wall = time.perf_counter() - t0
    p = np.array([r["pressure"] for r in rows[len(rows) // 2:]])
    vmax = max(r["vmax"] for r in rows)
    knob = ", ".join(f"{k}={v}" for k, v in config.items()) or "default"
    return {
        "dim": dim, "cells": cells, "knob": knob, "particles": s.model.particle_count,
        "laplace_error": float(abs(np.nanmean(p) - 1.0)) if np.isfinite(p).any() else float("nan"),
        "period_error": float(abs(period - 1.0)) if math.isfinite(period) else float("nan"),
        "vmax_over_u": float(vmax), "burst": "yes" if vmax > 1.0 else "no",
        "drift_over_u": float(max(r["drift"] for r in rows)),
        "substeps_per_frame": s.stats()["substeps"],
        "wall_s_per_sim_s": wall / (1.6 * d.period),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/benchmarks")
    ap.add_argument("--3d-fine", dest="fine3d", action="store_true")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [dict(cells=10), dict(cells=15), dict(cells=20), dict(dim=3, cells=10),
            dict(capillary_cfl=0.125), dict(capillary_cfl=0.25), dict(capillary_cfl=1.0),
            dict(surface_damping=0.0), dict(surface_damping=0.02), dict(surface_damping=0.04),
            dict(surface_damping=0.16)]
    if a.fine3d:
        runs.append(dict(dim=3, cells=20))
    rows = []
    for kw in runs:
        r = point(**kw)
        rows.append(r)
        print(f"  {r['dim']}D R/dx={r['cells']} {r['knob']}: Laplace {100 * r['laplace_error']:.2f} %, period "
              f"{100 * r['period_error']:.2f} %, vmax {r['vmax_over_u']:.2f} u, {r['wall_s_per_sim_s']:.0f} s/s",
              flush=True)
    cols = [("dim", "dim", "d"), ("cells", "R/dx", "d"), ("knob", "knob", "s"), ("particles", "particles", "d"),
            ("laplace_error", "Laplace err", ".4f"), ("period_error", "period err", ".4f"),
            ("vmax_over_u", "vmax / u", ".3f"), ("burst", "burst", "s"), ("drift_over_u", "drift / u", ".4f"),
            ("substeps_per_frame", "substeps", "d"), ("wall_s_per_sim_s", "wall s / sim s", ".0f")]
    print_table(rows, cols)
    names = [c[0] for c in cols]
    write_csv(out / "surface_tension.csv", rows, names)
    write_json(out / "surface_tension.json", {"machine": machine_info(), "rows": rows})
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot")
        return
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for r in rows:
        c = "tab:red" if r["burst"] == "yes" else "tab:blue"
        lab = f"{r['dim']}D {r['cells']} {r['knob']}"
        for k, key in enumerate(("laplace_error", "period_error")):
            if math.isfinite(r[key]):
                ax[k].loglog(r["wall_s_per_sim_s"], max(r[key], 1e-4), "o", color=c)
                ax[k].annotate(lab, (r["wall_s_per_sim_s"], max(r[key], 1e-4)), fontsize=6)
    ax[0].set_title("Laplace jump error (red: drop burst)")
    ax[1].set_title("mode-2 period error (red: drop burst)")
    for x in ax:
        x.set_xlabel("wall s per simulated s (CPU)")
        x.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "surface_tension.png", dpi=110)
    print(f"wrote {out / 'surface_tension.csv'} / .json / .png")


if __name__ == "__main__":
    main()
