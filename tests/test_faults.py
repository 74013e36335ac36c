"""Hostile input and faults: each case that once hung, crashed, did work before refusing, or
returned wrong physics, named after what broke. Every command ends in a documented way:
exit 0, 1 (the run failed, one line) or 2 (bad input, one line), never a traceback."""

import json
import os
import signal
import time

import h5py
import numpy as np
import pytest
from conftest import documented, one_line, run_cli, run_in_process, start_cli, write

ONE = """
[run]
t_end = 0.2
[domain]
upper = [1, 1, 1]
[contact]
restitution = 0.5
[[particles]]
positions = [[0.5, 0.5, 0.5]]
velocities = [[{v}, 0, 0]]
radius = 0.01
mass = 1.0
"""


@pytest.mark.parametrize("v", ["1e200", "1e20"])
def test_speed_that_overflows_stops_instead_of_hanging(tmp_path, v):
    err = one_line(run_cli("run", write(tmp_path, ONE.format(v=v)), "--out", tmp_path / "o", "-q", timeout=30), 1)
    assert "below dt_min" in err and "particle 0" in err


def test_explicit_step_too_long_exits_1_naming_step_and_particle(tmp_path):
    s = write(
        tmp_path,
        ONE.format(v=1).replace("t_end = 0.2", "t_end = 0.2\nrecord_every = 0.1")
        + '[integrator]\nscheme = "explicit"\nadaptive = false\ndt = 0.05\n',
    )
    err = one_line(run_cli("run", s, "--out", tmp_path / "o", "-q"), 1)
    assert "fixed step" in err and "particle 0" in err and "(step 0)" in err


@pytest.mark.parametrize("count", ["1000000000", "1000000000000000000", str(2**63 - 1)])
def test_huge_count_refused_before_any_work(tmp_path, count):
    t0 = time.time()
    err = one_line(run_cli("run", "--set", f"particles[0].count={count}", "--out", tmp_path / "o", "-q"), 2)
    assert err.startswith("error: particles[0].count: ") and time.time() - t0 < 10


def test_huge_source_rate_refused(tmp_path):
    s = write(
        tmp_path,
        ONE.format(v=0) + "[[sources]]\nrate = 1e12\nregion = { lower = [0, 0, 0.5], upper = [1, 1, 1] }\nradius = 0.01\nmass = 1.0\n",
    )
    assert one_line(run_cli("run", s, "--out", tmp_path / "o", "-q"), 2).startswith("error: sources[0].rate: ")


def test_too_many_record_times_refused(tmp_path):
    err = one_line(run_cli("run", "--set", "run.t_end=1000", "--set", "run.record_every=1e-6", "--out", tmp_path / "o", "-q"), 2)
    assert err.startswith("error: run.record_every: ")


@pytest.mark.parametrize(
    "override,start",
    [
        ("run.seed=18446744073709551616", "error: run.seed: 18446744073709551616 is not in"),
        ("integrator.target_iterations=1e300", "error: integrator.target_iterations: 1e+300 is not in [1, 10000]"),
        ("particles[0].density=1e308", "error: particles[0].density: 1e+308 gives masses beyond"),
        ("particles[0].radius=1e308", "error: particles[0].region: 0.25 across along axis 0, thinner than a sphere of radius 1e+308"),
    ],
)
def test_numbers_beyond_range_are_one_short_line(tmp_path, override, start):
    err = one_line(run_cli("run", "--set", override, "--out", tmp_path / "o", "-q"), 2)
    assert err.startswith(start) and len(err) < 200, err


def test_scenario_not_utf8_nested_too_deep_or_not_a_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"[run]\nt_end = 1\n# \xff\xfe\n")
    assert "not UTF-8" in one_line(run_cli("run", bad, "--out", tmp_path / "o", "-q"), 2)
    deep = tmp_path / "deep.toml"
    deep.write_text("v = " + "[" * 1000 + "]" * 1000 + "\n")
    assert "nested too deep" in one_line(run_cli("run", deep, "--out", tmp_path / "o", "-q"), 2)
    assert "not a regular file" in one_line(run_cli("run", "/dev/zero", "--out", tmp_path / "o", "-q", timeout=10), 2)


