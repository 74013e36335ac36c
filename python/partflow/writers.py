"""Trajectory writers: H5MD (``trajectory.h5``) and a ParaView series (``particles.pvd``).

Both append frame by frame and can be cut back to a time (``truncate_after``) so that a
resumed run continues them without duplicates.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from . import __version__
from .records import FIELDS, PHYSICS, UNITS, h5md_observables

#: The fields a frame holds as time series (``particles/all/<name>/{value, step, time}``):
#: those the core declares as outputs that change with time; the other output fields are
#: written once per particle (``radius``, ``mass``; ``material`` as H5MD's ``species``); a
#: run holds those of rotation (``angular_velocity``, ``inertia_factor``) only with it on.
VARYING = tuple(f["name"] for f in FIELDS if f["output"] and f["varies"])
PER_PARTICLE = tuple(f["name"] for f in FIELDS if f["output"] and not f["varies"] and f["name"] not in ("id", "material"))
#: Every field's unit, from its declaration.
FIELD_UNITS = {f["name"]: f["unit"] for f in FIELDS}
#: The units H5MD's attributes take, in UDUNITS form.
_UDUNITS = {"J": "kg m2 s-2"}


#: The HDF5 writers whose writes failed in this process, each with the error (and so the
#: h5py objects of the failed write): kept alive, as freeing any of them makes h5py print
#: HDF5's flush errors and HDF5 crash at exit (a file in SWMR mode; h5py 3, HDF5 1.14). The
#: CLI then exits without the interpreter's clean-up.
FAILED_H5: list = []


def _h5_guarded(method):
    """A write of :class:`H5MDWriter` that fails (a full disk, a file size limit) raises one
    OSError naming the file and the reason instead of h5py's errors; the writer then refuses
    every later write and is not closed (see :data:`FAILED_H5`)."""
    import functools
    import re

    @functools.wraps(method)
    def guarded(self, *args, **kwargs):
        if self.failed:
            raise OSError(0, f"{self.path.name}: an earlier write failed")
        try:
            return method(self, *args, **kwargs)
        except (RuntimeError, OSError) as e:
            m = re.search(r"error message = '([^']*)'", str(e))
            why = m.group(1) if m else (str(e).splitlines()[0][:120] if str(e) else type(e).__name__)
            self.failed = True
            FAILED_H5.append((self, e))
            raise OSError(getattr(e, "errno", 0) or 0, f"{self.path.name}: write failed ({why})") from None

    return guarded


class H5MDWriter:
    """``trajectory.h5`` in the H5MD 1.1 layout: ``/h5md`` metadata, ``particles/all/``
    the time-varying output fields (:data:`VARYING` the run holds: ``position``, ``velocity``
    and, with rotation, ``angular_velocity``, ``value
    [frames, n, 3]``, ``step``, ``time``), the others per particle (``radius`` and ``mass``
    ``[n]``), ``species`` ``[n]`` (the material index, −1 for a particle not yet
    poured; the names in its ``names`` attribute), the ``box`` (``edges`` time-dependent,
    ``{value [frames, 3], step, time}``, as MDAnalysis's reader requires; ``offset``), and
    ``observables/<name>/{value, step, time}`` every record. With ``units`` ("si") every
    dataset carries its ``unit`` attribute. Chunked and resizable; opened in SWMR mode so
    readers can follow a running simulation."""

    def __init__(
        self,
        path: Path,
        domain: dict,
        fields: dict,
        append: bool = False,
        n_max: int | None = None,
        names=("default",),
        units: str | None = None,
        contacts: bool = False,
        physics: tuple[str, ...] | None = None,
    ):
        """``fields``: the particles' output fields by name (at least ``radius`` and the
        per-particle ones; ``material`` optional; ``angular_velocity`` with rotation, which
        also adds its observables). ``contacts``: keep a ``contacts`` group
        (:func:`h5_contacts_open`)."""
        import h5py

        self.observables = h5md_observables(physics if physics is not None else ("rotation",) if "angular_velocity" in fields else ())
        varying = tuple(x for x in VARYING if x in fields)
        per_particle = tuple(x for x in PER_PARTICLE if x in fields)
        observables = self.observables

        self.path = Path(path)
        self.edges = np.subtract(domain["upper"], domain["lower"]).astype(float)
        self._handles: dict = {}
        if append and self.path.exists():
            try:
                self.f = h5py.File(self.path, "r+", libver="latest")
            except OSError:
                # a run killed while writing leaves the file marked open for (SWMR) writing
                # and h5py refuses to open it again: copy what it holds into a clean file
                repair(self.path)
                self.f = h5py.File(self.path, "r+", libver="latest")
        else:
            self.f = f = h5py.File(self.path, "w", libver="latest")
            h = f.create_group("h5md")
            h.attrs["version"] = np.array([1, 1], dtype=np.int32)
            h.create_group("author").attrs["name"] = "partflow user"
            c = h.create_group("creator")
            c.attrs["name"] = "partflow"
            c.attrs["version"] = __version__
            a = f.create_group("particles/all")
            box = a.create_group("box")
            box.attrs["dimension"] = np.int32(3)
            box.attrs["boundary"] = np.array([b"periodic" if p else b"none" for p in domain["periodic"]], dtype="S8")
            e = box.create_group("edges")
            e.create_dataset("value", shape=(0, 3), maxshape=(None, 3), dtype="f8", chunks=(256, 3))
            e.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(256,))
            e.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(256,))
            box.create_dataset("offset", data=np.asarray(domain["lower"], dtype=float))
            # with a pour the particle count grows: rows of particles not yet inserted are NaN
            k = len(fields["radius"])
            n = max(n_max or 0, k)
            width = {f["name"]: f["width"] for f in FIELDS}
            for name in varying:
                w = width[name]
                g = a.create_group(name)
                g.create_dataset("value", shape=(0, n, w), maxshape=(None, n, w), dtype="f8", chunks=(1, n, w))
                g.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(256,))
                g.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(256,))
            for name in per_particle:
                full = np.full(n, np.nan)
                full[:k] = fields[name]
                a.create_dataset(name, data=full)
            species = np.full(n, -1, dtype=np.int32)
            species[:k] = fields["material"] if fields.get("material") is not None else np.zeros(k)
            a.create_dataset("species", data=species)
            a["species"].attrs["names"] = np.array([x.encode() for x in names], dtype=h5py.string_dtype())
            for name in observables:
                g = f.create_group(f"observables/{name}")
                g.create_dataset("value", shape=(0,), maxshape=(None,), dtype="f8", chunks=(256,))
                g.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(256,))
                g.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(256,))
            if units == "si":
                # every unit from the core's declarations of the fields and columns
                unit = lambda u: _UDUNITS.get(u, u)
                for path, u in (
                    *((f"particles/all/{name}/value", FIELD_UNITS[name]) for name in varying),
                    *((f"particles/all/{name}/time", "s") for name in varying),
                    ("particles/all/box/edges/value", "m"),
                    ("particles/all/box/edges/time", "s"),
                    ("particles/all/box/offset", "m"),
                    *((f"particles/all/{name}", FIELD_UNITS[name]) for name in per_particle),
                ):
                    f[path].attrs["unit"] = unit(u)
                for name in observables:
                    if UNITS[name]:
                        f[f"observables/{name}/value"].attrs["unit"] = unit(UNITS[name])
                    f[f"observables/{name}/time"].attrs["unit"] = "s"
            if contacts:
                h5_contacts_open(f, units)
        if contacts and "contacts" not in self.f:
            h5_contacts_open(self.f, units)  # (a resumed file written without contacts)
        self.f.swmr_mode = True

    failed = False

    @_h5_guarded
    def contacts(self, step: int, time: float, c: dict, lines: dict) -> None:
        """One frame's contacts (:func:`h5_contacts_append`)."""
        h5_contacts_append(self.f, step, time, c, lines)

    def _append(self, path: str, step, time, value):
        # (the datasets' targets are kept: h5py's lookup by path and its properties cost more
        # than the write; a run's observables make 39 appends a record)
        g = self._handles.get(path)
        if g is None:
            g = self._handles[path] = tuple(h5_target(self.f[f"{path}/{name}"]) for name in ("value", "step", "time"))
        for target, v in zip(g, (value, step, time)):
            h5_append(target, v)
            target[0].flush()

    @_h5_guarded
    def frame(self, step: int, time: float, fields: dict):
        """One frame of the particles' output fields (by name; ``id`` ``[k]``, ascending, are
        the rows the particles go in, default 0..k): rows of particles not poured yet, or
        removed by an outlet, are NaN."""
        a = self.f["particles/all"]
        n = a["position/value"].shape[1]
        k = len(fields["radius"])
        ids = np.arange(k) if fields.get("id") is None else np.asarray(fields["id"], dtype=np.int64)
        if k and ids[-1] >= n:
            raise ValueError(f"trajectory.h5 holds {n} particles, the run has particle {ids[-1]}")

        def rows(x):
            if k == n:
                return x
            full = np.full((n,) + np.shape(x)[1:], np.nan)
            full[ids] = x
            return full

        for name in VARYING:
            if name in a and name in fields:  # (a file of an older partflow, resumed, lacks a newer field)
                self._append(f"particles/all/{name}", step, time, rows(fields[name]))
        if self._box_in_time():
            self._append("particles/all/box/edges", step, time, self.edges)
        if k and np.isnan(a["radius"][ids[-1]]):
            new = np.isnan(a["radius"][:][ids])
            for name in PER_PARTICLE:
                if name in a and name in fields:
                    a[name][ids[new]] = np.asarray(fields[name])[new]
            if fields.get("material") is not None and "species" in a:
                a["species"][ids[new]] = np.asarray(fields["material"])[new]
        self.f.flush()

    def _box_in_time(self) -> bool:
        """(files of partflow 0.1.0 before 2026-12-16 hold fixed edges; a resume keeps them)"""
        import h5py

        return isinstance(self.f["particles/all/box/edges"], h5py.Group)

    @_h5_guarded
    def record(self, step: int, r: dict):
        for name in h5md_observables(PHYSICS):
            if f"observables/{name}" not in self.f:
                continue  # (a file of an older partflow, resumed)
            self._append(f"observables/{name}", step, r["time"], float(r[name]))
        self.f.flush()

    @_h5_guarded
    def truncate_after(self, t: float):
        groups = [
            *[self.f[f"particles/all/{n}"] for n in VARYING if f"particles/all/{n}" in self.f],
            *[self.f[f"observables/{n}"] for n in h5md_observables(PHYSICS) if f"observables/{n}" in self.f],
        ]
        if self._box_in_time():
            groups.append(self.f["particles/all/box/edges"])
        if "contacts" in self.f:
            h5_contacts_truncate(self.f, t)
        for grp in groups:
            keep = int(np.searchsorted(grp["time"][:], t * (1 + 1e-12), side="right"))
            for name in ("value", "step", "time"):
                grp[name].resize(keep, axis=0)
        self.f.flush()

    def close(self):
        if not self.failed:
            self._handles.clear()
            self.f.close()


