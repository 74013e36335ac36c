"""Scenario files: the whole, validated description of a run.

A scenario is a TOML file (or a dict of the same shape). :meth:`Scenario.from_toml` reads and
validates it (a law the core completes, a pair's from the mix of its materials or the walls',
is checked whole when a :class:`~partflow.simulation.Simulation` is made); every default is filled in, so :meth:`Scenario.to_toml` writes the complete
resolved scenario, and running that again gives the same result. Errors are
:class:`ScenarioError` with a key path, e.g. ``contact.restitution: 1.5 is not in [0, 1]``.
"""

from __future__ import annotations

import copy
import json
import math
import os
import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from . import schema
from .schema import OPTIONAL, REQUIRED

__all__ = ["Scenario", "ScenarioError", "DEFAULT_SCENARIO"]


class ScenarioError(ValueError):
    """Bad scenario input; ``str(err)`` is ``"<key path>: <what is wrong>"``."""


# section -> key -> default, from the schema (the one place that gives defaults, units,
# ranges and the docs of every key)
SCHEMA: dict[str, dict[str, Any]] = {name: schema.defaults(name) for name in schema.SECTIONS if "." not in name}
FORMATS = ("h5md", "vtk", "plots")
WALL_KEYS = ("restitution", "friction_static", "friction_dynamic", "rolling_friction", "twisting_friction")
#: The keys of a contact law (``[contact]``, ``[[materials]]``, ``[[interactions]]``).
LAW_KEYS = tuple(k.name for k in schema.LAW)
NEARFIELD_KEYS = tuple(k.name for k in schema.NEARFIELD)
MATERIAL_KEYS = schema.names("materials")
INTERACTION_KEYS = schema.names("interactions")
EXPLICIT_KEYS = set(schema.names("particles (explicit)"))
GENERATED_KEYS = set(schema.names("particles (generated)"))
SOURCE_KEYS = set(schema.names("sources"))
WALL_TYPE_KEYS = {
    "plane": {"point", "normal", "hole"},
    "cylinder": {"point", "axis", "radius", "extent", "inside"},
    "cone": {"point", "axis", "radii", "extent", "inside"},
    "mesh": {"file", "scale", "translate"},
}
#: Keys every wall type takes.
WALL_COMMON_KEYS = {"type", "velocity", "angular_velocity", "center", "material"}
#: Sections that are absent unless given (absent: no such force).
OPTIONAL_SECTIONS = ("nearfield", "fluid", "coulomb")
#: The axes by name, for the shear flow's keys.
AXES = {"x": 0, "y": 1, "z": 2}
#: The keys of each type of ``[fluid] field``.
FLOW_KEYS = {
    "shear": {"type", "rate", "axis", "gradient_axis", "offset"},
    "vortex": {"type", "center", "axis", "angular_velocity"},
    "grid": {"type", "file"},
}
#: The material of a scenario without ``[[materials]]`` (its laws are ``[contact]``'s).
DEFAULT_MATERIAL = "default"

#: The built-in scenario of ``partflow run`` without a file: 2,500 cohesive, frictional
#: spheres (radius 4–6 mm, glass-like density) poured into a 0.25 m box under gravity.
DEFAULT_SCENARIO: dict[str, Any] = {
    "run": {"t_end": 0.4, "record_every": 0.01, "seed": 0},
    "integrator": {"scheme": "trapezoidal", "adaptive": True, "dt": 1e-4, "dt_max": 1e-3, "tol": 1e-4},
    "domain": {"lower": [0.0, 0.0, 0.0], "upper": [0.25, 0.25, 0.4], "periodic": [False, False, False]},
    "forces": {"gravity": [0.0, 0.0, -9.81]},
    "contact": {"restitution": 0.6, "friction_static": 0.4, "friction_dynamic": 0.3},
    "nearfield": {"alpha1": 1e-3, "beta1": 1.0, "alpha2": 1.1e-5, "beta2": 2.0, "cutoff": 0.02},
    "particles": [
        {
            "count": 2500,
            "region": {"lower": [0.0, 0.0, 0.15], "upper": [0.25, 0.25, 0.4]},
            "radius": [0.004, 0.006],
            "density": 2500.0,
            "velocity": [0.0, 0.0, -0.5],
            "velocity_spread": 0.05,
        }
    ],
}


