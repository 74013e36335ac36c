"""``partflow export DIR --format xyz|lammps-dump|lammps-data``: a run's frames for the tools
that read those formats (OVITO, VMD, ASE, LAMMPS's own ``read_dump``/``rerun`` and
``read_data``, MDAnalysis), and :func:`mdanalysis_universe`, the run as an MDAnalysis
Universe with masses, radii and physical times in one call.

The frames are those of ``trajectory.h5`` (every ``output.every``); without it, the final
state of ``final.csv`` alone. Particles not yet poured at a frame (NaN rows) are left out of
it. Written atomically (a temporary file renamed into place).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

#: Each format and the file it writes by default (``.lammpsdump`` is the name MDAnalysis and
#: OVITO take for a LAMMPS dump without being told the format).
FORMATS = {"xyz": "trajectory.xyz", "lammps-dump": "trajectory.lammpsdump", "lammps-data": "final.data"}


class ExportError(ValueError):
    """A run directory that cannot be exported; ``str(err)`` is one line."""


def frames(run_dir: Path):
    """Yields ``(step, time, position [k, 3], velocity [k, 3], radius [k], mass [k], material
    [k], ids [k], angular velocity [k, 3] or None without rotation, charge [k] or None without
    charges)`` per frame, and returns the box ``(lower, upper, periodic)`` first."""
    import tomllib

    run_dir = Path(run_dir)
    from .records import read_file, read_text, why_unreadable

    sc = run_dir / "scenario.toml"
    try:
        dom = tomllib.loads(read_text(sc))["domain"]
        box = (np.asarray(dom["lower"], float), np.asarray(dom["upper"], float), list(dom.get("periodic", [False] * 3)))
        if box[0].shape != (3,) or box[1].shape != (3,) or len(box[2]) != 3:
            raise ValueError("domain.lower, upper and periodic are not three each")
    except FileNotFoundError:
        raise ExportError(f"export: {run_dir} holds no partflow run (no scenario.toml)") from None
    except KeyError as e:
        raise ExportError(f"export: {sc} is damaged (no {e} key)") from None
    except (OSError, ValueError, TypeError) as e:
        raise ExportError(f"export: {sc} is damaged ({why_unreadable(e)})") from None
    h5 = run_dir / "trajectory.h5"
    if h5.exists() or h5.is_symlink():
        from .writers import check_layout, open_h5

        try:
            f = open_h5(h5)
        except OSError as e:
            raise ExportError(f"export: {why_unreadable(e)}") from None
        try:
            check_layout(f, h5)
            a = f["particles/all"]
            pos, vel, step, time = a["position/value"], a["velocity/value"], a["position/step"][()], a["position/time"][()]
            radius, mass = a["radius"][()], a["mass"][()]
            material = a["species"][()] if "species" in a else np.zeros(len(radius), dtype=np.int32)
            spin = a["angular_velocity/value"] if "angular_velocity" in a else None
            charge = a["charge"][()] if "charge" in a else None
        except (OSError, KeyError, RuntimeError, ValueError) as e:
            f.close()
            raise ExportError(f"export: {h5} is damaged ({why_unreadable(e)})") from None
        if not len(time):
            f.close()
            raise ExportError(f"export: {h5} holds no frame")

        def gen():
            with f:
                for k in range(len(time)):
                    try:
                        p, v = pos[k], vel[k]
                        w = spin[k] if spin is not None else None
                    except (OSError, RuntimeError, ValueError) as e:  # (a chunk HDF5 cannot read)
                        raise ExportError(f"export: {h5} is damaged (frame {k}: {why_unreadable(e)})") from None
                    have = np.isfinite(p[:, 0]) & np.isfinite(radius)
                    ids = np.nonzero(have)[0]
                    w = w[have] if w is not None else None
                    q = charge[have] if charge is not None else None
                    yield int(step[k]), float(time[k]), p[have], v[have], radius[have], mass[have], material[have], ids, w, q

        return box, gen()
    final = run_dir / "final.csv"
    if not final.exists():
        raise ExportError(f"export: {run_dir} has neither trajectory.h5 nor final.csv")
    from .plots import read_final

    try:
        c = read_final(final)
    except (OSError, ValueError) as e:
        raise ExportError(f"export: {final} is damaged ({why_unreadable(e)})") from None
    import json

    # (the time and step of final.csv: summary.json's, written with it)
    summary = run_dir / "summary.json"
    try:
        meta = json.loads(read_file(summary))
        step, t = meta["steps"], meta["time"]
        if isinstance(step, bool) or not isinstance(step, int) or isinstance(t, bool) or not isinstance(t, (int, float)):
            raise ValueError("no steps and time")
        t = float(t)
    except (OSError, ValueError, TypeError, KeyError, RecursionError) as e:
        why = "missing" if isinstance(e, FileNotFoundError) else f"damaged: {why_unreadable(e)}"
        raise ExportError(f"export: {summary} is {why}, and with it the time of final.csv (no trajectory.h5)") from None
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
        np.column_stack([c["wx"], c["wy"], c["wz"]]) if "wx" in c else None,
        c["charge"] if "charge" in c else None,
    )
    return box, iter([one])


def export(run_dir: str | Path, fmt: str, out: str | Path | None = None, time: bool = True) -> Path:
    """Writes the run's frames as ``fmt`` to ``out`` (default :data:`FORMATS`' file in the run
    directory); returns the path. ``xyz``: extended XYZ (``Time`` [s] and ``Step`` per frame);
    ``lammps-dump``: a LAMMPS text dump, each frame with ``ITEM: TIME`` (the physical time [s])
    and ``id type x y z vx vy vz radius mass``, type = material index + 1; ``lammps-data``: the
    last frame as a LAMMPS data file of ``atom_style sphere`` (diameter and density, so that
    ``read_data`` gives each sphere its mass; velocities, and zero angular velocities: the
    spheres do not rotate). SI units: LAMMPS's ``units si``. ``time=False`` leaves ``ITEM:
    TIME`` out of the dump, for readers that do not take it (MDAnalysis 2.11's LAMMPS reader;
    :func:`mdanalysis_universe` gives MDAnalysis the physical times from trajectory.h5)."""
    if fmt not in FORMATS:
        raise ExportError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / FORMATS[fmt]
    if out.is_symlink() or (out.exists() and not out.is_file()):
        raise ExportError(f"--out {out}: exists and is not a regular file (a device, FIFO, directory or link is never replaced)")
    (lo, hi, periodic), gen = frames(run_dir)
    lo, hi = [float(x) for x in lo], [float(x) for x in hi]
    tmp = out.with_name(out.name + ".tmp")
    try:
        _write(fmt, tmp, gen, lo, hi, periodic, run_dir, time)
        os.replace(tmp, out)
    except BaseException:
        # (a frame that cannot be read, a full disk, a signal: no partial file left beside)
        tmp.unlink(missing_ok=True)
        raise
    return out


def _write(fmt, tmp: Path, gen, lo, hi, periodic, run_dir: Path, time: bool) -> None:
    if fmt == "lammps-data":
        last = None
        for last in gen:
            pass
        _write_data(tmp, last, lo, hi, run_dir)
        return
    with open(tmp, "w") as fh:
        for step, t, p, v, r, m, mat, ids, w, q in gen:
            extra = ([w] if w is not None else []) + ([q] if q is not None else [])
            if fmt == "xyz":
                L = [h - lw for lw, h in zip(lo, hi)]
                fh.write(f"{len(r)}\n")
                fh.write(
                    f'Lattice="{L[0]!r} 0 0 0 {L[1]!r} 0 0 0 {L[2]!r}" Origin="{lo[0]!r} {lo[1]!r} {lo[2]!r}" '
                    f'pbc="{" ".join("T" if x else "F" for x in periodic)}" '
                    f"Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1:mass:R:1{':omega:R:3' if w is not None else ''}"
                    f"{':charge:R:1' if q is not None else ''} Time={t!r} Step={step}\n"
                )
                rows = np.column_stack([p, v, r, m] + extra)
                for k in range(len(r)):
                    fh.write(f"M{int(mat[k])} " + " ".join(repr(float(x)) for x in rows[k]) + "\n")
            else:
                if time:
                    fh.write(f"ITEM: TIME\n{t!r}\n")
                fh.write(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{len(r)}\n")
                fh.write("ITEM: BOX BOUNDS " + " ".join("pp" if x else "ff" for x in periodic) + "\n")
                for a in range(3):
                    fh.write(f"{lo[a]!r} {hi[a]!r}\n")
                fh.write(
                    "ITEM: ATOMS id type x y z vx vy vz radius mass"
                    + (" omegax omegay omegaz" if w is not None else "")
                    + (" q" if q is not None else "")
                    + "\n"
                )
                rows = np.column_stack([p, v, r, m] + extra)
                for k in range(len(r)):
                    fh.write(f"{int(ids[k]) + 1} {int(mat[k]) + 1} " + " ".join(repr(float(x)) for x in rows[k]) + "\n")


def _write_data(path: Path, frame, lo, hi, run_dir: Path) -> None:
    """``frame`` (as :func:`frames` yields them) as a LAMMPS data file of atom_style sphere."""
    from . import __version__

    if frame is None:
        raise ExportError(f"export: {run_dir} holds no frame")
    step, t, p, v, r, m, mat, ids, w, q = frame
    if q is not None and np.any(np.asarray(q) != 0):
        import sys

        # (atom_style sphere has no charge; the dump's q column has them)
        print(f"note: {path.name} holds no charges (atom_style sphere); lammps-dump writes them (q)", file=sys.stderr)
    d = 2.0 * np.asarray(r, dtype=float)
    density = np.asarray(m, dtype=float) / (np.pi / 6.0 * d**3)
    ntypes = int(mat.max()) + 1 if len(mat) else 1
    with open(path, "w") as fh:
        fh.write(
            f"LAMMPS data file (atom_style sphere, units si) by partflow {__version__}: {run_dir.name} at t = {t!r} s, step {step}\n\n"
        )
        fh.write(f"{len(r)} atoms\n{ntypes} atom types\n\n")
        for a, name in enumerate("xyz"):
            fh.write(f"{lo[a]!r} {hi[a]!r} {name}lo {name}hi\n")
        fh.write("\nAtoms # sphere\n\n")
        for k in range(len(r)):
            x = p[k]
            fh.write(
                f"{int(ids[k]) + 1} {int(mat[k]) + 1} {float(d[k])!r} {float(density[k])!r} {float(x[0])!r} {float(x[1])!r} {float(x[2])!r}\n"
            )
        fh.write("\nVelocities\n\n")
        for k in range(len(r)):
            u = v[k]
            o = w[k] if w is not None else (0.0, 0.0, 0.0)
            fh.write(f"{int(ids[k]) + 1} {float(u[0])!r} {float(u[1])!r} {float(u[2])!r} {float(o[0])!r} {float(o[1])!r} {float(o[2])!r}\n")


def mdanalysis_universe(run_dir: str | Path):
    """The run's ``trajectory.h5`` as an MDAnalysis Universe in one call: masses [kg], radii [m]
    and types (material names) as topology attributes, every frame at its physical time [s]
    (no unit conversion: MDAnalysis's labels say Å and ps, the numbers are partflow's SI).
    Needs MDAnalysis (``pip install MDAnalysis``) and the ``h5md`` output format."""
    import warnings

    try:
        import MDAnalysis as mda
    except ImportError:
        raise ExportError("mdanalysis_universe needs MDAnalysis (pip install MDAnalysis)") from None
    path = Path(run_dir) / "trajectory.h5"
    if not path.exists():
        raise ExportError(f'{path}: missing (run with output.formats including "h5md")')
    from .writers import check_layout, open_h5

    try:
        f = open_h5(path)
        with f:
            check_layout(f, path)
    except OSError as e:
        raise ExportError(str(e)) from None
    with open_h5(path) as f:
        a = f["particles/all"]
        n = a["position/value"].shape[1]
        mass, radius = a["mass"][()], a["radius"][()]
        species = a["species"][()] if "species" in a else np.zeros(n, dtype=np.int32)
        names = [x.decode() if isinstance(x, bytes) else str(x) for x in a["species"].attrs.get("names", [])] if "species" in a else []
    types = np.array([names[s] if 0 <= s < len(names) else str(s) for s in species], dtype=object)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (MDAnalysis warns about the H5MD groups partflow does not write)
        u = mda.Universe.empty(n, trajectory=True)
        u.add_TopologyAttr("masses", np.nan_to_num(mass, nan=0.0))
        u.add_TopologyAttr("radii", np.nan_to_num(radius, nan=0.0))
        u.add_TopologyAttr("types", types)
        u.load_new(str(path), format="H5MD", convert_units=False)
    return u
