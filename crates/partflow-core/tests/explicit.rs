//! The fast path (explicit scheme; trapezoidal without a near-field) against the general
//! pipeline: the same numbers, bit for bit.
mod common;
use common::*;
use partflow_core::generate::{group_rng, place, Group};
use partflow_core::ledger::Entry;
use partflow_core::*;

fn bits(v: &[[f64; 3]]) -> Vec<[u64; 3]> {
    v.iter().map(|x| x.map(f64::to_bits)).collect()
}

/// Runs `sim` to `t` twice, on the fast path and on the general pipeline, and checks that
/// every position, velocity, ledger entry, counter and contact agrees bit for bit.
fn same_both_ways(sim: &Simulation, t: f64) -> Simulation {
    let mut fast = sim.clone();
    let mut dense = sim.clone();
    dense.set_general_pipeline(true);
    fast.advance_to(t).unwrap();
    dense.advance_to(t).unwrap();
    assert_eq!(fast.steps, dense.steps);
    // each run took the schedule it was meant to, every step since `sim`
    let (steps, fast_steps) = (fast.steps - sim.steps, fast.fast_steps - sim.fast_steps);
    assert!(steps > 0 && fast_steps == steps && dense.fast_steps == sim.fast_steps, "schedules taken: {fast_steps} of {steps} fast");
    assert_eq!(fast.sweeps_total, dense.sweeps_total, "sweeps");
    assert!(bits(&fast.state.position) == bits(&dense.state.position), "positions differ");
    assert!(bits(&fast.state.velocity) == bits(&dense.state.velocity), "velocities differ");
    let (a, b) = (fast.record(), dense.record());
    // every ledger entry, bit for bit
    for (k, e) in partflow_core::ledger::ENTRIES.iter().enumerate() {
        assert_eq!(
            a.ledger.values[k].to_bits(),
            b.ledger.values[k].to_bits(),
            "{} {} vs {}",
            e.name,
            a.ledger.values[k],
            b.ledger.values[k]
        );
    }
    assert_eq!(fast.contact_counts(), dense.contact_counts());
    let key = |s: &Simulation| s.last_contacts().iter().map(|c| (c.i, c.j, c.lambda.to_bits(), c.resting)).collect::<Vec<_>>();
    assert_eq!(key(&fast), key(&dense));
    fast
}

fn group(count: usize, upper: [f64; 3], r: (f64, f64), spread: f64) -> Group {
    Group { count, lower: [0.0; 3], upper, radius_min: r.0, radius_max: r.1, velocity: [0.0; 3], velocity_spread: spread, lattice: false }
}

fn explicit(e: f64, dt: f64) -> Params {
    let mut p = params(Scheme::Explicit, e);
    p.integrator.dt = dt;
    p.contact.friction_static = 0.5;
    p.contact.friction_dynamic = 0.3;
    p.walls = p.contact;
    p
}

/// A polydisperse bed settling under gravity in a walled box: impacts, resting contacts with
/// warm starts, coupled Gauss–Seidel sweeps, walls, friction, the overlap correction.
#[test]
fn settling_bed_matches_general_pipeline() {
    let dom = open_box(0.1);
    let (position, radius, velocity) =
        place(&group(400, [0.1; 3], (0.004, 0.006), 0.05), (&[], &[]), &dom, &mut group_rng(5, 0), "p").unwrap();
    let mass = radius.iter().map(|r| 2500.0 * 4.19 * r * r * r).collect();
    let mut p = explicit(0.4, 2e-5);
    p.gravity = [0.0, 0.0, -9.81];
    let sim = Simulation::new(State::new(position, velocity, radius, mass), dom, p).unwrap();
    let done = same_both_ways(&sim, 0.15);
    assert!(done.last_contacts().iter().filter(|c| c.resting).count() > 100, "the bed must have resting contacts");
}

