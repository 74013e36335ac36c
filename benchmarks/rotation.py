"""What rotation costs and what it changes, side by side in one run.

    python benchmarks/rotation.py [--rounds 3] [--lammps] [--out benchmarks/RESULTS.md]

The benchmark gas (benchmarks/run.py: 15,625 frictional spheres at volume fraction 0.3, periodic, explicit, 1 thread)
and the dense settling bed (benchmarks/dense.py: 2,197 spheres, μ = 0.4, 1 thread), each with
`[integrator] rotation` off and on, interleaved over `--rounds` rounds: the simulation loop's
wall time (summary.json's wall_time_s, median) and its ratio, and on the bed the contact sweeps
per solve and the settled heights. The bed runs with seeds 0 .. `--seeds` − 1 (default 4): a
settling bed is chaotic, so that a change at round-off moves one seed's steps by ~4 % and its
contact updates by ~13 %, and its cost is the sum over the seeds (steps, sweeps and updates:
their mean; heights: seed 0's). With `--lammps`, the bed also against LAMMPS (whose input
integrates rotation, `fix nve/sphere`): median and 95th-percentile heights. Appends a section
to `--out` (default: print it).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import dense  # noqa: E402
from run import SCENARIO as GAS  # noqa: E402


def rotating(text: str, on: bool) -> str:
    """The scenario with `[integrator] rotation` set (a table added where there is none)."""
    flag = "true" if on else "false"
    if "[integrator]" in text:
        return text.replace("[integrator]", f"[integrator]\nrotation = {flag}", 1)
    return text.replace("[domain]", f"[integrator]\nrotation = {flag}\n[domain]", 1)


def run(work: Path, name: str, text: str) -> dict:
    d = work / name
    d.mkdir()
    (d / "s.toml").write_text(text)
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "partflow", "run", str(d / "s.toml"), "--out", str(d / "out"), "-q"]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-400:])
    s = json.loads((d / "out" / "summary.json").read_text())
    with open(d / "out" / "final.csv") as fh:
        z = [float(r["z"]) for r in csv.DictReader(fh)]
    return {
        "loop": s["wall_time_s"],
        "sweeps": s.get("contact_sweeps_per_solve"),
        "updates": s.get("contact_updates_per_solve", float("nan")),
        "steps": s["steps"],
        "heights": dense.heights(z),
    }


def seeded(text: str, seed: int) -> str:
    """The scenario with `[run] seed` set."""
    return text.replace("[run]", f"[run]\nseed = {seed}", 1)


def summed(runs: list[dict]) -> dict:
    """One bed round over the seeds: loop times summed, counts averaged, seed 0's heights."""
    mean = lambda k: statistics.fmean(x[k] for x in runs)  # noqa: E731
    return {
        "loop": sum(x["loop"] for x in runs),
        "sweeps": mean("sweeps"),
        "updates": mean("updates"),
        "steps": round(mean("steps")),
        "heights": runs[0]["heights"],
        "each": [x["loop"] for x in runs],
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--lammps", action="store_true")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp())
    gas = GAS.format(
        t_end=0.5, L=round((15625 / 0.3 * 4 / 3 * 3.141592653589793 * 0.125) ** (1 / 3), 6), n=15625
    )  # volume fraction 0.3, as run.py
    res = {k: [] for k in ("gas off", "gas on", "bed off", "bed on")}
    for r in range(args.rounds):
        order = (False, True) if r % 2 == 0 else (True, False)
        for on in order:
            tag = "on" if on else "off"
            res[f"gas {tag}"].append(run(work, f"gas{r}{tag}", rotating(gas, on)))
            beds = [run(work, f"bed{r}{tag}s{k}", seeded(rotating(dense.SCENARIO, on), k)) for k in range(args.seeds)]
            res[f"bed {tag}"].append(summed(beds))
    med = lambda k: statistics.median(x["loop"] for x in res[k])  # noqa: E731
    lines = [
        f"## Rotation: cost and effect (`python benchmarks/rotation.py`, {args.rounds} rounds, bed over {args.seeds} seeds, 1 thread)",
        "",
        "| scene | loop, off [s] | loop, on [s] | on / off | steps off / on | sweeps per solve off / on | contact updates per solve off / on | heights off: median / 95 % [m] | on |",  # noqa: E501
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for scene in ("gas", "bed"):
        off, on = res[f"{scene} off"][-1], res[f"{scene} on"][-1]
        lines.append(
            f"| {scene} | {med(scene + ' off'):.3f} | {med(scene + ' on'):.3f} | {med(scene + ' on') / med(scene + ' off'):.2f}× | "
            f"{off['steps']:,} / {on['steps']:,} | {off['sweeps']:.2f} / {on['sweeps']:.2f} | {off['updates']:.0f} / {on['updates']:.0f} | "
            f"{off['heights'][0]:.4f} / {off['heights'][1]:.4f} | {on['heights'][0]:.4f} / {on['heights'][1]:.4f} |"
        )
    each = zip(*(x["each"] for x in res["bed off"]), strict=True), zip(*(x["each"] for x in res["bed on"]), strict=True)
    per_seed = [statistics.median(b) / statistics.median(a) for a, b in zip(*each, strict=True)]
    lines += ["", "Bed, on / off per seed (medians over the rounds): " + ", ".join(f"{x:.2f}×" for x in per_seed) + "."]
    if args.lammps and shutil.which("lmp"):
        lm = dense.run_lammps(work)
        on = res["bed on"][-1]["heights"]
        h = lm["heights"]
        lines += [
            "",
            f"LAMMPS (fix nve/sphere, rotating) bed: median / 95 % height {h[0]:.4f} / {h[1]:.4f} m; partflow with rotation "
            f"{on[0] / h[0] - 1:+.1%} / {on[1] / h[1] - 1:+.1%}, without {res['bed off'][-1]['heights'][0] / h[0] - 1:+.1%} / "
            f"{res['bed off'][-1]['heights'][1] / h[1] - 1:+.1%}.",
        ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        with open(args.out, "a") as fh:
            fh.write("\n" + text)
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
