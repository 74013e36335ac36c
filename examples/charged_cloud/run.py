"""A charged cloud in an electric field: its centre of mass and its energy against the
analytic values.

    python examples/charged_cloud/run.py [--smoke] [--out DIR]

Runs cloud.toml with `partflow run` and plots (cloud.png in the run directory) the cloud's
centre of mass along the field, which the internal forces cannot move, against
x₀ + ½ (q E / m) t², and its kinetic energy against what the field did plus the electric
energy the expansion released (series.csv's field_work and electric_energy). Prints both
errors. --smoke: a short run (CI).
"""

import argparse
import csv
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
sets = ["--set", "run.t_end=0.05", "--set", "particles[0].count=80", "--set", 'output.formats=["h5md"]'] if a.smoke else []
subprocess.run([sys.executable, "-m", "partflow", "run", str(HERE / "cloud.toml"), "--out", a.out, "-q", *sets], check=True)

with h5py.File(Path(a.out) / "trajectory.h5") as f:
    t = f["particles/all/position/time"][()]
    x = f["particles/all/position/value"][:, :, 0]
    q = f["particles/all/charge"][()]
    m = f["particles/all/mass"][()]
with open(Path(a.out) / "series.csv") as fh:
    rows = list(csv.DictReader(fh))
st = np.array([float(r["time"]) for r in rows])
ke, work, ee = (np.array([float(r[c]) for r in rows]) for c in ("kinetic_energy", "field_work", "electric_energy"))
dissipated = np.array([float(r["dissipated_energy"]) for r in rows])

E = 20000.0
xcm = (m * x).sum(axis=1) / m.sum()
want = xcm[0] + 0.5 * (q * E).sum() / m.sum() * t**2
released = ee[0] - ee

matplotlib.use("Agg")
fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
a1.plot(t, 1e3 * (xcm - xcm[0]), "k-", label="centre of mass")
a1.plot(t, 1e3 * (want - xcm[0]), "r--", label="½ (qE/m) t²")
a1.set_xlabel("time (s)")
a1.set_ylabel("displacement along E (mm)")
a1.legend()
a2.plot(st, 1e3 * ke, "k-", label="kinetic energy")
a2.plot(st, 1e3 * (work + released - dissipated), "r--", label="field work + electric energy released − dissipated")
a2.set_xlabel("time (s)")
a2.set_ylabel("energy (mJ)")
a2.legend(fontsize=8)
fig.suptitle("a charged cloud in a uniform field")
fig.tight_layout()
fig.savefig(Path(a.out) / "cloud.png", dpi=120)
err_x = np.abs(xcm - want).max() / max(np.abs(want - xcm[0]).max(), 1e-300)
err_e = np.abs(ke - (work + released - dissipated)).max() / max(ke.max(), 1e-300)
print(
    f"centre of mass moved {1e3 * (xcm[-1] - xcm[0]):.4g} mm (analytic {1e3 * (want[-1] - xcm[0]):.4g} mm, largest error {err_x:.2e} of it); "
    f"kinetic energy {1e3 * ke[-1]:.4g} mJ, the ledger's sources {1e3 * (work[-1] + released[-1] - dissipated[-1]):.4g} mJ (largest error {err_e:.2e})"
)
