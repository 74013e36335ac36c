"""The dense side-by-side: a settling bed, partflow against LAMMPS (GRANULAR).

    python benchmarks/dense.py [--rounds 1] [--out benchmarks/RESULTS.md]
    python benchmarks/dense.py --beds 2197 100000 [--out benchmarks/RESULTS.md]

2,197 spheres (radius uniform in [4, 6] mm, density 2500) dropped at 0.5 m/s from the upper
part of a walled 0.25 × 0.25 × 0.4 m box under gravity, e = 0.6, μ = 0.4, no near-field,
settled for 0.4 s. LAMMPS (1 thread) with a contact stiffness that keeps impact overlaps
below 1 % of R (k_n = 3.3e6 N/m, Δt = 2e-6 s, damping for e = 0.6 at the mean mass);
partflow the same box and spheres as a generated group, the default adaptive scheme, no
array outputs, on 1 and on 2 threads. Compared: CPU time (user + system) and wall time of the
whole processes, and the settled beds (median and 95th percentile of the centres' heights),
partflow's contact solves and how many stopped at their sweep cap. Appends a section to
``--out`` (default: print it).

``--beds``: the cost per particle-step of settled beds (1 thread). 2,197 is the bed above;
a larger count is a lattice fill (face-centred cubic from the floor, radii 4–6 mm) of a box
sqrt(N / 10^5) m wide, which collapses and settles under gravity. Each bed runs to
``--settle`` s, then resumes for ``--measure`` s more; the resumed part is the one timed
(the simulation loop's wall time over particles × steps).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LAMMPS_INPUT = """units si
atom_style sphere
atom_modify map array
boundary f f f
comm_modify vel yes
region box block 0 0.25 0 0.25 0 0.4 units box
create_box 1 box
region ins block 0.006 0.244 0.006 0.244 0.156 0.394 units box
lattice sc 0.0184
create_atoms 1 region ins
displace_atoms all random 0.002 0.002 0.002 31 units box
variable d atom 0.008+0.004*random(0,1,777)
set type 1 diameter v_d
set type 1 density 2500
velocity all set 0 0 -0.5
pair_style granular
pair_coeff * * hooke 3.3e6 22360 tangential linear_history 2.4e6 0 0.4 damping mass_velocity
fix wx all wall/gran granular hooke 3.3e6 22360 tangential linear_history 2.4e6 0 0.4 damping mass_velocity xplane 0 0.25
fix wy all wall/gran granular hooke 3.3e6 22360 tangential linear_history 2.4e6 0 0.4 damping mass_velocity yplane 0 0.25
fix wz all wall/gran granular hooke 3.3e6 22360 tangential linear_history 2.4e6 0 0.4 damping mass_velocity zplane 0 0.4
fix grav all gravity 9.81 vector 0 0 -1
fix 1 all nve/sphere
neighbor 0.002 bin
neigh_modify every 1 delay 0
timestep 2e-6
run 200000
write_dump all custom final.dump id x y z radius vx vy vz
"""

SCENARIO = """[run]
t_end = 0.4
record_every = 0.01
[domain]
upper = [0.25, 0.25, 0.4]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.6
friction_static = 0.4
friction_dynamic = 0.4
[output]
formats = []
[[particles]]
count = 2197
region = { lower = [0, 0, 0.15], upper = [0.25, 0.25, 0.4] }
radius = [0.004, 0.006]
density = 2500
velocity = [0, 0, -0.5]
velocity_spread = 0.05
"""


def timed(cmd, env=None, cwd=None):
    """(wall s, CPU s of the child: user + system)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise RuntimeError(f"{cmd[0]} failed: {p.stderr[-400:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def max_overlap(xyz, r) -> float:
    """Largest overlap of two spheres over the smaller radius (0 when none touch)."""
    import numpy as np

    xyz, r = np.asarray(xyz), np.asarray(r)
    d = np.sqrt(((xyz[:, None, :] - xyz[None, :, :]) ** 2).sum(-1))
    ov = (r[:, None] + r[None, :] - d) / np.minimum(r[:, None], r[None, :])
    np.fill_diagonal(ov, -1.0)
    return max(float(ov.max()), 0.0)


def heights(z):
    z = sorted(z)
    return statistics.median(z), z[int(0.95 * (len(z) - 1))]


def run_lammps(work: Path):
    d = work / "lmp"
    d.mkdir()
    (d / "in.dense").write_text(LAMMPS_INPUT)
    wall, cpu = timed(["lmp", "-in", "in.dense", "-log", "log.lammps", "-screen", "none"], dict(os.environ, OMP_NUM_THREADS="1"), d)
    rows = (d / "final.dump").read_text().splitlines()
    k = rows.index(next(r for r in rows if r.startswith("ITEM: ATOMS")))
    atoms = [[float(x) for x in r.split()[1:8]] for r in rows[k + 1 :]]
    z = [a[2] for a in atoms]
    ov = max_overlap([a[:3] for a in atoms], [a[3] for a in atoms])
    speed = statistics.median((a[4] ** 2 + a[5] ** 2 + a[6] ** 2) ** 0.5 for a in atoms)
    return {"wall": wall, "cpu": cpu, "n": len(z), "heights": heights(z), "overlap": ov, "speed": speed}


def run_partflow(work: Path, threads: int):
    d = work / f"pf{threads}"
    d.mkdir()
    (d / "s.toml").write_text(SCENARIO)
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    wall, cpu = timed([sys.executable, "-m", "partflow", "run", str(d / "s.toml"), "--out", str(d / "out"), "-q"], env)
    s = json.loads((d / "out" / "summary.json").read_text())
    import csv

    with open(d / "out" / "final.csv") as fh:
        rows = list(csv.DictReader(fh))
    z = [float(r["z"]) for r in rows]
    ov = max_overlap([[float(r[k]) for k in "xyz"] for r in rows], [float(r["radius"]) for r in rows])
    speed = statistics.median(sum(float(r[k]) ** 2 for k in ("vx", "vy", "vz")) ** 0.5 for r in rows)
    return {
        "overlap": ov,
        "speed": speed,
        "wall": wall,
        "cpu": cpu,
        "loop": s["wall_time_s"],
        "n": len(z),
        "heights": heights(z),
        "steps": s["steps"],
        "iterations": s["mean_iterations"],
        "solves": s.get("contact_solves"),
        "capped": s.get("contact_solves_capped"),
        "sweeps": s.get("contact_sweeps_per_solve"),
        "stages": s["stage_s"],
    }


BED = """[run]
t_end = {t_end}
record_every = {t_end}
[domain]
upper = [{w}, {w}, 0.3]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.6
friction_static = 0.4
friction_dynamic = 0.4
[output]
formats = []
[[particles]]
count = {n}
arrangement = "lattice"
region = {{ lower = [0, 0, 0], upper = [{w}, {w}, 0.3] }}
radius = [0.004, 0.006]
density = 2500
"""


def settled_cost(work: Path, n: int, t_settle: float, t_measure: float) -> dict:
    """Settle a bed of n spheres to t_settle, resume it for t_measure; the resumed part's cost."""
    d = work / f"bed{n}"
    d.mkdir()
    if n == 2197:
        text = SCENARIO.replace("t_end = 0.4", f"t_end = {t_settle}")
    else:
        text = BED.format(n=n, w=round((n / 1e5) ** 0.5, 6), t_end=t_settle)
    (d / "s.toml").write_text(text)
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    out = d / "out"
    subprocess.run([sys.executable, "-m", "partflow", "run", str(d / "s.toml"), "--out", str(out), "-q"], env=env, check=True)
    s0 = json.loads((out / "summary.json").read_text())
    subprocess.run([sys.executable, "-m", "partflow", "resume", str(out), "--t-end", str(t_settle + t_measure), "-q"], env=env, check=True)
    s1 = json.loads((out / "summary.json").read_text())
    steps = s1["steps"] - s0["steps"]
    solves = s1["contact_solves"] - s0["contact_solves"]
    sweeps = s1["contact_sweeps_per_solve"] * s1["contact_solves"] - s0["contact_sweeps_per_solve"] * s0["contact_solves"]
    loop = s1["wall_time_s"] - s0["wall_time_s"]
    return {
        "n": n,
        "settle_loop": s0["wall_time_s"],
        "settle_capped": (s0["contact_solves_capped"], s0["contact_solves"]),
        "steps": steps,
        "loop": loop,
        "ns": 1e9 * loop / (n * steps),
        "capped": (s1["contact_solves_capped"] - s0["contact_solves_capped"], solves),
        "sweeps": sweeps / max(solves, 1),
        "iterations": (s1["mean_iterations"] * s1["steps"] - s0["mean_iterations"] * s0["steps"]) / steps,
    }


def beds(args):
    work = Path(tempfile.mkdtemp())
    rows = [settled_cost(work, n, args.settle, args.measure) for n in args.beds]
    base = rows[0]["ns"]
    lines = [
        f"## Settled beds, cost per particle-step (`python benchmarks/dense.py --beds {' '.join(map(str, args.beds))}`, 1 thread)",
        "",
        f"Each bed settles to t = {args.settle:g} s, then resumes for {args.measure:g} s; the resumed part is timed.",
        "",
        "| spheres | settling: loop [s], solves at the cap | settled: steps | loop [s] | ns per particle-step | × the first | iterations per step | sweeps per solve | solves at the cap |",  # noqa: E501
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n']:,} | {r['settle_loop']:.1f}, {r['settle_capped'][0]:,} of {r['settle_capped'][1]:,} | {r['steps']:,} | {r['loop']:.2f} | "
            f"{r['ns']:.0f} | {r['ns'] / base:.2f} | {r['iterations']:.2f} | {r['sweeps']:.1f} | {r['capped'][0]:,} of {r['capped'][1]:,} |"
        )
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--beds", type=int, nargs="*", help="settled beds' cost per particle-step instead (sphere counts)")
    ap.add_argument("--settle", type=float, default=0.3)
    ap.add_argument("--measure", type=float, default=0.05)
    args = ap.parse_args()
    text = beds(args) if args.beds else side_by_side(args.rounds)
    if args.out:
        with open(args.out, "a") as fh:
            fh.write("\n" + text)
    print(text)


def side_by_side(rounds: int) -> str:
    """The dense side-by-side in `rounds` rounds, as a RESULTS.md section."""
    work = Path(tempfile.mkdtemp())
    have_lmp = shutil.which("lmp") is not None
    res = {"lmp": [], "pf1": [], "pf2": []}
    for r in range(rounds):
        w = work / f"r{r}"
        w.mkdir()
        if have_lmp:
            res["lmp"].append(run_lammps(w))
        for t in (1, 2) if r % 2 == 0 else (2, 1):
            res[f"pf{t}"].append(run_partflow(w, t))
    med = lambda runs, k: statistics.median(x[k] for x in runs)  # noqa: E731
    p1, p2 = res["pf1"], res["pf2"]
    lines = [
        f"## Dense side-by-side: a settling bed of 2,197 spheres (`python benchmarks/dense.py`, {rounds} round(s))",
        "",
        "| run | CPU [s] | wall [s] | bed: median / 95th percentile height [m] | largest overlap / R | median speed [m/s] | steps | iterations per step | contact solves (at the cap) | sweeps per solve |",  # noqa: E501
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    if res["lmp"]:
        lm = res["lmp"]
        h = lm[-1]["heights"]
        lines.append(
            f"| LAMMPS, 1 thread, Δt = 2e-6 | {med(lm, 'cpu'):.2f} | {med(lm, 'wall'):.2f} | {h[0]:.4f} / {h[1]:.4f} | "
            f"{lm[-1]['overlap']:.4f} | {lm[-1]['speed']:.1e} | 200,000 | | | |"
        )
    for name, runs in (("partflow, 1 thread", p1), ("partflow, 2 threads", p2)):
        x = runs[-1]
        lines.append(
            f"| {name} | {med(runs, 'cpu'):.2f} | {med(runs, 'wall'):.2f} | {x['heights'][0]:.4f} / {x['heights'][1]:.4f} | "
            f"{x['overlap']:.4f} | {x['speed']:.1e} | {x['steps']:,} | "
            f"{x['iterations']:.2f} | {x['solves']:,} ({x['capped']:,}) | {x['sweeps']:.1f} |"
        )
    lines.append("")
    if res["lmp"]:
        lines.append(f"CPU time, LAMMPS / partflow (1 thread): {med(res['lmp'], 'cpu') / med(p1, 'cpu'):.2f}×. ")
    lines.append(
        f"Two threads against one, wall: {med(p1, 'wall') / med(p2, 'wall'):.2f}× (simulation loop {med(p1, 'loop') / med(p2, 'loop'):.2f}×). "
        f"partflow stages, 1 thread [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in p1[-1]["stages"].items()) + "."
    )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
