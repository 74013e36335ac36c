"""The run loop: record times, frames, checkpoints, signals, progress.

Steps are only ever shortened to land on record and frame times, which the scenario fixes;
checkpoints, signals and progress look in between steps (``advance_steps``), so they never
change the step sequence: an interrupted and resumed run ends bit for bit where a straight
run ends.
"""

from __future__ import annotations

import bisect
import csv
import json
import math
import os
import signal
import threading
import struct
import sys
import time as _time
from pathlib import Path

from . import __version__

CHECKPOINT_MAGIC = b"PFCK"


def write_checkpoint(path: Path, header: dict, core) -> None:
    """Atomically (temporary file, flush, fsync, rename) writes a checkpoint: a JSON header
    (partflow version, time, ...) and the core's bytes (``core``: the bytes, or the core
    :class:`~partflow.simulation.Simulation`, which then streams them to the file without a copy
    in memory)."""
    h = json.dumps(header).encode()
    prefix = CHECKPOINT_MAGIC + struct.pack("<I", len(h)) + h
    tmp = path.with_name(path.name + ".tmp")
    try:
        if isinstance(core, (bytes, bytearray)):
            with open(tmp, "wb") as fh:
                fh.write(prefix)
                fh.write(core)
                fh.flush()
                os.fsync(fh.fileno())
        else:
            core.write_checkpoint(tmp, prefix)
    except OSError:
        # (a full disk: the last good checkpoint stays, and no partial file beside it)
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)


def read_checkpoint(path: Path) -> tuple[dict, bytes]:
    from .records import read_file, why_unreadable
    from .scenario import ScenarioError

    try:
        data = read_file(path)  # (a FIFO would wait for ever, a directory raise)
    except OSError as e:
        raise ScenarioError(f"resume: cannot read {path} ({why_unreadable(e)})") from None
    if data[:4] != CHECKPOINT_MAGIC or len(data) < 8:
        raise ScenarioError(f"resume: {path} is not a partflow checkpoint")
    (n,) = struct.unpack("<I", data[4:8])
    try:
        header = json.loads(data[8 : 8 + n])
    except (ValueError, RecursionError):
        raise ScenarioError(f"resume: {path} is corrupted") from None
    if not isinstance(header, dict):
        raise ScenarioError(f"resume: {path} is corrupted (its header is not a partflow checkpoint header)")
    if header.get("format") != 1:
        raise ScenarioError(
            f"resume: {path} was written by partflow {header.get('partflow', '?')} in a format this partflow ({__version__}) does not read"
        )
    fields = {"time": (int, float), "steps": int, "scenario_digest": str, "inserted": list, "wall_time": (int, float)}
    if "time" not in header or any(k in header and not isinstance(header[k], t) for k, t in fields.items()):
        raise ScenarioError(f"resume: {path} is corrupted (its header is not a partflow checkpoint header)")
    return header, data[8 + n :]


#: The files `partflow export` writes by default (and the dump's earlier name).
EXPORTED = ("trajectory.xyz", "trajectory.lammpsdump", "final.data", "trajectory.dump")


def _times(every: float, t_end: float, start: float = 0.0) -> list[float]:
    """k·every for k ≥ 1 below t_end, then t_end; only those after ``start``."""
    ts = [k * every for k in range(1, int(math.floor(t_end / every * (1 + 1e-12))) + 1)]
    ts = [t for t in ts if t < t_end * (1 - 1e-12)] + [t_end]
    return [t for t in ts if t > start]


def _merge(records: list[float], frames: list[float], tol: float):
    """Sorted step targets from record and frame times (a frame within ``tol`` of a record
    time is that time), with the record and frame sets."""
    import bisect

    targets = sorted(records)
    frame_set = set()
    for f in frames:
        k = bisect.bisect_left(targets, f)
        near = [targets[i] for i in (k - 1, k) if 0 <= i < len(targets) and abs(targets[i] - f) <= tol]
        if near:
            frame_set.add(near[0])
        else:
            targets.insert(k, f)
            frame_set.add(f)
    return targets, set(records), frame_set


