"""What a run records and how: the output columns (a public contract: extend, never rename),
the interruption a signal raises, the scenario digest checkpoints carry, the summary. Shared by
:mod:`partflow.simulation` and :mod:`partflow.runner`, which import it and not each other's
names (the runner never imports the simulation module)."""

from __future__ import annotations

import json
from pathlib import Path

from . import _core

#: The recorded columns as the core declares them (name, unit, meaning, count, h5md), in
#: ``series.csv``'s order: the one list series.csv, the record dict, the H5MD observables and
#: the docs derive from (a public contract: extend, never rename).
COLUMNS: tuple[dict, ...] = tuple(_core.series_columns())
#: The physics a run may have on, by name (``rotation``, ``charge``, ``fluid``): each adds its
#: columns at the end (``physics`` of a column names what it needs).
PHYSICS: tuple[str, ...] = tuple(_core.PHYSICS)
#: The columns of a run with every physics on.
ALL_COLUMNS: tuple[dict, ...] = tuple(_core.series_columns(list(PHYSICS)))
#: Columns of ``series.csv``, in order (no physics on).
SERIES_COLUMNS: tuple[str, ...] = tuple(c["name"] for c in COLUMNS)
#: The unit of each column ("" for a count).
UNITS: dict[str, str] = {c["name"]: c["unit"] for c in ALL_COLUMNS}
#: The columns trajectory.h5 keeps as observables (no physics on; :func:`h5md_observables`).
H5MD_OBSERVABLES: tuple[str, ...] = tuple(c["name"] for c in COLUMNS if c["h5md"])


def _physics(physics) -> tuple[str, ...]:
    # (True / False: rotation on or off, as before the other physics)
    if isinstance(physics, bool):
        return ("rotation",) if physics else ()
    return tuple(physics)


def _columns(physics) -> tuple[dict, ...]:
    on = _physics(physics)
    return tuple(c for c in ALL_COLUMNS if all(p in on for p in c["physics"]))


def series_columns(physics=()) -> tuple[str, ...]:
    """The series.csv columns of a run with the physics ``physics`` on (names)."""
    return tuple(c["name"] for c in _columns(physics))


def h5md_observables(physics=()) -> tuple[str, ...]:
    """The observables trajectory.h5 keeps for a run with the physics ``physics`` on."""
    return tuple(c["name"] for c in _columns(physics) if c["h5md"])


#: The energy ledger's entries (name, summary, role, meaning), in the core's order.
LEDGER: tuple[dict, ...] = tuple(_core.ledger_entries())
#: The per-particle fields (name, kind, width, unit, columns, saved, output, exported, varies,
#: doc), in the core's order.
FIELDS: tuple[dict, ...] = tuple(_core.fields())
#: The last column of ``final.csv`` when the scenario has ``[[materials]]`` (the name).
MATERIAL_COLUMN = "material"
#: Columns of ``final.csv`` without ``[[materials]]``: the output fields' columns (``id``
#: first; ``material`` only by name, with materials).
FINAL_COLUMNS: tuple[str, ...] = tuple(
    c for f in FIELDS if f["output"] and not f["physics"] and f["name"] != MATERIAL_COLUMN for c in f["columns"]
)


class Interrupted(Exception):
    """A run stopped by SIGINT or SIGTERM after writing its checkpoint; ``signum`` says which."""

    def __init__(self, signum: int, time: float):
        super().__init__(f"interrupted at t = {time:.6g}")
        self.signum = signum
        self.time = time


def read_file(path) -> bytes:
    """The bytes of the regular file ``path``. Raises OSError, its ``strerror`` one line, for
    what is not one: a FIFO (whose read would wait for a writer for ever), a directory, a
    device; and for what cannot be read."""
    import errno
    import os
    import stat

    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # (a FIFO opens at once, never read)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "not a regular file (a directory, FIFO or device)", str(path))
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read()
    finally:
        os.close(fd)


def read_text(path) -> str:
    """:func:`read_file` as UTF-8 text (ValueError, one line, for other bytes)."""
    data = read_file(path)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"not UTF-8 text (byte {e.start})") from None


def why_unreadable(e: BaseException) -> str:
    """An error reading or parsing a file as a short phrase of one line."""
    text = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
    text = " ".join(text.split())
    return text[:160] if text else type(e).__name__


