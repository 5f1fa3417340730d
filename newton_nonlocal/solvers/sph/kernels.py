# SPDX-License-Identifier: Apache-2.0
"""Warp kernels of :class:`SolverNonlocalSPH` (thesis ch. 4.3, eq. 79-94).

Notation (per fluid particle ``i``, neighbours ``j`` within the support ``h``):

- ``w_ij = -r W'(r_ij)`` the symmetric pair weight (:func:`~newton_nonlocal.core.kernels.pair_weight`), ``n_ij = (x_j - x_i) / r_ij``;
- ``alpha_b = sum_j w_ij``, ``A_b = sum_j w_ij / r_ij^2``, ``S_b = sum_j w_ij n_ij / r_ij`` over fluid
  neighbours; the solid parts ``alpha_s, A_s, S_s = -n g_s`` come from the prototype wall tables
  (:func:`~newton_nonlocal.core.boundary.prototype_tables`) at each nearby shape's distance;
- ``alpha_hat = max(alpha_0, alpha_b)`` (eq. 85, 88); ``a_i = max(0, A_0 - A_b - A_s)`` is the part of the
  prototype neighbourhood missing to *air* (Dirichlet p = 0, eq. 84); solid-missing pairs are Neumann;
- ``b_i = 1 / (rho_i alpha_hat_i)``.

The unknown is ``s = p dt^2`` [Pa s^2 = kg/m], which makes the operator independent of ``dt``:

    sum_j (b_i + b_j) w_ij / r_ij^2 (s_i - s_j) + a_i b_i s_i = e_i / dim - dt D_i(v*)

with the pair divergence (eq. 92, rewritten for one-sided solid pairs; see solver docs)

    D_i(v) = sum_j (v_j - v_i) . n_ij w_ij / (alpha_hat_j r_ij) + sum_solids min(0, (v_i - v_s) . n) g_s / alpha_hat_i

and ``e_i = max(rho_i / rho0_i - 1, 0)`` the compression to remove (``D`` measures ``div v / dim``).
The sign convention (expansion -> negative pressure) is derived from the minimisation (81); the thesis'
printed eq. (83) has the opposite sign of ``n_ij``.
"""

import warp as wp

from ...core.boundary import ShapeSet, add_wrench, advance_pose, scalar_table_lookup, shape_query, shape_slot, shape_span, sweep_shape, table_lookup  # noqa: F401 (add_wrench: used by the solver)
from ...core.neighbors import min_image, wrap_position
from ...core.kernels import cubic_kernel, cubic_kernel_derivative, pair_weight, speed_max  # noqa: F401 (speed_max: used by the solver)

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)


AIR_DIRICHLET = wp.constant(4.0)
"""Air pairs are ghosts with the mirrored pressure p_air = -p_i and the pair coefficient of a fluid pair
(b_i + b_air = 2 b_i), which puts p = 0 half way to the missing neighbours: 2 b_i (p_i - p_air) = 4 b_i p_i.
With the thesis' massless p = 0 air (coefficient 1) the free surface sat one and a half spacings above the
top particles (measured on a hydrostatic column: top pressure 3.9x hydrostatic); with 4 it is within 1 %."""


@wp.struct
class Prototype:
    """Full-neighbourhood prototype sums (eq. 85) and the kernel set-up."""

    h: float  # support radius [m]
    dx: float  # particle spacing [m]
    dim: int
    alpha0: float
    A0: float
    w0: float
    table: wp.array[wp.vec4]  # wall table (alpha_s, A_s, g_s, m_s) over d in [0, h]
    eps: float  # finite-difference step for shape normals [m]
    period: wp.vec3  # periodic lengths per axis [m] (0: open; Config.periodic)
    lo: wp.vec3  # lower corner of the periodic axes [m]
    periodic: int  # 1: some axis is periodic
    free_surface: int  # 0: no air anywhere (Config.free_surface = False)
    visc_scale: float  # lattice calibration of the viscous pair force (core.boundary.viscosity_scale)
    visc_table: wp.array[float]  # no-slip wall table of the viscosity over d in [0, h] (core.boundary.wall_viscosity_table)
    rho_ref: float  # gravity potential in the pressure (Config.gravity_potential): reference density [kg/m^3]; 0: off
    gmask: wp.vec3  # 1 on the axes whose gravity enters the potential (0 on periodic axes)
    xref: wp.vec3  # origin of the potential [m] (the fluid's initial centroid)


@wp.func
def potential_gravity(g: wp.vec3, proto: Prototype) -> wp.vec3:
    """The part of gravity ``g`` [m/s^2] the potential carries: its components on the potential's axes."""
    return wp.cw_mul(g, proto.gmask)


@wp.func
def gravity_potential(x: wp.vec3, g: wp.vec3, proto: Prototype) -> float:
    """``-rho_ref (g . (x - xref))`` [Pa] over the potential's axes: the hydrostatic pressure the modified pressure
    ``p' = p + phi`` carries (``Config.gravity_potential``; 0 when off)."""
    return -proto.rho_ref * wp.dot(potential_gravity(g, proto), x - proto.xref)


@wp.func
def pair_d(d: wp.vec3, periodic: int, period: wp.vec3) -> wp.vec3:
    """The pair separation ``d`` [m] at its nearest periodic image (unchanged in an open domain); called as
    ``pair_d(d, proto.periodic, proto.period)`` (scalars, not the struct: passing the struct to every pair cost 6 %
    of a CPU substep, measured)."""
    if periodic == 0:
        return d
    return min_image(d, period)


@wp.func
def periodic_wrap(x: wp.vec3, proto: Prototype) -> wp.vec3:
    """The position ``x`` [m] moved by whole periods into ``[lo, lo + period)`` along the periodic axes."""
    if proto.periodic == 0:
        return x
    return wrap_position(x, proto.lo, proto.period)


@wp.struct
class SolidSamples:
    """The model's other particles (peridynamic bodies, Newton cloth) seen by the fluid as moving solid samples
    (effect ``particle_solids``): per fluid particle the list of solid samples within the support
    (``nbr[start[i] : start[i] + n[i]]``), each weighted by its sampling volume over the fluid's, ``psi_j =
    (2 r_j / dx)^dim``. ``count = 0``: none (one-element placeholders)."""

    count: int
    nbr: wp.array[wp.int32]
    start: wp.array[wp.int32]
    n: wp.array[wp.int32]
    psi: wp.array[float]
    radius: wp.array[float]


@wp.kernel
def init_frame(dt: float, timer: wp.array[float], counters: wp.array[wp.int32]):
    """timer = [remaining, dt_substep, frame dt, advective CFL step]; counters = [substeps taken]."""
    timer[0] = dt
    timer[1] = 0.0
    timer[2] = dt
    timer[3] = dt
    counters[0] = 0


@wp.kernel
def choose_substep(
    vmax: wp.array[float],
    cfl: float,
    dx: float,
    g_mag: float,
    nu_max: float,
    st_max: float,
    capillary_cfl: float,
    mix_rate: float,
    max_substeps: int,
    timer: wp.array[float],
    counters: wp.array[wp.int32],
    stats: wp.array[float],
):
    """CFL-limited substep that divides the remaining frame time evenly; capped at ``max_substeps``.

    Also limited by viscosity (0.1 dx^2 / nu), when surface tension runs (``st_max`` = max sigma / rho
    [m^3/s^2] > 0) by capillary waves: capillary_cfl sqrt(dx^3 / (2 pi sigma / rho)) (Brackbill et al. 1992), and
    when fluids mix by the explicit diffusion: dt <= 0.5 / mix_rate (``mix_rate`` [1/s], see :func:`mix_diffuse`)."""
    u = vmax[0] + wp.sqrt(g_mag * dx)
    dt_lim = cfl * dx / wp.max(u, 1.0e-9)
    timer[3] = dt_lim  # the advective step: the density feedback's relaxation time (compute_rhs)
    if nu_max > 0.0:
        dt_lim = wp.min(dt_lim, 0.1 * dx * dx / nu_max)
    if mix_rate > 0.0:
        dt_lim = wp.min(dt_lim, 0.5 / mix_rate)
    if st_max > 0.0:
        dt_lim = wp.min(dt_lim, capillary_cfl * wp.sqrt(dx * dx * dx / (2.0 * wp.pi * st_max)))
    rem = timer[0]
    left = wp.max(max_substeps - counters[0], 1)
    n = wp.min(wp.max(int(wp.ceil(rem / dt_lim - 1.0e-4)), 1), left)
    dt = rem / float(n)
    timer[1] = dt
    # stats[2]: largest CFL number used (|v|max dt / dx) this frame
    wp.atomic_max(stats, 2, vmax[0] * dt / dx)
    vmax[0] = 0.0


@wp.kernel
def finish_substep(max_substeps: int, timer: wp.array[float], counters: wp.array[wp.int32], stats: wp.array[float]):
    rem = timer[0] - timer[1]
    if rem < 1.0e-7 * timer[2]:
        rem = 0.0
    timer[0] = rem
    c = counters[0] + 1
    counters[0] = c
    stats[0] = float(c)


@wp.kernel
def bodies_at_substep_end(body_q0: wp.array[wp.transform], body_qd: wp.array[wp.spatial_vector],
                          body_mass: wp.array[float], body_com: wp.array[wp.vec3], timer: wp.array[float],
                          out: wp.array[wp.transform]):
    """Pose of each dynamic body at the end of this substep, moving from its start-of-frame pose at its twist
    (``Config.body_motion = "advance"``; static and kinematic bodies keep their pose)."""
    b = wp.tid()
    if body_mass[b] <= 0.0:
        out[b] = body_q0[b]
        return
    out[b] = advance_pose(body_q0[b], body_qd[b], body_com[b], timer[2] - timer[0] + timer[1])


@wp.kernel
def external_forces(
    v: wp.array[wp.vec3],
    f: wp.array[wp.vec3],
    inv_mass: wp.array[float],
    world: wp.array[wp.int32],
    gravity: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    material: wp.array[wp.int32],
    mat_density: wp.array[float],
    proto: Prototype,
    timer: wp.array[float],
    v_star: wp.array[wp.vec3],
):
    """v* = v + dt (g_world + f / m), less the part of gravity the pressure potential carries
    (``rho_ref / rho_i`` of it on the potential's axes, ``Config.gravity_potential``)."""
    i = wp.tid()
    if active[i] == 0:
        v_star[i] = v[i]
        return
    dt = timer[1]
    g = gravity[world[i]]
    if proto.rho_ref > 0.0:
        g = g - (proto.rho_ref / mat_density[material[i]]) * potential_gravity(g, proto)
    v_star[i] = v[i] + dt * (g + f[i] * inv_mass[i])


