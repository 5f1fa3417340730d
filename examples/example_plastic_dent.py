# SPDX-License-Identifier: Apache-2.0
"""Example Plastic Dent

A block of clay-like Drucker-Prager material (``nn.PlasticMaterial``: E = 200 kPa, cohesion 1 kPa, friction angle
20 deg) and an elastic twin of the same stiffness are dropped side by side onto the ground, SolverProjectivePeridynamics
with the ``plasticity`` effect (thesis 5.4, eq. 117-122).

Success criteria:
- No NaN; the elastic block springs back to its height (within 2 %), the plastic one keeps a dent (>= 5 % shorter).

Runs:
- `python examples/example_plastic_dent.py --viewer null --test --device cpu --num-frames 90`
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
        kw = dict(youngs_modulus=2.0e5, poisson_ratio=0.3, density=1000.0, damping=2.0e-3)
        b = newton.ModelBuilder()
        dx, a, z = args.spacing, 0.1, 0.3
        self.h0 = a - dx  # lattice height of a block
        nn.add_elastic_box(b, lower=(0, 0, z), upper=(a, a, z + a), spacing=dx, material=nn.ElasticMaterial(**kw))
        self.n_elastic = b.particle_count
        nn.add_elastic_box(b, lower=(0.2, 0, z), upper=(0.2 + a, a, z + a), spacing=dx,
                           material=nn.PlasticMaterial(**kw, friction_angle=20.0, cohesion=1.0e3))
        b.add_ground_plane()
        self.model = b.finalize()
        # two substeps: one under-resolves the plastic flow (docs/peridynamics.md)
        self.solver = nn.SolverProjectivePeridynamics(self.model, nn.SolverProjectivePeridynamics.Config(substeps=2))
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.viewer.set_model(self.model)

    def step(self):
        self.solver.step(self.state_0, self.state_1, None, None, self.frame_dt)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt

    def heights(self):
        z = self.state_0.particle_q.numpy()[:, 2]
        return float(np.ptp(z[: self.n_elastic])) / self.h0, float(np.ptp(z[self.n_elastic:])) / self.h0

    def test_final(self):
        assert np.all(np.isfinite(self.state_0.particle_q.numpy()))
        elastic, plastic = self.heights()
        assert abs(elastic - 1.0) < 0.02, elastic
        assert plastic < 0.95, plastic

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state_0)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--spacing", type=float, default=0.02, help="particle spacing [m]")
    viewer, args = newton.examples.init(parser)
    ex = Example(viewer, args)
    newton.examples.run(ex, args)
    e, p = ex.heights()
    print(f"height / lattice height: elastic {e:.3f}, plastic {p:.3f}")
