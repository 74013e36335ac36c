"""What the core takes from a checked :class:`~partflow.scenario.Scenario`: its particles
(groups placed through the core's placement, their masses and materials), its walls (meshes
read from their files), outlets and per-pair laws, in the binding's argument forms.
:mod:`partflow.scenario` itself only reads and checks files, and calls no ``_core``;
:mod:`partflow.simulation` and :mod:`partflow.runner` assemble the core's input here."""

from __future__ import annotations

import math
import weakref
from pathlib import Path
from typing import TYPE_CHECKING

from . import _core
from .scenario import (
    AXES,
    LAW_KEYS,
    NEARFIELD_KEYS,
    WALL_KEYS,
    Scenario,
    ScenarioError,
    charged,
    check_explicit,
    load_mesh,
    material_names,
    radius_range,
)

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "particles",
    "particle_fields",
    "place_source",
    "group_fields",
    "group_values",
    "physics",
    "environment",
    "flow_grid",
    "particle_materials",
    "material_index",
    "walls",
    "outlets",
    "laws",
    "masses",
    "per_particle",
    "radius_range",
]

#: Each scenario's walls as the core takes them (a mesh is read from its file once).
_WALLS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: The notes on triangles each scenario's meshes dropped, until :func:`mesh_notes` takes them.
_MESH_NOTES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def laws(sc: Scenario) -> dict:
    """The laws as the scenario gives them, for the core to complete (its mixing rule, the
    overrides of ``[[interactions]]`` and ``[domain.walls]``, each law checked): each material's
    own law, the run's near-field, the interactions' given keys, the walls' material and keys."""
    d = sc.data
    names = material_names(d)
    own = [m if "materials" in d else d["contact"] for m in d.get("materials", [None])]
    w = d["domain"]["walls"]
    return {
        "names": names,
        "own": [{k: m.get(k, math.inf if k == "restitution_velocity" else 0.0) for k in LAW_KEYS} for m in own],
        "nearfield": d.get("nearfield"),
        "interactions": [
            {
                "pair": [names.index(p) for p in x["pair"]],
                "law": {k: x[k] for k in LAW_KEYS if k in x},
                "nearfield_given": "nearfield" in x,
                "nearfield": x.get("nearfield") or None,
            }
            for x in d.get("interactions", [])
        ],
        "wall_material": names.index(w["material"]) if "material" in w else None,
        "wall": {k: w[k] for k in WALL_KEYS if k in w},
    }


def resolved_laws(sc: Scenario) -> dict:
    """The laws the core resolves ``sc``'s to (``_core.resolve_laws``): ``pair`` (nm × nm),
    ``wall`` (nm), ``nearfield`` (nm × nm, None: none); a completed law out of its range is a
    :class:`ScenarioError` naming the table it came from."""
    try:
        return _core.resolve_laws(laws(sc))
    except ValueError as e:
        raise ScenarioError(str(e)) from None


def scenario_toml(sc: Scenario) -> str:
    """:meth:`Scenario.to_toml`, and with ``[[materials]]`` every pair's resolved law as
    comments after it (what the run directory's scenario.toml holds)."""
    text = sc.to_toml()
    if "materials" not in sc.data:
        return text
    t = resolved_laws(sc)
    names, nm = material_names(sc.data), len(sc.data["materials"])
    fmt = lambda law: ", ".join(f"{k} {law[k]:.6g}" for k in LAW_KEYS)  # noqa: E731
    nf = lambda x: "none" if x is None else ", ".join(f"{k} {x[k]:.6g}" for k in NEARFIELD_KEYS)  # noqa: E731
    lines = [
        "",
        "# Resolved laws of every pair (derived from [contact], [[materials]], [[interactions]],",
        "# [nearfield] and [domain.walls]; edit those, not these comments):",
    ]
    for a in range(nm):
        for b in range(a, nm):
            lines.append(f"# {names[a]}–{names[b]}: {fmt(t['pair'][a][b])}; nearfield {nf(t['nearfield'][a][b])}")
    for a in range(nm):
        lines.append(f"# walls–{names[a]}: {fmt(t['wall'][a])}")
    return text + "\n".join(lines) + "\n"


def material_index(sc: Scenario, g: dict) -> int:
    """Index of the material of group or source ``g``."""
    names = material_names(sc.data)
    return names.index(g.get("material", names[0]))


def particle_materials(sc: Scenario) -> np.ndarray:
    """Material index of each particle of the ``[[particles]]`` groups ``[n]`` (uint16), in
    the order of :func:`particles`."""
    import numpy as np

    parts = [
        np.full(len(g["positions"]) if "positions" in g else g["count"], material_index(sc, g), dtype=np.uint16)
        for g in sc.data["particles"]
    ]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.uint16)


