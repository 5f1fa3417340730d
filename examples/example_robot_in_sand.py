# SPDX-License-Identifier: Apache-2.0
"""Example Robot In Sand

Newton's ant (``examples/scenes/robot_in_sand.usda``: 9 links, 8 driven revolute joints, 45.5 kg, Featherstone)
lands on a 16 cm bed of cohesionless Drucker-Prager sand (6,400 grains; SolverProjectivePeridynamics), stands for
``--stand`` s, then squats under joint targets: every ankle bends by ``--squat`` rad sin(2 pi f t) about its
standing angle (``--squat-hz`` cycles per second), so the torso sinks and rises while all four feet press on the
sand. The USD player's loop (``newton_nonlocal.usd.SceneRunner``) couples both ways at 240 frames per second: the
sand sees the links as moving colliders and hands back its push (``collect_body_wrenches``);
``runner.control.joint_target_q`` drives the joints between frames. (Stepping, feet leaving the sand in turn, is
not shown: with these drives the ant rocks onto the lifted pair, which stays within 1 cm of the sand.)

Success criteria:
- No NaN; the torso stays above 0.4 m (the robot does not collapse);
- it follows the targets: the torso's height range while squatting is at least 5 cm;
- only the sand holds the robot: over the squatting phase the sand's impulse, gravity's and the robot's momentum
  change balance to 2 % of m g T (the rigid model has its own ground under the bed, so a foot through the sand
  would be held there instead), and the feet stay above 0.1 m (the bed's top is at 0.16 m).

Runs:
- `python examples/example_robot_in_sand.py --viewer null --test --device cpu --num-frames 240 --spacing-scale 2`
- `--png out/robot_in_sand.png` writes the torso height, the feet heights and the sand's push against time;
  `--usd out/robot_in_sand.usda` the time-sampled animation (sublayering the scene).
"""

import os
import warnings

import numpy as np
import warp as wp

import newton
import newton.examples
from newton_nonlocal.usd import SceneRunner, import_usd