@wp.kernel
def viscosity_forces(
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    material: wp.array[wp.int32],
    mat_viscosity: wp.array[float],
    mass: wp.array[float],
    proto: Prototype,
    timer: wp.array[float],
    v_star: wp.array[wp.vec3],
):
    """Explicit Laplacian viscosity as antisymmetric pair forces (Morris, Fox & Zhu 1997), see :func:`pair_morris_force`.

    ``F_ij = -2 C V^2 mu_ij w_ij / (r^2 + 0.01 h^2) v_ij`` with ``V = dx^dim``, the arithmetic-mean viscosity and the
    prototype calibration ``C = proto.visc_scale``; ``F_ji = -F_ij``, so linear momentum is conserved to round-off.
    """
    i = wp.tid()
    if active[i] == 0:
        return
    mu_i = mat_viscosity[material[i]]
    xi = x[i]
    vi = v[i]
    V = wp.pow(proto.dx, float(proto.dim))
    acc = wp.vec3(0.0)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        mu = 0.5 * (mu_i + mat_viscosity[material[j]])
        if mu <= 0.0:
            continue
        acc += pair_morris_force(pair_d(xi - x[j], proto.periodic, proto.period), vi - v[j], mu, V, proto)
    v_star[i] = v_star[i] + timer[1] * acc / mass[i]


@wp.kernel
def wall_viscosity(
    x: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    material: wp.array[wp.int32],
    mat_viscosity: wp.array[float],
    mass: wp.array[float],
    shapes: ShapeSet,
    proto: Prototype,
    a_air: wp.array[float],
    timer: wp.array[float],
    has_impulse: int,
    impulse: wp.array[wp.spatial_vector],
    sub_impulse: wp.array[wp.spatial_vector],
    v_star: wp.array[wp.vec3],
):
    """No-slip walls for the viscosity (``Config.no_slip``): every solid within the support pulls the particle's
    velocity toward its own, ``dv/dt = -2 nu T(d) (v - v_s)`` with the ghost table ``T``
    (:func:`~newton_nonlocal.core.boundary.wall_viscosity_table`, Morris et al. 1997), integrated implicitly
    (``v' = (v + dt sum_k 2 nu T_k v_k) / (1 + dt sum_k 2 nu T_k)``, stable at any substep). The opposite impulse is
    added to the body of each dynamic shape (``has_impulse``: the body-reaction effect runs), at the particle's
    position. At the free surface the wall slips: the pull fades with :func:`surface_weight` of the air coefficient
    ``a_air`` (the last one the pressure solve computed), so a contact line moves (no-slip there is the contact-line
    singularity; with it the contact line of a pool at rest jittered and radiated capillary waves, measured)."""
    i = wp.tid()
    if active[i] == 0:
        return
    m = mass[i]
    V = wp.pow(proto.dx, float(proto.dim))
    nu = mat_viscosity[material[i]] * V / m * (1.0 - surface_weight(a_air[i], proto.A0))
    if nu <= 0.0:
        return
    xi = x[i]
    wi = world[i]
    dt = timer[1]
    k_sum = float(0.0)
    kv = wp.vec3(0.0)
    for kk in range(shape_span(shapes, wi)):
        k = shape_slot(shapes, wi, kk)
        hit, d, n, vs = shape_query(shapes, k, xi, wi, proto.h, proto.eps)
        if hit != 0:
            c = 2.0 * nu * scalar_table_lookup(proto.visc_table, d, proto.h)
            k_sum += c
            kv += c * vs
    if k_sum <= 0.0:
        return
    v1 = (v_star[i] + dt * kv) / (1.0 + dt * k_sum)
    v_star[i] = v1
    if has_impulse == 0:
        return
    for kk in range(shape_span(shapes, wi)):
        k = shape_slot(shapes, wi, kk)
        b = shapes.body[k]
        if b < 0:
            continue
        hit, d, n, vs = shape_query(shapes, k, xi, wi, proto.h, proto.eps)
        if hit != 0:
            f = (m * dt * 2.0 * nu * scalar_table_lookup(proto.visc_table, d, proto.h)) * (v1 - vs)
            com = wp.transform_point(shapes.body_q[b], shapes.body_com[b])
            J = wp.spatial_vector(f, wp.cross(xi - com, f))
            wp.atomic_add(impulse, b, J)
            wp.atomic_add(sub_impulse, b, J)


@wp.func
def pair_morris_force(xij: wp.vec3, vij: wp.vec3, mu: float, V: float, proto: Prototype) -> wp.vec3:
    """Viscous force [N] on i from j, the pair form of Morris, Fox & Zhu (1997), ``-2 C V^2 mu w / (r^2 + 0.01 h^2)
    v_ij`` (``w = -r W'``). Its second-order part on a cubic lattice is ``C V sum w y_a^2 / (r^2 + eta^2)`` times
    the Laplacian, whatever the flow's direction (the lattice's second moment is isotropic), and ``C``
    (``proto.visc_scale``, :func:`~newton_nonlocal.core.boundary.viscosity_scale`) makes it exactly the
    Laplacian there. (The projected form of :func:`pair_viscous_force` needs an isotropic fourth moment, which a
    lattice at h = 2.2 dx does not have: measured on the 2D lattice, 1.20 x the viscous decay of the Taylor-Green
    vortex and 0.72 x the viscous force of a shear flow u(z).)"""
    r2 = wp.length_sq(xij)
    if r2 < 1.0e-24:
        return wp.vec3(0.0)
    w = pair_weight(wp.sqrt(r2), proto.h, proto.dim)
    return (-2.0 * proto.visc_scale * V * V * mu * w / (r2 + 0.01 * proto.h * proto.h)) * vij


@wp.func
def pair_viscous_force(xij: wp.vec3, vij: wp.vec3, mu: float, V: float, proto: Prototype) -> wp.vec3:
    """Viscous force [N] on i from j in the projected pair form of Monaghan (1997), ``2 (dim + 2) V^2 mu (v_ij . x_ij)
    / (r^2 + 0.01 h^2) grad W_ij``, along the pair (so it conserves angular momentum and leaves a rigid rotation
    alone; zero for coincident particles). Used by the surface layer's numerical damping
    (:func:`surface_viscosity`), whose strength was measured with it; the physical viscosity uses
    :func:`pair_morris_force`."""
    r = wp.length(xij)
    if r < 1.0e-12:
        return wp.vec3(0.0)
    gw = cubic_kernel_derivative(r, proto.h, proto.dim) * xij / r
    return (2.0 * float(proto.dim + 2) * V * V * mu * wp.dot(vij, xij) / (r * r + 0.01 * proto.h * proto.h)) * gw


@wp.func
def _wall_sums(shapes: ShapeSet, x: wp.vec3, world: int, proto: Prototype):
    """Solid part (alpha_s, A_s) of the prototype neighbourhood, over all shapes within the support.

    For the density, overlapping solids (a particle in a corner) combine as a union of independent
    fractions, 1 - prod(1 - f_k). ``A_s`` is summed instead: it only decides how much of the missing
    neighbourhood is air (``a_i = max(0, A_0 - A_b - A_s)``), and a sum never mistakes a corner for a free
    surface (a product did: the spurious Dirichlet row at the corner drained the wall pressure).
    """
    keep_a = float(1.0)
    A_s = float(0.0)
    for kk in range(shape_span(shapes, world)):
        k = shape_slot(shapes, world, kk)
        hit, d, n, vs = shape_query(shapes, k, x, world, proto.h, proto.eps)
        if hit != 0:
            t = table_lookup(proto.table, d, proto.h)
            keep_a *= 1.0 - wp.min(t[0] / proto.alpha0, 1.0)
            A_s += t[1]
    return (1.0 - keep_a) * proto.alpha0, A_s


@wp.func
def air_table(table: wp.array[wp.vec4], a: float) -> wp.vec4:
    """Wall-table row of the planar half-space whose missing ``A`` equals ``a`` (column 1 decreases with d)."""
    n = table.shape[0]
    lo = int(0)
    for k in range(n - 1):
        if table[k + 1][1] >= a:
            lo = k + 1
    if lo >= n - 1:
        return table[n - 1]
    a0 = table[lo][1]
    a1 = table[lo + 1][1]
    f = float(0.0)
    if a0 > a1:
        f = wp.clamp((a0 - a) / (a0 - a1), 0.0, 1.0)
    return table[lo] * (1.0 - f) + table[lo + 1] * f


@wp.kernel
def compute_weights(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    material: wp.array[wp.int32],
    mat_density: wp.array[float],
    shapes: ShapeSet,
    proto: Prototype,
    solids: SolidSamples,
    gravity: wp.array[wp.vec3],
    # outputs
    alpha_hat: wp.array[float],
    a_air: wp.array[float],
    b_inv: wp.array[float],
    density: wp.array[float],
    phi: wp.array[float],
    air_phi: wp.array[float],
    stats: wp.array[float],
):
    """alpha_hat, air-Dirichlet coefficient a_i, b_i = 1/(rho alpha_hat) and the density estimate. Solid samples
    fill the neighbourhood like fluid (weighted by psi): they are neither air nor free space."""
    i = wp.tid()
    if active[i] == 0:
        alpha_hat[i] = proto.alpha0
        a_air[i] = 0.0
        b_inv[i] = 0.0
        density[i] = 0.0
        return
    xi = x[i]
    alpha_b = float(0.0)
    A_b = float(0.0)
    S_b = wp.vec3(0.0)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        d = pair_d(x[j] - xi, proto.periodic, proto.period)
        r = wp.length(d)
        w = pair_weight(r, proto.h, proto.dim)
        alpha_b += w
        A_b += w / (r * r)
        S_b += w / (r * r) * d
    if solids.count > 0:
        for k in range(solids.n[i]):
            j = solids.nbr[solids.start[i] + k]
            d = pair_d(x[j] - xi, proto.periodic, proto.period)
            r = wp.max(wp.length(d), 1.0e-3 * proto.dx)
            w = solids.psi[j] * pair_weight(r, proto.h, proto.dim)
            alpha_b += w
            A_b += w / (r * r)
            S_b += w / (r * r) * d
    alpha_s, A_s = _wall_sums(shapes, xi, world[i], proto)
    ah = wp.max(proto.alpha0, alpha_b)
    alpha_hat[i] = ah
    a = float(proto.free_surface) * wp.max(proto.A0 - A_b - A_s, 0.0)
    a_air[i] = a
    if proto.rho_ref > 0.0:
        # the gravity potential at the particle and at the free surface its air pairs see. The air pairs are the
        # missing neighbours (zeroth moment a_i, first moment miss = -(S_b + S_s)), each a ghost with p = 0 half way
        # to it (AIR_DIRICHLET); the potential is linear, so their weighted mean is the potential at
        # x_i + miss / (2 a_i), the mean midpoint (on a lattice surface half a spacing above the top layer)
        g = gravity[wp.max(world[i], 0)]
        phi[i] = gravity_potential(xi, g, proto)
        xs = xi
        if a > 1.0e-6 * proto.A0:
            c = 0.5 * (-(S_b + wall_gradient_sum(shapes, proto, xi, world[i]))) / a
            cl = wp.length(c)
            if cl > 0.5 * proto.h:  # a deficit too small to tell where it lies
                c = c * (0.5 * proto.h / cl)
            xs = xi + c
        air_phi[i] = gravity_potential(xs, g, proto)
    rho0 = mat_density[material[i]]
    b_inv[i] = 1.0 / (rho0 * ah)
    ratio = (proto.w0 + alpha_b + alpha_s) / (proto.w0 + proto.alpha0)
    density[i] = rho0 * ratio
    err = wp.max(ratio - 1.0, 0.0)
    wp.atomic_add(stats, 4, err)
    wp.atomic_max(stats, 5, err)


