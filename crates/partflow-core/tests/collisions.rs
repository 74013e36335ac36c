//! Binary impacts, walls and friction against the closed-form laws of docs/model.md §3–4.
mod common;
use common::*;
use partflow_core::ledger::Entry;
use partflow_core::*;

/// Head-on collision of unequal spheres: post-impact velocities of the restitution law.
fn head_on(scheme: Scheme, e: f64) {
    let (m1, m2, v1, v2) = (1.0, 3.0, 2.0, -0.5);
    let st = state(&[[0.3, 0.5, 0.5], [0.7, 0.5, 0.5]], &[[v1, 0.0, 0.0], [v2, 0.0, 0.0]], &[0.05, 0.08], &[m1, m2]);
    let mut sim = Simulation::new(st, open_box(1.0), params(scheme, e)).unwrap();
    sim.advance_to(0.3).unwrap();
    let u1 = (m1 * v1 + m2 * v2 - m2 * e * (v1 - v2)) / (m1 + m2);
    let u2 = (m1 * v1 + m2 * v2 + m1 * e * (v1 - v2)) / (m1 + m2);
    let v = &sim.state.velocity;
    assert!(rel_err(v[0][0], u1) < 1e-9, "{scheme:?} e={e}: {} vs {u1}", v[0][0]);
    assert!(rel_err(v[1][0], u2) < 1e-9, "{scheme:?} e={e}: {} vs {u2}", v[1][0]);
    // the energy lost is booked as impact dissipation: ½ m* (1 − e²) w0²
    let mstar = m1 * m2 / (m1 + m2);
    let lost = 0.5 * mstar * (1.0 - e * e) * (v1 - v2) * (v1 - v2);
    let r = sim.record();
    assert!((r.ledger[Entry::Impact] - lost).abs() < 1e-9 * (lost + 1.0), "{} vs {lost}", r.ledger[Entry::Impact]);
    assert!((r.total() - (0.5 * m1 * v1 * v1 + 0.5 * m2 * v2 * v2)).abs() < 1e-9);
}

#[test]
fn head_on_trapezoidal() {
    for e in [1.0, 0.8, 0.5, 0.0] {
        head_on(Scheme::Trapezoidal, e);
    }
}

#[test]
fn head_on_explicit() {
    for e in [1.0, 0.8, 0.5, 0.0] {
        head_on(Scheme::Explicit, e);
    }
}

/// A ball dropped on the floor rebounds with e times its impact speed (gravity within the
/// contact time included), so the apex height ratio is e².
#[test]
fn ball_bounces_on_floor() {
    let e = 0.8;
    let g = 9.81;
    let h0 = 0.5;
    let mut p = params(Scheme::Trapezoidal, e);
    p.gravity = [0.0, 0.0, -g];
    let r = 0.01;
    let st = state(&[[0.5, 0.5, r + h0]], &[[0.0; 3]], &[r], &[1.0]);
    let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
    // fall time sqrt(2h/g) = 0.319 s; follow the first rebound to its apex
    let mut vmax_down: f64 = 0.0;
    let mut apex = 0.0f64;
    let mut bounced = false;
    while sim.time < 1.0 {
        sim.step(Some(1.0)).unwrap();
        let vz = sim.state.velocity[0][2];
        if !bounced {
            vmax_down = vmax_down.max(-vz);
            if vz > 0.0 {
                bounced = true;
                let v_impact = (2.0 * g * h0).sqrt();
                assert!(rel_err(vmax_down, v_impact) < 5e-3, "impact {vmax_down} vs {v_impact}");
                assert!(rel_err(vz, e * v_impact) < 1e-2, "rebound {vz} vs {}", e * v_impact);
            }
        } else {
            apex = apex.max(sim.state.position[0][2] - r);
        }
    }
    assert!(bounced);
    assert!(rel_err(apex, e * e * h0) < 1e-2, "apex {apex} vs {}", e * e * h0);
    // energy: kinetic + potential + dissipated stays constant
    let rec = sim.record();
    let e0 = 1.0 * g * (r + h0);
    assert!(rel_err(rec.total(), e0) < 1e-3, "{} vs {e0}", rec.total());
}

