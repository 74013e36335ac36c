//! Thin PyO3 binding of partflow-core: extract arguments, release the GIL around the core
//! call, map errors. Exposed to Python as `partflow._core`.
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn};
use partflow_core as core;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::{BTreeMap, HashMap};

create_exception!(_core, SimulationError, PyException, "The run went non-finite or its step fell below dt_min.");

fn map_err(e: core::Error) -> PyErr {
    match e {
        core::Error::Input(..) => PyValueError::new_err(e.to_string()),
        core::Error::Diverged { .. } => SimulationError::new_err(e.to_string()),
    }
}

fn vec3s(a: &PyReadonlyArray2<f64>, key: &str) -> PyResult<Vec<[f64; 3]>> {
    let v = a.as_array();
    if v.ncols() != 3 {
        return Err(PyValueError::new_err(format!("{key}: expected shape [n, 3]")));
    }
    Ok(v.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect())
}

/// numpy imported, fallibly, before the first array this module makes without being handed
/// one: otherwise rust-numpy imports it inside that call, and a Ctrl-C during the import
/// became a panic ("Failed to access NumPy array API capsule") instead of a KeyboardInterrupt.
/// (Not at the module's import: a run without array outputs never loads numpy, ~65 ms.)
fn numpy_loaded(py: Python<'_>) -> PyResult<()> {
    use std::sync::atomic::{AtomicBool, Ordering};
    static LOADED: AtomicBool = AtomicBool::new(false);
    if !LOADED.load(Ordering::Relaxed) {
        py.import("numpy")?;
        LOADED.store(true, Ordering::Relaxed);
    }
    Ok(())
}

fn to_array2<'py>(py: Python<'py>, v: &[[f64; 3]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = v.iter().flat_map(|r| r.iter().cloned()).collect();
    numpy::ndarray::Array2::from_shape_vec((v.len(), 3), flat).unwrap().into_pyarray(py)
}

/// `{"lower": [x, y, z], "upper": [x, y, z], "periodic": [bool; 3]}` (the scenario's `[domain]`).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct DomainArgs {
    lower: [f64; 3],
    upper: [f64; 3],
    periodic: [bool; 3],
}

/// The scenario's resolved `[integrator]` table.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct IntegratorArgs {
    scheme: String,
    adaptive: bool,
    dt: f64,
    dt_min: f64,
    dt_max: f64,
    phi: f64,
    tol: f64,
    target_iterations: u32,
    order: f64,
    gamma: f64,
    rotation: bool,
}

/// One near-field law: `{"alpha1", "beta1", "alpha2", "beta2", "cutoff"}`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct NearFieldArgs {
    alpha1: f64,
    beta1: f64,
    alpha2: f64,
    beta2: f64,
    cutoff: f64,
}

/// The laws as the scenario gives them, which the core completes (`core::law::resolve`):
/// `{"names": [str], "own": [law] (each material's own), "nearfield": near-field law or None,
/// "interactions": [{"pair": [a, b], "law": {some law keys}, "nearfield_given": bool,
/// "nearfield": near-field law or None}], "wall_material": index or None, "wall": {some law
/// keys}}`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct MaterialsArgs {
    names: Vec<String>,
    /// Each a whole law: every key of `core::law::LawKeys::NAMES` (`restitution_velocity` inf:
    /// constant e).
    own: Vec<HashMap<String, f64>>,
    nearfield: Option<NearFieldArgs>,
    interactions: Vec<InteractionArgs>,
    wall_material: Option<usize>,
    wall: HashMap<String, f64>,
}

/// One `[[interactions]]` entry (see `MaterialsArgs`).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct InteractionArgs {
    pair: [usize; 2],
    law: HashMap<String, f64>,
    nearfield_given: bool,
    nearfield: Option<NearFieldArgs>,
}

/// The fluid's flow: `{"type": "uniform", "velocity"}`, `{"type": "shear", "rate", "axis",
/// "gradient", "offset"}` (axes 0–2), `{"type": "vortex", "center", "axis", "rate"}`,
/// `{"type": "grid", "origin", "spacing", "shape", "velocity"}` (velocity `[nx·ny·nz, 3]`, C
/// order); the keys a type does not use may be absent.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct FlowArgs<'py> {
    r#type: String,
    #[pyo3(default)]
    velocity: Option<PyReadonlyArray2<'py, f64>>,
    #[pyo3(default)]
    uniform: Option<[f64; 3]>,
    #[pyo3(default)]
    rate: f64,
    #[pyo3(default)]
    axis: Option<[f64; 3]>,
    #[pyo3(default)]
    flow_axis: usize,
    #[pyo3(default)]
    gradient: usize,
    #[pyo3(default)]
    offset: f64,
    #[pyo3(default)]
    center: [f64; 3],
    #[pyo3(default)]
    origin: [f64; 3],
    #[pyo3(default)]
    spacing: [f64; 3],
    #[pyo3(default)]
    shape: [usize; 3],
}

/// `[fluid]`: `{"density", "viscosity", "flow": FlowArgs, "drag": "zohdi" | "stokes" |
/// "schiller-naumann", "buoyancy"}`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct FluidArgs<'py> {
    density: f64,
    viscosity: f64,
    flow: FlowArgs<'py>,
    drag: String,
    buoyancy: bool,
}

