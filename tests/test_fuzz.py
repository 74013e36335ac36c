"""Fuzzed walls, materials, sources and identify problem files (hypothesis, short budgets, tiny
scenes): every command ends in a documented way, exit 0, 1 (the run failed) or 2 (bad input),
on 1 and 2 with one stderr line starting ``error: ``, never a traceback, within its timeout.
Each input the fuzz once broke is kept below as an explicit example.

``PARTFLOW_FUZZ_EXAMPLES=N`` runs N examples per property instead of the default budget."""

import os
from pathlib import Path

import pytest
from conftest import box_stl, run_cli, run_in_process, write
from conftest import documented as _documented

hyp = pytest.importorskip("hypothesis")
st = hyp.strategies

SETTINGS = hyp.settings(
    max_examples=int(os.environ.get("PARTFLOW_FUZZ_EXAMPLES", "12")),
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=list(hyp.HealthCheck),
)

#: The values of test_faults' --set fuzz: any integer, any float, a few of each TOML kind.
VALUES = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["true", '"explicit"', '"x"', "[1, 2, 3]", "[0.1, 0.1, 0.1]", "[true, true, true]", "{}", "[]", "1e308", "-0.0"]),
)
#: Small numbers of every sign near the scenes' scales, where the geometry's checks live.
SMALL = st.sampled_from(["0", "0.0", "1", "-1", "0.001", "0.01", "0.05", "0.1", "0.2", "0.5", "2", "1e-300", "-1e-9", "1e-9", "100"])


def shaped(*texts):
    """VALUES, SMALL and the values shaped for the keys of one table."""
    return st.one_of(VALUES, SMALL, st.sampled_from(texts))


def documented(r, case):
    if os.environ.get("PARTFLOW_FUZZ_LOG"):
        with open(os.environ["PARTFLOW_FUZZ_LOG"], "a") as fh:
            fh.write(f"{r.returncode}\t{case}\t{r.stderr.strip()[-300:]!r}\n")
    _documented(r, case)


def fuzz_sets(tmp_path, base, sets, timeout=60):
    """`partflow run BASE --set key=value ...` ends in a documented way."""
    args = [a for k, v in sets for a in ("--set", f"{k}={v}")]
    r = run_cli("run", base, "--out", tmp_path / "fz", "-q", *args, timeout=timeout)
    documented(r, sets)
    return r


# --- walls -------------------------------------------------------------------------------
# a floor plate with a hole, a drum, a hopper cone, a descending piston (its motion stays in
# the box for the run), a mesh box and 20 spheres, 0.01 s
WALLS = """
[run]
t_end = 0.01
record_every = 0.005
seed = 1
[domain]
upper = [0.2, 0.2, 0.2]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
friction_static = 0.3
friction_dynamic = 0.2
[[materials]]
name = "glass"
density = 2500
[[materials]]
name = "steel"
density = 7800
restitution = 0.8
[[walls]]
type = "plane"
point = [0, 0, 0.02]
normal = [0, 0, 1]
hole = { center = [0.1, 0.1, 0.02], radius = 0.01 }
[[walls]]
type = "cylinder"
point = [0.1, 0.1, 0]
axis = [0, 0, 1]
radius = 0.095
extent = [0.0, 0.2]
angular_velocity = 1.0
[[walls]]
type = "cone"
point = [0.1, 0.1, 0]
axis = [0, 0, 1]
radii = [0.05, 0.095]
extent = [0.03, 0.2]
[[walls]]
type = "plane"
point = [0, 0, 0.19]
normal = [0, 0, -1]
velocity = [0, 0, -0.1]
material = "steel"
[[walls]]
type = "mesh"
file = "box.stl"
scale = 1.0
translate = [0, 0, 0]
[[particles]]
count = 20
radius = 0.004
region = { lower = [0.07, 0.07, 0.1], upper = [0.13, 0.13, 0.15] }
[output]
formats = []
"""

#: Numbers, vectors and pairs near the scenes' scales, where the geometry's checks live.
NUMBER = st.one_of(
    st.sampled_from(["0", "0.0", "1", "-1", "0.001", "0.01", "0.05", "0.1", "0.15", "0.2", "0.5", "2", "100", "1e6"]),
    st.sampled_from(["1e-300", "-1e-9", "1e-12", "1e308", "-1e308", "inf", "nan", "5e-324"]),
    st.floats(-1, 1).map(repr),
)
VEC3 = st.tuples(NUMBER, NUMBER, NUMBER).map(lambda t: "[" + ", ".join(t) + "]")
PAIR = st.tuples(NUMBER, NUMBER).map(lambda t: "[" + ", ".join(t) + "]")