/// e = max(e_o (1 − Δv/v*), e⁻) at several impact speeds against a wall.
#[test]
fn velocity_dependent_restitution() {
    let mat = Material {
        restitution: 0.9,
        restitution_velocity: 5.0,
        restitution_min: 0.3,
        friction_static: 0.0,
        friction_dynamic: 0.0,
        rolling_friction: 0.0,
        twisting_friction: 0.0,
    };
    for v in [0.5, 1.0, 2.0, 3.0, 4.0] {
        let mut p = params(Scheme::Trapezoidal, 0.9);
        p.contact = mat;
        p.walls = mat;
        let st = state(&[[0.2, 0.5, 0.5]], &[[-v, 0.0, 0.0]], &[0.05], &[2.0]);
        let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
        sim.advance_to(0.2 / v).unwrap();
        let expect = (0.9 * (1.0 - v / 5.0)).max(0.3) * v;
        assert!(rel_err(sim.state.velocity[0][0], expect) < 1e-9, "v={v}: {} vs {expect}", sim.state.velocity[0][0]);
    }
}

/// Oblique impact on a wall: sliding loses μ_d (1 + e) v_n of tangential speed (2.46);
/// sticking (μ_s large enough) stops the tangential motion; friction never reverses it.
#[test]
fn oblique_wall_friction() {
    let e = 0.5;
    let (vn, vt) = (1.0, 2.0);
    let run = |mus: f64, mud: f64| {
        let mut p = params(Scheme::Trapezoidal, e);
        p.walls = Material {
            restitution: e,
            restitution_velocity: f64::INFINITY,
            restitution_min: 0.0,
            friction_static: mus,
            friction_dynamic: mud,
            rolling_friction: 0.0,
            twisting_friction: 0.0,
        };
        let st = state(&[[0.5, 0.5, 0.2]], &[[vt, 0.0, -vn]], &[0.05], &[1.0]);
        let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
        sim.advance_to(0.2).unwrap();
        (sim.state.velocity[0], sim.record())
    };
    // sliding: (1+e) vn μ_d = 0.3 < vt
    let (v, rec) = run(0.3, 0.2);
    assert!(rel_err(v[2], e * vn) < 1e-9);
    assert!(rel_err(v[0], vt - 0.2 * (1.0 + e) * vn) < 1e-9, "{}", v[0]);
    let lost = 0.5 * (vt * vt + vn * vn) - 0.5 * (v[0] * v[0] + v[2] * v[2]);
    assert!((rec.ledger[Entry::Impact] + rec.ledger[Entry::Friction] - lost).abs() < 1e-9, "ledger {:?} vs {lost}", rec.ledger);
    // sticking: the sticking impulse m vt ≤ μ_s (1+e) m vn
    let (v, _) = run(2.0, 1.5);
    assert!(v[0].abs() < 1e-12, "stuck tangential velocity {}", v[0]);
    assert!(rel_err(v[2], e * vn) < 1e-9);
    // large μ_d but μ_s just too small to stick: capped, never reverses
    let (v, _) = run(1.3, 1.3);
    assert!(v[0] >= 0.0 && v[0] < vt, "{}", v[0]);
}

/// Two spheres in an oblique collision with friction: momentum is conserved and the
/// tangential relative velocity is reduced by μ_d (1+e) w0 (1/m* scaled), not reversed.
#[test]
fn oblique_pair_friction() {
    let e = 0.7;
    let mut p = params(Scheme::Trapezoidal, e);
    p.contact = Material {
        restitution: e,
        restitution_velocity: f64::INFINITY,
        restitution_min: 0.0,
        friction_static: 0.2,
        friction_dynamic: 0.1,
        rolling_friction: 0.0,
        twisting_friction: 0.0,
    };
    let (m1, m2) = (1.0, 2.0);
    // pair just touching along x (so n = x at impact), tangential relative motion along y
    let st = state(&[[0.45, 0.5, 0.5], [0.55 + 1e-12, 0.5, 0.5]], &[[1.0, 1.0, 0.0], [-1.0, -0.5, 0.0]], &[0.05, 0.05], &[m1, m2]);
    let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
    sim.advance_to(0.1).unwrap();
    let v = &sim.state.velocity;
    let mstar = m1 * m2 / (m1 + m2);
    let w0 = 2.0;
    let lam = mstar * (1.0 + e) * w0;
    // slip: sticking needs m* |u0| = m* 1.5 > μ_s λ
    let ft = 0.1 * lam;
    let expect1y = 1.0 - ft / m1;
    let expect2y = -0.5 + ft / m2;
    assert!(rel_err(v[0][1], expect1y) < 1e-9, "{} vs {expect1y}", v[0][1]);
    assert!(rel_err(v[1][1], expect2y) < 1e-9);
    let p1 = [m1 * v[0][0] + m2 * v[1][0], m1 * v[0][1] + m2 * v[1][1]];
    assert!((p1[0] - (m1 * 1.0 - m2 * 1.0)).abs() < 1e-12);
    assert!((p1[1] - (m1 * 1.0 - m2 * 0.5)).abs() < 1e-12);
}

