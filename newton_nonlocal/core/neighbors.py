# SPDX-License-Identifier: Apache-2.0
"""Compact neighbour lists from a :class:`warp.HashGrid`, grouped by world (thesis sec. 6.4).

Particles of different worlds never see each other: the grid is built with the particle's world as
its group. Lists have a fixed capacity per particle; overflow is counted on the device (never silently
dropped without a trace) and reported by the solvers.
"""

from __future__ import annotations

import warp as wp

__all__ = ["NeighborList", "build_neighbor_list"]


@wp.kernel
def build_neighbor_list(
    grid: wp.uint64,
    x: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    radius: float,
    capacity: int,
    # outputs
    nbr: wp.array[wp.int32],
    count: wp.array[wp.int32],
    overflow: wp.array[wp.int32],
):
    """For every active particle, the active particles of its world closer than ``radius`` [m]."""
    i = wp.tid()
    if active[i] == 0:
        count[i] = 0
        return
    xi = x[i]
    n = int(0)
    lost = int(0)
    q = wp.hash_grid_query(grid, xi, radius, world[i])
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        if j == i or active[j] == 0:
            continue
        if wp.length_sq(x[j] - xi) >= radius * radius:
            continue
        if n < capacity:
            nbr[i * capacity + n] = j
            n += 1
        else:
            lost += 1
    count[i] = n
    if lost > 0:
        wp.atomic_max(overflow, 0, n + lost)


class NeighborList:
    """Hash grid plus fixed-capacity neighbour lists, rebuilt by :meth:`build` (graph-capturable).

    Args:
        count: number of particles (the model's particle count).
        capacity: maximum neighbours stored per particle.
        device: Warp device.

    Attributes:
        nbr: ``(count * capacity,)`` int32, neighbour ids of particle ``i`` in ``nbr[i*capacity : i*capacity + n_i]``.
        n: ``(count,)`` int32, neighbour counts.
        overflow: ``(1,)`` int32, the largest neighbour count seen that did not fit (0 when none).
    """

    def __init__(self, count: int, capacity: int, device, grid_dim: int = 128):
        self.capacity = int(capacity)
        self.grid = wp.HashGrid(grid_dim, grid_dim, grid_dim, device=device)
        self.grid.reserve(count, with_groups=True)
        self.nbr = wp.zeros(max(count, 1) * self.capacity, dtype=wp.int32, device=device)
        self.n = wp.zeros(max(count, 1), dtype=wp.int32, device=device)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=device)
        self.device = device

    def build(self, x: wp.array, active: wp.array, world: wp.array, radius: float, launch=wp.launch):
        self.grid.build(x, radius, groups=world)
        launch(
            build_neighbor_list,
            dim=x.shape[0],
            inputs=[self.grid.id, x, active, world, radius, self.capacity],
            outputs=[self.nbr, self.n, self.overflow],
            device=self.device,
        )

    @property
    def nbytes(self) -> int:
        return self.nbr.capacity + self.n.capacity
