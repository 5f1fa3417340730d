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

With ``groups`` (the unknowns' Newton worlds) the system is block diagonal and each block runs its own CG in
lockstep: its own dot products, step lengths and stop test, frozen once it has converged. A world's result then
does not depend on what the other worlds hold (one global CG would mix every world's residual into every step
length).
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

__all__ = ["PCG", "world_groups"]

# scalars of group g at scal[g * 8 + q]: 0 rz, 1 pAp, 2 rr (new), 3 rz (new), 4 beta, 5 iterations, 6 atol^2,
# 7 b.b; one more slot after the groups' (index ngroups * 8) holds the iterations of the slowest group
_RZ, _PAP, _RR, _RZN, _BETA, _IT, _ATOL2, _BB = 0, 1, 2, 3, 4, 5, 6, 7
_NS = wp.constant(8)
_FOLD_THREADS = wp.constant(64)


# partial sums: parts[(g * 8 + q) * slots + (i & (slots - 1))] for the scalars q = _RZ, _PAP, _RR, _RZN, _BB


@wp.func
def _group(groups: wp.array[wp.int32], i: int, ngroups: int) -> int:
    g = int(0)
    if ngroups > 1:
        g = int(groups[i])
    return g


@wp.func
def _slot(q: int, g: int, i: int, slots: int) -> int:
    return (g * _NS + q) * slots + (i & (slots - 1))


@wp.kernel
def _pcg_fold(parts: wp.array[float], slots: int, threads: int, q0: int, q1: int, scal: wp.array[float]):
    """Add the partial sums of scalars ``q0`` and ``q1`` (``q1 < 0``: only ``q0``) of group ``g`` into ``scal`` and
    clear them; thread ``t`` of ``threads`` folds slots ``t, t + threads, ...``."""
    g, t = wp.tid()
    stride = slots // threads
    a = float(0.0)
    b = float(0.0)
    for k in range(stride):
        j = t + k * threads
        a += parts[(g * _NS + q0) * slots + j]
        parts[(g * _NS + q0) * slots + j] = 0.0
        if q1 >= 0:
            b += parts[(g * _NS + q1) * slots + j]
            parts[(g * _NS + q1) * slots + j] = 0.0
    wp.atomic_add(scal, g * _NS + q0, a)
    if q1 >= 0:
        wp.atomic_add(scal, g * _NS + q1, b)


@wp.kernel
def _pcg_bnorm(b: wp.array[float], groups: wp.array[wp.int32], ngroups: int, slots: int, parts: wp.array[float]):
    i = wp.tid()
    wp.atomic_add(parts, _slot(_BB, _group(groups, i, ngroups), i, slots), b[i] * b[i])


@wp.kernel
def _pcg_init(r: wp.array[float], dinv: wp.array[float], groups: wp.array[wp.int32], ngroups: int, slots: int,
              z: wp.array[float], p: wp.array[float], parts: wp.array[float]):
    i = wp.tid()
    g = _group(groups, i, ngroups)
    zi = dinv[i] * r[i]
    z[i] = zi
    p[i] = zi
    wp.atomic_add(parts, _slot(_RZ, g, i, slots), r[i] * zi)
    wp.atomic_add(parts, _slot(_RR, g, i, slots), r[i] * r[i])


@wp.kernel
def _pcg_start(scal: wp.array[float], share: wp.array[float], atol2: float, maxiter: int, rtol2: float,
               floor2: float, btol2: float, active: wp.array[wp.int32], flag: wp.array[wp.int32]):
    g = wp.tid()
    b = g * _NS
    scal[b + _IT] = 0.0
    # stop at the tighter of the absolute tolerance (the group's share of it) and rtol times the initial residual,
    # not below floor nor below btol |b| (the round-off level of the right-hand side)
    a2 = wp.max(wp.max(wp.min(atol2 * share[g], rtol2 * scal[b + _RR]), floor2 * share[g]), btol2 * scal[b + _BB])
    scal[b + _ATOL2] = a2
    if scal[b + _RR] > a2 and maxiter > 0 and scal[b + _RZ] > 0.0:
        active[g] = 1
        flag[0] = 1
    else:
        active[g] = 0


@wp.kernel
def _pcg_pap(p: wp.array[float], ap: wp.array[float], groups: wp.array[wp.int32], ngroups: int, slots: int,
             parts: wp.array[float]):
    i = wp.tid()
    wp.atomic_add(parts, _slot(_PAP, _group(groups, i, ngroups), i, slots), p[i] * ap[i])


@wp.kernel
def _pcg_update(p: wp.array[float], ap: wp.array[float], dinv: wp.array[float], scal: wp.array[float],
                groups: wp.array[wp.int32], ngroups: int, active: wp.array[wp.int32], slots: int,
                x: wp.array[float], r: wp.array[float], z: wp.array[float], parts: wp.array[float]):
    i = wp.tid()
    g = _group(groups, i, ngroups)
    if active[g] == 0:  # this group has converged: frozen
        return
    b = g * _NS
    alpha = float(0.0)
    if scal[b + _PAP] > 0.0:
        alpha = scal[b + _RZ] / scal[b + _PAP]
    x[i] = x[i] + alpha * p[i]
    ri = r[i] - alpha * ap[i]
    r[i] = ri
    zi = dinv[i] * ri
    z[i] = zi
    wp.atomic_add(parts, _slot(_RR, g, i, slots), ri * ri)
    wp.atomic_add(parts, _slot(_RZN, g, i, slots), ri * zi)


@wp.kernel
def _pcg_scalars(scal: wp.array[float], maxiter: int, ngroups: int, active: wp.array[wp.int32],
                 flag: wp.array[wp.int32]):
    g = wp.tid()
    b = g * _NS
    if active[g] == 1:
        it = scal[b + _IT] + 1.0
        scal[b + _IT] = it
        wp.atomic_max(scal, ngroups * _NS, it)
        beta = float(0.0)
        if scal[b + _RZ] > 0.0:
            beta = scal[b + _RZN] / scal[b + _RZ]
        scal[b + _BETA] = beta
        scal[b + _RZ] = scal[b + _RZN]
        if scal[b + _RR] > scal[b + _ATOL2] and int(it) < maxiter and scal[b + _PAP] > 0.0:
            flag[0] = 1
        else:
            active[g] = 0
            if ngroups == 1:  # one group writes the loop flag itself (several: cleared before, any sets it)
                flag[0] = 0
    scal[b + _PAP] = 0.0
    scal[b + _RZN] = 0.0
    scal[b + _RR] = 0.0


@wp.kernel
def _pcg_direction(z: wp.array[float], scal: wp.array[float], groups: wp.array[wp.int32], ngroups: int,
                   active: wp.array[wp.int32], p: wp.array[float]):
    i = wp.tid()
    g = _group(groups, i, ngroups)
    if active[g] == 1:
        p[i] = z[i] + scal[g * _NS + _BETA] * p[i]


def world_groups(model, components: int = 1):
    """``(groups, ngroups)`` for a :class:`PCG` over ``components`` unknowns per particle (interleaved: unknown
    ``components * i + c`` belongs to particle ``i``): group ``world + 1`` (0 for global particles, world -1).
    ``(None, 1)`` for a model with one world (one CG, no group lookups)."""
    import numpy as np

    if int(getattr(model, "world_count", 1) or 1) <= 1 or model.particle_count == 0:
        return None, 1
    w = model.particle_world.numpy().astype(np.int32) + 1
    g = np.repeat(w, components) if components > 1 else w
    return wp.array(g, dtype=wp.int32, device=model.device), int(model.world_count) + 1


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
        slots: partial sums per dot product and group (a power of two; default :func:`reduction_slots` of the
            group size: up to 2,048 on CUDA, 1 on the CPU, where 1 adds straight into the scalars as a plain
            sequential sum).
        groups: ``(n,)`` int32 group of each unknown in ``[0, ngroups)`` (e.g. its Newton world) for a block
            diagonal ``A`` whose blocks must not see each other: one CG per group in lockstep (own step lengths,
            own stop test with ``atol`` and ``floor`` scaled by the group's share of the unknowns, frozen once
            converged). None: one group.
        ngroups: number of groups (with ``groups``).

    Attributes:
        iteration_slot: index into ``scalars`` of the iteration count of the last solve (its slowest group).
    """

    def __init__(self, n: int, device, matvec, diag_inv: wp.array, atol: float, maxiter: int, launch=wp.launch,
                 rtol: float = 0.0, floor: float = 0.0, btol: float = 0.0, share: PCG | None = None,
                 slots: int | None = None, groups: wp.array | None = None, ngroups: int = 1):
        import numpy as np

        self.n, self.device, self.matvec, self.diag_inv = n, device, matvec, diag_inv
        self.maxiter = int(maxiter)
        self.launch = launch
        self.ngroups = int(ngroups) if groups is not None else 1
        if groups is not None:
            g = groups.numpy()
            if g.shape != (n,) or (n and (g.min() < 0 or g.max() >= self.ngroups)):
                raise ValueError(f"PCG: groups must be ({n},) values in [0, {self.ngroups}), got shape {g.shape}")
            share_np = np.bincount(g, minlength=self.ngroups).astype(np.float32) / max(n, 1)
        else:
            share_np = np.ones(1, dtype=np.float32)
        self.groups = groups if groups is not None and self.ngroups > 1 else wp.zeros(1, dtype=wp.int32, device=device)
        self.share = wp.array(share_np, dtype=float, device=device)
        self.iteration_slot = self.ngroups * 8
        if share is not None:
            if share.n != n or share.ngroups != self.ngroups:
                raise ValueError(f"PCG: cannot share the work arrays of a solver of size {share.n} / {share.ngroups} "
                                 f"groups (this one: {n} / {self.ngroups})")
            self.r, self.z, self.p, self.ap = share.r, share.z, share.p, share.ap
            self.scalars, self.flag, self.active = share.scalars, share.flag, share.active
            self.slots, self.parts = share.slots, share.parts
        else:
            self.r = wp.zeros(n, dtype=float, device=device)
            self.z = wp.zeros(n, dtype=float, device=device)
            self.p = wp.zeros(n, dtype=float, device=device)
            self.ap = wp.zeros(n, dtype=float, device=device)
            self.scalars = wp.zeros(8 * self.ngroups + 1, dtype=float, device=device)
            self.flag = wp.zeros(1, dtype=wp.int32, device=device)
            self.active = wp.zeros(self.ngroups, dtype=wp.int32, device=device)
            self.slots = int(slots) if slots else reduction_slots(max(n // self.ngroups, 1), device)
            if self.slots & (self.slots - 1):
                raise ValueError(f"PCG: slots must be a power of two, got {self.slots}")
            if self.slots == 1:  # the dot products add straight into the scalars: no fold (the old sequential sums)
                self.parts = self.scalars
            else:  # partial sums, kept zero between uses
                self.parts = wp.zeros(8 * self.ngroups * self.slots, dtype=float, device=device)
        self._atol2 = float(atol) ** 2
        self._rtol2 = float(rtol) ** 2 if rtol > 0.0 else 1.0e30
        self._floor2 = float(floor) ** 2
        self._btol2 = float(btol) ** 2

    def solve(self, b: wp.array, x: wp.array):
        """Iterate from the initial guess ``x`` (updated in place). No host round trip."""
        dev, n, S, G, g = self.device, self.n, self.slots, self.ngroups, self.groups
        self.scalars.zero_()
        self.flag.zero_()
        if self._btol2 > 0.0:
            self.launch(_pcg_bnorm, dim=n, inputs=[b, g, G, S, self.parts], device=dev)
            self._fold(_BB, -1)
        self.matvec(x, b, self.r, -1.0, 1.0)  # r = b - A x
        self.launch(_pcg_init, dim=n, inputs=[self.r, self.diag_inv, g, G, S], outputs=[self.z, self.p, self.parts],
                    device=dev)
        self._fold(_RZ, _RR)
        self.launch(_pcg_start, dim=G, inputs=[self.scalars, self.share, self._atol2, self.maxiter, self._rtol2,
                                               self._floor2, self._btol2, self.active, self.flag], device=dev)
        wp.capture_while(self.flag, self._iterate, x=x)

    def _fold(self, q0: int, q1: int):
        if self.slots == 1:
            return
        threads = min(self.slots, _FOLD_THREADS)
        self.launch(_pcg_fold, dim=(self.ngroups, threads), inputs=[self.parts, self.slots, threads, q0, q1],
                    outputs=[self.scalars], device=self.device)

    def _iterate(self, x):
        dev, n, S, G, g = self.device, self.n, self.slots, self.ngroups, self.groups
        self.matvec(self.p, self.ap, self.ap, 1.0, 0.0)
        self.launch(_pcg_pap, dim=n, inputs=[self.p, self.ap, g, G, S], outputs=[self.parts], device=dev)
        self._fold(_PAP, -1)
        self.launch(_pcg_update, dim=n, inputs=[self.p, self.ap, self.diag_inv, self.scalars, g, G, self.active, S],
                    outputs=[x, self.r, self.z, self.parts], device=dev)
        self._fold(_RR, _RZN)
        if G > 1:
            self.flag.zero_()
        self.launch(_pcg_scalars, dim=G, inputs=[self.scalars, self.maxiter, G, self.active, self.flag], device=dev)
        self.launch(_pcg_direction, dim=n, inputs=[self.z, self.scalars, g, G, self.active, self.p], device=dev)
