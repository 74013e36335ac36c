"""A conical hopper discharging through its orifice: the discharge curve and its rate.

    python examples/hopper/run.py [--smoke] [--out DIR]

Runs hopper.toml with `partflow run`, plots the discharged mass against time
(discharge.png in the run directory) and fits the steady rate W (mass/time) over the middle
of the discharge, between 20 % and 70 % of the final discharged mass. Beverloo's law
W = C ρ_b √g (D − k d)^(5/2) (C ≈ 0.58, k ≈ 1.5, ρ_b ≈ 0.6 ρ) is printed beside it as the
order of magnitude a flat-bottomed silo gives; a 30° hopper discharges somewhat faster.
--smoke: a short run (CI runs it).
"""

import argparse
import csv
import math
import subprocess
import sys
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).parent
p = argparse.ArgumentParser()
p.add_argument("--smoke", action="store_true")
p.add_argument("--out", default=str(HERE / "out"))
a = p.parse_args()
sets = ["--set", "run.t_end=0.25", "--set", "particles[0].count=400", "--set", 'output.formats=["plots"]'] if a.smoke else []
subprocess.run([sys.executable, "-m", "partflow", "run", str(HERE / "hopper.toml"), "--out", a.out, "-q", *sets], check=True)

with open(Path(a.out) / "series.csv") as fh:
    rows = list(csv.DictReader(fh))
t = np.array([float(r["time"]) for r in rows])
m = np.array([float(r["discharged_mass"]) for r in rows])
n = np.array([float(r["discharged"]) for r in rows])

matplotlib.use("Agg")
fig, ax = plt.subplots(figsize=(6, 4))
ax.plot(t, 1e3 * m, "k-")
ax.set_xlabel("time (s)")
ax.set_ylabel("discharged mass (g)")
window = (m >= 0.2 * m[-1]) & (m <= 0.7 * m[-1])
if m[-1] > 0 and window.sum() >= 3:
    rate, c0 = np.polyfit(t[window], m[window], 1)
    ax.plot(t[window], 1e3 * (rate * t[window] + c0), "r--", label=f"steady rate {1e3 * rate:.3g} g/s")
    ax.legend()
    d, D, rho = 2 * 0.0022, 0.028, 2500.0
    beverloo = 0.58 * 0.6 * rho * math.sqrt(9.81) * (D - 1.5 * d) ** 2.5
    print(
        f"discharged {int(n[-1])} particles ({1e3 * m[-1]:.4g} g); steady rate {1e3 * rate:.4g} g/s; Beverloo (flat silo) {1e3 * beverloo:.3g} g/s"
    )
else:
    print(f"discharged {int(n[-1])} particles ({1e3 * m[-1]:.4g} g)")
ax.set_title("hopper discharge")
fig.tight_layout()
fig.savefig(Path(a.out) / "discharge.png", dpi=120)
