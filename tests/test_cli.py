"""The CLI contract: outputs, overrides, reproducibility, and one-line errors for bad input."""

import subprocess
import sys

import numpy as np
import pytest
from conftest import one_line, read_csv, run_in_process, write

PAIR = """
[run]
t_end = 0.2
record_every = 0.05
[integrator]
scheme = "{scheme}"
adaptive = {adaptive}
dt = 1e-4
[domain]
lower = [0, 0, 0]
upper = [1, 1, 1]
[contact]
restitution = 0.8
[[particles]]
positions = [[0.3, 0.5, 0.5], [0.7, 0.5, 0.5]]
velocities = [[2, 0, 0], [-1, 0, 0]]
radius = 0.05
mass = [1.0, 2.0]
[output]
formats = []
"""


@pytest.mark.parametrize("scheme,adaptive", [("trapezoidal", "true"), ("explicit", "false")])
def test_binary_collision_through_cli(tmp_path, scheme, adaptive):
    s = write(tmp_path, PAIR.format(scheme=scheme, adaptive=adaptive))
    r = run_in_process("run", s, "--out", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    f = read_csv(tmp_path / "out" / "final.csv")
    m1, m2, v1, v2, e = 1.0, 2.0, 2.0, -1.0, 0.8
    u1 = (m1 * v1 + m2 * v2 - m2 * e * (v1 - v2)) / (m1 + m2)
    u2 = (m1 * v1 + m2 * v2 + m1 * e * (v1 - v2)) / (m1 + m2)
    assert f["vx"] == pytest.approx([u1, u2], rel=1e-9)
    series = read_csv(tmp_path / "out" / "series.csv")
    assert series["time"][0] == 0.0 and series["time"][-1] == pytest.approx(0.2, abs=1e-15)
    assert list(series["time"]) == pytest.approx([0, 0.05, 0.1, 0.15, 0.2])
    lost = 0.5 * (m1 * m2 / (m1 + m2)) * (1 - e * e) * (v1 - v2) ** 2
    assert series["dissipated_impact"][-1] == pytest.approx(lost, rel=1e-9)
    total = series["kinetic_energy"] + series["potential_energy"] + series["dissipated_energy"]
    assert total == pytest.approx(np.full_like(total, total[0]), rel=1e-12)
    assert series["momentum_x"] == pytest.approx(np.full(5, m1 * v1 + m2 * v2), abs=1e-12)


def test_set_override_and_resolved_scenario_reproduces(tmp_path):
    s = write(tmp_path, PAIR.format(scheme="trapezoidal", adaptive="true"))
    r = run_in_process("run", s, "--out", tmp_path / "a", "-q", "--set", "contact.restitution=0.5")
    assert r.returncode == 0, r.stderr
    f = read_csv(tmp_path / "a" / "final.csv")
    assert f["vx"][0] == pytest.approx((2 - 2 - 2 * 0.5 * 3) / 3, rel=1e-9)
    resolved = (tmp_path / "a" / "scenario.toml").read_text()
    assert "restitution = 0.5" in resolved and "target_iterations = 10" in resolved
    r = run_in_process("run", tmp_path / "a" / "scenario.toml", "--out", tmp_path / "b", "-q")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a" / "final.csv").read_text() == (tmp_path / "b" / "final.csv").read_text()
    assert (tmp_path / "a" / "series.csv").read_text() == (tmp_path / "b" / "series.csv").read_text()


GAS = """
[run]
t_end = 0.1
seed = {seed}
[domain]
upper = [1, 1, 1]
periodic = [true, true, true]
[contact]
restitution = 1.0
[[particles]]
count = 300
radius = [0.03, 0.04]
density = 1000
velocity_spread = 1.0
"""


def test_generated_gas_is_seeded_and_elastic(tmp_path):
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        r = run_in_process("run", write(tmp_path, GAS.format(seed=seed)), "--out", tmp_path / name, "-q", "--set", "output.formats=[]")
        assert r.returncode == 0, r.stderr
    a, b, c = ((tmp_path / k / "final.csv").read_text() for k in "abc")
    assert a == b and a != c
    s = read_csv(tmp_path / "a" / "series.csv")
    assert s["kinetic_energy"][-1] == pytest.approx(s["kinetic_energy"][0], rel=1e-6)
    for k in ("momentum_x", "momentum_y", "momentum_z"):
        assert s[k][-1] == pytest.approx(s[k][0], abs=1e-12)
    assert s["granular_temperature"][0] > 0
    assert s["relative_kinetic_energy"] + s["bulk_kinetic_energy"] == pytest.approx(s["kinetic_energy"], rel=1e-12)


def test_run_without_array_outputs_does_not_load_numpy(tmp_path):
    # start-up is part of every run's wall time: a generated scenario with outputs only at
    # the end goes from TOML to final.csv without numpy (~65 ms to import)
    sc = write(tmp_path, GAS.format(seed=1) + "[output]\nformats = []\n")
    code = "import sys; from partflow.cli import main; r = main(sys.argv[1:]); print('numpy' in sys.modules); sys.exit(r)"
    r = subprocess.run(
        [sys.executable, "-c", code, "run", str(sc), "--out", str(tmp_path / "o"), "-q"], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"
    assert (tmp_path / "o" / "final.csv").read_text().count("\n") == 301


BASE = """
[run]
t_end = 0.01
[contact]
restitution = 0.8
[[particles]]
positions = [[0.5, 0.5, 0.5], [0.6, 0.5, 0.5]]
radius = 0.01
density = 2500
"""


@pytest.mark.parametrize(
    "edit,expected",
    [
        (("restitution = 0.8", "restitution = 1.5"), "error: contact.restitution: 1.5 is not in [0, 1]"),
        (("restitution = 0.8", "restitutoin = 0.8"), "error: contact.restitutoin: unknown key (did you mean restitution?)"),
        (
            ("restitution = 0.8", "restitution = 0.8\nfriction_static = 0.1\nfriction_dynamic = 0.2"),
            "error: contact.friction_dynamic: 0.2 exceeds friction_static = 0.1",
        ),
        (("restitution = 0.8", "restitution = nan"), "error: contact.restitution: must be finite"),
        (("restitution = 0.8", ""), "error: contact.restitution: missing (required)"),
        (("t_end = 0.01", "t_end = -1"), "error: run.t_end: must be > 0"),
        (
            ("[run]", "[domain]\nlower = [0, 0, 0]\nupper = [1, -1, 1]\n[run]"),
            "error: domain.upper[1]: -1.0 is not above lower[1] = 0.0 (inverted domain)",
        ),
        (("[0.6, 0.5, 0.5]", "[0.995, 0.5, 0.5]"), "error: particles[0].positions[1]: outside the domain"),
        (("[0.6, 0.5, 0.5]", "[0.51, 0.5, 0.5]"), "error: particles[0].positions[1]: overlaps particle 0"),
        (("t_end = 0.01", "t_end = 0.01\n["), "error: scenario: not valid TOML (line 4)"),
        (("density = 2500", "density = 2500\nmass = 1"), "error: particles[0]: give exactly one of density and mass"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, cli, edit, expected):
    s = write(tmp_path, BASE.replace(*edit, 1))
    assert one_line(cli("run", s, "--out", tmp_path / "o"), 2).startswith(expected)


def test_generated_group_that_cannot_be_packed(tmp_path, cli):
    text = BASE.replace("positions = [[0.5, 0.5, 0.5], [0.6, 0.5, 0.5]]", "count = 200000")
    r = cli("run", write(tmp_path, text), "--out", tmp_path / "o")
    assert r.returncode == 2
    assert r.stderr == "error: particles[0].count: cannot place 200000 spheres of radius 0.01 in the region\n"


def test_overlap_in_second_group_names_global_id(tmp_path, cli):
    text = (
        BASE
        + "\n[[particles]]\npositions = [[0.2, 0.2, 0.2], [0.3, 0.3, 0.3], [0.4, 0.4, 0.4], [0.605, 0.5, 0.5]]\nradius = 0.01\ndensity = 1\n"
    )
    r = cli("run", write(tmp_path, text), "--out", tmp_path / "o")
    assert r.returncode == 2 and r.stderr == "error: particles[1].positions[3]: overlaps particle 1\n", r.stderr


def test_missing_file_and_bad_set(tmp_path, cli):
    r = cli("run", tmp_path / "nope.toml")
    assert r.returncode == 2 and r.stderr.startswith("error: scenario: file not found")
    r = cli("run", write(tmp_path, BASE), "--set", "contact.friction_dynamic=0.5", "--out", tmp_path / "o")
    assert r.returncode == 2 and r.stderr.startswith("error: contact.friction_dynamic: 0.5 exceeds friction_static = 0.0")


def test_nonfinite_run_stops_with_time_and_step(tmp_path, cli):
    # a fixed explicit step far too large for a stiff near-field blows up
    text = """
[run]
t_end = 1.0
record_every = 0.01
[integrator]
scheme = "explicit"
adaptive = false
dt = 0.01
[domain]
periodic = [true, true, true]
[contact]
restitution = 1.0
[nearfield]
alpha1 = 1.0
beta1 = 1.0
alpha2 = 1e-4
beta2 = 6.0
cutoff = 0.2
[[particles]]
positions = [[0.5, 0.5, 0.5], [0.55, 0.5, 0.5]]
radius = 0.01
mass = 1e-6
"""
    r = cli("run", write(tmp_path, text), "--out", tmp_path / "o", "-q")
    assert r.returncode == 1, r.stderr
    assert r.stderr.startswith("error: run: ") and " at t = " in r.stderr and "(step " in r.stderr
    assert (tmp_path / "o" / "series.csv").read_text().count("\n") >= 2
