# SPDX-License-Identifier: Apache-2.0
"""Example Cantilever

A clamped beam sagging under its own weight (validation card 10, b = q L^3 / EI), SolverProjectivePeridynamics.
Time steps at the acoustic CFL with mass-proportional drag relax it to its static shape; the tip deflection is
printed next to the inextensible elastica.

Success criteria:
- No NaN; the tip moves down; after the run the tip deflection is within 10 % of the elastica (the full
  relaxation, tested in tests/validation/test_cantilever.py, takes ~2.5 first-mode periods).

Runs:
- `python examples/example_cantilever.py --viewer null --test --device cpu --num-frames 20`
"""

import numpy as np

import newton
import newton.examples
import newton_nonlocal as nn
from newton_nonlocal.scenes import cantilever, elastica_reference


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.c = cantilever(b=args.b)
        self.model = self.c.builder.finalize()
        cfg = nn.SolverProjectivePeridynamics.Config(iterations=2, drag=2.0 * self.c.omega1)
        self.solver = nn.SolverProjectivePeridynamics(self.model, cfg)
        self.dt = self.c.spacing / np.sqrt(self.c.E / self.c.material.density)  # acoustic CFL 1
        period = 2 * np.pi / self.c.omega1
        self.frame_dt = 2.5 * period / 100.0  # 100 frames relax the beam
        self.substeps = max(1, int(round(self.frame_dt / self.dt)))
        self.sim_time = 0.0
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.viewer.set_model(self.model)

    def step(self):
        h = self.frame_dt / self.substeps
        for _ in range(self.substeps):
            self.solver.step(self.state_0, self.state_1, None, None, h)
            self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt

    def tip(self):
        return self.c.tip_deflection(self.state_0.particle_q.numpy())

    def test_final(self):
        assert np.all(np.isfinite(self.state_0.particle_q.numpy()))
        assert self.tip()[0] > 0.0

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state_0)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--b", type=float, default=1.0, help="load parameter q L^3 / (E I)")
    viewer, args = newton.examples.init(parser)
    ex = Example(viewer, args)
    newton.examples.run(ex, args)
    v, u = ex.tip()
    ref = elastica_reference("self_weight").get(args.b)
    print(f"tip v/L = {v:.4f}, u/L = {u:.4f}" + (f" (elastica: {ref[0]:.4f}, {ref[1]:.4f})" if ref else ""))
