# SPDX-License-Identifier: Apache-2.0
"""Scene authoring helpers: fluid volumes and peridynamic bodies on a Newton :class:`~newton.ModelBuilder` (SI units).

Every helper samples a regular lattice of the given ``spacing`` [m] (particle radius = spacing / 2,
mass = rho0 * spacing^dim), registers the material as an ``sph:material`` row of the builder and
tags the particles with it. ``dimension=2`` samples one layer in the plane ``axis = plane_y`` normal to
``plane_axis`` for :class:`SolverNonlocalSPH` in 2D mode (mass per unit thickness).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import warp as wp

from .core.kernels import quat_to_matrix_np
from .materials import FluidMaterial, GranularMaterial, ViscoelasticMaterial
from .solvers.peridynamics.solver_projective_peridynamics import SolverProjectivePeridynamics
from .solvers.sph.solver_nonlocal_sph import NAMESPACE, SolverNonlocalSPH

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

__all__ = [
    "add_cloth_grid",
    "add_bonds",
    "add_cloth_mesh",
    "add_elastic_box",
    "add_elastic_mesh",
    "add_elastic_particles",
    "add_fluid_box",
    "add_fluid_mesh",
    "add_fluid_particles",
    "add_rod",
    "attach_particles",
    "elastic_material_row",
    "fluid_material_row",
    "pin_particles",
    "sample_mesh_interior",
]


def _check_spacing(spacing, where: str) -> float:
    try:
        s = float(spacing)
    except (TypeError, ValueError):
        raise TypeError(f"{where}: spacing must be a length in m, got {spacing!r}") from None
    if not (math.isfinite(s) and s > 0.0):
        raise ValueError(f"{where}: spacing must be a positive finite length in m, got {spacing!r}")
    return s


def _check_positions(positions, where: str, what: str) -> np.ndarray:
    """``(N, 3)`` finite positions [m] as float64, or an error naming the first bad one."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"{where}: positions must have shape (N, 3), got {pos.shape}")
    if len(pos) == 0:
        raise ValueError(f"{where}: no positions given (empty {what})")
    bad = np.where(~np.all(np.isfinite(pos), axis=1))[0]
    if len(bad):
        raise ValueError(f"{where}: position {int(bad[0])} is not finite: {pos[bad[0]]}")
    return pos


def _check_material(material, where: str) -> FluidMaterial:
    if not isinstance(material, FluidMaterial):
        raise TypeError(
            f"{where}: material must be a newton_nonlocal.FluidMaterial, got {type(material).__name__} ({material!r})"
        )
    return material


