"""The scenario schema: every key of a scenario file, with its default, unit, range and meaning,
in one place. :mod:`partflow.scenario` takes the defaults and the simple checks (type and
range) from here; ``docs/scenario.md`` is generated from it (``python -m partflow.schema``,
checked by the tests). Checks that relate keys (``dt_min ≤ dt_max``, a cutoff against its
equilibrium) stay in :mod:`partflow.scenario`, next to the resolution that needs them.
"""

from __future__ import annotations

import math
from typing import Any


class _Mark:
    def __init__(self, name):
        self.name = name

    def __repr__(self):
        return self.name


#: No default: the key must be given.
REQUIRED = _Mark("REQUIRED")
#: No default: absent stays absent (or is derived from other keys, as `doc` says).
OPTIONAL = _Mark("OPTIONAL")


class Key:
    """One key. ``kind``: number, integer, bool, vec3, bool3, choice, formats, name, table, law
    (a near-field table or false), radius, pair, points, per-particle. ``range``: "> 0", "≥ 0",
    "[a, b]" or "(a, b]" for numbers. (A plain class: a dataclass would import inspect and a
    NamedTuple compile its annotations, ~6 ms and ~1 ms of every start.)"""

    __slots__ = ("name", "default", "kind", "doc", "unit", "range", "choices")

    def __init__(self, name: str, default: Any, kind: str, doc: str, unit: str = "", range: str = "", choices: tuple = ()):
        self.name, self.default, self.kind, self.doc, self.unit, self.range, self.choices = name, default, kind, doc, unit, range, choices


K = Key
LAW = (
    K("restitution", REQUIRED, "number", "e_o, the coefficient of restitution at low speed", range="[0, 1]"),
    K("restitution_velocity", OPTIONAL, "number", "v* of e = max(e_o (1 − Δv/v*), e⁻); absent: constant e", "length/time", "> 0"),
    K(
        "restitution_min",
        OPTIONAL,
        "number",
        "e⁻, the lower bound of the velocity-dependent law (0 when v* is given)",
        range="[0, restitution]",
    ),
    K("friction_static", 0.0, "number", "μ_s, static friction", range="≥ 0"),
    K("friction_dynamic", 0.0, "number", "μ_d, dynamic friction", range="[0, friction_static]"),
    K("rolling_friction", 0.0, "number", "μ_r, rolling resistance: a resisting torque up to μ_r R_eff λ (with rotation)", range="≥ 0"),
    K("twisting_friction", 0.0, "number", "μ_tw, twisting resistance, up to μ_tw R_eff λ (with rotation)", range="≥ 0"),
)
NEARFIELD = (
    K("alpha1", 1e-7, "number", "α1 of the force α1 d^−β1 − α2 d^−β2 along the line of centres (attraction)", "force·length^β1", "≥ 0"),
    K("beta1", 1.0, "number", "β1", range="≥ 0"),
    K("alpha2", 2.5e-9, "number", "α2 (repulsion)", "force·length^β2", "≥ 0"),
    K("beta2", 2.0, "number", "β2", range="≥ 0"),
    K("cutoff", 0.04, "number", "d_c, centre-to-centre; must be ≥ d_e = (α2/α1)^(1/(β2−β1))", "length", "> 0"),
)