/// `[coulomb]`: `{"cutoff", "permittivity"}`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct CoulombArgs {
    cutoff: f64,
    permittivity: f64,
}

/// What surrounds the particles: `{"fluid": FluidArgs | None, "electric_field",
/// "magnetic_field", "coulomb": CoulombArgs | None, "charged"}`.
#[derive(FromPyObject, Default)]
#[pyo3(from_item_all)]
struct EnvironmentArgs<'py> {
    fluid: Option<FluidArgs<'py>>,
    electric_field: [f64; 3],
    magnetic_field: [f64; 3],
    coulomb: Option<CoulombArgs>,
    charged: bool,
}

fn environment_of(e: EnvironmentArgs<'_>) -> PyResult<core::params::Environment> {
    use core::fluid::{DragLaw, Flow, Fluid, Grid};
    let fluid = match e.fluid {
        None => None,
        Some(f) => {
            let flow = match f.flow.r#type.as_str() {
                "uniform" => Flow::Uniform(f.flow.uniform.unwrap_or_default()),
                "shear" => Flow::Shear { rate: f.flow.rate, axis: f.flow.flow_axis, gradient: f.flow.gradient, offset: f.flow.offset },
                "vortex" => Flow::Vortex { center: f.flow.center, axis: f.flow.axis.unwrap_or([0.0, 0.0, 1.0]), rate: f.flow.rate },
                "grid" => {
                    let v = f.flow.velocity.as_ref().ok_or_else(|| PyValueError::new_err("fluid.field.file: no velocities"))?;
                    Flow::Grid(Box::new(Grid {
                        origin: f.flow.origin,
                        spacing: f.flow.spacing,
                        shape: f.flow.shape,
                        velocity: vec3s(v, "fluid.field.file")?,
                    }))
                }
                t => return Err(PyValueError::new_err(format!("fluid.field.type: unknown flow {t:?}"))),
            };
            let drag = match f.drag.as_str() {
                "zohdi" => DragLaw::Zohdi,
                "stokes" => DragLaw::Stokes,
                "schiller-naumann" => DragLaw::SchillerNaumann,
                d => return Err(PyValueError::new_err(format!("fluid.drag: unknown drag law {d:?}"))),
            };
            Some(Fluid { density: f.density, viscosity: f.viscosity, flow, drag, buoyancy: f.buoyancy })
        }
    };
    Ok(core::params::Environment {
        fluid,
        electric_field: e.electric_field,
        magnetic_field: e.magnetic_field,
        coulomb: e.coulomb.map(|c| core::forces::Coulomb { cutoff: c.cutoff, permittivity: c.permittivity }),
        charged: e.charged,
    })
}

/// A generated group: `{"key", "index", "count", "lower", "upper", "radius_min", "radius_max",
/// "velocity", "velocity_spread", "lattice", "mass" (or None), "density", "material",
/// "fields"}`; `fields`: the value every particle of the group gets of optional fields (those
/// of a physics, by name: its numbers, e.g. `"angular_velocity": [wx, wy, wz]` [rad/s]).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct GroupArgs {
    key: String,
    index: u64,
    count: usize,
    lower: [f64; 3],
    upper: [f64; 3],
    radius_min: f64,
    radius_max: f64,
    velocity: [f64; 3],
    velocity_spread: f64,
    lattice: bool,
    mass: Option<f64>,
    density: f64,
    material: u16,
    fields: HashMap<String, Vec<f64>>,
}

/// One wall, every key present (`None` where the type has no such key): `{"type": "plane" |
/// "cylinder" | "cone" | "mesh", "point", "normal", "hole": {"center", "radius"} | None,
/// "axis", "radii": [r0, r1], "extent": [from, to] | None, "inside", "vertices": [[x, y, z]],
/// "triangles": [[a, b, c]], "velocity", "angular_velocity" (a vector), "center", "material":
/// index | None}`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct WallArgs {
    r#type: String,
    point: Option<[f64; 3]>,
    normal: Option<[f64; 3]>,
    hole: Option<HoleArgs>,
    axis: Option<[f64; 3]>,
    radii: Option<[f64; 2]>,
    extent: Option<[f64; 2]>,
    inside: bool,
    vertices: Option<Vec<[f64; 3]>>,
    triangles: Option<Vec<[u32; 3]>>,
    velocity: [f64; 3],
    angular_velocity: [f64; 3],
    center: [f64; 3],
    material: Option<u16>,
}

/// `{"center": [x, y, z], "radius": r}`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct HoleArgs {
    center: [f64; 3],
    radius: f64,
}

/// `{"lower": [x, y, z], "upper": [x, y, z]}`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct OutletArgs {
    lower: [f64; 3],
    upper: [f64; 3],
}

