# SPDX-License-Identifier: Apache-2.0
"""Example Squashed Bunny

Newton's bundled Stanford bunny, sampled as an elastic solid, starts crushed flat to 5 % of its height and
recovers its shape (thesis fig. 38: inversion recovery), SolverProjectivePeridynamics.

Success criteria:
- No NaN; after 2 s the bunny's height is within 10 % of its rest height (it still rings; the 1 % recovery
  of volume and shape is tested on a cube in tests/stability).

Runs:
- `python examples/example_squashed_bunny.py --viewer null --test --device cpu --num-frames 120`
"""

import os

import numpy as np

import newton
import newton.examples
import newton.usd
import newton_nonlocal as nn


def bunny_mesh():
    from pxr import Usd, UsdGeom

    path = os.path.join(os.path.dirname(newton.examples.__file__), "assets", "bunny.usd")
    stage = Usd.Stage.Open(path)
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            m = UsdGeom.Mesh(prim)
            pts = np.asarray(m.GetPointsAttr().Get(), dtype=np.float64)
            counts = np.asarray(m.GetFaceVertexCountsAttr().Get())
            idx = np.asarray(m.GetFaceVertexIndicesAttr().Get())
            assert np.all(counts == 3)
            return pts, idx
    raise RuntimeError("no mesh in bunny.usd")


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.frame_dt = 1.0 / 60.0
        self.sim_time = 0.0
        v, idx = bunny_mesh()
        scale = 0.15 / np.ptp(v, axis=0).max()  # 15 cm bunny
        mat = nn.ElasticMaterial(youngs_modulus=5e4, poisson_ratio=0.3, density=1000.0, damping=0.05)
        b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
        nn.add_elastic_mesh(b, v, idx, spacing=args.spacing, material=mat, scale=scale)
        self.model = b.finalize()
        self.solver = nn.SolverProjectivePeridynamics(self.model)
        self.rest = self.model.particle_q.numpy()
        crushed = self.rest.copy()
        up = int(np.argmin(np.ptp(self.rest, axis=0)))  # squash along the thinnest axis
        c = self.rest[:, up].mean()
        crushed[:, up] = c + 0.05 * (self.rest[:, up] - c)
        self.up = up
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.state_0.particle_q.assign(crushed.astype(np.float32))
        self.viewer.set_model(self.model)

    def step(self):
        self.solver.step(self.state_0, self.state_1, None, None, self.frame_dt)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt

    def height_ratio(self):
        x = self.state_0.particle_q.numpy()
        return float(np.ptp(x[:, self.up]) / np.ptp(self.rest[:, self.up]))

    def test_final(self):
        assert np.all(np.isfinite(self.state_0.particle_q.numpy()))
        assert abs(self.height_ratio() - 1.0) < 0.1, self.height_ratio()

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
    print(f"height / rest height = {ex.height_ratio():.4f}")
