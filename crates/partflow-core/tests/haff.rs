//! Many-particle flow against a published result: the homogeneous cooling of a granular gas
//! (Haff 1983; Brilliantov & Pöschel, *Kinetic Theory of Granular Gases*, 2004, ch. 6).
//! With constant restitution e, Enskog's collision frequency ω = 4 n σ² g(σ) √(π T/m) and an
//! energy loss (1 − e²) T per collision, dT/dt = −(1 − e²) ω T / 3, so
//! T(t) = T0 / (1 + t/τ)², τ = 6 / ((1 − e²) ω0), g(σ) by Carnahan–Starling.
mod common;
use common::*;
use partflow_core::generate::{group_rng, place, Group};
use partflow_core::*;

/// T(t_k)/T0 at t_k = k τ/4, k = 1..=8, for one realisation; also returns τ.
fn cooling_curve(seed: u64) -> (Vec<f64>, f64) {
    let (n, r, m, e) = (3000usize, 0.05, 1.0, 0.9);
    let sigma = 2.0 * r;
    let nu: f64 = 0.05; // volume fraction
    let l = (n as f64 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r / nu).cbrt();
    let dom = periodic_box(l);
    let g = Group {
        count: n,
        lower: [0.0; 3],
        upper: [l; 3],
        radius_min: r,
        radius_max: r,
        velocity: [0.0; 3],
        velocity_spread: 1.0,
        lattice: false,
    };
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(seed, 0), "p").unwrap();
    let st = State::new(position, velocity, radius, vec![m; n]);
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
    let curve = (1..=8)
        .map(|k| {
            sim.advance_to(k as f64 * 0.25 * tau).unwrap();
            sim.record().obs.granular_temperature / t0
        })
        .collect();
    (curve, tau)
}

/// The mean cooling curve of four independent gases (3,000 spheres each) against Haff's law.
/// One realisation scatters by 0.6–2.6 % (measured over seeds 21–24): finite-N fluctuations
/// of the collision rate; the mean of four is within 0.94 %.
#[test]
fn granular_gas_cools_by_haffs_law() {
    let runs: Vec<(Vec<f64>, f64)> = std::thread::scope(|s| {
        let pairs: Vec<_> = [[21, 22], [23, 24]].into_iter().map(|seeds| s.spawn(move || seeds.map(cooling_curve))).collect();
        pairs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let mut worst: f64 = 0.0;
    for k in 0..8 {
        let t_over_tau = (k + 1) as f64 * 0.25;
        let mean = runs.iter().map(|r| r.0[k]).sum::<f64>() / runs.len() as f64;
        let haff = 1.0 / (1.0 + t_over_tau).powi(2);
        worst = worst.max((mean - haff).abs() / haff);
    }
    eprintln!("mean of {} gases: largest deviation from Haff {:.2} %", runs.len(), 100.0 * worst);
    // T falls to a ninth; Sonine corrections at e = 0.9 are below 1 %
    assert!(worst < 0.02, "largest deviation of the mean curve from Haff's law {:.2} %", 100.0 * worst);
}
