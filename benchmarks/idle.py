"""What the step loop's lead thread is doing while the other threads wait for it.

    python benchmarks/idle.py [SCENARIO] [--threads 2] [--pkg DIR] [--top 25]

Builds the core with frame pointers (into /tmp/partflow-fp, release), runs ``partflow run``
on SCENARIO (default: the built-in) under ``perf record -g`` at 4 kHz on ``--threads``
threads, and matches every sample of a helper spinning in the team's wait
(``par::team::help``) to the lead's sample nearest in time (within 0.4 ms). Prints, per stage
of the lead (the innermost of a fixed list of the step's functions on its call chain), the
helper's idle and busy samples and the lead's: the stages that run on one thread. Needs
``perf`` (linux-tools) and permission to record (``perf_event_paranoid`` ≤ 1 or root).
"""

from __future__ import annotations

import argparse
import bisect
import collections
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAGES = [
    "sweep_coupled", "state_pass", "attempt_fast", "explicit::", "collect_coupled", "Solver::index",
    "next_work", "resum_stale", "mark_moved", "Solver::activate", "Solver::jacobi", "sum_impulses",
    "Solver::solve", "scan_contacts", "ensure_candidates", "build_rows", "ensure_neighbors", "evaluate",
    "forces_at_start", "commit_step", "keep_contacts", "record", "pair_energies", "general::", "attempt",
    "Simulation::step",
]  # fmt: skip


def build(pkg: Path) -> None:
    env = dict(os.environ, RUSTFLAGS="-C force-frame-pointers=yes", CARGO_TARGET_DIR="/tmp/partflow-fp")
    subprocess.run(["cargo", "build", "--release", "-p", "partflow-py"], cwd=ROOT, env=env, check=True)
    shutil.copytree(ROOT / "python" / "partflow", pkg / "partflow", dirs_exist_ok=True)
    shutil.copy("/tmp/partflow-fp/release/lib_core.so", pkg / "partflow" / "_core.abi3.so")


def samples(text: str):
    """(time, tid, call chain innermost first) per sample of `perf script -F tid,time,ip,sym`."""
    cur = None
    for line in text.splitlines():
        if not line.strip():
            if cur:
                yield cur
            cur = None
        elif not line[0].isspace():
            m = re.match(r"\s*(\d+)\s+([\d.]+):", line)
            cur = (float(m.group(2)), int(m.group(1)), []) if m else None
        elif cur is not None:
            parts = line.strip().split(None, 1)
            if len(parts) == 2:
                cur[2].append(re.sub(r" \([^()]*\)$", "", parts[1]))
    if cur:
        yield cur


def stage(chain: list[str]) -> str:
    for f in chain:
        for s in STAGES:
            if s in f:
                return s
    return "other"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--pkg", type=Path, help="a package dir built with frame pointers (default: build one)")
    ap.add_argument("--top", type=int, default=25)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        pkg = a.pkg
        if pkg is None:
            pkg = t / "pkg"
            build(pkg)
        env = dict(os.environ, PYTHONPATH=str(pkg), RAYON_NUM_THREADS=str(a.threads))
        cmd = [sys.executable, "-m", "partflow", "run", *([a.scenario] if a.scenario else []), "--out", str(t / "out"), "-q"]
        cmd += ["--set", "output.formats=[]"]
        data = t / "perf.data"
        subprocess.run(["perf", "record", "-q", "-F", "4000", "-g", "-o", str(data), *cmd], env=env, check=True)
        loop = json.loads((t / "out" / "summary.json").read_text())["wall_time_s"]
        text = subprocess.run(["perf", "script", "-i", str(data), "-F", "tid,time,ip,sym"], capture_output=True, text=True).stdout
    helper, lead = [], []
    for t_, tid, ch in samples(text):
        if not any("partflow" in f for f in ch):
            continue
        if any("team::help" in f for f in ch):
            helper.append((t_, ch))
        elif any("Simulation::step" in f for f in ch):
            lead.append((t_, ch))
    lead.sort(key=lambda x: x[0])
    times = [x[0] for x in lead]
    idle, busy, own = collections.Counter(), collections.Counter(), collections.Counter(stage(ch) for _, ch in lead)
    for t_, ch in helper:
        k = bisect.bisect_left(times, t_)
        near = [lead[q] for q in (k - 1, k) if 0 <= q < len(lead) and abs(lead[q][0] - t_) < 4e-4]
        if not near:
            continue
        s = stage(min(near, key=lambda x: abs(x[0] - t_))[1])
        spinning = ch[0].endswith("team::help") or "spin" in ch[0]
        (idle if spinning else busy)[s] += 1
    n_idle = sum(idle.values())
    print(
        f"loop {loop:.3f} s on {a.threads} threads; lead samples {len(lead)}, helper idle {n_idle} ({100 * n_idle / max(len(lead), 1):.0f} % of the lead's)"
    )
    print(f"{'the lead in':<22} {'helper idle':>11} {'helper busy':>11} {'lead':>6}")
    for s in sorted(set(idle) | set(own), key=lambda s: -idle[s])[: a.top]:
        print(f"{s:<22} {idle[s]:>11} {busy[s]:>11} {own[s]:>6}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
