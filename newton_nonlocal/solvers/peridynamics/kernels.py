# SPDX-License-Identifier: Apache-2.0
"""Warp kernels of :class:`SolverProjectivePeridynamics` (He 2017, thesis ch. 5.3, eq. 110-116).

Notation, per particle ``i`` and bond ``b = (i -> j)`` of its horizon:

- ``xi = X_j - X_i`` the rest bond [m], ``r = |xi|``; ``Y = y_j - y_i`` the current bond;
- ``F_i = (sum_j V_j Y (x) xi) K_i^-1`` with ``K_i = sum_j V_j xi (x) xi`` (regularised), the nonlocal
  deformation gradient of the local step (thesis fig. 37), with inversion recovery (see :func:`local_step`);
- the energy of ``i``'s view of the bond (eq. 112, extended by the correction terms of
  :mod:`.calibration`) is ``V_i V_j / r^2 * a_i ||Y - t_i||^2`` with ``a_i = mu_i + lambda_i / 2 + kv_i + kd_i``
  and the target (eq. 114-115, the "directions" of the local step)

      t_i = (mu_i r Dir(F_i xi) + lambda_i / 2 r Dir(Y) + G_i xi) / a_i,   G_i = kv_i F_i / J^(1/3) + kd_i J^(1/3) R_i

- the global step (eq. 116) solves, with ``k_i = 2 V_i V_j a_i (1 + alpha_i / h) / r^2`` and the bond's damped
  target ``(t_i + alpha_i / h |Y_n| Dir(Y)) / (1 + alpha_i / h)`` (``Y_n`` the bond at the start of the step:
  a dashpot on the bond length, which never damps rigid motion):

      (m_i / h^2 + sum_j K_ij) y_i - sum_j K_ij y_j = m_i / h^2 y*_i - sum_j (k_i t~_i + k_j t~_j),  K_ij = k_i + k_j

  whose matrix is symmetric positive definite and constant while bonds and ``h`` are; ``j``'s view enters
  with ``t_j(-xi, -Y) = -t_j(xi, Y)``.
"""

from typing import Any

import warp as wp

from ...core.boundary import ShapeSet, shape_query, shape_slot, shape_span, sweep_shape
from ...core.neighbors import cell_bucket, cell_of

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

# stats slots
ST_NAN, ST_INVERTED, ST_ITER, ST_CONTACTS, ST_UPDATE, ST_SUBSTEPS, ST_PLASTIC, ST_BROKEN = 0, 1, 2, 3, 4, 5, 6, 7
# iteration scalars: 0 iteration k, 1 omega, 2 max update of the last iteration [m]
SC_K, SC_OMEGA, SC_UPDATE = 0, 1, 2

FRICTION_BAND = wp.constant(1.25)
# a free body's contact patch sticks as a whole while the body's tangential load is inside the friction cone and
# larger than this fraction of it (a body loaded tangentially as a whole: a slope, a push); below it (at rest on
# flat ground, a column spreading on its base) each particle decides alone (see local_step)
HOLD_FRACTION = wp.constant(0.1)
"""A particle within this many radii of a shape is in its contact patch for friction (the patch of a resting
elastic block is its bottom layer)."""




@wp.func
def safe_dir(v: wp.vec3, fallback: wp.vec3) -> wp.vec3:
    l = wp.length(v)
    if l > 1.0e-12:
        return v / l
    return fallback


@wp.func
def bond_target(F: wp.mat33, G: wp.mat33, coef: wp.vec4, xi: wp.vec3, r: float, Y: wp.vec3) -> wp.vec3:
    """``a t`` of one view of a bond (un-normalised target, see module doc); ``coef = (mu, lambda, kv, kd)``."""
    fallback = xi / r
    dy = safe_dir(Y, fallback)
    dstar = safe_dir(F * xi, dy)
    return coef[0] * r * dstar + 0.5 * coef[1] * r * dy + G * xi


@wp.func
def rotation_svd(F: wp.mat33):
    """Rotation-variant SVD ``F = U diag(s) V^T`` with ``det U = det V = 1`` (a reflection shows as a negative
    ``s[2]``); shared by the local step's inversion recovery and the plastic return mapping."""
    U = wp.mat33()
    s = wp.vec3()
    V = wp.mat33()
    wp.svd3(F, U, s, V)
    if wp.determinant(U) < 0.0:
        U = U * wp.diag(wp.vec3(1.0, 1.0, -1.0))
        s = wp.vec3(s[0], s[1], -s[2])
    if wp.determinant(V) < 0.0:
        V = V * wp.diag(wp.vec3(1.0, 1.0, -1.0))
        s = wp.vec3(s[0], s[1], -s[2])
    return U, s, V


@wp.func
def nonlocal_gradient(y_buf: wp.array2d[wp.vec3], c: int, i: int, bond_start: wp.array[wp.int32],
                      bond_j: wp.array[wp.int32], bond_xi: wp.array[wp.vec3], vol: wp.array[float],
                      kinv: wp.array[wp.mat33]) -> wp.mat33:
    """``F_i = (sum_j V_j (y_j - y_i) (x) xi_ij) K_i^-1`` of the iterate ``y_buf[c]`` (broken bonds point to ``i``
    and add nothing); shared by the local step and the plastic return mapping."""
    yi = y_buf[c, i]
    A = wp.mat33(0.0)
    for b in range(bond_start[i], bond_start[i + 1]):
        j = bond_j[b]
        A += vol[j] * wp.outer(y_buf[c, j] - yi, bond_xi[b])
    return A * kinv[i]


@wp.func
def coef_sum(coef: wp.vec4) -> float:
    return coef[0] + 0.5 * coef[1] + coef[2] + coef[3]


@wp.kernel
def count_bonds(
    grid: wp.uint64,
    rest: wp.array[wp.vec3],
    world: wp.array[wp.int32],
    body: wp.array[wp.int32],
    horizon: wp.array[float],
    active: wp.array[wp.int32],
    max_horizon: float,
    count: wp.array[wp.int32],
):
    """Bonds of ``i``: active particles of the same world and body within ``max(delta_i, delta_j)`` [m] at rest."""
    i = wp.tid()
    n = int(0)
    if active[i] != 0:
        xi = rest[i]
        q = wp.hash_grid_query(grid, xi, max_horizon, world[i])
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            if j == i or active[j] == 0 or body[j] != body[i]:
                continue
            d = wp.max(horizon[i], horizon[j])
            if wp.length_sq(rest[j] - xi) <= d * d:
                n += 1
    count[i] = n


@wp.kernel
def fill_bonds(
    grid: wp.uint64,
    rest: wp.array[wp.vec3],
    world: wp.array[wp.int32],
    body: wp.array[wp.int32],
    horizon: wp.array[float],
    active: wp.array[wp.int32],
    max_horizon: float,
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
):
    i = wp.tid()
    if active[i] == 0:
        return
    n = bond_start[i]
    xi = rest[i]
    q = wp.hash_grid_query(grid, xi, max_horizon, world[i])
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        if j == i or active[j] == 0 or body[j] != body[i]:
            continue
        d = wp.max(horizon[i], horizon[j])
        if wp.length_sq(rest[j] - xi) <= d * d:
            bond_j[n] = j
            n += 1


@wp.func
def shape_inverse(K: wp.mat33, regularization: float) -> wp.mat33:
    """``K^-1`` of a shape matrix, Tikhonov-regularised by ``e = regularization`` x its trace (shells and rods have
    a rank-deficient ``K``) and refined once (iterated Tikhonov, ``R (2 - K R)`` with ``R = (K + e)^-1``: each
    eigenvalue ``k`` of ``K`` maps to ``(k + 2 e) / (k + e)^2``, i.e. ``1 / k`` to second order in ``e / k`` where
    bonds span a direction, and stays bounded (``2 / e``) where none does). Inverted in units of its trace (det(K) ~
    dx^15 underflows float32 at millimetre spacing); 0 for an empty neighbourhood. Shared by the rest shape matrices
    and the granular renewal.

    The plain regularised inverse made ``F`` of the rest state ``K (K + e)^-1 ~ (1 - 3e-4) 1`` rather than the
    identity: harmless for the elastic targets (directions), but the plastic return mapping read it as a uniform
    compression of ~260 Pa for sand (E = 3.5e5 Pa), a confinement that let a cohesionless column stand
    (2026-12-15, docs/peridynamics.md)."""
    tr = K[0, 0] + K[1, 1] + K[2, 2]
    if tr > 0.0:
        I = wp.identity(n=3, dtype=float)
        Kn = K / tr
        R = wp.inverse(Kn + regularization * I)
        return (R * (2.0 * I - Kn * R)) / tr
    return wp.mat33(0.0)


@wp.kernel
def shape_matrices(
    rest: wp.array[wp.vec3],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    vol: wp.array[float],
    regularization: float,
    bond_xi: wp.array[wp.vec3],
    kinv: wp.array[wp.mat33],
    w0: wp.array[float],
):
    """Rest bonds ``xi`` from the rest positions, ``K_i^-1`` (Tikhonov-regularised: shells and rods have a
    rank-deficient ``K``; the regulariser only affects directions no bond spans) and ``W0_i = sum_j V_j``."""
    i = wp.tid()
    K = wp.mat33(0.0)
    s = float(0.0)
    for b in range(bond_start[i], bond_start[i + 1]):
        j = bond_j[b]
        xi = rest[j] - rest[i]
        bond_xi[b] = xi
        K += vol[j] * wp.outer(xi, xi)
        s += vol[j]
    kinv[i] = shape_inverse(K, regularization)
    w0[i] = s


@wp.kernel
def predict(
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    f: wp.array[wp.vec3],
    inv_mass: wp.array[float],
    world: wp.array[wp.int32],
    gravity: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    attach_body: wp.array[wp.int32],
    attach_offset: wp.array[wp.vec3],
    body_q: wp.array[wp.transform],
    use_attach: int,
    timer: wp.array[float],
    x_n: wp.array[wp.vec3],
    y_star: wp.array[wp.vec3],
    y0: wp.array[wp.vec3],
):
    """Inertial prediction ``y* = x + h v + h^2 (g + f/m)``; the iterations start from ``x + h v`` so that a
    static equilibrium is a fixed point of the step at any iteration count. Kinematic particles (mass 0) move
    with their velocity; attached ones follow their body (``body_q`` of the step's input state)."""
    i = wp.tid()
    h = timer[1]
    xi = x[i]
    x_n[i] = xi
    if active[i] == 0:
        y_star[i] = xi
        y0[i] = xi
        return
    p = xi + h * v[i]
    if use_attach != 0:
        b = attach_body[i]
        if b >= 0:
            p = wp.transform_point(body_q[b], attach_offset[i])
            y_star[i] = p
            y0[i] = p
            return
    w = world[i]
    if w < 0:
        w = 0
    im = inv_mass[i]
    y0[i] = p
    if im > 0.0:
        y_star[i] = p + h * h * (gravity[w] + f[i] * im)
    else:
        y_star[i] = p


@wp.func
def own_diagonal(i: int, mass: wp.array[float], inv_h: float, bond_start: wp.array[wp.int32],
                 bond_j: wp.array[wp.int32], bond_xi: wp.array[wp.vec3], vol: wp.array[float],
                 coef: wp.array[wp.vec4], damp: wp.array[float]) -> float:
    """Particle ``i``'s own diagonal of the global matrix, ``m/h^2 + sum_j K_ij`` (bonds and their damping)
    [N/m]: the scale of its contact penalties."""
    diag = mass[i] * inv_h * inv_h
    cf = coef[i]
    for b in range(bond_start[i], bond_start[i + 1]):
        j = bond_j[b]
        if j == i:  # broken bond
            continue
        r = wp.length(bond_xi[b])
        w = 2.0 * vol[i] * vol[j] / (r * r)
        diag += w * (coef_sum(cf) * (1.0 + damp[i] * inv_h) + coef_sum(coef[j]) * (1.0 + damp[j] * inv_h))
    return diag