def kind(strategy):
    """Values shaped for a key (three times as likely) or any value."""
    return st.sampled_from([0, 0, 0, 1]).flatmap(lambda i: (strategy, VALUES)[i])


WALL_VALUES = {
    "type": kind(st.sampled_from(['"plane"', '"cylinder"', '"cone"', '"mesh"', '"sphere"', '""'])),
    "point": kind(VEC3),
    "normal": kind(VEC3),
    "hole": kind(
        st.one_of(
            st.tuples(VEC3, NUMBER).map(lambda t: f"{{ center = {t[0]}, radius = {t[1]} }}"),
            st.sampled_from(["{ radius = 0.01 }", "{ center = [0.1, 0.1] , radius = 0.01 }", "{ center = [0.1, 0.1, 0.02] }"]),
        )
    ),
    "axis": kind(VEC3),
    "radius": kind(NUMBER),
    "radii": kind(st.one_of(PAIR, st.sampled_from(["[0.05]", "[0.05, 0.06, 0.07]", '["a", "b"]']))),
    "extent": kind(st.one_of(PAIR, st.sampled_from(["[0.2, 0.0]", "[0.1, 0.1]", "[0.0]"]))),
    "inside": kind(st.sampled_from(["true", "false"])),
    "file": kind(st.sampled_from(['"box.stl"', '"missing.stl"', '"empty.stl"', '"garbage.stl"', '"."', '""', '"box.toml"'])),
    "scale": kind(NUMBER),
    "translate": kind(VEC3),
    "velocity": kind(VEC3),
    "angular_velocity": kind(st.one_of(NUMBER, VEC3)),
    "center": kind(VEC3),
    "material": kind(st.sampled_from(['"steel"', '"glass"', '"nosuch"', '""'])),
    # (keys no wall takes)
    "motion": VALUES,
    "restitution": VALUES,
    "friction": VALUES,
}
#: The keys of each wall of WALLS, by index (walls[5] is past the last).
WALL_TAKES = {
    0: ["point", "normal", "hole", "velocity", "angular_velocity", "center", "material"],
    1: ["point", "axis", "radius", "extent", "inside", "velocity", "angular_velocity", "center", "material"],
    2: ["point", "axis", "radii", "extent", "inside", "velocity", "angular_velocity", "center", "material"],
    3: ["point", "normal", "hole", "velocity", "angular_velocity", "center", "material"],
    4: ["file", "scale", "translate", "velocity", "angular_velocity", "center", "material"],
}
WALL_SET = st.one_of(
    *[st.tuples(st.just(i), st.sampled_from(keys)) for i, keys in WALL_TAKES.items()],
    st.tuples(st.integers(0, 5), st.sampled_from(list(WALL_VALUES))),
).flatmap(lambda ik: WALL_VALUES[ik[1]].map(lambda v: (f"walls[{ik[0]}].{ik[1]}", v)))


@pytest.fixture
def walls_scene(tmp_path):
    box_stl(tmp_path)
    (tmp_path / "empty.stl").write_bytes(b"")
    (tmp_path / "garbage.stl").write_bytes(b"solid x\nfacet normal 0 0 1\n outer loop\n  vertex 0 0 nan\n" + bytes(range(256)))
    facet = "solid a\nfacet normal 0 0 1\nouter loop\nvertex {}\nvertex 0.1 0.05 0.05\nvertex 0.05 0.1 0.05\nendloop\nendfacet\nendsolid\n"
    (tmp_path / "nonfinite.stl").write_text(facet.format("0.05 0.05 1e400"))
    (tmp_path / "degenerate.stl").write_text(facet.format("0.1 0.05 0.05"))
    return write(tmp_path, WALLS)


def test_fuzzed_walls_end_in_a_documented_way(tmp_path, walls_scene):
    """Any --set of any [[walls]] key (of a plane with a hole, a drum, a cone, a piston, a
    mesh, or one past the last) to any value, wall-shaped ones included."""

    @SETTINGS
    @hyp.given(st.lists(WALL_SET, min_size=1, max_size=3))
    # (each once printed a note on the dropped triangles, or numpy's warnings, before its error)
    @hyp.example([("walls[4].file", '"nonfinite.stl"')])
    @hyp.example([("walls[4].file", '"degenerate.stl"')])
    @hyp.example([("walls[4].scale", "1e300")])
    @hyp.example([("walls[4].scale", "1e-300")])
    @hyp.example([("walls[4].translate", "[1e300, 0, 0]")])
    def check(sets):
        fuzz_sets(tmp_path, walls_scene, sets)

    check()


