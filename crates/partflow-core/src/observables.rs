//! Observables of a state: energies, granular temperature, momentum (docs/model.md §7, 2.21–2.30).
use crate::{par, Vec3};

/// Bulk quantities of one state. Energies in [energy], momentum in [mass·length/time].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Observables {
    /// Σ ½ m_i |v_i|².
    pub kinetic_energy: f64,
    /// ½ M |v_cm|², the kinetic energy of the centre of mass.
    pub bulk_kinetic_energy: f64,
    /// Σ ½ m_i |v_i − v_cm|² = kinetic − bulk.
    pub relative_kinetic_energy: f64,
    /// Σ m_i |v_i − v_cm|² / (3N) [energy].
    pub granular_temperature: f64,
    /// Σ m_i v_i.
    pub momentum: Vec3,
}

/// Computes [`Observables`] from velocities `[n, 3]` and masses `[n]`.
pub fn observe(velocity: &[Vec3], mass: &[f64]) -> Observables {
    let n = velocity.len();
    if n == 0 {
        return Observables::default();
    }
    let total_mass = par::sum(n, |i| mass[i]);
    let mut p = [0.0; 3];
    for (k, pk) in p.iter_mut().enumerate() {
        *pk = par::sum(n, |i| mass[i] * velocity[i][k]);
    }
    let vcm = [p[0] / total_mass, p[1] / total_mass, p[2] / total_mass];
    let ke = par::sum(n, |i| {
        let v = velocity[i];
        0.5 * mass[i] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    });
    let rel = par::sum(n, |i| {
        let v = velocity[i];
        let d = [v[0] - vcm[0], v[1] - vcm[1], v[2] - vcm[2]];
        0.5 * mass[i] * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    });
    let bulk = 0.5 * total_mass * (vcm[0] * vcm[0] + vcm[1] * vcm[1] + vcm[2] * vcm[2]);
    Observables {
        kinetic_energy: ke,
        bulk_kinetic_energy: bulk,
        relative_kinetic_energy: rel,
        granular_temperature: 2.0 * rel / (3.0 * n as f64),
        momentum: p,
    }
}
