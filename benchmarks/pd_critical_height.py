# SPDX-License-Identifier: Apache-2.0
"""Critical heights of Drucker-Prager columns (issue 5): which columns stand, which collapse, at two solver settings.

Case A (the set-up of ``tests/validation/test_plasticity.py``): an unconfined column 0.1 x 0.1 x 0.4 m, spacing 2 cm
(525 particles), E = 50 kPa, nu = 0.3, rho = 1000 kg/m^3, rough floor, released under gravity and run 0.75 s, with
the cohesion set so that H / H_c takes the tabulated values, ``H_c = 2 c cos(phi) / ((1 - sin(phi)) rho g)`` (the
closed-form height at which the base stress reaches the uniaxial compressive strength; our cone is matched to
Mohr-Coulomb on the compression meridian). Result: final top height / initial.

Case B: the cohesionless column ``scenes.SAND_DP`` (phi 30 deg, c = 0, 6 x 6 x 15 cm at 1 cm, 540 particles) of
``test_cohesionless_column_does_not_stand``, after 1 s: a material without cohesion cannot keep a vertical face, so
the column must slump. Result: final height / initial and the run-out (largest horizontal distance from the axis /
initial half-width).

Case C (card 16, the unsupported vertical cut of ``test_vertical_cut_critical_height_in_the_card_16_band``): a block
0.8 x 0.12 x 0.4 m at 4 cm (600 particles) against a back wall between frictionless side walls (plane strain), rough
floor, E = 50 kPa, plane-strain matching, 0.75 s, the cohesion set so that H / H_c (Rankine, ``H_c = 4 c / gamma
tan(45 + phi / 2)``) takes the tabulated values; result: the free face's largest displacement / H ("stands" below
0.1 H; card band [0.67, 1.0] H_c), at the default 20 x 1 and at 40 x 2.

    python3 benchmarks/pd_critical_height.py [--out out/benchmarks] [--quick] [--parts columns sand cut]

Writes ``pd_critical_height.{csv,json,png}`` (``--parts`` other than all three: ``pd_critical_height_<parts>.*``);
``--quick`` runs only the default setting.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json  # noqa: E402

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

import newton  # noqa: E402
import newton_nonlocal as nn  # noqa: E402

RHO, G, H = 1000.0, 9.81, 0.4
RATIOS = (0.5, 0.7, 0.85, 1.0, 1.2, 1.5, 2.0)
SETTINGS = ((20, 1), (80, 4))
CUT_RATIOS = (0.5, 0.67, 0.8, 0.9, 1.0, 1.3, 2.0)
CUT_SETTINGS = ((20, 1), (40, 2))


def _run(builder, iterations, substeps, frames, solver="jacobi_chebyshev"):
    m = builder.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=iterations,
                                                                                  substeps=substeps, solver=solver))
    s0, s1 = m.state(), m.state()
    q0 = s0.particle_q.numpy().copy()
    t0 = time.perf_counter()
    for _ in range(frames):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    q = s0.particle_q.numpy()
    return q0, q, time.perf_counter() - t0, s.stats()["nan"]


def column(phi: float, ratio: float, iterations: int, substeps: int) -> dict:
    hc_per_c = 2.0 * math.cos(math.radians(phi)) / ((1.0 - math.sin(math.radians(phi))) * RHO * G)
    mat = nn.PlasticMaterial(youngs_modulus=5.0e4, poisson_ratio=0.3, density=RHO, friction_angle=phi,
                             cohesion=H / (ratio * hc_per_c), friction=0.8)
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.1, 0.1, H), spacing=0.02, material=mat)
    b.add_ground_plane()
    q0, q, wall, nan = _run(b, iterations, substeps, 45)
    return {"case": "column", "phi_deg": phi, "H_over_Hc": ratio, "iterations": iterations, "substeps": substeps,
            "solver": "jacobi_chebyshev", "height": float(q[:, 2].max() / q0[:, 2].max()), "runout": None,
            "wall_s": wall, "nan": nan}


def sand_column(iterations: int, substeps: int, solver: str = "jacobi_chebyshev") -> dict:
    from newton_nonlocal.scenes import sand_dp_column

    q0, q, wall, nan = _run(sand_dp_column(), iterations, substeps, 60, solver)
    return {"case": "SAND_DP", "phi_deg": 30.0, "H_over_Hc": float("inf"), "iterations": iterations,
            "substeps": substeps, "solver": solver, "height": float(q[:, 2].max() / q0[:, 2].max()),
            "runout": float(np.abs(q[:, :2]).max() / np.abs(q0[:, :2]).max()), "wall_s": wall, "nan": nan}


def cut(phi: float, ratio: float, iterations: int, substeps: int, dx: float = 0.04) -> dict:
    from newton_nonlocal.scenes import vertical_cut

    cohesion = H * RHO * G / (ratio * 4.0 * math.tan(math.radians(45.0 + phi / 2.0)))
    b, info = vertical_cut(phi, cohesion, H=H, spacing=dx)
    q0, q, wall, nan = _run(b, iterations, substeps, 45)
    face = q0[:, 0] > info["face"]
    return {"case": "cut", "phi_deg": phi, "H_over_Hc": ratio, "iterations": iterations, "substeps": substeps,
            "solver": "jacobi_chebyshev", "height": None,
            "face_displacement": float(np.max(q[face, 0] - q0[face, 0]) / H),
            "runout": None, "wall_s": wall, "nan": nan}


def _grid(rows: list[dict], case: str, key: str, settings) -> list[dict]:
    """One line per (setting, phi) of ``case``'s rows, ``key`` under the column of each H / H_c."""
    table = []
    for it, sub in settings:
        for phi in (0.0, 30.0):
            line = {"setting": f"{case} phi = {phi:g}, {it}x{sub}"}
            for r in rows:
                if r["case"] == case and r["phi_deg"] == phi and (r["iterations"], r["substeps"]) == (it, sub):
                    line[f"{r['H_over_Hc']:g}"] = r[key]
            table.append(line)
    return table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"))
    ap.add_argument("--quick", action="store_true", help="only the default setting (20 x 1)")
    ap.add_argument("--parts", nargs="+", default=["columns", "sand", "cut"], choices=["columns", "sand", "cut"])
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    import warnings

    warnings.filterwarnings("ignore", message=".*substeps = 1.*")
    settings = SETTINGS[:1] if a.quick else SETTINGS
    rows = []
    for it, sub in settings if "columns" in a.parts else ():
        for phi in (0.0, 30.0):
            for ratio in RATIOS:
                r = column(phi, ratio, it, sub)
                rows.append(r)
                print(f"  column phi {phi:g}, H = {ratio:g} H_c, {it} x {sub}: height {r['height']:.3f} H0 "
                      f"({r['wall_s']:.1f} s)", flush=True)
    for it, sub, solver in ((20, 2, "jacobi_chebyshev"),) + (() if a.quick else ((80, 4, "jacobi_chebyshev"),
                                                                                 (40, 2, "cg"))):
        if "sand" not in a.parts:
            break
        r = sand_column(it, sub, solver)
        rows.append(r)
        print(f"  SAND_DP column, {solver} {it} x {sub}: height {r['height']:.3f} H0, run-out {r['runout']:.2f} R0 "
              f"({r['wall_s']:.1f} s)", flush=True)
    cut_settings = CUT_SETTINGS[:1] if a.quick else CUT_SETTINGS
    for it, sub in cut_settings if "cut" in a.parts else ():
        for phi in (0.0, 30.0):
            for ratio in CUT_RATIOS:
                r = cut(phi, ratio, it, sub)
                rows.append(r)
                print(f"  cut phi {phi:g}, H = {ratio:g} H_c, {it} x {sub}: face {r['face_displacement']:.3f} H "
                      f"({r['wall_s']:.1f} s)", flush=True)
    print()
    # the tables as in the test's docstring: rows (phi, setting), columns H / H_c
    for part, case, key, sets, ratios, label in (("columns", "column", "height", settings, RATIOS, "H / H_c"),
                                                 ("cut", "cut", "face_displacement", cut_settings, CUT_RATIOS,
                                                  "H / H_c (face / H)")):
        if part in a.parts:
            print_table(_grid(rows, case, key, sets), [("setting", label, "s")]
                        + [(f"{x:g}", f"{x:g}", ".3f") for x in ratios])
            print()
    if "sand" in a.parts:
        print_table([r for r in rows if r["case"] == "SAND_DP"],
                    [("solver", "SAND_DP column: solver", "s"), ("iterations", "iterations", "d"),
                     ("substeps", "substeps", "d"), ("height", "height/H0", ".3f"), ("runout", "run-out/R0", ".2f")])
    out = Path(a.out)
    name = "pd_critical_height" + ("" if len(set(a.parts)) == 3 else "_" + "_".join(a.parts))
    write_json(out / f"{name}.json", {"machine": machine_info(), "rows": rows})
    cols = ["case", "phi_deg", "H_over_Hc", "solver", "iterations", "substeps", "height", "face_displacement",
            "runout", "wall_s", "nan"]
    write_csv(out / f"{name}.csv", rows, cols)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for case, key, ax, sets in (("column", "height", axes[0], settings), ("cut", "face_displacement", axes[1],
                                                                           cut_settings)):
        for it, sub in sets:
            for phi, mk in ((0.0, "o"), (30.0, "s")):
                pts = [(r["H_over_Hc"], r[key]) for r in rows if r["case"] == case and r["phi_deg"] == phi
                       and (r["iterations"], r["substeps"]) == (it, sub)]
                if pts:
                    ax.plot(*zip(*pts), mk + ("-" if sub > 1 else "--"), label=f"phi {phi:g}, {it} x {sub}")
        ax.axvline(1.0, color="k", lw=0.5)
        ax.legend(fontsize=7)
    axes[0].set_xlabel("H / H_c (unconfined column, closed form)")
    axes[0].set_ylabel("final height / H0 after 0.75 s")
    axes[0].set_title("Drucker-Prager columns: stand or collapse", fontsize=9)
    axes[1].axvspan(0.67, 1.0, color="0.9")
    axes[1].axhline(0.1, color="k", lw=0.5, ls=":")
    axes[1].set_yscale("log")
    axes[1].set_xlabel("H / H_c (Rankine; card 16 band shaded)")
    axes[1].set_ylabel("free-face displacement / H")
    axes[1].set_title("Card 16: vertical cut", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=120)
    print(f"wrote {out / name}.csv, .json, .png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
