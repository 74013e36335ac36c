//! Plain parameter structs. Every field documents its meaning, unit and default; the scenario
//! file (`[integrator]`, `[contact]`, `[domain.walls]`, `[forces]`) fills them.
use crate::error::Error;
pub use crate::forces::Environment;
use crate::forces::NearField;
use crate::Vec3;

/// Time-integration scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    /// The φ-scheme of docs/model.md §6 solved by fixed-point (Jacobi) iteration.
    Trapezoidal,
    /// Fixed-step explicit scheme, one force evaluation per step (symplectic Euler:
    /// velocity first, then position with the new velocity), as explicit DEM codes do.
    Explicit,
}

/// Impact and friction law of one pair of materials (docs/model.md §3–4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// e_o, the coefficient of restitution at low speed, in [0, 1]. Required.
    pub restitution: f64,
    /// v* [length/time] of the velocity-dependent law (2.50); `f64::INFINITY` means constant e.
    pub restitution_velocity: f64,
    /// e⁻, lower bound of the velocity-dependent law (default 0).
    pub restitution_min: f64,
    /// μ_s, static friction coefficient (default 0).
    pub friction_static: f64,
    /// μ_d ≤ μ_s, dynamic friction coefficient (default 0).
    pub friction_dynamic: f64,
    /// μ_r ≥ 0, rolling resistance: the resisting angular impulse is at most μ_r R_eff λ
    /// (default 0; read only with rotation on).
    pub rolling_friction: f64,
    /// μ_tw ≥ 0, twisting resistance, at most μ_tw R_eff λ (default 0; with rotation on).
    pub twisting_friction: f64,
}

impl Material {
    /// A constant-e, frictionless law.
    pub fn elastic(e: f64) -> Self {
        Material {
            restitution: e,
            restitution_velocity: f64::INFINITY,
            restitution_min: 0.0,
            friction_static: 0.0,
            friction_dynamic: 0.0,
            rolling_friction: 0.0,
            twisting_friction: 0.0,
        }
    }

    /// Checks ranges; `key` is the scenario table the values came from.
    pub fn validate(&self, key: &str) -> Result<(), Error> {
        let e = self.restitution;
        if !(0.0..=1.0).contains(&e) {
            return Err(Error::input(format!("{key}.restitution"), format!("{e} is not in [0, 1]")));
        }
        if !(self.restitution_velocity > 0.0) {
            return Err(Error::input(format!("{key}.restitution_velocity"), "must be > 0"));
        }
        if !(self.restitution_min >= 0.0) {
            return Err(Error::input(format!("{key}.restitution_min"), format!("{} must be ≥ 0", self.restitution_min)));
        }
        if self.restitution_min > e {
            return Err(Error::input(format!("{key}.restitution_min"), format!("{} exceeds restitution = {e}", self.restitution_min)));
        }
        if !(self.friction_static >= 0.0 && self.friction_static.is_finite()) {
            return Err(Error::input(format!("{key}.friction_static"), "must be a finite number ≥ 0"));
        }
        if !(self.friction_dynamic >= 0.0) {
            return Err(Error::input(format!("{key}.friction_dynamic"), format!("{} must be ≥ 0", self.friction_dynamic)));
        }
        if self.friction_dynamic > self.friction_static {
            return Err(Error::input(
                format!("{key}.friction_dynamic"),
                format!("{} exceeds friction_static = {}", self.friction_dynamic, self.friction_static),
            ));
        }
        for (name, v) in [("rolling_friction", self.rolling_friction), ("twisting_friction", self.twisting_friction)] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(Error::input(format!("{key}.{name}"), format!("{v} must be a finite number ≥ 0")));
            }
        }
        Ok(())
    }
}

/// Integrator settings (`[integrator]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Integrator {
    /// Scheme (default trapezoidal).
    pub scheme: Scheme,
    /// Adapt Δt (docs/model.md §6); ignored by the explicit scheme (default true).
    pub adaptive: bool,
    /// First step, or the fixed step [time] (default 1e-4).
    pub dt: f64,
    /// Smallest step before the run stops [time] (default 1e-9).
    pub dt_min: f64,
    /// Largest step [time] (default 1e-3).
    pub dt_max: f64,
    /// φ ∈ [0, 1], the weight of the new state (default 0.5).
    pub phi: f64,
    /// TOL of the fixed-point iteration (default 1e-4).
    pub tol: f64,
    /// K_d, desired (and, when adaptive, largest) number of iterations (default 10).
    pub target_iterations: u32,
    /// p, order of the contraction in Φ_K (default 2).
    pub order: f64,
    /// γ = δt / Δt, the contact time as a fraction of the step, in (0, 1] (default 0.01).
    pub gamma: f64,
    /// Whether the spheres rotate (angular velocities, torques from friction, rolling and
    /// twisting resistance; default false: the book's point masses).
    pub rotation: bool,
}

