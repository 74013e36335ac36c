"""Inverse problems: find scenario parameters that reproduce a measured flow.

Zohdi's genetic algorithm (book ch. 5, docs/model.md §8) over any scenario keys, each cost
evaluation a whole simulation, spread over a Dask cluster (``dask.distributed``): a
``LocalCluster`` by default, or a running scheduler.

Cost (5.1), for each compared quantity A with target A*:
``Π = ∫|A − A*| dt / ∫|A*| dt`` over the target's time span (trapezoidal rule on the target's
times, the run's series linearly interpolated onto them); several quantities are combined as
the weighted mean ``Σ w_q Π_q / Σ w_q``.

>>> from partflow.inverse import Problem, identify
>>> result = identify(Problem.from_toml("problem.toml"), "fit-out", workers=2)   # doctest: +SKIP
>>> result.best_values, result.best_cost                                          # doctest: +SKIP
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .scenario import Scenario, ScenarioError, apply_overrides, read_toml

__all__ = ["Problem", "ProblemError", "Result", "cost", "identify", "evaluate"]


class ProblemError(ScenarioError):
    """Bad problem file or unreachable cluster; ``str(err)`` is ``"<key path>: <what>"``."""


GA_DEFAULTS = {"population": 20, "parents": 6, "children": 6, "generations": 50, "tolerance": 1e-3, "seed": 0, "replicates": 1}


@dataclass
class Problem:
    """A validated identification problem.

    ``scenario``: the base scenario as given (dict; a design string is applied to it as
    ``partflow run --set`` applies overrides, see :func:`design_scenario`); ``target_time`` ``[m]`` and
    ``target`` ``{quantity: [m]}`` the measured series; ``weights`` per quantity;
    ``keys``, ``lower``, ``upper`` ``[d]`` the design variables and their bounds; ``ga`` the
    settings (S, P, K, G, tolerance, seed). ``digest`` identifies the problem for ``--resume``:
    the problem file, its base scenario, the files that scenario reads and the target series,
    each hashed in ``inputs`` (see :func:`_input_digests`).
    """

    scenario: dict
    target_time: np.ndarray
    target: dict[str, np.ndarray]
    weights: dict[str, float]
    keys: list[str]
    lower: np.ndarray
    upper: np.ndarray
    ga: dict = field(default_factory=lambda: dict(GA_DEFAULTS))
    digest: str = ""
    inputs: dict = field(default_factory=dict)

    @classmethod
    def from_toml(cls, path: str | Path) -> "Problem":
        """Reads and validates a problem file (paths inside are relative to it)."""
        path = Path(path)
        try:
            raw = read_toml(path)
        except ScenarioError as e:
            raise ProblemError(str(e).replace("scenario:", "problem:", 1)) from None
        return cls.from_dict(raw, base=path.parent, digest_text=path.read_bytes())

    @classmethod
    def from_dict(cls, raw: dict, base: Path | str = ".", digest_text: bytes | None = None) -> "Problem":
        base = Path(base)
        allowed = {"scenario", "target", "parameters", "ga"}
        for k in raw:
            if k not in allowed:
                raise ProblemError(f"{k}: unknown key")
        if "scenario" not in raw:
            raise ProblemError("scenario: missing (required)")
        if not isinstance(raw["scenario"], str):
            raise ProblemError(f"scenario: expected a file name, got {raw['scenario']!r}")
        sc_path = base / raw["scenario"]
        try:
            base_sc = Scenario.from_toml(sc_path)
            sc_bytes = sc_path.read_bytes()
        except ScenarioError as e:
            raise ProblemError(f"scenario ({sc_path.name}): {e}") from None
        except OSError as e:
            raise ProblemError(f"scenario ({sc_path.name}): cannot read it ({e.strerror})") from None
        scenario = base_sc.given
        tgt = raw.get("target")
        if not isinstance(tgt, dict) or "series" not in tgt:
            raise ProblemError("target.series: missing (required)")
        if not isinstance(tgt["series"], str):
            raise ProblemError(f"target.series: expected a file name, got {tgt['series']!r}")
        if "quantity" in tgt and not isinstance(tgt["quantity"], str):
            raise ProblemError(f"target.quantity: expected a series column name, got {tgt['quantity']!r}")
        if "quantities" in tgt and not (isinstance(tgt["quantities"], dict) and tgt["quantities"]):
            raise ProblemError("target.quantities: expected a table of column = weight, e.g. { kinetic_energy = 1.0 }")
        for k in tgt:
            if k not in ("series", "quantity", "quantities"):
                raise ProblemError(f"target.{k}: unknown key")
        if ("quantity" in tgt) == ("quantities" in tgt):
            raise ProblemError("target: give exactly one of quantity and quantities")
        weights = {tgt["quantity"]: 1.0} if "quantity" in tgt else dict(tgt["quantities"])
        for q, w in weights.items():
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not (w > 0 and math.isfinite(w)):
                raise ProblemError(f"target.quantities.{q}: weight must be a number > 0")
        from .records import SERIES_COLUMNS

        for q in weights:
            if q not in SERIES_COLUMNS or q == "time":
                raise ProblemError(f"target.quantity: {q!r} is not a series column")
        t, target = _read_series(base / tgt["series"], list(weights))
        params = raw.get("parameters")
        if not isinstance(params, list) or not params or not all(isinstance(p, dict) for p in params):
            raise ProblemError("parameters: at least one [[parameters]] entry is required")
        keys, lo, hi = [], [], []
        for i, p in enumerate(params):
            if "key" in p and not isinstance(p["key"], str):
                raise ProblemError(f'parameters[{i}].key: expected a scenario key such as "contact.restitution", got {p["key"]!r}')
            for k in p:
                if k not in ("key", "lower", "upper"):
                    raise ProblemError(f"parameters[{i}].{k}: unknown key")
            for k in ("key", "lower", "upper"):
                if k not in p:
                    raise ProblemError(f"parameters[{i}].{k}: missing (required)")
            a, b = p["lower"], p["upper"]
            if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in (a, b)) or not a < b:
                raise ProblemError(f"parameters[{i}]: need finite lower < upper, got {a!r}, {b!r}")
            # the key must be a scenario key taking these values and those between, written
            # as a design string writes them (a float: a key taking integers cannot be varied)
            from .assemble import resolved_laws

            for x in (a, b, a + (b - a) * 0.381966):
                try:
                    # (and its laws completed: a varied key of [[interactions]] or
                    # [domain.walls] must keep the completed law in range)
                    resolved_laws(Scenario(apply_overrides(_copy(scenario), [f"{p['key']}={float(x)!r}"])))
                except ScenarioError as e:
                    if "expected an integer" in str(e):
                        raise ProblemError(f"parameters[{i}].key: {p['key']} takes integers; the GA varies real numbers") from None
                    raise ProblemError(f"parameters[{i}].key: {e}") from None
            keys.append(p["key"])
            lo.append(float(a))
            hi.append(float(b))
        ga = dict(GA_DEFAULTS)
        if not isinstance(raw.get("ga", {}), dict):
            raise ProblemError("ga: expected a table")
        for k, v in raw.get("ga", {}).items():
            if k not in GA_DEFAULTS:
                raise ProblemError(f"ga.{k}: unknown key")
            ga[k] = v
        for k in ("population", "parents", "children", "generations", "replicates"):
            if isinstance(ga[k], bool) or not isinstance(ga[k], int) or ga[k] < 1:
                raise ProblemError(f"ga.{k}: must be an integer ≥ 1")
        if ga["parents"] + ga["children"] > ga["population"]:
            raise ProblemError("ga.population: must be at least parents + children")
        if ga["children"] > ga["parents"] + (ga["parents"] % 2):
            raise ProblemError("ga.children: at most parents (children come from ranked parent pairs)")
        if ga["parents"] < 2:
            raise ProblemError("ga.parents: must be ≥ 2")
        tol = ga["tolerance"]
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (tol >= 0 and math.isfinite(tol)):
            raise ProblemError(f"ga.tolerance: expected a finite number ≥ 0, got {tol!r}")
        ga["tolerance"] = float(tol)
        if isinstance(ga["seed"], bool) or not isinstance(ga["seed"], int) or not 0 <= ga["seed"] < 2**63:
            raise ProblemError(f"ga.seed: expected an integer in [0, 2^63), got {ga['seed']!r}")
        for k in ("population", "generations", "replicates"):
            if ga[k] > 10**6:
                raise ProblemError(f"ga.{k}: {ga[k]} is beyond 10^6 (each is a whole simulation)")
        inputs = _input_digests(
            digest_text or json.dumps(raw, sort_keys=True, default=str).encode(),
            sc_path,
            sc_bytes,
            base_sc,
            json.dumps([t.tolist(), {k: v.tolist() for k, v in target.items()}]).encode(),
        )
        digest = hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()
        return cls(scenario, t, target, weights, keys, np.array(lo), np.array(hi), ga, digest, inputs)


def _input_digests(problem_text: bytes, sc_path: Path, sc_bytes: bytes, sc: Scenario, series: bytes) -> dict[str, dict]:
    """What an identification reads, each as ``{"path", "sha256"}`` by what it is: the problem
    file, its base scenario's file, every file that scenario reads (its walls' meshes, its flow
    grid; hashed as ``partflow resume`` hashes them, :func:`partflow.records.file_digests`) and
    the target series' values. ``--resume`` compares them with ga_state.json's."""
    from .records import file_digests, files_read

    def sha(b: bytes) -> str:
        return hashlib.sha256(b).hexdigest()

    out = {
        "problem": {"path": "the problem file", "sha256": sha(problem_text)},
        "scenario": {"path": str(sc_path), "sha256": sha(sc_bytes)},
        "target.series": {"path": "the target series", "sha256": sha(series)},
    }
    paths = files_read(sc)
    for key, h in file_digests(sc).items():
        out[f"scenario {key}"] = {"path": paths[key], "sha256": h}
    return out


def _copy(d):
    return json.loads(json.dumps(d))


def _read_series(path: Path, quantities):
    """The target series' times and quantities, from a CSV file with a header (series.csv's
    columns): a regular UTF-8 file (never a FIFO or device, which could block), at least two
    rows of finite numbers, the times increasing."""
    from .scenario import MAX_FILE_BYTES

    try:
        if not path.exists():
            raise ProblemError(f"target.series: file not found: {path}")
        if not path.is_file():
            raise ProblemError(f"target.series: {path} is not a regular file")
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ProblemError(f"target.series: {path} is larger than {MAX_FILE_BYTES >> 20} MB")
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProblemError(f"target.series: {path} is not UTF-8 text (byte {e.start})") from None
    except OSError as e:
        raise ProblemError(f"target.series: cannot read {path} ({e.strerror})") from None
    try:
        rows = list(csv.DictReader(text.splitlines()))
    except csv.Error as e:
        raise ProblemError(f"target.series: {path.name} is not CSV ({e})") from None
    if not rows or "time" not in rows[0]:
        raise ProblemError(f"target.series: {path.name} has no time column")
    for q in quantities:
        if q not in rows[0]:
            raise ProblemError(f"target.series: {path.name} has no column {q!r}")
    for n, r in enumerate(rows, start=1):
        if None in r or any(r[c] is None for c in ("time", *quantities)):
            raise ProblemError(f"target.series: {path.name} row {n}: not as many values as the header has columns")
    try:
        t = np.array([float(r["time"]) for r in rows])
        target = {q: np.array([float(r[q]) for r in rows]) for q in quantities}
    except ValueError:
        raise ProblemError(f"target.series: {path.name} holds a value that is not a number") from None
    for name, a in (("time", t), *target.items()):
        if not np.all(np.isfinite(a)):
            n = int(np.flatnonzero(~np.isfinite(a))[0]) + 1
            raise ProblemError(f"target.series: {path.name} row {n}: {name} is not finite")
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ProblemError(f"target.series: {path.name} needs at least two rows with increasing time")
    return t, target


def cost(series: dict[str, np.ndarray], target_time, target: dict[str, np.ndarray], weights: dict[str, float]) -> float:
    """Π of (5.1): the weighted mean over quantities of ∫|A − A*| dt / ∫|A*| dt."""
    total, wsum = 0.0, 0.0
    for q, w in weights.items():
        a = np.interp(target_time, series["time"], series[q])
        num = np.trapezoid(np.abs(a - target[q]), target_time)
        den = np.trapezoid(np.abs(target[q]), target_time)
        total += w * (num / den if den > 0 else num)
        wsum += w
    c = float(total / wsum)
    return c if math.isfinite(c) else math.inf


def design_scenario(scenario: dict, keys: list[str], values, t_end_min: float, replicate: int = 0) -> Scenario:
    """The scenario a design string runs: ``scenario`` (as given) with ``key=value`` for each
    design variable, exactly as ``partflow run SCENARIO --set key=value`` applies them (so a
    value derived from a varied key follows it), ``run.t_end`` raised to ``t_end_min`` when the
    target goes further, and, for replicate r > 0, ``run.seed`` raised by r."""
    overrides = [f"{k}={float(v)!r}" for k, v in zip(keys, values)]
    sc = Scenario(apply_overrides(_copy(scenario), overrides))
    extra = []
    if sc.data["run"]["t_end"] < t_end_min:
        extra.append(f"run.t_end={float(t_end_min)!r}")
    if replicate:
        extra.append(f"run.seed={sc.data['run']['seed'] + replicate}")
    return sc.with_overrides(extra) if extra else sc


def evaluate(
    scenario: dict, keys: list[str], values: list[float], target_time, target, weights, threads: int | None = None, replicate: int = 0
):
    """Runs one design string (replicate ``replicate``: its ``run.seed`` raised by that);
    returns ``(cost, error message or None)``. A failing or non-finite run costs ``inf``."""
    if threads is not None:
        os.environ.setdefault("RAYON_NUM_THREADS", str(threads))
    from .simulation import Simulation

    try:
        sc = design_scenario(scenario, keys, values, float(target_time[-1]), replicate)
        series = Simulation(sc).run()
        return cost(series, target_time, target, weights), None
    except Exception as e:  # noqa: BLE001 - any failure of a candidate is its cost, logged
        return math.inf, f"{type(e).__name__}: {e}"


def _evaluate_on_worker(scenario, keys, values, target_time, target, weights, threads_by_host, replicate=0):
    from distributed import get_worker

    try:
        host = get_worker().address.rsplit(":", 1)[0]
        threads = threads_by_host.get(host, 1)
    except ValueError:
        threads = 1
    return evaluate(scenario, keys, values, target_time, target, weights, threads, replicate)


@dataclass
class Result:
    """Outcome of :func:`identify`: the best string, its cost, the best cost per generation."""

    best_values: dict[str, float]
    best_cost: float
    history: list[float]
    generations: int


class _Evaluator:
    """Submits evaluations to a Dask client, one task per design string."""

    def __init__(self, problem: Problem, scheduler: str | None, workers: int | None):
        import logging

        from distributed import Client, LocalCluster

        logging.getLogger("distributed").setLevel(logging.ERROR)
        self.problem = problem
        self.cluster = None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError):
                raise ProblemError(f"--scheduler {scheduler}: cannot connect (no Dask scheduler answered within 10 s)") from None
            except ValueError as e:
                raise ProblemError(f"--scheduler {scheduler}: {e}") from None
        else:
            n = workers or os.cpu_count() or 1
            with _held_signals():
                # (a signal while the cluster starts would leave it half started, and Dask's own
                # clean-up at exit print a traceback: it waits, and the cluster is closed first)
                # (twice: on a loaded machine a worker process can miss Dask's start-up time, a
                # RuntimeError, seen in the test suite beside other work)
                for attempt in (1, 2):
                    try:
                        # (dashboard_address None still binds 8787 and warns when another
                        # cluster holds it, an error under `-W error`: a free port instead, on
                        # this host only, as None's was)
                        self.cluster = LocalCluster(
                            n_workers=n,
                            threads_per_worker=1,
                            processes=True,
                            dashboard_address="127.0.0.1:0",
                            silence_logs=logging.CRITICAL,
                        )
                        self.client = Client(self.cluster)
                        self.threads_by_host = self._threads_by_host()
                        break
                    except Exception as e:
                        self.close()
                        if attempt == 2 or _held_signals.got:
                            raise ProblemError(f"--workers {n}: the local Dask cluster did not start ({type(e).__name__}: {e})") from None
                    except BaseException:
                        self.close()
                        raise
                if _held_signals.got:
                    self.close()
            return
        self.threads_by_host = self._threads_by_host()

    def _threads_by_host(self):
        """Threads per simulation on each host: its cores over its worker threads."""
        cores = self.client.run(os.cpu_count)
        per_host: dict[str, int] = {}
        host_cores: dict[str, int] = {}
        for addr, n in cores.items():
            host = addr.rsplit(":", 1)[0]
            per_host[host] = per_host.get(host, 0) + 1
            host_cores[host] = n or 1
        return {h: max(1, host_cores[h] // per_host[h]) for h in per_host}

    def __call__(self, generation: int, strings: list[np.ndarray]):
        """``(cost, spread, message)`` per string: the mean cost over ``ga.replicates`` runs
        (separate tasks, seeds seed, seed + 1, ...), their standard deviation, the first
        failure's message."""
        p = self.problem
        k = p.ga["replicates"]
        futures = [
            self.client.submit(
                _evaluate_on_worker,
                p.scenario,
                p.keys,
                [float(x) for x in s],
                p.target_time,
                p.target,
                p.weights,
                self.threads_by_host,
                r,
                key=f"partflow-eval-{p.digest[:12]}-{generation}-{i}" + (f"-r{r}" if r else ""),
                retries=3,
                pure=False,
            )
            for i, s in enumerate(strings)
            for r in range(k)
        ]
        got = self._gather(futures)
        out = []
        for i in range(len(strings)):
            runs = got[i * k : (i + 1) * k]
            cs = [float(c) for c, _ in runs]
            msg = next((m for _, m in runs if m), None)
            if all(math.isfinite(c) for c in cs):
                mean = sum(cs) / k
                spread = math.sqrt(sum((c - mean) ** 2 for c in cs) / (k - 1)) if k > 1 else 0.0
            else:
                mean, spread = math.inf, math.inf
            out.append((mean, spread, msg))
        return out

    def _gather(self, futures):
        """The futures' results; SIGINT and SIGTERM meanwhile wait for a moment between
        Dask's calls (raised inside them, they left its tasks failing later, with tracebacks)
        and then cancel the futures and reach their handlers."""
        from distributed import wait

        with _held_signals():
            while not _held_signals.got:
                try:
                    wait(futures, timeout=0.2)
                    break
                except TimeoutError:
                    continue
            if _held_signals.got:
                try:
                    self.client.cancel(futures)
                except Exception:  # noqa: BLE001 - the cluster closes next anyway
                    pass
                return None
            return self.client.gather(futures)

    def close(self):
        with _held_signals():  # (closed whole, a signal on the way or not)
            for x in (getattr(self, "client", None), self.cluster):
                if x is not None:
                    try:
                        x.close()
                    except Exception:  # noqa: BLE001 - closing what a failure left: nothing more to do
                        pass
            self.cluster = self.client = None


