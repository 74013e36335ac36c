//! The step pipeline: neighbour search, smooth forces, contact impulses, the φ-scheme solved
//! by fixed-point iteration, step acceptance and adaptation, the energy ledger.
//!
//! One step from t to t + Δt (see ARCHITECTURE.md for the full pseudocode):
//!
//! ```text
//! build the cell list at r(t) with skin s               (pairs that can meet this step)
//! F(t)   = m g + near-field(r(t))
//! contacts = pairs and walls with gap < s, warm-started if resting last step
//! for K = 1, 2, ..., K_d:
//!     F^(K−1) = m g + near-field(r^(K−1))                (r^0 = r(t))
//!     v_free  = v(t) + Δt/m [φ F^(K−1) + (1−φ) F(t)]
//!     each contact: Jacobi update of its impulse from v_free + the others' impulses
//!     v^K = v_free + Σ impulses / m ;  r^K = r(t) + Δt [φ v^K + (1−φ) v(t)]
//!     ε_K = Σ|r^K − r^(K−1)| / Σ|r^K − r(t)| ;  stop when ε_K ≤ TOL
//! accept (or reject and shrink Δt), book the energy, adapt Δt
//! ```
//!
//! This file is the step controller (the step's size, acceptance, adaptation) and the public
//! face of a run. The two schedules of one attempt: `simulation/general.rs` (the pipeline as
//! above) and, where the smooth forces do not change within a step (no term depends on
//! positions or velocities) or the scheme is explicit, the fast path of
//! `simulation/explicit.rs`: another order of the same kernels (`integrate`, `contact`,
//! `ledger`, the solver) that gives the same numbers bit for bit ([`Simulation::fast_steps`]
//! counts the steps it took). Both take their contacts from `simulation/contacts.rs` (one
//! candidate list, one scan) and call what `simulation/shared.rs` writes once (Verlet
//! validity, warm starts, the solve, ε, the verdict, the step's sums and its commit); walls,
//! outlets and wall loads are `simulation/outlets.rs`; checkpoints `simulation/checkpoint.rs`.
pub use crate::columns::Record;
use crate::contact::{warms, Contact};
use crate::domain::Domain;
use crate::error::Error;
use crate::forces::{At, Forces, PairNearField};
use crate::integrate;
use crate::law::{ContactLaw, LawTable};
pub use crate::ledger::{Entry, Ledger};
use crate::neighbor::{CellList, Neighbors};
use crate::observables::observe;
use crate::params::{Materials, Params, Scheme};
use crate::solver::Solver;
use crate::state::{FieldSpec, State, CHARGE, FIELDS, FLUID, ROTATION};
use crate::walls::{Outlet, Wall, Walls, BOX_FEATURES};
use crate::{add, cross, dot, norm, par, scale, sub, Vec3};
use std::time::Instant;

mod checkpoint;
mod contacts;
mod explicit;
mod general;
mod outlets;
mod shared;
pub use checkpoint::VERSION as CHECKPOINT_VERSION;
use outlets::{tri_row, wall_pending};

/// What one accepted step did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepReport {
    /// The step taken [time].
    pub dt: f64,
    /// Fixed-point iterations of the accepted attempt.
    pub iterations: u32,
    /// Attempts rejected before it.
    pub rejected: u32,
}

/// The contacts of the last accepted step that carried an impulse, one entry each (pairs
/// once, i < j; walls with `j = WALL + feature`), in (i, j) order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ContactRecords {
    /// First particle.
    pub i: Vec<u32>,
    /// Second particle, or `WALL + feature` ([`crate::contact::WALL`]).
    pub j: Vec<u32>,
    /// Contact point [m] (the gap split in proportion to the radii; on the wall).
    pub point: Vec<Vec3>,
    /// Unit normal from i to j (or to the wall).
    pub normal: Vec<Vec3>,
    /// Mean normal force over the step, λ/Δt ≥ 0 [N], pushing i along −normal.
    pub force_normal: Vec<f64>,
    /// Mean tangential (friction) force on i over the step [N].
    pub force_tangential: Vec<Vec3>,
}

/// Wall-clock seconds spent in each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Cell list and neighbour rows.
    pub neighbor: f64,
    /// Gravity and near-field.
    pub forces: f64,
    /// Contact detection and impulse updates.
    pub contacts: f64,
    /// Velocity/position updates, convergence measure, acceptance, ledger.
    pub integration: f64,
}

/// A running simulation: state, parameters, clock, ledger and the scratch buffers of the
/// pipeline (rebuilt every step, never serialised).
#[derive(Debug, Clone)]
pub struct Simulation {
    /// Particle state. Changed by hand between steps? Call
    /// [`state_changed`](Self::state_changed) (the step caches its maximum speed and the
    /// displacement bound of the neighbour rows).
    pub state: State,
    /// The box.
    pub domain: Domain,
    /// Laws and integrator settings (the laws as given at construction; with several
    /// materials, [`materials`](Self::materials) holds them).
    pub params: Params,
    /// The id the next added particle gets (`state.id` holds each particle's).
    pub next_id: u64,
    /// The materials and every pair's laws.
    pub materials: Materials,
    /// Simulated time [time].
    pub time: f64,
    /// Accepted steps.
    pub steps: u64,
    /// Of those, the steps the fast path took (`simulation/explicit.rs`); the others took the
    /// general pipeline. Tests that compare the two schedules assert it.
    pub fast_steps: u64,
    /// Rejected attempts.
    pub rejected: u64,
    /// Σ over accepted steps of the particles stepped (outlets and pours change the count).
    pub particle_steps: u64,
    /// Fixed-point iterations over all accepted steps.
    pub iterations_total: u64,
    /// Contact sweeps over all iterations of accepted and rejected attempts.
    pub sweeps_total: u64,
    /// Contact solves (one per fixed-point iteration with contacts) over all attempts.
    pub solves_total: u64,
    /// Contact updates of their Gauss–Seidel sweeps.
    pub updates_total: u64,
    /// Of those, the solves that stopped at `MAX_SWEEPS` with impulses still changing.
    pub solves_capped: u64,
    /// Neighbour-list builds.
    pub rebuilds: u64,
    /// Accepted steps whose iteration stopped at K_d unconverged (fixed step only).
    pub unconverged: u64,
    /// Step the next attempt starts from [time].
    pub dt_next: f64,
    /// Energy ledger.
    pub ledger: Ledger,
    /// Stage timers.
    pub times: StageTimes,
    /// The last accepted step.
    pub last: StepReport,
    /// Contacts that carried an impulse in the last step.
    pub active_contacts: usize,
    /// Particles removed by the outlets, their mass and the energy they carried out.
    pub discharged: u64,
    /// See [`discharged`](Self::discharged) [mass].
    pub discharged_mass: f64,
    /// See [`discharged`](Self::discharged) [energy].
    pub discharged_energy: f64,
    /// Per wall (of [`set_walls`](Self::set_walls)): the cumulative impulse the particles
    /// gave it and its angular impulse about its (moving) centre, `[px, py, pz, lx, ly, lz]`
    /// [mass·length/time, mass·length²/time]: differences over an interval divided by its
    /// length are the mean force and torque.
    pub wall_load: Vec<[f64; 6]>,
    /// The walls besides the box faces.
    walls: Walls,
    outlets: Vec<Outlet>,
    /// The step the overlap correction's velocity is taken over (the step before landing on a
    /// time shortened it) [time].
    bias_dt: f64,
    /// The wall loads and wall work of the attempt in progress (booked when it is accepted).
    pending_load: Vec<[f64; 6]>,
    pending_work: f64,
    /// Contact laws, looked up by `Contact::law`.
    laws: LawTable,
    /// The smooth force terms.
    forces: Forces,
    gravity_potential0: f64,
    /// Kinetic energy (with the rotational) at the start of the run [J].
    kinetic0: f64,
    /// The pair terms' potential energy at t = 0 (near-field and Coulomb) [J], for the same
    /// guard (+∞ when unknown: a checkpoint older than format 7).
    pair_potential0: f64,
    added_kinetic: f64,
    added_potential: f64,
    accel_max: f64,
    rmin: f64,
    rmax: f64,
    /// The caches: rebuilt when needed, never saved, dropped by a restore.
    cache: Caches,
    prev_contacts: Vec<Contact>,
    prev_dt: f64,
    /// Run every step through the general pipeline (the reference the fast path is tested
    /// against).
    general_pipeline: bool,
    /// The physics flags of the run (`state::ROTATION`, `CHARGE`, `FLUID`), from its
    /// parameters and its first particles.
    physics: u8,
}

