"""partflow against LAMMPS (GRANULAR) on the same granular gas, plus a scaling sweep, plus
the dense side-by-side of benchmarks/dense.py (a settling bed).

    python benchmarks/run.py [--sizes 30 60] [--repeats 3] [--sweep 10000 100000 1000000] [--dense-rounds 1]

Builds nothing by hand: partflow is the installed package (`pip install .`), LAMMPS the
Debian `lmp` binary if present. Whole processes are timed (start-up and particle generation
included) by a monotonic clock around the child, run under /usr/bin/time for its peak
memory. The side-by-side runs in rounds (LAMMPS, partflow on 1 and 2 threads, partflow's
serial floor), so that the runs compared see the machine at the same speed. Writes
benchmarks/RESULTS.md and benchmarks/cost_per_particle_step.png.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

LAMMPS_INPUT = """units lj
atom_style sphere
boundary p p p
newton off
comm_modify vel yes
region box block 0 ${L} 0 ${L} 0 ${L}
create_box 1 box
lattice sc 0.573
create_atoms 1 box
set type 1 diameter 1.0 density 1.909859
velocity all create 1.0 4928459 loop geom
pair_style gran/hooke/history 2000.0 NULL 50.0 NULL 0.5 0
pair_coeff * *
neighbor 0.2 bin
neigh_modify every 1 delay 0
timestep 0.0001
fix 1 all nve/sphere
run ${steps}
"""

#: Runs per round of each size below the largest in the sweep (their median is the round's).
SWEEP_SMALL = 3

SCENARIO = """[run]
t_end = {t_end}
record_every = {t_end}
seed = 1
[integrator]
scheme = "explicit"
adaptive = false
dt = 1e-4
[domain]
upper = [{L}, {L}, {L}]
periodic = [true, true, true]
[contact]
restitution = 0.5
friction_static = 0.5
friction_dynamic = 0.5
[output]
formats = []
checkpoint_every = {t_end}
[[particles]]
count = {n}
radius = 0.5
density = 1.909859
velocity_spread = 1.0
"""


def timed(cmd, env=None, cwd=None):
    """Runs a whole process under /usr/bin/time; returns (wall s, peak RSS kB, stdout)."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as tf:
        t0 = time.perf_counter()
        p = subprocess.run(["/usr/bin/time", "-f", "%e %M", "-o", tf.name, *cmd], capture_output=True, text=True, env=env, cwd=cwd)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"{cmd[0]} failed: {p.stderr[-400:]}")
        rss = tf.read().split()[-1]
    # (wall from a monotonic clock around the child: /usr/bin/time's %e has 10 ms steps)
    return wall, int(rss), p.stdout


def run_partflow(n, L, steps, threads, work):
    d = Path(work) / f"pf-{n}-{threads}"
    d.mkdir(parents=True, exist_ok=True)
    sc = d / "scene.toml"
    sc.write_text(SCENARIO.format(t_end=round(steps * 1e-4, 10), L=L, n=n))
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    wall, rss, _ = timed([sys.executable, "-m", "partflow", "run", str(sc), "--out", str(d / "out"), "-q"], env=env)
    s = json.loads((d / "out" / "summary.json").read_text())
    return {"wall": wall, "rss_kb": rss, "sim_wall": s["wall_time_s"], "steps": s["steps"], "stages": s["stage_s"]}


def run_partflow_adaptive(n, L, t_end, work, fixed: bool, dt_max: float = 0.008):
    """The same gas under the adaptive φ-scheme (or the fixed explicit step, as reference),
    recording the kinetic energy every t_end/20; returns timings and the cooling curve."""
    d = Path(work) / f"pf-adapt-{n}-{fixed}"
    d.mkdir(parents=True, exist_ok=True)
    text = SCENARIO.format(t_end=t_end, L=L, n=n).replace(f"record_every = {t_end}", f"record_every = {t_end / 20}")
    if not fixed:
        text = text.replace(
            'scheme = "explicit"\nadaptive = false\ndt = 1e-4', f'scheme = "trapezoidal"\nadaptive = true\ndt = 1e-4\ndt_max = {dt_max}'
        )
    (d / "scene.toml").write_text(text)
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    wall, rss, _ = timed([sys.executable, "-m", "partflow", "run", str(d / "scene.toml"), "--out", str(d / "out"), "-q"], env=env)
    s = json.loads((d / "out" / "summary.json").read_text())
    import csv

    with open(d / "out" / "series.csv") as fh:
        ke = [float(r["kinetic_energy"]) for r in csv.DictReader(fh)]
    return {"wall": wall, "sim_wall": s["wall_time_s"], "steps": s["steps"], "ke": ke}