def test_walls_scene_runs(tmp_path, walls_scene):
    """(The fuzz starts from a scene that runs.)"""
    r = run_in_process("run", walls_scene, "--out", tmp_path / "o", "-q")
    assert r.returncode == 0, r.stderr


# --- materials and interactions ----------------------------------------------------------
MATERIALS = """
[run]
t_end = 0.01
record_every = 0.005
seed = 2
[domain]
upper = [0.1, 0.1, 0.1]
[integrator]
rotation = true
[forces]
gravity = [0, 0, -9.81]
electric_field = [0, 0, 100]
[contact]
restitution = 0.5
friction_static = 0.3
friction_dynamic = 0.2
[domain.walls]
material = "steel"
[[materials]]
name = "glass"
density = 2500
charge = 1e-12
[[materials]]
name = "steel"
density = 7800
restitution = 0.8
restitution_velocity = 2.0
inertia_factor = 0.5
rolling_friction = 0.01
[[interactions]]
pair = ["glass", "steel"]
restitution = 0.6
friction_static = 0.4
friction_dynamic = 0.3
[[particles]]
count = 10
radius = 0.005
material = "glass"
[[particles]]
count = 10
radius = 0.005
material = "steel"
[output]
formats = []
"""

#: Coefficients: mostly in [0, 1], and their edges.
COEF = st.one_of(st.sampled_from(["0", "1", "0.5", "1.0000001", "-0.0", "1e-300", "5e-324", "nan", "2"]), st.floats(0, 1).map(repr))
LAW = {
    k: kind(COEF)
    for k in ("restitution", "restitution_min", "friction_static", "friction_dynamic", "rolling_friction", "twisting_friction")
}
LAW["restitution_velocity"] = kind(NUMBER)
NAMES = ['"glass"', '"steel"', '"lead"', '""', '"a,b"', '"a\\"b"', '"a\\nb"', '"sp ace"', "1"]
NEARFIELD = st.one_of(
    st.tuples(NUMBER, NUMBER, NUMBER, NUMBER, NUMBER).map(
        lambda t: "{{ alpha1 = {}, beta1 = {}, alpha2 = {}, beta2 = {}, cutoff = {} }}".format(*t)
    ),
    st.sampled_from(
        [
            "{ alpha1 = 1e-7, beta1 = 1, alpha2 = 2.5e-9, beta2 = 2, cutoff = 0.04 }",
            "{ alpha1 = 0, beta1 = 0, alpha2 = 0, beta2 = 0, cutoff = 1e-300 }",
            "{ alpha1 = 1e308, beta1 = 300, alpha2 = 1e-308, beta2 = 0.5, cutoff = 0.01 }",
            "{ alpha1 = 1e-7, beta1 = 1, alpha2 = 1e-7, beta2 = 1, cutoff = 0.01 }",
            "{ cutoff = 0.01 }",
            "false",
            "true",
        ]
    ),
)
NEARFIELD_KEYS = ["alpha1", "beta1", "alpha2", "beta2", "cutoff"]
MATERIAL_VALUES = LAW | {
    "name": kind(st.sampled_from(NAMES)),
    "density": kind(st.one_of(NUMBER, st.sampled_from(["2500", "1e-30", "1e30"]))),
    "inertia_factor": kind(COEF),
    "charge": kind(st.sampled_from(["0", "1e-12", "-1e-12", "1e-6", "1", "1e30", "-1e308", "nan"])),
    "pair": kind(
        st.sampled_from(
            ['["glass", "steel"]', '["glass", "glass"]', '["steel", "glass"]', '["glass"]', '["glass", "lead"]', "[1, 2]", '"glass"']
        )
    ),
    "nearfield": kind(NEARFIELD),
    "material": kind(st.sampled_from(NAMES)),
    "colour": VALUES,
    **{k: kind(st.one_of(NUMBER, st.sampled_from(["300", "1e-7", "2.5e-9", "1.0000000001"]))) for k in NEARFIELD_KEYS},
}
LAWS = list(LAW)
#: The keys of each table of MATERIALS (materials[2] and interactions[1] are past the last).
MATERIAL_TAKES = {
    "materials[0]": ["name", "density", "inertia_factor", "charge", *LAWS],
    "materials[1]": ["name", "density", "inertia_factor", "charge", *LAWS],
    "interactions[0]": ["pair", "nearfield", *LAWS],
    "domain.walls": ["material", *LAWS],
    "particles[0]": ["material", "charge", "inertia_factor"],
    "particles[1]": ["material", "charge", "inertia_factor"],
    "nearfield": NEARFIELD_KEYS,
}
MATERIAL_SET = st.one_of(
    *[st.tuples(st.just(t), st.sampled_from(keys)) for t, keys in MATERIAL_TAKES.items()],
    st.tuples(st.sampled_from([*MATERIAL_TAKES, "materials[2]", "interactions[1]"]), st.sampled_from(list(MATERIAL_VALUES))),
).flatmap(lambda tk: MATERIAL_VALUES[tk[1]].map(lambda v: (f"{tk[0]}.{tk[1]}", v)))


