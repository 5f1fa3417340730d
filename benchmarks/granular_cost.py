# SPDX-License-Identifier: Apache-2.0
"""Accuracy against cost of the (experimental) granular material: solver, iterations and substeps.

Case: the cohesionless column of ``tests/unit/test_granular.py::test_tall_sand_column_collapses_without_nan``
(radius 3 grains, 15 grains tall, 1 cm grains, phi = 30 deg, rough floor), 0.5 s after release. Its collapse is
plastic flow, which the local/global iterations bound (the plastic strain per iteration is at most the elastic trial
strain), so the final height depends on the solve. Error = |final height - reference| / H0 with the reference the
most converged run of the sweep (Jacobi-Chebyshev 160 iterations x 8 substeps). Cost: wall seconds per simulated
second on this machine (CPU). Card 15 (angle of repose) is not met by any setting (docs/peridynamics.md), so this
measures convergence, not validity.

    python3 benchmarks/granular_cost.py [--out out/benchmarks] [--docs]

Writes ``granular_cost.{csv,json,png}`` (``--docs``: the CSV to docs/data/ and the plot to docs/img/).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json  # noqa: E402

import warp as wp  # noqa: E402

import newton  # noqa: E402
import newton_nonlocal as nn  # noqa: E402

DX, R, NZ, T = 0.01, 3, 15, 0.5
H0 = NZ * DX


def run(solver: str, iterations: int, substeps: int) -> dict:
    b = newton.ModelBuilder()
    ax = (np.arange(-R, R) + 0.5) * DX
    pts = np.array([(x, y, (k + 0.5) * DX) for x in ax for y in ax for k in range(NZ) if x * x + y * y <= (R * DX) ** 2])
    nn.add_elastic_particles(b, pts, spacing=DX, material=nn.GranularMaterial(friction_angle=30.0, friction=1.0))
    b.add_ground_plane()
    m = b.finalize("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(
            solver=solver, iterations=iterations, substeps=substeps))
    s0, s1 = m.state(), m.state()
    frames = int(round(T * 60))
    s.step(s0, s1, None, None, 1.0 / 60.0)  # compile and warm up
    s0, s1 = s1, s0
    t0 = time.perf_counter()
    for _ in range(frames - 1):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    wall = time.perf_counter() - t0
    q = s0.particle_q.numpy()
    return {"solver": solver, "iterations": iterations, "substeps": substeps, "particles": m.particle_count,
            "height_m": float(q[:, 2].max() + 0.5 * DX), "finite": bool(np.all(np.isfinite(q))),
            "wall_s_per_sim_s": wall / ((frames - 1) / 60.0)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"))
    ap.add_argument("--docs", action="store_true")
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    sweep = [("cg", 10, 4), ("cg", 20, 4), ("jacobi_chebyshev", 20, 4), ("jacobi_chebyshev", 40, 4),
             ("jacobi_chebyshev", 80, 4), ("jacobi_chebyshev", 80, 8), ("jacobi_chebyshev", 160, 4),
             ("jacobi_chebyshev", 160, 8)]
    rows = []
    for solver, it, sub in sweep:
        r = run(solver, it, sub)
        print(f"{solver} {it} x {sub}: height {r['height_m']:.4f} m ({r['wall_s_per_sim_s']:.0f} wall s / sim s)",
              flush=True)
        rows.append(r)
    ref = rows[-1]["height_m"]
    for r in rows:
        r["error"] = abs(r["height_m"] - ref) / H0
    print_table(rows, [("solver", "solver", "s"), ("iterations", "iterations", "d"), ("substeps", "substeps", "d"),
                       ("height_m", "height m", ".4f"), ("error", "|h - ref| / H0", ".3f"),
                       ("wall_s_per_sim_s", "wall s / sim s", ".0f")])
    out = Path(a.out)
    write_json(out / "granular_cost.json", {"machine": machine_info(), "H0": H0, "reference": ref, "rows": rows})
    write_csv(out / "granular_cost.csv", rows, ["solver", "iterations", "substeps", "particles", "height_m", "error",
                                                "finite", "wall_s_per_sim_s"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for solver, mk in (("cg", "s"), ("jacobi_chebyshev", "o")):
        sel = [r for r in rows[:-1] if r["solver"] == solver]
        ax.plot([r["wall_s_per_sim_s"] for r in sel], [max(r["error"], 1e-4) for r in sel], mk, label=solver)
        for r in sel:
            ax.annotate(f"{r['iterations']}x{r['substeps']}", (r["wall_s_per_sim_s"], max(r["error"], 1e-4)),
                        fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall s per simulated s (2-core CPU)")
    ax.set_ylabel("|height - reference| / H0")
    ax.set_title("granular column collapse (0.5 s): accuracy vs cost", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "granular_cost.png", dpi=120)
    plt.close(fig)
    if a.docs:
        (REPO_ROOT / "docs" / "data").mkdir(parents=True, exist_ok=True)
        (REPO_ROOT / "docs" / "img").mkdir(parents=True, exist_ok=True)
        shutil.copy(out / "granular_cost.csv", REPO_ROOT / "docs" / "data" / "granular_cost.csv")
        shutil.copy(out / "granular_cost.png", REPO_ROOT / "docs" / "img" / "granular_cost.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