def run_lammps(L, steps, work):
    d = Path(work) / f"lmp-{L}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "in.bench").write_text(LAMMPS_INPUT)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    wall, rss, _ = timed(
        ["lmp", "-in", "in.bench", "-var", "L", str(L), "-var", "steps", str(steps), "-log", "log.lammps", "-screen", "none"],
        env=env,
        cwd=d,
    )
    log = (d / "log.lammps").read_text()
    m = re.search(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms", log)
    return {"wall": wall, "rss_kb": rss, "loop": float(m.group(1)), "atoms": int(m.group(3))}


def run_floor(L, work):
    """The serial floor of a whole `partflow run`: the interpreter's start, the imports, the
    scenario's validation, set-up, one step and the writes, on the same box with one
    particle."""
    d = Path(work) / f"pf-floor-{L}"
    d.mkdir(parents=True, exist_ok=True)
    sc = d / "scene.toml"
    sc.write_text(SCENARIO.format(t_end=1e-4, L=L, n=1))
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    wall, rss, _ = timed([sys.executable, "-m", "partflow", "run", str(sc), "--out", str(d / "out"), "-q"], env=env)
    return {"wall": wall, "rss_kb": rss}


def median_runs(f, repeats):
    runs = [f() for _ in range(repeats)]
    key = sorted(runs, key=lambda r: r["wall"])[len(runs) // 2]
    return key, runs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="*", default=[30, 60], help="box edges L (15,625 and 125,000 particles)")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sweep", type=int, nargs="*", default=[10_000, 100_000, 1_000_000], help="particle counts of the scaling sweep")
    ap.add_argument(
        "--sweep-steps",
        type=int,
        default=1000,
        help="steps at every size (the same physical time), in --repeats rounds; sizes below the largest take the median of 3 runs per round",
    )
    ap.add_argument("--adaptive-t-end", type=float, default=1.0, help="physical time of the adaptive-scheme comparison (15,625 particles)")
    ap.add_argument(
        "--dt-max",
        type=float,
        default=0.008,
        help="largest step of the adaptive run (0.01 reaches 2.0 %% from the fixed-step cooling curve, 0.007 1.4 %%)",
    )
    ap.add_argument("--dense-rounds", type=int, default=1, help="rounds of the dense side-by-side (benchmarks/dense.py; 0: skip it)")
    args = ap.parse_args()
    have_lammps = shutil.which("lmp") is not None
    work = tempfile.mkdtemp(prefix="partflow-bench-")
    rows = []
    for L in args.sizes:
        n = round(L * 0.573 ** (1 / 3)) ** 3
        entry = {"L": L, "n": n}
        # in rounds (LAMMPS, 1 thread, 2 threads, serial floor): the machine's speed drifts
        # by tens of per cent within minutes, and the runs of one round see the same speed;
        # the 2-thread gain is also taken round by round (median of the rounds' ratios)
        runs = {k: [] for k in ("lammps", "partflow_1", "partflow_2", "floor")}
        for k in range(args.repeats):
            if have_lammps:
                runs["lammps"].append(run_lammps(L, args.steps, work))
            # (1 thread first in even rounds, 2 threads first in odd ones: what the order does
            # to the machine cancels in the median)
            for t in (1, 2) if k % 2 == 0 else (2, 1):
                runs[f"partflow_{t}"].append(run_partflow(n, L, args.steps, t, work))
            runs["floor"].append(run_floor(L, work))
        for k, v in runs.items():
            if v:
                entry[k] = sorted(v, key=lambda r: r["wall"])[len(v) // 2]
        entry["paired_2t"] = statistics.median(a["wall"] / b["wall"] for a, b in zip(runs["partflow_1"], runs["partflow_2"]))
        entry["paired_2t_loop"] = statistics.median(a["sim_wall"] / b["sim_wall"] for a, b in zip(runs["partflow_1"], runs["partflow_2"]))
        entry["rounds_2t"] = [
            (a["wall"] / b["wall"], a["sim_wall"] / b["sim_wall"]) for a, b in zip(runs["partflow_1"], runs["partflow_2"])
        ]
        rows.append(entry)
        print(json.dumps(entry), flush=True)
    # The sweep in rounds too (every size once per round, the short small-size runs three
    # times and their median), its ratios to the smallest size taken round by round: the
    # machine's speed drifts between minutes, and the largest run alone takes ~20 s
    per_round = {n: [] for n in args.sweep}
    for _ in range(args.repeats):
        for n in args.sweep:
            L = (n / 0.3 * 4 / 3 * 3.141592653589793 * 0.125) ** (1 / 3)  # volume fraction 0.3
            # the same steps (the same physical time: the gas cools) at every size; a 0.1 s run
            # at 10^4 scatters by ±20 % alone
            reps = 1 if n == max(args.sweep) else SWEEP_SMALL
            runs = sorted((run_partflow(n, round(L, 6), args.sweep_steps, 1, work) for _ in range(reps)), key=lambda r: r["sim_wall"])
            r = runs[len(runs) // 2]
            r["n"] = n
            r["ns_per_particle_step"] = 1e9 * r["sim_wall"] / (n * r["steps"])
            r["bytes_per_particle"] = 1024 * r["rss_kb"] / n
            per_round[n].append(r)
            print(json.dumps(r), flush=True)
    sweep = []
    small = per_round[args.sweep[0]]
    for n in args.sweep:
        rs = per_round[n]
        r = dict(sorted(rs, key=lambda r: r["sim_wall"])[len(rs) // 2])
        r["relative"] = statistics.median(a["ns_per_particle_step"] / b["ns_per_particle_step"] for a, b in zip(rs, small))
        r["rounds"] = [x["ns_per_particle_step"] for x in rs]
        sweep.append(r)
    adaptive = None
    if args.adaptive_t_end > 0:
        L, n = 30, 15625
        steps = round(args.adaptive_t_end / 1e-4)
        # (medians of --repeats: a single 0.5 s run scatters by ±20 % here)
        adaptive = {
            "t_end": args.adaptive_t_end,
            "lammps": median_runs(lambda: run_lammps(L, steps, work), args.repeats)[0] if have_lammps else None,
            "adaptive": median_runs(
                lambda: run_partflow_adaptive(n, L, args.adaptive_t_end, work, fixed=False, dt_max=args.dt_max), args.repeats
            )[0],
            "fixed": run_partflow_adaptive(n, L, args.adaptive_t_end, work, fixed=True),
        }
        print(json.dumps({k: v for k, v in adaptive.items() if k != "fixed"}), flush=True)
    sys.path.insert(0, str(HERE))
    import dense

    extra = dense.side_by_side(args.dense_rounds) if args.dense_rounds > 0 else ""
    write_results(rows, sweep, args, have_lammps, adaptive, extra)
    shutil.rmtree(work, ignore_errors=True)


def write_results(rows, sweep, args, have_lammps, adaptive=None, extra=""):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import partflow

    lmp_version = (
        subprocess.run(["lmp", "-h"], capture_output=True, text=True).stdout.split("\n")[1].strip() if have_lammps else "not installed"
    )
    out = [
        "# Benchmarks",
        "",
        "Produced by `python benchmarks/run.py` "
        f"(`--repeats {args.repeats} --steps {args.steps}`); whole processes, start-up and particle generation included, "
        "median of the repeats. Machine: " + f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, partflow {partflow.__version__}, LAMMPS: {lmp_version}.",
        "",
        "## Side by side: granular gas, volume fraction 0.3, fixed Δt = 1e-4",
        "",
        "| particles | LAMMPS 1 thread [s] | partflow 1 thread [s] | partflow 2 threads [s] | ratio LAMMPS/partflow (1 t) | 2 t vs 1 t, whole process | 2 t vs 1 t, simulation loop | peak RSS LAMMPS / partflow [MB] |",  # noqa: E501 (a table row)
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in rows:
        p1, p2 = e["partflow_1"], e["partflow_2"]
        lm = e.get("lammps")
        lm_wall = f"{lm['wall']:.2f}" if lm else "–"
        ratio = f"{lm['wall'] / p1['wall']:.3f}" if lm else "–"
        rss = f"{lm['rss_kb'] / 1024:.0f}" if lm else "–"
        out.append(
            f"| {e['n']:,} | {lm_wall} | {p1['wall']:.2f} | {p2['wall']:.2f} | {ratio} | {e['paired_2t']:.2f}× | {e['paired_2t_loop']:.2f}× | {rss} / {p1['rss_kb'] / 1024:.0f} |"  # noqa: E501 (a table row)
        )
    out += [
        "",
        "Walls are medians over the rounds; the 2-thread gains are medians of the rounds' ratios (each round runs "
        "LAMMPS, partflow on 1 and on 2 threads, the order of those two alternating from round to round, and the serial floor). "
        "The rounds' 2-thread gains, whole process (loop): "
        + "; ".join(f"{e['n']:,}: " + ", ".join(f"{w:.2f} ({lp:.2f})" for w, lp in e["rounds_2t"]) for e in rows)
        + ".",
    ]
    out += [
        "",
        "Serial floor (the same `partflow run` with one particle and one step: interpreter start, imports, validation, "
        "set-up, writes) and the most two threads could give the whole process if everything else halved "
        "(floor + (1-thread wall − floor) / 2): "
        + "; ".join(
            f"{e['n']:,}: floor {e['floor']['wall']:.2f} s, ceiling {e['partflow_1']['wall'] / (e['floor']['wall'] + (e['partflow_1']['wall'] - e['floor']['wall']) / 2):.2f}×"  # noqa: E501 (a table row)
            for e in rows
            if "floor" in e
        )
        + ".",
    ]
    out += [
        "",
        "Particle-steps per second (whole process): "
        + "; ".join(
            f"{e['n']:,}: LAMMPS {e['n'] * args.steps / e['lammps']['wall']:.3g}, partflow {e['n'] * args.steps / e['partflow_1']['wall']:.3g} (1 t), {e['n'] * args.steps / e['partflow_2']['wall']:.3g} (2 t)"  # noqa: E501 (a table row)
            if "lammps" in e
            else f"{e['n']:,}: partflow {e['n'] * args.steps / e['partflow_1']['wall']:.3g} (1 t)"
            for e in rows
        )
        + ".",
        "",
        "Simulation loop alone (partflow's `wall_time_s`, 1 thread): "
        + "; ".join(
            f"{e['n']:,}: {e['partflow_1']['sim_wall']:.2f} s, {1e9 * e['partflow_1']['sim_wall'] / (e['n'] * args.steps):.1f} ns per particle-step"
            for e in rows
        )
        + ".",
        "",
        "partflow stage seconds (1 thread): "
        + "; ".join(f"{e['n']:,}: " + ", ".join(f"{k} {v:.2f}" for k, v in e["partflow_1"]["stages"].items()) for e in rows)
        + ".",
        "",
        f"## Scaling sweep (partflow, 1 thread, same gas, {args.sweep_steps} steps; {args.repeats} rounds, each size once per round, the sizes below the largest as the median of {SWEEP_SMALL} runs)",  # noqa: E501 (a table row)
        "",
        "| particles | ns per particle-step (simulation loop), median | the rounds | relative to the smallest (median of the rounds' ratios) | peak RSS of the whole process [bytes/particle] |",  # noqa: E501 (a table row)
        "|---|---|---|---|---|",
    ]
    for r in sweep:
        out.append(
            f"| {r['n']:,} | {r['ns_per_particle_step']:.1f} | {', '.join(f'{x:.1f}' for x in r['rounds'])} | {r['relative']:.2f} | {r['bytes_per_particle']:.0f} |"  # noqa: E501 (a table row)
        )
    if adaptive:
        a, f, lm = adaptive["adaptive"], adaptive["fixed"], adaptive["lammps"]
        dev = max(abs(x - y) / y for x, y in zip(a["ke"], f["ke"]))
        T = adaptive["t_end"]
        out += [
            "",
            f"## Adaptive φ-scheme: the same gas (15,625 particles) to t = {T:g} (LAMMPS and adaptive partflow: median of {args.repeats} runs)",
            "",
            "| run | steps | whole process [s] | physical time per wall second |",
            "|---|---|---|---|",
        ]
        if lm:
            out.append(f"| LAMMPS, Δt = 1e-4 | {round(T / 1e-4)} | {lm['wall']:.2f} | {T / lm['wall']:.3g} |")
        out.append(f"| partflow explicit, Δt = 1e-4 | {f['steps']} | {f['wall']:.2f} | {T / f['wall']:.3g} |")
        out.append(f"| partflow trapezoidal, adaptive (dt_max = {args.dt_max:g}) | {a['steps']} | {a['wall']:.2f} | {T / a['wall']:.3g} |")
        out += [
            "",
            f"Kinetic energy (cooling curve, 21 points) of the adaptive run against the fixed-step run: largest relative deviation {100 * dev:.2f} %; "
            f"the gas cools to {f['ke'][-1] / f['ke'][0]:.3f} of its initial kinetic energy."
            + (f" Physical time per wall second, adaptive partflow / LAMMPS: {lm['wall'] / a['wall']:.2f}×." if lm else ""),
        ]
    if extra:
        out += ["", extra.rstrip("\n")]
    (HERE / "RESULTS.md").write_text("\n".join(out) + "\n\n![cost per particle-step](cost_per_particle_step.png)\n")
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.semilogx([r["n"] for r in sweep], [r["ns_per_particle_step"] for r in sweep], "o-")
    ax.set_xlabel("particles")
    ax.set_ylabel("ns per particle-step")
    ax.set_ylim(bottom=0)
    fig.tight_layout()
    fig.savefig(HERE / "cost_per_particle_step.png", dpi=120)


if __name__ == "__main__":
    main()
