use partflow_core::generate::{group_rng, place, Group};
use partflow_core::*;
fn main() {
    let dom = Domain::new([0.0; 3], [0.2; 3], [false; 3]).unwrap();
    let g = Group { count: 600, lower: [0.0; 3], upper: [0.2, 0.2, 0.2], radius_min: 0.008, radius_max: 0.008, velocity: [0.0; 3], velocity_spread: 0.0 };
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(1, 0), "p").unwrap();
    let mass = radius.iter().map(|r| 2500.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r).collect();
    let mut m = Material::elastic(0.5); m.friction_static = 0.5; m.friction_dynamic = 0.4;
    let p = Params { integrator: Integrator::default(), gravity: [0.0, 0.0, -9.81], contact: m, walls: m, nearfield: None };
    let mut sim = Simulation::new(State { position, velocity, radius, mass }, dom, p).unwrap();
    let t_end: f64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(0.2);
    while sim.time < t_end {
        let rej = sim.rejected; let sw = sim.sweeps_total;
        match sim.step(Some(t_end)) {
            Ok(r) => { if sim.steps % 20 == 0 || sim.rejected > rej { let rec = sim.record(); println!("t={:.4} dt={:.2e} it={} rej={} sweeps={} contacts={} ke={:.3e}", sim.time, r.dt, r.iterations, sim.rejected - rej, sim.sweeps_total - sw, rec.contacts, rec.obs.kinetic_energy); } }
            Err(e) => { println!("{e}"); break; }
        }
    }
}
