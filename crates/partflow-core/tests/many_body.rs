//! Near-field pair, conservation laws of gases, a resting bed, neighbour search, determinism.
mod common;
use common::*;
use partflow_core::generate::{group_rng, place, Group};
use partflow_core::ledger::Entry;
use partflow_core::neighbor::{brute_force, CellList, Neighbors};
use partflow_core::*;

fn nf() -> NearField {
    NearField { alpha1: 1e-3, beta1: 1.0, alpha2: 2.5e-5, beta2: 2.0, cutoff: 0.04 }
}

/// A pair released at rest inside d_e is pushed apart, outside d_e pulled together; either
/// way it oscillates about d_e = (α2/α1)^(1/(β2−β1)) = 0.025 with kinetic + pair potential
/// energy conserved by the trapezoidal rule.
#[test]
fn nearfield_pair_oscillates_about_equilibrium() {
    let law = nf();
    let de = law.equilibrium().unwrap();
    assert!((de - 0.025).abs() < 1e-15);
    for d0 in [0.022, 0.03] {
        let mut p = params(Scheme::Trapezoidal, 1.0);
        p.nearfield = Some(law);
        let st = state(&[[0.5 - d0 / 2.0, 0.5, 0.5], [0.5 + d0 / 2.0, 0.5, 0.5]], &[[0.0; 3]; 2], &[0.005, 0.005], &[1e-3, 1e-3]);
        let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
        let e0 = sim.record().total();
        assert!((e0 - law.potential(d0)).abs() < 1e-15);
        // first move: towards d_e
        sim.step(None).unwrap();
        let d1 = sim.state.position[1][0] - sim.state.position[0][0];
        assert!((d1 - de).abs() < (d0 - de).abs(), "d0={d0}: moved to {d1}");
        let (mut dmin, mut dmax) = (f64::INFINITY, 0.0f64);
        while sim.time < 2.0 {
            sim.step(Some(2.0)).unwrap();
            let d = sim.state.position[1][0] - sim.state.position[0][0];
            dmin = dmin.min(d);
            dmax = dmax.max(d);
        }
        assert!(dmin < de && de < dmax, "d0={d0}: [{dmin}, {dmax}]");
        // turning points at the same potential level: the far one is d0 (or the near one)
        let far = if d0 > de { dmax } else { dmin };
        assert!(rel_err(far, d0) < 1e-2, "d0={d0}: turning point {far}");
        let rec = sim.record();
        assert!((rec.total() - e0).abs() < 1e-3 * e0.abs(), "energy {} vs {e0}", rec.total());
        assert!(rec.ledger[Entry::Impact].abs() < 1e-15, "no contact expected");
    }
}

/// The potential is the antiderivative of the force and vanishes at the cutoff.
#[test]
fn nearfield_potential_matches_force() {
    for law in [nf(), NearField { alpha1: 2.0, beta1: 1.5, alpha2: 0.1, beta2: 3.0, cutoff: 1.0 }] {
        assert!(law.potential(law.cutoff).abs() < 1e-15);
        for d in [0.02, 0.025, 0.03, 0.035] {
            let h = 1e-7;
            let num = (law.potential(d + h) - law.potential(d - h)) / (2.0 * h);
            assert!((num - law.force(d)).abs() < 1e-6 * law.force(d).abs().max(1e-3), "{num} vs {}", law.force(d));
        }
    }
}

fn gas(n: usize, l: f64, spread: f64, seed: u64) -> State {
    let dom = periodic_box(l);
    let g = Group {
        count: n,
        lower: [0.0; 3],
        upper: [l; 3],
        radius_min: 0.04,
        radius_max: 0.06,
        velocity: [0.0; 3],
        velocity_spread: spread,
        lattice: false,
    };
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(seed, 0), "particles[0]").unwrap();
    let mass = radius.iter().map(|r| 1000.0 * r * r * r).collect();
    State::new(position, velocity, radius, mass)
}

