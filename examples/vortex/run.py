"""A particle-laden vortex: the beads' radial drift against the Stokes-limit analytic rate.

    python examples/vortex/run.py [--smoke] [--out DIR]

Runs vortex.toml with `partflow run`, reads the beads' paths from trajectory.h5 and plots
their mean distance from the axis, relative to where each started (drift.png in the run
directory), beside a lone bead's released at rest in the Stokes limit, |A e^{λt} + (1 − A)
e^{λ₂t}| with λ, λ₂ = (−1 ± √(1 + 4iΩτ))/(2τ), τ = m / (6π μ R), A = λ₂/(λ₂ − λ). Prints the
fitted growth rate after the release (→ Re λ) and the analytic one. The run directory
also holds flow.vti (the vortex for ParaView) and snapshot.png. --smoke: a short run (CI).
"""

import argparse
import cmath
import math
import subprocess
import sys
from pathlib import Path

import h5py
import matplotlib
import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).parent
p = argparse.ArgumentParser()
p.add_argument("--smoke", action="store_true")
p.add_argument("--out", default=str(HERE / "out"))
a = p.parse_args()
sets = ["--set", "run.t_end=0.2", "--set", "particles[0].count=60", "--set", 'output.formats=["h5md"]'] if a.smoke else []
subprocess.run([sys.executable, "-m", "partflow", "run", str(HERE / "vortex.toml"), "--out", a.out, "-q", *sets], check=True)

omega, mu, rho, radius, centre = 2.0, 1e-3, 2500.0, 0.0005, np.array([0.05, 0.05])
m = rho * 4.0 / 3.0 * math.pi * radius**3
tau = m / (6.0 * math.pi * mu * radius)
lam = (-1.0 + cmath.sqrt(1.0 + 4j * omega * tau)) / (2.0 * tau)
lam2 = (-1.0 - cmath.sqrt(1.0 + 4j * omega * tau)) / (2.0 * tau)
# a lone bead released at rest at z0 = x + i y: z = A e^{λ t} + B e^{λ2 t}, A + B = z0,
# λ A + λ2 B = 0, so that |z| / |z0| does not depend on z0
A = lam2 / (lam2 - lam)

with h5py.File(Path(a.out) / "trajectory.h5") as f:
    t = f["particles/all/position/time"][()]
    pos = f["particles/all/position/value"][()]
r = np.linalg.norm(pos[:, :, :2] - centre, axis=2)
rel = (r / r[0]).mean(axis=1)
# the growth rate after the release transient (t > 3τ), before the first beads reach the drum
free = (r < 0.04).all(axis=1) & (t > 3 * tau)
rate = np.polyfit(t[free][1:], np.log(rel[free][1:]), 1)[0] if free.sum() > 3 else float("nan")

matplotlib.use("Agg")
fig, ax = plt.subplots(figsize=(6, 4))
ax.plot(t, rel, "k-", label="beads, mean r / r₀")
lone = np.abs(A * np.exp(lam * t) + (1 - A) * np.exp(lam2 * t))
ax.plot(t, lone, "r--", label=f"lone bead, Stokes limit (→ e^{{{lam.real:.3g} t/s}})")
ax.set_xlabel("time (s)")
ax.set_ylabel("r / r₀ (distance from the axis)")
ax.set_title("radial drift in a solid-body vortex (Ω = 2 rad/s)")
ax.legend()
fig.tight_layout()
fig.savefig(Path(a.out) / "drift.png", dpi=120)
print(
    f"radial growth rate: beads {rate:.4g} 1/s, lone bead in the Stokes limit {lam.real:.4g} 1/s (τ = {tau:.4g} s, Ω τ = {omega * tau:.3g}); "
    f"mean r / r0 at {t[-1]:.3g} s: beads {rel[-1]:.4g}, lone bead {lone[-1]:.4g}"
)
