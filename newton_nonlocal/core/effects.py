# SPDX-License-Identifier: Apache-2.0
"""Effects on demand: a solver's substep is a list of named effects built from what the scene asks for.

An :class:`Effect` is enabled at solver construction only if some material or config value calls for
it. A disabled effect is never constructed, so it allocates nothing and launches nothing. Every kernel
launch goes through :meth:`Pipeline.launch`, which counts launches per effect: tests use the counts to
prove that an absent effect costs nothing, and users read :attr:`Pipeline.active` to see what runs.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import warp as wp

__all__ = ["Effect", "Pipeline"]


class Effect:
    """One physical or numerical effect of a solver's substep.

    Subclasses set :attr:`name`, allocate their buffers in ``__init__`` and implement :meth:`apply`.
    """

    name: str = "effect"

    def __init__(self, solver):
        self.solver = solver

    def apply(self, ctx) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def launch(self, kernel, **kwargs):
        return self.solver.pipeline.launch(self.name, kernel, **kwargs)

    @property
    def nbytes(self) -> int:
        """Device bytes owned by this effect."""
        total = 0
        for v in vars(self).values():
            if isinstance(v, wp.array):
                total += v.capacity
            elif hasattr(v, "nbytes") and not isinstance(v, Effect) and v is not self.solver:
                total += int(v.nbytes)
        return total


class Pipeline:
    """Ordered effects of one substep and per-effect launch counters."""

    def __init__(self):
        self.effects: list[Effect] = []
        self.launch_counts: Counter[str] = Counter()

    def add(self, effect: Effect) -> Effect:
        self.effects.append(effect)
        return effect

    @property
    def active(self) -> tuple[str, ...]:
        """Names of the effects that run, in order."""
        return tuple(e.name for e in self.effects)

    def get(self, name: str) -> Effect | None:
        for e in self.effects:
            if e.name == name:
                return e
        return None

    def launch(self, owner: str, kernel, **kwargs):
        self.launch_counts[owner] += 1
        return wp.launch(kernel, **kwargs)

    def launcher(self, owner: str) -> Callable:
        def _launch(kernel, **kwargs):
            return self.launch(owner, kernel, **kwargs)

        return _launch

    def run(self, ctx) -> None:
        for e in self.effects:
            e.apply(ctx)
