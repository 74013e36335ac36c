"""Materials through the CLI: every pair and every wall meets with its own law, per-pair
near-fields, the outputs that name the materials, and one-line errors for bad input."""

import csv

import numpy as np
import pytest
from conftest import run_in_process, write

MATERIALS = """
[[materials]]
name = "glass"
density = 2500
restitution = 0.9

[[materials]]
name = "rubber"
density = 1100
restitution = 0.4
friction_static = 0.8
friction_dynamic = 0.6

[[materials]]
name = "steel"
density = 7800
restitution = 0.7

[[interactions]]
pair = ["rubber", "glass"]
restitution = 0.55
"""

# three head-on pairs far apart (glass-glass, glass-rubber, rubber-steel) and two spheres
# flying into the x = 0 wall (glass, rubber) of a steel box
PAIRS = (
    """
[run]
t_end = 0.25
record_every = 0.1
[integrator]
scheme = "{scheme}"
adaptive = {adaptive}
dt = 1e-4
[domain]
upper = [1, 1, 1]
[domain.walls]
material = "steel"
[contact]
restitution = 0.5
[output]
formats = []
"""
    + MATERIALS
    + """
[[particles]]
material = "glass"
positions = [[0.3, 0.1, 0.5], [0.7, 0.1, 0.5], [0.3, 0.3, 0.5]]
velocities = [[2, 0, 0], [-1, 0, 0], [2, 0, 0]]
radius = 0.05
[[particles]]
material = "rubber"
positions = [[0.7, 0.3, 0.5], [0.3, 0.5, 0.5], [0.2, 0.7, 0.5]]
velocities = [[-1, 0, 0], [2, 0, 0], [-1, 0, 0]]
radius = 0.05
[[particles]]
material = "steel"
positions = [[0.7, 0.5, 0.5]]
velocities = [[-1, 0, 0]]
radius = 0.05
[[particles]]
material = "glass"
positions = [[0.2, 0.9, 0.5]]
velocities = [[-1, 0, 0]]
radius = 0.05
"""
)


