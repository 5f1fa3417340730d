# SPDX-License-Identifier: Apache-2.0
"""Example Hydrostatic Tank

Water at rest in a 2D tank (validation card 2), SolverNonlocalSPH in its planar mode. Prints the pressure
at the bottom against rho g H.

Success criteria:
- The pressure is hydrostatic: the bottom pressure, averaged over the frames, is within 3 % of rho g H
  (it oscillates by a few percent from frame to frame while the column sloshes).
- No NaN. (Staying at rest for long times is a known open issue, see docs/sph.md.)

Runs:
- `python examples/example_hydrostatic_tank.py --viewer null --test --device cpu --num-frames 30`
"""

import numpy as np

import newton
import newton.examples
import newton_nonlocal as nn
from newton_nonlocal.scenes import hydrostatic_tank_2d


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.frame_dt = 1.0 / 60.0
        self.sim_time = 0.0
        builder, self.info = hydrostatic_tank_2d(W=0.4, H=0.2, resolution=args.resolution)
        self.model = builder.finalize()
        self.solver = nn.SolverNonlocalSPH(self.model, nn.SolverNonlocalSPH.Config(dimension=2))
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.ratios = []
        self.viewer.set_model(self.model)

    def step(self):
        self.solver.step(self.state_0, self.state_1, None, None, self.frame_dt)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt

    def bottom_pressure_ratio(self):
        q, p = self.state_0.particle_q.numpy(), self.state_0.sph.pressure.numpy()
        dx, H = self.info["spacing"], self.info["H"]
        sel = q[:, 2] < 0.75 * dx
        return float(np.mean(p[sel] / (1000.0 * 9.81 * (H - q[sel, 2]))))

    def test_post_step(self):
        self.ratios.append(self.bottom_pressure_ratio())

    def test_final(self):
        assert np.all(np.isfinite(self.state_0.particle_q.numpy()))
        r = float(np.mean(self.ratios))
        assert abs(r - 1.0) < 0.03, r

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state_0)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--resolution", type=int, default=10, help="particles over the depth")
    viewer, args = newton.examples.init(parser)
    ex = Example(viewer, args)
    newton.examples.run(ex, args)
    print(f"bottom pressure / (rho g H) = {ex.bottom_pressure_ratio():.4f} (last frame)")