@wp.func
def solid_gradient_sum(shapes: ShapeSet, proto: Prototype, xi: wp.vec3, wi: int, S_b: wp.vec3, A_b: float,
                       a_i: float) -> wp.vec3:
    """Missing gradient sum T of the solid pairs of a particle at ``xi`` (fluid sums ``S_b``, ``A_b``).

    Solid pairs are ghosts that mirror the fluid velocity about the solid's normal velocity, so the normal
    flux of a solid pair is 2 (v_i - v_s) . n (with the factor 2 a hydrostatic column is consistent with
    the compact Laplacian). T is exact where no air is missing (T = S_b, from sum_all w n / r = 0, eq. 91);
    where air is missing too, the wall tables blend in. Shared by the divergence and the body reaction.
    """
    C = wp.vec3(0.0)
    for kk in range(shape_span(shapes, wi)):
        k = shape_slot(shapes, wi, kk)
        hit, dist, n, vs = shape_query(shapes, k, xi, wi, proto.h, proto.eps)
        if hit != 0:
            C += table_lookup(proto.table, dist, proto.h)[2] * n
    phi = wp.clamp(a_i / wp.max(proto.A0 - A_b, 0.1 * proto.A0), 0.0, 1.0)
    return (1.0 - phi) * S_b + phi * C


@wp.func
def solid_pair_weight(shapes: ShapeSet, proto: Prototype, xi: wp.vec3, wi: int, T: wp.vec3, n: wp.vec3,
                      dist: float) -> float:
    """Share e_k of the solid pairs' gradient sum ``T`` that belongs to the solid with normal ``n`` at ``dist``:
    T is split over the nearby solids by their normals, so corners are neither counted twice nor missed."""
    ck = table_lookup(proto.table, dist, proto.h)[2]
    share = float(0.0)
    for ll in range(shape_span(shapes, wi)):
        l = shape_slot(shapes, wi, ll)
        hl, dl, nl, vl = shape_query(shapes, l, xi, wi, proto.h, proto.eps)
        if hl != 0:
            share += table_lookup(proto.table, dl, proto.h)[2] * wp.abs(wp.dot(nl, n))
    return wp.max(wp.dot(T, n), 0.0) * ck / wp.max(share, 1.0e-20)


@wp.kernel
def compute_rhs(
    x: wp.array[wp.vec3],
    v_star: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    material: wp.array[wp.int32],
    mat_density: wp.array[float],
    shapes: ShapeSet,
    proto: Prototype,
    alpha_hat: wp.array[float],
    a_air: wp.array[float],
    b_inv: wp.array[float],
    density: wp.array[float],
    pressure: wp.array[float],
    density_feedback: float,
    feedback_cfl: int,
    warm_start: float,
    air_pressure: wp.array[float],
    has_air_pressure: int,
    phi: wp.array[float],
    air_phi: wp.array[float],
    solids: SolidSamples,
    timer: wp.array[float],
    # outputs
    rhs: wp.array[float],
    diag_inv: wp.array[float],
    s: wp.array[float],
):
    """Right-hand side (eq. 92 + density feedback), Jacobi diagonal, and the warm start s = p dt^2.

    With ``has_air_pressure``, the air ghosts carry the pressure ``air_pressure`` [Pa] at the surface instead of 0
    (mirrored ghost ``p_air = 2 P - p_i``, see ``AIR_DIRICHLET``): the Laplace jump of surface tension."""
    i = wp.tid()
    if active[i] == 0:
        rhs[i] = 0.0
        diag_inv[i] = 1.0
        s[i] = 0.0
        return
    dt = timer[1]
    xi = x[i]
    vi = v_star[i]
    bi = b_inv[i]
    div = float(0.0)
    diag = AIR_DIRICHLET * a_air[i] * bi
    S_b = wp.vec3(0.0)
    A_b = float(0.0)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        d = pair_d(x[j] - xi, proto.periodic, proto.period)
        r = wp.length(d)
        w = pair_weight(r, proto.h, proto.dim)
        div += wp.dot(v_star[j] - vi, d) * w / (alpha_hat[j] * r * r)
        diag += (bi + b_inv[j]) * w / (r * r)
        S_b += w / (r * r) * d
        A_b += w / (r * r)
    ah = alpha_hat[i]
    if solids.count > 0:
        # solid samples are ghosts like the walls' (flux 2 (v_s - v_i) . d w / r^2, no pressure unknown)
        for k in range(solids.n[i]):
            j = solids.nbr[solids.start[i] + k]
            d = pair_d(x[j] - xi, proto.periodic, proto.period)
            r = wp.max(wp.length(d), 1.0e-3 * proto.dx)
            w = solids.psi[j] * pair_weight(r, proto.h, proto.dim)
            div += 2.0 * wp.dot(v_star[j] - vi, d) * w / (ah * r * r)
            S_b += w / (r * r) * d
            A_b += w / (r * r)
    wi = world[i]
    if shapes.count > 0:
        T = solid_gradient_sum(shapes, proto, xi, wi, S_b, A_b, a_air[i])
        for kk in range(shape_span(shapes, wi)):
            k = shape_slot(shapes, wi, kk)
            hit, dist, n, vs = shape_query(shapes, k, xi, wi, proto.h, proto.eps)
            if hit != 0:
                e_k = solid_pair_weight(shapes, proto, xi, wi, T, n, dist)
                div += 2.0 * e_k * wp.dot(vi - vs, n) / ah
    diag += 1.0e-6 * proto.A0 * bi  # regularises fluid pockets without any free surface
    rho0 = mat_density[material[i]]
    e = wp.max(density[i] / rho0 - 1.0, 0.0)
    # Config.feedback_time = "cfl": the feedback relaxes the compression over the advective CFL step, not over a
    # substep that viscosity, mixing or capillary waves made shorter (removing it within one short substep is a
    # velocity e dx / dt that grows as the substep shrinks: the feedback pump, docs/sph.md)
    fb = density_feedback
    if feedback_cfl != 0:
        fb = density_feedback * wp.min(dt / wp.max(timer[3], 1.0e-30), 1.0)
    rhs[i] = fb * e / float(proto.dim) - dt * div
    P = float(0.0)  # the air's (modified) pressure at the surface
    p_i = pressure[i]
    if has_air_pressure != 0:
        P = air_pressure[i]
    if proto.rho_ref > 0.0:
        P += air_phi[i]
        p_i += phi[i]
    rhs[i] += AIR_DIRICHLET * a_air[i] * bi * P * dt * dt
    diag_inv[i] = 1.0 / diag
    s[i] = warm_start * p_i * dt * dt


@wp.kernel
def pressure_matvec(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    proto: Prototype,
    a_air: wp.array[float],
    b_inv: wp.array[float],
    s: wp.array[float],
    y: wp.array[float],
    z: wp.array[float],
    alpha: float,
    beta: float,
):
    """z = alpha L s + beta y with the nonlocal Laplacian of eq. (84) (matrix-free, symmetric)."""
    i = wp.tid()
    if active[i] == 0:
        z[i] = alpha * s[i] + beta * y[i]
        return
    xi = x[i]
    bi = b_inv[i]
    si = s[i]
    acc = (AIR_DIRICHLET * a_air[i] + 1.0e-6 * proto.A0) * bi * si
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        r = wp.length(pair_d(x[j] - xi, proto.periodic, proto.period))
        w = pair_weight(r, proto.h, proto.dim)
        acc += (bi + b_inv[j]) * w / (r * r) * (si - s[j])
    z[i] = alpha * acc + beta * y[i]


@wp.func
def wall_gradient_sum(shapes: ShapeSet, proto: Prototype, xi: wp.vec3, wi: int) -> wp.vec3:
    """Gradient sum ``S_s`` of the neighbourhood the solids within the support take away (points into the solids;
    overlapping solids combine as a union of independent fractions). On a full lattice ``S_b + S_s = 0`` beside a
    wall. Shared by the velocity update and the redistribution."""
    S_s = wp.vec3(0.0)
    keep = float(1.0)
    for kk in range(shape_span(shapes, wi)):
        k = shape_slot(shapes, wi, kk)
        hit, dist, n, vs = shape_query(shapes, k, xi, wi, proto.h, proto.eps)
        if hit != 0:
            t = table_lookup(proto.table, dist, proto.h)
            S_s -= keep * t[2] * n
            keep *= 1.0 - wp.min(t[0] / proto.alpha0, 1.0)
    return S_s


MOMENT_FLOOR = wp.constant(0.05)
"""Smallest eigenvalue, in units of the prototype's, of the pressure moment of a particle without air."""


