# SPDX-License-Identifier: Apache-2.0
"""The peridynamic body-body contact in the solve against only after it (``Config.contact_in_solve``), on the
scenes of the tests, each step captured in a CUDA graph on a GPU (two steps per graph):

- ``stack``: the 100 MPa cube on the 0.1 MPa cube (``scenes.stiff_on_soft_stack``) at 2 cm, 4 s: fastest particle
  and the stiff cube's mean height (0.1194 m predicted at rest); at 1 cm, 3 s: nearest gap [spacing];
- ``slide``: two stacked 5 cm blocks sliding at 1 m/s on a mu = 0.3 floor (interface 0.6), 1 s: travel of each
  (Coulomb: 0.170 m for the pair);
- ``blocks``: two rubber blocks dropped on each other (the scene of ``benchmarks/effect_cost.py``; 5,000 particles
  and 8x that at half the spacing), ``cg`` x 10, 40 frames: nearest gap worst and at the end, wall time of the 38
  frames after warm-up (with a host read-back of the positions every two frames, the same in both modes).

    python3 benchmarks/pd_contact_modes.py [--device cuda:0] [--parts stack slide blocks] [--out out/benchmarks]
    python3 benchmarks/pd_contact_modes.py --from-json docs/data/pd_contact_modes_h100_20261224.json  # table + plot

Writes ``pd_contact_modes.json`` (after each case) and ``pd_contact_modes.png`` (the ``blocks`` rows: deepest
overlap against wall time). docs/data/pd_contact_modes_h100_20261224.json is an H100 run.
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

import newton
import newton_nonlocal as nn
from newton_nonlocal.scenes import min_gap, sliding_stack, stiff_on_soft_stack

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import accuracy_cost_plot  # noqa: E402

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("--device", default=None)
ap.add_argument("--parts", nargs="+", default=["stack", "slide", "blocks"], choices=["stack", "slide", "blocks"])
ap.add_argument("--out", default=os.environ.get("OUT", "out/benchmarks"))
ap.add_argument("--from-json", default=None, help="no runs: print the table and draw the plot of this result file")
args = ap.parse_args()
wp.config.quiet = True
dev = args.device or ("cuda:0" if wp.is_cuda_available() else "cpu")
OUT = Path(args.out)
OUT.mkdir(parents=True, exist_ok=True)
res = {"device": wp.get_device(dev).name}
if args.from_json:
    res = json.loads(Path(args.from_json).read_text())
    args.parts = []


def run(m, s, frames, rec=None):
    dt = 1.0 / 60.0
    st = [m.state(), m.state()]
    for _ in range(2):
        s.step(st[0], st[1], None, None, dt); st.reverse()
    graph = None
    if wp.get_device(dev).is_cuda:
        with wp.ScopedCapture(device=dev) as cap:
            s.step(st[0], st[1], None, None, dt)
            s.step(st[1], st[0], None, None, dt)
        graph = cap.graph
    wp.synchronize()
    t0 = time.perf_counter()
    for _ in range((frames - 2) // 2):
        if graph is not None:
            wp.capture_launch(graph)
        else:
            s.step(st[0], st[1], None, None, dt)
            s.step(st[1], st[0], None, None, dt)
        if rec is not None:
            rec(st[0])
    wp.synchronize()
    return st[0], time.perf_counter() - t0


def log(k, v):
    res[k] = v
    print(k, v, flush=True)
    with open(OUT / "pd_contact_modes.json", "w") as f:
        json.dump(res, f, indent=1)


def case_stack(ins):
    m, s, a, b = stiff_on_soft_stack(0.02, device=dev, contact_in_solve=ins)
    st, w = run(m, s, 240)
    x = st.particle_q.numpy()
    log(f"stack_2cm_in_solve={ins}", dict(vmax=float(np.abs(st.particle_qd.numpy()).max()), zB=float(x[b, 2].mean()),
                                          nan=s.stats()["nan"], wall_s=w))
    m, s, a, b = stiff_on_soft_stack(0.01, device=dev, contact_in_solve=ins)
    gaps = []
    st, w = run(m, s, 180, rec=lambda q: gaps.append(min_gap(q.particle_q.numpy(), a, b, 0.01)))
    log(f"stack_1cm_in_solve={ins}", dict(min_gap=float(min(gaps)), vmax=float(np.abs(st.particle_qd.numpy()).max()),
                                          nan=s.stats()["nan"], wall_s=w))


def case_slide(ins):
    """``scenes.sliding_stack``, the scene of tests/stability/test_peridynamics_hard_cases.py."""
    m, s, ra, rb = sliding_stack(dev, contact_in_solve=ins)
    x0 = m.particle_q.numpy()
    st, w = run(m, s, 60)
    x = st.particle_q.numpy()
    log(f"slide_stack_in_solve={ins}", dict(travel_lower=float((x[ra, 0] - x0[ra, 0]).mean()),
                                            travel_upper=float((x[rb, 0] - x0[rb, 0]).mean()), coulomb=0.170))


def case_blocks(ins):
    """Two rubber blocks (effect_cost.run_pd's scene), cg x 10, 40 frames, at 1 cm and 0.5 cm."""
    for sc in (1.0, 2.0):
        dx = 0.01 / sc
        bl = newton.ModelBuilder()
        ra = nn.add_elastic_box(bl, lower=(0.0, 0.0, 0.0), upper=(0.2, 0.2, 0.1), spacing=dx, material=nn.RUBBER)
        rb = nn.add_elastic_box(bl, lower=(0.05, 0.05, 0.12), upper=(0.15, 0.15, 0.22), spacing=dx,
                                material=nn.RUBBER)
        bl.add_ground_plane()
        m = bl.finalize(dev)
        s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(solver="cg", iterations=10,
                                                                                      contact_in_solve=ins))
        ra, rb = np.array(list(ra)), np.array(list(rb))
        gaps = []
        st, w = run(m, s, 40, rec=lambda q: gaps.append(min_gap(q.particle_q.numpy(), ra, rb, dx)))
        log(f"two_blocks_x{sc}_in_solve={ins}", dict(particles=m.particle_count, gap_worst=float(min(gaps)),
                                                      gap_end=float(gaps[-1]), wall_s_38_frames=w,
                                                      nan=s.stats()["nan"]))


CASES = {"stack": case_stack, "slide": case_slide, "blocks": case_blocks}
for ins in (True, False):
    for part in args.parts:
        CASES[part](ins)

print(f"\n{'case':45s} result")
for k, v in res.items():
    if k != "device":
        print(f"{k:45s} " + ", ".join(f"{a} {b:.4g}" if isinstance(b, float) else f"{a} {b}" for a, b in v.items()))
pts = [(k.replace("two_blocks_", "").replace("_in_solve=True", " in solve").replace("_in_solve=False", " after solve"),
        v["wall_s_38_frames"], max(1.0 - v["gap_worst"], 1e-3)) for k, v in res.items() if k.startswith("two_blocks")]
if pts:
    accuracy_cost_plot(OUT / "pd_contact_modes.png", pts, xlabel=f"wall s, 38 frames ({res['device']})",
                       ylabel="deepest overlap [spacing]", title="PD body-body contact: in the solve vs after it")