#: The tables of a scenario, in file order: name → (doc, keys).
SECTIONS: dict[str, tuple[str, tuple[Key, ...]]] = {
    "run": (
        "What to simulate for how long.",
        (
            K("t_end", REQUIRED, "number", "physical end time", "time", "> 0"),
            K("record_every", OPTIONAL, "number", "time between rows of series.csv (default t_end/100)", "time", "> 0"),
            K("seed", 0, "integer", "seeds every random choice; same seed, same result", range="[0, 18446744073709551615]"),
            K(
                "units",
                OPTIONAL,
                "choice",
                "the units the scenario's numbers are in: si (m, kg, s) puts unit attributes into trajectory.h5; "
                "absent: unit-free (MDAnalysis then reads it with convert_units=False)",
                choices=("si",),
            ),
        ),
    ),
    "integrator": (
        "The φ-scheme (docs/model.md §6) or the explicit fixed step.",
        (
            K(
                "scheme",
                "trapezoidal",
                "choice",
                "the φ-scheme, or a fixed-step explicit scheme (no iteration)",
                choices=("trapezoidal", "explicit"),
            ),
            K("adaptive", True, "bool", "adapt Δt (trapezoidal only)"),
            K("dt", 1e-4, "number", "first step (the fixed step when not adaptive)", "time", "> 0"),
            K("dt_min", 1e-9, "number", "smallest step before the run stops", "time", "> 0"),
            K("dt_max", 1e-3, "number", "largest step", "time", "> 0"),
            K("phi", 0.5, "number", "φ, the weight of the new state (1 backward Euler, ½ trapezoid)", range="[0, 1]"),
            K("tol", 1e-4, "number", "TOL of the fixed-point iteration", range="> 0"),
            K(
                "target_iterations",
                10,
                "integer",
                "K_d, the desired (and, when adaptive, largest) number of iterations",
                range="[1, 10000]",
            ),
            K("order", 2, "number", "p, the order of the contraction in Φ_K", range="> 0"),
            K("gamma", 0.01, "number", "γ = δt / Δt, the contact time as a fraction of the step", range="(0, 1]"),
            K(
                "rotation",
                False,
                "bool",
                "the spheres rotate: angular velocities, friction torques, rolling and twisting resistance "
                "(false: the book's point masses)",
            ),
        ),
    ),
    "domain": (
        "The box; faces of non-periodic axes are walls.",
        (
            K("lower", [0.0, 0.0, 0.0], "vec3", "lower corner", "length"),
            K("upper", [1.0, 1.0, 1.0], "vec3", "upper corner (above lower on every axis)", "length"),
            K("periodic", [False, False, False], "bool3", "periodic axes"),
            K("walls", OPTIONAL, "table", "the walls' law: [domain.walls] below"),
        ),
    ),
    "domain.walls": (
        "The law of the walls. Without [[materials]] each key defaults to [contact]'s; with them each "
        "material meets the walls with its own law, or with its pair's with the walls' `material`, "
        "and the keys given here override it for every material.",
        (
            K("material", OPTIONAL, "name", "the walls' own material (one of [[materials]])"),
            K("restitution", OPTIONAL, "number", "e against the walls", range="[0, 1]"),
            K("friction_static", OPTIONAL, "number", "μ_s against the walls", range="≥ 0"),
            K("friction_dynamic", OPTIONAL, "number", "μ_d against the walls", range="[0, friction_static]"),
            K("rolling_friction", OPTIONAL, "number", "μ_r against the walls (with rotation)", range="≥ 0"),
            K("twisting_friction", OPTIONAL, "number", "μ_tw against the walls (with rotation)", range="≥ 0"),
        ),
    ),
    "forces": (
        "External fields.",
        (
            K("gravity", [0.0, 0.0, 0.0], "vec3", "g; no [forces] means no gravity", "length/time²"),
            K("electric_field", [0.0, 0.0, 0.0], "vec3", "E: a charge q feels q E", "V/m"),
            K("magnetic_field", [0.0, 0.0, 0.0], "vec3", "B: a charge q moving at v feels q v × B (no work)", "T"),
        ),
    ),
    "fluid": (
        "A surrounding fluid (optional: absent means none): drag on every sphere, and buoyancy, from a flow that "
        "the particles do not change (one-way coupling; docs/model.md §9).",
        (
            K("density", REQUIRED, "number", "ρ_f", "kg/m³", "≥ 0"),
            K("viscosity", REQUIRED, "number", "μ_f, the dynamic viscosity", "Pa s", "> 0"),
            K("velocity", OPTIONAL, "vec3", "a uniform flow u (default zero; not with `field`)", "m/s"),
            K(
                "field",
                OPTIONAL,
                "table",
                '{ type = "shear", rate, axis, gradient_axis, offset } (u = rate (r[gradient_axis] − offset) along axis, '
                '"x", "y" or "z"; gradient_axis not periodic), '
                '{ type = "vortex", center, axis, angular_velocity } (solid-body rotation; axis normalised for you, default z; '
                "periodic only along it), or "
                '{ type = "grid", file = "flow.vti" | "flow.npz" } (a velocity grid covering the box, trilinear; npz: '
                "origin [3], spacing [3], velocity [nx, ny, nz, 3])",
            ),
            K(
                "drag",
                "zohdi",
                "choice",
                "C_D(Re): the book's piecewise law, Stokes' 24/Re, or Schiller–Naumann",
                choices=("zohdi", "stokes", "schiller-naumann"),
            ),
            K("buoyancy", True, "bool", "−ρ_f V g on every sphere"),
        ),
    ),
    "coulomb": (
        "The Coulomb force between charged spheres closer than a cutoff (optional: absent means none), its "
        "potential shifted to zero there; with periodic axes the cutoff must be below half the box.",
        (
            K("cutoff", REQUIRED, "number", "r_c, centre-to-centre", "m", "> 0"),
            K("permittivity", 8.8541878128e-12, "number", "ε of the medium (default the vacuum's)", "F/m", "> 0"),
        ),
    ),
    "contact": ("The impact and friction law (of every pair without [[materials]]; their default with them).", LAW),
    "nearfield": (
        "Near-field attraction–repulsion between every pair closer than the cutoff (optional: absent means none; "
        "with [[materials]], the law of every pair without one of its own).",
        NEARFIELD,
    ),
    "output": (
        "What is written besides series.csv, final.csv, scenario.toml and summary.json.",
        (
            K("every", OPTIONAL, "number", "time between trajectory frames (default record_every)", "time", "> 0"),
            K("formats", ["h5md", "vtk", "plots"], "formats", "any of h5md (trajectory.h5), vtk (particles.pvd), plots"),
            K("checkpoint_every", OPTIONAL, "number", "time between checkpoints (default t_end/10)", "time", "> 0"),
            K(
                "contacts",
                OPTIONAL,
                "bool",
                "true: every frame's contacts (trajectory.h5 contacts/, contacts.pvd force chains) and a coordination column",
            ),
        ),
    ),
}

