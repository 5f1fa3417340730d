# SPDX-License-Identifier: Apache-2.0
"""The package's one linear solver (newton_nonlocal.core.pcg.PCG): matrix-free Jacobi-preconditioned CG whose dot
products sum into partial-sum slots (element i into slot i mod slots) folded by a small kernel. Checked against
a direct NumPy solve on a system larger than the slot count, so every slot holds several elements."""

import numpy as np
import pytest
import warp as wp

from newton_nonlocal.core.pcg import PCG, reduction_slots


@wp.kernel
def _tridiag_matvec(x: wp.array[float], y: wp.array[float], d: wp.array[float], alpha: float, beta: float,
                    z: wp.array[float]):
    # z = alpha A x + beta y, A = tridiag(-1, d_i, -1) (SPD for d_i > 2)
    i = wp.tid()
    n = x.shape[0]
    ax = d[i] * x[i]
    if i > 0:
        ax -= x[i - 1]
    if i < n - 1:
        ax -= x[i + 1]
    z[i] = alpha * ax + beta * y[i]


def test_reduction_slots_are_powers_of_two_and_capped():
    for n, s in [(1, 64), (100, 64), (128, 128), (5000, 2048), (10**6, 2048)]:
        assert reduction_slots(n) == s, (n, reduction_slots(n))  # device None: the CUDA rule
    assert reduction_slots(10**6, "cpu") == 1


@pytest.mark.parametrize("slots", [None, 256])  # the device's default, and partial sums folded (also on the CPU)
@pytest.mark.parametrize("n", [37, 5003])
def test_pcg_matches_a_direct_solve(device, n, slots):
    rng = np.random.default_rng(7)
    d_np = 2.5 + rng.random(n)  # diagonally dominant, varying diagonal: Jacobi matters
    b_np = rng.standard_normal(n)
    A = np.diag(d_np) - np.diag(np.ones(n - 1), 1) - np.diag(np.ones(n - 1), -1)
    x_ref = np.linalg.solve(A, b_np)

    d = wp.array(d_np.astype(np.float32), dtype=float, device=device)

    def matvec(x, y, z, alpha, beta):
        wp.launch(_tridiag_matvec, dim=n, inputs=[x, y, d, float(alpha), float(beta)], outputs=[z], device=device)

    dinv = wp.array((1.0 / d_np).astype(np.float32), dtype=float, device=device)
    b = wp.array(b_np.astype(np.float32), dtype=float, device=device)
    x = wp.zeros(n, dtype=float, device=device)
    atol = 1.0e-5 * float(np.linalg.norm(b_np))
    cg = PCG(n, device, matvec, dinv, atol, maxiter=200, slots=slots)
    cg.solve(b, x)
    it = int(cg.scalars.numpy()[5])
    res = np.linalg.norm(b_np - A @ x.numpy())
    assert res <= 1.5 * atol, (res, atol, it)
    np.testing.assert_allclose(x.numpy(), x_ref, atol=1e-4 * np.abs(x_ref).max())
    assert 0 < it < 60, it  # a well-conditioned system: tens of iterations, not the cap
    # the partial sums are left zero for the next solve, which then starts converged (x already the solution)
    if cg.slots > 1:
        assert not np.any(cg.parts.numpy())
    cg.solve(b, x)
    assert int(cg.scalars.numpy()[5]) <= 1
