"""Plots of a run directory: ``energy.png``, ``temperature.png``, ``snapshot.png`` and a movie."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def warm_up() -> None:
    """Imports pyplot and the 3D axes and draws one tiny figure (font loading), so a later
    plot starts at once; safe to run in a background thread while the core simulates."""
    try:
        plt = _pyplot()
        from mpl_toolkits.mplot3d import Axes3D  # noqa: F401

        fig, ax = plt.subplots(figsize=(1, 1))
        ax.plot([0, 1], [0, 1], label="x")
        ax.legend()
        fig.canvas.draw()
        plt.close(fig)
    except Exception:  # the real plots will report it
        pass


#: Most particles drawn in ``snapshot.png`` (a random subset beyond that, named in the title).
SNAPSHOT_MAX = 3000


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """A CSV with a header row as a dict of float arrays."""
    with open(path, newline="") as fh:
        header = next(csv.reader(fh), None)
        body = fh.read()
    if not header or not body.strip():
        raise ValueError(f"{path.name} has no rows")
    # (text columns, such as final.csv's `material`, come back as string arrays)
    text = [i for i, k in enumerate(header) if k == "material"]
    nums = [i for i in range(len(header)) if i not in text]
    data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, usecols=nums)
    out = {header[i]: data[:, c].copy() for c, i in enumerate(nums)}
    for i in text:
        out[header[i]] = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=1, usecols=[i], dtype=str)
    return out


def energy_plot(series: dict, path: Path):
    """The energy ledger over time."""
    plt = _pyplot()
    t = series["time"]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(t, series["kinetic_energy"], label="kinetic")
    ax.plot(t, series["potential_energy"], label="potential (gravity + near-field)")
    ax.plot(t, series["dissipated_impact"], label="dissipated by impact")
    ax.plot(t, series["dissipated_friction"], label="dissipated by friction")
    if np.any(series["correction_energy"] != 0):
        ax.plot(t, -series["correction_energy"], label="overlap correction (added, −)")
    ax.plot(t, series["total_energy"], "k--", label="total (kinetic + potential + dissipated)")
    ax.set_xlabel("time")
    ax.set_ylabel("energy")
    ax.legend(fontsize=8)
    ax.set_title("energy ledger")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def temperature_plot(series: dict, path: Path):
    """Granular temperature, and the bulk vs relative kinetic energy."""
    plt = _pyplot()
    t = series["time"]
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    a.plot(t, series["granular_temperature"])
    a.set_ylabel("granular temperature")
    b.plot(t, series["bulk_kinetic_energy"], label="bulk (centre of mass)")
    b.plot(t, series["relative_kinetic_energy"], label="relative to the centre of mass")
    b.set_xlabel("time")
    b.set_ylabel("kinetic energy")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _scatter3d(ax, pos, speed, radius, vmax, domain=None):
    s = 4000 * (radius / max(radius.max(), 1e-300)) ** 2 * (30 / max(len(radius), 30)) ** (2 / 3) + 1
    sc = ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], c=speed, s=s, cmap="viridis", vmin=0, vmax=vmax, depthshade=True)
    if domain is not None:
        lo, hi = domain
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(np.subtract(hi, lo))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    return sc


def snapshot_plot(final: dict, path: Path, domain=None):
    """3D view of a state coloured by speed."""
    plt = _pyplot()
    pos = np.stack([final["x"], final["y"], final["z"]], axis=1)
    with np.errstate(all="ignore"):
        speed = np.sqrt(final["vx"] ** 2 + final["vy"] ** 2 + final["vz"] ** 2)
    radius = final["radius"]
    n = len(radius)
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    if n > SNAPSHOT_MAX:
        keep = np.sort(np.random.default_rng(0).choice(n, SNAPSHOT_MAX, replace=False))
        ax.set_title(f"{SNAPSHOT_MAX:,} of {n:,} particles (random subset)", fontsize=9)
        pos, radius, shown = pos[keep], radius[keep], speed[keep]
    else:
        shown = speed
    sc = _scatter3d(ax, pos, shown, radius, max(speed.max(), 1e-12), domain)
    fig.colorbar(sc, ax=ax, shrink=0.6, label="speed")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _domain(run_dir: Path):
    import tomllib

    p = run_dir / "scenario.toml"
    if not p.exists():
        return None
    d = tomllib.loads(p.read_text())["domain"]
    return d["lower"], d["upper"]


def plot_dir(run_dir: str | Path) -> list[Path]:
    """Writes the three plots of a run directory from its CSV outputs; returns their paths."""
    run_dir = Path(run_dir)
    series = read_csv(run_dir / "series.csv")
    out = [run_dir / "energy.png", run_dir / "temperature.png"]
    energy_plot(series, out[0])
    temperature_plot(series, out[1])
    if (run_dir / "final.csv").exists():
        snapshot_plot(read_csv(run_dir / "final.csv"), run_dir / "snapshot.png", _domain(run_dir))
        out.append(run_dir / "snapshot.png")
    return out


def movie(run_dir: str | Path, fps: int = 10) -> Path:
    """``movie.gif`` from the frames of ``trajectory.h5`` (Pillow, shipped with matplotlib)."""
    import h5py
    from matplotlib.animation import FuncAnimation, PillowWriter

    run_dir = Path(run_dir)
    path = run_dir / "trajectory.h5"
    if not path.exists():
        raise FileNotFoundError('trajectory.h5 (run with output.formats including "h5md")')
    plt = _pyplot()
    with h5py.File(path, "r", libver="latest", swmr=True) as f:
        pos = f["particles/all/position/value"][:]
        vel = f["particles/all/velocity/value"][:]
        times = f["particles/all/position/time"][:]
        radius = f["particles/all/radius"][:]
    with np.errstate(all="ignore"):
        speed = np.linalg.norm(vel, axis=2)
    vmax = max(float(speed.max()), 1e-12)
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")
    dom = _domain(run_dir)

    def draw(k):
        ax.clear()
        _scatter3d(ax, pos[k], speed[k], radius, vmax, dom)
        ax.set_title(f"t = {times[k]:.4g}")

    anim = FuncAnimation(fig, draw, frames=len(times))
    out = run_dir / "movie.gif"
    anim.save(out, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return out
