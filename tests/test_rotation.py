"""Rotation from the scenario file to every output: the keys, final.csv's wx wy wz, the H5MD
and VTK arrays, the exports' omega columns, a resume that continues bit for bit, and the
ledger's two new columns. The mechanics is checked in crates/partflow-core/tests/rotation.rs."""

import csv
import json

import h5py
import numpy as np
import pytest
from conftest import run_cli, run_in_process, write

import partflow

SCENE = """[run]
t_end = {t_end}
record_every = 0.02
seed = 3
[integrator]
rotation = true
[domain]
upper = [0.1, 0.1, 0.1]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
friction_static = 0.5
friction_dynamic = 0.4
rolling_friction = 0.05
twisting_friction = 0.02
[output]
formats = ["h5md", "vtk"]
checkpoint_every = 0.05
[[materials]]
name = "glass"
inertia_factor = 0.4
[[materials]]
name = "shell"
inertia_factor = 0.6666667
[[particles]]
count = 60
radius = [0.004, 0.005]
density = 2500
material = "glass"
angular_velocity = [0, 20, 0]
velocity_spread = 0.05
[[particles]]
positions = [[0.05, 0.05, 0.08]]
angular_velocities = [[0, 0, -15]]
radius = 0.005
density = 2500
material = "shell"
"""


def rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_a_rotating_run_writes_its_spins_everywhere_and_resumes_bit_for_bit(tmp_path):
    sc = write(tmp_path, SCENE.format(t_end=0.1))
    p = run_in_process("run", sc, "--out", tmp_path / "a", "-q")
    assert p.returncode == 0, p.stderr
    a = tmp_path / "a"
    final = rows(a / "final.csv")
    assert list(final[0])[-5:] == ["wx", "wy", "wz", "inertia_factor", "material"]
    k = np.array([float(r["inertia_factor"]) for r in final])
    assert sorted(set(np.round(k, 6))) == [0.4, 0.666667]
    w = np.array([[float(r[c]) for c in ("wx", "wy", "wz")] for r in final])
    assert np.abs(w).max() > 1.0, "the spheres spin"
    series = rows(a / "series.csv")
    assert list(series[0])[-2:] == ["rotational_energy", "dissipated_rolling"]
    last = series[-1]
    assert float(last["dissipated_rolling"]) > 0 and float(last["rotational_energy"]) > 0
    s = json.loads((a / "summary.json").read_text())
    assert s["energy"]["dissipated_rolling"] == float(last["dissipated_rolling"])
    assert abs(s["energy"]["imbalance"]) < 1e-9 * s["energy"]["initial"]
    with h5py.File(a / "trajectory.h5") as f:
        av = f["particles/all/angular_velocity/value"]
        assert av.shape[1:] == (61, 3) and np.allclose(av[-1], w[np.argsort([int(r["id"]) for r in final])])
        assert "rotational_energy" in f["observables"]
    vtu = sorted((a / "vtk").glob("particles_*.vtu"))[-1].read_bytes()
    assert b'Name="angular_velocity"' in vtu and b'NumberOfComponents="3"' in vtu
    # the exports
    assert run_in_process("export", a, "--format", "xyz").returncode == 0
    head = (a / "trajectory.xyz").read_text().splitlines()[1]
    assert ":omega:R:3" in head
    assert run_in_process("export", a, "--format", "lammps-dump").returncode == 0
    assert "ITEM: ATOMS id type x y z vx vy vz radius mass omegax omegay omegaz" in (a / "trajectory.lammpsdump").read_text()
    # resumed from its checkpoint to 0.16 s: the straight run's bytes
    p = run_in_process("resume", a, "--t-end", 0.16, "-q")
    assert p.returncode == 0, p.stderr
    sc2 = write(tmp_path, SCENE.format(t_end=0.16), "b.toml")
    assert run_in_process("run", sc2, "--out", tmp_path / "b", "-q").returncode == 0
    assert (a / "final.csv").read_bytes() == (tmp_path / "b" / "final.csv").read_bytes()


