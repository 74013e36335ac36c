"""Outputs a user opens elsewhere (H5MD with h5py, VTK with the VTK reader, plots), and runs
that are interrupted, resumed, inspected."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import run_cli, run_in_process, start_cli, write

POUR = """
[run]
t_end = {t_end}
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
count = {count}
region = {{ lower = [0, 0, 0.1], upper = [0.12, 0.12, 0.3] }}
radius = [0.005, 0.007]
density = 2500
"""


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    d = tmp_path_factory.mktemp("straight")
    s = write(d, POUR.format(t_end=0.3, count=400))
    r = run_in_process("run", s, "--out", d / "out", "-q")
    assert r.returncode == 0, r.stderr
    return d


def test_h5md_layout(straight):
    with h5py.File(straight / "out" / "trajectory.h5", "r") as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        assert f["h5md/creator"].attrs["name"] == "partflow"
        pos = f["particles/all/position"]
        nframes = int(round(0.3 / 0.02)) + 1
        assert pos["value"].shape == (nframes, 400, 3)
        assert pos["time"][0] == 0 and pos["time"][-1] == pytest.approx(0.3)
        assert np.all(np.diff(pos["step"][:]) > 0)
        assert f["particles/all/velocity/value"].shape == (nframes, 400, 3)
        assert f["particles/all/radius"].shape == (400,) and f["particles/all/mass"].shape == (400,)
        # (time-dependent since issue 18: MDAnalysis's reader takes no other form)
        edges = f["particles/all/box/edges"]
        assert edges["value"].shape == (nframes, 3) and np.array_equal(edges["time"][:], pos["time"][:])
        assert list(edges["value"][-1]) == pytest.approx([0.12, 0.12, 0.3])
        assert [b.decode() for b in f["particles/all/box"].attrs["boundary"]] == ["none"] * 3
        ke = f["observables/kinetic_energy"]
        assert ke["value"].shape == ke["time"].shape == (31,)
        final = np.loadtxt(straight / "out" / "final.csv", delimiter=",", skiprows=1)
        assert np.array_equal(pos["value"][-1], final[:, 1:4])


def test_vtk_series_reads_with_vtk(straight):
    vtk = pytest.importorskip("vtk")
    out = straight / "out"
    pvd = (out / "particles.pvd").read_text()
    files = [line.split('file="')[1].split('"')[0] for line in pvd.replace("><", ">\n<").splitlines() if "file=" in line]
    assert len(files) == 16
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(out / files[-1]))
    r.Update()
    grid = r.GetOutput()
    assert grid.GetNumberOfPoints() == 400
    pd = grid.GetPointData()
    names = {pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())}
    assert {"velocity", "speed", "radius", "mass", "contacts"} <= names
    assert pd.GetArray("velocity").GetNumberOfComponents() == 3
    contacts = np.array([pd.GetArray("contacts").GetValue(i) for i in range(400)])
    # each pair contact counts for both spheres, a wall contact for one: the series' contact
    # count at the same time (pairs + walls) lies between half the sum and the sum
    series = np.genfromtxt(out / "series.csv", delimiter=",", names=True)
    at = series["contacts"][np.argmin(abs(series["time"] - 0.3))]
    assert at > 50  # the bed has landed
    assert at <= contacts.sum() <= 2 * at
    b = vtk.vtkXMLRectilinearGridReader()
    b.SetFileName(str(out / "box.vtr"))
    b.Update()
    assert b.GetOutput().GetBounds() == pytest.approx((0, 0.12, 0, 0.12, 0, 0.3))


def test_points_vtu_is_pyevtks_file(tmp_path):
    """The frame writer writes the file pyevtk's pointsToVTK writes, byte for byte (and VTK
    reads back the same numbers)."""
    from pyevtk.hl import pointsToVTK

    from partflow.writers import write_points_vtu

    rng = np.random.default_rng(3)
    n = 257
    p, v = rng.random((n, 3)), rng.random((n, 3)) - 0.5
    data = {"velocity": v, "speed": np.linalg.norm(v, axis=1), "radius": rng.random(n), "contacts": rng.integers(0, 7, n).astype(np.int32)}
    cols = lambda a: tuple(np.ascontiguousarray(a[:, k]) for k in range(3))  # noqa: E731
    pointsToVTK(str(tmp_path / "a"), *cols(p), data={k: cols(a) if a.ndim == 2 else a for k, a in data.items()})
    write_points_vtu(tmp_path / "b.vtu", p, data)
    assert (tmp_path / "b.vtu").read_bytes() == (tmp_path / "a.vtu").read_bytes()
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(tmp_path / "b.vtu"))
    r.Update()
    g = r.GetOutput()
    assert np.array_equal(vtk_to_numpy(g.GetPoints().GetData()), p)
    assert np.array_equal(vtk_to_numpy(g.GetPointData().GetArray("velocity")), v)
    assert np.array_equal(vtk_to_numpy(g.GetPointData().GetArray("contacts")), data["contacts"])


def test_plots_and_movie(straight, tmp_path):
    import shutil

    out = tmp_path / "out"  # (plot writes into the run directory: a copy, the others read it)
    shutil.copytree(straight / "out", out)
    for name in ("energy.png", "temperature.png", "snapshot.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = run_in_process("plot", out, "--movie")
    assert r.returncode == 0, r.stderr
    assert (out / "movie.gif").read_bytes()[:6] == b"GIF89a"


def _wait_rows(series: Path, n: int, proc, limit=120):
    t0 = time.time()
    while time.time() - t0 < limit:
        if series.exists() and series.read_text().count("\n") >= n:
            return
        if proc.poll() is not None:
            raise AssertionError("run ended before the interrupt")
        time.sleep(0.05)
    raise AssertionError("run too slow")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_then_resume_equals_straight_run(straight, tmp_path, sig):
    s = write(tmp_path, POUR.format(t_end=0.3, count=400))
    out = tmp_path / "out"
    p = start_cli("run", s, "--out", out, "-q")
    _wait_rows(out / "series.csv", 8, p)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + sig, err
    assert "checkpoint written, continue with: partflow resume" in err and "Traceback" not in err
    info = run_in_process("info", out)
    assert info.returncode == 0 and "interrupted, reached t = " in info.stdout
    r = run_in_process("resume", out, "-q")
    assert r.returncode == 0, r.stderr
    a, b = straight / "out", out
    assert (a / "final.csv").read_bytes() == (b / "final.csv").read_bytes()
    assert (a / "series.csv").read_bytes() == (b / "series.csv").read_bytes()
    with h5py.File(a / "trajectory.h5", "r") as fa, h5py.File(b / "trajectory.h5", "r") as fb:
        for k in ("particles/all/position/value", "particles/all/position/time", "observables/total_energy/value"):
            assert np.array_equal(fa[k][:], fb[k][:]), k
    assert (a / "particles.pvd").read_text() == (b / "particles.pvd").read_text()


def test_resume_further_and_refusals(straight, tmp_path):
    import shutil

    d = tmp_path / "run"
    shutil.copytree(straight / "out", d)
    r = run_cli("resume", d)
    assert r.returncode == 2 and r.stderr == f"error: resume: the run in {d} is finished (t_end = 0.3); give --t-end to go further\n"
    r = run_in_process("resume", d, "--t-end", "0.35", "-q")
    assert r.returncode == 0, r.stderr
    rows = (d / "series.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(0.35) and len(rows) == 1 + 36
    r = run_cli("resume", tmp_path)
    assert r.returncode == 2 and r.stderr == f"error: resume: {tmp_path} holds no partflow run with a checkpoint\n"
    data = bytearray((d / "checkpoint.bin").read_bytes())
    data[-30] ^= 0xFF
    (d / "checkpoint.bin").write_bytes(bytes(data))
    before = (d / "series.csv").read_bytes()
    r = run_cli("resume", d, "--t-end", "0.4")
    assert r.returncode == 2 and r.stderr == f"error: resume: {d}/checkpoint.bin: corrupted (checksum mismatch)\n"
    assert (d / "series.csv").read_bytes() == before
    # a checkpoint from another format version
    raw = (straight / "out" / "checkpoint.bin").read_bytes()
    n = int.from_bytes(raw[4:8], "little")
    header = json.loads(raw[8 : 8 + n])
    header["format"] = 99
    h = json.dumps(header).encode()
    (d / "checkpoint.bin").write_bytes(raw[:4] + len(h).to_bytes(4, "little") + h + raw[8 + n :])
    r = run_cli("resume", d, "--t-end", "0.4")
    assert r.returncode == 2 and "in a format this partflow" in r.stderr


def test_h5md_readable_while_running(tmp_path):
    s = write(tmp_path, POUR.format(t_end=0.6, count=400))
    out = tmp_path / "out"
    p = start_cli("run", s, "--out", out, "-q", stdout=subprocess.DEVNULL)
    try:
        _wait_rows(out / "series.csv", 6, p)
        with h5py.File(out / "trajectory.h5", "r", libver="latest", swmr=True) as f:
            k = f["particles/all/position/value"].shape[0]
            assert k >= 2
            assert np.all(np.isfinite(f["particles/all/position/value"][k - 1]))
    finally:
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=120)


def test_unwritable_output_directory(tmp_path):
    s = write(tmp_path, POUR.format(t_end=0.01, count=10))
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    r = run_cli("run", s, "--out", blocker / "out")
    assert r.returncode == 2 and r.stderr.startswith(f"error: --out {blocker / 'out'}: cannot write there") and r.stderr.count("\n") == 1


def test_progress_only_on_a_terminal(tmp_path):
    import pty

    # (no output formats: the progress and the summary are the run's, not its writers')
    s = write(tmp_path, POUR.format(t_end=0.05, count=50).replace("[output]", "[output]\nformats = []"))
    r = run_cli("run", s, "--out", tmp_path / "a")
    assert r.returncode == 0 and "\r[" not in r.stdout and "particle-steps/s" in r.stdout
    master, slave = pty.openpty()
    p = start_cli("run", s, "--out", tmp_path / "b", stdout=slave, stderr=subprocess.DEVNULL)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    p.wait(timeout=120)
    os.close(master)
    text = b"".join(chunks).decode(errors="replace")
    assert "\r[" in text and "ETA" in text


POUR_SOURCE = """
[run]
t_end = 0.45
record_every = 0.01
seed = 2
[output]
formats = ["h5md"]
checkpoint_every = 0.1
[domain]
upper = [0.08, 0.08, 0.25]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
friction_static = 0.4
friction_dynamic = 0.3
[[particles]]
count = 100
region = { lower = [0, 0, 0], upper = [0.08, 0.08, 0.05] }
radius = 0.004
density = 2500
arrangement = "lattice"
[[sources]]
rate = 1500
count = 300
region = { lower = [0, 0, 0.15], upper = [0.08, 0.08, 0.25] }
radius = [0.003, 0.004]
density = 2500
velocity = [0, 0, -1]
interval = 0.02
"""


def test_pour_inserts_without_overlap_and_keeps_the_ledger(tmp_path):
    s = write(tmp_path, POUR_SOURCE)
    r = run_in_process("run", s, "--out", tmp_path / "a", "-q")
    assert r.returncode == 0, r.stderr
    final = np.loadtxt(tmp_path / "a" / "final.csv", delimiter=",", skiprows=1)
    assert len(final) == 400
    pos, rad = final[:, 1:4], final[:, 7]
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos))
    worst = ((rad[:, None] + rad[None]) - d).max() / rad.min()
    # settled (the last spheres land by t ≈ 0.3, when transient overlaps reach 1-4 % of the
    # radius depending on the realisation): overlaps below 1% of the radius (measured 0.16 %)
    assert worst < 0.01, worst
    import csv

    with open(tmp_path / "a" / "series.csv") as fh:
        rows = list(csv.DictReader(fh))
    balance = np.array([float(x["total_energy"]) - float(x["added_energy"]) for x in rows])
    assert np.abs(balance - balance[0]).max() < 1e-6 * float(rows[-1]["added_energy"])
    with h5py.File(tmp_path / "a" / "trajectory.h5", "r") as f:
        v = f["particles/all/position/value"]
        assert v.shape[1] == 400 and np.isnan(v[0, 100:]).all() and np.isfinite(v[-1]).all()
    # interrupted mid-pour and resumed: the same end
    s2 = write(tmp_path, POUR_SOURCE, "b.toml")
    p = start_cli("run", s2, "--out", tmp_path / "b", "-q", stdout=subprocess.DEVNULL)
    _wait_rows(tmp_path / "b" / "series.csv", 10, p)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    assert p.returncode == 130
    r = run_in_process("resume", tmp_path / "b", "-q")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a" / "final.csv").read_bytes() == (tmp_path / "b" / "final.csv").read_bytes()


def test_contacts_as_data_read_back_and_resume(tmp_path):
    """[output] contacts: every frame's contacts in trajectory.h5 and as VTK force-chain lines,
    the mean coordination number as a series column; a resumed run's contacts are the
    straight run's."""
    import vtk

    text = POUR.format(t_end=0.3, count=250).replace("[output]", '[output]\ncontacts = true\nformats = ["h5md", "vtk"]')
    scene = write(tmp_path, text)
    r = run_in_process("run", scene, "--out", tmp_path / "a", "-q")
    assert r.returncode == 0, r.stderr
    a = tmp_path / "a"
    with h5py.File(a / "trajectory.h5", "r") as f:
        g = f["contacts"]
        count, times = g["count"][:], g["time"][:]
        i, j, fn, ft = g["i"][:], g["j"][:], g["force_normal"][:], g["force_tangential"][:]
        n = f["particles/all/position/value"].shape[1]
        assert list(times) == list(f["particles/all/position/time"][:])  # one entry per frame
        assert len(i) == count.sum() and count[-1] > 100  # the landed bed rests on its contacts
        # (j: a particle, or one of the box's six faces as −1 − face)
        assert np.all(fn > 0) and np.all(j >= -6) and np.all(i < n) and np.all(j < n)
        assert np.all(np.linalg.norm(ft, axis=1) <= 0.4 * fn * (1 + 1e-9))  # within the friction cone, μ_s = 0.4
        pairs_last = (j[-count[-1] :] >= 0).sum()
        walls_last = count[-1] - pairs_last
    series = np.genfromtxt(a / "series.csv", delimiter=",", names=True)
    assert series.dtype.names[-1] == "coordination"
    assert series["coordination"][-1] == pytest.approx((2 * pairs_last + walls_last) / 250)
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(a / "vtk" / f"contacts_{len(count) - 1:06d}.vtp"))
    reader.Update()
    out = reader.GetOutput()
    assert out.GetNumberOfLines() == count[-1]
    assert out.GetCellData().GetArray("force_normal").GetValue(0) == pytest.approx(fn[-count[-1]])
    # stopped at 0.16 s (a frame time) and resumed: the same contacts
    r = run_in_process("run", write(tmp_path, text.replace("t_end = 0.3", "t_end = 0.16"), "b.toml"), "--out", tmp_path / "b", "-q")
    assert r.returncode == 0, r.stderr
    r = run_in_process("resume", tmp_path / "b", "--t-end", "0.3", "-q")
    assert r.returncode == 0, r.stderr
    with h5py.File(a / "trajectory.h5", "r") as fa, h5py.File(tmp_path / "b" / "trajectory.h5", "r") as fb:
        for name in ("count", "time", "i", "j", "force_normal", "point"):
            assert np.array_equal(fa["contacts"][name][:], fb["contacts"][name][:]), name
    # a damaged force-chain series is refused in one line, before anything changes
    (tmp_path / "b" / "contacts.pvd").write_text("<VTKFile")
    before = (tmp_path / "b" / "series.csv").read_bytes()
    r = run_cli("resume", tmp_path / "b", "--t-end", "0.4", "-q")
    assert r.returncode == 2 and r.stderr.strip().endswith("contacts.pvd is damaged (not XML)"), r.stderr
    assert (tmp_path / "b" / "series.csv").read_bytes() == before
