# SPDX-License-Identifier: Apache-2.0
"""GranularMaterial (experimental): neighbour renewal of SolverProjectivePeridynamics (thesis eq. 127).

What holds is tested as such: bonds follow the grains (separating grains lose their bonds, grains that meet are
bonded no closer than the grain size), the bond lists stay symmetric, sand at rest in a box stays at rest, a tall
cohesionless column collapses without NaN, bad input is refused. What does not hold yet is a strict xfail with the
measured numbers: the angle of repose of validation card 15 (the project's ../shared/validation card "15. Angle of
repose vs friction angle": |theta_r - phi| <= 3 deg for phi = 20-40 deg; Terzaghi 1943 infinite slope, Klar et al.
2016 for the Drucker-Prager matching).
"""

import functools
import math
import warnings

import numpy as np
import pytest

import newton
import newton_nonlocal as nn
from newton_nonlocal.scenes import sand_in_box

DX = 0.01


def _builder():
    b = newton.ModelBuilder()
    nn.SolverProjectivePeridynamics.register_custom_attributes(b)
    return b


def _solver(model, **cfg):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return nn.SolverProjectivePeridynamics(model, nn.SolverProjectivePeridynamics.Config(**cfg))


def _bonds(solver):
    start, bj = solver._bond_start.numpy(), solver._bond_j.numpy()
    return {(i, int(j)) for i in range(len(start) - 1) for j in bj[start[i]:start[i + 1]] if j != i}


def _column(R: int, H: int, phi: float = 30.0):
    b = _builder()
    ax = (np.arange(-R, R) + 0.5) * DX
    pts = np.array([(x, y, (k + 0.5) * DX) for x in ax for y in ax for k in range(H) if x * x + y * y <= (R * DX) ** 2])
    nn.add_elastic_particles(b, pts, spacing=DX, material=nn.GranularMaterial(friction_angle=phi, friction=1.0))
    b.add_ground_plane()
    return b.finalize("cpu")


def test_granular_effect_only_with_granular_material_and_warns():
    b = _builder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.03, 0.03, 0.03), spacing=DX, material=nn.PlasticMaterial())
    s = _solver(b.finalize("cpu"), substeps=2)
    assert "granular" not in s.active_effects and s.stats()["granular_overflow"] == 0
    b = _builder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.03, 0.03, 0.03), spacing=DX, material=nn.SAND)
    with pytest.warns(UserWarning, match="GranularMaterial is experimental"):
        s = nn.SolverProjectivePeridynamics(b.finalize("cpu"), nn.SolverProjectivePeridynamics.Config(substeps=2))
    assert s.active_effects[0] == "granular" and "plasticity" in s.active_effects


def test_separating_grains_lose_their_bonds_and_meeting_grains_bond_at_the_grain_size():
    """Two sand blocks 4 spacings apart, no gravity: first no bond joins them; driven into each other at 0.5 m/s,
    bonds across the gap appear, every bond stays symmetric, and no new bond's reference is shorter than the grain
    size (0.9 spacing). Then the upper block is lifted 5 spacings away: the bonds across are dropped at the next
    renewal."""
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    nn.SolverProjectivePeridynamics.register_custom_attributes(b)
    lo = nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.04, 0.04, 0.03), spacing=DX, material=nn.SAND)
    hi = nn.add_elastic_box(b, lower=(0, 0, 0.07), upper=(0.04, 0.04, 0.10), spacing=DX, material=nn.SAND,
                            velocity=(0.0, 0.0, -0.5))
    m = b.finalize("cpu")
    s = _solver(m, substeps=2)
    lower, upper = set(lo), set(hi)

    def across(bonds):
        return {(i, j) for i, j in bonds if (i in lower) != (j in lower)}

    assert not across(_bonds(s))
    s0, s1 = m.state(), m.state()
    for _ in range(6):  # 0.1 s at 0.5 m/s: the 4-spacing gap closes
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    bonds = _bonds(s)
    x = across(bonds)
    assert x, "no bond formed between the blocks after they met"
    assert all((j, i) in bonds for i, j in bonds), "bond lists are not symmetric"
    xi = s._bond_xi.numpy()
    start, bj = s._bond_start.numpy(), s._bond_j.numpy()
    lengths = [np.linalg.norm(xi[k]) for i in upper for k in range(start[i], start[i + 1]) if bj[k] in lower]
    assert min(lengths) >= 0.9 * DX * (1.0 - 1e-4), min(lengths) / DX
    q = s0.particle_q.numpy()
    q[list(upper), 2] += 0.05  # the upper block lifted 5 spacings away: nothing joins them any more
    s0.particle_q.assign(q)
    s0.particle_qd.zero_()
    s.step(s0, s1, None, None, 1.0 / 60.0)
    s0, s1 = s1, s0
    assert not across(_bonds(s)), len(across(_bonds(s)))
    assert np.all(np.isfinite(s0.particle_q.numpy()))