_GROUP_COMMON = (
    K("radius", REQUIRED, "radius", "a number, one per particle (explicit), or [min, max] uniform (generated)", "length", "> 0"),
    K("density", OPTIONAL, "number", "give density or mass (or neither, with a material that has a density)", "mass/length³", "> 0"),
    K("mass", OPTIONAL, "number", "a number, or one per particle (explicit)", "mass", "> 0"),
    K("material", OPTIONAL, "name", "one of [[materials]] (default the first)"),
    K(
        "inertia_factor",
        OPTIONAL,
        "number",
        "k of I = k m R² (default the material's, else 0.4: a solid sphere; 2/3 a thin shell)",
        range="(0, 1]",
    ),
    K("charge", OPTIONAL, "number", "q of each sphere (explicit: a number or one per particle; default the material's, else 0)", "C"),
)
_GENERATED = (
    K("count", REQUIRED, "integer", "how many spheres", range="> 0"),
    K("region", OPTIONAL, "table", "{ lower = [x, y, z], upper = [x, y, z] } inside the domain (default the domain)", "length"),
    K("velocity", [0.0, 0.0, 0.0], "vec3", "mean velocity", "length/time"),
    K("velocity_spread", 0.0, "number", "standard deviation of each Gaussian velocity component", "length/time", "≥ 0"),
    K("angular_velocity", [0.0, 0.0, 0.0], "vec3", "initial spin of every sphere (with rotation)", "1/time"),
)

