# SPDX-License-Identifier: Apache-2.0
"""Convergence and accuracy vs cost of SolverProjectivePeridynamics (thesis fig. 44; validation card 10 beam).

Scene: the card-10 cantilever (40 x 4 x 4 particles, b = q L^3 / EI = 10, E = 0.94 MPa), clamped, starting
straight and at rest under gravity.

Part 1 - convergence of one implicit step (dt = 1/60 s) per global solver (jacobi, jacobi_chebyshev, cg,
cg_chebyshev, cg + Anderson(5)): the norm of the nonlinear residual of eq. 116 at the final iterate
(``solver.last_step_residual()``, relative to the first iteration's) against the iteration count and against the
step's wall time. The step is repeated from the same state for each iteration count.

Part 2 - accuracy vs cost: the tip deflection after 0.25 s (15 steps of 1/60 s) against a reference (cg +
Anderson(5), 200 iterations per step, 4 substeps, default horizon), one knob at a time: iterations
(jacobi_chebyshev, cg), substeps, tolerance (200-iteration cap), chebyshev_rho and relaxation (jacobi_chebyshev,
20 iterations), anderson_depth, cg_tolerance and horizon_ratio (cg, 10 iterations; a different horizon is also a different discrete model, so its error
includes the model change). Error = |v - v_ref| / |v_ref|; cost = wall time per simulated second. Not swept
here: max_displacement (nothing moves a spacing per step in this scene) and contact_weight (no contact). Adaptive substeps are off (``max_displacement=0``) so that every run takes exactly the substeps asked.

Part 3 - ``conserve_momentum`` (the Jacobi solvers' coarse translation correction) does nothing on the clamped
beam, so it is swept on a free body: a stiff block (0.1 m cube, 2 cm spacing, E = 2e5 Pa) released at rest in
vacuum, 15 steps of 1/60 s. Reference: the time-discrete closed form of the solver's backward Euler for a rigid
translation, ``drop = g h^2 N (N + 1) / 2`` (an exact global solve gives it to round-off); error = |drop of the
centre of mass / reference - 1| against iterations, with the correction on and off.

    python3 benchmarks/pd_convergence.py            # ~5 min on the 2-core dev machine
    python3 benchmarks/pd_convergence.py --quick

Writes <out>/pd_convergence.{csv,json,png}, <out>/pd_accuracy_cost.{csv,json,png}; with --docs also
docs/img/pd_convergence.png, docs/img/pd_accuracy_cost.png and docs/data/pd_*.csv.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json  # noqa: E402

import warp as wp  # noqa: E402

import newton_nonlocal as nn  # noqa: E402
from newton_nonlocal.scenes import cantilever  # noqa: E402

SOLVERS = [("jacobi", 0), ("jacobi_chebyshev", 0), ("cg", 0), ("cg_chebyshev", 0), ("cg", 5)]


def make(solver: str, iterations: int, anderson: int = 0, substeps: int = 1, **extra):
    c = cantilever(b=10.0)
    model = c.builder.finalize("cpu")
    kw = dict(solver=solver, iterations=iterations, anderson_depth=anderson, substeps=substeps, chebyshev_rho=0.99,
              cg_tolerance=1e-5, max_displacement=0.0)  # substeps are a knob here, not adaptive
    kw.update(extra)
    cfg = nn.SolverProjectivePeridynamics.Config(**kw)
    return c, model, nn.SolverProjectivePeridynamics(model, cfg)


def convergence(iters: list[int]) -> list[dict]:
    rows = []
    for solver, aa in SOLVERS:
        r1 = None
        for k in iters:
            c, model, s = make(solver, k, aa)
            s0, s1 = model.state(), model.state()
            s.step(s0, s1, None, None, 1 / 60)  # compile / warm
            s0, s1 = model.state(), model.state()
            t = time.perf_counter()
            s.step(s0, s1, None, None, 1 / 60)
            wall = time.perf_counter() - t
            res = s.last_step_residual()
            if r1 is None:
                _, _, s_1 = make(solver, 1, aa)
                a0, a1 = model.state(), model.state()
                s_1.step(a0, a1, None, None, 1 / 60)
                r1 = s_1.last_step_residual()
            name = solver + (f"+anderson{aa}" if aa else "")
            rows.append({"solver": name, "iterations": k, "residual_N": res, "relative_residual": res / r1,
                         "step_wall_s": wall})
            print(f"{name:>18s} {k:5d} it: residual {res / r1:.3e}, {wall * 1e3:.1f} ms", flush=True)
    return rows


def tip_after(solver, iterations, anderson=0, substeps=1, steps=15, **extra):
    c, model, s = make(solver, iterations, anderson, substeps, **extra)
    s0, s1 = model.state(), model.state()
    s.step(s0, s1, None, None, 1 / 60)  # warm
    s0, s1 = model.state(), model.state()
    t = time.perf_counter()
    for _ in range(steps):
        s.step(s0, s1, None, None, 1 / 60)
        s0, s1 = s1, s0
    wall = time.perf_counter() - t
    return c.tip_deflection(s0.particle_q.numpy())[0], wall / (steps / 60.0), s.stats()["nan"]


def accuracy_cost(quick: bool) -> list[dict]:
    v_ref, _, _ = tip_after("cg", 200 if not quick else 50, anderson=5, substeps=4 if not quick else 2)
    rows = []
    # (knob, solver, values, fixed settings): one knob at a time
    knobs = [("iterations", "jacobi_chebyshev", [2, 5, 10, 20, 50, 100] if not quick else [5, 20], {}),
             ("iterations", "cg", [1, 2, 5, 10, 20] if not quick else [2, 5], {}),
             ("substeps", "jacobi_chebyshev", [1, 2, 4, 8] if not quick else [1, 2], {"iterations": 10}),
             ("tolerance", "jacobi_chebyshev", [1e-2, 1e-3, 1e-4] if not quick else [1e-2], {"iterations": 200}),
             ("chebyshev_rho", "jacobi_chebyshev", [0.9, 0.95, 0.99] if not quick else [0.95], {"iterations": 20}),
             ("anderson_depth", "cg", [0, 2, 5] if not quick else [2], {"iterations": 10}),
             ("horizon_ratio", "cg", [1.5, 2.1, 3.0] if not quick else [1.5], {"iterations": 10}),
             ("relaxation", "jacobi_chebyshev", [0.7, 0.9, 1.0] if not quick else [0.9], {"iterations": 20}),
             ("cg_tolerance", "cg", [1e-3, 1e-5, 1e-7] if not quick else [1e-3], {"iterations": 10})]
    for knob, solver, values, fixed in knobs:
        for v in values:
            kw = dict(fixed)
            kw[knob] = v
            it = kw.pop("iterations", 10)
            sub = kw.pop("substeps", 1)
            aa = kw.pop("anderson_depth", 0)
            tip, cost, nan = tip_after(solver, it, anderson=aa, substeps=sub, **kw)
            err = abs(tip - v_ref) / abs(v_ref)
            rows.append({"knob": knob, "solver": solver, "value": v, "tip_v_over_L": tip, "reference": v_ref,
                         "relative_error": err, "wall_s_per_sim_s": cost, "nan": nan})
            print(f"{solver:>18s} {knob}={v:g}: tip {tip:.4f} (ref {v_ref:.4f}) err {err:.3f}, {cost:.2f} s/s",
                  flush=True)
    return rows


def free_fall(quick: bool) -> list[dict]:
    import newton

    g, h, steps = 9.81, 1.0 / 60.0, 15
    ref = g * h * h * steps * (steps + 1) / 2.0
    rows = []
    for conserve in (True, False):
        for it in ([2, 5, 10, 20, 50] if not quick else [5, 20]):
            b = newton.ModelBuilder()
            nn.add_elastic_box(b, lower=(0, 0, 1), upper=(0.1, 0.1, 1.1), spacing=0.02,
                               material=nn.ElasticMaterial(youngs_modulus=2.0e5, poisson_ratio=0.3, density=1000.0))
            model = b.finalize("cpu")
            s = nn.SolverProjectivePeridynamics(model, nn.SolverProjectivePeridynamics.Config(
                iterations=it, conserve_momentum=conserve, max_displacement=0.0))
            s0, s1 = model.state(), model.state()
            s.step(s0, s1, None, None, h)  # warm
            s0, s1 = model.state(), model.state()
            z0 = float(s0.particle_q.numpy()[:, 2].mean())
            t = time.perf_counter()
            for _ in range(steps):
                s.step(s0, s1, None, None, h)
                s0, s1 = s1, s0
            wall = time.perf_counter() - t
            drop = z0 - float(s0.particle_q.numpy()[:, 2].mean())
            err = abs(drop / ref - 1.0)
            rows.append({"knob": "conserve_momentum", "solver": "jacobi_chebyshev", "value": str(conserve),
                         "iterations": it, "drop_m": drop, "reference_m": ref, "relative_error": err,
                         "wall_s_per_sim_s": wall / (steps * h), "nan": s.stats()["nan"]})
            print(f"free fall, conserve_momentum={conserve} {it:3d} it: drop {drop:.5f} m (ref {ref:.5f}) "
                  f"err {err:.2e}, {wall / (steps * h):.2f} s/s", flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="out/benchmarks")
    ap.add_argument("--docs", action="store_true", help="also copy plots and CSV into docs/")
    a = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    out = Path(a.out)
    iters = [1, 2, 5, 10, 20, 50, 100, 200] if not a.quick else [1, 5, 20]
    conv = convergence(iters)
    acc = accuracy_cost(a.quick)
    fall = free_fall(a.quick)
    info = machine_info()
    write_json(out / "pd_convergence.json", {"machine": info, "rows": conv})
    write_csv(out / "pd_convergence.csv", conv, list(conv[0].keys()))
    write_json(out / "pd_accuracy_cost.json", {"machine": info, "rows": acc})
    write_csv(out / "pd_accuracy_cost.csv", acc, list(acc[0].keys()))
    write_json(out / "pd_free_fall.json", {"machine": info, "rows": fall})
    write_csv(out / "pd_free_fall.csv", fall, list(fall[0].keys()))
    print_table(conv, [("solver", "solver", "s"), ("iterations", "it", "d"), ("relative_residual", "rel. res", ".2e"),
                       ("step_wall_s", "wall s", ".4f")])
    print_table(acc, [("knob", "knob", "s"), ("solver", "solver", "s"), ("value", "value", "g"),
                      ("relative_error", "tip error", ".3f"), ("wall_s_per_sim_s", "wall s/sim s", ".2f")])
    print_table(fall, [("value", "conserve_momentum", "s"), ("iterations", "it", "d"),
                       ("relative_error", "fall error", ".2e"), ("wall_s_per_sim_s", "wall s/sim s", ".2f")])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    for name in dict.fromkeys(r["solver"] for r in conv):
        rr = [r for r in conv if r["solver"] == name]
        axs[0].loglog([r["iterations"] for r in rr], [r["relative_residual"] for r in rr], "o-", label=name)
        axs[1].loglog([r["step_wall_s"] for r in rr], [r["relative_residual"] for r in rr], "o-", label=name)
    axs[0].set_xlabel("iterations")
    axs[1].set_xlabel("wall time of the step [s] (CPU)")
    for ax in axs:
        ax.set_ylabel("residual / residual after 1 iteration")
        ax.grid(True, which="both", alpha=0.3)
    axs[0].legend(fontsize=7)
    fig.suptitle("One implicit step of the card-10 beam (b = 10), dt = 1/60 s")
    fig.tight_layout()
    fig.savefig(out / "pd_convergence.png", dpi=120)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for key in dict.fromkeys((r["knob"], r["solver"]) for r in acc):
        rr = [r for r in acc if (r["knob"], r["solver"]) == key]
        ax.loglog([r["wall_s_per_sim_s"] for r in rr], [max(r["relative_error"], 1e-6) for r in rr], "o-",
                  label=f"{key[1]}: {key[0]}")
        for r in rr:
            ax.annotate(f"{r['value']:g}", (r["wall_s_per_sim_s"], max(r["relative_error"], 1e-6)), fontsize=6)
    ax.set_xlabel("wall time per simulated second [s] (CPU)")
    ax.set_ylabel("tip deflection error vs converged reference")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "pd_accuracy_cost.png", dpi=120)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for conserve in (True, False):
        rr = [r for r in fall if r["value"] == str(conserve)]
        ax.loglog([r["wall_s_per_sim_s"] for r in rr], [max(r["relative_error"], 1e-8) for r in rr], "o-",
                  label=f"conserve_momentum={conserve}")
        for r in rr:
            ax.annotate(f"{r['iterations']} it", (r["wall_s_per_sim_s"], max(r["relative_error"], 1e-8)), fontsize=6)
    ax.set_xlabel("wall time per simulated second [s] (CPU)")
    ax.set_ylabel("|drop / closed form - 1| after 0.25 s")
    ax.set_title("free-falling stiff block, jacobi_chebyshev")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "pd_free_fall.png", dpi=120)
    if a.docs:
        (REPO_ROOT / "docs" / "img").mkdir(parents=True, exist_ok=True)
        (REPO_ROOT / "docs" / "data").mkdir(parents=True, exist_ok=True)
        for f in ("pd_convergence.png", "pd_accuracy_cost.png", "pd_free_fall.png"):
            shutil.copy(out / f, REPO_ROOT / "docs" / "img" / f)
        for f in ("pd_convergence.csv", "pd_accuracy_cost.csv", "pd_free_fall.csv"):
            shutil.copy(out / f, REPO_ROOT / "docs" / "data" / f)


if __name__ == "__main__":
    main()
