# SPDX-License-Identifier: Apache-2.0
"""Surface tension of SolverNonlocalSPH (experimental) against validation card 6.

Card 6 (Rayleigh 1879; Lamb 1932 sec. 275; SPH use: Morris 2000, Adami et al. 2010): a free water drop without
gravity, R = 1 mm, sigma = 0.0728 N/m, rho = 1000 kg/m^3. Laplace jump at rest sigma / R (2D) and 2 sigma / R
(3D), within 5 % at R / dx = 20 and converging; inviscid mode-2 period 2 pi / sqrt(6 sigma / (rho R^3)) (2D) and
2 pi / sqrt(8 sigma / (rho R^3)) (3D), within 5 % at R >= 15 dx (10 % at R = 10 dx), scaling as R^(3/2);
parasitic velocity at rest <= 1e-3 sqrt(sigma / (rho R)). Drops are sampled in shells
(:func:`newton_nonlocal.add_fluid_sphere`); the references are computed from the sampled radius
(:func:`newton_nonlocal.scenes.drop`). What fails is kept as strict xfail with the measured numbers.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import warp as wp

import newton
import newton_nonlocal as nn
from newton_nonlocal.scenes import drop, run_drop

wp.config.log_level = wp.LOG_WARNING


def _run(d, **kw):
    return run_drop(d, **kw)


def _late_pressure(rows):
    return float(np.mean([r["pressure"] for r in rows[len(rows) // 2:]]))


def test_laplace_jump_2d_two_resolutions():
    """Card 6: 2D Laplace jump sigma / R within 5 % at R / dx = 10 and 20 (drops at rest, mean over 1-2 ms)."""
    errs = []
    for cells in (10, 20):
        rows, _, s = _run(drop(cells=cells, dimension=2), ms=2.0)
        assert s.active_effects == ("forces", "viscosity", "surface_tension", "pressure", "advect")
        p = _late_pressure(rows)
        errs.append(abs(p - 1.0))
        assert abs(p - 1.0) < 0.05, f"R/dx = {cells}: interior pressure {p:.4f} x sigma/R"
        assert max(r["vmax"] for r in rows) < 0.3
    # converging: the finer drop is not worse (to the 1 % noise of the time average)
    assert errs[1] <= errs[0] + 0.01


def test_laplace_jump_3d():
    """Card 6: 3D Laplace jump 2 sigma / R within 5 % at R / dx = 10 (mean over 1-2 ms)."""
    rows, _, _ = _run(drop(cells=10, dimension=3), ms=2.0)
    p = _late_pressure(rows)
    assert abs(p - 1.0) < 0.05, f"interior pressure {p:.4f} x 2 sigma/R"


@pytest.mark.slow
def test_laplace_jump_3d_at_20_spacings():
    """Card 6: 3D Laplace jump within 5 % at R / dx = 20 (33,487 particles, 1.5 ms; measured 0.993, ~40 s here).
    This spacing (50 um) is where the velocity update's float32 overflow froze the fluid (tests/unit/test_small_scales.py)."""
    rows, _, _ = _run(drop(cells=20, dimension=3), ms=1.5)
    p = _late_pressure(rows)
    assert abs(p - 1.0) < 0.05, f"interior pressure {p:.4f} x 2 sigma/R"
    assert max(r["vmax"] for r in rows) > 0.0  # the fluid moves (it was frozen by the overflow)


@pytest.mark.slow
def test_mode2_period_3d():
    """Card 6: 3D Rayleigh mode-2 period within 10 % at R = 10 dx, elongation 5 % (measured 1.044 over 1.6
    periods), momentum drift below 1 % of the capillary speed (measured 0.5 %)."""
    rows, period, _ = _run(drop(cells=10, dimension=3, elongation=0.05), periods=1.6)
    assert abs(period - 1.0) < 0.10, f"period {period:.4f} x Rayleigh"
    assert max(r["drift"] for r in rows) < 0.01


def test_mode2_period_scales_as_r_three_halves():
    """Card 6: the 2D mode-2 period scales as R^(3/2) across R = 0.5 and 1 mm at the same spacing (10 and 20
    spacings per radius): log-log slope 1.5 +- 0.1 (measured 1.48: periods 1.038 and 1.025 x reference)."""
    _, p_small, _ = _run(drop(radius=0.5e-3, cells=10, dimension=2, elongation=0.05), periods=1.6)
    _, p_large, _ = _run(drop(radius=1.0e-3, cells=20, dimension=2, elongation=0.05), periods=1.6)
    slope = 1.5 + math.log(p_large / p_small) / math.log(2.0)
    assert abs(slope - 1.5) < 0.1, f"slope {slope:.3f} (periods {p_small:.3f}, {p_large:.3f} x reference)"


def test_mode2_period_2d_within_card_band():
    """Card 6: 2D mode-2 period within 5 % at R = 20 dx (measured 1.025), the drop does not burst (fastest
    particle below one capillary speed) and its momentum drifts by less than 2 % of the capillary speed."""
    rows, period, _ = _run(drop(cells=20, dimension=2, elongation=0.05), periods=1.6)
    assert abs(period - 1.0) < 0.05, f"period {period:.4f} x reference"
    assert max(r["vmax"] for r in rows) < 1.0
    assert max(r["drift"] for r in rows) < 0.02


