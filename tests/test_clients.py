"""The outputs opened by the tools people analyse with: MDAnalysis (H5MD, LAMMPS dump, XYZ),
ParaView's pvpython (view.py), pyvista, and the snapshot drawn at the particles' true size."""

import csv
import shutil
import subprocess
import warnings

import h5py
import numpy as np
import pytest
from conftest import run_cli, run_in_process, write

POUR = """
[run]
t_end = 0.12
record_every = 0.01
seed = 5
{units}
[output]
every = 0.02
[domain]
upper = [0.1, 0.1, 0.2]
periodic = [true, false, false]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
[[particles]]
count = 150
region = {{ lower = [0, 0, 0.0], upper = [0.1, 0.1, 0.1] }}
radius = [0.004, 0.005]
density = 2500
[[sources]]
rate = 500
stop = 0.1
interval = 0.02
region = {{ lower = [0, 0, 0.14], upper = [0.1, 0.1, 0.2] }}
radius = 0.004
density = 2500
"""


@pytest.fixture(scope="module")
def fixed(tmp_path_factory):
    """The same without the pour: a constant particle count (MDAnalysis's XYZ reader needs one)."""
    d = tmp_path_factory.mktemp("fixed")
    text = POUR.format(units="")
    r = run_in_process("run", write(d, text[: text.index("[[sources]]")]), "--out", d / "out", "-q")
    assert r.returncode == 0, r.stderr
    return d / "out"


@pytest.fixture(scope="module")
def pour(tmp_path_factory):
    d = tmp_path_factory.mktemp("clients")
    r = run_in_process("run", write(d, POUR.format(units="")), "--out", d / "out", "-q")
    assert r.returncode == 0, r.stderr
    return d / "out"


def final(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    pos = np.array([[float(r[k]) for k in "xyz"] for r in rows])
    vel = np.array([[float(r[k]) for k in ("vx", "vy", "vz")] for r in rows])
    return pos, vel


def test_mdanalysis_reads_trajectory_h5_as_it_is(pour):
    mda = pytest.importorskip("MDAnalysis")
    with h5py.File(pour / "trajectory.h5", "r") as f:
        n = f["particles/all/position/value"].shape[1]
        times = f["particles/all/position/time"][:]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (MDAnalysis warns about missing optional groups)
        u = mda.Universe.empty(n, trajectory=True)
        # no unit attributes without [run] units: MDAnalysis is told not to convert
        u.load_new(str(pour / "trajectory.h5"), format="H5MD", convert_units=False)
    try:
        assert u.trajectory.n_frames == len(times)
        for ts, t in zip(u.trajectory, times):
            assert ts.time == pytest.approx(t) and list(ts.dimensions[:3]) == pytest.approx([0.1, 0.1, 0.2])
        u.trajectory[-1]
        pos, vel = final(pour / "final.csv")
        assert len(pos) == n  # the pour has filled every row by the end
        assert np.array_equal(u.atoms.positions, pos.astype(np.float32))
        assert np.array_equal(u.atoms.velocities, vel.astype(np.float32))
        u.trajectory[1]  # particles not yet poured are NaN rows
        assert np.isnan(u.atoms.positions[-1]).all() and np.isfinite(u.atoms.positions[0]).all()
    finally:
        u.trajectory.close()


def test_si_units_put_unit_attributes_into_trajectory_h5(tmp_path):
    r = run_in_process(
        "run", write(tmp_path, POUR.format(units='units = "si"').replace("t_end = 0.12", "t_end = 0.02")), "--out", tmp_path / "o", "-q"
    )
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "o" / "trajectory.h5", "r") as f:
        a = f["particles/all"]
        got = {k: a[k].attrs["unit"] for k in ("position/value", "velocity/value", "position/time", "box/edges/value", "radius", "mass")}
        assert got == {
            "position/value": "m",
            "velocity/value": "m s-1",
            "position/time": "s",
            "box/edges/value": "m",
            "radius": "m",
            "mass": "kg",
        }
        assert f["observables/kinetic_energy/value"].attrs["unit"] == "kg m2 s-2"
    r = run_cli("run", write(tmp_path, POUR.format(units='units = "cgs"'), "b.toml"), "--out", tmp_path / "b", "-q")
    assert r.returncode == 2 and r.stderr.startswith("error: run.units: 'cgs' is not \"si\"")