fn walls_of(walls: Vec<WallArgs>) -> PyResult<Vec<core::Wall>> {
    let need = |v: Option<[f64; 3]>, k: usize, key: &str| v.ok_or_else(|| PyValueError::new_err(format!("walls[{k}].{key}: missing")));
    walls
        .into_iter()
        .enumerate()
        .map(|(k, w)| {
            let shape = match w.r#type.as_str() {
                "plane" => core::Shape::Plane {
                    point: need(w.point, k, "point")?,
                    normal: need(w.normal, k, "normal")?,
                    hole: w.hole.map(|h| core::Hole { center: h.center, radius: h.radius }),
                },
                "cylinder" | "cone" => core::Shape::Tube {
                    point: need(w.point, k, "point")?,
                    axis: need(w.axis, k, "axis")?,
                    radii: w.radii.ok_or_else(|| PyValueError::new_err(format!("walls[{k}].radius: missing")))?,
                    extent: w.extent,
                    inside: w.inside,
                },
                "mesh" => core::Shape::Mesh(Box::new(core::Mesh::new(w.vertices.unwrap_or_default(), w.triangles.unwrap_or_default()))),
                t => return Err(PyValueError::new_err(format!("walls[{k}].type: unknown wall type {t:?}"))),
            };
            let motion = core::Motion { velocity: w.velocity, angular_velocity: w.angular_velocity, center: w.center };
            Ok(core::Wall { shape, motion, material: w.material })
        })
        .collect()
}

fn outlets_of(o: Vec<OutletArgs>) -> Vec<core::Outlet> {
    o.into_iter().map(|o| core::Outlet { lower: o.lower, upper: o.upper }).collect()
}

fn near_field(t: &NearFieldArgs) -> core::NearField {
    core::NearField { alpha1: t.alpha1, beta1: t.beta1, alpha2: t.alpha2, beta2: t.beta2, cutoff: t.cutoff }
}

/// Some keys of a law (`key`: the table they come from, for an unknown name).
fn law_keys(given: &HashMap<String, f64>, key: &str) -> PyResult<core::law::LawKeys> {
    let mut k = core::law::LawKeys::default();
    // (sorted: the same error whatever the dict's order)
    let mut names: Vec<_> = given.keys().collect();
    names.sort();
    for name in names {
        if !k.set(name, given[name]) {
            return Err(PyValueError::new_err(format!("{key}.{name}: not a law key (one of {})", core::law::LawKeys::NAMES.join(", "))));
        }
    }
    Ok(k)
}

fn law_spec(m: MaterialsArgs) -> PyResult<core::law::LawSpec> {
    let interactions = m
        .interactions
        .iter()
        .enumerate()
        .map(|(k, x)| {
            Ok(core::law::Interaction {
                pair: x.pair,
                law: law_keys(&x.law, &format!("interactions[{k}]"))?,
                nearfield: x.nearfield_given.then(|| x.nearfield.as_ref().map(near_field)),
            })
        })
        .collect::<PyResult<_>>()?;
    let own = m
        .own
        .iter()
        .enumerate()
        .map(|(a, given)| {
            let key = format!("materials[{a}]");
            law_keys(given, &key)?.complete().map_err(|k| PyValueError::new_err(format!("{key}.{k}: missing (required)")))
        })
        .collect::<PyResult<_>>()?;
    Ok(core::law::LawSpec {
        own,
        nearfield: m.nearfield.as_ref().map(near_field),
        interactions,
        wall_material: m.wall_material,
        wall: law_keys(&m.wall, "domain.walls")?,
        names: m.names,
    })
}

fn law_dict<'py>(py: Python<'py>, m: &core::Material) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in core::law::law_values(m) {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// The laws `materials` resolve to (the mixing rule and the overrides applied, each law
/// checked): `{"pair": [[law]] (nm × nm), "wall": [law] (nm), "nearfield": [[near-field law
/// or None]]}`, laws as dicts of their keys (`restitution_velocity` inf: constant e).
#[pyfunction]
fn resolve_laws<'py>(py: Python<'py>, materials: MaterialsArgs) -> PyResult<Bound<'py, PyDict>> {
    let t = core::law::resolve(&law_spec(materials)?).map_err(map_err)?;
    let nm = t.len();
    let out = PyDict::new(py);
    let rows =
        (0..nm).map(|a| (0..nm).map(|b| law_dict(py, &t.pair[a * nm + b])).collect::<PyResult<Vec<_>>>()).collect::<PyResult<Vec<_>>>()?;
    out.set_item("pair", rows)?;
    out.set_item("wall", t.wall.iter().map(|m| law_dict(py, m)).collect::<PyResult<Vec<_>>>()?)?;
    let nf = |f: &Option<core::NearField>| -> PyResult<Option<Bound<'py, PyDict>>> {
        f.as_ref()
            .map(|f| {
                let d = PyDict::new(py);
                for (k, v) in [("alpha1", f.alpha1), ("beta1", f.beta1), ("alpha2", f.alpha2), ("beta2", f.beta2), ("cutoff", f.cutoff)] {
                    d.set_item(k, v)?;
                }
                Ok(d)
            })
            .transpose()
    };
    let rows =
        (0..nm).map(|a| (0..nm).map(|b| nf(&t.nearfield[a * nm + b])).collect::<PyResult<Vec<_>>>()).collect::<PyResult<Vec<_>>>()?;
    out.set_item("nearfield", rows)?;
    Ok(out)
}