def check_length(path: Path) -> None:
    """Raises OSError (one line) when the HDF5 file ``path`` is shorter than its superblock's
    end-of-file address says (a copy or a disk cut it short): HDF5's SWMR reader retries such
    reads for minutes instead of failing. Files that are not HDF5 pass (h5py reports them)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
        size = os.path.getsize(path)
    except OSError:
        return
    if len(head) < 12 or head[:8] != b"\x89HDF\r\n\x1a\n" or head[8] not in (2, 3):
        return  # (superblocks 0 and 1 lay out differently; partflow writes 3)
    o = head[9]
    if o not in (4, 8) or len(head) < 12 + 3 * o:
        return
    eof = int.from_bytes(head[12 + 2 * o : 12 + 3 * o], "little")
    if eof > size:
        raise OSError(f"{path} is cut short ({size:,} of its {eof:,} bytes): damaged")


def _swmr_attempts(fapl, attempts: int) -> None:
    """Bounds the metadata read attempts of a SWMR reader (HDF5 retries a bad checksum up to
    100 times, with waits that add up to minutes): h5py does not wrap the call, so it goes to
    the HDF5 library h5py loaded; nothing happens where it cannot be found."""
    import ctypes
    import re

    try:
        with open("/proc/self/maps") as fh:
            libs = set(re.findall(r"(/\S*libhdf5[-.][^/\s]*)$", fh.read(), re.M))
        lib = next(x for x in sorted(libs) if "hdf5_hl" not in x)
        f = ctypes.CDLL(lib).H5Pset_metadata_read_attempts
        f.argtypes, f.restype = [ctypes.c_int64, ctypes.c_uint], ctypes.c_int
        f(fapl.id, attempts)
    except (OSError, StopIteration, AttributeError):
        pass


def open_h5(path: Path):
    """``path`` (an H5MD trajectory) opened for reading, as an ``h5py.File``; OSError (one
    line) for what is not a regular file, a file cut short and one HDF5 cannot read. A file
    closed cleanly opens without SWMR (a damaged checksum then fails at once; SWMR's reader
    retries it for minutes); one a killed run left marked as open opens as a SWMR reader, its
    retries bounded. The callers hold the run directory's lock: no writer is running."""
    import stat

    import h5py

    path = Path(path)
    if not stat.S_ISREG(os.stat(path).st_mode):
        raise OSError(f"{path} is not a regular file (a directory, FIFO or device)")
    check_length(path)
    with open(path, "rb") as fh:
        head = fh.read(12)
    clean = len(head) == 12 and head[8] in (2, 3) and head[11] == 0  # (superblock 2/3: its flags)
    try:
        if clean or head[:8] != b"\x89HDF\r\n\x1a\n":
            return h5py.File(path, "r")
        fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
        fapl.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
        _swmr_attempts(fapl, 2)
        return h5py.File(h5py.h5f.open(bytes(path), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ, fapl=fapl))
    except (OSError, ValueError, RuntimeError, KeyError) as e:
        raise OSError(f"{path} is damaged ({str(e).splitlines()[0][:120] if str(e) else type(e).__name__})") from None


