# SPDX-License-Identifier: Apache-2.0
"""Side by side on one cloth scene: SolverProjectivePeridynamics vs Newton's SolverVBD and SolverXPBD (same process).

XPBD: see ``--xpbd``.

Scene: a strip W x L = 0.2 x 0.6 m, spacing 2 cm (11 x 31 = 341 particles), thickness t = 1 mm, rho = 300 kg/m^3,
E = 1e5 Pa (E t = 100 N/m), hanging from its pinned top edge under gravity for ``--seconds`` (default 3 s) at 60
frames/s, 10 substeps x 10 iterations per frame for every solver. Reference: the static membrane strain of a
hanging strip, eps(z) = rho g (L - s) / E at depth s below the pin (uniaxial, Poisson contraction neglected),
averaged over the three top spacings. Error = |eps - eps_ref| / eps_ref; cost = wall time per simulated second
(CPU here; ratios are what transfers).

Material mapping for the peers (stated, not tuned): VBD's StVK membrane gets tri_ke = mu t, tri_ka = lambda t
(plane stress, nu = 0.2); XPBD gets springs with spring_ke = E t (structural springs of a square grid carry E t
per unit width; its shear/bend springs stiffen it further).

    python3 benchmarks/pd_peers_cloth.py [--seconds 3] [--out out/benchmarks] [--docs]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json  # noqa: E402

import warp as wp  # noqa: E402

import newton  # noqa: E402
import newton_nonlocal as nn  # noqa: E402

W, L, DX, T_THICK, RHO, E, NU = 0.2, 0.6, 0.02, 1e-3, 300.0, 1e5, 0.2
NX, NY = int(round(W / DX)), int(round(L / DX))
Z_TOP = 1.0


def strain_top(q: np.ndarray, rows: np.ndarray) -> float:
    """Mean strain of the three top spacings, from per-row mean heights (rows[k] = particle ids of row k, top 0)."""
    z = np.array([q[r, 2].mean() for r in rows[:4]])
    return float(np.mean((z[:-1] - z[1:]) / DX - 1.0))


def reference() -> float:
    return float(np.mean([RHO * 9.81 * (L - (k + 0.5) * DX) / E for k in range(3)]))


def run_ours(seconds):
    mat = nn.ElasticMaterial(youngs_modulus=E, poisson_ratio=NU, density=RHO, damping=0.01, deviatoric_fraction=0.05)
    b = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81))
    rot = wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), 0.5 * np.pi)
    r = np.array(list(nn.add_cloth_grid(b, center=(0.0, 0.0, Z_TOP - 0.5 * L), size=(W, L), spacing=DX,
                                         thickness=T_THICK, material=mat, rotation=rot)))
    q0 = np.array(b.particle_q)
    zs = np.round((Z_TOP - q0[r, 2]) / DX).astype(int)
    rows = [r[zs == k] for k in range(NY + 1)]
    nn.pin_particles(b, rows[0])
    m = b.finalize("cpu")
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(iterations=10, substeps=10))
    return m, s, rows, lambda s0, s1, dt: s.step(s0, s1, None, None, dt)


def _newton_cloth(kind):
    b = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81))
    mu = E / (2 * (1 + NU)) * T_THICK
    lam = E * NU / (1 - NU * NU) * T_THICK
    mass = RHO * DX * DX * T_THICK
    params = dict(pos=wp.vec3(-0.5 * W, 0.0, Z_TOP - L), rot=wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), 0.5 * np.pi),
                  vel=wp.vec3(0.0), dim_x=NX, dim_y=NY, cell_x=DX, cell_y=DX, mass=mass, fix_top=True,
                  particle_radius=0.5 * DX)
    if kind == "vbd":
        b.add_cloth_grid(**params, tri_ke=mu, tri_ka=lam, tri_kd=1e-2 * mu, edge_ke=1e-6)
        b.color(include_bending=True)
    else:
        b.add_cloth_grid(**params, add_springs=True, spring_ke=E * T_THICK, spring_kd=0.1, edge_ke=1e-6)
    m = b.finalize("cpu")
    q0 = m.particle_q.numpy()
    zs = np.round((Z_TOP - q0[:, 2]) / DX).astype(int)
    rows = [np.where(zs == k)[0] for k in range(NY + 1)]
    if kind == "vbd":
        solver = newton.solvers.SolverVBD(m, iterations=10)
    else:
        solver = newton.solvers.SolverXPBD(m, iterations=10)
    ctrl = m.control()

    def step(s0, s1, dt):
        h = dt / 10
        a, c = s0, s1
        for _ in range(10):
            a.clear_forces()
            solver.step(a, c, ctrl, None, h)
            a, c = c, a
        if a is not s1:
            wp.copy(s1.particle_q, a.particle_q)
            wp.copy(s1.particle_qd, a.particle_qd)

    return m, solver, rows, step


def measure(name, maker, seconds):
    m, _, rows, step = maker()
    s0, s1 = m.state(), m.state()
    step(s0, s1, 1 / 60)  # warm (compile)
    m, _, rows, step = maker()
    s0, s1 = m.state(), m.state()
    frames = int(round(seconds * 60))
    t = time.perf_counter()
    for _ in range(frames):
        step(s0, s1, 1 / 60)
        s0, s1 = s1, s0
    wall = time.perf_counter() - t
    q = s0.particle_q.numpy()
    eps = strain_top(q, rows)
    ref = reference()
    return {"solver": name, "particles": m.particle_count, "strain_top": eps, "strain_ref": ref,
            "relative_error": abs(eps - ref) / ref, "wall_s_per_sim_s": wall / seconds,
            "max_speed_end": float(np.abs(s0.particle_qd.numpy()).max()), "finite": bool(np.all(np.isfinite(q)))}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", default="out/benchmarks")
    ap.add_argument("--docs", action="store_true")
    ap.add_argument("--xpbd", action="store_true", help=(
        "also run SolverXPBD with springs; off by default: with this set-up it diverged (speeds at Newton's 1e5 m/s "
        "cap within 1 s for spring_kd 0 and 1e-3, with and without triangle terms), so it is not reported until "
        "the set-up is understood"))
    a = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    rows = [measure("SolverProjectivePeridynamics", lambda: run_ours(a.seconds), a.seconds),
            measure("SolverVBD", lambda: _newton_cloth("vbd"), a.seconds)]
    if a.xpbd:
        rows.append(measure("SolverXPBD (springs)", lambda: _newton_cloth("xpbd"), a.seconds))
    base = rows[0]["wall_s_per_sim_s"]
    for r in rows:
        r["time_ratio_vs_ours"] = r["wall_s_per_sim_s"] / base
    print_table(rows, [("solver", "solver", "s"), ("particles", "n", "d"), ("strain_top", "strain", ".4f"),
                       ("strain_ref", "ref", ".4f"), ("relative_error", "error", ".3f"),
                       ("wall_s_per_sim_s", "wall s/sim s", ".3f"), ("time_ratio_vs_ours", "time / ours", ".2f"),
                       ("max_speed_end", "|v|max end", ".4f")])
    out = Path(a.out)
    write_json(out / "pd_peers_cloth.json", {"machine": machine_info(), "rows": rows})
    write_csv(out / "pd_peers_cloth.csv", rows, list(rows[0].keys()))
    if a.docs:
        (REPO_ROOT / "docs" / "data").mkdir(parents=True, exist_ok=True)
        shutil.copy(out / "pd_peers_cloth.csv", REPO_ROOT / "docs" / "data" / "pd_peers_cloth.csv")


if __name__ == "__main__":
    main()
