"""partflow identify: a known parameter recovered through a real multi-process Dask cluster,
monotone best cost, resume equal to a straight run, and a clear error without a scheduler."""

import csv
import json
import random
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import BOX_STL, run_cli, run_in_process, start_cli, write

from partflow.inverse import Problem, identify

BASE = """
[run]
t_end = 0.3
record_every = 0.01
seed = 4
[domain]
upper = [1, 1, 1]
periodic = [true, true, true]
[contact]
restitution = 0.9
[[particles]]
count = 150
radius = 0.04
density = 1000
velocity_spread = 1.0
"""

PROBLEM = """
scenario = "base.toml"
[target]
series = "target/series.csv"
quantity = "kinetic_energy"
[[parameters]]
key = "contact.restitution"
lower = 0.2
upper = 1.0
[ga]
population = 8
parents = 2
children = 2
generations = {generations}
tolerance = {tolerance}
seed = 0
"""


@pytest.fixture(scope="module")
def problem_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("ga")
    write(d, BASE, "base.toml")
    # (the target is its series.csv: no output formats)
    r = run_in_process(
        "run", d / "base.toml", "--set", "contact.restitution=0.7", "--set", "output.formats=[]", "--out", d / "target", "-q"
    )
    assert r.returncode == 0, r.stderr
    return d


def best_costs(out):
    with open(Path(out) / "generations.csv") as fh:
        return [float(r["best_cost"]) for r in csv.DictReader(fh)]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_nothing_takes():
    """A free port below the kernel's ephemeral range: no socket bound to port 0 (a Dask
    scheduler or worker of another test) can be given it while it stays unused."""
    low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    for port in random.Random().sample(range(10000, max(low, 10001)), min(50, max(low - 10000, 1))):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    return free_port()


@pytest.fixture(scope="module", autouse=True)
def unreachable(problem_dir, tmp_path_factory):
    """`identify --scheduler` of a port where nothing listens, started with the module's first
    test: it waits out its 10 s for a scheduler while the other tests run, and
    test_unreachable_scheduler_is_one_line_exit_2 reads what it said."""
    write(problem_dir, PROBLEM.format(generations=2, tolerance=0.0), "problem2.toml")
    port = port_nothing_takes()
    p = start_cli(
        "identify",
        problem_dir / "problem2.toml",
        "--scheduler",
        f"tcp://127.0.0.1:{port}",
        "--out",
        tmp_path_factory.mktemp("unreachable") / "x",
    )
    yield port, p
    if p.poll() is None:
        p.kill()
    p.communicate()


@pytest.fixture
def dask_cluster(tmp_path):
    """A scheduler and two single-threaded worker processes, started as a user would."""
    port = free_port()
    addr = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    for _ in range(2):
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads", "1", "--no-dashboard"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
    from distributed import Client

    deadline = time.time() + 60
    while True:
        try:
            with Client(addr, timeout="2s") as c:
                if len(c.scheduler_info()["workers"]) >= 2:
                    break
        except OSError:
            pass
        if time.time() > deadline:
            raise RuntimeError("dask cluster did not start")
        time.sleep(0.1)
    yield addr
    # the workers first, the scheduler once they are gone: a worker whose scheduler went first
    # (after it had run tasks) took 8 s to stop, trying to reach it
    for p in procs[1:]:
        p.terminate()
    for p in procs[1:]:
        p.wait(timeout=30)
    procs[0].terminate()
    procs[0].wait(timeout=30)