def _vec3(v, name: str, where: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: {name} must be 3 finite numbers [m], got {v!r}")
    return a


def fluid_material_row(builder, material: FluidMaterial) -> int:
    """Row of ``material`` in the builder's ``sph:material`` table (added once per builder)."""
    SolverNonlocalSPH.register_custom_attributes(builder)
    rows = builder.__dict__.setdefault("_newton_nonlocal_fluid_rows", {})
    key = (material.density, material.viscosity, material.surface_tension, material.diffusivity, material.name)
    if key not in rows:
        r = builder.add_custom_values(
            **{f"{NAMESPACE}:material_density": material.density, f"{NAMESPACE}:material_viscosity": material.viscosity,
               f"{NAMESPACE}:material_surface_tension": material.surface_tension,
               f"{NAMESPACE}:material_diffusivity": material.diffusivity}
        )
        rows[key] = int(r[f"{NAMESPACE}:material_density"])
    return rows[key]


def add_fluid_particles(
    builder,
    positions,
    *,
    spacing: float,
    material: FluidMaterial,
    velocities=None,
    dimension: int = 3,
) -> range:
    """Add fluid particles at arbitrary ``positions`` (shape ``(N, 3)`` [m]) sampled at ``spacing`` [m].

    Returns:
        the range of new particle indices.
    """
    where = "add_fluid_particles"
    dx = _check_spacing(spacing, where)
    _check_material(material, where)
    if dimension not in (2, 3):
        raise ValueError(f"{where}: dimension must be 2 or 3, got {dimension!r}")
    pos = _check_positions(positions, where, "fluid")
    if velocities is None:
        vel = np.zeros_like(pos)
    else:
        vel = np.broadcast_to(np.asarray(velocities, dtype=np.float64), pos.shape)
        if not np.all(np.isfinite(vel)):
            raise ValueError(f"{where}: velocities must be finite [m/s]")
    row = fluid_material_row(builder, material)
    mass = material.density * dx**dimension
    start = builder.particle_count
    builder.add_particles(
        pos=[tuple(p) for p in pos],
        vel=[tuple(v) for v in vel],
        mass=[mass] * len(pos),
        radius=[0.5 * dx] * len(pos),
        custom_attributes={f"{NAMESPACE}:material": [row] * len(pos)},
    )
    return range(start, builder.particle_count)


def add_fluid_box(
    builder,
    *,
    lower: Sequence[float],
    upper: Sequence[float],
    spacing: float,
    material: FluidMaterial,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
    dimension: int = 3,
    plane_axis: int = 1,
    jitter: float = 0.0,
    seed: int = 0,
) -> range:
    """Fill the axis-aligned box ``[lower, upper]`` [m] with fluid on a cell-centred lattice.

    Particles sit half a spacing inside the box faces, so a box that touches a wall leaves the
    particles at rest ``spacing / 2`` from it. ``jitter`` [spacings] perturbs positions (seeded).
    In 2D the layer lies at the middle of the box along ``plane_axis``.
    """
    where = "add_fluid_box"
    dx = _check_spacing(spacing, where)
    lo, hi = _vec3(lower, "lower", where), _vec3(upper, "upper", where)
    counts = np.floor((hi - lo) / dx + 1e-6).astype(int)
    if dimension == 2:
        counts[plane_axis] = 1
    if np.any(counts < 1):
        raise ValueError(
            f"{where}: box {lo.tolist()}..{hi.tolist()} m holds no particle at spacing {dx} m (empty fluid)"
        )
    axes = []
    for a in range(3):
        if dimension == 2 and a == plane_axis:
            axes.append(np.array([0.5 * (lo[a] + hi[a])]))
        else:
            c = lo[a] + 0.5 * ((hi[a] - lo[a]) - counts[a] * dx)  # centre the lattice in the box
            axes.append(c + (np.arange(counts[a]) + 0.5) * dx)
    pos = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if jitter:
        rng = np.random.default_rng(seed)
        j = rng.uniform(-jitter * dx, jitter * dx, pos.shape)
        if dimension == 2:
            j[:, plane_axis] = 0.0
        pos = pos + j
    return add_fluid_particles(builder, pos, spacing=dx, material=material, velocities=velocity, dimension=dimension)


def sphere_points(center, radius: float, spacing: float, *, dimension: int = 3, plane_axis: int = 1,
                  axes=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Points ``(N, 3)`` [m] filling a sphere (2D: a disc normal to ``plane_axis``) in concentric shells one
    ``spacing`` apart, the outermost half a spacing inside ``radius``; each shell holds ``round(area / dx^(d-1))``
    points (a ring evenly, a sphere on a Fibonacci spiral). Unlike a lattice cut, the surface is smooth at the
    particle scale (a lattice disc has a staircase surface about 27 % longer than the circle). ``axes`` scales
    the result into an ellipsoid (volume-preserving if the product is one)."""
    c = np.asarray(center, dtype=np.float64).reshape(3)
    dx = float(spacing)
    pts = []
    rk = float(radius) - 0.5 * dx
    shell = 0
    golden = math.pi * (3.0 - math.sqrt(5.0))
    while rk > 0.3 * dx:
        if dimension == 2:
            n = max(int(round(2.0 * math.pi * rk / dx)), 1)
            th = 2.0 * math.pi * (np.arange(n) + 0.5 * (shell % 2)) / n
            u, w = np.cos(th), np.sin(th)
            q = np.zeros((n, 3))
            a0, a1 = [a for a in range(3) if a != plane_axis]
            q[:, a0], q[:, a1] = rk * u, rk * w
        else:
            n = max(int(round(4.0 * math.pi * rk * rk / (dx * dx))), 1)
            k = np.arange(n) + 0.5
            z = 1.0 - 2.0 * k / n
            rr = np.sqrt(np.maximum(1.0 - z * z, 0.0))
            ph = golden * k + shell * 0.7
            q = rk * np.stack([rr * np.cos(ph), rr * np.sin(ph), z], 1)
        pts.append(q)
        rk -= dx
        shell += 1
    if rk > -0.2 * dx:
        pts.append(np.zeros((1, 3)))
    out = np.concatenate(pts, 0) * np.asarray(axes, dtype=np.float64).reshape(1, 3)
    return out + c


def add_fluid_sphere(
    builder,
    *,
    center: Sequence[float],
    radius: float,
    spacing: float,
    material: FluidMaterial,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
    dimension: int = 3,
    plane_axis: int = 1,
    axes: Sequence[float] = (1.0, 1.0, 1.0),
) -> range:
    """A drop: fluid filling a sphere (2D: a disc) of ``radius`` [m] in concentric shells (:func:`sphere_points`),
    optionally stretched by ``axes`` into an ellipsoid. Use it for drops with surface tension: a drop cut from a
    lattice starts with a staircase surface whose excess energy goes into violent motion."""
    where = "add_fluid_sphere"
    dx = _check_spacing(spacing, where)
    r = float(radius)
    if not (math.isfinite(r) and r >= dx):
        raise ValueError(f"{where}: radius = {radius!r} m must be finite and at least one spacing ({dx} m)")
    ax = _vec3(axes, "axes", where)
    if np.any(ax <= 0.0):
        raise ValueError(f"{where}: axes = {ax.tolist()} must be positive scale factors")
    pos = sphere_points(_vec3(center, "center", where), r, dx, dimension=dimension, plane_axis=plane_axis, axes=ax)
    return add_fluid_particles(builder, pos, spacing=dx, material=material, velocities=velocity, dimension=dimension)


@wp.kernel
def _inside_mesh(mesh: wp.uint64, pts: wp.array[wp.vec3], out: wp.array[wp.int32]):
    i = wp.tid()
    q = wp.mesh_query_point_sign_winding_number(mesh, pts[i], 1.0e6, 2.0, 0.5)
    out[i] = 0
    if q.result and q.sign < 0.0:
        out[i] = 1


def _xform_points(pts: np.ndarray, xform) -> np.ndarray:
    if xform is None:
        return pts
    t = np.array(xform.p, dtype=np.float64)
    R = quat_to_matrix_np(xform.q)
    return pts @ R.T + t


def sample_mesh_interior(v: np.ndarray, idx: np.ndarray, dx: float, xform, where: str) -> np.ndarray:
    """Cell-centred lattice points of spacing ``dx`` [m] inside the closed mesh ``(v, idx)`` (winding number),
    placed by ``xform``. Shared by the fluid and the elastic mesh helpers."""
    lo, hi = v.min(axis=0), v.max(axis=0)
    counts = np.floor((hi - lo) / dx + 1e-6).astype(int)  # 0.2 / 0.05 is 3.99999...
    axes = [lo[a] + 0.5 * ((hi[a] - lo[a]) - counts[a] * dx) + (np.arange(max(counts[a], 0)) + 0.5) * dx for a in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if len(pts) == 0:
        raise ValueError(f"{where}: the mesh is smaller than one spacing ({dx} m): empty body")
    mesh = wp.Mesh(points=wp.array(v, dtype=wp.vec3, device="cpu"), indices=wp.array(idx, dtype=int, device="cpu"),
                   support_winding_number=True)
    inside = wp.zeros(len(pts), dtype=wp.int32, device="cpu")
    wp.launch(_inside_mesh, dim=len(pts), inputs=[mesh.id, wp.array(pts, dtype=wp.vec3, device="cpu"), inside],
              device="cpu")
    pts = pts[inside.numpy() == 1]
    if len(pts) == 0:
        raise ValueError(f"{where}: no lattice point at spacing {dx} m lies inside the mesh (open or tiny mesh?)")
    return _xform_points(pts, xform)


def add_fluid_mesh(
    builder,
    vertices,
    indices,
    *,
    spacing: float,
    material: FluidMaterial,
    xform: wp.transform | None = None,
    scale: float = 1.0,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
) -> range:
    """Fill the inside of a closed triangle mesh with fluid sampled on a lattice of ``spacing`` [m].

    Args:
        vertices: ``(V, 3)`` mesh vertices [m] in the mesh frame.
        indices: ``(F, 3)`` or flat triangle indices; the mesh must be closed (winding-number inside test).
        xform: placement of the mesh frame in the world.
        scale: uniform scale applied to the vertices before ``xform``.
    """
    where = "add_fluid_mesh"
    dx = _check_spacing(spacing, where)
    _check_material(material, where)
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3) * float(scale)
    idx = np.asarray(indices, dtype=np.int32).reshape(-1)
    if len(v) < 4 or len(idx) < 12:
        raise ValueError(f"{where}: a closed mesh needs at least 4 vertices and 4 triangles")
    pts = sample_mesh_interior(v, idx, dx, xform, where)
    return add_fluid_particles(builder, pts, spacing=dx, material=material, velocities=velocity)


# ============================================================================ peridynamic bodies
# Every helper creates one *body* (a row of the ``pd:body`` table: kind and spacing) whose particles bond only
# with each other. Particle volume V, mass rho V (0 for pinned particles: kinematic in Newton's convention),
# radius spacing / 2 unless stated.


def _check_elastic(material, where: str):
    from .materials import ElasticMaterial

    if not isinstance(material, ElasticMaterial):
        raise TypeError(
            f"{where}: material must be a newton_nonlocal.ElasticMaterial, got {type(material).__name__} ({material!r})"
        )
    return material


def elastic_material_row(builder, material) -> int:
    """Row of ``material`` in the builder's ``pd:material`` table (added once per builder)."""
    from .solvers.peridynamics.solver_projective_peridynamics import NAMESPACE as PD

    SolverProjectivePeridynamics.register_custom_attributes(builder)
    rows = builder.__dict__.setdefault("_newton_nonlocal_elastic_rows", {})
    key = (type(material).__name__, tuple(sorted(material.as_dict().items())))  # a Granular and a Plastic row differ
    if key not in rows:
        r = builder.add_custom_values(**{
            f"{PD}:material_youngs_modulus": material.youngs_modulus,
            f"{PD}:material_poisson_ratio": material.poisson_ratio,
            f"{PD}:material_density": material.density,
            f"{PD}:material_damping": material.damping,
            f"{PD}:material_deviatoric_fraction": material.deviatoric_fraction,
            f"{PD}:material_friction": material.friction,
            f"{PD}:material_critical_stretch": float(getattr(material, "critical_stretch", 0.0)),
            # Drucker-Prager (PlasticMaterial); friction_angle < 0 marks a purely elastic row
            f"{PD}:material_friction_angle": float(getattr(material, "friction_angle", -1.0)),
            f"{PD}:material_cohesion": float(getattr(material, "cohesion", 0.0)),
            f"{PD}:material_dp_match": 1 if getattr(material, "match", "compression") == "plane_strain" else 0,
            # 1: the particles renew their bonds every substep (granular and viscoelastic materials)
            f"{PD}:material_granular": 1 if isinstance(material, (GranularMaterial, ViscoelasticMaterial)) else 0,
            # Maxwell viscosity [Pa s] (ViscoelasticMaterial); 0 = none
            f"{PD}:material_viscosity": float(getattr(material, "viscosity", 0.0)),
        })
        rows[key] = int(r[f"{PD}:material_youngs_modulus"])
    return rows[key]


_KIND = {"solid": 3, "shell": 2, "rod": 1}


def _set_particle_attr(builder, key: str, indices, values) -> None:
    attr = builder.custom_attributes[key]
    if attr.values is None:
        attr.values = {}
    for i, v in zip(indices, values, strict=True):
        attr.values[int(i)] = v


def add_elastic_particles(
    builder,
    positions,
    *,
    spacing: float,
    material,
    kind: str = "solid",
    volume=None,
    velocities=None,
    radius=None,
    collide=None,
) -> range:
    """Add one peridynamic body made of particles at ``positions`` (``(N, 3)`` [m]) sampled at ``spacing`` [m].

    Args:
        kind: ``"solid"``, ``"shell"`` (one layer, e.g. cloth) or ``"rod"``: selects the calibration lattice.
        volume: per-particle volume [m^3] (scalar or ``(N,)``); default ``spacing^3``.
        velocities: initial velocities [m/s] (``(3,)`` or ``(N, 3)``).
        radius: contact radius [m] (default ``spacing / 2``).
        collide: ``(N,)`` 0/1, particles that collide (default all).

    Returns:
        the range of new particle indices.
    """
    from .solvers.peridynamics.solver_projective_peridynamics import NAMESPACE as PD

    where = "add_elastic_particles"
    dx = _check_spacing(spacing, where)
    _check_elastic(material, where)
    if kind not in _KIND:
        raise ValueError(f"{where}: kind must be 'solid', 'shell' or 'rod', got {kind!r}")
    pos = _check_positions(positions, where, "body")
    n = len(pos)
    vol = np.broadcast_to(np.asarray(dx**3 if volume is None else volume, dtype=np.float64), (n,))
    if not np.all(np.isfinite(vol) & (vol > 0.0)):
        raise ValueError(f"{where}: volume must be positive [m^3]")
    vel = np.zeros_like(pos) if velocities is None else np.broadcast_to(np.asarray(velocities, np.float64), pos.shape)
    if not np.all(np.isfinite(vel)):
        raise ValueError(f"{where}: velocities must be finite [m/s]")
    rad = np.broadcast_to(np.asarray(0.5 * dx if radius is None else radius, dtype=np.float64), (n,))
    col = np.ones(n, np.int32) if collide is None else np.asarray(collide, np.int32).reshape(n)
    mrow = elastic_material_row(builder, material)
    brow = int(builder.add_custom_values(**{f"{PD}:body_kind": _KIND[kind], f"{PD}:body_spacing": dx})[f"{PD}:body_kind"])
    start = builder.particle_count
    builder.add_particles(
        pos=[tuple(p) for p in pos],
        vel=[tuple(v) for v in vel],
        mass=(material.density * vol).tolist(),
        radius=rad.tolist(),
        custom_attributes={
            f"{PD}:material": [mrow] * n,
            f"{PD}:body": [brow] * n,
            f"{PD}:volume": vol.tolist(),
            f"{PD}:collide": col.tolist(),
        },
    )
    return range(start, builder.particle_count)


def add_elastic_box(
    builder,
    *,
    lower: Sequence[float],
    upper: Sequence[float],
    spacing: float,
    material,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
    jitter: float = 0.0,
    seed: int = 0,
) -> range:
    """Fill the axis-aligned box ``[lower, upper]`` [m] with one elastic body on a cell-centred lattice of
    ``spacing`` [m] (particles half a spacing inside the faces). ``jitter`` [spacings] perturbs positions."""
    where = "add_elastic_box"
    dx = _check_spacing(spacing, where)
    lo, hi = _vec3(lower, "lower", where), _vec3(upper, "upper", where)
    counts = np.floor((hi - lo) / dx + 1e-6).astype(int)
    if np.any(counts < 1):
        raise ValueError(f"{where}: box {lo.tolist()}..{hi.tolist()} m holds no particle at spacing {dx} m (empty body)")
    axes = [lo[a] + 0.5 * ((hi[a] - lo[a]) - counts[a] * dx) + (np.arange(counts[a]) + 0.5) * dx for a in range(3)]
    pos = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if jitter:
        pos = pos + np.random.default_rng(seed).uniform(-jitter * dx, jitter * dx, pos.shape)
    return add_elastic_particles(builder, pos, spacing=dx, material=material, velocities=velocity)


def add_elastic_mesh(
    builder,
    vertices,
    indices,
    *,
    spacing: float,
    material,
    xform: wp.transform | None = None,
    scale: float = 1.0,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
) -> range:
    """Fill the inside of a closed triangle mesh (e.g. Newton's bundled bunny) with one elastic body sampled on
    a lattice of ``spacing`` [m]; ``xform`` places the mesh frame, ``scale`` scales its vertices first."""
    where = "add_elastic_mesh"
    dx = _check_spacing(spacing, where)
    _check_elastic(material, where)
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3) * float(scale)
    idx = np.asarray(indices, dtype=np.int32).reshape(-1)
    if len(v) < 4 or len(idx) < 12:
        raise ValueError(f"{where}: a closed mesh needs at least 4 vertices and 4 triangles")
    pts = sample_mesh_interior(v, idx, dx, xform, where)
    return add_elastic_particles(builder, pts, spacing=dx, material=material, velocities=velocity)


def add_cloth_grid(
    builder,
    *,
    center: Sequence[float],
    size: Sequence[float],
    spacing: float,
    thickness: float,
    material,
    rotation: wp.quat | None = None,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
) -> range:
    """A rectangular cloth (one layer of particles, a *shell*) of ``size = (Lx, Ly)`` [m] in its local x-y
    plane, centred at ``center`` and turned by ``rotation``. ``thickness`` [m] sets mass and stiffness per area
    (V = spacing^2 thickness). Particle ``(ix, iy)`` is at index ``start + ix * ny + iy``."""
    where = "add_cloth_grid"
    dx = _check_spacing(spacing, where)
    t = _check_spacing(thickness, where + " (thickness)")
    c = _vec3(center, "center", where)
    L = np.asarray(size, dtype=np.float64).reshape(-1)
    if L.shape != (2,) or not np.all(np.isfinite(L) & (L > 0)):
        raise ValueError(f"{where}: size must be two positive lengths (Lx, Ly) [m], got {size!r}")
    nx, ny = (int(np.floor(l / dx + 1e-6)) + 1 for l in L)
    if nx < 2 or ny < 2:
        raise ValueError(f"{where}: a {L.tolist()} m cloth at spacing {dx} m has fewer than 2 x 2 particles")
    gx = (np.arange(nx) - 0.5 * (nx - 1)) * dx
    gy = (np.arange(ny) - 0.5 * (ny - 1)) * dx
    loc = np.stack(np.meshgrid(gx, gy, [0.0], indexing="ij"), -1).reshape(-1, 3)
    q = rotation if rotation is not None else wp.quat_identity()
    pos = _xform_points(loc, wp.transform(wp.vec3(*c), q))
    return add_elastic_particles(builder, pos, spacing=dx, material=material, kind="shell", volume=dx * dx * t,
                                 velocities=velocity)


def add_cloth_mesh(builder, vertices, indices, *, thickness: float, material, velocity=(0.0, 0.0, 0.0)) -> range:
    """A cloth (shell) with one particle per vertex of a triangle mesh [m]; each particle gets a third of its
    triangles' area times ``thickness`` [m] as volume; the spacing is the median edge length."""
    where = "add_cloth_mesh"
    t = _check_spacing(thickness, where + " (thickness)")
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
    if len(v) < 3 or len(tri) < 1:
        raise ValueError(f"{where}: a cloth mesh needs at least one triangle")
    area = 0.5 * np.linalg.norm(np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]]), axis=1)
    va = np.zeros(len(v))
    for k in range(3):
        np.add.at(va, tri[:, k], area / 3.0)
    if np.any(va <= 0.0):
        raise ValueError(f"{where}: vertex {int(np.argmin(va))} belongs to no triangle of positive area")
    edges = np.concatenate([v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 1]], v[tri[:, 0]] - v[tri[:, 2]]])
    dx = float(np.median(np.linalg.norm(edges, axis=1)))
    return add_elastic_particles(builder, v, spacing=dx, material=material, kind="shell", volume=va * t,
                                 velocities=velocity)