def test_fuzzed_materials_and_interactions_end_in_a_documented_way(tmp_path):
    """Any --set of any [[materials]], [[interactions]] or [domain.walls] key to any value
    (names, pairs, per-pair near-field laws included), or of a group's material."""
    base = write(tmp_path, MATERIALS)

    @SETTINGS
    @hyp.given(st.lists(MATERIAL_SET, min_size=1, max_size=3))
    # (d_e = (α2/α1)^(1/(β2−β1)) once divided by zero, then overflowed; the similitude numbers
    # α/(m L^(β+1)) T² overflowed after the run, leaving no summary)
    @hyp.example([("interactions[0].nearfield", "{ alpha1 = 1e308, beta1 = 300, alpha2 = 1e-308, beta2 = 0.5, cutoff = 0.01 }")])
    @hyp.example([("nearfield.alpha1", "1"), ("nearfield.alpha2", "1e10"), ("nearfield.beta1", "1"), ("nearfield.beta2", "1.0000000001")])
    @hyp.example([("nearfield.alpha1", "1e-7"), ("nearfield.alpha2", "1e-9"), ("nearfield.beta1", "300"), ("nearfield.beta2", "301")])
    # (a name with a line break once made the refusal two lines)
    @hyp.example([("domain.walls.material", '"a\\nb"')])
    def check(sets):
        fuzz_sets(tmp_path, base, sets)

    check()


def test_materials_scene_runs(tmp_path):
    r = run_in_process("run", write(tmp_path, MATERIALS), "--out", tmp_path / "o", "-q")
    assert r.returncode == 0, r.stderr


# --- sources -----------------------------------------------------------------------------
SOURCES = """
[run]
t_end = 0.02
record_every = 0.005
seed = 3
[domain]
upper = [0.1, 0.1, 0.2]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
[[materials]]
name = "glass"
density = 2500
[[sources]]
rate = 1000
start = 0.0
stop = 0.015
interval = 0.005
region = { lower = [0, 0, 0.1], upper = [0.1, 0.1, 0.2] }
radius = [0.003, 0.004]
velocity = [0, 0, -0.5]
velocity_spread = 0.1
[[sources]]
rate = 500
count = 5
radius = 0.004
mass = 1e-3
[[outlets]]
region = { lower = [0, 0, 0], upper = [0.1, 0.1, 0.01] }
[output]
formats = []
"""

