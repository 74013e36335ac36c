"""A fluid, charges and external fields from the scenario file to every output: the keys and
their refusals, final.csv's charge, the H5MD and VTK arrays, flow.vti, the ledger's new
columns, grid flows read from .npz and .vti, pours with charges, a resume bit for bit. The
mechanics against analytic results is crates/partflow-core/tests/environment.rs."""

import csv
import json

import h5py
import numpy as np
import pytest
from conftest import run_cli, run_in_process, write

import partflow
from partflow.records import SERIES_COLUMNS

SCENE = """[run]
t_end = {t_end}
record_every = 0.02
seed = 5
units = "si"
[domain]
upper = [0.1, 0.1, 0.1]
[forces]
gravity = [0, 0, -9.81]
magnetic_field = [0, 0, 0.5]
[fluid]
density = 1.2
viscosity = 1.8e-5
field = {{ type = "vortex", center = [0.05, 0.05, 0.05], angular_velocity = 8.0 }}
[coulomb]
cutoff = 0.012
[contact]
restitution = 0.7
friction_static = 0.3
friction_dynamic = 0.2
[output]
formats = ["h5md", "vtk"]
checkpoint_every = 0.05
[[materials]]
name = "plus"
charge = 2e-9
[[materials]]
name = "minus"
charge = -2e-9
[[particles]]
count = 40
radius = 0.003
density = 2500
material = "plus"
velocity_spread = 0.1
[[particles]]
count = 40
radius = 0.003
density = 2500
material = "minus"
velocity_spread = 0.1
[[sources]]
rate = 100
count = 5
region = {{ lower = [0.02, 0.02, 0.08], upper = [0.08, 0.08, 0.095] }}
radius = 0.002
density = 1000
charge = 5e-10
"""


def rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_charges_in_a_fluid_reach_every_output_and_resume_bit_for_bit(tmp_path):
    sc = write(tmp_path, SCENE.format(t_end=0.1))
    p = run_in_process("run", sc, "--out", tmp_path / "a", "-q")
    assert p.returncode == 0, p.stderr
    a = tmp_path / "a"
    final = rows(a / "final.csv")
    assert list(final[0])[-2:] == ["charge", "material"]
    q = sorted({float(r["charge"]) for r in final})
    assert q == [-2e-9, 5e-10, 2e-9], "materials' charges and the pour's own"
    assert len(final) == 85
    series = rows(a / "series.csv")
    assert list(series[0])[-3:] == ["electric_energy", "drag_work", "field_work"]
    assert list(series[0])[:23] == list(SERIES_COLUMNS)
    last = series[-1]
    assert float(last["drag_work"]) < 0, "still-ish air slows the spheres"
    assert float(last["electric_energy"]) != 0.0
    s = json.loads((a / "summary.json").read_text())
    e = s["energy"]
    assert e["drag_work"] == float(last["drag_work"]) and "field_work" in e
    # the balance, with the work of the fluid and the fields from outside
    scale = abs(e["initial"]) + abs(e["drag_work"]) + e["added"]
    assert abs(e["imbalance"]) < 1e-4 * scale, e
    sim_keys = s["similitude"]
    assert sim_keys["particle Reynolds number Re_p, max"] >= sim_keys["particle Reynolds number Re_p, min"] > 0
    assert sim_keys["Stokes number St = tau_p / tau_flow"] > 0
    with h5py.File(a / "trajectory.h5") as f:
        assert f["particles/all/charge"].attrs["unit"] == "C"
        assert f["particles/all/charge"].shape == (85,)
        for name in ("drag_work", "field_work", "electric_energy"):
            assert name in f["observables"]
    vtu = sorted((a / "vtk").glob("particles_*.vtu"))[-1].read_bytes()
    assert b'Name="charge"' in vtu
    # the exports carry the charges: extended XYZ's charge column, LAMMPS's q
    assert run_in_process("export", a, "--format", "xyz").returncode == 0
    lines = (a / "trajectory.xyz").read_text().splitlines()
    assert ":charge:R:1" in lines[1]
    assert run_in_process("export", a, "--format", "lammps-dump").returncode == 0
    dump = (a / "trajectory.lammpsdump").read_text()
    assert "ITEM: ATOMS id type x y z vx vy vz radius mass q\n" in dump
    # the flow as ParaView reads it: the vortex u = Ω ẑ × (r − c) at the grid's points
    vtk = pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.util.numpy_support import vtk_to_numpy

    r = vtk.vtkXMLImageDataReader()
    r.SetFileName(str(a / "flow.vti"))
    r.Update()
    img = r.GetOutput()
    u = vtk_to_numpy(img.GetPointData().GetArray("velocity"))
    pts = np.array([img.GetPoint(i) for i in range(img.GetNumberOfPoints())])
    want = np.stack([-8.0 * (pts[:, 1] - 0.05), 8.0 * (pts[:, 0] - 0.05), 0 * pts[:, 0]], axis=1)
    assert np.allclose(u, want, atol=1e-12)
    # resumed from its checkpoint to 0.16 s: the straight run's bytes
    p = run_in_process("resume", a, "--t-end", 0.16, "-q")
    assert p.returncode == 0, p.stderr
    assert run_in_process("run", write(tmp_path, SCENE.format(t_end=0.16), "b.toml"), "--out", tmp_path / "b", "-q").returncode == 0
    assert (a / "final.csv").read_bytes() == (tmp_path / "b" / "final.csv").read_bytes()