def check_layout(f, path, upto: float | None = None) -> int:
    """Raises OSError (one line) unless the open H5MD file ``f`` holds partflow's layout with
    datasets that agree: ``position`` and ``velocity`` (and ``angular_velocity`` where there)
    of one shape ``[frames, n, 3]``, as many steps and times as frames, times finite and
    increasing, ``radius``, ``mass`` (and ``species``, ``charge``, ``inertia_factor`` where
    there) one number per particle. Returns the number of frames.

    ``upto`` (a resume from a checkpoint at that time): only the frames up to it must agree,
    each dataset holding all of them; a run killed while writing a frame after its last
    checkpoint leaves that frame in some datasets and not yet in others (9 velocities, 8
    times), which the resume cuts away. Returns the number of those frames."""

    def bad(why):
        return OSError(f"{path} is damaged or not partflow's ({why})")

    try:
        a = f["particles/all"]
        shape = None
        for name in VARYING:
            if name not in a:
                if name in ("position", "velocity"):
                    raise bad(f"no particles/all/{name}")
                continue
            g = a[name]
            v, st, t = g["value"], g["step"], g["time"]
            if v.ndim != 3 or v.shape[2] != 3 or v.dtype.kind != "f":
                raise bad(f"{name}/value is {v.dtype} {v.shape}, not [frames, n, 3] numbers")
            if st.ndim != 1 or t.ndim != 1 or st.dtype.kind not in "iu" or t.dtype.kind != "f":
                raise bad(f"{name}: {v.shape[0]} frames, {t.shape} times, {st.shape} steps")
            times = t[()]
            if upto is None:
                if shape is not None and v.shape != shape:
                    raise bad(f"{name}/value is {v.shape}, position/value {shape}")
                if st.shape != (v.shape[0],) or t.shape != (v.shape[0],):
                    raise bad(f"{name}: {v.shape[0]} frames, {t.shape} times, {st.shape} steps")
            else:
                # the frames up to the checkpoint (as the resume's truncation counts them), in
                # every dataset
                k = int(np.searchsorted(times, upto * (1 + 1e-12), side="right")) if np.all(np.diff(times) >= 0) else len(times)
                if shape is not None and (v.shape[1:] != shape[1:] or k != shape[0]):
                    raise bad(f"{name}: {k} frames up to t = {upto:.6g}, position {shape[0]}")
                if v.shape[0] < k or st.shape[0] < k:
                    raise bad(f"{name}: {v.shape[0]} frames, {t.shape} times, {st.shape} steps")
                times = times[:k]
            shape = (len(times), *v.shape[1:]) if upto is not None else v.shape
            if not np.isfinite(times).all() or np.any(np.diff(times) < 0):
                raise bad(f"{name}/time is not finite and in order")
        for name in (*PER_PARTICLE, "species"):
            if name in a:
                d = a[name]
                if d.shape != (shape[1],) or d.dtype.kind not in "fiu":
                    raise bad(f"{name} is {d.dtype} {d.shape}, not one number for each of {shape[1]} particles")
    except KeyError as e:
        raise bad(str(e).strip("'\"")[:100]) from None
    except (RuntimeError, ValueError, TypeError) as e:
        raise bad(str(e).splitlines()[0][:100] if str(e) else type(e).__name__) from None
    return shape[0]