#: Times near the pour's: in and beyond its span, and their edges.
TIME = st.one_of(
    st.sampled_from(["0", "0.0", "0.005", "0.015", "0.02", "0.03", "1e-9", "1e-300", "5e-324", "1e308", "-1", "inf", "nan"]),
    st.floats(0, 0.03).map(repr),
)
REGION = st.one_of(
    st.tuples(VEC3, VEC3).map(lambda t: f"{{ lower = {t[0]}, upper = {t[1]} }}"),
    st.sampled_from(
        [
            "{ lower = [0, 0, 0.1], upper = [0.1, 0.1, 0.2] }",
            "{ lower = [0.05, 0.05, 0.1], upper = [0.05, 0.05, 0.1] }",
            "{ lower = [1, 1, 1], upper = [2, 2, 2] }",
            "{ lower = [0, 0] }",
            "{ lower = [0, 0, 0], upper = [0.1, 0.1, 0.005] }",
            "{ lower = [0, 0, 0], upper = [0.1, 0.1, 0.01] }",
            "{ lower = [0.1, 0.1, 0.2], upper = [0, 0, 0] }",
            "{ upper = [0.1, 0.1, 0.2] }",
        ]
    ),
)
SOURCE_VALUES = {
    "rate": kind(st.sampled_from(["1", "100", "1000", "1e6", "1e12", "1e-300", "0", "-5", "inf", "nan", "0.5"])),
    "count": kind(st.sampled_from(["1", "5", "100", "10000", "0", "-1", "1.5", str(2**63), "true"])),
    "start": kind(TIME),
    "stop": kind(TIME),
    "interval": kind(TIME),
    "region": kind(REGION),
    "velocity": kind(VEC3),
    "velocity_spread": kind(NUMBER),
    "angular_velocity": kind(VEC3),
    "radius": kind(st.one_of(NUMBER, PAIR, st.sampled_from(["[0.003, 0.004]", "[0.004, 0.003]", "[0.001, 0.002]", "0.004"]))),
    "density": kind(st.one_of(NUMBER, st.just("2500"))),
    "mass": kind(st.one_of(NUMBER, st.just("1e-3"))),
    "material": kind(st.sampled_from(['"glass"', '"steel"', '""'])),
    "inertia_factor": kind(COEF),
    "charge": kind(st.sampled_from(["0", "1e-12", "-1e-12", "1e30", "nan"])),
    # (keys of explicit and generated [[particles]], not of sources)
    "positions": st.just("[[0.05, 0.05, 0.15]]"),
    "arrangement": st.just('"lattice"'),
}
SOURCE_SET = st.one_of(
    st.tuples(st.integers(0, 1), st.sampled_from(list(SOURCE_VALUES))),
    st.tuples(st.integers(0, 1), st.sampled_from(list(SOURCE_VALUES))),
    st.tuples(st.integers(0, 2), st.sampled_from(list(SOURCE_VALUES))),
).flatmap(lambda ik: SOURCE_VALUES[ik[1]].map(lambda v: (f"sources[{ik[0]}].{ik[1]}", v)))


def test_fuzzed_sources_end_in_a_documented_way(tmp_path):
    """Any --set of any [[sources]] key (of a timed pour with an outlet below, a counted one,
    or one past the last) to any value, times, rates and regions included."""
    base = write(tmp_path, SOURCES)

    @SETTINGS
    @hyp.given(st.lists(SOURCE_SET, min_size=1, max_size=3))
    @hyp.example([("sources[0].stop", "1e308")])
    @hyp.example([("sources[0].interval", "1e-300")])
    def check(sets):
        fuzz_sets(tmp_path, base, sets)

    check()


def test_sources_scene_runs(tmp_path):
    r = run_in_process("run", write(tmp_path, SOURCES), "--out", tmp_path / "o", "-q")
    assert r.returncode == 0, r.stderr


# --- identify problem files --------------------------------------------------------------
# five spheres in a periodic box for 0.02 s; a GA of 3 strings, one generation
IDENTIFY_BASE = """
[run]
t_end = 0.02
record_every = 0.005
seed = 4
[domain]
upper = [0.2, 0.2, 0.2]
periodic = [true, true, true]
[contact]
restitution = 0.9
[[particles]]
count = 5
radius = 0.02
density = 1000
velocity_spread = 1.0
[output]
formats = []
"""

#: The problem as (table, key) -> TOML value text; "" is the top level, "parameters[i]" the
#: i-th [[parameters]] entry.
PROBLEM = {
    ("", "scenario"): '"base.toml"',
    ("target", "series"): '"target/series.csv"',
    ("target", "quantity"): '"kinetic_energy"',
    ("parameters[0]", "key"): '"contact.restitution"',
    ("parameters[0]", "lower"): "0.2",
    ("parameters[0]", "upper"): "1.0",
    ("ga", "population"): "3",
    ("ga", "parents"): "2",
    ("ga", "children"): "1",
    ("ga", "generations"): "1",
    ("ga", "tolerance"): "0.0",
    ("ga", "seed"): "0",
}