fn setup(
    domain: DomainArgs,
    integrator: IntegratorArgs,
    gravity: [f64; 3],
    materials: MaterialsArgs,
    environment: EnvironmentArgs<'_>,
) -> PyResult<(core::Domain, core::Params, core::Materials)> {
    let it = integrator;
    let scheme = match it.scheme.as_str() {
        "trapezoidal" => core::Scheme::Trapezoidal,
        "explicit" => core::Scheme::Explicit,
        s => return Err(PyValueError::new_err(format!("integrator.scheme: unknown scheme {s:?}"))),
    };
    let integrator = core::Integrator {
        scheme,
        adaptive: it.adaptive,
        dt: it.dt,
        dt_min: it.dt_min,
        dt_max: it.dt_max,
        phi: it.phi,
        tol: it.tol,
        target_iterations: it.target_iterations,
        order: it.order,
        gamma: it.gamma,
        rotation: it.rotation,
    };
    let table = core::law::resolve(&law_spec(materials)?).map_err(map_err)?;
    // (the first material's laws, for `Params`' one-material fields; the table decides)
    let params = core::Params {
        integrator,
        gravity,
        contact: table.pair[0],
        walls: table.wall[0],
        nearfield: table.nearfield[0],
        environment: environment_of(environment)?,
    };
    Ok((core::Domain::new(domain.lower, domain.upper, domain.periodic).map_err(map_err)?, params, table))
}

/// The optional fields (any exported field by name: `angular_velocity` `[n, 3]`,
/// `inertia_factor`, `charge` `[n]`…) into `st`, as the declaration's widths say.
fn optional_fields(st: &mut core::State, fields: Option<HashMap<String, PyReadonlyArrayDyn<f64>>>) -> PyResult<()> {
    for (name, a) in fields.unwrap_or_default() {
        let a = a.as_array();
        let width = optional_width(&name).map_err(map_err)?;
        if (width == 3 && (a.ndim() != 2 || a.shape()[1] != 3)) || (width == 1 && a.ndim() != 1) {
            return Err(PyValueError::new_err(format!("{name}: expected shape [n{}]", if width == 3 { ", 3" } else { "" })));
        }
        set_optional(st, &name, &a.iter().copied().collect::<Vec<f64>>()).map_err(map_err)?;
    }
    Ok(())
}

/// The width of optional field `name` (a field of a physics: the others are the positional
/// arguments, or assigned).
fn optional_width(name: &str) -> Result<usize, core::Error> {
    match core::State::spec(name).filter(|f| f.physics() != 0) {
        Some(spec) => Ok(spec.width),
        None => Err(core::Error::input(name, "not an optional field (those of rotation and charges)")),
    }
}

/// Sets optional field `name` of every particle of `st` from `flat` (its numbers, particle by
/// particle).
fn set_optional(st: &mut core::State, name: &str, flat: &[f64]) -> Result<(), core::Error> {
    let (n, width) = (st.len(), optional_width(name)?);
    if flat.len() != n * width {
        return Err(core::Error::input(name, format!("{} numbers for {n} particles of {width} each", flat.len())));
    }
    st.set_floats(name, flat)
}

fn materials_of(a: &PyReadonlyArray1<u16>) -> Vec<u16> {
    a.as_array().to_vec()
}

/// A running simulation (see `partflow.Simulation` for the documented wrapper).
#[pyclass(name = "Simulation", module = "partflow._core")]
struct PySimulation {
    inner: core::Simulation,
}

