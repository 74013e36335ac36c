"""The ``partflow`` command line.

``partflow run [SCENARIO.toml] [--out DIR] [--set section.key=value ...] [--threads N]``
"""

from __future__ import annotations

import argparse
import os
import sys


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(prog="partflow", description="Particulate flows after Zohdi (Rust core).")
    p.add_argument("--version", action="version", version=f"partflow {__version__}")
    sub = p.add_subparsers(dest="verb", required=True)
    r = sub.add_parser("run", help="run a scenario (the built-in default without a file)")
    r.add_argument("scenario", nargs="?", help="scenario TOML file")
    r.add_argument("--out", default="partflow-out", help="output directory (default ./partflow-out)")
    r.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, e.g. contact.restitution=0.5",
    )
    r.add_argument("--threads", type=int, help="worker threads (sets RAYON_NUM_THREADS)")
    r.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    rs = sub.add_parser("resume", help="continue the run in DIR from its checkpoint, appending to its outputs")
    rs.add_argument("dir", help="run directory")
    rs.add_argument("--t-end", type=float, help="new end time (to go past the original t_end)")
    rs.add_argument("--threads", type=int, help="worker threads (sets RAYON_NUM_THREADS)")
    rs.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    pl = sub.add_parser("plot", help="energy.png, temperature.png, snapshot.png of a run directory")
    pl.add_argument("dir", help="run directory")
    pl.add_argument("--movie", action="store_true", help="also movie.gif from trajectory.h5")
    pl.add_argument("--render", action="store_true", help="also render.png: spheres at their radius in the box (pyvista or pvpython)")
    ex = sub.add_parser("export", help="the run's frames as extended XYZ, a LAMMPS dump or a LAMMPS data file (OVITO, VMD, LAMMPS)")
    ex.add_argument("dir", help="run directory")
    ex.add_argument("--format", required=True, help="xyz, lammps-dump or lammps-data (the last frame, atom_style sphere)")
    ex.add_argument("--out", help="file to write (default DIR/trajectory.xyz, DIR/trajectory.lammpsdump or DIR/final.data)")
    ex.add_argument("--no-time", action="store_true", help="lammps-dump without ITEM: TIME (for MDAnalysis 2.11, which does not read it)")
    inf = sub.add_parser("info", help="what ran in DIR, how long, how far it got, the energy ledger")
    inf.add_argument("dir", help="run directory")
    i = sub.add_parser("identify", help="find scenario parameters that reproduce a target series (genetic algorithm on Dask)")
    i.add_argument("problem", help="problem TOML file")
    i.add_argument("--out", default="partflow-identify", help="output directory (default ./partflow-identify)")
    i.add_argument("--scheduler", help="address of a running Dask scheduler (default: a local cluster)")
    i.add_argument("--workers", type=int, help="local cluster worker processes (default: the cores)")
    i.add_argument("--resume", action="store_true", help="continue the identification in --out")
    i.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    return p


#: The run-directory locks this command holds (released when it ends).
_HELD: list = []


class _Terminated(BaseException):
    """SIGTERM outside the run loop (which handles it itself)."""


def _terminate(signum, frame):
    raise _Terminated()


def main(argv: list[str] | None = None) -> int:
    import signal

    # (before anything else: SIGTERM's default would end the process without a word)
    try:
        old = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:  # (not the main thread: leave signals alone)
        old = None
    try:
        code = _main(argv)
        w = sys.modules.get("partflow.writers")
        if w is not None and w.FAILED_H5 and argv is None:
            # HDF5 crashes while exiting once a write to a file in SWMR mode has failed (a full
            # disk; h5py 3, HDF5 1.14): every other file is closed, so leave without its exit
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        return code
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stdout = open(os.devnull, "w")
        return 0
    except KeyboardInterrupt:
        # Ctrl-C outside the run loop (start-up, set-up, plotting): no traceback; what was
        # written stays (the loop itself checkpoints and exits 130 on its own)
        print("error: interrupted (before or after the run loop: nothing of the run is lost)", file=sys.stderr)
        return 130
    except _Terminated:
        print("error: terminated (before or after the run loop: nothing of the run is lost)", file=sys.stderr)
        return 143
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
        while _HELD:  # (a command's locks end with it)
            _HELD.pop().close()