def repair(path: Path) -> None:
    """Rewrites an H5MD file that a killed run left marked as open for writing: reads it as a
    SWMR reader may, copies every group, dataset and attribute into a new file and renames it
    over the old one. Raises OSError (one line) when even that cannot read it."""
    import h5py

    path = Path(path)
    tmp = path.with_name(path.name + ".repair")
    try:
        with open_h5(path) as src, h5py.File(tmp, "w", libver="latest") as dst:
            for k, v in src.attrs.items():
                dst.attrs[k] = v
            for name in src:
                src.copy(src[name], dst, name=name)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    except (KeyError, RuntimeError, ValueError) as e:
        tmp.unlink(missing_ok=True)
        raise OSError(f"{path} is damaged beyond repair ({str(e).splitlines()[0][:120]})") from None
    os.replace(tmp, path)


def check_readable(path: Path, upto: float | None = None):
    """Raises OSError (one line) unless ``path`` opens (:func:`open_h5`) with partflow's layout
    (:func:`check_layout`, its frames up to ``upto`` where given); returns its frames' times."""
    import h5py

    def touch(name, obj):
        # every object's metadata, every small dataset's values and every large one's chunk
        # index: what a resume's truncation and appends will read (and, as a SWMR writer,
        # retry for minutes where a checksum fails)
        if isinstance(obj, h5py.Dataset):
            if obj.size <= 1 << 20:
                obj[()]
            elif obj.chunks is not None:
                obj.id.get_num_chunks()

    with open_h5(path) as f:
        frames = check_layout(f, path, upto)
        try:
            f.visititems(touch)
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as e:
            raise OSError(f"{path} is damaged ({str(e).splitlines()[0][:120] if str(e) else type(e).__name__})") from None
        return f["particles/all/position/time"][()][:frames]


