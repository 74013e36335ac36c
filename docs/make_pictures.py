"""Makes the pictures docs/ shows from the built-in scenario as it is now.

    python docs/make_pictures.py [OUT_DIR] [--smoke]

Runs `partflow run` on the built-in scenario with the VTK series, then draws
`paraview-series.png` (the last frame's spheres at their radius, coloured by speed [m/s] on
the 1st-99th percentile range, inside the box: `partflow plot --render`, ParaView's pvpython
or pyvista) and copies `snapshot.png` and `energy.png` into OUT_DIR (default: docs/ beside
this file). `--smoke` runs 0.02 s of the scenario into a temporary run directory, as the
test command does to keep this script working; the pictures in docs/ come from a full run.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    smoke = "--smoke" in sys.argv
    out = Path(args[0]) if args else HERE
    out.mkdir(parents=True, exist_ok=True)
    run_dir = Path(tempfile.mkdtemp()) / "run"
    sets = ["--set", 'output.formats=["vtk", "plots"]'] + (["--set", "run.t_end=0.02"] if smoke else [])
    py = [sys.executable, "-m", "partflow"]
    subprocess.run([*py, "run", "--out", str(run_dir), "-q", *sets], check=True)
    r = subprocess.run([*py, "plot", str(run_dir), "--render"], capture_output=True, text=True)
    if r.returncode != 0:
        print(r.stderr.strip(), file=sys.stderr)
        return 1
    shutil.copy(run_dir / "render.png", out / "paraview-series.png")
    for name in ("snapshot.png", "energy.png"):
        shutil.copy(run_dir / name, out / name)
    print(r.stdout.strip().splitlines()[-1])
    print("wrote", ", ".join(str(out / n) for n in ("paraview-series.png", "snapshot.png", "energy.png")))
    shutil.rmtree(run_dir.parent, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
