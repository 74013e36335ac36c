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
    """Imports pyplot and draws one tiny figure (font loading), so a later
    plot starts at once; safe to run in a background thread while the core simulates."""
    try:
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(1, 1))
        ax.plot([0, 1], [0, 1], label="x")
        ax.legend()
        fig.canvas.draw()
        plt.close(fig)
    except Exception:  # the real plots will report it
        pass


#: Most particles drawn in ``snapshot.png`` (a random subset beyond that, named in the title).
SNAPSHOT_MAX = 3000


def read_csv(path: Path, empty: bool = False) -> dict[str, np.ndarray]:
    """A CSV with a header row as a dict of float arrays (with ``empty``, a file of a header
    alone gives empty arrays; else it is an error)."""
    from .records import read_text

    fh = io.StringIO(read_text(path), newline="")  # (a FIFO or a directory: OSError, one line)
    header = next(csv.reader(fh), None)
    body = fh.read()
    if header and empty and not body.strip():
        return {k: np.zeros(0) for k in header}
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


def read_series(path: Path) -> dict[str, np.ndarray]:
    """series.csv as :func:`read_csv` gives it, checked: ValueError (one line) unless it has
    partflow's columns and rows at finite times in order."""
    from .records import SERIES_COLUMNS

    s = read_csv(path)
    missing = [c for c in SERIES_COLUMNS if c not in s]
    if missing:
        raise ValueError(f"not a partflow series.csv (no column {missing[0]})")
    t = s["time"]
    if not np.isfinite(t).all() or np.any(np.diff(t) < 0):
        raise ValueError("its times are not finite and in order")
    return s


def read_final(path: Path) -> dict[str, np.ndarray]:
    """final.csv as :func:`read_csv` gives it (a header alone: no particles left), checked:
    ValueError (one line) unless it has partflow's columns and unique whole ids."""
    from .records import FINAL_COLUMNS

    c = read_csv(path, empty=True)
    missing = [k for k in FINAL_COLUMNS if k not in c]
    if missing:
        raise ValueError(f"not a partflow final.csv (no column {missing[0]})")
    ids = c["id"]
    if not np.isfinite(ids).all() or np.any(ids != np.round(ids)) or np.any(ids < 0) or len(np.unique(ids)) != len(ids):
        raise ValueError("its ids are not distinct whole numbers")
    return c


#: What the plots say of the colour scale of speeds: the 1st to 99th percentiles, so that one
#: fast sphere does not wash the others out (faster and slower ones take the end colours).
ROBUST = "colour scale: 1st–99th percentile"


