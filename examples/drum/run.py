"""A rotating drum: the bed's dynamic angle of repose.

    python examples/drum/run.py [--smoke] [--out DIR]

Runs drum.toml with `partflow run` (snapshot.png shows the bed in the drum, seen along its
axis) and measures the angle of the bed's free surface: in each of 12 bins across the drum
the highest sphere, a straight line through them, its angle to the horizontal. With ω > 0
about +y the drum's material moves up on the −x side (ω × r), so the surface rises towards
−x. --smoke: a short run (CI runs it).
"""

import argparse
import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
p = argparse.ArgumentParser()
p.add_argument("--smoke", action="store_true")
p.add_argument("--out", default=str(HERE / "out"))
a = p.parse_args()
sets = ["--set", "run.t_end=0.1", "--set", "particles[0].count=300", "--set", 'output.formats=["plots"]'] if a.smoke else []
subprocess.run([sys.executable, "-m", "partflow", "run", str(HERE / "drum.toml"), "--out", a.out, "-q", *sets], check=True)

with open(Path(a.out) / "final.csv") as fh:
    rows = list(csv.DictReader(fh))
x = np.array([float(r["x"]) for r in rows])
z = np.array([float(r["z"]) for r in rows])
# the surface: the highest centre in each bin across the bed's width
lo, hi = np.percentile(x, 5), np.percentile(x, 95)
edges = np.linspace(lo, hi, 13)
top = [(0.5 * (a0 + a1), z[(x >= a0) & (x < a1)].max()) for a0, a1 in zip(edges, edges[1:]) if ((x >= a0) & (x < a1)).any()]
bx, bz = np.array(top).T
slope = np.polyfit(bx, bz, 1)[0]
print(f"{len(x)} spheres; the bed's surface is inclined at {math.degrees(math.atan(-slope)):.1f}° (rising towards −x)")
