# SPDX-License-Identifier: Apache-2.0
"""Bad input gets a clear error that names the culprit (never a crash in a kernel, never garbage)."""

import math

import numpy as np
import pytest
import warp as wp

import newton
import newton_nonlocal as nn


def _builder():
    b = newton.ModelBuilder()
    nn.SolverNonlocalSPH.register_custom_attributes(b)
    return b


@pytest.mark.parametrize("spacing", [0.0, -0.01, float("nan"), math.inf])
def test_non_positive_spacing(spacing):
    with pytest.raises(ValueError, match="spacing"):
        nn.add_fluid_box(_builder(), lower=(0, 0, 0), upper=(1, 1, 1), spacing=spacing, material=nn.WATER)


@pytest.mark.parametrize("density", [0.0, -1000.0, float("nan")])
def test_non_positive_density(density):
    with pytest.raises(ValueError, match="density"):
        nn.FluidMaterial(density=density)


def test_density_unit_error():
    with pytest.raises(ValueError, match="kg/m\\^3"):
        nn.FluidMaterial(density=1.0e-3 * 0.5)  # g/cm^3-style value
    with pytest.raises(ValueError, match="viscosity"):
        nn.FluidMaterial(viscosity=-1.0)


def test_unknown_material():
    with pytest.raises(TypeError, match="FluidMaterial"):
        nn.add_fluid_box(_builder(), lower=(0, 0, 0), upper=(1, 1, 1), spacing=0.1, material="water")


def test_empty_fluid():
    with pytest.raises(ValueError, match="empty fluid"):
        nn.add_fluid_box(_builder(), lower=(0, 0, 0), upper=(0.01, 0.01, 0.01), spacing=0.1, material=nn.WATER)
    with pytest.raises(ValueError, match="empty fluid"):
        nn.add_fluid_particles(_builder(), np.zeros((0, 3)), spacing=0.1, material=nn.WATER)


def test_nan_positions():
    pos = np.zeros((3, 3))
    pos[1, 2] = np.nan
    with pytest.raises(ValueError, match="position 1"):
        nn.add_fluid_particles(_builder(), pos, spacing=0.1, material=nn.WATER)


def test_nan_positions_reaching_the_solver():
    b = _builder()
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.3, 0.3, 0.3), spacing=0.1, material=nn.WATER)
    m = b.finalize("cpu")
    q = m.particle_q.numpy()
    q[4] = np.nan
    m.particle_q.assign(q)
    with pytest.raises(ValueError, match="particle 4"):
        nn.SolverNonlocalSPH(m)


def test_no_fluid_and_unregistered_model():
    b = newton.ModelBuilder()
    b.add_particle(pos=(0, 0, 0), vel=(0, 0, 0), mass=1.0, radius=0.05)
    with pytest.raises(ValueError, match="register_custom_attributes"):
        nn.SolverNonlocalSPH(b.finalize("cpu"))
    b = _builder()
    b.add_particle(pos=(0, 0, 0), vel=(0, 0, 0), mass=1.0, radius=0.05)
    with pytest.raises(ValueError, match="no fluid particles"):
        nn.SolverNonlocalSPH(b.finalize("cpu"))


def test_fluid_inside_solid():
    b = _builder()
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.4, 0.4, 0.4), spacing=0.1, material=nn.WATER)
    b.add_shape_box(-1, xform=wp.transform((0.2, 0.2, 0.2), wp.quat_identity()), hx=0.1, hy=0.1, hz=0.1,
                    label="block")
    with pytest.raises(ValueError, match="inside solid shape 'block'"):
        nn.SolverNonlocalSPH(b.finalize("cpu"))


def test_bad_config_and_dt():
    with pytest.raises(ValueError, match="cfl"):
        nn.SolverNonlocalSPH.Config(cfl=2.0).validate()
    with pytest.raises(ValueError, match="dimension"):
        nn.SolverNonlocalSPH.Config(dimension=4).validate()
    b = _builder()
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.3, 0.3, 0.3), spacing=0.1, material=nn.WATER)
    m = b.finalize("cpu")
    s = nn.SolverNonlocalSPH(m)
    st = m.state()
    for dt in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="dt"):
            s.step(st, st, None, None, dt)


def test_2d_needs_a_plane():
    b = _builder()
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.3, 0.3, 0.3), spacing=0.1, material=nn.WATER)  # 3D block
    with pytest.raises(ValueError, match="2D mode"):
        nn.SolverNonlocalSPH(b.finalize("cpu"), nn.SolverNonlocalSPH.Config(dimension=2))


def test_a_flat_lattice_in_3d_warns():
    """A 2D lattice stepped by the 3D solver falls freely (measured: max |v| = g t over the first 0.1 s on
    scenes.hydrostatic_tank_2d): the solver says so and names the fix; a 3D block does not warn."""
    import warnings

    from newton_nonlocal.scenes import hydrostatic_tank_2d

    b, _ = hydrostatic_tank_2d(W=0.1, H=0.05, resolution=5)
    with pytest.warns(UserWarning, match="dimension=2"):
        nn.SolverNonlocalSPH(b.finalize("cpu"))
    b = newton.ModelBuilder()
    nn.add_fluid_box(b, lower=(0, 0, 0), upper=(0.05, 0.05, 0.05), spacing=0.01, material=nn.WATER)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        nn.SolverNonlocalSPH(b.finalize("cpu"))


def test_unsupported_shape_named():
    b = _builder()
    nn.add_fluid_box(b, lower=(0, 0, 1), upper=(0.3, 0.3, 1.3), spacing=0.1, material=nn.WATER)
    b.add_shape_heightfield(heightfield=newton.Heightfield(data=np.zeros((4, 4), np.float32), nrow=4, ncol=4,
                                                           hx=1.0, hy=1.0), label="terrain")
    with pytest.raises(ValueError, match="terrain"):
        nn.SolverNonlocalSPH(b.finalize("cpu"))
