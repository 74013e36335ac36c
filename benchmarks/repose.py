"""The angle of repose of a heap poured on a plate, against rolling resistance.

    python benchmarks/repose.py [--mu-r 0 0.1 0.3] [--count 2000] [--out benchmarks/RESULTS.md]

Glass-like spheres (radius 2 mm, density 2500, e = 0.5, μ_s = μ_d = 0.5 between them and on the
floor) poured from a narrow source at 1,000 per second onto the floor of a slot 16 mm deep
(periodic along y) and 0.4 m wide, with `[integrator] rotation = true` and `rolling_friction`
μ_r (dimensionless: a resisting torque up to μ_r R_eff λ) between the spheres, then left to
settle. The floor is rough (μ = 1, μ_r = 1: the first spheres stay where they land, as on
Zhou's base of fixed spheres). The heap's angle: in bins 4 mm wide across each flank (between 15 % and 85 % of the
heap's half-width), the highest sphere; a straight line through them on each side; the mean of
the two angles to the horizontal. Zhou et al. (2001, Phys. Rev. E 64:021301) found the angle
of a sandpile of spheres rising with rolling friction, from ~20° for spheres that roll freely
to ~35–40° and beyond as rolling is resisted; without rotation (the book's point masses) a
pile stands as steep as sliding allows.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

SCENE = """[run]
t_end = {t_end}
record_every = 0.1
seed = 2
[integrator]
rotation = {rotation}
[domain]
upper = [0.4, 0.016, 0.3]
periodic = [false, true, false]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
friction_static = 0.5
friction_dynamic = 0.5
rolling_friction = {mu_r}
[domain.walls]
friction_static = 1.0
friction_dynamic = 1.0
rolling_friction = 1.0
[output]
formats = []
[[sources]]
rate = 1000
count = {count}
region = {{ lower = [0.19, 0.0, 0.2], upper = [0.21, 0.016, 0.26] }}
radius = 0.002
density = 2500
velocity = [0, 0, -0.5]
"""


def angle(rows) -> tuple[float, float]:
    """The heap's flank angles [degrees] (left, right) from its final state."""
    x = np.array([float(r["x"]) for r in rows])
    z = np.array([float(r["z"]) for r in rows])
    centre = np.median(x)
    half = 0.5 * (np.percentile(x, 99) - np.percentile(x, 1))
    out = []
    for side in (-1, 1):
        d = side * (x - centre)
        sel = (d > 0.15 * half) & (d < 0.85 * half)
        edges = np.arange(0.15 * half, 0.85 * half + 1e-9, 0.004)
        pts = [(0.5 * (a + b), z[sel & (d >= a) & (d < b)].max()) for a, b in zip(edges, edges[1:]) if (sel & (d >= a) & (d < b)).any()]
        px, pz = np.array(pts).T
        out.append(math.degrees(math.atan(-np.polyfit(px, pz, 1)[0])))
    return out[0], out[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mu-r", type=float, nargs="*", default=[0.0, 0.1, 0.3])
    ap.add_argument("--count", type=int, default=2000)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp())
    t_end = args.count / 1000 + 1.0
    cases = [("off", 0.0)] + [("on", m) for m in args.mu_r]
    lines = [
        f"## Angle of repose of a poured heap (`python benchmarks/repose.py`, {args.count} spheres of radius 2 mm, μ = 0.5)",
        "",
        "| rotation | μ_r | angle [°] (left / right / mean) | wall time [s] | steps |",
        "|---|---|---|---|---|",
    ]
    for rot, mu_r in cases:
        d = work / f"{rot}{mu_r}"
        d.mkdir()
        (d / "s.toml").write_text(SCENE.format(t_end=t_end, rotation="true" if rot == "on" else "false", mu_r=mu_r, count=args.count))
        env = dict(os.environ, RAYON_NUM_THREADS="1")
        p = subprocess.run(
            [sys.executable, "-m", "partflow", "run", str(d / "s.toml"), "--out", str(d / "out"), "-q"],
            env=env,
            capture_output=True,
            text=True,
        )
        if p.returncode != 0:
            raise SystemExit(p.stderr[-500:])
        with open(d / "out" / "final.csv") as fh:
            rows = list(csv.DictReader(fh))
        s = json.loads((d / "out" / "summary.json").read_text())
        a, b = angle(rows)
        lines.append(f"| {rot} | {mu_r:g} | {a:.1f} / {b:.1f} / {0.5 * (a + b):.1f} | {s['wall_time_s']:.1f} | {s['steps']:,} |")
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        with open(args.out, "a") as fh:
            fh.write("\n" + text)


if __name__ == "__main__":
    main()