#: GA sizes: small, or past their bounds (a large valid one is a long run, not a fault).
GA_INT = st.sampled_from(["0", "1", "2", "3", "4", "-1", "1.5", "true", '"3"', "1000001", str(2**63), str(2**70), "[3]"])
BOUND = st.one_of(COEF, NUMBER, st.sampled_from(["0.2", "1.0", "0.5", "1", "3", "10", "1e9"]))
PROBLEM_VALUES = {
    "scenario": kind(st.sampled_from(['"base.toml"', '"missing.toml"', '"."', '"latin1.toml"', '"problem.toml"', '"fifo.csv"', '""'])),
    "series": kind(
        st.sampled_from(
            [
                '"target/series.csv"',
                '"missing.csv"',
                '"latin1.csv"',
                '"short.csv"',
                '"nan.csv"',
                '"text.csv"',
                '"empty.csv"',
                '"fifo.csv"',
                '"ragged.csv"',
                '"nul.csv"',
                '"time.csv"',
                '"target"',
                '"base.toml"',
                '""',
            ]
        )
    ),  # fmt: skip
    "quantity": kind(st.sampled_from(['"kinetic_energy"', '"potential_energy"', '"time"', '"particles"', '"nosuch"', '""'])),
    "quantities": kind(
        st.sampled_from(
            [
                "{ kinetic_energy = 1.0 }",
                "{ kinetic_energy = 1.0, potential_energy = 2 }",
                "{ kinetic_energy = 0 }",
                "{ kinetic_energy = inf }",
                '{ kinetic_energy = "a" }',
                "{ nosuch = 1 }",
                "{ time = 1 }",
                "{ kinetic_energy = 1e-320 }",
            ]
        )
    ),  # fmt: skip
    "key": kind(
        st.sampled_from(
            [
                '"contact.restitution"',
                '"contact.friction_static"',
                '"run.seed"',
                '"particles[0].count"',
                '"particles[0].radius"',
                '"particles[0].density"',
                '"domain.periodic"',
                '"integrator.scheme"',
                '"nosuch.key"',
                '""',
                '"walls[0].radius"',
                '"particles[1].count"',
                '"contact"',
                '"contact.restitution=0.5"',
                '"forces.gravity"',
            ]
        )
    ),  # fmt: skip
    "lower": kind(BOUND),
    "upper": kind(BOUND),
    **{k: kind(GA_INT) for k in ("population", "parents", "children", "generations", "replicates")},
    "tolerance": kind(st.one_of(COEF, NUMBER)),
    "seed": kind(st.one_of(GA_INT, st.sampled_from([str(2**63 - 1), "1e3"]))),
    # (keys no table takes)
    "extra": VALUES,
    "weight": VALUES,
    "step": VALUES,
    "mutation": VALUES,
}
#: The keys of each table of the problem, "" the top level ("target" and "parameters" there
#: clash with the tables: a TOML error).
PROBLEM_TAKES = {
    "": ["scenario"],
    "target": ["series", "quantity", "quantities"],
    "parameters[0]": ["key", "lower", "upper"],
    "parameters[1]": ["key", "lower", "upper"],
    "ga": ["population", "parents", "children", "generations", "tolerance", "seed", "replicates"],
}
PROBLEM_CHANGE = st.one_of(
    *[st.tuples(st.just(t), st.sampled_from(keys)) for t, keys in PROBLEM_TAKES.items()],
    st.tuples(st.sampled_from(list(PROBLEM_TAKES)), st.sampled_from(list(PROBLEM_VALUES))),
).flatmap(lambda tk: PROBLEM_VALUES[tk[1]].map(lambda v: (tk[0], tk[1], v)))
#: A second parameter whole (one key alone is only "missing" errors), or a table dropped.
PROBLEM_EXTRA = st.one_of(
    st.tuples(PROBLEM_VALUES["key"], BOUND, BOUND).map(
        lambda t: [("parameters[1]", "key", t[0]), ("parameters[1]", "lower", t[1]), ("parameters[1]", "upper", t[2])]
    ),
    st.sampled_from([[("ga", None, "")], [("target", None, "")], [("parameters[0]", None, "")]]),
)
PROBLEM_CHANGES = st.one_of(
    st.lists(PROBLEM_CHANGE, min_size=1, max_size=3),
    st.lists(PROBLEM_CHANGE, min_size=1, max_size=3),
    st.tuples(PROBLEM_EXTRA, st.lists(PROBLEM_CHANGE, max_size=2)).map(lambda t: t[0] + t[1]),
)


