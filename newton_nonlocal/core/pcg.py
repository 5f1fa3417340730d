# SPDX-License-Identifier: Apache-2.0
"""Jacobi-preconditioned conjugate gradient with device-side convergence (graph-capturable).

The loop runs under :func:`warp.capture_while`: on CUDA it becomes a conditional graph node when the caller
captures, and the iteration count never goes through the host. Dot products are atomic reductions into
``slots`` partial sums (element ``i`` adds into slot ``i mod slots``; 2,048 on CUDA, one on the CPU), folded into
the scalar by a small kernel. A single address for all elements serialised a million atomics per dot product on
the GPU (measured on an H200, 2026-12-24, 986 k unknowns: the update kernel with its two dot products took
3.5 ms per call, 0.018 ms with the slots; 78 % of an SPH substep was these reductions,
``benchmarks/sph_profile.py``). The tiled reductions of :mod:`warp.optim.linear` cost ~0.5 ms per call on the
CPU backend, three quarters of a substep there. Used by every solver of the package (one place for the linear
solver).
"""

from __future__ import annotations

import warp as wp

__all__ = ["PCG"]

# scalars: 0 rz, 1 pAp, 2 rr (new), 3 rz (new), 4 beta, 5 iterations, 6 atol^2, 7 b.b
_RZ, _PAP, _RR, _RZN, _BETA, _IT, _ATOL2, _BB = 0, 1, 2, 3, 4, 5, 6, 7
_FOLD_THREADS = wp.constant(64)


# partial sums: parts[q * slots + (i & (slots - 1))] for the scalars q = _RZ, _PAP, _RR, _RZN, _BB


@wp.func
def _slot(q: int, i: int, slots: int) -> int:
    return q * slots + (i & (slots - 1))


@wp.kernel
def _pcg_fold(parts: wp.array[float], slots: int, threads: int, q0: int, q1: int, scal: wp.array[float]):
    """Add the partial sums of scalars ``q0`` and ``q1`` (``q1 < 0``: only ``q0``) into ``scal`` and clear them;
    thread ``t`` of ``threads`` folds slots ``t, t + threads, ...``."""
    t = wp.tid()
    stride = slots // threads
    a = float(0.0)
    b = float(0.0)
    for k in range(stride):
        j = t + k * threads
        a += parts[q0 * slots + j]
        parts[q0 * slots + j] = 0.0
        if q1 >= 0:
            b += parts[q1 * slots + j]
            parts[q1 * slots + j] = 0.0
    wp.atomic_add(scal, q0, a)
    if q1 >= 0:
        wp.atomic_add(scal, q1, b)


@wp.kernel
def _pcg_bnorm(b: wp.array[float], slots: int, parts: wp.array[float]):
    i = wp.tid()
    wp.atomic_add(parts, _slot(_BB, i, slots), b[i] * b[i])


@wp.kernel
def _pcg_init(r: wp.array[float], dinv: wp.array[float], slots: int, z: wp.array[float], p: wp.array[float],
              parts: wp.array[float]):
    i = wp.tid()
    zi = dinv[i] * r[i]
    z[i] = zi
    p[i] = zi
    wp.atomic_add(parts, _slot(_RZ, i, slots), r[i] * zi)
    wp.atomic_add(parts, _slot(_RR, i, slots), r[i] * r[i])


@wp.kernel
def _pcg_start(scal: wp.array[float], maxiter: int, rtol2: float, floor2: float, btol2: float,
               flag: wp.array[wp.int32]):
    scal[_IT] = 0.0
    # stop at the tighter of the absolute tolerance and rtol times the initial residual, not below floor
    # nor below btol |b| (the round-off level of the right-hand side)
    scal[_ATOL2] = wp.max(wp.max(wp.min(scal[_ATOL2], rtol2 * scal[_RR]), floor2), btol2 * scal[_BB])
    if scal[_RR] > scal[_ATOL2] and maxiter > 0 and scal[_RZ] > 0.0:
        flag[0] = 1
    else:
        flag[0] = 0