@wp.func
def solids_on_both_sides(shapes: ShapeSet, proto: Prototype, xi: wp.vec3, wi: int, q: wp.vec3) -> bool:
    """Whether solids within the support face the particle at ``xi`` from both sides along the unit ``q``."""
    plus = int(0)
    minus = int(0)
    for kk in range(shape_span(shapes, wi)):
        k = shape_slot(shapes, wi, kk)
        hit, dist, n, vs = shape_query(shapes, k, xi, wi, proto.h, proto.eps)
        if hit != 0:
            c = wp.dot(n, q)
            if c > 0.5:
                minus = 1  # n points from the solid to the particle: this solid lies on the -q side
            if c < -0.5:
                plus = 1
    return plus != 0 and minus != 0


@wp.func
def pressure_moment(shapes: ShapeSet, proto: Prototype, xi: wp.vec3, wi: int, S_b: wp.vec3, M_b: wp.mat33,
                    a: float, plane_axis: int):
    """Moment matrix ``M`` of the pairs that carry pressure and the gradient sum ``S_a`` of the virtual air pairs.

    ``M = M_b + M_air`` (fluid pairs summed, ``M_b = sum_j w_ij d d^T / r^2``; air pairs completed as a planar
    air half-space whose normal is the direction of the missing gradient sum and whose distance reproduces the
    air coefficient ``a_i``, wall table inverted), regularised by 1e-3 of the prototype moment; solid pairs are
    not completed (a one-sided gradient beside walls). In 2D the plane axis is decoupled. Without air (``a_i = 0``)
    eigenvalues below ``MOMENT_FLOOR`` of the prototype moment are raised to it, except along directions with
    solids on both sides (see the comment below). ``S_a`` is 0 where no air is missing. Shared by the velocity
    update of both projections."""
    dimf = float(proto.dim)
    full = proto.alpha0 / dimf
    M = M_b + 1.0e-3 * full * wp.identity(3, dtype=float)
    S_a = wp.vec3(0.0)
    if a > 1.0e-6 * proto.A0:
        S_s = wall_gradient_sum(shapes, proto, xi, wi)
        miss = -(S_b + S_s)
        ml = wp.length(miss)
        S_a = miss
        if ml > 1.0e-6 * proto.A0 * proto.dx and a < proto.table[0][1]:
            n_a = miss / ml
            t = air_table(proto.table, a)
            m_t = (t[0] - t[3]) / wp.max(dimf - 1.0, 1.0)
            M += (t[3] - m_t) * wp.outer(n_a, n_a) + m_t * wp.identity(3, dtype=float)
            S_a = t[2] * n_a
        else:
            M += (a / proto.A0) * full * wp.identity(3, dtype=float)  # (nearly) isolated particle
    if plane_axis >= 0:
        e = wp.vec3(0.0)
        e[plane_axis] = 1.0
        M = M - wp.outer(M * e, e) - wp.outer(e, M * e) + (wp.dot(e, M * e) + full) * wp.outer(e, e)
    if a <= 1.0e-6 * proto.A0:
        # no air by the density sum: a film one particle thick, squeezed along a wall so that A_b >= A_0, has no
        # pairs normal to it, and the inverse would amplify the gradient along that direction ~1000x (measured:
        # +144 / -96 m/s in single substeps). Floor the eigenvalues below MOMENT_FLOOR of the prototype's, except
        # along a direction with solids on both sides (a film squeezed between a body and the floor must follow
        # the pressure that moves the body: floored there, it let crates of dam_break_crates.usda blow up).
        # (the eigen-decomposition only where it may bite: lam_min >= det / (trace / 2)^2 for an SPD 3x3)
        Mu = M / full
        half_tr = 0.5 * wp.trace(Mu)
        if wp.determinant(Mu) < MOMENT_FLOOR * half_tr * half_tr:
            Q, lam = wp.eig3(Mu)
            for k in range(3):
                if lam[k] < MOMENT_FLOOR:
                    q = wp.vec3(Q[0, k], Q[1, k], Q[2, k])
                    if not solids_on_both_sides(shapes, proto, xi, wi, q):
                        M += (MOMENT_FLOOR - lam[k]) * full * wp.outer(q, q)
    return M, S_a


@wp.kernel
def apply_pressure(
    x: wp.array[wp.vec3],
    v_star: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    shapes: ShapeSet,
    proto: Prototype,
    alpha_hat: wp.array[float],
    a_air: wp.array[float],
    b_inv: wp.array[float],
    s: wp.array[float],
    air_pressure: wp.array[float],
    has_air_pressure: int,
    phi: wp.array[float],
    gravity: wp.array[wp.vec3],
    plane_axis: int,
    solids: SolidSamples,
    timer: wp.array[float],
    # outputs
    v: wp.array[wp.vec3],
    pressure: wp.array[float],
):
    """Velocity update by the pair pressure gradient (eq. 93) and the solid-pair correction (eq. 94).

    A pair velocity only changes along its own direction n_ij, so the plain average of eq. (93) over
    an isotropic neighbourhood, sum_j w_ij/alpha (g . n_ij) n_ij = g / dim, recovers only 1/dim of a
    gradient g. The particle velocity is therefore reconstructed from its pair velocities by least
    squares, with the moment matrix M = sum_j w_ij n_ij n_ij^T of the pairs that carry pressure: the
    fluid pairs (summed) and the virtual p = 0 air pairs (completed isotropically with the air fraction
    a_i / A_0 of the prototype), regularised by 1e-3 of the prototype moment. This replaces
    the wall-normal correction of eq. (94): a particle beside a wall gets a consistent one-sided
    gradient (a hydrostatic column is held, tangential slip stays free), and approach to the wall is
    stopped by the pressure through the solid divergence term of the right-hand side.
    """
    i = wp.tid()
    if active[i] == 0:
        return
    dt = timer[1]
    xi = x[i]
    si = s[i]
    grad = wp.vec3(0.0)
    S_b = wp.vec3(0.0)
    M_b = wp.mat33(0.0)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        d = pair_d(x[j] - xi, proto.periodic, proto.period)
        r = wp.length(d)
        w = pair_weight(r, proto.h, proto.dim)
        grad += (s[j] - si) * w / (r * r) * d
        S_b += w / (r * r) * d
        M_b += (w / (r * r)) * wp.outer(d, d)
    if solids.count > 0:  # the solid samples fill part of the neighbourhood: they tell where the air is not
        for k in range(solids.n[i]):
            j = solids.nbr[solids.start[i] + k]
            d = pair_d(x[j] - xi, proto.periodic, proto.period)
            r = wp.max(wp.length(d), 1.0e-3 * proto.dx)
            S_b += solids.psi[j] * pair_weight(r, proto.h, proto.dim) / (r * r) * d
    vi = v_star[i]
    ah = alpha_hat[i]
    M, S_a = pressure_moment(shapes, proto, xi, world[i], S_b, M_b, a_air[i], plane_axis)
    full = proto.alpha0 / float(proto.dim)
    if a_air[i] > 1.0e-6 * proto.A0:
        # ghost air pairs carry the mirrored pressure (see AIR_DIRICHLET): sum w (p_air - p_i) n / r = -2 p_i S_a,
        # or with a surface pressure P (p_air = 2 P - p_i): 2 (P - p_i) S_a
        s_air = float(0.0)
        if has_air_pressure != 0:
            s_air = air_pressure[i] * dt * dt
        if proto.rho_ref > 0.0:
            # with the gravity potential each ghost carries p' = 2 phi(midpoint) - p'_i: sum w (p'_ghost - p'_i) d / r^2
            # = 2 (phi_i - p'_i) S_a + M_air grad(phi); M_air (the completed air moment) lets an isolated particle
            # fall at g
            s_air += phi[i] * dt * dt
            M_air = M - M_b - 1.0e-3 * (proto.alpha0 / float(proto.dim)) * wp.identity(3, dtype=float)
            gphi = -proto.rho_ref * potential_gravity(gravity[wp.max(world[i], 0)], proto)
            grad += (dt * dt) * (M_air * gphi)
        grad += 2.0 * (s_air - si) * S_a
    # reconstruct the particle velocity from its pair velocities (moment inverse; see docstring)
    # (inverted in units of the prototype moment: M's determinant over- or underflows float32 below ~0.1 mm spacing)
    v[i] = vi - (ah * b_inv[i] / (dt * full)) * (wp.inverse(M / full) * grad)
    p_i = si / (dt * dt)
    if proto.rho_ref > 0.0:
        p_i -= phi[i]  # the physical pressure
    pressure[i] = p_i


@wp.func
def collide_path(shapes: ShapeSet, proto: Prototype, x0: wp.vec3, x1: wp.vec3, vi: wp.vec3, wi: int,
                 clearance: float):
    """Move ``x0 -> x1`` without crossing any solid (sphere-traced), keep ``clearance`` [m] from every surface, and
    remove the velocity ``vi`` approaching a surface that stopped the particle. Returns ``(x1, vi)``."""
    reach = wp.length(x1 - x0) + clearance + proto.h
    for kk in range(shape_span(shapes, wi)):
        k = shape_slot(shapes, wi, kk)
        hit, d0, n0, vs0 = shape_query(shapes, k, x0, wi, reach, proto.eps)
        if hit == 0:
            continue
        x1 = sweep_shape(shapes, k, x0, x1, wi, reach, clearance, proto.eps)
        hit1, d1, n1, vs1 = shape_query(shapes, k, x1, wi, reach, proto.eps)
        if hit1 == 0:
            continue
        if d1 < clearance:
            x1 = x1 + (clearance - d1) * n1
            vn = wp.dot(vi - vs1, n1)
            if vn < 0.0:
                vi = vi - vn * n1
    return x1, vi


@wp.kernel
def mix_diffuse(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    phi: wp.array2d[float],
    diffusivity: wp.array[float],
    proto: Prototype,
    timer: wp.array[float],
    # outputs
    phi_new: wp.array2d[float],
):
    """One explicit step of Fick's law for the volume fractions ``phi[i, k]`` of the miscible fluids.

    ``d phi_i / dt = sum_j c D_ij (phi_j - phi_i) w_ij / r_ij^2`` with ``D_ij`` the harmonic mean of the two
    particles' diffusivities (0 if either is immiscible) and ``c = 2 dim / alpha_0``: the pair Laplacian of the
    pressure solve, normalised on the prototype lattice so that it is exact there for a quadratic field (the
    continuum SPH Laplacian of Brookshaw 1985 with V -> dim / alpha_0). The pair fluxes are antisymmetric and
    all particles share one volume, so the volume (and mass) of every component is conserved to round-off;
    no flux crosses free surfaces or walls. Positive weights and ``dt <= 0.5 / mix_rate`` keep it monotone
    (fractions stay in [0, 1])."""
    i = wp.tid()
    K = phi.shape[1]
    Di = diffusivity[i]
    if active[i] == 0 or Di <= 0.0:
        for k in range(K):
            phi_new[i, k] = phi[i, k]
        return
    dt = timer[1]
    c = 2.0 * float(proto.dim) / proto.alpha0
    xi = x[i]
    for k in range(K):
        pik = phi[i, k]
        acc = float(0.0)
        for n in range(nbr_n[i]):
            j = nbr[nbr_start[i] + n]
            Dj = diffusivity[j]
            if Dj <= 0.0:
                continue
            r = wp.length(pair_d(x[j] - xi, proto.periodic, proto.period))
            w = pair_weight(r, proto.h, proto.dim)
            acc += (2.0 * Di * Dj / (Di + Dj)) * (phi[j, k] - pik) * w / (r * r)
        phi_new[i, k] = pik + dt * c * acc