def problem_text(given: dict) -> str:
    """The problem file of ``given`` ((table, key) -> value text)."""
    tables: dict[str, list[str]] = {}
    for (table, key), value in given.items():
        tables.setdefault(table, []).append(f"{key} = {value}")
    out = tables.pop("", [])
    for table, lines in sorted(tables.items(), key=lambda t: t[0].startswith("ga")):
        if table.startswith("parameters["):
            out += ["[[parameters]]", *lines]
        else:
            out += [f"[{table}]", *lines]
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def identify_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz-identify")
    write(d, IDENTIFY_BASE, "base.toml")
    r = run_in_process("run", d / "base.toml", "--set", "contact.restitution=0.7", "--out", d / "target", "-q")
    assert r.returncode == 0, r.stderr
    (d / "latin1.toml").write_bytes("# r\xe9sum\xe9\n".encode("latin-1") + IDENTIFY_BASE.encode())
    (d / "latin1.csv").write_bytes(b"time,kinetic_energy\n0,1\n0.01,\xe9\n")
    (d / "short.csv").write_text("time,kinetic_energy\n0,1\n")
    (d / "nan.csv").write_text("time,kinetic_energy\n0,1\n0.01,nan\n0.02,inf\n")
    (d / "text.csv").write_text("time,kinetic_energy\n0,1\n0.01,\n")
    (d / "empty.csv").write_text("")
    (d / "ragged.csv").write_text("time,kinetic_energy\n0,1\n0.01\n0.02,3\n")
    (d / "nul.csv").write_bytes(b"time,kinetic_energy\n0,1\n0.01,\x002\n")
    (d / "time.csv").write_text("time,kinetic_energy\n0,1\nnan,2\n0.02,3\n")
    os.mkfifo(d / "fifo.csv")
    return d


def fuzz_problem(d: Path, changes, out="fz", extra=()):
    given = dict(PROBLEM)
    for table, key, value in changes:
        if key is None:  # the table dropped
            given = {tk: v for tk, v in given.items() if tk[0] != table}
        else:
            given[(table, key)] = value
    write(d, problem_text(given), "problem.toml")
    r = run_cli("identify", d / "problem.toml", "--out", d / out, "--workers", "1", "-q", *extra, timeout=120)
    documented(r, changes)
    return r


def test_fuzzed_problem_files_end_in_a_documented_way(identify_dir):
    """Any value of any problem key (the scenario, the target series and its quantities, the
    parameters' keys and bounds, the GA's settings), or a table dropped, for `partflow
    identify` with a GA of one generation of three strings."""

    @SETTINGS
    @hyp.given(PROBLEM_CHANGES)
    # (a FIFO as the series once blocked the read for ever; a series not UTF-8, with a short
    # row or a non-finite value was a traceback or taken as it was; a key taking integers
    # failed every string, then best.toml with a traceback)
    @hyp.example([("target", "series", '"fifo.csv"')])
    @hyp.example([("target", "series", '"latin1.csv"')])
    @hyp.example([("target", "series", '"ragged.csv"')])
    @hyp.example([("target", "series", '"nan.csv"')])
    @hyp.example([("target", "series", '"time.csv"')])
    @hyp.example([("parameters[0]", "key", '"particles[0].count"'), ("parameters[0]", "lower", "1"), ("parameters[0]", "upper", "10")])
    @hyp.example([("parameters[0]", "key", '"run.seed"'), ("parameters[0]", "lower", "0"), ("parameters[0]", "upper", "10")])
    def check(changes):
        fuzz_problem(identify_dir, changes)

    check()


def test_problem_scene_identifies(identify_dir):
    r = fuzz_problem(identify_dir, [], out="ok")
    assert r.returncode == 0, r.stderr


# --- what the fuzz found, each as its own case ---------------------------------------------
@pytest.mark.parametrize(
    "sets,start",
    [
        ([("walls[4].file", '"nonfinite.stl"')], "error: walls[4].file: "),
        ([("walls[4].scale", "1e300")], "error: walls[4].file: "),
        ([("walls[4].translate", "[1e300, 0, 0]")], "error: walls[4].file: the mesh spans"),
    ],
)
def test_a_refused_mesh_is_one_line(tmp_path, walls_scene, sets, start):
    r = fuzz_sets(tmp_path, walls_scene, sets)
    assert r.returncode == 2 and r.stderr.startswith(start), r.stderr


