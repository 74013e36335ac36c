"""``partflow export DIR --format xyz|lammps-dump``: a run's frames for the tools that read
those formats (OVITO, VMD, ASE, LAMMPS's own ``read_dump``/``rerun``, MDAnalysis).

The frames are those of ``trajectory.h5`` (every ``output.every``); without it, the final
state of ``final.csv`` alone. Particles not yet poured at a frame (NaN rows) are left out of
it. Written atomically (a temporary file renamed into place).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

FORMATS = {"xyz": "trajectory.xyz", "lammps-dump": "trajectory.dump"}


class ExportError(ValueError):
    """A run directory that cannot be exported; ``str(err)`` is one line."""


def frames(run_dir: Path):
    """Yields ``(step, time, position [k, 3], velocity [k, 3], radius [k], mass [k], material
    [k], ids [k])`` per frame, and returns the box ``(lower, upper, periodic)`` first."""
    import tomllib

    run_dir = Path(run_dir)
    try:
        dom = tomllib.loads((run_dir / "scenario.toml").read_text())["domain"]
        box = (np.asarray(dom["lower"], float), np.asarray(dom["upper"], float), list(dom.get("periodic", [False] * 3)))
    except (OSError, KeyError, ValueError) as e:
        raise ExportError(f"export: {run_dir} holds no partflow run (scenario.toml: {e})") from None
    h5 = run_dir / "trajectory.h5"
    if h5.exists():
        import h5py

        try:
            f = h5py.File(h5, "r", libver="latest", swmr=True)
            a = f["particles/all"]
            pos, vel, step, time = a["position/value"], a["velocity/value"], a["position/step"][()], a["position/time"][()]
            radius, mass = a["radius"][()], a["mass"][()]
            material = a["species"][()] if "species" in a else np.zeros(len(radius), dtype=np.int32)
        except (OSError, KeyError) as e:
            raise ExportError(f"export: {h5} is damaged ({str(e).splitlines()[0][:100]})") from None

        def gen():
            with f:
                for k in range(len(time)):
                    p, v = pos[k], vel[k]
                    have = np.isfinite(p[:, 0]) & np.isfinite(radius)
                    ids = np.nonzero(have)[0]
                    yield int(step[k]), float(time[k]), p[have], v[have], radius[have], mass[have], material[have], ids

        return box, gen()
    final = run_dir / "final.csv"
    if not final.exists():
        raise ExportError(f"export: {run_dir} has neither trajectory.h5 nor final.csv")
    from .plots import read_csv

    try:
        c = read_csv(final)
        summary = (run_dir / "summary.json").read_text() if (run_dir / "summary.json").exists() else "{}"
    except (OSError, ValueError, KeyError) as e:
        raise ExportError(f"export: {final} is damaged ({e})") from None
    import json

    try:
        meta = json.loads(summary)
        step, t = int(meta.get("steps", 0)), float(meta.get("time", 0.0))
    except (ValueError, TypeError, AttributeError):
        step, t = 0, 0.0
    names = list(dict.fromkeys(c["material"])) if "material" in c else []
    material = np.array([names.index(m) for m in c["material"]]) if names else np.zeros(len(c["x"]), dtype=int)
    one = (
        step,
        t,
        np.column_stack([c["x"], c["y"], c["z"]]),
        np.column_stack([c["vx"], c["vy"], c["vz"]]),
        c["radius"],
        c["mass"],
        material,
        c["id"].astype(int),
    )
    return box, iter([one])


def export(run_dir: str | Path, fmt: str, out: str | Path | None = None) -> Path:
    """Writes the run's frames as ``fmt`` (``xyz``: extended XYZ; ``lammps-dump``: a LAMMPS
    text dump with ``id type x y z vx vy vz radius mass``, type = material index + 1) to
    ``out`` (default ``DIR/trajectory.xyz`` or ``DIR/trajectory.dump``); returns the path."""
    if fmt not in FORMATS:
        raise ExportError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / FORMATS[fmt]
    (lo, hi, periodic), gen = frames(run_dir)
    lo, hi = [float(x) for x in lo], [float(x) for x in hi]
    tmp = out.with_name(out.name + ".tmp")
    with open(tmp, "w") as fh:
        for step, t, p, v, r, m, mat, ids in gen:
            if fmt == "xyz":
                L = [h - lw for lw, h in zip(lo, hi)]
                fh.write(f"{len(r)}\n")
                fh.write(
                    f'Lattice="{L[0]!r} 0 0 0 {L[1]!r} 0 0 0 {L[2]!r}" Origin="{lo[0]!r} {lo[1]!r} {lo[2]!r}" '
                    f'pbc="{" ".join("T" if x else "F" for x in periodic)}" '
                    f"Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1:mass:R:1 Time={t!r} Step={step}\n"
                )
                rows = np.column_stack([p, v, r, m])
                for k in range(len(r)):
                    fh.write(f"M{int(mat[k])} " + " ".join(repr(float(x)) for x in rows[k]) + "\n")
            else:
                fh.write(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{len(r)}\n")
                fh.write("ITEM: BOX BOUNDS " + " ".join("pp" if x else "ff" for x in periodic) + "\n")
                for a in range(3):
                    fh.write(f"{lo[a]!r} {hi[a]!r}\n")
                fh.write("ITEM: ATOMS id type x y z vx vy vz radius mass\n")
                rows = np.column_stack([p, v, r, m])
                for k in range(len(r)):
                    fh.write(f"{int(ids[k]) + 1} {int(mat[k]) + 1} " + " ".join(repr(float(x)) for x in rows[k]) + "\n")
    os.replace(tmp, out)
    return out
