"""Inputs refused promptly in one line, and runs that end in odd states finishing cleanly
(issue 29: items 5, 6, 7, 14, 15)."""

import os
import time

import pytest
from conftest import EXAMPLES, box_stl, one_line, run_cli, run_in_process, write

from partflow import export, runner

DRAIN = """[run]
t_end = 0.2
[domain]
upper = [0.1, 0.1, 0.2]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
[[outlets]]
region = { lower = [0, 0, 0], upper = [0.1, 0.1, 0.2] }
[[particles]]
count = 10
radius = 0.005
density = 2500
[output]
formats = ["plots"]
"""
#: The same spheres in a closed box (no outlet), writing trajectory.h5.
BED = DRAIN.replace("[[outlets]]\nregion = { lower = [0, 0, 0], upper = [0.1, 0.1, 0.2] }\n", "").replace(
    'formats = ["plots"]', 'formats = ["h5md"]'
)


def test_a_run_the_outlets_empty_ends_with_its_summary_and_plots(tmp_path):
    p = run_in_process("run", write(tmp_path, DRAIN), "--out", tmp_path / "o", "-q")
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert (tmp_path / "o" / "summary.json").exists() and (tmp_path / "o" / "energy.png").exists()
    assert not (tmp_path / "o" / "snapshot.png").exists()  # no particles left to draw


def test_pour_times_and_record_times_are_bounded_by_what_they_cost(tmp_path):
    text = BED.replace('formats = ["h5md"]', 'formats = ["plots"]')
    for interval in ("1e-9", "1e-300"):
        pour = (
            text
            + f"[[sources]]\nrate = 10\ninterval = {interval}\nregion = {{ lower = [0, 0, 0.1], upper = [0.1, 0.1, 0.2] }}\nradius = 0.004\ndensity = 2500\n"
        )
        t0 = time.perf_counter()
        p = run_cli("run", write(tmp_path, pour), "--out", tmp_path / "o", "-q")
        assert one_line(p) and "sources[0].interval" in p.stderr and time.perf_counter() - t0 < 20, p.stderr
    # 3.2 kB a record time (measured): 10^8 of them are more than this machine holds
    p = run_cli("run", write(tmp_path, text), "--set", "run.record_every=1e-9", "--out", tmp_path / "o", "-q")
    assert one_line(p) and "run.record_every" in p.stderr, p.stderr


def test_thread_and_worker_counts_are_bounded_however_they_are_given(tmp_path):
    sc = write(tmp_path, DRAIN.replace('formats = ["plots"]', "formats = []"))
    env = dict(os.environ)
    for bad in ("1000000", "abc", "-3"):
        os.environ["RAYON_NUM_THREADS"] = bad
        try:
            p = run_cli("run", sc, "--out", tmp_path / "o", "-q")
        finally:
            os.environ.clear()
            os.environ.update(env)
        assert one_line(p) and "RAYON_NUM_THREADS" in p.stderr, p.stderr
    p = run_cli("identify", "problem.toml", "--workers", "100000", "--out", tmp_path / "g")
    assert one_line(p) and "--workers" in p.stderr, p.stderr


def test_a_fresh_run_removes_an_earlier_runs_exports(tmp_path):
    assert set(export.FORMATS.values()) <= set(runner.EXPORTED)
    out = tmp_path / "o"
    out.mkdir()
    for name in runner.EXPORTED:
        (out / name).write_text("from an earlier run\n")
    p = run_in_process("run", write(tmp_path, DRAIN.replace('formats = ["plots"]', "formats = []")), "--out", out, "-q")
    assert p.returncode == 0, p.stderr
    assert not any((out / name).exists() for name in runner.EXPORTED)


GRAZE = """[run]
t_end = 0.01
[domain]
upper = [0.22, 0.06, 0.22]
[contact]
restitution = 0.9
[[walls]]
type = "cylinder"
point = [0.11, 0.0, 0.11]
axis = [0, 1, 0]
radius = 0.1
extent = [0.0, 0.06]
[[particles]]
positions = [[0.11, 0.03, 0.0205]]
velocities = [[1000.0, 0, 0]]
radius = 0.01
density = 2500
[output]
formats = []
"""