#: The arrays of tables: name → (doc, keys).
ARRAYS: dict[str, tuple[str, tuple[Key, ...]]] = {
    "materials": (
        "Materials (optional). Each law key defaults to [contact]'s; a pair of two materials without an [[interactions]] "
        "entry gets the arithmetic mean of their coefficients (and of 1/v*), see docs/model.md.",
        (
            K("name", REQUIRED, "name", "unique; no commas, quotes or line breaks"),
            K("density", OPTIONAL, "number", "used by its groups and sources that give no density or mass", "mass/length³", "> 0"),
            K("inertia_factor", OPTIONAL, "number", "k of I = k m R² of its spheres (default 0.4, a solid sphere)", range="(0, 1]"),
            K("charge", OPTIONAL, "number", "q of each of its spheres, for its groups and sources that give none", "C"),
        )
        + tuple(Key(k.name, OPTIONAL, k.kind, k.doc + " (default [contact]'s)", k.unit, k.range) for k in LAW),
    ),
    "interactions": (
        "One pair of materials (order does not matter; each pair at most once), overriding the mix.",
        (K("pair", REQUIRED, "pair", "two material names"),)
        + tuple(Key(k.name, OPTIONAL, k.kind, k.doc + " (default: the mix)", k.unit, k.range) for k in LAW)
        + (
            K(
                "nearfield",
                OPTIONAL,
                "law",
                "{ alpha1, beta1, alpha2, beta2, cutoff } for this pair, or false for none (default [nearfield])",
            ),
        ),
    ),
    "particles (explicit)": (
        "Spheres at given positions (inside the domain, not overlapping).",
        (
            K("positions", REQUIRED, "points", "[[x, y, z], ...]", "length"),
            K("velocities", OPTIONAL, "points", "one per position (default zero)", "length/time"),
            K("angular_velocities", OPTIONAL, "points", "one per position (default zero; with rotation)", "1/time"),
        )
        + _GROUP_COMMON,
    ),
    "particles (generated)": (
        "Spheres placed at random without overlap (random sequential addition; above 0.2 volume fraction a melted face-centred lattice).",
        _GENERATED
        + _GROUP_COMMON
        + (
            K(
                "arrangement",
                "random",
                "choice",
                "random, or lattice (face-centred cubic, filled from the bottom)",
                choices=("random", "lattice"),
            ),
        ),
    ),
    "sources": (
        "Pours (as LAMMPS's fix pour): spheres inserted over time at random in a region, never overlapping.",
        (
            K("rate", REQUIRED, "number", "spheres per unit time", "1/time", "> 0"),
            K("count", OPTIONAL, "integer", "total (default rate × (stop − start))", range="> 0"),
            K("start", 0.0, "number", "first insertion", "time", "≥ 0"),
            K("stop", OPTIONAL, "number", "last insertion (default t_end)", "time", "> 0"),
            K("interval", OPTIONAL, "number", "time between insertion batches (default record_every)", "time", "> 0"),
        )
        + tuple(k for k in _GENERATED if k.name != "count")
        + _GROUP_COMMON,
    ),
    "walls": (
        "Walls besides the box faces (optional): planes, cylinders, cones and STL meshes, each optionally moving; "
        "every wall must lie in the domain box, and every particle on the particles' side of every wall. "
        "A wall meets a sphere at its nearest point; a moving wall lends the contact the velocity of its material "
        "there (docs/model.md §5). Which keys apply depends on `type`.",
        (
            K("type", REQUIRED, "choice", "the geometry", choices=("plane", "cylinder", "cone", "mesh")),
            K("point", OPTIONAL, "vec3", "plane: a point of it; cylinder, cone: a point on the axis (required for these)", "length"),
            K("normal", OPTIONAL, "vec3", "plane (required): towards the particles' side; any length, normalised for you"),
            K(
                "hole",
                OPTIONAL,
                "table",
                "plane: { center = [x, y, z], radius = r }, a circular orifice (the plane is then a plate)",
                "length",
            ),
            K("axis", OPTIONAL, "vec3", "cylinder, cone (required): the axis direction, normalised for you"),
            K("radius", OPTIONAL, "number", "cylinder (required)", "length", "> 0"),
            K("radii", OPTIONAL, "pair", "cone (required): [r0, r1], the radius at extent[0] and at extent[1]", "length"),
            K(
                "extent",
                OPTIONAL,
                "pair",
                "cylinder, cone: [from, to] along the axis from point (cone: required; cylinder: absent = infinite)",
                "length",
            ),
            K("inside", True, "bool", "cylinder, cone: particles inside (a drum, a silo, a hopper), or outside (a post)"),
            K("file", OPTIONAL, "name", "mesh (required): an ASCII or binary STL file, relative to the scenario file"),
            K("scale", 1.0, "number", "mesh: factor applied to the file's coordinates", range="> 0"),
            K("translate", [0.0, 0.0, 0.0], "vec3", "mesh: added after scaling", "length"),
            K("velocity", [0.0, 0.0, 0.0], "vec3", "rigid translation of the wall", "length/time"),
            K(
                "angular_velocity",
                OPTIONAL,
                "number",
                "rotation: a number (rad/s about the axis) for cylinders and cones, a vector about `center` for planes and meshes (default 0)",
                "1/time",
            ),
            K("center", OPTIONAL, "vec3", "centre of rotation (default `point`; for a mesh the origin)", "length"),
            K("material", OPTIONAL, "name", "one of [[materials]]: its pair law with each particle's; absent: the [domain.walls] law"),
        ),
    ),
    "outlets": (
        "Regions whose particles leave the run (counted in series.csv's discharged columns; their rows in trajectory.h5 are NaN from then on).",
        (
            K(
                "region",
                REQUIRED,
                "table",
                "{ lower = [x, y, z], upper = [x, y, z] }: a particle whose centre enters it is removed",
                "length",
            ),
        ),
    ),
}


