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

class Interaction(TypedDict):
    pair: list[int]  # two material indices
    law: dict[str, float]  # the law keys it gives (over the mix of its materials)
    nearfield_given: bool  # False: the run's near-field
    nearfield: NearField | None  # None (given): no near-field for this pair

class Materials(TypedDict):
    """The laws as the scenario gives them; the core completes them (resolve_laws)."""

    names: list[str]
    own: list[Law]  # nm: each material's own law
    nearfield: NearField | None  # the run's [nearfield]
    interactions: list[Interaction]
    wall_material: int | None  # [domain.walls] material
    wall: dict[str, float]  # the law keys [domain.walls] gives

class LawTable(TypedDict):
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
    # every sphere's value of optional fields (those of a physics), by name: its numbers,
    # e.g. {"angular_velocity": [wx, wy, wz]} [rad/s], {"inertia_factor": [k]}, {"charge": [q]} [C]
    fields: dict[str, list[float]]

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

class Flow(TypedDict, total=False):
    type: str  # "uniform", "shear", "vortex" or "grid"
    uniform: list[float]  # uniform: u [m/s]
    rate: float  # shear: γ̇ [1/s]; vortex: Ω [rad/s]
    flow_axis: int  # shear: the axis u runs along (0-2)
    gradient: int  # shear: the axis it varies along
    offset: float  # shear: where u = 0 [m]
    center: list[float]  # vortex [m]
    axis: list[float]  # vortex: unit axis
    origin: list[float]  # grid [m]
    spacing: list[float]  # grid [m]
    shape: list[int]  # grid: [nx, ny, nz]
    velocity: F64  # grid: [nx·ny·nz, 3] [m/s], C order

class Fluid(TypedDict):
    density: float  # [kg/m³]
    viscosity: float  # [Pa s]
    flow: Flow
    drag: str  # "zohdi", "stokes" or "schiller-naumann"
    buoyancy: bool

class Coulomb(TypedDict):
    cutoff: float  # [m]
    permittivity: float  # [F/m]

class Environment(TypedDict):
    fluid: Fluid | None
    electric_field: list[float]  # [V/m]
    magnetic_field: list[float]  # [T]
    coulomb: Coulomb | None
    charged: bool  # hold charges even before any particle has one (pours)

class Outlet(TypedDict):
    lower: list[float]
    upper: list[float]

class Field(TypedDict):
    name: str
    kind: str  # "f64", "vec3", "u16" or "u64"
    width: int
    fill: float | None  # each number of a particle not given the field; None: required, or the id
    unit: str  # SI, UDUNITS form; "1" for a pure number
    columns: list[str]  # final.csv's columns
    saved: bool
    output: bool
    exported: bool
    varies: bool
    physics: list[str]  # held only with these on ("rotation", "charge", "fluid")
    doc: str

class Column(TypedDict):
    name: str
    unit: str  # SI; "" for a count
    meaning: str
    count: bool
    h5md: bool
    physics: list[str]  # only with these on

class LedgerEntry(TypedDict):
    name: str  # its series column
    summary: str | None  # its key in summary.json's energy
    role: str  # "dissipated", "supplied", "potential" or "external"
    meaning: str
    physics: list[str]  # only with these on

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
        environment: Environment | None = None,
        fields: dict[str, F64] | None = None,  # exported fields by name: angular_velocity [n, 3], inertia_factor, charge [n]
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
        environment: Environment | None = None,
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
    def physics(self) -> list[str]: ...  # the physics on: "rotation", "charge", "fluid"
    def flow_at(self, points: F64) -> F64 | None: ...  # u [m/s] at points [k, 3]; None without [fluid]
    def fluid_numbers(self) -> tuple[F64, F64] | None: ...  # per particle: Re, Stokes time [s]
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
        fields: dict[str, F64] | None = None,  # angular_velocity [k, 3] [rad/s], inertia_factor, charge [k] [C]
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
def series_columns(physics: list[str] = []) -> list[Column]: ...  # those of a run with these physics on

PHYSICS: list[str]  # "rotation", "charge", "fluid"

def ledger_entries() -> list[LedgerEntry]: ...
def field_bytes() -> int: ...
def resolve_laws(materials: Materials) -> LawTable: ...  # the mixing rule and overrides applied, each law checked
