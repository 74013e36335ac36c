"""Typed stub of the compiled binding ``partflow._core`` (crates/partflow-py). Units are the
scenario's; arrays are float64 unless said otherwise."""

from os import PathLike
from typing import TypedDict

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
U16 = npt.NDArray[np.uint16]

class SimulationError(Exception):
    """The run went non-finite, or its step fell below dt_min."""

class Domain(TypedDict):
    lower: list[float]
    upper: list[float]
    periodic: list[bool]

class Integrator(TypedDict):
    scheme: str  # "trapezoidal" or "explicit"
    adaptive: bool
    dt: float
    dt_min: float
    dt_max: float
    phi: float
    tol: float
    target_iterations: int
    order: float
    gamma: float
    rotation: bool  # the spheres rotate

class Law(TypedDict):
    restitution: float
    restitution_velocity: float  # inf: constant e
    restitution_min: float
    friction_static: float
    friction_dynamic: float
    rolling_friction: float  # μ_r (with rotation)
    twisting_friction: float  # μ_tw (with rotation)

class NearField(TypedDict):
    alpha1: float
    beta1: float
    alpha2: float
    beta2: float
    cutoff: float

class Materials(TypedDict):
    names: list[str]
    pair: list[list[Law]]  # nm × nm, symmetric
    wall: list[Law]  # nm
    nearfield: list[list[NearField | None]]  # nm × nm, symmetric

class Group(TypedDict):
    key: str
    index: int
    count: int
    lower: list[float]
    upper: list[float]
    radius_min: float
    radius_max: float
    velocity: list[float]
    velocity_spread: float
    lattice: bool
    mass: float | None
    density: float
    material: int
    angular_velocity: list[float]  # [rad/s], every sphere's (with rotation)
    inertia_factor: float  # k of I = k m R²

class Hole(TypedDict):
    center: list[float]
    radius: float

class Wall(TypedDict):
    type: str  # "plane", "cylinder", "cone" or "mesh"
    point: list[float] | None
    normal: list[float] | None
    hole: Hole | None
    axis: list[float] | None
    radii: list[float] | None  # [r0, r1]
    extent: list[float] | None  # [from, to]; None: infinite
    inside: bool
    vertices: list[list[float]] | None  # mesh [k, 3]
    triangles: list[list[int]] | None  # mesh [m, 3]
    velocity: list[float]
    angular_velocity: list[float]  # a vector
    center: list[float]
    material: int | None

class Outlet(TypedDict):
    lower: list[float]
    upper: list[float]

class Field(TypedDict):
    name: str
    kind: str  # "f64", "vec3", "u16" or "u64"
    width: int
    unit: str  # SI, UDUNITS form; "1" for a pure number
    columns: list[str]  # final.csv's columns
    saved: bool
    output: bool
    exported: bool
    varies: bool
    rotation: bool  # held only with rotation on
    doc: str

class Column(TypedDict):
    name: str
    unit: str  # SI; "" for a count
    meaning: str
    count: bool
    h5md: bool
    rotation: bool  # only with rotation on

class LedgerEntry(TypedDict):
    name: str  # its series column
    summary: str | None  # its key in summary.json's energy
    role: str  # "dissipated", "supplied", "potential" or "external"
    meaning: str

class Simulation:
    def __init__(
        self,
        position: F64,  # [n, 3]
        velocity: F64,  # [n, 3]
        radius: F64,  # [n]
        mass: F64,  # [n]
        material: U16,  # [n], into materials["names"]
        *,
        domain: Domain,
        integrator: Integrator,
        gravity: list[float],
        materials: Materials,
        walls: list[Wall] = [],
        outlets: list[Outlet] = [],
        angular_velocity: F64 | None = None,  # [n, 3] [rad/s] (with rotation)
        inertia_factor: F64 | None = None,  # [n], k of I = k m R² (default 0.4)
    ) -> None: ...
    @staticmethod
    def generated(
        groups: list[Group],
        seed: int,
        *,
        domain: Domain,
        integrator: Integrator,
        gravity: list[float],
        materials: Materials,
        walls: list[Wall] = [],
        outlets: list[Outlet] = [],
    ) -> Simulation: ...
    @property
    def n(self) -> int: ...
    @property
    def time(self) -> float: ...
    def set_field(self, name: str, value: F64) -> None: ...  # "position", "velocity" or "angular_velocity", [n, 3]
    def field(self, name: str) -> npt.NDArray[np.float64 | np.uint16 | np.uint64]: ...  # one of fields()'s exported names
    @property
    def materials(self) -> list[str]: ...
    @property
    def wall_load(self) -> F64: ...  # [walls, 6] cumulative impulse, angular impulse
    def check_walls_until(self, t_end: float) -> None: ...  # the moving walls stay in the box [s]
    @property
    def rotation(self) -> bool: ...  # whether the spheres rotate
    @property
    def walls_moving(self) -> bool: ...
    def wall_surfaces(self) -> tuple[F64, npt.NDArray[np.uint32], npt.NDArray[np.uint32]]: ...
    def advance_to(self, t_end: float) -> None: ...
    def advance_steps(self, t_end: float, max_steps: int) -> bool: ...
    def step(self, t_limit: float | None = None) -> tuple[float, int, int]: ...
    def record(self) -> dict[str, float | int]: ...  # one entry per series_columns() name
    def counters(self) -> dict[str, float]: ...
    def checkpoint(self) -> bytes: ...
    def write_checkpoint_file(self, path: str | PathLike[str], prefix: bytes) -> None: ...
    def write_state_csv(self, path: str | PathLike[str], material: bool = False) -> None: ...
    def restore(self, data: bytes) -> None: ...
    def contact_counts(self) -> npt.NDArray[np.uint32]: ...
    def contacts(
        self,
    ) -> dict[str, npt.NDArray[np.generic]]: ...  # i, j (−1 − feature: a wall), point, normal, force_normal, force_tangential
    def add_particles(
        self,
        position: F64,
        velocity: F64,
        radius: F64,
        mass: F64,
        material: U16,
        angular_velocity: F64 | None = None,  # [k, 3] [rad/s]
        inertia_factor: F64 | None = None,  # [k]
    ) -> None: ...

def place_group(
    key: str,
    seed: int,
    index: int,
    count: int,
    region_lower: list[float],
    region_upper: list[float],
    radius_min: float,
    radius_max: float,
    velocity: list[float],
    velocity_spread: float,
    lower: list[float],
    upper: list[float],
    periodic: list[bool],
    existing_position: F64,
    existing_radius: F64,
    lattice: bool = False,
    walls: list[Wall] = [],
) -> tuple[F64, F64, F64]: ...
def sphere_masses(density: float, radius: F64) -> F64: ...
def fields() -> list[Field]: ...
def series_columns(rotation: bool = False) -> list[Column]: ...  # those of a run that rotates or not
def ledger_entries() -> list[LedgerEntry]: ...
def field_bytes() -> int: ...