def add_rod(builder, points, *, spacing: float, radius: float, material, velocity=(0.0, 0.0, 0.0)) -> range:
    """A rod along the polyline ``points`` (``(P, 3)`` [m]) of circular cross-section ``radius`` [m].

    The centre line is resampled at ``spacing``; two rows of *virtual* particles (thesis fig. 43) run beside it,
    one spacing away along the two normals of a parallel-transport frame, so that the rod resists twist. Virtual
    particles carry mass and bonds like the others but do not collide. The rod's mass (rho pi r^2 per length)
    is split evenly over the three rows. Returns the range of all its particles: centre line first
    (``start .. start + m``), then the two virtual rows.
    """
    where = "add_rod"
    dx = _check_spacing(spacing, where)
    r = _check_spacing(radius, where + " (radius)")
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) < 2 or not np.all(np.isfinite(p)):
        raise ValueError(f"{where}: points must be at least two finite 3D points [m]")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    m = int(np.floor(s[-1] / dx + 1e-6)) + 1
    if m < 2:
        raise ValueError(f"{where}: the polyline ({s[-1]} m) is shorter than one spacing ({dx} m)")
    ss = np.arange(m) * dx
    centre = np.stack([np.interp(ss, s, p[:, a]) for a in range(3)], 1)
    tang = np.gradient(centre, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tang[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n1 = np.cross(tang[0], ref)
    n1 /= np.linalg.norm(n1)
    frames1 = [n1]
    for k in range(1, m):  # parallel transport
        a = frames1[-1] - np.dot(frames1[-1], tang[k]) * tang[k]
        frames1.append(a / np.linalg.norm(a))
    d1 = np.array(frames1)
    d2 = np.cross(tang, d1)
    pos = np.concatenate([centre, centre + dx * d1, centre + dx * d2])
    vol = math.pi * r * r * dx / 3.0
    collide = np.concatenate([np.ones(m, np.int32), np.zeros(2 * m, np.int32)])
    rad = np.concatenate([np.full(m, r), np.full(2 * m, 0.25 * dx)])
    return add_elastic_particles(builder, pos, spacing=dx, material=material, kind="rod", volume=vol,
                                 velocities=velocity, radius=rad, collide=collide)


def pin_particles(builder, indices) -> None:
    """Make particles kinematic (mass 0, Newton's convention): they keep their velocity and push others."""
    for i in indices:
        builder.particle_mass[int(i)] = 0.0


def attach_particles(builder, indices, body: int) -> None:
    """Attach particles to the Newton ``body`` (index): they follow its pose, keeping their position in its frame
    at authoring time (``builder.body_q``)."""
    from .solvers.peridynamics.solver_projective_peridynamics import NAMESPACE as PD

    if not (0 <= int(body) < builder.body_count):
        raise ValueError(f"attach_particles: body {body} does not exist (builder has {builder.body_count} bodies)")
    X = builder.body_q[int(body)]
    Xinv = wp.transform_inverse(wp.transform(*X) if not isinstance(X, wp.transform) else X)
    idx = [int(i) for i in indices]
    offs = [wp.transform_point(Xinv, wp.vec3(*builder.particle_q[i])) for i in idx]
    _set_particle_attr(builder, f"{PD}:attach_body", idx, [int(body)] * len(idx))
    _set_particle_attr(builder, f"{PD}:attach_offset", idx, offs)
    for i in idx:
        builder.particle_mass[i] = 0.0


def add_bonds(builder, *, horizon_ratio: float = 2.1) -> int:
    """Write the bonds of every peridynamic body of ``builder`` that has none yet as ``pd:bond`` rows.

    Bonds join particles of one body and world within ``horizon_ratio`` spacings of each other (the same rule
    and kernels the solver uses when a model has no authored bonds). Authored bonds live in the model: they can
    be inspected and edited before ``finalize``, and ``replicate`` copies them with the particles. Returns the
    number of bonds added (unordered pairs). Once a model has authored bonds, every body must have them.
    """
    from .solvers.peridynamics.solver_projective_peridynamics import NAMESPACE as PD
    from .solvers.peridynamics.solver_projective_peridynamics import build_bond_lists

    if not (1.0 < float(horizon_ratio) <= 4.0):
        raise ValueError(f"add_bonds: horizon_ratio must be in (1, 4] spacings, got {horizon_ratio!r}")
    SolverProjectivePeridynamics.register_custom_attributes(builder)
    n = builder.particle_count
    ca = builder.custom_attributes
    pbody = np.full(n, -1, np.int32)
    for i, v in (ca[f"{PD}:body"].values or {}).items():
        pbody[int(i)] = int(v)
    nb = len(ca[f"{PD}:body_kind"].values or [])
    spacing = list(ca[f"{PD}:body_spacing"].values or [])
    horizon = ca[f"{PD}:body_horizon"]
    hz = [0.0 if v is None else float(v) for v in (horizon.values or [])]
    hz = hz + [0.0] * (nb - len(hz))
    todo = [b for b in range(nb) if hz[b] <= 0.0 and np.any(pbody == b)]
    if not todo:
        return 0
    sel = np.isin(pbody, todo)
    delta = np.where(sel, float(horizon_ratio) * np.asarray([spacing[b] if b >= 0 else 0.0 for b in pbody]), 0.0)
    dev = "cpu"
    rest = wp.array(np.asarray(builder.particle_q, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=dev)
    world = wp.array(np.asarray(builder.particle_world, dtype=np.int32), dtype=wp.int32, device=dev)
    bodies = wp.array(pbody, dtype=wp.int32, device=dev)
    active = wp.array(sel.astype(np.int32), dtype=wp.int32, device=dev)
    cnt, fill = build_bond_lists(rest, world, bodies, active, delta.astype(np.float32), dev)
    start = np.zeros(n + 1, np.int32)
    start[1:] = np.cumsum(cnt)
    bj = fill(wp.array(start, dtype=wp.int32, device=dev), int(start[-1])).numpy()[: int(start[-1])]
    ii = np.repeat(np.arange(n, dtype=np.int32), cnt)
    keep = ii < bj
    pairs = [{f"{PD}:bond_a": int(a), f"{PD}:bond_b": int(b)} for a, b in zip(ii[keep], bj[keep], strict=True)]
    if pairs:
        builder.add_custom_values_batch(pairs)
    for b in todo:
        hz[b] = float(horizon_ratio)
    horizon.values = hz
    return len(pairs)