/// An isolated periodic gas conserves momentum to round-off; an elastic one (e = 1, no
/// friction) also keeps its kinetic energy.
#[test]
fn periodic_gas_conserves_momentum_and_elastic_energy() {
    for (e, mu) in [(1.0, 0.0), (0.6, 0.4)] {
        for scheme in [Scheme::Trapezoidal, Scheme::Explicit] {
            let st = gas(400, 1.5, 1.0, 3);
            let mut p = params(scheme, e);
            p.contact.friction_static = mu;
            p.contact.friction_dynamic = mu * 0.5;
            let mut sim = Simulation::new(st, periodic_box(1.5), p).unwrap();
            let r0 = sim.record();
            sim.advance_to(0.3).unwrap();
            let r1 = sim.record();
            assert!(r1.ledger[Entry::Impact] > 0.0 || e == 1.0);
            let scale: f64 = sim.state.mass.iter().sum::<f64>();
            for k in 0..3 {
                assert!((r1.obs.momentum[k] - r0.obs.momentum[k]).abs() < 1e-12 * scale, "{scheme:?} e={e}: momentum drift");
            }
            let ke0 = r0.obs.kinetic_energy;
            if e == 1.0 {
                assert!(rel_err(r1.obs.kinetic_energy, ke0) < 1e-6, "{scheme:?}: elastic gas energy {} vs {ke0}", r1.obs.kinetic_energy);
            } else {
                assert!(r1.obs.kinetic_energy < 0.9 * ke0, "{scheme:?}: inelastic gas must cool");
                assert!(rel_err(r1.total(), r0.total()) < 1e-6, "{scheme:?}: ledger {} vs {}", r1.total(), r0.total());
            }
        }
    }
}

/// A bed of spheres poured into a box settles under gravity: it comes to rest, overlaps stay
/// below 1% of the radius and do not creep, the ledger closes, and the contact solves
/// converge (at most 1 % of them stop at the sweep cap).
#[test]
fn dense_bed_comes_to_rest() {
    let dom = open_box(0.2);
    let g = Group {
        count: 600,
        lower: [0.0; 3],
        upper: [0.2, 0.2, 0.2],
        radius_min: 0.008,
        radius_max: 0.008,
        velocity: [0.0; 3],
        velocity_spread: 0.0,
        lattice: false,
    };
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(1, 0), "particles[0]").unwrap();
    let mass = radius.iter().map(|r| 2500.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r).collect();
    let mut p = params(Scheme::Trapezoidal, 0.5);
    p.gravity = [0.0, 0.0, -9.81];
    p.contact.friction_static = 0.5;
    p.contact.friction_dynamic = 0.4;
    p.walls = p.contact;
    let mut sim = Simulation::new(State::new(position, velocity, radius, mass), dom, p).unwrap();
    let e0 = sim.record().total();
    sim.advance_to(1.5).unwrap();
    let overlap = |sim: &mut Simulation| {
        let st = &sim.state;
        let mut worst = 0.0f64;
        for i in 0..st.len() {
            for j in i + 1..st.len() {
                let d = ((0..3).map(|k| (st.position[i][k] - st.position[j][k]).powi(2)).sum::<f64>()).sqrt();
                worst = worst.max((st.radius[i] + st.radius[j] - d) / st.radius[i]);
            }
        }
        worst
    };
    let ov1 = overlap(&mut sim);
    let r1 = sim.record();
    assert!(r1.contacts > 1000, "persistent contacts: {}", r1.contacts);
    sim.advance_to(2.0).unwrap();
    let ov2 = overlap(&mut sim);
    let r2 = sim.record();
    let vmax = sim.state.velocity.iter().map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).fold(0.0, f64::max);
    assert!(ov1 < 0.01 && ov2 < 0.01, "overlaps {ov1} {ov2}");
    assert!(ov2 <= ov1 * 1.01 + 1e-6, "overlap creeps: {ov1} -> {ov2}");
    assert!(vmax < 1e-3, "bed not at rest: vmax {vmax}");
    assert!(r2.obs.kinetic_energy < 1e-9 * e0.abs().max(1.0), "kinetic energy {}", r2.obs.kinetic_energy);
    assert!((r2.total() - e0).abs() < 1e-2 * (r2.dissipated()), "ledger imbalance {} of dissipated {}", r2.total() - e0, r2.dissipated());
    assert!(sim.solves_total > 1000, "solves {}", sim.solves_total);
    assert!(100 * sim.solves_capped <= sim.solves_total, "{} of {} solves at the cap", sim.solves_capped, sim.solves_total);
}