/// The contact records of the step in which two spheres meet head on: one pair contact whose
/// mean normal force × Δt is the impulse the restitution law gives, m* (1 + e) w0, at the
/// point between the spheres that splits the gap in proportion to their radii.
#[test]
fn contact_records_of_a_head_on_impact() {
    let (m1, m2, v1, v2, e) = (1.0, 3.0, 2.0, -0.5, 0.6);
    let st = state(&[[0.3, 0.5, 0.5], [0.7, 0.5, 0.5]], &[[v1, 0.0, 0.0], [v2, 0.0, 0.0]], &[0.05, 0.08], &[m1, m2]);
    let mut sim = Simulation::new(st, open_box(1.0), params(Scheme::Explicit, e)).unwrap();
    while sim.last_contacts().is_empty() {
        sim.step(None).unwrap();
        assert!(sim.time < 0.3, "no impact");
    }
    let c = sim.contact_records();
    assert_eq!((c.i.clone(), c.j.clone()), (vec![0], vec![1]));
    let mstar = m1 * m2 / (m1 + m2);
    let impulse = c.force_normal[0] * sim.last.dt;
    assert!(rel_err(impulse, mstar * (1.0 + e) * (v1 - v2)) < 1e-9, "{impulse}");
    assert!((c.normal[0][0] - 1.0).abs() < 1e-15 && c.force_tangential[0] == [0.0; 3]);
    // between the centres, at R1 + gap R1/(R1 + R2) from the first
    let (x1, x2) = (sim.state.position[0][0], sim.state.position[1][0]);
    let gap = x2 - x1 - 0.13;
    assert!((c.point[0][0] - (x1 + 0.05 + gap * 0.05 / 0.13)).abs() < 1e-12, "{:?}", c.point[0]);
    // the pair's momentum change is the impulse
    assert!((sim.state.velocity[0][0] * m1 - m1 * v1 + impulse).abs() < 1e-9);
}

/// An impact between spheres that already overlap beyond the slop: its target is the
/// rebound, not the correction's push apart, so the ledger books none of its impulse as
/// overlap correction, and the impact's share is the loss of the restitution law,
/// ½ m* (1 − e²) w0², to 1e-9 (it once booked λ·bias/2 as correction and added as much to
/// the impact's share: the balance closed, but both entries were inflated).
#[test]
fn impact_of_overlapping_pair_books_no_correction() {
    for scheme in [Scheme::Trapezoidal, Scheme::Explicit] {
        let (e, r, w) = (0.5, 0.05, 1.0);
        let st = state(&[[0.3, 0.5, 0.5], [0.5, 0.5, 0.5]], &[[0.5 * w, 0.0, 0.0], [-0.5 * w, 0.0, 0.0]], &[r, r], &[1.0, 1.0]);
        let mut sim = Simulation::new(st, open_box(1.0), params(scheme, e)).unwrap();
        // 2 % of the radius into each other (beyond the slop), set by hand
        sim.state.position[1][0] = 0.3 + 2.0 * r - 0.02 * r;
        sim.state_changed();
        sim.step(None).unwrap();
        let v = &sim.state.velocity;
        assert!(rel_err(v[0][0], -0.5 * e * w) < 1e-9 && rel_err(v[1][0], 0.5 * e * w) < 1e-9, "{scheme:?}: {v:?}");
        let rec = sim.record();
        let lost = 0.5 * 0.5 * (1.0 - e * e) * w * w;
        assert_eq!(rec.ledger[Entry::Correction], 0.0, "{scheme:?}");
        assert!(rel_err(rec.ledger[Entry::Impact], lost) < 1e-9, "{scheme:?}: {} vs {lost}", rec.ledger[Entry::Impact]);
        assert!((rec.total() - 0.25 * w * w).abs() < 1e-12, "{scheme:?}: {}", rec.total());
    }
}