def test_identify_recovers_restitution_on_external_cluster(problem_dir, dask_cluster, tmp_path):
    write(problem_dir, PROBLEM.format(generations=8, tolerance=1e-4), "problem.toml")
    out = tmp_path / "fit"
    r = run_cli("identify", problem_dir / "problem.toml", "--scheduler", dask_cluster, "--out", out, "-q", timeout=600)
    assert r.returncode == 0, r.stderr
    best = (out / "best.toml").read_text()
    import tomllib

    e = tomllib.loads(best)["contact"]["restitution"]
    assert abs(e - 0.7) < 0.02, e
    costs = best_costs(out)
    assert all(b <= a for a, b in zip(costs, costs[1:])), costs
    for name in ("population.csv", "convergence.png", "fit.png"):
        assert (out / name).stat().st_size > 0
    with open(out / "population.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0].keys() == {"generation", "contact.restitution", "cost"}
    # the best toml runs
    r = run_in_process("run", out / "best.toml", "--out", tmp_path / "rerun", "-q")
    assert r.returncode == 0, r.stderr


def test_resume_equals_straight_run_and_same_seed_same_result(problem_dir, tmp_path):
    write(problem_dir, PROBLEM.format(generations=4, tolerance=0.0), "problem4.toml")
    prob = Problem.from_toml(problem_dir / "problem4.toml")
    straight = identify(prob, tmp_path / "a", workers=2, log=None)

    class Stop(Exception):
        pass

    def stop_at_2(line):
        if line.startswith("generation 2"):
            raise Stop

    with pytest.raises(Stop):
        identify(prob, tmp_path / "b", workers=2, log=stop_at_2)
    assert json.loads((tmp_path / "b" / "ga_state.json").read_text())["generation"] == 1
    resumed = identify(prob, tmp_path / "b", workers=2, resume=True, log=None)
    assert resumed.best_values == straight.best_values and resumed.history == straight.history
    for name in ("generations.csv", "population.csv", "best.toml"):
        assert (tmp_path / "a" / name).read_text() == (tmp_path / "b" / name).read_text(), name


def test_unreachable_scheduler_is_one_line_exit_2(unreachable):
    port, p = unreachable
    _, err = p.communicate(timeout=120)
    r = subprocess.CompletedProcess(p.args, p.returncode, None, err)
    assert r.returncode == 2
    assert r.stderr == f"error: --scheduler tcp://127.0.0.1:{port}: cannot connect (no Dask scheduler answered within 10 s)\n"


def test_bad_problem_files(problem_dir, tmp_path):
    cases = [
        (
            PROBLEM.format(generations=2, tolerance=0).replace('key = "contact.restitution"', 'key = "contact.restitutoin"'),
            "error: parameters[0].key: contact.restitutoin: unknown key (did you mean restitution?)",
        ),
        (
            PROBLEM.format(generations=2, tolerance=0).replace('"kinetic_energy"', '"kinetic"'),
            "error: target.quantity: 'kinetic' is not a series column",
        ),
        (
            PROBLEM.format(generations=2, tolerance=0).replace("upper = 1.0", "upper = 0.1"),
            "error: parameters[0]: need finite lower < upper",
        ),
    ]
    for text, expected in cases:
        write(problem_dir, text, "bad.toml")
        r = run_cli("identify", problem_dir / "bad.toml", "--out", tmp_path / "x")
        assert r.returncode == 2 and r.stderr.startswith(expected), r.stderr
        assert r.stderr.count("\n") == 1


def test_failing_simulation_costs_inf_and_is_logged(problem_dir, tmp_path):
    # a fixed explicit step up to 0.3 lets particles jump across the box: those runs stop with
    # an error, cost inf, and the error is logged; the others still rank
    explicit = BASE.replace("[domain]", '[integrator]\nscheme = "explicit"\nadaptive = false\ndt = 1e-4\n[domain]')
    write(problem_dir, explicit.replace("record_every = 0.01", "record_every = 0.3"), "base_explicit.toml")
    text = PROBLEM.format(generations=2, tolerance=0.0).replace('"base.toml"', '"base_explicit.toml"')
    text += '[[parameters]]\nkey = "integrator.dt"\nlower = 1e-4\nupper = 0.3\n'
    # parameters must precede [ga] in TOML: move the table
    head, ga = text.split("[ga]")
    ga_lines, extra = ga.split("[[parameters]]")
    text = head + "[[parameters]]" + extra + "[ga]" + ga_lines
    write(problem_dir, text, "partly_bad.toml")
    res = identify(Problem.from_toml(problem_dir / "partly_bad.toml"), tmp_path / "o", workers=1, log=None)
    with open(tmp_path / "o" / "population.csv") as fh:
        rows = list(csv.DictReader(fh))
    bad = [r for r in rows if r["cost"] == "inf"]
    assert bad, "expected some failing runs"
    assert all(float(r["integrator.dt"]) > 1e-3 for r in bad)
    assert "SimulationError: run: " in (tmp_path / "o" / "errors.log").read_text()
    assert res.best_cost < 1


# nine spheres dropped onto the floor of a walled box, far apart (they never meet): the cost
# of e is smooth, and the walls' restitution is derived from [contact]
BOUNCE = """
[run]
t_end = 0.8
record_every = 0.02
[forces]
gravity = [0, 0, -9.81]
[domain]
upper = [0.6, 0.6, 0.5]
[contact]
restitution = 0.9
[[particles]]
positions = [[0.1, 0.1, 0.3], [0.3, 0.1, 0.35], [0.5, 0.1, 0.4], [0.1, 0.3, 0.25], [0.3, 0.3, 0.3],
             [0.5, 0.3, 0.35], [0.1, 0.5, 0.4], [0.3, 0.5, 0.45], [0.5, 0.5, 0.3]]
radius = 0.02
density = 2500
[output]
formats = []
"""

BOUNCE_PROBLEM = """
scenario = "base.toml"
[target]
series = "target/series.csv"
quantity = "kinetic_energy"
[[parameters]]
key = "contact.restitution"
lower = 0.2
upper = 1.0
"""


def test_design_string_means_what_set_means_and_best_toml_reproduces(tmp_path, cli):
    """A target made with `--set contact.restitution=0.62` (the walls follow [contact]) is
    recovered within 0.01 with the default GA settings; best.toml pins no derived value, and
    running it gives the series of `run base.toml --set` with the best value, bit for bit."""
    write(tmp_path, BOUNCE, "base.toml")
    r = run_in_process("run", tmp_path / "base.toml", "--set", "contact.restitution=0.62", "--out", tmp_path / "target", "-q")
    assert r.returncode == 0, r.stderr
    write(tmp_path, BOUNCE_PROBLEM, "problem.toml")
    # (one worker: its 700 runs of 9 spheres are ms each, and a second worker process only
    # adds Dask's overhead per task on two cores; the external-cluster test runs two)
    r = cli("identify", tmp_path / "problem.toml", "--out", tmp_path / "fit", "--workers", "1", "-q")
    assert r.returncode == 0, r.stderr
    import tomllib

    best = tomllib.loads((tmp_path / "fit" / "best.toml").read_text())
    e = best["contact"]["restitution"]
    assert abs(e - 0.62) < 0.01, e
    assert "walls" not in best["domain"], best["domain"]
    with open(tmp_path / "fit" / "population.csv") as fh:
        costs = {float(row["cost"]) for row in csv.DictReader(fh)}
    assert len(costs) > 10, "every candidate got the same cost: the design string does not reach the walls"
    r = run_in_process("run", tmp_path / "fit" / "best.toml", "--out", tmp_path / "rerun", "-q")
    assert r.returncode == 0, r.stderr
    r = run_in_process("run", tmp_path / "base.toml", "--set", f"contact.restitution={e!r}", "--out", tmp_path / "direct", "-q")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "rerun" / "series.csv").read_bytes() == (tmp_path / "direct" / "series.csv").read_bytes()