/// The adaptive trapezoidal scheme without a near-field (the fast path's fixed point settles
/// at K = 2): a bed settling in a walled box, and a periodic gas.
#[test]
fn adaptive_trapezoidal_matches_general_pipeline() {
    let dom = open_box(0.1);
    let (position, radius, velocity) =
        place(&group(400, [0.1; 3], (0.004, 0.006), 0.05), (&[], &[]), &dom, &mut group_rng(6, 0), "p").unwrap();
    let mass = radius.iter().map(|r| 2500.0 * 4.19 * r * r * r).collect();
    let mut p = params(Scheme::Trapezoidal, 0.4);
    p.contact.friction_static = 0.5;
    p.contact.friction_dynamic = 0.3;
    p.walls = p.contact;
    p.gravity = [0.0, 0.0, -9.81];
    let sim = Simulation::new(State::new(position, velocity, radius, mass), dom, p).unwrap();
    let done = same_both_ways(&sim, 0.25);
    assert!(done.last_contacts().iter().filter(|c| c.resting).count() > 100, "the bed must have resting contacts");
    assert!(done.rejected > 0 || done.steps > 100);
    let dom = periodic_box(1.0);
    let (position, radius, velocity) =
        place(&group(1500, [1.0; 3], (0.02, 0.03), 1.0), (&[], &[]), &dom, &mut group_rng(8, 0), "p").unwrap();
    let mass = radius.iter().map(|r| 1000.0 * r * r * r).collect();
    let mut p = params(Scheme::Trapezoidal, 0.7);
    p.integrator.dt_max = 5e-3;
    let sim = Simulation::new(State::new(position, velocity, radius, mass), dom, p).unwrap();
    let mut done = same_both_ways(&sim, 0.2);
    assert!(done.record().ledger[Entry::Impact] > 0.0);
}

/// The benchmark's case: an explicit gas without any force in a periodic box, where the state
/// pass also drops the pairs that are apart and not closing (the scan's own test), with
/// friction and a record time that shortens a step (the filter must not depend on Δt).
#[test]
fn force_free_gas_matches_general_pipeline() {
    let dom = periodic_box(1.0);
    let (position, radius, velocity) =
        place(&group(1500, [1.0; 3], (0.02, 0.03), 1.0), (&[], &[]), &dom, &mut group_rng(12, 0), "p").unwrap();
    let mass = radius.iter().map(|r| 1000.0 * r * r * r).collect();
    let sim = Simulation::new(State::new(position, velocity, radius, mass), dom, explicit(0.5, 1e-4)).unwrap();
    let mid = same_both_ways(&sim, 0.01234);
    let mut done = same_both_ways(&mid, 0.04);
    assert!(done.record().ledger[Entry::Impact] > 0.0 && done.steps > 390);
}

/// A periodic gas with a near-field (so the smooth forces come from the neighbour pass) and
/// velocity-dependent restitution.
#[test]
fn nearfield_gas_matches_general_pipeline() {
    let dom = Domain::new([0.0; 3], [1.0, 1.0, 0.8], [true, true, false]).unwrap();
    let (position, radius, velocity) =
        place(&group(1500, [1.0, 1.0, 0.8], (0.02, 0.03), 1.0), (&[], &[]), &dom, &mut group_rng(9, 0), "p").unwrap();
    let mass = radius.iter().map(|r| 1000.0 * r * r * r).collect();
    let mut p = explicit(0.8, 1e-4);
    p.contact.restitution_velocity = 2.0;
    p.gravity = [0.0, -1.0, -3.0];
    p.nearfield = Some(NearField { alpha1: 1e-5, beta1: 1.0, alpha2: 1e-7, beta2: 2.0, cutoff: 0.07 });
    let sim = Simulation::new(State::new(position, velocity, radius, mass), dom, p).unwrap();
    let mut done = same_both_ways(&sim, 0.05);
    assert!(done.record().ledger[Entry::Impact] > 0.0);
}

/// The fast path with 1, 2 and 3 threads: bit-identical (its sums' blocks are fixed by the
/// particle count, not by the thread count).
#[cfg(feature = "parallel")]
#[test]
fn fast_path_serial_and_parallel_agree_bitwise() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            // large enough that the scan and the state pass split across threads
            let dom = periodic_box(5.0);
            let (position, radius, velocity) =
                place(&group(60000, [5.0; 3], (0.04, 0.06), 1.0), (&[], &[]), &dom, &mut group_rng(11, 0), "p").unwrap();
            let mass = radius.iter().map(|r| 1000.0 * r * r * r).collect();
            let mut sim = Simulation::new(State::new(position, velocity, radius, mass), dom, explicit(0.7, 2e-4)).unwrap();
            sim.advance_to(0.03).unwrap();
            (bits(&sim.state.position), bits(&sim.state.velocity), sim.steps, sim.record().ledger)
        })
    };
    // (3 threads: the state pass's segments follow the thread count; the results must not)
    let (a, b, c) = (run(1), run(2), run(3));
    for x in [&b, &c] {
        assert_eq!(a.2, x.2);
        assert!(a.0 == x.0 && a.1 == x.1, "states differ");
        assert_eq!(a.3, x.3);
    }
    assert!(a.3[Entry::Impact] > 0.0);
}
