# SPDX-License-Identifier: Apache-2.0
"""Example Breaking Bar

A notched elastic bar (E = 1 MPa, critical stretch 2 %) is pulled apart by its two grips (kinematic particles) and
breaks at the notch, SolverProjectivePeridynamics with the ``fracture`` effect (critical bond stretch, Silling &
Askari 2005). ``solver.damage()`` is the broken fraction of each particle's bonds.

Success criteria:
- No NaN; the bar is broken (the two halves are apart) and every damaged particle is within 1.5 spacings of the
  notch.

Runs:
- `python examples/example_breaking_bar.py --viewer null --test --device cpu --num-frames 60`
"""

import numpy as np

import newton
import newton.examples
import newton_nonlocal as nn


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.frame_dt = 1.0 / 120.0
        self.sim_time = 0.0
        dx, L, a = args.spacing, 0.2, 0.04
        ax = (np.arange(int(round(L / dx))) + 0.5) * dx
        aa = (np.arange(int(round(a / dx))) + 0.5) * dx
        X, Y, Z = np.meshgrid(ax, aa, aa, indexing="ij")
        pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
        pts = pts[~((np.abs(pts[:, 0] - L / 2) < 0.6 * dx) & (pts[:, 2] > a / 2))]  # the notch
        right = pts[:, 0] > L - 2 * dx
        vel = np.zeros_like(pts)
        vel[right, 0] = 0.02  # the right grip pulls at 2 cm/s
        b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
        mat = nn.ElasticMaterial(youngs_modulus=1.0e6, poisson_ratio=0.25, damping=2.0e-3, critical_stretch=0.02)
        nn.add_elastic_particles(b, pts, spacing=dx, material=mat, velocities=vel)
        nn.pin_particles(b, np.nonzero((pts[:, 0] < 2 * dx) | right)[0])
        self.pts, self.dx, self.notch = pts, dx, L / 2
        self.model = b.finalize()
        self.solver = nn.SolverProjectivePeridynamics(self.model)
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.viewer.set_model(self.model)

    def step(self):
        self.solver.step(self.state_0, self.state_1, None, None, self.frame_dt)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt

    def gap(self):
        q = self.state_0.particle_q.numpy()
        left = self.pts[:, 0] < self.notch
        return float(q[~left, 0].min() - q[left, 0].max())

    def test_final(self):
        assert np.all(np.isfinite(self.state_0.particle_q.numpy()))
        d = self.solver.damage()
        assert d.max() > 0.0
        assert np.all(np.abs(self.pts[d > 0, 0] - self.notch) <= 1.5 * self.dx)
        assert self.gap() > 1.5 * self.dx, self.gap()

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state_0)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--spacing", type=float, default=0.01, help="particle spacing [m]")
    viewer, args = newton.examples.init(parser)
    ex = Example(viewer, args)
    newton.examples.run(ex, args)
    print(f"gap at the notch {ex.gap() * 100:.2f} cm, damaged particles {int((ex.solver.damage() > 0).sum())}")