@pytest.mark.parametrize("fmt", ["lammps-dump", "xyz"])
def test_export_reads_back_with_mdanalysis(fixed, tmp_path, fmt):
    mda = pytest.importorskip("MDAnalysis")
    pour = fixed
    # (MDAnalysis 2.11 does not read ITEM: TIME: --no-time leaves it out)
    r = run_in_process("export", pour, "--format", fmt, "--out", tmp_path / f"t.{fmt}", *(["--no-time"] if fmt == "lammps-dump" else []))
    assert r.returncode == 0, r.stderr
    with h5py.File(pour / "trajectory.h5", "r") as f:
        nframes = f["particles/all/position/value"].shape[0]
        first = np.isfinite(f["particles/all/position/value"][0][:, 0]).sum()
    pos, vel = final(pour / "final.csv")
    warnings.simplefilter("ignore")  # (MDAnalysis warns of a missing time step; restored by pytest)
    if fmt == "lammps-dump":
        u = mda.Universe(str(tmp_path / f"t.{fmt}"), format="LAMMPSDUMP", lammps_coordinate_convention="unscaled")
    else:
        u = mda.Universe(str(tmp_path / f"t.{fmt}"), format="XYZ")
    assert u.trajectory.n_frames == nframes
    u.trajectory[-1]
    # (MDAnalysis keeps float32; the dump sorts by id, which is the particle's index + 1)
    assert np.allclose(u.atoms.positions, pos, rtol=1e-6, atol=1e-9)
    if fmt == "lammps-dump":
        assert np.allclose(u.atoms.velocities, vel, rtol=1e-6, atol=1e-9)
        assert list(u.dimensions[:3]) == pytest.approx([0.1, 0.1, 0.2])
    assert first == len(pos)
    r = run_cli("export", pour, "--format", "pdb")
    assert r.returncode == 2 and r.stderr.startswith("error: --format: 'pdb' is not one of xyz, lammps-dump, lammps-data")


def test_lammps_dump_carries_physical_time_and_a_name_mdanalysis_knows(fixed, tmp_path):
    mda = pytest.importorskip("MDAnalysis")
    r = run_in_process("export", fixed, "--format", "lammps-dump")
    assert r.returncode == 0, r.stderr
    path = fixed / "trajectory.lammpsdump"
    with h5py.File(fixed / "trajectory.h5", "r") as f:
        times = f["particles/all/position/time"][:]
    text = path.read_text()
    assert text.startswith("ITEM: TIME\n") and text.count("ITEM: TIME\n") == len(times)
    got = [float(x.split("\n")[0]) for x in text.split("ITEM: TIME\n")[1:]]
    assert got == list(times)  # exactly the frames' times [s]
    warnings.simplefilter("ignore")
    r = run_in_process("export", fixed, "--format", "lammps-dump", "--no-time")
    assert r.returncode == 0 and "ITEM: TIME\n" not in path.read_text()
    u = mda.Universe(str(path), lammps_coordinate_convention="unscaled")  # format from the name
    assert u.trajectory.n_frames == len(times)


