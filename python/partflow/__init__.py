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

from .scenario import DEFAULT_SCENARIO, Scenario, ScenarioError  # noqa: E402
from .simulation import SERIES_COLUMNS, Simulation, SimulationError  # noqa: E402

__all__ = ["Scenario", "ScenarioError", "Simulation", "SimulationError", "SERIES_COLUMNS", "DEFAULT_SCENARIO"]
__version__ = "0.1.0"