G = 9.81
SCENE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "scenes", "robot_in_sand.usda")


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.args = args
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the plasticity substeps advice (collapse loads are not the point)
            self.scene = import_usd(SCENE, spacing_scale=args.spacing_scale)
            self.runner = SceneRunner(self.scene, args.device)
        self.model, self.rigid = self.runner.model, self.runner.rigid_model
        self.frame_dt, self.sim_time = self.runner.dt, 0.0
        if args.stiffness_scale != 1.0:
            ke, kd = self.rigid.joint_target_ke.numpy(), self.rigid.joint_target_kd.numpy()
            self.rigid.joint_target_ke.assign(ke * args.stiffness_scale)
            self.rigid.joint_target_kd.assign(kd * args.stiffness_scale)
        self.mass = self.rigid.body_mass.numpy()
        self.weight = float(self.mass.sum()) * G
        labels = list(self.rigid.joint_label)
        qs = self.rigid.joint_q_start.numpy()
        self.base = self.rigid.joint_target_q.numpy().copy()
        self.hip, self.ankle, self.foot_body = {}, {}, {}
        child = self.rigid.joint_child.numpy()
        for j, name in enumerate(labels):
            leg = os.path.basename(name)
            if leg.endswith("_leg"):
                self.hip[leg[:-4]] = int(qs[j])
            elif leg.endswith("_foot"):
                self.ankle[leg[:-5]] = int(qs[j])
                self.foot_body[leg[:-5]] = int(child[j])
        self.shapes = self._foot_shapes()
        self.wrench = wp.zeros(self.rigid.body_count, dtype=wp.spatial_vector, device=self.model.device)
        self.t, self.torso, self.push, self.pz = [], [], [], []
        self.feet = {leg: [] for leg in self.foot_body}
        self.exporter = None
        if args.usd:
            from newton_nonlocal.usd import SceneExporter

            os.makedirs(os.path.dirname(os.path.abspath(args.usd)), exist_ok=True)
            self.exporter = SceneExporter(self.scene, self.runner, args.usd)
            self.exporter.write_frame()  # time code 0: the authored state
        self.viewer.set_model(self.model)

    def _foot_shapes(self):
        """(shape, body) of every particle-colliding capsule of the feet (their lowest point is the foot's)."""
        from newton import ShapeFlags

        flags, body = self.rigid.shape_flags.numpy(), self.rigid.shape_body.numpy()
        feet = set(self.foot_body.values())
        return [(s, int(body[s])) for s in range(self.rigid.shape_count)
                if int(body[s]) in feet and int(flags[s]) & int(ShapeFlags.COLLIDE_PARTICLES)]

    def _lowest(self, body_q) -> dict:
        out = {}
        X, sc = self.rigid.shape_transform.numpy(), self.rigid.shape_scale.numpy()
        for s, b in self.shapes:
            x = wp.transform_multiply(wp.transform(*body_q[b]), wp.transform(*X[s]))
            c = np.array(wp.transform_get_translation(x))
            axis = np.array(wp.quat_rotate(wp.transform_get_rotation(x), wp.vec3(0.0, 0.0, 1.0)))
            low = c[2] - abs(axis[2]) * sc[s][1] - sc[s][0]
            leg = next(k for k, v in self.foot_body.items() if v == b)
            out[leg] = min(out.get(leg, np.inf), float(low))
        return out

    def _targets(self, t: float) -> np.ndarray:
        tgt = self.base.copy()
        a = self.args
        if t < a.stand:
            return tgt
        bend = a.squat * np.sin(2.0 * np.pi * a.squat_hz * (t - a.stand))
        for leg, k in self.ankle.items():
            # toward the ankle limit nearer zero the shin turns toward the horizontal and the torso sinks
            tgt[k] = self.base[k] - np.sign(self.base[k]) * bend
        return tgt

    def step(self):
        self.runner.control.joint_target_q.assign(self._targets(self.sim_time).astype(np.float32))
        self.runner.step()
        self.sim_time = self.runner.time
        if self.exporter is not None:
            self.exporter.write_frame()
        bq, bqd = self.runner.state.body_q.numpy(), self.runner.state.body_qd.numpy()
        self.wrench.zero_()
        self.runner.solvers["pd"].collect_body_wrenches(self.wrench)  # what this frame's rigid step applied
        self.t.append(self.sim_time)
        self.torso.append(float(bq[0, 2]))
        self.push.append(float(self.wrench.numpy()[:, 2].sum()))
        self.pz.append(float((self.mass * bqd[:, 2]).sum()))
        for leg, z in self._lowest(bq).items():
            self.feet[leg].append(z)

    def squatting(self):
        """Frames of the squatting phase (after ``--stand``), as a slice."""
        k = int(np.searchsorted(self.t, self.args.stand))
        return slice(k, len(self.t))

    def impulse_residual(self) -> float:
        """(sand impulse - m g T - momentum change) / (m g T) over the squatting phase."""
        sl = self.squatting()
        push, pz = np.array(self.push[sl]), np.array(self.pz)
        T = len(push) * self.frame_dt
        p0 = pz[sl.start - 1] if sl.start > 0 else 0.0
        return float((push.sum() * self.frame_dt - self.weight * T - (pz[-1] - p0)) / (self.weight * T))

    def squat_range(self) -> float:
        """Torso height range while squatting [m]."""
        z = np.array(self.torso[self.squatting()])
        return float(z.max() - z.min())

    def test_final(self):
        assert np.all(np.isfinite(self.runner.state.particle_q.numpy()))
        assert min(self.torso) > 0.4, min(self.torso)
        assert len(self.t) >= int(np.searchsorted(self.t, self.args.stand)) + int(1.0 / (self.args.squat_hz * self.frame_dt))
        assert self.squat_range() > 0.05, self.squat_range()
        r = self.impulse_residual()
        assert abs(r) < 0.02, r
        low = min(min(z[self.squatting()]) for z in self.feet.values())
        assert low > 0.1, low

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.runner.state)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--spacing-scale", type=float, default=1.0, help="multiply the sand's spacing (2: 8x fewer)")
    parser.add_argument("--stand", type=float, default=0.3, help="seconds of standing before the squats start")
    parser.add_argument("--squat-hz", type=float, default=1.5, help="squats per second")
    parser.add_argument("--squat", type=float, default=0.3, help="ankle bend amplitude of the squats [rad]")
    parser.add_argument("--stiffness-scale", type=float, default=1.0, help="multiply the scene's drive gains")
    parser.add_argument("--png", default=None, help="write torso and feet heights and the sand's push to this PNG")
    parser.add_argument("--usd", default=None, help="write the time-sampled animation to this .usda")
    viewer, args = newton.examples.init(parser)
    ex = Example(viewer, args)
    newton.examples.run(ex, args)
    if ex.exporter is not None:
        ex.exporter.close()
    print(f"t = {ex.sim_time:.2f} s: torso {ex.torso[-1]:.3f} m (lowest {min(ex.torso):.3f}), squat range "
          f"{100 * ex.squat_range():.1f} cm, lowest foot {100 * min(min(z) for z in ex.feet.values()):.1f} cm, impulse "
          f"balance {100 * ex.impulse_residual():+.2f} % of m g T")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
        ax[0].plot(ex.t, ex.torso)
        ax[0].set_ylabel("torso z [m]")
        for leg, z in ex.feet.items():
            ax[1].plot(ex.t, np.array(z) * 100.0, label=leg.replace("_", " "))
        ax[1].axhline(16.0, ls="--", c="k", lw=0.8)
        ax[1].set_ylabel("foot bottom z [cm]")
        ax[1].legend(fontsize=7, ncol=2)
        ax[2].plot(ex.t, np.array(ex.push) / ex.weight, lw=0.8)
        ax[2].axhline(1.0, ls="--", c="k", lw=0.8)
        ax[2].set_ylabel("sand push / weight")
        ax[2].set_xlabel("t [s]")
        ax[0].set_title("Newton's ant squatting on Drucker-Prager sand (bed top dashed)", fontsize=9)
        fig.tight_layout()
        fig.savefig(args.png, dpi=120)
        print(f"wrote {args.png}")
