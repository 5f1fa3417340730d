# SPDX-License-Identifier: Apache-2.0
"""Mapping of (E, nu) onto the nonlocal energy of thesis eq. 112 by calibration on a prototype lattice.

Under a homogeneous strain ``eps`` both thesis terms (eq. 114 with Dir(F_bar xi) and eq. 115 with Dir(Y))
reduce to the bond stretch ``s = n . eps n``, so the bond energy of a particle is ``c sum_j V_j s_j^2`` with
``c = mu + lambda / 2`` (thesis coefficients): a bond-based solid whose stiffness tensor is
``C_ijkl = 2 c sum_j V_j n_i n_j n_k n_l``. On a cubic lattice that tensor has cubic symmetry and, along the
lattice axes, a fixed Poisson ratio (0.215 for the default horizon). Two projective terms of the same
shape ``||Y - G xi||^2 / |X|^2`` widen the range (an extension of the thesis, docs/peridynamics.md):

- volumetric, ``G = F_bar / J^(1/3)``: adds ``2 kv W0 / 9`` to lambda only (raises nu towards 0.5);
- deviatoric, ``G = J^(1/3) R``: adds ``kd W0 / 3`` to mu and ``-2 kd W0 / 9`` to lambda (lowers nu to -1).

The prototype particle is the interior particle of the authored lattice (like the SPH solver's prototype
of eq. 85); sums use the same bonds the solver builds, so the modulus is the same at every spacing and
horizon. Everything here is NumPy and runs once at set-up.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["KIND_ROD", "KIND_SHELL", "KIND_SOLID", "calibrate", "lattice_poisson_ratio", "prototype_offsets"]

KIND_SOLID, KIND_SHELL, KIND_ROD = 3, 2, 1


def prototype_offsets(kind: int, horizon_ratio: float) -> list[np.ndarray]:
    """Neighbour offsets (in spacings) of the prototype particle(s) of a body kind.

    Solids: cubic lattice; shells: square lattice in the x-y plane; rods: a centre row along x with two
    virtual rows offset by one spacing along y and z (thesis fig. 43). Rods return one offset set per row.
    """
    m = int(math.ceil(horizon_ratio)) + 1
    r2 = (horizon_ratio + 1.0e-6) ** 2
    if kind == KIND_SOLID:
        g = np.arange(-m, m + 1)
        p = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3).astype(float)
        d2 = np.sum(p * p, 1)
        return [p[(d2 > 0) & (d2 <= r2)]]
    if kind == KIND_SHELL:
        g = np.arange(-m, m + 1)
        p = np.stack(np.meshgrid(g, g, [0], indexing="ij"), -1).reshape(-1, 3).astype(float)
        d2 = np.sum(p * p, 1)
        return [p[(d2 > 0) & (d2 <= r2)]]
    if kind == KIND_ROD:
        rows = [np.zeros(3), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])]
        g = np.arange(-m, m + 1, dtype=float)
        pts = np.concatenate([np.stack([g, np.full_like(g, r[1]), np.full_like(g, r[2])], 1) for r in rows])
        out = []
        for r in rows:
            p = pts - r
            d2 = np.sum(p * p, 1)
            out.append(p[(d2 > 1e-12) & (d2 <= r2)])
        return out
    raise ValueError(f"unknown body kind {kind}")


def _moments(p: np.ndarray):
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    return float(np.sum(n[:, 0] ** 4)), float(np.sum(n[:, 0] ** 2 * n[:, 1] ** 2)), float(len(p))


def lattice_poisson_ratio(horizon_ratio: float) -> tuple[float, float]:
    """Poisson ratio of the pure bond energy along the lattice axes: (solid, shell)."""
    s4, s22, _ = _moments(prototype_offsets(KIND_SOLID, horizon_ratio)[0])
    t4, t22, _ = _moments(prototype_offsets(KIND_SHELL, horizon_ratio)[0])
    return s22 / (s4 + s22), t22 / t4


def calibrate(kind: int, youngs_modulus: float, poisson_ratio: float, volume: float, horizon_ratio: float):
    """Coefficients ``(c, kv, kd, nu_model)`` for a body kind.

    ``c`` = mu + lambda/2 of the thesis energy [Pa/m^3], ``kv`` and ``kd`` the volumetric and deviatoric
    correction coefficients [Pa/m^3] (solids only), ``nu_model`` the Poisson ratio the model will show
    along the lattice axes (equals ``poisson_ratio`` for solids). ``volume`` [m^3] is the particle volume
    of the prototype lattice (sums are over V_j of the neighbours).
    """
    E, nu = float(youngs_modulus), float(poisson_ratio)
    offs = prototype_offsets(kind, horizon_ratio)
    if kind == KIND_SOLID:
        s4, s22, nb = _moments(offs[0])
        S4, S22, W0 = s4 * volume, s22 * volume, nb * volume

        def consts(mode: str, tau: float):
            # c = 1; tau = kv or kd
            if mode == "vol":
                lam_e, mu_e = 2.0 * tau * W0 / 9.0, 0.0
            else:
                lam_e, mu_e = -2.0 * tau * W0 / 9.0, tau * W0 / 3.0
            c11 = 2.0 * S4 + lam_e + 2.0 * mu_e
            c12 = 2.0 * S22 + lam_e
            e_a = (c11 - c12) * (c11 + 2.0 * c12) / (c11 + c12)
            return e_a, c12 / (c11 + c12)

        nu0 = S22 / (S4 + S22)
        mode = "vol" if nu >= nu0 else "dev"
        lo, hi = 0.0, 1.0
        while abs(consts(mode, hi)[1] - nu0) < abs(nu - nu0):
            hi *= 2.0
            if hi > 1e12:
                break
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if abs(consts(mode, mid)[1] - nu0) < abs(nu - nu0):
                lo = mid
            else:
                hi = mid
        tau = 0.5 * (lo + hi)
        e_a, nu_a = consts(mode, tau)
        scale = E / e_a
        c = scale
        kv = scale * tau if mode == "vol" else 0.0
        kd = scale * tau if mode == "dev" else 0.0
        return c, kv, kd, nu_a
    if kind == KIND_SHELL:
        t4, t22, _ = _moments(offs[0])
        S4, S22 = t4 * volume, t22 * volume
        c = E / (2.0 * S4 * (1.0 - (S22 / S4) ** 2))
        return c, 0.0, 0.0, S22 / S4
    if kind == KIND_ROD:
        s_rows = [float(np.sum((p[:, 0] / np.linalg.norm(p, axis=1)) ** 4)) * volume for p in offs]
        c = E / (2.0 * float(np.mean(s_rows)))
        return c, 0.0, 0.0, float("nan")
    raise ValueError(f"unknown body kind {kind}")
