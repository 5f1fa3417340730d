# SPDX-License-Identifier: Apache-2.0
"""Example Scoop

A scoop built from five box primitives (a bottom plate and four walls, 8 x 8 cm inside, 4 cm tall, open at the top)
dips into a tank of water (8 cm deep, 2,304 particles at 1 cm; SolverNonlocalSPH) until its rim is 1 cm under the
surface, waits while the water floods in over the rim, and lifts the water out. The scoop is a kinematic Newton
body (``is_kinematic``): its pose and twist are set every frame (``newton_nonlocal.scenes.tank_with_scoop``), the
fluid sees it as a moving solid through the signed distances of its boxes (no boundary particles) and cannot move it.

Success criteria:
- No NaN; no fluid particle inside the scoop's walls or through its bottom (deeper than a quarter spacing);
- the scoop carries water: at the end at least 100 particles lie inside it, above the tank's water level;
- the scoop followed its path exactly (kinematic: the solver never changes its pose).

Runs:
- `python examples/example_scoop.py --viewer null --test --device cpu --num-frames 60`
- `--png out/scoop.png` writes side views of the water at the start, at the lowest point and at the end.
"""

import numpy as np

import newton
import newton.examples
import newton_nonlocal as nn
from newton_nonlocal.scenes import SCOOP_HALF, tank_with_scoop

DEPTH = 0.08


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.speed = float(args.speed)
        builder, self.body = tank_with_scoop(depth=DEPTH)
        self.model = builder.finalize()
        self.solver = nn.SolverNonlocalSPH(self.model)
        self.state = self.model.state()
        self.start = self.state.body_q.numpy()[self.body].copy()
        self.frame_dt, self.sim_time = 1.0 / 60.0, 0.0
        # down 7 cm (bottom plate top from 2 cm above the water to 5 cm below it, 2.2 cm above the floor; the rim 1 cm
        # under the surface), wait, lift
        self.t_down = 0.07 / self.speed
        self.t_wait = self.t_down + float(args.wait)
        self.snapshots = [self.state.particle_q.numpy().copy()]
        self.path_error = 0.0
        self.viewer.set_model(self.model)

    def _pose(self, t: float):
        """Centre and velocity of the scoop's bottom plate at time ``t`` [s]."""
        p = self.start[:3].copy()
        if t < self.t_down:
            return p - np.array([0.0, 0.0, self.speed * t]), np.array([0.0, 0.0, -self.speed])
        p[2] -= self.speed * self.t_down
        if t < self.t_wait:
            return p, np.zeros(3)
        return p + np.array([0.0, 0.0, self.speed * (t - self.t_wait)]), np.array([0.0, 0.0, self.speed])

    def step(self):
        p, v = self._pose(self.sim_time)
        q, qd = self.state.body_q.numpy(), self.state.body_qd.numpy()
        q[self.body, :3] = p
        qd[self.body] = (*v, 0.0, 0.0, 0.0)
        self.state.body_q.assign(q)
        self.state.body_qd.assign(qd)
        self.solver.step(self.state, self.state, None, None, self.frame_dt)
        self.sim_time += self.frame_dt
        self.path_error = max(self.path_error, float(np.abs(self.state.body_q.numpy()[self.body][:3] - p).max()))
        if abs(self.sim_time - self.t_wait) < 0.5 * self.frame_dt:
            self.snapshots.append(self.state.particle_q.numpy().copy())

    def _rel(self):
        return self.state.particle_q.numpy() - self.state.body_q.numpy()[self.body][:3]

    def carried(self) -> int:
        """Fluid particles inside the scoop (above its bottom plate, within its walls) and above the water level."""
        rel = self._rel()
        inside = (np.abs(rel[:, 0]) < SCOOP_HALF) & (np.abs(rel[:, 1]) < SCOOP_HALF) & (rel[:, 2] > 0.0)
        return int(np.count_nonzero(inside & (self.state.particle_q.numpy()[:, 2] > DEPTH)))

    def in_walls(self) -> int:
        """Fluid particles deeper than a quarter spacing inside one of the scoop's boxes."""
        rel = self._rel()
        sx, ss = self.model.shape_transform.numpy(), self.model.shape_scale.numpy()
        n = 0
        for s in np.where(self.model.shape_body.numpy() == self.body)[0]:
            n += int(np.count_nonzero(np.all(np.abs(rel - sx[s][:3]) - ss[s][:3] < -0.0025, axis=1)))
        return n

    def test_final(self):
        assert np.all(np.isfinite(self.state.particle_q.numpy()))
        assert self.solver.stats()["nan_particles"] == 0
        assert self.in_walls() == 0, self.in_walls()
        assert self.carried() >= 100, self.carried()
        assert self.path_error < 1e-6, self.path_error

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--speed", type=float, default=0.15, help="scoop speed down and up [m/s]")
    parser.add_argument("--wait", type=float, default=0.3, help="time the scoop rests at its lowest point [s]")
    parser.add_argument("--png", default=None, help="write side views of the water to this PNG")
    viewer, args = newton.examples.init(parser)
    ex = Example(viewer, args)
    newton.examples.run(ex, args)
    print(f"t = {ex.sim_time:.3f} s: {ex.carried()} fluid particles carried out of the water "
          f"({ex.carried() * 1e-3:.3f} kg), {ex.in_walls()} inside the walls, fastest "
          f"{np.linalg.norm(ex.state.particle_qd.numpy(), axis=1).max():.2f} m/s")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        shots = ex.snapshots + [ex.state.particle_q.numpy()]
        fig, ax = plt.subplots(1, len(shots), figsize=(3.6 * len(shots), 2.6), sharey=True)
        for a, x, title in zip(ax, shots, ["start", "lowest point, flooded", f"t = {ex.sim_time:.2f} s"]):
            a.scatter(x[:, 0], x[:, 2], s=2, c=x[:, 1], cmap="Blues")
            a.set_aspect("equal")
            a.set_title(title, fontsize=9)
            a.set_xlabel("x [m]")
        ax[0].set_ylabel("z [m]")
        fig.tight_layout()
        fig.savefig(args.png, dpi=120)
        print(f"wrote {args.png}")
