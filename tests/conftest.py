import subprocess
import sys
from pathlib import Path

import pytest


def run_cli(*args, cwd=None):
    """Runs `python -m partflow ARGS` as a user would; returns the CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "partflow", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600)


@pytest.fixture
def cli():
    return run_cli


def write(tmp_path: Path, text: str, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p
