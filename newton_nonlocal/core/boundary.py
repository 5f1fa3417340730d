# SPDX-License-Identifier: Apache-2.0
"""Solid boundaries without boundary particles (thesis eq. 86-94, sec. 6.2).

Every Newton shape that collides with particles (``ShapeFlags.COLLIDE_PARTICLES``) is seen by the
particle solvers through its signed distance, evaluated on the fly with Newton's analytic SDF
functions (:mod:`newton.geometry`) or a :class:`warp.Mesh` closest-point query. Nothing is
precomputed per body: static, kinematic and dynamic shapes all go through :func:`shape_query`, which
reads the body pose and twist of the state being stepped.

The *semi-analytic* part is :func:`prototype_tables`: the neighbourhood of a particle with a full
lattice of neighbours (the "prototype particle" of eq. 85) is summed once, and so is the part of it
that lies behind a planar wall at distance ``d``. A solver looks those sums up per particle and wall
distance instead of sampling the solid with particles.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp
from newton import GeoType
from newton.geometry import sdf_box, sdf_capsule, sdf_cone, sdf_cylinder, sdf_plane, sdf_sphere

from .kernels import pair_weight_np

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

__all__ = [
    "TABLE_SIZE",
    "ShapeSet",
    "build_shape_set",
    "shape_slot",
    "shape_span",
    "prototype_tables",
    "shape_query",
    "sweep_shape",
    "table_lookup",
]

TABLE_SIZE = 64
"""Number of samples of the wall tables over ``d in [0, h]``."""

_AXIS_Z = 2  # Newton capsules, cylinders and cones are authored along local +Z


@wp.struct
class ShapeSet:
    """Device view of the shapes that particles collide with (indices into the model's shape arrays)."""

    count: int
    grouped: int  # 1: slots sorted by world (global shapes first), a particle visits only its world's
    glob: int  # global shapes (world -1), slots [0, glob) when grouped
    wstart: wp.array[int]  # (worlds + 1,) first slot of each world's shapes when grouped
    ids: wp.array[int]
    type: wp.array[int]
    body: wp.array[int]
    xform: wp.array[wp.transform]
    scale: wp.array[wp.vec3]
    source: wp.array[wp.uint64]
    world: wp.array[int]
    bound: wp.array[float]  # bounding radius in the shape frame [m]; < 0 means unbounded (planes)
    body_q: wp.array[wp.transform]
    body_qd: wp.array[wp.spatial_vector]
    body_com: wp.array[wp.vec3]


_SUPPORTED = {
    int(GeoType.PLANE): "PLANE",
    int(GeoType.SPHERE): "SPHERE",
    int(GeoType.CAPSULE): "CAPSULE",
    int(GeoType.ELLIPSOID): "ELLIPSOID",
    int(GeoType.CYLINDER): "CYLINDER",
    int(GeoType.BOX): "BOX",
    int(GeoType.MESH): "MESH",
    int(GeoType.CONE): "CONE",
    int(GeoType.CONVEX_MESH): "CONVEX_MESH",
}


def _shape_bound(model, s: int, geo_type: int, scale: np.ndarray) -> float:
    if geo_type == int(GeoType.PLANE):
        if scale[0] > 0.0 and scale[1] > 0.0:
            return float(0.5 * math.hypot(scale[0], scale[1]))
        return -1.0
    if geo_type == int(GeoType.SPHERE):
        return float(scale[0])
    if geo_type in (int(GeoType.CAPSULE),):
        return float(scale[0] + scale[1])
    if geo_type in (int(GeoType.CYLINDER), int(GeoType.CONE)):
        return float(math.hypot(scale[0], scale[1]))
    if geo_type in (int(GeoType.BOX), int(GeoType.ELLIPSOID)):
        return float(np.linalg.norm(scale[:3]))
    src = model.shape_source[s]
    pts = np.asarray(getattr(src, "vertices", np.zeros((1, 3))), dtype=np.float64)
    return float(np.max(np.linalg.norm(pts * np.abs(scale[None, :3]), axis=1))) if len(pts) else 0.0


def build_shape_set(model, *, solver_name: str) -> tuple[ShapeSet, list[int]]:
    """Collect the particle-colliding shapes of ``model`` into a :class:`ShapeSet`.

    Raises:
        ValueError: for a colliding shape type the particle solvers cannot represent (e.g. heightfields),
            naming the shape.
    """
    from newton import ShapeFlags

    device = model.device
    ids: list[int] = []
    bounds: list[float] = []
    if model.shape_count:
        types = model.shape_type.numpy()
        flags = model.shape_flags.numpy()
        scales = model.shape_scale.numpy()
        labels = getattr(model, "shape_label", None)
        for s in range(model.shape_count):
            if not (int(flags[s]) & int(ShapeFlags.COLLIDE_PARTICLES)):
                continue
            t = int(types[s])
            if t not in _SUPPORTED:
                name = labels[s] if labels is not None and s < len(labels) else f"#{s}"
                raise ValueError(
                    f"{solver_name}: shape {name!r} has type {GeoType(t).name}, which fluid boundaries do not "
                    f"support (supported: {', '.join(sorted(set(_SUPPORTED.values())))}). Clear its "
                    "COLLIDE_PARTICLES flag or use a mesh."
                )
            ids.append(s)
            bounds.append(_shape_bound(model, s, t, scales[s]))
    ss = ShapeSet()
    ss.count = len(ids)
    ss.grouped, ss.glob = 0, 0
    ss.wstart = wp.zeros(1, dtype=int, device=device)
    nw = int(getattr(model, "world_count", 1) or 1)
    if nw > 1 and ids:
        # several worlds: slots sorted by world (global shapes first, then world 0, 1, ...), so that a particle
        # loops over the global shapes and its own world's only (else every particle would test every world's
        # shapes: 64 replicated robot-in-sand worlds took 5.4x the wall time of 16)
        sw = model.shape_world.numpy()
        order = sorted(range(len(ids)), key=lambda k: (int(sw[ids[k]]) >= 0, int(sw[ids[k]]), k))
        ids, bounds = [ids[k] for k in order], [bounds[k] for k in order]
        wl = np.array([int(sw[s]) for s in ids])
        ss.grouped, ss.glob = 1, int(np.count_nonzero(wl < 0))
        start = np.searchsorted(wl, np.arange(nw + 1), side="left")
        ss.wstart = wp.array(start.astype(np.int32), dtype=int, device=device)
    ss.ids = wp.array(ids if ids else [0], dtype=int, device=device)
    ss.bound = wp.array(bounds if bounds else [0.0], dtype=float, device=device)
    if model.shape_count:
        ss.type = model.shape_type
        ss.body = model.shape_body
        ss.xform = model.shape_transform
        ss.scale = model.shape_scale
        ss.source = model.shape_source_ptr
        ss.world = model.shape_world
    else:
        ss.type = wp.zeros(1, dtype=int, device=device)
        ss.body = wp.full(1, -1, dtype=int, device=device)
        ss.xform = wp.zeros(1, dtype=wp.transform, device=device)
        ss.scale = wp.zeros(1, dtype=wp.vec3, device=device)
        ss.source = wp.zeros(1, dtype=wp.uint64, device=device)
        ss.world = wp.zeros(1, dtype=int, device=device)
    empty_q = wp.zeros(1, dtype=wp.transform, device=device)
    ss.body_q = empty_q
    ss.body_qd = wp.zeros(1, dtype=wp.spatial_vector, device=device)
    ss.body_com = model.body_com if model.body_count else wp.zeros(1, dtype=wp.vec3, device=device)
    return ss, ids


@wp.func
def _sdf_analytic(geo_type: int, scale: wp.vec3, p: wp.vec3) -> float:
    if geo_type == GeoType.SPHERE:
        return sdf_sphere(p, scale[0])
    if geo_type == GeoType.BOX:
        return sdf_box(p, scale[0], scale[1], scale[2])
    if geo_type == GeoType.CAPSULE:
        return sdf_capsule(p, scale[0], scale[1], _AXIS_Z)
    if geo_type == GeoType.CYLINDER:
        return sdf_cylinder(p, scale[0], scale[1], _AXIS_Z, -1.0, scale[2])
    if geo_type == GeoType.CONE:
        return sdf_cone(p, scale[0], scale[1], _AXIS_Z)
    if geo_type == GeoType.ELLIPSOID:
        # scaled-sphere bound: exact on the surface, conservative elsewhere
        k = wp.min(wp.min(scale[0], scale[1]), scale[2])
        q = wp.vec3(p[0] / scale[0], p[1] / scale[1], p[2] / scale[2])
        return (wp.length(q) - 1.0) * k
    if geo_type == GeoType.PLANE:
        return sdf_plane(p, scale[0] * 0.5, scale[1] * 0.5)
    return 1.0e10


@wp.func
def shape_span(shapes: ShapeSet, world: int) -> int:
    """How many shape slots a particle of ``world`` visits: every slot, or (several worlds) the global shapes and
    its own world's; loop ``for j in range(shape_span(shapes, w))`` with ``k = shape_slot(shapes, w, j)``."""
    if shapes.grouped == 0 or world < 0:
        return shapes.count
    return shapes.glob + shapes.wstart[world + 1] - shapes.wstart[world]


@wp.func
def shape_slot(shapes: ShapeSet, world: int, j: int) -> int:
    """Slot of the ``j``-th shape a particle of ``world`` visits (see :func:`shape_span`)."""
    if shapes.grouped == 0 or world < 0 or j < shapes.glob:
        return j
    return shapes.wstart[world] + j - shapes.glob


@wp.func
def shape_query(shapes: ShapeSet, k: int, x: wp.vec3, world: int, max_dist: float, eps: float):
    """Distance, outward normal and velocity of the ``k``-th colliding shape seen from point ``x``.

    Args:
        shapes: the colliding shapes and the body state they move with.
        k: index into ``shapes.ids``.
        x [m]: query point (world frame).
        world: world index of the querying particle (-1: global).
        max_dist [m]: shapes farther than this are reported as a miss.
        eps [m]: finite-difference step for analytic normals.

    Returns:
        ``(hit, d, n, v)``: ``hit`` 1 when the shape is within ``max_dist``; ``d`` [m] signed distance
        (negative inside the solid); ``n`` unit normal pointing out of the solid (world); ``v`` [m/s]
        velocity of the solid's closest surface point (world).
    """
    s = shapes.ids[k]
    n = wp.vec3(0.0, 0.0, 1.0)
    v = wp.vec3(0.0)
    sw = shapes.world[s]
    if sw != -1 and world != -1 and sw != world:
        return 0, 1.0e10, n, v
    b = shapes.body[s]
    X = shapes.xform[s]
    if b >= 0:
        X = wp.transform_multiply(shapes.body_q[b], X)
    xl = wp.transform_point(wp.transform_inverse(X), x)
    bound = shapes.bound[k]
    if bound >= 0.0 and wp.length(xl) > bound + max_dist:
        return 0, 1.0e10, n, v
    t = shapes.type[s]
    sc = shapes.scale[s]
    d = float(1.0e10)
    nl = wp.vec3(0.0, 0.0, 1.0)
    if t == GeoType.MESH or t == GeoType.CONVEX_MESH:
        mid = shapes.source[s]
        inv = wp.vec3(1.0 / sc[0], 1.0 / sc[1], 1.0 / sc[2])
        smin = wp.min(wp.min(wp.abs(sc[0]), wp.abs(sc[1])), wp.abs(sc[2]))
        q = wp.mesh_query_point_sign_normal(mid, wp.cw_mul(xl, inv), max_dist / smin + eps)
        if not q.result:
            return 0, 1.0e10, n, v
        cp = wp.cw_mul(wp.mesh_eval_position(mid, q.face, q.u, q.v), sc)
        delta = xl - cp
        dl = wp.length(delta)
        d = dl * q.sign
        if dl > 1.0e-12:
            nl = delta / dl * q.sign
        else:
            fn = wp.mesh_eval_face_normal(mid, q.face)
            nl = wp.normalize(wp.cw_mul(fn, inv))
    elif t == GeoType.PLANE and (sc[0] <= 0.0 or sc[1] <= 0.0):
        d = xl[2]
    else:
        # the distance and its central-difference gradient from ONE inlined copy of the analytic SDFs: a while
        # loop is not unrolled (six separate calls made every shape query seven copies of all SDFs; with the
        # sweep's unrolled loop the SPH kernels took > 10 min to compile for CUDA, measured 2026-12-24)
        g = wp.vec3(0.0)
        m = int(0)
        while m < 7:
            e = wp.vec3(0.0)
            sgn = float(0.0)
            if m > 0:
                a = (m - 1) // 2
                sgn = 1.0 - 2.0 * float((m - 1) % 2)
                e = wp.vec3(float(a == 0), float(a == 1), float(a == 2))
            val = _sdf_analytic(t, sc, xl + (sgn * eps) * e)
            if m == 0:
                d = val
                if d > max_dist:
                    return 0, d, n, v
            else:
                g += e * (sgn * val)
            m += 1
        gl = wp.length(g)
        if gl > 1.0e-20:
            nl = g / gl
    if d > max_dist:
        return 0, d, n, v
    n = wp.transform_vector(X, nl)
    if b >= 0:
        qd = shapes.body_qd[b]
        com = wp.transform_point(shapes.body_q[b], shapes.body_com[b])
        cp_w = x - d * n
        v = wp.spatial_top(qd) + wp.cross(wp.spatial_bottom(qd), cp_w - com)
    return 1, d, n, v


@wp.func
def sweep_shape(shapes: ShapeSet, k: int, x0: wp.vec3, x1: wp.vec3, world: int, reach: float, clearance: float,
                eps: float):
    """End point of the path ``x0 -> x1`` [m] stopped where it first comes within ``clearance / 4`` of shape ``k``.

    The path is sphere-traced on the shape's unsigned distance (at most 16 steps), so a point cannot cross a
    sheet thinner than its displacement (no tunnelling). Returns ``x1`` when the path stays clear.
    """
    seg = x1 - x0
    L = wp.length(seg)
    if L <= 1.0e-12:
        return x1
    dirn = seg / L
    t = float(0.0)
    it = int(0)
    while it < 16:  # a while loop: not unrolled into 16 inlined shape queries
        hh, dd, nn, vv = shape_query(shapes, k, x0 + t * dirn, world, reach, eps)
        if hh == 0:
            t = L
            break
        step = wp.abs(dd) - 0.25 * clearance
        if step <= 0.0:
            break
        t = t + step
        if t >= L:
            break
        it += 1
    if t < L:
        return x0 + t * dirn
    return x1


@wp.func
def table_lookup(table: wp.array[wp.vec4], d: float, h: float) -> wp.vec4:
    """Linear interpolation of a wall table (see :func:`prototype_tables`) at wall distance ``d`` [m]."""
    if d >= h:
        return wp.vec4(0.0)
    n = table.shape[0]
    u = wp.max(d, 0.0) / h * float(n - 1)
    i = wp.min(int(u), n - 2)
    f = u - float(i)
    return table[i] * (1.0 - f) + table[i + 1] * f


def prototype_lattice(spacing: float, h: float, dim: int):
    """The prototype particle's neighbours: lattice offsets ``g`` ``(n, dim)`` [m] within ``0 < r < h``, their
    distances ``r`` and pair weights ``w`` (:func:`~newton_nonlocal.core.kernels.pair_weight_np`), float64."""
    m = int(math.ceil(h / spacing)) + 1
    r1 = np.arange(-m, m + 1, dtype=np.float64) * spacing
    g = np.stack(np.meshgrid(*([r1] * dim), indexing="ij"), axis=-1).reshape(-1, dim)
    r = np.linalg.norm(g, axis=1)
    keep = (r > 1e-12) & (r < h)
    g, r = g[keep], r[keep]
    return g, r, pair_weight_np(r, h, dim)


def viscosity_scale(spacing: float, h: float, dim: int) -> float:
    """Calibration ``C`` of the Morris viscous pair force (SPH ``pair_morris_force``) on the prototype lattice.

    The pair sum ``sum_j C V w_j / (r_j^2 + 0.01 h^2) (v_j - v_i)`` (``w = -r W'``, ``V = spacing^dim``) of a smooth
    field is, to second order on a cubic lattice, ``C V sum_j w y_x^2 / (r^2 + 0.01 h^2)`` times the Laplacian of
    ``v`` (odd moments vanish, the second moment is isotropic); ``C`` makes that factor 1. About 1.04 in 2D at
    h = 2.2 spacings (the cubic spline's sum, not its integral)."""
    g, r, w = prototype_lattice(spacing, h, dim)
    return float(1.0 / (spacing**dim * np.sum(w * g[:, 0] ** 2 / (r**2 + 0.01 * h * h))))


def wall_viscosity_table(spacing: float, h: float, dim: int, size: int = TABLE_SIZE) -> np.ndarray:
    """No-slip wall table of the Morris viscosity (SPH ``wall_viscosity``): for a planar solid at distance ``d``
    (``d = linspace(0, h, size)``), ``T(d) = C V sum_ghosts beta w / (r^2 + 0.01 h^2)`` over the prototype's
    lattice offsets inside the solid, ``C`` = :func:`viscosity_scale`, ``V = spacing^dim`` [1/m^2].

    The ghosts carry the velocity extrapolated through the wall (Morris, Fox & Zhu 1997): a ghost at depth ``d_B``
    behind the wall has ``v_i - v_ghost = beta (v_i - v_s)``, ``beta = 1 + d_B / max(d, spacing / 2)``, which is
    exact for a linear shear that vanishes at the wall, so the fluid and ghost sums together give zero viscous force
    in Couette flow. The particle's viscous acceleration from the wall is then ``-2 nu T(d) (v_i - v_s)``. Averaged
    over one spacing in ``d``, as :func:`prototype_tables`."""
    g, r, w = prototype_lattice(spacing, h, dim)
    c = viscosity_scale(spacing, h, dim) * spacing**dim * w / (r**2 + 0.01 * h * h)
    yn = g[:, -1]
    sub = (np.arange(64) + 0.5) / 64.0 - 0.5
    out = np.zeros(size)
    for k, d in enumerate(np.linspace(0.0, h, size)):
        acc = 0.0
        for u in d + sub * spacing:
            inside = yn < -u
            depth = -yn[inside] - u
            acc += np.sum(c[inside] * (1.0 + depth / max(u, 0.5 * spacing)))
        out[k] = acc / len(sub)
    return out


@wp.func
def scalar_table_lookup(table: wp.array[float], d: float, h: float) -> float:
    """Linear interpolation of a scalar wall table over ``d in [0, h]`` (0 beyond ``h``)."""
    if d >= h:
        return 0.0
    n = table.shape[0]
    u = wp.max(d, 0.0) / h * float(n - 1)
    i = wp.min(int(u), n - 2)
    f = u - float(i)
    return table[i] * (1.0 - f) + table[i + 1] * f


def prototype_tables(spacing: float, h: float, dim: int, size: int = TABLE_SIZE):
    """Neighbourhood sums of the full-neighbourhood prototype particle (thesis eq. 85, 88).

    The prototype sits on a regular lattice of spacing ``spacing`` (the lattice the authoring helpers
    sample). With the pair weight ``w(r)`` (:func:`~newton_nonlocal.core.kernels.pair_weight_np`):

    - ``alpha0 = sum_j w``, ``A0 = sum_j w / r^2``, ``w0 = W(0)``;
    - the wall table, for a planar solid at distance ``d`` (normal ``n`` from the solid to the particle)
      holds the part of the neighbourhood inside the solid: ``alpha_s(d) = sum w``,
      ``A_s(d) = sum w / r^2``, ``g_s(d) = sum w (-y.n) / r^2`` (so that the missing gradient sum is
      ``S_s = -n g_s``) and ``m_s(d) = sum w (y.n)^2 / r^2`` (the normal-normal moment of the missing pairs). The step functions of ``d`` are averaged over one spacing, which makes them
      continuous and exact for a wall one half spacing from a lattice layer.

    Returns:
        ``(alpha0, A0, w0, table)`` with ``table`` of shape ``(size, 4)`` (float64) sampled at
        ``d = linspace(0, h, size)``.
    """
    g, r, w = prototype_lattice(spacing, h, dim)
    alpha0 = float(np.sum(w))
    A0 = float(np.sum(w / r**2))
    w0 = float(pair_weight_np(np.array([0.0]), h, dim)[0])
    yn = g[:, -1]  # component along the wall normal
    ds = np.linspace(0.0, h, size)
    sub = (np.arange(64) + 0.5) / 64.0 - 0.5
    table = np.zeros((size, 4))
    for k, d in enumerate(ds):
        acc = np.zeros(4)
        for u in d + sub * spacing:
            inside = yn < -u
            wi, ri, yi = w[inside], r[inside], yn[inside]
            acc += (np.sum(wi), np.sum(wi / ri**2), np.sum(wi * -yi / ri**2), np.sum(wi * yi**2 / ri**2))
        table[k] = acc / len(sub)
    return alpha0, A0, w0, table


@wp.kernel
def add_wrench(impulse: wp.array[wp.spatial_vector], timer: wp.array[float], body_f: wp.array[wp.spatial_vector]):
    """``body_f += impulse / timer[2]`` (``timer[2]``: the step's dt): the mean wrench [N, N m] of the last step from
    the impulse a solver summed over its substeps (shared by both solvers' body reaction)."""
    b = wp.tid()
    body_f[b] = body_f[b] + impulse[b] / timer[2]


def touches_dynamic_body(model, shape_ids) -> bool:
    """True when one of the shapes ``shape_ids`` (those the particles collide with) belongs to a body with mass."""
    if model.body_count == 0 or shape_ids is None or len(shape_ids) == 0:
        return False
    body = model.shape_body.numpy()
    mass = model.body_mass.numpy()
    return any(body[int(k)] >= 0 and mass[body[int(k)]] > 0.0 for k in shape_ids)


@wp.func
def advance_pose(q: wp.transform, qd: wp.spatial_vector, com_local: wp.vec3, dt: float) -> wp.transform:
    """Pose of a rigid body after ``dt`` [s] at the constant twist ``qd`` (COM velocity and angular velocity, world
    frame, Newton's convention)."""
    v = wp.spatial_top(qd)
    w = wp.spatial_bottom(qd)
    r = wp.transform_get_rotation(q)
    com = wp.transform_point(q, com_local)
    wl = wp.length(w)
    if wl > 1.0e-9:
        r = wp.normalize(wp.quat_from_axis_angle(w / wl, wl * dt) * r)
    com = com + v * dt
    return wp.transform(com - wp.quat_rotate(r, com_local), r)


@wp.kernel
def predict_body_poses(body_q: wp.array[wp.transform], body_qd: wp.array[wp.spatial_vector],
                       body_mass: wp.array[float], body_com: wp.array[wp.vec3], dt: float,
                       out: wp.array[wp.transform]):
    """Pose of each dynamic body (mass > 0) after ``dt`` [s] at its current twist (:func:`advance_pose`); other
    bodies keep their pose. The lagged coupling shows the particles the bodies where they will be when the reaction
    acts."""
    b = wp.tid()
    if body_mass[b] <= 0.0:
        out[b] = body_q[b]
        return
    out[b] = advance_pose(body_q[b], body_qd[b], body_com[b], dt)
