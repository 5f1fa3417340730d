# SPDX-License-Identifier: Apache-2.0
"""Accuracy against cost of the peridynamics-rigid two-way coupling: the step rate of the lagged loop.

Cases (``scenes.box_on_pad``, as in ``tests/unit/test_pd_body_coupling.py``): a 0.25 kg box released on a rubber pad (1,600 particles), 1 s:
error = |mean wrench over the last 0.25 s / weight - 1| and the box's speed at the end; and the same box hitting
the pad at 2 m/s, 0.5 s: the largest box energy over its energy at release (above 1: the coupling added energy).
The knobs: the steps per second of the lagged loop (particle step = rigid step), and, at 240 steps/s, the number of
proxy passes when the same pair runs inside Newton's ``SolverCoupledProxy`` (``newton_nonlocal.couple_with_rigid``;
the wrench is the particle solver's of the last pass). Cost: wall seconds per simulated second on this machine
(CPU).

    python3 benchmarks/coupling_cost.py [--out out/benchmarks] [--passes 1 2 3] [--docs]

Writes ``coupling_cost.{csv,json,png}`` (``--docs``: the CSV to docs/data/ and the plot to docs/img/).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json  # noqa: E402

import warp as wp  # noqa: E402

from newton_nonlocal.scenes import box_on_pad as _models  # noqa: E402 (the tests' scene, one place)
from newton_nonlocal.scenes import run_lagged as _run  # noqa: E402

G = 9.81


def _run_coupler(passes: int):
    """``run_lagged``'s signature and history, through ``SolverCoupledProxy`` with ``passes`` proxy passes on the
    particle model (which holds the box too)."""
    import newton

    import newton_nonlocal as nn

    def go(mp, mr, frames, fps):
        del mr
        coupler = nn.couple_with_rigid(mp, lambda v: nn.SolverProjectivePeridynamics(v),
                                       lambda v: newton.solvers.SolverSemiImplicit(v), iterations=passes)
        pd = coupler.solver("particles")
        s0, s1 = mp.state(), mp.state()
        w = wp.zeros(mp.body_count, dtype=wp.spatial_vector, device=mp.device)
        hist = []
        for _ in range(frames):
            coupler.step(s0, s1, None, None, 1.0 / fps)
            s0, s1 = s1, s0
            w.zero_()
            pd.collect_body_wrenches(w)
            hist.append((s0.body_q.numpy()[0].copy(), s0.body_qd.numpy()[0].copy(), w.numpy()[0].copy()))
        return pd, s0, hist

    return go


def run(fps: float, passes: int = 0) -> dict:
    """One row: the lagged loop at ``fps`` (``passes = 0``) or the coupler with ``passes`` passes."""
    run_pair = _run if passes == 0 else _run_coupler(passes)
    mp, mr = _models(0.066, 500.0)
    M = float(mr.body_mass.numpy()[0])
    t0 = time.perf_counter()
    _, _, hist = run_pair(mp, mr, int(fps), fps)
    wall_rest = time.perf_counter() - t0
    k = max(int(0.25 * fps), 1)
    fz = np.array([h[2][2] for h in hist[-k:]])
    speed = float(np.linalg.norm(hist[-1][1][:3]))
    z0 = 0.07
    mp, mr = _models(z0, 500.0, box_v=(0.0, 0.0, -2.0))
    e0 = 0.5 * M * 4.0 + M * G * (z0 - 0.065)
    _, _, hist = run_pair(mp, mr, int(0.5 * fps), fps)
    e = [0.5 * M * float(h[1][2]) ** 2 + M * G * (float(h[0][2]) - 0.065) for h in hist]
    e_max = max(e) / e0 if np.all(np.isfinite(e)) else float("inf")
    path = "lagged" if passes == 0 else f"coupler x{passes}"
    return {"path": path, "steps_per_s": fps, "rest_wrench_error": abs(float(np.mean(fz)) / (M * G) - 1.0), "rest_speed": speed,
            "impact_energy_ratio": e_max, "wall_s_per_sim_s": wall_rest}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"))
    ap.add_argument("--rates", type=float, nargs="+", default=[60.0, 120.0, 240.0, 480.0])
    ap.add_argument("--passes", type=int, nargs="*", default=[1, 2, 3],
                    help="proxy passes of the SolverCoupledProxy rows (at 240 steps/s)")
    ap.add_argument("--docs", action="store_true")
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    rows = []
    for fps, passes in [(f, 0) for f in a.rates] + [(240.0, p) for p in a.passes]:
        r = run(fps, passes)
        rows.append(r)
        print(f"{r['path']}, {fps:.0f} steps/s: wrench error {r['rest_wrench_error']:.2e}, speed {r['rest_speed']:.1e} m/s, "
              f"impact energy {r['impact_energy_ratio']:.3g} x ({r['wall_s_per_sim_s']:.1f} wall s / sim s)", flush=True)
    print_table(rows, [("path", "path", "s"), ("steps_per_s", "steps/s", ".0f"), ("rest_wrench_error", "|F/Mg - 1|", ".2e"),
                       ("rest_speed", "rest speed m/s", ".1e"), ("impact_energy_ratio", "impact E/E0", ".3g"),
                       ("wall_s_per_sim_s", "wall s / sim s", ".1f")])
    out = Path(a.out)
    write_json(out / "coupling_cost.json", {"machine": machine_info(), "rows": rows})
    write_csv(out / "coupling_cost.csv", rows, ["path", "steps_per_s", "rest_wrench_error", "rest_speed",
                                                "impact_energy_ratio", "wall_s_per_sim_s"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    for path, style in (("lagged", "o-"), ("coupler", "s--")):
        sel = [r for r in rows if r["path"].startswith(path)]
        if sel:
            ax.loglog([r["wall_s_per_sim_s"] for r in sel], [max(r["rest_wrench_error"], 1e-6) for r in sel], style,
                      label=f"{path}: box at rest, |wrench / weight - 1|")
    for r in rows:
        ax.annotate(f"{r['path']} {r['steps_per_s']:.0f}/s, impact E/E0 {r['impact_energy_ratio']:.3g}",
                    (r["wall_s_per_sim_s"], max(r["rest_wrench_error"], 1e-6)), fontsize=7, xytext=(3, 3),
                    textcoords="offset points")
    ax.set_xlabel("wall s per simulated s (2-core CPU)")
    ax.set_ylabel("error")
    ax.set_title("PD-rigid coupling: step rate, proxy passes, accuracy and cost", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "coupling_cost.png", dpi=120)
    plt.close(fig)
    if a.docs:
        shutil.copy(out / "coupling_cost.csv", REPO_ROOT / "docs" / "data" / "coupling_cost.csv")
        shutil.copy(out / "coupling_cost.png", REPO_ROOT / "docs" / "img" / "coupling_cost.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
