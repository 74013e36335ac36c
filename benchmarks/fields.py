"""What a fluid, charges and external fields cost on the benchmark gas, side by side, and the
Coulomb force's cost per particle-step as the gas grows.

    python benchmarks/fields.py [--n 27000] [--steps 400] [--rounds 3] [--sweep 10000 100000 1000000]
                                [--sweep-steps 40] [--out benchmarks/RESULTS.md]

The gas of benchmarks/run.py (explicit fixed step, periodic box, frictional impacts), run by
the installed package with each addition: drag in a uniform flow (the book's C_D), buoyancy
with gravity, an electric field on charged spheres, a magnetic field, and the Coulomb force
with a cutoff of 2.5 diameters. Each run's simulation loop is timed by the run itself
(summary.json's wall_time_s: start-up and placement left out); the variants run in rounds,
alternated, and each is reported as the median ratio to the plain gas of its round. The
sweep times the Coulomb gas at growing sizes (the same density) for its cost per
particle-step: O(N) shows as a flat column. Appends a Markdown section to --out.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from run import SCENARIO  # noqa: E402

# (the gas's units: radius 0.5, density 1.91, speeds ~1; a fluid and charges of the same order)
VARIANTS = {
    "plain gas": "",
    "drag (uniform flow, C_D of the book)": "[fluid]\ndensity = 0.05\nviscosity = 0.01\nvelocity = [0.5, 0.0, 0.0]\n",
    "drag + buoyancy (gravity on)": "[forces]\ngravity = [0.0, 0.0, -1.0]\n[fluid]\ndensity = 0.05\nviscosity = 0.01\nvelocity = [0.5, 0.0, 0.0]\n",
    "electric field, charged": "[forces]\nelectric_field = [0.1, 0.0, 0.0]\n",
    "magnetic field, charged": "[forces]\nmagnetic_field = [0.0, 0.0, 1.0]\n",
    "Coulomb, cutoff 2.5 d": "[coulomb]\ncutoff = 2.5\npermittivity = 0.0795774715459477\n",
}
#: Charges of every sphere in the charged variants (k = 1/(4π ε) = 1 with the permittivity above).
CHARGE = 0.05


def scenario(n: int, steps: int, extra: str) -> str:
    """The gas of ``n`` spheres at volume fraction 0.3 (benchmarks/run.py's sweep) with
    ``extra`` tables, its spheres charged where a field or the Coulomb force acts."""
    L = (n / 0.3 * 4 / 3 * 3.141592653589793 * 0.125) ** (1 / 3)
    text = SCENARIO.format(t_end=round(steps * 1e-4, 10), L=L, n=n).replace("[output]", extra + "[output]")
    if "electric" in extra or "magnetic" in extra or "coulomb" in extra:
        text = text.replace("velocity_spread = 1.0", f"velocity_spread = 1.0\ncharge = {CHARGE}")
    return text


def run_one(text: str, threads: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        sc = Path(d) / "s.toml"
        sc.write_text(text)
        env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
        p = subprocess.run(
            [sys.executable, "-m", "partflow", "run", str(sc), "--out", str(Path(d) / "o"), "-q"], env=env, capture_output=True, text=True
        )
        if p.returncode != 0:
            raise SystemExit(f"run failed: {p.stderr.strip()}")
        return json.loads((Path(d) / "o" / "summary.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=27000)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--sweep", type=int, nargs="*", default=[10000, 100000, 1000000])
    ap.add_argument("--sweep-steps", type=int, default=40)
    ap.add_argument("--out", default=str(HERE / "RESULTS.md"))
    a = ap.parse_args()

    ratios = {k: [] for k in VARIANTS}
    loops = {k: [] for k in VARIANTS}
    for r in range(a.rounds):
        base = None
        for name, extra in VARIANTS.items():
            s = run_one(scenario(a.n, a.steps, extra), a.threads)
            t = s["wall_time_s"]
            base = t if base is None else base
            ratios[name].append(t / base)
            loops[name].append(t)
            print(f"round {r + 1}: {name}: loop {t:.3f} s ({t / base:.3f} × plain)", flush=True)
    lines = [
        "",
        f"## Fields and fluid on the gas ({a.n} spheres, {a.steps} explicit steps, {a.threads} thread(s), benchmarks/fields.py)",
        "",
        "Simulation loop (summary.json wall_time_s), median of the rounds' ratios to the plain gas of the same round.",
        "",
        "| variant | loop s (median) | × plain gas |",
        "|---|---|---|",
    ]
    for name in VARIANTS:
        lines.append(f"| {name} | {statistics.median(loops[name]):.3f} | {statistics.median(ratios[name]):.3f} |")
    if a.sweep:
        lines += [
            "",
            "Coulomb (cutoff 2.5 d) per particle-step as the gas grows (one run each):",
            "",
            "| spheres | loop s | ns per particle-step |",
            "|---|---|---|",
        ]
        for n in a.sweep:
            s = run_one(scenario(n, a.sweep_steps, VARIANTS["Coulomb, cutoff 2.5 d"]), a.threads)
            ns = 1e9 * s["wall_time_s"] / (n * s["steps"])
            lines.append(f"| {n} | {s['wall_time_s']:.3f} | {ns:.1f} |")
            print(f"coulomb sweep: {n}: {ns:.1f} ns per particle-step", flush=True)
    text = "\n".join(lines) + "\n"
    print(text)
    with open(a.out, "a") as fh:
        fh.write(text)


if __name__ == "__main__":
    main()