def outlets(sc: Scenario) -> list[dict]:
    """The ``[[outlets]]`` as the core takes them."""
    return [o["region"] for o in sc.data.get("outlets", [])]


def walls(sc: Scenario) -> list[dict]:
    """The ``[[walls]]`` as the core takes them (every key present; meshes read from their
    files, once per scenario)."""
    cached = _WALLS.get(sc)
    if cached is not None:
        return cached
    names = material_names(sc.data)
    out = []
    notes = _MESH_NOTES[sc] = []
    for k, w in enumerate(sc.data.get("walls", [])):
        t = w["type"]
        a = {x: None for x in ("point", "normal", "hole", "axis", "radii", "extent", "vertices", "triangles", "material")}
        a.update(type=t, inside=w.get("inside", True), velocity=w["velocity"])
        for x in ("point", "normal", "hole", "axis", "extent"):
            if x in w:
                a[x] = w[x]
        if t == "cylinder":
            a["radii"] = [w["radius"], w["radius"]]
        elif t == "cone":
            a["radii"] = w["radii"]
        if t in ("cylinder", "cone"):
            n = math.hypot(*w["axis"])
            a["angular_velocity"] = [w["angular_velocity"] * x / n for x in w["axis"]]
        else:
            a["angular_velocity"] = w["angular_velocity"]
        a["center"] = w.get("center", w.get("point", [0.0, 0.0, 0.0]))
        if t == "mesh":
            v, tri = load_mesh(w["file"], w["scale"], w["translate"], f"walls[{k}]", notes)
            a["vertices"], a["triangles"] = v.tolist(), tri.tolist()
        if "material" in w:
            a["material"] = names.index(w["material"])
        out.append(a)
    _WALLS[sc] = out
    return out


def mesh_notes(sc: Scenario) -> list[str]:
    """The notes on the triangles :func:`walls` dropped from ``sc``'s meshes, once: printed when
    the scenario has been accepted, so a refused one stays one line."""
    return _MESH_NOTES.pop(sc, [])


#: The per-particle fields a group or source may give, each under its own name: those of a
#: physics (spins, inertia factors, charges), as the core declares them.
GROUP_FIELDS: tuple[dict, ...] = tuple(f for f in _core.fields() if f["physics"])


def physics(sc: Scenario) -> set[str]:
    """The physics whose fields the groups of a run of ``sc`` give (the core's names:
    ``rotation``, ``charge``, ``fluid``). The core may hold more (charges with a ``[coulomb]``
    or a field and no charge given: every charge then starts at its fill, 0)."""
    d = sc.data
    return {p for p, on in (("rotation", d["integrator"]["rotation"]), ("charge", charged(d)), ("fluid", "fluid" in d)) if on}


def group_values(g: dict, on: set[str]) -> dict:
    """The :data:`GROUP_FIELDS` held with the physics ``on``, as group or source ``g`` gives
    them: ``{name: value}`` from its key of the field's name (one value for all its particles,
    or, for explicit particles, a list of one per particle: a vector field's under the plural
    name, as ``velocities`` for ``velocity``), else the field's declared fill (a float, or a
    list of 3 for a vector)."""
    out = {}
    for f in GROUP_FIELDS:
        if all(p in on for p in f["physics"]):
            name, w = f["name"], f["width"]
            plural = name[:-1] + "ies" if name.endswith("y") else name + "s"
            out[name] = g.get(plural, g.get(name, [f["fill"]] * w if w > 1 else f["fill"]))
    return out


def group_fields(g: dict, n: int, on: set[str]) -> dict:
    """:func:`group_values` as arrays for the ``n`` particles of ``g``: ``{name: [n] or [n, 3]}``."""
    import numpy as np

    out, values = {}, group_values(g, on)
    for f in GROUP_FIELDS:
        if f["name"] in values:
            a = np.asarray(values[f["name"]], dtype=float)
            if a.ndim == (1 if f["width"] > 1 else 0):
                a = np.broadcast_to(a, (n, f["width"]) if f["width"] > 1 else (n,))
            out[f["name"]] = np.ascontiguousarray(a, dtype=float)
    return out


def particle_fields(sc: Scenario) -> dict:
    """:func:`group_fields` of every ``[[particles]]`` group, joined in the order of
    :func:`particles`."""
    import numpy as np

    on, per = physics(sc), []
    for g in sc.data["particles"]:
        per.append(group_fields(g, len(g["positions"]) if "positions" in g else g["count"], on))
    return {f: np.ascontiguousarray(np.concatenate([p[f] for p in per])) for f in (per[0] if per else {})}


