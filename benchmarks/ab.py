"""Paired before/after runs of the benchmark gas: two builds of partflow side by side.

    python benchmarks/ab.py A_DIR B_DIR [--sizes 15625 125000] [--threads 1 2] [--rounds 6] [--out FILE]

A_DIR and B_DIR each hold an importable ``partflow`` package with its compiled ``_core``
(e.g. ``python/`` of two checkouts, each with ``_core.abi3.so`` built by ``cargo build
--release -p partflow-py`` and copied in). Each round runs every size and thread count once
with A and once with B, in an order that alternates from round to round, so that both see the
machine at the same speed; the figures are medians over the rounds of B/A (whole process and
simulation loop). The final states are compared byte for byte. Appends a Markdown section to
``--out`` (default: print it).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import SCENARIO  # noqa: E402  (the side-by-side's own gas)


def one(pkg: Path, n: int, threads: int, steps: int, work: Path) -> dict:
    L = round((n / 0.3 * 4 / 3 * 3.141592653589793 * 0.125) ** (1 / 3), 6)
    d = Path(tempfile.mkdtemp(dir=work))
    (d / "s.toml").write_text(SCENARIO.format(t_end=round(steps * 1e-4, 10), L=L, n=n))
    env = dict(os.environ, PYTHONPATH=str(pkg), RAYON_NUM_THREADS=str(threads))
    # as an installed package runs: from compiled bytecode (see main), not recompiling sources
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "partflow", "run", str(d / "s.toml"), "--out", str(d / "out"), "-q"], env=env, capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-500:])
    s = json.loads((d / "out" / "summary.json").read_text())
    return {"wall": wall, "loop": s["wall_time_s"], "final": (d / "out" / "final.csv").read_bytes()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--sizes", type=int, nargs="+", default=[15625, 125000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp())
    for pkg in (args.a, args.b):  # (pip install compiles the package's bytecode too)
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(pkg)], check=True)
    cases = [(n, t) for n in args.sizes for t in args.threads]
    res = {c: {"a": [], "b": []} for c in cases}
    same = {c: True for c in cases}
    for r in range(args.rounds):
        for c in cases:
            order = ("a", "b") if r % 2 == 0 else ("b", "a")
            got = {}
            for k in order:
                got[k] = one(getattr(args, k), c[0], c[1], args.steps, work)
                res[c][k].append(got[k])
            same[c] &= got["a"]["final"] == got["b"]["final"]
    lines = [
        f"Paired runs (`python benchmarks/ab.py`, {args.rounds} rounds, order alternating, {args.steps} steps), "
        f"A = `{args.a}`, B = `{args.b}`; B/A as the median of the rounds' ratios (below 1: B is faster).",
        "",
        "| particles | threads | A whole [s] | B whole [s] | B/A whole | A loop [s] | B loop [s] | B/A loop | final.csv |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cases:
        a, b = res[c]["a"], res[c]["b"]
        rw = statistics.median(y["wall"] / x["wall"] for x, y in zip(a, b))
        rl = statistics.median(y["loop"] / x["loop"] for x, y in zip(a, b))
        med = lambda v, k: statistics.median(x[k] for x in v)  # noqa: E731
        lines.append(
            f"| {c[0]:,} | {c[1]} | {med(a, 'wall'):.3f} | {med(b, 'wall'):.3f} | {rw:.3f} | {med(a, 'loop'):.3f} | {med(b, 'loop'):.3f} | {rl:.3f} | "
            f"{'identical' if same[c] else 'DIFFERENT'} |"
        )
    text = "\n".join(lines) + "\n"
    if args.out:
        with open(args.out, "a") as fh:
            fh.write("\n" + text)
    print(text)


if __name__ == "__main__":
    main()