class _Series:
    """A ParaView collection (``.pvd``) of frames ``(time, file)``, rewritten atomically after
    each frame; ``truncate_after`` drops the frames after a time (a resume)."""

    frames: list[tuple[float, str]]
    out: Path
    pvd: Path

    def _start(self, out: Path, pvd: str, append: bool) -> None:
        """The series ``pvd`` in ``out`` with its frames in ``vtk/``: continued from the file
        when ``append`` (a resume), else empty."""
        self.out = Path(out)
        (self.out / "vtk").mkdir(parents=True, exist_ok=True)
        self.pvd = self.out / pvd
        self.frames = []
        if append and self.pvd.exists():
            self._read_pvd()

    def _read_pvd(self) -> None:
        root = ET.parse(self.pvd).getroot()
        self.frames = [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]

    def _write_pvd(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
        coll = ET.SubElement(root, "Collection")
        for t, f in self.frames:
            ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part="0", file=f)
        tmp = self.pvd.with_suffix(".pvd.tmp")
        ET.ElementTree(root).write(tmp, xml_declaration=True)
        os.replace(tmp, self.pvd)

    def truncate_after(self, t: float) -> None:
        keep = [(ft, f) for ft, f in self.frames if ft <= t * (1 + 1e-12)]
        for _, f in self.frames[len(keep) :]:
            (self.out / f).unlink(missing_ok=True)
        self.frames = keep
        if self.pvd.exists() or keep:
            self._write_pvd()


class VTKWriter(_Series):
    """A ParaView series: ``particles.pvd`` listing ``vtk/particles_NNNNNN.vtu`` (binary VTK XML)
    with a point array for every output field but ``id`` and ``position`` (the points), in the
    core's order: ``velocity`` (then ``speed``, its norm), ``radius``, ``mass``, ``material`` (the
    index into the scenario's materials); then ``contacts``; the domain as ``box.vtr`` (open it beside the
    series to see the walls)."""

    def __init__(self, out: Path, domain: dict, append: bool = False):
        from pyevtk.hl import gridToVTK

        self._start(out, "particles.pvd", append)
        lo, hi = domain["lower"], domain["upper"]
        gridToVTK(str(self.out / "box"), *(np.array([lo[a], hi[a]], dtype=float) for a in range(3)))

    def frame(self, time: float, fields: dict, contacts):
        """One frame of the particles' output fields (by name) and their contact counts."""
        if len(fields["radius"]) == 0:  # a pour not yet started: VTK has no empty point set
            return
        k = len(self.frames)
        name = f"vtk/particles_{k:06d}"
        data = {}
        for f in FIELDS:
            if f["output"] and f["name"] in fields and f["name"] not in ("id", "position"):
                dtype = np.int32 if f["kind"] in ("u16", "u64") else float
                data[f["name"]] = np.ascontiguousarray(fields[f["name"]], dtype=dtype)
                if f["name"] == "velocity":
                    # (the first scalar array: what ParaView colours by when it opens the series)
                    with np.errstate(all="ignore"):  # (a speed that overflows is inf in the file, not a warning)
                        data["speed"] = np.ascontiguousarray(np.linalg.norm(data["velocity"], axis=1))
        data["contacts"] = np.ascontiguousarray(contacts, dtype=np.int32)
        write_points_vtu(self.out / (name + ".vtu"), np.ascontiguousarray(fields["position"]), data)
        self.frames.append((time, name + ".vtu"))
        self._write_pvd()

    def close(self):
        pass


