# SPDX-License-Identifier: Apache-2.0
"""Materials of newton-nonlocal, in SI units, validated on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

__all__ = ["CLOTH", "RUBBER", "SAND", "WATER", "ElasticMaterial", "FluidMaterial", "GranularMaterial", "PlasticMaterial",
           "ViscoelasticMaterial"]


def _check(owner: str, name: str, value, *, positive: bool = False, non_negative: bool = False, unit: str = ""):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{owner}.{name} must be a number [{unit}], got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{owner}.{name} must be finite [{unit}], got {value!r}")
    if positive and v <= 0.0:
        raise ValueError(f"{owner}.{name} must be > 0 [{unit}], got {value!r}")
    if non_negative and v < 0.0:
        raise ValueError(f"{owner}.{name} must be >= 0 [{unit}], got {value!r}")
    return v


@dataclass(frozen=True)
class FluidMaterial:
    """An incompressible Newtonian fluid for :class:`~newton_nonlocal.solvers.SolverNonlocalSPH`.

    Args:
        density: rest density rho0 [kg/m^3] (water: 1000).
        viscosity: dynamic viscosity mu [Pa s] (water at 20 C: 1.0e-3). Zero disables the viscosity
            effect for this material; if no material has viscosity, the solver runs no viscosity kernel.
        surface_tension: sigma [N/m] against air (water at 20 C: 0.0728). Zero (the default, also for
            :data:`WATER`) runs no surface-tension kernel; it matters where sigma / (rho g) is not small against
            the scene, i.e. below a few millimetres to centimetres (the capillary length of water is 2.7 mm).
            Experimental (the solver warns): what holds and what does not is measured in docs/surface.md.
        diffusivity: Fick diffusion coefficient D [m^2/s] of this fluid into the other *miscible* fluids it
            touches (0, the default: immiscible). Two fluids mix only if both have D > 0; the pair diffuses with
            the harmonic mean of the two, so one immiscible fluid (oil, D = 0) never takes up a miscible one.
            Molecular values are ~1e-9 m^2/s (salt or dye in water), which is invisible at scene scale; mixing
            that shows within seconds over centimetres needs 1e-5 to 1e-4 m^2/s (an eddy diffusivity). Switches
            on the solver's ``mixing`` effect (docs/sph.md, "Several fluids").
        name: label used in messages and reports.

    Raises:
        ValueError / TypeError: on a non-finite, non-positive density or a negative viscosity, naming
            the field. A density below 1 kg/m^3 or above 25,000 kg/m^3 is rejected as a likely unit
            error (g/cm^3 or kg/L given instead of kg/m^3).
    """

    density: float = 1000.0
    viscosity: float = 1.0e-3
    surface_tension: float = 0.0
    diffusivity: float = 0.0
    name: str = "fluid"

    def __post_init__(self):
        owner = f"FluidMaterial({self.name!r})"
        d = _check(owner, "density", self.density, positive=True, unit="kg/m^3")
        if d < 1.0 or d > 25000.0:
            raise ValueError(
                f"{owner}.density = {d} kg/m^3 is outside [1, 25000] kg/m^3; densities are in kg/m^3 "
                "(water is 1000, not 1)"
            )
        _check(owner, "viscosity", self.viscosity, non_negative=True, unit="Pa s")
        st = _check(owner, "surface_tension", self.surface_tension, non_negative=True, unit="N/m")
        if st > 10.0:
            raise ValueError(f"{owner}.surface_tension = {st} N/m is above 10 N/m (mercury: 0.49); surface tension "
                             "is in N/m (water 0.0728, not 72.8 mN/m)")
        dif = _check(owner, "diffusivity", self.diffusivity, non_negative=True, unit="m^2/s")
        if dif > 1.0:
            raise ValueError(f"{owner}.diffusivity = {dif} m^2/s is above 1 m^2/s (dye in water: 1e-9, visible "
                             "scene-scale mixing: 1e-5 to 1e-4); the diffusivity is in m^2/s")

    @property
    def kinematic_viscosity(self) -> float:
        """nu = mu / rho0 [m^2/s]."""
        return self.viscosity / self.density

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


WATER = FluidMaterial(density=1000.0, viscosity=1.0e-3, name="water")
"""Water at 20 C."""


@dataclass(frozen=True)
class ElasticMaterial:
    """An elastic solid, shell or rod for :class:`~newton_nonlocal.solvers.SolverProjectivePeridynamics`.

    The solver maps ``youngs_modulus`` and ``poisson_ratio`` onto the nonlocal energy of thesis eq. 112
    (plus, for solids whose ``poisson_ratio`` differs from the bond model's own value, a volumetric or a
    deviatoric correction term; see docs/peridynamics.md) by calibrating on the particle lattice of the body
    kind, so the same material gives the same modulus at any spacing and horizon.

    What the model can represent (stated, not silently changed):

    - solids: any ``poisson_ratio`` in (-1, 0.5) along the lattice axes (the bond energy alone gives 0.215 on
      the default cubic lattice; the correction terms move it). The shear modulus carries the lattice's cubic
      anisotropy of the bond term (measured and reported in docs/peridynamics.md).
    - shells (one layer of particles): the in-plane Poisson ratio is the bond model's own (0.20 on the
      square lattice); a different ``poisson_ratio`` is reported by the solver as not representable.
    - rods: only the axial modulus is calibrated; bending and twist follow from the rod's rows of particles.

    Args:
        youngs_modulus: E [Pa] (rubber ~1e6-1e7, soft tissue ~1e4).
        poisson_ratio: nu [-], in (-1, 0.5).
        density: rho [kg/m^3].
        damping: stiffness-proportional (Rayleigh) damping time alpha [s]: a deformation mode of angular
            frequency omega gets the damping ratio alpha * omega / 2. Rigid motion is never damped.
        deviatoric_fraction: share beta in [0, 1] of the thesis's deviatoric term (mu) in the bond stiffness
            mu + lambda / 2. It does not change the response to homogeneous strain; it sets how strongly
            non-affine deformation is resisted, which is the bending stiffness of shells and rods (thesis
            fig. 42: "bending through mu"). In a thick body it adds a nonlocal bending stiffness on top of the
            continuum's (card-10 cantilever, 4 particles thick, first bending frequency / Euler-Bernoulli: 0.953 at
            0, 1.047 at 1/3, 1.143 at 2/3; benchmarks/pd_cantilever.py). Default 2/3 (mu = lambda, the thesis').
        friction: Coulomb friction coefficient against solids and other bodies [-].
        critical_stretch: fracture (Silling & Askari 2005): a bond stretched beyond this relative elongation breaks
            for good [-], 0 (default) = unbreakable. From a fracture energy ``G_c`` [J/m^2] of a solid:
            :meth:`critical_stretch_from_fracture_energy`.
        name: label used in messages.

    Raises:
        ValueError / TypeError naming the field: non-positive or non-finite modulus or density, a Poisson ratio
        outside (-1, 0.5), negative damping or friction, ``deviatoric_fraction`` outside [0, 1]; a density
        outside [1, 25000] kg/m^3 or a modulus below 1 Pa is rejected as a likely unit error.
    """

    youngs_modulus: float = 1.0e6
    poisson_ratio: float = 0.25
    density: float = 1000.0
    damping: float = 0.0
    deviatoric_fraction: float = 2.0 / 3.0
    friction: float = 0.5
    critical_stretch: float = 0.0
    name: str = "elastic"

    def __post_init__(self):
        owner = f"ElasticMaterial({self.name!r})"
        e = _check(owner, "youngs_modulus", self.youngs_modulus, positive=True, unit="Pa")
        if e < 1.0:
            raise ValueError(f"{owner}.youngs_modulus = {e} Pa is below 1 Pa; moduli are in Pa (1 MPa = 1e6)")
        nu = _check(owner, "poisson_ratio", self.poisson_ratio, unit="-")
        if not (-1.0 < nu < 0.5):
            raise ValueError(f"{owner}.poisson_ratio = {nu} is outside (-1, 0.5), the range of a stable isotropic solid")
        d = _check(owner, "density", self.density, positive=True, unit="kg/m^3")
        if d < 1.0 or d > 25000.0:
            raise ValueError(f"{owner}.density = {d} kg/m^3 is outside [1, 25000] kg/m^3; densities are in kg/m^3")
        _check(owner, "damping", self.damping, non_negative=True, unit="s")
        b = _check(owner, "deviatoric_fraction", self.deviatoric_fraction, unit="-")
        if not (0.0 <= b <= 1.0):
            raise ValueError(f"{owner}.deviatoric_fraction = {b} must be in [0, 1]")
        _check(owner, "friction", self.friction, non_negative=True, unit="-")
        sc = _check(owner, "critical_stretch", self.critical_stretch, non_negative=True, unit="-")
        if sc > 10.0:
            raise ValueError(f"{owner}.critical_stretch = {sc} is a relative elongation (0.01 = 1 %), not a length")

    @staticmethod
    def critical_stretch_from_fracture_energy(fracture_energy: float, youngs_modulus: float, poisson_ratio: float,
                                             horizon: float) -> float:
        """Critical stretch ``s_c = sqrt(5 G_c / (9 K delta))`` of a 3D bond-based peridynamic solid (Silling &
        Askari 2005) from the fracture energy ``G_c`` [J/m^2], bulk modulus ``K`` [Pa] and horizon ``delta`` [m]
        (``horizon_ratio x spacing``)."""
        k = youngs_modulus / (3.0 * (1.0 - 2.0 * poisson_ratio))
        return math.sqrt(5.0 * fracture_energy / (9.0 * k * horizon))

    @property
    def shear_modulus(self) -> float:
        """mu = E / (2 (1 + nu)) [Pa]."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def bulk_modulus(self) -> float:
        """K = E / (3 (1 - 2 nu)) [Pa]."""
        return self.youngs_modulus / (3.0 * (1.0 - 2.0 * self.poisson_ratio))

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class PlasticMaterial(ElasticMaterial):
    """An elastic-perfectly-plastic solid with a Drucker-Prager yield surface (thesis ch. 5.4, eq. 117-122), for
    :class:`~newton_nonlocal.solvers.SolverProjectivePeridynamics` (effect ``plasticity``): clay, dough, metal
    dents, soil.

    Yield: ``sqrt(J2) + B I1 <= A`` on the Kirchhoff stress of the elastic part of the deformation (Hencky strain,
    compression negative), with ``A`` and ``B`` from the Mohr-Coulomb cohesion ``c`` and friction angle ``phi``
    matched (``match``) either on the compression meridian (the outer cone, default; same uniaxial compressive
    strength as Mohr-Coulomb, right for columns, piles, impacts):

        A = 6 c cos(phi) / (sqrt(3) (3 - sin(phi))),   B = 2 sin(phi) / (sqrt(3) (3 - sin(phi)))

    (``phi = 0``: von Mises with uniaxial yield stress ``2 c``), or in plane strain (``match="plane_strain"``: the
    same collapse loads as Mohr-Coulomb for walls, cuts and footings that are long in one direction):

        A = 3 c / sqrt(9 + 12 tan(phi)^2),   B = tan(phi) / sqrt(9 + 12 tan(phi)^2).

    Measured (tests/validation/test_plasticity.py): the outer cone made a phi = 30 deg vertical cut stand at 1.3 x
    Rankine's critical height, outside card 16's band; plane-strain matching is the one to use there. Beyond the cone the deviatoric strain is
    returned radially (no dilatancy); beyond the apex in tension (``I1 > A / B``) the stress is returned to the
    apex. The plastic part moves the particle's reference neighbourhood (``F = F_e F_p``); the bond weights of the
    global step keep their rest lengths, so its matrix stays constant.

    Args (in addition to :class:`ElasticMaterial`'s):
        friction_angle: Mohr-Coulomb friction angle phi [deg], in [0, 60).
        cohesion: Mohr-Coulomb cohesion c [Pa], >= 0 (> 0 when ``friction_angle`` is 0).
        match: ``"compression"`` (default) or ``"plane_strain"``: how the cone is matched to Mohr-Coulomb.

    Raises:
        ValueError naming the field: friction angle out of range, negative cohesion, no strength at all.
    """

    friction_angle: float = 30.0
    cohesion: float = 0.0
    match: str = "compression"
    name: str = "plastic"

    def __post_init__(self):
        super().__post_init__()
        owner = f"PlasticMaterial({self.name!r})"
        phi = _check(owner, "friction_angle", self.friction_angle, unit="deg")
        if not (0.0 <= phi < 60.0):
            raise ValueError(f"{owner}.friction_angle = {phi} deg must be in [0, 60) degrees (not radians)")
        c = _check(owner, "cohesion", self.cohesion, non_negative=True, unit="Pa")
        if phi == 0.0 and c == 0.0:
            raise ValueError(f"{owner}: friction_angle = 0 and cohesion = 0 give no strength at all; set one of them")
        if self.match not in ("compression", "plane_strain"):
            raise ValueError(f"{owner}.match = {self.match!r} must be 'compression' or 'plane_strain'")

    @property
    def drucker_prager(self) -> tuple[float, float]:
        """``(A [Pa], B [-])`` of the yield condition ``sqrt(J2) + B I1 <= A`` (see the class docstring)."""
        return drucker_prager_constants(self.friction_angle, self.cohesion, self.match)


@dataclass(frozen=True)
class GranularMaterial(PlasticMaterial):
    """Dry (or cohesive) granular material: sand, gravel, soil that flows, for
    :class:`~newton_nonlocal.solvers.SolverProjectivePeridynamics` (effects ``plasticity`` and ``granular``).
    **Experimental** (the solver warns).

    A :class:`PlasticMaterial` whose particles renew their neighbourhood every substep (thesis eq. 127): a bond whose
    grains separated beyond the horizon is dropped (no tension across a gap), the others keep their reference, and a
    grain that came within the horizon is bonded with the current bond mapped back through both ends' deformation,
    never shorter than 0.9 spacing (the grain size). Grains of different bodies bond with each other. Cohesionless
    by default (``cohesion = 0``). Measured (docs/peridynamics.md): sand at rest in a box stays at rest and a tall
    column collapses, but a squat column squashes as a whole into a flat-topped mesa: piles do not yet come to rest
    at their angle of repose (validation card 15 fails). The thesis' density-dependent stiffness and saturation
    (eq. 128-130) are not implemented, nor is its dry-sand freezing (eq. 131; tried, it froze a column at rest).

    Defaults: dry sand, bulk density 1600 kg/m^3, E = 3.5e5 Pa and nu = 0.3 (the numerical stiffness of Klar et
    al. 2016's sand; a stiffer grain skeleton needs more iterations), friction angle 30 deg, Coulomb friction 0.6
    against solids.

    Raises:
        ValueError naming the field: as :class:`PlasticMaterial`, and a non-zero ``critical_stretch``.
    """

    youngs_modulus: float = 3.5e5
    poisson_ratio: float = 0.3
    density: float = 1600.0
    friction: float = 0.6
    friction_angle: float = 30.0
    cohesion: float = 0.0
    name: str = "sand"

    def __post_init__(self):
        super().__post_init__()
        owner = f"GranularMaterial({self.name!r})"
        if self.critical_stretch != 0.0:
            raise ValueError(f"{owner}.critical_stretch = {self.critical_stretch}: granular bonds are renewed every "
                             "substep, fracture does not apply (leave it 0)")


@dataclass(frozen=True)
class ViscoelasticMaterial(ElasticMaterial):
    """A viscoelastic (Maxwell) fluid: honey, mud, dough that flows, for
    :class:`~newton_nonlocal.solvers.SolverProjectivePeridynamics` (effects ``plasticity`` and ``granular``, the
    neighbour renewal; thesis 5.5). **Experimental** (the solver warns).

    The elastic part of the deformation relaxes: in the principal Hencky strains, the deviatoric part decays at the
    rate ``1 / tau`` with the relaxation time ``tau = viscosity / mu`` (``mu = E / (2 (1 + nu))``), backward Euler
    per substep (``eps_dev <- eps_dev / (1 + h / tau)``), the rest moves the particle's reference
    (``F = F_e F_p``), like plastic flow but without a yield stress; the volumetric part stays elastic. So it
    springs back from what happens faster than ``tau`` and flows like a liquid of shear viscosity ``viscosity`` on
    longer times. Particles renew their neighbourhood every substep (thesis eq. 127, the granular renewal), so the
    fluid can flow arbitrarily far. Not implemented: the thesis' uniform-spacing position constraint (eq. 123-126).

    Args (in addition to :class:`ElasticMaterial`'s):
        viscosity: shear viscosity eta [Pa s], > 0 (honey ~10, mud 1-100, bitumen 1e8).

    Raises:
        ValueError naming the field: a non-positive viscosity, a non-zero ``critical_stretch``.
    """

    youngs_modulus: float = 1.0e4
    poisson_ratio: float = 0.3
    density: float = 1400.0
    viscosity: float = 10.0
    name: str = "viscoelastic"

    def __post_init__(self):
        super().__post_init__()
        owner = f"ViscoelasticMaterial({self.name!r})"
        eta = _check(owner, "viscosity", self.viscosity, non_negative=True, unit="Pa s")
        if not eta > 0.0:
            raise ValueError(f"{owner}.viscosity = {eta} Pa s must be > 0 (use ElasticMaterial for a solid)")
        if self.critical_stretch != 0.0:
            raise ValueError(f"{owner}.critical_stretch = {self.critical_stretch}: its bonds are renewed every "
                             "substep, fracture does not apply (leave it 0)")

    @property
    def relaxation_time(self) -> float:
        """Maxwell relaxation time ``tau = viscosity / mu`` [s]."""
        return self.viscosity * 2.0 * (1.0 + self.poisson_ratio) / self.youngs_modulus


SAND = GranularMaterial(name="sand")
"""Dry sand (friction angle 30 deg, no cohesion)."""


def drucker_prager_constants(friction_angle: float, cohesion: float, match: str = "compression") -> tuple[float, float]:
    """``(A [Pa], B [-])`` of ``sqrt(J2) + B I1 <= A`` from Mohr-Coulomb ``c`` [Pa], ``phi`` [deg] (see
    :class:`PlasticMaterial`; the one place of this formula)."""
    phi = math.radians(friction_angle)
    if match == "plane_strain":
        d = math.sqrt(9.0 + 12.0 * math.tan(phi) ** 2)
        return 3.0 * cohesion / d, math.tan(phi) / d
    d = math.sqrt(3.0) * (3.0 - math.sin(phi))
    return 6.0 * cohesion * math.cos(phi) / d, 2.0 * math.sin(phi) / d


RUBBER = ElasticMaterial(youngs_modulus=5.0e6, poisson_ratio=0.45, density=1100.0, damping=1.0e-3, name="rubber")
"""Soft rubber."""

CLOTH = ElasticMaterial(youngs_modulus=2.0e6, poisson_ratio=0.2, density=300.0, damping=2.0e-3,
                        deviatoric_fraction=0.1, name="cloth")
"""A light woven fabric (use with a shell thickness of ~1 mm)."""