#[pymethods]
impl PySimulation {
    /// Particles `position`, `velocity` `[n, 3]`, `radius`, `mass` `[n]`, `material` `[n]`
    /// (uint16, into `materials["names"]`); keywords as the types above say (`domain`,
    /// `integrator`: the scenario's tables; `gravity`; `materials`).
    #[new]
    #[pyo3(signature = (position, velocity, radius, mass, material, *, domain, integrator, gravity, materials, walls=vec![], outlets=vec![], environment=None, fields=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        position: PyReadonlyArray2<f64>,
        velocity: PyReadonlyArray2<f64>,
        radius: PyReadonlyArray1<f64>,
        mass: PyReadonlyArray1<f64>,
        material: PyReadonlyArray1<u16>,
        domain: DomainArgs,
        integrator: IntegratorArgs,
        gravity: [f64; 3],
        materials: MaterialsArgs,
        walls: Vec<WallArgs>,
        outlets: Vec<OutletArgs>,
        environment: Option<EnvironmentArgs>,
        fields: Option<HashMap<String, PyReadonlyArrayDyn<f64>>>,
    ) -> PyResult<Self> {
        let (walls, outlets) = (walls_of(walls)?, outlets_of(outlets));
        let mut state = core::State::new(
            vec3s(&position, "position")?,
            vec3s(&velocity, "velocity")?,
            radius.as_array().to_vec(),
            mass.as_array().to_vec(),
        );
        optional_fields(&mut state, fields)?;
        let (domain, params, table) = setup(domain, integrator, gravity, materials, environment.unwrap_or_default())?;
        let mut inner = core::Simulation::with_materials(state, materials_of(&material), domain, params, table).map_err(map_err)?;
        inner.set_walls(walls, outlets).map_err(map_err)?;
        Ok(PySimulation { inner })
    }

    /// A simulation of generated groups only, placed by the core in order, each around the
    /// ones before (as `place_group` would place them; no arrays pass through Python).
    /// `groups`: dicts as `GroupArgs` says; the keywords as for the constructor.
    #[staticmethod]
    #[pyo3(signature = (groups, seed, *, domain, integrator, gravity, materials, walls=vec![], outlets=vec![], environment=None))]
    #[allow(clippy::too_many_arguments)]
    fn generated(
        py: Python<'_>,
        groups: Vec<GroupArgs>,
        seed: u64,
        domain: DomainArgs,
        integrator: IntegratorArgs,
        gravity: [f64; 3],
        materials: MaterialsArgs,
        walls: Vec<WallArgs>,
        outlets: Vec<OutletArgs>,
        environment: Option<EnvironmentArgs>,
    ) -> PyResult<Self> {
        let (domain, params, table) = setup(domain, integrator, gravity, materials, environment.unwrap_or_default())?;
        let (walls, outlets) = (walls_of(walls)?, outlets_of(outlets));
        let placing = core::walls::Walls::new(walls.clone(), &domain).map_err(map_err)?;
        let inner = py
            .detach(|| {
                core::on_team(|| {
                    let mut st = core::State::default();
                    let mut material = Vec::new();
                    // each optional field's numbers, particle by particle (every group gives
                    // the same fields)
                    let mut optional: BTreeMap<String, Vec<f64>> = BTreeMap::new();
                    for g in groups {
                        let group = core::generate::Group {
                            count: g.count,
                            lower: g.lower,
                            upper: g.upper,
                            radius_min: g.radius_min,
                            radius_max: g.radius_max,
                            velocity: g.velocity,
                            velocity_spread: g.velocity_spread,
                            lattice: g.lattice,
                        };
                        let mut rng = core::generate::group_rng(seed, g.index);
                        let (p, r, v) =
                            core::generate::place_within(&group, (&st.position, &st.radius), &domain, &placing, &mut rng, &g.key)?;
                        let (mass, density) = (g.mass, g.density);
                        st.mass.extend(r.iter().map(|&r| mass.unwrap_or_else(|| core::generate::sphere_mass(density, r))));
                        material.resize(material.len() + r.len(), g.material);
                        for (name, value) in &g.fields {
                            let flat = optional.entry(name.clone()).or_default();
                            for _ in 0..r.len() {
                                flat.extend_from_slice(value);
                            }
                        }
                        if st.position.is_empty() {
                            // (one group: no copy)
                            (st.position, st.velocity, st.radius) = (p, v, r);
                        } else {
                            st.position.extend_from_slice(&p);
                            st.velocity.extend_from_slice(&v);
                            st.radius.extend_from_slice(&r);
                        }
                    }
                    for (name, flat) in &optional {
                        set_optional(&mut st, name, flat)?;
                    }
                    let mut sim = core::Simulation::with_materials(st, material, domain, params, table)?;
                    sim.set_walls(walls, outlets)?;
                    Ok(sim)
                })
            })
            .map_err(map_err)?;
        Ok(PySimulation { inner })
    }

    /// Number of particles.
    #[getter]
    fn n(&self) -> usize {
        self.inner.len()
    }

    /// Advance to time `t_end` exactly; releases the GIL.
    fn advance_to(&mut self, py: Python<'_>, t_end: f64) -> PyResult<()> {
        let sim = &mut self.inner;
        py.detach(|| sim.advance_to(t_end)).map_err(map_err)
    }

    /// Advance towards `t_end`, at most `max_steps` steps; returns whether `t_end` was reached.
    fn advance_steps(&mut self, py: Python<'_>, t_end: f64, max_steps: u64) -> PyResult<bool> {
        let sim = &mut self.inner;
        py.detach(|| sim.advance_steps(t_end, max_steps)).map_err(map_err)
    }

    /// Everything needed to continue bit for bit, as bytes.
    fn checkpoint<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
        // written straight into the Python bytes object (no second copy of the state)
        pyo3::types::PyBytes::new_with(py, self.inner.checkpoint_len(), |buf| {
            let mut at = 0;
            self.inner.write_checkpoint(&mut |b| {
                buf[at..at + b.len()].copy_from_slice(b);
                at += b.len();
            });
            Ok(())
        })
    }

    /// Writes `prefix` then the checkpoint bytes to `path`, streamed, and syncs the file to
    /// disk (the caller renames it into place).
    fn write_checkpoint_file(&self, py: Python<'_>, path: std::path::PathBuf, prefix: &[u8]) -> PyResult<()> {
        use std::io::Write;
        let sim = &self.inner;
        py.detach(|| -> std::io::Result<()> {
            let f = std::fs::File::create(&path)?;
            let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
            w.write_all(prefix)?;
            let mut err = Ok(());
            sim.write_checkpoint(&mut |b| {
                if err.is_ok() {
                    err = w.write_all(b);
                }
            });
            err?;
            w.into_inner().map_err(|e| e.into_error())?.sync_all()
        })
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", path.display())))
    }

    /// Writes final.csv to `path`: the header, then one row per particle of the fields the
    /// core marks as outputs (`material` by name with `material`, else left out), streamed.
    #[pyo3(signature = (path, material=false))]
    fn write_state_csv(&self, py: Python<'_>, path: std::path::PathBuf, material: bool) -> PyResult<()> {
        let sim = &self.inner;
        let names = material.then_some(&sim.materials.names[..]);
        py.detach(|| -> std::io::Result<()> {
            let mut w = std::io::BufWriter::new(std::fs::File::create(&path)?);
            core::table::write_state(&mut w, &sim.state, sim.physics(), names)?;
            std::io::Write::flush(&mut w)
        })
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", path.display())))
    }

    /// Restores a checkpoint made by a simulation of the same scenario.
    fn restore(&mut self, data: &[u8]) -> PyResult<()> {
        self.inner.restore(data).map_err(map_err)
    }

    /// The contacts that carried an impulse in the last step, as arrays: `i` `[k]` (uint32),
    /// `j` `[k]` (int64: the partner particle, or −1 − feature for a wall feature), `point`,
    /// `normal` `[k, 3]`, `force_normal` `[k]` [N], `force_tangential` `[k, 3]` [N] (the
    /// step's mean forces on i).
    fn contacts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        numpy_loaded(py)?;
        let c = self.inner.contact_records();
        let d = PyDict::new(py);
        let wall = partflow_core::contact::WALL;
        let j: Vec<i64> = c.j.iter().map(|&j| if j >= wall { -1 - (j - wall) as i64 } else { j as i64 }).collect();
        d.set_item("i", c.i.into_pyarray(py))?;
        d.set_item("j", j.into_pyarray(py))?;
        d.set_item("point", to_array2(py, &c.point))?;
        d.set_item("normal", to_array2(py, &c.normal))?;
        d.set_item("force_normal", c.force_normal.into_pyarray(py))?;
        d.set_item("force_tangential", to_array2(py, &c.force_tangential))?;
        Ok(d)
    }

    /// Contacts that carried an impulse in the last step, per particle `[n]`.
    fn contact_counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u32>>> {
        numpy_loaded(py)?;
        Ok(self.inner.contact_counts().into_pyarray(py))
    }

    /// Appends particles (arrays `[k, 3]`, `[k, 3]`, `[k]`, `[k]`, material `[k]` uint16;
    /// optionally `fields`, other exported fields by name: `angular_velocity` `[k, 3]`
    /// [rad/s], `inertia_factor` `[k]`, `charge` `[k]` [C]).
    #[pyo3(signature = (position, velocity, radius, mass, material, fields=None))]
    #[allow(clippy::too_many_arguments)]
    fn add_particles(
        &mut self,
        position: PyReadonlyArray2<f64>,
        velocity: PyReadonlyArray2<f64>,
        radius: PyReadonlyArray1<f64>,
        mass: PyReadonlyArray1<f64>,
        material: PyReadonlyArray1<u16>,
        fields: Option<HashMap<String, PyReadonlyArrayDyn<f64>>>,
    ) -> PyResult<()> {
        let mut st = core::State::new(
            vec3s(&position, "position")?,
            vec3s(&velocity, "velocity")?,
            radius.as_array().to_vec(),
            mass.as_array().to_vec(),
        );
        optional_fields(&mut st, fields)?;
        self.inner.add_particles_of(&st, &materials_of(&material)).map_err(map_err)
    }

    /// One accepted step not passing `t_limit`; returns (dt, iterations, rejected).
    #[pyo3(signature = (t_limit=None))]
    fn step(&mut self, py: Python<'_>, t_limit: Option<f64>) -> PyResult<(f64, u32, u32)> {
        let sim = &mut self.inner;
        let r = py.detach(|| sim.step(t_limit)).map_err(map_err)?;
        Ok((r.dt, r.iterations, r.rejected))
    }

    /// The current record: one entry per `series_columns()` name (floats, counts as ints).
    fn record<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.inner.record();
        let d = PyDict::new(py);
        for c in core::columns::series_columns(self.inner.physics()) {
            match c.value(&r) {
                core::columns::Value::F(x) => d.set_item(c.name, x)?,
                core::columns::Value::I(x) => d.set_item(c.name, x)?,
            }
        }
        Ok(d)
    }

    /// Counters and stage timers of the run so far, as a dict.
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.inner;
        let d = PyDict::new(py);
        d.set_item("steps", s.steps)?;
        d.set_item("rejected", s.rejected)?;
        d.set_item("fast_steps", s.fast_steps)?;
        d.set_item("particle_steps", s.particle_steps)?;
        d.set_item("iterations", s.iterations_total)?;
        d.set_item("sweeps", s.sweeps_total)?;
        d.set_item("updates", s.updates_total)?;
        d.set_item("solves", s.solves_total)?;
        d.set_item("solves_capped", s.solves_capped)?;
        d.set_item("sweep_cap", partflow_core::simulation::MAX_SWEEPS)?;
        d.set_item("unconverged", s.unconverged)?;
        d.set_item("time_neighbor", s.times.neighbor)?;
        d.set_item("time_forces", s.times.forces)?;
        d.set_item("time_contacts", s.times.contacts)?;
        d.set_item("time_integration", s.times.integration)?;
        Ok(d)
    }

    #[getter]
    fn time(&self) -> f64 {
        self.inner.time
    }
    /// Replaces per-particle field `name` between steps: "position" or "velocity" (`[n, 3]`),
    /// checked by the core (a ValueError names the first bad particle; nothing changes then).
    fn set_field(&mut self, name: &str, value: PyReadonlyArray2<f64>) -> PyResult<()> {
        let v = vec3s(&value, name)?;
        match name {
            "position" => self.inner.set_positions(v),
            "velocity" => self.inner.set_velocities(v),
            "angular_velocity" => self.inner.set_angular_velocities(v),
            _ => return Err(PyValueError::new_err(format!("{name}: not a field that can be set (position, velocity, angular_velocity)"))),
        }
        .map_err(map_err)
    }

    /// Per-particle field `name` (any of `fields()`' names; `exported` marks those
    /// `partflow.Simulation` shows as properties) as a new array: `[n]`
    /// or `[n, 3]`, float64, uint16 or uint64 as its kind says.
    fn field<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        numpy_loaded(py)?;
        let col = self.inner.state.column(name);
        Ok(match col {
            Some(core::state::Col::F64(a)) => a.to_vec().into_pyarray(py).into_any(),
            Some(core::state::Col::Vec3(a)) => to_array2(py, a).into_any(),
            Some(core::state::Col::U16(a)) => a.to_vec().into_pyarray(py).into_any(),
            Some(core::state::Col::U64(a)) => a.to_vec().into_pyarray(py).into_any(),
            None => return Err(PyValueError::new_err(format!("no particle field {name:?}"))),
        })
    }
    /// Material names, by index.
    #[getter]
    fn materials(&self) -> Vec<String> {
        self.inner.materials.names.clone()
    }
    /// Per wall: cumulative impulse on it and angular impulse about its centre `[walls, 6]`.
    #[getter]
    fn wall_load<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        numpy_loaded(py)?;
        let flat: Vec<f64> = self.inner.wall_load.iter().flatten().copied().collect();
        Ok(numpy::ndarray::Array2::from_shape_vec((self.inner.wall_load.len(), 6), flat).unwrap().into_pyarray(py))
    }
    /// Checks that the moving walls stay in the domain box until `t_end` [s] (ValueError, one
    /// line, otherwise).
    fn check_walls_until(&self, t_end: f64) -> PyResult<()> {
        self.inner.check_walls_until(t_end).map_err(map_err)
    }
    /// Whether the spheres rotate (`[integrator] rotation`).
    #[getter]
    fn rotation(&self) -> bool {
        self.inner.rotates()
    }
    /// The fluid's velocity [m/s] at `points` `[k, 3]` [m], or None without `[fluid]`.
    fn flow_at<'py>(&self, py: Python<'py>, points: PyReadonlyArray2<f64>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let p = vec3s(&points, "points")?;
        Ok(self.inner.flow_at(&p).map(|u| to_array2(py, &u)))
    }
    /// Per particle `[n]`: the Reynolds number now and the Stokes relaxation time [s], or None
    /// without `[fluid]`.
    fn fluid_numbers<'py>(&self, py: Python<'py>) -> PyResult<Option<TwoArrays<'py>>> {
        let Some((re, tau)) = self.inner.fluid_numbers() else {
            return Ok(None);
        };
        numpy_loaded(py)?;
        Ok(Some((re.into_pyarray(py), tau.into_pyarray(py))))
    }
    /// The physics on in this run, by name ("rotation", "charge", "fluid").
    #[getter]
    fn physics(&self) -> Vec<&'static str> {
        physics_names(self.inner.physics())
    }
    /// Whether any wall's surface moves (a drum turning about its own axis does not).
    #[getter]
    fn walls_moving(&self) -> bool {
        self.inner.walls().surface_speed() > 0.0
    }
    /// The walls' triangles at the current time, for drawing: (vertices `[k, 3]`, triangles
    /// `[m, 3]`, wall of each triangle `[m]`); analytic walls tessellated within the box.
    fn wall_surfaces<'py>(&mut self, py: Python<'py>) -> PyResult<Placed3<'py>> {
        numpy_loaded(py)?;
        let (v, t, w) = self.inner.wall_surfaces();
        let tf: Vec<u32> = t.iter().flatten().copied().collect();
        let tri = numpy::ndarray::Array2::from_shape_vec((t.len(), 3), tf).unwrap().into_pyarray(py);
        Ok((to_array2(py, &v), tri, w.into_pyarray(py)))
    }
}

