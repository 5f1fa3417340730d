"""Accuracy vs cost of SolverNonlocalSPH: one knob at a time around the default Config(dimension=2).

Case 1 (validation card 1a): 2D Koshizuka & Oka dam break, L = 0.146 m, spacing L/N, stepped at 200 frames/s
(``solver.step(s0, s1, None, None, 1/200)``) until the first frame at or past T = t sqrt(2g/L) = 3.1. Front
Z = x_front/L (``scenes.front_position``: rightmost particle centre within one spacing of the floor), scored as
the relative RMS against the bundled K&O table at its T > 0 points.

Per run: front RMS [%], mean density error (mean over frames of ``stats()["mean_density_error"]``), total CG
iterations, substeps, stepping wall time and wall time per simulated second, process CPU time.

Timing: a throwaway solver on its own copy of the scene is stepped for one frame first (kernel compile/load),
then every frame of the measured run is timed (``solver.step`` only; ``stats()``, the front read-back and the
bookkeeping are outside the timed interval). The measured run's first frame is also reported separately
(``first_frame_s``) so that a residual warm-up cost would be visible.

Case 2 (validation card 2, one step): ``hydrostatic_tank_2d(W=0.4, H=0.2, resolution=N)``,
Config(dimension=2, density_feedback=0.0, <knob>), one step of dt = 1e-3 s from rest. Error = max over particles
below the top layer (z < H - spacing) of |p / (rho g (H - z)) - 1|, and max |v| / (g dt) over all fluid particles.

    python3 benchmarks/accuracy_cost.py            # full sweep (about 4 min on the 2-core dev machine)
    python3 benchmarks/accuracy_cost.py --quick    # smoke run (coarse, few points)
    python3 benchmarks/accuracy_cost.py --out out/benchmarks --no-plot

Writes <out>/accuracy_cost.csv, <out>/accuracy_cost.json (with machine info and per-frame series) and
<out>/accuracy_cost.png (error vs wall time per simulated second, log-log, one series per knob).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    REPO_ROOT,
    G,
    ko_frames,
    ko_rms,
    loadavg,
    machine_info,
    print_table,
    source_fingerprint,
    write_csv,
    write_json,
)

import warp as wp  # noqa: E402

import newton_nonlocal as nn  # noqa: E402
from newton_nonlocal.scenes import dam_break_2d, front_position, hydrostatic_tank_2d  # noqa: E402

wp.config.log_level = wp.LOG_WARNING

FPS = 200.0
DEFAULT_N = 25
RHO, H_TANK, W_TANK = 1000.0, 0.2, 0.4

# knob -> values (the default value is part of every sweep and run only once)
FULL = {
    "density_tolerance": [1e-2, 3e-3, 1e-3, 3e-4],
    "max_pressure_iterations": [10, 25, 100],
    "cfl": [0.8, 0.4, 0.2],
    "resolution": [15, 25, 40],
    "support_ratio": [2.0, 2.2, 2.6],
    "relative_tolerance": [0.0, 0.1, 0.01],  # 0.1 is the default
    "density_feedback": [0.0, 0.5, 1.0],  # 1.0 is the default
    "boundary_clearance": [0.3, 0.5, 0.8],  # 0.5 is the default
    "max_substeps": [4, 64],  # 64 is the default; 4 caps the CFL substeps of a 1/200 s frame
    "cavitation_threshold": [0.05, 0.15, 0.5],  # 0.15 is the default (its 3D splash effect: tests/stability)
    "redistribution": [0.0, 0.3, 1.0],  # 0.3 is the default (its long-rest effect: tests/validation, tank)
}
# extra points outside the one-knob grid: (series label, overrides of the default point)
FULL_EXTRA = [
    # at support_ratio 2.6 the 2D default neighbour capacity (24) overflows: the same point with room for all
    ("support_ratio, max_neighbors=40", {"support_ratio": 2.6, "max_neighbors": 40}),
    ("support_ratio, max_neighbors=40", {"support_ratio": 2.2, "max_neighbors": 40}),
]
QUICK = {
    "density_tolerance": [1e-2, 1e-3],
    "resolution": [10, 15],
}
QUICK_N = 15


def _defaults(base_n: int) -> dict:
    c = nn.SolverNonlocalSPH.Config(dimension=2)
    return {
        "density_tolerance": c.density_tolerance,
        "max_pressure_iterations": c.max_pressure_iterations,
        "cfl": c.cfl,
        "resolution": base_n,
        "support_ratio": c.support_ratio,
        "relative_tolerance": c.relative_tolerance,
        "density_feedback": c.density_feedback,
        "boundary_clearance": c.boundary_clearance,
        "max_substeps": c.max_substeps,
        "cavitation_threshold": c.cavitation_threshold,
        "redistribution": c.redistribution,
    }


def _config(point: dict, **extra) -> nn.SolverNonlocalSPH.Config:
    kw = {k: v for k, v in point.items() if k != "resolution"}
    kw.update(extra)
    return nn.SolverNonlocalSPH.Config(dimension=2, **kw)


# ----------------------------------------------------------------------------- case 1: dam break
def run_dam_break(point: dict, frames: int) -> dict:
    N = point["resolution"]
    cfg = _config(point)
    # throwaway warm-up: compile / load every kernel this configuration uses
    b, _ = dam_break_2d(resolution=N)
    m = b.finalize("cpu")
    w = nn.SolverNonlocalSPH(m, _config(point))
    a0, a1 = m.state(), m.state()
    t0 = time.perf_counter()
    w.step(a0, a1, None, None, 1.0 / FPS)
    w.stats()
    warmup_s = time.perf_counter() - t0
    del w, a0, a1, m

    b, info = dam_break_2d(resolution=N)
    m = b.finalize("cpu")
    solver = nn.SolverNonlocalSPH(m, cfg)
    s0, s1 = m.state(), m.state()
    L, dx = info["L"], info["spacing"]
    sT = math.sqrt(2 * G / L)
    T, Z = [0.0], [front_position(s0.particle_q.numpy(), dx) / L]
    derr, dmax, subs, iters, itmax, walls, cpus = [], [], [], [], [], [], []
    nan = overflow = 0
    t = 0.0
    for _ in range(frames):
        c0, w0 = time.process_time(), time.perf_counter()
        solver.step(s0, s1, None, None, 1.0 / FPS)
        wp.synchronize_device("cpu")
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
        s0, s1 = s1, s0
        t += 1.0 / FPS
        st = solver.stats()
        derr.append(st["mean_density_error"])
        dmax.append(st["max_density_error"])
        subs.append(st["substeps"])
        iters.append(st["pressure_iterations"])
        itmax.append(st["max_pressure_iterations"])
        nan = max(nan, st["nan_particles"])
        overflow = max(overflow, st["neighbor_overflow"])
        q = s0.particle_q.numpy()
        T.append(t * sT)
        Z.append(front_position(q, dx) / L)
    ko = ko_rms(T, Z)
    sim_t = frames / FPS
    wall = float(np.sum(walls))
    return {
        "case": "dam_break_2d",
        "particles": solver.fluid_count,
        "spacing_m": dx,
        "frames": frames,
        "sim_time_s": sim_t,
        "front_rms_percent": ko["rms_rel_percent"],
        "front_mean_rel_percent": ko["mean_rel_percent"],
        "ko_points": ko["points"],
        "mean_density_error": float(np.mean(derr)),
        "max_density_error": float(np.max(dmax)),
        "pressure_iterations": int(np.sum(iters)),
        "iterations_per_substep": float(np.sum(iters) / max(np.sum(subs), 1)),
        "max_iterations_substep": int(np.max(itmax)),
        "substeps": int(np.sum(subs)),
        "wall_s": wall,
        "wall_per_sim_s": wall / sim_t,
        "cpu_s": float(np.sum(cpus)),
        "cpu_per_sim_s": float(np.sum(cpus)) / sim_t,
        "first_frame_s": float(walls[0]),
        "median_frame_s": float(np.median(walls)),
        "max_frame_s": float(np.max(walls)),
        "warmup_frame_s": warmup_s,
        "nan_particles": nan,
        "neighbor_overflow": overflow,
        "series": {"T": T, "Z": Z, "mean_density_error": derr, "substeps": subs, "iterations": iters},
    }


# ----------------------------------------------------------------------------- case 2: hydrostatic, one step
def run_hydrostatic(point: dict, dt: float = 1.0e-3) -> dict:
    N = point["resolution"]
    b, info = hydrostatic_tank_2d(W=W_TANK, H=H_TANK, resolution=N)
    m = b.finalize("cpu")
    solver = nn.SolverNonlocalSPH(m, _config({k: v for k, v in point.items() if k != "density_feedback"},
                                             density_feedback=0.0))
    s0, s1 = m.state(), m.state()
    w0 = time.perf_counter()
    solver.step(s0, s1, None, None, dt)
    wall = time.perf_counter() - w0
    st = solver.stats()
    H, dx = info["H"], info["spacing"]
    q = s1.particle_q.numpy()
    z = m.particle_q.numpy()[:, 2]  # from rest: positions before the step (moved by < g dt^2 anyway)
    p = s1.sph.pressure.numpy()
    v = np.linalg.norm(s1.particle_qd.numpy(), axis=1)
    below = z < H - dx
    rel = np.abs(p[below] / (RHO * G * (H - z[below])) - 1.0)
    k = int(np.argmax(rel))
    idx = np.where(below)[0][k]
    return {
        "case": "hydrostatic_1step",
        "particles": solver.fluid_count,
        "spacing_m": dx,
        "hydro_p_err_max": float(rel.max()),
        "hydro_p_err_mean": float(rel.mean()),
        "hydro_p_err_worst_at": [float(q[idx, 0]), float(q[idx, 2])],
        "hydro_v_over_gdt": float(v.max() / (G * dt)),
        "hydro_v_over_gdt_below_top": float(v[below].max() / (G * dt)),
        "hydro_v_worst_at": [float(q[int(np.argmax(v)), 0]), float(q[int(np.argmax(v)), 2])],
        "hydro_iterations": st["pressure_iterations"],
        "hydro_substeps": st["substeps"],
        "hydro_wall_s_incl_compile": wall,
    }


# ----------------------------------------------------------------------------- sweep
def sweep_points(knobs: dict, base: dict, extra=()) -> list[tuple[str, dict]]:
    """(knob, point) for every value; the default point is listed once per knob but run once."""
    out = []
    for knob, values in knobs.items():
        for v in values:
            p = dict(base)
            p[knob] = v
            out.append((knob, p))
    for label, over in extra:
        out.append((label, dict(base, **over)))
    return out


def _knob_value(knob: str, p: dict):
    return p["support_ratio"] if knob.startswith("support_ratio") else p[knob]


def _key(p: dict) -> tuple:
    return tuple(sorted(p.items()))


COLS = [
    ("knob", "knob", "s"), ("value", "value", "g"), ("particles", "n", "d"), ("front_rms_percent", "front RMS %", ".2f"),
    ("mean_density_error_percent", "mean drho %", ".4f"), ("pressure_iterations", "CG iters", "d"),
    ("substeps", "substeps", "d"), ("wall_s", "wall s", ".2f"), ("wall_per_sim_s", "wall/sim-s", ".2f"),
    ("cpu_per_sim_s", "cpu/sim-s", ".2f"), ("hydro_p_err_max_percent", "hydro p err %", ".2f"),
    ("hydro_v_over_gdt", "hydro |v|/gdt", ".3g"),
]
CSV_COLS = [
    "knob", "value", "is_default", "resolution", "density_tolerance", "max_pressure_iterations", "cfl", "support_ratio",
    "max_neighbors", "relative_tolerance", "density_feedback", "boundary_clearance", "max_substeps",
    "cavitation_threshold", "redistribution", "particles", "spacing_m", "frames", "sim_time_s", "front_rms_percent", "front_mean_rel_percent",
    "mean_density_error", "mean_density_error_percent", "max_density_error", "pressure_iterations",
    "iterations_per_substep", "max_iterations_substep", "substeps", "wall_s", "wall_per_sim_s", "cpu_s",
    "cpu_per_sim_s", "first_frame_s", "median_frame_s", "max_frame_s", "warmup_frame_s", "nan_particles",
    "neighbor_overflow", "hydro_p_err_max", "hydro_p_err_max_percent", "hydro_p_err_mean", "hydro_v_over_gdt",
    "hydro_v_over_gdt_below_top", "hydro_iterations",
]
HYDRO_EXTRA_TOL = [1e-4, 1e-5, 1e-6]  # one-step check only: below the sweep's tightest tolerance
HYDRO_TIGHT_TOL = 1e-6  # the other knobs of the one-step check, at a tolerance where the solve does work
HYDRO_COLS = [
    ("resolution", "N", "d"), ("density_tolerance", "tolerance", "g"), ("particles", "n", "d"),
    ("hydro_iterations", "CG iters", "d"), ("hydro_p_err_max_percent", "max p err %", ".2f"),
    ("hydro_p_err_mean_percent", "mean p err %", ".3f"), ("hydro_v_over_gdt", "max |v|/gdt", ".3g"),
    ("hydro_v_over_gdt_below_top", "below top", ".3g"),
]
HYDRO_CSV = ["resolution", "density_tolerance", "particles", "spacing_m", "hydro_iterations", "hydro_p_err_max",
             "hydro_p_err_max_percent", "hydro_p_err_mean", "hydro_p_err_mean_percent", "hydro_v_over_gdt",
             "hydro_v_over_gdt_below_top"]


def _minor_label(v, _pos=None) -> str:
    """Label minor log ticks 2x and 5x a power of ten only."""
    if v <= 0:
        return ""
    mant = v / 10 ** math.floor(math.log10(v) + 1e-9)
    return f"{v:.3g}" if any(abs(mant - k) < 1e-6 for k in (2.0, 3.0, 5.0)) else ""


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.8))
    markers = {"density_tolerance": "o", "max_pressure_iterations": "s", "cfl": "^", "resolution": "D",
               "support_ratio": "v", "support_ratio, max_neighbors=40": "<", "relative_tolerance": "P"}
    specs = [("front_rms_percent", "front RMS vs Koshizuka & Oka [%]"),
             ("mean_density_error_percent", "mean density error [%]")]
    d0 = next((r for r in rows if r["is_default"]), None)
    for ax, (key, label) in zip(axes, specs):
        for knob in dict.fromkeys(r["knob"] for r in rows):
            rs = sorted((r for r in rows if r["knob"] == knob), key=lambda r: r["value"])
            x = [r["wall_per_sim_s"] for r in rs]
            y = [r[key] for r in rs]
            ax.plot(x, y, marker=markers.get(knob, "o"), ls="-", lw=0.8, ms=7, label=knob)
            for r, xi, yi in zip(rs, x, y):
                if r["is_default"] or (d0 is not None and abs(xi / d0["wall_per_sim_s"] - 1) < 0.02
                                       and abs(yi / d0[key] - 1) < 0.02):
                    continue  # the default, or a control run that lands on it
                txt = f"N={r['value']}" if knob == "resolution" else f"{r['value']:g}"
                ax.annotate(txt, (xi, yi), textcoords="offset points", xytext=(5, 4), fontsize=7)
        d = next((r for r in rows if r["is_default"]), None)
        if d is not None:
            ax.plot([d["wall_per_sim_s"]], [d[key]], "k*", ms=14, zorder=5,
                    label=f"default (tol {d['density_tolerance']:g}, iters {d['max_pressure_iterations']}, "
                          f"cfl {d['cfl']:g}, N {d['resolution']}, h/dx {d['support_ratio']:g})")
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis, vals in ((ax.xaxis, [r["wall_per_sim_s"] for r in rows]), (ax.yaxis, [r[key] for r in rows])):
            vals = [v for v in vals if v and v > 0]
            narrow = bool(vals) and math.log10(max(vals) / min(vals)) < 0.7
            axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
            axis.set_minor_formatter(ticker.FuncFormatter(
                (lambda v, _: f"{v:.3g}") if narrow else _minor_label))
        ax.set_xlabel("wall time per simulated second [s] (CPU, 1 thread, shared host)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=4, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: N=15 base, tolerance and resolution only")
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"), help="output folder")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--no-hydrostatic", action="store_true")
    ap.add_argument("--replot", metavar="JSON", help="only redraw the PNG from an earlier accuracy_cost.json")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if a.replot:
        import json

        d = json.loads(Path(a.replot).read_text())
        m = d["meta"]
        title = m.get("title") or (
            f"SolverNonlocalSPH accuracy vs cost: 2D K&O dam break to T = {m['T_end']:.2f}, one knob at a time around "
            f"Config(dimension=2), N = {m['default_point']['resolution']} ({m['date'][:10]}, CPU, "
            f"{m['cpu_count']} shared cores)")
        plot(d["rows"], out / "accuracy_cost.png", title)
        print(f"wrote {out / 'accuracy_cost.png'}")
        return 0
    knobs, base_n = (QUICK, QUICK_N) if a.quick else (FULL, DEFAULT_N)
    base = _defaults(base_n)
    frames = ko_frames(FPS)
    meta = machine_info()
    meta.update({"fps": FPS, "frames": frames, "T_end": frames / FPS * math.sqrt(2 * G / 0.146), "quick": a.quick,
                 "timing": "throwaway 1-frame warm-up solver first; then every frame of the run timed (step only)",
                 "default_point": base, "knobs": knobs})
    print(f"[accuracy_cost] {meta['date']}  {meta['cpu_model']} x{meta['cpu_count']}  warp {meta['warp']}  "
          f"newton {meta['newton']}  src {meta['newton_nonlocal_source_sha1']}  load {meta['loadavg_start']}",
          flush=True)
    print(f"[accuracy_cost] dam break: {frames} frames of 1/{FPS:g} s (to T = {meta['T_end']:.3f})", flush=True)

    cache_db, cache_hs = {}, {}
    rows = []
    extra = () if a.quick else FULL_EXTRA
    for knob, p in sweep_points(knobs, base, extra):
        k = _key(p)
        if k not in cache_db:
            print(f"  run {knob}={_knob_value(knob, p)} ...", end=" ", flush=True)
            cache_db[k] = run_dam_break(p, frames)
            r = cache_db[k]
            print(f"RMS {r['front_rms_percent']:.2f} %, drho {100 * r['mean_density_error']:.4f} %, "
                  f"{r['substeps']} substeps, {r['pressure_iterations']} iters, {r['wall_s']:.1f} s wall "
                  f"({r['cpu_s']:.1f} s cpu), load {loadavg()}", flush=True)
            if not a.no_hydrostatic:
                cache_hs[k] = run_hydrostatic(p)
        row = {"knob": knob, "value": _knob_value(knob, p), "is_default": p == base, **p}
        row.update({kk: vv for kk, vv in cache_db[k].items() if kk != "series"})
        row["mean_density_error_percent"] = 100.0 * row["mean_density_error"]
        if k in cache_hs:
            row.update(cache_hs[k])
            row["hydro_p_err_max_percent"] = 100.0 * row["hydro_p_err_max"]
        rows.append(row)

    hydro, hydro_knobs = [], []
    if not a.no_hydrostatic:
        # the tolerance x resolution grid of the one-step check, extended to tighter tolerances (cheap)
        tols = sorted(set(knobs.get("density_tolerance", [base["density_tolerance"]]) + HYDRO_EXTRA_TOL), reverse=True)
        for N in knobs.get("resolution", [base_n]):
            for tol in tols:
                p = dict(base, resolution=N, density_tolerance=tol)
                r = dict(p, **(cache_hs.get(_key(p)) or run_hydrostatic(p)))
                r["hydro_p_err_max_percent"] = 100.0 * r["hydro_p_err_max"]
                r["hydro_p_err_mean_percent"] = 100.0 * r["hydro_p_err_mean"]
                hydro.append(r)

        # the other knobs at a tolerance tight enough for the one-step solve to iterate at all
        for knob, values in knobs.items():
            if knob in ("density_tolerance", "density_feedback"):  # the one-step check runs without feedback
                continue
            for v in values:
                p = dict(base, density_tolerance=HYDRO_TIGHT_TOL)
                p[knob] = v
                r = dict(p, knob=knob, value=v, **run_hydrostatic(p))
                r["hydro_p_err_max_percent"] = 100.0 * r["hydro_p_err_max"]
                r["hydro_p_err_mean_percent"] = 100.0 * r["hydro_p_err_mean"]
                hydro_knobs.append(r)

    meta["loadavg_end"] = loadavg()
    meta["newton_nonlocal_source_sha1_end"] = source_fingerprint()
    if meta["newton_nonlocal_source_sha1_end"] != meta["newton_nonlocal_source_sha1"]:
        print("[accuracy_cost] WARNING: newton_nonlocal sources changed during the sweep", flush=True)
    print()
    table = print_table(rows, COLS)
    write_csv(out / "accuracy_cost.csv", rows, CSV_COLS)
    htable = ""
    if hydro:
        print("\none-step hydrostatic check (density_feedback = 0, dt = 1e-3 s from rest), tolerance x resolution:")
        htable = print_table(hydro, HYDRO_COLS)
        print(f"\none-step hydrostatic check, other knobs at density_tolerance = {HYDRO_TIGHT_TOL:g}:")
        htable += "\n\n" + print_table(hydro_knobs, [("knob", "knob", "s"), ("value", "value", "g")] + HYDRO_COLS[2:])
        write_csv(out / "accuracy_cost_hydrostatic.csv", hydro + hydro_knobs, ["knob", "value"] + HYDRO_CSV)
    meta["title"] = (f"SolverNonlocalSPH accuracy vs cost: 2D K&O dam break to T = {meta['T_end']:.2f}, one knob at a "
                     f"time around Config(dimension=2), N = {base_n} ({meta['date'][:10]}, CPU, "
                     f"{meta['cpu_count']} shared cores)")
    runs = [{"point": dict(k), **v} for k, v in cache_db.items()]
    write_json(out / "accuracy_cost.json", {"meta": meta, "rows": rows, "runs": runs, "hydrostatic": hydro, "hydrostatic_knobs": hydro_knobs,
                                            "table": table, "hydrostatic_table": htable})
    if not a.no_plot:
        plot(rows, out / "accuracy_cost.png", meta["title"])
    print(f"\nwrote {out / 'accuracy_cost.csv'}, {out / 'accuracy_cost.json'}"
          + ("" if a.no_plot else f", {out / 'accuracy_cost.png'}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
