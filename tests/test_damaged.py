"""Damaged, foreign or odd files in a run or identify directory, and signals at odd times
(issue 29, items 8, 10, 11, 13, 15), through the CLI: each verb that reads a file ends at once
in exit 0 or in one `error:` line (2: refused, changing nothing; 130/143: a signal), never a
hang (a FIFO read, HDF5's SWMR retries) or a traceback."""

import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import one_line, run_cli, run_in_process, start_cli, write

RUN = """
[run]
t_end = 0.1
record_every = 0.02
[domain]
upper = [0.1, 0.1, 0.2]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
[[walls]]
type = "plane"
point = [0.05, 0.05, 0.01]
normal = [0, 0, 1]
[[particles]]
count = 10
radius = 0.005
density = 2500
[output]
formats = ["h5md", "vtk", "plots"]
"""

VERBS = {
    "info": ["info"],
    "plot": ["plot"],
    "movie": ["plot", "--movie"],
    "xyz": ["export", "--format", "xyz"],
    "data": ["export", "--format", "lammps-data"],
    "resume": ["resume", "--t-end", "0.14", "-q"],
}


def snapshot(d: Path) -> dict:
    out = {}
    for p in sorted(d.rglob("*")):
        if p.name == ".partflow.lock":
            continue
        st = os.lstat(p)
        out[str(p.relative_to(d))] = hashlib.md5(p.read_bytes()).hexdigest() if stat.S_ISREG(st.st_mode) else st.st_mode
    return out


def refused(d: Path, args, codes=(2,)):
    """Runs ``partflow ARGS DIR``: exit in ``codes`` with one `error:` line, at once; with
    exit 2 nothing in ``d`` changed. Returns the error line."""
    before = snapshot(d)
    t0 = time.perf_counter()
    r = run_cli(*args[:1], d, *args[1:], timeout=30)
    assert r.returncode in codes and "Traceback" not in r.stderr, (args, r.returncode, r.stderr)
    if r.returncode:
        one_line(r, r.returncode, args)
    assert time.perf_counter() - t0 < 20, args
    if r.returncode == 2:
        assert snapshot(d) == before, args
    return r.stderr


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    d = tmp_path_factory.mktemp("damaged")
    r = run_in_process("run", write(d, RUN), "--out", d / "run", "-q")
    assert r.returncode == 0, r.stderr
    r = run_in_process("run", write(d, RUN), "--set", 'output.formats=["plots"]', "--out", d / "csv", "-q")
    assert r.returncode == 0, r.stderr
    return d


def copy(base, tmp_path, which="run") -> Path:
    d = tmp_path / which
    shutil.copytree(base / which, d, symlinks=True)
    return d


def fifo(p: Path):
    p.unlink()
    os.mkfifo(p)


@pytest.mark.parametrize(
    "name,verbs",
    [
        ("scenario.toml", ["info", "plot", "xyz", "resume"]),
        ("summary.json", ["info"]),
        ("checkpoint.bin", ["info", "resume"]),
        ("series.csv", ["plot", "resume"]),
        ("final.csv", ["plot"]),
        ("geometry.vtp", ["plot"]),
        ("particles.pvd", ["resume"]),
        ("trajectory.h5", ["movie", "xyz", "resume"]),
    ],
)
def test_a_fifo_in_place_of_a_file_never_hangs(base, tmp_path, name, verbs):
    d = copy(base, tmp_path)
    fifo(d / name)
    for verb in verbs:
        # (info reports what it can: a run's summary without its t_end or checkpoint)
        refused(d, VERBS[verb], codes=(0, 2) if verb == "info" and name != "summary.json" else (2,))


@pytest.mark.parametrize("name", ["series.csv", "final.csv", "checkpoint.bin", "geometry.vtp", "particles.pvd", "trajectory.h5"])
def test_a_directory_or_dangling_link_where_a_resume_writes_is_refused_first(base, tmp_path, name):
    d = copy(base, tmp_path)
    (d / name).unlink()
    (d / name).mkdir()
    refused(d, VERBS["resume"])
    (d / name).rmdir()
    os.symlink(tmp_path / "nowhere", d / name)
    refused(d, VERBS["resume"])


def test_a_fresh_run_into_a_fifo_or_directory_is_refused(base, tmp_path):
    d = copy(base, tmp_path)
    fifo(d / "series.csv")
    before = snapshot(d)
    r = run_cli("run", write(tmp_path, RUN), "--out", d, "-q", timeout=30)
    assert "series.csv is a FIFO" in one_line(r, 2)
    assert snapshot(d) == before