@wp.kernel
def _pcg_pap(p: wp.array[float], ap: wp.array[float], slots: int, parts: wp.array[float]):
    i = wp.tid()
    wp.atomic_add(parts, _slot(_PAP, i, slots), p[i] * ap[i])


@wp.kernel
def _pcg_update(p: wp.array[float], ap: wp.array[float], dinv: wp.array[float], scal: wp.array[float], slots: int,
                x: wp.array[float], r: wp.array[float], z: wp.array[float], parts: wp.array[float]):
    i = wp.tid()
    alpha = float(0.0)
    if scal[_PAP] > 0.0:
        alpha = scal[_RZ] / scal[_PAP]
    x[i] = x[i] + alpha * p[i]
    ri = r[i] - alpha * ap[i]
    r[i] = ri
    zi = dinv[i] * ri
    z[i] = zi
    wp.atomic_add(parts, _slot(_RR, i, slots), ri * ri)
    wp.atomic_add(parts, _slot(_RZN, i, slots), ri * zi)


@wp.kernel
def _pcg_scalars(scal: wp.array[float], maxiter: int, flag: wp.array[wp.int32]):
    it = scal[_IT] + 1.0
    scal[_IT] = it
    beta = float(0.0)
    if scal[_RZ] > 0.0:
        beta = scal[_RZN] / scal[_RZ]
    scal[_BETA] = beta
    scal[_RZ] = scal[_RZN]
    if scal[_RR] > scal[_ATOL2] and int(it) < maxiter and scal[_PAP] > 0.0:
        flag[0] = 1
    else:
        flag[0] = 0
    scal[_PAP] = 0.0
    scal[_RZN] = 0.0
    scal[_RR] = 0.0


@wp.kernel
def _pcg_direction(z: wp.array[float], scal: wp.array[float], p: wp.array[float]):
    i = wp.tid()
    p[i] = z[i] + scal[_BETA] * p[i]


def reduction_slots(n: int, device=None, cap: int = 2048) -> int:
    """Partial sums per dot product for ``n`` elements: on CUDA the largest power of two <= min(n, cap), at least
    ``_FOLD_THREADS``; on the CPU one (its threads run one after another, so one address costs nothing and the
    sums keep the order, and the round-off, of a plain sequential sum)."""
    if device is not None and not wp.get_device(device).is_cuda:
        return 1
    s = _FOLD_THREADS
    while s * 2 <= min(n, cap):
        s *= 2
    return s