@wp.kernel
def mix_commit(
    active: wp.array[wp.int32],
    phi_new: wp.array2d[float],
    row_density: wp.array[float],
    row_viscosity: wp.array[float],
    row_diffusivity: wp.array[float],
    volume: float,
    model_inv_mass: wp.array[float],
    # outputs
    phi: wp.array2d[float],
    density: wp.array[float],
    viscosity: wp.array[float],
    diffusivity: wp.array[float],
    mass: wp.array[float],
    inv_mass: wp.array[float],
):
    """Take the new fractions and set each particle's mixture properties: rest density and viscosity and
    diffusivity as volume-fraction averages of the components' (ideal mixing: volumes add), mass = rho0 V."""
    i = wp.tid()
    if active[i] == 0:
        return
    rho = float(0.0)
    mu = float(0.0)
    dif = float(0.0)
    for k in range(phi.shape[1]):
        f = phi_new[i, k]
        phi[i, k] = f
        rho += f * row_density[k]
        mu += f * row_viscosity[k]
        dif += f * row_diffusivity[k]
    density[i] = rho
    viscosity[i] = mu
    diffusivity[i] = dif
    mass[i] = rho * volume
    if model_inv_mass[i] > 0.0:
        inv_mass[i] = 1.0 / (rho * volume)


@wp.kernel
def redistribution_shift(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    shapes: ShapeSet,
    proto: Prototype,
    a_air: wp.array[float],
    strength: float,
    plane_axis: int,
    solids: SolidSamples,
    shift: wp.array[wp.vec3],
):
    """Position-based particle redistribution (thesis remark after fig. 22; Xu et al. 2009 / Lind et al. 2012
    particle shifting): move each particle down its neighbourhood's asymmetry ``S_b + S_s`` (the kernel-weighted
    gradient of the particle concentration, fluid pairs plus the wall tables), ``dx_i = -strength (S_b + S_s) /
    A_0``, capped at 0.1 spacing. Near a free surface (any air missing, ``a_i > 1e-3 A_0``: the whole support layer) only
    the tangential part is applied, so the surface is not pushed outward (with ``0.02 A_0`` the second layer was,
    and an elliptical drop grew 7 % instead of 4 %). Velocities are not changed."""
    i = wp.tid()
    shift[i] = wp.vec3(0.0)
    if active[i] == 0:
        return
    xi = x[i]
    S = wp.vec3(0.0)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        d = pair_d(x[j] - xi, proto.periodic, proto.period)
        r = wp.length(d)
        S += pair_weight(r, proto.h, proto.dim) / (r * r) * d
    if solids.count > 0:  # solid samples fill the neighbourhood like fluid
        for k in range(solids.n[i]):
            j = solids.nbr[solids.start[i] + k]
            d = pair_d(x[j] - xi, proto.periodic, proto.period)
            r = wp.max(wp.length(d), 1.0e-3 * proto.dx)
            S += solids.psi[j] * pair_weight(r, proto.h, proto.dim) / (r * r) * d
    S += wall_gradient_sum(shapes, proto, xi, world[i])
    dxi = -strength * S / proto.A0
    if a_air[i] > 1.0e-3 * proto.A0:
        sl = wp.length(S)
        if sl > 0.0:
            nrm = S / sl
            dxi = dxi - wp.dot(dxi, nrm) * nrm
    if plane_axis >= 0:
        dxi[plane_axis] = 0.0
    cap = 0.1 * proto.dx
    l = wp.length(dxi)
    if l > cap:
        dxi = dxi * (cap / l)
    shift[i] = dxi


@wp.kernel
def apply_shift(
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    shapes: ShapeSet,
    proto: Prototype,
    clearance: float,
    shift: wp.array[wp.vec3],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
):
    """x += shift without entering a solid (same path test as the advection)."""
    i = wp.tid()
    if active[i] == 0:
        return
    x0 = x[i]
    x1, vi = collide_path(shapes, proto, x0, x0 + shift[i], v[i], world[i], clearance)
    x[i] = x1
    v[i] = vi


@wp.kernel
def advect_and_collide(
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    shapes: ShapeSet,
    proto: Prototype,
    clearance: float,
    plane_axis: int,
    timer: wp.array[float],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    stats: wp.array[float],
):
    """x += dt v, then keep particles ``clearance`` [m] outside every solid without tunnelling.

    The path from the old to the new position is sphere-traced against each shape's unsigned
    distance, so a particle cannot cross a sheet thinner than its displacement; a particle that ends
    closer than ``clearance`` is projected out along the normal (thesis sec. 6.2, x - f grad f) and
    loses its approaching normal velocity relative to the solid (free slip).
    """
    i = wp.tid()
    if active[i] == 0:
        return
    dt = timer[1]
    vi = v[i]
    if plane_axis >= 0:
        vi[plane_axis] = 0.0
    x0 = x[i]
    x1 = x0 + dt * vi
    wi = world[i]
    x1, vi = collide_path(shapes, proto, x0, x1, vi, wi, clearance)
    if not (wp.isfinite(x1[0]) and wp.isfinite(x1[1]) and wp.isfinite(x1[2])):
        wp.atomic_add(stats, 6, 1.0)
    x[i] = periodic_wrap(x1, proto)
    v[i] = vi


@wp.kernel
def solid_sample_reaction(
    x: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    material: wp.array[wp.int32],
    mat_density: wp.array[float],
    gravity: wp.array[wp.vec3],
    pressure: wp.array[float],
    solids: SolidSamples,
    proto: Prototype,
    area_scale: float,
    timer: wp.array[float],
    reaction: wp.array[wp.vec3],
):
    """The fluid's pressure push on the solid samples over this substep [N s]: particle ``i`` pushes sample ``j``
    along ``d_ij`` (from ``i`` to ``j``) with its pressure extrapolated hydrostatically to the sample's surface
    along the pair, ``p_w = p_i + rho0 (r - r_j) (g . d_ij) / r`` (as the rigid bodies' wall pressure, Adami et al.
    2012; extrapolating along the interface normal instead was exact on flat faces but the edges gave +10.8 % /
    +6.4 % buoyancy at 5 / 10 spacings, against -8.2 % / -4.4 % this way, measured), times the area ``a_ij = area_scale psi_j w_ij r / r^2`` (``area_scale = dx^(dim-1) / G``, ``G`` the
    same sum over the fluid layers above a planar lattice of samples, so a planar interface's areas add up to its
    area)."""
    i = wp.tid()
    if active[i] == 0:
        return
    p = pressure[i]
    if p == 0.0:
        return
    xi = x[i]
    g = gravity[wp.max(world[i], 0)]
    rho0 = mat_density[material[i]]
    c = area_scale * timer[1]
    for k in range(solids.n[i]):
        j = solids.nbr[solids.start[i] + k]
        d = pair_d(x[j] - xi, proto.periodic, proto.period)
        r = wp.max(wp.length(d), 1.0e-3 * proto.dx)
        pw = p + rho0 * wp.max(r - solids.radius[j], 0.0) * wp.dot(g, d) / r
        wp.atomic_add(reaction, j, (c * pw * solids.psi[j] * pair_weight(r, proto.h, proto.dim) / (r * r)) * d)


@wp.kernel
def collide_solid_samples(
    active: wp.array[wp.int32],
    mass: wp.array[float],
    solids: SolidSamples,
    clearance: float,
    v_all: wp.array[wp.vec3],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    reaction: wp.array[wp.vec3],
):
    """Keep each fluid particle ``clearance + r_j`` [m] from the centre of every solid sample in its list and remove
    its approaching velocity relative to the sample (free slip); the removed momentum goes to the sample
    (``reaction`` [N s]), so the contact conserves momentum."""
    i = wp.tid()
    if active[i] == 0:
        return
    xi = x[i]
    vi = v[i]
    for k in range(solids.n[i]):
        j = solids.nbr[solids.start[i] + k]
        d = xi - x[j]
        r = wp.length(d)
        rmin = clearance + solids.radius[j]
        if r < rmin and r > 1.0e-9:
            n = d / r
            xi = xi + (rmin - r) * n
            vn = wp.dot(vi - v_all[j], n)
            if vn < 0.0:
                vi = vi - vn * n
                wp.atomic_add(reaction, j, (mass[i] * vn) * n)
    x[i] = xi
    v[i] = vi


@wp.kernel
def nearest_distance(x: wp.array[wp.vec3], active: wp.array[wp.int32], nbr: wp.array[wp.int32],
                     nbr_n: wp.array[wp.int32], nbr_start: wp.array[wp.int32], out: wp.array[float]):
    """Distance [m] from each active particle to its nearest listed neighbour (0: none listed)."""
    i = wp.tid()
    out[i] = 0.0
    if active[i] == 0:
        return
    best = float(1.0e30)
    for k in range(nbr_n[i]):
        best = wp.min(best, wp.length(x[nbr[nbr_start[i] + k]] - x[i]))
    if nbr_n[i] > 0:
        out[i] = best


@wp.kernel
def add_particle_reaction(reaction: wp.array[wp.vec3], timer: wp.array[float], particle_f: wp.array[wp.vec3]):
    """``particle_f += reaction / frame dt``: the step's impulse on each solid sample as a mean force [N]."""
    i = wp.tid()
    particle_f[i] = particle_f[i] + reaction[i] / timer[2]


@wp.kernel
def accumulate_iterations(pcg_scalars: wp.array[float], slot: int, stats: wp.array[float]):
    it = pcg_scalars[slot]
    wp.atomic_add(stats, 1, it)
    wp.atomic_max(stats, 3, it)


