"""Running a scenario: the :class:`Simulation` object and the files it writes."""

from __future__ import annotations

import math
import os
import sys
import time as _time
from pathlib import Path
from typing import TYPE_CHECKING

from . import _core, assemble
from .records import FIELDS, FINAL_COLUMNS, LEDGER, SERIES_COLUMNS, Interrupted, digest, format_summary, series_columns, write_summary
from .scenario import Scenario, radius_range

#: Why a run takes no field of a physics that is off, by the physics' name.
_PHYSICS_OFF = {
    "rotation": "the spheres do not rotate ([integrator] rotation = false)",
    "charge": "the particles carry no charges in this run (no charge, [coulomb] or field in its scenario)",
    "fluid": "the run has no [fluid]",
}

__all__ = ["Simulation", "SimulationError", "SERIES_COLUMNS", "FINAL_COLUMNS", "Interrupted", "format_summary", "write_summary"]

if TYPE_CHECKING:
    import numpy as np

SimulationError = _core.SimulationError


class Simulation:
    """A simulation of one :class:`Scenario`.

    State arrays are copies, one property per per-particle field the core exports (see
    :data:`partflow.records.FIELDS`): ``id`` (uint64, the persistent id), ``position`` and
    ``velocity`` ``[n, 3]`` [m, m/s], ``radius`` [m] and ``mass`` [kg] ``[n]``, ``material``
    (uint16, into :attr:`materials`). ``time`` is the simulated time [s].

    Order of work per step (see ARCHITECTURE.md): neighbour search, smooth forces (gravity,
    near-field), contact impulses, φ-scheme fixed-point iteration, acceptance and Δt adaption.
    """

    def __init__(self, scenario: Scenario | dict):
        if isinstance(scenario, dict):
            scenario = Scenario.from_dict(scenario)
        self.scenario = scenario
        d = scenario.data
        # the laws completed and checked before any work that grows with the particles
        assemble.resolved_laws(scenario)
        dom = d["domain"]
        setup = {
            "domain": {k: dom[k] for k in ("lower", "upper", "periodic")},
            "integrator": d["integrator"],
            "gravity": d["forces"]["gravity"],
            "materials": assemble.laws(scenario),
            "walls": assemble.walls(scenario),
            "outlets": assemble.outlets(scenario),
            "environment": assemble.environment(scenario),
        }
        groups = d["particles"]
        try:
            if groups and all("positions" not in g and not isinstance(g.get("mass"), list) for g in groups):
                # generated groups only: placed by the core, no arrays through Python (the
                # same numbers as assemble.particles)
                on = assemble.physics(scenario)
                specs = [
                    {
                        "key": f"particles[{gi}]",
                        "index": gi,
                        "count": g["count"],
                        "lower": g["region"]["lower"],
                        "upper": g["region"]["upper"],
                        "radius_min": radius_range(g["radius"])[0],
                        "radius_max": radius_range(g["radius"])[1],
                        "velocity": g["velocity"],
                        "velocity_spread": g["velocity_spread"],
                        "lattice": g["arrangement"] == "lattice",
                        "mass": g.get("mass"),
                        "density": float(g.get("density", 0.0)),
                        "material": assemble.material_index(scenario, g),
                        "fields": {
                            k: [float(x) for x in (v if isinstance(v, list) else [v])] for k, v in assemble.group_values(g, on).items()
                        },
                    }
                    for gi, g in enumerate(groups)
                ]
                self._sim = _core.Simulation.generated(specs, d["run"]["seed"], **setup)
            else:
                pos, vel, rad, mass = assemble.particles(scenario)
                fields = assemble.particle_fields(scenario)
                self._sim = _core.Simulation(pos, vel, rad, mass, assemble.particle_materials(scenario), **setup, fields=fields)
        except ValueError as e:
            from .scenario import ScenarioError

            raise ScenarioError(_particle_key(str(e), groups)) from None
        try:
            self._sim.check_walls_until(d["run"]["t_end"])
        except ValueError as e:
            from .scenario import ScenarioError

            raise ScenarioError(str(e)) from None
        for note in assemble.mesh_notes(scenario):
            print(note, file=sys.stderr)
        self.n = self._sim.n
        self.initial = self.record()
        self.wall_time = 0.0

    @classmethod
    def resume(cls, run_dir: str | Path, t_end: float | None = None) -> "Simulation":
        """The simulation of ``run_dir`` (its ``scenario.toml``) restored from its checkpoint,
        with ``run.t_end`` raised to ``t_end`` if given. Raises :class:`ScenarioError` for a
        directory that holds no run, a finished run, or a foreign or corrupted checkpoint."""
        from .runner import read_checkpoint
        from .scenario import ScenarioError

        run_dir = Path(run_dir)
        if not (run_dir / "scenario.toml").exists() or not (run_dir / "checkpoint.bin").exists():
            raise ScenarioError(f"resume: {run_dir} holds no partflow run with a checkpoint")
        header, core = read_checkpoint(run_dir / "checkpoint.bin")
        sc = Scenario.from_toml(run_dir / "scenario.toml")
        if header.get("scenario_digest") != digest(sc):
            raise ScenarioError(f"resume: {run_dir}/checkpoint.bin belongs to another scenario than {run_dir}/scenario.toml")
        from .records import file_digests, files_read

        # (a checkpoint of an earlier partflow holds no file digests: nothing to compare)
        paths = files_read(sc)
        for key, h in file_digests(sc).items():
            if isinstance(header.get("files"), dict) and header["files"].get(key, h) != h:
                raise ScenarioError(f"resume: {key} ({paths[key]}) changed since the checkpoint; restore it or start a new run")
        if t_end is not None:
            if not t_end > header["time"]:
                raise ScenarioError(f"--t-end: {t_end} is not after the checkpoint time {header['time']:.6g}")
            sc.data["run"]["t_end"] = float(t_end)
            sc = Scenario(sc.data)
        elif header["time"] >= sc["run"]["t_end"] * (1 - 1e-12):
            raise ScenarioError(f"resume: the run in {run_dir} is finished (t_end = {sc['run']['t_end']:g}); give --t-end to go further")
        sim = cls(sc)
        try:
            sim._sim.restore(core)
        except ValueError as e:
            raise ScenarioError(f"resume: {run_dir}/checkpoint.bin: {str(e).split(': ', 1)[-1]}") from None
        sim.n = len(sim.radius)
        sim.wall_time = header.get("wall_time", 0.0)
        sim._resume_header = header
        return sim

    # state ----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time [time]."""
        return self._sim.time

    @property
    def materials(self) -> list[str]:
        """Material names by index (``["default"]`` without ``[[materials]]``)."""
        return self._sim.materials

    @property
    def wall_load(self) -> np.ndarray:
        """Per ``[[walls]]`` entry: the cumulative impulse the particles gave it and its angular
        impulse about its centre ``[walls, 6]`` (``walls.csv`` holds their rates)."""
        return self._sim.wall_load

    def output_fields(self) -> dict[str, np.ndarray]:
        """Every per-particle field the core marks as an output, by name (copies)."""
        on = self.physics
        return {f["name"]: self._sim.field(f["name"]) for f in FIELDS if f["output"] and all(p in on for p in f["physics"])}

    @property
    def rotation(self) -> bool:
        """Whether the spheres rotate (``[integrator] rotation``)."""
        return self._sim.rotation

    @property
    def physics(self) -> tuple[str, ...]:
        """The physics on in this run, by name: ``rotation``, ``charge`` (any charge,
        ``[coulomb]`` or an electric or magnetic field), ``fluid`` (``[fluid]``)."""
        return tuple(self._sim.physics)

    def flow_at(self, points) -> np.ndarray:
        """The fluid's velocity u [m/s] at ``points`` ``[k, 3]`` [m] (``[fluid]`` only)."""
        import numpy as np

        u = self._sim.flow_at(np.ascontiguousarray(points, dtype=float).reshape(-1, 3))
        if u is None:
            raise ValueError("flow_at: the scenario has no [fluid]")
        return u

    def fluid_numbers(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Per particle ``[n]``: its Reynolds number 2 R ρ_f |u − v| / μ_f now and its Stokes
        relaxation time m / (6π μ_f R) [s]; None without ``[fluid]``."""
        return self._sim.fluid_numbers()

    def notes(self) -> list[str]:
        """What the particles as placed make of the scenario, one line each (the CLI prints
        them before the run): a drag whose Stokes time the steps must resolve is far shorter
        than the run."""
        import numpy as np

        nums = self.fluid_numbers()
        if nums is None or not self.n:
            return []
        out = []
        tau = float(nums[1].min())
        steps = (self.scenario["run"]["t_end"] - self.time) / tau
        if steps > 1e6:
            out.append(
                f"the drag's Stokes time m/(6π μ R) of the quickest sphere is {tau:.3g} s: the steps must resolve it, "
                f"about {steps:.2g} of them to t_end"
            )
        d = self.scenario.data
        if (d["fluid"].get("field") or {}).get("type") == "grid":
            # a grid flow across a periodic face: its two faces should carry the same flow
            lo, hi, box = self._box_samples()
            for a in (a for a in range(3) if d["domain"]["periodic"][a]):
                p0 = box.copy()
                p0[:, a] = lo[a]
                p1 = p0.copy()
                p1[:, a] = hi[a]
                u0, u1 = self.flow_at(p0), self.flow_at(p1)
                scale = max(float(np.abs(u0).max()), float(np.abs(u1).max()), 1e-300)
                jump = float(np.abs(u1 - u0).max())
                if jump > 1e-9 * scale:
                    out.append(
                        f"the flow grid differs across the periodic faces along {'xyz'[a]} by up to {jump:.3g} m/s: particles crossing them see it jump"
                    )
        return out

    def _box_samples(self, k: int = 9):
        """(lower, upper, points ``[k³, 3]``): a k × k × k lattice over the box, corners
        included [m], where the flow is sampled."""
        import numpy as np

        dom = self.scenario.data["domain"]
        lo, hi = np.asarray(dom["lower"], dtype=float), np.asarray(dom["upper"], dtype=float)
        g = np.stack(np.meshgrid(*[np.linspace(0, 1, k)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
        return lo, hi, lo + (hi - lo) * g

    def flow_time(self) -> float:
        """The flow's time scale [s]: 1/rate of a shear, 1/Ω of a vortex, else the box's
        diagonal over the largest flow speed in it (t_end in a still fluid)."""
        import numpy as np

        d = self.scenario.data
        field = d["fluid"].get("field") or {}
        rate = abs(field.get("rate", field.get("angular_velocity", 0.0)))
        if rate > 0:
            return 1.0 / rate
        lo, hi, pts = self._box_samples()
        with np.errstate(all="ignore"):
            vmax = float(np.linalg.norm(self.flow_at(pts), axis=1).max())
            t = float(np.linalg.norm(hi - lo)) / vmax if vmax > 0 else d["run"]["t_end"]
        return t if t > 0 and math.isfinite(t) else d["run"]["t_end"]

    def series_columns(self) -> tuple[str, ...]:
        """The series.csv columns of this run (:data:`SERIES_COLUMNS`, then those of its
        physics: ``rotational_energy``, ``electric_energy``, ``dissipated_rolling``,
        ``drag_work``, ``field_work``)."""
        return series_columns(self.physics)

    def contacts(self) -> dict[str, np.ndarray]:
        """The contacts that carried an impulse in the last step: ``i`` ``[k]`` (indices),
        ``j`` ``[k]`` (the partner's index, or −1 − feature for a wall feature), ``point``
        [m] and ``normal`` ``[k, 3]``, ``force_normal`` [N] ``[k]`` and ``force_tangential``
        [N] ``[k, 3]`` (the step's mean forces on i)."""
        return self._sim.contacts()

    def contact_counts(self) -> np.ndarray:
        """Contacts that carried an impulse in the last step, per particle ``[n]`` (uint32)."""
        return self._sim.contact_counts()

    @property
    def walls_moving(self) -> bool:
        """Whether any wall's surface moves (a drum turning about its own axis does not)."""
        return self._sim.walls_moving

    def wall_surfaces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The walls' triangles now, for drawing: vertices ``[k, 3]`` [m], triangles ``[m, 3]``
        (uint32), the wall of each triangle ``[m]``."""
        return self._sim.wall_surfaces()

    def add_particles(
        self, position, velocity, radius, mass, material, angular_velocity=None, inertia_factor=None, charge=None, **fields
    ) -> None:
        """Appends particles (a pour): ``position``, ``velocity`` ``[k, 3]`` [m, m/s], ``radius``
        [m], ``mass`` [kg] ``[k]``, ``material`` ``[k]`` (uint16); with rotation optionally
        ``angular_velocity`` ``[k, 3]`` [rad/s] and ``inertia_factor`` ``[k]`` (default 0, 0.4);
        with charges ``charge`` ``[k]`` [C] (default 0); any other field of a physics
        (:data:`partflow.records.FIELDS`) by its name. They must not overlap anything (the
        caller places them); a bad value raises ValueError."""
        import numpy as np

        given = dict(angular_velocity=angular_velocity, inertia_factor=inertia_factor, charge=charge, **fields)
        fields, on = {}, self.physics
        for f in FIELDS:
            if given.get(f["name"]) is not None:
                off = [p for p in f["physics"] if p not in on]
                if off:
                    raise ValueError(f"{f['name']}: {_PHYSICS_OFF.get(off[0], off[0] + ' is off in this run')}")
                a = np.ascontiguousarray(given.pop(f["name"]), dtype=float)
                fields[f["name"]] = a.reshape(-1, 3) if f["width"] == 3 else a
        # (a name no field has: the core says so)
        fields.update({k: np.ascontiguousarray(v, dtype=float) for k, v in given.items() if v is not None})
        self._sim.add_particles(
            np.ascontiguousarray(position, dtype=float),
            np.ascontiguousarray(velocity, dtype=float),
            np.ascontiguousarray(radius, dtype=float),
            np.ascontiguousarray(mass, dtype=float),
            np.ascontiguousarray(material, dtype=np.uint16),
            fields,
        )
        self.n = self._sim.n

    def advance_steps(self, t: float, max_steps: int) -> bool:
        """Advance towards time ``t`` [s] by at most ``max_steps`` accepted steps (the GIL is
        released); returns whether ``t`` was reached."""
        return self._sim.advance_steps(t, max_steps)

    def write_checkpoint(self, path, prefix: bytes) -> None:
        """Writes ``prefix`` then the core's checkpoint to ``path``, streamed, synced to disk."""
        self._sim.write_checkpoint_file(path, prefix)

    def record(self) -> dict:
        """Observables of the current state: a dict with every :data:`SERIES_COLUMNS` entry."""
        return self._sim.record()

    def counters(self) -> dict:
        """steps, rejected, iterations, sweeps, and seconds per stage so far."""
        return self._sim.counters()

    # stepping -------------------------------------------------------------------------
    def step(self, t_limit: float | None = None) -> tuple[float, int, int]:
        """One accepted step (not passing ``t_limit``); returns ``(dt, iterations, rejected)``."""
        return self._sim.step(t_limit)

    def advance_to(self, t: float) -> None:
        """Advance to time ``t`` [s] exactly (the GIL is released meanwhile); a time before the
        current one is a ValueError (the run cannot go back)."""
        if not t >= self.time:
            raise ValueError(f"advance_to: t = {t!r} s is before the simulation's time {self.time!r} s")
        t0 = _time.perf_counter()
        try:
            self._sim.advance_to(t)
        finally:
            self.wall_time += _time.perf_counter() - t0

    def run(self, out: str | Path | None = None, on_record=None, progress: bool = False, append: bool = False) -> dict[str, np.ndarray]:
        """Run to ``run.t_end``, recording every ``run.record_every``.

        With ``out``, writes ``scenario.toml`` (the resolved scenario), ``series.csv`` row by
        row (flushed), the ``[output]`` formats (``trajectory.h5``, ``particles.pvd`` +
        ``vtk/``, plots at the end), checkpoints every ``output.checkpoint_every`` and on
        SIGINT/SIGTERM (then :class:`Interrupted` is raised), and at the end ``final.csv`` and
        a last checkpoint (``partflow resume --t-end`` goes on from it). ``append`` continues
        the outputs of a resumed run. Returns the series recorded by this call as a dict of
        arrays keyed by column.
        """
        import numpy as np

        from .runner import Runner

        runner = Runner(self, out, on_record=on_record, progress=progress, append=append)
        rows = runner.run()
        return {c: np.array([r[c] for r in rows]) for c in runner.columns}

    def write_final(self, path: str | Path) -> None:
        """Writes the current state as ``final.csv`` (``id, x, y, z, vx, vy, vz, radius, mass``,
        and ``material``, by name, when the scenario has ``[[materials]]``)."""
        tmp = Path(str(path) + ".tmp")
        self._sim.write_state_csv(tmp, "materials" in self.scenario.data)
        os.replace(tmp, path)

    def summary(self) -> dict:
        """Run summary: counts, rates, stage timers, the energy ledger, similitude numbers."""
        c = self.counters()
        last = self.record()
        # the balance: what was there, what came in (pours, changes by hand), what the moving
        # walls did, less what the outlets carried out; each reported as it is
        initial = self.initial["total_energy"]
        external = [e for e in LEDGER if e["role"] == "external" and e["name"] in last]
        e0 = initial + last["added_energy"] + sum(last[e["name"]] for e in external) - last["discharged_energy"]
        steps = max(c["steps"], 1)
        self.n = self._sim.n
        s = {
            "particles": self.n,
            "time": self.time,
            "steps": c["steps"],
            "rejected_steps": c["rejected"],
            "mean_iterations": c["iterations"] / steps,
            "mean_contact_sweeps": c["sweeps"] / max(c["iterations"], 1),
            "contact_solves": c["solves"],
            "contact_solves_capped": c["solves_capped"],
            "contact_sweep_cap": c["sweep_cap"],
            "contact_sweeps_per_solve": c["sweeps"] / max(c["solves"], 1),
            "contact_updates_per_solve": c["updates"] / max(c["solves"], 1),
            "wall_time_s": self.wall_time,
            "particle_steps_per_s": c["particle_steps"] / self.wall_time if self.wall_time > 0 else float("nan"),
            "stage_s": {k[5:]: c[k] for k in ("time_neighbor", "time_forces", "time_contacts", "time_integration")},
            "energy": {
                "initial": initial,
                "added": last["added_energy"],
                "final": last["kinetic_energy"] + last["potential_energy"] + (last["rotational_energy"] if self.rotation else 0.0),
                "dissipated": last["dissipated_energy"],
                # each entry the contacts dissipate or supply, as the core's ledger lists them
                **{
                    e["summary"]: last[e["name"]]
                    for e in LEDGER
                    if e["summary"] and e["name"] in last and e["role"] in ("dissipated", "supplied")
                },
                "imbalance": last["total_energy"] - e0,
            },
        }
        s["energy"].update({e["summary"]: last[e["name"]] for e in external if e["name"] != "wall_work"})
        if self.scenario.data.get("walls") or self.scenario.data.get("outlets"):
            s["energy"].update({e["summary"]: last[e["name"]] for e in external})
            s["energy"]["discharged"] = last["discharged_energy"]
            s["discharged"] = last["discharged"]
            s["discharged_mass"] = last["discharged_mass"]
        nf = self.scenario.data.get("nearfield")
        if nf is not None:
            m = float(self.mass.mean())
            length = 2.0 * float(self.radius.mean())
            t = self.scenario["run"]["t_end"]
            numbers = {f"alpha{i}/(m L^(beta{i}+1)) T^2": _similitude(nf[f"alpha{i}"], nf[f"beta{i}"], m, length, t) for i in (1, 2)}
            # (a number beyond the floats' range, extreme β: left out, as below)
            s["similitude"] = {k: v for k, v in numbers.items() if v is not None}
        nums = self.fluid_numbers()
        if nums is not None and self.n:
            re, tau = nums
            numbers = {
                "Stokes number St = tau_p / tau_flow": float(tau.mean()) / self.flow_time(),
                "particle Reynolds number Re_p, min": float(re.min()),
                "particle Reynolds number Re_p, max": float(re.max()),
            }
            # (a flow beyond the floats' range: no number, rather than inf in summary.json)
            s.setdefault("similitude", {}).update({k: v for k, v in numbers.items() if math.isfinite(v)})
        return s


#: The fields a caller may set between steps (``sim.position = ...``), checked by the core.
SETTABLE = ("position", "velocity", "angular_velocity")


def _similitude(alpha: float, beta: float, m: float, length: float, t: float) -> float | None:
    """α/(m L^(β+1)) T², the near-field's similitude number, or None beyond the floats."""
    try:
        v = alpha / m * t**2 * length ** (-(beta + 1))
    except (OverflowError, ZeroDivisionError):
        return None
    return v if math.isfinite(v) else None


def _field_property(f: dict) -> property:
    shape = "[n, 3]" if f["width"] == 3 else "[n]"
    unit = f" [{f['unit']}]" if f["unit"] != "1" else ""
    name = f["name"]
    doc = f"{f['doc']} ``{shape}``{unit}, {f['kind']} (a copy)."
    if name not in SETTABLE:
        return property(lambda self: self._sim.field(name), doc=doc)

    def setter(self, value):
        import numpy as np

        from .scenario import ScenarioError

        try:
            a = np.ascontiguousarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(f"{name}: expected numbers, shape ({self.n}, 3)") from None
        if a.shape != (self.n, 3):
            raise ScenarioError(f"{name}: expected shape ({self.n}, 3), got {a.shape}")
        try:
            self._sim.set_field(name, a)
        except ValueError as e:
            raise ScenarioError(str(e)) from None

    return property(lambda self: self._sim.field(name), setter, doc=doc + " Settable between steps, checked as scenario input.")


# one property per exported per-particle field, from the core's declaration
for _f in FIELDS:
    if _f["exported"]:
        setattr(Simulation, _f["name"], _field_property(_f))


def _particle_key(message: str, groups: list) -> str:
    """A core message about ``particles.position[i]`` in the file's terms,
    ``particles[g].positions[k]`` (explicit groups) or ``particles[g]`` (generated)."""
    import re

    m = re.match(r"particles\.position\[(\d+)\]: (.*)", message)
    if not m:
        return message
    i, rest = int(m.group(1)), m.group(2)
    for g, grp in enumerate(groups):
        n = len(grp["positions"]) if "positions" in grp else grp["count"]
        if i < n:
            return f"particles[{g}].positions[{i}]: {rest}" if "positions" in grp else f"particles[{g}]: sphere {i}: {rest}"
        i -= n
    return message
