# SPDX-License-Identifier: Apache-2.0
"""Accuracy against cost of the viscosity (cards 4 and 5): particle spacing and the particle-order knobs.

Cases (periodic domains, ``Config.free_surface = False``):

- card 4, the 2D Taylor-Green vortex at Re = 100 for 1 s (:func:`newton_nonlocal.scenes.run_taylor_green`): error =
  |fitted decay rate of the vortex's amplitude / 8 pi^2 nu - 1|; also the card's max|u| rate, the L1 speed error at
  the end and the spurious speed. Knobs: the spacing (20 ... 70 across), ``redistribution`` and
  ``density_feedback``.
- card 5, start-up Poiseuille and Couette flow between plates 1 mm apart for 0.5 s
  (:func:`newton_nonlocal.scenes.run_channel_flow`, ``density_feedback = 0``, and the default feedback with
  ``feedback_time = "cfl"``): error = the largest
  centreline error
  at the card's four times, relative; also the profile's L_inf error at the end and the wall slip. Knob: the spacing
  (10 ... 40 across).

The substep follows the explicit viscosity's limit (0.1 dx^2 / nu), so it shrinks with the spacing squared.
Cost: wall seconds per simulated second on this machine.

    python3 benchmarks/viscous_cost.py [--out out/benchmarks] [--docs] [--quick]

Writes ``viscous_cost.{csv,json,png}`` (``--docs``: the CSV to docs/data/ and the plot to docs/img/).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, accuracy_cost_plot, machine_info, print_table, write_csv, write_json  # noqa: E402

import warp as wp  # noqa: E402

from newton_nonlocal.scenes import CHANNEL_TIMES, run_channel_flow, run_taylor_green  # noqa: E402

COLUMNS = ["case", "setting", "resolution", "particles", "error", "max_u_rate_error", "l1", "noise", "linf", "slip",
           "wall_s_per_sim_s"]


def taylor_green_rows(resolutions, variants, device="cpu") -> list[dict]:
    rows = []
    for name, cfg in variants:
        for res in resolutions:
            r = run_taylor_green(resolution=res, seconds=1.0, free_surface=False, device=device, **cfg)
            ex = r["rate_exact"]
            finite = np.isfinite(r["amplitude_rate"]) and r["solver"].stats()["nan_particles"] == 0
            row = {"case": "taylor_green", "setting": name, "resolution": res, "particles": r["particles"],
                   "error": abs(r["amplitude_rate"] / ex - 1.0) if finite else float("nan"),
                   "max_u_rate_error": abs(r["rate"] / ex - 1.0) if finite else float("nan"),
                   "l1": r["l1"], "noise": r["noise"], "wall_s_per_sim_s": r["wall_s_per_sim_s"]}
            rows.append(row)
            print(f"Taylor-Green {name} {res} across: rate error {row['error']:.4f}, max|u| rate error "
                  f"{row['max_u_rate_error']:.4f}, L1 {row['l1']:.4f}, noise {row['noise']:.4f} m/s "
                  f"({row['wall_s_per_sim_s']:.1f} wall s / sim s)", flush=True)
    return rows


def channel_rows(resolutions, device="cpu") -> list[dict]:
    rows = []
    for kind, setting, fb in (("poiseuille", "density_feedback 0", {"density_feedback": 0.0}),
                              ("couette", "density_feedback 0", {"density_feedback": 0.0}),
                              ("poiseuille", "feedback over the CFL step", {"feedback_time": "cfl"}),
                              ("couette", "feedback over the CFL step", {"feedback_time": "cfl"})):
        for res in resolutions:
            r = run_channel_flow(kind, resolution=res, seconds=0.5, device=device, **fb)
            early = r["times"] < 0.3
            err = np.abs(r["centre"][early] / r["centre_ref"][early] - 1.0)
            row = {"case": kind, "setting": setting, "resolution": res, "particles": r["particles"],
                   "error": float(np.max(err)), "linf": r["linf"], "slip": r["slip"],
                   "wall_s_per_sim_s": r["wall_s_per_sim_s"]}
            rows.append(row)
            print(f"{kind} ({setting}) {res} across: centreline error {row['error']:.4f} at {CHANNEL_TIMES}, L_inf "
                  f"{row['linf']:.4f}, slip {row['slip']:+.4f} ({row['wall_s_per_sim_s']:.1f} wall s / sim s)",
                  flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"))
    ap.add_argument("--docs", action="store_true")
    ap.add_argument("--quick", action="store_true", help="two spacings per case (a smoke run)")
    ap.add_argument("--device", default="cpu", help="Warp device (cuda:0 for the GPU runs; cost then is GPU wall time)")
    ap.add_argument("--tg-resolutions", type=int, nargs="+", default=None, help="Taylor-Green spacings (across)")
    ap.add_argument("--channel-resolutions", type=int, nargs="+", default=None, help="card 5 spacings (across)")
    ap.add_argument("--variants", nargs="+", default=None, help="Taylor-Green settings by name (default: all)")
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    tg_res = a.tg_resolutions or ([20, 30] if a.quick else [20, 30, 50, 70])
    variants = [("redistribution 0.3", {"redistribution": 0.3}),
                ("redistribution 0.3, feedback 0.3", {"redistribution": 0.3, "density_feedback": 0.3}),
                ("redistribution 0.3, feedback over the CFL step", {"redistribution": 0.3, "feedback_time": "cfl"}),
                ("default (no redistribution)", {})]
    if a.variants:
        variants = [v for v in variants if v[0] in a.variants]
    rows = taylor_green_rows(tg_res, variants, a.device)
    rows += channel_rows(a.channel_resolutions or ([10, 20] if a.quick else [10, 20, 40]), a.device)
    print_table(rows, [("case", "case", "s"), ("setting", "setting", "s"), ("resolution", "across", "d"),
                       ("particles", "particles", "d"), ("error", "error", ".4f"), ("l1", "L1", ".4f"),
                       ("linf", "L_inf", ".4f"), ("wall_s_per_sim_s", "wall s / sim s", ".1f")])
    out = Path(a.out)
    write_json(out / "viscous_cost.json", {"machine": machine_info(), "rows": rows})
    write_csv(out / "viscous_cost.csv", rows, COLUMNS)
    pts = [(f"{r['case']} {r['setting']} {r['resolution']}", r["wall_s_per_sim_s"], max(r["error"], 1e-5))
           for r in rows if np.isfinite(r["error"])]
    accuracy_cost_plot(out / "viscous_cost.png", pts, xlabel="wall s per simulated s (2-core CPU)",
                       ylabel="relative error (decay rate / centreline)",
                       title="viscosity vs closed forms (cards 4, 5): accuracy vs cost")
    if a.docs:
        shutil.copy(out / "viscous_cost.csv", REPO_ROOT / "docs" / "data" / "viscous_cost.csv")
        shutil.copy(out / "viscous_cost.png", REPO_ROOT / "docs" / "img" / "viscous_cost.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