def test_a_correction_that_outgrows_every_real_source_stops_the_run(tmp_path):
    """A sphere grazing the inside of a still cylinder at 1,000 m/s: each step's start normal
    lags the curve, the overlaps grow, and their correction pumped 2.3 MJ into a 5.2 kJ
    sphere (193 kJ of kinetic energy at the end, exit 0). Now the run stops, in one line,
    keeping its outputs: once an overlap passes a quarter radius (the first guard to trip
    here), or once the correction has given more than every real source."""
    p = run_cli("run", write(tmp_path, GRAZE), "--out", tmp_path / "o", "-q")
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert "overlap correction" in p.stderr or "(a quarter of its radius)" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and (tmp_path / "o" / "series.csv").exists()


def test_values_python_cannot_take_are_refused_in_one_line(tmp_path):
    big = "1" + "0" * 5000  # an integer Python will not read without raising its digit limit
    sc = write(tmp_path, DRAIN.replace("[run]\n", f"[run]\nseed = {big}\n"))
    assert one_line(run_cli("run", sc, "--out", tmp_path / "o", "-q"))
    p = run_cli("run", write(tmp_path, DRAIN, "b.toml"), "--set", f"run.seed={big}", "--out", tmp_path / "o", "-q")
    assert one_line(p) and "4,300 digits" in p.stderr, p.stderr
    walled = DRAIN + '[[walls]]\ntype = "plane"\npoint = [0.05, 0.05, 0.1]\nnormal = [0, 0, 1]\n'
    p = run_cli("run", write(tmp_path, walled, "w.toml"), "--set", "walls[0].type=[1, 2]", "--out", tmp_path / "o", "-q")
    assert one_line(p) and "walls[0].type" in p.stderr, p.stderr