def test_checkpoint_a_directory_and_summary_of_wrong_shape(base, tmp_path):
    d = copy(base, tmp_path)
    (d / "checkpoint.bin").unlink()
    (d / "checkpoint.bin").mkdir()
    assert "unreadable" in run_cli("info", d).stdout
    refused(d, VERBS["resume"])
    s = json.loads((d / "summary.json").read_text())
    (d / "summary.json").write_text(json.dumps(dict(s, stage_s=[1])))
    assert "corrupted" in refused(d, VERBS["info"])


@pytest.mark.parametrize("damage", ["truncated", "garbage", "not UTF-8"])
def test_a_damaged_geometry_vtp_is_refused_by_plot(base, tmp_path, damage):
    d = copy(base, tmp_path)
    p = d / "geometry.vtp"
    data = p.read_bytes()
    p.write_bytes(
        {"truncated": data[: len(data) // 10], "garbage": bytes(range(256)), "not UTF-8": data[:500] + b"\xff\xfe" + data[500:]}[damage]
    )
    assert "geometry.vtp is damaged" in refused(d, VERBS["plot"])


H5 = {
    "position shorter than time": lambda f: f["particles/all/position/value"].resize(1, axis=0),
    "time shorter than position": lambda f: f["particles/all/position/time"].resize(2, axis=0),
    "radius short": lambda f: (f.__delitem__("particles/all/radius"), f.create_dataset("particles/all/radius", data=np.ones(3))),
    "radius text": lambda f: (f.__delitem__("particles/all/radius"), f.create_dataset("particles/all/radius", data=np.array([b"a"] * 10))),
    "no velocity": lambda f: f.__delitem__("particles/all/velocity"),
    "no frames": lambda f: [
        f[f"particles/all/{g}/{k}"].resize(0, axis=0) for g in ("position", "velocity") for k in ("value", "time", "step")
    ],
}


@pytest.mark.parametrize("damage", [*H5, "bytes inserted"])
def test_an_inconsistent_or_damaged_trajectory_is_refused_at_once(base, tmp_path, damage):
    d = copy(base, tmp_path)
    p = d / "trajectory.h5"
    if damage == "bytes inserted":  # (HDF5's SWMR reader retried its bad checksums for minutes)
        data = p.read_bytes()
        p.write_bytes(data[: len(data) // 2] + b"\xff\xfe\x80" + data[len(data) // 2 :])
    else:
        with h5py.File(p, "r+") as f:
            H5[damage](f)
    # (every verb that reads it for the damage that made them hang; two for the others, to
    # keep the suite's time: they share the one layout check)
    for verb in ("movie", "xyz", "data", "resume") if damage == "bytes inserted" else ("xyz", "resume"):
        refused(d, VERBS[verb])


@pytest.mark.parametrize("damage", ["out of order", "header only", "a NaN row", "a short row"])
def test_a_damaged_series_csv_is_refused_by_resume_and_plot(base, tmp_path, damage):
    d = copy(base, tmp_path)
    p = d / "series.csv"
    lines = p.read_text().splitlines()
    if damage == "out of order":
        lines[2], lines[3] = lines[3], lines[2]
    elif damage == "header only":
        lines = lines[:1]
    elif damage == "a NaN row":
        lines[2] = ",".join(["nan"] * len(lines[2].split(",")))
    else:
        lines[2] = ",".join(lines[2].split(",")[:5])
    p.write_text("\n".join(lines) + "\n")
    refused(d, VERBS["resume"])
    refused(d, VERBS["plot"])


@pytest.mark.parametrize("damage", ["foreign columns", "no radius"])
def test_a_foreign_final_csv_is_refused_by_plot_and_export(base, tmp_path, damage):
    d = copy(base, tmp_path, "csv")
    p = d / "final.csv"
    if damage == "foreign columns":
        p.write_text("a,b,c\n1,2,3\n")
    else:
        p.write_text(p.read_text().replace("radius", "rad", 1))
    assert "final.csv" in refused(d, VERBS["plot"])
    for verb in ("xyz", "data"):
        assert "final.csv" in refused(d, VERBS[verb])


def test_export_of_final_csv_needs_its_time_from_summary_json(base, tmp_path):
    d = copy(base, tmp_path, "csv")
    (d / "summary.json").write_text("{")
    assert "summary.json is damaged" in refused(d, VERBS["xyz"])
    (d / "summary.json").unlink()
    assert "summary.json is missing" in refused(d, VERBS["xyz"])


# -- identify -------------------------------------------------------------------------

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
generations = 4
tolerance = 0.0
seed = 0
"""


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    d = tmp_path_factory.mktemp("ga")
    write(d, BASE, "base.toml")
    write(d, PROBLEM, "problem.toml")
    r = run_in_process(
        "run", d / "base.toml", "--set", "contact.restitution=0.7", "--set", "output.formats=[]", "--out", d / "target", "-q"
    )
    assert r.returncode == 0, r.stderr
    return d


def state(problem, out: Path, **edit):
    """A ga_state.json in ``out`` of the problem's digest, with ``edit`` changed."""
    from partflow.inverse import Problem

    p = Problem.from_toml(problem / "problem.toml")
    st = {"digest": p.digest, "inputs": p.inputs, "generation": 0, "population": [[0.5]] * 8, "costs": [0.1] * 8, "history": [0.1]}
    st["rng"] = np.random.default_rng(0).bit_generator.state
    out.mkdir()
    for name in ("generations.csv", "population.csv"):
        (out / name).write_text("generation,x\n0,1\n")
    (out / "ga_state.json").write_text(json.dumps(dict(st, **edit)))


@pytest.mark.parametrize(
    "edit",
    [{"population": [[0.5, 1.0]] * 8}, {"population": [["x"]] * 8}, {"costs": [0.1] * 3}, {"generation": 99}, {"history": []}, "fifo"],
)
def test_a_damaged_ga_state_is_refused_in_one_line(problem, tmp_path, edit):
    out = tmp_path / "g"
    state(problem, out, **({} if edit == "fifo" else edit))
    if edit == "fifo":
        fifo(out / "ga_state.json")
    before = snapshot(out)
    r = run_cli("identify", problem / "problem.toml", "--out", out, "--resume", "-q", timeout=30)
    assert "ga_state.json" in one_line(r, 2)
    assert snapshot(out) == before


@pytest.mark.parametrize("sig,when", [(signal.SIGINT, "starting"), (signal.SIGTERM, "starting"), (signal.SIGTERM, "saved")])
def test_a_signal_during_identify_says_what_it_left_and_resume_works(problem, tmp_path, sig, when):
    """A signal 1 s in (the local cluster is starting: no generation saved), or as soon as
    the first generation is saved (ga_state.json is written whole): one line saying what
    is left, and `--resume` goes on from it. (The second case slept 6 s instead, after
    the whole identification had ended here, 3.7 s: it took the finished-first way out.)"""
    out = tmp_path / "g"
    args = ["identify", problem / "problem.toml", "--out", out, "--workers", "1", "-q"]
    p = start_cli(*args, stdout=None)
    if when == "starting":
        time.sleep(1.0)
    else:
        deadline = time.monotonic() + 120
        while not (out / "ga_state.json").exists() and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
    p.send_signal(sig)
    err = p.communicate(timeout=120)[1]
    if p.returncode == 0:
        return  # (finished first)
    one_line(subprocess.CompletedProcess(args, p.returncode, None, err), 128 + sig)
    if "continue with" in err:
        r = run_cli(*args, "--resume", timeout=300)
        assert r.returncode == 0, r.stderr
    else:
        # (on a loaded machine the signal may land while the command still imports: the
        # entry point's own line then says the same, that nothing was written)
        nothing = "no generation" in err or "while starting (nothing was written)" in err
        assert nothing and not (out / "ga_state.json").exists(), err


def test_a_frame_a_kill_cut_short_after_the_checkpoint_is_cut_away_by_resume(base, tmp_path):
    """kill -9 while a frame after the last checkpoint was being written leaves it in some
    datasets and not yet in others (CI met 9 velocities against 8 times): that is no damage
    to refuse; the resume cuts the frame away and goes on (tests/test_faults.py's kill -9
    test meets it only when the kill lands there)."""
    d = copy(base, tmp_path)
    with h5py.File(d / "trajectory.h5", "r+") as f:
        g = f["particles/all/velocity"]
        n = g["value"].shape[0]
        for k in ("value", "step"):
            g[k].resize(n + 1, axis=0)
    r = run_in_process("resume", d, "--t-end", "0.12", "-q")
    assert r.returncode == 0, r.stderr
    with h5py.File(d / "trajectory.h5", "r") as f:
        shapes = {k: f[f"particles/all/{g}/{k}"].shape[0] for g in ("position", "velocity") for k in ("value", "step", "time")}
    assert len(set(shapes.values())) == 1 and shapes["value"] > n, shapes