def digest(sc) -> str:
    """Identifies a scenario up to its end time (which `resume --t-end` may change)."""
    import copy

    try:
        # CPython's own SHA-256 (the same digest): hashlib loads OpenSSL first, 4-8 ms of
        # every run's start on this machine
        from _sha256 import sha256
    except ImportError:
        from hashlib import sha256

    d = copy.deepcopy(sc.data)
    d["run"].pop("t_end", None)
    if d.get("interactions"):
        # each entry with every law key of its completed law, as the scenario's data held them
        # until the core took over the mix (2026-12-25): the digests of earlier checkpoints
        from .assemble import resolved_laws
        from .scenario import LAW_KEYS, material_names

        names, pair = material_names(sc.data), resolved_laws(sc)["pair"]
        for x in d["interactions"]:
            law = pair[names.index(x["pair"][0])][names.index(x["pair"][1])]
            for k in LAW_KEYS:
                if k not in x and not (k == "restitution_velocity" and law[k] == float("inf")):
                    x[k] = law[k]
    _drop_later_defaults(d)
    return sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def files_read(sc) -> dict[str, str]:
    """The files scenario ``sc`` reads, by key: its walls' STL meshes, its flow grid."""
    files = {f"walls[{k}].file": w["file"] for k, w in enumerate(sc.data.get("walls", [])) if isinstance(w.get("file"), str)}
    grid = (sc.data.get("fluid") or {}).get("field") or {}
    if isinstance(grid.get("file"), str):
        files["fluid.field.file"] = grid["file"]
    return files


def file_digests(sc) -> dict[str, str]:
    """SHA-256 of every file scenario ``sc`` reads (its walls' STL meshes), by key: a resume
    compares them with the checkpoint's, so a mesh changed since is noticed."""
    try:
        from _sha256 import sha256
    except ImportError:
        from hashlib import sha256
    out = {}
    for key, path in files_read(sc).items():
        try:
            out[key] = sha256(Path(path).read_bytes()).hexdigest()
        except OSError:
            out[key] = "unreadable"
    return out


def _drop_later_defaults(d: dict) -> None:
    """Removes from resolved scenario data ``d`` the keys of rotation and of the fields (added
    after the first checkpoints) where they hold their defaults, so a checkpoint written before
    them still matches its scenario."""
    for k in ("electric_field", "magnetic_field"):
        if d.get("forces", {}).get(k) == [0.0, 0.0, 0.0]:
            del d["forces"][k]
    if d.get("integrator", {}).get("rotation") is False:
        del d["integrator"]["rotation"]
    laws = [d.get("contact", {}), d.get("domain", {}).get("walls", {}), *d.get("materials", []), *d.get("interactions", [])]
    for law in laws:
        for k in ("rolling_friction", "twisting_friction"):
            if law.get(k) == 0.0:
                del law[k]
    for g in [*d.get("particles", []), *d.get("sources", [])]:
        if g.get("angular_velocity") == [0.0, 0.0, 0.0]:
            del g["angular_velocity"]


def write_row(writer, fh, r, columns=SERIES_COLUMNS):
    writer.writerow([repr(r[c]) if isinstance(r[c], float) else r[c] for c in columns])
    fh.flush()