@wp.kernel
def min_wall_distance(
    x: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    shapes: ShapeSet,
    proto: Prototype,
    dmin: wp.array[float],
    which: wp.array[wp.int32],
):
    """Smallest signed distance of each fluid particle to any colliding shape (set-up check)."""
    i = wp.tid()
    dmin[i] = 1.0e10
    which[i] = -1
    if active[i] == 0:
        return
    for kk in range(shape_span(shapes, world[i])):
        k = shape_slot(shapes, world[i], kk)
        hit, d, n, vs = shape_query(shapes, k, x[i], world[i], 1.0e9, proto.eps)
        if hit != 0 and d < dmin[i]:
            dmin[i] = d
            which[i] = shapes.ids[k]


@wp.kernel
def cavitate(active: wp.array[wp.int32], density: wp.array[float], material: wp.array[wp.int32],
             mat_density: wp.array[float], threshold: float, air_pressure: wp.array[float], has_air_pressure: int,
             phi: wp.array[float], proto: Prototype, timer: wp.array[float], s: wp.array[float]):
    """Clamp the pressure of under-dense particles to >= 0, or to >= the (negative) surface pressure of a concave
    surface when surface tension runs."""
    i = wp.tid()
    if active[i] == 0:
        return
    floor = float(0.0)
    dt = timer[1]
    if has_air_pressure != 0:
        floor = wp.min(air_pressure[i] * dt * dt, 0.0)
    if proto.rho_ref > 0.0:
        floor += phi[i] * dt * dt  # the clamp is on the physical pressure
    if density[i] < (1.0 - threshold) * mat_density[material[i]] and s[i] < floor:
        s[i] = floor


@wp.kernel
def gauge_sum(active: wp.array[wp.int32], group_of: wp.array[wp.int32], has_groups: int, v: wp.array[float],
              sums: wp.array[wp.vec2]):
    """Per world group: (sum of ``v``, count) over the active particles (``Config.free_surface = False``)."""
    i = wp.tid()
    if active[i] == 0:
        return
    g = int(0)
    if has_groups != 0:
        g = group_of[i]
    wp.atomic_add(sums, g, wp.vec2(v[i], 1.0))


@wp.kernel
def gauge_remove(active: wp.array[wp.int32], group_of: wp.array[wp.int32], has_groups: int,
                 sums: wp.array[wp.vec2], v: wp.array[float]):
    """``v -= `` its world group's mean (:func:`gauge_sum`). Without air the pressure operator annihilates a constant
    per world: the right-hand side must have no such part (else CG drifts along it), and the pressure's level is
    set to a zero mean."""
    i = wp.tid()
    if active[i] == 0:
        return
    g = int(0)
    if has_groups != 0:
        g = group_of[i]
    m = sums[g]
    if m[1] > 0.0:
        v[i] = v[i] - m[0] / m[1]


# ----------------------------------------------------------------------------- two-way coupling with bodies
@wp.func
def _inv_inertia_world(body_q: wp.transform, inv_inertia: wp.mat33) -> wp.mat33:
    R = wp.quat_to_matrix(wp.transform_get_rotation(body_q))
    return R * inv_inertia * wp.transpose(R)


@wp.func
def _rxf(rn: wp.vec3, n: wp.vec3, f: wp.vec3) -> wp.vec3:
    """Torque r x f of a force f = c n along the wall normal, from rn = r x n: r x (c n) = c rn."""
    return wp.dot(f, n) * rn


@wp.kernel
def coupling_setup(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    world: wp.array[wp.int32],
    shapes: ShapeSet,
    proto: Prototype,
    alpha_hat: wp.array[float],
    a_air: wp.array[float],
    body_inv_mass: wp.array[float],
    material: wp.array[wp.int32],
    mat_density: wp.array[float],
    gravity: wp.array[wp.vec3],
    area_scale: float,
    timer: wp.array[float],
    # outputs
    cb: wp.array[wp.int32],
    cn: wp.array[wp.vec3],
    crn: wp.array[wp.vec3],
    cw: wp.array[wp.vec2],
    impulse: wp.array[wp.spatial_vector],
    j0: wp.array[wp.spatial_vector],
):
    """Per particle: the dynamic body whose solid pairs carry the most weight (``cb``, -1: none), the wall normal
    ``cn``, ``crn = r x n`` about the body's centre of mass, ``cw = (2 e / alpha_hat, a)`` with the wall area the
    particle stands for, ``a = area_scale e`` (``area_scale = dx^(dim-1) / G``, G the planar-wall e summed over
    the lattice layers, so a planar wall's areas add up to its area).

    The particle pushes on that body with its pressure at the wall, p_w = p_i - rho0 d (g . n) (hydrostatic
    extrapolation over its distance d, as Adami et al. 2012 do for boundary particles): force -p_w a n at the
    wall point. The part that does not depend on the unknown pressure, rho0 d (g . n) a n, is added here to the
    step's ``impulse`` and to ``j0`` (applied to the body's proxy before the right-hand side sees it); the part
    -p_i a n enters the solve (:func:`coupling_matvec_add`) and :func:`coupling_impulse`."""
    i = wp.tid()
    cb[i] = -1
    if active[i] == 0:
        return
    xi = x[i]
    wi = world[i]
    S_b = wp.vec3(0.0)
    A_b = float(0.0)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        d = pair_d(x[j] - xi, proto.periodic, proto.period)
        r = wp.length(d)
        w = pair_weight(r, proto.h, proto.dim)
        S_b += w / (r * r) * d
        A_b += w / (r * r)
    T = solid_gradient_sum(shapes, proto, xi, wi, S_b, A_b, a_air[i])
    best = float(0.0)
    best_d = float(0.0)
    for kk in range(shape_span(shapes, wi)):
        k = shape_slot(shapes, wi, kk)
        hit, dist, n, vs = shape_query(shapes, k, xi, wi, proto.h, proto.eps)
        if hit == 0:
            continue
        b = shapes.body[shapes.ids[k]]
        if b < 0:
            continue
        if body_inv_mass[b] <= 0.0:
            continue
        e_k = solid_pair_weight(shapes, proto, xi, wi, T, n, dist)
        if e_k > best:
            best = e_k
            best_d = dist
            com = wp.transform_point(shapes.body_q[b], shapes.body_com[b])
            cb[i] = b
            cn[i] = n
            crn[i] = wp.cross(xi - dist * n - com, n)
    b = cb[i]
    if b >= 0:
        a = area_scale * best
        cw[i] = wp.vec2(2.0 * best / alpha_hat[i], a)
        g = gravity[wp.max(wi, 0)]
        f0 = (mat_density[material[i]] * best_d * wp.dot(g, cn[i]) * a * timer[1]) * cn[i]
        J = wp.spatial_vector(f0, _rxf(crn[i], cn[i], f0))
        wp.atomic_add(impulse, b, J)
        wp.atomic_add(j0, b, J)


@wp.kernel
def coupling_diag(cb: wp.array[wp.int32], crn: wp.array[wp.vec3], cw: wp.array[wp.vec2], free: wp.array[wp.int32],
                  body_inv_mass: wp.array[float], body_inv_inertia: wp.array[wp.mat33], shapes: ShapeSet,
                  diag_inv: wp.array[float]):
    """The body term's diagonal added to the Jacobi preconditioner."""
    i = wp.tid()
    b = cb[i]
    if b < 0:
        return
    if free[b] == 0:
        return
    c = cw[i]
    Iw = _inv_inertia_world(shapes.body_q[b], body_inv_inertia[b])
    kii = c[0] * c[1] * (body_inv_mass[b] + wp.dot(crn[i], Iw * crn[i]))
    diag_inv[i] = 1.0 / (1.0 / diag_inv[i] + kii)


@wp.kernel
def coupling_impulse(pressure: wp.array[float], cb: wp.array[wp.int32], cn: wp.array[wp.vec3],
                     crn: wp.array[wp.vec3], cw: wp.array[wp.vec2], timer: wp.array[float],
                     impulse: wp.array[wp.spatial_vector], sub_impulse: wp.array[wp.spatial_vector]):
    """The pressure part of the push, -p_i a n over the substep, into the step's and the substep's impulse."""
    i = wp.tid()
    b = cb[i]
    if b < 0:
        return
    c = -pressure[i] * cw[i][1] * timer[1]
    J = wp.spatial_vector(c * cn[i], c * crn[i])
    wp.atomic_add(impulse, b, J)
    wp.atomic_add(sub_impulse, b, J)


@wp.kernel
def coupling_reduce(s: wp.array[float], cb: wp.array[wp.int32], cn: wp.array[wp.vec3], crn: wp.array[wp.vec3],
                    cw: wp.array[wp.vec2], free: wp.array[wp.int32], Y: wp.array[wp.spatial_vector]):
    """Y_b = (sum_j s_j a_j n_j, sum_j s_j a_j (r_j x n_j)) over the particles coupled to free body b."""
    i = wp.tid()
    b = cb[i]
    if b < 0:
        return
    if free[b] == 0:
        return
    a = cw[i][1] * s[i]
    wp.atomic_add(Y, b, wp.spatial_vector(a * cn[i], a * crn[i]))


@wp.kernel
def coupling_matvec_add(Y: wp.array[wp.spatial_vector], cb: wp.array[wp.int32], cn: wp.array[wp.vec3],
                        crn: wp.array[wp.vec3], cw: wp.array[wp.vec2], free: wp.array[wp.int32],
                        body_inv_mass: wp.array[float], body_inv_inertia: wp.array[wp.mat33], shapes: ShapeSet,
                        alpha: float, z: wp.array[float]):
    """z += alpha K s: the body yields to the pressure in the same solve (implicit added mass):
    (K s)_i = (2 e_i / alpha_hat_i) [n_i . Y_lin / M + (r_i x n_i) . I^-1 Y_ang], symmetric positive
    semi-definite up to alpha_hat_j / alpha_0."""
    i = wp.tid()
    b = cb[i]
    if b < 0:
        return
    if free[b] == 0:
        return
    Yb = Y[b]
    Iw = _inv_inertia_world(shapes.body_q[b], body_inv_inertia[b])
    yl = wp.spatial_top(Yb)
    ya = wp.spatial_bottom(Yb)
    z[i] = z[i] + alpha * cw[i][0] * (body_inv_mass[b] * wp.dot(cn[i], yl) + wp.dot(crn[i], Iw * ya))