def test_a_trajectory_cut_short_is_refused_at_once(tmp_path):
    """HDF5's SWMR reader retried the reads of a trajectory.h5 cut to 10 % for minutes
    (export, plot --movie and resume hung); now each says so in one line, changing nothing."""
    sc = write(tmp_path, BED)
    out = tmp_path / "o"
    assert run_in_process("run", sc, "--out", out, "-q").returncode == 0
    h5 = out / "trajectory.h5"
    with open(h5, "r+b") as fh:
        fh.truncate(h5.stat().st_size // 10)
    before = h5.read_bytes()
    for args in (["export", out, "--format", "xyz"], ["plot", out, "--movie"], ["resume", out, "--t-end", "0.4", "-q"]):
        t0 = time.perf_counter()
        p = run_cli(*args)
        assert p.returncode == 2 and "cut short" in p.stderr and "Traceback" not in p.stderr, (args, p.stderr)
        assert time.perf_counter() - t0 < 30 and h5.read_bytes() == before, args


def test_a_resume_notices_a_mesh_changed_since_its_checkpoint(tmp_path):
    box_stl(tmp_path)
    text = (EXAMPLES / "stl_box" / "box.toml").read_text().replace("count = 400", "count = 40")
    sc = write(tmp_path, text.replace('formats = ["h5md", "vtk", "plots"]', "formats = []"), "box.toml")
    out = tmp_path / "o"
    assert run_in_process("run", sc, "--out", out, "-q", "--set", "run.t_end=0.05").returncode == 0
    with open(tmp_path / "box.stl", "a") as fh:
        fh.write("\n")  # (the same mesh, other bytes: still a change the resume must see)
    p = run_cli("resume", out, "--t-end", "0.1", "-q")
    assert one_line(p) and "walls[0].file" in p.stderr and "changed" in p.stderr, p.stderr
    box_stl(tmp_path)
    assert run_in_process("resume", out, "--t-end", "0.1", "-q").returncode == 0


def test_a_wall_whose_motion_leaves_the_box_is_refused_at_the_start(tmp_path):
    """A piston plane driven down through the floor crushed the spheres below it (exit 0,
    15.9 J of wall work); its motion is known at the start, so the run is refused there."""
    piston = BED.replace('formats = ["h5md"]', 'formats = ["plots"]')
    piston += '[[walls]]\ntype = "plane"\npoint = [0.05, 0.05, 0.15]\nnormal = [0, 0, -1]\nvelocity = [0, 0, -0.5]\n'
    sc = write(tmp_path, piston.replace("t_end = 0.2", "t_end = 0.5"))
    p = run_cli("run", sc, "--out", tmp_path / "o", "-q")
    assert one_line(p) and "walls[0].velocity" in p.stderr and "outside the domain box" in p.stderr, p.stderr
    # the same piston for a run that ends before it gets there
    assert run_in_process("run", sc, "--out", tmp_path / "o", "-q", "--set", "run.t_end=0.1").returncode == 0


def test_every_writing_verb_takes_the_lock_and_odd_lock_files_are_one_line(tmp_path):
    import fcntl

    sc = write(tmp_path, BED)
    out = tmp_path / "o"
    assert run_in_process("run", sc, "--out", out, "-q").returncode == 0
    lock = out / ".partflow.lock"
    with open(lock, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another command at work in it
        for args in (["plot", out], ["export", out, "--format", "xyz"], ["resume", out, "--t-end", "0.3", "-q"]):
            p = run_cli(*args)
            assert one_line(p) and "another partflow command" in p.stderr, (args, p.stderr)
    lock.unlink()
    os.mkfifo(lock)  # a FIFO where the lock goes: one line, never a wait for a writer
    t0 = time.perf_counter()
    p = run_cli("plot", out)
    assert one_line(p) and "FIFO" in p.stderr and time.perf_counter() - t0 < 30, p.stderr
    lock.unlink()
    lock.symlink_to(tmp_path / "nowhere")  # a dangling link: not followed
    p = run_cli("export", out, "--format", "xyz")
    assert one_line(p) and "link" in p.stderr and not (tmp_path / "nowhere").exists(), p.stderr
    lock.unlink()
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    p = run_cli("export", out, "--format", "xyz", "--out", fifo)
    assert one_line(p) and "never replaced" in p.stderr and fifo.is_fifo(), p.stderr


@pytest.mark.parametrize("signal_like", [KeyboardInterrupt, "terminate"])
def test_a_signal_before_the_run_loop_says_only_what_is_true(tmp_path, monkeypatch, capsys, signal_like):
    """SIGINT or SIGTERM in the first half second (set-up, before the loop's own handlers)
    said that the checkpoint and final.csv were written when neither existed, or (SIGTERM)
    killed the process without a word."""
    from partflow import cli

    def early(self):
        if signal_like is KeyboardInterrupt:
            raise KeyboardInterrupt
        cli._terminate(15, None)

    monkeypatch.setattr(runner.Runner, "run", early)
    code = cli.main(["run", str(write(tmp_path, DRAIN)), "--out", str(tmp_path / "o"), "-q"])
    err = capsys.readouterr().err
    assert code == (130 if signal_like is KeyboardInterrupt else 143), err
    assert "no checkpoint or final.csv yet" in err and len(err.strip().splitlines()) == 1, err


def test_a_full_disk_is_one_line_and_the_run_resumes_to_the_same_end(tmp_path):
    """A file that can grow no further (a file size limit: the same OSError path as a full
    disk) during trajectory.h5's writes: exit 1 (the run failed, its input was fine) with one line, no h5py noise and no crash
    (HDF5 crashed at exit on a failed SWMR file: a segmentation fault), the last checkpoint
    kept whole; with room again, `resume` ends where a straight run ends."""
    import resource
    import signal

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (250_000, 250_000))

    args = ["run", "--out", str(tmp_path / "a"), "-q", "--set", "particles[0].count=300", "--set", "run.t_end=0.1"]
    p = run_cli(*args, preexec_fn=limit, timeout=300)
    assert p.returncode == 1, (p.returncode, p.stderr[-800:])
    assert p.stderr.strip().splitlines() == [
        f"error: --out {tmp_path / 'a'}: trajectory.h5: write failed (File too large) (outputs written so far are kept)"
    ], p.stderr[-800:]
    assert (tmp_path / "a" / "checkpoint.bin").exists() and not (tmp_path / "a" / "checkpoint.bin.tmp").exists()
    r = run_in_process("resume", tmp_path / "a", "-q")
    assert r.returncode == 0, r.stderr
    b = ["run", "--out", str(tmp_path / "b"), "-q", "--set", "particles[0].count=300", "--set", "run.t_end=0.1"]
    assert run_in_process(*b).returncode == 0
    assert (tmp_path / "a" / "final.csv").read_bytes() == (tmp_path / "b" / "final.csv").read_bytes()