@wp.kernel
def local_step(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    kinv: wp.array[wp.mat33],
    kind: wp.array[wp.int32],
    coef: wp.array[wp.vec4],
    active: wp.array[wp.int32],
    floor: float,
    x_n: wp.array[wp.vec3],
    mass: wp.array[float],
    inv_mass: wp.array[float],
    collide: wp.array[wp.int32],
    radius: wp.array[float],
    world: wp.array[wp.int32],
    damp: wp.array[float],
    shapes: ShapeSet,
    eps: float,
    timer: wp.array[float],
    contact_weight: float,
    contact_margin: float,
    fp: wp.array[wp.mat33],
    plastic: int,
    couple: int,
    body_mass: wp.array[float],
    body: wp.array[wp.int32],
    coarse: int,
    fric: wp.array[float],
    y_star: wp.array[wp.vec3],
    f_load: wp.array[wp.vec3],
    f_count: wp.array[wp.vec3],
    f_free: wp.array[wp.int32],
    f_slots: int,
    F_out: wp.array[wp.mat33],
    G_out: wp.array[wp.mat33],
    c_target: wp.array[wp.vec3],
    c_weight: wp.array[float],
    c_normal: wp.array[wp.vec3],
    c_tw: wp.array[float],
    c_force: wp.array[wp.vec3],
    coarse_skip: wp.array[wp.int32],
    stats: wp.array[float],
):
    """Local step: ``F_i`` from the current iterate ``y_buf[k % 3]``, inversion recovery, ``G_i``, and the contact
    projections: a particle whose path from ``x_n`` to its iterate enters a solid gets the projective constraint
    ``w/2 |y - p|^2`` with ``p`` its first point of contact on that path moved out to ``radius`` clearance, and
    ``w = contact_weight x`` its own diagonal (``m/h^2 + sum_j K_ij``); a particle within ``radius (1 +
    contact_margin)`` keeps its constraint (resting contact stays engaged: used with the coarse correction). Contact is thereby part of the global
    solve: a stiff body is stopped as a whole instead of having its contact layer flattened by a projection.
    With ``couple`` (the body reaction runs), shapes of dynamic bodies are left to :func:`finalize`: its
    projection is what the body feels back, exactly and only pushing (a global-step constraint is bilateral, and
    its force ``w (p - y)`` at an unconverged iterate is noise of either sign, measured +-30x a resting box's
    weight per particle).

    Inversion recovery (thesis text after eq. 116): the thesis swaps two rows of ``F`` when ``det F < 0``.
    We use the rotation-variant SVD ``F = U diag(s) V^T`` (det U = det V = 1) and clamp every singular value
    to at least ``floor`` - a reflected (s3 < 0) or fully flattened (s3 ~ 0) neighbourhood then gets targets
    that point out of the flat configuration, on the side that restores its orientation. Done for solids and
    rods (full-rank ``K``); shells have no thickness direction to invert.
    """
    i = wp.tid()
    h = timer[1]
    if active[i] == 0:
        return
    c = int(scal[SC_K]) % 3
    yi = y_buf[c, i]
    F = nonlocal_gradient(y_buf, c, i, bond_start, bond_j, bond_xi, vol, kinv)
    if plastic != 0:
        F = F * wp.inverse(fp[i])
    cf = coef[i]
    G = wp.mat33(0.0)
    if kind[i] != 2:
        U, s, V = rotation_svd(F)
        if s[2] < 0.0 or s[1] < 0.0 or s[0] < 0.0:
            wp.atomic_add(stats, ST_INVERTED, 1.0)
        s = wp.vec3(wp.max(s[0], floor), wp.max(s[1], floor), wp.max(s[2], floor))
        F = U * wp.diag(s) * wp.transpose(V)
        if cf[2] > 0.0 or cf[3] > 0.0:
            J = s[0] * s[1] * s[2]
            j3 = wp.pow(J, 1.0 / 3.0)
            G = (cf[2] / j3) * F + (cf[3] * j3) * (U * wp.transpose(V))
    F_out[i] = F
    G_out[i] = G
    cw = float(0.0)
    ct = yi
    cn = wp.vec3(0.0)
    ctw = float(0.0)
    cfo = wp.vec3(0.0)
    x0 = x_n[i]
    vsc = wp.vec3(0.0)
    touch = int(0)
    ri = radius[i]
    wi = world[i]
    if collide[i] != 0 and inv_mass[i] > 0.0 and shapes.count > 0:
        reach = wp.length(yi - x0) + ri
        for kk in range(shape_span(shapes, wi)):
            k = shape_slot(shapes, wi, kk)
            if couple != 0 and dynamic_shape(shapes, body_mass, k) >= 0:
                # pushed by a dynamic body in the finalize pass, which the coarse correction cannot see
                if coarse != 0:
                    hd, dd, nd, vd = shape_query(shapes, k, x0, wi, reach + ri, eps)
                    if hd != 0:
                        coarse_skip[body[i]] = 1
                continue
            hit0, d0, n0, vs0 = shape_query(shapes, k, x0, wi, reach, eps)
            if hit0 == 0:
                continue
            p = sweep_shape(shapes, k, x0, ct, wi, reach, ri, eps)
            hit, d, n, vs = shape_query(shapes, k, p, wi, ri, eps)
            if hit != 0 and d < ri * (1.0 + contact_margin):
                p = p + wp.max(ri - d, 0.0) * n
                cw = 1.0
                cn = n
                vsc = vs
                touch = 1
            elif wp.length_sq(p - ct) > 0.0:
                cw = 1.0
                cn = wp.normalize(p - ct)
                touch = 0
            ct = p
        # friction: a particle within FRICTION_BAND radii of a static or kinematic shape is in the contact patch,
        # engaged in the normal constraint or not (a resting particle at exactly its clearance is engaged every
        # other iteration, which took 5 of 25 contacts of a sliding block out of the friction; measured)
        fri = int(0)
        if fric[i] > 0.0 and f_slots > 0 and collide[i] != 0 and inv_mass[i] > 0.0:
            if touch != 0:
                fri = 1
            else:
                for kk in range(shape_span(shapes, wi)):
                    k = shape_slot(shapes, wi, kk)
                    if couple != 0 and dynamic_shape(shapes, body_mass, k) >= 0:
                        continue
                    hf, df, nf, vf = shape_query(shapes, k, yi, wi, ri * FRICTION_BAND, eps)
                    if hf != 0:
                        fri = 1
                        if cw == 0.0:
                            cn = nf
                            ct = yi
                        vsc = vf
                        break
        if cw > 0.0 or fri != 0:
            inv_h = 1.0 / h
            wc = contact_weight * own_diagonal(i, mass, inv_h, bond_start, bond_j, bond_xi, vol, coef, damp)
            if cw > 0.0:
                cw = wc
            if fri != 0:
                lam = float(0.0)
                hold = int(-1)
                b = body[i]
                k0 = b * f_slots
                # the body's contact particles counted along this particle's normal (sum of their normals . n):
                # on a floor between walls only the floor's particles share the floor's load (counting every
                # particle in a band diluted it, and a cut against a back wall slid on its rough floor, measured)
                na = wp.dot(f_count[k0], cn)
                if f_free[b] != 0 and na >= 0.5:
                    # the body's contact load of the last substep, shared by its contact particles
                    fl = f_load[k0]
                    fn = wp.max(0.0, wp.dot(fl, cn))
                    lam = fn / na
                    # sticking particles keep sticking while the body's tangential load is inside the cone (and
                    # above HOLD_FRACTION of it): decided per particle from its penalty force, which a truncated
                    # iteration makes noise (~1e3 x the weight), a block on a 20 degree slope with mu = 0.6 crept
                    # and tipped. Always held instead, a patch never slips in part: a phi = 0 column at its critical
                    # height on a mu = 0.8 floor stood at 0.89 H0 (cg, converged; 0.62 per particle, 0.60 on a
                    # frictionless floor) and six plastic, granular and viscoelastic flow tests failed (2026-12-24)
                    ft = wp.length(fl - wp.dot(fl, cn) * cn)
                    if ft > HOLD_FRACTION * fric[i] * fn:
                        hold = int(ft <= fric[i] * fn)
                else:
                    # kinematic or attached particles carry part of the load, and a free body without a measured
                    # load (its first substep in contact) gets at least this: the particle's own blocked motion
                    lam = mass[i] * inv_h * inv_h * wp.max(0.0, -wp.dot(y_star[i] - x0 - h * vsc, cn))
                ct, ctw, cfo = contact_friction(wc, cn, ct, yi, x0 + h * vsc, fric[i], lam, c_tw[i], c_force[i],
                                                hold)
    c_target[i] = ct
    c_weight[i] = cw
    c_normal[i] = cn
    if f_slots > 0:  # friction arrays are one entry long without friction (nothing written, reads give 0)
        c_force[i] = cfo
    if c_tw.shape[0] == c_weight.shape[0]:  # also kept for body-body friction in the solve (body_contact_targets)
        c_tw[i] = ctw


@wp.func
def bond_rhs(
    i: int,
    j: int,
    xi: wp.vec3,
    Y: wp.vec3,
    Yn: wp.vec3,
    vol: wp.array[float],
    coef: wp.array[wp.vec4],
    damp: wp.array[float],
    F: wp.array[wp.mat33],
    G: wp.array[wp.mat33],
    inv_h: float,
    fp: wp.array[wp.mat33],
    plastic: int,
):
    """``(K_ij, k_i t~_i + k_j t~_j)`` of one bond seen from ``i`` (see module doc). With plasticity each view
    sees the bond in its own plastic reference ``F_p xi`` (target direction and length); the weight keeps the
    rest length, so the matrix is unchanged."""
    r = wp.length(xi)
    w = 2.0 * vol[i] * vol[j] / (r * r)
    xi_i = xi
    xi_j = xi
    if plastic != 0:
        xi_i = fp[i] * xi
        xi_j = fp[j] * xi
    ci = coef[i]
    cj = coef[j]
    ai = coef_sum(ci) * w
    aj = coef_sum(cj) * w
    di = damp[i] * inv_h
    dj = damp[j] * inv_h
    # damping acts on the rate of change of the bond length only (a dashpot along the bond), so rigid
    # translation and rotation are never damped
    ti = bond_target(F[i], G[i], ci, xi_i, wp.length(xi_i), Y) * w
    tj = bond_target(F[j], G[j], cj, xi_j, wp.length(xi_j), Y) * w
    if di > 0.0 or dj > 0.0:
        yn = wp.length(Yn) * safe_dir(Y, xi / r)
        ti += (ai * di) * yn
        tj += (aj * dj) * yn
    return ai * (1.0 + di) + aj * (1.0 + dj), ti + tj


@wp.func
def contact_force(cw: float, ctw: float, n: wp.vec3, f: wp.vec3, d: wp.vec3) -> wp.vec3:
    """Force of a particle's contact terms at ``y``, with ``d = p - y`` (``p``: the contact target): the normal
    penalty ``cw (n . d) n`` (the constraint ``cw/2 (n . (y - p))^2``: it never holds a particle back
    tangentially), the sticking penalty ``ctw (d - (n . d) n)`` and the sliding friction force ``f`` (one of the
    two is zero; :func:`contact_friction`) [N]."""
    dn = wp.dot(n, d) * n
    return cw * dn + ctw * (d - dn) + f


@wp.func
def contact_diag(cw: float, ctw: float, n: wp.vec3) -> wp.vec3:
    """Diagonal of the contact terms' matrix ``cw n n^T + ctw (I - n n^T)``, per axis."""
    nn = wp.cw_mul(n, n)
    return cw * nn + ctw * (wp.vec3(1.0) - nn)


@wp.func
def contact_matrix(cw: float, ctw: float, n: wp.vec3) -> wp.mat33:
    """The contact terms' matrix ``cw n n^T + ctw (I - n n^T)``."""
    nn = wp.outer(n, n)
    return cw * nn + ctw * (wp.identity(n=3, dtype=float) - nn)