/// What a step rebuilds from the state when it needs it (cell list, neighbour rows, contact
/// candidates, the solver's and the schedules' buffers) and what it remembers to skip work (the
/// maximum speed, the displacement bound of the rows). Results never depend on it: a restore
/// drops it whole.
#[derive(Debug, Clone, Default)]
struct Caches {
    cells: CellList,
    nb: Neighbors,
    nb_obs: Neighbors,
    /// Bound on how far any particle has moved since the rows were built [length].
    drift: f64,
    nb_skin: f64,
    nb_valid: bool,
    sv: Solver,
    /// Per particle: the walls within the rows' skin (candidate ids, `WALL + first feature`),
    /// and their mesh triangles `(wall, triangle)`; built with the rows.
    wall_rows: Neighbors,
    tri_start: Vec<u32>,
    tri_list: Vec<(u32, u32)>,
    // general pipeline only (allocated on its first use)
    f0: Vec<Vec3>,
    fit: Vec<Vec3>,
    /// Per entry of `Forces::booked`: its terms' force at the start and at the last iterate.
    booked0: Vec<Vec<Vec3>>,
    booked_it: Vec<Vec<Vec3>>,
    vf_prev: Vec<Vec3>,
    v_new: Vec<Vec3>,
    r_it: Vec<Vec3>,
    r_prev: Vec<Vec3>,
    // the fast path's
    fast: explicit::Scratch,
    /// The accepted step's sums, per block of particles (both schedules).
    blocks: Vec<shared::BlockSums>,
    /// max |v| of the state, when the last commit computed it (cleared when the state changes).
    vmax_cache: Option<f64>,
    /// max |m g| / m over the particles (the smooth acceleration without a near-field).
    gravity_accel: f64,
}

/// Most contact sweeps per fixed-point iteration (a sweep visits only the contacts of the
/// particles whose impulses changed in the last one, so the late sweeps of a slow cluster
/// cost that cluster only).
pub const MAX_SWEEPS: u32 = 200;
/// A contact's impulse has converged when its last change is at most `SWEEP_TOL × TOL` of
/// itself, or when it changes the pair's relative velocity by at most
/// `SWEEP_VEL × SWEEP_DRIFT × R_min / Δt` (`SWEEP_VEL_WALL` for a wall): over the step, half (a
/// tenth) of 10⁻³ R_min, an eighth (a fortieth) of the overlap the correction tolerates
/// ([`crate::contact::SLOP`] × R_small). The
/// relative test alone is out of reach in a resting bed: an impact's impulse spreads through
/// the bed's sticking and sliding contacts at a rate of ~0.95 per Gauss–Seidel sweep, and 40 %
/// of the solves still had contacts changing by more than 1e-6 of themselves after 400 sweeps
/// (docs/model.md §6).
pub const SWEEP_TOL: f64 = 1e-2;
/// See [`SWEEP_TOL`]: the overlap [× R_min] the floors are scaled by (the slop until the slop
/// grew fourfold on 2026-12-25; the floors stayed where they were).
pub const SWEEP_DRIFT: f64 = 1e-3;
/// See [`SWEEP_TOL`]. 0.5 (0.1 until 2026-12-25) needs 2.4–2.9× fewer contact updates on the
/// dense bed, the built-in scenario and the hopper, their heights and the hopper's rate moving
/// by about what one seed differs from another (benchmarks/RESULTS.md, `benchmarks/seeds.py`).
pub const SWEEP_VEL: f64 = 0.5;
/// See [`SWEEP_TOL`]: a wall contact's error is a sphere's way into the wall, kept at a tenth
/// (at 0.3 a gas at 100 m/s in a cone of tests/test_walls.py pushed a sphere 0.11 mm, 4 % of
/// its radius, into the cone; the rough-lined drum there squeezed a pair past R/4 with
/// both floors at 0.5).
pub const SWEEP_VEL_WALL: f64 = 0.1;

enum Attempt {
    Accepted {
        iterations: u32,
        eps: f64,
        eps0: f64,
    },
    Unconverged {
        eps: f64,
        eps0: f64,
    },
    NonFinite,
    MovedTooFar {
        max_disp: f64,
    },
    /// A particle in contact with a wall would end the step on its far side.
    CrossedWall {
        particle: usize,
        feature: u32,
    },
}

impl Simulation {
    /// A simulation of `state` in `domain` under `params`, at t = 0, all of one material
    /// (`params.contact`, `params.walls`, `params.nearfield`). Checks every input: finite
    /// positive values, particles inside the box (wholly, on walled axes), no overlapping
    /// pair, and periodic axes long enough for the minimum image.
    pub fn new(state: State, domain: Domain, params: Params) -> Result<Self, Error> {
        let materials = Materials::single(&params);
        let material = vec![0; state.len()];
        Self::with_materials(state, material, domain, params, materials)
    }

