# SPDX-License-Identifier: Apache-2.0
"""The codeless USD schema of newton-nonlocal: three single-apply API schemas, attributes under ``nonlocal:``.

This module is the one source of truth: the tables below give every attribute's USD type, fallback, unit and
meaning; ``schema/generatedSchema.usda`` and ``schema/plugInfo.json`` are generated from them
(``python -m newton_nonlocal.usd.schema --write``; a test checks the shipped files match) and
``docs/usd.md`` lists them. The reader (:mod:`newton_nonlocal.usd.reader`) reads exactly these attributes.

- ``NonlocalSceneAPI`` on the one ``PhysicsScene``: frame rate and length, particle budget, the rigid-body solver,
  export options and solver settings (``nonlocal:sph:*`` / ``nonlocal:pd:*``, any field of the solvers' ``Config``
  in camelCase).
- ``NonlocalParticleMaterialAPI`` on a ``UsdShade.Material``: the material model and its SI parameters.
- ``NonlocalParticleBodyAPI`` on ``Points``, ``Mesh``, ``Cube``, ``Sphere`` or ``BasisCurves``: what to sample, at what
  spacing, initial velocity, pinned parts. The body's material is bound with ``material:binding:physics``.

Never apply Newton's RigidBodyAPI / CollisionAPI / deformable APIs to particle bodies (Newton would claim them);
the reader keeps these prims out of ``ModelBuilder.add_usd``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

__all__ = ["BODY_ATTRS", "MATERIAL_ATTRS", "MATERIAL_MODELS", "SCENE_ATTRS", "SchemaAttr", "register"]

SCHEMA_DIR = os.path.join(os.path.dirname(__file__), "schema")


@dataclass(frozen=True)
class SchemaAttr:
    """One schema attribute. ``fallback`` None: no fallback (the reader requires or derives it)."""

    name: str  # without the "nonlocal:" prefix
    usd_type: str  # Sdf value type name as written in .usda ("float", "token", "int[]", ...)
    fallback: object
    unit: str
    doc: str
    tokens: tuple[str, ...] = ()
    uniform: bool = True

    @property
    def full_name(self) -> str:
        return f"nonlocal:{self.name}"


SCENE_SOLVER_PREFIXES = {"sph": "SolverNonlocalSPH", "pd": "SolverProjectivePeridynamics"}

SCENE_ATTRS = (
    SchemaAttr("fps", "double", 30.0, "Hz", "Frames per second of the run and of the exported time samples; one "
               "frame is one solver step of 1/fps s (the solvers substep inside)."),
    SchemaAttr("frames", "int", 60, "-", "Number of frames `newton-nonlocal run` simulates (overridden by --frames)."),
    SchemaAttr("particleBudget", "int", 2000000, "particles", "Import refuses a scene that would create more "
               "particles than this (override with --particle-budget or particle_budget=)."),
    SchemaAttr("rigidSolver", "token", "xpbd", "-", "Newton solver that advances the rigid bodies imported by "
               "add_usd (none: bodies stay where authored).", tokens=("xpbd", "featherstone", "semiImplicit", "none")),
    SchemaAttr("rigidSubsteps", "int", 10, "-", "Rigid-solver substeps per frame."),
    SchemaAttr("exportSurface", "bool", True, "-", "Export a triangle surface of each fluid body per frame "
               "(marching cubes of the particle density)."),
    SchemaAttr("surfaceCell", "double", 0.5, "spacings", "Grid cell of the fluid surface extraction, in particle "
               "spacings."),
    SchemaAttr("sph:densityTolerance", "double", 1.0e-3, "-", "SolverNonlocalSPH.Config.density_tolerance: mean "
               "relative compression the pressure solve stops at. Any other Config field can be authored as "
               "nonlocal:sph:<camelCaseName>."),
    SchemaAttr("sph:cfl", "double", 0.4, "-", "SolverNonlocalSPH.Config.cfl (substep size)."),
    SchemaAttr("sph:maxSubsteps", "int", 64, "-", "SolverNonlocalSPH.Config.max_substeps."),
    SchemaAttr("pd:solver", "token", "jacobi_chebyshev", "-", "SolverProjectivePeridynamics.Config.solver (global step).",
               tokens=("jacobi_chebyshev", "jacobi", "cg", "cg_chebyshev")),
    SchemaAttr("pd:iterations", "int", 20, "-", "SolverProjectivePeridynamics.Config.iterations per substep. Any "
               "other Config field can be authored as nonlocal:pd:<camelCaseName>."),
    SchemaAttr("pd:substeps", "int", 1, "-", "SolverProjectivePeridynamics.Config.substeps (minimum per frame)."),
)

MATERIAL_MODELS = ("fluid", "elastic", "cloth", "rod", "plastic", "granular", "viscoelastic")
"""Tokens of ``nonlocal:model``. plastic is a Drucker-Prager solid (:class:`~newton_nonlocal.PlasticMaterial`),
granular the same yield with bonds renewed every substep (:class:`~newton_nonlocal.GranularMaterial`, experimental;
the schema's fallbacks apply where nothing is authored, not ``nn.SAND``'s values), viscoelastic a Maxwell fluid
(:class:`~newton_nonlocal.ViscoelasticMaterial`, experimental; its ``viscosity`` must be authored)."""

MATERIAL_ATTRS = (
    SchemaAttr("model", "token", None, "-", "Material model (required).", tokens=MATERIAL_MODELS),
    SchemaAttr("density", "float", 1000.0, "kg/m^3", "Rest density (all models)."),
    SchemaAttr("viscosity", "float", 1.0e-3, "Pa s", "Dynamic viscosity (fluid; viscoelastic: the Maxwell fluid's "
               "shear viscosity, required, relaxation time viscosity / shear modulus)."),
    SchemaAttr("surfaceTension", "float", 0.0, "N/m", "Surface tension against air (fluid; water 0.0728); 0 runs no "
               "surface-tension kernel. Experimental: see docs/surface.md for what holds."),
    SchemaAttr("diffusivity", "float", 0.0, "m^2/s", "Fick diffusion coefficient into other miscible fluids (fluid); "
               "two fluids mix only if both are > 0 (harmonic mean); 0 = immiscible, runs no mixing kernel."),
    SchemaAttr("youngsModulus", "float", 1.0e6, "Pa", "Young's modulus E (elastic, cloth, rod, plastic, granular, "
               "viscoelastic; sand like nn.SAND: 3.5e5)."),
    SchemaAttr("poissonsRatio", "float", 0.25, "-", "Poisson's ratio in (-1, 0.5) (elastic, cloth, rod, plastic, "
               "granular, viscoelastic)."),
    SchemaAttr("damping", "float", 0.0, "s", "Stiffness-proportional damping time (elastic, cloth, rod, plastic, "
               "granular, viscoelastic)."),
    SchemaAttr("deviatoricFraction", "float", 2.0 / 3.0, "-", "Share of the deviatoric term in the bond stiffness, "
               "in [0, 1]; sets bending stiffness of shells and rods (elastic, cloth, rod, plastic, granular)."),
    SchemaAttr("friction", "float", 0.5, "-", "Coulomb friction against solids and other bodies (elastic, cloth, "
               "rod, plastic, granular, viscoelastic)."),
    SchemaAttr("criticalStretch", "float", 0.0, "-", "Fracture: a bond stretched beyond this relative elongation "
               "breaks for good; 0 = unbreakable (elastic, cloth, rod, plastic)."),
    SchemaAttr("frictionAngle", "float", 30.0, "deg", "Mohr-Coulomb friction angle in [0, 60) (plastic, granular: "
               "the Drucker-Prager cone, matched as `dpMatch` says)."),
    SchemaAttr("cohesion", "float", 0.0, "Pa", "Mohr-Coulomb cohesion >= 0 (plastic, granular; the saturation of "
               "wet sand is not built). Uniaxial compressive strength 2 c cos(phi) / (1 - sin(phi))."),
    SchemaAttr("dpMatch", "token", "compression", "-", "How the Drucker-Prager cone is matched to Mohr-Coulomb "
               "(plastic, granular): compression (outer cone; columns, piles, impacts) or plane_strain (walls, cuts, footings).",
               tokens=("compression", "plane_strain")),
)

BODY_PRIM_TYPES = ("Points", "Mesh", "Cube", "Sphere", "BasisCurves")

BODY_ATTRS = (
    SchemaAttr("sampling", "token", "auto", "-", "How particles are made: points (one per point of a Points prim), "
               "volume (a lattice of `spacing` inside a closed Mesh, Cube or Sphere), surface (one per vertex of a "
               "cloth Mesh), curve (a rod along BasisCurves). auto picks points / surface (cloth material) / curve / "
               "volume from the prim type.", tokens=("auto", "points", "volume", "surface", "curve")),
    SchemaAttr("spacing", "float", None, "m", "Particle spacing. Required for volume and curve sampling; for Points "
               "it defaults to the authored widths (diameters); unused for surface sampling (edge length)."),
    SchemaAttr("initialVelocity", "vector3f", (0.0, 0.0, 0.0), "m/s", "Initial velocity in world axes (Points: "
               "authored velocities win).", uniform=False),
    SchemaAttr("thickness", "float", 1.0e-3, "m", "Shell thickness of a cloth body (mass and stiffness per area)."),
    SchemaAttr("radius", "float", None, "m", "Cross-section radius of a rod body (default: half the spacing)."),
    SchemaAttr("pinnedIndices", "int[]", None, "-", "Indices (into this body's particles, in sampling order) made "
               "kinematic (mass 0)."),
    SchemaAttr("pinBoxMin", "float3", None, "m", "With pinBoxMax: particles inside this world-axes box are pinned."),
    SchemaAttr("pinBoxMax", "float3", None, "m", "See pinBoxMin."),
    SchemaAttr("enabled", "bool", True, "-", "False: the body is skipped on import."),
)

API_SCHEMAS = {
    "NonlocalSceneAPI": ("PhysicsScene", SCENE_ATTRS,
                         "Scene-wide settings of newton-nonlocal, applied to the one PhysicsScene."),
    "NonlocalParticleMaterialAPI": ("Material", MATERIAL_ATTRS,
                                    "A newton-nonlocal particle material (SI units), applied to a UsdShade.Material "
                                    "bound to bodies with material:binding:physics."),
    "NonlocalParticleBodyAPI": (None, BODY_ATTRS,
                                "A newton-nonlocal particle body: Points, Mesh, Cube, Sphere or BasisCurves sampled "
                                "into particles of the bound material."),
}


def _usd_value(a: SchemaAttr) -> str:
    v = a.fallback
    if a.usd_type == "token":
        return f'"{v}"'
    if a.usd_type == "bool":
        return "true" if v else "false"
    if isinstance(v, tuple):
        return "(" + ", ".join(repr(float(c)) for c in v) + ")"
    return repr(v)


def generated_schema_usda() -> str:
    lines = ["#usda 1.0", "(", '    "Generated by python -m newton_nonlocal.usd.schema --write; do not edit."', ")", ""]
    for name, (_, attrs, doc) in API_SCHEMAS.items():
        lines += [f'class "{name}" (', f'    doc = "{doc}"', ")", "{"]
        for a in attrs:
            head = f"    {'uniform ' if a.uniform else ''}{a.usd_type} {a.full_name}"
            if a.fallback is not None:
                head += f" = {_usd_value(a)}"
            meta = [f'        doc = """{a.doc} Units: {a.unit}."""']
            if a.tokens:
                meta.append("        allowedTokens = [" + ", ".join(f'"{t}"' for t in a.tokens) + "]")
            lines += [head + " (", *meta, "    )", ""]
        lines += ["}", ""]
    return "\n".join(lines)


def plug_info() -> dict:
    types = {}
    for name, (applies_to, _, _) in API_SCHEMAS.items():
        t = {"schemaIdentifier": name, "alias": {"UsdSchemaBase": name}, "autoGenerated": False,
             "bases": ["UsdAPISchemaBase"], "schemaKind": "singleApplyAPI"}
        if applies_to:
            t["apiSchemaCanOnlyApplyTo"] = [applies_to]
        types["NonlocalSchemas" + name[len("Nonlocal"):]] = t
    return {"Plugins": [{"Info": {"Types": types}, "LibraryPath": "", "Name": "newton_nonlocal",
                         "ResourcePath": "", "Root": ".", "Type": "library"}]}


def markdown_tables() -> str:
    """The attribute reference of docs/usd.md (between its ``schema:begin`` / ``schema:end`` markers)."""
    out = []
    for name, (applies_to, attrs, doc) in API_SCHEMAS.items():
        out += [f"### {name}", "", f"{doc} Applies to: {applies_to or ', '.join(BODY_PRIM_TYPES)}.", "",
                "| attribute | type | default | unit | meaning |", "|---|---|---|---|---|"]
        for a in attrs:
            fb = "(required)" if a.fallback is None and a.name == "model" else ("-" if a.fallback is None
                                                                                else f"`{_usd_value(a)}`")
            meaning = a.doc + (f" Tokens: {', '.join(a.tokens)}." if a.tokens else "")
            out.append(f"| `{a.full_name}` | {'uniform ' if a.uniform else ''}{a.usd_type} | {fb} | {a.unit} | "
                       f"{meaning} |")
        out.append("")
    return "\n".join(out)


DOCS_BEGIN, DOCS_END = "<!-- schema:begin (generated by python -m newton_nonlocal.usd.schema --write) -->", \
    "<!-- schema:end -->"

_registered = False


def register() -> None:
    """Register the schema plugin with USD (idempotent; called on import of :mod:`newton_nonlocal.usd`)."""
    global _registered
    if _registered:
        return
    from pxr import Plug

    Plug.Registry().RegisterPlugins([os.path.abspath(SCHEMA_DIR)])
    _registered = True


def _write() -> None:
    os.makedirs(SCHEMA_DIR, exist_ok=True)
    with open(os.path.join(SCHEMA_DIR, "generatedSchema.usda"), "w") as fh:
        fh.write(generated_schema_usda())
    with open(os.path.join(SCHEMA_DIR, "plugInfo.json"), "w") as fh:
        json.dump(plug_info(), fh, indent=2)
        fh.write("\n")
    docs = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(SCHEMA_DIR))), "docs", "usd.md")
    if os.path.exists(docs):
        text = open(docs).read()
        a, b = text.index(DOCS_BEGIN) + len(DOCS_BEGIN), text.index(DOCS_END)
        with open(docs, "w") as fh:
            fh.write(text[:a] + "\n" + markdown_tables() + "\n" + text[b:])


if __name__ == "__main__":
    import sys

    if "--write" in sys.argv:
        _write()
        print(f"wrote {SCHEMA_DIR}")
    else:
        print(generated_schema_usda())