def robust_range(values) -> tuple[float, float]:
    """(1st, 99th) percentile of the finite ``values``, widened to a non-empty range."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return 0.0, 1.0
    lo, hi = (float(x) for x in np.percentile(v, [1.0, 99.0]))
    return lo, hi if hi > lo else lo + max(abs(lo) * 1e-6, 1e-12)


def energy_plot(series: dict, path: Path):
    """The energy ledger over time [J against s]; with walls, outlets or pours also what came
    in and went out, and the balance that stays constant when the ledger closes."""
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
    outside = [series[k] for k in ("wall_work", "discharged_energy", "added_energy") if k in series]
    if any(np.any(x != 0) for x in outside):
        if np.any(series["wall_work"] != 0):
            ax.plot(t, series["wall_work"], label="work of the moving walls")
        if np.any(series["discharged_energy"] != 0):
            ax.plot(t, series["discharged_energy"], label="carried out by the outlets")
        if np.any(series["added_energy"] != 0):
            ax.plot(t, series["added_energy"], label="brought in (pours, set by hand)")
        balance = series["total_energy"] + series["discharged_energy"] - series["wall_work"] - series["added_energy"]
        ax.plot(t, balance, "k:", label="total + carried out − wall work − brought in (constant)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("energy [J]")
    ax.legend(fontsize=8)
    ax.set_title("energy ledger")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def temperature_plot(series: dict, path: Path):
    """Granular temperature and the bulk vs relative kinetic energy [J against s]."""
    plt = _pyplot()
    t = series["time"]
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    a.plot(t, series["granular_temperature"])
    a.set_ylabel("granular temperature [J]")
    a.set_title("granular temperature Σ m |v − v_cm|² / (3N), an energy", fontsize=9)
    b.plot(t, series["bulk_kinetic_energy"], label="bulk (centre of mass)")
    b.plot(t, series["relative_kinetic_energy"], label="relative to the centre of mass")
    b.set_xlabel("time [s]")
    b.set_ylabel("kinetic energy [J]")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _front_view(ax, lo, hi) -> None:
    """The box seen from the front (−y) on ``ax``: its outline, limits with a margin, equal
    aspect, axes in metres."""
    from matplotlib.patches import Rectangle

    w, hgt = hi[0] - lo[0], hi[2] - lo[2]
    ax.add_patch(Rectangle((lo[0], lo[2]), w, hgt, fill=False, edgecolor="black", linewidth=1.2))
    pad = 0.02 * max(w, hgt)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[2] - pad, hi[2] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")


def snapshot_plot(final: dict, path: Path, domain=None, walls=None):
    """The final state seen from the front (−y), every sphere a disc of its true radius,
    coloured by speed and drawn back to front, inside the box; above :data:`SNAPSHOT_MAX`
    particles a slab around the middle of the box holding about that many, named in the
    title. ``walls``: (vertices ``[k, 3]``, triangles ``[m, 3]``) drawn as their edges, faint,
    behind the spheres."""
    plt = _pyplot()
    from matplotlib.collections import EllipseCollection

    x, y, z, radius = final["x"], final["y"], final["z"], final["radius"]
    with np.errstate(all="ignore"):
        speed = np.sqrt(final["vx"] ** 2 + final["vy"] ** 2 + final["vz"] ** 2)
    n = len(radius)
    if domain is None:
        lo = [x.min() - radius.max(), y.min() - radius.max(), z.min() - radius.max()]
        hi = [x.max() + radius.max(), y.max() + radius.max(), z.max() + radius.max()]
    else:
        lo, hi = domain
    title = f"{n:,} particles, seen from the front"
    keep = np.arange(n)
    if n > SNAPSHOT_MAX:
        # the slab |y − y_mid| < h holding SNAPSHOT_MAX particles
        mid = 0.5 * (lo[1] + hi[1])
        h = np.sort(np.abs(y - mid))[SNAPSHOT_MAX - 1]
        keep = np.nonzero(np.abs(y - mid) <= h)[0]
        title = f"{len(keep):,} of {n:,} particles: the slab |y − {mid:.3g}| ≤ {h:.3g}, seen from the front"
    order = keep[np.argsort(-y[keep])]  # farthest first: nearer spheres are drawn over them
    w, hgt = hi[0] - lo[0], hi[2] - lo[2]
    fig, ax = plt.subplots(figsize=(6.4, min(9.0, max(3.0, 5.6 * hgt / max(w, 1e-300)))))
    vmin, vmax = robust_range(speed)
    if n:
        discs = EllipseCollection(
            2 * radius[order],
            2 * radius[order],
            np.zeros(len(order)),
            units="xy",
            offsets=np.column_stack([x[order], z[order]]),
            offset_transform=ax.transData,
            cmap="viridis",
            edgecolors="0.15",
            linewidths=0.3,
        )
        discs.set_array(speed[order])
        discs.set_clim(vmin, vmax)
        ax.add_collection(discs)
        fig.colorbar(discs, ax=ax, shrink=0.8, extend="both", label=f"speed [m/s] ({ROBUST})")
    _front_view(ax, lo, hi)
    if walls is not None and len(walls[1]):
        from matplotlib.collections import LineCollection

        v, t = walls
        edges = np.unique(np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1), axis=0)
        seg = v[edges][:, :, [0, 2]]
        ax.add_collection(LineCollection(seg, colors="0.45", linewidths=0.4, alpha=0.35, zorder=0))
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def read_vtp(path: Path):
    """(vertices ``[k, 3]``, triangles ``[m, 3]``) of a geometry.vtp partflow wrote (ASCII
    PolyData), or None where there is none."""
    import xml.etree.ElementTree as ET

    from .records import read_file

    if not Path(path).exists():
        return None
    try:
        root = ET.fromstring(read_file(path))
        arrays = {a.get("Name"): a.text for a in root.iter("DataArray")}
        points = next(a.text for a in root.iter("DataArray") if a.get("NumberOfComponents") == "3")
        v = np.array((points or "").split(), dtype=float).reshape(-1, 3)
        t = np.array((arrays.get("connectivity") or "").split(), dtype=np.int64).reshape(-1, 3)
        if len(t) and (t.min() < 0 or t.max() >= len(v)):
            raise ValueError("a triangle's corner is not one of its points")
    except (ET.ParseError, StopIteration, ValueError) as e:
        raise ValueError(f"{Path(path).name} is damaged ({' '.join(str(e).split())[:100] or 'no points'})") from None
    return v, t


def _domain(run_dir: Path):
    import tomllib

    from .records import read_text

    p = run_dir / "scenario.toml"
    if not p.exists():
        return None
    try:
        d = tomllib.loads(read_text(p))["domain"]
        lo, hi = [float(x) for x in d["lower"]], [float(x) for x in d["upper"]]
        if len(lo) != 3 or len(hi) != 3:
            raise ValueError("domain.lower and upper are not three numbers each")
    except KeyError as e:
        raise ValueError(f"scenario.toml is damaged (no {e} key)") from None
    except (TypeError, ValueError) as e:  # (TOMLDecodeError is a ValueError)
        raise ValueError(f"scenario.toml is damaged ({' '.join(str(e).split())[:100]})") from None
    return lo, hi


def plot_dir(run_dir: str | Path) -> list[Path]:
    """Writes the three plots of a run directory from its CSV outputs; returns their paths."""
    run_dir = Path(run_dir)
    # everything read (and a damaged file refused, ValueError or OSError naming it) before
    # anything is drawn: a refused plot changes nothing
    series = _read(read_series, run_dir / "series.csv")
    final = _read(read_final, run_dir / "final.csv") if (run_dir / "final.csv").exists() else {}
    domain = walls = None
    if len(final.get("radius", ())):
        domain, walls = _domain(run_dir), read_vtp(run_dir / "geometry.vtp")
    out = [run_dir / "energy.png", run_dir / "temperature.png"]
    energy_plot(series, out[0])
    temperature_plot(series, out[1])
    if len(final.get("radius", ())):
        # (a run that ends without particles, all gone through the outlets, has no snapshot)
        snapshot_plot(final, run_dir / "snapshot.png", domain, walls)
        out.append(run_dir / "snapshot.png")
    return out


def _read(reader, path: Path):
    """``reader(path)``, a damaged file's error naming it (one line)."""
    try:
        return reader(path)
    except OSError as e:
        raise OSError(f"{path}: {e.strerror or e}") from None
    except (ValueError, KeyError, IndexError) as e:
        raise ValueError(f"{path} is damaged ({' '.join(str(e).split())[:120]})") from None


