"""Shared helpers: the `partflow` command as a user runs it (a fresh interpreter) and in this
process (for tests of what a run computes or writes), the one-line error contract, scenario
files, CSV reading and the example STL box."""

import contextlib
import csv
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: The example mesh box, [0.02, 0.18]³ (examples/stl_box).
BOX_STL = EXAMPLES / "stl_box" / "box.stl"


def run_cli(*args, timeout=120, **kw) -> subprocess.CompletedProcess:
    """Runs `python -m partflow ARGS` as a user would (its own interpreter: exit status,
    stderr, signals and start-up as they are); returns the CompletedProcess. ``kw`` goes to
    subprocess.run (cwd, env, preexec_fn); ``timeout`` catches a hang."""
    return subprocess.run([sys.executable, "-m", "partflow", *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)


def start_cli(*args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw) -> subprocess.Popen:
    """`python -m partflow ARGS` started and not waited for (to signal or kill it)."""
    return subprocess.Popen([sys.executable, "-m", "partflow", *map(str, args)], stdout=stdout, stderr=stderr, text=text, **kw)


def run_in_process(*args) -> subprocess.CompletedProcess:
    """The same command through :func:`partflow.cli.main` in this process, its stdout and
    stderr captured: for a test of what a run computes or writes (not of the process's exit,
    signals or start-up), without a new interpreter's imports. Returns a CompletedProcess
    as :func:`run_cli` does. (Not for ``--threads``: the core's thread pool is this
    process's, made once.)"""
    from partflow import cli

    argv = [str(a) for a in args]
    assert "--threads" not in argv, "run --threads through run_cli: the thread pool is made once a process"
    out, err = io.StringIO(), io.StringIO()
    env = dict(os.environ)
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    assert dict(os.environ) == env, "the command changed this process's environment"
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())


def one_line(r, code=2, what=None) -> str:
    """Asserts that ``r`` (a finished command) exited with ``code`` and wrote one stderr
    line, ``error: ...``, and no traceback; returns that line. ``what`` names the case in
    the failure message."""
    assert r.returncode == code, (what, r.returncode, r.stderr[-800:])
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1 and r.stderr.startswith("error: "), (what, r.stderr[-800:])
    return r.stderr


def documented(r, what=None):
    """Asserts that ``r`` ended in a documented way: exit 0, 1 (the run failed) or 2 (bad
    input), on 1 and 2 with one `error:` line, never a traceback."""
    assert r.returncode in (0, 1, 2), (what, r.returncode, r.stderr[-800:])
    assert "Traceback" not in r.stderr, (what, r.stderr[-800:])
    if r.returncode:
        one_line(r, r.returncode, what)


@pytest.fixture
def cli():
    return run_cli


def write(tmp_path: Path, text: str, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def read_csv(path):
    """A CSV file as {column: float array}."""
    import numpy as np

    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def box_stl(d: Path) -> Path:
    """The example STL box copied into ``d`` (scenarios name it "box.stl")."""
    return Path(shutil.copy(BOX_STL, d / "box.stl"))
