# SPDX-License-Identifier: Apache-2.0
"""What each optional effect of SolverNonlocalSPH costs, and whether costs add up (effects on demand).

The 3D dam break with two light crates dropped into the flow (2,250 particles; the bundled
``examples/scenes/dam_break_crates.usda`` until 2026-12-25, written by ``make_scenes.dam_break(crates="falling",
crate_density=400)`` into a temporary file, so the documented table stays reproducible) is run five ways, the
optional effects switched by the scene's own inputs and the solver config, never by hidden flags:

- bare: inviscid water, crates as pushed-only bodies (``body_coupling="none"``): forces, pressure, advect;
- +viscosity: water's 1 mPa s;
- +body_reaction: the fluid pushes the crates back (explicit coupling);
- +redistribution: the position-based particle redistribution (``redistribution=0.3``; off by default);
- +surface_tension: water's sigma = 0.0728 N/m on the bare scene (experimental effect; density feedback kept at
  1.0 so that only the effect's kernels differ; at 4 cm spacing the capillary substep limit does not bind);
- +capillary_waves: +surface_tension with ``capillary_waves=True`` (its cost is the difference to +surface_tension);
- +mixing: water made miscible (``diffusivity = 1e-5`` m^2/s) on the bare scene: one fluid, so the fractions
  stay 1, but the mixing kernels do their full work (the per-particle material table included);
- both: what the scene runs (viscosity and body_reaction; the additivity check).

Each variant runs ``--frames`` frames of 1/30 s after one warm-up frame (kernel compilation excluded), on the same
machine in one process, and reports wall time per frame, substeps, CG iterations and the launches per frame of
each effect (the pipeline's counters). "Additive" compares ``both`` with ``bare + (viscosity - bare) +
(body_reaction - bare)``; the flows differ once the crates move, so per-substep costs are the fair comparison.

    python3 benchmarks/effect_cost.py [--frames 20] [--device cpu] [--out out/benchmarks]

Writes ``effect_cost.json`` / ``.csv`` / ``.png`` under ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import warp as wp

from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json

_SCENE = []


def scene_path() -> str:
    """The falling-crates dam break, written once per process into a temporary directory."""
    if not _SCENE:
        import sys
        import tempfile

        sys.path.insert(0, str(REPO_ROOT / "examples" / "scenes"))
        import make_scenes

        path = str(Path(tempfile.mkdtemp(prefix="effect_cost_")) / "falling_crates.usda")
        make_scenes.dam_break(path, crates="falling", crate_density=400.0)
        _SCENE.append(path)
    return _SCENE[0]


def run(variant: str, frames: int, device: str) -> dict:
    from newton_nonlocal.usd import SceneRunner, import_usd

    from pxr import Usd

    coupling = "explicit" if variant in ("+body_reaction", "both") else "none"
    redistribution = 0.3 if variant == "+redistribution" else 0.0
    stage = Usd.Stage.Open(scene_path())
    cfg = {"body_coupling": coupling, "redistribution": redistribution}
    if variant in ("bare", "+body_reaction", "+redistribution", "+surface_tension", "+capillary_waves",
                   "+mixing"):  # inviscid water (in memory only): the viscosity effect is not built
        stage.GetSessionLayer()  # edits below go to the session layer, the file is not touched
        stage.SetEditTarget(stage.GetSessionLayer())
        water = stage.GetPrimAtPath("/World/Looks/Water")
        water.GetAttribute("nonlocal:viscosity").Set(0.0)
        if variant in ("+surface_tension", "+capillary_waves"):
            from pxr import Sdf

            water.CreateAttribute("nonlocal:surfaceTension", Sdf.ValueTypeNames.Float).Set(0.0728)
            cfg["density_feedback"] = 1.0
            cfg["capillary_waves"] = variant == "+capillary_waves"
        if variant == "+mixing":
            from pxr import Sdf

            water.CreateAttribute("nonlocal:diffusivity", Sdf.ValueTypeNames.Float).Set(1.0e-5)
    scene = import_usd(stage, sph_config=cfg)
    runner = SceneRunner(scene, device)
    sph = runner.solvers["sph"]
    runner.step()  # warm-up: compilation
    sph.pipeline.launch_counts.clear()
    sub = it = 0
    wp.synchronize()
    t0 = time.perf_counter()
    for _ in range(frames):
        st = runner.step()["sph"]
        sub += st["substeps"]
        it += st["pressure_iterations"]
    wp.synchronize()
    wall = time.perf_counter() - t0
    launches = {k: v / frames for k, v in sph.pipeline.launch_counts.items()}
    return {"variant": variant, "effects": " ".join(sph.active_effects), "frames": frames,
            "wall_ms_per_frame": 1e3 * wall / frames, "substeps_per_frame": sub / frames,
            "cg_iterations_per_frame": it / frames, "ms_per_substep": 1e3 * wall / max(sub, 1),
            "launches_per_frame": launches}


def run_pd(self_collision: bool, frames: int, device: str, plastic: bool = False, fracture: bool = False,
           granular: bool = False, single: bool = False, viscoelastic: bool = False, config: dict | None = None) -> dict:
    """SolverProjectivePeridynamics: two rubber blocks dropped on each other (two bodies in one world, so
    ``self_contact`` runs unless switched off). ``plastic``: the same rubber as a PlasticMaterial whose cohesion
    (1 GPa) is never reached, so the flow is the elastic one and the difference is the plasticity effect's cost.
    ``granular``: the same never-yielding rubber as a GranularMaterial (its bonds renewed every substep); with
    ``single`` (the lower block alone, resting on the ground: nothing meets, so the flow is the plastic one) the
    difference to the plastic single block is the granular effect's cost. ``viscoelastic``: the same rubber as a
    ViscoelasticMaterial of 1e9 Pa s (tau ~ 10 min: the flow is the elastic one) - renewal plus the Maxwell branch;
    with ``single`` its difference to the granular single block is the Maxwell relaxation's own cost."""
    from dataclasses import asdict

    import newton

    import newton_nonlocal as nn

    mat = nn.RUBBER
    if fracture:  # a critical stretch of 900 % is never reached: the difference is the fracture effect's cost
        mat = nn.ElasticMaterial(**{**asdict(nn.RUBBER), "name": "rubber_breakable", "critical_stretch": 9.0})
    if plastic:
        mat = nn.PlasticMaterial(**{**asdict(nn.RUBBER), "name": "rubber_plastic"}, friction_angle=30.0, cohesion=1e9)
    if granular:
        mat = nn.GranularMaterial(**{**asdict(nn.RUBBER), "name": "rubber_granular"}, friction_angle=30.0,
                                  cohesion=1e9)
    if viscoelastic:
        mat = nn.ViscoelasticMaterial(**{**asdict(nn.RUBBER), "name": "rubber_maxwell"}, viscosity=1e9)
    b = newton.ModelBuilder()
    nn.add_elastic_box(b, lower=(0.0, 0.0, 0.0), upper=(0.2, 0.2, 0.1), spacing=0.01, material=mat)
    if not single:
        nn.add_elastic_box(b, lower=(0.05, 0.05, 0.12), upper=(0.15, 0.15, 0.22), spacing=0.01, material=mat)
    b.add_ground_plane()
    m = b.finalize(device)
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(solver="cg", iterations=10,
                                                                                  self_collision=self_collision,
                                                                                  **(config or {})))
    st = m.state()
    s.step(st, st, None, None, 1.0 / 60.0)
    s.pipeline.launch_counts.clear()
    wp.synchronize()
    t0 = time.perf_counter()
    sub = 0
    for _ in range(frames):
        s.step(st, st, None, None, 1.0 / 60.0)
        sub += s.stats().get("substeps", 1)
    wp.synchronize()
    wall = time.perf_counter() - t0
    return {"variant": ("pd one block" if single else "pd two blocks") + ("" if self_collision else ", self_collision=False")
            + (", plastic (never yields)" if plastic else "") + (", fracture (never breaks)" if fracture else "")
            + (", granular (renewal, never yields)" if granular else "")
            + (", viscoelastic (renewal, tau ~ 10 min)" if viscoelastic else ""),
            "effects": " ".join(s.active_effects), "frames": frames, "wall_ms_per_frame": 1e3 * wall / frames,
            "substeps_per_frame": sub / frames, "cg_iterations_per_frame": float("nan"),
            "ms_per_substep": 1e3 * wall / max(sub, 1), "particles": m.particle_count}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"))
    ap.add_argument("--only", nargs="+", default=None,
                    help="run only these SPH variants (and bare), no PD rows, no files: a quick re-measure")
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    if a.only:
        rows = [run(v, a.frames, a.device) for v in ["bare", *[v for v in a.only if v != "bare"]]]
        for r in rows:
            r["extra_ms_per_substep"] = r["ms_per_substep"] - rows[0]["ms_per_substep"]
        print_table(rows, [("variant", "variant", "s"), ("effects", "effects", "s"),
                           ("substeps_per_frame", "substeps", ".1f"), ("ms_per_substep", "ms/substep", ".2f"),
                           ("extra_ms_per_substep", "+ms/substep", ".2f")])
        return 0
    rows = [run(v, a.frames, a.device)
            for v in ("bare", "+viscosity", "+body_reaction", "+redistribution", "+surface_tension",
                      "+capillary_waves", "+mixing", "both")]
    by = {r["variant"]: r for r in rows}
    bare = by["bare"]["ms_per_substep"]
    pred = bare + (by["+viscosity"]["ms_per_substep"] - bare) + (by["+body_reaction"]["ms_per_substep"] - bare)
    for r in rows:
        r["extra_ms_per_substep"] = r["ms_per_substep"] - bare
    pd_rows = [run_pd(False, a.frames, a.device), run_pd(True, a.frames, a.device),
               run_pd(True, a.frames, a.device, plastic=True), run_pd(True, a.frames, a.device, fracture=True),
               run_pd(True, a.frames, a.device, plastic=True, single=True),
               run_pd(True, a.frames, a.device, granular=True, single=True)]
    pd_rows[0]["extra_ms_per_substep"] = 0.0
    pd_rows[1]["extra_ms_per_substep"] = pd_rows[1]["ms_per_substep"] - pd_rows[0]["ms_per_substep"]
    pd_rows[2]["extra_ms_per_substep"] = pd_rows[2]["ms_per_substep"] - pd_rows[1]["ms_per_substep"]
    pd_rows[3]["extra_ms_per_substep"] = pd_rows[3]["ms_per_substep"] - pd_rows[1]["ms_per_substep"]
    pd_rows[4]["extra_ms_per_substep"] = 0.0
    pd_rows[5]["extra_ms_per_substep"] = pd_rows[5]["ms_per_substep"] - pd_rows[4]["ms_per_substep"]
    pd_rows.append(run_pd(True, a.frames, a.device, viscoelastic=True, single=True))
    pd_rows[6]["extra_ms_per_substep"] = pd_rows[6]["ms_per_substep"] - pd_rows[5]["ms_per_substep"]
    print_table(rows, [("variant", "variant", "s"), ("effects", "effects", "s"),
                       ("wall_ms_per_frame", "ms/frame", ".1f"), ("substeps_per_frame", "substeps", ".1f"),
                       ("cg_iterations_per_frame", "CG it", ".0f"), ("ms_per_substep", "ms/substep", ".2f"),
                       ("extra_ms_per_substep", "+ms/substep", ".2f")])
    print_table(pd_rows, [("variant", "variant", "s"), ("effects", "effects", "s"),
                          ("wall_ms_per_frame", "ms/frame", ".1f"), ("substeps_per_frame", "substeps", ".1f"),
                          ("ms_per_substep", "ms/substep", ".2f"), ("extra_ms_per_substep", "+ms/substep", ".2f")])
    both = by["both"]["ms_per_substep"]
    print(f"additivity: both = {both:.2f} ms/substep, bare + sum of the two effects' own costs = {pred:.2f} "
          f"({100 * (both / pred - 1):+.1f} %)")
    out = Path(a.out)
    write_json(out / "effect_cost.json", {"machine": machine_info(), "device": a.device, "rows": rows,
                                          "pd_rows": pd_rows,
                                          "additivity": {"both": both, "predicted": pred}})
    write_csv(out / "effect_cost.csv", rows + pd_rows, ["variant", "effects", "frames", "wall_ms_per_frame",
                                              "substeps_per_frame", "cg_iterations_per_frame", "ms_per_substep",
                                              "extra_ms_per_substep"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    ax.bar([r["variant"] for r in rows], [r["ms_per_substep"] for r in rows], color=["0.6", "C0", "C1", "C3", "C4", "C5", "C2"])
    ax.axhline(pred, ls="--", c="k", lw=0.8, label="bare + both effects' own costs")
    ax.set_ylabel(f"wall ms per substep ({a.device})")
    ax.set_title("SolverNonlocalSPH effects on demand, 3D dam break (2,250 particles)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "effect_cost.png", dpi=120)
    plt.close(fig)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