def write_flow(path: Path, domain: dict, flow_at, nodes: int = 24) -> None:
    """``path``.vti: the fluid's velocity [m/s] sampled on a grid of about ``nodes`` per axis
    over the box (``flow_at(points [k, 3]) -> [k, 3]``, the core's u(r)), for ParaView: the
    point array ``velocity`` and its magnitude ``speed``."""
    from pyevtk.hl import imageToVTK

    lo, hi = np.asarray(domain["lower"], dtype=float), np.asarray(domain["upper"], dtype=float)
    size = hi - lo
    counts = np.maximum(2, np.round(nodes * size / size.max()).astype(int))
    spacing = size / (counts - 1)
    axes = [lo[a] + spacing[a] * np.arange(counts[a]) for a in range(3)]
    # VTK orders points x fastest: Fortran order of an (nx, ny, nz) grid
    x, y, z = np.meshgrid(*axes, indexing="ij")
    pts = np.ascontiguousarray(np.stack([x.ravel(order="F"), y.ravel(order="F"), z.ravel(order="F")], axis=1))
    u = np.asarray(flow_at(pts), dtype=float)
    comp = [np.asfortranarray(u[:, c].reshape(tuple(counts), order="F")) for c in range(3)]
    speed = np.asfortranarray(np.linalg.norm(u, axis=1).reshape(tuple(counts), order="F"))
    imageToVTK(
        str(path), origin=tuple(map(float, lo)), spacing=tuple(map(float, spacing)), pointData={"velocity": tuple(comp), "speed": speed}
    )


_VTK_TYPES = {"float64": "Float64", "int32": "Int32", "uint8": "UInt8"}


def write_points_vtu(path: Path, points, data: dict) -> None:
    """Points (``[n, 3]``) as a VTK XML UnstructuredGrid of vertex cells, with point arrays
    ``data`` (name → ``[n]`` or ``[n, 3]``, float64 or int32), raw appended binary: the file
    pyevtk's ``pointsToVTK`` writes, byte for byte (tested), without its Python loop over
    every component of every vector (30 ms a frame of 2,500 spheres, 1.2 s at 10⁵)."""
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(p)
    cells = [
        ("connectivity", np.arange(n, dtype=np.int32)),
        ("offsets", np.arange(1, n + 1, dtype=np.int32)),
        ("types", np.ones(n, dtype=np.uint8)),  # VTK_VERTEX
    ]
    arrays = [np.ascontiguousarray(a) for a in data.values()]
    blocks = [p] + [a for _, a in cells] + arrays
    offsets = np.concatenate([[0], np.cumsum([8 + b.nbytes for b in blocks])])

    def entry(name, a, k):
        comps = 3 if a.ndim == 2 else 1
        t = _VTK_TYPES[a.dtype.name]
        return f'<DataArray Name="{name}" NumberOfComponents="{comps}" type="{t}" format="appended" offset="{offsets[k]}"/>\n'

    names = list(data)
    scalars = next((k for k, a in zip(names, arrays) if a.ndim == 1), None)
    vectors = next((k for k, a in zip(names, arrays) if a.ndim == 2), None)
    attrs = "".join(f' {kind}="{k}"' for kind, k in (("Scalars", scalars), ("Vectors", vectors)) if k)
    head = (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        f'<UnstructuredGrid>\n<Piece NumberOfPoints="{n}" NumberOfCells="{n}">\n<Points>\n'
        + entry("points", p, 0)
        + "</Points>\n<Cells>\n"
        + "".join(entry(name, a, 1 + k) for k, (name, a) in enumerate(cells))
        + f"</Cells>\n<PointData{attrs}>\n"
        + "".join(entry(name, a, 4 + k) for k, (name, a) in enumerate(zip(names, arrays)))
        + '</PointData>\n</Piece>\n</UnstructuredGrid>\n<AppendedData encoding="raw">\n_'
    )
    with open(path, "wb") as fh:
        fh.write(head.encode())
        for b in blocks:
            fh.write(np.uint64(b.nbytes).astype("<u8").tobytes())
            fh.write(b.astype(b.dtype.newbyteorder("<"), copy=False).tobytes())
        fh.write(b"\n</AppendedData>\n</VTKFile>")


def _ascii(a) -> str:
    """An array's numbers for an ASCII VTK DataArray: floats in their shortest round-trip form."""
    a = np.asarray(a)
    return " ".join(repr(float(x)) if a.dtype.kind == "f" else str(int(x)) for x in a.ravel())


