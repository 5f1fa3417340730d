# SPDX-License-Identifier: Apache-2.0
"""Example Oscillating Drop

A 2D water drop (R = 1 mm, sigma = 0.0728 N/m, no gravity) released 5 % elongated oscillates in its mode 2 under
surface tension (SolverNonlocalSPH, experimental ``surface_tension`` effect; validation card 6, docs/surface.md).
Frames are a hundredth of the inviscid period 2 pi / sqrt(6 sigma / (rho R^3)) = 9.5 ms.

Success criteria:
- No NaN; the drop does not burst (fastest particle below one capillary speed sqrt(sigma / (rho R)));
- after 160 frames the measured period is within 5 % of the inviscid one.

Runs:
- `python examples/example_oscillating_drop.py --viewer null --test --device cpu --num-frames 160`
- `--png out/oscillating_drop.png` writes the semi-axis against time (needs matplotlib).
"""

import warnings

import numpy as np

import newton
import newton.examples
import newton_nonlocal as nn
from newton_nonlocal.scenes import drop, oscillation_period


class Example:
    def __init__(self, viewer, args):
        self.viewer = viewer
        self.drop = drop(cells=args.cells, dimension=2, elongation=0.05)
        self.frame_dt = self.drop.period / 100.0
        self.sim_time = 0.0
        self.model = self.drop.builder.finalize()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the experimental-effect warning; docs/surface.md says what holds
            self.solver = nn.SolverNonlocalSPH(self.model, nn.SolverNonlocalSPH.Config(dimension=2, max_substeps=256))
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.t, self.axis, self.vmax = [], [], 0.0
        self.viewer.set_model(self.model)

    def step(self):
        self.solver.step(self.state_0, self.state_1, None, None, self.frame_dt)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.sim_time += self.frame_dt
        m = self.drop.measure(self.state_0)
        self.t.append(self.sim_time)
        self.axis.append(m["semi_axis"])
        self.vmax = max(self.vmax, m["vmax"])

    def period(self) -> float:
        return oscillation_period(np.array(self.t), np.array(self.axis)) / self.drop.period

    def test_final(self):
        assert np.all(np.isfinite(self.state_0.particle_q.numpy()))
        assert self.vmax < 1.0, self.vmax
        assert abs(self.period() - 1.0) < 0.05, self.period()

    def render(self):
        self.viewer.begin_frame(self.sim_time)
        self.viewer.log_state(self.state_0)
        self.viewer.end_frame()


if __name__ == "__main__":
    parser = newton.examples.create_parser()
    parser.add_argument("--cells", type=int, default=20, help="spacings per drop radius")
    parser.add_argument("--png", default=None, help="write the semi-axis against time to this PNG")
    viewer, args = newton.examples.init(parser)
    ex = Example(viewer, args)
    newton.examples.run(ex, args)
    print(f"mode-2 period {ex.period():.4f} x inviscid, fastest particle {ex.vmax:.3f} capillary speeds")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3))
        ax.plot(np.array(ex.t) * 1e3, ex.axis)
        ax.set_xlabel("t [ms]")
        ax.set_ylabel("semi-axis / R")
        ax.set_title("2D water drop, mode 2 (R = 1 mm)")
        fig.tight_layout()
        fig.savefig(args.png, dpi=110)
        print(f"wrote {args.png}")