def movie(run_dir: str | Path, fps: int = 10) -> Path:
    """``movie.gif`` from the frames of ``trajectory.h5`` (Pillow, shipped with matplotlib): the
    spheres seen from the front (−y) as discs of their true radius, drawn back to front, inside
    the box, coloured by speed on one scale for the whole movie (the 1st–99th percentile of
    every frame's speeds) with its colour bar."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.collections import EllipseCollection

    run_dir = Path(run_dir)
    path = run_dir / "trajectory.h5"
    if not path.exists():
        raise FileNotFoundError('trajectory.h5 (run with output.formats including "h5md")')
    from .writers import check_layout, open_h5

    # (OSError, one line: a file cut short or damaged, which HDF5's SWMR reader would retry
    # for minutes, or datasets that do not agree)
    with open_h5(path) as f:
        frames = check_layout(f, path)
        try:
            pos = f["particles/all/position/value"][:]
            vel = f["particles/all/velocity/value"][:]
            times = f["particles/all/position/time"][:]
            radius = f["particles/all/radius"][:]
        except (KeyError, RuntimeError, ValueError, OSError) as e:
            raise OSError(f"{path} is damaged ({' '.join(str(e).split())[:120]})") from None
    if frames == 0:
        raise ValueError(f"{path} holds no frame")
    dom = _domain(run_dir)
    plt = _pyplot()
    with np.errstate(all="ignore"):
        speed = np.linalg.norm(vel, axis=2)
    vmin, vmax = robust_range(speed)
    if dom is None:
        ok = np.isfinite(pos[..., 0])
        r = np.nanmax(radius) if np.isfinite(radius).any() else 0.0
        lo = [float(np.nanmin(pos[..., a][ok])) - r for a in range(3)]
        hi = [float(np.nanmax(pos[..., a][ok])) + r for a in range(3)]
    else:
        lo, hi = dom
    w, hgt = hi[0] - lo[0], hi[2] - lo[2]
    fig, ax = plt.subplots(figsize=(5.6, min(8.0, max(3.0, 5.0 * hgt / max(w, 1e-300)))))
    _front_view(ax, lo, hi)
    ax.locator_params(nbins=5)
    discs = EllipseCollection([], [], [], units="xy", offsets=np.zeros((0, 2)), offset_transform=ax.transData, cmap="viridis")
    discs.set_edgecolor("0.15")
    discs.set_linewidth(0.2)
    discs.set_clim(vmin, vmax)
    ax.add_collection(discs)
    fig.colorbar(discs, ax=ax, shrink=0.8, extend="both", label=f"speed [m/s] ({ROBUST})")
    title = ax.set_title("", fontsize=9)
    fig.tight_layout()

    def draw(k):
        have = np.nonzero(np.isfinite(pos[k, :, 0]) & np.isfinite(radius))[0]
        order = have[np.argsort(-pos[k, have, 1])]  # farthest first
        d = 2 * radius[order]
        discs.set_widths(d)
        discs.set_heights(d)
        discs.set_angles(np.zeros(len(order)))
        discs.set_offsets(pos[k][order][:, [0, 2]])
        discs.set_array(speed[k, order])
        title.set_text(f"t = {times[k]:.4g} s, {len(order):,} particles, seen from the front")
        return (discs, title)

    anim = FuncAnimation(fig, draw, frames=len(times), blit=False)
    out = run_dir / "movie.gif"
    anim.save(out, writer=PillowWriter(fps=fps), dpi=90)
    plt.close(fig)
    return out


#: The ParaView state of a run, written beside ``particles.pvd``: ``pvpython view.py`` (or
#: ``paraview --script=view.py``) shows the spheres at their true radius, coloured by speed,
#: inside the box; ``pvpython view.py PNG`` saves that view offscreen.
VIEW_PY = """\"\"\"ParaView view of this run: pvpython view.py [render.png] (or paraview --script=view.py).\"\"\"
import os
import sys