@pytest.mark.parametrize(
    "sets,start",
    [
        # (a step bound of NaN at the first step, exit 1, before)
        ([("walls[4].angular_velocity", "[0, 0, 1e200]")], "error: walls[4].angular_velocity: the motion it takes"),
        # (named walls[0].velocity, a key not given, with another check's reason)
        ([("walls[0].angular_velocity", "[0, 0, 1e308]")], "error: walls[0].angular_velocity: "),
    ],
)
def test_a_wall_turning_beyond_reason_is_refused_naming_its_key(tmp_path, walls_scene, sets, start):
    r = fuzz_sets(tmp_path, walls_scene, sets)
    assert r.returncode == 2 and r.stderr.startswith(start) and r.stderr.count("\n") == 1, r.stderr


@pytest.mark.parametrize(
    "sets,start",
    [
        (
            [("interactions[0].nearfield", "{ alpha1 = 1e308, beta1 = 300, alpha2 = 1e-308, beta2 = 0.5, cutoff = 0.01 }")],
            "error: interactions[0].nearfield.cutoff: 0.01 is below the equilibrium separation d_e = 113.962",
        ),
        (
            [("nearfield.alpha1", "1"), ("nearfield.alpha2", "1e10"), ("nearfield.beta1", "1"), ("nearfield.beta2", "1.0000000001")],
            "error: nearfield.cutoff: 0.04 is below the equilibrium separation d_e = inf",
        ),
    ],
)
def test_extreme_nearfield_laws_are_refused_naming_the_key(tmp_path, sets, start):
    r = fuzz_sets(tmp_path, write(tmp_path, MATERIALS), sets)
    assert r.returncode == 2 and r.stderr.startswith(start), r.stderr


def test_similitude_beyond_the_floats_leaves_a_summary(tmp_path):
    sets = [("nearfield.alpha1", "1e-7"), ("nearfield.alpha2", "1e-9"), ("nearfield.beta1", "300"), ("nearfield.beta2", "301")]
    r = fuzz_sets(tmp_path, write(tmp_path, MATERIALS), sets)
    assert r.returncode in (0, 1), r.stderr
    import json

    assert "alpha1/(m L^(beta1+1)) T^2" not in json.loads((tmp_path / "fz" / "summary.json").read_text())["similitude"]


def test_tiny_restitution_velocity_mixes_without_blaming_another_key(tmp_path):
    # (1/v* overflowed in the mix: the pair's v* came out 0, refused as interactions[0]'s)
    r = fuzz_sets(tmp_path, write(tmp_path, MATERIALS), [("materials[1].restitution_velocity", "5e-324")])
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize(
    "changes,start",
    [
        ([("target", "series", '"fifo.csv"')], "error: target.series: "),
        ([("target", "series", '"latin1.csv"')], "error: target.series: "),
        ([("target", "series", '"ragged.csv"')], "error: target.series: ragged.csv row 2: "),
        ([("target", "series", '"nan.csv"')], "error: target.series: nan.csv row 2: kinetic_energy is not finite"),
        ([("target", "series", '"time.csv"')], "error: target.series: time.csv row 2: time is not finite"),
        (
            [("parameters[0]", "key", '"particles[0].count"'), ("parameters[0]", "lower", "1"), ("parameters[0]", "upper", "10")],
            "error: parameters[0].key: particles[0].count takes integers",
        ),
    ],
)
def test_bad_problem_inputs_are_refused_naming_the_key(identify_dir, changes, start):
    r = fuzz_problem(identify_dir, changes, out="bad")
    assert r.returncode == 2 and r.stderr.startswith(start), r.stderr


@pytest.mark.parametrize(
    "text,expected",
    [
        (
            '[[materials]]\nname = "glass"\ndensity = 2500\n[domain.walls]\nmaterial = "a\\nb"\n',
            'error: domain.walls.material: unknown material "a\\nb"\n',
        ),
        ('"a\\nb" = 1\n', "error: contact.a\\nb: unknown key\n"),
    ],
)
def test_a_line_break_in_a_name_or_key_stays_one_line(tmp_path, text, expected):
    base = "[run]\nt_end = 0.01\n[domain]\nupper = [1, 1, 1]\n[contact]\nrestitution = 0.5\n"
    r = run_cli(
        "run",
        write(tmp_path, base + text.replace("[[materials]]", "[[particles]]\ncount = 1\nradius = 0.1\n[[materials]]")),
        "--out",
        tmp_path / "o",
        "-q",
    )
    assert (r.returncode, r.stderr) == (2, expected)
