//! Several materials: each pair of materials and each material against the walls meets with
//! its own law (restitution, friction, near-field), on both schedules of the step, and
//! checkpoints carry every particle's material.
mod common;
use common::*;
use partflow_core::ledger::Entry;
use partflow_core::*;

/// Three materials whose pairs have distinct restitutions; the walls of each its own.
fn table(e_pair: [[f64; 3]; 3], e_wall: [f64; 3], nearfield: Vec<Option<NearField>>) -> Materials {
    Materials {
        names: vec!["a".into(), "b".into(), "c".into()],
        pair: e_pair.iter().flatten().map(|&e| Material::elastic(e)).collect(),
        wall: e_wall.iter().map(|&e| Material::elastic(e)).collect(),
        nearfield,
    }
}

const E_PAIR: [[f64; 3]; 3] = [[0.9, 0.5, 0.7], [0.5, 0.3, 0.2], [0.7, 0.2, 1.0]];
const E_WALL: [f64; 3] = [0.8, 0.4, 0.6];

/// Head-on pairs of every combination of materials, far apart from each other, each ending
/// with its own pair's restitution law to 1e-9 (no smooth force: the classical result).
fn pairs_rebound_with_their_own_restitution(scheme: Scheme) {
    let combos = [(0u16, 0u16), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
    let (mut pos, mut vel, mut rad, mut mass, mut mat) = (vec![], vec![], vec![], vec![], vec![]);
    let (m1, m2, v1, v2) = (1.0, 3.0, 2.0, -0.5);
    for (k, &(a, b)) in combos.iter().enumerate() {
        let y = 0.1 + 0.15 * k as f64;
        pos.extend([[0.3, y, 0.5], [0.7, y, 0.5]]);
        vel.extend([[v1, 0.0, 0.0], [v2, 0.0, 0.0]]);
        rad.extend([0.05, 0.05]);
        mass.extend([m1, m2]);
        mat.extend([a, b]);
    }
    let p = params(scheme, 0.5);
    let nf = vec![None; 9];
    let mut sim = Simulation::with_materials(state(&pos, &vel, &rad, &mass), mat, open_box(1.0), p, table(E_PAIR, E_WALL, nf)).unwrap();
    sim.advance_to(0.3).unwrap();
    for (k, &(a, b)) in combos.iter().enumerate() {
        let e = E_PAIR[a as usize][b as usize];
        let u1 = (m1 * v1 + m2 * v2 - m2 * e * (v1 - v2)) / (m1 + m2);
        let u2 = (m1 * v1 + m2 * v2 + m1 * e * (v1 - v2)) / (m1 + m2);
        let v = &sim.state.velocity;
        assert!(rel_err(v[2 * k][0], u1) < 1e-9, "{scheme:?} pair {a}-{b}: {} vs {u1}", v[2 * k][0]);
        assert!(rel_err(v[2 * k + 1][0], u2) < 1e-9, "{scheme:?} pair {a}-{b}: {} vs {u2}", v[2 * k + 1][0]);
    }
}

#[test]
fn pairs_rebound_with_their_own_restitution_trapezoidal() {
    pairs_rebound_with_their_own_restitution(Scheme::Trapezoidal);
}

#[test]
fn pairs_rebound_with_their_own_restitution_explicit() {
    pairs_rebound_with_their_own_restitution(Scheme::Explicit);
}

/// A sphere of each material flying into the x = 0 wall rebounds with its own wall law.
#[test]
fn each_material_meets_the_walls_with_its_own_law() {
    for scheme in [Scheme::Trapezoidal, Scheme::Explicit] {
        let pos = [[0.2, 0.2, 0.5], [0.2, 0.5, 0.5], [0.2, 0.8, 0.5]];
        let vel = [[-1.0, 0.0, 0.0]; 3];
        let mut sim = Simulation::with_materials(
            state(&pos, &vel, &[0.05; 3], &[1.0; 3]),
            vec![0, 1, 2],
            open_box(1.0),
            params(scheme, 0.5),
            table(E_PAIR, E_WALL, vec![None; 9]),
        )
        .unwrap();
        sim.advance_to(0.4).unwrap();
        for k in 0..3 {
            let v = sim.state.velocity[k][0];
            assert!(rel_err(v, E_WALL[k]) < 1e-9, "{scheme:?} material {k}: {v} vs {}", E_WALL[k]);
        }
    }
}

/// A per-pair near-field: pairs of material a attract to their equilibrium separation d_e and
/// oscillate about it; pairs of material b, which have none, and the a–b pair, switched off,
/// feel nothing (they stay exactly where they are).
#[test]
fn per_pair_nearfield_holds_its_own_equilibrium() {
    let law = NearField { alpha1: 1e-4, beta1: 1.0, alpha2: 2e-6, beta2: 2.0, cutoff: 0.1 };
    let de = law.equilibrium().unwrap(); // 0.02
    let mut nf = vec![None; 9];
    nf[0] = Some(law);
    let d0 = de * 1.5;
    // an a pair (released at 1.5 d_e), a b pair at the same spacing, an a next to a b
    let pos = [[0.4, 0.2, 0.5], [0.4 + d0, 0.2, 0.5], [0.4, 0.5, 0.5], [0.4 + d0, 0.5, 0.5], [0.4, 0.8, 0.5], [0.4 + d0, 0.8, 0.5]];
    let st = state(&pos, &[[0.0; 3]; 6], &[0.004; 6], &[1e-3; 6]);
    let mut sim =
        Simulation::with_materials(st, vec![0, 0, 1, 1, 0, 1], open_box(1.0), params(Scheme::Trapezoidal, 1.0), table(E_PAIR, E_WALL, nf))
            .unwrap();
    let (mut dmin, mut dmax) = (f64::INFINITY, 0.0f64);
    while sim.time < 2.0 {
        sim.step(Some(2.0)).unwrap();
        let d = sim.state.position[1][0] - sim.state.position[0][0];
        dmin = dmin.min(d);
        dmax = dmax.max(d);
    }
    // released at rest at 1.5 d_e: the energy-conserving oscillation turns below d_e, above
    // it at the start point
    assert!(dmin < de && dmax <= d0 * (1.0 + 1e-6) && dmax > 0.99 * d0, "a pair: [{dmin}, {dmax}] about d_e = {de}");
    for k in 2..6 {
        assert_eq!(sim.state.position[k], pos[k], "particle {k} felt a force it does not have");
        assert_eq!(sim.state.velocity[k], [0.0; 3]);
    }
}

/// A two-material settling bed with friction: the fast path and the general pipeline agree
/// bit for bit, and a checkpoint taken midway continues bit for bit with the materials.
#[test]
fn two_material_bed_both_schedules_and_checkpoint() {
    // (at t = 0.25 this bed found the landing-step bug of tests/faults.rs)
    let sim = two_material_bed();
    let (mut fast, mut general) = (sim.clone(), sim.clone());
    general.set_general_pipeline(true);
    fast.advance_to(0.25).unwrap();
    general.advance_to(0.25).unwrap();
    let bits = |s: &Simulation| {
        (
            s.state.position.iter().chain(&s.state.velocity).map(|v| v.map(f64::to_bits)).collect::<Vec<_>>(),
            s.ledger[Entry::Impact].to_bits(),
            s.ledger[Entry::Friction].to_bits(),
        )
    };
    assert!(bits(&fast) == bits(&general), "fast path and general pipeline differ");
    assert_eq!((fast.fast_steps, general.fast_steps), (fast.steps, 0), "schedules taken");
    assert!(fast.last_contacts().iter().filter(|c| c.resting).count() > 50, "the bed must rest on contacts");
    // checkpoint midway, continue both
    let ck = fast.checkpoint();
    let mut straight = fast.clone();
    straight.advance_to(0.3).unwrap();
    let mut restored = sim.clone();
    restored.restore(&ck).unwrap();
    assert_eq!(restored.state.material, fast.state.material);
    restored.advance_to(0.3).unwrap();
    assert!(bits(&restored) == bits(&straight), "restored run differs");
    // a checkpoint whose materials the simulation does not have is refused, and changes nothing
    let one = Simulation::new(State::default(), Domain::new([0.0; 3], [0.1, 0.1, 0.2], [false; 3]).unwrap(), params(Scheme::Explicit, 0.5));
    let mut one = one.unwrap();
    let err = one.restore(&ck).unwrap_err().to_string();
    assert!(err.contains("material 1"), "{err}");
    assert!(one.is_empty());
}

/// Bad material input is refused with the key that is wrong.
#[test]
fn material_input_is_checked() {
    let st = state(&[[0.5; 3]], &[[0.0; 3]], &[0.1], &[1.0]);
    let p = params(Scheme::Trapezoidal, 0.5);
    let mut t = table(E_PAIR, E_WALL, vec![None; 9]);
    assert!(Simulation::with_materials(st.clone(), vec![3], open_box(1.0), p.clone(), t.clone())
        .unwrap_err()
        .to_string()
        .starts_with("particles.material[0]"));
    // one material index per particle, neither fewer nor more (none is not "all the first")
    for wrong in [vec![], vec![0, 0]] {
        let e = Simulation::with_materials(st.clone(), wrong, open_box(1.0), p.clone(), t.clone()).unwrap_err().to_string();
        assert!(e.contains("material indices for 1 particles"), "{e}");
    }
    let mut sim = Simulation::with_materials(st.clone(), vec![0], open_box(1.0), p.clone(), t.clone()).unwrap();
    let more = state(&[[0.2; 3]], &[[0.0; 3]], &[0.1], &[1.0]);
    assert!(sim.add_particles_of(&more, &[]).unwrap_err().to_string().contains("0 material indices for 1 particles"));
    assert_eq!(sim.len(), 1);
    t.pair[1].restitution = 0.55; // (a, b) no longer (b, a)
    assert!(Simulation::with_materials(st.clone(), vec![0], open_box(1.0), p.clone(), t)
        .unwrap_err()
        .to_string()
        .contains("not symmetric"));
    let mut t = table(E_PAIR, E_WALL, vec![None; 9]);
    t.wall[2].restitution = 1.5;
    assert!(Simulation::with_materials(st, vec![0], open_box(1.0), p, t)
        .unwrap_err()
        .to_string()
        .starts_with("domain.walls[c].restitution"));
}