def test_thin_source_region_is_refused(tmp_path):
    s = write(
        tmp_path,
        ONE.format(v=0) + "[[sources]]\nrate = 10\nregion = { lower = [0, 0, 0.5], upper = [1, 1, 0.505] }\nradius = 0.01\nmass = 1.0\n",
    )
    assert "thinner than a sphere" in one_line(run_cli("run", s, "--out", tmp_path / "o", "-q"), 2)


def test_checkpoint_header_of_wrong_shape_and_damaged_summary(tmp_path):
    s = write(tmp_path, ONE.format(v=1))
    assert run_in_process("run", s, "--out", tmp_path / "o", "-q", "--set", "run.t_end=0.1").returncode == 0
    ck = tmp_path / "o" / "checkpoint.bin"
    raw = ck.read_bytes()
    n = int.from_bytes(raw[4:8], "little")
    for header in (b"[1, 2, 3]", b'{"format": 1, "time": "soon"}', b'{"format": 1}'):
        ck.write_bytes(raw[:4] + len(header).to_bytes(4, "little") + header + raw[8 + n :])
        assert "corrupted" in one_line(run_cli("resume", tmp_path / "o", "--t-end", "0.2", "-q"), 2)
    (tmp_path / "o" / "summary.json").write_text('{"time": "x"}')
    assert "corrupted" in one_line(run_cli("info", tmp_path / "o"), 2)
    (tmp_path / "o" / "summary.json").write_text("[" * 100000)
    assert "corrupted" in one_line(run_cli("info", tmp_path / "o"), 2)


@pytest.mark.parametrize(
    "problem,start",
    [
        ('scenario = 5\n[target]\nseries = "t.csv"\nquantity = "kinetic_energy"', "error: scenario: expected a file name"),
        ('scenario = "s.toml"\n[target]\nseries = ["a"]\nquantity = "kinetic_energy"', "error: target.series: expected a file name"),
        ('scenario = "s.toml"\n[target]\nseries = "t.csv"\nquantities = "x"', "error: target.quantities: expected a table"),
        (
            'scenario = "s.toml"\n[target]\nseries = "t.csv"\nquantity = "kinetic_energy"\n[[parameters]]\nkey = "contact.restitution"\n'
            'lower = 0.2\nupper = 1.0\n[ga]\ntolerance = "abc"',
            "error: ga.tolerance: expected a finite number",
        ),
    ],
)
def test_identify_problem_of_wrong_types_is_one_line(tmp_path, problem, start):
    write(tmp_path, ONE.format(v=1), "s.toml")
    (tmp_path / "t.csv").write_text("time,kinetic_energy\n0,1\n0.1,0.5\n")
    r = run_cli("identify", write(tmp_path, problem, "p.toml"), "--out", tmp_path / "fit", "-q")
    assert one_line(r, 2).startswith(start), r.stderr


POUR = """
[run]
t_end = 0.6
record_every = 0.01
seed = 3
[output]
every = 0.02
checkpoint_every = 0.05
[domain]
upper = [0.12, 0.12, 0.3]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
friction_static = 0.4
friction_dynamic = 0.3
[[particles]]
count = 400
region = { lower = [0, 0, 0.1], upper = [0.12, 0.12, 0.3] }
radius = [0.005, 0.007]
density = 2500
"""


def _wait(cond, proc, limit=120):
    t0 = time.time()
    while time.time() - t0 < limit:
        if cond():
            return
        if proc.poll() is not None:
            raise AssertionError("the run ended first: " + proc.communicate()[1])
        time.sleep(0.02)
    raise AssertionError("too slow")