from paraview.simple import (
    ColorBy, GetActiveViewOrCreate, GetColorTransferFunction, GetScalarBar, Glyph, Outline, PVDReader, Render,
    ResetCamera, SaveScreenshot, Show, XMLPolyDataReader, XMLRectilinearGridReader, GetAnimationScene,
)

here = os.path.dirname(os.path.abspath(__file__))
particles = PVDReader(FileName=os.path.join(here, "particles.pvd"))
GetAnimationScene().UpdateAnimationUsingDataTimeSteps()
GetAnimationScene().AnimationTime = particles.TimestepValues[-1] if particles.TimestepValues else 0.0
spheres = Glyph(Input=particles, GlyphType="Sphere")
spheres.ScaleArray = ["POINTS", "radius"]
spheres.ScaleFactor = 2.0  # the glyph is a sphere of radius 0.5: scaled by the diameter
spheres.GlyphMode = "All Points"
spheres.GlyphType.ThetaResolution = 16
spheres.GlyphType.PhiResolution = 16
view = GetActiveViewOrCreate("RenderView")
shown = Show(spheres, view)
ColorBy(shown, ("POINTS", "speed"))
# the colour scale from the 1st to the 99th percentile of the speeds (one fast sphere would
# wash the others out), stated on the colour bar
from paraview import servermanager
from vtk.util.numpy_support import vtk_to_numpy
import numpy as np
speeds = vtk_to_numpy(servermanager.Fetch(particles).GetPointData().GetArray("speed"))
lo, hi = np.percentile(speeds, [1.0, 99.0]) if len(speeds) else (0.0, 1.0)
lut = GetColorTransferFunction("speed")
lut.RescaleTransferFunction(float(lo), float(max(hi, lo + 1e-12)))
shown.SetScalarBarVisibility(view, True)
bar = GetScalarBar(lut, view)
bar.Title = "speed [m/s]"
bar.ComponentTitle = "(1st-99th percentile)"
box = Outline(Input=XMLRectilinearGridReader(FileName=[os.path.join(here, "box.vtr")]))
Show(box, view).DiffuseColor = [0.0, 0.0, 0.0]
# the walls, translucent, coloured by their index: a series when they move, else one surface
for name, reader in (("geometry.pvd", PVDReader), ("geometry.vtp", XMLPolyDataReader)):
    if os.path.exists(os.path.join(here, name)):
        walls = Show(reader(FileName=os.path.join(here, name)), view)
        walls.Opacity = 0.25
        break