def test_the_api_shows_rotation_and_checks_its_keys(tmp_path):
    d = partflow.Scenario.from_toml(write(tmp_path, SCENE.format(t_end=0.01))).data
    sim = partflow.Simulation(d)
    assert sim.rotation and sim.angular_velocity.shape == (61, 3)
    assert sim.angular_velocity[-1].tolist() == [0.0, 0.0, -15.0]
    assert sim.series_columns()[-2:] == ("rotational_energy", "dissipated_rolling")
    # set between steps: the change of rotational energy is booked as brought in
    before = sim.record()
    sim.angular_velocity = np.zeros((61, 3))
    after = sim.record()
    assert after["rotational_energy"] == 0.0 and before["rotational_energy"] > 0
    assert abs(after["added_energy"] - before["added_energy"] + before["rotational_energy"]) < 1e-15
    plain = partflow.Simulation(partflow.DEFAULT_SCENARIO)
    with pytest.raises(partflow.ScenarioError, match="do not rotate"):
        plain.angular_velocity = np.zeros((plain.n, 3))
    assert not plain.rotation and "wx" not in partflow.records.FINAL_COLUMNS and "angular_velocity" not in plain.output_fields()
    for key, value, msg in [
        ("contact.rolling_friction", "-1", "contact.rolling_friction"),
        ("particles[0].inertia_factor", "1.5", "is not in (0, 1]"),
        ("particles[0].inertia_factor", "1e-320", "too small for a float"),
        ("particles[1].angular_velocities", "[[1e200, 0, 0]]", "rotational energy beyond the largest float"),
        ("particles[0].angular_velocity", "[0, 1e200, 0]", "rotational energy beyond the largest float"),
        ("integrator.rotation", "3", "integrator.rotation"),
    ]:
        p = run_cli("run", write(tmp_path, SCENE.format(t_end=0.01)), "--set", f"{key}={value}", "--out", tmp_path / "x")
        assert p.returncode != 0 and msg in p.stderr and "Traceback" not in p.stderr, p.stderr


@pytest.mark.parametrize("rotation", [False, True])
def test_a_checkpoint_of_the_other_setting_is_refused_in_one_line(tmp_path, rotation):
    text = SCENE.format(t_end=0.05)
    if not rotation:
        text = text.replace("rotation = true", "rotation = false")
    sc = write(tmp_path, text)
    assert run_in_process("run", sc, "--out", tmp_path / "a", "-q").returncode == 0
    flipped = (tmp_path / "a" / "scenario.toml").read_text()
    flipped = flipped.replace(f"rotation = {str(rotation).lower()}", f"rotation = {str(not rotation).lower()}")
    (tmp_path / "a" / "scenario.toml").write_text(flipped)
    p = run_cli("resume", tmp_path / "a", "--t-end", 0.1, "-q")
    assert p.returncode != 0 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_spins_given_to_a_run_without_rotation_are_noted(tmp_path):
    sc = write(tmp_path, SCENE.format(t_end=0.01).replace("rotation = true", "rotation = false"))
    p = run_cli("run", sc, "--out", tmp_path / "o")
    assert p.returncode == 0, p.stderr
    notes = [line for line in p.stderr.splitlines() if line.startswith("note: ")]
    assert any("particles[0].angular_velocity has no effect" in n for n in notes), p.stderr
    assert any("particles[1].angular_velocities has no effect" in n for n in notes), p.stderr
    assert "wx" not in (tmp_path / "o" / "final.csv").read_text().splitlines()[0]
    quiet = run_cli("run", sc, "--out", tmp_path / "q", "-q")
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr


def test_a_resume_notes_no_spin_the_scenario_never_gave(tmp_path):
    """The resolved scenario.toml a run writes holds every default, angular_velocity =
    [0, 0, 0] among them: resuming it must not note that spin as given (it did)."""
    args = ["--set", "particles[0].count=50", "--set", "run.t_end=0.02", "--set", "output.formats=[]"]
    p = run_in_process("run", "--out", tmp_path / "o", "-q", *args)
    assert p.returncode == 0, p.stderr
    r = run_cli("resume", tmp_path / "o", "--t-end", 0.03)
    assert r.returncode == 0 and "note:" not in r.stderr, r.stderr