class _Progress:
    """One line on a terminal: simulated time, Δt, particle-steps/s, ETA."""

    def __init__(self, sim, t_end):
        self.sim, self.t_end = sim, t_end
        self.t0 = _time.perf_counter()
        self.time0 = sim.time
        self.steps0 = sim.counters()["steps"]
        self.last = 0.0

    def update(self, force=False):
        now = _time.perf_counter()
        if not force and now - self.last < 0.2:
            return
        self.last = now
        sim = self.sim
        el = now - self.t0
        done = (sim.time - self.time0) / max(self.t_end - self.time0, 1e-300)
        steps = sim.counters()["steps"] - self.steps0
        rate = sim.n * steps / el if el > 0 else 0.0
        eta = el * (1 - done) / done if done > 0 else float("nan")
        width = 24
        bar = "#" * int(width * done) + "." * (width - int(width * done))
        dt = sim.record()["dt"] if steps else 0.0
        sys.stdout.write(f"\r[{bar}] t = {sim.time:.4g}/{self.t_end:g}  dt = {dt:.2e}  {rate:.3g} particle-steps/s  ETA {eta:5.0f} s ")
        sys.stdout.flush()

    def close(self):
        self.update(force=True)
        sys.stdout.write("\n")
        sys.stdout.flush()


def _rows_up_to(path: Path, columns, t: float, every: float | None = None) -> list:
    """A CSV output's header and its rows of time ≤ ``t`` (what a resume keeps); a file that is
    missing, foreign or damaged is one ScenarioError line: a row of another width, a value
    that is no number, times out of order; with ``every`` (one row each ``every`` from 0),
    fewer rows up to ``t`` than that."""
    import io

    from .records import read_text, why_unreadable
    from .scenario import ScenarioError

    try:
        rows = list(csv.reader(io.StringIO(read_text(path), newline="")))
        if not rows or rows[0] != list(columns):
            raise ValueError(f"not a partflow {path.name}")
        kept, last = [rows[0]], -math.inf
        for k, r in enumerate(rows[1:], start=2):
            if len(r) != len(columns):
                raise ValueError(f"line {k} has {len(r)} fields, not {len(columns)}")
            time = float(r[0])
            if not math.isfinite(time) or time < last:
                raise ValueError(f"line {k}: time {r[0][:30]} is out of order")
            last = time
            if time <= t * (1 + 1e-12):
                for x in r[1:]:
                    float(x)  # (a value that is no number: ValueError)
                kept.append(r)
        if every is not None and len(kept) - 1 < min(int(t / every * (1 + 1e-9)) + 1, 10**9):
            raise ValueError(f"{len(kept) - 1} rows up to t = {t:.6g}, not one every {every:g} from 0")
        return kept
    except FileNotFoundError:
        raise ScenarioError(f"resume: {path} is missing") from None
    except (OSError, ValueError, IndexError) as e:
        raise ScenarioError(f"resume: {path} is damaged ({why_unreadable(e)})") from None


