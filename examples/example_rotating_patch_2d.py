# SPDX-License-Identifier: Apache-2.0
"""Example Rotating Square Patch 2D

Colagrossi's rotating square patch (validation card 3): an inviscid free square of water spinning at
omega = 1 rad/s without gravity; the interior is in tension, the corners stretch into arms.

Success criteria:
- The square rotates and its corners stretch into four arms.
- Angular momentum stays within 1 % and no NaN appears (clumping/void formation is a known open issue,
  see docs/sph.md).

Runs:
- `python examples/example_rotating_patch_2d.py --viewer null --test --device cpu --num-frames 50`
"""

import numpy as np

import newton
import newton.examples
import newton_nonlocal as nn


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.fps = 50
        self.frame_dt = 1.0 / self.fps
        self.sim_time = 0.0
        L, n, omega = 1.0, args.resolution, 1.0
        dx = L / n
        b = newton.ModelBuilder()
        b.gravity = (0.0, 0.0, 0.0)
        nn.add_fluid_box(b, lower=(-0.5 * L, -0.5 * dx, -0.5 * L), upper=(0.5 * L, 0.5 * dx, 0.5 * L), spacing=dx,
                         material=nn.FluidMaterial(viscosity=0.0), dimension=2)
        self.model = b.finalize()
        q = self.model.particle_q.numpy()
        v = np.zeros_like(q)
        v[:, 0], v[:, 2] = omega * q[:, 2], -omega * q[:, 0]
        self.model.particle_qd.assign(v.astype(np.float32))
        self.solver = nn.SolverNonlocalSPH(self.model, nn.SolverNonlocalSPH.Config(dimension=2))
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.mass = self.model.particle_mass.numpy()
        self.Lz0 = self._angular_momentum()
        self.viewer.set_model(self.model)

    def _angular_momentum(self):
        q, v = self.state_0.particle_q.numpy(), self.state_0.particle_qd.numpy()
        return float(np.sum(self.mass * (q[:, 2] * v[:, 0] - q[:, 0] * v[:, 2])))

    def step(self):
        self.solver.step(self.state_0, self.state_1, None, None, self.frame_dt)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt

    def test_final(self):
        assert np.all(np.isfinite(self.state_0.particle_q.numpy()))
        assert abs(self._angular_momentum() - self.Lz0) <= 0.01 * abs(self.Lz0)

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state_0)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--resolution", type=int, default=30, help="particles along a side")
    viewer, args = newton.examples.init(parser)
    newton.examples.run(Example(viewer, args), args)
