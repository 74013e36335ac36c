"""The Python API over the same scenario: shapes, stepping, observables."""

import numpy as np
import pytest

from partflow import Scenario, ScenarioError, Simulation

BALL = {
    "run": {"t_end": 0.5, "record_every": 0.1},
    "forces": {"gravity": [0.0, 0.0, -9.81]},
    "contact": {"restitution": 0.9, "restitution_velocity": 10.0, "restitution_min": 0.2},
    "particles": [{"positions": [[0.5, 0.5, 0.3]], "radius": 0.01, "density": 2500.0}],
}


def test_dict_scenario_fills_defaults_and_walls_follow_contact():
    sc = Scenario.from_dict(BALL)
    assert sc["integrator"]["scheme"] == "trapezoidal" and sc["integrator"]["dt_max"] == 1e-3
    assert sc["domain"]["walls"] == {
        "restitution": 0.9,
        "friction_static": 0.0,
        "friction_dynamic": 0.0,
        "rolling_friction": 0.0,
        "twisting_friction": 0.0,
    }
    assert sc["run"]["seed"] == 0
    with pytest.raises(ScenarioError, match=r"^run\.t_end: missing \(required\)$"):
        Scenario.from_dict({k: v for k, v in BALL.items() if k != "run"} | {"run": {}})


def test_ball_on_floor_uses_the_velocity_dependent_law():
    sim = Simulation(BALL)
    assert sim.position.shape == (1, 3) and sim.velocity.shape == (1, 3)
    assert sim.radius.shape == (1,) and sim.mass[0] == pytest.approx(2500 * 4 / 3 * np.pi * 1e-6)
    h = 0.3 - 0.01
    v_impact = np.sqrt(2 * 9.81 * h)
    vz_before = 0.0
    while sim.time < 0.5:
        sim.step(0.5)
        vz = sim.velocity[0, 2]
        if vz > 0 > vz_before:
            break
        vz_before = vz
    e = max(0.9 * (1 - v_impact / 10.0), 0.2)
    assert -vz_before == pytest.approx(v_impact, rel=5e-3)
    assert vz == pytest.approx(e * v_impact, rel=1e-2)


def test_run_returns_series_arrays():
    series = Simulation(BALL).run()
    assert series["time"] == pytest.approx([0, 0.1, 0.2, 0.3, 0.4, 0.5])
    total = series["total_energy"]
    assert np.all(np.abs(total - total[0]) < 1e-6 * abs(total[0]))


GENERATED = {
    "run": {"t_end": 0.01, "record_every": 0.01, "seed": 7},
    "domain": {"upper": [1.0, 1.0, 1.0], "periodic": [True, True, False]},
    "forces": {"gravity": [0.0, 0.0, -9.81]},
    "contact": {"restitution": 0.5},
    "particles": [
        {
            "count": 300,
            "radius": [0.02, 0.03],
            "density": 1500.0,
            "velocity_spread": 0.1,
            "region": {"lower": [0.0, 0.0, 0.5], "upper": [1.0, 1.0, 1.0]},
        },
        {"count": 200, "radius": 0.025, "mass": 0.001, "arrangement": "lattice"},
    ],
}


def test_generated_groups_are_placed_by_the_core_as_assemble_places_them():
    # Simulation places generated-only scenarios in the core without arrays through Python;
    # partflow.assemble.particles is the same placement through numpy: the same numbers
    from partflow.assemble import particles

    sc = Scenario.from_dict(GENERATED)
    sim = Simulation(sc)
    pos, vel, rad, mass = particles(sc)
    assert sim.n == 500
    assert np.array_equal(sim.position, pos) and np.array_equal(sim.velocity, vel)
    assert np.array_equal(sim.radius, rad) and np.array_equal(sim.mass, mass)
    assert mass[0] == pytest.approx(1500.0 * 4 / 3 * np.pi * rad[0] ** 3, rel=1e-15) and np.all(mass[300:] == 0.001)