class Runner:
    """Runs a :class:`~partflow.simulation.Simulation` to its end time with its outputs."""

    def __init__(self, sim, out=None, on_record=None, progress=False, append=False):
        self.sim = sim
        self.out = None if out is None else Path(out)
        self.on_record = on_record
        self.progress = progress
        self.append = append
        sc = sim.scenario
        self.t_end = sc["run"]["t_end"]
        self.output = sc.data.get("output", {})
        self.formats = set(self.output.get("formats", ())) if self.out is not None else set()
        self.stop_signal = None
        self.sources = sc.data.get("sources", [])
        header = getattr(sim, "_resume_header", None) or {}
        self.inserted = list(header.get("inserted", [0] * len(self.sources)))
        # [output] contacts: the contacts of every frame, and the mean coordination number
        # (contacts per particle, pairs counted at both ends) as a last series column
        self.contacts = bool(self.output.get("contacts")) and self.out is not None
        from .records import series_columns

        self.columns = series_columns(sim.physics) + (("coordination",) if self.contacts else ())
        from .records import file_digests

        # (the files the scenario reads, as the run started: checkpoints carry them)
        self.files = file_digests(sim.scenario)
        # the first row: the state the run starts from (t = 0, or where stepping by hand left it)
        self.first = self._with_extras(sim.initial if sim.time == 0.0 else sim.record())
        self.n_max = sim.n + sum(src["count"] - k for src, k in zip(self.sources, self.inserted)) if not append else None

    def _with_extras(self, r: dict) -> dict:
        """Record ``r`` with the columns the scenario's outputs add (``coordination``)."""
        if self.contacts:
            counts = self.sim.contact_counts()
            r = dict(r, coordination=float(counts.mean()) if len(counts) else 0.0)
        return r

    # -- outputs ------------------------------------------------------------------------
    def _open(self):
        from .records import write_row as _write_row

        out, sim = self.out, self.sim
        out.mkdir(parents=True, exist_ok=True)
        t = sim.time
        series = out / "series.csv"
        wall_rows = None
        self._check_targets()
        if self.append:
            # everything that can refuse comes before anything is changed
            rows = self._check_outputs(t)
            wall_rows = self._check_walls_csv(t)
        else:
            self._remove_stale()
        from .assemble import scenario_toml

        (out / "scenario.toml").write_text(scenario_toml(sim.scenario))
        if self.append:
            with open(series, "w", newline="") as fh:
                csv.writer(fh).writerows(rows)
            self.fh = open(series, "a", newline="")
            self.writer = csv.writer(self.fh)
        else:
            self.fh = open(series, "w", newline="")
            self.writer = csv.writer(self.fh)
            self.writer.writerow(self.columns)
            _write_row(self.writer, self.fh, self.first, self.columns)
        self.h5 = self.vtk = self.geometry = self.walls_fh = self.contacts_vtk = None
        if sim.scenario.data.get("walls"):
            self._open_walls(t, wall_rows)
        if "h5md" in self.formats:
            from .writers import H5MDWriter

            self.h5 = H5MDWriter(
                out / "trajectory.h5",
                sim.scenario["domain"],
                sim.output_fields(),
                append=self.append,
                n_max=self.n_max,
                names=sim.materials,
                units=sim.scenario["run"].get("units"),
                contacts=self.contacts,
                physics=sim.physics,
            )
            if self.append:
                self.h5.truncate_after(t)
        if "vtk" in self.formats:
            from .writers import VTKWriter

            self.vtk = VTKWriter(out, sim.scenario["domain"], append=self.append)
            if "fluid" in sim.scenario.data:
                from .writers import write_flow

                write_flow(out / "flow", sim.scenario["domain"], sim.flow_at)
            if self.contacts:
                from .writers import ContactsWriter

                self.contacts_vtk = ContactsWriter(out, append=self.append)
                if self.append:
                    self.contacts_vtk.truncate_after(t)
            from .plots import write_view

            write_view(out)  # the ParaView state: pvpython view.py
            if self.append:
                self.vtk.truncate_after(t)
            if sim.scenario.data.get("walls"):
                from .writers import GeometryWriter

                self.geometry = GeometryWriter(out, sim.walls_moving, append=self.append)
                if self.append:
                    self.geometry.truncate_after(t)
        if not self.append:
            self._frame()
            if self.h5 is not None:
                self.h5.record(sim.counters()["steps"], self.first)

    #: The files a run writes in its directory (each, where it is there, a regular file).
    TARGETS = (
        "scenario.toml", "series.csv", "final.csv", "summary.json", "checkpoint.bin", "walls.csv", "trajectory.h5",
        "particles.pvd", "contacts.pvd", "geometry.pvd", "geometry.vtp", "box.vtr", "view.py",
        "energy.png", "temperature.png", "snapshot.png",
    )  # fmt: skip

    def _check_targets(self):
        """Refuses (ScenarioError, one line, before anything is changed) a directory, FIFO,
        device or socket where the run writes one of its files: its write would fail halfway
        or, into a FIFO, wait for a reader for ever."""
        import stat

        from .scenario import ScenarioError

        for name in self.TARGETS:
            try:
                mode = os.stat(self.out / name).st_mode  # (a link: what it points to)
            except FileNotFoundError:
                if os.path.islink(self.out / name):
                    raise ScenarioError(
                        f"--out {self.out}: {name} is a link to nothing; remove it (the run writes its {name} there)"
                    ) from None
                continue
            except OSError as e:
                raise ScenarioError(f"--out {self.out}: cannot read {name} ({e.strerror})") from None
            if not stat.S_ISREG(mode):
                kind = "directory" if stat.S_ISDIR(mode) else "FIFO" if stat.S_ISFIFO(mode) else "device or socket"
                raise ScenarioError(f"--out {self.out}: {name} is a {kind}, not a file; remove it (the run writes its {name} there)")

    # -- walls.csv: per record and wall, the mean force and torque over the interval -------
    WALLS_COLUMNS = ("time", "wall", "fx", "fy", "fz", "tx", "ty", "tz")

    def _check_walls_csv(self, t: float):
        """walls.csv's rows up to ``t`` (a resume rewrites it with them); None without walls."""

        if not self.sim.scenario.data.get("walls"):
            return None
        return _rows_up_to(self.out / "walls.csv", self.WALLS_COLUMNS, t)

    def _open_walls(self, t: float, rows):
        p = self.out / "walls.csv"
        with open(p, "w", newline="") as fh:
            csv.writer(fh).writerows(rows or [self.WALLS_COLUMNS])
        self.walls_fh = open(p, "a", newline="")
        self.walls_writer = csv.writer(self.walls_fh)
        self.last_load = (t, self.sim.wall_load)

    def _walls_row(self):
        """Appends one row per wall: the change of its cumulative impulse and angular impulse
        since the last record, over the time since."""
        t0, l0 = self.last_load
        t, load = self.sim.time, self.sim.wall_load
        if t > t0:
            mean = (load - l0) / (t - t0)
            for k, row in enumerate(mean):
                self.walls_writer.writerow([repr(t), k] + [repr(float(x)) for x in row])
            self.walls_fh.flush()
        self.last_load = (t, load)

    def _check_outputs(self, t: float) -> list:
        """Reads what a resume appends to (series.csv, the trajectory's files); raises
        ScenarioError, one line, when one is damaged or foreign, before anything is changed.
        Returns series.csv's rows up to ``t``."""
        from .scenario import ScenarioError

        out = self.out
        kept = _rows_up_to(out / "series.csv", self.columns, t, self.sim.scenario["run"]["record_every"])
        if "vtk" in self.formats:
            import xml.etree.ElementTree as ET

            from .records import read_file, why_unreadable

            for name in ("particles.pvd", "contacts.pvd", "geometry.pvd"):
                if (out / name).exists():
                    try:
                        ET.fromstring(read_file(out / name))
                    except OSError as e:
                        raise ScenarioError(f"resume: cannot read {out}/{name} ({why_unreadable(e)})") from None
                    except ET.ParseError:
                        raise ScenarioError(f"resume: {out}/{name} is damaged (not XML)") from None
        if "h5md" in self.formats and (out / "trajectory.h5").exists():
            from .writers import check_readable

            try:
                times = check_readable(out / "trajectory.h5", upto=t)
            except OSError as e:
                raise ScenarioError(f"resume: {e}") from None
            every = self.output.get("every", self.sim.scenario["run"]["record_every"])
            have = int(sum(1 for x in times if x <= t * (1 + 1e-12)))
            if have < min(int(t / every * (1 + 1e-9)) + 1, 10**9):
                raise ScenarioError(
                    f"resume: {out / 'trajectory.h5'} holds {have} frames up to t = {t:.6g}, not one every {every:g} from 0: damaged"
                )
        return kept

    def _remove_stale(self):
        """A fresh run into a directory of an earlier one: the earlier run's outputs of formats
        this run does not write go, so that nothing in the directory is from another run."""
        import shutil

        out = self.out
        stale = {
            "h5md": ["trajectory.h5"],
            "vtk": ["particles.pvd", "box.vtr", "flow.vti", "vtk", "view.py", "render.png"],
            "plots": ["energy.png", "temperature.png", "snapshot.png", "movie.gif"],
        }
        gone = [name for fmt, names in stale.items() if fmt not in self.formats for name in names]
        gone += ["geometry.vtp", "geometry.pvd"]  # this run writes its own (or has no walls)
        gone.append("contacts.pvd")  # this run writes its own (or none)
        # `partflow export`'s files, made from the earlier run's outputs (export.FORMATS' names,
        # tested; not imported: it loads numpy, which a run without arrays does not)
        gone += list(EXPORTED)
        if not self.sim.scenario.data.get("walls"):
            gone.append("walls.csv")
        if "vtk" in self.formats:
            gone.append("vtk")  # its frames: this run writes its own from frame 0
        for name in gone:
            p = out / name
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()

    def _frame(self):
        sim = self.sim
        step = sim.counters()["steps"]
        fields = sim.output_fields() if self.h5 is not None or self.vtk is not None else {}
        if self.h5 is not None:
            self.h5.frame(step, sim.time, fields)
        if self.vtk is not None:
            self.vtk.frame(sim.time, fields, sim.contact_counts())
        if self.geometry is not None:
            self.geometry.frame(sim.time, sim.wall_surfaces())
        if self.contacts and (self.h5 is not None or self.contacts_vtk is not None):
            from .writers import contact_lines

            c = sim.contacts()
            lines = contact_lines(c, fields.get("position", sim.position), fields.get("id", sim.id), sim.scenario["domain"])
            if self.h5 is not None:
                self.h5.contacts(step, sim.time, c, lines)
            if self.contacts_vtk is not None:
                self.contacts_vtk.frame(sim.time, c, lines, particles=len(fields["radius"]))

    def _close(self):
        self.fh.close()
        if self.walls_fh is not None:
            self.walls_fh.close()
        for w in (self.h5, self.vtk):
            if w is not None:
                w.close()

    def checkpoint(self):
        from .records import digest as _digest

        sim = self.sim
        header = {
            "format": 1,
            "partflow": __version__,
            "time": sim.time,
            "steps": sim.counters()["steps"],
            "wall_time": sim.wall_time,
            "scenario_digest": _digest(sim.scenario),
            "inserted": self.inserted,
            "files": self.files,
        }
        write_checkpoint(self.out / "checkpoint.bin", header, sim)

    def _pour(self, k: int):
        """Inserts what source k owes by now, as many as fit without overlap (the rest waits
        for the next batch, as LAMMPS's fix pour does)."""
        import numpy as np

        from . import assemble
        from .assemble import masses

        sim, src = self.sim, self.sources[k]
        due = min(src["count"], int(math.floor(src["rate"] * (sim.time - src["start"]) * (1 + 1e-12)))) - self.inserted[k]
        if due <= 0:
            return
        batch = sum(self.inserted) + 1000 * k
        while due > 0:
            try:
                pos, r, vel = assemble.place_source(sim.scenario, k, 1_000_000 + batch, due, sim.position, sim.radius)
                break
            except ValueError:
                due //= 2
        if due <= 0:
            return
        material = np.full(len(r), assemble.material_index(sim.scenario, src), dtype=np.uint16)
        sim.add_particles(pos, vel, r, masses(src, r), material, **assemble.group_fields(src, len(r), set(sim.physics)))
        sim.n = len(sim.radius)
        self.inserted[k] += due

    def _look_up(self, next_ck: float, ck_every: float) -> float:
        """Between steps: a pending signal writes a checkpoint and stops the run; a due
        checkpoint is written. Returns the next checkpoint time."""
        from .records import Interrupted

        t = self.sim.time
        if self.stop_signal is not None:
            if self.out is not None:
                self.sim.write_final(self.out / "final.csv")  # the state at that time
            self.checkpoint()
            raise Interrupted(self.stop_signal, t)
        if t >= next_ck:
            self.checkpoint()
            next_ck = (math.floor(t / ck_every) + 1) * ck_every
        return next_ck

    # -- loop ---------------------------------------------------------------------------
    def run(self) -> list[dict]:
        """Runs to the end time; returns the records (dicts of the series columns) made."""
        from .records import write_row as _write_row

        sim = self.sim
        t_end = self.t_end
        every = sim.scenario["run"]["record_every"]
        frame_every = self.output.get("every", every)
        ck_every = self.output.get("checkpoint_every", math.inf) if self.out is not None else math.inf
        records = _times(every, t_end, sim.time)
        frames = _times(frame_every, t_end, sim.time) if self.formats & {"h5md", "vtk"} else []
        pours: dict[float, list[int]] = {}
        for k, src in enumerate(self.sources):
            # batches every interval after start, up to stop (times relative to start)
            span = min(src["stop"], t_end) - src["start"]
            if span > 0:
                for t in _times(src["interval"], span, sim.time - src["start"]):
                    pours.setdefault(src["start"] + t, []).append(k)
        targets, rec_set, frame_set = _merge(records, frames, 1e-12 * t_end)
        targets, _, pour_set = _merge(targets, list(pours), 1e-12 * t_end)
        pour_at = {}
        for t, ks in pours.items():
            # the nearest target (sorted): a bisection, not a scan per pour time
            k = bisect.bisect_left(targets, t)
            near = min(targets[max(k - 1, 0) : k + 1], key=lambda x: abs(x - t))
            pour_at.setdefault(near, []).extend(ks)
        rows = [] if self.append else [self.first]
        next_ck = (math.floor(sim.time / ck_every) + 1) * ck_every if math.isfinite(ck_every) else math.inf
        if self.out is not None:
            self._open()
        old = {}
        if self.out is not None:

            def handler(signum, frame):
                self.stop_signal = signum

            for s in (signal.SIGINT, signal.SIGTERM):
                try:
                    old[s] = signal.signal(s, handler)
                except ValueError:  # not the main thread: no signal handling
                    pass
        bar = _Progress(sim, t_end) if self.progress else None
        # matplotlib takes ~1 s to import and set up its fonts: do it while the core
        # simulates (the core releases the GIL), not after. Not a daemon, and joined however
        # the run ends: a daemon thread still laying out glyphs when an interrupted run's
        # interpreter finalized crashed it (SIGSEGV in ft2font, 1 in ~100 early SIGINTs)
        warm = None
        if self.out is not None and "plots" in self.formats:
            from .plots import warm_up

            warm = threading.Thread(target=warm_up, name="partflow-plot-warm-up")
            warm.start()
        chunk = 8
        try:
            for target in targets:
                while sim.time < target:
                    w0 = _time.perf_counter()
                    try:
                        sim.advance_steps(target, chunk)
                    finally:
                        dt_wall = _time.perf_counter() - w0
                        sim.wall_time += dt_wall
                    chunk = int(min(max(chunk * 0.25 / max(dt_wall, 1e-6), 1), 100000))
                    if sim.time < target:
                        next_ck = self._look_up(next_ck, ck_every)
                    if bar:
                        bar.update()
                for k in pour_at.get(target, ()):
                    self._pour(k)
                # what belongs to this time is written before any checkpoint of it, so a
                # resumed run (which keeps rows up to the checkpoint time) loses none
                if target in rec_set:
                    r = self._with_extras(sim.record())
                    rows.append(r)
                    if self.out is not None:
                        _write_row(self.writer, self.fh, r, self.columns)
                        if self.walls_fh is not None:
                            self._walls_row()
                        if self.h5 is not None:
                            self.h5.record(sim.counters()["steps"], r)
                    if self.on_record is not None:
                        self.on_record(r)
                if target in frame_set and self.out is not None:
                    self._frame()
                if target < t_end:
                    next_ck = self._look_up(next_ck, ck_every)
            if self.out is not None:
                sim.write_final(self.out / "final.csv")
                if sim.scenario.data.get("walls"):
                    # the walls as they end (the snapshot draws them), whatever the formats
                    from .writers import write_vtp

                    write_vtp(self.out / "geometry.vtp", *sim.wall_surfaces())
                self.checkpoint()
        finally:
            if bar:
                bar.close()
            for s, h in old.items():
                signal.signal(s, h)
            if self.out is not None:
                self._close()
            if warm is not None:
                warm.join()
        if self.out is not None and "plots" in self.formats:
            from .plots import plot_dir

            plot_dir(self.out)
        return rows