def _main(argv: list[str] | None = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    if args.verb == "run":
        return _run(args)
    if args.verb == "identify":
        return _identify(args)
    if args.verb == "resume":
        return _run(args, resume=True)
    if args.verb == "plot":
        return _plot(args)
    if args.verb == "info":
        return _info(args)
    if args.verb == "export":
        return _export(args)
    return 2


def _fail(msg: str, code: int = 2) -> int:
    # (one line, whatever it quotes: a key or a name of the scenario may hold a line break)
    msg = msg.replace("\r", "\\r").replace("\n", "\\n")
    print(f"error: {msg}", file=sys.stderr)
    return code


def _run(args, resume: bool = False) -> int:
    most = max(256, 4 * (os.cpu_count() or 1))
    if args.threads is not None:
        if not 1 <= args.threads <= most:
            return _fail(f"--threads: must be in [1, {most}] (this machine has {os.cpu_count()} cores)")
        os.environ["RAYON_NUM_THREADS"] = str(args.threads)
    env = os.environ.get("RAYON_NUM_THREADS")
    if env is not None and env.strip() != "":
        # (the same bounds as --threads; rayon would take 10^6 and spawn them, or ignore junk)
        try:
            ok = 0 <= int(env) <= most  # (0: rayon's own choice, the cores)
        except ValueError:
            ok = False
        if not ok:
            return _fail(
                f"RAYON_NUM_THREADS={env[:20]!r}: must be a whole number in [0, {most}] (0: one per core; this machine has {os.cpu_count()})"
            )
    # the core (and its thread pool) loads only after RAYON_NUM_THREADS is final
    from .scenario import Scenario, ScenarioError
    from .simulation import Interrupted, Simulation, SimulationError, format_summary, write_summary

    out = args.dir if resume else args.out
    try:
        if resume:
            sim = Simulation.resume(out, args.t_end)
            sc = sim.scenario
        else:
            sc = Scenario.from_toml(args.scenario, args.overrides) if args.scenario else Scenario.default(args.overrides)
            sim = Simulation(sc)
    except ScenarioError as e:
        return _fail(str(e))
    try:
        os.makedirs(out, exist_ok=True)
        probe = os.path.join(out, ".partflow-write-test")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as e:
        return _fail(f"--out {out}: cannot write there ({e.strerror})")
    lock, why = _lock(out)
    if lock is None:
        return _fail(f"--out {out}: {why}")
    if not args.quiet:
        for note in sc.notes + sim.notes():
            print(f"note: {note}", file=sys.stderr)
        what = f"resuming at t = {sim.time:.6g}" if resume else f"{sim.n} particles"
        print(f"partflow: {what}, t_end = {sc['run']['t_end']:g}, output in {out}")
    code = 0
    try:
        # (the runner itself: no series arrays, so a run without array outputs never loads numpy)
        from .runner import Runner

        Runner(sim, out, progress=not args.quiet and sys.stdout.isatty(), append=resume).run()
    except ScenarioError as e:  # a damaged output refused before anything was changed
        return _fail(str(e))
    except SimulationError as e:
        code = _fail(str(e) + "; outputs so far kept", 1)
    except Interrupted as e:
        code = _fail(f"{e}; checkpoint written, continue with: partflow resume {out}", 128 + e.signum)
    except OSError as e:  # (a full disk mid-run: the run failed, its input was fine)
        code = _fail(f"--out {out}: {e.strerror or e} (outputs written so far are kept)", 1)
    except (KeyboardInterrupt, _Terminated) as e:  # outside the loop's own handlers: say what exists
        have = [n for n in ("final.csv", "checkpoint.bin") if os.path.exists(os.path.join(out, n))]
        done = f"{' and '.join(have)} written in {out}" if have else f"no checkpoint or final.csv yet in {out}"
        kind, code = ("interrupted", 130) if isinstance(e, KeyboardInterrupt) else ("terminated", 143)
        # (and nothing more: the signal may have cut an import short, numpy's among them)
        return _fail(f"{kind} outside the run loop; {done}", code)
    s = sim.summary()
    s["status"] = "finished" if code == 0 else ("interrupted" if code >= 128 else "failed")
    try:
        write_summary(out, s)
    except OSError:
        pass
    if not args.quiet:
        print(format_summary(s))
    capped, solves = s.get("contact_solves_capped", 0), s.get("contact_solves", 0)
    if solves and capped > 0.05 * solves:
        # (measured on the rotating drum example: 55 % of its solves at the cap with dt_max
        # 1e-3 s, none at 1e-4 s, which also ran 2.4 times faster: shorter steps start the
        # sweeps from warm starts closer to the answer)
        dt_max = sc["integrator"]["dt_max"]
        print(
            f"warning: {capped / solves:.0%} of the contact solves stopped at the cap of {s.get('contact_sweep_cap')} sweeps "
            f"with impulses still changing; a smaller integrator.dt_max (now {dt_max:g} s; try {dt_max / 10:g}) converges them",
            file=sys.stderr,
        )
    return code


def _lock(out):
    """An exclusive lock on ``out`` for this process (released when it ends, even by kill -9),
    as (file, None); (None, why) when another partflow command holds it or the lock file is
    not a regular file (a directory, a FIFO, a link: never followed, never waited on)."""
    import fcntl
    import stat

    path = os.path.join(out, ".partflow.lock")
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode):
            kind = "directory" if stat.S_ISDIR(st.st_mode) else "link" if stat.S_ISLNK(st.st_mode) else "FIFO or device"
            return None, f"its lock {path} is a {kind}, not a file; remove it"
    except FileNotFoundError:
        pass
    except OSError as e:
        return None, f"cannot read its lock {path} ({e.strerror})"
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
    except OSError as e:
        return None, f"cannot open its lock {path} ({e.strerror})"
    fh = os.fdopen(fd, "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        return None, f"another partflow command is running in it (its lock is {path})"
    _HELD.append(fh)
    return fh, None


def _locked(d, verb):
    """The lock of run directory ``d`` for ``verb``, or the one-line failure (exit 2)."""
    if not os.path.isdir(d):
        return None, _fail(f"{verb}: {d} is not a directory")
    lock, why = _lock(d)
    if lock is None:
        return None, _fail(f"{verb}: {d}: {why}")
    return lock, None


def _plot(args) -> int:
    from .plots import movie, plot_dir

    d = args.dir
    if not os.path.exists(os.path.join(d, "series.csv")):
        return _fail(f"plot: {d} holds no partflow run (no series.csv)")
    lock, code = _locked(d, "plot")
    if lock is None:
        return code
    try:
        paths = plot_dir(d)
        if args.movie:
            paths.append(movie(d))
        if args.render:
            from . import plots

            paths.append(plots.render(d))
    except (OSError, ValueError, KeyError, RuntimeError) as e:
        return _fail(f"plot: {e}")
    print("wrote " + " ".join(str(p) for p in paths))
    if args.render:
        print(f"render.png drawn with {plots.RENDERED_WITH}")
    return 0


def _export(args) -> int:
    from .export import ExportError, export

    lock, code = _locked(args.dir, "export")
    if lock is None:
        return code
    try:
        path = export(args.dir, args.format, args.out, time=not args.no_time)
    except ExportError as e:
        return _fail(str(e))
    except OSError as e:
        return _fail(f"export: {e.strerror or e}")
    print(f"wrote {path}")
    return 0


def _info(args) -> int:
    import json

    from .simulation import format_summary

    from .records import read_file, read_text, why_unreadable

    d = args.dir
    p = os.path.join(d, "summary.json")
    if not os.path.exists(p):
        return _fail(f"info: {d} holds no partflow run (no summary.json)")
    try:
        s = json.loads(read_file(p))
        if not isinstance(s, dict) or not isinstance(s.get("time"), (int, float)):
            raise ValueError
        lines = format_summary(s)
    except OSError as e:
        return _fail(f"info: cannot read {p} ({why_unreadable(e)})")
    except (ValueError, KeyError, TypeError, AttributeError, IndexError, RecursionError):
        return _fail(f"info: {p} is corrupted")
    import tomllib

    try:
        t_end = tomllib.loads(read_text(os.path.join(d, "scenario.toml")))["run"]["t_end"]
        end = f"{float(t_end):g}"
    except (OSError, ValueError, KeyError, TypeError):
        end = "? (scenario.toml unreadable)"
    print(f"run in {d}: {s.get('status', 'finished')}, reached t = {s['time']:.6g} of t_end = {end}")
    print(lines)
    ck = os.path.join(d, "checkpoint.bin")
    if os.path.exists(ck):
        from .runner import read_checkpoint

        try:
            h, _ = read_checkpoint(ck)
            print(f"checkpoint           t = {h['time']:.6g}, step {h.get('steps', '?')} (partflow {h.get('partflow', '?')})")
        except ValueError as e:  # ScenarioError: a damaged file is reported, not raised
            print(f"checkpoint           unreadable: {e}")
    return 0


def _identify(args) -> int:
    from .inverse import Problem, identify
    from .scenario import ScenarioError

    most = max(64, 2 * (os.cpu_count() or 1))
    if args.workers is not None and not 1 <= args.workers <= most:
        # (each worker is a process running a whole simulation: more than the cores only queue)
        return _fail(f"--workers: must be in [1, {most}] (this machine has {os.cpu_count()} cores)")
    lock = None
    if args.out is not None:
        try:
            os.makedirs(args.out, exist_ok=True)
        except OSError as e:
            return _fail(f"--out {args.out}: cannot write there ({e.strerror})")
        lock, code = _locked(args.out, "identify --out")
        if lock is None:
            return code
    import signal

    def stop(signum, frame):
        # the first SIGINT or SIGTERM stops the identification; later ones wait for the
        # Dask cluster to close (a second Ctrl-C would cut that short, with a traceback)
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_IGN)
        raise KeyboardInterrupt if signum == signal.SIGINT else _Terminated()

    for s in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(s, stop)
        except ValueError:  # (not the main thread)
            pass
    try:
        problem = Problem.from_toml(args.problem)
        res = identify(
            problem, args.out, scheduler=args.scheduler, workers=args.workers, resume=args.resume, log=None if args.quiet else print
        )
    except ScenarioError as e:  # (a ProblemError, or a scenario the best string makes)
        return _fail(str(e))
    except (KeyboardInterrupt, _Terminated) as e:
        kind, code = ("interrupted", 130) if isinstance(e, KeyboardInterrupt) else ("terminated", 143)
        return _fail(f"{kind}; {_saved_generation(args)}", code)
    if not args.quiet:
        print(
            f"best cost {res.best_cost:.6g} after {res.generations} generations: "
            + ", ".join(f"{k} = {v:.6g}" for k, v in res.best_values.items())
        )
        print(f"outputs in {args.out}: generations.csv population.csv best.toml convergence.png fit.png")
    return 0


def _saved_generation(args) -> str:
    """What an interrupted identification left in ``args.out``, and how to go on: true of the
    disk (ga_state.json is written whole after each generation, or not at all)."""
    import json
    import shlex

    from .records import read_file

    out = args.out
    try:
        st = json.loads(read_file(os.path.join(out, "ga_state.json")))
        gen = st["generation"]
        if isinstance(gen, bool) or not isinstance(gen, int):
            raise ValueError
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        return f"no generation was finished and saved in {out}; start again without --resume"
    again = f"partflow identify {shlex.quote(args.problem)} --out {shlex.quote(out)}"
    return f"generation {gen} is the last saved in {out}/ga_state.json; continue with: {again} --resume"


if __name__ == "__main__":
    raise SystemExit(main())