ONE = """[run]
t_end = 0.05
record_every = 0.01
[integrator]
tol = 1e-10
[domain]
upper = [0.1, 0.1, 0.1]
[fluid]
density = 1000
viscosity = 1e-3
drag = "stokes"
{flow}
[contact]
restitution = 0.5
[output]
formats = []
[[particles]]
positions = [[0.03, 0.05, 0.07]]
velocities = [[0.0, 0.0, -0.01]]
radius = 0.001
density = 2500
"""


def _final(tmp_path, name, flow):
    out = tmp_path / name
    p = run_in_process("run", write(tmp_path, ONE.format(flow=flow), name + ".toml"), "--out", out, "-q")
    assert p.returncode == 0, p.stderr
    return np.array([[float(r[c]) for c in ("x", "y", "z", "vx", "vy", "vz")] for r in rows(out / "final.csv")])


def test_a_grid_flow_from_npz_or_vti_interpolates_as_the_analytic_field(tmp_path):
    # u = 3 (z − 0.02) x̂ on nodes 0.025 m apart, over a box a little larger than the domain:
    # trilinear interpolation of a linear field is exact, so the path is the shear's
    shear = 'field = { type = "shear", rate = 3.0, axis = "x", gradient_axis = "z", offset = 0.02 }'
    want = _final(tmp_path, "shear", shear)
    axes = [np.linspace(-0.025, 0.125, 7)] * 3
    x, y, z = np.meshgrid(*axes, indexing="ij")
    v = np.stack([3.0 * (z - 0.02), 0 * x, 0 * x], axis=-1)
    np.savez(tmp_path / "flow.npz", origin=[-0.025] * 3, spacing=[0.025] * 3, velocity=v)
    got = _final(tmp_path, "npz", 'field = { type = "grid", file = "flow.npz" }')
    assert np.allclose(got, want, rtol=0, atol=1e-12 * 0.1), (got, want)
    assert abs(got[0, 3]) > 1e-3, "the shear moved it"
    vtk = pytest.importorskip("vtkmodules.vtkCommonDataModel")
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    img = vtk.vtkImageData()
    img.SetDimensions(7, 7, 7)
    img.SetOrigin(-0.025, -0.025, -0.025)
    img.SetSpacing(0.025, 0.025, 0.025)
    arr = numpy_to_vtk(np.ascontiguousarray(v.transpose(2, 1, 0, 3).reshape(-1, 3)), deep=True)
    arr.SetName("velocity")
    img.GetPointData().AddArray(arr)
    w = vtkXMLImageDataWriter()
    w.SetFileName(str(tmp_path / "flow.vti"))
    w.SetInputData(img)
    w.Write()
    got = _final(tmp_path, "vti", 'field = { type = "grid", file = "flow.vti" }')
    assert np.allclose(got, want, rtol=0, atol=1e-12 * 0.1)


