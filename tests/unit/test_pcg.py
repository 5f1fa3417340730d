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


@wp.kernel
def _block_tridiag_matvec(x: wp.array[float], y: wp.array[float], d: wp.array[float], cut: int, alpha: float,
                          beta: float, z: wp.array[float]):
    # two decoupled tridiagonal blocks [0, cut) and [cut, n)
    i = wp.tid()
    n = x.shape[0]
    ax = d[i] * x[i]
    if i > 0 and i != cut:
        ax -= x[i - 1]
    if i < n - 1 and i != cut - 1:
        ax -= x[i + 1]
    z[i] = alpha * ax + beta * y[i]


@pytest.mark.parametrize("slots", [None, 128])
def test_grouped_pcg_solves_each_block_as_if_alone(device, slots):
    """Replicated worlds (issue 6): with ``groups`` a block-diagonal system runs one CG per block, so block 0's
    answer and iteration count do not depend on block 1. Block 1 is harder (a diagonal closer to 2: more
    iterations); block 0 stops at its own tolerance and is frozen while block 1 goes on. On the CPU with plain
    sequential sums block 0 equals its lone solve bit for bit; one global CG would mix both blocks' residuals into
    every step length (checked: its block 0 differs from the lone solve beyond round-off)."""
    rng = np.random.default_rng(3)
    n0, n1 = 300, 500
    d_np = np.concatenate([3.0 + rng.random(n0), 2.02 + 0.05 * rng.random(n1)]).astype(np.float32)
    b_np = rng.standard_normal(n0 + n1).astype(np.float32)

    def solve(d_host, b_host, cut, atol, groups=None, ngroups=1):
        n = len(d_host)
        d = wp.array(d_host, dtype=float, device=device)

        def matvec(x, y, z, alpha, beta):
            wp.launch(_block_tridiag_matvec, dim=n, inputs=[x, y, d, cut, float(alpha), float(beta)], outputs=[z],
                      device=device)

        dinv = wp.array(1.0 / d_host, dtype=float, device=device)
        x = wp.zeros(n, dtype=float, device=device)
        g = wp.array(groups, dtype=wp.int32, device=device) if groups is not None else None
        cg = PCG(n, device, matvec, dinv, atol, maxiter=400, slots=slots, groups=g, ngroups=ngroups)
        cg.solve(wp.array(b_host, dtype=float, device=device), x)
        return x.numpy(), cg

    n = n0 + n1
    atol = 1e-4 * float(np.sqrt(n))  # a group's share of it: atol sqrt(n_g / n), what each lone solve gets
    x0, cg0 = solve(d_np[:n0], b_np[:n0], n0, atol * np.sqrt(n0 / n))  # block 0 alone
    x1, cg1 = solve(d_np[n0:], b_np[n0:], n1, atol * np.sqrt(n1 / n))  # block 1 alone
    groups = np.concatenate([np.zeros(n0), np.ones(n1)]).astype(np.int32)
    xg, cgg = solve(d_np, b_np, n0, atol, groups, 2)
    xs, _ = solve(d_np, b_np, n0, atol)  # one global CG over both blocks
    it0, it1 = int(cg0.scalars.numpy()[5]), int(cg1.scalars.numpy()[5])
    sc = cgg.scalars.numpy()
    assert it0 < it1  # the blocks converge at different rates
    assert (int(sc[5]), int(sc[8 + 5])) == (it0, it1)  # each group ran its own count ...
    assert int(sc[cgg.iteration_slot]) == it1  # ... and the solve reports the slowest
    atol = 1e-6 if cgg.slots == 1 and cg0.slots == 1 else 1e-5
    np.testing.assert_allclose(xg[:n0], x0, atol=atol * np.abs(x0).max(), rtol=0)
    np.testing.assert_allclose(xg[n0:], x1, atol=1e-5 * np.abs(x1).max(), rtol=0)
    if device == "cpu" and slots is None:
        assert np.array_equal(xg[:n0], x0) and np.array_equal(xg[n0:], x1)
        assert not np.array_equal(xs[:n0], x0)
    with pytest.raises(ValueError, match="groups"):
        PCG(4, device, None, wp.ones(4, dtype=float, device=device), 0.0, 10,
            groups=wp.array([0, 1, 2, 0], dtype=wp.int32, device=device), ngroups=2)
