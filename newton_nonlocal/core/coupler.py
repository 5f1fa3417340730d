# SPDX-License-Identifier: Apache-2.0
"""The hooks of Newton's experimental couplers (``newton.solvers.experimental.coupled``) shared by both solvers.

Inside :class:`~newton.solvers.experimental.coupled.SolverCoupledProxy` a particle solver of this package is the
*destination* of body proxies (the bodies a rigid solver owns) and of particle proxies (the particles of a Newton
cloth solver). The coupler's generic hooks assume a destination that integrates its proxies: it rewinds the
lagged feedback and gravity out of the proxies' force inputs, lets the destination move them, and reads the
feedback back as their momentum change. Neither solver here integrates bodies or foreign particles: it sees them as
moving boundaries at the pose and twist the coupler synced from the source, and it sums their reaction itself
(the ``body_reaction`` and ``particle_solids`` effects). So

* the body rewind takes the lagged feedback and gravity out of each proxy's *twist* (the coupler syncs the
  source's end-of-step twist, which already holds them), so the particles see the body move as in the lagged loop
  (:func:`newton_nonlocal.scenes.lagged_rigid_step`): at its start-of-step pose, with the twist of the other forces
  only; the particle rewind is the coupler's own (it already works on velocities);
* the harvest hooks *set* each proxy's feedback to the reaction the last step measured (a mean force [N] and a
  torque about the centre of mass [N m], world frame), the same numbers :meth:`collect_body_wrenches` and
  :meth:`collect_particle_forces` add for the lagged loop;
* with proxy ``iterations > 1`` the coupler restarts a step from its input state; a solver's own history (plastic
  reference positions, broken bonds, wave and mixing fields, warm starts...) is then saved at the start of the
  first pass and put back before each restart (one copy of every array the solver owns: opt-in by the coupler,
  nothing is saved otherwise).

See docs/peridynamics.md, "Newton's couplers".
"""

from __future__ import annotations

from typing import Any

import warp as wp
from newton.solvers.experimental.coupled import CouplingInterface

from .effects import owned_arrays

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

__all__ = ["CouplerHooks", "entry_hint"]


def entry_hint(model) -> str:
    """A hint for error messages when ``model`` is the view a Newton coupler gives one of its entries."""
    from newton.solvers.experimental.coupled import ModelView

    if isinstance(model, ModelView):
        return (" (this model is the view of a SolverCoupled entry: list the solver's particles in "
                "SolverCoupled.Entry(particles=...), e.g. newton_nonlocal.couple_with_rigid)")
    return ""


@wp.kernel
def _rewind_proxy_twist(local_to_global: wp.array[int], coupling_forces: wp.array[wp.spatial_vector],
                        gravity: wp.array[wp.vec3], body_q: wp.array[wp.transform], inv_mass: wp.array[float],
                        inv_inertia: wp.array[wp.mat33], dt: float, body_qd: wp.array[wp.spatial_vector]):
    b = wp.tid()
    g = local_to_global[b]
    if g < 0 or inv_mass[b] == 0.0:
        return
    f = coupling_forces[g]
    qd = body_qd[b]
    r = wp.transform_get_rotation(body_q[b])
    v = wp.spatial_top(qd) - dt * (inv_mass[b] * wp.spatial_top(f) + gravity[b])
    w = wp.spatial_bottom(qd) - dt * wp.quat_rotate(r, inv_inertia[b] * wp.quat_rotate_inv(r, wp.spatial_bottom(f)))
    body_qd[b] = wp.spatial_vector(v, w)


@wp.kernel
def _set_proxy_feedback(source: wp.array[Any], has_source: int, timer: wp.array[float],
                        local_to_global: wp.array[int], out: wp.array[Any]):
    """``out[global] = source[local] / dt`` (the step's mean force or wrench); 0 without a source (``source`` is then
    any array of the right type and is not read)."""
    i = wp.tid()
    g = local_to_global[i]
    if g >= 0:
        if has_source != 0:
            out[g] = source[i] / timer[2]
        else:
            out[g] = out.dtype(0.0)


