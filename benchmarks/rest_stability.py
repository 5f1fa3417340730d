# SPDX-License-Identifier: Apache-2.0
"""Card 2, a fluid at rest: how gravity is formulated (``Config.gravity_potential``) and the density feedback.

Cases (2D, water, spacing 2 cm; docs/sph.md, "Tank at rest"):

- ``closed``: a box 0.4 x 0.2 m full of water (walls, floor and lid, ``free_surface=False``), 1 s in frames of
  1/60 s (:func:`newton_nonlocal.scenes.closed_box_2d`): the largest spurious speed at the end;
- ``tank``: the card's open tank (:func:`newton_nonlocal.scenes.hydrostatic_tank_2d`, W = 0.4 m, H = 0.2 m, 10
  deep), 1 s: the largest and the RMS spurious speed at the end;
- ``linear``: the largest |eigenvalue| of the linearised substep at rest on a closed slab periodic in x
  (:func:`newton_nonlocal.scenes.rest_jacobian_eigenvalues`), as the growth rate ln|lambda| / dt [1/s], for three
  substeps.

Knobs: ``gravity_potential`` (False: the default formulation, gravity as a velocity increment; True: gravity in the
pressure unknown) and ``density_feedback`` (the default 1 against 0). Error: the spurious speed in units of the
card's band, 1e-3 sqrt(g H); cost: wall seconds per simulated second on this machine.

    python3 benchmarks/rest_stability.py [--out out/benchmarks] [--docs] [--quick]

Writes ``rest_stability.{csv,json,png}`` (``--docs``: the CSV to docs/data/ and the plot to docs/img/).
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, accuracy_cost_plot, machine_info, print_table, write_csv, write_json  # noqa: E402

import warp as wp  # noqa: E402

import newton_nonlocal as nn  # noqa: E402
from newton_nonlocal.scenes import closed_box_2d, hydrostatic_tank_2d, rest_jacobian_eigenvalues  # noqa: E402

COLUMNS = ["case", "gravity_potential", "density_feedback", "dt", "vmax", "vrms", "band_multiple", "growth_per_s",
           "wall_s_per_sim_s"]
BAND = 1e-3 * math.sqrt(9.81 * 0.2)


def run_rest(case: str, gravity_potential: bool, feedback, seconds: float = 1.0, device="cpu") -> dict:
    if case == "closed":
        b, _ = closed_box_2d()
        extra = {"free_surface": False}
    else:
        b, _ = hydrostatic_tank_2d(W=0.4, H=0.2, resolution=10)
        extra = {}
    m = b.finalize(device)
    cfg = nn.SolverNonlocalSPH.Config(dimension=2, gravity_potential=gravity_potential, density_feedback=feedback,
                                      **extra)
    solver = nn.SolverNonlocalSPH(m, cfg)
    s0, s1 = m.state(), m.state()
    solver.step(s0, s1, None, None, 1.0 / 60.0)  # compile outside the timing
    s0, s1 = s1, s0
    t0 = time.perf_counter()
    frames = int(round(seconds * 60)) - 1
    for _ in range(frames):
        solver.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    wp.synchronize()
    wall = time.perf_counter() - t0
    v = np.linalg.norm(s0.particle_qd.numpy(), axis=1)
    nan = solver.stats()["nan_particles"] > 0
    return {"case": case, "gravity_potential": str(gravity_potential),
            "density_feedback": "default" if feedback is None else f"{feedback:g}", "dt": 1.0 / 60.0,
            "vmax": float("nan") if nan else float(v.max()), "vrms": float("nan") if nan else float(np.sqrt(np.mean(v**2))),
            "band_multiple": float("nan") if nan else float(v.max() / BAND), "wall_s_per_sim_s": wall * 60.0 / frames}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"))
    ap.add_argument("--docs", action="store_true")
    ap.add_argument("--quick", action="store_true", help="one substep for the linearisation (a smoke run)")
    ap.add_argument("--device", default="cpu", help="Warp device of the time-domain runs (the linearisation: CPU)")
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    rows = []
    for case in ("closed", "tank"):
        for gp in (False, True):
            for fb in (None, 0.0):
                r = run_rest(case, gp, fb, device=a.device)
                rows.append(r)
                print(f"{case} gravity_potential={gp} feedback={r['density_feedback']}: max {r['vmax']:.2e} m/s "
                      f"({r['band_multiple']:.1f} x the band), RMS {r['vrms']:.2e} m/s", flush=True)
    for gp in (False, True):
        for dt in ((0.005,) if a.quick else (0.0025, 0.005, 0.01)):
            t0 = time.perf_counter()
            lam = float(np.abs(rest_jacobian_eigenvalues(gravity_potential=gp, dt=dt)).max())
            rows.append({"case": "linear", "gravity_potential": str(gp), "density_feedback": "0", "dt": dt,
                         "growth_per_s": math.log(lam) / dt, "wall_s_per_sim_s": float("nan")})
            print(f"linearised rest, gravity_potential={gp}, dt {dt}: largest |lambda| {lam:.5f} "
                  f"({math.log(lam) / dt:.2f} /s; {time.perf_counter() - t0:.0f} s)", flush=True)
    print_table(rows, [("case", "case", "s"), ("gravity_potential", "potential", "s"),
                       ("density_feedback", "feedback", "s"), ("dt", "dt [s]", ".4f"), ("vmax", "max |v|", ".2e"),
                       ("vrms", "RMS |v|", ".2e"), ("band_multiple", "x band", ".1f"),
                       ("growth_per_s", "growth [1/s]", ".2f"), ("wall_s_per_sim_s", "wall s / sim s", ".2f")])
    out = Path(a.out)
    write_json(out / "rest_stability.json", {"machine": machine_info(), "band_m_per_s": BAND, "rows": rows})
    write_csv(out / "rest_stability.csv", rows, COLUMNS)
    pts = [(f"{r['case']} {'potential' if r['gravity_potential'] == 'True' else 'default'} fb {r['density_feedback']}",
            r["wall_s_per_sim_s"], max(r["band_multiple"], 1e-2))
           for r in rows if r["case"] != "linear" and np.isfinite(r.get("band_multiple", float("nan")))]
    accuracy_cost_plot(out / "rest_stability.png", pts, xlabel="wall s per simulated s (2-core CPU)",
                       ylabel="max spurious speed / (1e-3 sqrt(gH))",
                       title="fluid at rest (card 2) after 1 s: accuracy vs cost")
    if a.docs:
        shutil.copy(out / "rest_stability.csv", REPO_ROOT / "docs" / "data" / "rest_stability.csv")
        shutil.copy(out / "rest_stability.png", REPO_ROOT / "docs" / "img" / "rest_stability.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