class PCG:
    """Solve ``A x = b`` for a symmetric positive definite matrix-free ``A`` with a Jacobi preconditioner.

    Args:
        n: system size.
        device: Warp device.
        matvec: ``matvec(x, y, z, alpha, beta)`` computing ``z = alpha A x + beta y`` (graph-capturable).
        diag_inv: ``(n,)`` inverse diagonal of ``A`` (read at every solve; the caller refreshes it).
        atol: stop when ``||b - A x||_2 <= atol`` ...
        rtol: ... and ``<= rtol ||b - A x0||`` (0: off), whichever is tighter, but never below ``floor``
            nor below ``btol ||b||`` (the round-off level of a float32 right-hand side; 0: off).
        maxiter: iteration cap per solve.
        launch: launcher used for every kernel (the effects pipeline counts launches through it).
        share: another solver whose work arrays (``r``, ``z``, ``p``, ``ap``, ``scalars``, ``flag``) this one
            borrows, for a solve that runs when the other's results are no longer needed (no extra memory).
        slots: partial sums per dot product (a power of two; default :func:`reduction_slots`: 2,048 on CUDA, 1 on
            the CPU, where 1 adds straight into the scalars as a plain sequential sum).

    Attributes:
        iterations: ``(1,)``-slot of ``scalars`` holding the iteration count of the last solve (device).
    """

    def __init__(self, n: int, device, matvec, diag_inv: wp.array, atol: float, maxiter: int, launch=wp.launch,
                 rtol: float = 0.0, floor: float = 0.0, btol: float = 0.0, share: PCG | None = None,
                 slots: int | None = None):
        self.n, self.device, self.matvec, self.diag_inv = n, device, matvec, diag_inv
        self.maxiter = int(maxiter)
        self.launch = launch
        if share is not None:
            if share.n != n:
                raise ValueError(f"PCG: cannot share the work arrays of a solver of size {share.n} (this one: {n})")
            self.r, self.z, self.p, self.ap = share.r, share.z, share.p, share.ap
            self.scalars, self.flag = share.scalars, share.flag
            self.slots, self.parts = share.slots, share.parts
        else:
            self.r = wp.zeros(n, dtype=float, device=device)
            self.z = wp.zeros(n, dtype=float, device=device)
            self.p = wp.zeros(n, dtype=float, device=device)
            self.ap = wp.zeros(n, dtype=float, device=device)
            self.scalars = wp.zeros(8, dtype=float, device=device)
            self.flag = wp.zeros(1, dtype=wp.int32, device=device)
            self.slots = int(slots) if slots else reduction_slots(n, device)
            if self.slots & (self.slots - 1):
                raise ValueError(f"PCG: slots must be a power of two, got {self.slots}")
            if self.slots == 1:  # the dot products add straight into the scalars: no fold (the old sequential sums)
                self.parts = self.scalars
            else:  # partial sums, kept zero between uses
                self.parts = wp.zeros(8 * self.slots, dtype=float, device=device)
        self._atol2 = float(atol) ** 2
        self._rtol2 = float(rtol) ** 2 if rtol > 0.0 else 1.0e30
        self._floor2 = float(floor) ** 2
        self._btol2 = float(btol) ** 2

    def solve(self, b: wp.array, x: wp.array):
        """Iterate from the initial guess ``x`` (updated in place). No host round trip."""
        dev, n, S = self.device, self.n, self.slots
        self.scalars.zero_()
        self.scalars[_ATOL2 : _ATOL2 + 1].fill_(self._atol2)
        if self._btol2 > 0.0:
            self.launch(_pcg_bnorm, dim=n, inputs=[b, S, self.parts], device=dev)
            self._fold(_BB, -1)
        self.matvec(x, b, self.r, -1.0, 1.0)  # r = b - A x
        self.launch(_pcg_init, dim=n, inputs=[self.r, self.diag_inv, S], outputs=[self.z, self.p, self.parts],
                    device=dev)
        self._fold(_RZ, _RR)
        self.launch(_pcg_start, dim=1, inputs=[self.scalars, self.maxiter, self._rtol2, self._floor2, self._btol2, self.flag],
                    device=dev)
        wp.capture_while(self.flag, self._iterate, x=x)

    def _fold(self, q0: int, q1: int):
        if self.slots == 1:
            return
        threads = min(self.slots, _FOLD_THREADS)
        self.launch(_pcg_fold, dim=threads, inputs=[self.parts, self.slots, threads, q0, q1], outputs=[self.scalars],
                    device=self.device)

    def _iterate(self, x):
        dev, n, S = self.device, self.n, self.slots
        self.matvec(self.p, self.ap, self.ap, 1.0, 0.0)
        self.launch(_pcg_pap, dim=n, inputs=[self.p, self.ap, S], outputs=[self.parts], device=dev)
        self._fold(_PAP, -1)
        self.launch(_pcg_update, dim=n, inputs=[self.p, self.ap, self.diag_inv, self.scalars, S],
                    outputs=[x, self.r, self.z, self.parts], device=dev)
        self._fold(_RR, _RZN)
        self.launch(_pcg_scalars, dim=1, inputs=[self.scalars, self.maxiter, self.flag], device=dev)
        self.launch(_pcg_direction, dim=n, inputs=[self.z, self.scalars, self.p], device=dev)
