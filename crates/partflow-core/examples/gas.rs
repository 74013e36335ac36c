//! The benchmark gas of `benchmarks/run.py` without Python: `cargo run --release --example gas -- N STEPS`.
//! Prints the wall time per stage, the cost per particle-step and the heap by part.
//! `ADAPTIVE=dt_max`: the adaptive trapezoidal scheme to t = 1 instead; `GAPS=1`: the
//! distribution of initial gaps.
use partflow_core::generate::{group_rng, place, Group};
use partflow_core::*;
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a.get(1).map_or(15625, |s| s.parse().unwrap());
    let steps: u64 = a.get(2).map_or(2000, |s| s.parse().unwrap());
    let l = (n as f64 / 0.3 * 4.0 / 3.0 * std::f64::consts::PI * 0.125).cbrt();
    let dom = Domain::new([0.0; 3], [l; 3], [true; 3]).unwrap();
    let g = Group {
        count: n,
        lower: [0.0; 3],
        upper: [l; 3],
        radius_min: 0.5,
        radius_max: 0.5,
        velocity: [0.0; 3],
        velocity_spread: 1.0,
        lattice: false,
    };
    let t = Instant::now();
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(1, 0), "p").unwrap();
    let mass = vec![1.0; n];
    let tg = t.elapsed().as_secs_f64();
    let mut p = Params {
        integrator: Integrator { scheme: Scheme::Explicit, adaptive: false, dt: 1e-4, ..Integrator::default() },
        gravity: [0.0; 3],
        contact: Material::elastic(0.5),
        walls: Material::elastic(0.5),
        nearfield: None,
        environment: Default::default(),
    };
    // ADAPTIVE=dt_max: the adaptive trapezoidal scheme instead, STEPS then counts to t = 1
    let adaptive: Option<f64> = std::env::var("ADAPTIVE").ok().map(|s| s.parse().unwrap());
    if let Some(dt_max) = adaptive {
        p.integrator = Integrator { dt_max, ..Integrator::default() };
    }
    p.contact.friction_static = 0.5;
    p.contact.friction_dynamic = 0.5;
    if std::env::var("GAPS").is_ok() {
        let mut cl = partflow_core::neighbor::CellList::default();
        let mut nb = partflow_core::neighbor::Neighbors::default();
        cl.build_half(&position, &radius, &dom, 0.0, 0.05, &mut nb);
        let mut h = [0usize; 6];
        for i in 0..n {
            for &j in nb.of(i) {
                let d = dom.delta(position[i], position[j as usize]);
                let gap = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - 1.0;
                let k = [1e-9, 1e-6, 1e-4, 1e-3, 1e-2, 0.05].iter().position(|&x| gap < x).unwrap_or(5);
                h[k] += 1;
            }
        }
        let (mut far, mut tot, mut sum) = (0usize, 0usize, 0f64);
        for i in 0..n {
            for &j in nb.of(i) {
                let d = (j as usize).abs_diff(i);
                tot += 1;
                sum += d as f64;
                if d > 20000 {
                    far += 1;
                }
            }
        }
        println!("mean |j - i| {:.0}, fraction beyond 20000: {:.4}", sum / tot as f64, far as f64 / tot as f64);
        println!("pairs per particle with gap below 1e-9, 1e-6, 1e-4, 1e-3, 1e-2, 0.05: {:?}", h.map(|x| x as f64 / n as f64));
    }
    let t = Instant::now();
    let mut sim = Simulation::new(State::new(position, velocity, radius, mass), dom, p).unwrap();
    let tn = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let t_end = if adaptive.is_some() { 1.0 } else { f64::INFINITY };
    // (advance_steps runs the steps on a worker thread of the pool, as the binding does)
    sim.advance_steps(t_end, steps / 2).unwrap();
    let half = t.elapsed().as_secs_f64();
    sim.advance_steps(t_end, steps - steps / 2).unwrap();
    let w = t.elapsed().as_secs_f64();
    for (k, v) in sim.heap_bytes() {
        println!("{k:>18}: {:8.1} B/particle", v as f64 / n as f64);
    }
    println!("first half {half:.3} s, second half {:.3} s", t.elapsed().as_secs_f64() - half);
    println!(
        "n {n} steps {} generate {tg:.3} s new {tn:.3} s loop {w:.3} s: {:.1} ns/particle-step; rebuilds {}; {:?}",
        sim.steps,
        1e9 * w / (n as f64 * sim.steps as f64),
        sim.rebuilds,
        sim.times
    );
}