def test_lammps_data_gives_each_sphere_its_mass_and_mdanalysis_loads_masses_radii_times(fixed, tmp_path):
    import partflow

    r = run_in_process("export", fixed, "--format", "lammps-data", "--out", tmp_path / "final.data")
    assert r.returncode == 0, r.stderr
    with open(fixed / "final.csv") as fh:
        rows = list(csv.DictReader(fh))
    lines = (tmp_path / "final.data").read_text().splitlines()
    assert f"{len(rows)} atoms" in lines
    atoms = lines[lines.index("Atoms # sphere") + 2 : lines.index("Atoms # sphere") + 2 + len(rows)]
    by_id = {int(a.split()[0]): a.split() for a in atoms}
    for row in rows:
        _, _, d, rho, x, y, z = by_id[int(row["id"]) + 1]
        # what LAMMPS's atom_style sphere makes of diameter and density: the sphere's mass
        assert float(rho) * np.pi / 6 * float(d) ** 3 == pytest.approx(float(row["mass"]), rel=1e-14)
        assert float(d) == 2 * float(row["radius"]) and [float(x), float(y), float(z)] == [float(row[k]) for k in "xyz"]
    pytest.importorskip("MDAnalysis")
    u = partflow.mdanalysis_universe(fixed)
    try:
        with h5py.File(fixed / "trajectory.h5", "r") as f:
            times, mass, radius = f["particles/all/position/time"][:], f["particles/all/mass"][:], f["particles/all/radius"][:]
        assert [ts.time for ts in u.trajectory] == pytest.approx(list(times))
        assert np.allclose(u.atoms.masses, mass) and np.allclose(u.atoms.radii, radius)
    finally:
        u.trajectory.close()


def _not_blank(png):
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    return img.std() > 0.02 and img.shape[0] >= 500


def test_view_py_renders_with_pvpython(pour, tmp_path):
    if not shutil.which("pvpython") or not shutil.which("Xvfb"):
        pytest.skip("ParaView's pvpython with Xvfb is not installed (apt-get install paraview xvfb)")
    from partflow.plots import run_on_virtual_display

    assert (pour / "view.py").exists()
    png = tmp_path / "pv.png"
    # (Debian's ParaView needs an X server: a virtual one, waited for; see run_on_virtual_display)
    r = run_on_virtual_display(["pvpython", str(pour / "view.py"), str(png)])
    assert r.returncode == 0 and png.exists(), r.stderr[-500:]
    assert _not_blank(png)


def test_plot_render_writes_render_png_or_says_what_is_missing(pour, tmp_path):
    d = tmp_path / "copy"
    shutil.copytree(pour, d)
    if shutil.which("pvpython") or __import__("importlib").util.find_spec("pyvista"):
        r = run_in_process("plot", d, "--render")
        assert r.returncode == 0, r.stderr
        assert _not_blank(d / "render.png")
        # it says which renderer drew it (headless: pvpython offscreen or on a virtual display,
        # else pyvista, naming why pvpython did not: view.py's own test checks pvpython draws)
        line = next((x for x in r.stdout.splitlines() if x.startswith("render.png drawn with ")), "")
        assert "ParaView pvpython" in line or ("pyvista" in line and ("pvpython did not" in line) == bool(shutil.which("pvpython"))), (
            r.stdout
        )
    # without either: one line, exit 2
    hide = tmp_path / "hide"
    hide.mkdir()
    (hide / "pyvista.py").write_text("raise ImportError('hidden for the test')\n")
    import os

    env = dict(os.environ, PATH="/nonexistent", PYTHONPATH=f"{hide}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    r = run_cli("plot", d, "--render", env=env)
    assert r.returncode == 2 and r.stderr.startswith("error: plot: --render needs ParaView's pvpython"), r.stderr
    assert r.stderr.count("\n") == 1


def test_snapshot_draws_spheres_at_their_true_size(tmp_path):
    """Two spheres of radius 0.1 and 0.2 in a unit box: across the row through their centres
    the discs are 1 : 2 wide in the image (data-scaled, not point-sized markers); above
    SNAPSHOT_MAX particles, a slab named in the title."""
    import matplotlib.image as mpimg

    from partflow.plots import SNAPSHOT_MAX, snapshot_plot

    f = {k: np.array(v, float) for k, v in {"x": [0.25, 0.7], "y": [0.5, 0.5], "z": [0.5, 0.5], "radius": [0.1, 0.2]}.items()}
    f |= {k: np.zeros(2) for k in ("vx", "vy", "vz")}
    snapshot_plot(f, tmp_path / "s.png", ([0, 0, 0], [1, 1, 1]))
    img = mpimg.imread(tmp_path / "s.png")[..., :3]
    dark = img.mean(axis=2) < 0.5
    best = (0, 0)
    for row in dark[:, : int(0.75 * dark.shape[1])]:
        edges = np.diff(np.concatenate([[0], row.astype(int), [0]]))
        runs = np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]
        runs = sorted(r for r in runs if r < 0.5 * len(row))[-2:]  # (not the box's outline)
        if len(runs) == 2 and sum(runs) > sum(best):
            best = (runs[0], runs[1])
    assert best[0] > 20 and 1.8 < best[1] / best[0] < 2.2, best
    n = SNAPSHOT_MAX * 3
    rng = np.random.default_rng(1)
    big = {k: rng.random(n) for k in ("x", "y", "z")} | {"radius": np.full(n, 0.005)} | {k: np.zeros(n) for k in ("vx", "vy", "vz")}
    import matplotlib

    titles = []
    orig = matplotlib.axes.Axes.set_title
    matplotlib.axes.Axes.set_title = lambda self, t, **kw: titles.append(t) or orig(self, t, **kw)
    try:
        snapshot_plot(big, tmp_path / "b.png", ([0, 0, 0], [1, 1, 1]))
    finally:
        matplotlib.axes.Axes.set_title = orig
    assert titles and titles[0].startswith(f"{SNAPSHOT_MAX:,} of {n:,} particles: the slab"), titles