class _HeldSignals:
    """``with _held_signals():`` SIGINT and SIGTERM wait until the block ends, then reach
    the handlers they would have (``got`` lists those that came). Nested blocks hold them
    for the outermost."""

    def __init__(self):
        self.depth, self.got, self.old = 0, [], {}

    def __call__(self):
        return self

    def __enter__(self):
        import signal

        if self.depth == 0:
            self.got = []
            self.old = {}
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    self.old[sig] = signal.signal(sig, lambda signum, frame: self.got.append(signum))
                except ValueError:  # (not the main thread: signals are not ours to hold)
                    pass
        self.depth += 1
        return self

    def __exit__(self, *exc):
        import signal

        self.depth -= 1
        if self.depth:
            return False
        for sig, h in self.old.items():
            signal.signal(sig, h)
        if self.got and exc[0] is None:
            h = self.old.get(self.got[0])
            if callable(h):
                h(self.got[0], None)  # (raises: KeyboardInterrupt, or the CLI's own)
            elif h == signal.SIG_DFL:
                os.kill(os.getpid(), self.got[0])  # (what it would have done)
        return False


_held_signals = _HeldSignals()


def identify(
    problem: Problem, out: str | Path, scheduler: str | None = None, workers: int | None = None, resume: bool = False, log=print
) -> Result:
    """Runs the genetic algorithm of docs/model.md §8 and writes its outputs to ``out``.

    Writes ``generations.csv``, ``population.csv``, ``best.toml``, ``convergence.png``,
    ``fit.png``, ``errors.log`` (failed evaluations) and ``ga_state.json`` (the state after
    each generation, written atomically: ``resume=True`` continues from it).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ga = problem.ga
    S, P, K, G = ga["population"], ga["parents"], ga["children"], ga["generations"]
    lo, hi, d = problem.lower, problem.upper, len(problem.keys)
    state_path = out / "ga_state.json"
    if resume:
        if not state_path.exists():
            raise ProblemError(f"--resume: {out} holds no identification to resume")
        st = _read_state(state_path)
        if st["digest"] != problem.digest:
            raise ProblemError(_changed(st, problem, out))
        _check_state(st, problem, state_path)
        rng = np.random.default_rng()
        try:
            rng.bit_generator.state = st["rng"]
        except (ValueError, TypeError, KeyError):
            raise ProblemError(f"--resume: {state_path} is damaged (its random state); start afresh without --resume") from None
        pop = [np.array(x) for x in st["population"]]
        costs = list(st["costs"])
        history = list(st["history"])
        gen0 = st["generation"] + 1
        done = st.get("done", False)
        # drop rows written after the saved generation (an interruption mid-generation)
        # (both read before either is written: a damaged one changes nothing)
        keep = {name: _rows_upto(out / name, st["generation"]) for name in ("generations.csv", "population.csv")}
        for name, rows in keep.items():
            _write_rows(out / name, rows)
    else:
        for name in ("generations.csv", "population.csv", "errors.log"):
            (out / name).unlink(missing_ok=True)
        rng = np.random.default_rng(ga["seed"])
        pop = [lo + (hi - lo) * rng.random(d) for _ in range(S)]
        costs = [None] * S
        history = []
        gen0 = 0
        done = False
        with open(out / "generations.csv", "w", newline="") as fh:
            csv.writer(fh).writerow(["generation", "best_cost", "parent_mean_cost", "population_mean_cost", *problem.keys])
        with open(out / "population.csv", "w", newline="") as fh:
            csv.writer(fh).writerow(["generation", *problem.keys, "cost"] + (["cost_spread"] if ga["replicates"] > 1 else []))
    evaluator = None
    try:
        gen = gen0
        while not done and gen < G:
            todo = [i for i, c in enumerate(costs) if c is None]
            if todo:
                evaluator = evaluator or _Evaluator(problem, scheduler, workers)
                results = evaluator(gen, [pop[i] for i in todo])
                with open(out / "population.csv", "a", newline="") as fh, open(out / "errors.log", "a") as err:
                    w = csv.writer(fh)
                    for i, (c, spread, msg) in zip(todo, results):
                        costs[i] = c = float(c)
                        w.writerow([gen, *map(repr, map(float, pop[i])), repr(c)] + ([repr(float(spread))] if ga["replicates"] > 1 else []))
                        if msg:
                            err.write(f"generation {gen}: {dict(zip(problem.keys, map(float, pop[i])))}: {msg}\n")
            order = sorted(range(S), key=lambda i: (costs[i], i))
            pop = [pop[i] for i in order]
            costs = [costs[i] for i in order]
            history.append(costs[0])
            finite = [c for c in costs if math.isfinite(c)]
            with open(out / "generations.csv", "a", newline="") as fh:
                csv.writer(fh).writerow([gen, *(repr(float(x)) for x in (costs[0], _mean(costs[:P]), _mean(finite), *pop[0]))])
            if log:
                log(f"generation {gen}: best cost {costs[0]:.6g}  " + ", ".join(f"{k} = {v:.6g}" for k, v in zip(problem.keys, pop[0])))
            done = bool(costs[0] <= ga["tolerance"] or gen == G - 1)
            if not done:
                # children from ranked pairs (1,2), (3,4), ... of the parents; immigrants after
                children = []
                pair = 0
                while len(children) < K:
                    a, b = pop[(2 * pair) % P], pop[(2 * pair + 1) % P]
                    phi1, phi2 = rng.random(d), rng.random(d)
                    children.append(phi1 * a + (1 - phi1) * b)
                    if len(children) < K:
                        children.append(phi2 * b + (1 - phi2) * a)
                    pair += 1
                immigrants = [lo + (hi - lo) * rng.random(d) for _ in range(S - P - K)]
                pop = pop[:P] + children + immigrants
                costs = costs[:P] + [None] * (S - P)
            _atomic_json(
                state_path,
                {
                    "digest": problem.digest,
                    "inputs": problem.inputs,
                    "generation": gen,
                    "population": [x.tolist() for x in pop],
                    "costs": costs,
                    "history": history,
                    "rng": rng.bit_generator.state,
                    "done": done,
                },
            )
            gen += 1
    finally:
        if evaluator is not None:
            evaluator.close()
    # the last evaluated generation is sorted; its best is the best so far (parents are kept)
    best = dict(zip(problem.keys, map(float, pop[0])))
    _write_best(problem, best, out)
    _plots(problem, history, best, out)
    return Result(best, costs[0], history, len(history))


def _read_state(path: Path) -> dict:
    """ga_state.json, checked enough to resume from; a damaged one is a :class:`ProblemError`."""
    from .records import read_file, why_unreadable

    try:
        st = json.loads(read_file(path))  # (a FIFO would wait for ever)
    except OSError as e:
        raise ProblemError(f"--resume: cannot read {path} ({why_unreadable(e)})") from None
    except (ValueError, RecursionError):
        raise ProblemError(f"--resume: {path} is damaged (not JSON); start afresh without --resume") from None
    kinds = {"digest": str, "generation": int, "population": list, "costs": list, "history": list, "rng": dict}
    if not isinstance(st, dict) or any(not isinstance(st.get(k), t) or isinstance(st.get(k), bool) for k, t in kinds.items()):
        raise ProblemError(f"--resume: {path} is damaged (not a partflow GA state); start afresh without --resume")
    return st


def _check_state(st: dict, problem: Problem, path: Path) -> None:
    """ga_state.json's contents, checked against ``problem`` (whose digest it carries): as
    many strings as the population, each of as many finite numbers as parameters; a cost
    (a number, inf included, or null: not yet evaluated) for each; a history of numbers, one
    per generation done. A damaged one is a :class:`ProblemError`, one line."""
    ga, d = problem.ga, len(problem.keys)

    def num(x, none=False):
        return (x is None and none) or (isinstance(x, (int, float)) and not isinstance(x, bool) and not math.isnan(x))

    S, gen = ga["population"], st["generation"]
    ok = (
        len(st["population"]) == S
        and all(isinstance(x, list) and len(x) == d and all(num(v) and math.isfinite(v) for v in x) for x in st["population"])
        and len(st["costs"]) == S
        and all(num(c, none=True) for c in st["costs"])
        and 0 <= gen < ga["generations"]
        and len(st["history"]) == gen + 1
        and all(num(h) for h in st["history"])
        and isinstance(st.get("done", False), bool)
    )
    if not ok:
        raise ProblemError(f"--resume: {path} is damaged (its population, costs or generation); start afresh without --resume")


def _changed(st: dict, problem: Problem, out: Path) -> str:
    """The one line refusing a resume whose inputs changed: which ones, when ga_state.json
    names them (an earlier partflow kept one digest of them all)."""
    then = st.get("inputs")
    if isinstance(then, dict) and then:
        now = problem.inputs
        label = {"problem": "the problem file", "target.series": "the target series", "scenario": "the scenario {}"}
        what = [
            label.get(k, "the scenario's " + k.removeprefix("scenario ") + " {}").format(now[k]["path"])
            for k in now
            if not isinstance(then.get(k), dict) or then[k].get("sha256") != now[k]["sha256"]
        ]
        what += ["the scenario's " + k.removeprefix("scenario ") for k in then if k not in now]
        if what:
            return (
                f"--resume: {' and '.join(what)} changed since the identification in {out} started; "
                f"restore {'it' if len(what) == 1 else 'them'} or start afresh without --resume"
            )
    return (
        f"--resume: the problem, its scenario or a file they read changed since the identification in {out} started "
        "(or it holds another problem); restore them or start afresh without --resume"
    )


def _rows_upto(path: Path, generation: int) -> list:
    """The rows of ``path`` (header first) up to ``generation``."""
    import io

    from .records import read_text, why_unreadable

    try:
        rows = list(csv.reader(io.StringIO(read_text(path), newline="")))  # (a FIFO: OSError)
        return [rows[0]] + [r for r in rows[1:] if int(r[0]) <= generation]
    except OSError as e:
        raise ProblemError(f"--resume: cannot read {path} ({why_unreadable(e)}); start afresh without --resume") from None
    except (ValueError, IndexError, csv.Error):
        raise ProblemError(f"--resume: {path} is damaged; start afresh without --resume") from None


def _write_rows(path: Path, rows: list):
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    os.replace(tmp, path)


def _mean(xs):
    xs = [x for x in xs if math.isfinite(x)]
    return sum(xs) / len(xs) if xs else math.inf


def _atomic_json(path: Path, obj):
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w") as fh:
        json.dump(obj, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _write_best(problem: Problem, best: dict, out: Path):
    """best.toml: the scenario the best string ran (replicate 0), so `partflow run best.toml`
    gives its series bit for bit."""
    sc = design_scenario(problem.scenario, list(best), list(best.values()), float(problem.target_time[-1]))
    from .assemble import scenario_toml

    (out / "best.toml").write_text(scenario_toml(sc))


def _plots(problem: Problem, history, best, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gens = list(range(len(history)))
    fig, ax = plt.subplots(figsize=(6, 4))
    pops = {}
    with open(out / "population.csv") as fh:
        for r in csv.DictReader(fh):
            pops.setdefault(int(r["generation"]), []).append(float(r["cost"]))
    for g, cs in pops.items():
        cs = [c for c in cs if math.isfinite(c) and c > 0]
        ax.scatter([g] * len(cs), cs, s=8, color="0.7")
    ax.semilogy(gens, [max(h, 1e-300) for h in history], "o-", label="best")
    ax.set_xlabel("generation")
    ax.set_ylabel("cost Π")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "convergence.png", dpi=120)
    plt.close(fig)
    # the best run against the target
    from .simulation import Simulation

    sc = Scenario.from_toml(out / "best.toml")
    try:
        series = Simulation(sc).run()
    except Exception:  # noqa: BLE001 - a best string that fails has cost inf; plot the target alone
        series = None
    fig, axes = plt.subplots(len(problem.weights), 1, figsize=(6, 3 * len(problem.weights)), squeeze=False)
    for ax, q in zip(axes[:, 0], problem.weights):
        ax.plot(problem.target_time, problem.target[q], "k.", label="target")
        if series is not None:
            ax.plot(series["time"], series[q], "-", label="best")
        ax.set_xlabel("time")
        ax.set_ylabel(q)
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fit.png", dpi=120)
    plt.close(fig)