view.CameraPosition = [1.0, -2.5, 1.2]
view.CameraViewUp = [0.0, 0.0, 1.0]
ResetCamera()
Render()
if len(sys.argv) > 1:
    SaveScreenshot(sys.argv[1], view, ImageResolution=[900, 900])
    print("wrote", sys.argv[1])
"""


def write_view(run_dir: str | Path) -> Path:
    """Writes ``view.py``, the run's ParaView state (:data:`VIEW_PY`)."""
    path = Path(run_dir) / "view.py"
    path.write_text(VIEW_PY)
    return path


def run_on_virtual_display(cmd: list[str], timeout: float = 600, attempts: int = 4):
    """Runs ``cmd`` with its own X server (Xvfb, 1280 × 1024 × 24) on a free display, started
    and waited for before ``cmd`` and stopped after it; returns the CompletedProcess of the
    first attempt that exits 0, else of the last. On this machine ``xvfb-run -a`` handed
    pvpython a display that refused it ("bad X server connection", SIGABRT) in about 1 run of
    4, more under load: an X server resets when its last client leaves, and a connection
    during the reset fails. Here the server runs with ``-noreset`` and is waited for until its
    socket answers (8 of 8 first attempts then drew); a failed start is still retried."""
    import os
    import shutil
    import socket
    import subprocess
    import time

    def answers(path: str) -> bool:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as so:
            try:
                so.connect(path)
                return True
            except OSError:
                return False

    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise FileNotFoundError("Xvfb (apt-get install xvfb)")
    r = None
    for _ in range(attempts):
        display = next(d for d in range(99, 400) if not os.path.exists(f"/tmp/.X11-unix/X{d}") and not os.path.exists(f"/tmp/.X{d}-lock"))
        server = subprocess.Popen(
            [xvfb, f":{display}", "-screen", "0", "1280x1024x24", "-nolisten", "tcp", "-noreset"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            # the server answers on its socket once it is up (the file exists a moment before)
            sock, deadline = f"/tmp/.X11-unix/X{display}", time.monotonic() + 30
            while server.poll() is None and time.monotonic() < deadline and not (os.path.exists(sock) and answers(sock)):
                time.sleep(0.05)
            time.sleep(0.5)
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=dict(os.environ, DISPLAY=f":{display}"))
        finally:
            server.terminate()
            try:
                server.wait(5)
            except subprocess.TimeoutExpired:
                server.kill()
        if r.returncode == 0:
            return r
    return r


#: How the last :func:`render` drew its picture (the CLI says it).
RENDERED_WITH = ""


def render(run_dir: str | Path) -> Path:
    """``render.png``: the last frame's spheres at their true radius, coloured by speed, in the
    box, headless: with ParaView's ``pvpython`` (running ``view.py``, offscreen, else under a
    virtual display with ``xvfb-run``) when on the PATH, else with pyvista (VTK's own readers,
    offscreen). :data:`RENDERED_WITH` says which. Raises RuntimeError when neither works."""
    global RENDERED_WITH
    import shutil
    import subprocess

    run_dir = Path(run_dir)
    png = run_dir / "render.png"
    if not (run_dir / "particles.pvd").exists():
        raise FileNotFoundError('particles.pvd (run with output.formats including "vtk")')
    tried = []
    pvpython = shutil.which("pvpython")
    if pvpython:
        view = write_view(run_dir)
        # ParaView builds with EGL or OSMesa render offscreen; Debian's (Qt, X) needs a
        # virtual display
        # a virtual display first where Xvfb is installed (Debian's ParaView, built for X,
        # crashes with --force-offscreen-rendering; an EGL or OSMesa build draws either way)
        commands = [("ParaView pvpython, offscreen", [pvpython, "--force-offscreen-rendering", str(view), str(png)], False)]
        if shutil.which("Xvfb"):
            commands.insert(0, ("ParaView pvpython on a virtual display (Xvfb)", [pvpython, str(view), str(png)], True))
        for how, cmd, virtual in commands:
            png.unlink(missing_ok=True)
            r = run_on_virtual_display(cmd) if virtual else subprocess.run(cmd, capture_output=True, text=True, timeout=600)
            if r.returncode == 0 and png.exists():
                RENDERED_WITH = how
                return png
            tried.append(f"{' '.join(cmd[:2])}: exit {r.returncode}")
    try:
        import pyvista as pv
    except ImportError:
        what = "; ".join(tried) if tried else "neither is installed"
        raise RuntimeError(
            f"--render needs ParaView's pvpython (apt-get install paraview xvfb) or pyvista (pip install pyvista): {what}"
        ) from None
    import xml.etree.ElementTree as ET

    frames = [d.get("file") for d in ET.parse(run_dir / "particles.pvd").getroot().iter("DataSet")]
    cloud = pv.read(run_dir / frames[-1])
    glyphs = cloud.glyph(geom=pv.Sphere(radius=1.0, theta_resolution=16, phi_resolution=16), scale="radius", orient=False)
    p = pv.Plotter(off_screen=True, window_size=(900, 900))
    clim = robust_range(cloud["speed"])
    p.add_mesh(glyphs, scalars="speed", cmap="viridis", clim=clim, scalar_bar_args={"title": f"speed [m/s] ({ROBUST})"})
    p.add_mesh(pv.read(run_dir / "box.vtr").outline(), color="black", line_width=2)
    p.camera_position = [(1.0, -2.5, 1.2), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)]
    p.reset_camera()
    p.screenshot(str(png))
    p.close()
    RENDERED_WITH = "pyvista, offscreen" + (f" (pvpython did not: {'; '.join(tried)})" if tried else " (no pvpython on the PATH)")
    return png
