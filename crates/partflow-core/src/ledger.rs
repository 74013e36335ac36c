//! The energy ledger (docs/model.md §3–4): what the contacts remove and add, and the change of the
//! gravitational potential along the path. Each contact's share is [`contact_energy`], the one
//! formula both schedules of the step book with.
use crate::contact::Contact;
use crate::{dot, Vec3};

/// Cumulative energy bookkeeping [energy].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Ledger {
    /// Kinetic energy removed by normal impacts (restitution), ≥ 0 up to round-off.
    pub impact: f64,
    /// Kinetic energy removed by friction, ≥ 0.
    pub friction: f64,
    /// Energy added by the overlap correction, ≥ 0.
    pub correction: f64,
    /// Change of the gravitational potential energy since t = 0 (−Σ m g·Δr over the path,
    /// so periodic wrapping does not break it).
    pub gravity_potential_change: f64,
    /// Work of the moving walls on the particles, Σ P·v_wall over their contacts' impulses P.
    pub wall_work: f64,
}

/// What contact `c` did to the energy over its step, given the pair's relative end velocity
/// `d1` (v_i − v_j, or v_i against a wall): `[impact, correction, friction]`. The work of an
/// impulse is the impulse times the mean of the start and end velocities:
/// impact λ (w0 + w1 + bias)/2 (the bias is the correction's own share, booked apart as
/// λ bias/2), friction −f_t·(dv0 + d1)/2.
#[inline(always)]
pub fn contact_energy(c: &Contact, d1: Vec3) -> [f64; 3] {
    [
        if c.lambda > 0.0 { c.lambda * (c.w0 + dot(d1, c.n) + c.bias) * 0.5 } else { 0.0 },
        0.5 * c.lambda * c.bias,
        if c.ft != [0.0; 3] { -0.5 * (dot(c.ft, c.dv0) + dot(c.ft, d1)) } else { 0.0 },
    ]
}