@wp.func
def contact_solve(diag: float, cw: float, ctw: float, n: wp.vec3, f: wp.vec3, rhs: wp.vec3,
                  p: wp.vec3) -> wp.vec3:
    """``y`` with ``(diag I + cw n n^T + ctw (I - n n^T)) y = rhs + contact_force(cw, ctw, n, f, p)``
    (Sherman-Morrison; ``|n| = 1`` or ``cw = ctw = 0``)."""
    b = rhs + contact_force(cw, ctw, n, f, p)
    a = diag + ctw
    return (b - ((cw - ctw) / (diag + cw) * wp.dot(n, b)) * n) / a


@wp.func
def friction_entry(a: wp.array[Any], i: int):
    """``a[i]`` of a per-particle friction array (contact tangential weight, sliding force), or ``a[0]`` (zero)
    where the solver runs without friction and keeps the array one entry long (promise: absent effects allocate
    nothing)."""
    return a[wp.min(i, a.shape[0] - 1)]


@wp.func
def contact_friction(w: float, n: wp.vec3, p: wp.vec3, y: wp.vec3, stick: wp.vec3, mu: float, lam: float,
                     was_stuck: float, f_prev: wp.vec3, hold: int):
    """Coulomb friction inside the solve for a particle at iterate ``y`` in a shape's contact patch (normal ``n``,
    target ``p``; ``stick``: where it would be had it moved with the shape, ``x_n + h v_shape``) under the normal
    force ``lam`` [N] (the caller passes the body's load: the contact penalty's own force ``w n . (p - y)`` is no
    estimate of it, in a stiff body ``w`` is ~10x the bond stiffness and turns the iterate's error into forces
    ~1e4 x the weight, measured).

    An active set with memory, re-decided at every local step: a sticking particle (``was_stuck``) keeps sticking
    while ``hold`` is 1 (its body's measured load is inside the cone; 0: it slides; -1: no body load, then while its
    sticking penalty ``w |slip_t|`` is within ``mu lam``); a sliding one sticks once its slip has turned
    past the sticking point (``slip_t . f_prev > 0``: the friction force ``f_prev`` overshot) or is within the cone.
    Sticking: the target takes the tangential part of ``stick``, tangential weight ``w``. Sliding: the force ``-mu
    lam slip_t / |slip_t|``, weight 0 (a bang-bang choice at every iterate instead, by the cone test alone, dithered
    a block at rest at +-0.04 m/s, measured). Returns ``(target, tangential weight, force)``."""
    slip = y - stick
    st = slip - wp.dot(slip, n) * n
    lt = wp.length(st)
    stuck = w * lt <= mu * lam
    if was_stuck != 0.0 and hold >= 0:
        stuck = hold != 0
    if was_stuck == 0.0 and wp.dot(st, f_prev) > 0.0:
        stuck = True
    if stuck or lt <= 0.0:
        dp = stick - p
        return p + dp - wp.dot(dp, n) * n, w, wp.vec3(0.0)
    return p, 0.0, (-mu * lam / lt) * st


@wp.kernel
def jacobi_step(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    x_n: wp.array[wp.vec3],
    y_star: wp.array[wp.vec3],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    coef: wp.array[wp.vec4],
    damp: wp.array[float],
    F: wp.array[wp.mat33],
    G: wp.array[wp.mat33],
    c_target: wp.array[wp.vec3],
    c_weight: wp.array[float],
    c_normal: wp.array[wp.vec3],
    c_tw: wp.array[float],
    c_force: wp.array[wp.vec3],
    mass: wp.array[float],
    inv_mass: wp.array[float],
    active: wp.array[wp.int32],
    timer: wp.array[float],
    fp: wp.array[wp.mat33],
    plastic: int,
    gamma: float,
    stats: wp.array[float],
):
    """One Jacobi sweep of the global step (eq. 116) from ``y_buf[k % 3]`` into ``y_buf[(k+1) % 3]``, with the
    Chebyshev semi-iterative acceleration of Wang 2015 (``omega`` in ``scal``; 1 = plain Jacobi):
    ``y_next = omega (gamma (y_hat - y_k) + y_k - y_prev) + y_prev``; contacts enter as the constraints of the
    local step."""
    i = wp.tid()
    h = timer[1]
    k = int(scal[SC_K])
    c = k % 3
    p = (k + 2) % 3
    nx = (k + 1) % 3
    yi = y_buf[c, i]
    if active[i] == 0 or inv_mass[i] == 0.0:
        y_buf[nx, i] = yi
        return
    inv_h = 1.0 / h
    m_h2 = mass[i] * inv_h * inv_h
    diag = m_h2
    rhs = m_h2 * y_star[i]
    xni = x_n[i]
    for b in range(bond_start[i], bond_start[i + 1]):
        j = bond_j[b]
        if j == i:  # broken bond
            continue
        yj = y_buf[c, j]
        Kij, t = bond_rhs(i, j, bond_xi[b], yj - yi, x_n[j] - xni, vol, coef, damp, F, G, inv_h, fp, plastic)
        diag += Kij
        rhs += Kij * yj - t
    y_hat = contact_solve(diag, c_weight[i], friction_entry(c_tw, i), c_normal[i], friction_entry(c_force, i), rhs,
                          c_target[i])
    omega = scal[SC_OMEGA]
    y_new = omega * (gamma * (y_hat - yi) + yi - y_buf[p, i]) + y_buf[p, i]
    if not (wp.isfinite(y_new[0]) and wp.isfinite(y_new[1]) and wp.isfinite(y_new[2])):
        wp.atomic_add(stats, ST_NAN, 1.0)
    wp.atomic_max(scal, SC_UPDATE, wp.length(y_new - yi))
    y_buf[nx, i] = y_new


@wp.kernel
def next_iteration(scal: wp.array[float], rho: float, cheb_start: int, use_cheb: int, max_iter: int,
                   tol: float, stats: wp.array[float], flag: wp.array[wp.int32]):
    """Advance the iteration counter and the Chebyshev weight; stop at ``max_iter`` or when the largest update
    of the last sweep is below ``tol`` [m] (0: never early)."""
    k = scal[SC_K] + 1.0
    scal[SC_K] = k
    stats[ST_ITER] = stats[ST_ITER] + 1.0
    stats[ST_UPDATE] = scal[SC_UPDATE]
    # omega for the next sweep (index k)
    kk = int(k)
    om = float(1.0)
    if use_cheb != 0 and kk >= cheb_start:
        if kk == cheb_start:
            om = 2.0 / (2.0 - rho * rho)
        else:
            om = 4.0 / (4.0 - rho * rho * scal[SC_OMEGA])
    scal[SC_OMEGA] = om
    go = int(1)
    if kk >= max_iter:
        go = 0
    if tol > 0.0 and scal[SC_UPDATE] < tol:
        go = 0
    scal[SC_UPDATE] = 0.0
    flag[0] = go


@wp.kernel
def start_iterations(y0: wp.array[wp.vec3], scal: wp.array[float], y_buf: wp.array2d[wp.vec3]):
    i = wp.tid()
    y_buf[0, i] = y0[i]
    y_buf[2, i] = y0[i]
    if i == 0:
        scal[SC_K] = 0.0
        scal[SC_OMEGA] = 1.0
        scal[SC_UPDATE] = 0.0