def final(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def pair_after(m1, m2, v1, v2, e):
    return ((m1 * v1 + m2 * v2 - m2 * e * (v1 - v2)) / (m1 + m2), (m1 * v1 + m2 * v2 + m1 * e * (v1 - v2)) / (m1 + m2))


@pytest.mark.parametrize("scheme,adaptive", [("trapezoidal", "true"), ("explicit", "false")])
def test_each_pair_and_wall_rebounds_with_its_own_restitution(tmp_path, scheme, adaptive):
    s = write(tmp_path, PAIRS.format(scheme=scheme, adaptive=adaptive))
    r = run_in_process("run", s, "--out", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    rows = final(tmp_path / "out" / "final.csv")
    assert [x["material"] for x in rows] == ["glass"] * 3 + ["rubber"] * 3 + ["steel", "glass"]
    vx = [float(x["vx"]) for x in rows]
    mass = [float(x["mass"]) for x in rows]
    # glass-glass: its own e; glass-rubber: the interaction's; rubber-steel: the mean
    for (i, j), e in (((0, 1), 0.9), ((2, 3), 0.55), ((4, 6), 0.5 * (0.4 + 0.7))):
        u1, u2 = pair_after(mass[i], mass[j], 2.0, -1.0, e)
        assert vx[i] == pytest.approx(u1, rel=1e-9) and vx[j] == pytest.approx(u2, rel=1e-9), (i, j, e)
    # into the steel wall: rubber meets it with the mean 0.55, glass with 0.8
    assert vx[5] == pytest.approx(0.5 * (0.4 + 0.7), rel=1e-9)
    assert vx[7] == pytest.approx(0.5 * (0.9 + 0.7), rel=1e-9)
    # masses from each material's density
    vol = 4 / 3 * np.pi * 0.05**3
    assert mass[0] == pytest.approx(2500 * vol) and mass[3] == pytest.approx(1100 * vol) and mass[6] == pytest.approx(7800 * vol)
    # the written scenario names every pair's law and reproduces the run bit for bit
    text = (tmp_path / "out" / "scenario.toml").read_text()
    assert "# rubber–steel: restitution 0.55" in text and "# walls–glass: restitution 0.8" in text
    r = run_in_process("run", tmp_path / "out" / "scenario.toml", "--out", tmp_path / "again", "-q")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "again" / "final.csv").read_bytes() == (tmp_path / "out" / "final.csv").read_bytes()


NEARFIELD = """
[run]
t_end = 1.0
record_every = 0.5
[output]
formats = []
[domain]
upper = [1, 1, 1]
[contact]
restitution = 1.0
[nearfield]
alpha1 = 1e-4
beta1 = 1.0
alpha2 = 2e-6
beta2 = 2.0
cutoff = 0.1
[[materials]]
name = "sticky"
density = 3000
[[materials]]
name = "inert"
density = 3000
[[interactions]]
pair = ["inert", "inert"]
nearfield = false
[[interactions]]
pair = ["inert", "sticky"]
nearfield = {{ alpha1 = 1e-4, beta1 = 1.0, alpha2 = 4.5e-6, beta2 = 2.0, cutoff = 0.1 }}
[[particles]]
material = "sticky"
positions = [[0.4, 0.2, 0.5], [{x}, 0.2, 0.5]]
radius = 0.004
[[particles]]
material = "inert"
positions = [[0.4, 0.5, 0.5], [{x}, 0.5, 0.5], [0.4, 0.8, 0.5]]
radius = 0.004
[[particles]]
material = "sticky"
positions = [[{x2}, 0.8, 0.5]]
radius = 0.004
"""


def test_per_pair_nearfield_laws_hold_their_own_equilibria(tmp_path):
    # sticky-sticky: the global law, d_e = 0.02; inert-sticky: its own, d_e = 0.045; inert-inert:
    # none. Each pair starts at its equilibrium and must stay there; the inert pair at 0.02
    # feels nothing and stays at rest.
    s = write(tmp_path, NEARFIELD.format(x=0.42, x2=0.445))
    r = run_in_process("run", s, "--out", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    rows = final(tmp_path / "out" / "final.csv")
    x = [float(q["x"]) for q in rows]
    v = [abs(float(q["vx"])) for q in rows]
    assert x[1] - x[0] == pytest.approx(0.02, rel=1e-9)
    assert x[5] - x[4] == pytest.approx(0.045, rel=1e-9)
    assert x[2:4] == [0.4, 0.42] and v[2] == v[3] == 0.0
    # moved off their equilibria, the pairs oscillate about them (and the inert pair still
    # feels nothing)
    s = write(tmp_path, NEARFIELD.format(x=0.43, x2=0.46), "b.toml")
    r = run_in_process("run", s, "--out", tmp_path / "b", "-q")
    assert r.returncode == 0, r.stderr
    rows = final(tmp_path / "b" / "final.csv")
    x = [float(q["x"]) for q in rows]
    assert x[1] - x[0] < 0.03 and x[5] - x[4] < 0.06 and x[2:4] == [0.4, 0.43]


def test_outputs_name_the_materials(tmp_path):
    import h5py

    text = PAIRS.format(scheme="trapezoidal", adaptive="true").replace("t_end = 0.25", "t_end = 0.1")
    s = write(tmp_path, text.replace("formats = []", 'formats = ["h5md", "vtk"]'))
    r = run_in_process("run", s, "--out", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "out" / "trajectory.h5", "r") as f:
        sp = f["particles/all/species"]
        assert list(sp[:]) == [0, 0, 0, 1, 1, 1, 2, 0]
        assert [x.decode() if isinstance(x, bytes) else x for x in sp.attrs["names"]] == ["glass", "rubber", "steel"]
    import vtk

    rd = vtk.vtkXMLUnstructuredGridReader()
    rd.SetFileName(str(sorted((tmp_path / "out" / "vtk").glob("*.vtu"))[-1]))
    rd.Update()
    arr = rd.GetOutput().GetPointData().GetArray("material")
    assert [int(arr.GetValue(i)) for i in range(arr.GetNumberOfTuples())] == [0, 0, 0, 1, 1, 1, 2, 0]


def test_resume_with_materials_is_bit_for_bit(tmp_path):
    s = write(tmp_path, PAIRS.format(scheme="trapezoidal", adaptive="true"))
    assert run_in_process("run", s, "--out", tmp_path / "straight", "-q").returncode == 0
    r = run_in_process("run", s, "--out", tmp_path / "cut", "-q", "--set", "run.t_end=0.2")
    assert r.returncode == 0, r.stderr
    r = run_in_process("resume", tmp_path / "cut", "--t-end", "0.25", "-q")
    assert r.returncode == 0, r.stderr
    for name in ("final.csv", "series.csv"):
        assert (tmp_path / "cut" / name).read_bytes() == (tmp_path / "straight" / name).read_bytes(), name


def test_python_api_gives_materials():
    from partflow import Scenario, Simulation

    base = PAIRS.format(scheme="trapezoidal", adaptive="true")
    import tomllib

    sim = Simulation(Scenario.from_dict(tomllib.loads(base)))
    assert sim.materials == ["glass", "rubber", "steel"]
    assert sim.material.tolist() == [0, 0, 0, 1, 1, 1, 2, 0]
    one = Simulation(
        Scenario.from_dict(
            {
                "run": {"t_end": 0.1},
                "contact": {"restitution": 0.5},
                "particles": [{"positions": [[0.5, 0.5, 0.5]], "radius": 0.1, "mass": 1.0}],
            }
        )
    )
    assert one.materials == ["default"] and one.material.tolist() == [0]


BAD = [
    ('material = "rubber"', 'material = "rubbr"', 'error: particles[1].material: unknown material "rubbr" (did you mean "rubber"?)'),
    ('name = "steel"', 'name = "glass"', "error: materials[2].name: duplicate material name 'glass' (also materials[0])"),
    (
        'pair = ["rubber", "glass"]',
        'pair = ["rubber", "glas"]',
        'error: interactions[0].pair[1]: unknown material "glas" (did you mean "glass"?)',
    ),
    (
        'pair = ["rubber", "glass"]\nrestitution = 0.55',
        'pair = ["rubber", "glass"]\nrestitution = 0.55\n[[interactions]]\npair = ["glass", "rubber"]',
        "error: interactions[1].pair: the pair ['glass', 'rubber'] is already interactions[0]",
    ),
    ("restitution = 0.55", "restitution = 1.55", "error: interactions[0].restitution: 1.55 is not in [0, 1]"),
    ("friction_dynamic = 0.6", "friction_dynamic = 0.9", "error: materials[1].friction_dynamic: 0.9 exceeds friction_static = 0.8"),
    # a key given over a pair's mix (glass–rubber: μ_s = 0.4), or over the walls' (rubber–steel:
    # μ_d = 0.3), checked with the law it completes
    (
        "restitution = 0.55",
        "restitution = 0.55\nfriction_dynamic = 0.5",
        "error: interactions[0].friction_dynamic: 0.5 exceeds friction_static = 0.4",
    ),
    (
        'material = "steel"\n[contact]',
        'material = "steel"\nfriction_static = 0.1\n[contact]',
        "error: domain.walls.friction_dynamic: 0.3 exceeds friction_static = 0.1",
    ),
    ('material = "steel"\n[contact]', 'material = "iron"\n[contact]', 'error: domain.walls.material: unknown material "iron"'),
    ("density = 1100", "density = -1", "error: materials[1].density: must be > 0, got -1"),
]


@pytest.mark.parametrize("old,new,message", BAD)
def test_bad_material_input_is_one_line(tmp_path, cli, old, new, message):
    text = PAIRS.format(scheme="trapezoidal", adaptive="true")
    assert old in text
    s = write(tmp_path, text.replace(old, new, 1))
    r = cli("run", s, "--out", tmp_path / "out", "-q")
    assert r.returncode == 2 and r.stderr.startswith(message), r.stderr


def test_pair_nearfield_cutoff_is_checked_against_its_own_equilibrium(tmp_path, cli):
    s = write(
        tmp_path,
        NEARFIELD.format(x=0.42, x2=0.445).replace(
            "alpha2 = 4.5e-6, beta2 = 2.0, cutoff = 0.1", "alpha2 = 4.5e-6, beta2 = 2.0, cutoff = 0.03"
        ),
    )
    r = cli("run", s, "--out", tmp_path / "out", "-q")
    assert r.returncode == 2 and r.stderr.startswith(
        "error: interactions[1].nearfield.cutoff: 0.03 is below the equilibrium separation d_e = 0.045"
    ), r.stderr
