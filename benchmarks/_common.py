"""Helpers shared by the benchmark scripts: machine info, source fingerprint, K&O scoring, CSV/JSON output."""

from __future__ import annotations

import csv
import datetime as _dt
import hashlib
import io
import json
import math
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

KO_L = 0.146
G = 9.81


def ko_frames(fps: float = 200.0, L: float = KO_L, T_end: float = 3.1) -> int:
    """Frames of 1/fps until the first frame at or past T = T_end (T = t sqrt(2g/L)), as in the card-1a test."""
    t_end = T_end * math.sqrt(L / (2.0 * G))
    n, t = 0, 0.0
    while t < t_end:
        t += 1.0 / fps
        n += 1
    return n


def ko_rms(T, Z) -> dict:
    """Relative RMS of Z(T) against the bundled Koshizuka & Oka table at its T > 0 points (linear interp)."""
    from newton_nonlocal.scenes import load_reference_csv

    ref = load_reference_csv("dam_break_koshizuka_oka_1996.csv")
    ref = ref[ref[:, 0] > 0]
    T, Z = np.asarray(T, float), np.asarray(Z, float)
    ok = ref[:, 0] <= T.max() + 1e-12
    z = np.interp(ref[ok, 0], T, Z)
    rel = (z - ref[ok, 1]) / ref[ok, 1]
    return {
        "rms_rel_percent": float(100.0 * np.sqrt(np.mean(rel**2))),
        "mean_rel_percent": float(100.0 * np.mean(rel)),
        "n_points": int(ok.sum()),
        "points": [(float(a), float(b), float(c), float(100 * d)) for a, b, c, d in zip(ref[ok, 0], ref[ok, 1], z, rel)],
    }


def source_fingerprint() -> str:
    """sha1 over newton_nonlocal/**/*.py: the solver is edited concurrently, so record what was measured."""
    h = hashlib.sha1()
    for p in sorted((REPO_ROOT / "newton_nonlocal").rglob("*.py")):
        h.update(str(p.relative_to(REPO_ROOT)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def _git(*args) -> str | None:
    try:
        return subprocess.run(["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def loadavg() -> list[float] | None:
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return None


def machine_info() -> dict:
    import newton
    import warp as wp

    import newton_nonlocal

    dirty = _git("status", "--porcelain", "--", "newton_nonlocal")
    return {
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "affinity_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "loadavg_start": loadavg(),
        "warp": wp.__version__,
        "newton": newton.__version__,
        "newton_nonlocal": newton_nonlocal.__version__,
        "git_commit": _git("rev-parse", "HEAD"),
        "newton_nonlocal_dirty": bool(dirty),
        "newton_nonlocal_source_sha1": source_fingerprint(),
        "device": "cpu",
        "note": "2 CPU cores shared with other sessions: wall times are upper bounds; cpu_s is the process CPU time",
    }


def write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k)) for k in columns})


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    return "" if v is None else v


def write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=1, default=_json_default))


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def print_table(rows: list[dict], cols: list[tuple[str, str, str]]) -> str:
    """cols: (key, header, format). Returns the table text (also printed)."""
    cells = [[h for _, h, _ in cols]]
    for r in rows:
        line = []
        for k, _, fmt in cols:
            v = r.get(k)
            line.append("-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt))
        cells.append(line)
    w = [max(len(c[i]) for c in cells) for i in range(len(cols))]
    text = "\n".join("  ".join(c[i].rjust(w[i]) for i in range(len(cols))) for c in cells)
    print(text, flush=True)
    return text


def accuracy_cost_plot(path: Path, points: list[tuple[str, float, float]], *, xlabel: str, ylabel: str, title: str,
                       line: bool = False, size=(5.0, 3.4)) -> None:
    """Log-log plot of ``(label, cost, error)`` points, each annotated with its label (the accuracy-vs-cost plots
    of the benchmarks); ``line`` joins them in order. Needs matplotlib (the ``plots`` extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=size)
    xs, ys = [p[1] for p in points], [p[2] for p in points]
    ax.loglog(xs, ys, "o-" if line else "o")
    for label, x, y in points:
        ax.annotate(label, (x, y), fontsize=7 if line else 6, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


_UNITS = {"B": 1, "KB": 1024, "MB": 1024**2, "GB": 1024**3}


def live_bytes(tracker, device: str) -> int:
    """Live bytes the tracker reports on ``device`` ('cpu' or 'cuda:0'); its report is text, in binary units."""
    f = io.StringIO()
    tracker.report(file=f, max_items=0)
    text = f.getvalue()
    block = text.split("Live allocations:", 1)[1] if "Live allocations:" in text else ""
    name = "cpu" if device == "cpu" else device
    m = re.search(rf"^\s*{re.escape(name)}\s+\d+\s+\(([\d.]+)\s*([KMG]?B)\)", block, re.M)
    return int(float(m.group(1)) * _UNITS[m.group(2)]) if m else 0