@wp.kernel
def self_contact(
    head: wp.array[wp.int32],
    nxt: wp.array[wp.int32],
    mask: int,
    inv_cell: float,
    y_in: wp.array[wp.vec3],
    x_n: wp.array[wp.vec3],
    body: wp.array[wp.int32],
    active: wp.array[wp.int32],
    collide: wp.array[wp.int32],
    inv_mass: wp.array[float],
    radius: wp.array[float],
    fric: wp.array[float],
    world: wp.array[wp.int32],
    max_radius: float,
    stats: wp.array[float],
    coarse: int,
    y_out: wp.array[wp.vec3],
    body_contact: wp.array[wp.int32],
    pen_max: wp.array[float],
):
    """Contact between particles of different bodies (position-based, Jacobi-averaged, with Coulomb friction
    on the relative tangential displacement of the step). ``pen_max[0]``: largest penetration met, in units of the
    pair's radius sum (read by :func:`contact_continue`)."""
    i = wp.tid()
    yi = y_in[i]
    if active[i] == 0 or collide[i] == 0 or inv_mass[i] == 0.0:
        y_out[i] = yi
        return
    dsum = wp.vec3(0.0)
    cnt = int(0)
    wi_ = world[i]
    ci = cell_of(yi, inv_cell)
    for c3 in range(27):
        c = wp.vec3i(ci[0] + c3 % 3 - 1, ci[1] + (c3 // 3) % 3 - 1, ci[2] + c3 // 9 - 1)
        j = head[cell_bucket(c, wi_, mask)]
        while j >= 0:
            jn = nxt[j]
            cj = cell_of(y_in[j], inv_cell)
            ok = cj[0] == c[0] and cj[1] == c[1] and cj[2] == c[2] and world[j] == wi_
            if not ok or j == i or body[j] == body[i] or active[j] == 0 or collide[j] == 0:
                j = jn
                continue
            dvec = yi - y_in[j]
            d = wp.length(dvec)
            rr = radius[i] + radius[j]
            if d >= rr or d < 1.0e-12:
                j = jn
                continue
            n = dvec / d
            wp.atomic_max(pen_max, 0, (rr - d) / rr)
            wi = inv_mass[i]
            wj = inv_mass[j]
            share = wi / (wi + wj)
            pen = (rr - d) * share
            dn = pen * n
            # friction: relative tangential motion over the step
            rel = (yi - x_n[i]) - (y_in[j] - x_n[j])
            rt = rel - wp.dot(rel, n) * n
            lt = wp.length(rt)
            mu = 0.5 * (fric[i] + fric[j])
            if lt > 1.0e-12:
                dn = dn - wp.min(1.0, mu * pen / lt) * share * rt
            dsum += dn
            cnt += 1
            j = jn
    if cnt > 0:
        wp.atomic_add(stats, ST_CONTACTS, float(cnt))
        if coarse != 0:
            body_contact[body[i]] = 1
        y_out[i] = yi + dsum / float(cnt)
    else:
        y_out[i] = yi


COARSE_BAND = wp.constant(0.25)
"""Bodies closer than ``1 + COARSE_BAND`` radius sums to another body skip the coarse correction
(:func:`body_contact_targets`)."""


@wp.kernel
def body_contact_targets(
    head: wp.array[wp.int32],
    nxt: wp.array[wp.int32],
    mask: int,
    inv_cell: float,
    y: wp.array[wp.vec3],
    x_n: wp.array[wp.vec3],
    body: wp.array[wp.int32],
    active: wp.array[wp.int32],
    collide: wp.array[wp.int32],
    inv_mass: wp.array[float],
    mass: wp.array[float],
    radius: wp.array[float],
    fric: wp.array[float],
    world: wp.array[wp.int32],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    coef: wp.array[wp.vec4],
    damp: wp.array[float],
    timer: wp.array[float],
    contact_weight: float,
    c_force: wp.array[wp.vec3],
    coarse: int,
    c_target: wp.array[wp.vec3],
    c_weight: wp.array[float],
    c_normal: wp.array[wp.vec3],
    c_tw: wp.array[float],
    body_contact: wp.array[wp.int32],
    bc_flag: wp.array[wp.int32],
):
    """Body-body contact inside the solve (after :func:`local_step`, at the current iterate ``y``). A particle
    overlapping particles of other bodies gets the constraint ``w/2 |y - p|^2``, ``w = contact_weight x`` its own
    diagonal, in the slot of a shape contact (normal weight ``c_weight`` = sticking weight ``c_tw`` = ``w``):

    - normal part ``d_n``: the sum over its overlapping pairs of its inverse-mass share of the overlap along the
      pair's normal, cut to the largest single share (a flat patch of several pairs pushes no further than one;
      opposed pairs cancel); ``n = d_n / |d_n|``;
    - tangential part ``d_t``: per pair, minus its share of the pair's relative tangential motion over the step,
      cut to ``mu`` times its normal share (Coulomb's cone on the penalty forces, which share the weight), summed
      and cut to the largest pair's;
    - ``p = y + d_n + d_t``.

    The other particle of each pair gets the mirror constraint from its own walk, so that the solve moves both bodies
    apart against their elasticity and inertia; the passes of :func:`self_contact` after the solve remove what
    overlap is left. A particle that already holds a shape contact (or shape friction) keeps that one. ``c_tw`` is
    one entry long when the solver has no friction arrays: then the contact is frictionless here. ``bc_flag[i]``: 1
where this kernel set the slot (read by :func:`friction_load_solve`).

    With ``coarse``, a body within ``COARSE_BAND`` radius sums of another body skips the coarse translation
    correction for the rest of the substep (``body_contact``, read by :func:`momentum_fix`): the correction shifts
    each body alone against its residual, and two bodies pressed together were both shifted into each other's
    contact every sweep (a stiff block on a soft one crept 3 cm a second, measured); flagged only while they
    overlapped, a resting block was shifted into the other in the first sweep of each substep and bounced."""
    i = wp.tid()
    has_tw = c_tw.shape[0] == y.shape[0]
    bc_flag[i] = 0
    if active[i] == 0 or collide[i] == 0 or inv_mass[i] == 0.0:
        return
    if c_weight[i] > 0.0 or friction_entry(c_tw, i) > 0.0 or wp.length_sq(friction_entry(c_force, i)) > 0.0:
        return
    yi = y[i]
    mi = yi - x_n[i]
    d_n = wp.vec3(0.0)
    d_t = wp.vec3(0.0)
    n_max = float(0.0)
    t_max = float(0.0)
    near = int(0)
    wi_ = world[i]
    ci = cell_of(yi, inv_cell)
    for c3 in range(27):
        c = wp.vec3i(ci[0] + c3 % 3 - 1, ci[1] + (c3 // 3) % 3 - 1, ci[2] + c3 // 9 - 1)
        j = head[cell_bucket(c, wi_, mask)]
        while j >= 0:
            jn = nxt[j]
            cj = cell_of(y[j], inv_cell)
            ok = cj[0] == c[0] and cj[1] == c[1] and cj[2] == c[2] and world[j] == wi_
            if not ok or j == i or body[j] == body[i] or active[j] == 0 or collide[j] == 0:
                j = jn
                continue
            dvec = yi - y[j]
            d = wp.length(dvec)
            rr = radius[i] + radius[j]
            if d < rr * (1.0 + COARSE_BAND):
                near = 1
            if d >= rr or d < 1.0e-12:
                j = jn
                continue
            nij = dvec / d
            share = inv_mass[i] / (inv_mass[i] + inv_mass[j])
            pen = (rr - d) * share
            d_n += pen * nij
            n_max = wp.max(n_max, pen)
            rel = mi - (y[j] - x_n[j])
            rt = (rel - wp.dot(rel, nij) * nij) * share
            lt = wp.length(rt)
            if lt > 1.0e-12:
                mu = 0.5 * (fric[i] + fric[j])
                dt = wp.min(1.0, mu * pen / lt) * rt
                d_t -= dt
                t_max = wp.max(t_max, wp.length(dt))
            j = jn
    if coarse != 0 and near != 0:
        body_contact[body[i]] = 1
    L = wp.length(d_n)
    if L < 1.0e-12:
        return
    n = d_n / L
    T = wp.length(d_t)
    if T > t_max:
        d_t = d_t * (t_max / T)
    w = contact_weight * own_diagonal(i, mass, 1.0 / timer[1], bond_start, bond_j, bond_xi, vol, coef, damp)
    c_target[i] = yi + wp.min(L, n_max) * n + d_t
    c_weight[i] = w
    c_normal[i] = n
    bc_flag[i] = 1
    if has_tw:
        c_tw[i] = w


@wp.kernel
def contact_continue(pen_max: wp.array[float], passes: wp.array[wp.int32], max_passes: int, tolerance: float,
                     flag: wp.array[wp.int32]):
    """After a body-body contact pass: another one while a pair still overlaps by more than ``tolerance`` of its
    radius sum and fewer than ``max_passes`` ran this substep (``passes[0]``; ``passes[1]`` counts the step's)."""
    passes[0] = passes[0] + 1
    passes[1] = passes[1] + 1
    if pen_max[0] > tolerance and passes[0] < max_passes:
        flag[0] = 1
    else:
        flag[0] = 0
    pen_max[0] = 0.0


@wp.func
def dynamic_shape(shapes: ShapeSet, body_mass: wp.array[float], k: int) -> int:
    """Body index of collider ``k`` if it belongs to a body with mass, else -1."""
    b = shapes.body[shapes.ids[k]]
    if b >= 0:
        if body_mass[b] > 0.0:
            return b
    return -1


@wp.func
def push_body(shapes: ShapeSet, body_mass: wp.array[float], k: int, couple: int, m: float, dy: wp.vec3, h: float,
              at: wp.vec3, impulse: wp.array[wp.spatial_vector]):
    """Add minus the impulse ``m dy / h`` that collider ``k`` gave a particle at ``at`` to its body's impulse
    (when ``couple`` and the body is dynamic)."""
    if couple == 0:
        return
    b = dynamic_shape(shapes, body_mass, k)
    if b < 0:
        return
    if wp.length_sq(dy) == 0.0:
        return
    J = (-m / h) * dy
    com = wp.transform_point(shapes.body_q[b], shapes.body_com[b])
    wp.atomic_add(impulse, b, wp.spatial_vector(J, wp.cross(at - com, J)))


@wp.kernel
def finalize(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    x_n: wp.array[wp.vec3],
    y_star: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    collide: wp.array[wp.int32],
    inv_mass: wp.array[float],
    radius: wp.array[float],
    fric: wp.array[float],
    c_tw: wp.array[float],
    world: wp.array[wp.int32],
    shapes: ShapeSet,
    eps: float,
    timer: wp.array[float],
    drag: float,
    couple: int,
    mass: wp.array[float],
    body_mass: wp.array[float],
    x_out: wp.array[wp.vec3],
    v_out: wp.array[wp.vec3],
    stats: wp.array[float],
    impulse: wp.array[wp.spatial_vector],
):
    """Swept collision of the step's path (no tunnelling) and the velocity update ``v = (y - x_n) / (h (1 + h
    drag))`` (``drag`` [1/s]: optional mass-proportional damping).

    Friction against static and kinematic shapes is part of the solve (:func:`contact_friction`); here a particle
    the solve left *sticking* (``c_tw > 0``) has the slip of its penalty removed, so that static friction holds
    exactly (the penalty alone lets a loaded particle creep by ``f / w`` a step). Shapes of dynamic bodies under
    ``couple`` are not in the solve: their projection and a Coulomb friction bounded by the particle's own blocked
    normal motion (its inertial prediction ``y*`` against where the shape left it) happen here, and what the shape
    does to the particle (``m dy / h``) is added with the opposite sign to the body's ``impulse`` (linear, angular
    about its centre of mass) [N s, N m s]: the reaction, exact and pairwise."""
    i = wp.tid()
    h = timer[1]
    if active[i] == 0:
        return
    c = int(scal[SC_K]) % 3
    y = y_buf[c, i]
    x0 = x_n[i]
    if collide[i] != 0 and inv_mass[i] > 0.0:
        wi = world[i]
        reach = wp.length(y - x0) + radius[i]
        for kk in range(shape_span(shapes, wi)):
            k = shape_slot(shapes, wi, kk)
            hit0, d0, n0, vs0 = shape_query(shapes, k, x0, wi, reach, eps)
            if hit0 == 0:
                continue
            y_before = y
            y = sweep_shape(shapes, k, x0, y, wi, reach, radius[i], eps)
            hit, d, n, vs = shape_query(shapes, k, y, wi, radius[i] * 1.01, eps)
            if hit == 0:
                push_body(shapes, body_mass, k, couple, mass[i], y - y_before, h, y, impulse)
                continue
            if d < radius[i]:
                y = y + (radius[i] - d) * n
            rel = y - x0 - h * vs
            rt = rel - wp.dot(rel, n) * n
            lt = wp.length(rt)
            if couple != 0 and dynamic_shape(shapes, body_mass, k) >= 0:
                # Coulomb friction: normal motion blocked this step bounds the tangential slip removed
                free = y_star[i] - x0 - h * vs
                blocked = wp.max(0.0, -wp.dot(free, n)) - wp.max(0.0, -wp.dot(rel, n))
                if lt > 1.0e-12 and blocked > 0.0:
                    y = y - wp.min(1.0, fric[i] * blocked / lt) * rt
            elif friction_entry(c_tw, i) > 0.0:
                y = y - rt  # static friction held in the solve: no creep
            push_body(shapes, body_mass, k, couple, mass[i], y - y_before, h, y, impulse)
    x_out[i] = y
    v_out[i] = (y - x0) / (h * (1.0 + h * drag))


@wp.kernel
def friction_load_solve(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    y_star: wp.array[wp.vec3],
    mass: wp.array[float],
    active: wp.array[wp.int32],
    body: wp.array[wp.int32],
    f_free: wp.array[wp.int32],
    timer: wp.array[float],
    slots: int,
    c_target: wp.array[wp.vec3],
    c_weight: wp.array[float],
    c_normal: wp.array[wp.vec3],
    c_tw: wp.array[float],
    bc_flag: wp.array[wp.int32],
    load: wp.array[wp.vec3],
):
    """First half of a free body's contact load [N], after the elasticity solve and before self-contact (so that
    other bodies' pushes do not count as load): ``sum_i m_i (y_i - y*_i) / h^2``, less the body-body contact
    forces of the solve (particles with ``bc_flag``, :func:`body_contact_targets`; counted, a block under another
    one saw the upper block's push cancel its floor's reaction, and the sliding pair slid 0.95 m instead of 0.085,
    measured); the bond forces cancel in that sum, so it holds at any iteration count. In newtons, not ``kg m``: the next substep may have another ``h`` (the
    CFL substep count grows with speed; a load read with the new ``h`` made a block sliding down a 30 degree
    incline stick at once, measured). Body ``b``'s sums go to slot ``b * slots + i % slots``."""
    i = wp.tid()
    if active[i] == 0:
        return
    b = body[i]
    if f_free[b] == 0:
        return
    y = y_buf[int(scal[SC_K]) % 3, i]
    inv_h = 1.0 / timer[1]
    f = (mass[i] * inv_h * inv_h) * (y - y_star[i])
    if friction_entry(bc_flag, i) != 0:
        f = f - contact_force(c_weight[i], friction_entry(c_tw, i), c_normal[i], wp.vec3(0.0), c_target[i] - y)
    wp.atomic_add(load, b * slots + i % slots, f)


@wp.kernel
def friction_load_contacts(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    x_out: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    collide: wp.array[wp.int32],
    inv_mass: wp.array[float],
    radius: wp.array[float],
    world: wp.array[wp.int32],
    shapes: ShapeSet,
    eps: float,
    mass: wp.array[float],
    body: wp.array[wp.int32],
    f_free: wp.array[wp.int32],
    timer: wp.array[float],
    slots: int,
    load: wp.array[wp.vec3],
    count: wp.array[wp.vec3],
):
    """Second half of a free body's contact load [N], after :func:`finalize`: what the shapes' projection added,
    ``sum_i m_i (x_i - y_i) / h^2``, and the sum of the shape normals at its particles within ``FRICTION_BAND``
    radii of a shape (``count``; its dot with a normal counts the particles that face that way). The next substep's local steps read ``load`` as the body's normal load."""
    i = wp.tid()
    if active[i] == 0:
        return
    b = body[i]
    if f_free[b] == 0:
        return
    y = x_out[i]
    slot = b * slots + i % slots
    inv_h = 1.0 / timer[1]
    wp.atomic_add(load, slot, (mass[i] * inv_h * inv_h) * (y - y_buf[int(scal[SC_K]) % 3, i]))
    if collide[i] != 0 and inv_mass[i] > 0.0:
        for kk in range(shape_span(shapes, world[i])):
            k = shape_slot(shapes, world[i], kk)
            hit, dist, n, vs = shape_query(shapes, k, y, world[i], radius[i] * FRICTION_BAND, eps)
            if hit != 0:
                wp.atomic_add(count, slot, n)
                break


# ----------------------------------------------------------------------------- exact solve (CG) and residual


@wp.kernel
def global_rhs(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    x_n: wp.array[wp.vec3],
    y_star: wp.array[wp.vec3],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    coef: wp.array[wp.vec4],
    damp: wp.array[float],
    F: wp.array[wp.mat33],
    G: wp.array[wp.mat33],
    c_target: wp.array[wp.vec3],
    c_weight: wp.array[float],
    c_normal: wp.array[wp.vec3],
    c_tw: wp.array[float],
    c_force: wp.array[wp.vec3],
    mass: wp.array[float],
    inv_mass: wp.array[float],
    active: wp.array[wp.int32],
    timer: wp.array[float],
    fp: wp.array[wp.mat33],
    plastic: int,
    b_out: wp.array[float],
    x_out: wp.array[float],
    diag_inv: wp.array[float],
):
    """Right-hand side of the global step for fixed targets (eq. 116) in displacement form, ``b - A y_k`` as a
    flat ``3n`` vector (the unknown is ``y - y_k``: solving for absolute positions put their float32 round-off
    into the momentum). Fixed (kinematic, inactive) particles are eliminated: their rows are identities with a
    zero right-hand side, so the matrix stays symmetric."""
    i = wp.tid()
    h = timer[1]
    c = int(scal[SC_K]) % 3
    yi = y_buf[c, i]
    fixed = active[i] == 0 or inv_mass[i] == 0.0
    rhs = wp.vec3(0.0)
    diag = float(1.0)
    dc = wp.vec3(0.0)
    if not fixed:
        inv_h = 1.0 / h
        m_h2 = mass[i] * inv_h * inv_h
        diag = m_h2
        rhs = m_h2 * (y_star[i] - yi)
        xni = x_n[i]
        for b in range(bond_start[i], bond_start[i + 1]):
            j = bond_j[b]
            if j == i:  # broken bond
                continue
            yj = y_buf[c, j]
            Kij, t = bond_rhs(i, j, bond_xi[b], yj - yi, x_n[j] - xni, vol, coef, damp, F, G, inv_h, fp, plastic)
            diag += Kij
            rhs += Kij * (yj - yi) - t
        n = c_normal[i]
        ctw = friction_entry(c_tw, i)
        rhs += contact_force(c_weight[i], ctw, n, friction_entry(c_force, i), c_target[i] - yi)
        dc = contact_diag(c_weight[i], ctw, n)
    for d in range(3):
        b_out[3 * i + d] = rhs[d]
        x_out[3 * i + d] = 0.0
        diag_inv[3 * i + d] = 1.0 / (diag + dc[d])


@wp.kernel
def global_matvec(
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    coef: wp.array[wp.vec4],
    damp: wp.array[float],
    c_weight: wp.array[float],
    c_normal: wp.array[wp.vec3],
    c_tw: wp.array[float],
    c_force: wp.array[wp.vec3],
    mass: wp.array[float],
    inv_mass: wp.array[float],
    active: wp.array[wp.int32],
    timer: wp.array[float],
    x: wp.array[float],
    y: wp.array[float],
    z: wp.array[float],
    alpha: float,
    beta: float,
):
    """``z = alpha A x + beta y`` for the global-step matrix on flat ``3n`` vectors."""
    i = wp.tid()
    h = timer[1]
    xi3 = wp.vec3(x[3 * i], x[3 * i + 1], x[3 * i + 2])
    ax = wp.vec3(0.0)
    if active[i] == 0 or inv_mass[i] == 0.0:
        ax = xi3
    else:
        inv_h = 1.0 / h
        diag = mass[i] * inv_h * inv_h
        off = -contact_force(c_weight[i], friction_entry(c_tw, i), c_normal[i], wp.vec3(0.0), xi3)
        for b in range(bond_start[i], bond_start[i + 1]):
            j = bond_j[b]
            if j == i:  # broken bond
                continue
            r = wp.length(bond_xi[b])
            w = 2.0 * vol[i] * vol[j] / (r * r)
            Kij = w * (coef_sum(coef[i]) * (1.0 + damp[i] * inv_h) + coef_sum(coef[j]) * (1.0 + damp[j] * inv_h))
            diag += Kij
            if active[j] != 0 and inv_mass[j] != 0.0:
                off += Kij * wp.vec3(x[3 * j], x[3 * j + 1], x[3 * j + 2])
        ax = diag * xi3 - off
    for d in range(3):
        z[3 * i + d] = alpha * ax[d] + beta * y[3 * i + d]


@wp.kernel
def unflatten_to_next(x: wp.array[float], scal: wp.array[float], gamma: float, y_buf: wp.array2d[wp.vec3],
                      stats: wp.array[float]):
    """Write ``y_k`` + the CG displacement into ``y_buf[(k+1) % 3]``, Chebyshev-accelerated like :func:`jacobi_step` (omega 1:
    none)."""
    i = wp.tid()
    k = int(scal[SC_K])
    yi = y_buf[k % 3, i]
    yp = y_buf[(k + 2) % 3, i]
    y_hat = yi + wp.vec3(x[3 * i], x[3 * i + 1], x[3 * i + 2])
    y_new = scal[SC_OMEGA] * (gamma * (y_hat - yi) + yi - yp) + yp
    wp.atomic_max(scal, SC_UPDATE, wp.length(y_new - yi))
    y_buf[(k + 1) % 3, i] = y_new


@wp.kernel
def residual_and_energy(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    x_n: wp.array[wp.vec3],
    y_star: wp.array[wp.vec3],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    coef: wp.array[wp.vec4],
    damp: wp.array[float],
    F: wp.array[wp.mat33],
    G: wp.array[wp.mat33],
    c_target: wp.array[wp.vec3],
    c_weight: wp.array[float],
    c_normal: wp.array[wp.vec3],
    c_tw: wp.array[float],
    c_force: wp.array[wp.vec3],
    mass: wp.array[float],
    inv_mass: wp.array[float],
    active: wp.array[wp.int32],
    timer: wp.array[float],
    fp: wp.array[wp.mat33],
    plastic: int,
    out: wp.array[float],
):
    """``out[0] += |r_i|^2`` of the nonlinear system (global step with the targets of the current iterate, which
    the caller has refreshed with a local step), ``out[1] +=`` the elastic energy (eq. 112 + corrections) [J]."""
    i = wp.tid()
    h = timer[1]
    if active[i] == 0:
        return
    c = int(scal[SC_K]) % 3
    yi = y_buf[c, i]
    inv_h = 1.0 / h
    m_h2 = mass[i] * inv_h * inv_h
    res = m_h2 * (yi - y_star[i]) - contact_force(c_weight[i], friction_entry(c_tw, i), c_normal[i],
                                                  friction_entry(c_force, i), c_target[i] - yi)
    e = float(0.0)
    ci = coef[i]
    Fi = F[i]
    Gi = G[i]
    for b in range(bond_start[i], bond_start[i + 1]):
        j = bond_j[b]
        if j == i:  # broken bond
            continue
        xi = bond_xi[b]
        Y = y_buf[c, j] - yi
        Kij, t = bond_rhs(i, j, xi, Y, x_n[j] - x_n[i], vol, coef, damp, F, G, inv_h, fp, plastic)
        res += -Kij * Y + t
        # energy of i's view: V_i V_j / r^2 (mu ||Y - r DirF||^2 + lam/2 ||Y - r DirY||^2 + kv.. + kd..)
        if plastic != 0:
            xi = fp[i] * xi
        r = wp.length(xi)
        dy = safe_dir(Y, xi / r)
        ds = safe_dir(Fi * xi, dy)
        ev = ci[0] * wp.length_sq(Y - r * ds) + 0.5 * ci[1] * wp.length_sq(Y - r * dy)
        if ci[2] > 0.0 or ci[3] > 0.0:
            gx = Gi * xi / (ci[2] + ci[3])
            ev += (ci[2] + ci[3]) * wp.length_sq(Y - gx)
        r0 = wp.length(bond_xi[b])
        e += vol[i] * vol[j] * ev / (r0 * r0)
    if inv_mass[i] > 0.0:
        wp.atomic_add(out, 0, wp.length_sq(res))
    wp.atomic_add(out, 1, e)


@wp.kernel
def momentum_error(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    y_star: wp.array[wp.vec3],
    c_target: wp.array[wp.vec3],
    c_weight: wp.array[float],
    c_normal: wp.array[wp.vec3],
    c_tw: wp.array[float],
    c_force: wp.array[wp.vec3],
    mass: wp.array[float],
    active: wp.array[wp.int32],
    body: wp.array[wp.int32],
    body_free: wp.array[wp.int32],
    timer: wp.array[float],
    slots: int,
    bc_flag: wp.array[wp.int32],
    body_sum: wp.array[wp.vec3],
    body_den: wp.array[wp.mat33],
):
    """Per free body, the translational residual of the global step and its diagonal: ``sum_i m_i / h^2 (y_i -
    y*_i) - contact_force_i`` and its matrix ``sum_i m_i / h^2 I + contact_matrix_i`` (``c_i``,
    ``t_i``, ``n_i``: the contact weight, target and normal of the global step, 0 without contact). The bond terms cancel in pairs, so an exact solve has no such residual; a
    truncated Jacobi/Chebyshev iteration leaves almost all of it in the rigid translation, its slowest mode (a
    free-falling stiff block fell at 7 % of g with 20 sweeps before this correction, measured). Body ``b``'s sums
    are spread over ``slots`` partial sums (``b * slots + i % slots``; :func:`slot_reduce` adds them up), so
    that a large body's particles do not all hit one address. Body-body contact terms (``bc_flag``,
    :func:`body_contact_targets`) are left out: bodies in contact are shifted together (:func:`group_reduce`), and a
    common shift does not change their overlaps."""
    i = wp.tid()
    if active[i] == 0:
        return
    b = body[i]
    if body_free[b] == 0:
        return
    y = y_buf[(int(scal[SC_K]) + 1) % 3, i]  # the sweep's new iterate (before next_iteration)
    inv_h = 1.0 / timer[1]
    m_h2 = mass[i] * inv_h * inv_h
    cw = c_weight[i]
    k = b * slots + i % slots
    n = c_normal[i]
    ctw = friction_entry(c_tw, i)
    if friction_entry(bc_flag, i) != 0:
        cw = 0.0
        ctw = 0.0
    wp.atomic_add(body_sum, k,
                  m_h2 * (y - y_star[i]) - contact_force(cw, ctw, n, friction_entry(c_force, i), c_target[i] - y))
    wp.atomic_add(body_den, k, m_h2 * wp.identity(n=3, dtype=float) + contact_matrix(cw, ctw, n))


@wp.kernel
def slot_reduce(slots: int, body_sum: wp.array[wp.vec3], body_den: wp.array[Any]):
    """Add body ``b``'s ``slots`` partial sums into its first slot: those of :func:`momentum_error` (``body_den``
    of 3x3 matrices) or the friction load and contact normals (vectors)."""
    b = wp.tid()
    s = body_sum[b * slots]
    d = body_den[b * slots]
    for k in range(1, slots):
        s += body_sum[b * slots + k]
        d += body_den[b * slots + k]
    body_sum[b * slots] = s
    body_den[b * slots] = d


GROUP_RELAXATION = wp.constant(0.5)
"""Fraction of the coarse shift that bodies in contact get together (:func:`momentum_fix`). The full shift is the
exact minimiser along the common translation only while the contact set stays fixed: with it the stiff-on-soft stack
of tests/stability/test_peridynamics_hard_cases.py slipped now and then at rest (up to 0.049 m/s within 7 s); with
0.5 it stays at rest (0.000 m/s), and a two-block stack sliding on a floor stops after 0.150 m (Coulomb: 0.170 m).
Measured 2026-12-24."""


@wp.kernel
def group_reduce(body_sum: wp.array[wp.vec3], body_den: wp.array[wp.mat33], body_free: wp.array[wp.int32],
                 coarse_skip: wp.array[wp.int32], body_contact: wp.array[wp.int32], body_group: wp.array[wp.int32],
                 slots: int, group_sum: wp.array[wp.vec3], group_den: wp.array[wp.mat33]):
    """The coarse correction's sums of the free bodies in contact with other bodies (``body_contact``), per world
    (``body_group``: world + 1): :func:`momentum_fix` shifts them together. Shifted one by one, each against its own
    residual, two bodies pressed together were both shifted into each other every sweep (a stiff block on a soft one
    crept 3 cm a second, measured); left out of the correction, a stack of two blocks sliding on a floor hardly
    slowed down (the Jacobi sweeps pass the floor's friction through the stack one bond per sweep; measured 0.95 m
    instead of 0.17 m)."""
    b = wp.tid()
    if body_free[b] == 0 or coarse_skip[b] != 0 or body_contact[b] == 0:
        return
    g = body_group[b]
    wp.atomic_add(group_sum, g, body_sum[b * slots])
    wp.atomic_add(group_den, g, body_den[b * slots])


wp.overload(slot_reduce, {"body_den": wp.array[wp.vec3]})
wp.overload(slot_reduce, {"body_den": wp.array[wp.mat33]})


@wp.kernel
def momentum_fix(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    active: wp.array[wp.int32],
    body: wp.array[wp.int32],
    body_free: wp.array[wp.int32],
    body_sum: wp.array[wp.vec3],
    body_den: wp.array[wp.mat33],
    coarse_skip: wp.array[wp.int32],
    body_contact: wp.array[wp.int32],
    slots: int,
    grouped: int,
    body_group: wp.array[wp.int32],
    group_sum: wp.array[wp.vec3],
    group_den: wp.array[wp.mat33],
):
    """The coarse (rigid-translation) correction of each free body after a sweep: a uniform shift that zeroes its
    translational residual (it changes no bond); not for bodies beside a dynamic shape this iteration
    (``coarse_skip``: that push comes in the finalize pass; corrected anyway, a box on a pad kept a 3 mm/s heave,
    measured). Bodies in contact with another body (``body_contact``, set by :func:`body_contact_targets` and
    :func:`self_contact`) are shifted together, by their world's group sums (:func:`group_reduce`); without the
    contact in the solve (``grouped`` 0) they are left out (a stiff block on a soft one kept 9 mm/s). With contact terms in the residual a resting body stays put
    (with the local step's ``contact_margin`` its contacts stay engaged; without the margin a stiff block on the ground jittered at
    ~0.01 m/s, measured)."""
    i = wp.tid()
    if active[i] == 0:
        return
    b = body[i]
    if body_free[b] == 0 or coarse_skip[b] != 0:
        return
    # the new iterate and the one before it (Chebyshev extrapolates their difference, which stays unchanged)
    k = int(scal[SC_K])
    # the body's translational matrix sum_i (m_i / h^2 I + C_i) is SPD (C_i: contact_matrix, tilted normals
    # couple the axes: a per-axis division drove a block on a 20 degree incline uphill at 24 m/s, measured)
    dy = wp.vec3(0.0)
    if body_contact[b] != 0:
        if grouped == 0:
            return  # no group sums (body-body contact only after the solve): left out, as before 2026-12-24
        g = body_group[b]
        dy = GROUP_RELAXATION * (wp.inverse(group_den[g]) * group_sum[g])
    else:
        dy = wp.inverse(body_den[b * slots]) * body_sum[b * slots]
    y_buf[(k + 1) % 3, i] = y_buf[(k + 1) % 3, i] - dy
    y_buf[k % 3, i] = y_buf[k % 3, i] - dy


# ----------------------------------------------------------------------------- Anderson acceleration

AA_MAX = 6
aa_vec = wp.types.vector(length=AA_MAX, dtype=float)
aa_mat = wp.types.matrix(shape=(AA_MAX, AA_MAX), dtype=float)


@wp.kernel
def aa_record(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    depth: int,
    f_prev: wp.array[wp.vec3],
    g_prev: wp.array[wp.vec3],
    dF: wp.array2d[wp.vec3],
    dG: wp.array2d[wp.vec3],
):
    """Anderson (type II, Walker & Ni 2011) history of the local/global map ``g = M(x)``: with ``f = g - x``,
    store ``dF = f_k - f_(k-1)`` and ``dG = g_k - g_(k-1)`` in slot ``(k-1) % depth``."""
    i = wp.tid()
    k = int(scal[SC_K])
    x = y_buf[k % 3, i]
    g = y_buf[(k + 1) % 3, i]
    f = g - x
    if k > 0:
        s = (k - 1) % depth
        dF[s, i] = f - f_prev[i]
        dG[s, i] = g - g_prev[i]
    f_prev[i] = f
    g_prev[i] = g


@wp.kernel
def aa_dots(
    scal: wp.array[float],
    depth: int,
    n: int,
    chunk: int,
    f_prev: wp.array[wp.vec3],
    dF: wp.array2d[wp.vec3],
    sums: wp.array[float],
):
    """Blocked reduction of ``dF^T dF`` (upper triangle) and ``dF^T f`` into ``sums`` (one thread per chunk of
    particles, then one atomic per entry and chunk)."""
    t = wp.tid()
    k = int(scal[SC_K])
    m = wp.min(k, depth)
    if m == 0:
        return
    M = aa_mat()
    r = aa_vec()
    start = t * chunk
    end = wp.min(start + chunk, n)
    for i in range(start, end):
        fi = f_prev[i]
        for a in range(m):
            da = dF[a, i]
            r[a] = r[a] + wp.dot(da, fi)
            for b in range(a, m):
                M[a, b] = M[a, b] + wp.dot(da, dF[b, i])
    for a in range(m):
        wp.atomic_add(sums, AA_MAX * AA_MAX + a, r[a])
        for b in range(a, m):
            wp.atomic_add(sums, a * AA_MAX + b, M[a, b])


@wp.kernel
def aa_solve(scal: wp.array[float], depth: int, sums: wp.array[float], gamma: wp.array[float]):
    """Solve the regularised normal equations ``(dF^T dF + eps) gamma = dF^T f`` (Gaussian elimination with
    partial pivoting, at most AA_MAX unknowns) on one thread."""
    k = int(scal[SC_K])
    m = wp.min(k, depth)
    A = aa_mat()
    r = aa_vec()
    tr = float(0.0)
    for a in range(AA_MAX):
        for b in range(AA_MAX):
            if a < m and b < m:
                if b >= a:
                    A[a, b] = sums[a * AA_MAX + b]
                else:
                    A[a, b] = sums[b * AA_MAX + a]
            elif a == b:
                A[a, b] = 1.0
        if a < m:
            r[a] = sums[AA_MAX * AA_MAX + a]
            tr += A[a, a]
    for a in range(m):
        A[a, a] = A[a, a] + 1.0e-8 * tr + 1.0e-30
    # elimination
    for c in range(AA_MAX):
        piv = c
        best = wp.abs(A[c, c])
        for rr in range(c + 1, AA_MAX):
            if wp.abs(A[rr, c]) > best:
                best = wp.abs(A[rr, c])
                piv = rr
        if piv != c:
            for cc in range(AA_MAX):
                tmp = A[c, cc]
                A[c, cc] = A[piv, cc]
                A[piv, cc] = tmp
            tmp2 = r[c]
            r[c] = r[piv]
            r[piv] = tmp2
        d = A[c, c]
        if wp.abs(d) < 1.0e-30:
            d = 1.0e-30
        for rr in range(c + 1, AA_MAX):
            fct = A[rr, c] / d
            for cc in range(c, AA_MAX):
                A[rr, cc] = A[rr, cc] - fct * A[c, cc]
            r[rr] = r[rr] - fct * r[c]
    x = aa_vec()
    for q in range(AA_MAX):
        c = AA_MAX - 1 - q
        acc = r[c]
        for cc in range(c + 1, AA_MAX):
            acc = acc - A[c, cc] * x[cc]
        d = A[c, c]
        if wp.abs(d) < 1.0e-30:
            d = 1.0e-30
        x[c] = acc / d
    for a in range(AA_MAX):
        if a < m and wp.isfinite(x[a]):
            gamma[a] = x[a]
        else:
            gamma[a] = 0.0
    for q in range(AA_MAX * AA_MAX + AA_MAX):
        sums[q] = 0.0


@wp.kernel
def aa_update(
    scal: wp.array[float],
    depth: int,
    gamma: wp.array[float],
    dG: wp.array2d[wp.vec3],
    y_buf: wp.array2d[wp.vec3],
):
    """``x_(k+1) = g_k - dG gamma`` into ``y_buf[(k+1) % 3]``."""
    i = wp.tid()
    k = int(scal[SC_K])
    m = wp.min(k, depth)
    nx = (k + 1) % 3
    g = y_buf[nx, i]
    for a in range(m):
        g = g - gamma[a] * dG[a, i]
    y_buf[nx, i] = g


# ----------------------------------------------------------------------------- embedded render meshes


@wp.kernel
def embed_vertices(
    grid: wp.uint64,
    rest: wp.array[wp.vec3],
    body: wp.array[wp.int32],
    active: wp.array[wp.int32],
    verts: wp.array[wp.vec3],
    body_id: int,
    radius: float,
    k_max: int,
    nbr: wp.array2d[wp.int32],
    wgt: wp.array2d[float],
):
    """For every rest vertex, up to ``k_max`` particles of body ``body_id`` within ``radius`` [m] and the weights
    ``(1 - d / radius)^2`` (normalised); a vertex with none gets its nearest particle in the query (weight 1)."""
    v = wp.tid()
    p = verts[v]
    q = wp.hash_grid_query(grid, p, radius, -1)
    j = int(0)
    n = int(0)
    best = int(-1)
    best_d = float(1.0e30)
    total = float(0.0)
    while wp.hash_grid_query_next(q, j):
        if active[j] == 0 or body[j] != body_id:
            continue
        d = wp.length(rest[j] - p)
        if d < best_d:
            best_d = d
            best = j
        if d < radius and n < k_max:
            w = (1.0 - d / radius) * (1.0 - d / radius)
            nbr[v, n] = j
            wgt[v, n] = w
            total += w
            n += 1
    if n == 0 and best >= 0:
        nbr[v, 0] = best
        wgt[v, 0] = 1.0
        n = 1
        total = 1.0
    for a in range(n, k_max):
        nbr[v, a] = -1
        wgt[v, a] = 0.0
    for a in range(n):
        wgt[v, a] = wgt[v, a] / wp.max(total, 1.0e-30)


@wp.kernel
def deform_vertices(
    x: wp.array[wp.vec3],
    rest: wp.array[wp.vec3],
    F: wp.array[wp.mat33],
    verts0: wp.array[wp.vec3],
    nbr: wp.array2d[wp.int32],
    wgt: wp.array2d[float],
    k_max: int,
    out: wp.array[wp.vec3],
):
    """``v = sum_k w_k (x_k + F_k (v0 - X_k))``: each particle carries its neighbourhood's deformation gradient."""
    v = wp.tid()
    p0 = verts0[v]
    acc = wp.vec3(0.0)
    for a in range(k_max):
        j = nbr[v, a]
        if j < 0:
            break
        acc += wgt[v, a] * (x[j] + F[j] * (p0 - rest[j]))
    out[v] = acc



# ----------------------------------------------------------------------------- static relaxation
# relax scalars: 0 kinetic energy of the last iteration, 1 of this one, 2 iterations of the current phase, 3 largest
# displacement since the last check [m], 4 viscous damping per iteration (0 during the probe), 5 phase (0 probe,
# 1 relaxation)
RX_KE_PREV, RX_KE, RX_ITER, RX_MOTION, RX_DAMP, RX_PHASE = 0, 1, 2, 3, 4, 5


@wp.func
def static_force(i: int, y_buf: wp.array2d[wp.vec3], bond_start: wp.array[wp.int32], bond_j: wp.array[wp.int32],
                 bond_xi: wp.array[wp.vec3], vol: wp.array[float], coef: wp.array[wp.vec4], damp: wp.array[float],
                 F: wp.array[wp.mat33], G: wp.array[wp.mat33], fp: wp.array[wp.mat33], plastic: int):
    """Elastic force on particle ``i`` at the iterate ``y_buf[0]`` with the targets of the last local step,
    ``sum_j (K_ij Y - k_i t_i - k_j t_j)`` [N] (the global step's right-hand side of eq. 116 without inertia and
    damping: the same :func:`bond_rhs`), and its bond stiffness ``sum_j K_ij`` [N/m]."""
    yi = y_buf[0, i]
    r = wp.vec3(0.0)
    diag = float(0.0)
    for b in range(bond_start[i], bond_start[i + 1]):
        j = bond_j[b]
        if j == i:  # broken bond
            continue
        Y = y_buf[0, j] - yi
        Kij, t = bond_rhs(i, j, bond_xi[b], Y, Y, vol, coef, damp, F, G, 0.0, fp, plastic)
        diag += Kij
        r += Kij * Y - t
    return r, diag


@wp.kernel
def relax_offset(
    y_buf: wp.array2d[wp.vec3],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    coef: wp.array[wp.vec4],
    damp: wp.array[float],
    F: wp.array[wp.mat33],
    G: wp.array[wp.mat33],
    fp: wp.array[wp.mat33],
    plastic: int,
    free: wp.array[wp.int32],
    offset: wp.array[wp.vec3],
):
    """``offset`` = the elastic force at the starting iterate (the probe of :func:`relax_decide` subtracts it)."""
    i = wp.tid()
    if free[i] == 0:
        return
    r, diag = static_force(i, y_buf, bond_start, bond_j, bond_xi, vol, coef, damp, F, G, fp, plastic)
    offset[i] = r


@wp.kernel
def relax_velocity(
    y_buf: wp.array2d[wp.vec3],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    coef: wp.array[wp.vec4],
    damp: wp.array[float],
    F: wp.array[wp.mat33],
    G: wp.array[wp.mat33],
    fp: wp.array[wp.mat33],
    plastic: int,
    mass: wp.array[float],
    free: wp.array[wp.int32],
    world: wp.array[wp.int32],
    gravity: wp.array[wp.vec3],
    f_ext: wp.array[wp.vec3],
    offset: wp.array[wp.vec3],
    vel: wp.array[wp.vec3],
    rx: wp.array[float],
):
    """Dynamic relaxation, one iteration's velocity: the out-of-balance force ``m_i g + f_i`` + the elastic force
    (:func:`static_force`; during the probe minus its value at the start, so that only the load drives the probe)
    over the particle's bond stiffness (Jacobi mass scaling: a unit step is stable), added to its damped
    velocity; ``rx[RX_KE] +=`` the kinetic energy ``sum_j K_ij |v|^2``."""
    i = wp.tid()
    if free[i] == 0:
        return
    w = world[i]
    if w < 0:
        w = 0
    r, diag = static_force(i, y_buf, bond_start, bond_j, bond_xi, vol, coef, damp, F, G, fp, plastic)
    r += mass[i] * gravity[w] + f_ext[i]
    if rx[RX_PHASE] == 0.0:
        r -= offset[i]
    if diag <= 0.0:
        return
    v = (1.0 - rx[RX_DAMP]) * vel[i] + r / diag
    vel[i] = v
    wp.atomic_add(rx, RX_KE, diag * wp.length_sq(v))


@wp.kernel
def relax_decide(rx: wp.array[float], flag: wp.array[wp.int32]):
    """The damping of the relaxation. The relaxation is critically damped for its slowest mode when the velocity
    loses ``2 omega`` per iteration, ``omega`` that mode's angular frequency per iteration. A *probe* measures it:
    from the rest configuration, driven by the load alone (its out-of-balance elastic force, round-off, is
    subtracted), the kinetic energy first peaks after a quarter period of the mode the load excites most, ``k``
    iterations: ``omega = pi / (2 k)``. (Probed from a deformed start instead, the float32 round-off of the
    elastic forces, ~1.5 x a beam particle's weight, excited fast modes first: a pre-bent beam measured 5x the
    damping and took 4x the iterations, measured.) ``flag`` then tells :func:`relax_move` to return to the start, and the
    relaxation proper runs with viscous damping ``pi / k``. Kinetic damping (restarting from rest at every energy
    peak, Barnes) stalled instead: once float32 round-off or a start off the equilibrium's shape excite fast
    modes it restarts every few iterations and the slow mode never moves (a pre-bent beam stayed 22 % away from
    the sag it reached from straight, measured)."""
    k = rx[RX_ITER] + 1.0
    rx[RX_ITER] = k
    ke = rx[RX_KE]
    flag[0] = 0
    if rx[RX_PHASE] == 0.0 and ke < rx[RX_KE_PREV]:
        flag[0] = 1
        rx[RX_DAMP] = wp.min(3.14159265 / k, 0.5)
        rx[RX_PHASE] = 1.0
        rx[RX_ITER] = 0.0
    rx[RX_KE_PREV] = ke
    rx[RX_KE] = 0.0


@wp.kernel
def relax_move(y_buf: wp.array2d[wp.vec3], free: wp.array[wp.int32], flag: wp.array[wp.int32],
               vel: wp.array[wp.vec3], comp: wp.array[wp.vec3], start: wp.array[wp.vec3]):
    """``y += v`` summed with Kahan compensation (``comp``): near the equilibrium a slender body's last creep is
    made of moves below the float32 resolution of its positions, which plain sums drop (a 2-across beam then
    stalled 0.8 % short of its sag, measured). At the end of the probe (``flag``): every particle to ``start``
    (the state to relax), at rest."""
    i = wp.tid()
    if flag[0] != 0:
        y_buf[0, i] = start[i]
        vel[i] = wp.vec3(0.0)
        comp[i] = wp.vec3(0.0)
        return
    if free[i] == 0:
        return
    y = y_buf[0, i]
    d = vel[i] + comp[i]
    yn = y + d
    comp[i] = d - (yn - y)
    y_buf[0, i] = yn


@wp.kernel
def relax_motion(y_buf: wp.array2d[wp.vec3], free: wp.array[wp.int32], snapshot: wp.array[wp.vec3],
                 rx: wp.array[float]):
    """``rx[RX_MOTION] = max_i |y_i - snapshot_i|`` [m] (the caller zeroes it), then ``snapshot = y``."""
    i = wp.tid()
    if free[i] == 0:
        return
    wp.atomic_max(rx, RX_MOTION, wp.length(y_buf[0, i] - snapshot[i]))
    snapshot[i] = y_buf[0, i]


# ----------------------------------------------------------------------------- adaptive substeps
# timer: 0 remaining frame time, 1 substep h, 2 frame dt, 3 substeps taken


@wp.kernel
def init_step(dt: float, timer: wp.array[float], vmax: wp.array[float]):
    timer[0] = dt
    timer[1] = 0.0
    timer[2] = dt
    timer[3] = 0.0
    vmax[0] = 0.0


@wp.kernel
def choose_substep(vmax: wp.array[float], g_mag: float, max_disp: float, min_substeps: int, max_substeps: int,
                   timer: wp.array[float]):
    """``h = min(remaining, dt / min_substeps, max_disp / (|v|max + g h))``, and at least ``remaining / (substeps
    left)`` so that a step never takes more than ``max_substeps`` (``max_disp`` [m]; 0: no speed limit)."""
    rem = timer[0]
    dt = timer[2]
    h = wp.min(rem, dt / float(min_substeps))
    if max_disp > 0.0:
        v = vmax[0] + g_mag * h
        if v * h > max_disp:
            # solve v0 h + g h^2 = max_disp for h
            v0 = vmax[0]
            hh = max_disp / wp.max(v0, 1.0e-12)
            if g_mag > 0.0:
                hh = (-v0 + wp.sqrt(v0 * v0 + 4.0 * g_mag * max_disp)) / (2.0 * g_mag)
            h = wp.min(h, hh)
    left = float(max_substeps) - timer[3]
    if left >= 1.0:
        h = wp.max(h, rem / left)
    else:
        h = rem
    # avoid a sliver at the end of the frame
    if rem - h < 0.01 * h:
        h = rem
    timer[1] = h
    vmax[0] = 0.0


@wp.kernel
def finish_substep(timer: wp.array[float], stats: wp.array[float], flag: wp.array[wp.int32]):
    timer[0] = timer[0] - timer[1]
    timer[3] = timer[3] + 1.0
    stats[ST_SUBSTEPS] = timer[3]
    if timer[0] > 1.0e-12 * timer[2]:
        flag[0] = 1
    else:
        flag[0] = 0


PLASTIC_STRETCH_MIN = wp.constant(0.5)
"""The elastic stretches of ``F_e`` through which a granular particle maps its new bonds back (eq. 127) are
clamped to [0.5, 2] (:func:`granular_state`)."""


PLASTIC_DEV_MAX = wp.constant(0.84893)
"""Bound on the norm of the deviatoric log-stretch of F_p (ln 2 sqrt(3/2): that of the stretches (2, 2^-1/2,
2^-1/2)); a reference sheared beyond it no longer has a usable neighbourhood."""
PLASTIC_VOL_MAX = wp.constant(0.23105)
"""Bound on |ln det F_p| / 3 (det F_p in [0.5, 2])."""


@wp.func
def plastic_within_bound(P: wp.mat33) -> int:
    """1 if the plastic reference ``P`` lies within :data:`PLASTIC_DEV_MAX` and :data:`PLASTIC_VOL_MAX`."""
    U = wp.mat33()
    sp = wp.vec3()
    V = wp.mat33()
    wp.svd3(P, U, sp, V)
    l = wp.vec3(wp.log(wp.max(sp[0], 1.0e-6)), wp.log(wp.max(sp[1], 1.0e-6)), wp.log(wp.max(sp[2], 1.0e-6)))
    m = (l[0] + l[1] + l[2]) / 3.0
    if wp.length(l - wp.vec3(m)) > PLASTIC_DEV_MAX or wp.abs(m) > PLASTIC_VOL_MAX:
        return 0
    return 1


@wp.func
def drucker_prager_return(eps: wp.vec3, mu: float, lam: float, A: float, B: float) -> wp.vec3:
    """Return mapping of the principal Hencky strain ``eps`` onto ``sqrt(J2) + B I1 <= A`` (Kirchhoff stress
    ``tau = 2 mu eps + lam tr(eps) 1``, compression negative; thesis eq. 117-118). Deviatoric radial return
    (no dilatancy); beyond the tension apex ``I1 > A / B`` the stress goes to the apex."""
    tr = eps[0] + eps[1] + eps[2]
    dev = eps - wp.vec3(tr / 3.0)
    k3 = 2.0 * mu + 3.0 * lam  # I1 = k3 tr(eps)
    I1 = k3 * tr
    nd = wp.length(dev)
    sj2 = 1.41421356 * mu * nd  # sqrt(J2) = |s| / sqrt(2), s = 2 mu dev
    if sj2 + B * I1 <= A:
        return eps
    if B > 0.0 and I1 >= A / B:
        return wp.vec3(A / (B * k3) / 3.0)
    target = wp.max(A - B * I1, 0.0) / (1.41421356 * mu)
    scale = float(0.0)
    if nd > 1.0e-12:
        scale = target / nd
    return dev * scale + wp.vec3(tr / 3.0)


@wp.kernel
def plastic_update(
    y_buf: wp.array2d[wp.vec3],
    scal: wp.array[float],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    kinv: wp.array[wp.mat33],
    active: wp.array[wp.int32],
    dp: wp.array[wp.vec4],
    floor: float,
    maxwell: int,
    tau: wp.array[float],
    fp0: wp.array[wp.mat33],
    timer: wp.array[float],
    fp: wp.array[wp.mat33],
    stats: wp.array[float],
):
    """Before each local step: split the nonlocal deformation gradient of the current iterate into elastic and
    plastic parts (``F = F_e F_p``), return ``F_e`` to the Drucker-Prager cone (:func:`drucker_prager_return`, in
    the principal Hencky strains of the rotation-variant SVD) and keep the rest in ``F_p`` (the particle's plastic
    reference, thesis eq. 119-122). Done inside the iterations, not once after the step: a return mapping only
    after the implicit solve limits the plastic strain per step to the elastic trial strain (stress / E), which
    made a 6x overloaded column creep (4.5 % in 0.5 s) instead of collapsing. ``dp = (A [Pa], B, mu [Pa],
    lambda [Pa])``; ``A < 0`` marks an elastic particle. ``stats[ST_PLASTIC]`` counts particle-iterations that
    yielded.

    Every iteration returns the trial strain of the current iterate measured from the start-of-substep reference
    ``fp0`` (backward Euler of the flow: the substep's F_p is that of its final iterate). Compounding the return
    over the iterations instead (``F_p`` updated from the previous iteration's) let transient iterates lock flow in:
    the plastic flow per step grew with the iteration count without converging, and a collapsing column gained
    energy (2026-12-15, docs/peridynamics.md). F_p stays within :func:`plastic_within_bound`; an increment that
    would leave it is cut back along its own direction. Granular and Maxwell particles take the same update.
    (Granular particles kept the compounding update with per-stretch clamps until the rest-state bias of ``F``
    was removed (:func:`shape_inverse`); with the bias, the new update let a tall sand column stand, and without
    it the old one threw grains at 19 m/s in a 5 m/s impact on sand.)

    Maxwell particles (``maxwell`` and ``tau[i] > 0``, :class:`~newton_nonlocal.ViscoelasticMaterial`): the trial
    elastic strain is taken from the start-of-substep reference ``fp0`` and its deviatoric part is relaxed by
    ``1 / (1 + h / tau)`` (backward Euler of ``d eps_dev / dt = -eps_dev / tau``); being computed from ``fp0`` every
    iteration, the update does not compound over the iterations."""
    i = wp.tid()
    if active[i] == 0:
        return
    c = dp[i]
    if c[0] < 0.0:
        return
    k = int(scal[SC_K]) % 3
    Ft = nonlocal_gradient(y_buf, k, i, bond_start, bond_j, bond_xi, vol, kinv)
    relax = float(0.0)
    if maxwell != 0:
        if tau[i] > 0.0:
            relax = 1.0 / (1.0 + timer[1] / tau[i])
    base = fp0[i]
    Fe = Ft * wp.inverse(base)
    U, sv, V = rotation_svd(Fe)
    sv = wp.vec3(wp.max(sv[0], floor), wp.max(sv[1], floor), wp.max(sv[2], floor))
    eps = wp.vec3(wp.log(sv[0]), wp.log(sv[1]), wp.log(sv[2]))
    eps_new = eps
    if relax > 0.0:
        tr = (eps[0] + eps[1] + eps[2]) / 3.0
        eps_new = wp.vec3(tr) + relax * (eps - wp.vec3(tr))
    else:
        eps_new = drucker_prager_return(eps, c[2], c[3], c[0], c[1])
        if wp.length(eps_new - eps) <= 1.0e-7:
            fp[i] = base  # this iterate does not yield: the substep's flow so far is undone
            return
        wp.atomic_add(stats, ST_PLASTIC, 1.0)
    # F_p <- F_e_new^-1 F_e F_p = V diag(exp(eps - eps_new)) V^T F_p (no rotation enters the reference)
    d = eps - eps_new
    P = V * wp.diag(wp.vec3(wp.exp(d[0]), wp.exp(d[1]), wp.exp(d[2]))) * wp.transpose(V) * base
    if plastic_within_bound(P) == 0:
        # bounded plastic stretch: take the largest part t of this increment, along the same return direction,
        # that stays within the bound (bisection). Projecting F_p onto the bound instead (clamping its principal
        # stretches) turns it away from the return direction, which can raise the elastic strain: a collapsing
        # column then gained energy (elastic energy 250 J after 7 J of potential energy released, measured)
        lo = float(0.0)
        hi = float(1.0)
        for _it in range(10):
            t = 0.5 * (lo + hi)
            Pt = V * wp.diag(wp.vec3(wp.exp(t * d[0]), wp.exp(t * d[1]), wp.exp(t * d[2]))) * wp.transpose(V) * base
            if plastic_within_bound(Pt) != 0:
                lo = t
            else:
                hi = t
        P = V * wp.diag(wp.vec3(wp.exp(lo * d[0]), wp.exp(lo * d[1]), wp.exp(lo * d[2]))) * wp.transpose(V) * base
    fp[i] = P


@wp.kernel
def break_bonds(
    x: wp.array[wp.vec3],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    critical_stretch: wp.array[float],
    stats: wp.array[float],
):
    """Fracture (peridynamic critical stretch, Silling & Askari 2005): a bond whose stretch ``|y_j - y_i| / |xi| - 1``
    exceeds the smaller critical stretch of its two particles (both > 0) breaks for good. A broken bond of ``i``
    points to ``i`` itself (``bond_j[b] = i``), which every bond loop skips; both directions decide on the same
    stretch, so they break together. ``stats[ST_BROKEN]`` counts bond directions broken."""
    i = wp.tid()
    if active[i] == 0:
        return
    sci = critical_stretch[i]
    if sci <= 0.0:
        return
    xi0 = x[i]
    for b in range(bond_start[i], bond_start[i + 1]):
        j = bond_j[b]
        if j == i:
            continue
        scj = critical_stretch[j]
        if scj <= 0.0:
            continue
        r = wp.length(bond_xi[b])
        if wp.length(x[j] - xi0) > (1.0 + wp.min(sci, scj)) * r:
            bond_j[b] = i
            wp.atomic_add(stats, ST_BROKEN, 1.0)


@wp.kernel
def bond_damage(bond_start: wp.array[wp.int32], bond_j: wp.array[wp.int32], damage: wp.array[float]):
    """Damage of each particle: the fraction of its bonds that broke (0 intact, 1 fully detached)."""
    i = wp.tid()
    n = bond_start[i + 1] - bond_start[i]
    broken = int(0)
    for b in range(bond_start[i], bond_start[i + 1]):
        if bond_j[b] == i:
            broken += 1
    damage[i] = float(broken) / float(wp.max(n, 1))


# ----------------------------------------------------------------------------- granular flow (neighbour renewal)
GRAIN_DIAMETER = wp.constant(0.9)
"""A new granular bond never gets a reference shorter than this many spacings (:func:`granular_renew_bonds`): the
grain size. Grains that meet closer are pushed apart to it; a lattice's nearest neighbours (1 spacing) are not."""


@wp.kernel
def granular_state(
    x: wp.array[wp.vec3],
    bond_start: wp.array[wp.int32],
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    vol: wp.array[float],
    kinv: wp.array[wp.mat33],
    granular: wp.array[wp.int32],
    floor: float,
    fp: wp.array[wp.mat33],
    fe: wp.array[wp.mat33],
):
    """Before the bonds of a granular particle are renewed: its elastic deformation ``F_e = F F_p^-1`` at the
    current positions, with the stretches clamped to [floor, 1 / floor] (the reference of new bonds goes through
    its inverse, thesis eq. 127); identity for a grain without bonds."""
    i = wp.tid()
    if granular[i] == 0:
        return
    xi0 = x[i]
    A = wp.mat33(0.0)
    nb = int(0)
    for b in range(bond_start[i], bond_start[i + 1]):
        j = bond_j[b]
        if j == i:
            continue
        A += vol[j] * wp.outer(x[j] - xi0, bond_xi[b])
        nb += 1
    if nb == 0:
        fe[i] = wp.identity(n=3, dtype=float)
        return
    U, s, V = rotation_svd(A * kinv[i] * wp.inverse(fp[i]))
    s = wp.vec3(wp.clamp(s[0], floor, 1.0 / floor), wp.clamp(s[1], floor, 1.0 / floor),
                wp.clamp(s[2], floor, 1.0 / floor))
    fe[i] = U * wp.diag(s) * wp.transpose(V)


@wp.kernel
def granular_renew_bonds(
    head: wp.array[wp.int32],
    nxt: wp.array[wp.int32],
    mask: int,
    inv_cell: float,
    x: wp.array[wp.vec3],
    granular: wp.array[wp.int32],
    world: wp.array[wp.int32],
    horizon: wp.array[float],
    spacing: wp.array[float],
    vol: wp.array[float],
    regularization: float,
    fe: wp.array[wp.mat33],
    fp: wp.array[wp.mat33],
    bond_start: wp.array[wp.int32],
    # outputs
    bond_j: wp.array[wp.int32],
    bond_xi: wp.array[wp.vec3],
    kinv: wp.array[wp.mat33],
    overflow: wp.array[wp.int32],
):
    """Neighbour renewal of a granular particle ``i`` in its own slot range (thesis eq. 127):

    - a bond whose particles are now farther apart than ``max(delta_i, delta_j)`` is dropped (grains that
      separate carry no tension); the others keep their reference (the non-affine elastic state stays; renewing
      every bond from the current positions instead made sand in a box creep, and a pile flow like a fluid);
    - a granular particle ``j`` now within the horizon and not yet bonded becomes a bond with the reference
      ``xi = (F_i^-1 + F_j^-1) (x_j - x_i) / 2``, ``F = F_e F_p`` (the current bond mapped back through both ends'
      deformation, so that its targets ``F_p xi`` are the bond with the elastic strain taken out), at least
      ``GRAIN_DIAMETER`` spacings long;
    - unused slots point to ``i`` (like broken bonds); ``K_i^-1`` is rebuilt.

    Both views of a bond take the same decisions from the same data, so bonds stay symmetric (the global matrix
    too) unless a particle's slots overflow (``overflow[0]``: the largest count that did not fit)."""
    i = wp.tid()
    if granular[i] == 0:
        return
    xi0 = x[i]
    wi = world[i]
    b0 = bond_start[i]
    cap = bond_start[i + 1] - b0
    Fi_inv = wp.inverse(fp[i]) * wp.inverse(fe[i])
    # 1) keep or drop the existing bonds, compacting the slots
    n = int(0)
    for k in range(cap):
        j = bond_j[b0 + k]
        if j == i:
            continue
        hz = wp.max(horizon[i], horizon[j])
        if wp.length_sq(x[j] - xi0) <= hz * hz:
            bond_j[b0 + n] = j
            bond_xi[b0 + n] = bond_xi[b0 + k]
            n += 1
    kept = n
    # 2) new neighbours
    ci = cell_of(xi0, inv_cell)
    lost = int(0)
    for dz in range(-1, 2):
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                c = wp.vec3i(ci[0] + dx, ci[1] + dy, ci[2] + dz)
                j = head[cell_bucket(c, wi, mask)]
                while j >= 0:
                    if j != i and granular[j] != 0 and world[j] == wi:
                        xj = x[j]
                        cj = cell_of(xj, inv_cell)
                        d = xj - xi0
                        hz = wp.max(horizon[i], horizon[j])
                        if cj[0] == c[0] and cj[1] == c[1] and cj[2] == c[2] and wp.length_sq(d) <= hz * hz:
                            known = int(0)
                            for k in range(kept):
                                if bond_j[b0 + k] == j:
                                    known = 1
                            if known == 0:
                                if n < cap:
                                    Fj_inv = wp.inverse(fp[j]) * wp.inverse(fe[j])
                                    d0 = 0.5 * ((Fi_inv + Fj_inv) * d)
                                    l0 = wp.length(d0)
                                    dmin = GRAIN_DIAMETER * wp.max(spacing[i], spacing[j])
                                    if l0 < dmin:
                                        d0 = d0 * (dmin / wp.max(l0, 1.0e-9 * dmin))
                                    bond_j[b0 + n] = j
                                    bond_xi[b0 + n] = d0
                                    n += 1
                                else:
                                    lost += 1
                    j = nxt[j]
    for k in range(n, cap):
        bond_j[b0 + k] = i
        bond_xi[b0 + k] = wp.vec3(0.0)
    if lost > 0:
        wp.atomic_max(overflow, 0, n + lost)
    K = wp.mat33(0.0)
    for k in range(n):
        xi = bond_xi[b0 + k]
        K += vol[bond_j[b0 + k]] * wp.outer(xi, xi)
    kinv[i] = shape_inverse(K, regularization)