def test_lammps_reads_the_data_file_and_the_dump(fixed, tmp_path):
    """LAMMPS's own read_data gives every sphere its mass and radius from final.data, and its
    read_dump takes the dump with ITEM: TIME (Debian's lammps; skipped where it is missing)."""
    lmp = shutil.which("lmp") or shutil.which("lmp_serial")
    if lmp is None:
        pytest.skip("LAMMPS (apt-get install lammps) is not installed")
    for fmt in ("lammps-data", "lammps-dump"):
        r = run_in_process("export", fixed, "--format", fmt, "--out", tmp_path / ("final.data" if fmt == "lammps-data" else "t.lammpsdump"))
        assert r.returncode == 0, r.stderr
    steps = [int(x.split("\n")[1]) for x in (tmp_path / "t.lammpsdump").read_text().split("ITEM: TIMESTEP")[1:]]
    (tmp_path / "in.check").write_text(
        "units si\natom_style sphere\nboundary p f f\nread_data final.data\n"
        "write_dump all custom check.dump id mass radius x y z vx vy vz modify sort id format float %.17g\n"
        f"read_dump t.lammpsdump {steps[-1]} x y z vx vy vz box yes\n"
    )
    p = subprocess.run([lmp, "-in", "in.check", "-log", "none"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "ERROR" not in p.stdout, p.stdout[-2000:]
    with open(fixed / "final.csv") as fh:
        rows = list(csv.DictReader(fh))
    lines = (tmp_path / "check.dump").read_text().splitlines()
    atoms = [x.split() for x in lines[lines.index("ITEM: ATOMS id mass radius x y z vx vy vz") + 1 :]]
    assert len(atoms) == len(rows)
    by_id = {int(a[0]): a for a in atoms}
    for row in rows:
        a = by_id[int(row["id"]) + 1]
        assert float(a[1]) == pytest.approx(float(row["mass"]), rel=1e-12)
        assert float(a[2]) == pytest.approx(float(row["radius"]), rel=1e-15)
        assert [float(x) for x in a[3:6]] == pytest.approx([float(row[k]) for k in "xyz"], rel=1e-15)
    assert f"{len(rows)} atoms replaced" in p.stdout