def write_vtp(path: Path, vertices, triangles, wall) -> None:
    """The walls' surfaces as a VTK XML PolyData file (ASCII): triangles with a cell array
    ``wall`` (the index into ``[[walls]]``). Written to a temporary name, then renamed."""
    v = np.asarray(vertices, dtype=float).reshape(-1, 3)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    w = np.asarray(wall, dtype=np.int64)
    text = (
        '<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian">\n<PolyData>\n'
        f'<Piece NumberOfPoints="{len(v)}" NumberOfVerts="0" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="{len(t)}">\n'
        f'<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">{_ascii(v)}</DataArray></Points>\n'
        f'<Polys><DataArray type="Int64" Name="connectivity" format="ascii">{_ascii(t)}</DataArray>\n'
        f'<DataArray type="Int64" Name="offsets" format="ascii">{_ascii(np.arange(1, len(t) + 1) * 3)}</DataArray></Polys>\n'
        f'<CellData Scalars="wall"><DataArray type="Int32" Name="wall" format="ascii">{_ascii(w)}</DataArray></CellData>\n'
        "</Piece>\n</PolyData>\n</VTKFile>\n"
    )
    tmp = Path(str(path) + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class GeometryWriter(_Series):
    """The walls for ParaView: ``geometry.vtp`` when no wall surface moves (the run rewrites it
    at its end, whatever the formats); otherwise one ``vtk/geometry_NNNNNN.vtp`` per frame
    listed in ``geometry.pvd`` (open it beside ``particles.pvd``: the same times)."""

    def __init__(self, out: Path, moving: bool, append: bool = False):
        self.out, self.moving = Path(out), moving
        self.pvd = self.out / "geometry.pvd"
        self.frames: list[tuple[float, str]] = []
        if moving:
            (self.out / "vtk").mkdir(parents=True, exist_ok=True)
            if append and self.pvd.exists():
                self._read_pvd()
        self.written = False

    def frame(self, time: float, surfaces) -> None:
        if not self.moving:
            if not self.written:
                write_vtp(self.out / "geometry.vtp", *surfaces)
                self.written = True
            return
        name = f"vtk/geometry_{len(self.frames):06d}.vtp"
        write_vtp(self.out / name, *surfaces)
        self.frames.append((time, name))
        self._write_pvd()


def contact_lines(c: dict, position, ids, domain: dict) -> dict:
    """The contacts ``c`` (as ``Simulation.contacts()`` gives them) as segments for drawing:
    ``a``, ``b`` ``[k, 3]`` (a pair: centre to the partner's centre, its nearest image on
    periodic axes; a wall: centre to the contact point), and the contacts' particle ids
    (``i_id``, ``j_id``: the partner's id, −1 − feature for a wall)."""
    pos = np.asarray(position, dtype=float)
    i, j = np.asarray(c["i"], dtype=np.int64), np.asarray(c["j"], dtype=np.int64)
    a = pos[i]
    b = np.array(c["point"], dtype=float).reshape(-1, 3)
    pair = j >= 0
    if pair.any():
        d = pos[j[pair]] - a[pair]
        length = np.subtract(domain["upper"], domain["lower"])
        for ax in range(3):
            if domain["periodic"][ax]:
                d[:, ax] -= length[ax] * np.round(d[:, ax] / length[ax])
        b[pair] = a[pair] + d
    ids = np.asarray(ids, dtype=np.int64)
    j_id = np.where(pair, ids[np.where(pair, j, 0)], j)
    return {"a": a, "b": b, "i_id": ids[i], "j_id": j_id}


class ContactsWriter(_Series):
    """Force chains for ParaView: ``contacts.pvd`` listing ``vtk/contacts_NNNNNN.vtp`` (VTK XML
    PolyData, ASCII), one line per contact that carried an impulse in the frame's last step
    (centre to centre for a pair, centre to the contact point for a wall), with cell arrays
    ``force_normal`` [N], ``force_tangential`` [N] (magnitudes of the step's mean forces) and
    ``wall`` (1 for a wall contact). Open it beside ``particles.pvd`` (the same times)."""

    def __init__(self, out: Path, append: bool = False):
        self._start(out, "contacts.pvd", append)

    def frame(self, time: float, c: dict, lines: dict, particles: int = 1) -> None:
        """One frame's contacts; none written with no ``particles`` (as :class:`VTKWriter`
        writes no particle frame then: both series keep the same times)."""
        if particles == 0:
            return
        name = f"vtk/contacts_{len(self.frames):06d}.vtp"
        k = len(c["i"])
        pts = np.empty((2 * k, 3))
        pts[0::2], pts[1::2] = lines["a"], lines["b"]
        fn = np.asarray(c["force_normal"], dtype=float)
        ft = np.linalg.norm(np.asarray(c["force_tangential"], dtype=float).reshape(-1, 3), axis=1)
        wall = (np.asarray(c["j"]) < 0).astype(np.int32)
        text = (
            '<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian">\n<PolyData>\n'
            f'<Piece NumberOfPoints="{2 * k}" NumberOfVerts="0" NumberOfLines="{k}" NumberOfStrips="0" NumberOfPolys="0">\n'
            f'<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">{_ascii(pts)}</DataArray></Points>\n'
            f'<Lines><DataArray type="Int64" Name="connectivity" format="ascii">{_ascii(np.arange(2 * k))}</DataArray>\n'
            f'<DataArray type="Int64" Name="offsets" format="ascii">{_ascii(np.arange(1, k + 1) * 2)}</DataArray></Lines>\n'
            '<CellData Scalars="force_normal">'
            f'<DataArray type="Float64" Name="force_normal" format="ascii">{_ascii(fn)}</DataArray>\n'
            f'<DataArray type="Float64" Name="force_tangential" format="ascii">{_ascii(ft)}</DataArray>\n'
            f'<DataArray type="Int32" Name="wall" format="ascii">{_ascii(wall)}</DataArray></CellData>\n'
            "</Piece>\n</PolyData>\n</VTKFile>\n"
        )
        tmp = self.out / (name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, self.out / name)
        self.frames.append((time, name))
        self._write_pvd()

    def close(self) -> None:
        pass


#: The datasets of trajectory.h5's ``contacts`` group, concatenated over frames: name →
#: (columns, dtype, unit).
CONTACT_DATASETS = {
    "i": (None, "i8", None),
    "j": (None, "i8", None),
    "point": (3, "f8", "m"),
    "normal": (3, "f8", None),
    "force_normal": (None, "f8", "kg m s-2"),
    "force_tangential": (3, "f8", "kg m s-2"),
}


def h5_contacts_open(f, units: str | None) -> None:
    """Creates trajectory.h5's ``contacts`` group: per frame ``step``, ``time``, ``count``; the
    contacts of every frame concatenated in ``i``, ``j`` (particle ids; ``j`` = −1 − feature
    for a wall), ``point``, ``normal``, ``force_normal``, ``force_tangential`` (frame k's rows
    start at the sum of the counts before it)."""
    g = f.create_group("contacts")
    for name, dt in (("step", "i8"), ("time", "f8"), ("count", "i8")):
        g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dt, chunks=(256,))
    for name, (w, dt, unit) in CONTACT_DATASETS.items():
        shape = (0,) if w is None else (0, w)
        g.create_dataset(name, shape=shape, maxshape=(None,) + shape[1:], dtype=dt, chunks=(4096,) + shape[1:])
        if units == "si" and unit:
            g[name].attrs["unit"] = unit
    if units == "si":
        g["time"].attrs["unit"] = "s"