/// The cell list finds exactly the pairs brute force finds, with periodic images,
/// polydisperse radii and a near-field cutoff beyond contact.
#[test]
fn cell_list_matches_brute_force() {
    let mut pairs = 0;
    for periodic in [[true; 3], [false; 3], [true, false, true]] {
        let dom = Domain::new([0.0; 3], [1.0, 0.8, 0.6], periodic).unwrap();
        let g = Group {
            count: 500,
            lower: [0.0; 3],
            upper: [1.0, 0.8, 0.6],
            radius_min: 0.01,
            radius_max: 0.03,
            velocity: [0.0; 3],
            velocity_spread: 0.0,
            lattice: false,
        };
        let (pos, rad, _) = place(&g, (&[], &[]), &dom, &mut group_rng(7, 0), "p").unwrap();
        // (reaches from a sliver of the box to half of its shortest side: both cell stencils,
        // and periodic axes of fewer cells than the stencil)
        for (base, skin) in [(0.0, 0.005), (0.09, 0.01), (0.2, 0.0), (0.25, 0.04)] {
            let mut cl = CellList::default();
            let mut nb = Neighbors::default();
            cl.build(&pos, &rad, &dom, base, skin, &mut nb);
            let bf = brute_force(&pos, &rad, &dom, base, skin);
            let mut half = Neighbors::default();
            cl.build_half(&pos, &rad, &dom, base, skin, &mut half);
            for i in 0..pos.len() {
                let mut a = nb.of(i).to_vec();
                a.sort();
                assert_eq!(a, bf[i], "particle {i}, base {base}, periodic {periodic:?}");
                let upper: Vec<u32> = bf[i].iter().copied().filter(|&j| j as usize > i).collect();
                assert_eq!(half.of(i), &upper[..], "half row {i}");
                pairs += upper.len();
            }
        }
    }
    assert!(pairs > 0, "no pair within reach: the rows above were not tested");
}

/// Serial and parallel runs give bit-identical results.
#[cfg(feature = "parallel")]
#[test]
fn serial_and_parallel_agree_bitwise() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let st = gas(20000, 4.0, 1.0, 11); // large enough that the loops do split across threads
            let mut p = params(Scheme::Trapezoidal, 0.7);
            p.contact.friction_static = 0.3;
            p.contact.friction_dynamic = 0.2;
            p.nearfield = Some(NearField { alpha1: 1e-4, beta1: 1.0, alpha2: 1e-6, beta2: 2.0, cutoff: 0.15 });
            let mut sim = Simulation::new(st, periodic_box(4.0), p).unwrap();
            sim.advance_to(0.02).unwrap();
            (sim.state.position.clone(), sim.state.velocity.clone(), sim.steps, sim.record().ledger)
        })
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a.2, b.2);
    assert!(a.0 == b.0 && a.1 == b.1, "states differ");
    assert_eq!(a.3, b.3);
}

/// Generated groups respect the region and never overlap, through periodic images.
#[test]
fn generation_places_without_overlap() {
    let dom = periodic_box(1.0);
    let g = Group {
        count: 1950,
        lower: [0.0; 3],
        upper: [1.0; 3],
        radius_min: 0.035,
        radius_max: 0.035,
        velocity: [1.0, 0.0, 0.0],
        velocity_spread: 0.5,
        lattice: false,
    };
    let (pos, rad, vel) = place(&g, (&[], &[]), &dom, &mut group_rng(0, 0), "particles[0]").unwrap();
    let frac: f64 = rad.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r * r * r).sum();
    assert!(frac > 0.35, "volume fraction {frac}");
    let bf = brute_force(&pos, &rad, &dom, 0.0, 0.0);
    assert!(bf.iter().all(|l| l.is_empty()), "overlap found");
    let mean: f64 = vel.iter().map(|v| v[0]).sum::<f64>() / 1950.0;
    let var: f64 = vel.iter().map(|v| (v[1]).powi(2)).sum::<f64>() / 1950.0;
    assert!((mean - 1.0).abs() < 0.05 && (var.sqrt() - 0.5).abs() < 0.05);
    let too_many = Group { count: 100000, ..g };
    let err = place(&too_many, (&[], &[]), &dom, &mut group_rng(0, 0), "particles[0]").unwrap_err();
    assert!(err.to_string().starts_with("particles[0].count: cannot place 100000 spheres"), "{err}");
}

