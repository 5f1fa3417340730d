# SPDX-License-Identifier: Apache-2.0
"""Compact neighbour lists from a hashed linked-cell grid, grouped by world (thesis sec. 6.4).

Why not :class:`warp.HashGrid`: its build (a radix sort with temporary storage) cannot be captured inside
:func:`warp.capture_while` - the conditional graph node of the solvers' substep loops fails to instantiate
(measured on an H200 with Warp 1.19: "Graph creation error: invalid argument"; ``benchmarks/cuda_graph_probe.py``).
The grid here is built by two plain kernels (clear the bucket heads, push every particle onto its bucket with an
atomic exchange), so a whole step stays one CUDA graph. It also needs 12 B per particle instead of the HashGrid's
fixed 16 MB of cell tables.

Cells are cubes of the search radius; cell ``(ix, iy, iz)`` of world ``w`` is hashed into a table of a power of two
>= 2 x the particle count. A bucket may hold several cells: a candidate is accepted only if its own cell is the one
queried (so a particle is never listed twice) and its world is the querying particle's (replicated worlds never
interact). Lists have a fixed capacity per particle; overflow is counted on the device and reported by the solvers.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

__all__ = ["CellGrid", "NeighborList", "Periodic", "build_neighbor_list", "cell_bucket", "cell_of", "min_image",
           "open_cells", "periodic_cells", "wrap_position"]


@wp.func
def cell_of(x: wp.vec3, inv_cell: float) -> wp.vec3i:
    return wp.vec3i(int(wp.floor(x[0] * inv_cell)), int(wp.floor(x[1] * inv_cell)), int(wp.floor(x[2] * inv_cell)))


@wp.struct
class Periodic:
    """The cell lattice of a domain that may be periodic along some axes.

    ``period[a] > 0``: axis ``a`` wraps with that length [m] from ``lo[a]``, and holds ``nc[a] >= 3`` cells of
    ``period[a] / nc[a] >= radius`` each; ``period[a] = 0``: open (cells of the search radius, ``nc[a] = 0``).
    ``inv[a]`` is the number of cells per metre along ``a``."""

    lo: wp.vec3
    inv: wp.vec3
    nc: wp.vec3i
    period: wp.vec3
    on: int  # 1: some axis is periodic (0: the open lattice, no wrapping work at all)


@wp.func
def min_image(d: wp.vec3, period: wp.vec3) -> wp.vec3:
    """The shortest periodic image of the separation ``d`` [m] (axes with ``period[a] = 0`` are left alone)."""
    r = d
    for a in range(3):
        L = period[a]
        if L > 0.0:
            r[a] = d[a] - L * wp.floor(d[a] / L + 0.5)
    return r


@wp.func
def wrap_position(x: wp.vec3, lo: wp.vec3, period: wp.vec3) -> wp.vec3:
    """The position ``x`` [m] moved by whole periods into ``[lo, lo + period)`` (axes with ``period[a] = 0`` are left
    alone)."""
    r = x
    for a in range(3):
        L = period[a]
        if L > 0.0:
            r[a] = x[a] - L * wp.floor((x[a] - lo[a]) / L)
    return r


@wp.func
def _cell(x: wp.vec3, pc: Periodic) -> wp.vec3i:
    if pc.on == 0:
        return cell_of(x, pc.inv[0])
    c = wp.vec3i(int(wp.floor((x[0] - pc.lo[0]) * pc.inv[0])), int(wp.floor((x[1] - pc.lo[1]) * pc.inv[1])),
                 int(wp.floor((x[2] - pc.lo[2]) * pc.inv[2])))
    return _wrap(c, pc)


@wp.func
def _wrap(c: wp.vec3i, pc: Periodic) -> wp.vec3i:
    if pc.on == 0:
        return c
    r = c
    for a in range(3):
        n = pc.nc[a]
        if n > 0:
            r[a] = ((c[a] % n) + n) % n
    return r


_OPEN: dict[float, Periodic] = {}


def open_cells(inv_cell: float) -> Periodic:
    """The open lattice of :func:`cell_of` (cells of ``1 / inv_cell`` [m]; the same cells, bit for bit)."""
    pc = _OPEN.get(float(inv_cell))
    if pc is None:
        pc = Periodic()
        pc.lo, pc.inv, pc.nc, pc.period = wp.vec3(0.0), wp.vec3(float(inv_cell)), wp.vec3i(0), wp.vec3(0.0)
        pc.on = 0
        _OPEN[float(inv_cell)] = pc
    return pc


def periodic_cells(radius: float, periodic=None) -> Periodic:
    """The :class:`Periodic` lattice for a search ``radius`` [m]; ``periodic``: per axis ``(lower, upper)`` [m] or
    None (open), or None for a domain open along every axis (then the cells are those of :func:`cell_of`)."""
    if not periodic or all(span is None for span in periodic):
        return open_cells(1.0 / float(radius))
    pc = Periodic()
    lo, inv, nc, period = [0.0] * 3, [1.0 / float(radius)] * 3, [0] * 3, [0.0] * 3
    for a, span in enumerate(periodic or (None, None, None)):
        if span is None:
            continue
        L = float(span[1]) - float(span[0])
        n = int(L // float(radius))
        if n < 3:
            raise ValueError(f"periodic axis {a}: the period {L} m must hold at least 3 search radii ({radius} m)")
        lo[a], inv[a], nc[a], period[a] = float(span[0]), n / L, n, L
    pc.lo, pc.inv, pc.nc, pc.period = wp.vec3(*lo), wp.vec3(*inv), wp.vec3i(*nc), wp.vec3(*period)
    pc.on = 1
    return pc


@wp.func
def cell_bucket(c: wp.vec3i, w: int, mask: int) -> int:
    h = (c[0] * 73856093) ^ (c[1] * 19349663) ^ (c[2] * 83492791) ^ (w * 50331653)
    return h & mask


@wp.kernel
def clear_heads(head: wp.array[wp.int32]):
    head[wp.tid()] = -1


@wp.kernel
def insert_particles(x: wp.array[wp.vec3], active: wp.array[wp.int32], world: wp.array[wp.int32], pc: Periodic,
                     mask: int, head: wp.array[wp.int32], nxt: wp.array[wp.int32]):
    i = wp.tid()
    if active[i] == 0:
        nxt[i] = -1
        return
    b = cell_bucket(_cell(x[i], pc), world[i], mask)
    nxt[i] = wp.atomic_exch(head, b, i)


@wp.func
def _walk(head: wp.array[wp.int32], nxt: wp.array[wp.int32], mask: int, pc: Periodic, x: wp.array[wp.vec3],
          world: wp.array[wp.int32], i: int, r2: float, nbr: wp.array[wp.int32], base: int, cap: int) -> int:
    """Visit the neighbours of particle ``i`` closer than ``sqrt(r2)`` (27 cells, same world, each once; across
    periodic axes at their nearest image) and write the first ``cap`` of them to ``nbr[base:]`` (``cap = 0``: count
    only). Returns how many there are."""
    xi = x[i]
    wi = world[i]
    ci = _cell(xi, pc)
    n = int(0)
    for dz in range(-1, 2):
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                c = _wrap(wp.vec3i(ci[0] + dx, ci[1] + dy, ci[2] + dz), pc)
                j = head[cell_bucket(c, wi, mask)]
                while j >= 0:
                    xj = x[j]
                    d = xj - xi
                    if pc.on != 0:
                        d = min_image(d, pc.period)
                    if j != i and world[j] == wi and wp.length_sq(d) < r2:
                        cj = _cell(xj, pc)
                        if cj[0] == c[0] and cj[1] == c[1] and cj[2] == c[2]:
                            if n < cap:
                                nbr[base + n] = j
                            n += 1
                    j = nxt[j]
    return n


@wp.kernel
def reset_pool(used: wp.array[wp.int32]):
    used[0] = 0


@wp.kernel
def count_neighbors(
    head: wp.array[wp.int32],
    nxt: wp.array[wp.int32],
    mask: int,
    pc: Periodic,
    x: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    radius: float,
    pool_size: int,
    # outputs
    start: wp.array[wp.int32],
    count: wp.array[wp.int32],
    used: wp.array[wp.int32],
    overflow: wp.array[wp.int32],
    nbr: wp.array[wp.int32],
):
    """Count each active particle's neighbours closer than ``radius`` [m] and reserve that many entries of the
    shared pool (an atomic bump allocation: the particles' order in the pool varies from run to run, each list's
    content and order do not). Entries beyond ``pool_size`` are dropped and counted in ``overflow``."""
    i = wp.tid()
    if active[i] == 0:
        count[i] = 0
        start[i] = 0
        return
    n = _walk(head, nxt, mask, pc, x, world, i, radius * radius, nbr, 0, 0)
    s = wp.atomic_add(used, 0, n)
    keep = wp.max(wp.min(n, pool_size - s), 0)
    start[i] = wp.min(s, pool_size)
    count[i] = keep
    if keep < n:
        wp.atomic_add(overflow, 0, n - keep)


@wp.kernel
def build_neighbor_list(
    head: wp.array[wp.int32],
    nxt: wp.array[wp.int32],
    mask: int,
    pc: Periodic,
    x: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    radius: float,
    start: wp.array[wp.int32],
    count: wp.array[wp.int32],
    # outputs
    nbr: wp.array[wp.int32],
):
    """Write the neighbours counted by :func:`count_neighbors` (the same walk, in the same order) into
    ``nbr[start[i] : start[i] + count[i]]``."""
    i = wp.tid()
    if active[i] != 0:
        _walk(head, nxt, mask, pc, x, world, i, radius * radius, nbr, start[i], count[i])


class CellGrid:
    """The hashed linked-cell grid alone (for kernels that walk the cells themselves, e.g. peridynamic
    self-contact): ``head`` (bucket -> first particle, -1 empty), ``next`` (particle -> next in its bucket),
    ``mask`` (table size - 1). A kernel visits the 27 cells around ``cell_of(x, inv_cell)`` and keeps candidate
    ``j`` only if ``cell_of(x_j, inv_cell)`` is the visited cell (see :func:`build_neighbor_list`)."""

    def __init__(self, count: int, device):
        size = 1024
        while size < 2 * max(count, 1):
            size *= 2
        self.mask = size - 1
        self.head = wp.zeros(size, dtype=wp.int32, device=device)
        self.next = wp.zeros(max(count, 1), dtype=wp.int32, device=device)
        self.device = device

    def build(self, x: wp.array, active: wp.array, world: wp.array, inv_cell: float, launch=wp.launch,
              cells: Periodic | None = None):
        """Bucket the ``active`` particles by the cells of :func:`cell_of` (``cells``: a :class:`Periodic` lattice
        instead, which then replaces ``inv_cell``)."""
        if cells is None:
            cells = open_cells(inv_cell)
        launch(clear_heads, dim=self.head.shape[0], inputs=[self.head], device=self.device)
        launch(insert_particles, dim=x.shape[0], inputs=[x, active, world, cells, self.mask],
               outputs=[self.head, self.next], device=self.device)


class NeighborList:
    """Linked-cell grid plus neighbour lists in one shared pool, rebuilt by :meth:`build` (graph-capturable, also
    inside ``wp.capture_while``).

    The lists are packed into a pool of ``count * capacity`` entries, so ``capacity`` bounds the *average* count,
    not each particle's: a splashing scene whose compressed particles have 54 neighbours fits as long as the mean
    stays below ``capacity`` (fixed per-particle slots had to be sized for the largest count: 64 x 4 B per particle
    in 3D where the pool needs 48). Two walks over the cells per build (count, then fill).

    Args:
        count: number of particles (the model's particle count).
        capacity: pool entries per particle (the largest mean neighbour count that fits).
        device: Warp device.

    Attributes:
        nbr: ``(count * capacity,)`` int32 pool; the neighbour ids of particle ``i`` are
            ``nbr[start[i] : start[i] + n[i]]``.
        start: ``(count,)`` int32, each particle's first pool entry.
        n: ``(count,)`` int32, neighbour counts.
        used: ``(1,)`` int32, pool entries the last build asked for (may exceed the pool: then lists were cut).
        overflow: ``(1,)`` int32, neighbour entries dropped for lack of pool space since the last reset (0: none).
    """

    def __init__(self, count: int, capacity: int, device):
        self.capacity = int(capacity)
        self.pool_size = max(count, 1) * self.capacity
        self.cells = CellGrid(count, device)
        self.nbr = wp.zeros(self.pool_size, dtype=wp.int32, device=device)
        self.start = wp.zeros(max(count, 1), dtype=wp.int32, device=device)
        self.n = wp.zeros(max(count, 1), dtype=wp.int32, device=device)
        self.used = wp.zeros(1, dtype=wp.int32, device=device)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=device)
        self.device = device

    def build(self, x: wp.array, active: wp.array, world: wp.array, radius: float, launch=wp.launch,
              query: wp.array | None = None, cells: Periodic | None = None):
        """Lists of the ``active`` particles within ``radius`` [m] of each ``query`` particle (default: the
        ``active`` ones; a separate ``query`` mask lists, e.g., the solid samples around each fluid particle).
        ``cells``: a periodic lattice from :func:`periodic_cells` for this ``radius`` (default: open)."""
        if cells is None:
            cells = open_cells(1.0 / float(radius))
        c = self.cells
        c.build(x, active, world, 1.0 / float(radius), launch=launch, cells=cells)
        launch(reset_pool, dim=1, inputs=[self.used], device=self.device)
        args = [c.head, c.next, c.mask, cells, x, active if query is None else query, world, radius]
        launch(count_neighbors, dim=x.shape[0], inputs=[*args, self.pool_size],
               outputs=[self.start, self.n, self.used, self.overflow, self.nbr], device=self.device)
        launch(build_neighbor_list, dim=x.shape[0], inputs=[*args, self.start, self.n], outputs=[self.nbr],
               device=self.device)
