# SPDX-License-Identifier: Apache-2.0
"""Example Dam Break 3D

A column of water collapses in a tank and hits a fixed box (the project's default scene), simulated with
:class:`newton_nonlocal.SolverNonlocalSPH`.

Success criteria:
- The column collapses, runs along the floor and splashes against the box and the far wall.
- No particle leaves the tank through a wall or the floor, no NaN.

Runs:
- `python examples/example_dam_break_3d.py --viewer null --test --device cpu --num-frames 20`
- `python examples/example_dam_break_3d.py --viewer usd --output-path out/dam_break_example.usd`
"""

import numpy as np

import newton
import newton.examples
import newton_nonlocal as nn
from newton_nonlocal.scenes import dam_break_3d


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.fps = 30
        self.frame_dt = 1.0 / self.fps
        self.sim_time = 0.0
        builder, self.info = dam_break_3d(spacing=args.spacing)
        self.model = builder.finalize()
        self.solver = nn.SolverNonlocalSPH(self.model)
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.viewer.set_model(self.model)

    def step(self):
        self.solver.step(self.state_0, self.state_1, None, None, self.frame_dt)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt

    def test_post_step(self):
        q = self.state_0.particle_q.numpy()
        lx, ly, _ = self.info["tank"]
        assert np.all(np.isfinite(q))
        assert q[:, 2].min() > 0.0 and q[:, 0].min() > 0.0 and q[:, 0].max() < lx
        assert q[:, 1].min() > 0.0 and q[:, 1].max() < ly

    def test_final(self):
        self.test_post_step()
        assert self.solver.stats()["nan_particles"] == 0

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state_0)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--spacing", type=float, default=0.04, help="particle spacing [m]")
    viewer, args = newton.examples.init(parser)
    newton.examples.run(Example(viewer, args), args)
