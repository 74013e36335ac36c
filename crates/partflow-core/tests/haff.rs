//! Many-particle flow against a published result: the homogeneous cooling of a granular gas
//! (Haff 1983; Brilliantov & Pöschel, *Kinetic Theory of Granular Gases*, 2004, ch. 6).
//! With constant restitution e, Enskog's collision frequency ω = 4 n σ² g(σ) √(π T/m) and an
//! energy loss (1 − e²) T per collision, dT/dt = −(1 − e²) ω T / 3, so
//! T(t) = T0 / (1 + t/τ)², τ = 6 / ((1 − e²) ω0), g(σ) by Carnahan–Starling.
mod common;
use common::*;
use partflow_core::generate::{group_rng, place, Group};
use partflow_core::*;

#[test]
fn granular_gas_cools_by_haffs_law() {
    let (n, r, m, e) = (3000usize, 0.05, 1.0, 0.9);
    let sigma = 2.0 * r;
    let nu: f64 = 0.05; // volume fraction
    let l = (n as f64 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r / nu).cbrt();
    let dom = periodic_box(l);
    let g = Group { count: n, lower: [0.0; 3], upper: [l; 3], radius_min: r, radius_max: r, velocity: [0.0; 3], velocity_spread: 1.0, lattice: false };
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(21, 0), "p").unwrap();
    let st = State { position, velocity, radius, mass: vec![m; n] };
    let mut p = params(Scheme::Trapezoidal, e);
    // A collision is resolved when the gap closes within the step, so it happens up to one
    // step early, at a separation up to σ + w Δt: the cross-section grows by O(w Δt / σ).
    // Measured: 0.7 % from Haff at dt_max = 2e-4 (w Δt / σ ≈ 0.2 %), 2.9 % at the
    // displacement-bound steps (~3e-3). This test pins the small-step agreement.
    p.integrator.dt_max = 2e-4;
    let mut sim = Simulation::new(st, dom, p).unwrap();
    let t0 = sim.record().obs.granular_temperature;
    let density = n as f64 / (l * l * l);
    let g_contact = (1.0 - nu / 2.0) / (1.0 - nu).powi(3);
    let omega0 = 4.0 * density * sigma * sigma * g_contact * (std::f64::consts::PI * t0 / m).sqrt();
    let tau = 6.0 / ((1.0 - e * e) * omega0);
    let mut worst: f64 = 0.0;
    for k in 1..=8 {
        let t = k as f64 * 0.25 * tau;
        sim.advance_to(t).unwrap();
        let temp = sim.record().obs.granular_temperature;
        let haff = t0 / (1.0 + t / tau).powi(2);
        worst = worst.max((temp - haff).abs() / haff);
    }
    // T falls to a ninth; Sonine corrections at e = 0.9 are below 1 %, finite-N noise ~1 %
    assert!(worst < 0.02, "largest deviation from Haff's law {:.2} %", 100.0 * worst);
}
