"""[[walls]] and [[outlets]] through the CLI: the rebound laws in a wall's frame, an STL box
against the analytic box, a hopper's discharge and its outputs, a turning drum and the energy
balance, resume, and one-line errors for misplaced walls and unreadable meshes."""

import json

import h5py
import numpy as np
import pytest
from conftest import EXAMPLES, box_stl, one_line, read_csv, run_cli, run_in_process, write


PLANE = """
[run]
t_end = 0.6
[domain]
upper = [1, 1, 1]
[contact]
restitution = {e}
[[walls]]
type = "plane"
point = [0.5, 0.5, 0.2]
normal = [0, 0.2, 1]
[[particles]]
positions = [[0.5, 0.5, 0.5]]
velocities = [[0.3, -0.4, -1.0]]
radius = 0.02
mass = 1.0
[output]
formats = ["vtk"]
"""


@pytest.mark.parametrize("e", [1.0, 0.6])
def test_rebound_on_an_inclined_plane_in_its_frame(tmp_path, e):
    r = run_in_process("run", write(tmp_path, PLANE.format(e=e)), "--out", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    f = read_csv(tmp_path / "out" / "final.csv")
    v0 = np.array([0.3, -0.4, -1.0])
    v = np.array([f["vx"][0], f["vy"][0], f["vz"][0]])
    n = np.array([0, 0.2, 1.0]) / np.linalg.norm([0, 0.2, 1.0])
    assert v @ n == pytest.approx(-e * (v0 @ n), rel=1e-9)
    assert v - (v @ n) * n == pytest.approx(v0 - (v0 @ n) * n, abs=1e-12)
    # ParaView's reader opens the wall's surface (written with the vtk format)
    vtk = pytest.importorskip("vtk")
    rd = vtk.vtkXMLPolyDataReader()
    rd.SetFileName(str(tmp_path / "out" / "geometry.vtp"))
    rd.Update()
    poly = rd.GetOutput()
    assert poly.GetNumberOfCells() == 128 and poly.GetCellData().GetArray("wall") is not None
    lo, hi = np.array(poly.GetBounds()[0::2]), np.array(poly.GetBounds()[1::2])
    assert np.all(lo >= -1e-9) and np.all(hi <= 1 + 1e-9), "the plane is clipped to the box"


def _stl(path, lo, hi, binary):
    """A closed box [lo, hi]³ as 12 triangles (numpy-stl), split along different diagonals."""
    from stl import Mode
    from stl import mesh as stl_mesh

    c = np.array([[lo + (hi - lo) * (k >> a & 1) for a in range(3)] for k in range(8)])
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    tris = []
    for q in quads:
        tris += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    m = stl_mesh.Mesh(np.zeros(len(tris), dtype=stl_mesh.Mesh.dtype))
    m.vectors[:] = c[np.array(tris)]
    m.save(str(path), mode=Mode.BINARY if binary else Mode.ASCII)


BOXED = """
[run]
t_end = 1.5
record_every = 0.05
[domain]
lower = [{lo}, {lo}, {lo}]
upper = [{hi}, {hi}, {hi}]
[forces]
gravity = [0, 0, -3]
[contact]
restitution = 0.8
{walls}
[[particles]]
# at a face, into an edge, into a corner, obliquely, and one dropped onto a bottom edge
positions = [[0.5007, 0.4991, 0.5011], [0.3013, 0.2991, 0.6], [0.7013, 0.6987, 0.7], [0.2513, 0.6017, 0.4031], [0.1437, 0.5021, 0.3011]]
velocities = [[0, 0, -1], [-1, -1, 0], [1, 1, 1], [-0.7, 0.2, 0.9], [-0.5, 0, -0.5]]
radius = 0.03
mass = [1.0, 2.0, 1.5, 0.7, 1.2]
[output]
formats = ["h5md"]
"""


@pytest.mark.parametrize("binary", [False, True])
def test_stl_box_rebounds_as_the_analytic_box_and_holds_its_spheres(tmp_path, binary):
    _stl(tmp_path / "box.stl", 0.1, 0.9, binary)
    mesh = '[[walls]]\ntype = "mesh"\nfile = "box.stl"'
    a = run_in_process("run", write(tmp_path, BOXED.format(lo=0.1, hi=0.9, walls=""), "a.toml"), "--out", tmp_path / "a", "-q")
    b = run_in_process("run", write(tmp_path, BOXED.format(lo=0, hi=1, walls=mesh), "b.toml"), "--out", tmp_path / "b", "-q")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    fa, fb = read_csv(tmp_path / "a" / "final.csv"), read_csv(tmp_path / "b" / "final.csv")
    for k in ("x", "y", "z", "vx", "vy", "vz"):
        assert fb[k] == pytest.approx(fa[k], abs=1e-9), k
    with h5py.File(tmp_path / "b" / "trajectory.h5") as f:
        x = f["particles/all/position/value"][:]
    assert np.all(x - 0.03 >= 0.1 - 1e-4) and np.all(x + 0.03 <= 0.9 + 1e-4), "a sphere leaked through the mesh"
    sa, sb = read_csv(tmp_path / "a" / "series.csv"), read_csv(tmp_path / "b" / "series.csv")
    assert sb["dissipated_impact"] == pytest.approx(sa["dissipated_impact"], rel=1e-9, abs=1e-12)


HOPPER = """
[run]
t_end = 0.35
record_every = 0.01
[domain]
lower = [0, 0, -0.1]
upper = [0.2, 0.2, 0.3]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
friction_static = 0.5
friction_dynamic = 0.4
[[walls]]
type = "cone"
point = [0.1, 0.1, 0.0]
axis = [0, 0, 1]
radii = [0.02, 0.09]
extent = [0, 0.15]
[[walls]]
type = "cylinder"
point = [0.1, 0.1, 0.0]
axis = [0, 0, 1]
radius = 0.09
extent = [0.15, 0.3]
[[outlets]]
region = {{ lower = [0, 0, -0.1], upper = [0.2, 0.2, -0.05] }}
[[particles]]
count = 300
radius = [0.004, 0.005]
density = 2500
region = {{ lower = [0.01, 0.01, 0.05], upper = [0.19, 0.19, 0.29] }}
[output]
formats = {formats}
"""


def test_hopper_discharges_through_its_outlet(tmp_path):
    s = write(tmp_path, HOPPER.format(formats='["h5md", "vtk"]'))
    r = run_in_process("run", s, "--out", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    se = read_csv(out / "series.csv")
    d = se["discharged"]
    assert d[0] == 0 and d[-1] > 20 and np.all(np.diff(d) >= 0), d
    f = read_csv(out / "final.csv")
    assert len(f["id"]) == 300 - d[-1]
    assert se["discharged_mass"][-1] == pytest.approx(2500 * 4 / 3 * np.pi * np.mean(np.linspace(0.004, 0.005, 50) ** 3) * d[-1], rel=0.1)
    # the balance closes with what left
    e0 = se["total_energy"][0]
    imbalance = se["total_energy"] + se["discharged_energy"] - se["wall_work"] - e0
    assert np.abs(imbalance).max() < 1e-9 * e0
    # every particle stays inside the hopper until it leaves through the orifice
    with h5py.File(out / "trajectory.h5") as h:
        x = h["particles/all/position/value"][:]
        gone = np.isnan(x[-1, :, 0])
        assert gone.sum() == d[-1]
        last = x[-1][~gone]
        assert set(f["id"].astype(int)) == set(np.flatnonzero(~gone)), "final.csv ids are the rows still present"
        # once NaN, NaN for ever
        nan = np.isnan(x[:, :, 0])
        assert np.all(nan[1:] >= nan[:-1])
    above = last[:, 2] > 0.01
    rho = np.hypot(last[above, 0] - 0.1, last[above, 1] - 0.1)
    assert np.all(rho <= 0.09 + 1e-4)
    # walls.csv: a row per record and wall; the walls carry the bed's weight, pointing down
    w = read_csv(out / "walls.csv")
    assert len(w["time"]) == 2 * (len(se["time"]) - 1)
    fz = w["fz"][w["time"] > 0.2]
    assert np.mean(fz) < 0
    assert (out / "geometry.vtp").exists()


def test_hopper_resumes_bit_for_bit(tmp_path):
    s = write(tmp_path, HOPPER.format(formats='["h5md"]').replace("t_end = 0.35", "t_end = 0.2"))
    assert (
        run_in_process(
            "run", s, "--out", tmp_path / "straight", "-q", "--set", "run.t_end=0.3", "--set", "run.record_every=0.01"
        ).returncode
        == 0
    )
    assert run_in_process("run", s, "--out", tmp_path / "part", "-q", "--set", "run.record_every=0.01").returncode == 0
    r = run_in_process("resume", tmp_path / "part", "--t-end", "0.3", "-q")
    assert r.returncode == 0, r.stderr
    for name in ("final.csv", "walls.csv"):
        assert (tmp_path / "part" / name).read_bytes() == (tmp_path / "straight" / name).read_bytes(), name
    a, b = read_csv(tmp_path / "part" / "series.csv"), read_csv(tmp_path / "straight" / "series.csv")
    for k in ("discharged", "total_energy", "wall_work", "discharged_energy"):
        assert np.array_equal(a[k], b[k]), k


DRUM = """
[run]
t_end = 0.6
record_every = 0.05
[domain]
lower = [0, 0, 0]
upper = [0.1, 0.3, 0.3]
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.4
friction_static = 0.6
friction_dynamic = 0.5
[[walls]]
type = "cylinder"
point = [0.05, 0.15, 0.15]
axis = [1, 0, 0]
radius = 0.12
extent = [-0.05, 0.05]
angular_velocity = 4.0
[[particles]]
count = 200
radius = 0.006
density = 2500
region = { lower = [0.005, 0.06, 0.04], upper = [0.095, 0.24, 0.12] }
[output]
formats = ["plots"]
"""


def test_turning_drum_turns_its_bed_and_the_balance_closes(tmp_path):
    r = run_in_process("run", write(tmp_path, DRUM), "--out", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    f = read_csv(tmp_path / "out" / "final.csv")
    # ω = +4 about +x: the drum's +y side moves up and carries the bed up with it (the bed
    # leans; its centre of mass moves to +y), and the bed's weight, off the axis, turns
    # against the drum (a negative torque about x in walls.csv)
    com_y = np.average(f["y"], weights=f["mass"])
    assert com_y > 0.15 + 0.02, com_y
    w = read_csv(tmp_path / "out" / "walls.csv")
    assert np.mean(w["tx"][w["time"] > 0.3]) < 0
    se = read_csv(tmp_path / "out" / "series.csv")
    assert se["wall_work"][-1] > 0
    imbalance = se["total_energy"] - se["wall_work"] - se["total_energy"][0]
    assert np.abs(imbalance).max() < 1e-6 * se["wall_work"][-1]
    assert (tmp_path / "out" / "snapshot.png").exists()


def test_wall_and_particle_errors_are_one_line(tmp_path):
    base = PLANE.format(e=0.5)
    r = run_cli("run", write(tmp_path, base.replace("point = [0.5, 0.5, 0.2]", "point = [0.5, 0.5, 1.2]")), "--out", tmp_path / "o")
    assert "walls[0].point" in one_line(r, 2)
    r = run_cli(
        "run",
        write(
            tmp_path,
            base.replace("positions = [[0.5, 0.5, 0.5]]", "positions = [[0.5, 0.5, 0.5], [0.5, 0.5, 0.1]]")
            .replace("mass = 1.0", "mass = [1.0, 1.0]")
            .replace("velocities = [[0.3, -0.4, -1.0]]", ""),
        ),
        "--out",
        tmp_path / "o",
    )
    assert "particles[0].positions[1]: outside walls[0]" in one_line(r, 2)
    r = run_cli("run", write(tmp_path, base.replace("normal = [0, 0.2, 1]", "radius = 0.1")), "--out", tmp_path / "o")
    assert "walls[0].radius: unknown key for a plane (a key of cylinder walls)" in one_line(r, 2)
    (tmp_path / "bad.stl").write_bytes(b"solid x\nfacet normal 0 0 1\n outer loop\n  vertex 0 0\n")
    mesh = base.replace('type = "plane"\npoint = [0.5, 0.5, 0.2]\nnormal = [0, 0.2, 1]', 'type = "mesh"\nfile = "bad.stl"')
    r = run_cli("run", write(tmp_path, mesh), "--out", tmp_path / "o")
    assert "walls[0].file" in one_line(r, 2)
    r = run_cli("run", write(tmp_path, mesh.replace("bad.stl", "missing.stl")), "--out", tmp_path / "o")
    assert "no such file" in one_line(r, 2)


def test_degenerate_triangles_are_dropped_with_a_note(tmp_path):
    from stl import mesh as stl_mesh

    _stl(tmp_path / "box.stl", 0.1, 0.9, True)
    m = stl_mesh.Mesh.from_file(str(tmp_path / "box.stl"))
    extra = np.zeros(2, dtype=stl_mesh.Mesh.dtype)
    extra["vectors"][0] = [[0.2, 0.2, 0.1], [0.2, 0.2, 0.1], [0.3, 0.2, 0.1]]  # repeated vertex
    extra["vectors"][1] = [[0.2, 0.2, 0.1], [0.3, 0.2, 0.1], [0.4, 0.2, 0.1]]  # zero area
    stl_mesh.Mesh(np.concatenate([m.data, extra])).save(str(tmp_path / "box.stl"))
    s = write(tmp_path, BOXED.format(lo=0, hi=1, walls='[[walls]]\ntype = "mesh"\nfile = "box.stl"').replace("t_end = 1.5", "t_end = 0.1"))
    r = run_cli("run", s, "--out", tmp_path / "o", "-q")
    assert r.returncode == 0, r.stderr
    assert "walls[0]: dropped 2 of 14 triangles" in r.stderr


PISTON = """
[run]
t_end = 0.5
record_every = 0.1
[domain]
upper = [1, 1, 1]
[contact]
restitution = 1.0
[[walls]]
type = "plane"
point = [0.5, 0.5, 0.9]
normal = [0, 0, -1]
velocity = [0, 0, -0.8]
[[particles]]
positions = [[0.5, 0.5, 0.6]]
radius = 0.02
mass = 2.0
[output]
formats = ["vtk"]
"""


def test_moving_piston_through_the_cli_and_its_geometry_series(tmp_path):
    r = run_in_process("run", write(tmp_path, PISTON), "--out", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    assert read_csv(out / "final.csv")["vz"][0] == pytest.approx(-1.6, rel=1e-9)
    se = read_csv(out / "series.csv")
    assert se["wall_work"][-1] == pytest.approx(0.5 * 2.0 * 1.6**2, rel=1e-9)
    # one surface per frame, the plane lower by 0.8 m/s × the frame's time
    import xml.etree.ElementTree as ET

    from partflow.plots import read_vtp

    frames = [(float(d.get("timestep")), d.get("file")) for d in ET.parse(out / "geometry.pvd").getroot().iter("DataSet")]
    assert [t for t, _ in frames] == pytest.approx([0, 0.1, 0.2, 0.3, 0.4, 0.5])
    for t, f in frames:
        v, _ = read_vtp(out / f)
        assert v[:, 2] == pytest.approx(np.full(len(v), 0.9 - 0.8 * t), abs=1e-12)


def test_generated_groups_fill_only_where_the_walls_allow(tmp_path):
    """A lattice group and a dense random group (the melted lattice: 0.47 of the drum's volume)
    in a box that is mostly outside a cylinder: every sphere lies wholly inside it."""
    s = tmp_path / "melt.toml"
    s.write_text(
        """[run]
t_end = 0.005
[domain]
upper = [0.1, 0.1, 0.1]
[contact]
restitution = 0.5
[[walls]]
type = "cylinder"
point = [0.05, 0.05, 0]
axis = [0, 0, 1]
radius = 0.04
extent = [0, 0.1]
[[particles]]
count = 200
radius = 0.002
density = 2500
arrangement = "lattice"
region = { lower = [0.0, 0.0, 0.0], upper = [0.1, 0.1, 0.02] }
[[particles]]
count = 7000
radius = 0.002
density = 2500
[output]
formats = []
"""
    )
    r = run_in_process("run", s, "--out", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    f = read_csv(tmp_path / "out" / "final.csv")
    assert len(f["x"]) == 7200
    rho = np.hypot(f["x"] - 0.05, f["y"] - 0.05)
    assert np.all(rho + f["radius"] <= 0.04 + 1e-9)


def test_paraview_view_shows_the_walls(tmp_path):
    """pvpython view.py draws the walls (geometry.vtp) with the spheres: the picture differs
    from the same view with the walls' file taken away."""
    import shutil

    if not shutil.which("pvpython") or not shutil.which("Xvfb"):
        pytest.skip("ParaView's pvpython with Xvfb is not installed (apt-get install paraview xvfb)")
    import matplotlib.image as mpimg

    from partflow.plots import run_on_virtual_display

    s = write(tmp_path, HOPPER.format(formats='["vtk"]').replace("t_end = 0.35", "t_end = 0.02").replace("count = 300", "count = 60"))
    out = tmp_path / "out"
    assert run_in_process("run", s, "--out", out, "-q").returncode == 0
    shots = []
    for name in ("with.png", "without.png"):
        # (a virtual display waited for, its start retried: see run_on_virtual_display)
        r = run_on_virtual_display(["pvpython", str(out / "view.py"), str(tmp_path / name)])
        assert r.returncode == 0, r.stderr[-500:]
        shots.append(mpimg.imread(tmp_path / name))
        if name == "with.png":
            (out / "geometry.vtp").rename(tmp_path / "geometry.vtp")
    diff = np.abs(shots[0] - shots[1]).mean()
    assert diff > 0.003, diff  # (0.015 measured; 0 when nothing differs)


@pytest.mark.parametrize(
    "wall,message",
    [
        ('type = "plane"\npoint = [0.5, 0.5, 0.2]\nnormal = "up"', "walls[0].normal: expected a list of 3 numbers"),
        ('type = "plane"\npoint = [0.5, 0.5, 0.2]\nnormal = [0, 0, 0]', "walls[0].normal: must be a non-zero vector"),
        ('type = "cylinder"\npoint = [0.5, 0.5, 0.2]\naxis = [0, 0, 1]\nradius = -1', "walls[0].radius: must be > 0"),
        (
            'type = "cylinder"\npoint = [0.5, 0.5, 0.2]\naxis = [0, 0, 1]\nradius = 0.6\nextent = [0, 0.5]',
            "walls[0].radius: the wall's rim",
        ),
        ('type = "cone"\npoint = [0.5, 0.5, 0.1]\naxis = [0, 0, 1]\nradii = [0.1, 0.2]\nextent = [0.5, 0.1]', "walls[0].extent: to = 0.1"),
        ('type = "cone"\npoint = [0.5, 0.5, 0.1]\naxis = [0, 0, 1]\nradii = [0.1]', "walls[0].radii: expected [r0, r1]"),
        ('type = "mesh"\nfile = "adir"', "walls[0].file:"),
        ('type = "mesh"\nfile = 3', "walls[0].file: expected a file name"),
        ('type = "sphere"', "walls[0].type: 'sphere' is not one of"),
        (
            'type = "cylinder"\npoint = [0.5, 0.5, 0.2]\naxis = [0, 0, 1]\nradius = 0.3\nangular_velocity = [1, 0, 0]',
            "angular_velocity: expected a number",
        ),
        ('type = "plane"\npoint = [0.5, 0.5, 0.2]\nnormal = [0, 0, 1]\nvelocity = [1e400, 0, 0]', "walls[0].velocity[0]: must be finite"),
        ('type = "plane"\npoint = [0.5, 0.5, 0.2]\nnormal = [0, 0, 1]\nmaterial = "steel"', 'walls[0].material: unknown material "steel"'),
    ],
)
def test_bad_wall_keys_are_one_line(tmp_path, wall, message):
    (tmp_path / "adir").mkdir()
    s = write(
        tmp_path, PLANE.format(e=0.5).split("[[walls]]")[0] + "[[walls]]\n" + wall + "\n[[particles]]" + PLANE.split("[[particles]]")[1]
    )
    assert message in one_line(run_cli("run", s, "--out", tmp_path / "o"), 2)


def test_drum_example_books_no_runaway_self_stress(tmp_path):
    """The drum example without rotation, on a rough lining (μ 2.5 > 1), makes wedges whose friction feeds the normal
    impulse that allows it: the sweeps cannot settle them. Warm-started from one step to the
    next, the unsettled impulses grew into a self-stress that the turning wall worked against:
    by t = 0.25 s it had done 4.8 J of work on a bed holding 0.18 J, booked as 5.9 J of
    overlap correction and 4.3 J of impacts (10⁵ J by 0.5 s; it all cancelled in the
    balance). A solve's unsettled contacts now start the next step cold: 0.27 J of wall
    work, 0.02 J of correction."""
    drum = EXAMPLES / "drum" / "drum.toml"
    lining = [
        "--set",
        "integrator.rotation=false",
        "--set",
        "domain.walls.friction_static=2.5",
        "--set",
        "domain.walls.friction_dynamic=2.0",
        "--set",
        "integrator.dt_max=1e-3",  # (the example's step before it rotated)
    ]
    r = run_in_process("run", drum, "--out", tmp_path / "out", "-q", "--set", "run.t_end=0.25", "--set", "output.formats=[]", *lining)
    assert r.returncode == 0, r.stderr
    e = json.loads((tmp_path / "out" / "summary.json").read_text())["energy"]
    bed = e["final"]  # the bed's kinetic + potential energy, as the summary books it
    assert 0.1 < bed < 0.3, e
    assert e["wall_work"] < 3 * bed and e["overlap_correction"] < 0.5 * bed, e
    assert abs(e["imbalance"]) < 1e-9, e
    # the initial energy as it was (the series' total at t = 0), the walls' work its own entry
    se = np.genfromtxt(tmp_path / "out" / "series.csv", delimiter=",", names=True)
    assert e["initial"] == se["total_energy"][0] and e["wall_work"] == se["wall_work"][-1], e


def test_a_run_whose_solves_stop_at_their_cap_says_what_to_change(tmp_path):
    """The rotating drum at the default dt_max = 1e-3 s: 22 % of its solves by 0.15 s stop at
    the sweep cap with impulses still changing (55 % over 2 s); one warning line names the
    remedy, a shorter dt_max (the example's 1e-4 s: none at the cap, 2.4 times faster)."""
    drum = EXAMPLES / "drum" / "drum.toml"
    args = ["--set", "run.t_end=0.15", "--set", "output.formats=[]", "--set", "integrator.dt_max=1e-3"]
    r = run_cli("run", drum, "--out", tmp_path / "out", *args)
    assert r.returncode == 0, r.stderr
    warn = [line for line in r.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warn) == 1 and "integrator.dt_max" in warn[0] and "stopped at the cap" in warn[0], r.stderr


CARRIED = """
[run]
t_end = {t}
[domain]
lower = [-0.1, -0.1, -0.1]
upper = [1.5, 0.3, 0.3]
[forces]
gravity = [0.0, 0.0, -9.81]
[contact]
restitution = 0.5
friction_static = 0.3
friction_dynamic = 0.3
[[walls]]
type = "mesh"
file = "box.stl"
velocity = [{v}, 0.0, 0.0]
[[particles]]
count = 60
radius = 0.005
density = 2500
region = {{ lower = [0.03, 0.03, 0.03], upper = [0.17, 0.17, 0.17] }}
[output]
formats = ["h5md"]
every = {every}
"""


@pytest.mark.parametrize("v", [10.0, 100.0])
def test_a_fast_mesh_box_carries_its_spheres_and_none_leaks(tmp_path, v):
    """#29: a mesh box [0.02, 0.18]³ set moving at 10 or 100 m/s with spheres inside passed
    through them (at 10 m/s each step moved the walls 8 mm, more than a radius, past spheres
    that were no contact at its start; then the run died at dt_min). The walls' surface speed
    now bounds the steps and the skin: every sphere stays inside the moving box, every frame."""
    box_stl(tmp_path)
    t = 1.2 / v
    r = run_in_process("run", write(tmp_path, CARRIED.format(t=t, v=v, every=t / 6)), "--out", tmp_path / "o", "-q")
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "o" / "trajectory.h5") as f:
        x, times = f["particles/all/position/value"][:], f["particles/all/position/time"][:]
    shift = np.stack([v * times, 0 * times, 0 * times], axis=1)[:, None, :]
    inside = np.abs(x - 0.1 - shift) <= 0.08 - 0.005 + 1e-4
    assert inside.all(), f"{(~inside.all(axis=2)).sum()} sphere-frames outside the moving box"


SQUEEZE = """
[run]
t_end = 0.44
[domain]
upper = [0.2, 0.2, 0.5]
[forces]
gravity = [0.0, 0.0, -9.81]
[contact]
restitution = 0.5
friction_static = 0.3
friction_dynamic = 0.3
[[walls]]
type = "plane"
point = [0.1, 0.1, 0.45]
normal = [0.0, 0.0, -1.0]
velocity = [0.0, 0.0, -1.0]
[[particles]]
count = 20
radius = 0.01
density = 2500
region = { lower = [0.02, 0.02, 0.02], upper = [0.18, 0.18, 0.1] }
[output]
formats = []
"""


def test_spheres_squeezed_by_a_piston_stop_the_run_in_one_line(tmp_path):
    """#29: a piston coming down to 1 cm above the floor crushed spheres of radius 1 cm to
    their centres (z ~ 1e-5 m) with exit 0. A contact whose overlap passes a quarter radius
    stops the run (exit 1, one line naming the particle and what it overlaps), its series and
    checkpoint kept;
    and a fixed step that lets the piston move more than half a radius is refused at once."""
    r = run_cli("run", write(tmp_path, SQUEEZE), "--out", tmp_path / "o", "-q")
    msg = one_line(r, 1)
    assert "overlaps" in msg and "a quarter of its radius" in msg, msg
    assert (tmp_path / "o" / "series.csv").exists() and (tmp_path / "o" / "checkpoint.bin").exists()
    fixed = SQUEEZE.replace("[run]", "[integrator]\nadaptive = false\ndt = 6e-3\n[run]")
    msg = one_line(run_cli("run", write(tmp_path, fixed, "f.toml"), "--out", tmp_path / "f", "-q"), 1)
    assert "walls[0]'s surface" in msg and "integrator.dt below" in msg, msg


CONE_GAS = """
[run]
t_end = 0.02
[domain]
upper = [0.2, 0.2, 0.3]
[contact]
restitution = 0.9
[[walls]]
type = "cone"
point = [0.1, 0.1, 0.0]
axis = [0, 0, 1]
radii = [0.03, 0.095]
extent = [{z0}, 0.3]
[[particles]]
count = 300
radius = 0.003
density = 2500
region = {{ lower = [0.04, 0.04, 0.15], upper = [0.16, 0.16, 0.27] }}
velocity_spread = {spread}
[output]
formats = []
"""


def test_a_cone_gas_keeps_its_spheres_and_may_leave_by_the_open_end(tmp_path):
    """#29 item 1: a gas at 100 m/s of spread in a cone from the floor to the lid (closed)
    keeps every sphere inside it; in a cone open at the bottom, spheres that fall out and go around
    under its rim are not taken for crossing it (the end-of-step guard rejected every step of
    such a sphere, down to dt_min)."""
    r = run_in_process("run", write(tmp_path, CONE_GAS.format(z0=0.0, spread=100.0), "c.toml"), "--out", tmp_path / "c", "-q")
    assert r.returncode == 0, r.stderr
    f = read_csv(tmp_path / "c" / "final.csv")
    rho = np.hypot(f["x"] - 0.1, f["y"] - 0.1)
    allowed = 0.03 + (0.095 - 0.03) * f["z"] / 0.3  # the cone's radius at each height
    assert np.all(rho <= allowed - f["radius"] + 1e-4), (rho - allowed + f["radius"]).max()
    r = run_in_process("run", write(tmp_path, CONE_GAS.format(z0=0.02, spread=30.0), "o.toml"), "--out", tmp_path / "o", "-q")
    assert r.returncode == 0, r.stderr
