"""Do two builds give the same physics where their results may differ bit for bit? The
settled bed's heights, the built-in pour's heights and a hopper's discharge rate over seeds.

    python benchmarks/seeds.py A_DIR B_DIR [--seeds 4] [--out FILE]

A_DIR and B_DIR each hold an importable ``partflow`` package with its compiled ``_core`` (as
for ``benchmarks/same_results.py``). For a change of a numerical tolerance (the contact
sweeps' velocity floor): each scene runs with seeds 0 .. N−1 with each build (2 threads, no
array outputs); the table gives each build's mean and the seeds' spread (max − min) of the
median and 95th-percentile heights of the centres [m], the largest sphere–sphere overlap of
the last frame over the smaller radius, the hopper's steady discharge rate [g/s] (fitted as
examples/hopper/run.py does), the contact updates and the simulation loop's time. A change
is within the physics' own scatter when the means differ by less than the seeds' spread.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from dense import SCENARIO as DENSE  # noqa: E402
from dense import max_overlap  # noqa: E402

ROOT = HERE.parent


def run(pkg: Path, work: Path, text: str | None, seed: int) -> Path:
    d = Path(tempfile.mkdtemp(dir=work))
    args = ["run"]
    if text is not None:
        (d / "s.toml").write_text(text)
        args.append(str(d / "s.toml"))
    env = dict(os.environ, PYTHONPATH=str(pkg), RAYON_NUM_THREADS="2")
    sets = ["--set", "output.formats=[]", "--set", f"run.seed={seed}"]
    p = subprocess.run(
        [sys.executable, "-m", "partflow", *args, "--out", str(d / "out"), "-q", *sets], env=env, capture_output=True, text=True
    )
    if p.returncode != 0:
        raise RuntimeError(f"{pkg}: {p.stderr[-600:]}")
    return d / "out"


def measures(out: Path, hopper: bool) -> dict:
    s = json.loads((out / "summary.json").read_text())
    with open(out / "final.csv") as fh:
        rows = list(csv.DictReader(fh))
    m = {"updates [M]": s["contact_updates_per_solve"] * s["contact_solves"] / 1e6, "loop [s]": s["wall_time_s"]}
    if hopper:
        m["rate [g/s]"] = discharge_rate(out)
        return m
    z = sorted(float(r["z"]) for r in rows)
    m["median height [m]"] = statistics.median(z)
    m["95th pct height [m]"] = z[int(0.95 * (len(z) - 1))]
    m["largest overlap / R"] = max_overlap([[float(r[k]) for k in "xyz"] for r in rows], [float(r["radius"]) for r in rows])
    return m


def discharge_rate(out: Path) -> float:
    """The steady rate [g/s] between 20 % and 70 % of the discharged mass (examples/hopper)."""
    import numpy as np

    with open(out / "series.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["time"]) for r in rows])
    m = np.array([float(r["discharged_mass"]) for r in rows])
    lo, hi = 0.2 * m[-1], 0.7 * m[-1]
    k = (m >= lo) & (m <= hi)
    return float(np.polyfit(t[k], m[k], 1)[0]) * 1e3


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    scenes = {
        "dense bed (2,197, μ = 0.4)": (DENSE, False),
        "built-in pour (2,500 cohesive)": (None, False),
        "hopper (examples/hopper)": ((ROOT / "examples/hopper/hopper.toml").read_text(), True),
    }
    lines = ["| scene | measure | A mean | A spread | B mean | B spread | B − A |", "|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as w:
        work = Path(w)
        for name, (text, hopper) in scenes.items():
            res = {pkg: [measures(run(pkg, work, text, seed), hopper) for seed in range(args.seeds)] for pkg in (args.a, args.b)}
            for key in res[args.a][0]:
                a, b = ([r[key] for r in res[p]] for p in (args.a, args.b))
                ma, mb = statistics.mean(a), statistics.mean(b)
                lines.append(f"| {name} | {key} | {ma:.5g} | {max(a) - min(a):.3g} | {mb:.5g} | {max(b) - min(b):.3g} | {mb - ma:+.3g} |")
            print(lines[-1], flush=True)
    table = "\n".join(lines)
    print(table)
    if args.out:
        with open(args.out, "a") as fh:
            fh.write(f"\n## Two builds over {args.seeds} seeds (`python benchmarks/seeds.py A B --seeds {args.seeds}`)\n\n{table}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