def _suggest(key: str, known) -> str:
    import difflib  # (only for an error: ~2 ms of every start otherwise)

    close = difflib.get_close_matches(key, list(known), n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def _show(value) -> str:
    """A number for an error message: short, whatever its size."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**30:
        return f"{float(value):.6g}" if abs(value) < 10**308 else "a number beyond 1e308"
    return repr(value) if not isinstance(value, float) or abs(value) < 1e16 else f"{value:.6g}"


def _number(value, key, *, positive=False, nonneg=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{key}: expected a number, got {_show(value) if isinstance(value, (int, float)) else repr(value)[:80]}")
    try:
        v = float(value)
    except OverflowError:
        raise ScenarioError(f"{key}: must be finite, got {_show(value)}") from None
    if not math.isfinite(v):
        raise ScenarioError(f"{key}: must be finite, got {_show(value)}")
    if integer and not (isinstance(value, int) or v.is_integer()):
        raise ScenarioError(f"{key}: expected an integer, got {_show(value)}")
    if positive and not v > 0:
        raise ScenarioError(f"{key}: must be > 0, got {_show(value)}")
    if nonneg and not v >= 0:
        raise ScenarioError(f"{key}: must be ≥ 0, got {_show(value)}")
    if integer:  # a Python int keeps every digit (a float would round seeds above 2^53)
        return value if isinstance(value, int) else int(v)
    return v


def machine_memory() -> int:
    """Bytes of physical memory, the honest bound on what a run can hold."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 34


#: Bytes a particle costs a run at its peak (measured: ~190-230 B at 10^6, benchmarks/),
#: with room for the outputs' buffers.
BYTES_PER_PARTICLE = 256
#: The most steps a run may need at its largest step (t_end / dt_max, or / dt when fixed).
MAX_STEPS = 10**12
#: Bytes a record, frame, checkpoint or pour time costs the run loop (measured: a run of one
#: particle with 10^5 records peaks 320 MB above one with 100, 3.2 kB each; the record rows).
BYTES_PER_TIME = 3300


def _check_count(n, key, what="particles"):
    """Refuses, before any work, a count the machine cannot hold."""
    most = machine_memory() // (BYTES_PER_PARTICLE if what == "particles" else BYTES_PER_TIME)
    if not n <= most:
        raise ScenarioError(f"{key}: {_show(n)} {what} need more memory than this machine has (at most ~{most:.3g})")


def _vec3(value, key):
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ScenarioError(f"{key}: expected a list of 3 numbers, got {value!r}")
    return [_number(x, f"{key}[{i}]") for i, x in enumerate(value)]


def _bool3(value, key):
    if not isinstance(value, (list, tuple)) or len(value) != 3 or not all(isinstance(x, bool) for x in value):
        raise ScenarioError(f"{key}: expected a list of 3 booleans, got {value!r}")
    return list(value)


def _bool(value, key):
    if not isinstance(value, bool):
        raise ScenarioError(f"{key}: expected true or false, got {value!r}")
    return value


def _check(section: str, name: str, value, where: str | None = None):
    """``value`` checked against the schema's kind and range for ``section.name`` (numbers and
    booleans; ``where`` is the key path in messages); returns it normalised (floats, ints)."""
    k = schema.key(section, name)
    where = where or f"{section}.{name}"
    if k.kind == "bool":
        return _bool(value, where)
    if k.kind not in ("number", "integer"):
        raise ValueError(f"schema: {section}.{name} is not a number")
    r = k.range
    v = _number(value, where, positive=r == "> 0", nonneg=r == "≥ 0", integer=k.kind == "integer")
    if r.startswith(("[", "(")) and "," in r:
        lo_s, hi_s = (x.strip() for x in r[1:-1].split(","))
        try:  # (whole bounds as ints: 2^64 must not pass as the float 1.8446744073709552e19)
            lo, hi = (int(x) if k.kind == "integer" else float(x) for x in (lo_s, hi_s))
        except ValueError:
            # bounded above by another key (checked where both are known); below by 0 here
            if lo_s == "0":
                _number(value, where, nonneg=True)
            return v
        ok = (v >= lo if r[0] == "[" else v > lo) and (v <= hi if r[-1] == "]" else v < hi)
        if not ok:
            raise ScenarioError(f"{where}: {_show(v)} is not in {r}")
    return v


def _points(value, key):
    if not isinstance(value, list) or not value:
        raise ScenarioError(f"{key}: expected a non-empty list of [x, y, z]")
    return [_vec3(p, f"{key}[{i}]") for i, p in enumerate(value)]


class Scenario:
    """A validated scenario; ``data`` is the resolved dict (every default filled in).

    Build with :meth:`from_toml`, :meth:`from_dict` or :meth:`default`; override keys with
    :meth:`with_overrides` (``["contact.restitution=0.5"]``).
    """

    def __init__(self, data: dict[str, Any]):
        #: The scenario as given (after ``--set`` overrides), before any default was filled
        #: in: overrides and design strings apply to it, so derived values follow them.
        self.given = copy.deepcopy(data)
        self.data = _resolve(data)

    @property
    def notes(self) -> list[str]:
        """What the scenario gives that this run will not use, one line each (the CLI prints
        them before the run): spins and inertia factors while ``[integrator] rotation`` is off,
        charges that no field or ``[coulomb]`` acts on."""
        out = []
        d = self.data
        fields = [k for k in ("electric_field", "magnetic_field") if d["forces"][k] != [0.0, 0.0, 0.0]]
        if charged(d) and "coulomb" not in d and not fields:
            out.append("the particles' charges have no effect: no [coulomb] and no electric or magnetic field")
        elif not charged(d):
            for k in fields + (["coulomb"] if "coulomb" in d else []):
                out.append(
                    f"{'[coulomb]' if k == 'coulomb' else 'forces.' + k} has no effect: no particle, source or material has a charge"
                )
        if self.data["integrator"]["rotation"]:
            return out
        for kind in ("particles", "sources"):
            for k, g in enumerate(self.given.get(kind) or []):
                if not isinstance(g, dict):
                    continue
                for key in ("angular_velocity", "angular_velocities", "inertia_factor"):
                    # (a zero spin is the default a resolved scenario.toml writes out)
                    if key in g and g[key] != [0.0, 0.0, 0.0]:
                        out.append(f"{kind}[{k}].{key} has no effect: [integrator] rotation is off (the spheres do not rotate)")
        return out

    def __repr__(self) -> str:
        d = self.data
        n = sum(len(g["positions"]) if "positions" in g else g["count"] for g in d["particles"])
        sources = sum(s["count"] for s in d.get("sources", []))
        lo, hi = d["domain"]["lower"], d["domain"]["upper"]
        box = " × ".join(f"{b - a:g}" for a, b in zip(lo, hi))
        parts = [f"{n} particles" + (f" + {sources} poured" if sources else "")]
        parts.append(f"box {box} m")
        parts.append(f"t_end {d['run']['t_end']:g} s")
        parts.append(
            d["integrator"]["scheme"] + (" adaptive" if d["integrator"]["adaptive"] and d["integrator"]["scheme"] == "trapezoidal" else "")
        )
        if "materials" in d:
            parts.append("materials " + ", ".join(m["name"] for m in d["materials"]))
        for key in ("walls", "outlets"):
            if d.get(key):
                parts.append(f"{len(d[key])} {key}")
        return f"<Scenario: {'; '.join(parts)}>"

    # construction -------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scenario":
        """Validate a dict shaped like the TOML file."""
        return cls(copy.deepcopy(data))

    @classmethod
    def from_toml(cls, path: str | Path, overrides: list[str] | None = None) -> "Scenario":
        """Read, override (``section.key=value`` strings) and validate a TOML file."""
        raw = apply_overrides(read_toml(path), overrides or [])
        # mesh files are relative to the scenario file: kept absolute (the run directory's
        # scenario.toml then still finds them)
        for w in raw.get("walls", []) if isinstance(raw.get("walls"), list) else []:
            if isinstance(w, dict) and isinstance(w.get("file"), str) and w["file"] and not Path(w["file"]).is_absolute():
                w["file"] = str((Path(path).resolve().parent / w["file"]).resolve())
        fl = raw.get("fluid", {}).get("field") if isinstance(raw.get("fluid"), dict) else None
        if isinstance(fl, dict) and isinstance(fl.get("file"), str) and fl["file"] and not Path(fl["file"]).is_absolute():
            fl["file"] = str((Path(path).resolve().parent / fl["file"]).resolve())
        return cls(raw)

    @classmethod
    def default(cls, overrides: list[str] | None = None) -> "Scenario":
        """The built-in scenario of ``partflow run`` (:data:`DEFAULT_SCENARIO`)."""
        return cls(apply_overrides(copy.deepcopy(DEFAULT_SCENARIO), overrides or []))

    def with_overrides(self, overrides: list[str]) -> "Scenario":
        """A copy with ``section.key=value`` overrides applied (values parsed as TOML) to the
        scenario as given, as ``partflow run --set`` applies them: a value derived from an
        overridden key (the walls' law from ``[contact]``, ``record_every`` from ``t_end``)
        follows it."""
        return Scenario(apply_overrides(copy.deepcopy(self.given), overrides))

    # output -------------------------------------------------------------------------
    def to_toml(self) -> str:
        """The resolved scenario as TOML text: every key given and every constant default as a
        key; every value derived from other keys (``record_every`` from ``t_end``, the walls'
        law from ``[contact]``, a group's density from its material, ...) as a comment
        after them, so that an edit of the keys it comes from carries over. Reading it back
        resolves to the same scenario (the same run, bit for bit). (The run directory's copy
        adds every pair's resolved law as comments: :func:`partflow.assemble.scenario_toml`.)"""
        pinned, derived = _split(self.given, self.data)
        text = tomli_w.dumps(pinned)
        if derived:
            text += "\n# Derived values, not pinned: each follows the keys it comes from when this file is edited.\n"
            text += "".join(f"# {k} = {_toml_value(v)}  ({why})\n" for k, v, why in derived)
        return text

    def __getitem__(self, section: str):
        return self.data[section]


#: Where a value that was not given comes from (key pattern → the keys it follows).
_DERIVED_FROM = {
    "run.record_every": "run.t_end / 100",
    "output.every": "run.record_every",
    "output.checkpoint_every": "run.t_end / 10",
    "contact.restitution_min": "0 with restitution_velocity",
    "domain.walls": "[contact], or each material's law",
    "materials": "[contact]",
    "sources.stop": "run.t_end",
    "sources.interval": "run.record_every",
    "sources.count": "rate × (stop − start)",
    "density": "the group's material",
    "region": "the domain",
}


def _why(path: str, section: str, key: str) -> str:
    for pattern in (f"{section}.{key}", section, key):
        if pattern in _DERIVED_FROM:
            return "from " + _DERIVED_FROM[pattern]
    return "default"


def _toml_value(v) -> str:
    """``v`` as an inline TOML value on one line (for the comments of :meth:`Scenario.to_toml`)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def _split(given: dict, data: dict):
    """(pinned, derived) of resolved ``data`` against what was ``given``: pinned holds every
    given key and every constant default of the tables; derived lists (key path, value, whence)
    of the rest, which a reader resolves anew from the pinned keys."""
    pinned: dict[str, Any] = {}
    derived: list[tuple[str, Any, str]] = []
    for section, value in data.items():
        g = given.get(section) if isinstance(given, dict) else None
        if isinstance(value, list):
            entries = []
            for i, entry in enumerate(value):
                ge = g[i] if isinstance(g, list) and i < len(g) and isinstance(g[i], dict) else {}
                entries.append({k: v for k, v in entry.items() if k in ge})
                derived += [(f"{section}[{i}].{k}", v, _why("", section, k)) for k, v in entry.items() if k not in ge]
            pinned[section] = entries
            continue
        g = g if isinstance(g, dict) else {}
        defaults = SCHEMA.get(section, {})
        sec = {}
        for k, v in value.items():
            if isinstance(v, dict):  # [domain.walls]: only what was given is pinned
                gk = g.get(k) if isinstance(g.get(k), dict) else {}
                if gk:
                    sec[k] = {x: y for x, y in v.items() if x in gk}
                derived += [(f"{section}.{k}.{x}", y, _why("", f"{section}.{k}", x)) for x, y in v.items() if x not in gk]
            elif k in g or defaults.get(k, OPTIONAL) not in (REQUIRED, OPTIONAL):
                sec[k] = v
            else:
                derived.append((f"{section}.{k}", v, _why("", section, k)))
        pinned[section] = sec
    return pinned, derived


def radius_range(rad) -> tuple[float, float]:
    """(smallest, largest) radius of a group or source: ``radius`` is one value or a range."""
    return (rad, rad) if isinstance(rad, float) else (rad[0], rad[1])


def check_explicit(explicit, groups, dom):
    import numpy as np

    lower, upper = np.asarray(dom["lower"], float), np.asarray(dom["upper"], float)
    per = np.asarray(dom["periodic"])
    all_pos, all_rad, all_id = [], [], []
    # global ids follow file order, generated groups included
    offset = 0
    ids = {}
    for gi, g in enumerate(groups):
        ids[gi] = offset
        offset += len(explicit[gi][0]) if gi in explicit else g["count"]
    for gi, (pos, _, rad, _) in explicit.items():
        for k, (p, r) in enumerate(zip(pos, rad)):
            inside_p = (p >= lower) & (p < upper)
            inside_w = (p - r >= lower) & (p + r <= upper)
            if not np.all(np.where(per, inside_p, inside_w)):
                raise ScenarioError(f"particles[{gi}].positions[{k}]: outside the domain")
        all_pos.append(pos)
        all_rad.append(rad)
        all_id.append(np.arange(len(pos)) + ids[gi])
    if not all_pos:
        return
    pos = np.concatenate(all_pos)
    rad = np.concatenate(all_rad)
    gid = np.concatenate(all_id)
    length = upper - lower
    # which group and index each explicit particle came from, for the error key
    where = [(gi, k) for gi, (p, *_r) in explicit.items() for k in range(len(p))]
    block = 2048
    for s in range(0, len(pos), block):
        d = pos[None, :, :] - pos[s : s + block, None, :]
        d = np.where(per, d - length * np.round(d / length), d)
        dist = np.sqrt((d**2).sum(-1))
        touch = dist < (rad[s : s + block, None] + rad[None, :]) * (1 - 1e-9)
        rows = np.arange(s, min(s + block, len(pos)))
        touch &= rows[:, None] > np.arange(len(pos))[None, :]  # the later one is reported
        if touch.any():
            a, b = np.argwhere(touch)[0]
            gi, k = where[rows[a]]
            raise ScenarioError(f"particles[{gi}].positions[{k}]: overlaps particle {gid[b]}")


#: The largest scenario or problem file read [bytes] (a scenario is a few kB; explicit
#: positions of 10^5 spheres ~5 MB).
MAX_FILE_BYTES = 64 << 20


def read_toml(path) -> dict:
    """The TOML file at ``path`` as a dict (a regular UTF-8 file of at most
    :data:`MAX_FILE_BYTES`); :class:`ScenarioError` in one line otherwise."""
    p = Path(path)
    try:
        if not p.exists():
            raise FileNotFoundError
        if not p.is_file():
            raise ScenarioError(f"scenario: {p} is not a regular file")
        if p.stat().st_size > MAX_FILE_BYTES:
            raise ScenarioError(f"scenario: {p} is larger than {MAX_FILE_BYTES >> 20} MB")
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"scenario: file not found: {p}") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f"scenario: {p} is not UTF-8 text (byte {e.start})") from None
    except OSError as e:
        raise ScenarioError(f"scenario: cannot read {p}: {e.strerror}") from None
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise ScenarioError("scenario: not valid TOML (nested too deep)") from None
    except ValueError as e:
        if isinstance(e, tomllib.TOMLDecodeError) or "digits" not in str(e):
            _toml_error(e)
        raise ScenarioError("scenario: an integer longer than 4,300 digits (no key takes one)") from None


def _toml_error(e: Exception):
    """A TOML decoding error as one line, with its line number."""
    line = getattr(e, "lineno", None)
    if line is None:
        import re

        m = re.search(r"line (\d+)", str(e))
        line = m.group(1) if m else "?"
    raise ScenarioError(f"scenario: not valid TOML (line {line})") from None


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except RecursionError:
        raise ScenarioError(f"--set {text[:40]}...: nested too deep") from None
    except tomllib.TOMLDecodeError:
        return text
    except ValueError:
        raise ScenarioError(f"--set {text[:20]}...: an integer longer than 4,300 digits (no key takes one)") from None


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """``data`` with each ``--set`` override (``section.key=value``, ``key[k]`` into arrays, the
    value as TOML or else a string) written in, in place; returns it."""
    import re

    for o in overrides:
        if "=" not in o:
            raise ScenarioError(f"--set {o}: expected section.key=value")
        path, value = o.split("=", 1)
        parts = []
        for token in path.strip().split("."):
            m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)", token)
            if not m:
                raise ScenarioError(f"--set {path}: not a key path")
            parts.append(m.group(1))
            parts += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
        node = data
        for k, nxt in zip(parts[:-1], parts[1:]):
            if isinstance(k, int):
                if not isinstance(node, list) or k >= len(node):
                    raise ScenarioError(f"{path}: no such entry")
                node = node[k]
            else:
                if k not in node:
                    node[k] = [] if isinstance(nxt, int) else {}
                node = node[k]
        last = parts[-1]
        if isinstance(last, int):
            raise ScenarioError(f"{path}: cannot set a list entry")
        if not isinstance(node, dict):
            raise ScenarioError(f"{path}: not a table")
        node[last] = _parse_value(value.strip())
    return data


def _resolve(raw: dict) -> dict:
    if not isinstance(raw, dict):
        raise ScenarioError("scenario: expected a table")
    arrays = ("particles", "sources", "materials", "interactions", "walls", "outlets")
    for k in raw:
        if k not in SCHEMA and k not in arrays:
            raise ScenarioError(f"{k}: unknown section{_suggest(k, list(SCHEMA) + list(arrays))}")
    out: dict[str, Any] = {}
    for section, keys in SCHEMA.items():
        if section in OPTIONAL_SECTIONS and section not in raw:
            continue
        given = raw.get(section, {})
        if not isinstance(given, dict):
            raise ScenarioError(f"{section}: expected a table")
        for k in given:
            if k not in keys:
                raise ScenarioError(f"{section}.{k}: unknown key{_suggest(k, keys)}")
        sec = {}
        for k, default in keys.items():
            if k in given:
                sec[k] = given[k]
            elif default is REQUIRED:
                raise ScenarioError(f"{section}.{k}: missing (required)")
            elif default is not OPTIONAL:
                sec[k] = copy.deepcopy(default)
        out[section] = sec

    run = out["run"]
    run["t_end"] = _check("run", "t_end", run["t_end"])
    run["record_every"] = _check("run", "record_every", run.get("record_every", run["t_end"] / 100))
    run["seed"] = _check("run", "seed", run["seed"])
    if "units" in run and run["units"] not in ("si",):
        raise ScenarioError(f'run.units: {run["units"]!r} is not "si" (or leave it out: no unit attributes)')

    o = out["output"]
    o["every"] = _check("output", "every", o.get("every", run["record_every"]))
    o["checkpoint_every"] = _check("output", "checkpoint_every", o.get("checkpoint_every", run["t_end"] / 10))
    for key, every in (
        ("run.record_every", run["record_every"]),
        ("output.every", o["every"]),
        ("output.checkpoint_every", o["checkpoint_every"]),
    ):
        _check_count(run["t_end"] / every, key, f"times (t_end / {key.split('.')[1]})")
    if "contacts" in o:
        o["contacts"] = _check("output", "contacts", o["contacts"])
    if not isinstance(o["formats"], list) or not all(isinstance(f, str) for f in o["formats"]):
        raise ScenarioError("output.formats: expected a list of names from " + ", ".join(FORMATS))
    for f in o["formats"]:
        if f not in FORMATS:
            raise ScenarioError(f"output.formats: unknown format {f!r}{_suggest(f, FORMATS)}")

    it = out["integrator"]
    if it["scheme"] not in ("trapezoidal", "explicit"):
        raise ScenarioError(f'integrator.scheme: {it["scheme"]!r} is not "trapezoidal" or "explicit"')
    for k in ("adaptive", "dt", "dt_min", "dt_max", "tol", "order", "phi", "gamma", "target_iterations", "rotation"):
        it[k] = _check("integrator", k, it[k])
    if it["dt_min"] > it["dt_max"]:
        raise ScenarioError(f"integrator.dt_min: {it['dt_min']} exceeds dt_max = {it['dt_max']}")
    if it["adaptive"] and it["scheme"] == "trapezoidal" and not it["dt_min"] <= it["dt"] <= it["dt_max"]:
        raise ScenarioError(f"integrator.dt: {it['dt']} is not in [dt_min, dt_max] = [{it['dt_min']}, {it['dt_max']}]")
    # the fewest steps the run can take, before any of them: a run that needs more than
    # MAX_STEPS cannot end (10^12 steps of one particle are days of work)
    adaptive = it["adaptive"] and it["scheme"] == "trapezoidal"
    longest, name = (it["dt_max"], "dt_max") if adaptive else (it["dt"], "dt")
    if not run["t_end"] / longest <= MAX_STEPS:
        raise ScenarioError(
            f"run.t_end: {_show(run['t_end'])} needs at least {run['t_end'] / longest:.3g} steps of integrator.{name} (at most {MAX_STEPS:.0e})"
        )

    dom = out["domain"]
    dom["lower"] = _vec3(dom["lower"], "domain.lower")
    dom["upper"] = _vec3(dom["upper"], "domain.upper")
    dom["periodic"] = _bool3(dom["periodic"], "domain.periodic")
    for a in range(3):
        if not dom["upper"][a] > dom["lower"][a]:
            raise ScenarioError(f"domain.upper[{a}]: {dom['upper'][a]} is not above lower[{a}] = {dom['lower'][a]} (inverted domain)")

    for k in ("gravity", "electric_field", "magnetic_field"):
        out["forces"][k] = _vec3(out["forces"][k], f"forces.{k}")
    if "fluid" in out:
        _fluid(out["fluid"], dom)
    if "coulomb" in out:
        _coulomb(out["coulomb"], dom)

    c = out["contact"]
    _law(c, "contact", {})

    if "nearfield" in out:
        _nearfield(out["nearfield"], "nearfield")

    names = _materials(raw.get("materials"), c, out)
    if "interactions" in raw:
        out["interactions"] = _interactions(raw["interactions"], names, out)

    walls = dom.get("walls", {})
    if not isinstance(walls, dict):
        raise ScenarioError("domain.walls: expected a table")
    for k in walls:
        if k not in WALL_KEYS + ("material",):
            raise ScenarioError(f"domain.walls.{k}: unknown key{_suggest(k, WALL_KEYS + ('material',))}")
    if "material" in walls:
        _known_material(walls["material"], names, "domain.walls.material")
    if "materials" in out:
        # each material meets the walls with its own law (or its pair's with the walls'
        # material), overridden by the keys given here: only those stay in the table
        # (the core completes each material's wall law and checks it whole)
        dom["walls"] = dict(walls) | _given_law({k: walls[k] for k in WALL_KEYS if k in walls}, "domain.walls")
    else:
        dom["walls"] = {k: walls.get(k, c[k]) for k in WALL_KEYS} | ({"material": walls["material"]} if "material" in walls else {})
        _material(dom["walls"], "domain.walls")

    sources = raw.get("sources", [])
    if not isinstance(sources, list):
        raise ScenarioError("sources: expected an array of tables ([[sources]])")
    groups = raw.get("particles", [])
    if not isinstance(groups, list):
        raise ScenarioError("particles: expected an array of tables ([[particles]])")
    if not groups and not sources:
        raise ScenarioError("particles: at least one [[particles]] group (or a [[sources]] pour) is required")
    if "walls" in raw:
        out["walls"] = _walls(raw["walls"], names)
    if "outlets" in raw:
        out["outlets"] = _outlets(raw["outlets"])
    out["particles"] = [_group(_with_material(g, out, names, f"particles[{i}]"), i, dom) for i, g in enumerate(groups)]
    if sources:
        out["sources"] = [_source(_with_material(g, out, names, f"sources[{i}]"), i, dom, run) for i, g in enumerate(sources)]
    return out


def _fluid(f, dom):
    """``[fluid]`` checked in place (a grid's file is read when the run is assembled)."""
    for k in ("density", "viscosity", "buoyancy"):
        f[k] = _check("fluid", k, f[k])
    if f["drag"] not in ("zohdi", "stokes", "schiller-naumann"):
        raise ScenarioError(f'fluid.drag: {f["drag"]!r} is not "zohdi", "stokes" or "schiller-naumann"')
    if "velocity" in f and "field" in f:
        raise ScenarioError("fluid.velocity: give a uniform velocity or a field, not both")
    if "velocity" in f:
        f["velocity"] = _vec3(f["velocity"], "fluid.velocity")
    if "field" not in f:
        return
    fl = f["field"]
    if not isinstance(fl, dict) or not isinstance(fl.get("type"), str) or fl["type"] not in FLOW_KEYS:
        raise ScenarioError('fluid.field: expected a table with type = "shear", "vortex" or "grid"')
    t = fl["type"]
    for k in fl:
        if k not in FLOW_KEYS[t]:
            raise ScenarioError(f"fluid.field.{k}: unknown key for a {t} flow{_suggest(k, sorted(FLOW_KEYS[t]))}")

    def need(k):
        if k not in fl:
            raise ScenarioError(f"fluid.field.{k}: missing (required for a {t} flow)")
        return fl[k]

    out = {"type": t}
    if t == "shear":
        out["rate"] = _number(need("rate"), "fluid.field.rate")
        for k in ("axis", "gradient_axis"):
            a = need(k)
            if not isinstance(a, str) or a not in AXES:
                raise ScenarioError(f'fluid.field.{k}: {a!r} is not "x", "y" or "z"')
            out[k] = a
        if out["axis"] == out["gradient_axis"]:
            raise ScenarioError("fluid.field.gradient_axis: must differ from axis")
        out["offset"] = _number(fl.get("offset", 0.0), "fluid.field.offset")
    elif t == "vortex":
        out["center"] = _vec3(need("center"), "fluid.field.center")
        a = _direction(fl.get("axis", [0.0, 0.0, 1.0]), "fluid.field.axis")
        out["axis"] = [x / math.sqrt(sum(y * y for y in a)) for x in a]  # (normalised for you, as the walls' axes)
        out["angular_velocity"] = _number(need("angular_velocity"), "fluid.field.angular_velocity")
    else:
        path = need("file")
        if not isinstance(path, str) or not path.endswith((".vti", ".npz")):
            raise ScenarioError(f"fluid.field.file: expected a .vti or .npz file name, got {path!r}")
        out["file"] = path
    # a flow that changes along a periodic axis would jump at its faces (no Lees–Edwards images)
    for a in range(3):
        if not dom["periodic"][a]:
            continue
        if t == "shear" and AXES[out["gradient_axis"]] == a:
            raise ScenarioError(
                f"fluid.field: a shear along gradient_axis {'xyz'[a]} needs that axis walled, not periodic (no Lees–Edwards images)"
            )
        if t == "vortex" and math.hypot(*[out["axis"][b] for b in range(3) if b != a]) > 1e-12:
            raise ScenarioError(f"fluid.field: a vortex whose axis is not along the periodic axis {'xyz'[a]} would jump at its faces")
    f["field"] = out


def _coulomb(c, dom):
    for k in ("cutoff", "permittivity"):
        c[k] = _check("coulomb", k, c[k])
    for a in range(3):
        half = 0.5 * (dom["upper"][a] - dom["lower"][a])
        if dom["periodic"][a] and not c["cutoff"] < half:
            raise ScenarioError(f"coulomb.cutoff: {_show(c['cutoff'])} m is not below half the periodic box along {'xyz'[a]} ({half:g} m)")


def _walls(walls, names) -> list[dict]:
    """The ``[[walls]]``, checked and resolved (directions as given; the core normalises them
    and checks that each wall lies in the box)."""
    if not isinstance(walls, list):
        raise ScenarioError("walls: expected an array of tables ([[walls]])")
    out = []
    for k, w in enumerate(walls):
        key = f"walls[{k}]"
        if not isinstance(w, dict):
            raise ScenarioError(f"{key}: expected a table")
        t = w.get("type")
        if t is None:
            raise ScenarioError(f"{key}.type: missing (required)")
        if not isinstance(t, str) or t not in WALL_TYPE_KEYS:
            raise ScenarioError(
                f"{key}.type: {t!r} is not one of " + ", ".join(f'"{x}"' for x in WALL_TYPE_KEYS) + _suggest(str(t), WALL_TYPE_KEYS)
            )
        allowed = WALL_TYPE_KEYS[t] | WALL_COMMON_KEYS
        for x in w:
            if x not in allowed:
                other = [n for n, ks in WALL_TYPE_KEYS.items() if x in ks]
                hint = f" (a key of {', '.join(other)} walls)" if other else _suggest(x, allowed)
                raise ScenarioError(f"{key}.{x}: unknown key for a {t}{hint}")
        r: dict[str, Any] = {"type": t}
        need = lambda x: w[x] if x in w else (_ for _ in ()).throw(ScenarioError(f"{key}.{x}: missing (required for a {t})"))  # noqa: E731
        if t in ("plane", "cylinder", "cone"):
            r["point"] = _vec3(need("point"), f"{key}.point")
        if t == "plane":
            r["normal"] = _direction(need("normal"), f"{key}.normal")
            if "hole" in w:
                h = w["hole"]
                if not isinstance(h, dict) or set(h) != {"center", "radius"}:
                    raise ScenarioError(f"{key}.hole: expected {{ center = [x, y, z], radius = r }}")
                r["hole"] = {
                    "center": _vec3(h["center"], f"{key}.hole.center"),
                    "radius": _number(h["radius"], f"{key}.hole.radius", positive=True),
                }
        if t in ("cylinder", "cone"):
            r["axis"] = _direction(need("axis"), f"{key}.axis")
            r["inside"] = _bool(w.get("inside", True), f"{key}.inside")
            if t == "cylinder":
                r["radius"] = _number(need("radius"), f"{key}.radius", positive=True)
            else:
                rr = need("radii")
                if not isinstance(rr, list) or len(rr) != 2:
                    raise ScenarioError(f"{key}.radii: expected [r0, r1]")
                r["radii"] = [_number(x, f"{key}.radii[{j}]", nonneg=True) for j, x in enumerate(rr)]
                if max(r["radii"]) <= 0:
                    raise ScenarioError(f"{key}.radii: both are 0")
            if "extent" in w or t == "cone":
                e = need("extent")
                if not isinstance(e, list) or len(e) != 2:
                    raise ScenarioError(f"{key}.extent: expected [from, to]")
                e = [_number(x, f"{key}.extent[{j}]") for j, x in enumerate(e)]
                if not e[1] > e[0]:
                    raise ScenarioError(f"{key}.extent: to = {e[1]} is not above from = {e[0]}")
                r["extent"] = e
        if t == "mesh":
            f = need("file")
            if not isinstance(f, str) or not f:
                raise ScenarioError(f"{key}.file: expected a file name")
            r["file"] = f
            r["scale"] = _number(w.get("scale", 1.0), f"{key}.scale", positive=True)
            r["translate"] = _vec3(w.get("translate", [0.0, 0.0, 0.0]), f"{key}.translate")
        r["velocity"] = _vec3(w.get("velocity", [0.0, 0.0, 0.0]), f"{key}.velocity")
        if t in ("cylinder", "cone"):
            r["angular_velocity"] = _number(w.get("angular_velocity", 0.0), f"{key}.angular_velocity")
        else:
            r["angular_velocity"] = _vec3(w.get("angular_velocity", [0.0, 0.0, 0.0]), f"{key}.angular_velocity")
        if "center" in w:
            r["center"] = _vec3(w["center"], f"{key}.center")
        if "material" in w:
            _known_material(w["material"], names, f"{key}.material")
            r["material"] = w["material"]
        out.append(r)
    return out


def load_mesh(path, scale: float, translate, key: str, notes: list | None = None):
    """(vertices ``[k, 3]``, triangles ``[m, 3]``) of an ASCII or binary STL file (read with
    numpy-stl), scaled then translated, coincident vertices merged; triangles with non-finite
    or coincident vertices or zero area are dropped with a note on stderr (appended to
    ``notes`` instead when given, for the caller to print once the scenario is accepted). An
    unreadable file, or one with no usable triangle, is a :class:`ScenarioError`."""
    import sys

    import numpy as np

    p = Path(path)
    if not p.exists():
        raise ScenarioError(f"{key}.file: {path}: no such file")
    if not p.is_file():
        raise ScenarioError(f"{key}.file: {path}: not a file")
    try:
        from stl import mesh as stl_mesh

        with np.errstate(all="ignore"):  # (numpy-stl's normals of a non-finite vertex)
            m = stl_mesh.Mesh.from_file(str(p))
        tri = np.asarray(m.vectors, dtype=float).reshape(-1, 3, 3)
    except Exception as e:  # numpy-stl raises several kinds for a damaged file
        raise ScenarioError(
            f"{key}.file: {path}: not a readable STL file ({str(e).splitlines()[0] if str(e) else type(e).__name__})"
        ) from None
    # (a vertex or a scale near the floats' limits overflows here: such triangles are dropped,
    # without numpy's warnings on stderr)
    with np.errstate(all="ignore"):
        tri = tri * scale + np.asarray(translate, dtype=float)
        finite = np.isfinite(tri).all(axis=(1, 2))
        size = np.ptp(tri[finite].reshape(-1, 3), axis=0).max() if finite.any() else 0.0
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        good = finite & (area > 1e-12 * size * size)
    verts, inverse = np.unique(tri[good].reshape(-1, 3), axis=0, return_inverse=True)
    idx = inverse.reshape(-1, 3)
    distinct = (idx[:, 0] != idx[:, 1]) & (idx[:, 1] != idx[:, 2]) & (idx[:, 0] != idx[:, 2])
    idx = idx[distinct]
    dropped = len(tri) - len(idx)
    why = f"{int((~finite).sum())} with non-finite vertices, the rest degenerate"
    if len(idx) == 0:
        raise ScenarioError(f"{key}.file: {path}: no usable triangle ({dropped} of {len(tri)} dropped: {why})")
    if dropped:
        note = f"partflow: {key}: dropped {dropped} of {len(tri)} triangles of {p.name} ({why})"
        if notes is None:
            print(note, file=sys.stderr)
        else:
            notes.append(note)
    return np.ascontiguousarray(verts), np.ascontiguousarray(idx.astype(np.uint32))


def _direction(v, key):
    v = _vec3(v, key)
    if not math.hypot(*v) > 0:
        raise ScenarioError(f"{key}: must be a non-zero vector")
    return v


def _outlets(outlets) -> list[dict]:
    if not isinstance(outlets, list):
        raise ScenarioError("outlets: expected an array of tables ([[outlets]])")
    out = []
    for k, o in enumerate(outlets):
        key = f"outlets[{k}]"
        if not isinstance(o, dict) or set(o) - {"region"}:
            bad = next((x for x in o if x != "region"), None) if isinstance(o, dict) else None
            raise ScenarioError(f"{key}.{bad}: unknown key" if bad else f"{key}: expected a table")
        reg = o.get("region")
        if not isinstance(reg, dict) or set(reg) != {"lower", "upper"}:
            raise ScenarioError(f"{key}.region: expected {{ lower = [x, y, z], upper = [x, y, z] }}")
        lo, hi = _vec3(reg["lower"], f"{key}.region.lower"), _vec3(reg["upper"], f"{key}.region.upper")
        for a in range(3):
            if not hi[a] > lo[a]:
                raise ScenarioError(f"{key}.region.upper[{a}]: {hi[a]} is not above lower[{a}] = {lo[a]}")
        out.append({"region": {"lower": lo, "upper": hi}})
    return out


def _nearfield(nf, key):
    """Checks a near-field law in place (``key``: where it came from)."""
    for k in NEARFIELD_KEYS:
        nf[k] = _check("nearfield", k, nf[k], f"{key}.{k}")
    if nf["alpha1"] > 0 and nf["alpha2"] > 0 and nf["beta1"] != nf["beta2"]:
        # d_e = (α2/α1)^(1/(β2−β1)), in logarithms: the ratio and the power may leave the floats
        e = (math.log(nf["alpha2"]) - math.log(nf["alpha1"])) / (nf["beta2"] - nf["beta1"])
        de = math.exp(e) if e < 709 else math.inf
        if nf["cutoff"] < de:
            raise ScenarioError(
                f"{key}.cutoff: {nf['cutoff']} is below the equilibrium separation d_e = {de:.6g}; choose d_e ≤ cutoff ≤ d_+"
            )


def _law(m, key, base):
    """The contact-law keys of ``m`` checked in place, each missing one taken from ``base``
    (``[contact]``'s resolved table; ``restitution_velocity`` stays absent when neither has it)."""
    for k in LAW_KEYS:
        if k not in m and k in base:
            m[k] = base[k]
    _material(m, key)
    if "restitution_velocity" in m:
        m["restitution_velocity"] = _check("contact", "restitution_velocity", m["restitution_velocity"], f"{key}.restitution_velocity")
        m.setdefault("restitution_min", 0.0)
    if "restitution_min" in m:
        m["restitution_min"] = _number(m["restitution_min"], f"{key}.restitution_min", nonneg=True)
        if m["restitution_min"] > m["restitution"]:
            raise ScenarioError(f"{key}.restitution_min: {m['restitution_min']} exceeds restitution = {m['restitution']}")
    return m


def _given_law(m, key):
    """The contact-law keys of ``m``, each checked alone against its range (one bounded by
    another key, μ_d ≤ μ_s or e⁻ ≤ e, is checked where the law is complete: in the core, which
    completes the laws of pairs and walls)."""
    return {k: _check("contact", k, v, f"{key}.{k}") for k, v in m.items()}


def _materials(given, contact, out) -> list[str]:
    """Resolves ``[[materials]]`` into ``out["materials"]`` (every law key filled from
    ``[contact]``); returns the names (``[DEFAULT_MATERIAL]`` without any)."""
    if given is None:
        return [DEFAULT_MATERIAL]
    if not isinstance(given, list) or not given or not all(isinstance(m, dict) for m in given):
        raise ScenarioError("materials: expected a non-empty array of tables ([[materials]])")
    mats, names = [], []
    for k, m in enumerate(given):
        key = f"materials[{k}]"
        for x in m:
            if x not in MATERIAL_KEYS:
                raise ScenarioError(f"{key}.{x}: unknown key{_suggest(x, MATERIAL_KEYS)}")
        name = m.get("name")
        if name is None:
            raise ScenarioError(f"{key}.name: missing (required)")
        if not isinstance(name, str) or not name.strip() or any(ch in name for ch in ',"\n\r'):
            raise ScenarioError(f"{key}.name: expected a non-empty name without commas, quotes or line breaks, got {name!r}")
        if name in names:
            raise ScenarioError(f"{key}.name: duplicate material name {name!r} (also materials[{names.index(name)}])")
        r = _law(dict(m), key, contact)
        if "density" in r:
            r["density"] = _number(r["density"], f"{key}.density", positive=True)
        _inertia(r, r, key)
        if "charge" in r:
            r["charge"] = _number(r["charge"], f"{key}.charge")
        names.append(name)
        mats.append(r)
    out["materials"] = mats
    return names


def _known_material(name, names, key):
    if not isinstance(name, str):
        raise ScenarioError(f"{key}: expected a material name, got {name!r}")
    if name not in names:
        known = names if names != [DEFAULT_MATERIAL] else []
        hint = (
            _suggest(name, known).replace("(did you mean ", '(did you mean "').replace("?)", '"?)')
            if known
            else " (the scenario defines no [[materials]])"
        )
        raise ScenarioError(f'{key}: unknown material "{name}"{hint}')
    return names.index(name)


def _interactions(given, names, out):
    """Resolves ``[[interactions]]``: each names a pair of materials (once) and overrides
    some keys of the pair's mixed law; ``nearfield`` is a law, or false for none."""
    if not isinstance(given, list) or not all(isinstance(x, dict) for x in given):
        raise ScenarioError("interactions: expected an array of tables ([[interactions]])")
    res, seen = [], {}
    for k, x in enumerate(given):
        key = f"interactions[{k}]"
        for y in x:
            if y not in INTERACTION_KEYS:
                raise ScenarioError(f"{key}.{y}: unknown key{_suggest(y, INTERACTION_KEYS)}")
        pair = x.get("pair")
        if not isinstance(pair, list) or len(pair) != 2:
            raise ScenarioError(f'{key}.pair: expected two material names, e.g. ["glass", "steel"]')
        ab = tuple(sorted(_known_material(p, names, f"{key}.pair[{i}]") for i, p in enumerate(pair)))
        if ab in seen:
            raise ScenarioError(f"{key}.pair: the pair {pair} is already interactions[{seen[ab]}]")
        seen[ab] = k
        # (the keys given, each checked alone: the core completes the pair's law from the mix of
        # its materials and checks it whole, naming this entry)
        r = {"pair": list(pair)} | _given_law({y: v for y, v in x.items() if y in LAW_KEYS}, key)
        if "nearfield" in x:
            nf = x["nearfield"]
            if nf is False:
                r["nearfield"] = False
            elif isinstance(nf, dict):
                for y in nf:
                    if y not in NEARFIELD_KEYS:
                        raise ScenarioError(f"{key}.nearfield.{y}: unknown key{_suggest(y, NEARFIELD_KEYS)}")
                for y in NEARFIELD_KEYS:
                    if y not in nf:
                        raise ScenarioError(f"{key}.nearfield.{y}: missing (required)")
                r["nearfield"] = dict(nf)
                _nearfield(r["nearfield"], f"{key}.nearfield")
            else:
                raise ScenarioError(f"{key}.nearfield: expected a table {{ alpha1, beta1, alpha2, beta2, cutoff }} or false")
        res.append(r)
    return res


def _with_material(g, d, names, key):
    """Group or source ``g`` with its ``material`` checked and its density taken from the
    material when it gives neither density nor mass."""
    if not isinstance(g, dict) or "material" not in g and "materials" not in d:
        return g
    g = dict(g)
    name = g.get("material", names[0])
    a = _known_material(name, names, f"{key}.material")
    g["material"] = name
    if "density" not in g and "mass" not in g and "materials" in d and "density" in d["materials"][a]:
        g["density"] = d["materials"][a]["density"]
    for k in ("inertia_factor", "charge"):
        if k not in g and "materials" in d and k in d["materials"][a]:
            g[k] = d["materials"][a][k]
    return g


def charged(d: dict) -> bool:
    """Whether resolved scenario data ``d`` gives any particle, source or material a charge."""
    groups = [*d["particles"], *d.get("sources", []), *d.get("materials", [])]
    return any(any(x != 0 for x in (g["charge"] if isinstance(g["charge"], list) else [g["charge"]])) for g in groups if "charge" in g)


def material_names(d: dict) -> list[str]:
    """The material names of resolved scenario data ``d``, by index."""
    return [m["name"] for m in d["materials"]] if "materials" in d else [DEFAULT_MATERIAL]


def _source(g, i, dom, run):
    """A pour: ``count`` spheres inserted at ``rate`` [1/time] from ``start`` to ``stop``, in
    batches every ``interval``, at random in ``region`` and never overlapping (LAMMPS's fix
    pour, deterministic)."""
    key = f"sources[{i}]"
    if not isinstance(g, dict):
        raise ScenarioError(f"{key}: expected a table")
    for k in g:
        if k not in SOURCE_KEYS:
            raise ScenarioError(f"{key}.{k}: unknown key{_suggest(k, SOURCE_KEYS)}")
    for k in ("rate", "radius"):  # (region: the domain, as docs/scenario.md says)
        if k not in g:
            raise ScenarioError(f"{key}.{k}: missing (required)")
    out = _group({k: v for k, v in g.items() if k in GENERATED_KEYS} | {"count": g.get("count", 1)}, i, dom, key)
    out.pop("arrangement", None)
    out["rate"] = _number(g["rate"], f"{key}.rate", positive=True)
    out["start"] = _number(g.get("start", 0.0), f"{key}.start", nonneg=True)
    out["stop"] = _number(g.get("stop", run["t_end"]), f"{key}.stop", positive=True)
    if out["stop"] <= out["start"]:
        raise ScenarioError(f"{key}.stop: {out['stop']} is not after start = {out['start']}")
    out["interval"] = _number(g.get("interval", run["record_every"]), f"{key}.interval", positive=True)
    _check_count((out["stop"] - out["start"]) / out["interval"], f"{key}.interval", "insertion times ((stop − start) / interval)")
    default_count = max(1, int(math.floor(out["rate"] * (out["stop"] - out["start"]) + 1e-9)))
    out["count"] = _number(g.get("count", default_count), f"{key}.count", positive=True, integer=True)
    _check_count(out["count"], f"{key}.count" if "count" in g else f"{key}.rate")
    return out


def _material(m, key):
    m["restitution"] = _check("contact", "restitution", m["restitution"], f"{key}.restitution")
    m["friction_static"] = _check("contact", "friction_static", m["friction_static"], f"{key}.friction_static")
    m["friction_dynamic"] = _number(m["friction_dynamic"], f"{key}.friction_dynamic", nonneg=True)
    if m["friction_dynamic"] > m["friction_static"]:
        raise ScenarioError(f"{key}.friction_dynamic: {m['friction_dynamic']} exceeds friction_static = {m['friction_static']}")
    for k in ("rolling_friction", "twisting_friction"):
        m[k] = _number(m.get(k, 0.0), f"{key}.{k}", nonneg=True)


def _inertia(g, out, key):
    """``inertia_factor`` of group ``g`` (given, or its material's, into ``out``) checked."""
    if "inertia_factor" in g:
        k = _number(g["inertia_factor"], f"{key}.inertia_factor", positive=True)
        if k > 1:
            raise ScenarioError(f"{key}.inertia_factor: {k} is not in (0, 1]")
        out["inertia_factor"] = k


def _group(g, i, dom, key=None):
    key = key or f"particles[{i}]"
    if not isinstance(g, dict):
        raise ScenarioError(f"{key}: expected a table")
    explicit = "positions" in g
    allowed = EXPLICIT_KEYS if explicit else GENERATED_KEYS
    if not explicit and "count" not in g:
        raise ScenarioError(f"{key}: needs positions (explicit) or count (generated)")
    for k in g:
        if k not in allowed:
            raise ScenarioError(f"{key}.{k}: unknown key{_suggest(k, allowed)}")
    if ("density" in g) == ("mass" in g):
        raise ScenarioError(f"{key}: give exactly one of density and mass")
    if "radius" not in g:
        raise ScenarioError(f"{key}.radius: missing (required)")
    out = {"material": g["material"]} if "material" in g else {}
    if explicit:
        out["positions"] = _points(g["positions"], f"{key}.positions")
        n = len(out["positions"])
        if "velocities" in g:
            out["velocities"] = _points(g["velocities"], f"{key}.velocities")
            if len(out["velocities"]) != n:
                raise ScenarioError(f"{key}.velocities: {len(out['velocities'])} entries for {n} positions")
        else:
            out["velocities"] = [[0.0, 0.0, 0.0] for _ in range(n)]
        if "angular_velocities" in g:
            out["angular_velocities"] = _points(g["angular_velocities"], f"{key}.angular_velocities")
            if len(out["angular_velocities"]) != n:
                raise ScenarioError(f"{key}.angular_velocities: {len(out['angular_velocities'])} entries for {n} positions")
        _inertia(g, out, key)
        if "charge" in g:
            q = g["charge"]
            if isinstance(q, list):
                if len(q) != n:
                    raise ScenarioError(f"{key}.charge: {len(q)} entries for {n} positions")
                out["charge"] = [_number(x, f"{key}.charge[{j}]") for j, x in enumerate(q)]
            else:
                out["charge"] = _number(q, f"{key}.charge")
        r = g["radius"]
        if isinstance(r, list):
            if len(r) != n:
                raise ScenarioError(f"{key}.radius: {len(r)} entries for {n} positions")
            out["radius"] = [_number(x, f"{key}.radius[{j}]", positive=True) for j, x in enumerate(r)]
        else:
            out["radius"] = _number(r, f"{key}.radius", positive=True)
        for k in ("density", "mass"):
            if k in g:
                v = g[k]
                if isinstance(v, list):
                    if len(v) != n:
                        raise ScenarioError(f"{key}.{k}: {len(v)} entries for {n} positions")
                    out[k] = [_number(x, f"{key}.{k}[{j}]", positive=True) for j, x in enumerate(v)]
                else:
                    out[k] = _number(v, f"{key}.{k}", positive=True)
        return out
    out["count"] = _number(g["count"], f"{key}.count", positive=True, integer=True)
    _check_count(out["count"], f"{key}.count")
    region = g.get("region", {"lower": dom["lower"], "upper": dom["upper"]})
    if not isinstance(region, dict) or set(region) - {"lower", "upper"}:
        raise ScenarioError(f"{key}.region: expected {{ lower = [x, y, z], upper = [x, y, z] }}")
    lo = _vec3(region.get("lower", dom["lower"]), f"{key}.region.lower")
    hi = _vec3(region.get("upper", dom["upper"]), f"{key}.region.upper")
    for a in range(3):
        if not hi[a] > lo[a]:
            raise ScenarioError(f"{key}.region.upper[{a}]: {hi[a]} is not above lower[{a}] = {lo[a]}")
        if lo[a] < dom["lower"][a] or hi[a] > dom["upper"][a]:
            raise ScenarioError(f"{key}.region: outside the domain")
    out["region"] = {"lower": lo, "upper": hi}
    r = g["radius"]
    if isinstance(r, list):
        if len(r) != 2:
            raise ScenarioError(f"{key}.radius: expected a number or [min, max]")
        rr = [_number(x, f"{key}.radius[{j}]", positive=True) for j, x in enumerate(r)]
        if rr[0] > rr[1]:
            raise ScenarioError(f"{key}.radius: min {rr[0]} exceeds max {rr[1]}")
        out["radius"] = rr
    else:
        out["radius"] = _number(r, f"{key}.radius", positive=True)
    for k in ("density", "mass"):
        if k in g:
            out[k] = _number(g[k], f"{key}.{k}", positive=True)
    rmin, rmax = radius_range(out["radius"])
    for a in range(3):
        if hi[a] - lo[a] < 2 * rmax:
            raise ScenarioError(
                f"{key}.region: {hi[a] - lo[a]:.6g} across along axis {a}, thinner than a sphere of radius {rmax:.6g}: nothing can be placed"
            )
    # before any work proportional to the count: the spheres' own volume must fit (at most
    # 0.74, close packing; the core refuses random packings above 0.58 once radii are drawn)
    fill = out["count"] * 4 / 3 * math.pi * rmin**3 / math.prod(hi[a] - lo[a] for a in range(3))
    if not key.startswith("sources") and fill > 0.74:
        shown = f"{rmin}" if rmin == rmax else f"[{rmin}, {rmax}]"
        raise ScenarioError(f"{key}.count: cannot place {_show(out['count'])} spheres of radius {shown} in the region")
    if "density" in out and not math.isfinite(out["density"] * 4 / 3 * math.pi * rmax**3):
        raise ScenarioError(f"{key}.density: {_show(out['density'])} gives masses beyond the largest float")
    out["velocity"] = _vec3(g.get("velocity", [0.0, 0.0, 0.0]), f"{key}.velocity")
    out["velocity_spread"] = _number(g.get("velocity_spread", 0.0), f"{key}.velocity_spread", nonneg=True)
    out["angular_velocity"] = _vec3(g.get("angular_velocity", [0.0, 0.0, 0.0]), f"{key}.angular_velocity")
    _inertia(g, out, key)
    if "charge" in g:
        out["charge"] = _number(g["charge"], f"{key}.charge")
    # (a pour's spheres join later: their spin must hold as floats before any step)
    for r in (rmin, rmax):
        m = out["mass"] if "mass" in out else out.get("density", 1.0) * 4 / 3 * math.pi * r**3
        inertia = out.get("inertia_factor", 0.4) * m * r * r
        if not (inertia >= 2.3e-308 and math.isfinite(1 / inertia)):
            raise ScenarioError(f"{key}.inertia_factor: gives a moment of inertia k m R² = {inertia:.3g} kg m², too small for a float")
        if not math.isfinite(0.5 * inertia * sum(w * w for w in out["angular_velocity"])):
            raise ScenarioError(f"{key}.angular_velocity: gives a rotational energy beyond the largest float")
    out["arrangement"] = g.get("arrangement", "random")
    if out["arrangement"] not in ("random", "lattice"):
        raise ScenarioError(f'{key}.arrangement: {out["arrangement"]!r} is not "random" or "lattice"')
    return out