@pytest.mark.parametrize(
    "change, message",
    [
        (("fluid.field", '{ type = "swirl" }'), 'type = "shear", "vortex" or "grid"'),
        (("fluid.field", '{ type = "shear", rate = 1.0, axis = "x" }'), "fluid.field.gradient_axis: missing"),
        (("fluid.field", '{ type = "shear", rate = 1.0, axis = "x", gradient_axis = "x" }'), "must differ from axis"),
        (("fluid.field", '{ type = "vortex", center = [0, 0, 0], angular_velocity = 1.0, spin = 2 }'), "fluid.field.spin: unknown key"),
        (("fluid.field", '{ type = "grid", file = "nowhere.npz" }'), "nowhere.npz: no such file"),
        (("fluid.field", '{ type = "grid", file = "small.npz" }'), "must cover the box"),
        (("fluid.field", '{ type = "grid", file = "flow.csv" }'), "expected a .vti or .npz"),
        (("fluid.viscosity", "0.0"), "fluid.viscosity: must be > 0"),
        (("fluid.drag", '"newton"'), "fluid.drag"),
        (("fluid.velocity", "[1.0, 0.0]"), "fluid.velocity"),
        (("coulomb.cutoff", "-1.0"), "coulomb.cutoff"),
        (("forces.electric_field", '"strong"'), "forces.electric_field"),
        (("particles[0].charge", '"lots"'), "particles[0].charge"),
        (("fluid.field", '{ type = "shear", rate = 1.0, axis = ["x"], gradient_axis = "z" }'), "fluid.field.axis: ['x'] is not"),
        (("fluid.field", '{ type = ["shear"] }'), 'type = "shear", "vortex" or "grid"'),
        (("fluid.field", '{ type = "grid", file = "complex.npz" }'), "the arrays must be real numbers"),
        (("domain.periodic", "[false, false, true]"), "gradient_axis z needs that axis walled"),
    ],
)
def test_bad_fluids_and_charges_are_refused_in_one_line(tmp_path, change, message):
    np.savez(tmp_path / "small.npz", origin=[0.0] * 3, spacing=[0.01] * 3, velocity=np.zeros((3, 3, 3, 3)))
    np.savez(tmp_path / "complex.npz", origin=[0.0] * 3, spacing=[0.1] * 3, velocity=np.zeros((3, 3, 3, 3)) + 1j)
    key, value = change
    shear = 'field = { type = "shear", rate = 1.0, axis = "x", gradient_axis = "z" }' if key == "domain.periodic" else ""
    text = ONE.format(flow=shear) + "[coulomb]\ncutoff = 0.01\n"
    sc = write(tmp_path, text)
    p = run_cli("run", sc, "--out", tmp_path / "o", "-q", "--set", f"{key}={value}", cwd=tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert message in p.stderr and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_a_periodic_box_takes_a_coulomb_cutoff_below_its_half(tmp_path):
    text = ONE.format(flow="").replace("upper = [0.1, 0.1, 0.1]", "upper = [0.1, 0.1, 0.1]\nperiodic = [true, false, false]")
    sc = write(tmp_path, text + "[coulomb]\ncutoff = 0.06\n")
    p = run_cli("run", sc, "--out", tmp_path / "o", "-q")
    assert p.returncode == 2 and "coulomb.cutoff: 0.06 m is not below half the periodic box along x (0.05 m)" in p.stderr, p.stderr


def test_the_api_shows_charges_and_notes_charges_nothing_acts_on(tmp_path):
    sc = partflow.Scenario.from_toml(write(tmp_path, SCENE.format(t_end=0.01)))
    sim = partflow.Simulation(sc)
    assert set(sim.physics) == {"charge", "fluid"}
    assert sorted(set(sim.charge)) == [-2e-9, 2e-9]
    assert sim.series_columns()[-3:] == ("electric_energy", "drag_work", "field_work")
    assert "charge" in sim.output_fields()
    u = sim.flow_at([[0.06, 0.05, 0.0]])
    assert np.allclose(u, [[0.0, 0.08, 0.0]])
    # a vortex's axis of any length, normalised as the walls' are
    tilted = sc.with_overrides(['fluid.field={ type = "vortex", center = [0.05, 0.05, 0.05], axis = [0, 0, 2], angular_velocity = 8.0 }'])
    assert tilted.data["fluid"]["field"]["axis"] == [0.0, 0.0, 1.0]
    plain = partflow.Simulation(partflow.Scenario.default(["particles[0].count=10", "run.t_end=0.01"]))
    assert plain.physics == () and "charge" not in plain.output_fields()
    with pytest.raises(ValueError, match="no \\[fluid\\]"):
        plain.flow_at([[0.0, 0.0, 0.0]])
    # charges with nothing to act on them: a note, not an error
    text = ONE.format(flow="").replace("density = 2500\n", "density = 2500\ncharge = 1e-9\n")
    p = run_cli("run", write(tmp_path, text, "n.toml"), "--out", tmp_path / "n")
    assert p.returncode == 0 and "charges have no effect" in p.stderr + p.stdout, p.stderr
    # and fields with no charge to act on
    notes = partflow.Scenario.from_toml(write(tmp_path, ONE.format(flow="") + "[coulomb]\ncutoff = 0.01\n", "m.toml")).notes
    assert notes == ["[coulomb] has no effect: no particle, source or material has a charge"], notes


def test_paraview_reads_the_flow_field(tmp_path):
    import shutil

    if not shutil.which("pvpython") or not shutil.which("Xvfb"):
        pytest.skip("ParaView's pvpython with Xvfb is not installed (apt-get install paraview xvfb)")
    from partflow.plots import run_on_virtual_display

    text = ONE.format(flow='field = { type = "vortex", center = [0.05, 0.05, 0.0], angular_velocity = 4.0 }').replace(
        "formats = []", 'formats = ["vtk"]'
    )
    p = run_cli("run", write(tmp_path, text), "--out", tmp_path / "o", "-q")
    assert p.returncode == 0, p.stderr
    script = tmp_path / "read.py"
    script.write_text(
        "import sys\nfrom paraview.simple import XMLImageDataReader\n"
        "r = XMLImageDataReader(FileName=[sys.argv[1]])\nr.UpdatePipeline()\n"
        "print('RANGE', *r.PointData['velocity'].GetRange(0), *r.PointData['speed'].GetRange(0))\n"
    )
    r = run_on_virtual_display(["pvpython", str(script), str(tmp_path / "o" / "flow.vti")])
    line = next((x for x in r.stdout.splitlines() if x.startswith("RANGE")), None)
    assert r.returncode == 0 and line, r.stderr[-500:]
    ux_lo, ux_hi, s_lo, s_hi = map(float, line.split()[1:])
    # u_x = −Ω (y − 0.05) over y ∈ [0, 0.1]: ±0.2 m/s; the speed from Ω × the distance of the
    # nodes nearest the axis (24 nodes a side, 0.1/23 m apart) to Ω × the corner's
    assert abs(ux_lo + 0.2) < 1e-12 and abs(ux_hi - 0.2) < 1e-12
    assert abs(s_lo - 4.0 * 2**0.5 * (0.05 - 11 * 0.1 / 23)) < 1e-12 and abs(s_hi - 4.0 * 0.05 * 2**0.5) < 1e-12


def test_a_drag_too_stiff_for_the_steps_says_so(tmp_path):
    """A 10 nm sphere in air has a Stokes time of 1.2 ns, about dt_min: the run notes the steps
    it needs, and the step that cannot go lower names the drag as the cause."""
    text = (
        ONE.format(flow="")
        .replace("radius = 0.001", "radius = 1e-8")
        .replace("density = 1000", "density = 1.2")
        .replace("viscosity = 1e-3", "viscosity = 1.8e-5")
    )
    text = text.replace("density = 2500", "density = 1000").replace("[fluid]", "[forces]\ngravity = [0, 0, -9.81]\n[fluid]")
    p = run_cli("run", write(tmp_path, text), "--out", tmp_path / "o")
    assert p.returncode == 1, p.stderr
    lines = p.stderr.strip().splitlines()
    assert lines[0].startswith("note: the drag's Stokes time") and "1.23e-09 s" in lines[0], p.stderr
    assert lines[-1].startswith("error: run: step fell below dt_min") and "Stokes time" in lines[-1], p.stderr


def test_a_resume_refuses_a_flow_grid_changed_since_the_checkpoint(tmp_path):
    axes = [np.linspace(-0.025, 0.125, 7)] * 3
    x, y, z = np.meshgrid(*axes, indexing="ij")
    np.savez(tmp_path / "flow.npz", origin=[-0.025] * 3, spacing=[0.025] * 3, velocity=np.stack([0.1 + 0 * x, 0 * x, 0 * x], axis=-1))
    sc = write(tmp_path, ONE.format(flow='field = { type = "grid", file = "flow.npz" }'))
    assert run_in_process("run", sc, "--out", tmp_path / "o", "-q").returncode == 0
    np.savez(tmp_path / "flow.npz", origin=[-0.025] * 3, spacing=[0.025] * 3, velocity=np.stack([0 * x, 0.1 + 0 * x, 0 * x], axis=-1))
    r = run_cli("resume", tmp_path / "o", "--t-end", 0.1)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "fluid.field.file" in r.stderr and "flow.npz) changed since the checkpoint" in r.stderr, r.stderr


def test_a_grid_flow_that_jumps_across_a_periodic_face_is_noted(tmp_path):
    axes = [np.linspace(-0.025, 0.125, 7)] * 3
    x, y, z = np.meshgrid(*axes, indexing="ij")
    # u_y = 2 x: different at x = 0 and x = 0.1 (a jump of 0.2 m/s across a periodic x)
    np.savez(tmp_path / "flow.npz", origin=[-0.025] * 3, spacing=[0.025] * 3, velocity=np.stack([0 * x, 2.0 * x, 0 * x], axis=-1))
    text = ONE.format(flow='field = { type = "grid", file = "flow.npz" }')
    periodic = text.replace("upper = [0.1, 0.1, 0.1]", "upper = [0.1, 0.1, 0.1]\nperiodic = [true, true, false]")
    notes = partflow.Simulation(partflow.Scenario.from_toml(write(tmp_path, periodic))).notes()
    assert len(notes) == 1 and "periodic faces along x by up to 0.2 m/s" in notes[0], notes
    assert partflow.Simulation(partflow.Scenario.from_toml(write(tmp_path, text, "w.toml"))).notes() == []


def test_forces_out_of_all_proportion_are_named_when_the_step_gives_up(tmp_path):
    text = ONE.format(flow="").replace("density = 2500\n", "density = 2500\ncharge = 1e-3\n")
    for e, says in (("1e100", "an acceleration of 9.5"), ("1e300", "a force beyond the floats")):
        p = run_cli("run", write(tmp_path, text), "--out", tmp_path / "o", "-q", "--set", f"forces.electric_field=[{e}, 0, 0]")
        assert p.returncode == 1 and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert f"the smooth forces give particle 0 {says}" in p.stderr, p.stderr
