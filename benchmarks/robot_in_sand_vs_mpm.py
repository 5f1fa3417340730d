# SPDX-License-Identifier: Apache-2.0
"""Robot in sand, side by side: our SolverProjectivePeridynamics against Newton's SolverImplicitMPM (issue 6).

Scene: ``examples/scenes/robot_in_sand.usda`` (Newton's ant, 45.5 kg, 8 driven revolute joints holding their
authored targets, Featherstone with 4 substeps per frame, dropped 2 cm onto a 16 cm bed of cohesionless sand,
phi = 30 deg, 1600 kg/m^3, in a 1.6 m box; 240 frames per second). The robot only stands: it lands, sinks and
settles. Three runs, same robot, same grain positions and masses, same frame rate:

* ``ours lagged``: the USD player (``newton_nonlocal.usd.SceneRunner``: two models, the lagged loop), the scene's
  peridynamics settings (Drucker-Prager ``PlasticMaterial`` E = 3.5e5 Pa, ``cg`` x 10 per step);
* ``ours coupler``: the same solver inside Newton's ``SolverCoupledProxy`` on one model
  (``newton_nonlocal.couple_with_rigid``, 2 proxy passes, docs/peridynamics.md "Newton's couplers");
* ``MPM coupler``: Newton's ``SolverImplicitMPM`` inside the same coupler, set up as Newton's own
  ``examples/multiphysics/example_mujoco_mpm_coupled_solver.py`` does (in-place entry, 1 proxy pass, mass scale 1;
  Featherstone instead of MuJoCo, which is not installed here): the same particle positions and masses, radius half
  the spacing, ``mpm:friction`` = 0.693 (the same Drucker-Prager cone as ours, benchmarks/pd_vs_mpm_column.py),
  voxel = ``--voxel-scale`` x the grain spacing, every other setting MPM's default.

Per run: the torso's height and the lowest point of the robot's shapes (its feet) every frame, the depth of that
point below the bed's top (0.16 m) at the end and averaged over the last quarter, the torso's vertical speed at
the end, the fastest grain, wall seconds per simulated second (``time.perf_counter`` around the frames after the
first, which compiles), and the ratio to the MPM run. No experimental reference: the depths are compared with
each other and with Terzaghi's bearing capacity only in words (docs/benchmarks.md).

    python3 benchmarks/robot_in_sand_vs_mpm.py [--device cuda:0] [--frames 240] [--spacing-scale 1]
                                              [--voxel-scale 1] [--pd-iterations N] [--pd-substeps N]
                                              [--runs mpm lagged coupler] [--out out/benchmarks] [--docs]

Writes ``robot_in_sand_vs_mpm.{json,csv,png}`` (``--docs``: JSON to docs/data/ with the device in its name and the
plot to docs/img/).
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json  # noqa: E402

SCENE = REPO_ROOT / "examples" / "scenes" / "robot_in_sand.usda"
BED_TOP = 0.16
PHI = 30.0
_S = math.sin(math.radians(PHI))
MPM_MU = 2.0 * math.sqrt(3.0) * _S / (3.0 - _S)  # our compression-matched cone (benchmarks/pd_vs_mpm_column.py)
G = 9.81


def _import(a):
    from newton_nonlocal.usd import import_usd

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plasticity substeps advice
        scene = import_usd(str(SCENE), spacing_scale=a.spacing_scale)
    if a.pd_iterations:
        scene.pd_config.iterations = int(a.pd_iterations)
    if a.pd_substeps:
        scene.pd_config.substeps = int(a.pd_substeps)
    if a.fps:
        scene.settings["fps"] = float(a.fps)
    return scene


def _torso(model) -> int:
    labels = list(model.body_label)
    return next(i for i, lab in enumerate(labels) if lab.endswith("torso"))


def _drive(name, model, frame, state_of, frames: int, dt: float, extra: dict) -> dict:
    """Step ``frame()`` ``frames`` times; ``state_of()`` gives the state holding the bodies and the grains (the
    bodies of ``model``)."""
    import warp as wp

    from newton_nonlocal.cli import _body_points

    torso = _torso(model)
    tz, low, tvz = [], [], []
    t_first = time.perf_counter()
    frame()
    wp.synchronize()
    first = time.perf_counter() - t_first
    t0 = time.perf_counter()
    for k in range(1, frames):
        frame()
        if k % 4 == 0 or k == frames - 1:
            st = state_of()
            bq = st.body_q.numpy()
            tz.append(float(bq[torso][2]))
            tvz.append(float(st.body_qd.numpy()[torso][2]))
            low.append(float(_body_points(model, bq, n=64)[:, 2].min()))
    wp.synchronize()
    wall = time.perf_counter() - t0
    st = state_of()
    q, v = st.particle_q.numpy(), st.particle_qd.numpy()
    quarter = max(len(low) // 4, 1)
    row = {
        "run": name, "grains": int(q.shape[0]), "frames": frames,
        "finite": bool(np.all(np.isfinite(q)) and np.all(np.isfinite(st.body_q.numpy()))),
        "torso_z_end": tz[-1], "torso_vz_end": tvz[-1],
        "depth_end_mm": 1e3 * (BED_TOP - low[-1]), "depth_mean_last_quarter_mm": 1e3 * (BED_TOP - np.mean(low[-quarter:])),
        "grain_vmax": float(np.linalg.norm(v, axis=1).max()),
        "wall_s_per_sim_s": wall / ((frames - 1) * dt), "first_frame_s": first,
        "series": {"t": [(4 * (i + 1)) * dt for i in range(len(tz))], "torso_z": tz, "lowest_z": low},
    }
    row.update(extra)
    print(f"  {name}: torso {row['torso_z_end']:.4f} m, feet {row['depth_end_mm']:.1f} mm deep, "
          f"{row['wall_s_per_sim_s']:.2f} wall s per simulated s", flush=True)
    return row


def run_ours_lagged(a) -> dict:
    from newton_nonlocal.usd import SceneRunner

    scene = _import(a)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        runner = SceneRunner(scene, a.device)
    return _drive("ours lagged", runner.rigid_model, runner.step, lambda: runner.state, a.frames, runner.dt,
                  {"side": "ours", "path": "lagged loop (SceneRunner)"})


def _coupled(a, scene, model, particles, *, passes: int, in_place: bool):
    import warp as wp

    import newton
    import newton_nonlocal as nn
    from newton_nonlocal.usd.runner import apply_authored_joint_positions

    apply_authored_joint_positions(scene.stage, model)
    substeps = int(scene.settings["rigidSubsteps"])
    coupler = nn.couple_with_rigid(model, particles, lambda v: newton.solvers.SolverFeatherstone(v),
                                   iterations=passes, rigid_substeps=substeps, in_place=in_place)
    states = [model.state(), model.state()]
    newton.eval_fk(model, model.joint_q, model.joint_qd, states[0])
    control = model.control()
    pipeline = newton.CollisionPipeline(model, soft_contact_max=0)
    contacts = pipeline.contacts()
    dt = 1.0 / float(scene.settings["fps"])

    def frame():
        states[0].clear_forces()
        pipeline.collide(states[0], contacts)
        coupler.step(states[0], states[0] if in_place else states[1], control, contacts, dt)
        if not in_place:
            states.reverse()

    wp.synchronize()
    return frame, (lambda: states[0]), dt


def run_ours_coupler(a) -> dict:
    import newton_nonlocal as nn

    scene = _import(a)
    model = scene.builder.finalize(a.device)
    nn.free_unused_model_buffers(model)
    cfg = scene.pd_config
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frame, state_of, dt = _coupled(a, scene, model, lambda v: nn.SolverProjectivePeridynamics(v, cfg), passes=2,
                                       in_place=False)
    return _drive("ours coupler", model, frame, state_of, a.frames, dt,
                  {"side": "ours", "path": "SolverCoupledProxy, 2 passes"})


def run_mpm_coupler(a) -> dict:
    from newton.solvers import SolverImplicitMPM

    scene = _import(a)
    ours = scene.builder
    b = scene.rigid_builder  # the robot, walls and ground without our grains (this import is not used again)
    SolverImplicitMPM.register_custom_attributes(b)
    dx = float(scene.bodies[0].spacing)
    for p, m in zip(ours.particle_q, ours.particle_mass):
        b.add_particle(tuple(float(c) for c in p), (0.0, 0.0, 0.0), mass=float(m), radius=0.5 * dx,
                       custom_attributes={"mpm:friction": MPM_MU})
    model = b.finalize(a.device)
    cfg = SolverImplicitMPM.Config()
    cfg.voxel_size = a.voxel_scale * dx
    frame, state_of, dt = _coupled(a, scene, model, lambda v: SolverImplicitMPM(v, config=cfg), passes=1,
                                   in_place=True)
    return _drive("MPM coupler", model, frame, state_of, a.frames, dt,
                  {"side": "newton", "path": "SolverCoupledProxy, 1 pass (Newton's example)",
                   "settings": f"voxel {cfg.voxel_size * 100:g} cm, mpm:friction {MPM_MU:.3f}, defaults"})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--frames", type=int, default=240, help="frames to run (1 s at the scene's 240 fps)")
    ap.add_argument("--spacing-scale", type=float, default=1.0)
    ap.add_argument("--voxel-scale", type=float, default=1.0)
    ap.add_argument("--pd-iterations", type=int, default=0, help="override the scene's pd:iterations (0: keep)")
    ap.add_argument("--pd-substeps", type=int, default=0, help="override the scene's peridynamics substeps (0: keep)")
    ap.add_argument("--fps", type=float, default=0.0, help="override the scene's frame rate (0: keep 240)")
    ap.add_argument("--runs", nargs="+", default=["mpm", "lagged", "coupler"])
    ap.add_argument("--out", default="out/benchmarks")
    ap.add_argument("--docs", action="store_true")
    a = ap.parse_args()
    import warp as wp

    wp.config.quiet = True
    a.device = str(wp.get_device(a.device))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = {"mpm": run_mpm_coupler, "lagged": run_ours_lagged, "coupler": run_ours_coupler}
    rows = []
    for key in a.runs:
        print(f"running {key} ...", flush=True)
        rows.append(jobs[key](a))
    ref = next((r for r in rows if r["side"] == "newton"), None)
    for r in rows:
        r["wall_ratio_vs_mpm"] = r["wall_s_per_sim_s"] / ref["wall_s_per_sim_s"] if ref else float("nan")
    cols = [("run", "run", "s"), ("grains", "grains", "d"), ("depth_end_mm", "feet depth mm", ".1f"),
            ("depth_mean_last_quarter_mm", "mean last 1/4", ".1f"), ("torso_z_end", "torso z", ".4f"),
            ("torso_vz_end", "torso vz", ".4f"), ("grain_vmax", "grain vmax", ".3f"),
            ("wall_s_per_sim_s", "wall s/sim s", ".2f"), ("wall_ratio_vs_mpm", "wall / MPM", ".2f")]
    print_table(rows, cols)
    info = machine_info()
    info["device"] = a.device
    if a.device.startswith("cuda"):
        info["gpu"] = wp.get_device(a.device).name
    write_csv(out / "robot_in_sand_vs_mpm.csv", rows, [c[0] for c in cols])
    write_json(out / "robot_in_sand_vs_mpm.json", {"machine": info, "args": vars(a), "rows": rows})
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
        for r in rows:
            ax[0].plot(r["series"]["t"], r["series"]["torso_z"], label=r["run"])
            ax[1].plot(r["series"]["t"], 1e3 * (BED_TOP - np.array(r["series"]["lowest_z"])), label=r["run"])
        ax[0].set_ylabel("torso height [m]")
        ax[1].set_ylabel("feet below the bed's top [mm]")
        for x in ax:
            x.set_xlabel("t [s]")
            x.legend(fontsize=8)
        fig.suptitle(f"ant standing in sand, {rows[0]['grains']} grains, {info.get('gpu', a.device)}", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "robot_in_sand_vs_mpm.png", dpi=120)
    except ImportError:
        print("matplotlib not installed: no plot")
    if a.docs:
        tag = info.get("gpu", "cpu").replace(" ", "_").lower()
        shutil.copy(out / "robot_in_sand_vs_mpm.json", REPO_ROOT / "docs" / "data" / f"robot_in_sand_vs_mpm_{tag}.json")
        if (out / "robot_in_sand_vs_mpm.png").exists():
            shutil.copy(out / "robot_in_sand_vs_mpm.png", REPO_ROOT / "docs" / "img" / f"robot_in_sand_vs_mpm_{tag}.png")


if __name__ == "__main__":
    main()