#: Each scenario's flow grid as the core takes it (read from its file once).
_GRIDS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def flow_grid(path: str) -> dict:
    """A velocity grid from a ``.npz`` (arrays ``origin`` [3], ``spacing`` [3] [m],
    ``velocity`` [nx, ny, nz, 3] [m/s]) or a ``.vti`` file (VTK image data: origin, spacing
    and the point array ``velocity``, or the first 3-component one; read with the ``vtk``
    package): ``{"origin", "spacing", "shape", "velocity"}`` with velocity ``[nx·ny·nz, 3]``
    in C order (z fastest). An unreadable or malformed file is a :class:`ScenarioError`."""
    import numpy as np

    key = "fluid.field.file"
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"{key}: {path}: no such file")
    try:
        if path.endswith(".npz"):
            with np.load(p) as z:
                missing = [k for k in ("origin", "spacing", "velocity") if k not in z]
                if missing:
                    raise ScenarioError(f"{key}: {path}: no array {missing[0]!r} (needs origin, spacing, velocity)")
                if any(np.iscomplexobj(z[k]) for k in ("origin", "spacing", "velocity")):
                    raise ScenarioError(f"{key}: {path}: the arrays must be real numbers")
                origin, spacing, v = (np.asarray(z[k], dtype=float) for k in ("origin", "spacing", "velocity"))
        else:
            try:
                from vtkmodules.util.numpy_support import vtk_to_numpy
                from vtkmodules.vtkCommonCore import vtkObject
                from vtkmodules.vtkIOXML import vtkXMLImageDataReader

                vtkObject.GlobalWarningDisplayOff()  # (a bad file is our one line, not VTK's dump)
            except ImportError:
                raise ScenarioError(f"{key}: reading {p.name} needs the vtk package (pip install vtk), or give the grid as .npz") from None
            r = vtkXMLImageDataReader()
            r.SetFileName(str(p))
            r.Update()
            img = r.GetOutput()
            dims = img.GetDimensions() if img is not None else (0, 0, 0)
            pd = img.GetPointData() if img is not None else None
            arr = pd.GetArray("velocity") if pd is not None else None
            if arr is None and pd is not None:
                arr = next((pd.GetArray(i) for i in range(pd.GetNumberOfArrays()) if pd.GetArray(i).GetNumberOfComponents() == 3), None)
            if arr is None or min(dims) < 1:
                raise ScenarioError(f"{key}: {path}: not VTK image data with a 3-component point array")
            # VTK orders points x fastest; the first point is at origin + extent start × spacing
            v = vtk_to_numpy(arr).astype(float).reshape(dims[2], dims[1], dims[0], 3).transpose(2, 1, 0, 3)
            spacing = np.asarray(img.GetSpacing(), dtype=float)
            origin = np.asarray(img.GetOrigin(), dtype=float) + spacing * np.asarray(img.GetExtent()[::2], dtype=float)
            if hasattr(img, "GetDirectionMatrix"):
                d = img.GetDirectionMatrix()
                if any(d.GetElement(i, j) != float(i == j) for i in range(3) for j in range(3)):
                    raise ScenarioError(f"{key}: {path}: a rotated image (Direction not the identity) is not supported")
    except ScenarioError:
        raise
    except Exception as e:  # a damaged file raises many kinds
        raise ScenarioError(f"{key}: {path}: not a readable grid ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None
    if origin.shape != (3,) or spacing.shape != (3,) or v.ndim != 4 or v.shape[3] != 3:
        raise ScenarioError(f"{key}: {path}: expected origin [3], spacing [3] and velocity [nx, ny, nz, 3]")
    return {
        "origin": origin.tolist(),
        "spacing": spacing.tolist(),
        "shape": list(v.shape[:3]),
        "velocity": np.ascontiguousarray(v.reshape(-1, 3)),
    }


def environment(sc: Scenario) -> dict:
    """The fluid, the external fields and the Coulomb force as the core takes them."""
    d = sc.data
    fl = None
    if "fluid" in d:
        f = d["fluid"]
        field = f.get("field")
        if field is None:
            flow = {"type": "uniform", "uniform": f.get("velocity", [0.0, 0.0, 0.0])}
        elif field["type"] == "shear":
            flow = {"type": "shear", "rate": field["rate"], "flow_axis": AXES[field["axis"]], "gradient": AXES[field["gradient_axis"]]}
            flow["offset"] = field["offset"]
        elif field["type"] == "vortex":
            flow = {"type": "vortex", "center": field["center"], "axis": field["axis"], "rate": field["angular_velocity"]}
        else:
            if sc not in _GRIDS:
                _GRIDS[sc] = flow_grid(field["file"])
            flow = {"type": "grid", **_GRIDS[sc]}
        fl = {"density": f["density"], "viscosity": f["viscosity"], "flow": flow, "drag": f["drag"], "buoyancy": f["buoyancy"]}
    return {
        "fluid": fl,
        "electric_field": d["forces"]["electric_field"],
        "magnetic_field": d["forces"]["magnetic_field"],
        "coulomb": d.get("coulomb"),
        "charged": charged(d),
    }


def particles(sc: Scenario):
    """Positions ``[n, 3]``, velocities ``[n, 3]``, radii ``[n]``, masses ``[n]`` of all
    groups in file order (their spins: :func:`spins`); generated groups are placed after (and around) every explicit
    particle. Raises :class:`ScenarioError` on overlaps or impossible packings. The
    material of each particle is :func:`particle_materials`."""
    import numpy as np

    d = sc.data
    dom = d["domain"]
    groups = d["particles"]
    explicit = {}
    for gi, g in enumerate(groups):
        if "positions" in g:
            pos = np.asarray(g["positions"], dtype=float)
            n = len(pos)
            vel = np.asarray(g.get("velocities", [[0.0, 0.0, 0.0]] * n), dtype=float)
            rad = per_particle(g["radius"], n)
            mass = masses(g, rad)
            explicit[gi] = (pos, vel, rad, mass)
    check_explicit(explicit, groups, dom)
    ex_pos = np.concatenate([e[0] for e in explicit.values()]) if explicit else np.zeros((0, 3))
    ex_rad = np.concatenate([e[2] for e in explicit.values()]) if explicit else np.zeros(0)
    parts = []
    placed_pos, placed_rad = [ex_pos], [ex_rad]
    for gi, g in enumerate(groups):
        if gi in explicit:
            parts.append(explicit[gi])
            continue
        try:
            pos, r, vel = _place(sc, f"particles[{gi}]", g, gi, g["count"], np.concatenate(placed_pos), np.concatenate(placed_rad))
        except ValueError as e:
            raise ScenarioError(str(e)) from None
        placed_pos.append(pos)
        placed_rad.append(r)
        parts.append((pos, vel, r, masses(g, r)))
    if not parts:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    if len(parts) == 1:  # no copy of a million-particle group
        pos, vel, rad, mass = parts[0]
        return np.ascontiguousarray(pos), np.ascontiguousarray(vel), np.asarray(rad, dtype=float), np.asarray(mass, dtype=float)
    pos = np.ascontiguousarray(np.concatenate([p[0] for p in parts]))
    vel = np.ascontiguousarray(np.concatenate([p[1] for p in parts]))
    rad = np.concatenate([p[2] for p in parts])
    mass = np.concatenate([p[3] for p in parts])
    return pos, vel, rad, mass


def place_source(sc: Scenario, k: int, batch: int, count: int, position, radius):
    """Positions ``[count, 3]`` [m], radii ``[count]`` [m] and velocities ``[count, 3]`` [m/s]
    of ``count`` spheres of source ``k`` placed in its region among the spheres at
    ``position`` of ``radius`` (the core's placement, its random stream numbered ``batch``);
    ValueError where they do not fit."""
    return _place(sc, f"sources[{k}]", sc.data["sources"][k], batch, count, position, radius)


def _place(sc: Scenario, key: str, g: dict, stream: int, count: int, position, radius):
    """``count`` spheres of group or source ``g`` (errors under ``key``) placed by the core in
    its region among the spheres at ``position`` ``[k, 3]`` [m] of ``radius`` ``[k]`` [m], from
    random stream ``stream``: their positions, radii and velocities; ValueError where they do
    not fit."""
    import numpy as np

    d = sc.data
    dom = d["domain"]
    rmin, rmax = radius_range(g["radius"])
    return _core.place_group(
        key,
        d["run"]["seed"],
        stream,
        count,
        g["region"]["lower"],
        g["region"]["upper"],
        rmin,
        rmax,
        g["velocity"],
        g["velocity_spread"],
        dom["lower"],
        dom["upper"],
        dom["periodic"],
        np.ascontiguousarray(position),
        radius,
        g.get("arrangement") == "lattice",
        walls=walls(sc),
    )


def per_particle(value, n):
    """``value`` (one number or one per particle) as ``n`` floats."""
    import numpy as np

    if isinstance(value, list):
        return np.asarray(value, dtype=float)
    return np.full(n, float(value))


def masses(g, rad):
    """Masses of the spheres of radii ``rad`` of group (or source) ``g``: its ``mass``, or
    its ``density`` times the volume (the core's formula, as for generated groups)."""
    import numpy as np

    if "mass" in g:
        return per_particle(g["mass"], len(rad))
    return _core.sphere_masses(float(g["density"]), np.ascontiguousarray(rad, dtype=float))
