//! The φ-scheme's update formulas (docs/model.md §6), each written once: every schedule of the
//! step (the general pipeline, the fast path, its compact copies) calls these, so they round
//! the same way.
use crate::Vec3;

/// v_free = v + Δt/m [φ F_new + (1 − φ) F_start]: the end velocity without contact impulses.
#[inline(always)]
pub fn v_free(v: Vec3, m: f64, f_new: Vec3, f_start: Vec3, dt: f64, phi: f64) -> Vec3 {
    let s = dt / m;
    std::array::from_fn(|c| v[c] + s * (phi * f_new[c] + (1.0 - phi) * f_start[c]))
}

/// v' = v_free + P/m: the end velocity with the impulse sum P (`inv_m` = 1/m, which every
/// caller takes as `1.0 / m`: one division, not three, in the solver's inner loop).
#[inline(always)]
pub fn v_end(v_free: Vec3, imp: Vec3, inv_m: f64) -> Vec3 {
    std::array::from_fn(|c| v_free[c] + imp[c] * inv_m)
}

/// r' = r + Δt [θ v' + (1 − θ) v].
#[inline(always)]
pub fn moved(r: Vec3, v_end: Vec3, v: Vec3, dt: f64, theta: f64) -> Vec3 {
    std::array::from_fn(|c| r[c] + dt * (theta * v_end[c] + (1.0 - theta) * v[c]))
}

/// The work of a smooth force over a step [J]: its impulse Δt [φ F_new + (1 − φ) F_start]
/// (the share it has in v_free) times the mean of the start and end velocities, which is
/// its share of the kinetic energy's change ½ m (v'² − v²) = Σ impulses · (v + v')/2.
#[inline(always)]
pub fn work(f_new: Vec3, f_start: Vec3, dt: f64, phi: f64, v: Vec3, v_end: Vec3) -> f64 {
    let j: Vec3 = std::array::from_fn(|c| dt * (phi * f_new[c] + (1.0 - phi) * f_start[c]));
    0.5 * (j[0] * (v[0] + v_end[0]) + j[1] * (v[1] + v_end[1]) + j[2] * (v[2] + v_end[2]))
}
