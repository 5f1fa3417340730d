# SPDX-License-Identifier: Apache-2.0
"""Card 10 (cantilever) with SolverProjectivePeridynamics: first bending frequency and static sag.

Beam: ``scenes.cantilever`` (L = 0.2 m, 0.01 m square section, 40 x 4 x 4 particles + 3 clamped layers).

- ``frequency``: no gravity, initial velocity in the shape of the first Euler-Bernoulli mode (1 cm/s at the
  tip), undamped; steps at the acoustic CFL ``--cfl`` (dt = cfl dx / sqrt(E / rho)) with ``cg`` and
  ``--iterations`` local/global iterations; the period from the first two zero crossings of the tip
  (T = 2 (t2 - t1)), reported as f / f1 with f1 = 1.8751^2 / (2 pi) sqrt(EI / (rho A L^4)). One run per
  ``--betas`` value of ``deviatoric_fraction``.
- ``relax`` (``--relax``): the discrete model's static equilibrium under self weight by
  ``SolverProjectivePeridynamics.relax_static`` (deviatoric_fraction 0), for each ``--bs`` and ``--cells``: v/L and
  u/L against the elastica. This is the reference for the static sag; the dynamic relaxation below stalls.
  ``--as`` adds card 10's tip-load cases (a dead force ``a E I / L^2`` on the last cross-section, no gravity).
- ``static`` (``--static``): self weight, dynamic relaxation at the acoustic CFL with the same solver as the
  frequency runs (``cg``, ``--iterations``; they give the right dynamics, truncated Jacobi sweeps do not, see
  docs/peridynamics.md) and critical drag for the first mode (``Config.drag = 2 omega1``) for ``--periods``
  first-mode periods; tip v/L against the elastica (card table). Reports the tip over time so that a run that
  has not converged shows it.

    python3 benchmarks/pd_cantilever.py                 # frequencies for beta 0, 1/3, 2/3 (~15 min here)
    python3 benchmarks/pd_cantilever.py --static        # + static sag for the same betas (~10 min each)
    python3 benchmarks/pd_cantilever.py --relax --cells 2 4 --as 1 5 --docs   # static equilibria (relax_static)

On CUDA each pair of steps is captured once in a CUDA graph and replayed; the tip is recorded on the device every
step and read every 512 steps (``ms_per_step`` then measures the solver, not host round trips).

Writes <out>/pd_cantilever.{csv,json}; with --docs a copy of the CSV in docs/data/.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, machine_info, print_table, write_csv, write_json  # noqa: E402

import warp as wp  # noqa: E402

import newton_nonlocal as nn  # noqa: E402
from newton_nonlocal.scenes import cantilever, elastica_reference  # noqa: E402


@wp.kernel
def _record_tip(q: wp.array[wp.vec3], tip: wp.array[wp.int32], counter: wp.array[wp.int32],
                hist: wp.array[wp.vec3]):
    """Append the mean position of the tip cross-section to ``hist`` (one thread; a device counter, so that the
    launch can sit in a CUDA graph)."""
    k = counter[0]
    acc = wp.vec3(0.0)
    for a in range(tip.shape[0]):
        acc += q[tip[a]]
    if k < hist.shape[0]:
        hist[k] = acc / float(tip.shape[0])
    counter[0] = k + 1


class _Stepper:
    """Steps the beam two steps at a time (``st -> s1 -> st``), each followed by a device-side record of the tip;
    on CUDA the pair is captured once in a graph and replayed, and the tip history is read every ``chunk`` pairs
    (no host round trip per step)."""

    def __init__(self, solver, st, s1, tip, dt: float, device: str, chunk: int = 256):
        self.solver, self.st, self.s1, self.dt, self.chunk = solver, st, s1, dt, chunk
        dev = wp.get_device(device)
        self.tip = wp.array(np.asarray(tip, np.int32), dtype=wp.int32, device=dev)
        self.counter = wp.zeros(1, dtype=wp.int32, device=dev)
        self.hist = wp.zeros(2 * chunk, dtype=wp.vec3, device=dev)
        self.graph = None
        self.steps = 0
        if dev.is_cuda:
            self._pair()  # eager once: loads the modules and any lazily allocated buffers
            self._drain()
            with wp.ScopedCapture(device=dev) as cap:
                self._pair()
            self.graph = cap.graph

    def _pair(self):
        s = self.solver
        s.step(self.st, self.s1, None, None, self.dt)
        wp.launch(_record_tip, dim=1, inputs=[self.s1.particle_q, self.tip, self.counter, self.hist],
                  device=self.counter.device)
        s.step(self.s1, self.st, None, None, self.dt)
        wp.launch(_record_tip, dim=1, inputs=[self.st.particle_q, self.tip, self.counter, self.hist],
                  device=self.counter.device)
        self.steps += 2

    def _drain(self) -> np.ndarray:
        n = int(self.counter.numpy()[0])
        out = self.hist.numpy()[:n].copy()
        self.counter.zero_()
        return out

    def advance(self) -> np.ndarray:
        """Run ``chunk`` pairs; returns the tip positions after each step, ``(2 * chunk, 3)`` [m]."""
        for _ in range(self.chunk):
            if self.graph is not None:
                wp.capture_launch(self.graph)
                self.steps += 2
            else:
                self._pair()
        return self._drain()


def frequency(b: float, beta: float, cfl: float, iterations: int, cells: int = 4, device: str = "cpu") -> dict:
    c = cantilever(b=b, gravity=False, deviatoric_fraction=beta, cells_across=cells)
    m = c.builder.finalize(device)
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(
        solver="cg", iterations=iterations, max_displacement=0.0))
    q0 = m.particle_q.numpy()
    st, s1 = m.state(), m.state()
    st.particle_qd.assign(c.mode1_velocity(q0, 0.01).astype(np.float32))
    dt = cfl * c.spacing / math.sqrt(c.E / c.material.density)
    T1 = 2.0 * math.pi / c.omega1
    t0 = time.perf_counter()
    run = _Stepper(s, st, s1, c.tip, dt, device, chunk=64 if device == "cpu" else 256)
    z = [float(q0[c.tip, 2].mean() - 0.5 * c.t)]
    cross = []
    while len(z) * dt < 3.0 * T1 and len(cross) < 2:
        z.extend((run.advance()[:, 2] - 0.5 * c.t).tolist())
        zz = np.asarray(z)
        t = np.arange(len(zz)) * dt
        k = np.where((np.sign(zz[1:]) != np.sign(zz[:-1])) & (zz[:-1] != 0.0) & (t[1:] > 0.1 * T1))[0]
        cross = [t[i + 1] - dt * zz[i + 1] / (zz[i + 1] - zz[i]) for i in k[:2]]
    wall = time.perf_counter() - t0
    ratio = T1 / (2.0 * (cross[1] - cross[0])) if len(cross) == 2 else float("nan")
    return {"case": "frequency", "b": b, "cells_across": cells, "particles": m.particle_count, "steps": run.steps,
            "deviatoric_fraction": beta, "cfl": cfl, "iterations": iterations, "f_over_f1": ratio, "wall_s": wall,
            "ms_per_step": 1000.0 * wall / max(run.steps, 1), "graph": run.graph is not None}


def static(b: float, beta: float, periods: float, iterations: int, cells: int = 4, device: str = "cpu") -> dict:
    c = cantilever(b=b, deviatoric_fraction=beta, cells_across=cells)
    m = c.builder.finalize(device)
    s = nn.SolverProjectivePeridynamics(m, nn.SolverProjectivePeridynamics.Config(
        solver="cg", iterations=iterations, drag=2.0 * c.omega1, max_displacement=0.0))
    st, s1 = m.state(), m.state()
    dt = c.spacing / math.sqrt(c.E / c.material.density)
    n = int(periods * 2.0 * math.pi / c.omega1 / dt)
    t0 = time.perf_counter()
    run = _Stepper(s, st, s1, c.tip, dt, device, chunk=64 if device == "cpu" else 256)
    tips = []
    while run.steps < n:
        tips.append(run.advance())
    tip = np.concatenate(tips)
    v = -(tip[:, 2] - 0.5 * c.t) / c.L
    hist = [float(v[k]) for k in np.linspace(0, len(v) - 1, 11).astype(int)]
    ref = elastica_reference("self_weight").get(b, (float("nan"),))[0]
    wall = time.perf_counter() - t0
    return {"case": "static", "b": b, "cells_across": cells, "particles": m.particle_count, "steps": run.steps,
            "deviatoric_fraction": beta, "cfl": 1.0, "iterations": iterations,
            "periods": periods, "v_over_L": hist[-1],
            "elastica": ref, "v_over_L_history": hist, "still_growing": bool(hist[-1] > hist[-2] * 1.005),
            "wall_s": wall, "ms_per_step": 1000.0 * wall / max(run.steps, 1), "graph": run.graph is not None}


def relax(b: float, cells: int, device: str = "cpu", a: float | None = None, iterations: int = 200000,
          tolerance: float = 1.0e-4) -> dict:
    """The discrete model's static equilibrium (``relax_static``, deviatoric_fraction 0) under self weight ``b``, or
    with ``a`` under a dead tip load ``a = P L^2 / EI`` (no gravity; the modulus of the b = 1 beam)."""
    c = cantilever(b=1.0 if a is not None else b, deviatoric_fraction=0.0, cells_across=cells, tip_load=a)
    m = c.builder.finalize(device)
    s = nn.SolverProjectivePeridynamics(m)
    st = m.state()
    c.apply_tip_load(st)
    t0 = time.perf_counter()
    info = s.relax_static(st, iterations=iterations, tolerance=tolerance)
    wall = time.perf_counter() - t0
    v, u = c.tip_deflection(st.particle_q.numpy())
    ref = elastica_reference("self_weight")[b] if a is None else elastica_reference("tip")[a]
    return {"case": "relax" if a is None else "relax_tip", "load": "self_weight" if a is None else "tip",
            "b": b if a is None else a, "cells_across": cells, "particles": m.particle_count,
            "steps": info["iterations"], "tolerance": tolerance,
            "deviatoric_fraction": 0.0, "v_over_L": v, "elastica": ref[0], "u_over_L": u, "elastica_u": ref[1],
            "err_v": v / ref[0] - 1.0, "err_u": u / ref[1] - 1.0, "converged": info["converged"], "wall_s": wall,
            "ms_per_step": 1000.0 * wall / max(info["iterations"], 1)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--betas", nargs="+", type=float, default=[0.0, 1.0 / 3.0, 2.0 / 3.0])
    ap.add_argument("--b", type=float, default=1.0)
    ap.add_argument("--cfl", type=float, default=1.0)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--static", action="store_true")
    ap.add_argument("--relax", action="store_true",
                    help="only the static equilibrium by relax_static (deviatoric_fraction 0) for --cells and --bs")
    ap.add_argument("--bs", type=float, nargs="+", default=[1.0, 10.0], help="--relax: loads b = q L^3 / EI")
    ap.add_argument("--max-iterations", type=int, default=200000, help="--relax: relax_static's iteration cap")
    ap.add_argument("--tolerances", type=float, nargs="*", default=[1e-2, 1e-3, 1e-5, 1e-6],
                    help="--relax: relax_static tolerances [spacings per check] swept for the first --bs at the "
                         "smallest --cells (the default 1e-4 is always run)")
    ap.add_argument("--as", dest="tip_loads", type=float, nargs="*", default=[],
                    help="--relax: also tip loads a = P L^2 / EI (card 10's tip table, e.g. 1 5)")
    ap.add_argument("--static-only", action="store_true", help="the static sag without the frequency runs")
    ap.add_argument("--periods", type=float, default=2.5)
    ap.add_argument("--out", default="out/benchmarks")
    ap.add_argument("--cells", type=int, nargs="+", default=[4],
                    help="particles across the section, one run each (4: 1,328 particles; 8: 10,432; 12: 34,992)")
    ap.add_argument("--device", default="cpu", help="Warp device (cuda:0 for the resolution study)")
    ap.add_argument("--name", default="pd_cantilever", help="output file stem")
    ap.add_argument("--docs", action="store_true")
    a = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    rows = []
    out = Path(a.out)
    cols = ["case", "b", "cells_across", "particles", "steps", "deviatoric_fraction", "cfl", "iterations", "f_over_f1",
            "periods", "v_over_L", "elastica", "still_growing", "wall_s", "ms_per_step", "graph"]

    def save():  # after every run, so that a run cut off by a time limit keeps what it measured
        write_json(out / f"{a.name}.json", {"machine": machine_info(), "device": a.device, "rows": rows})
        write_csv(out / f"{a.name}.csv", rows, cols)

    if a.relax:
        rcols = ["case", "load", "b", "cells_across", "particles", "tolerance", "steps", "v_over_L", "elastica",
                 "err_v", "u_over_L", "elastica_u", "err_u", "converged", "wall_s", "ms_per_step"]
        runs = [(b, None, cells, 1.0e-4) for b in a.bs for cells in a.cells]
        runs += [(None, ta, cells, 1.0e-4) for ta in a.tip_loads for cells in a.cells]
        # the tolerance knob (accuracy against cost): the first load at the coarsest resolution
        runs += [(a.bs[0], None, min(a.cells), tol) for tol in a.tolerances if tol != 1.0e-4]
        for b, ta, cells, tol in runs:
            r = relax(b, cells, a.device, a=ta, iterations=a.max_iterations, tolerance=tol)
            print(f"relax {r['load']} {'b' if ta is None else 'a'}={r['b']:g} cells={cells} tol={tol:g}: "
                  f"v/L = {r['v_over_L']:.5f} ({100 * r['err_v']:+.2f} %), u/L = "
                  f"{r['u_over_L']:.5f} ({100 * r['err_u']:+.1f} %), {r['steps']} iterations "
                  f"({r['wall_s']:.0f} s)", flush=True)
            rows.append(r)
            write_json(out / f"{a.name}_relax.json", {"machine": machine_info(), "device": a.device, "rows": rows})
            write_csv(out / f"{a.name}_relax.csv", rows, rcols)
        print_table(rows, [("load", "load", "s"), ("b", "b or a", "g"), ("cells_across", "cells", "d"),
                           ("tolerance", "tolerance", "g"), ("v_over_L", "v/L", ".5f"),
                           ("err_v", "err v", "+.4f"), ("u_over_L", "u/L", ".5f"), ("err_u", "err u", "+.3f"),
                           ("steps", "iterations", "d"), ("wall_s", "wall s", ".0f")])
        if a.docs:
            shutil.copy(out / f"{a.name}_relax.csv", REPO_ROOT / "docs" / "data" / f"{a.name}_relax.csv")
        return
    for cells in a.cells:
        for beta in a.betas:
            if not a.static_only:
                r = frequency(a.b, beta, a.cfl, a.iterations, cells, a.device)
                print(f"cells={cells} frequency beta={beta:.3f}: f/f1 = {r['f_over_f1']:.4f} ({r['wall_s']:.0f} s)",
                      flush=True)
                rows.append(r)
                save()
            if a.static or a.static_only:
                r = static(a.b, beta, a.periods, a.iterations, cells, a.device)
                print(f"cells={cells} static beta={beta:.3f}: v/L = {r['v_over_L']:.4f} (elastica "
                      f"{r['elastica']:.4f}), still growing: {r['still_growing']} ({r['wall_s']:.0f} s)", flush=True)
                rows.append(r)
                save()
    print_table(rows, [("case", "case", "s"), ("cells_across", "cells", "d"), ("deviatoric_fraction", "beta", ".3f"),
                       ("f_over_f1", "f/f1", ".4f"), ("v_over_L", "v/L", ".4f"), ("wall_s", "wall s", ".0f")])
    if a.docs:
        (REPO_ROOT / "docs" / "data").mkdir(parents=True, exist_ok=True)
        shutil.copy(out / f"{a.name}.csv", REPO_ROOT / "docs" / "data" / f"{a.name}.csv")

if __name__ == "__main__":
    main()