@wp.kernel
def proxy_other_accel(qd_now: wp.array[wp.spatial_vector], qd_prev: wp.array[wp.spatial_vector],
                      impulse_prev: wp.array[wp.spatial_vector], step_prev: wp.array[float],
                      body_q: wp.array[wp.transform], body_inv_mass: wp.array[float],
                      body_inv_inertia: wp.array[wp.mat33], body_world: wp.array[wp.int32],
                      gravity: wp.array[wp.vec3], accel: wp.array[wp.spatial_vector], free: wp.array[wp.int32]):
    """The acceleration of each dynamic body by everything but the fluid (gravity, contacts, joints, drives),
    estimated from the last step: the body's actual change of twist minus the fluid's impulse, over that step.
    Before any history (``step_prev[0] <= 0``): gravity. A body resting on the floor or held by a joint then stays
    put in the fluid's eyes; a floating or falling one keeps gravity."""
    b = wp.tid()
    free[b] = 0
    if body_inv_mass[b] <= 0.0:
        accel[b] = wp.spatial_vector()
        return
    g = gravity[wp.max(body_world[b], 0)]
    h = step_prev[0]
    if h <= 0.0:
        accel[b] = wp.spatial_vector(g, wp.vec3(0.0))
        free[b] = 1
        return
    R = wp.quat_to_matrix(wp.transform_get_rotation(body_q[b]))
    Iw = R * body_inv_inertia[b] * wp.transpose(R)
    J = impulse_prev[b]
    dv = qd_now[b] - qd_prev[b]
    al = (wp.spatial_top(dv) - body_inv_mass[b] * wp.spatial_top(J)) / h
    aa = (wp.spatial_bottom(dv) - Iw * wp.spatial_bottom(J)) / h
    accel[b] = wp.spatial_vector(al, aa)
    # free: nothing but gravity acted on it (a floating or falling body): it yields inside the solve. A body that
    # rests on something, is jammed or held by a joint is coupled explicitly (the implicit proxy knows nothing of
    # its contacts: crates jammed against a wall blew up that way, measured on the bundled dam break).
    if wp.length(al - g) <= 0.25 * wp.length(g) + 1.0e-3:
        free[b] = 1


@wp.kernel
def proxy_accelerate(accel: wp.array[wp.spatial_vector], free: wp.array[wp.int32], timer: wp.array[float],
                     qd: wp.array[wp.spatial_vector]):
    """Within a step the fluid sees each free body moving with a proxy twist: the other forces over the substep."""
    b = wp.tid()
    if free[b] != 0:
        qd[b] = qd[b] + timer[1] * accel[b]


@wp.kernel
def remember_step(qd_now: wp.array[wp.spatial_vector], impulse: wp.array[wp.spatial_vector],
                  timer: wp.array[float], qd_prev: wp.array[wp.spatial_vector],
                  impulse_prev: wp.array[wp.spatial_vector], step_prev: wp.array[float]):
    """End of a step: keep the twist it started from, its impulse and its length for the next estimate."""
    b = wp.tid()
    qd_prev[b] = qd_now[b]
    impulse_prev[b] = impulse[b]
    if b == 0:
        step_prev[0] = timer[2]


@wp.kernel
def proxy_impulse(body_inv_mass: wp.array[float], body_inv_inertia: wp.array[wp.mat33], shapes: ShapeSet,
                  free: wp.array[wp.int32], impulse: wp.array[wp.spatial_vector], qd: wp.array[wp.spatial_vector]):
    """... and the fluid's impulse of the substep (then zeroed): v += J / M, w += I^-1 L."""
    b = wp.tid()
    J = impulse[b]
    impulse[b] = wp.spatial_vector()
    if body_inv_mass[b] <= 0.0 or free[b] == 0:
        return
    Iw = _inv_inertia_world(shapes.body_q[b], body_inv_inertia[b])
    v = qd[b]
    qd[b] = wp.spatial_vector(wp.spatial_top(v) + body_inv_mass[b] * wp.spatial_top(J),
                              wp.spatial_bottom(v) + Iw * wp.spatial_bottom(J))


# ----------------------------------------------------------------------------- surface tension (eq. 95-96)
SURFACE_AIR_MIN = 0.05
SURFACE_AIR_FULL = 0.15
"""A particle belongs to the free surface by the fraction of its prototype neighbourhood that is missing to air,
``a_i / A_0`` (the coefficient of the air Dirichlet condition, so the particles that carry the surface pressure
are exactly those the pressure solve sees air at): its weight in its neighbours' curvature and surface pressure
ramps from 0 at ``SURFACE_AIR_MIN`` to 1 at ``SURFACE_AIR_FULL``. On a flat lattice the top layer misses 0.31
(2D, h = 2.2 dx; 3D 0.25; h = 3 dx: 0.35), the second 0.003 (0.045 at h = 3 dx). A particle that surfaces joins
gradually. (The colour-gradient magnitude, tried first, drops at a crowded tip - a close neighbour adds to the
Shepard sum but not to the gradient - and the tip then fell out of the surface: a 2D drop burst; docs/surface.md.)"""


@wp.func
def surface_weight(a_air: float, A0: float) -> float:
    """Weight in [0, 1] of a particle with air coefficient ``a_air`` as a member of the surface."""
    return wp.clamp((a_air / A0 - SURFACE_AIR_MIN) / (SURFACE_AIR_FULL - SURFACE_AIR_MIN), 0.0, 1.0)


@wp.kernel
def surface_normals(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    a_air: wp.array[float],
    proto: Prototype,
    # outputs
    normal: wp.array[wp.vec3],
    weight: wp.array[float],
):
    """Surface weight (:func:`surface_weight`) and outward unit normal ``-grad c / |grad c|`` of each surface
    particle, with the colour gradient of thesis eq. (96), ``grad c_i = sum_j grad W_ij / sum_j W_ij`` (c = 1 on
    particles; uniform volumes cancel; the Shepard sum includes the particle itself). Zero off the surface."""
    i = wp.tid()
    normal[i] = wp.vec3(0.0)
    weight[i] = 0.0
    if active[i] == 0:
        return
    wgt = surface_weight(a_air[i], proto.A0)
    if wgt == 0.0:
        return
    xi = x[i]
    g = wp.vec3(0.0)
    shep = cubic_kernel(0.0, proto.h, proto.dim)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        if active[j] == 0:
            continue
        d = pair_d(xi - x[j], proto.periodic, proto.period)
        r = wp.length(d)
        if r > 1.0e-9 * proto.h:
            g += cubic_kernel_derivative(r, proto.h, proto.dim) / r * d
        shep += cubic_kernel(r, proto.h, proto.dim)
    gl = wp.length(g / shep)
    if gl * proto.h > 1.0e-4:
        normal[i] = -g / wp.length(g)
        weight[i] = wgt


@wp.kernel
def surface_curvature(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    weight: wp.array[float],
    normal: wp.array[wp.vec3],
    kappa_max: float,
    proto: Prototype,
    # outputs
    curvature: wp.array[float],
):
    """Total curvature ``kappa_i`` [1/m] (sum of the principal curvatures, > 0 on a convex drop) of the surface
    particles from the positions of their surface neighbours (the Laplace-Beltrami operator of the position,
    ``Delta_s x = -kappa n``): a neighbour at tangential distance ``t`` lies ``kappa t^2 / (2 (dim - 1))`` below
    the tangent plane on average, so
    ``kappa_i = -2 (dim - 1) sum_j w_j W_ij (x_j - x_i) . n_i / sum_j w_j W_ij |P (x_j - x_i)|^2``
    (``P = I - n_i n_i^T``, ``w_j`` the surface weights). It sees a single particle sticking out of the surface,
    which the divergence of the normals (smooth over the support) does not. Clamped to ``|kappa| <= kappa_max``;
    zero off the surface."""
    i = wp.tid()
    if active[i] == 0 or weight[i] == 0.0:
        curvature[i] = 0.0
        return
    ni = normal[i]
    xi = x[i]
    num = float(0.0)
    den = float(0.0)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        if active[j] == 0:
            continue
        wj = weight[j]
        if wj == 0.0:
            continue
        d = pair_d(x[j] - xi, proto.periodic, proto.period)
        w = wj * cubic_kernel(wp.length(d), proto.h, proto.dim)
        dn = wp.dot(d, ni)
        num += w * dn
        den += w * (wp.length_sq(d) - dn * dn)
    vol = wp.pow(proto.dx, float(proto.dim))
    # regularised by a hundredth of a flat surface particle's tangential moment (den V / dx^2 is about 0.5 there at
    # h = 2.2 dx, 2D): continuous where the surface neighbours thin out (a hard cut-off switched the curvature of
    # such particles on and off between substeps)
    den0 = 0.005 * proto.dx * proto.dx / vol
    kap = -2.0 * float(proto.dim - 1) * num / (den + den0)
    curvature[i] = wp.clamp(kap, -kappa_max, kappa_max)


@wp.kernel
def surface_pressure(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    material: wp.array[wp.int32],
    mat_sigma: wp.array[float],
    weight: wp.array[float],
    curvature: wp.array[float],
    proto: Prototype,
    # outputs
    air_pressure: wp.array[float],
):
    """Pressure of the air at each particle's free surface [Pa]: ``sigma kappa`` (Young-Laplace), with the
    curvature averaged over the surface particles within the support (kernel times surfaceness weights), so that
    particles below the top layer, which also miss air, see the jump of the surface above them, and moved from
    the particle centres to the Dirichlet surface half a spacing outside them."""
    i = wp.tid()
    if active[i] == 0:
        air_pressure[i] = 0.0
        return
    xi = x[i]
    num = float(0.0)
    den = float(0.0)
    w0 = weight[i] * cubic_kernel(0.0, proto.h, proto.dim)
    num = w0 * curvature[i]
    den = w0
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        if active[j] == 0:
            continue
        w = weight[j] * cubic_kernel(wp.length(pair_d(xi - x[j], proto.periodic, proto.period)), proto.h, proto.dim)
        num += w * curvature[j]
        den += w
    # normalised by at least one full surface particle's weight: a particle whose only surface neighbour is one
    # that is just joining (weight near 0) does not take that neighbour's curvature at full strength
    kap = num / wp.max(den, cubic_kernel(0.0, proto.h, proto.dim))
    # the curvature is measured at the surface particles' centres; the Dirichlet surface of the solve lies half a
    # spacing further out (AIR_DIRICHLET): offset-surface curvature, exact for a sphere or cylinder (bounded where
    # a concave surface's radius is near half a spacing)
    kmax = 1.0 / proto.dx
    kap = wp.clamp(kap / wp.max(1.0 + kap * proto.dx / (2.0 * float(proto.dim - 1)), 0.5), -kmax, kmax)
    air_pressure[i] = mat_sigma[material[i]] * kap


