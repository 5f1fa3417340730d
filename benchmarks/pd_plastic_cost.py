# SPDX-License-Identifier: Apache-2.0
"""Accuracy against cost of the Drucker-Prager plasticity (issue 5): iterations, substeps and spacing.

Case: the unconfined column of ``tests/validation/test_plasticity.py`` (0.1 x 0.1 x 0.4 m, E = 50 kPa, nu = 0.3,
phi = 0, rough floor) at H = 1.2 H_c, where the column collapses slowly enough that the answer depends on the solve:
error = |final height / H0 - reference| after 0.75 s, the reference being 160 iterations x 4 substeps at the
same spacing, and the 20 x 1 run at 2 cm for the spacing row; two more rows run 80 x 4 with ``solver="cg"`` and
with ``conserve_momentum=False`` (the Jacobi solvers' coarse correction off), as checks that the reference is the
model's converged answer and not one solver's. Cost: wall seconds per simulated second on this machine.

    python3 benchmarks/pd_plastic_cost.py [--out out/benchmarks]

Writes ``pd_plastic_cost.{csv,json,png}``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json  # noqa: E402

import warp as wp  # noqa: E402

import newton  # noqa: E402
import newton_nonlocal as nn  # noqa: E402

RHO, G, H, RATIO, T = 1000.0, 9.81, 0.4, 1.2, 0.75


def run(iterations: int, substeps: int, dx: float = 0.02, tolerance: float = 0.0, **cfg) -> dict:
    c = H / (RATIO * 2.0 / (RHO * G))
    mat = nn.PlasticMaterial(youngs_modulus=5.0e4, poisson_ratio=0.3, density=RHO, friction_angle=0.0, cohesion=c,
                             friction=0.8)
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.1, 0.1, H), spacing=dx, material=mat)
    b.add_ground_plane()
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=iterations,
                                                                                  substeps=substeps,
                                                                                  tolerance=tolerance, **cfg))
    s0, s1 = m.state(), m.state()
    h0 = float(s0.particle_q.numpy()[:, 2].max())
    s.step(s0, s1, None, None, 1.0 / 60.0)  # compile outside the timing
    s0, s1 = s1, s0
    t0 = time.perf_counter()
    frames = int(round(T * 60)) - 1
    for _ in range(frames):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    wall = time.perf_counter() - t0
    return {"iterations": iterations, "substeps": substeps, "tolerance": tolerance, "spacing_m": dx,
            "particles": m.particle_count,
            "height": float(s0.particle_q.numpy()[:, 2].max()) / h0, "wall_per_sim_s": wall / (frames / 60.0),
            "nan": s.stats()["nan"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"))
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    ref = run(160, 4)
    rows = []
    for it, sub, tol in [(5, 1, 0.0), (10, 1, 0.0), (20, 1, 0.0), (40, 1, 0.0), (20, 2, 0.0), (20, 4, 0.0),
                         (80, 4, 0.0), (200, 1, 1e-3), (200, 1, 1e-4), (160, 4, 0.0)]:
        r = ref if (it, sub, tol) == (160, 4, 0.0) else run(it, sub, tolerance=tol)
        knob = f"iterations={it}, substeps={sub}" + (f", tolerance={tol:g}" if tol else "")
        r = dict(r, knob=knob, error=abs(r["height"] - ref["height"]))
        rows.append(r)
        print(f"  {r['knob']}: height {r['height']:.3f} H0, error {r['error']:.3f}, {r['wall_per_sim_s']:.1f} s/s",
              flush=True)
    for cfg in ({"solver": "cg"}, {"conserve_momentum": False}):  # the same answer from another global solver
        r = run(80, 4, **cfg)
        knob = f"iterations=80, substeps=4, {', '.join(f'{k}={v}' for k, v in cfg.items())}"
        rows.append(dict(r, knob=knob, error=abs(r["height"] - ref["height"])))
        print(f"  {knob}: height {r['height']:.3f} H0, error {rows[-1]['error']:.3f}", flush=True)
    ref_dx = run(20, 1, 0.02)
    r = run(20, 1, 0.04)
    rows.append(dict(r, knob="spacing=0.04 (vs 0.02), 20 x 1", error=abs(r["height"] - ref_dx["height"])))
    print_table(rows, [("knob", "setting", "s"), ("particles", "particles", "d"), ("height", "height/H0", ".3f"),
                       ("error", "|error|", ".3f"), ("wall_per_sim_s", "wall s / sim s", ".1f")])
    out = Path(a.out)
    write_json(out / "pd_plastic_cost.json", {"machine": machine_info(), "case": {"H": H, "H_over_Hc": RATIO, "T": T},
                                              "reference": ref, "rows": rows})
    cols = ["knob", "iterations", "substeps", "tolerance", "spacing_m", "particles", "height", "error", "wall_per_sim_s", "nan"]
    write_csv(out / "pd_plastic_cost.csv", rows, cols)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for r in rows:
        if r["error"] > 0:
            ax.loglog(r["wall_per_sim_s"], r["error"], "o")
            ax.annotate(r["knob"], (r["wall_per_sim_s"], r["error"]), fontsize=6)
    ax.set_xlabel("wall s per simulated s (CPU)")
    ax.set_ylabel("|final height - reference| / H0")
    ax.set_title(f"Drucker-Prager column at H = {RATIO} H_c: accuracy vs cost")
    fig.tight_layout()
    fig.savefig(out / "pd_plastic_cost.png", dpi=120)
    print(f"wrote {out / 'pd_plastic_cost.csv'}, .json, .png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
