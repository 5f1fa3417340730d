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

__all__ = ["Effect", "Pipeline", "free_unused_model_buffers", "owned_arrays"]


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


def _arrays(obj, seen_objs, depth: int = 3):
    """The Warp arrays an object holds: its attributes and, ``depth`` levels deep, those of the helper objects it
    holds (a PCG, a neighbour list and its cell grid, Warp structs); effects and objects in ``seen_objs`` (ids)
    are not entered."""
    for v in vars(obj).values():
        if isinstance(v, wp.array):
            yield v
        elif (depth > 0 and hasattr(v, "__dict__") and not isinstance(v, (Effect, type)) and id(v) not in seen_objs):
            seen_objs.add(id(v))
            yield from _arrays(v, seen_objs, depth - 1)


def model_array_ptrs(model) -> set[int]:
    """Device pointers of the Newton model's arrays, its custom-attribute namespaces' included (not the solver's
    memory, however the solver refers to them)."""
    ptrs = set()
    for v in vars(model).values():
        objs = [v] if isinstance(v, wp.array) else ([a for a in vars(v).values()] if hasattr(v, "__dict__") else [])
        for a in objs:
            if isinstance(a, wp.array) and a.ptr is not None:
                ptrs.add(a.ptr)
    return ptrs


def free_unused_model_buffers(model, *, keep_particle_grid: bool = False,
                              keep_particle_bvh: bool = False) -> tuple[str, ...]:
    """Release the particle search structures that :meth:`newton.ModelBuilder.finalize` builds for Newton's own
    solvers and sensors, which neither solver of this package reads; returns the names of the released members.

    * ``model.bvh_particles`` (and ``bvh_particles_group_roots``): a BVH over the particles, read only by Newton's
      camera sensor; about 105 B per particle (bounds, groups and nodes; measured with Warp's memory tracker,
      ``benchmarks/memory_profile.py``).
    * ``model.particle_grid``: a 128^3 ``wp.HashGrid`` (16 MB whatever the scene, more once reserved), used by
      Newton's particle-particle contacts (``SolverSemiImplicit``, ``SolverXPBD``); setting it to None is Newton's
      documented way to switch those contacts off.

    Call it after ``finalize`` and before the states and solvers are made, on a model whose particles no Newton
    particle solver or camera sensor uses (pass ``keep_*`` for what you still need).
    :class:`~newton_nonlocal.usd.runner.SceneRunner` calls it (its rigid solver runs on a model without particles).
    """
    released = []
    if not keep_particle_bvh and getattr(model, "bvh_particles", None) is not None:
        model.bvh_particles = None
        model.bvh_particles_group_roots = None
        released += ["bvh_particles", "bvh_particles_group_roots"]
    if not keep_particle_grid and getattr(model, "particle_grid", None) is not None:
        model.particle_grid = None
        released.append("particle_grid")
    return tuple(released)


def _owned(solver, pipeline, model, refs=()):
    """``(holder, array)`` for every array a solver and its effects own, each once (``holder``: the solver or an
    effect; arrays of the model and ``refs`` are skipped)."""
    seen = model_array_ptrs(model) | {a.ptr for a in refs if isinstance(a, wp.array) and a.ptr is not None}
    objs: set[int] = {id(solver), id(solver.model), id(pipeline), id(getattr(solver, "config", None))}
    for holder in [solver, *pipeline.effects]:
        for a in _arrays(holder, objs):
            key = a.ptr if a.ptr is not None else id(a)
            if key in seen:
                continue
            seen.add(key)
            yield holder, a


def owned_arrays(solver, pipeline, model, refs=()) -> list:
    """The device arrays a solver and its effects own (not the model's, not ``refs``), each once."""
    return [a for _, a in _owned(solver, pipeline, model, refs)]


def solver_memory(solver, pipeline, model, n: int, refs=()) -> dict:
    """Device bytes a solver and its effects own, each array counted once (an array an effect shares with the
    solver, a model array the solver refers to, or one of ``refs`` (arrays of a state it holds a reference to), is
    not counted twice or at all)."""
    own = 0
    per_effect = {e.name: 0 for e in pipeline.effects}
    for holder, a in _owned(solver, pipeline, model, refs):
        if holder is solver:
            own += a.capacity
        else:
            per_effect[holder.name] += a.capacity
    total = own + sum(per_effect.values())
    return {"solver": own, "effects": per_effect, "total": total, "per_particle": total / max(n, 1)}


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