def test_replicates_average_over_seeds(tmp_path, problem_dir):
    """`[ga] replicates = k`: each string's cost is the mean over k runs with seeds seed,
    seed + 1, ...; population.csv gives the cost and its spread."""
    import math

    from partflow.inverse import evaluate

    text = PROBLEM.format(generations=1, tolerance=1e-9).replace("seed = 0\n", "seed = 0\nreplicates = 3\n")
    p = Problem.from_toml(write(problem_dir, text, "problem-rep.toml"))
    assert p.ga["replicates"] == 3
    res = identify(p, tmp_path / "rep", workers=2, log=None)
    with open(tmp_path / "rep" / "population.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert set(rows[0]) == {"generation", "contact.restitution", "cost", "cost_spread"} and len(rows) == 8
    row = rows[0]
    e = float(row["contact.restitution"])
    runs = [evaluate(p.scenario, p.keys, [e], p.target_time, p.target, p.weights, replicate=r)[0] for r in range(3)]
    mean = sum(runs) / 3
    sd = math.sqrt(sum((c - mean) ** 2 for c in runs) / 2)
    assert float(row["cost"]) == pytest.approx(mean, rel=1e-12) and float(row["cost_spread"]) == pytest.approx(sd, rel=1e-9)
    assert sd > 0, "the replicates ran the same seed"
    assert res.best_cost <= float(row["cost"])
    for bad in ("replicates = 0", "replicates = 1.5"):
        with pytest.raises(Exception, match="ga.replicates"):
            Problem.from_toml(write(problem_dir, text.replace("replicates = 3", bad), "problem-bad.toml"))


# ten spheres in the STL box of examples/stl_box, a short run: an identification of a few
# seconds whose base scenario reads a mesh
MESH_BASE = """
[run]
t_end = 0.05
record_every = 0.01
seed = 1
[domain]
upper = [0.2, 0.2, 0.2]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.6
[[walls]]
type = "mesh"
file = "box.stl"
[[particles]]
count = 10
radius = 0.01
density = 2500
region = { lower = [0.04, 0.04, 0.04], upper = [0.16, 0.16, 0.16] }
[output]
formats = []
"""

MESH_PROBLEM = BOUNCE_PROBLEM + "[ga]\npopulation = 4\nparents = 2\nchildren = 2\ngenerations = 1\n"


def test_resume_refuses_a_changed_scenario_or_mesh_and_changes_nothing(tmp_path, cli):
    """`identify --resume` hashes the problem's base scenario and every file it reads (its
    walls' STL meshes) into ga_state.json: editing either since the run started is refused in
    one line naming it (exit 2), and leaves the output directory as it was; a ga_state.json of
    an earlier partflow (one digest, no inputs) or a damaged one is refused in one line too."""
    stl = BOX_STL.read_bytes()
    (tmp_path / "box.stl").write_bytes(stl)
    write(tmp_path, MESH_BASE, "base.toml")
    r = run_in_process("run", tmp_path / "base.toml", "--set", "contact.restitution=0.4", "--out", tmp_path / "target", "-q")
    assert r.returncode == 0, r.stderr
    problem = write(tmp_path, MESH_PROBLEM, "problem.toml")
    fit = tmp_path / "fit"
    r = cli("identify", problem, "--out", fit, "--workers", "1", "-q")
    assert r.returncode == 0, r.stderr
    state = json.loads((fit / "ga_state.json").read_text())
    assert set(state["inputs"]) == {"problem", "scenario", "scenario walls[0].file", "target.series"}

    def files():
        return {p.name: p.read_bytes() for p in fit.iterdir() if p.name != ".partflow.lock"}

    before = files()

    def refused(*expected):
        r = cli("identify", problem, "--out", fit, "--resume", "-q")
        assert r.returncode == 2 and r.stderr.startswith("error: --resume: ") and r.stderr.count("\n") == 1, r.stderr
        assert all(e in r.stderr for e in expected) and "Traceback" not in r.stderr, r.stderr
        assert files() == before
        return r.stderr

    write(tmp_path, MESH_BASE.replace("restitution = 0.6", "restitution = 0.7"), "base.toml")
    refused("the scenario /", "base.toml changed since")
    write(tmp_path, MESH_BASE, "base.toml")
    (tmp_path / "box.stl").write_bytes(stl.replace(b"0.180000007", b"0.170000007", 1))
    err = refused("the scenario's walls[0].file /", "box.stl changed since")
    assert "base.toml" not in err
    (tmp_path / "box.stl").write_bytes(stl)
    # an earlier partflow's state: one digest over the problem text and the series
    old = dict(state, digest="0" * 64)
    del old["inputs"]
    (fit / "ga_state.json").write_text(json.dumps(old))
    before = files()
    refused("the problem, its scenario or a file they read changed since")
    for damaged in ("{", "[]", json.dumps(dict(state, generation="x"))):
        (fit / "ga_state.json").write_text(damaged)
        before = files()
        refused("ga_state.json is damaged")
    (fit / "ga_state.json").write_text(json.dumps(state))
    r = cli("identify", problem, "--out", fit, "--resume", "-q")  # all restored: it resumes (a finished run: no new generation)
    assert r.returncode == 0, r.stderr