/// A run split by checkpoint/restore into a fresh simulation ends bit-identical to a straight
/// run (state, clock, counters, ledger), and damaged checkpoints are refused.
#[test]
fn checkpoint_restore_continues_bit_for_bit() {
    let make = || {
        let dom = open_box(0.2);
        let g = Group {
            count: 300,
            lower: [0.0; 3],
            upper: [0.2, 0.2, 0.2],
            radius_min: 0.006,
            radius_max: 0.008,
            velocity: [0.0; 3],
            velocity_spread: 0.2,
            lattice: false,
        };
        let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(5, 0), "p").unwrap();
        let mass = radius.iter().map(|r| 2500.0 * r * r * r).collect();
        let mut p = params(Scheme::Trapezoidal, 0.5);
        p.gravity = [0.0, 0.0, -9.81];
        p.contact.friction_static = 0.4;
        p.contact.friction_dynamic = 0.3;
        p.walls = p.contact;
        p.nearfield = Some(NearField { alpha1: 1e-6, beta1: 1.0, alpha2: 1.5e-8, beta2: 2.0, cutoff: 0.02 });
        Simulation::new(State::new(position, velocity, radius, mass), dom, p).unwrap()
    };
    let mut straight = make();
    straight.advance_to(0.3).unwrap();
    let mut first = make();
    // stop between steps, as an interrupted run does (advance_to(t) would shorten a step)
    assert!(!first.advance_steps(0.3, 150).unwrap());
    let bytes = first.checkpoint();
    let mut second = make();
    second.restore(&bytes).unwrap();
    second.advance_to(0.3).unwrap();
    assert!(straight.state == second.state, "states differ");
    assert_eq!((straight.time, straight.steps, straight.rejected), (second.time, second.steps, second.rejected));
    assert_eq!(straight.record().ledger, second.record().ledger);
    let mut broken = bytes.clone();
    broken[100] ^= 1;
    assert_eq!(make().restore(&broken).unwrap_err().to_string(), "checkpoint: corrupted (checksum mismatch)");
    assert_eq!(make().restore(b"hello world, not a checkpoint").unwrap_err().to_string(), "checkpoint: not a partflow checkpoint");
}

/// Lattice arrangement packs face-centred cubic (0.62 in a walled unit box), from the bottom;
/// the random arrangement reaches 0.55 (random close packing ≈ 0.55–0.64) without overlap.
#[test]
fn dense_lattice_and_random_packing() {
    let dom = open_box(1.0);
    let vf = |rad: &[f64]| rad.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r * r * r).sum::<f64>();
    let r = 0.025;
    let n_lattice = (0.62 / (4.0 / 3.0 * std::f64::consts::PI * r * r * r)) as usize;
    let g = Group {
        count: n_lattice,
        lower: [0.0; 3],
        upper: [1.0; 3],
        radius_min: r,
        radius_max: r,
        velocity: [0.0; 3],
        velocity_spread: 0.0,
        lattice: true,
    };
    let (pos, rad, _) = place(&g, (&[], &[]), &dom, &mut group_rng(0, 0), "p").unwrap();
    assert!(vf(&rad) > 0.61);
    assert!(brute_force(&pos, &rad, &dom, 0.0, 0.0).iter().all(|l| l.is_empty()));
    assert!(pos.iter().all(|p| (0..3).all(|a| p[a] - r >= -1e-12 && p[a] + r <= 1.0 + 1e-12)));
    let few = Group { count: 100, ..g.clone() };
    let (low, _, _) = place(&few, (&[], &[]), &dom, &mut group_rng(0, 0), "p").unwrap();
    assert!(low.iter().all(|p| p[2] < 0.1), "lattice fills from the bottom");
    let n_random = (0.55 / (4.0 / 3.0 * std::f64::consts::PI * r * r * r)) as usize;
    let g = Group { count: n_random, lattice: false, ..g };
    let (pos, rad, _) = place(&g, (&[], &[]), &dom, &mut group_rng(0, 0), "p").unwrap();
    assert!(vf(&rad) > 0.549);
    assert!(brute_force(&pos, &rad, &dom, 0.0, 0.0).iter().all(|l| l.is_empty()));
}