    /// A simulation of particles of several materials: `material[i]` indexes `materials`,
    /// whose tables give every pair's contact and near-field law and each material's law
    /// against the walls (`params.contact`, `params.walls` and `params.nearfield` are not
    /// used). Checks as [`new`](Self::new) does.
    pub fn with_materials(
        mut state: State,
        material: Vec<u16>,
        domain: Domain,
        params: Params,
        materials: Materials,
    ) -> Result<Self, Error> {
        params.validate()?;
        params.environment.validate(domain.lower, domain.upper)?;
        materials.validate()?;
        check_materials(&material, state.len(), materials.len())?;
        state.material = material;
        state.complete(0)?;
        check_drag_step(&params, &state)?;
        let charged = params.environment.charges() || state.charge.iter().any(|&q| q != 0.0);
        let physics = if params.integrator.rotation { ROTATION } else { 0 }
            | if charged { CHARGE } else { 0 }
            | if params.environment.fluid.is_some() { FLUID } else { 0 };
        state.hold_physics(physics);
        check_materials(&state.material, state.len(), materials.len())?;
        let n = state.len();
        let next_id = state.id.iter().max().map_or(0, |&m| m + 1);
        let rmin = state.radius.iter().cloned().fold(f64::INFINITY, f64::min);
        let rmax = state.radius.iter().cloned().fold(0.0, f64::max);
        let len = domain.length();
        let nm = materials.len();
        let laws = LawTable {
            nm,
            gamma: params.integrator.gamma,
            laws: materials.pair.iter().chain(&materials.wall).map(ContactLaw::from).collect(),
        };
        let forces = Forces::new(params.gravity, PairNearField { nm, table: materials.nearfield.clone() }, &params.environment);
        if forces.velocity_dependent() && params.integrator.scheme != Scheme::Explicit && params.integrator.target_iterations < 2 {
            // (K = 1 is no fixed point of a force that depends on v: the first iterate is
            // checked by the second)
            return Err(Error::input(
                "integrator.target_iterations",
                "a force that depends on the velocities (drag, a magnetic field) needs at least 2 iterations",
            ));
        }
        let base = forces.reach();
        for a in 0..3 {
            if domain.periodic[a] && n > 0 && len[a] < 2.0 * (base.max(2.0 * rmax) + 0.5 * rmin) {
                let what = if base <= 2.0 * rmax {
                    "the largest diameter"
                } else if params.environment.coulomb.is_some_and(|c| c.cutoff == base) {
                    "the [coulomb] cutoff"
                } else {
                    "the near-field cutoff"
                };
                return Err(Error::input(
                    format!("domain.upper[{a}]"),
                    format!(
                        "periodic box length {} is below twice the interaction range {} ({what} plus a quarter of the smallest diameter)",
                        len[a],
                        base.max(2.0 * rmax) + 0.5 * rmin
                    ),
                ));
            }
        }
        for i in 0..n {
            let (r, rad) = (state.position[i], state.radius[i]);
            if !inside_domain(&domain, r, rad) {
                return Err(Error::input(format!("particles.position[{i}]"), "outside the domain"));
            }
            state.position[i] = domain.wrap(r);
        }
        let mut sim = Simulation {
            dt_next: params.integrator.dt,
            gravity_potential0: 0.0,
            kinetic0: 0.0,
            pair_potential0: 0.0,
            added_kinetic: 0.0,
            added_potential: 0.0,
            accel_max: norm(params.gravity),
            state,
            domain,
            params,
            next_id,
            materials,
            laws,
            discharged: 0,
            discharged_mass: 0.0,
            discharged_energy: 0.0,
            wall_load: Vec::new(),
            walls: Walls::default(),
            outlets: Vec::new(),
            pending_load: Vec::new(),
            bias_dt: 0.0,
            pending_work: 0.0,
            forces,
            time: 0.0,
            steps: 0,
            fast_steps: 0,
            rejected: 0,
            particle_steps: 0,
            iterations_total: 0,
            unconverged: 0,
            sweeps_total: 0,
            updates_total: 0,
            solves_total: 0,
            solves_capped: 0,
            rebuilds: 0,
            ledger: Ledger::default(),
            times: StageTimes::default(),
            last: StepReport::default(),
            active_contacts: 0,
            rmin,
            rmax,
            cache: Caches::default(),
            prev_contacts: Vec::new(),
            prev_dt: 0.0,
            general_pipeline: false,
            physics,
        };
        sim.state_changed();
        if let Some((i, j)) = sim.first_overlap() {
            return Err(Error::input(format!("particles.position[{j}]"), format!("overlaps particle {i}")));
        }
        let g = sim.params.gravity;
        sim.gravity_potential0 = -par::sum(n, |i| sim.state.mass[i] * dot(g, sim.state.position[i]));
        let st = &sim.state;
        sim.kinetic0 = par::sum(n, |i| 0.5 * st.mass[i] * dot(st.velocity[i], st.velocity[i]) + st.rotational_energy(i));
        sim.pair_potential0 = sim.pair_energies().iter().sum();
        Ok(sim)
    }

    /// The first overlapping pair `(i, j)`, i < j, if any (overlap beyond 1e-9 of the radius).
    pub fn first_overlap(&mut self) -> Option<(usize, usize)> {
        let st = &self.state;
        self.cache.cells.build(&st.position, &st.radius, &self.domain, 0.0, 0.0, &mut self.cache.nb_obs);
        let mut best: Option<(usize, usize)> = None;
        for i in 0..st.len() {
            for &j in self.cache.nb_obs.of(i) {
                let j = j as usize;
                let d = norm(self.domain.delta(st.position[i], st.position[j]));
                if d < (st.radius[i] + st.radius[j]) * (1.0 - 1e-9) {
                    let p = (i.min(j), i.max(j));
                    if best.is_none_or(|b| (p.1, p.0) < (b.1, b.0)) {
                        best = Some(p);
                    }
                }
            }
        }
        best
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.state.len()
    }

    /// True without particles.
    pub fn is_empty(&self) -> bool {
        self.state.is_empty()
    }

    /// The contacts of the last accepted step (for diagnostics and tests).
    pub fn last_contacts(&self) -> &[Contact] {
        &self.prev_contacts
    }

    /// Whether the spheres rotate (`[integrator] rotation`).
    pub fn rotates(&self) -> bool {
        self.params.integrator.rotation
    }

    /// The physics flags of the run: `state::ROTATION`, `CHARGE` (any charge, `[coulomb]`, an
    /// electric or magnetic field), `FLUID` (`[fluid]`).
    pub fn physics(&self) -> u8 {
        self.physics
    }

