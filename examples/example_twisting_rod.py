# SPDX-License-Identifier: Apache-2.0
"""Example Twisting Rod

A rod (a centre line plus two rows of virtual particles, thesis fig. 43) is clamped at one end; its other end is
turned kinematically about the rod axis and held, so the rod carries a twist, SolverProjectivePeridynamics.

Success criteria:
- No NaN; the twist propagates: the middle cross-section turns by a fraction of the end's angle.

Runs:
- `python examples/example_twisting_rod.py --viewer null --test --device cpu --num-frames 60`
"""

import numpy as np

import newton
import newton.examples
import newton_nonlocal as nn


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.frame_dt = 1.0 / 60.0
        self.sim_time = 0.0
        L, dx = 0.4, 0.01
        mat = nn.ElasticMaterial(youngs_modulus=1e6, poisson_ratio=0.3, density=1000.0, damping=2e-3)
        b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
        self.rod = np.array(list(nn.add_rod(b, [(0, 0, 0.5), (L, 0, 0.5)], spacing=dx, radius=0.005, material=mat)))
        q = np.array(b.particle_q)
        self.clamp = self.rod[q[self.rod, 0] < 1.5 * dx]
        self.end = self.rod[q[self.rod, 0] > L - 1.5 * dx]
        nn.pin_particles(b, np.concatenate([self.clamp, self.end]))
        self.model = b.finalize()
        self.q0 = q
        self.m = len(self.rod) // 3
        self.solver = nn.SolverProjectivePeridynamics(
            self.model, nn.SolverProjectivePeridynamics.Config(iterations=20, substeps=4))
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.spin = np.pi  # rad/s for the first half second (a quarter turn), then held
        self.viewer.set_model(self.model)

    def step(self):
        w = self.spin if self.sim_time < 0.5 else 0.0
        qd = self.state_0.particle_qd.numpy()
        x = self.state_0.particle_q.numpy()
        c = np.array([0.0, 0.0, 0.5])
        for i in self.end:  # kinematic particles move with their velocity
            p = x[i] - c
            qd[i] = np.cross([w, 0.0, 0.0], [0.0, p[1], p[2]])
        self.state_0.particle_qd.assign(qd)
        self.solver.step(self.state_0, self.state_1, None, None, self.frame_dt)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt

    def angle(self, k):
        x = self.state_0.particle_q.numpy()
        d = x[self.rod[self.m + k]] - x[self.rod[k]]
        d0 = self.q0[self.rod[self.m + k]] - self.q0[self.rod[k]]
        return float(np.arctan2(np.cross(d0, d)[0], np.dot(d0, d)))

    def test_final(self):
        assert np.all(np.isfinite(self.state_0.particle_q.numpy()))
        end, mid = self.angle(self.m - 1), self.angle(self.m // 2)
        assert abs(end) > 0.5 and 0.1 * abs(end) < abs(mid) < 0.9 * abs(end), (end, mid)

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state_0)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    viewer, args = newton.examples.init(parser)
    ex = Example(viewer, args)
    newton.examples.run(ex, args)
    print(f"twist: end {ex.angle(ex.m - 1):.3f} rad, middle {ex.angle(ex.m // 2):.3f} rad")
