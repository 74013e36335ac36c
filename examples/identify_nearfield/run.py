"""Recover near-field parameters from a synthetic target.

    python examples/identify_nearfield/run.py [--smoke] [--scheduler ADDRESS]

Makes the target with `partflow run` at known alpha1, alpha2, then runs `partflow identify`
and compares. --smoke runs a tiny genetic algorithm (CI runs it).
"""

import argparse
import csv
import subprocess
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).parent
TRUTH = {"nearfield.alpha1": 6e-4, "nearfield.alpha2": 1.8e-5}

p = argparse.ArgumentParser()
p.add_argument("--smoke", action="store_true")
p.add_argument("--scheduler")
p.add_argument("--out", default=str(HERE / "out"))
a = p.parse_args()
sets = [x for k, v in TRUTH.items() for x in ("--set", f"{k}={v}")]
subprocess.run([sys.executable, "-m", "partflow", "run", str(HERE / "base.toml"), "--out", str(HERE / "target"), "-q", *sets], check=True)
problem = HERE / "problem.toml"
if a.smoke:
    text = (
        problem.read_text()
        .replace("population = 40", "population = 6")
        .replace("parents = 8", "parents = 2")
        .replace("children = 8", "children = 2")
        .replace("generations = 40", "generations = 2")
    )
    problem = HERE / "problem-smoke.toml"
    problem.write_text(text)
cmd = [sys.executable, "-m", "partflow", "identify", str(problem), "--out", a.out]
if a.scheduler:
    cmd += ["--scheduler", a.scheduler]
subprocess.run(cmd, check=True)
best = tomllib.loads((Path(a.out) / "best.toml").read_text())
for k, truth in TRUTH.items():
    sec, key = k.split(".")
    got = best[sec][key]
    print(f"{k}: recovered {got:.4g}, truth {truth:.4g} ({100 * (got - truth) / truth:+.1f}%)")
with open(Path(a.out) / "generations.csv") as fh:
    costs = [float(r["best_cost"]) for r in csv.DictReader(fh)]
assert all(b <= c for c, b in zip(costs, costs[1:])), "best cost increased"
