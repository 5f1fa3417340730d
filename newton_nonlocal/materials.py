# SPDX-License-Identifier: Apache-2.0
"""Materials of newton-nonlocal, in SI units, validated on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

__all__ = ["FluidMaterial", "WATER"]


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
        name: label used in messages and reports.

    Raises:
        ValueError / TypeError: on a non-finite, non-positive density or a negative viscosity, naming
            the field. A density below 1 kg/m^3 or above 25,000 kg/m^3 is rejected as a likely unit
            error (g/cm^3 or kg/L given instead of kg/m^3).
    """

    density: float = 1000.0
    viscosity: float = 1.0e-3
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

    @property
    def kinematic_viscosity(self) -> float:
        """nu = mu / rho0 [m^2/s]."""
        return self.viscosity / self.density

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


WATER = FluidMaterial(density=1000.0, viscosity=1.0e-3, name="water")
"""Water at 20 C."""