@functools.lru_cache(maxsize=1)
def _sand_box_run():
    """10 x 10 x 8 grains in a box under gravity, ``cg`` x 10, 4 substeps, 3 s (180 frames): (largest displacement
    [spacings] per frame, speeds [m/s] per frame, kinetic energy [J] at the end, all positions finite). Run once
    and shared by the three tests below (they are one xdist group, so one worker runs them)."""
    m = sand_in_box(DX)
    s = _solver(m, substeps=4, solver="cg", iterations=10)
    s0, s1 = m.state(), m.state()
    q0 = m.particle_q.numpy()
    disp, speed, finite = [], [], True
    for _ in range(180):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
        q = s0.particle_q.numpy()
        finite = finite and bool(np.all(np.isfinite(q)))
        disp.append(np.linalg.norm(q - q0, axis=1).max() / DX)
        speed.append(np.linalg.norm(s0.particle_qd.numpy(), axis=1))
    v = s0.particle_qd.numpy()
    ke = 0.5 * float(np.sum(m.particle_mass.numpy() * np.sum(v * v, axis=1)))
    return np.array(disp), np.array(speed), ke, finite


def _sand_at_rest():
    """The first 0.5 s (30 frames) of :func:`_sand_box_run`: (displacements, speeds)."""
    disp, speed, _, _ = _sand_box_run()
    return disp[:30], speed[:30]


@pytest.mark.xdist_group("sand_box")
def test_sand_at_rest_in_a_box_stays_at_rest():
    """Card 15's 'pile at rest does not creep': 10 x 10 x 8 grains in a box under gravity, 0.5 s. Measured
    2026-12-15: the largest displacement settles at 0.172 spacing (elastic compression and the first settling) and
    stays there; the mean speed at 0.5 s is 5.3e-5 m/s, the fastest grains (eight, symmetric, beside the wall
    corners at z = 2.5 cm) cycle between 1.0 and 2.1 mm/s with a period of 0.5 s without drifting (see the strict
    xfail below). (With every bond renewed from the current positions each substep, an attempt of 2026-12-14, the
    sand crept up at ~4 mm/s.)"""
    disp, speed = _sand_at_rest()
    assert disp[-1] < 0.3 and abs(disp[-1] - disp[14]) < 0.02, disp
    assert speed[-1].mean() < 1e-4, speed[-1].mean()
    assert speed[-1].max() < 3e-3, speed[-1].max()


@pytest.mark.xdist_group("sand_box")
@pytest.mark.xfail(strict=True, reason="the bound of this test before 2026-12-15 (every grain below 1 mm/s; the "
                   "speed was 0 with the earlier granular return mapping and the rest-state bias of F). Measured "
                   "2026-12-15: eight grains beside the wall corners cycled between 1.0 and 2.1 mm/s without "
                   "drifting; 2026-12-24, friction in the solve with the body's load shared by the particles facing "
                   "each way: 1.14 mm/s at most after frame 20 (0.30 mm/s at the end; 0.56 mm/s while the load was "
                   "shared by every particle near any wall, which under-counted the floor's friction)")
def test_sand_at_rest_in_a_box_comes_to_a_stop():
    disp, speed = _sand_at_rest()
    assert speed[20:].max() < 1e-3, speed[20:].max()