def format_summary(s: dict) -> str:
    """The run summary as the CLI prints it, every number with its unit (SI)."""
    e = s["energy"]
    lines = [
        f"particles            {s['particles']}",
        f"simulated time       {s['time']:.6g} s",
        f"steps                {s['steps']} ({s['rejected_steps']} rejected)",
        f"mean iterations      {s['mean_iterations']:.3g} per step (contact sweeps per iteration {s['mean_contact_sweeps']:.3g})",
        f"contact solves       {s.get('contact_solves', 0)} ({s.get('contact_solves_capped', 0)} stopped at the cap of "
        f"{s.get('contact_sweep_cap', 20)} sweeps, {s.get('contact_sweeps_per_solve', 0):.3g} sweeps and "
        f"{s.get('contact_updates_per_solve', 0):.4g} contact updates per solve)",
        f"wall time            {s['wall_time_s']:.3f} s",
        f"particle-steps/s     {s['particle_steps_per_s']:.4g}",
        "stages (s)           " + ", ".join(f"{k} {v:.3f}" for k, v in s["stage_s"].items()),
        f"energy initial       {e['initial']:.6e} J ({'kinetic, rotational' if 'dissipated_rolling' in e else 'kinetic'} + potential at the start)",
        f"energy final         {e['final']:.6e} J ({'kinetic, rotational' if 'dissipated_rolling' in e else 'kinetic'} + potential)",
        f"energy dissipated    {e['dissipated']:.6e} J (impact {e['dissipated_impact']:.3e} J, "
        f"friction {e['dissipated_friction']:.3e} J, "
        + (f"rolling {e['dissipated_rolling']:.3e} J, " if "dissipated_rolling" in e else "")
        + f"overlap correction −{e['overlap_correction']:.3e} J)",
        f"energy imbalance     {e['imbalance']:.3e} J (final + dissipated − initial − brought in − work from outside + carried out)",
    ]
    if e.get("added"):
        lines.insert(-1, f"energy brought in    {e['added']:.6e} J (pours, changes by hand)")
    if "discharged" in s:
        lines.insert(
            -1,
            f"walls and outlets    wall work {e['wall_work']:.6e} J, discharged {s['discharged']} particles "
            f"({s['discharged_mass']:.6g} kg, {e['discharged']:.6e} J)",
        )
    if "drag_work" in e or "field_work" in e:
        parts = [f"{name} {e[key]:.6e} J" for key, name in (("drag_work", "fluid"), ("field_work", "fields")) if key in e]
        lines.insert(-1, "work on particles    " + ", ".join(parts) + " (done from outside, in the balance)")
    for k, v in s.get("similitude", {}).items():
        lines.append(f"similitude           {k} = {v:.4g} (dimensionless)")
    return "\n".join(lines)


def write_summary(out: Path, s: dict) -> None:
    """summary.json, atomically: a disk that fills leaves the last one whole (or none), never
    a truncated file."""
    import os

    import math

    def finite(x):
        # (JSON has no inf or NaN: a run that diverged reports them as null)
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: finite(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [finite(v) for v in x]
        return x

    path = Path(out) / "summary.json"
    tmp = path.with_name("summary.json.tmp")
    try:
        tmp.write_text(json.dumps(finite(s), indent=2, allow_nan=False))
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def reference() -> str:
    """docs/columns.md: the recorded columns, the energy ledger and the per-particle fields as
    the core declares them (``python -m partflow.records > docs/columns.md``)."""
    out = [
        "# Columns, ledger entries and particle fields",
        "",
        "Generated from the core's declarations (`python -m partflow.records > docs/columns.md`);",
        "units are SI. A public contract: columns are only ever added, never renamed.",
        "",
        "## series.csv (and the H5MD observables marked)",
        "",
        "| column | unit | H5MD | meaning |",
        "|---|---|---|---|",
    ]
    out += [
        f"| `{c['name']}` | {c['unit'] or 'count'} | {'yes' if c['h5md'] else ''} | "
        + (f"with {' and '.join(c['physics'])} only: " if c["physics"] else "")
        + f"{c['meaning']} |"
        for c in ALL_COLUMNS
    ]
    out += [
        "| `coordination` | count |  | with `[output] contacts = true` only, the last column: mean contacts per particle (pairs at both ends) |"
    ]
    out += ["", "## The energy ledger", "", "| entry | summary.json `energy` key | role | meaning |", "|---|---|---|---|"]
    out += [f"| `{e['name']}` | {('`' + e['summary'] + '`') if e['summary'] else ''} | {e['role']} | {e['meaning']} |" for e in LEDGER]
    out += [
        "",
        "`dissipated_energy` is the sum of the dissipated entries less the supplied ones; the potential",
        "entries are inside `potential_energy`; the external ones (work done from outside) join the",
        "balance's reference: `total_energy + discharged_energy − added_energy − wall_work − drag_work",
        "− field_work` stays constant up to the integrator's error. The columns of a physics (rotation:",
        "`[integrator] rotation`; charge: any charge, `[coulomb]` or a field; fluid: `[fluid]`) appear",
        "only in runs with it on, after the others.",
        "",
        "## Per-particle fields",
        "",
        "| field | type | unit | final.csv columns | saved | output | numpy | per frame | meaning |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    yes = lambda b: "yes" if b else ""
    out += [
        f"| `{f['name']}` | {f['kind']} | {f['unit']} | {', '.join(f['columns'])} | {yes(f['saved'])} | {yes(f['output'])} | "
        f"{yes(f['exported'])} | {yes(f['varies'])} | "
        + (f"with {' and '.join(f['physics'])} only: " if f["physics"] else "")
        + f"{f['doc']} |"
        for f in FIELDS
    ]
    return "\n".join(out)


if __name__ == "__main__":
    print(reference())
