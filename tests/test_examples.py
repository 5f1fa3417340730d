# SPDX-License-Identifier: Apache-2.0
"""The examples run headless in test mode (``--viewer null --test``) on the CPU, as Newton tests its own."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

EXAMPLES = [
    ("example_hydrostatic_tank.py", ["--num-frames", "30"]),
    ("example_rotating_patch_2d.py", ["--num-frames", "50"]),
    ("example_dam_break_3d.py", ["--num-frames", "10", "--spacing", "0.05"]),
    ("example_cantilever.py", ["--num-frames", "5"]),
    ("example_squashed_bunny.py", ["--num-frames", "120"]),
    ("example_cloth_drape.py", ["--num-frames", "60"]),
    ("example_twisting_rod.py", ["--num-frames", "60"]),
    ("example_plastic_dent.py", ["--num-frames", "90"]),
    ("example_breaking_bar.py", ["--num-frames", "60"]),
    ("example_oscillating_drop.py", ["--num-frames", "160"]),
    ("example_mixing_2d.py", ["--num-frames", "90"]),
    ("example_plate_on_sand.py", ["--num-frames", "120"]),
    ("example_capillary_waves_2d.py", ["--num-frames", "50"]),
    ("example_viscoelastic_slump.py", ["--num-frames", "72"]),
    ("example_water_on_cloth.py", ["--num-frames", "30"]),
    ("example_robot_in_sand.py", ["--num-frames", "160", "--spacing-scale", "2", "--stand", "0.15", "--squat-hz", "2"]),
    ("example_scoop.py", ["--num-frames", "84"]),
]


@pytest.mark.parametrize("name,extra", EXAMPLES, ids=[e[0] for e in EXAMPLES])
def test_example_runs(name, extra):
    cmd = [sys.executable, os.path.join(ROOT, "examples", name), "--viewer", "null", "--test", "--device", "cpu",
           "--quiet", *extra]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-4000:]