@pytest.mark.xfail(strict=True, reason="parasitic currents at rest measured 0.012 sqrt(sigma/(rho R)) in the "
                   "second half of 20 ms (2D, R = 20 dx); card 6 bound 1e-3")
def test_parasitic_currents_at_rest_card_bound():
    rows, _, _ = _run(drop(cells=20, dimension=2), ms=20.0)
    assert max(r["vmax"] for r in rows[len(rows) // 2:]) < 1.0e-3


def test_drop_at_rest_stays_together_for_20_ms():
    """Long rest (stability suite): a 2D water drop, R = 20 dx, 20 ms (two mode-2 periods): no burst, parasitic
    currents decay (second half below 5 % of the capillary speed; measured 1.2 %), the Laplace jump holds within
    5 % (measured 0.988). Without ``surface_damping`` (or with 0.02) this drop burst (benchmarks/surface_tension.py)."""
    rows, _, _ = _run(drop(cells=20, dimension=2), ms=20.0)
    assert max(r["vmax"] for r in rows) < 0.5
    assert max(r["vmax"] for r in rows[len(rows) // 2:]) < 0.05
    assert abs(_late_pressure(rows) - 1.0) < 0.05


def _square_drop(cells=20):
    R, sigma = 1.0e-3, 0.0728
    dx = R / cells
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    a = 0.5 * math.sqrt(math.pi) * R  # same area as the disc of radius R
    nn.add_fluid_box(b, lower=(-a, -0.5 * dx, -a), upper=(a, 0.5 * dx, a), spacing=dx,
                     material=nn.FluidMaterial(viscosity=1.0e-3, surface_tension=sigma), dimension=2)
    return b, sigma / R


@pytest.mark.xfail(strict=True, reason="square -> circle (card 6): the lattice corners shoot particles out within "
                   "1 ms (fastest > 3 capillary speeds), measured with every curvature variant tried (docs/surface.md)")
def test_square_relaxes_to_a_circle():
    b, _ = _square_drop()
    m = b.finalize("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, max_substeps=256))
    s0, s1 = m.state(), m.state()
    u = math.sqrt(0.0728 / (1000.0 * 1.0e-3))  # measured: 3 u after 1 ms, 16 u after 5 ms
    for _ in range(20):
        s.step(s0, s1, None, None, 1.0e-4)
        s0, s1 = s1, s0
    v = np.linalg.norm(s0.particle_qd.numpy(), axis=1)
    assert v.max() < u


def _sheet(thickness: int, dx: float = 1.0e-3, length: int = 60):
    """A free 2D water sheet ``thickness`` particles thick and ``length`` long, no gravity."""
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    water = nn.FluidMaterial(density=1000.0, viscosity=1.0e-3, surface_tension=0.0728)
    nn.add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.0), upper=(length * dx, 0.5 * dx, thickness * dx), spacing=dx,
                     material=water, dimension=2)
    m = b.finalize("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2))
    return m, s


def _components(q: np.ndarray, link: float) -> int:
    """Connected clusters of particles closer than ``link``."""
    d = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=2) < link
    label = -np.ones(len(q), int)
    count = 0
    for i in range(len(q)):
        if label[i] >= 0:
            continue
        label[i], stack = count, [i]
        while stack:
            k = stack.pop()
            for j in np.where(d[k] & (label < 0))[0]:
                label[j] = count
                stack.append(j)
        count += 1
    return count


def test_thin_sheet_two_particles_thick_stays_connected():
    """Sparsely sampled thin feature (issue 3): a sheet two particles thick (2 mm water, 6 cm long, no gravity)
    stays one piece without numerical fracture for 20 ms (links of 1.5 spacings) and does not thicken or burst."""
    m, s = _sheet(2)
    st = m.state()
    for _ in range(20):
        s.step(st, st, None, None, 1.0e-3)
    q = st.particle_q.numpy()
    assert np.all(np.isfinite(q))
    assert _components(q, 1.5e-3) == 1
    assert np.ptp(q[:, 2]) < 1.5e-3


@pytest.mark.xfail(strict=True, reason="the sheet's rims do not retract: a 2-particle sheet does not move at all "
                   "in 20 ms (|v| < 1e-3 m/s; Taylor-Culick: 5.4 mm per rim), a 6-particle one lengthens by 0.3 "
                   "spacings per rim and thickens to 6.2 (the lattice-corner failure of the square drop)")
def test_thin_sheet_retracts_at_the_taylor_culick_speed():
    """A free sheet of thickness e retracts from its edges at v = sqrt(2 sigma / (rho e)) (Taylor 1959, Culick
    1960): 0.27 m/s for 2 mm of water, 5.4 mm per rim in 20 ms; band 30 %."""
    m, s = _sheet(2)
    st = m.state()
    for _ in range(20):
        s.step(st, st, None, None, 1.0e-3)
    q = st.particle_q.numpy()
    retract = 0.5 * (60e-3 - np.ptp(q[:, 0]) - 1e-3)
    assert retract == pytest.approx(math.sqrt(2 * 0.0728 / (1000.0 * 2e-3)) * 0.02, rel=0.3)


@pytest.mark.xfail(strict=True, reason="the spreading sheet fragments: 7 pieces at 10 ms, 9 at 20 ms, 38 at 40 ms "
                   "(no surface tension; with it 9 / 11 / 20 at 15 / 30 / 45 ms); measured 2026-12-14")
def test_thin_jet_spreads_on_the_floor_without_fracture():
    """A 2D water jet two particles wide (2 mm) hits the floor at 1 m/s and spreads both ways into sheets ~1 mm
    thick. A planar sheet has no capillary (Rayleigh-Plateau) breakup in 2D and the impact is slow (Weber number
    rho v^2 e / sigma = 27), so apart from a droplet or two at the tip the fluid should stay in at most three
    pieces over 20 ms."""
    dx = 1.0e-3
    b = newton.ModelBuilder()
    nn.add_fluid_box(b, lower=(0.0, -0.5 * dx, 0.002), upper=(2 * dx, 0.5 * dx, 0.042), spacing=dx,
                     material=nn.FluidMaterial(density=1000.0, viscosity=1.0e-3), dimension=2,
                     velocity=(0.0, 0.0, -1.0))
    b.add_ground_plane()
    m = b.finalize("cpu")
    s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2))
    st = m.state()
    for _ in range(4):
        s.step(st, st, None, None, 0.005)
    assert _components(st.particle_q.numpy(), 1.5 * dx) <= 3


def test_drop_on_a_floor_stays_bounded():
    """A 2D water drop (R = 1 mm, 10 spacings, shells) set down on a floor with gravity: no particle faster than the
    capillary speed sqrt(sigma / (rho R)) = 0.27 m/s over 20 ms (measured at most 0.12 m/s). It spreads slowly under
    gravity: apparent contact angle 160 -> 120 deg in 20 ms and still falling (without gravity it keeps 161-164 deg:
    the contact line feels no force); there is no contact-angle (adhesion) control yet (docs/surface.md, two
    models tried and measured)."""
    R, dx = 1.0e-3, 1.0e-4
    water = nn.FluidMaterial(density=1000.0, viscosity=1.0e-3, surface_tension=0.0728)
    b = newton.ModelBuilder()
    nn.add_fluid_sphere(b, center=(0, 0, R + 0.5 * dx), radius=R, spacing=dx, material=water, dimension=2)
    b.add_ground_plane()
    m = b.finalize("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = nn.SolverNonlocalSPH(m, nn.SolverNonlocalSPH.Config(dimension=2, max_substeps=256))
    st = m.state()
    vmax = 0.0
    for _ in range(40):
        s.step(st, st, None, None, 5.0e-4)
        vmax = max(vmax, float(np.abs(st.particle_qd.numpy()).max()))
    assert np.all(np.isfinite(st.particle_q.numpy()))
    assert vmax < math.sqrt(0.0728 / (1000.0 * R)), vmax


def test_surface_tension_is_opt_in_and_warns():
    """Effects on demand: no sigma, no surface_tension effect and no arrays; sigma > 0 warns that it is
    experimental and allocates 24 B per particle."""
    def solver(sigma):
        b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
        nn.add_fluid_sphere(b, center=(0, 0, 0), radius=1e-3, spacing=1e-4, dimension=2,
                            material=nn.FluidMaterial(surface_tension=sigma))
        return nn.SolverNonlocalSPH(b.finalize("cpu"), nn.SolverNonlocalSPH.Config(dimension=2))

    s0 = solver(0.0)
    assert "surface_tension" not in s0.active_effects and s0.pipeline.get("surface_tension") is None
    assert s0._density_feedback == 1.0
    with pytest.warns(UserWarning, match="surface tension is experimental"):
        s1 = solver(0.0728)
    assert "surface_tension" in s1.active_effects
    assert s1._density_feedback == 0.0  # the automatic default with surface tension
    n = s1.model.particle_count
    assert s1.memory_bytes()["effects"]["surface_tension"] >= 24 * n


def test_bad_surface_tension_input():
    with pytest.raises(ValueError, match="surface_tension"):
        nn.FluidMaterial(surface_tension=-0.01)
    with pytest.raises(ValueError, match="N/m"):
        nn.FluidMaterial(surface_tension=72.8)  # mN/m by mistake
    with pytest.raises(ValueError, match="surface_damping"):
        nn.SolverNonlocalSPH.Config(surface_damping=-1.0).validate()
    with pytest.raises(ValueError, match="capillary_cfl"):
        nn.SolverNonlocalSPH.Config(capillary_cfl=0.0).validate()
    b = newton.ModelBuilder()
    with pytest.raises(ValueError, match="radius"):
        nn.add_fluid_sphere(b, center=(0, 0, 0), radius=1e-5, spacing=1e-4, material=nn.WATER)