def test_core_stub_names_what_the_binding_has():
    """Every class, function and method the typed stub ``_core.pyi`` declares exists in the
    compiled module, and the module has nothing public that the stub leaves out."""
    import ast
    from pathlib import Path

    import partflow
    from partflow import _core

    tree = ast.parse((Path(partflow.__file__).parent / "_core.pyi").read_text())
    declared = {n.name: n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    dicts = {k for k, n in declared.items() if isinstance(n, ast.ClassDef) and any(getattr(b, "id", "") == "TypedDict" for b in n.bases)}
    for name in set(declared) - dicts:
        assert hasattr(_core, name), name
    for name in ("Simulation",):
        methods = {m.name for m in declared[name].body if isinstance(m, ast.FunctionDef) and not m.name.startswith("_")}
        have = {m for m in dir(_core.Simulation) if not m.startswith("_")}
        assert methods == have, methods ^ have
    public = {m for m in dir(_core) if not m.startswith("_")}
    constants = {n.target.id for n in tree.body if isinstance(n, ast.AnnAssign)}
    assert constants <= public, constants - public
    assert public <= set(declared) | constants, public - set(declared) - constants


def test_columns_reference_is_generated_from_the_core_declarations():
    """docs/columns.md is what `python -m partflow.records` prints from the core's declared
    columns, ledger entries and fields; series.csv's contract columns keep their order."""
    from pathlib import Path

    from partflow import records

    doc = (Path(__file__).parent.parent / "docs" / "columns.md").read_text()
    assert doc == records.reference() + "\n", "docs/columns.md is stale: python -m partflow.records > docs/columns.md"
    contract = "time dt iterations kinetic_energy bulk_kinetic_energy relative_kinetic_energy granular_temperature potential_energy"
    contract += " dissipated_energy momentum_x momentum_y momentum_z contacts dissipated_impact dissipated_friction correction_energy"
    contract += " nearfield_energy total_energy added_energy wall_work discharged discharged_mass discharged_energy"
    assert records.SERIES_COLUMNS[:23] == tuple(contract.split())
    assert records.FINAL_COLUMNS == ("id", "x", "y", "z", "vx", "vy", "vz", "radius", "mass")
    # every exported field is a property of Simulation, with its unit in the docstring
    for f in records.FIELDS:
        if f["exported"]:
            assert f["unit"] in (getattr(Simulation, f["name"]).__doc__ or "") or f["unit"] == "1", f["name"]


def test_scenario_reference_is_generated_from_the_schema():
    """docs/scenario.md is what `python -m partflow.schema` prints (regenerate it after a
    schema change), and every key the scenario accepts is in it."""
    from pathlib import Path

    from partflow import schema
    from partflow.scenario import GENERATED_KEYS, SCHEMA, SOURCE_KEYS

    doc = (Path(__file__).parent.parent / "docs" / "scenario.md").read_text()
    assert doc == schema.reference() + "\n", "docs/scenario.md is stale: python -m partflow.schema > docs/scenario.md"
    for section, keys in SCHEMA.items():
        for k in keys:
            assert f"`{k}`" in doc, f"{section}.{k}"
    for k in GENERATED_KEYS | SOURCE_KEYS:
        assert f"`{k}`" in doc, k


SMALL = ["run.t_end=0.004", "run.record_every=0.001", "particles[0].count=200", "output.formats=[]"]


def test_state_can_be_set_between_steps_and_is_checked_like_input():
    sim = Simulation(Scenario.default(SMALL))
    sim.advance_to(0.001)
    e0 = sim.record()
    # lower every sphere by 1 cm and stop it: the ledger books both as energy brought in
    pos, vel, m = sim.position, sim.velocity, sim.mass
    sim.position = pos - [0.0, 0.0, 0.01]
    sim.velocity = np.zeros_like(vel)
    assert np.array_equal(sim.position, pos - [0.0, 0.0, 0.01]) and not sim.velocity.any()
    r = sim.record()
    g = 9.81
    assert r["added_energy"] - e0["added_energy"] == pytest.approx(-m.sum() * g * 0.01 - 0.5 * (m * (vel**2).sum(axis=1)).sum(), rel=1e-9)
    # the balance stays closed: total − added unchanged by the hand-made change
    assert r["total_energy"] - r["added_energy"] == pytest.approx(e0["total_energy"] - e0["added_energy"], rel=1e-9, abs=1e-12)
    sim.advance_to(0.002)  # and the run goes on from there
    bad = sim.position
    bad[3] = bad[4]
    with pytest.raises(ScenarioError, match=r"position\[4\]: overlaps particle 3"):
        sim.position = bad
    with pytest.raises(ScenarioError, match=r"position\[0\]: outside the domain"):
        sim.position = sim.position - [1.0, 0.0, 0.0]
    with pytest.raises(ScenarioError, match=r"velocity\[7\]: must be finite"):
        v = sim.velocity
        v[7, 1] = np.nan
        sim.velocity = v
    with pytest.raises(ScenarioError, match=r"expected shape \(200, 3\)"):
        sim.velocity = np.zeros((3, 3))
    # a refused change changed nothing
    assert np.isfinite(sim.velocity).all()


def test_run_goes_on_from_where_stepping_left_it_and_time_never_goes_back():
    sim = Simulation(Scenario.default(SMALL))
    sim.advance_to(0.002)
    with pytest.raises(ValueError, match="before the simulation's time"):
        sim.advance_to(0.001)
    series = sim.run()
    assert list(series["time"]) == pytest.approx([0.002, 0.003, 0.004])


def test_scenario_repr_and_version(cli):
    import partflow

    assert repr(Scenario.default(SMALL)) == "<Scenario: 200 particles; box 0.25 × 0.25 × 0.4 m; t_end 0.004 s; trapezoidal adaptive>"
    r = cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"partflow {partflow.__version__}"
