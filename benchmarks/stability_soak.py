# SPDX-License-Identifier: Apache-2.0
"""Stability soak: the hard cases of the stability suite run longer and larger than CI can afford (issue 8).

Each case runs ``--seconds`` of simulated time at ``--scale`` times the test suite's resolution (particle count
``scale^dim`` times) and records per frame what the matching test asserts: NaN, the fastest particle, the total
mechanical energy against its start, the density error (SPH), tunnelling (particles outside their container or
inside a solid) and, for the cases that should settle, the residual motion. A case passes when every frame keeps
the bounds in ``BOUNDS`` (the tests' bounds, stated per case below); a failed bound is reported, not hidden.

Cases (tests they extend):

- ``sph_dam_break``: the default scene's flow, 3D dam break against the obstacle
  (``tests/stability/test_splash_energy.py``): E <= 1.05 E0, fastest <= 9.7 m/s, no particle through a wall or the
  floor (a particle outside the tank that was never above the walls' top); water that splashes over the walls
  (the surge's run-up reaches ~1.2 m, the walls are 0.8 m) is reported as overtopped, not as a failure.
- ``sph_tank``: card 2's tank (2D, W = 1 m, H = 0.5 m, 40 deep at scale 1) with ``redistribution = 0.3`` for
  20 sqrt(H/g) = 4.5 s (``tests/validation/test_hydrostatic_tank.py``): RMS speed <= 0.1 sqrt(gH), fastest <= 0.25
  sqrt(gH) (the bounded test; card 2's own band, 1e-3 sqrt(gH), is not met and is printed beside it).
- ``pd_stack``: a stiff block (100 MPa) on a soft one (0.1 MPa) on the ground
  (``tests/stability/test_peridynamics_hard_cases.py``): no interpenetration (gap >= 0.9 spacing), fastest <= 0.15 m/s.
- ``pd_cloth``: a cloth draped over a sphere: no particle inside the sphere, E <= 1.01 E0.
- ``sand_box``: grains at rest in a box (``tests/unit/test_granular.py``): fastest <= 5 mm/s after the first 0.5 s,
  largest displacement <= 0.5 spacing, no grain below the floor.

Prints a table, writes ``stability_soak.json`` (summaries and per-frame series) and ``stability_soak.png`` (with
matplotlib) under ``--out``. Progress every 10 % of each case.

    python3 benchmarks/stability_soak.py --device cuda:0 --scale 2 --seconds 10 --out out/benchmarks
    python3 benchmarks/stability_soak.py --cases pd_stack sand_box --seconds 2        # CPU, a few minutes
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np
import warp as wp

from _common import machine_info, print_table

G = 9.81


def _energy(mass, st, extra=0.0):
    q, v = st.particle_q.numpy(), st.particle_qd.numpy()
    return float(np.sum(mass * (0.5 * np.sum(v * v, axis=1) + G * q[:, 2]))) + extra


def _loop(name, frames, step, record):
    """Run ``frames`` frames of ``step()``, calling ``record(frame)`` after each; prints progress."""
    series, t0 = [], time.perf_counter()
    for f in range(frames):
        step()
        series.append(record(f))
        if (f + 1) % max(1, frames // 10) == 0:
            print(f"  {name}: frame {f + 1}/{frames}  {time.perf_counter() - t0:.1f} s", flush=True)
    return series, time.perf_counter() - t0


def case_sph_dam_break(device, scale, seconds):
    import newton_nonlocal as nn
    from newton_nonlocal.scenes import dam_break_3d

    b, info = dam_break_3d(spacing=0.04 / scale)
    m = b.finalize(device)
    mass = m.particle_mass.numpy()
    s = nn.SolverNonlocalSPH(m)
    st = [m.state(), m.state()]
    e0 = _energy(mass, st[0])
    X, Y, Z = info["tank"]
    bound_v = 2.0 * 2.0 * math.sqrt(G * 0.6)
    been_high = np.zeros(m.particle_count, dtype=bool)  # ever above the walls' top (may leave over them)

    def step():
        s.step(st[0], st[1], None, None, 1.0 / 30.0)
        st.reverse()

    def record(f):
        q, v = st[0].particle_q.numpy(), st[0].particle_qd.numpy()
        sts = s.stats()
        inside = (q[:, 0] > -0.01) & (q[:, 0] < X + 0.01) & (q[:, 1] > -0.01) & (q[:, 1] < Y + 0.01) & (q[:, 2] > -0.01)
        been_high[:] |= q[:, 2] > Z - 0.5 * info["spacing"]
        tunnelled = (~inside & ~been_high) | (q[:, 2] < -0.01)
        return dict(t=(f + 1) / 30.0, vmax=float(np.max(np.linalg.norm(v, axis=1))), energy=_energy(mass, st[0]) / e0,
                    nan=int(sts["nan_particles"]), density_error=float(sts["mean_density_error"]),
                    overtopped=int((~inside & been_high).sum()), tunnelled=int(tunnelled.sum()))

    series, wall = _loop("sph_dam_break", int(round(seconds * 30)), step, record)
    ok = all(r["nan"] == 0 and r["vmax"] <= bound_v and r["energy"] <= 1.05 and r["tunnelled"] == 0 for r in series)
    return dict(particles=m.particle_count, series=series, wall_s=wall, passed=ok,
                summary=dict(vmax=max(r["vmax"] for r in series), energy_max=max(r["energy"] for r in series),
                             overtopped=max(r["overtopped"] for r in series), tunnelled=max(r["tunnelled"] for r in series),
                             density_error_mean=float(np.mean([r["density_error"] for r in series]))),
                bounds=f"NaN 0, fastest <= {bound_v:.2f} m/s, E <= 1.05 E0, none through a wall or the floor (water that "
                       f"left over the {Z} m walls is counted as overtopped: the surge's run-up v^2 / 2g ~ 1.2 m exceeds them)")


def case_sph_tank(device, scale, seconds):
    import newton_nonlocal as nn
    from newton_nonlocal.scenes import hydrostatic_tank_2d

    b, info = hydrostatic_tank_2d(W=1.0, H=0.5, resolution=int(round(40 * scale)))
    m = b.finalize(device)
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, redistribution=0.3))
    st = [m.state(), m.state()]
    c = math.sqrt(G * info["H"])

    def step():
        s.step(st[0], st[1], None, None, 0.01)
        st.reverse()

    def record(f):
        q, v = st[0].particle_q.numpy(), np.linalg.norm(st[0].particle_qd.numpy(), axis=1)
        sts = s.stats()
        out = (q[:, 0] < 0.0) | (q[:, 0] > info["W"]) | (q[:, 2] < 0.0)
        return dict(t=(f + 1) * 0.01, vmax=float(v.max()) / c, vrms=float(np.sqrt(np.mean(v * v))) / c,
                    nan=int(sts["nan_particles"]), density_error=float(sts["mean_density_error"]),
                    outside=int(out.sum()))

    series, wall = _loop("sph_tank", int(round(seconds / 0.01)), step, record)
    ok = all(r["nan"] == 0 and r["vrms"] <= 0.1 and r["vmax"] <= 0.25 and r["outside"] == 0 for r in series)
    last = [r for r in series if r["t"] >= 0.5 * seconds]
    return dict(particles=m.particle_count, series=series, wall_s=wall, passed=ok,
                summary=dict(vmax=max(r["vmax"] for r in series), vrms_late=float(np.mean([r["vrms"] for r in last])),
                             card2_band=1e-3, outside_max=max(r["outside"] for r in series),
                             density_error_mean=float(np.mean([r["density_error"] for r in series]))),
                bounds="speeds in units of sqrt(gH): RMS <= 0.1, fastest <= 0.25 (card 2's band 1e-3 is not met)")


def _pd_record(s, st, t, extra):
    sts = s.stats()
    v = np.linalg.norm(st.particle_qd.numpy(), axis=1)
    return dict(t=t, vmax=float(v.max()), nan=int(sts["nan"]), **extra)


def case_pd_stack(device, scale, seconds):
    from newton_nonlocal.scenes import min_gap, stiff_on_soft_stack

    dx = 0.02 / scale
    m, s, a, bb = stiff_on_soft_stack(dx, device)
    st = [m.state(), m.state()]

    def step():
        s.step(st[0], st[1], None, None, 1.0 / 60.0)
        st.reverse()

    def record(f):
        x = st[0].particle_q.numpy()
        return _pd_record(s, st[0], (f + 1) / 60.0, dict(gap=min_gap(x, a, bb, dx), com_z=float(x[bb][:, 2].mean()),
                                                         contact_passes=s.stats()["contact_passes"]))

    series, wall = _loop("pd_stack", int(round(seconds * 60)), step, record)
    late = [r for r in series if r["t"] >= 1.0]
    ok = all(r["nan"] == 0 and r["gap"] >= 0.9 for r in series) and all(r["vmax"] <= 0.15 for r in late)
    return dict(particles=m.particle_count, series=series, wall_s=wall, passed=ok,
                summary=dict(gap_min=min(r["gap"] for r in series), vmax_late=max((r["vmax"] for r in late), default=0.0),
                             creep_last_s=abs(series[-1]["com_z"] - series[max(0, len(series) - 61)]["com_z"])),
                bounds="NaN 0, gap >= 0.9 spacing, fastest <= 0.15 m/s after 1 s")


def case_pd_cloth(device, scale, seconds):
    import newton_nonlocal as nn
    from newton_nonlocal.scenes import cloth_over_sphere

    m = cloth_over_sphere(0.02 / scale, device)
    mass = m.particle_mass.numpy()
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=20, substeps=2))
    st = [m.state(), m.state()]
    e0 = _energy(mass, st[0], s.elastic_energy(st[0]))

    def step():
        s.step(st[0], st[1], None, None, 1.0 / 60.0)
        st.reverse()

    def record(f):
        x = st[0].particle_q.numpy()
        e = _energy(mass, st[0], s.elastic_energy(st[0])) / e0
        return _pd_record(s, st[0], (f + 1) / 60.0, dict(energy=e, r_min=float(np.linalg.norm(x, axis=1).min()),
                                                         z_min=float(x[:, 2].min())))

    series, wall = _loop("pd_cloth", int(round(seconds * 60)), step, record)
    ok = all(r["nan"] == 0 and r["r_min"] > 0.1 and r["energy"] <= 1.01 and r["z_min"] > -0.12 for r in series)
    return dict(particles=m.particle_count, series=series, wall_s=wall, passed=ok,
                summary=dict(r_min=min(r["r_min"] for r in series), energy_max=max(r["energy"] for r in series),
                             vmax_last=series[-1]["vmax"]),
                bounds="NaN 0, nothing inside the sphere (r > 0.1 m) or the ground, E <= 1.01 E0")


def case_sand_box(device, scale, seconds):
    import newton_nonlocal as nn
    from newton_nonlocal.scenes import sand_in_box

    dx = 0.01 / scale
    m = sand_in_box(dx, device)
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(substeps=4, solver="cg",
                                                                                 iterations=10))
    q0 = m.particle_q.numpy()
    st = [m.state(), m.state()]

    def step():
        s.step(st[0], st[1], None, None, 1.0 / 60.0)
        st.reverse()

    def record(f):
        q = st[0].particle_q.numpy()
        return _pd_record(s, st[0], (f + 1) / 60.0, dict(disp=float(np.linalg.norm(q - q0, axis=1).max()) / dx,
                                                         z_min=float(q[:, 2].min())))

    series, wall = _loop("sand_box", int(round(seconds * 60)), step, record)
    late = [r for r in series if r["t"] > 0.5]
    ok = all(r["nan"] == 0 and r["disp"] <= 0.5 and r["z_min"] > 0.0 for r in series) and \
        all(r["vmax"] <= 5e-3 for r in late)
    return dict(particles=m.particle_count, series=series, wall_s=wall, passed=ok,
                summary=dict(disp_max=max(r["disp"] for r in series),
                             vmax_late=max((r["vmax"] for r in late), default=0.0)),
                bounds="NaN 0, displacement <= 0.5 spacing, none below the floor, fastest <= 5 mm/s after 0.5 s")


CASES = {"sph_dam_break": case_sph_dam_break, "sph_tank": case_sph_tank, "pd_stack": case_pd_stack,
         "pd_cloth": case_pd_cloth, "sand_box": case_sand_box}
PLOT_KEY = {"sph_dam_break": ("energy", "E / E0"), "sph_tank": ("vrms", "RMS |v| / sqrt(gH)"),
            "pd_stack": ("vmax", "fastest [m/s]"), "pd_cloth": ("energy", "E / E0"), "sand_box": ("vmax", "fastest [m/s]")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--scale", type=float, default=1.0, help="resolution factor over the tests' (particles x scale^dim)")
    ap.add_argument("--seconds", type=float, default=None, help="simulated seconds per case (default: 4.5 for "
                    "sph_tank, 4 for the others)")
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    ap.add_argument("--out", default=os.environ.get("OUT", "out/benchmarks"))
    args = ap.parse_args()
    dev = wp.get_device(args.device)
    os.makedirs(args.out, exist_ok=True)
    info = machine_info()
    info["device"] = f"{dev.alias} ({dev.name})"
    print(f"stability soak on {info['device']}, scale {args.scale}")
    results = {}
    for name in args.cases:
        secs = args.seconds if args.seconds is not None else (4.5 if name == "sph_tank" else 4.0)
        print(f"{name}: {secs} s", flush=True)
        r = CASES[name](dev.alias, args.scale, secs)
        r["seconds"] = secs
        results[name] = r
        with open(os.path.join(args.out, "stability_soak.json"), "w") as fh:  # after each case: a cut-off run keeps it
            json.dump(dict(machine=info, scale=args.scale, results=results), fh, indent=1)
        print(f"  {name}: {'bounds kept' if r['passed'] else 'BOUNDS NOT KEPT'}, {r['wall_s']:.1f} s wall", flush=True)
    rows = [dict(case=k, particles=r["particles"], seconds=r["seconds"], wall=r["wall_s"],
                 passed="yes" if r["passed"] else "NO",
                 summary=", ".join(f"{a} {b:.4g}" for a, b in r["summary"].items())) for k, r in results.items()]
    print_table(rows, [("case", "case", "s"), ("particles", "particles", "d"), ("seconds", "sim s", ".1f"),
                       ("wall", "wall s", ".1f"), ("passed", "bounds kept", "s"), ("summary", "summary", "s")])
    for k, r in results.items():
        print(f"  {k}: {r['bounds']}")
    with open(os.path.join(args.out, "stability_soak.json"), "w") as fh:
        json.dump(dict(machine=info, scale=args.scale, results=results), fh, indent=1)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no plot (pip install -e '.[plots]')")
        return
    fig, axes = plt.subplots(1, len(results), figsize=(3.2 * len(results), 2.8), squeeze=False)
    for ax, (k, r) in zip(axes[0], results.items()):
        key, label = PLOT_KEY[k]
        ax.plot([p["t"] for p in r["series"]], [p[key] for p in r["series"]])
        ax.set_title(f"{k} ({r['particles']})", fontsize=8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label, fontsize=8)
    fig.suptitle(f"stability soak, {info['device']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "stability_soak.png"), dpi=110)
    print(f"wrote {args.out}/stability_soak.json and .png")


if __name__ == "__main__":
    main()