impl Default for Integrator {
    fn default() -> Self {
        Integrator {
            scheme: Scheme::Trapezoidal,
            adaptive: true,
            dt: 1e-4,
            dt_min: 1e-9,
            dt_max: 1e-3,
            phi: 0.5,
            tol: 1e-4,
            target_iterations: 10,
            order: 2.0,
            gamma: 0.01,
            rotation: false,
        }
    }
}

impl Integrator {
    /// Checks ranges and `dt_min ≤ dt ≤ dt_max` when adaptive.
    pub fn validate(&self) -> Result<(), Error> {
        let k = "integrator";
        for (name, v) in [("dt", self.dt), ("dt_min", self.dt_min), ("dt_max", self.dt_max), ("tol", self.tol), ("order", self.order)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(Error::input(format!("{k}.{name}"), format!("{v} must be a finite number > 0")));
            }
        }
        if !(0.0..=1.0).contains(&self.phi) {
            return Err(Error::input(format!("{k}.phi"), format!("{} is not in [0, 1]", self.phi)));
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(Error::input(format!("{k}.gamma"), format!("{} is not in (0, 1]", self.gamma)));
        }
        if self.target_iterations < 1 {
            return Err(Error::input(format!("{k}.target_iterations"), "must be ≥ 1"));
        }
        if self.dt_min > self.dt_max {
            return Err(Error::input(format!("{k}.dt_min"), format!("{} exceeds dt_max = {}", self.dt_min, self.dt_max)));
        }
        if self.adaptive && self.scheme == Scheme::Trapezoidal && !(self.dt_min..=self.dt_max).contains(&self.dt) {
            return Err(Error::input(
                format!("{k}.dt"),
                format!("{} is not in [dt_min, dt_max] = [{}, {}]", self.dt, self.dt_min, self.dt_max),
            ));
        }
        Ok(())
    }
}

/// Everything but the particles and the box.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// Integrator settings.
    pub integrator: Integrator,
    /// Gravity g [length/time²] (default zero).
    pub gravity: Vec3,
    /// Particle–particle impact and friction law.
    pub contact: Material,
    /// Particle–wall law (walls are infinite-mass partners at rest).
    pub walls: Material,
    /// Near-field attraction–repulsion, if any.
    pub nearfield: Option<NearField>,
    /// The fluid, the fields and the charges' pair force (default: none of them).
    pub environment: Environment,
}

/// Several materials: every pair's contact and near-field law, and each material's law
/// against the walls (`[[materials]]`, `[[interactions]]`, `[domain.walls]`). Indices are those
/// of [`crate::Simulation::material`].
#[derive(Debug, Clone, PartialEq)]
pub struct Materials {
    /// Names, for outputs and error messages.
    pub names: Vec<String>,
    /// `names.len()²` laws, row-major and symmetric: `pair[a * nm + b]`.
    pub pair: Vec<Material>,
    /// Each material's law against the walls.
    pub wall: Vec<Material>,
    /// `names.len()²` near-field laws (row-major, symmetric); `None`: the pair feels none.
    pub nearfield: Vec<Option<NearField>>,
}

impl Materials {
    /// One material with the laws of `params` (`contact`, `walls`, `nearfield`).
    pub fn single(params: &Params) -> Self {
        Materials { names: vec!["default".into()], pair: vec![params.contact], wall: vec![params.walls], nearfield: vec![params.nearfield] }
    }

    /// Number of materials.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// True without materials.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Checks sizes, symmetry and every law's ranges.
    pub fn validate(&self) -> Result<(), Error> {
        let nm = self.len();
        if nm == 0 || nm > u16::MAX as usize {
            return Err(Error::input("materials", format!("{nm} materials (1 to {} allowed)", u16::MAX)));
        }
        if self.pair.len() != nm * nm || self.nearfield.len() != nm * nm || self.wall.len() != nm {
            return Err(Error::input("materials", "the pair, wall and near-field tables do not match the names"));
        }
        for a in 0..nm {
            for b in 0..nm {
                let key = format!("interactions[{}, {}]", self.names[a], self.names[b]);
                if self.pair[a * nm + b] != self.pair[b * nm + a] || self.nearfield[a * nm + b] != self.nearfield[b * nm + a] {
                    return Err(Error::input(key, "the table is not symmetric"));
                }
                self.pair[a * nm + b].validate(&key)?;
                if let Some(nf) = &self.nearfield[a * nm + b] {
                    nf.validate_as(&format!("{key}.nearfield"))?;
                }
            }
            self.wall[a].validate(&format!("domain.walls[{}]", self.names[a]))?;
        }
        Ok(())
    }
}

impl Params {
    /// Checks every part.
    pub fn validate(&self) -> Result<(), Error> {
        self.integrator.validate()?;
        for (i, g) in self.gravity.iter().enumerate() {
            if !g.is_finite() {
                return Err(Error::input(format!("forces.gravity[{i}]"), "must be finite"));
            }
        }
        self.contact.validate("contact")?;
        self.walls.validate("domain.walls")?;
        if let Some(nf) = &self.nearfield {
            nf.validate()?;
        }
        Ok(())
    }
}
