# SPDX-License-Identifier: Apache-2.0
"""Accuracy and cost of the fluid's particle coupling (effect ``particle_solids``; docs/sph.md, "Particles of other
solvers").

Scene (``newton_nonlocal.scenes.submerged_block``): a 0.1 m cube 0.15 m deep (centre) in a 0.3 m tank of water at
rest. The cube is either a pinned peridynamic block (its particles are the fluid's solid samples) or a static Newton
box of the same size (the SDF boundary).
Per spacing: the fluid's push on the block after one tight projection over rho g V (the Archimedes force; the
error is the accuracy), and the wall time per substep of the default solver over ``--substeps`` substeps of a
resting tank for both bodies (the cost). Prints a table, writes ``particle_coupling.json`` / ``.csv`` and
``particle_coupling.png`` (error against ms per substep) under ``--out``.

    python3 benchmarks/particle_coupling.py [--spacings 0.025 0.02 0.0125 0.01] [--out out/benchmarks] [--docs]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import warp as wp

from _common import REPO_ROOT, accuracy_cost_plot, machine_info, print_table, write_csv, write_json

def build(dx: float, body: str, device: str):
    from newton_nonlocal.scenes import submerged_block

    b, info = submerged_block(dx, body=body)
    return b.finalize(device), info


def archimedes_ratio(dx: float, device: str) -> float:
    import newton_nonlocal as nn

    m, info = build(dx, "particles", device)
    blk = info["block"]
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(density_tolerance=1e-7, max_pressure_iterations=2000,
                                                           density_feedback=0.0, relative_tolerance=0.0))
    st = m.state()
    s.step(st, st, None, None, 1.0e-3)
    f = wp.zeros(m.particle_count, dtype=wp.vec3, device=device)
    s.collect_particle_forces(f)
    return float(f.numpy()[blk, 2].sum()) / (1000.0 * 9.81 * info["volume"])


def cost(dx: float, body: str, substeps: int, device: str) -> dict:
    import newton_nonlocal as nn

    m, _ = build(dx, body, device)
    s = nn.SolverNonlocalSPH(m)
    st = m.state()
    s.step(st, st, None, None, 1.0e-3)  # compile, first neighbour build
    wp.synchronize()
    t0 = time.perf_counter()
    sub = 0
    for _ in range(substeps):
        s.step(st, st, None, None, 1.0e-3)
        sub += s.stats()["substeps"]
    wp.synchronize()
    wall = time.perf_counter() - t0
    return {"ms_per_substep": 1e3 * wall / max(sub, 1), "fluid": s.fluid_count, "effects": " ".join(s.active_effects),
            "bytes_per_particle": s.memory_bytes()["per_particle"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spacings", nargs="+", type=float, default=[0.025, 0.02, 0.0125, 0.01])
    ap.add_argument("--substeps", type=int, default=5)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"))
    ap.add_argument("--docs", action="store_true", help="write the plot and data into docs/img and docs/data")
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True
    rows = []
    for dx in a.spacings:
        r = archimedes_ratio(dx, a.device)
        cp, cs = cost(dx, "particles", a.substeps, a.device), cost(dx, "shape", a.substeps, a.device)
        rows.append({"spacing": dx, "cells_across": round(0.1 / dx), "fluid": cp["fluid"], "push_over_rho_g_V": r,
                     "error": abs(r - 1.0), "ms_per_substep_particles": cp["ms_per_substep"],
                     "ms_per_substep_shape": cs["ms_per_substep"],
                     "cost_ratio": cp["ms_per_substep"] / cs["ms_per_substep"],
                     "bytes_per_particle_particles": cp["bytes_per_particle"],
                     "bytes_per_particle_shape": cs["bytes_per_particle"]})
    cols = [("spacing", "dx [m]", ".4f"), ("cells_across", "block / dx", "d"), ("fluid", "fluid", "d"),
            ("push_over_rho_g_V", "push / rho g V", ".3f"), ("ms_per_substep_particles", "ms/substep (samples)", ".1f"),
            ("ms_per_substep_shape", "ms/substep (SDF box)", ".1f"), ("cost_ratio", "ratio", ".2f"),
            ("bytes_per_particle_particles", "B/p (samples)", ".0f"), ("bytes_per_particle_shape", "B/p (SDF)", ".0f")]
    print_table(rows, cols)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "particle_coupling.json", {"machine": machine_info(), "device": a.device, "rows": rows})
    write_csv(out / "particle_coupling.csv", rows, [c[0] for c in cols])
    pts = [(f"{r['cells_across']} dx", r["ms_per_substep_particles"], r["error"]) for r in rows]
    img = (REPO_ROOT / "docs" / "img") if a.docs else out
    accuracy_cost_plot(img / "particle_coupling.png", pts, xlabel=f"ms per substep ({a.device})",
                       ylabel="|push / rho g V - 1|", title="fluid on a peridynamic block: Archimedes vs cost",
                       line=True)
    if a.docs:
        write_csv(REPO_ROOT / "docs" / "data" / "particle_coupling.csv", rows, [c[0] for c in cols])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
