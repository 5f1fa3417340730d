# SPDX-License-Identifier: Apache-2.0
"""Several fluids in one SolverNonlocalSPH scene (issue 3; thesis 4.6; docs/sph.md, "Several fluids").

- Miscible pair: Fick's law from a sharp interface between two fluids at rest (no gravity) has the closed form
  ``phi(x, t) = erfc((x - x0) / (2 sqrt(D t))) / 2`` (Crank, *The Mathematics of Diffusion*, 2nd ed. 1975,
  eq. 2.14); the component volumes are conserved exactly by the pair fluxes.
- Immiscible pair of density ratio 0.8 started upside down (the Rayleigh-Taylor configuration) must end in two
  layers with the heavy fluid below and a flat interface.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import newton_nonlocal as nn
from newton_nonlocal.scenes import fluid_pair_2d, interface_profile, run_fick

wp.config.log_level = wp.LOG_WARNING


def test_miscible_interface_follows_ficks_law_and_converges():
    """Fick's law from a sharp interface (closed form, Crank eq. 2.14), D = 1e-4 m^2/s, t = 2 s (diffusion length
    2 sqrt(D t) = 28 mm, 2.8 spacings at 20 across): RMS error of the dye fraction against the erfc profile. Measured 0.025 /
    0.0061 / 0.0021 at 10 / 20 / 40 spacings across the 0.2 m slab."""
    r = run_fick(resolution=20)
    s, st, phi0, phi, e20 = r["solver"], r["state"], r["phi0"], r["phi"], r["rms_error"]
    assert s.active_effects[0] == "mixing"
    assert e20 < 0.012, e20
    e10 = run_fick(resolution=10)["rms_error"]
    assert e10 > 2.5 * e20, (e10, e20)  # converges with resolution
    # no flow is started by the exchange (equal densities, no gravity), fractions stay in [0, 1] and sum to 1
    assert np.abs(st.particle_qd.numpy()).max() < 1.0e-6
    assert phi.min() >= -1.0e-6 and phi.max() <= 1.0 + 1.0e-6
    assert np.abs(phi.sum(axis=1) - 1.0).max() < 1.0e-5
    np.testing.assert_allclose(phi.sum(axis=0), phi0.sum(axis=0), rtol=1.0e-5)


def test_miscible_dye_mixes_under_gravity_and_conserves_each_component():
    """A heavier miscible dye (1200 kg/m^3) over water in a tank: it sinks and mixes (Rayleigh-Taylor), while
    the volume of each component, the total mass and the fraction bounds hold to round-off."""
    dye = nn.FluidMaterial(1200.0, 1.0e-3, diffusivity=2.0e-4, name="dye")
    water = nn.FluidMaterial(1000.0, 1.0e-3, diffusivity=2.0e-4, name="water")
    bld, info = fluid_pair_2d(water, dye, resolution=20, split="z")
    m = bld.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, redistribution=0.3))
    mix = s.pipeline.get("mixing")
    st = m.state()
    phi0 = s.volume_fractions().numpy().sum(axis=0)
    m0 = float(m.particle_mass.numpy().astype(np.float64).sum())
    for _ in range(60):
        s.step(st, st, None, None, 1.0 / 60.0)
    phi = s.volume_fractions().numpy()
    np.testing.assert_allclose(phi.sum(axis=0), phi0, rtol=1.0e-5)
    assert abs(float(mix.mass.numpy().astype(np.float64).sum()) / m0 - 1.0) < 1.0e-5
    assert phi.min() >= -1.0e-6 and phi.max() <= 1.0 + 1.0e-6
    dye_row = int(np.argmax(m.sph.material_density.numpy()))
    mixed = np.mean((phi[:, dye_row] > 0.05) & (phi[:, dye_row] < 0.95))
    assert mixed > 0.25, mixed  # measured 0.40 at 1 s (0 at the start)
    # each particle's rest density is the volume-fraction average of its components
    rho = mix.density.numpy()
    np.testing.assert_allclose(rho, phi @ m.sph.material_density.numpy(), rtol=1.0e-5)
    assert np.all(np.isfinite(st.particle_qd.numpy()))


def _layers(redistribution: float, seconds: float):
    heavy = nn.FluidMaterial(1000.0, 1.0e-3, name="water")
    light = nn.FluidMaterial(800.0, 1.0e-3, name="oil")
    bld, info = fluid_pair_2d(light, heavy, W=0.4, H=0.4, resolution=20, split="z")  # heavy on top
    m = bld.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, redistribution=redistribution))
    assert "mixing" not in s.active_effects  # immiscible: no exchange, no fractions
    assert s.volume_fractions() is None
    st = m.state()
    lower = m.sph.material_density.numpy()[m.sph.material.numpy()] > 900.0
    for _ in range(int(seconds * 60)):
        s.step(st, st, None, None, 1.0 / 60.0)
    q = st.particle_q.numpy()
    assert np.all(np.isfinite(q))
    return interface_profile(q, lower, info["spacing"]), info["spacing"]


@pytest.mark.xfail(strict=True, reason="the overturning is chaotic and the bounds held for one sample: misplaced / "
                   "std 3 % / 0.68 dx (2026-12-15 code), but 2.25 % / 1.14 dx, 1.75 % / 1.34 dx and std 1.10 dx with "
                   "its water viscosity at 1.3x / 0.7x / 1.001x; with the Morris viscosity 3.75 % / 1.41 dx (free "
                   "slip) and 6.25 % / 2.12 dx (no-slip walls, the default; measured 2026-12-25)")
def test_immiscible_layers_settle_with_redistribution():
    """Water (1000) over oil (800), 400 particles: after 6 s the water is below (misplaced <= 5 %) and the interface
    is flat (column-to-column std <= 1 spacing). Needs ``redistribution = 0.3`` (see the strict xfail below)."""
    (misplaced, mean, std), dx = _layers(0.3, 6.0)
    assert misplaced <= 0.05, misplaced
    assert std <= 1.0 * dx, std / dx


@pytest.mark.xfail(strict=True, reason="the default solver (no redistribution) reaches NaN at ~1.75 s in the "
                   "overturning layers: the tank-at-rest instability of issue 2, amplified by the density contrast")
def test_immiscible_layers_settle_default_solver():
    (misplaced, mean, std), dx = _layers(0.0, 3.0)
    assert misplaced <= 0.05


def test_mixing_bad_input_and_effects_on_demand():
    with pytest.raises(ValueError, match="diffusivity"):
        nn.FluidMaterial(1000.0, diffusivity=-1.0e-5)
    with pytest.raises(ValueError, match="m\\^2/s"):
        nn.FluidMaterial(1000.0, diffusivity=5.0)
    # one miscible fluid with an immiscible one: the effect runs, but nothing crosses to the immiscible fluid
    a = nn.FluidMaterial(1000.0, diffusivity=1.0e-3, name="a")
    b = nn.FluidMaterial(1000.0, diffusivity=0.0, name="b")
    bld, _ = fluid_pair_2d(a, b, resolution=10, split="x", tank=False, gravity=0.0)
    m = bld.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2))
    st = m.state()
    phi0 = s.volume_fractions().numpy().copy()
    for _ in range(5):
        s.step(st, st, None, None, 0.05)
    np.testing.assert_array_equal(s.volume_fractions().numpy(), phi0)
    # surface tension and mixing together are refused by name
    c = nn.FluidMaterial(1000.0, surface_tension=0.07, diffusivity=1.0e-5, name="c")
    bld, _ = fluid_pair_2d(c, c, resolution=10, tank=False, gravity=0.0)
    with pytest.raises(ValueError, match="miscible"):
        nn.SolverNonlocalSPH(bld.finalize("cpu"), nn.SolverNonlocalSPH.Config(dimension=2))
