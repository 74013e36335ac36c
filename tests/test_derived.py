"""Derived defaults follow the keys they come from: in `--set`, in a written scenario.toml
edited or overridden, and with materials (issue: a value resolved from another key must not
be frozen where the user can no longer move it)."""

import csv

import pytest
from conftest import run_in_process, write

WALL = """
[run]
t_end = 0.5
[output]
formats = []
[domain]
upper = [1, 1, 1]
[contact]
restitution = 0.8
[[particles]]
positions = [[0.3, 0.5, 0.5]]
velocities = [[-1, 0, 0]]
radius = 0.05
mass = 1.0
"""


def vx(path):
    with open(path) as fh:
        return float(next(csv.DictReader(fh))["vx"])


def rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_written_scenario_keeps_derived_values_derived(tmp_path):
    r = run_in_process("run", write(tmp_path, WALL), "--out", tmp_path / "a", "-q")
    assert r.returncode == 0, r.stderr
    assert vx(tmp_path / "a" / "final.csv") == pytest.approx(0.8, rel=1e-9)
    text = (tmp_path / "a" / "scenario.toml").read_text()
    # the walls' law, record_every and the output times are comments saying where they come from
    assert "[domain.walls]" not in text and "# domain.walls.restitution = 0.8  (from [contact]" in text
    assert "# run.record_every = 0.005  (from run.t_end / 100)" in text
    assert "# output.checkpoint_every = 0.05  (from run.t_end / 10)" in text
    # running it again is the same run, bit for bit
    r = run_in_process("run", tmp_path / "a" / "scenario.toml", "--out", tmp_path / "b", "-q")
    assert r.returncode == 0, r.stderr
    for name in ("final.csv", "series.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    # an override of [contact] on it reaches the walls, as on the original file
    for src in (tmp_path / "s.toml", tmp_path / "a" / "scenario.toml"):
        r = run_in_process("run", src, "--set", "contact.restitution=0.3", "--out", tmp_path / "c", "-q")
        assert r.returncode == 0, r.stderr
        assert vx(tmp_path / "c" / "final.csv") == pytest.approx(0.3, rel=1e-9), src
    # so does an edit of the file
    edited = tmp_path / "edited.toml"
    edited.write_text(text.replace("restitution = 0.8", "restitution = 0.4"))
    r = run_in_process("run", edited, "--out", tmp_path / "d", "-q")
    assert r.returncode == 0, r.stderr
    assert vx(tmp_path / "d" / "final.csv") == pytest.approx(0.4, rel=1e-9)
    # record_every and the checkpoint times follow a new t_end
    r = run_in_process("run", tmp_path / "a" / "scenario.toml", "--set", "run.t_end=0.2", "--out", tmp_path / "e", "-q")
    assert r.returncode == 0, r.stderr
    assert len(rows(tmp_path / "e" / "series.csv")) == 101
    # given walls stay pinned
    r = run_in_process(
        "run",
        write(tmp_path, WALL.replace("[contact]", "[domain.walls]\nrestitution = 0.6\n[contact]"), "w.toml"),
        "--out",
        tmp_path / "f",
        "-q",
    )
    assert r.returncode == 0, r.stderr
    r = run_in_process("run", tmp_path / "f" / "scenario.toml", "--set", "contact.restitution=0.3", "--out", tmp_path / "g", "-q")
    assert vx(tmp_path / "g" / "final.csv") == pytest.approx(0.6, rel=1e-9)


MATS = WALL.replace(
    "[[particles]]",
    """[[materials]]
name = "rubber"
restitution = 0.5
[[materials]]
name = "glass"
[[particles]]
material = "glass\"""",
)


def test_materials_follow_contact_through_set_and_the_written_scenario(tmp_path):
    """A material without its own restitution takes [contact]'s; `--set contact.restitution`
    moves it (and its wall law), on the file and on the written scenario alike."""
    r = run_in_process("run", write(tmp_path, MATS), "--out", tmp_path / "a", "-q")
    assert r.returncode == 0, r.stderr
    assert vx(tmp_path / "a" / "final.csv") == pytest.approx(0.8, rel=1e-9)
    text = (tmp_path / "a" / "scenario.toml").read_text()
    assert "# materials[1].restitution = 0.8  (from [contact])" in text
    for src in (tmp_path / "s.toml", tmp_path / "a" / "scenario.toml"):
        r = run_in_process("run", src, "--set", "contact.restitution=0.35", "--out", tmp_path / "b", "-q")
        assert r.returncode == 0, r.stderr
        assert vx(tmp_path / "b" / "final.csv") == pytest.approx(0.35, rel=1e-9), src
