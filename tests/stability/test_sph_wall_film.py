# SPDX-License-Identifier: Apache-2.0
"""Hard case of the SPH velocity update (issue 2, promise 2): a film one particle thick, squeezed along a wall.

Its neighbours all lie in the film's plane and its density sum shows no air, so the moment of the pressure-carrying
pairs has almost no support normal to the wall and its inverse amplified the gradient along the normal ~1000x: in
the default scene (``examples/scenes/dam_break.usda``) such a particle was shot at 144 m/s (docs/sph.md, "Found and
bounded"). ``MOMENT_FLOOR`` in ``solvers/sph/kernels.py`` bounds the gain. Here one projection of a 12 x 12 film at
half a spacing from a wall, its particles jittered normal to the wall by 5 % of a spacing (seeded), moving at
(0.3, 0, -0.5) m/s; with no structure normal to the wall, the normal speed should stay near the initial 0.3 m/s.
"""

import numpy as np
import pytest
import warp as wp

import newton
import newton_nonlocal as nn


def _film_normal_speed(compression: float) -> float:
    dx = 0.01
    rng = np.random.default_rng(3)
    g = np.arange(12) * compression * dx
    Y, Z = np.meshgrid(g, g + 0.02, indexing="ij")
    pos = np.c_[0.5 * dx + rng.normal(0.0, 0.05 * dx, Y.size), Y.ravel(), Z.ravel()]
    b = newton.ModelBuilder()
    nn.add_fluid_particles(b, pos, spacing=dx, material=nn.FluidMaterial(), velocities=(0.3, 0.0, -0.5))
    b.add_shape_box(-1, xform=wp.transform((-0.05, 0.05, 0.05), wp.quat_identity()), hx=0.05, hy=0.2, hz=0.2)
    m = b.finalize("cpu")
    s = nn.SolverNonlocalSPH(m)
    s0, s1 = m.state(), m.state()
    s.step(s0, s1, None, None, 1.0e-3)
    assert np.all(np.isfinite(s1.particle_qd.numpy()))
    return float(np.abs(s1.particle_qd.numpy()[:, 0]).max())


@pytest.mark.parametrize("compression", [
    0.8,
    pytest.param(0.7, marks=pytest.mark.xfail(strict=True, reason=(
        "measured 2026-12-24: a film squeezed to 0.7 spacing (twice the areal density) gets 17.8 m/s normal to the "
        "wall in one projection with the moment floor (36.7 m/s without): the floor at 0.05 still allows a 20x "
        "gain, and the film is solved as interior fluid (its density sum shows no air); not fixed"))),
])
def test_squeezed_wall_film_is_not_shot_off_the_wall(compression):
    """Measured 2026-12-24: at 0.8 spacing (100 of 144 particles without air) the fastest normal speed is 0.51 m/s
    with the floor, 1.11 m/s without it (the code before); at 0.9 spacing (every particle has air) 0.30 m/s either
    way."""
    assert _film_normal_speed(compression) < 0.6
