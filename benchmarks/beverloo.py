"""A flat-bottomed silo's discharge rate against Beverloo's law, over several orifice sizes.

    python benchmarks/beverloo.py [--n 6000] [--rotation] [--out benchmarks/RESULTS.md]

A cylindrical silo (diameter 70 mm) on a plate at z = 0 holds N glass beads (diameter
2.7–3.3 mm, mean d = 3 mm, density 2500, e = 0.5, μ = 0.3). The bed is settled once on the
closed plate (0.4 s), then (radii 1.5 % smaller, so that its contacts no longer overlap)
discharged through a central orifice of diameter D = 6d … 10d (a
plate with a hole; an outlet below removes the beads) from that same settled bed, for 0.5 s.
The rate W (mass/time) is the slope of the discharged mass between 20 % and 60 % of what left
in the run. Beverloo's law W = C ρ_b √g (D − k d)^(5/2) says W^(2/5) is linear in D: the fit
gives k and C (with the settled bed's bulk density ρ_b), and R² says how straight the line is
(typical experiments: C ≈ 0.55–0.65, k ≈ 1.3–2.9). ``--rotation``: the beads rotate
(``[integrator] rotation = true``), settled and discharged so. Appends a section to ``--out``
(default: print it).
"""

from __future__ import annotations

import argparse
import csv
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

RS = 0.035  # silo radius
RHO = 2500.0
D_MEAN = 0.003
COMMON = """{integrator}[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
friction_static = 0.3
friction_dynamic = 0.3
[[walls]]
type = "cylinder"
point = [0.04, 0.04, 0.0]
axis = [0, 0, 1]
radius = {rs}
extent = [0.0, 0.2]
"""


#: ``[integrator]`` of every run (``--rotation`` fills it).
INTEGRATOR = [""]


def settle(n: int, tmp: Path) -> Path:
    text = f"""[run]
t_end = 0.4
record_every = 0.05
seed = 11
[domain]
lower = [0, 0, -0.05]
upper = [0.08, 0.08, 0.2]
{COMMON.format(rs=RS, integrator=INTEGRATOR[0])}
[[walls]]
type = "plane"
point = [0.04, 0.04, 0.0]
normal = [0, 0, 1]
[[particles]]
count = {n}
radius = [0.00135, 0.00165]
density = {RHO}
region = {{ lower = [0.004, 0.004, 0.001], upper = [0.076, 0.076, 0.199] }}
[output]
formats = []
"""
    (tmp / "settle.toml").write_text(text)
    subprocess.run([sys.executable, "-m", "partflow", "run", str(tmp / "settle.toml"), "--out", str(tmp / "settled"), "-q"], check=True)
    return tmp / "settled" / "final.csv"


def discharge(final: Path, dia: float, tmp: Path) -> dict:
    with open(final) as fh:
        rows = list(csv.DictReader(fh))
    pos = [[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows]
    # 1.5 % smaller: a settled bed's contacts overlap by up to ~1 % of a radius, which explicit
    # positions may not (the bed settles again by that much in the first milliseconds)
    rad = [0.985 * float(r["radius"]) for r in rows]
    mass = [float(r["mass"]) for r in rows]
    text = f"""[run]
t_end = 0.5
record_every = 0.005
[domain]
lower = [0, 0, -0.05]
upper = [0.08, 0.08, 0.2]
{COMMON.format(rs=RS, integrator=INTEGRATOR[0])}
[[walls]]
type = "plane"
point = [0.04, 0.04, 0.0]
normal = [0, 0, 1]
hole = {{ center = [0.04, 0.04, 0.0], radius = {dia / 2} }}
[[outlets]]
region = {{ lower = [0, 0, -0.05], upper = [0.08, 0.08, -0.03] }}
[[particles]]
positions = {pos}
radius = {rad}
mass = {mass}
[output]
formats = []
"""
    name = f"D{1000 * dia:.0f}"
    (tmp / f"{name}.toml").write_text(text)
    subprocess.run([sys.executable, "-m", "partflow", "run", str(tmp / f"{name}.toml"), "--out", str(tmp / name), "-q"], check=True)
    with open(tmp / name / "series.csv") as fh:
        s = list(csv.DictReader(fh))
    t = np.array([float(r["time"]) for r in s])
    m = np.array([float(r["discharged_mass"]) for r in s])
    w = (m >= 0.2 * m[-1]) & (m <= 0.6 * m[-1])
    rate = float(np.polyfit(t[w], m[w], 1)[0]) if w.sum() >= 3 else float("nan")
    return {"D": dia, "rate": rate, "left": int(float(s[-1]["discharged"])), "mass": float(m[-1])}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=6000)
    p.add_argument("--out")
    p.add_argument("--rotation", action="store_true")
    a = p.parse_args()
    if a.rotation:
        INTEGRATOR[0] = "[integrator]\nrotation = true\n"
    tmp = Path(tempfile.mkdtemp(prefix="partflow-beverloo-"))
    final = settle(a.n, tmp)
    with open(final) as fh:
        rows = list(csv.DictReader(fh))
    z = np.array([float(r["z"]) for r in rows])
    mtot = sum(float(r["mass"]) for r in rows)
    height = float(np.percentile(z, 98)) + D_MEAN / 2
    rho_b = mtot / (math.pi * RS**2 * height)
    results = []
    for k in (6, 7, 8, 9, 10):
        r = discharge(final, k * D_MEAN, tmp)
        results.append(r)
        print(f"D = {1000 * r['D']:.0f} mm: W = {1000 * r['rate']:.4g} g/s ({r['left']} beads left)", flush=True)
    dia = np.array([r["D"] for r in results])
    w25 = np.array([r["rate"] for r in results]) ** 0.4
    slope, icpt = np.polyfit(dia, w25, 1)
    fit = slope * dia + icpt
    r2 = 1 - np.sum((w25 - fit) ** 2) / np.sum((w25 - w25.mean()) ** 2)
    k = -icpt / slope / D_MEAN
    c = slope**2.5 / (rho_b * math.sqrt(9.81))
    lines = [
        "",
        f"## Silo discharge against Beverloo (benchmarks/beverloo.py{' --rotation' if a.rotation else ''}, {a.n:,} beads of d = 3 mm, silo 70 mm"
        + (", rotating)" if a.rotation else ")"),
        "",
        f"Settled bed: {height * 1000:.0f} mm high, bulk density {rho_b:.0f} kg/m³ (packing {rho_b / RHO:.2f}).",
        "",
        "| D (mm) | D/d | W (g/s) | Beverloo fit (g/s) |",
        "|---|---|---|---|",
    ]
    for r, f in zip(results, fit):
        lines.append(f"| {1000 * r['D']:.0f} | {r['D'] / D_MEAN:.0f} | {1000 * r['rate']:.4g} | {1000 * f**2.5:.4g} |")
    lines += ["", f"W^(2/5) against D: R² = {r2:.4f}; k = {k:.2f}, C = {c:.3f} (experiments: C ≈ 0.55–0.65, k ≈ 1.3–2.9).", ""]
    text = "\n".join(lines)
    if a.out:
        with open(a.out, "a") as fh:
            fh.write(text)
    print(text)


if __name__ == "__main__":
    main()