/// The random arrangement above the sequential-addition range (0.3 here) is a melt, not a
/// lattice with holes: no two spheres start within 1e-6 R of contact (an equilibrium hard-sphere
/// fluid has ~4e-5 such pairs per sphere; the melted touching lattice left 0.86), and they
/// are spread evenly (each octant holds its share within 4 Poisson standard deviations).
#[test]
fn random_arrangement_has_no_touching_pairs() {
    let l = 12.0;
    let dom = periodic_box(l);
    let n = (0.3 * l * l * l / (4.0 / 3.0 * std::f64::consts::PI * 0.125)) as usize;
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
    let (pos, rad, _) = place(&g, (&[], &[]), &dom, &mut group_rng(4, 0), "p").unwrap();
    assert_eq!(pos.len(), n);
    let near = brute_force(&pos, &rad, &dom, 0.0, 1e-6).iter().map(|l| l.len()).sum::<usize>();
    assert!(near <= 2, "{near} sphere-neighbour entries within 1e-6 of contact among {n} spheres");
    assert!(brute_force(&pos, &rad, &dom, 0.0, 0.0).iter().all(|l| l.is_empty()), "overlap");
    let mut oct = [0usize; 8];
    for p in &pos {
        oct[(p[0] >= l / 2.0) as usize + 2 * (p[1] >= l / 2.0) as usize + 4 * (p[2] >= l / 2.0) as usize] += 1;
    }
    let share = n as f64 / 8.0;
    assert!(oct.iter().all(|&k| (k as f64 - share).abs() < 4.0 * share.sqrt()), "octants {oct:?}");
}

/// The Monte Carlo melt gives the same arrangement on any number of threads (its slabs of
/// cells move one colour at a time, each sphere's trial moves from its own stream): here in
/// a box periodic along x and y with an odd number of cells, walled along z, around existing
/// spheres, big enough that the colour phases split across threads.
#[cfg(feature = "parallel")]
#[test]
fn generation_is_the_same_on_any_thread_count() {
    let dom = Domain::new([0.0; 3], [35.0, 35.0, 30.0], [true, true, false]).unwrap();
    let existing: Vec<Vec3> = (0..40).map(|k| [0.6 * k as f64 + 0.5, 3.0, 10.0]).collect();
    let er = vec![0.25; existing.len()];
    let g = Group {
        count: 28000,
        lower: [0.0; 3],
        upper: [35.0, 35.0, 30.0],
        radius_min: 0.4,
        radius_max: 0.5,
        velocity: [0.0; 3],
        velocity_spread: 1.0,
        lattice: false,
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| place(&g, (&existing, &er), &dom, &mut group_rng(3, 1), "p").unwrap())
    };
    let a = run(1);
    assert!(a == run(2), "1 and 2 threads placed differently");
    let (mut pos, mut rad) = (existing.clone(), er.clone());
    pos.extend_from_slice(&a.0);
    rad.extend_from_slice(&a.1);
    // (the cell list is checked against brute force above)
    let mut nb = Neighbors::default();
    CellList::default().build(&pos, &rad, &dom, 0.0, 0.0, &mut nb);
    assert!(nb.list.is_empty(), "overlap");
    assert!(a.0.iter().zip(&a.1).all(|(p, r)| p[2] - r >= 0.0 && p[2] + r <= 30.0), "outside the walls");
    // periodic along z with an odd number of slabs (21 planes of cells): three slab colours
    let dom = Domain::new([0.0; 3], [20.0, 20.0, 21.0], [true; 3]).unwrap();
    let g = Group { count: 6000, upper: [20.0, 20.0, 21.0], ..g };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| place(&g, (&[], &[]), &dom, &mut group_rng(5, 0), "p").unwrap())
    };
    let a = run(1);
    assert!(a == run(2), "1 and 2 threads placed differently (periodic z)");
    CellList::default().build(&a.0, &a.1, &dom, 0.0, 0.0, &mut nb);
    assert!(nb.list.is_empty(), "overlap (periodic z)");
}