/// Two per-particle arrays.
type TwoArrays<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// Vertices, triangles and the wall of each triangle.
type Placed3<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<u32>>, Bound<'py, PyArray1<u32>>);

/// (position `[k, 3]`, radius `[k]`, velocity `[k, 3]`) of a placed group.
type Placed<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>);

/// Place a generated group at random without overlap; returns (position, radius, velocity).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (
    key, seed, index, count, region_lower, region_upper, radius_min, radius_max, velocity, velocity_spread,
    lower, upper, periodic, existing_position, existing_radius, lattice=false, walls=vec![]
))]
fn place_group<'py>(
    py: Python<'py>,
    key: &str,
    seed: u64,
    index: u64,
    count: usize,
    region_lower: [f64; 3],
    region_upper: [f64; 3],
    radius_min: f64,
    radius_max: f64,
    velocity: [f64; 3],
    velocity_spread: f64,
    lower: [f64; 3],
    upper: [f64; 3],
    periodic: [bool; 3],
    existing_position: PyReadonlyArray2<f64>,
    existing_radius: PyReadonlyArray1<f64>,
    lattice: bool,
    walls: Vec<WallArgs>,
) -> PyResult<Placed<'py>> {
    let domain = core::Domain::new(lower, upper, periodic).map_err(map_err)?;
    let walls = core::walls::Walls::new(walls_of(walls)?, &domain).map_err(map_err)?;
    let group = core::generate::Group {
        count,
        lower: region_lower,
        upper: region_upper,
        radius_min,
        radius_max,
        velocity,
        velocity_spread,
        lattice,
    };
    let ep = vec3s(&existing_position, "existing_position")?;
    let er = existing_radius.as_array().to_vec();
    let key = key.to_string();
    let (p, r, v) = py
        .detach(|| {
            let mut rng = core::generate::group_rng(seed, index);
            core::generate::place_within(&group, (&ep, &er), &domain, &walls, &mut rng, &key)
        })
        .map_err(map_err)?;
    Ok((to_array2(py, &p), r.into_pyarray(py), to_array2(py, &v)))
}

