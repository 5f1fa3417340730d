# SPDX-License-Identifier: Apache-2.0
"""Accuracy against cost of the peridynamic body-body contact: ``contact_tolerance`` and fixed pass counts.

Case (``scenes.stiff_on_soft_stack``, as in ``tests/stability/test_peridynamics_hard_cases.py``): a 100 MPa cube on
a 0.1 MPa cube at 1 cm spacing (1,024 particles), 3 s in frames of 1/60 s (one substep each). Error: the deepest
overlap of the two bodies over the run, ``1 - min gap / spacing`` (the radius sum is one spacing). The knobs: where the
contact acts (``contact_in_solve``: as constraints of every local/global iteration, then passes after the solve, the
default since 2026-12-24; or only passes after the solve), the adaptive passes' ``contact_tolerance`` (passes stop
once no pair overlaps by more than it, at most 64), and capped counts (``contact_iterations = k`` with a tolerance of
1e-9: ``k`` passes unless no pair overlaps at all; a fixed 2 after the solve was the default before 2026-12-24). Cost: wall seconds per simulated second on this machine, and the passes per substep.

    python3 benchmarks/pd_contact_cost.py [--out out/benchmarks] [--docs]

Writes ``pd_contact_cost.{csv,json,png}`` (``--docs``: the CSV to docs/data/ and the plot to docs/img/).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path


HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import REPO_ROOT, accuracy_cost_plot, machine_info, print_table, write_csv, write_json  # noqa: E402

from newton_nonlocal.scenes import min_gap, stiff_on_soft_stack  # noqa: E402 (the test's scene, one place)

_AFTER = dict(contact_in_solve=False)  # contact only after the solve (the only mode before 2026-12-24)
SETTINGS = [("after solve, fixed 2", dict(_AFTER, contact_iterations=2, contact_tolerance=1e-9)),
            ("after solve, tol 0.05", dict(_AFTER, contact_tolerance=0.05)),
            ("after solve, tol 0.01", dict(_AFTER, contact_tolerance=0.01)),
            ("after solve, tol 0.002", dict(_AFTER, contact_tolerance=0.002)),
            ("in solve, fixed 1", dict(contact_iterations=1, contact_tolerance=1e-9)),
            ("in solve, tol 0.05", dict(contact_tolerance=0.05)),
            ("in solve, tol 0.01 (default)", dict(contact_tolerance=0.01)),
            ("in solve, tol 0.002", dict(contact_tolerance=0.002))]

def run(cfg: dict, seconds: float = 3.0, dx: float = 0.01) -> dict:
    m, s, a, b = stiff_on_soft_stack(dx, **cfg)
    st = [m.state(), m.state()]
    frames = int(round(seconds * 60))
    gaps, passes, wall = [], 0, 0.0
    for _ in range(frames):
        t0 = time.perf_counter()
        s.step(st[0], st[1], None, None, 1.0 / 60.0)
        st.reverse()
        wall += time.perf_counter() - t0
        gaps.append(min_gap(st[0].particle_q.numpy(), a, b, dx))
        passes += s.stats()["contact_passes"]
    assert s.stats()["nan"] == 0
    return dict(overlap=max(0.0, 1.0 - min(gaps)), final_gap=gaps[-1], passes_per_substep=passes / frames,
                wall_s_per_sim_s=wall / seconds, particles=m.particle_count)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="out/benchmarks")
    ap.add_argument("--docs", action="store_true")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, cfg in SETTINGS:
        r = run(cfg)
        r["setting"] = name
        rows.append(r)
        print(f"  {name}: overlap {r['overlap']:.3f} spacing, {r['passes_per_substep']:.1f} passes, "
              f"{r['wall_s_per_sim_s']:.2f} s per s", flush=True)
    cols = ["setting", "overlap", "final_gap", "passes_per_substep", "wall_s_per_sim_s", "particles"]
    print_table(rows, [("setting", "setting", "s"), ("overlap", "deepest overlap [spacing]", ".3f"),
                       ("final_gap", "final gap", ".3f"), ("passes_per_substep", "passes / substep", ".1f"),
                       ("wall_s_per_sim_s", "wall / sim s", ".2f")])
    write_csv(out / "pd_contact_cost.csv", rows, cols)
    write_json(out / "pd_contact_cost.json", dict(machine=machine_info(), rows=rows))
    accuracy_cost_plot(out / "pd_contact_cost.png",
                       [(r["setting"], r["wall_s_per_sim_s"], max(r["overlap"], 1e-3)) for r in rows],
                       xlabel="wall s per simulated s (CPU)", ylabel="deepest overlap [spacing] (floor 1e-3)",
                       title="PD body-body contact: 100 MPa on 0.1 MPa, 1 cm")
    if args.docs:
        shutil.copy(out / "pd_contact_cost.csv", REPO_ROOT / "docs" / "data" / "pd_contact_cost.csv")
        shutil.copy(out / "pd_contact_cost.png", REPO_ROOT / "docs" / "img" / "pd_contact_cost.png")


if __name__ == "__main__":
    main()