for _dtype in (wp.vec3, wp.spatial_vector):  # both overloads up front: the module hash does not depend on use order
    wp.overload(_set_proxy_feedback, {"source": wp.array[_dtype], "out": wp.array[_dtype]})


class CouplerHooks(CouplingInterface):
    """:class:`CouplingInterface` hooks for a particle solver that does not integrate its proxies (module docstring).

    A solver using it provides ``self.model``, ``self.device``, ``self.pipeline`` (effects ``body_reaction`` with an
    ``impulse`` array and, optionally, ``particle_solids`` with a ``reaction`` array, both summed over a step) and
    ``self._timer`` (``timer[2]``: the last step's dt), and calls :meth:`_coupler_begin_step` at the start of
    ``step``.
    """

    _restart_pairs: list | None = None
    _restarting: bool = False

    # ------------------------------------------------------------------ proxies
    def _set_feedback(self, effect: str, field: str, local_to_global, out) -> None:
        """Set the proxies' feedback ``out`` to the array ``field`` of effect ``effect`` (summed over the last step)
        divided by its dt, or to 0 when the effect does not run."""
        n = local_to_global.shape[0]
        if n == 0:
            return
        eff = self.pipeline.get(effect)
        src = getattr(eff, field) if eff is not None else out
        wp.launch(_set_proxy_feedback, dim=n, inputs=[src, int(eff is not None), self._timer, local_to_global],
                  outputs=[out], device=self.device)

    def coupling_rewind_proxy_body(self, body_local_to_proxy_global, state, coupling_forces,
                                   body_gravity_acceleration, dt):
        """Take the lagged feedback ``coupling_forces`` [N, N m] and gravity out of each proxy body's twist in
        ``state.body_qd`` (over ``dt`` [s], with the proxy's mass and inertia in this solver's model)."""
        n = body_local_to_proxy_global.shape[0]
        if n == 0 or dt <= 0.0:
            return
        m = self.model
        wp.launch(_rewind_proxy_twist, dim=n,
                  inputs=[body_local_to_proxy_global, coupling_forces, body_gravity_acceleration, state.body_q,
                          m.body_inv_mass, m.body_inv_inertia, float(dt)], outputs=[state.body_qd], device=self.device)

    def coupling_harvest_proxy_wrenches(self, body_local_to_proxy_global, out_body_f, *, body_qd_before, state,
                                        state_out, contacts, dt):
        """Set each proxy body's feedback to the particles' mean wrench of the last step (0 when none touch it)."""
        del body_qd_before, state, state_out, contacts, dt
        self._set_feedback("body_reaction", "impulse", body_local_to_proxy_global, out_body_f)

    def coupling_harvest_proxy_particle_forces(self, particle_local_to_proxy_global, out_particle_f, *,
                                               particle_qd_before, state, state_out, contacts, dt):
        """Set each proxy particle's feedback to the fluid's mean push of the last step (0 without the
        ``particle_solids`` effect)."""
        del particle_qd_before, state, state_out, contacts, dt
        self._set_feedback("particle_solids", "reaction", particle_local_to_proxy_global, out_particle_f)

    # ------------------------------------------------------------------ restarts
    def coupling_notify_iteration_restarts(self, enabled: bool) -> None:
        """With restarts possible, keep one copy of every array the solver owns (its history) to put back."""
        if not enabled:
            self._restart_pairs = None
            return
        own = owned_arrays(self, self.pipeline, self.model)
        self._restart_pairs = [(a, wp.empty_like(a)) for a in own if a.size > 0]

    def coupling_notify_input_state_update(self, state, flags, *, iteration_restart: bool = False,
                                           dt: float = 0.0) -> None:
        """Before a restarted pass, restore the history saved at the start of the step (public state arrays are
        read fresh every step, so other updates need nothing)."""
        del state, flags
        if iteration_restart and dt > 0.0 and self._restart_pairs:
            for live, saved in self._restart_pairs:
                wp.copy(live, saved)
            self._restarting = True

    def _coupler_begin_step(self) -> None:
        if self._restart_pairs and not self._restarting:
            for live, saved in self._restart_pairs:
                wp.copy(saved, live)
        self._restarting = False
