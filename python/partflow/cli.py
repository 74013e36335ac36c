"""The ``partflow`` command line.

``partflow run [SCENARIO.toml] [--out DIR] [--set section.key=value ...] [--threads N]``
"""

from __future__ import annotations

import argparse
import os
import sys


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="partflow", description="Particulate flows after Zohdi (Rust core).")
    sub = p.add_subparsers(dest="verb", required=True)
    r = sub.add_parser("run", help="run a scenario (the built-in default without a file)")
    r.add_argument("scenario", nargs="?", help="scenario TOML file")
    r.add_argument("--out", default="partflow-out", help="output directory (default ./partflow-out)")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key, e.g. contact.restitution=0.5")
    r.add_argument("--threads", type=int, help="worker threads (sets RAYON_NUM_THREADS)")
    r.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    i = sub.add_parser("identify", help="find scenario parameters that reproduce a target series (genetic algorithm on Dask)")
    i.add_argument("problem", help="problem TOML file")
    i.add_argument("--out", default="partflow-identify", help="output directory (default ./partflow-identify)")
    i.add_argument("--scheduler", help="address of a running Dask scheduler (default: a local cluster)")
    i.add_argument("--workers", type=int, help="local cluster worker processes (default: the cores)")
    i.add_argument("--resume", action="store_true", help="continue the identification in --out")
    i.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    if args.verb == "run":
        return _run(args)
    if args.verb == "identify":
        return _identify(args)
    return 2


def _fail(msg: str, code: int = 2) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return code


def _run(args) -> int:
    if args.threads is not None:
        if args.threads < 1:
            return _fail("--threads: must be ≥ 1")
        os.environ["RAYON_NUM_THREADS"] = str(args.threads)
    # the core (and its thread pool) loads only after RAYON_NUM_THREADS is final
    from .scenario import Scenario, ScenarioError
    from .simulation import Simulation, SimulationError, format_summary, write_summary

    try:
        sc = Scenario.from_toml(args.scenario, args.overrides) if args.scenario else Scenario.default(args.overrides)
        sim = Simulation(sc)
    except ScenarioError as e:
        return _fail(str(e))
    out = args.out
    try:
        os.makedirs(out, exist_ok=True)
        probe = os.path.join(out, ".partflow-write-test")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as e:
        return _fail(f"--out {out}: cannot write there ({e.strerror})")
    if not args.quiet:
        print(f"partflow: {sim.n} particles, t_end = {sc['run']['t_end']:g}, output in {out}")
    code = 0
    try:
        sim.run(out)
    except SimulationError as e:
        code = _fail(str(e) + "; outputs so far kept", 1)
    except KeyboardInterrupt:
        sim.write_final(os.path.join(out, "final.csv"))
        code = _fail(f"interrupted at t = {sim.time:.6g}; series so far and final.csv (state at that time) kept", 130)
    s = sim.summary()
    write_summary(out, s)
    if not args.quiet:
        print(format_summary(s))
    return code


def _identify(args) -> int:
    from .inverse import Problem, ProblemError, identify

    if args.workers is not None and args.workers < 1:
        return _fail("--workers: must be ≥ 1")
    try:
        problem = Problem.from_toml(args.problem)
        res = identify(problem, args.out, scheduler=args.scheduler, workers=args.workers, resume=args.resume, log=None if args.quiet else print)
    except ProblemError as e:
        return _fail(str(e))
    except KeyboardInterrupt:
        return _fail(f"interrupted; continue with: partflow identify {args.problem} --out {args.out} --resume", 130)
    if not args.quiet:
        print(f"best cost {res.best_cost:.6g} after {res.generations} generations: " + ", ".join(f"{k} = {v:.6g}" for k, v in res.best_values.items()))
        print(f"outputs in {args.out}: generations.csv population.csv best.toml convergence.png fit.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