/// The per-particle fields as the core declares them: dicts of `name`, `kind` ("f64",
/// "vec3", "u16", "u64"), `width`, `fill` (what each number of a particle gets when the field
/// is not given; None: it must be given, or the id), `unit`, `columns`, `saved`, `output`, `exported`, `varies`,
/// `doc`, in declaration order.
#[pyfunction]
fn fields(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    use core::state::{Kind, EXPORTED, OUTPUT, SAVED, VARIES};
    core::state::FIELDS
        .iter()
        .map(|f| {
            let d = PyDict::new(py);
            d.set_item("name", f.name)?;
            d.set_item(
                "kind",
                match f.kind {
                    Kind::F64 => "f64",
                    Kind::Vec3 => "vec3",
                    Kind::U16 => "u16",
                    Kind::U64 => "u64",
                },
            )?;
            d.set_item("width", f.width)?;
            d.set_item(
                "fill",
                match f.fill {
                    core::state::Fill::Value(x) => Some(x),
                    core::state::Fill::Zero => Some(0.0),
                    _ => None,
                },
            )?;
            d.set_item("unit", f.unit)?;
            d.set_item("columns", f.columns.to_vec())?;
            for (k, flag) in [("saved", SAVED), ("output", OUTPUT), ("exported", EXPORTED), ("varies", VARIES)] {
                d.set_item(k, f.has(flag))?;
            }
            d.set_item("physics", physics_names(f.physics()))?;
            d.set_item("doc", f.doc.trim())?;
            Ok(d)
        })
        .collect()
}