/// A touching cubic stack settling under gravity with friction: ~8,000 coupled contacts, so
/// the Gauss–Seidel sweeps run their slab groups in parallel; 1, 2 and 3 threads give the
/// same bits.
#[cfg(feature = "parallel")]
#[test]
fn dense_stack_serial_and_parallel_agree_bitwise() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let (m, r) = (18, 0.01);
            let mut pos = Vec::new();
            for z in 0..m {
                for y in 0..m {
                    for x in 0..m {
                        // touching neighbours, a slight shear so the stack does not stay a lattice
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
            for _ in 0..12 {
                sim.step(None).unwrap();
            }
            let bits = |v: &[[f64; 3]]| v.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
            (bits(&sim.state.position), bits(&sim.state.velocity), sim.steps, sim.record())
        })
    };
    let a = run(1);
    assert!(a.3.contacts > 5000, "contacts {}", a.3.contacts);
    for t in [2, 3] {
        let b = run(t);
        assert_eq!(a.2, b.2);
        assert!(a.0 == b.0 && a.1 == b.1, "states differ on {t} threads");
        assert_eq!(a.3.ledger, b.3.ledger);
    }
}

/// A settled cohesive bed (the built-in scenario's near-field, 500 spheres): the fixed point
/// converges in a few iterates and never rejects a step. A later iterate re-solving every
/// contact from scratch met the sweeps' own tolerance as noise between iterates: K 7.4 per
/// step with 45 of 109 steps rejected over the same window.
#[test]
fn settled_cohesive_bed_does_not_stall_the_fixed_point() {
    use partflow_core::generate::sphere_mass;
    let dom = Domain::new([0.0; 3], [0.1, 0.1, 0.2], [false; 3]).unwrap();
    let g = Group {
        count: 500,
        lower: [0.0, 0.0, 0.05],
        upper: [0.1, 0.1, 0.2],
        radius_min: 0.004,
        radius_max: 0.006,
        velocity: [0.0, 0.0, -0.5],
        velocity_spread: 0.05,
        lattice: false,
    };
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(0, 0), "particles[0]").unwrap();
    let mass = radius.iter().map(|&r| sphere_mass(2500.0, r)).collect();
    let mut p = params(Scheme::Trapezoidal, 0.6);
    p.gravity = [0.0, 0.0, -9.81];
    (p.contact.friction_static, p.contact.friction_dynamic) = (0.4, 0.3);
    p.walls = p.contact;
    p.nearfield = Some(NearField { alpha1: 1e-3, beta1: 1.0, alpha2: 1.1e-5, beta2: 2.0, cutoff: 0.02 });
    let mut sim = Simulation::new(State::new(position, velocity, radius, mass), dom, p).unwrap();
    sim.advance_to(0.3).unwrap();
    let (s0, k0, r0) = (sim.steps, sim.iterations_total, sim.rejected);
    sim.advance_to(0.4).unwrap();
    let (steps, k, rejected) = (sim.steps - s0, sim.iterations_total - k0, sim.rejected - r0);
    let r = sim.record();
    assert!(r.contacts > 800, "a bed: {} contacts", r.contacts);
    assert!(rejected == 0, "{rejected} of {steps} steps rejected");
    assert!(k as f64 <= 5.0 * steps as f64, "K per step {}", k as f64 / steps as f64);
}
