//! # partflow-core
//!
//! A particulate-flow engine after T. I. Zohdi, *An Introduction to Modeling and Simulation
//! of Particulate Flows* (SIAM, 2007): polydisperse spheres under external fields, near-field
//! attraction–repulsion, impacts by a coefficient of restitution with a finite contact time,
//! stick–slip friction, and the φ-scheme solved by fixed-point (Jacobi) iteration with adaptive
//! steps. The equations are restated in `docs/model.md`; `ARCHITECTURE.md` describes
//! the data model and the step pipeline.
//!
//! The crate is pure Rust. With the default `parallel` feature the per-particle and per-contact
//! loops run on rayon; every sum is accumulated per particle in a fixed order, so serial and
//! parallel runs give bit-identical results.
#![warn(missing_docs)]

pub mod columns;
pub mod contact;
pub mod domain;
pub mod error;
pub mod fluid;
pub mod forces;
pub mod generate;
pub mod geometry;
pub mod integrate;
pub mod law;
pub mod ledger;
pub mod mesh;
pub mod neighbor;
pub mod observables;
mod par;
pub mod params;
pub mod simulation;
mod solver;
pub mod state;
pub mod table;
pub mod walls;

pub use domain::Domain;
pub use error::Error;
pub use forces::NearField;
pub use mesh::Mesh;
pub use params::{Integrator, Material, Materials, Params, Scheme};
pub use simulation::{ContactRecords, Simulation, StageTimes, StepReport};
pub use state::State;
pub use walls::{Hole, Motion, Outlet, Shape, Wall};

/// Runs `f` on a worker thread of the pool with the pool's other workers waiting actively
/// as its team, as the step loop runs (the caller waits): the parallel loops inside `f`
/// then start at once instead of each waking a sleeping worker, which on a virtual machine
/// took up to milliseconds. For a caller that makes several core calls in a row (the
/// Python binding's generation and set-up); inside a team it just calls `f`.
pub fn on_team<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    par::on_worker(f)
}

/// Sets how many contacts a phase of the Gauss–Seidel sweeps needs before its groups run in
/// parallel (default 1024). For tests that check the parallel path on small systems; results
/// never depend on it.
#[doc(hidden)]
pub fn set_parallel_sweep_min(contacts: usize) {
    solver::PARALLEL_SWEEP_MIN.store(contacts, std::sync::atomic::Ordering::Relaxed);
}

/// A 3-vector `[x, y, z]`.
pub type Vec3 = [f64; 3];

#[inline(always)]
pub(crate) fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
pub(crate) fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
pub(crate) fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
pub(crate) fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline(always)]
pub(crate) fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline(always)]
pub(crate) fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}