    /// The fluid's velocity u [m/s] at each of `points` [m] (None without `[fluid]`).
    pub fn flow_at(&self, points: &[Vec3]) -> Option<Vec<Vec3>> {
        let f = self.params.environment.fluid.as_ref()?;
        Some(points.iter().map(|&r| f.flow.at(r)).collect())
    }

    /// Per particle, its Reynolds number Re = 2 R ρ_f |u − v| / μ_f now and its Stokes
    /// relaxation time τ = m / (6π μ_f R) [s] (None without `[fluid]`).
    pub fn fluid_numbers(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        let f = self.params.environment.fluid.as_ref()?;
        let st = &self.state;
        let re = (0..st.len())
            .map(|i| {
                let u = f.flow.at(st.position[i]);
                f.reynolds(st.radius[i], norm(sub(u, st.velocity[i])))
            })
            .collect();
        let tau = (0..st.len()).map(|i| st.mass[i] / (6.0 * std::f64::consts::PI * f.viscosity * st.radius[i])).collect();
        Some((re, tau))
    }

    /// The per-particle fields this run holds, in declaration order (those of a physics only
    /// while it is on).
    pub fn fields(&self) -> impl Iterator<Item = &'static FieldSpec> {
        let physics = self.physics;
        FIELDS.iter().filter(move |f| f.held(physics))
    }

    /// The pair terms' potential energies now [J]: near-field, Coulomb (a neighbour list of
    /// their reach is built for them).
    pub(super) fn pair_energies(&mut self) -> [f64; 2] {
        let reach = self.forces.reach();
        if reach > 0.0 && !self.is_empty() {
            self.cache.cells.build(&self.state.position, &self.state.radius, &self.domain, reach, 0.0, &mut self.cache.nb_obs);
            let (a, b) = self.forces.pair_energies(&At::of_state(&self.state, &self.state.material, &self.cache.nb_obs, &self.domain));
            [a, b]
        } else {
            [0.0, 0.0]
        }
    }

    /// Σ of the pair terms' energies now [J]; None without pair terms (nothing to book).
    pub(super) fn pair_energy(&mut self) -> Option<f64> {
        (self.forces.reach() > 0.0).then(|| self.pair_energies().iter().sum())
    }

    /// How much the pair terms' energy changed since it was `before` ([`pair_energy`]) [J],
    /// moved into the correction guard's reference (`pair_potential0`): a change the caller
    /// books as brought in or carried out. None without pair terms.
    ///
    /// [`pair_energy`]: Self::pair_energy
    pub(super) fn pair_change_since(&mut self, before: Option<f64>) -> Option<f64> {
        let change = self.pair_energy()? - before?;
        self.pair_potential0 += change;
        Some(change)
    }

    /// Current observables, potential energies and ledger. Builds a neighbour list for the
    /// near-field energy when there is a near-field.
    pub fn record(&mut self) -> Record {
        let obs = observe(&self.state.velocity, &self.state.mass);
        let [nfe, ee] = self.pair_energies();
        let potential = self.gravity_potential0 + self.ledger.potential_change() + nfe;
        Record {
            time: self.time,
            dt: self.last.dt,
            iterations: self.last.iterations,
            obs,
            rotational_energy: if self.rotates() && !self.is_empty() {
                let st = &self.state;
                par::sum(st.len(), |i| st.rotational_energy(i))
            } else {
                0.0
            },
            // (a run without charges adds nothing: not even the sign of a zero changes)
            potential_energy: if self.forces.coulomb() { potential + ee } else { potential },
            nearfield_energy: nfe,
            electric_energy: ee,
            ledger: self.ledger,
            contacts: self.active_contacts,
            added_energy: self.added_energy(),
            discharged: self.discharged,
            discharged_mass: self.discharged_mass,
            discharged_energy: self.discharged_energy,
        }
    }

    /// Advances until `time == t_end` exactly (the last step is shortened to land on it).
    pub fn advance_to(&mut self, t_end: f64) -> Result<(), Error> {
        par::on_worker(|| {
            while self.time < t_end {
                self.step(Some(t_end))?;
            }
            Ok(())
        })
    }

    /// Like [`advance_to`](Self::advance_to) but stops after `max_steps` accepted steps;
    /// returns whether `t_end` was reached. Lets a caller look up (signals, progress) without
    /// changing the step sequence.
    pub fn advance_steps(&mut self, t_end: f64, max_steps: u64) -> Result<bool, Error> {
        par::on_worker(|| {
            let mut k = 0;
            while self.time < t_end && k < max_steps {
                self.step(Some(t_end))?;
                k += 1;
            }
            Ok(self.time >= t_end)
        })
    }

    /// The contacts that carried an impulse in the last accepted step, as data (force chains):
    /// see [`ContactRecords`]. Geometry at the end of the step; forces are the step's mean,
    /// impulse / Δt. Empty right after a restore (a checkpoint keeps the resting contacts'
    /// impulses, not their geometry) until the next step.
    pub fn contact_records(&self) -> ContactRecords {
        let st = &self.state;
        let dt = if self.prev_dt > 0.0 { self.prev_dt } else { f64::NAN };
        let mut out = ContactRecords::default();
        // (a restored run's contacts carry their impulses, not their geometry, until the next
        // step: they are left out)
        for c in self.prev_contacts.iter().filter(|c| c.n != [0.0; 3]) {
            let i = c.i as usize;
            let (ri, rad_i) = (st.position[i], st.radius[i]);
            let point = if c.is_wall() {
                add(ri, scale(c.n, rad_i + c.gap0))
            } else {
                let j = c.j as usize;
                let dist = norm(self.domain.delta(ri, st.position[j]));
                add(ri, crate::contact::pair_lever(c.n, rad_i, st.radius[j], dist))
            };
            out.i.push(c.i);
            out.j.push(c.j);
            out.point.push(point);
            out.normal.push(c.n);
            out.force_normal.push(c.lambda / dt);
            out.force_tangential.push(scale(c.ft, 1.0 / dt));
        }
        out
    }

    /// Contacts that carried an impulse in the last step, per particle `[n]`.
    pub fn contact_counts(&self) -> Vec<u32> {
        // prev_contacts holds only contacts that carried an impulse
        let mut c = vec![0u32; self.len()];
        for k in &self.prev_contacts {
            c[k.i as usize] += 1;
            if !k.is_wall() {
                c[k.j as usize] += 1;
            }
        }
        c
    }

    /// Appends particles of the first material (a pour); see
    /// [`add_particles_of`](Self::add_particles_of).
    pub fn add_particles(&mut self, add: &State) -> Result<(), Error> {
        self.add_particles_of(add, &vec![0; add.len()])
    }

    /// Appends particles of materials `material` `[k]` (a pour). They must not overlap
    /// anything (checked by the caller); their potential energy joins the ledger's reference
    /// so the balance stays closed.
    pub fn add_particles_of(&mut self, add: &State, material: &[u16]) -> Result<(), Error> {
        check_materials(material, add.len(), self.materials.len())?;
        let mut add = add.clone();
        add.material = material.to_vec();
        add.id.clear();
        add.complete(self.next_id)?;
        check_materials(&add.material, add.len(), self.materials.len())?;
        check_drag_step(&self.params, &add)?;
        if self.physics & CHARGE == 0 {
            if let Some(i) = add.charge.iter().position(|&q| q != 0.0) {
                return Err(Error::input(format!("particles.charge[{i}]"), "a run without charges cannot take charged particles"));
            }
        }
        self.next_id += add.len() as u64;
        self.append(add);
        Ok(())
    }

    /// Appends the particles of the complete state `add` (every field, by the declaration),
    /// their positions wrapped into the box; their energy joins the ledger's reference.
    fn append(&mut self, mut add: State) {
        let g = self.params.gravity;
        for i in 0..add.len() {
            let (r, v, m) = (add.position[i], add.velocity[i], add.mass[i]);
            self.gravity_potential0 -= m * dot(g, r);
            self.added_potential -= m * dot(g, r);
            self.added_kinetic += 0.5 * m * dot(v, v);
            add.position[i] = self.domain.wrap(r);
        }
        add.hold_physics(self.physics);
        for i in 0..add.len() {
            self.added_kinetic += add.rotational_energy(i);
        }
        // the pair terms' energy the new particles bring (near-field, Coulomb)
        let before = self.pair_energy();
        self.state.extend(&add);
        self.state_changed();
        if let Some(brought) = self.pair_change_since(before) {
            self.added_potential += brought;
        }
    }

    /// Replaces the positions `[n, 3]` [m] between steps (a caller steering the run): each
    /// finite, inside the box (wholly, on walled axes; wrapped on periodic ones) and on the
    /// particles' side of every wall, no two overlapping; else an error naming the first
    /// offending particle and nothing changes. The change of gravitational potential energy
    /// joins [`added_energy`](Self::added_energy) (the balance stays closed), and the last
    /// step's contacts no longer warm-start the next.
    pub fn set_positions(&mut self, position: Vec<Vec3>) -> Result<(), Error> {
        let n = self.len();
        if position.len() != n {
            return Err(Error::input("position", format!("{} positions for {n} particles", position.len())));
        }
        for (i, &r) in position.iter().enumerate() {
            if !r.iter().all(|x| x.is_finite()) {
                return Err(Error::input(format!("position[{i}]"), "must be finite"));
            }
            if !inside_domain(&self.domain, r, self.state.radius[i]) {
                return Err(Error::input(format!("position[{i}]"), "outside the domain"));
            }
            if let Some(k) = self.walls.outside(r, self.state.radius[i]) {
                return Err(Error::input(format!("position[{i}]"), format!("outside walls[{k}]")));
            }
        }
        let wrapped: Vec<Vec3> = position.iter().map(|&r| self.domain.wrap(r)).collect();
        // (the pair terms' energy changes with the places too: booked as brought in)
        let pair_before = self.pair_energy();
        let old = std::mem::replace(&mut self.state.position, wrapped);
        if let Some((i, j)) = self.first_overlap() {
            self.state.position = old;
            self.state_changed();
            return Err(Error::input(format!("position[{j}]"), format!("overlaps particle {i}")));
        }
        // potential energy of the new places, against the old (the reference moves with it)
        let (g, m) = (self.params.gravity, &self.state.mass);
        let (new, now) = (&self.state.position, &old);
        let d = -par::sum(n, |i| m[i] * dot(g, sub(new[i], now[i])));
        self.gravity_potential0 += d;
        self.added_potential += d;
        self.prev_contacts.clear();
        self.active_contacts = 0;
        self.state_changed();
        if let Some(brought) = self.pair_change_since(pair_before) {
            self.added_potential += brought;
        }
        Ok(())
    }

    /// Replaces the velocities `[n, 3]` [m/s] between steps: each finite, else an error naming
    /// the first and nothing changes. The change of kinetic energy joins
    /// [`added_energy`](Self::added_energy).
    pub fn set_velocities(&mut self, velocity: Vec<Vec3>) -> Result<(), Error> {
        let n = self.len();
        if velocity.len() != n {
            return Err(Error::input("velocity", format!("{} velocities for {n} particles", velocity.len())));
        }
        if let Some(i) = velocity.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
            return Err(Error::input(format!("velocity[{i}]"), "must be finite"));
        }
        let m = &self.state.mass;
        let ke = |v: &[Vec3]| par::sum(n, |i| 0.5 * m[i] * dot(v[i], v[i]));
        let d = ke(&velocity) - ke(&self.state.velocity);
        self.added_kinetic += d;
        self.state.velocity = velocity;
        self.state_changed();
        Ok(())
    }

    /// Stops the run when the overlap correction has given the particles more energy than every
    /// real source together (their kinetic energy at the start, what pours and changes by
    /// hand brought in, the walls' work, the potential energy released): its energy is then
    /// no longer a small repair of round-off overlaps but the run's main source (a sphere
    /// grazing a curved wall at 1,000 m/s went from 5.2 kJ to 193 kJ, paid by 2.3 MJ of
    /// correction), and the physics is wrong.
    fn check_correction(&mut self) -> Result<(), Error> {
        let corr = self.ledger[Entry::Correction];
        if corr <= 0.0 {
            return Ok(());
        }
        let released = (-self.ledger.potential_change()).max(0.0);
        let external: f64 = Entry::ALL
            .iter()
            .filter(|&&e| crate::ledger::ENTRIES[e as usize].role == crate::ledger::Role::External)
            .map(|&e| self.ledger[e].max(0.0))
            .sum();
        let mut sources = self.kinetic0 + self.added_kinetic.max(0.0) + external + released;
        if corr > sources {
            // (only then: what the pair terms released takes a neighbour pass)
            if let Some(now) = self.pair_energy() {
                sources += (self.pair_potential0 - now).max(0.0);
            }
        }
        if corr > sources.max(f64::MIN_POSITIVE) {
            return Err(Error::Diverged {
                time: self.time,
                step: self.steps,
                reason: format!(
                    "the overlap correction has given the particles {corr:.4e} J, more than all real sources ({sources:.4e} J): \
                     overlaps grow faster than the steps resolve them (a sphere too fast for a curved wall?)"
                ),
            });
        }
        Ok(())
    }

    /// The error that stops the run when a contact of the step just taken began with an
    /// overlap deeper than a quarter radius (R/4 against a wall, R_eff/2 between spheres: R/4
    /// for two alike): the contacts no longer resolve it (spheres squeezed between walls
    /// closer than their diameter, or crushed by a wall into a bed), and what follows would
    /// be wrong physics. `fast`: the fast path took the step (its contacts number their
    /// particles compactly). Called before an outlet renumbers the particles; the step's
    /// bookkeeping is finished before the error is returned.
    fn squeezed(&self, fast: bool) -> Option<Error> {
        let most = |c: &Contact| (if c.is_wall() { 0.25 } else { 0.5 }) * c.r_eff;
        let c = self.cache.sv.contacts.iter().find(|c| c.gap0 < -most(c))?;
        let global = |l: u32| if fast { self.cache.fast.glob[l as usize] as usize } else { l as usize };
        let i = global(c.i);
        let (other, bound) = if c.j < crate::contact::WALL {
            (format!("particle {}", global(c.j)), "R_i R_j / (2 (R_i + R_j)), a quarter radius for two alike")
        } else if c.j - crate::contact::WALL < BOX_FEATURES {
            (format!("box face {}", c.j - crate::contact::WALL), "a quarter of its radius")
        } else {
            (format!("walls[{}]", self.walls.wall_of(c.j - crate::contact::WALL)), "a quarter of its radius")
        };
        Some(Error::Diverged {
            time: self.time,
            step: self.steps,
            reason: format!(
                "particle {i} overlaps {other} by {:.3e}, more than the {:.3e} it may ({bound}): the contacts no longer \
                 resolve it (spheres squeezed between walls closer than a diameter, a wall driving spheres into others, or a \
                 sphere too fast for a curved wall)",
                -c.gap0,
                most(c)
            ),
        })
    }

    /// Replaces the angular velocities `[n, 3]` [rad/s] between steps (rotation on): each
    /// finite, else an error naming the first and nothing changes. The change of rotational
    /// energy joins [`added_energy`](Self::added_energy).
    pub fn set_angular_velocities(&mut self, w: Vec<Vec3>) -> Result<(), Error> {
        let n = self.len();
        if !self.rotates() {
            return Err(Error::input("angular_velocity", "the spheres do not rotate ([integrator] rotation = false)"));
        }
        if w.len() != n {
            return Err(Error::input("angular_velocity", format!("{} angular velocities for {n} particles", w.len())));
        }
        if let Some(i) = w.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
            return Err(Error::input(format!("angular_velocity[{i}]"), "must be finite"));
        }
        let mut trial = std::mem::take(&mut self.state);
        let old = std::mem::replace(&mut trial.angular_velocity, w);
        let checked = trial.validate();
        let w = std::mem::replace(&mut trial.angular_velocity, old);
        self.state = trial;
        if let Err(e) = checked {
            return Err(Error::input("angular_velocity", e.to_string()));
        }
        let before = par::sum(n, |i| self.state.rotational_energy(i));
        self.state.angular_velocity = w;
        let after = par::sum(n, |i| self.state.rotational_energy(i));
        self.added_kinetic += after - before;
        self.state_changed();
        Ok(())
    }

    /// Kinetic + gravitational energy brought in by added particles [energy]: the ledger's
    /// reference grows by it.
    pub fn added_energy(&self) -> f64 {
        self.added_kinetic + self.added_potential
    }

    /// Takes one accepted step, not passing `t_limit`. Rejected attempts are retried with a
    /// smaller step (adaptive) or a wider skin (fixed step).
    pub fn step(&mut self, t_limit: Option<f64>) -> Result<StepReport, Error> {
        let ip = self.params.integrator;
        let adaptive = ip.adaptive && ip.scheme == Scheme::Trapezoidal;
        let mut rejected = 0u32;
        let mut skin_factor = 1.0;
        loop {
            let mut dt = if adaptive { self.dt_next } else { ip.dt };
            let nominal = dt;
            let mut cap = f64::INFINITY;
            let mut clamped = false;
            if let Some(t) = t_limit {
                let remaining = t - self.time;
                // land exactly on t_limit; also absorb a sliver shorter than 1e-6 Δt (12,500
                // fixed steps of 2e-5 s summed to 3e-14 s short of t = 0.25: the landing step
                // of 3e-14 s that followed, warm-started by the ratio below, flung a sphere to
                // 104 m/s)
                if dt >= remaining * (1.0 - 1e-6) {
                    dt = remaining;
                    clamped = true;
                }
            }
            if self.is_empty() {
                // nothing to integrate (a pour that has not started)
                self.time += dt;
                self.steps += 1;
                self.last = StepReport { dt, iterations: 0, rejected };
                return Ok(self.last);
            }
            // displacement estimate: no particle may move more than half the skin
            let vmax = match self.cache.vmax_cache {
                Some(v) => v,
                None => par::max(self.len(), |i| norm(self.state.velocity[i])),
            };
            let amax = self.accel_max;
            let s_cap = 0.5 * self.rmin;
            // a sphere moves at most at v_max, a wall's surface at its surface speed: their
            // relative move bounds what the skin must cover and what a step may take (a mesh
            // box moving at 10 m/s passed through spheres it met between two steps)
            let (vmax_p, vmax) = (vmax, vmax + self.walls.surface_speed());
            if adaptive {
                let d = |dt: f64| vmax * dt + amax * dt * dt;
                if 4.0 * d(dt) > s_cap {
                    let lim = if amax > 0.0 { (-vmax + (vmax * vmax + amax * s_cap).sqrt()) / (2.0 * amax) } else { s_cap / (4.0 * vmax) };
                    // every step advances time by at least dt_min, or the run stops (a speed
                    // that overflows, or one so high that the bound allows no step)
                    if !(lim >= ip.dt_min) {
                        return Err(Error::Diverged {
                            time: self.time,
                            step: self.steps,
                            reason: format!(
                                "{} moves at {:.3e}: the step that keeps every move below R_min/8 is {lim:.3e}, below dt_min = {:e}",
                                self.culprit(vmax_p).0,
                                self.culprit(vmax_p).1,
                                ip.dt_min
                            ),
                        });
                    }
                    dt = dt.min(lim);
                    cap = lim;
                    clamped = true;
                }
            }
            let d_est = vmax * dt + amax * dt * dt;
            // a fixed step must keep every move well below a radius, or collisions pass through
            // one another and through the walls: stop rather than return wrong physics
            if !adaptive && !(d_est <= s_cap) {
                let ok = if amax > 0.0 { (-vmax + (vmax * vmax + 4.0 * amax * s_cap).sqrt()) / (2.0 * amax) } else { s_cap / vmax };
                let (who, v) = self.culprit(vmax_p);
                let what = if vmax_p * dt + amax * dt * dt <= s_cap {
                    // (the particles alone would do: a wall's surface is what moves too far)
                    format!("moves {who} (speed up to {v:.3e}) and the particles by up to {d_est:.3e} relative to each other")
                } else {
                    format!("moves {who} (speed {v:.3e}) by up to {:.3e}", vmax_p * dt + amax * dt * dt)
                };
                return Err(Error::Diverged {
                    time: self.time,
                    step: self.steps,
                    reason: format!(
                        "the fixed step dt = {dt:e} {what}, more than half the smallest radius ({s_cap:.3e}), so its collisions \
                         cannot be resolved; take integrator.dt below {ok:.3e} or adaptive = true"
                    ),
                });
            }
            // The skin only has to exceed twice the largest move (every pair that can meet
            // this step is then a candidate); the floor keeps it from vanishing at rest. The
            // explicit path's candidate list costs per pair within its skin, so it keeps a
            // lower floor.
            let floor = if ip.scheme == Scheme::Explicit { 0.01 } else { 0.05 };
            let mut skin = (4.0 * d_est).max(floor * self.rmin) * skin_factor;
            if adaptive {
                skin = skin.min(s_cap.max(4.0 * d_est));
            }
            self.check_periodic_reach(skin)?;
            self.walls.set_time(self.time);
            // the overlap correction spreads over the step the run would take, not over a step
            // shortened to land on a time: a landing step of 4e-8 s after steps of 6e-5 s
            // pushed the overlaps of a hopper's bed apart at 1500 times their speed (3 J of
            // correction energy into a 0.3 J bed)
            self.bias_dt = dt.max(nominal.min(cap));
            // the fast path: explicit (one force evaluation per step), or smooth forces that do
            // not change within the step (the fixed point then needs no force evaluation)
            let fast = (ip.scheme == Scheme::Explicit || !self.forces.vary_within_step()) && !self.general_pipeline;
            match if fast { self.attempt_fast(dt, skin, vmax_p)? } else { self.attempt(dt, skin)? } {
                Attempt::Accepted { iterations, eps, eps0 } => {
                    // (before an outlet renumbers the particles)
                    let squeezed = self.squeezed(fast);
                    self.book_walls(dt);
                    if !self.outlets.is_empty() {
                        self.discharge();
                    }
                    let report = StepReport { dt, iterations, rejected };
                    self.last = report;
                    self.steps += 1;
                    self.fast_steps += fast as u64;
                    self.particle_steps += self.len() as u64;
                    self.iterations_total += iterations as u64;
                    if let Some(e) = squeezed {
                        return Err(e);
                    }
                    self.check_correction()?;
                    if adaptive {
                        let phi = self.contraction(iterations, eps, eps0);
                        if !clamped {
                            self.dt_next = (phi * dt).min(ip.dt_max);
                        } else if phi < 1.0 {
                            self.dt_next = self.dt_next.min(phi * dt);
                        }
                    }
                    return Ok(report);
                }
                Attempt::Unconverged { eps, eps0 } => {
                    rejected += 1;
                    self.rejected += 1;
                    let phi = self.contraction(ip.target_iterations, eps, eps0).min(0.9);
                    self.dt_next = phi * dt;
                }
                Attempt::NonFinite => {
                    rejected += 1;
                    self.rejected += 1;
                    if !adaptive {
                        return Err(Error::Diverged { time: self.time, step: self.steps, reason: "non-finite state".into() });
                    }
                    self.dt_next = dt / 10.0;
                }
                Attempt::CrossedWall { particle, feature } => {
                    rejected += 1;
                    self.rejected += 1;
                    if !adaptive {
                        let what = if feature < BOX_FEATURES {
                            format!("box face {feature}")
                        } else {
                            format!("walls[{}]", self.walls.wall_of(feature))
                        };
                        return Err(Error::Diverged {
                            time: self.time,
                            step: self.steps,
                            reason: format!("particle {particle} would cross {what} in one step: the fixed step is too long for its speed"),
                        });
                    }
                    // a curved wall turns away from the start's contact normal: a shorter step
                    self.dt_next = 0.5 * dt;
                }
                Attempt::MovedTooFar { max_disp } => {
                    rejected += 1;
                    self.rejected += 1;
                    if adaptive {
                        self.dt_next = dt * (0.45 * skin / max_disp).min(0.5);
                        self.accel_max = self.accel_max.max(2.0 * max_disp / (dt * dt));
                    } else {
                        skin_factor *= 2.0 * max_disp / skin + 1.0;
                        if !skin_factor.is_finite() || skin_factor > 1e6 {
                            return Err(Error::Diverged {
                                time: self.time,
                                step: self.steps,
                                reason: "particles move too far in one step".into(),
                            });
                        }
                    }
                }
            }
            if adaptive && self.dt_next < ip.dt_min {
                return Err(Error::Diverged {
                    time: self.time,
                    step: self.steps,
                    reason: match self.fluid_numbers().and_then(|(_, tau)| tau.into_iter().reduce(f64::min)) {
                        // (a drag stiffer than the steps allowed: the fixed point needs Δt ≲ τ)
                        Some(tau) if tau < 100.0 * ip.dt_min => format!(
                            "step fell below dt_min = {:e}: the fluid's Stokes time m/(6π μ R) of the quickest sphere is {tau:.3e} s, \
                             which the steps must resolve (lower integrator.dt_min, or take larger or denser spheres)",
                            ip.dt_min
                        ),
                        _ => {
                            // (what drove it, when the smooth forces are out of all proportion)
                            let (f0, st) = (&self.cache.f0, &self.state);
                            let worst = (0..f0.len().min(st.len()))
                                .map(|i| (i, norm(f0[i]) / st.mass[i]))
                                .fold(None, |b: Option<(usize, f64)>, x| if b.is_none_or(|b| !(x.1 <= b.1)) { Some(x) } else { b });
                            match worst {
                                Some((i, a)) if !(a < 1e12) => format!(
                                    "step fell below dt_min = {:e}: the smooth forces give particle {i} {} \
                                     (check the fields, charges and fluid for their units)",
                                    ip.dt_min,
                                    if a.is_finite() {
                                        format!("an acceleration of {a:.3e} m/s²")
                                    } else {
                                        "a force beyond the floats".into()
                                    }
                                ),
                                _ => format!("step fell below dt_min = {:e}", ip.dt_min),
                            }
                        }
                    },
                });
            }
        }
    }

    /// What moves fastest, for error messages: the fastest wall surface ("walls[k]'s
    /// surface") where it outruns the particles' `vmax`, else the fastest particle, and its
    /// speed.
    fn culprit(&self, vmax: f64) -> (String, f64) {
        match self.walls.fastest() {
            Some((k, s)) if s > vmax => (format!("walls[{k}]'s surface"), s),
            _ => {
                let (i, v) = self.fastest();
                (format!("particle {i}"), v)
            }
        }
    }

    /// The fastest particle and its speed (for error messages).
    fn fastest(&self) -> (usize, f64) {
        let v = &self.state.velocity;
        (0..v.len()).map(|i| (i, norm(v[i]))).fold((0, 0.0), |a, b| if b.1 > a.1 || b.1.is_nan() { b } else { a })
    }

    /// Φ_K of docs/model.md §6, clamped to [0.1, 2] (ε_K can be exactly 0, e.g. free flight).
    fn contraction(&self, k: u32, eps: f64, eps0: f64) -> f64 {
        let ip = self.params.integrator;
        if !(eps > 0.0) || !(eps0 > 0.0) {
            return 2.0;
        }
        let p = ip.order;
        let phi = (ip.tol / eps0).powf(1.0 / (p * ip.target_iterations as f64)) / (eps / eps0).powf(1.0 / (p * k as f64));
        if phi.is_finite() {
            phi.clamp(0.1, 2.0)
        } else {
            0.1
        }
    }

    /// The contact sweeps' tolerance for a step of `dt` (see [`SWEEP_TOL`]).
    pub(crate) fn sweep_tol(&self, dt: f64) -> crate::solver::SweepTol {
        let floor = SWEEP_DRIFT * self.rmin / dt;
        crate::solver::SweepTol { rel: SWEEP_TOL * self.params.integrator.tol, vel: SWEEP_VEL * floor, vel_wall: SWEEP_VEL_WALL * floor }
    }

    /// Forgets every cache (a restored run rebuilds them; results never depend on them).
    fn drop_caches(&mut self) {
        self.cache = Caches::default();
        self.state_changed();
    }

    /// Call after changing `state` by hand between steps: drops what the last step cached
    /// about it.
    pub fn state_changed(&mut self) {
        self.rmin = self.state.radius.iter().cloned().fold(f64::INFINITY, f64::min);
        self.rmax = self.state.radius.iter().cloned().fold(0.0, f64::max);
        self.cache.vmax_cache = None;
        self.cache.fast.cand_skin = 0.0;
        self.cache.nb_valid = false;
        let (g, m) = (self.params.gravity, &self.state.mass);
        self.cache.gravity_accel = par::max(self.state.len(), |i| norm([m[i] * g[0], m[i] * g[1], m[i] * g[2]]) / m[i]);
    }

    /// Bytes held on the heap by the state and every buffer of the pipeline (capacities), by
    /// part: what the memory of a run is made of.
    pub fn heap_bytes(&self) -> Vec<(&'static str, usize)> {
        fn b<T>(v: &Vec<T>) -> usize {
            v.capacity() * std::mem::size_of::<T>()
        }
        let st = &self.state;
        let sv = &self.cache.sv;
        let fs = &self.cache.fast;
        vec![
            ("state", b(&st.position) + b(&st.velocity) + b(&st.radius) + b(&st.mass)),
            ("cell list", self.cache.cells.heap_bytes()),
            ("neighbour rows", b(&self.cache.nb.start) + b(&self.cache.nb.list) + b(&self.cache.nb_obs.start) + b(&self.cache.nb_obs.list)),
            ("contacts", b(&sv.contacts) + b(&self.prev_contacts) + fs.chunks.iter().map(b).sum::<usize>() + b(&fs.chunks)),
            (
                "contact solver",
                b(&sv.pc_start)
                    + b(&sv.pc_list)
                    + b(&sv.kcount)
                    + b(&sv.coupled)
                    + b(&sv.touched)
                    + b(&sv.v_free)
                    + b(&sv.imp)
                    + b(&sv.imp_rest)
                    + sv.scratch_bytes(),
            ),
            (
                "general pipeline",
                b(&self.cache.f0)
                    + b(&self.cache.fit)
                    + b(&self.cache.vf_prev)
                    + b(&self.cache.v_new)
                    + b(&self.cache.r_it)
                    + b(&self.cache.r_prev),
            ),
            ("explicit path", fs.heap_bytes() + b(&self.cache.blocks)),
        ]
    }

    /// Runs every step through the general pipeline instead of the fast path (explicit, or
    /// trapezoidal without a near-field); both give the same numbers bit for bit, which is
    /// what the tests compare.
    pub fn set_general_pipeline(&mut self, on: bool) {
        self.general_pipeline = on;
    }
}