@wp.kernel
def surface_viscosity(
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    material: wp.array[wp.int32],
    mat_viscosity: wp.array[float],
    mat_surface_viscosity: wp.array[float],
    weight: wp.array[float],
    mass: wp.array[float],
    proto: Prototype,
    timer: wp.array[float],
    v_star: wp.array[wp.vec3],
):
    """Raises the viscosity of surface pairs to the grid-scale floor ``mat_surface_viscosity`` [Pa s] (the pair's
    larger surface weight times the part of the floor above the physical viscosity; see
    ``SolverNonlocalSPH.Config.surface_damping``), with the pair force of :func:`viscosity_forces`."""
    i = wp.tid()
    if active[i] == 0:
        return
    xi = x[i]
    vi = v[i]
    wi = weight[i]
    mi = material[i]
    V = wp.pow(proto.dx, float(proto.dim))
    acc = wp.vec3(0.0)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        if active[j] == 0:
            continue
        w = wp.max(wi, weight[j])
        if w == 0.0:
            continue
        mj = material[j]
        extra = 0.5 * (mat_surface_viscosity[mi] + mat_surface_viscosity[mj]) - 0.5 * (
            mat_viscosity[mi] + mat_viscosity[mj])
        if extra <= 0.0:
            continue
        acc += pair_viscous_force(pair_d(xi - x[j], proto.periodic, proto.period), vi - v[j], w * extra, V, proto)
    v_star[i] = v_star[i] + timer[1] * acc / mass[i]


# ----------------------------------------------------------------------------- capillary waves (thesis 4.5)
@wp.func
def wave_pair(xi: wp.vec3, xj: wp.vec3, bi: float, bj: float, proto: Prototype) -> float:
    """Symmetric pair weight of the surface Laplacian, ``K_ij = b_i b_j W_ij`` [1/m^dim] (``b``: surface weights)."""
    return bi * bj * cubic_kernel(wp.length(pair_d(xj - xi, proto.periodic, proto.period)), proto.h, proto.dim)


@wp.kernel
def wave_prepare(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    weight: wp.array[float],
    normal: wp.array[wp.vec3],
    material: wp.array[wp.int32],
    mat_density: wp.array[float],
    sigma: wp.array[float],
    c0: float,
    gain: float,
    proto: Prototype,
    init: wp.array[wp.int32],
    # outputs
    mass: wp.array[float],
    source: wp.array[float],
    u: wp.array[float],
):
    """Per-particle data of the wave solve on the surface layer (surface weight ``b_i > 0``, see
    :func:`surface_weight`): the normalisation ``M_i = sum_j b_j W_ij |P_i x_ij|^2 / (2 (dim - 1))`` (``P_i`` the
    tangential projector of the particle's normal), so that ``M_i^-1 sum_j K_ij (f_j - f_i)`` is the surface
    Laplacian, exact for a field quadratic along a flat surface (the operator of :func:`surface_curvature`); and
    the source of eq. (108): the particle's surface free energy per volume over ``rho c0^2``, ``s_i = gain sigma
    b_i / (dx rho c0^2)`` (a surface particle carries the area ``dx^(dim-1)`` of a flat lattice surface). On the
    first substep the wave density starts at its equilibrium ``u = s`` (no start-up pulse)."""
    i = wp.tid()
    bi = weight[i]
    if active[i] == 0 or bi <= 0.0:
        mass[i] = 1.0
        source[i] = 0.0
        return
    xi = x[i]
    n = normal[i]
    m = float(0.0)
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        if active[j] == 0:
            continue
        d = pair_d(x[j] - xi, proto.periodic, proto.period)
        dt = d - wp.dot(d, n) * n
        m += wave_pair(xi, x[j], 1.0, weight[j], proto) * wp.dot(dt, dt)
    floor = 1.0e-3 * cubic_kernel(0.0, proto.h, proto.dim) * proto.dx * proto.dx
    mass[i] = wp.max(m / (2.0 * float(proto.dim - 1)), floor)
    mi = material[i]
    src = gain * sigma[mi] * bi / (proto.dx * mat_density[mi] * c0 * c0)
    source[i] = src
    if init[0] == 0:
        u[i] = src


@wp.kernel
def wave_rhs(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    weight: wp.array[float],
    mass: wp.array[float],
    source: wp.array[float],
    u: wp.array[float],
    u_dot: wp.array[float],
    c0: float,
    nu: float,
    proto: Prototype,
    timer: wp.array[float],
    # outputs
    rhs: wp.array[float],
    diag_inv: wp.array[float],
):
    """Right-hand side and Jacobi diagonal of the implicit Newmark step (beta = 1/4, gamma = 1/2; thesis eq.
    105-107) of the damped wave equation on the surface layer, ``M u'' = c0^2 K (u - s) + nu K u'`` (``K``: the
    pair sums of :func:`wave_pair`), for the rate ``y = u'(t + dt)``: ``(M - C K) y = M u' + sum_j K_ij [dt c0^2
    ((u_j - s_j) - (u_i - s_i)) + C (u'_j - u'_i)]``, ``C = dt^2 c0^2 / 4 + dt nu / 2`` (the thesis' C_i). The
    matrix is symmetric positive definite (M diagonal, K a graph Laplacian)."""
    i = wp.tid()
    bi = weight[i]
    if active[i] == 0 or bi <= 0.0:
        rhs[i] = 0.0
        diag_inv[i] = 1.0
        return
    dt = timer[1]
    c = 0.25 * dt * dt * c0 * c0 + 0.5 * dt * nu
    xi = x[i]
    pi = u[i] - source[i]
    acc = float(0.0)
    diag = mass[i]
    for k in range(nbr_n[i]):
        j = nbr[nbr_start[i] + k]
        if active[j] == 0:
            continue
        kij = wave_pair(xi, x[j], bi, weight[j], proto)
        if kij <= 0.0:
            continue
        acc += kij * (dt * c0 * c0 * ((u[j] - source[j]) - pi) + c * (u_dot[j] - u_dot[i]))
        diag += kij * c
    rhs[i] = mass[i] * u_dot[i] + acc
    diag_inv[i] = 1.0 / diag


@wp.kernel
def wave_matvec(
    x: wp.array[wp.vec3],
    nbr: wp.array[wp.int32],
    nbr_n: wp.array[wp.int32],
    nbr_start: wp.array[wp.int32],
    active: wp.array[wp.int32],
    weight: wp.array[float],
    mass: wp.array[float],
    c0: float,
    nu: float,
    proto: Prototype,
    timer: wp.array[float],
    p: wp.array[float],
    y: wp.array[float],
    alpha: float,
    beta: float,
    z: wp.array[float],
):
    """``z = alpha (M - C K) p + beta y`` (see :func:`wave_rhs`)."""
    i = wp.tid()
    bi = weight[i]
    acc = mass[i] * p[i]
    if active[i] != 0 and bi > 0.0:
        dt = timer[1]
        c = 0.25 * dt * dt * c0 * c0 + 0.5 * dt * nu
        xi = x[i]
        for k in range(nbr_n[i]):
            j = nbr[nbr_start[i] + k]
            if active[j] == 0:
                continue
            acc -= wave_pair(xi, x[j], bi, weight[j], proto) * c * (p[j] - p[i])
    z[i] = alpha * acc + beta * y[i]


@wp.kernel
def wave_commit(
    active: wp.array[wp.int32],
    weight: wp.array[float],
    y: wp.array[float],
    timer: wp.array[float],
    # outputs
    u: wp.array[float],
    u_dot: wp.array[float],
    init: wp.array[wp.int32],
):
    """``u(t + dt) = u + dt (u' + y) / 2`` (eq. 107 solved for u), ``u' = y``; a particle off the surface layer
    holds no wave (``u = u' = 0``: one that surfaces starts below its equilibrium ``s > 0`` and so launches a
    wave, the source of eq. 109)."""
    i = wp.tid()
    if i == 0:
        init[0] = 1
    if active[i] == 0:
        return
    if weight[i] <= 0.0:
        u[i] = 0.0
        u_dot[i] = 0.0
        return
    yi = y[i]
    u[i] = u[i] + 0.5 * timer[1] * (u_dot[i] + yi)
    u_dot[i] = yi


@wp.kernel
def wave_heights(
    active: wp.array[wp.int32],
    u: wp.array[float],
    source: wp.array[float],
    dx: float,
    dim: int,
    # outputs
    height: wp.array[float],
):
    """Radius change of each particle [m] from its wave density away from equilibrium, ``h = u - s``: thesis eq.
    (135)'s ``dr_i = r(rho (1 + h_i)) - r(rho)`` with ``r ~ rho^(-1/dim)`` to first order, ``dr = -r0 h / dim``,
    ``r0 = dx / 2`` (linear, so that waves superpose and a large one does not saturate)."""
    i = wp.tid()
    if active[i] == 0:
        height[i] = 0.0
        return
    height[i] = -0.5 * dx * (u[i] - source[i]) / float(dim)


@wp.kernel
def mesh_wave_displace(
    grid: wp.uint64,
    x: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    dr: wp.array[float],
    h: float,
    dim: int,
    delta: float,
    gamma: float,
    normals: wp.array[wp.vec3],
    # outputs
    verts: wp.array[wp.vec3],
):
    """Thesis eq. (135): move each surface-mesh vertex along its unit normal by ``delta sgn(a) |a|^gamma`` with
    ``a = sum_i dr_i W_li / sum_i W_li`` the kernel average of the particles' wave radius changes [m]."""
    l = wp.tid()
    p = verts[l]
    num = float(0.0)
    den = float(0.0)
    q = wp.hash_grid_query(grid, p, h)
    i = int(0)
    while wp.hash_grid_query_next(q, i):
        if active[i] == 0:
            continue
        w = cubic_kernel(wp.length(x[i] - p), h, dim)
        num += w * dr[i]
        den += w
    if den > 0.0:
        a = num / den
        n = normals[l]
        nl = wp.length(n)
        if nl > 0.0:
            verts[l] = p + delta * wp.sign(a) * wp.pow(wp.abs(a), gamma) * n / nl
