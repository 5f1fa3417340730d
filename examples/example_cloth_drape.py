# SPDX-License-Identifier: Apache-2.0
"""Example Cloth Drape

A square cloth (one layer of particles, a peridynamic shell) pinned at two corners hangs, while a second one
drapes over a sphere, SolverProjectivePeridynamics.

Success criteria:
- No NaN; no particle inside the sphere; the hanging cloth's free edge falls below its pinned edge.

Runs:
- `python examples/example_cloth_drape.py --viewer null --test --device cpu --num-frames 60`
"""

import numpy as np
import warp as wp

import newton
import newton.examples
import newton_nonlocal as nn


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.frame_dt = 1.0 / 60.0
        self.sim_time = 0.0
        cloth = nn.ElasticMaterial(youngs_modulus=1e5, poisson_ratio=0.2, density=300.0, damping=1e-3,
                                   deviatoric_fraction=0.05, name="cloth")
        b = newton.ModelBuilder(gravity=(0.0, 0.0, -9.81))
        # hanging: vertical plane x-z, pinned at the two top corners
        rot = wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), 0.5 * np.pi)
        self.hang = nn.add_cloth_grid(b, center=(-0.5, 0.0, 0.6), size=(0.4, 0.4), spacing=0.02, thickness=1e-3,
                                      material=cloth, rotation=rot)
        q = np.array(b.particle_q)
        h = np.array(list(self.hang))
        top = h[q[h, 2] > q[h, 2].max() - 1e-4]
        corners = [top[np.argmin(q[top, 0])], top[np.argmax(q[top, 0])]]
        nn.pin_particles(b, corners)
        self.drape = nn.add_cloth_grid(b, center=(0.3, 0.0, 0.3), size=(0.4, 0.4), spacing=0.02, thickness=1e-3,
                                       material=cloth)
        self.R = 0.1
        b.add_shape_sphere(-1, xform=wp.transform((0.3, 0.0, 0.15), wp.quat_identity()), radius=self.R)
        b.add_ground_plane()
        self.model = b.finalize()
        self.solver = nn.SolverProjectivePeridynamics(
            self.model, nn.SolverProjectivePeridynamics.Config(iterations=20, substeps=2))
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.viewer.set_model(self.model)

    def step(self):
        self.solver.step(self.state_0, self.state_1, None, None, self.frame_dt)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt

    def test_final(self):
        x = self.state_0.particle_q.numpy()
        assert np.all(np.isfinite(x))
        d = np.linalg.norm(x[list(self.drape)] - np.array([0.3, 0.0, 0.15]), axis=1)
        assert d.min() > self.R
        h = np.array(list(self.hang))
        assert x[h, 2].min() < 0.6 - 0.2  # the free edge hangs below the middle

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state_0)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    viewer, args = newton.examples.init(parser)
    newton.examples.run(Example(viewer, args), args)
