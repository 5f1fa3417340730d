# SPDX-License-Identifier: Apache-2.0
"""Stability: a 10 m/s jet against a sheet thinner than one spacing does not tunnel (sphere-traced advection)."""

import numpy as np
import warp as wp

import newton
import newton_nonlocal as nn


def test_fast_jet_against_thin_box():
    dx = 0.01
    b = newton.ModelBuilder()
    b.gravity = (0.0, 0.0, 0.0)
    nn.add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(0.06, 0.5 * dx, 0.04), spacing=dx,
                     material=nn.WATER, velocity=(10.0, 0.0, 0.0), dimension=2)
    half = 0.15 * dx  # the sheet is 0.3 spacings thick
    wall_x = 0.1
    # tall enough that the splash (10 m/s for 0.1 s) cannot go around it
    b.add_shape_box(-1, xform=wp.transform((wall_x, 0.0, 0.0), wp.quat_identity()), hx=half, hy=0.5, hz=5.0,
                    label="thin_sheet")
    m = b.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, cfl=1.0, max_substeps=8))
    s0, s1 = m.state(), m.state()
    for _ in range(10):
        s.step(s0, s1, None, None, 1.0 / 100.0)  # 10 cm per frame: 10 spacings, 30 sheet thicknesses
        s0, s1 = s1, s0
        q = s0.particle_q.numpy()
        assert np.all(np.isfinite(q))
        assert q[:, 0].max() < wall_x - half, "a particle crossed the sheet"
    assert s.stats()["nan_particles"] == 0


def test_fast_jet_into_sharp_mesh_corner():
    """The jet hits the edge of a triangle-mesh box turned 45 degrees (a sharp corner of the SDF)."""
    dx = 0.01
    b = newton.ModelBuilder()
    b.gravity = (0.0, 0.0, 0.0)
    nn.add_fluid_box(b, lower=(0.0, -0.5 * dx, -0.02), upper=(0.06, 0.5 * dx, 0.02), spacing=dx,
                     material=nn.WATER, velocity=(10.0, 0.0, 0.0), dimension=2)
    mesh = newton.Mesh.create_box(0.03, 0.5, 0.03)
    rot = wp.quat_from_axis_angle(wp.vec3(0.0, 1.0, 0.0), 0.25 * np.pi)
    b.add_shape_mesh(-1, mesh=mesh, xform=wp.transform((0.13, 0.0, 0.0), rot), label="wedge")
    m = b.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2))
    s0, s1 = m.state(), m.state()
    corner_x = 0.13 - 0.03 * np.sqrt(2.0)
    for _ in range(8):
        s.step(s0, s1, None, None, 1.0 / 100.0)
        s0, s1 = s1, s0
        q = s0.particle_q.numpy()
        assert np.all(np.isfinite(q))
        # inside the rotated square |x'| + |z'| < 0.03 sqrt(2) (in the x-z plane): no particle may be there
        inside = np.abs(q[:, 0] - 0.13) + np.abs(q[:, 2]) < 0.03 * np.sqrt(2.0) - 0.25 * dx
        assert not np.any(inside), f"{int(inside.sum())} particles inside the wedge"
    # the jet really met the corner: it was split and deflected sideways
    assert np.abs(s0.particle_qd.numpy()[:, 2]).max() > 1.0
    assert corner_x > 0.06