def h5_target(ds) -> tuple:
    """What :func:`h5_append` writes to: the extendible dataset ``ds``'s low-level id, dtype
    and row shape (``ds.shape[1:]``)."""
    return ds.id, ds.dtype, ds.shape[1:]


def h5_append(target, rows) -> None:
    """Appends ``rows`` (``[k, *row shape]``, or one row) along the first axis of the dataset
    ``target`` (:func:`h5_target`), through h5py's low-level calls: its slicing took two thirds
    of an append (280 µs against 95)."""
    from h5py import h5s

    did, dtype, rest = target
    rows = np.ascontiguousarray(rows, dtype=dtype).reshape((-1, *rest))
    n0 = did.shape[0]
    did.set_extent((n0 + len(rows), *rest))
    if len(rows):
        space = did.get_space()
        space.select_hyperslab((n0,) + (0,) * len(rest), rows.shape)
        did.write(h5s.create_simple(rows.shape), space, rows)


def h5_contacts_append(f, step: int, time: float, c: dict, lines: dict) -> None:
    """Appends one frame's contacts to trajectory.h5's ``contacts`` group."""
    g = f["contacts"]
    k = len(c["i"])
    values = {
        "i": lines["i_id"],
        "j": lines["j_id"],
        "point": c["point"],
        "normal": c["normal"],
        "force_normal": c["force_normal"],
        "force_tangential": c["force_tangential"],
    }
    for name, v in (("step", step), ("time", time), ("count", k), *values.items()):
        h5_append(h5_target(g[name]), v)
    f.flush()


def h5_contacts_truncate(f, t: float) -> None:
    """Drops the contact frames after time ``t`` (a resume)."""
    g = f["contacts"]
    keep = int(np.searchsorted(g["time"][:], t * (1 + 1e-12), side="right"))
    total = int(g["count"][:keep].sum())
    for name in ("step", "time", "count"):
        g[name].resize(keep, axis=0)
    for name in CONTACT_DATASETS:
        g[name].resize(total, axis=0)
