"""SolverNonlocalSPH vs SPlisHSPlasH DFSPH on the same machine (driver: benchmarks/peers/splishsplash.py).

Case A, 2D Koshizuka & Oka dam break (card 1a) at a/25: SPlisHSPlasH particle radius L/50 = 0.00292 m
(spacing 2r = L/25), DFSPH maxError 0.05 %, one OpenMP thread; ours ``dam_break_2d(resolution=25)`` (same
spacing), Config(dimension=2, density_tolerance=5e-4). Both run to the first 1/200 s frame at or past
T = t sqrt(2g/L) = 3.1 (t = 0.27 s); the front (rightmost particle centre within one spacing of the floor) is
sampled every 1/200 s and scored against the bundled K&O table with the same function for both.

Case B, SPlisHSPlasH's bundled 3D DamBreakModel (6,859 particles at r = 0.025, 1 s): its geometry is read from
the scene JSON that the driver writes (UnitBox container: translation/scale; fluid block: start/end/translation,
sampled by SPlisHSPlasH from start + 2r to end - 2r in steps of 2r) and rebuilt on a newton.ModelBuilder with
Z up: (x, y, z)_SPlisHSPlasH -> (x, -z, y)_Newton. Our fluid box gets the same particle centres (6,859
particles, spacing 0.05), the container becomes a ground plane plus static box walls (and a lid) on the box
faces. Viscosity: ``--viscosity match`` (default) gives our fluid mu = rho0 * nu with the scene's Standard
viscosity nu (0.01 m^2/s); ``water`` uses mu = 1e-3 Pa s. Ours: density_tolerance 5e-4, 60 frames/s.

Timing, ours: a throwaway solver is stepped one frame first (kernel compile/load), then every frame is timed
(``solver.step`` only). SPlisHSPlasH: the driver's ``wall_s`` (stepping only; step 1, which shares its interval
with the boundary volume-map build/load, is left out). Warp runs CPU kernels on one thread; the peer runs with
OMP_NUM_THREADS=1 (``--peer-threads`` to change).

    python3 benchmarks/peers_side_by_side.py                 # both cases
    python3 benchmarks/peers_side_by_side.py --case A        # 2D only
    python3 benchmarks/peers_side_by_side.py --case B --sim-time 0.5

Writes <out>/peers.json and <out>/peers.csv (default out/benchmarks).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    REPO_ROOT,
    G,
    KO_L,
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

import newton  # noqa: E402
import newton_nonlocal as nn  # noqa: E402
from benchmarks.peers.splishsplash import run_splishsplash  # noqa: E402

wp.config.log_level = wp.LOG_WARNING


# ----------------------------------------------------------------------------- ours: generic timed run
def _timed_run(build, cfg: nn.SolverNonlocalSPH.Config, frames: int, fps: float, frame_cb=None) -> dict:
    """Warm-up solver (1 frame, thrown away), then ``frames`` timed frames of 1/fps on a fresh model."""
    m = build()
    w = nn.SolverNonlocalSPH(m, cfg)
    a0, a1 = m.state(), m.state()
    t0 = time.perf_counter()
    w.step(a0, a1, None, None, 1.0 / fps)
    w.stats()
    warm = time.perf_counter() - t0
    del w, a0, a1, m

    m = build()
    solver = nn.SolverNonlocalSPH(m, cfg)
    s0, s1 = m.state(), m.state()
    if frame_cb:
        frame_cb(0, 0.0, s0)
    walls, cpus, derr, subs, iters, itmax = [], [], [], [], [], []
    nan = overflow = 0
    dmax = 0.0
    for k in range(frames):
        c0, w0 = time.process_time(), time.perf_counter()
        solver.step(s0, s1, None, None, 1.0 / fps)
        wp.synchronize_device("cpu")
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
        s0, s1 = s1, s0
        st = solver.stats()
        derr.append(st["mean_density_error"])
        dmax = max(dmax, st["max_density_error"])
        subs.append(st["substeps"])
        iters.append(st["pressure_iterations"])
        itmax.append(st["max_pressure_iterations"])
        nan = max(nan, st["nan_particles"])
        overflow = max(overflow, st["neighbor_overflow"])
        if frame_cb:
            frame_cb(k + 1, (k + 1) / fps, s0)
    sim_t = frames / fps
    wall = float(np.sum(walls))
    return {
        "solver": "SolverNonlocalSPH",
        "particles": solver.fluid_count,
        "spacing_m": solver.spacing,
        "frames": frames,
        "fps": fps,
        "sim_time_s": sim_t,
        "timed_sim_s": sim_t,
        "wall_s": wall,
        "wall_per_sim_s": wall / sim_t,
        "cpu_s": float(np.sum(cpus)),
        "cpu_per_sim_s": float(np.sum(cpus)) / sim_t,
        "warmup_frame_s": warm,
        "first_frame_s": float(walls[0]),
        "median_frame_s": float(np.median(walls)),
        "max_frame_s": float(np.max(walls)),
        "mean_density_error": float(np.mean(derr)),
        "density_error_max": float(np.max(derr)),       # largest per-frame mean (as the peer's)
        "density_error_particle_max": dmax,             # worst single particle (as the peer's)
        "substeps": int(np.sum(subs)),
        "pressure_iterations": int(np.sum(iters)),
        "iterations_per_substep": float(np.sum(iters) / max(np.sum(subs), 1)),
        "max_iterations_substep": int(np.max(itmax)),
        "nan_particles": nan,
        "neighbor_overflow": overflow,
        "threads": 1,
        "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
        "final_q": s0.particle_q.numpy(),
    }


# ----------------------------------------------------------------------------- case A
def case_a(peer_threads: int, tol: float, max_error: float) -> list[dict]:
    from newton_nonlocal.scenes import dam_break_2d, front_position

    fps, N = 200.0, 25
    frames = ko_frames(fps)
    t_end = frames / fps
    r = KO_L / (2 * N)  # = L/50 = 0.00292
    print(f"[A] SPlisHSPlasH DFSPH r = {r:.5f}, maxError {max_error} %, stopAt {t_end + 0.5 / fps:g} s, "
          f"{peer_threads} thread(s)",
          flush=True)
    # SPlisHSPlasH stops once its summed dt reaches stopAt, which can land a hair short of t_end (and then the
    # t_end front sample, needed for the T = 3.096 table point, is missing): ask for half a frame more.
    peer = run_splishsplash("dambreak_ko_2d", particle_radius=r, max_error_percent=max_error,
                            stop_at=t_end + 0.5 / fps,
                            threads=peer_threads, sample_dt=1.0 / fps, method="DFSPH")
    sT = math.sqrt(2 * G / KO_L)
    front = [(t, x) for t, x in peer["front"]]
    ko_p = ko_rms([t * sT for t, _ in front], [x / KO_L for _, x in front])

    print(f"[A] ours resolution {N}, density_tolerance {tol:g}, {frames} frames of 1/{fps:g} s", flush=True)
    dx = KO_L / N
    TZ = []

    def cb(k, t, s):
        TZ.append((t * sT, front_position(s.particle_q.numpy(), dx) / KO_L))

    ours = _timed_run(lambda: dam_break_2d(resolution=N)[0].finalize("cpu"),
                      nn.SolverNonlocalSPH.Config(dimension=2, density_tolerance=tol), frames, fps, cb)
    ours.pop("final_q")
    ko_o = ko_rms([a for a, _ in TZ], [b for _, b in TZ])
    ours.update({"case": "A: 2D K&O dam break a/25", "front_rms_percent": ko_o["rms_rel_percent"],
                 "front_mean_rel_percent": ko_o["mean_rel_percent"], "ko_points": ko_o["points"],
                 "ko_n_points": ko_o["n_points"], "front_TZ": TZ, "setting": f"density_tolerance={tol:g}"})
    peer_row = _peer_row(peer, "A: 2D K&O dam break a/25", f"DFSPH maxError={max_error}%")
    peer_row.update({"front_rms_percent": ko_p["rms_rel_percent"], "front_mean_rel_percent": ko_p["mean_rel_percent"],
                     "ko_points": ko_p["points"], "ko_n_points": ko_p["n_points"],
                     "front_TZ": [(t * sT, x / KO_L) for t, x in front]})
    for row in (ours, peer_row):
        if row["ko_n_points"] != 8:
            print(f"[A] WARNING: {row['solver']} front scored at {row['ko_n_points']} of 8 table points", flush=True)
    return [ours, peer_row]


def _peer_row(p: dict, case: str, setting: str) -> dict:
    keep = ("n_particles", "steps", "sim_time", "timed_sim_s", "wall_s", "wall_per_sim_s", "mean_density_error",
            "density_error_max", "density_error_particle_max", "dt_min", "dt_max", "mean_pressure_iterations",
            "mean_divergence_iterations", "init_and_first_step_s", "volume_map", "threads", "omp_wait_policy",
            "version", "step_wall_stats_s", "effective", "scene_file", "particle_radius", "max_error_percent")
    row = {k: p.get(k) for k in keep}
    row.update({"solver": f"SPlisHSPlasH {p.get('version')} DFSPH", "case": case, "setting": setting,
                "particles": p["n_particles"], "sim_time_s": p["sim_time"], "substeps": p["steps"],
                "spacing_m": 2 * p["particle_radius"],
                "iterations_per_substep": p.get("mean_pressure_iterations")})
    return row


# ----------------------------------------------------------------------------- case B
def _spl_to_newton(v) -> np.ndarray:
    """SPlisHSPlasH (x, y up, z) -> Newton (x, y, z up): a +90 degree rotation about x."""
    x, y, z = v
    return np.array([x, -z, y], dtype=float)


def model_geometry(scene_file: str) -> dict:
    """Container and fluid block of the DamBreakModel scene JSON, in SPlisHSPlasH coordinates."""
    sc = json.loads(Path(scene_file).read_text())
    r = float(sc["Configuration"]["particleRadius"])
    rb = sc["RigidBodies"][0]
    if not (rb.get("isWall") and rb.get("mapInvert") and Path(rb["geometryFile"]).name == "UnitBox.obj"):
        raise ValueError(f"unexpected container in {scene_file}: {rb}")
    rot = rb.get("rotationAngle", 0.0)
    if rot:
        raise ValueError(f"container rotated by {rot}; not handled")
    c, s = np.array(rb["translation"], float), np.array(rb["scale"], float)
    fb = sc["FluidBlocks"][0]
    tr, sca = np.array(fb["translation"], float), np.array(fb.get("scale", [1, 1, 1]), float)
    start, end = np.array(fb["start"], float) * sca + tr, np.array(fb["end"], float) * sca + tr
    # SPlisHSPlasH samples a block (denseMode 0) from start + 2r to end - 2r in steps of 2r
    first, last = start + 2 * r, end - 2 * r
    counts = np.round((last - first) / (2 * r)).astype(int) + 1
    return {"particle_radius": r, "box_lo": c - 0.5 * s, "box_hi": c + 0.5 * s, "fluid_first": first,
            "fluid_last": last, "counts": counts, "n_expected": int(np.prod(counts)),
            "viscosity_method": sc["Materials"][0].get("viscosityMethod"),
            "viscosity_nu": float(sc["Materials"][0].get("Standard viscosity", {}).get("viscosity", 0.0)),
            "density0": float(sc["Materials"][0].get("density0", 1000.0))}


def build_model_scene(geo: dict, viscosity: str):
    dx = 2 * geo["particle_radius"]
    lo_s, hi_s = geo["box_lo"], geo["box_hi"]
    a, b = _spl_to_newton(lo_s), _spl_to_newton(hi_s)
    lo, hi = np.minimum(a, b), np.maximum(a, b)          # Newton container
    fa, fb = _spl_to_newton(geo["fluid_first"]), _spl_to_newton(geo["fluid_last"])
    flo, fhi = np.minimum(fa, fb) - 0.5 * dx, np.maximum(fa, fb) + 0.5 * dx  # cell-centred box, same centres
    mu = geo["density0"] * geo["viscosity_nu"] if viscosity == "match" else 1.0e-3
    mat = nn.FluidMaterial(density=geo["density0"], viscosity=mu, name=f"water({viscosity})")

    def build():
        bld = newton.ModelBuilder()
        nn.add_fluid_box(bld, lower=tuple(flo), upper=tuple(fhi), spacing=dx, material=mat)
        bld.add_ground_plane()  # z = 0 = the container floor (lo[2])
        assert abs(lo[2]) < 1e-9, lo
        t = 0.05
        ctr, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        for axis in (0, 1):
            for side, face in ((-1, lo[axis]), (1, hi[axis])):
                cen = ctr.copy()
                cen[axis] = face + side * t
                h = half + 2 * t
                h[axis] = t
                bld.add_shape_box(-1, xform=wp.transform(tuple(cen), wp.quat_identity()), hx=h[0], hy=h[1], hz=h[2],
                                  label=f"wall_{'xy'[axis]}{'01'[side > 0]}")
        lid = ctr.copy()
        lid[2] = hi[2] + t
        bld.add_shape_box(-1, xform=wp.transform(tuple(lid), wp.quat_identity()), hx=half[0] + 2 * t,
                          hy=half[1] + 2 * t, hz=t, label="lid")
        return bld.finalize("cpu")

    info = {"container_newton": [lo.tolist(), hi.tolist()], "fluid_box_newton": [flo.tolist(), fhi.tolist()],
            "spacing": dx, "mu_Pa_s": mu, "viscosity": viscosity}
    return build, info


def case_b(peer_threads: int, tol: float, max_error: float, sim_time: float, viscosity: str,
           max_neighbors: int | None = None) -> list[dict]:
    r = 0.025
    print(f"[B] SPlisHSPlasH DamBreakModel r = {r}, maxError {max_error} %, stopAt {sim_time} s, "
          f"{peer_threads} thread(s)", flush=True)
    peer = run_splishsplash("dambreak_model", particle_radius=r, max_error_percent=max_error, stop_at=sim_time,
                            threads=peer_threads, method="DFSPH")
    geo = model_geometry(peer["scene_file"])
    build, info = build_model_scene(geo, viscosity)
    fps = 60.0
    frames = int(round(sim_time * fps))
    print(f"[B] ours: geometry from {Path(peer['scene_file']).name}: container {info['container_newton']}, fluid "
          f"{info['fluid_box_newton']}, mu {info['mu_Pa_s']:g} Pa s; {frames} frames of 1/{fps:g} s", flush=True)
    ours = _timed_run(build, nn.SolverNonlocalSPH.Config(dimension=3, density_tolerance=tol,
                                                         max_neighbors=max_neighbors), frames, fps)
    q = ours.pop("final_q")
    ours.update({"case": "B: 3D DamBreakModel", "setting": f"density_tolerance={tol:g}, mu={info['mu_Pa_s']:g} Pa s"
                 + (f", max_neighbors={max_neighbors}" if max_neighbors else ""),
                 "geometry": info, "peer_geometry": {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                                     for k, v in geo.items()},
                 "final_bounds": [q.min(axis=0).tolist(), q.max(axis=0).tolist()]})
    if ours["particles"] != geo["n_expected"] or peer["n_particles"] != geo["n_expected"]:
        print(f"[B] WARNING: particle counts ours {ours['particles']}, peer {peer['n_particles']}, "
              f"expected {geo['n_expected']}", flush=True)
    return [ours, _peer_row(peer, "B: 3D DamBreakModel", f"DFSPH maxError={max_error}%, nu={geo['viscosity_nu']:g}")]


# ----------------------------------------------------------------------------- report
COLS = [("case", "case", "s"), ("solver", "solver", "s"), ("particles", "particles", "d"),
        ("sim_time_s", "sim s", ".3f"), ("substeps", "steps", "d"), ("iterations_per_substep", "iters/step", ".1f"),
        ("wall_s", "wall s", ".2f"), ("wall_per_sim_s", "wall/sim-s", ".2f"),
        ("mean_density_error_percent", "mean drho %", ".4f"), ("front_rms_percent", "front RMS %", ".2f")]
RATIO_COLS = [("case", "case", "s"), ("wall_per_sim_s", "wall/sim-s ours/peer", ".2f"),
              ("mean_density_error", "mean drho ours/peer", ".2f"), ("front_rms_percent", "front RMS ours/peer", ".3f"),
              ("substeps", "steps ours/peer", ".2f")]
CSV_COLS = ["case", "solver", "setting", "particles", "spacing_m", "sim_time_s", "timed_sim_s", "substeps",
            "iterations_per_substep", "wall_s", "wall_per_sim_s", "cpu_per_sim_s", "mean_density_error",
            "mean_density_error_percent", "density_error_max", "density_error_particle_max", "neighbor_overflow",
            "front_rms_percent", "front_mean_rel_percent",
            "ko_n_points", "threads", "ratio_wall_per_sim_s", "ratio_mean_density_error", "ratio_front_rms"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", choices=["A", "B", "both"], default="both")
    ap.add_argument("--out", default=str(REPO_ROOT / "out" / "benchmarks"))
    ap.add_argument("--peer-threads", type=int, default=1)
    ap.add_argument("--tolerance", type=float, default=5e-4, help="our density_tolerance (default 5e-4)")
    ap.add_argument("--max-error", type=float, default=0.05, help="DFSPH maxError [%%] (default 0.05)")
    ap.add_argument("--sim-time", type=float, default=1.0, help="case B simulated time [s] (default 1)")
    ap.add_argument("--viscosity", choices=["match", "water"], default="match", help="case B: our fluid viscosity")
    ap.add_argument("--max-neighbors", type=int, default=None,
                    help="case B: our neighbour capacity (default: the solver's, 48 in 3D)")
    ap.add_argument("--name", default=None, help="output file stem (default peers, or peers_A / peers_B)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    meta = machine_info()
    meta.update({"peer_threads": a.peer_threads, "our_threads": 1, "tolerance": a.tolerance,
                 "max_error_percent": a.max_error,
                 "timing": "ours: throwaway 1-frame warm-up solver, then every frame timed (step only); "
                           "peer: driver wall_s (stepping, first step excluded)"})
    print(f"[peers] {meta['date']}  {meta['cpu_model']} x{meta['cpu_count']}  warp {meta['warp']}  "
          f"src {meta['newton_nonlocal_source_sha1']}  load {meta['loadavg_start']}", flush=True)
    rows = []
    if a.case in ("A", "both"):
        rows += case_a(a.peer_threads, a.tolerance, a.max_error)
    if a.case in ("B", "both"):
        rows += case_b(a.peer_threads, a.tolerance, a.max_error, a.sim_time, a.viscosity, a.max_neighbors)
    ratios = []
    for i in range(0, len(rows), 2):
        o, p = rows[i], rows[i + 1]
        o["mean_density_error_percent"] = 100 * o["mean_density_error"]
        p["mean_density_error_percent"] = 100 * p["mean_density_error"]
        rt = {"case": o["case"]}
        for k in ("wall_per_sim_s", "mean_density_error", "front_rms_percent", "substeps"):
            if o.get(k) is not None and p.get(k):
                rt[k] = o[k] / p[k]
        if "substeps" in rt:
            rt["substeps"] = (o["substeps"] / o["sim_time_s"]) / (p["substeps"] / p["sim_time_s"])
        o["ratio_wall_per_sim_s"] = rt.get("wall_per_sim_s")
        o["ratio_mean_density_error"] = rt.get("mean_density_error")
        o["ratio_front_rms"] = rt.get("front_rms_percent")
        ratios.append(rt)
    meta["loadavg_end"] = loadavg()
    meta["newton_nonlocal_source_sha1_end"] = source_fingerprint()
    print()
    table = print_table(rows, COLS)
    print("\nratios (ours / peer; steps = steps per simulated second):")
    rtable = print_table(ratios, RATIO_COLS)
    name = a.name or ("peers" if a.case == "both" else f"peers_{a.case}")
    write_csv(out / f"{name}.csv", rows, CSV_COLS)
    write_json(out / f"{name}.json", {"meta": meta, "rows": rows, "ratios": ratios, "table": table,
                                      "ratio_table": rtable})
    print(f"\nwrote {out / (name + '.csv')}, {out / (name + '.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
