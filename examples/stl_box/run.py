"""A box read from an STL file, beside the same box as the domain's walls.

    python examples/stl_box/run.py [--smoke] [--out DIR]

Runs box.toml (the mesh) and the same scenario with the domain shrunk to the box and no mesh,
then reports what a user checks first: whether any sphere left the mesh box at any frame of
trajectory.h5, and the settled beds' heights side by side (the many-body runs are not
identical: the STL file stores float32 coordinates, 0.02 becomes 0.0199999996, and the
difference grows through the collisions; single spheres are compared exactly in
tests/test_walls.py). --smoke: a short run (CI runs it).
"""

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

HERE = Path(__file__).parent
p = argparse.ArgumentParser()
p.add_argument("--smoke", action="store_true")
p.add_argument("--out", default=str(HERE / "out"))
a = p.parse_args()
out = Path(a.out)
short = ["--set", "run.t_end=0.05", "--set", "particles[0].count=100"] if a.smoke else []


def run(where, *sets):
    subprocess.run([sys.executable, "-m", "partflow", "run", str(HERE / "box.toml"), "--out", str(where), "-q", *short, *sets], check=True)
    with open(where / "final.csv") as fh:
        return np.array([float(r["z"]) for r in csv.DictReader(fh)])


z_mesh = run(out / "mesh")
z_box = run(out / "box", "--set", "domain.lower=[0.02, 0.02, 0.02]", "--set", "domain.upper=[0.18, 0.18, 0.18]", "--set", "walls=[]")


def overlap(where):
    """The largest overlap of a sphere with the box over every frame, in radii."""
    with h5py.File(where / "trajectory.h5") as f:
        x = f["particles/all/position/value"][:]
        r = f["particles/all/radius"][:]
    return (np.maximum(0.02 - (x - r[None, :, None]), (x + r[None, :, None]) - 0.18).max(axis=(0, 2)) / r).max(), len(x)


(om, frames), (ob, _) = overlap(out / "mesh"), overlap(out / "box")
print(
    f"largest overlap with the walls over {frames} frames: mesh {100 * om:.2f} % of a radius, analytic box {100 * ob:.2f} % (a leak: > 200 %)"
)
print(
    f"bed height (median, 95th percentile of the centres): mesh {np.median(z_mesh):.4f}, {np.percentile(z_mesh, 95):.4f}; "
    f"analytic box {np.median(z_box):.4f}, {np.percentile(z_box, 95):.4f}"
)
assert om < 0.02, "a sphere went through the mesh"
