# SPDX-License-Identifier: Apache-2.0
"""Which building blocks of a solver step survive CUDA graph capture on this device (diagnostic).

Captures ``wp.HashGrid.build`` (with and without groups) plainly and inside ``wp.capture_while`` (a conditional
graph node, as the solvers' substep loops are), then one SolverNonlocalSPH and one SolverProjectivePeridynamics
frame, launches each graph and prints OK / FAIL with the error.

    python3 benchmarks/cuda_graph_probe.py            # needs a CUDA device
    python3 benchmarks/cuda_graph_probe.py --no-sph   # skip the SPH step (its module compiles ~200 s on first use)
"""

from __future__ import annotations

import numpy as np
import warp as wp


@wp.kernel
def _count(c: wp.array[wp.int32], f: wp.array[wp.int32]):
    c[0] = c[0] + 1
    if c[0] >= 3:
        f[0] = 0


def _try(label, fn):
    try:
        with wp.ScopedCapture(device="cuda:0") as cap:
            fn()
        wp.capture_launch(cap.graph)
        wp.synchronize()
        print(f"{label:45s} OK", flush=True)
    except Exception as e:  # noqa: BLE001 - a probe reports every failure
        print(f"{label:45s} FAIL {str(e)[:140]}", flush=True)


def main():
    import sys

    wp.config.log_level = wp.LOG_WARNING
    dev = "cuda:0"
    n = 10000
    x = wp.array(np.random.default_rng(0).random((n, 3)).astype(np.float32), dtype=wp.vec3, device=dev)
    grp = wp.zeros(n, dtype=wp.int32, device=dev)
    flag = wp.zeros(1, dtype=wp.int32, device=dev)
    cnt = wp.zeros(1, dtype=wp.int32, device=dev)
    for groups in (None, grp):
        g = wp.HashGrid(64, 64, 64, device=dev)
        g.reserve(n, with_groups=groups is not None)

        def body(g=g, groups=groups):
            g.build(x, 0.05, groups=groups)
            wp.launch(_count, dim=1, inputs=[cnt, flag], device=dev)

        def loop(body=body):
            cnt.zero_()
            flag.fill_(1)
            wp.capture_while(flag, body)

        _try(f"HashGrid.build groups={groups is not None}", body)
        _try(f"HashGrid.build groups={groups is not None} in capture_while", loop)

    import newton

    import newton_nonlocal as nn

    if "--no-sph" not in sys.argv:
        b = newton.ModelBuilder()
        nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.2, 0.2, 0.2), spacing=0.02, material=nn.WATER)
        b.add_ground_plane()
        m = b.finalize(dev)
        s = nn.SolverNonlocalSPH(m)
        s0, s1 = m.state(), m.state()
        s.step(s0, s1, None, None, 1 / 60)
        _try("SolverNonlocalSPH.step", lambda: s.step(s0, s1, None, None, 1 / 60))
    b = newton.ModelBuilder()  # two bodies: self-contact (linked cells) runs inside the substep loop
    nn.add_elastic_box(b, lower=(0, 0, 0.0), upper=(0.2, 0.2, 0.1), spacing=0.02, material=nn.RUBBER)
    nn.add_elastic_box(b, lower=(0.05, 0.05, 0.12), upper=(0.15, 0.15, 0.22), spacing=0.02,
                       material=nn.PlasticMaterial(youngs_modulus=1e5, cohesion=500.0, critical_stretch=0.5))
    b.add_ground_plane()
    m = b.finalize(dev)
    p = nn.SolverProjectivePeridynamics(m)
    p0, p1 = m.state(), m.state()
    p.step(p0, p1, None, None, 1 / 60)
    _try("SolverProjectivePeridynamics.step", lambda: p.step(p0, p1, None, None, 1 / 60))


if __name__ == "__main__":
    main()