def names(array: str) -> tuple[str, ...]:
    """The keys of an array of tables."""
    return tuple(k.name for k in ARRAYS[array][1])


def defaults(section: str) -> dict[str, Any]:
    """key → default (or REQUIRED / OPTIONAL) of a table."""
    return {k.name: k.default for k in SECTIONS[section][1]}


def key(section: str, name: str) -> Key:
    """The schema entry of ``section.name``."""
    table = SECTIONS.get(section) or ARRAYS[section]
    return next(k for k in table[1] if k.name == name)


def _fmt_default(d) -> str:
    if d is REQUIRED:
        return "required"
    if d is OPTIONAL:
        return "—"
    if isinstance(d, bool):
        return str(d).lower()
    if isinstance(d, str):
        return f'"{d}"'
    if isinstance(d, float) and math.isfinite(d) and d == int(d) and abs(d) < 1e6:
        return f"{d:g}"
    if isinstance(d, list):
        return "[" + ", ".join(_fmt_default(x) for x in d) + "]"
    return repr(d)


def reference() -> str:
    """docs/scenario.md: every table and key, from the schema."""
    out = [
        "# Scenario reference",
        "",
        "Generated from `python/partflow/schema.py` by `python -m partflow.schema > docs/scenario.md`",
        "(a test checks that it is up to date). A scenario is a TOML file; `partflow run FILE --set",
        "section.key=value` overrides any key. Units are whatever the scenario uses (SI in the examples).",
        "",
    ]

    def table(title, doc, keys, array):
        out.append(f"## `[[{title.split(' ')[0]}]]`{' ' + title.split(' ', 1)[1] if ' ' in title else ''}" if array else f"## `[{title}]`")
        out.append("")
        out.append(doc)
        out.append("")
        out.append("| key | default | unit | range | meaning |")
        out.append("|---|---|---|---|---|")
        for k in keys:
            choices = " or ".join(f'"{c}"' for c in k.choices)
            rng = k.range or choices
            out.append(f"| `{k.name}` | {_fmt_default(k.default)} | {k.unit} | {rng} | {k.doc} |")
        out.append("")

    for name, (doc, keys) in SECTIONS.items():
        table(name, doc, keys, False)
    for name, (doc, keys) in ARRAYS.items():
        table(name, doc, keys, True)
    return "\n".join(out)


if __name__ == "__main__":
    print(reference())