/// The physics flags named in `names` ("rotation", "charge", "fluid").
fn physics_of(names: &[String]) -> PyResult<u8> {
    let mut p = 0;
    for n in names {
        match core::state::PHYSICS_NAMES.iter().find(|(_, name)| name == n) {
            Some((flag, _)) => p |= flag,
            None => return Err(PyValueError::new_err(format!("unknown physics {n:?}"))),
        }
    }
    Ok(p)
}

/// The names of the physics flags in `p`.
fn physics_names(p: u8) -> Vec<&'static str> {
    core::state::PHYSICS_NAMES.iter().filter(|(f, _)| p & f != 0).map(|(_, n)| *n).collect()
}

/// The recorded columns in series.csv's order: dicts of `name`, `unit`, `meaning`, `count`
/// (values are ints), `h5md` (kept as an observable in trajectory.h5), `physics` (the physics
/// it needs, by name; empty: always); `physics`: the physics on ("rotation", "charge",
/// "fluid").
#[pyfunction]
#[pyo3(signature = (physics=vec![]))]
fn series_columns(py: Python<'_>, physics: Vec<String>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    core::columns::series_columns(physics_of(&physics)?)
        .iter()
        .map(|c| {
            let d = PyDict::new(py);
            d.set_item("name", c.name)?;
            d.set_item("unit", c.unit)?;
            d.set_item("meaning", c.meaning)?;
            d.set_item("count", c.is_count())?;
            d.set_item("h5md", c.h5md)?;
            d.set_item("physics", physics_names(c.needs))?;
            Ok(d)
        })
        .collect()
}

/// The energy ledger's entries: dicts of `name` (its column), `summary` (its key in the
/// summary's energy, or None), `role` ("dissipated", "supplied", "potential", "external"),
/// `meaning`.
#[pyfunction]
fn ledger_entries(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    use core::ledger::Role;
    core::ledger::ENTRIES
        .iter()
        .map(|e| {
            let d = PyDict::new(py);
            d.set_item("name", e.name)?;
            d.set_item("summary", e.summary)?;
            d.set_item(
                "role",
                match e.role {
                    Role::Dissipated => "dissipated",
                    Role::Supplied => "supplied",
                    Role::Potential => "potential",
                    Role::External => "external",
                },
            )?;
            d.set_item("meaning", e.meaning)?;
            d.set_item("physics", physics_names(e.needs))?;
            Ok(d)
        })
        .collect()
}

/// Heap bytes a particle's fields take (from their declaration).
#[pyfunction]
fn field_bytes() -> usize {
    core::State::BYTES
}

/// Masses of spheres of density `density` and radii `radius` (the core's formula).
#[pyfunction]
fn sphere_masses<'py>(py: Python<'py>, density: f64, radius: PyReadonlyArray1<f64>) -> Bound<'py, PyArray1<f64>> {
    radius.as_array().iter().map(|&r| core::generate::sphere_mass(density, r)).collect::<Vec<f64>>().into_pyarray(py)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySimulation>()?;
    m.add_function(wrap_pyfunction!(place_group, m)?)?;
    m.add_function(wrap_pyfunction!(sphere_masses, m)?)?;
    m.add_function(wrap_pyfunction!(fields, m)?)?;
    m.add_function(wrap_pyfunction!(series_columns, m)?)?;
    m.add_function(wrap_pyfunction!(ledger_entries, m)?)?;
    m.add_function(wrap_pyfunction!(field_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(resolve_laws, m)?)?;
    m.add("SimulationError", m.py().get_type::<SimulationError>())?;
    m.add("PHYSICS", core::state::PHYSICS_NAMES.iter().map(|(_, n)| *n).collect::<Vec<_>>())?;
    Ok(())
}