def test_kill_9_with_every_format_then_resume_equals_straight_run(tmp_path):
    """kill -9 leaves trajectory.h5 marked open for writing; resume repairs it and ends bit for
    bit where the straight run ends. A second command on the directory meanwhile is refused."""
    s = write(tmp_path, POUR)
    assert run_in_process("run", s, "--out", tmp_path / "straight", "-q").returncode == 0
    out = tmp_path / "out"
    p = start_cli("run", s, "--out", out, "-q")
    ck = out / "checkpoint.bin"
    _wait(lambda: ck.exists() and (out / "series.csv").read_text().count("\n") > 15, p)
    other = run_cli("run", s, "--out", out, "-q")
    assert "another partflow command is running" in one_line(other, 2)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    with pytest.raises(OSError):  # what users met: the file is still marked open for writing
        h5py.File(out / "trajectory.h5", "r+").close()
    r = run_in_process("resume", out, "-q")
    assert r.returncode == 0, r.stderr
    a, b = tmp_path / "straight", out
    for name in ("final.csv", "series.csv", "particles.pvd"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    with h5py.File(a / "trajectory.h5", "r") as fa, h5py.File(b / "trajectory.h5", "r") as fb:
        for k in ("particles/all/position/value", "particles/all/position/time", "observables/total_energy/value"):
            assert np.array_equal(fa[k][:], fb[k][:]), k


def test_refused_resume_changes_nothing(tmp_path):
    s = write(tmp_path, POUR.replace("t_end = 0.6", "t_end = 0.1"))
    out = tmp_path / "out"
    assert run_in_process("run", s, "--out", out, "-q").returncode == 0
    (out / "trajectory.h5").write_bytes(b"not hdf5 at all" * 100)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    err = one_line(run_cli("resume", out, "--t-end", "0.2", "-q"), 2)
    assert "trajectory.h5 is damaged" in err
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert before == after


def test_rerun_with_fewer_formats_leaves_no_stale_outputs(tmp_path):
    s = write(tmp_path, POUR.replace("t_end = 0.6", "t_end = 0.04"))
    assert run_in_process("run", s, "--out", tmp_path / "o", "-q").returncode == 0
    assert (tmp_path / "o" / "trajectory.h5").exists() and (tmp_path / "o" / "vtk").exists()
    assert run_in_process("run", s, "--out", tmp_path / "o", "-q", "--set", "output.formats=[]").returncode == 0
    left = {p.name for p in (tmp_path / "o").iterdir()}
    assert not left & {"trajectory.h5", "particles.pvd", "vtk", "box.vtr", "energy.png", "snapshot.png"}, left


def test_sigint_during_start_up_or_plots_gives_no_traceback(tmp_path):
    """SIGINT at any moment after partflow's code runs (the interpreter's own start, ~40 ms
    here, is Python's): exit 130, no traceback; in the loop also a checkpoint and final.csv.
    The start-up case sends it as soon as the output directory is locked, while the run is
    still being set up (writers, imports), before the loop."""
    s = write(tmp_path, POUR)
    out0 = tmp_path / "o0"
    p = start_cli("run", s, "--out", out0, "-q")
    _wait(lambda: (out0 / ".partflow.lock").exists(), p)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode in (130, 0) and "Traceback" not in err, (p.returncode, err)
    out = tmp_path / "loop"
    p = start_cli("run", s, "--out", out, "-q")
    _wait(lambda: (out / "series.csv").exists() and (out / "series.csv").read_text().count("\n") > 5, p)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "Traceback" not in err, err
    assert (out / "final.csv").exists() and (out / "checkpoint.bin").exists()
    info = json.loads((out / "summary.json").read_text())
    assert info["status"] == "interrupted"


def test_an_interrupted_run_leaves_no_plot_warm_up_running(tmp_path):
    """The plot warm-up thread (matplotlib's import and font set-up, ~1 s, while the core
    simulates) is joined however the run ends: a daemon one still laying out glyphs when an
    interrupted run's interpreter finalized crashed it (SIGSEGV in ft2font, ~1 in 100 early
    SIGINTs). Interrupted at the first record, long before the warm-up can be done."""
    import threading

    from partflow.runner import Runner
    from partflow.scenario import Scenario
    from partflow.simulation import Interrupted, Simulation

    sim = Simulation(Scenario.from_toml(write(tmp_path, POUR)))
    runner = Runner(sim, tmp_path / "out")
    runner.on_record = lambda r: setattr(runner, "stop_signal", signal.SIGINT)
    with pytest.raises(Interrupted):
        runner.run()
    alive = [t.name for t in threading.enumerate() if t.name == "partflow-plot-warm-up"]
    assert not alive, alive
    assert (tmp_path / "out" / "checkpoint.bin").exists()


def test_fuzzed_overrides_end_in_a_documented_way(tmp_path):
    """Property: any --set of any key to any value ends with exit 0, 1 or 2, one stderr line on
    1 and 2, no traceback, within the timeout (hypothesis, a short budget)."""
    hyp = pytest.importorskip("hypothesis")
    st = hyp.strategies
    keys = [
        "run.t_end", "run.record_every", "run.seed", "integrator.dt", "integrator.dt_min", "integrator.dt_max", "integrator.phi",
        "integrator.tol", "integrator.target_iterations", "integrator.gamma", "integrator.scheme", "integrator.adaptive",
        "domain.upper", "domain.periodic", "forces.gravity", "contact.restitution", "contact.friction_static",
        "contact.restitution_velocity", "particles[0].count", "particles[0].radius", "particles[0].velocity", "output.every",
        "nearfield.cutoff", "particles[0].material", "domain.walls.restitution",
    ]  # fmt: skip
    values = st.one_of(
        st.integers(min_value=-(2**70), max_value=2**70).map(str),
        st.floats(allow_nan=True, allow_infinity=True).map(lambda x: repr(x).replace("inf", "inf").replace("nan", "nan")),
        st.sampled_from(["true", '"explicit"', '"x"', "[1, 2, 3]", "[0.1, 0.1, 0.1]", "[true, true, true]", "{}", "[]", "1e308", "-0.0"]),
    )
    base = write(tmp_path, POUR.replace("t_end = 0.6", "t_end = 0.01").replace("count = 400", "count = 50"))

    @hyp.settings(max_examples=25, deadline=None, derandomize=True)
    @hyp.given(st.lists(st.tuples(st.sampled_from(keys), values), min_size=1, max_size=3))
    def check(sets):
        args = [a for k, v in sets for a in ("--set", f"{k}={v}")]
        documented(run_cli("run", base, "--out", tmp_path / "fz", "-q", *args, timeout=60), sets)

    check()


def test_environment_gives_no_warning_lines(tmp_path):
    """(The runs above read stderr as one line: numpy warnings must not add lines.)"""
    r = run_cli("run", write(tmp_path, ONE.format(v="1e200")), "--out", tmp_path / "o", "-q", timeout=30, env=dict(os.environ))
    assert r.stderr.count("\n") == 1, r.stderr


def test_t_end_1e308_is_refused_before_the_first_step(tmp_path):
    r = run_cli(
        "run", write(tmp_path, ONE.format(v=1).replace("t_end = 0.2", "t_end = 1e308\nrecord_every = 1e307")), "--out", tmp_path / "o", "-q"
    )
    assert one_line(r, 2).startswith("error: run.t_end: 1e+308 needs at least")


def test_resume_to_t_end_1e308_and_absurd_thread_counts_are_one_line(tmp_path):
    s = write(tmp_path, ONE.format(v=1))
    assert run_in_process("run", s, "--out", tmp_path / "o", "-q").returncode == 0
    assert "run.record_every" in one_line(run_cli("resume", tmp_path / "o", "--t-end", "1e308", "-q"), 2)
    assert one_line(run_cli("run", s, "--threads", "1000000000", "--out", tmp_path / "p", "-q"), 2).startswith(
        "error: --threads: must be in"
    )
