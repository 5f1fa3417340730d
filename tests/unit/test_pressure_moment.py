# SPDX-License-Identifier: Apache-2.0
"""The SPH velocity update inverts the moment matrix of a particle's pressure-carrying pairs
(kernels.moment_inverse, in units of the prototype moment). Its eigenvalues are floored at MOMENT_FLOOR = 0.1:
a film one particle thick along a wall has a near-zero eigenvalue, and the plain inverse amplified the pressure
gradient along it up to 1000x (measured 2026-12-24: a particle pinned on a wall of the default scene got 144 m/s
into it in one substep). A full neighbourhood (eigenvalues ~1) and a half-space beside a wall (~0.5) keep the
plain inverse exactly."""

import numpy as np
import warp as wp

from newton_nonlocal.solvers.sph import kernels as K


@wp.kernel
def _invert(m: wp.array[wp.mat33], out: wp.array[wp.mat33]):
    i = wp.tid()
    out[i] = K.moment_inverse(m[i])


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    return q


def test_moment_inverse_floors_small_eigenvalues_only():
    floor = float(K.MOMENT_FLOOR)
    cases = []
    for k, eig in enumerate([(1.0, 1.0, 1.0), (0.5, 1.0, 1.0), (0.95, 1.1, 0.8),  # plain inverse
                             (1.0, 1.0, 1.0e-3), (0.02, 0.9, 1.0), (1e-3, 1e-3, 0.6)]):  # floored
        R = _rotation(k)
        cases.append((np.array(eig), R @ np.diag(eig) @ R.T))
    m = wp.array(np.array([c[1] for c in cases], dtype=np.float32), dtype=wp.mat33, device="cpu")
    out = wp.zeros(len(cases), dtype=wp.mat33, device="cpu")
    wp.launch(_invert, dim=len(cases), inputs=[m], outputs=[out], device="cpu")
    for (eig, M), inv in zip(cases, out.numpy()):
        R = np.linalg.eigh(M)[1]
        want = R @ np.diag(1.0 / np.maximum(np.linalg.eigvalsh(M), floor)) @ R.T
        np.testing.assert_allclose(inv, want, rtol=2e-3, atol=2e-3 / floor)
        assert np.linalg.eigvalsh(0.5 * (inv + inv.T)).max() <= 1.0 / floor * (1 + 1e-3)  # gain <= 10
        if eig.min() >= 0.5:  # well-conditioned: the plain inverse
            np.testing.assert_allclose(inv, np.linalg.inv(M), rtol=1e-4, atol=1e-5)
