"""partflow: particulate flows after T. I. Zohdi, with a Rust core.

>>> from partflow import Scenario, Simulation
>>> sim = Simulation(Scenario.default(["run.t_end=0.01"]))
>>> series = sim.run()          # dict of numpy arrays, one entry per series.csv column
>>> sim.position.shape          # [n, 3], metres in the default scenario
(2500, 3)
"""

import os as _os
import sys as _sys

# partflow's own threads (rayon, RAYON_NUM_THREADS) do the work; numpy's OpenBLAS pool would
# otherwise keep threads spinning against them (measured: the 2-thread loop at 125,000
# particles 19 % slower). Only when numpy is not loaded yet, and only as a default.
if "numpy" not in _sys.modules:
    _os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__all__ = ["Scenario", "ScenarioError", "Simulation", "SimulationError", "SERIES_COLUMNS", "DEFAULT_SCENARIO", "mdanalysis_universe"]
__version__ = "0.1.0"

_WHERE = {
    "Scenario": "scenario",
    "ScenarioError": "scenario",
    "DEFAULT_SCENARIO": "scenario",
    "Simulation": "simulation",
    "SimulationError": "simulation",
    "SERIES_COLUMNS": "records",
    "mdanalysis_universe": "export",
}


def __getattr__(name):
    # (loaded on first use: `partflow` on the command line reaches its own Ctrl-C handling
    # before the heavier modules load, and a bare `import partflow` stays cheap)
    if name in _WHERE:
        import importlib

        value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'partflow' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_WHERE))