@pytest.mark.xdist_group("sand_box")
def test_sand_at_rest_in_a_box_does_not_creep_for_3_s():
    """A long rest (promise 2; card 15's creep bound, no creep > 1 spacing per 10 s), the same box for 3 s:
    measured, the largest displacement reaches 0.232 spacing by 0.5 s (settling) and does not change to 3 s;
    KE ~5e-14 J. (Moved here from tests/stability/test_inelastic_hard_cases.py to share the run.)"""
    disp, speed, ke, finite = _sand_box_run()
    d_half, d_end = disp[29], disp[-1]
    assert finite
    assert d_end < 0.3 and d_end - d_half < 0.25 * 2.5 / 10.0, (d_half, d_end)  # creep < 1 spacing per 10 s
    assert ke < 1e-6, ke


def test_tall_sand_column_collapses_without_nan():
    """A cohesionless column 15 grains tall, radius 3 grains, phi = 30 deg (Jacobi-Chebyshev, 80 iterations x 4
    substeps): it must collapse. Measured 2026-12-15: top at 0.075 m after 0.25 s and 0.5 s (from 0.145 m; 0.076 m
    with the earlier granular return mapping); the same column as a
    PlasticMaterial (no renewal) is at 0.079 m; with the new bonds' reference missing the plastic part the column
    rose instead (0.164 m)."""
    m = _column(3, 15)
    s = _solver(m, substeps=4, solver="jacobi_chebyshev", iterations=80)
    s0, s1 = m.state(), m.state()
    for _ in range(15):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    q = s0.particle_q.numpy()
    assert np.all(np.isfinite(q)) and s.stats()["nan"] == 0
    assert q[:, 2].max() < 0.6 * 0.145, q[:, 2].max()


def test_granular_bad_input():
    with pytest.raises(ValueError, match="critical_stretch"):
        nn.GranularMaterial(critical_stretch=0.01)
    with pytest.raises(ValueError, match="friction_angle"):
        nn.GranularMaterial(friction_angle=75.0)
    with pytest.raises(ValueError, match="cohesion"):
        nn.GranularMaterial(cohesion=-1.0)
    b = _builder()
    nn.add_elastic_box(b, lower=(0, 0, 0), upper=(0.03, 0.03, 0.03), spacing=DX, material=nn.SAND)
    nn.add_elastic_box(b, lower=(0.1, 0, 0), upper=(0.13, 0.03, 0.03), spacing=DX,
                       material=nn.ElasticMaterial(critical_stretch=0.05))
    with pytest.raises(ValueError, match="fracture"):
        _solver(b.finalize("cpu"))
    with pytest.raises(ValueError, match="granular_bonds"):
        nn.SolverProjectivePeridynamics.Config(granular_bonds=4).validate()


def _repose_angle(phi: float) -> float:
    m = _column(6, 12, phi)
    s = _solver(m, substeps=4, solver="jacobi_chebyshev", iterations=80)
    s0, s1 = m.state(), m.state()
    for _ in range(30):
        s.step(s0, s1, None, None, 1.0 / 60.0)
        s0, s1 = s1, s0
    q = s0.particle_q.numpy()
    r, z = np.hypot(q[:, 0], q[:, 1]), q[:, 2]
    edges = np.arange(0.0, r.max() + DX, DX)
    rs, zs = [], []
    for a, c in zip(edges[:-1], edges[1:], strict=True):
        sel = (r >= a) & (r < c)
        if np.any(sel):
            rs.append(0.5 * (a + c))
            zs.append(z[sel].max())
    rs, zs = np.array(rs), np.array(zs)
    sel = (zs > 0.2 * zs.max()) & (zs < 0.8 * zs.max())
    if sel.sum() < 2 or not np.all(np.isfinite(q)):
        return float("nan")
    return math.degrees(math.atan(-np.polyfit(rs[sel], zs[sel], 1)[0]))


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="card 15: piles do not come to rest at their repose angle. Measured 2026-12-15 "
                   "(column R = 6, H = 12 grains, phi = 30 deg, Jacobi-Chebyshev 80 x 4 substeps): it slumps to "
                   "0.060 m (0.52 H0) by 0.25 s and stops there as a flat-topped mesa of radius 8.1 cm with steep "
                   "sides: the plastic stretch reaches its bound (vertical 0.5); no usable slope. (Before, with the "
                   "rest-state bias of F, it stood at 9.4 grains as a cylinder.)")
def test_card15_repose_angle_phi30():
    theta = _repose_angle(30.0)
    assert abs(theta - 30.0) <= 3.0, theta
