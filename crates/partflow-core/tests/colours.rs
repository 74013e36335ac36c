//! The grouped Gauss–Seidel sweeps (slabs, then the contacts across their boundaries) run in
//! parallel give the serial result bit for bit. (A phase runs its groups in parallel only from
//! 1,024 contacts; here the threshold is lowered so
//! that a dense stack small enough for a test takes the parallel path.)
mod common;
use common::*;
use partflow_core::*;

#[cfg(feature = "parallel")]
#[test]
fn grouped_sweeps_in_parallel_agree_bitwise() {
    set_parallel_sweep_min(64);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let (m, r) = (14, 0.01);
            let mut pos = Vec::new();
            for z in 0..m {
                for y in 0..m {
                    for x in 0..m {
                        pos.push([r + 2.0 * r * x as f64 + 1e-4 * r * z as f64, r + 2.0 * r * y as f64, r + 2.0 * r * z as f64]);
                    }
                }
            }
            let n = pos.len();
            let st = state(&pos, &vec![[0.0; 3]; n], &vec![r; n], &vec![1e-3; n]);
            let mut p = params(Scheme::Trapezoidal, 0.3);
            p.gravity = [0.0, 0.0, -9.81];
            p.contact.friction_static = 0.4;
            p.contact.friction_dynamic = 0.3;
            let dom = Domain::new([0.0; 3], [2.0 * r * m as f64 + 1e-3, 2.0 * r * m as f64 + 1e-3, 1.0], [false; 3]).unwrap();
            let mut sim = Simulation::new(st, dom, p).unwrap();
            for _ in 0..10 {
                sim.step(None).unwrap();
            }
            let bits = |v: &[[f64; 3]]| v.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
            (bits(&sim.state.position), bits(&sim.state.velocity), sim.steps, sim.record(), sim.sweeps_total)
        })
    };
    let a = run(1);
    assert!(a.3.contacts > 2000 && a.4 > 100, "contacts {}, sweeps {}", a.3.contacts, a.4);
    for t in [2, 3] {
        let b = run(t);
        assert_eq!((a.2, a.4), (b.2, b.4));
        assert!(a.0 == b.0 && a.1 == b.1, "states differ on {t} threads");
        assert_eq!(a.3.ledger, b.3.ledger);
    }
}
