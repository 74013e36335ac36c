"""partflow: particulate flows after T. I. Zohdi, with a Rust core.

>>> from partflow import Scenario, Simulation
>>> sim = Simulation(Scenario.default(["run.t_end=0.01"]))
>>> series = sim.run()          # dict of numpy arrays, one entry per series.csv column
>>> sim.position.shape          # [n, 3], metres in the default scenario
(2500, 3)
"""

from .scenario import DEFAULT_SCENARIO, Scenario, ScenarioError
from .simulation import SERIES_COLUMNS, Simulation, SimulationError

__all__ = ["Scenario", "ScenarioError", "Simulation", "SimulationError", "SERIES_COLUMNS", "DEFAULT_SCENARIO"]
__version__ = "0.1.0"
