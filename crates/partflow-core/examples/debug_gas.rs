use partflow_core::generate::{group_rng, place, Group};
use partflow_core::*;
fn main() {
    let l = 1.5;
    let dom = Domain::new([0.0; 3], [l; 3], [true; 3]).unwrap();
    let g = Group { count: 400, lower: [0.0; 3], upper: [l; 3], radius_min: 0.04, radius_max: 0.06, velocity: [0.0; 3], velocity_spread: 1.0 };
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(3, 0), "p").unwrap();
    let mass = radius.iter().map(|r| 1000.0 * r * r * r).collect();
    let mut integrator = Integrator::default();
    if std::env::args().nth(1).as_deref() == Some("explicit") { integrator.scheme = Scheme::Explicit; integrator.adaptive = false; integrator.dt = 1e-5; }
    let p = Params { integrator, gravity: [0.0; 3], contact: Material::elastic(1.0), walls: Material::elastic(1.0), nearfield: None };
    let mut sim = Simulation::new(State { position, velocity, radius, mass }, dom, p).unwrap();
    let mut ke = sim.record().obs.kinetic_energy;
    while sim.time < 0.3 {
        let r = sim.step(Some(0.3)).unwrap();
        let k2 = sim.record().obs.kinetic_energy;
        if (k2 - ke).abs() > 1e-6 * ke {
            println!("t={:.5} dt={:.2e} it={} dKE={:.3e} contacts={} sweeps={}", sim.time, r.dt, r.iterations, k2 - ke, sim.active_contacts, sim.sweeps_total);
        }
        if (k2 - ke).abs() > 1e-6 * ke {
            for c in sim.last_contacts() { if c.lambda > 0.0 || c.active {
                let v = &sim.state.velocity; let w1 = if c.is_wall() {0.0} else {(0..3).map(|k| (v[c.i as usize][k]-v[c.j as usize][k])*c.n[k]).sum::<f64>()};
                println!("   {} {} lam={:.3e} w0={:.4} w1={:.4} gap0={:.3e} rest={} bias={}", c.i, c.j, c.lambda, c.w0, w1, c.gap0, c.resting, c.bias); } }
        }
        ke = k2;
    }
}