/// A fixed step must resolve the fluid's drag: the explicit scheme is unstable beyond
/// Δt = 2τ, the φ-scheme's fixed point does not converge beyond Δt = τ/φ, with τ = m/(6π μ_f
/// R) the Stokes relaxation time of the quickest sphere (a higher Re shortens it further).
/// The adaptive step finds its own.
fn check_drag_step(params: &Params, state: &State) -> Result<(), Error> {
    let ip = &params.integrator;
    let explicit = ip.scheme == Scheme::Explicit;
    let Some(f) = &params.environment.fluid else { return Ok(()) };
    if ip.adaptive && !explicit {
        return Ok(());
    }
    let tau = (0..state.len())
        .map(|i| state.mass[i] / (6.0 * std::f64::consts::PI * f.viscosity * state.radius[i]))
        .fold(f64::INFINITY, f64::min);
    let most = if explicit { 2.0 * tau } else { tau / ip.phi.max(1e-300) };
    if ip.dt >= most {
        return Err(Error::input(
            "integrator.dt",
            format!(
                "the fixed step {:e} s is beyond {} the fluid's Stokes relaxation time τ = m/(6π μ R) = {tau:e} s of the quickest sphere: the drag would {}; take dt below {most:e} s (or adaptive = true)",
                ip.dt,
                if explicit { "twice" } else { "1/φ times" },
                if explicit { "blow up" } else { "not converge" },
            ),
        ));
    }
    Ok(())
}

/// Whether a sphere at `r` of radius `rad` lies in the box: wholly on walled axes, its centre on
/// periodic ones.
fn inside_domain(domain: &Domain, r: Vec3, rad: f64) -> bool {
    (0..3).all(|a| {
        if domain.periodic[a] {
            r[a] >= domain.lower[a] && r[a] < domain.upper[a]
        } else {
            r[a] - rad >= domain.lower[a] && r[a] + rad <= domain.upper[a]
        }
    })
}

/// `material` must give each of `n` particles one of `nm` materials.
fn check_materials(material: &[u16], n: usize, nm: usize) -> Result<(), Error> {
    if material.len() != n {
        return Err(Error::input("particles.material", format!("{} material indices for {n} particles", material.len())));
    }
    if let Some(i) = material.iter().position(|&m| m as usize >= nm) {
        return Err(Error::input(format!("particles.material[{i}]"), format!("{} is not one of the {nm} materials", material[i])));
    }
    Ok(())
}
