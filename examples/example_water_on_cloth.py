# SPDX-License-Identifier: Apache-2.0
"""Example Water On Cloth

A 6 x 6 x 8 cm column of water falls onto a 20 cm peridynamic cloth (1 mm, E = 1 MPa, edges pinned): the fluid
(SolverNonlocalSPH) sees the cloth's particles as moving solid samples (effect ``particle_solids``) and pushes them
back through ``collect_particle_forces`` into ``state.particle_f``, which SolverProjectivePeridynamics applies: one
model, one state, a lagged loop (docs/sph.md, "Particles of other solvers"). The cloth dips under the water, the
water spreads on it and runs off its edges.

Success criteria:
- No NaN;
- no fluid particle passes through the cloth (below it within its footprint);
- the cloth dips by at least 3 mm while it carries the water.

Runs:
- `python examples/example_water_on_cloth.py --viewer null --test --device cpu --num-frames 30`
- `--png out/water_on_cloth.png` writes side views at three times (needs matplotlib).
"""

import numpy as np
import warp as wp

import newton
import newton.examples
import newton_nonlocal as nn
from newton_nonlocal.scenes import water_on_cloth


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        b, self.info = water_on_cloth()
        self.model = b.finalize()
        self.fluid = nn.SolverNonlocalSPH(self.model)
        self.cloth = nn.SolverProjectivePeridynamics(self.model)
        self.state = self.model.state()
        self.frame_dt, self.sim_time = 1.0 / 60.0, 0.0
        self.is_fluid = self.fluid._active.numpy() == 1
        self.idx = np.array(self.info["cloth"])
        self.max_dip, self.through = 0.0, 0
        self.snapshots = [(0.0, self.state.particle_q.numpy().copy())]
        self.viewer.set_model(self.model)

    def step(self):
        st = self.state
        self.fluid.step(st, st, None, None, self.frame_dt)
        st.particle_f.zero_()
        self.fluid.collect_particle_forces(st.particle_f)
        self.cloth.step(st, st, None, None, self.frame_dt)
        self.sim_time += self.frame_dt
        q = st.particle_q.numpy()
        zc = q[self.idx, 2]
        L, dx = self.info["size"], self.info["spacing"]
        qf = q[self.is_fluid]
        inner = np.all(np.abs(qf[:, :2] - 0.5 * L) < 0.5 * L - 2.0 * dx, axis=1)
        self.through = max(self.through, int(np.sum(inner & (qf[:, 2] < zc.min() - 0.5 * dx))))
        self.max_dip = max(self.max_dip, self.info["height"] - float(zc.min()))
        if abs(self.sim_time - 0.15) < 0.5 * self.frame_dt or abs(self.sim_time - 0.3) < 0.5 * self.frame_dt:
            self.snapshots.append((self.sim_time, q.copy()))

    def test_final(self):
        assert np.all(np.isfinite(self.state.particle_q.numpy()))
        assert self.through == 0, self.through
        assert self.max_dip > 0.003, self.max_dip

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--png", default=None, help="write side views at three times to this PNG")
    viewer, args = newton.examples.init(parser)
    ex = Example(viewer, args)
    newton.examples.run(ex, args)
    print(f"t = {ex.sim_time:.2f} s: largest dip of the cloth {1000 * ex.max_dip:.1f} mm, fluid particles through "
          f"the cloth: {ex.through}")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        snaps = [*ex.snapshots, (ex.sim_time, ex.state.particle_q.numpy())]
        fig, axes = plt.subplots(1, len(snaps), figsize=(2.8 * len(snaps), 2.4), sharey=True)
        for ax, (t, q) in zip(axes, snaps):
            ax.scatter(100 * q[ex.is_fluid, 0], 100 * q[ex.is_fluid, 2], s=2, c="tab:blue")
            ax.scatter(100 * q[ex.idx, 0], 100 * q[ex.idx, 2], s=2, c="tab:brown")
            ax.set_aspect("equal")
            ax.set_xlim(-2, 22)
            ax.set_ylim(0, 22)
            ax.set_title(f"t = {t:.2f} s", fontsize=8)
            ax.set_xlabel("x [cm]")
        axes[0].set_ylabel("z [cm]")
        fig.suptitle("water on a peridynamic cloth (side view)", fontsize=9)
        fig.tight_layout()
        fig.savefig(args.png, dpi=120)
        print(f"wrote {args.png}")
    wp.synchronize()
