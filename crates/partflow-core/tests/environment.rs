//! A fluid, external fields and charges (docs/model.md §9–10) against analytic results:
//! Stokes relaxation, terminal velocity, particle paths in a shear flow and a vortex, the
//! cyclotron orbit, E × B drift, two charges flying apart; the ledger closes in each.
mod common;
use common::*;
use partflow_core::fluid::{DragLaw, Flow, Fluid};
use partflow_core::forces::{Coulomb, VACUUM_PERMITTIVITY};
use partflow_core::ledger::Entry;
use partflow_core::state::{CHARGE, FLUID};
use partflow_core::*;
use std::f64::consts::PI;

const R: f64 = 1e-3;
/// Water-like fluid and a glass-like sphere: τ = m / (6π μ R).
const MU: f64 = 1e-3;
const RHO_P: f64 = 2500.0;

fn mass() -> f64 {
    RHO_P * 4.0 / 3.0 * PI * R * R * R
}

fn tau() -> f64 {
    mass() / (6.0 * PI * MU * R)
}

/// A trapezoidal run with a fixed step `dt` (the fixed point to `tol`).
fn fixed(dt: f64, tol: f64) -> Params {
    let mut p = params(Scheme::Trapezoidal, 1.0);
    p.integrator.adaptive = false;
    p.integrator.dt = dt;
    p.integrator.tol = tol;
    p.integrator.target_iterations = 50;
    p
}

fn fluid(flow: Flow, drag: DragLaw, density: f64) -> Fluid {
    Fluid { density, viscosity: MU, flow, drag, buoyancy: true }
}

fn one(at: [f64; 3], v: [f64; 3], p: Params, l: f64) -> Simulation {
    Simulation::new(state(&[at], &[v], &[R], &[mass()]), open_box(l), p).unwrap()
}

/// Total − external work stays as it was: the ledger closes [J].
fn imbalance(sim: &mut Simulation, start: f64) -> f64 {
    let r = sim.record();
    r.total() - r.ledger.external() - start
}

#[test]
fn stokes_drag_relaxes_to_the_flow_exponentially() {
    let u = [0.02, -0.01, 0.005];
    let tau = tau();
    let mut p = fixed(tau / 200.0, 1e-12);
    p.environment.fluid = Some(fluid(Flow::Uniform(u), DragLaw::Stokes, 1000.0));
    let mut sim = one([0.5; 3], [0.0; 3], p, 1.0);
    assert_eq!(sim.physics(), FLUID);
    let e0 = sim.record().total();
    for s in [0.5, 1.0, 2.0, 3.0] {
        sim.advance_to(s * tau).unwrap();
        let v = sim.state.velocity[0];
        for c in 0..3 {
            let want = u[c] * (1.0 - (-s).exp());
            // the trapezoidal rule's error on an exponential, (Δt/τ)²/12 relative: 2e-6
            assert!((v[c] - want).abs() < 3e-6 * u[c].abs(), "t = {s} τ, v[{c}] = {} vs {want}", v[c]);
        }
    }
    // the fluid did the work the sphere gained (no gravity: no buoyancy either)
    let r = sim.record();
    assert!((r.ledger[Entry::DragWork] - r.obs.kinetic_energy).abs() < 1e-12 * r.obs.kinetic_energy);
    assert!(imbalance(&mut sim, e0).abs() < 1e-12 * r.obs.kinetic_energy);
}

/// The terminal speed that balances m g − ρ_f V g against the book's drag, by bisection.
fn terminal_speed(law: DragLaw, rho_f: f64, g: f64) -> f64 {
    let f = fluid(Flow::Uniform([0.0; 3]), law, rho_f);
    let weight = (mass() - rho_f * 4.0 / 3.0 * PI * R * R * R) * g;
    let (mut lo, mut hi) = (0.0, 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let d = f.drag(R, [0.0; 3], [0.0, 0.0, -mid])[2];
        if d < weight {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn a_sphere_settles_at_the_terminal_velocity_of_the_books_drag_and_buoyancy() {
    for (law, rho_f) in [(DragLaw::Zohdi, 1000.0), (DragLaw::SchillerNaumann, 1000.0), (DragLaw::Zohdi, 1.2)] {
        let want = terminal_speed(law, rho_f, 9.81);
        let mut p = params(Scheme::Trapezoidal, 1.0);
        p.gravity = [0.0, 0.0, -9.81];
        p.integrator.tol = 1e-8;
        p.environment.fluid = Some(fluid(Flow::Uniform([0.0; 3]), law, rho_f));
        let mut sim = one([50.0, 50.0, 99.0], [0.0; 3], p, 100.0);
        let e0 = sim.record().total();
        // (Re ~ 10²–10³ in water: the approach takes a few tenths of a second)
        let t = if rho_f > 100.0 { 1.0 } else { 4.0 };
        sim.advance_to(t).unwrap();
        let v = sim.state.velocity[0][2];
        assert!(rel_err(-v, want) < 1e-6, "{law:?} in ρ_f {rho_f}: {v} vs −{want}");
        let scale = sim.record().ledger[Entry::DragWork].abs();
        assert!(imbalance(&mut sim, e0).abs() < 1e-9 * scale, "{law:?}: {}", imbalance(&mut sim, e0));
    }
}

#[test]
fn a_particle_follows_the_analytic_path_in_a_linear_shear() {
    let (rate, tau) = (1.0, tau());
    let (x0, z0, vx0, w) = (0.4, 0.3, 0.01, 0.02);
    let mut p = fixed(tau / 200.0, 1e-12);
    p.environment.fluid = Some(fluid(Flow::Shear { rate, axis: 0, gradient: 2, offset: 0.25 }, DragLaw::Stokes, 1000.0));
    let mut sim = one([x0, 0.5, z0], [vx0, 0.0, w], p, 1.0);
    let zc = z0 - 0.25;
    for s in [0.5, 1.0, 2.0] {
        let t = s * tau;
        sim.advance_to(t).unwrap();
        let e = (-s).exp();
        let z = z0 + w * tau * (1.0 - e);
        let x = x0 + vx0 * tau * (1.0 - e) + rate * ((zc + w * tau) * (t - tau * (1.0 - e)) - w * tau * tau * (1.0 - e * (1.0 + s)));
        let r = sim.state.position[0];
        assert!((r[2] - z).abs() < 1e-6 * w * tau, "z at {s} τ: {} vs {z}", r[2]);
        assert!((r[0] - x).abs() < 1e-5 * (x - x0).abs(), "x at {s} τ: {} vs {x}", r[0]);
    }
}

/// z = x + i y of a Stokes particle in the vortex u = Ω ẑ × r: τ z'' + z' = i Ω z, so
/// z = A e^{λ1 t} + B e^{λ2 t} with τ λ² + λ − i Ω = 0.
fn vortex_path(z0: (f64, f64), v0: (f64, f64), omega: f64, tau: f64, t: f64) -> (f64, f64) {
    type C = (f64, f64);
    let mul = |a: C, b: C| (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0);
    let div = |a: C, b: C| {
        let d = b.0 * b.0 + b.1 * b.1;
        ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
    };
    let sqrt = |a: C| {
        let m = (a.0 * a.0 + a.1 * a.1).sqrt();
        (((m + a.0) / 2.0).sqrt(), a.1.signum() * ((m - a.0) / 2.0).sqrt())
    };
    let exp = |a: C| (a.0.exp() * a.1.cos(), a.0.exp() * a.1.sin());
    let s = sqrt((1.0, 4.0 * omega * tau));
    let l1 = ((-1.0 + s.0) / (2.0 * tau), s.1 / (2.0 * tau));
    let l2 = ((-1.0 - s.0) / (2.0 * tau), -s.1 / (2.0 * tau));
    // A + B = z0, λ1 A + λ2 B = v0
    let a = div((v0.0 - l2.0 * z0.0 + l2.1 * z0.1, v0.1 - l2.0 * z0.1 - l2.1 * z0.0), (l1.0 - l2.0, l1.1 - l2.1));
    let b = (z0.0 - a.0, z0.1 - a.1);
    let (e1, e2) = (exp((l1.0 * t, l1.1 * t)), exp((l2.0 * t, l2.1 * t)));
    let (p, q) = (mul(a, e1), mul(b, e2));
    (p.0 + q.0, p.1 + q.1)
}

#[test]
fn a_particle_released_in_a_vortex_follows_the_analytic_path_and_drifts_out() {
    let tau = tau();
    let omega = 0.5 / tau;
    let c = [0.5, 0.5, 0.5];
    let mut p = fixed(tau / 200.0, 1e-12);
    p.environment.fluid = Some(fluid(Flow::Vortex { center: c, axis: [0.0, 0.0, 1.0], rate: omega }, DragLaw::Stokes, 1000.0));
    let (z0, v0) = ((0.05, 0.0), (0.0, 0.0));
    let mut sim = one([c[0] + z0.0, c[1] + z0.1, c[2]], [v0.0, v0.1, 0.0], p, 1.0);
    let e0 = sim.record().total();
    for s in [1.0, 3.0, 6.0] {
        sim.advance_to(s * tau).unwrap();
        let (x, y) = vortex_path(z0, v0, omega, tau, s * tau);
        let r = sim.state.position[0];
        let err = ((r[0] - c[0] - x).powi(2) + (r[1] - c[1] - y).powi(2)).sqrt();
        assert!(err < 1e-5 * z0.0, "at {s} τ: ({}, {}) vs ({x}, {y})", r[0] - c[0], r[1] - c[1]);
    }
    // heavier than the fluid's parcel, it spirals outwards (the vortex's radial drift)
    let r = sim.state.position[0];
    assert!(((r[0] - c[0]).powi(2) + (r[1] - c[1]).powi(2)).sqrt() > 1.01 * z0.0);
    let scale = sim.record().ledger[Entry::DragWork].abs();
    assert!(imbalance(&mut sim, e0).abs() < 1e-9 * scale);
}

fn charged(q: f64, b: [f64; 3], e: [f64; 3], dt: f64) -> Simulation {
    let mut p = fixed(dt, 1e-13);
    p.environment.magnetic_field = b;
    p.environment.electric_field = e;
    let mut st = state(&[[0.5; 3]], &[[0.0; 3]], &[R], &[mass()]);
    st.charge = vec![q];
    Simulation::new(st, open_box(1.0), p).unwrap()
}

#[test]
fn a_charge_circles_in_a_magnetic_field_at_constant_speed() {
    let (q, bz, v) = (1e-4, 0.5, 0.01);
    let m = mass();
    let (omega, radius) = (q * bz / m, m * v / (q * bz));
    let period = 2.0 * PI / omega;
    let mut sim = charged(q, [0.0, 0.0, bz], [0.0; 3], period / 2000.0);
    assert_eq!(sim.physics(), CHARGE);
    sim.state.velocity[0] = [v, 0.0, 0.0];
    sim.state_changed();
    // the orbit's centre: r0 + (m/(qB)) v0 × ẑ... for q B > 0 the charge turns clockwise
    let centre = [0.5, 0.5 - radius, 0.5];
    let mut worst_speed: f64 = 0.0;
    let mut worst_r: f64 = 0.0;
    for k in 1..=40 {
        sim.advance_to(k as f64 * period / 40.0).unwrap();
        let (r, u) = (sim.state.position[0], sim.state.velocity[0]);
        worst_speed = worst_speed.max((((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt()) - v).abs() / v);
        worst_r = worst_r.max(((((r[0] - centre[0]).powi(2) + (r[1] - centre[1]).powi(2)).sqrt()) - radius).abs() / radius);
    }
    // the trapezoidal rule keeps |v| (a rotation by the Cayley map, solved per particle) to
    // tolerance; the radius to the rule's (ω Δt)² / 12 = 8e-7
    assert!(worst_speed < 1e-12, "speed drifts by {worst_speed:e}"); // (2000 steps of a few ulps)
    assert!(worst_r < 2e-6, "radius off by {worst_r:e}");
    // after one period it is back where it started, to the rule's phase error (ω Δt)² / 12 per
    // radian: 2π × 8e-7
    let r = sim.state.position[0];
    let back = ((r[0] - 0.5).powi(2) + (r[1] - 0.5).powi(2)).sqrt() / radius;
    assert!(back < 1e-5, "{back:e} of the radius from the start after one period");
    assert!(sim.record().ledger[Entry::FieldWork].abs() < 1e-10 * 0.5 * m * v * v);
}

#[test]
fn crossed_fields_make_a_charge_drift_at_e_over_b() {
    let (q, bz, ex) = (1e-4, 0.5, 0.05);
    let m = mass();
    let period = 2.0 * PI * m / (q * bz);
    let mut sim = charged(q, [0.0, 0.0, bz], [ex, 0.0, 0.0], period / 2000.0);
    let e0 = sim.record().total();
    sim.advance_to(2.0 * period).unwrap();
    // from rest the path is a cycloid: after whole periods it has moved by v_d t exactly,
    // v_d = E × B / B² = −(E/B) ŷ
    let r = sim.state.position[0];
    let drift = -(ex / bz) * 2.0 * period;
    assert!(rel_err(r[1] - 0.5, drift) < 1e-5, "{} vs {drift}", r[1] - 0.5);
    assert!((r[0] - 0.5).abs() < 1e-5 * drift.abs());
    // the field's work is the kinetic energy (zero again after whole periods, to the rule)
    let rec = sim.record();
    assert!(imbalance(&mut sim, e0).abs() < 1e-12 * (q * ex * drift).abs());
    assert!((rec.ledger[Entry::FieldWork] - rec.obs.kinetic_energy).abs() < 1e-12 * (q * ex * drift).abs());
}

#[test]
fn two_like_charges_fly_apart_with_the_shifted_potential() {
    let (q, d0, rc) = (2e-8, 0.01, 0.05);
    let k = 1.0 / (4.0 * PI * VACUUM_PERMITTIVITY);
    // (the force jumps to zero at the cutoff: the step that crosses it errs by about
    // F(r_c) × its move / 2, 1.7e-4 of the energy at 1e-5 s steps, 1.1e-5 at 1e-6 s)
    let mut sim = coulomb_run(&[[0.45, 0.5, 0.5], [0.45 + d0, 0.5, 0.5]], &[q, q], 1.0, 1e-6, rc);
    let r0 = sim.record();
    let want = k * q * q * (1.0 / d0 - 1.0 / rc);
    assert!(rel_err(r0.electric_energy, want) < 1e-12);
    assert!(rel_err(r0.potential_energy, want) < 1e-12);
    // until well past the cutoff
    let mut t = 0.0;
    while sim.state.position[1][0] - sim.state.position[0][0] < 2.0 * rc {
        t += 0.05;
        sim.advance_to(t).unwrap();
    }
    let r = sim.record();
    assert_eq!(r.electric_energy, 0.0);
    assert!(rel_err(r.obs.kinetic_energy, want) < 1e-4, "{} vs {want}", r.obs.kinetic_energy);
    assert!(rel_err(r.total(), r0.total()) < 1e-4);
    // momentum stays zero
    assert!((r.obs.momentum[0]).abs() < 1e-12 * mass() * (want / mass()).sqrt());
}

/// Spheres at rest at `pos` with charges `q` in the unit box, restitution `e`, the Coulomb force
/// within `cutoff`, trapezoidal steps up to `dt` to TOL 1e-8.
fn coulomb_run(pos: &[[f64; 3]], q: &[f64], e: f64, dt: f64, cutoff: f64) -> Simulation {
    let mut p = params(Scheme::Trapezoidal, e);
    p.integrator.tol = 1e-8;
    (p.integrator.dt_max, p.integrator.dt) = (dt, dt);
    p.environment.coulomb = Some(Coulomb { cutoff, permittivity: VACUUM_PERMITTIVITY });
    let n = pos.len();
    let mut st = state(pos, &vec![[0.0; 3]; n], &vec![R; n], &vec![mass(); n]);
    st.charge = q.to_vec();
    Simulation::new(st, open_box(1.0), p).unwrap()
}

#[test]
fn opposite_charges_collide_exactly_and_the_ledger_closes() {
    let q = 3e-8;
    // (the pair closes at ~26 m/s into a 1/d² attraction: the trapezoidal rule's error on the
    // last steps before contact, Δr³ F''/12, is 4e-6 J a step at 1e-5 s, 4e-12 J at 1e-7 s)
    let mut sim = coulomb_run(&[[0.45, 0.5, 0.5], [0.47, 0.5, 0.5]], &[q, -q], 0.6, 1e-7, 0.05);
    let e0 = sim.record().total();
    sim.advance_to(4e-3).unwrap();
    let r = sim.record();
    assert!(r.ledger[Entry::Impact] > 0.0, "they met");
    // the pair potential's change and the impacts' dissipation balance the kinetic energy
    assert!((r.total() - e0).abs() < 1e-4 * r.ledger[Entry::Impact], "{} vs {e0}, impacts {}", r.total(), r.ledger[Entry::Impact]);
    // momentum: the pair force and the impacts cancel pairwise
    assert!(r.obs.momentum[0].abs() < 1e-15);
}

#[test]
fn a_checkpoint_of_charges_in_a_fluid_resumes_bit_for_bit() {
    let mut p = params(Scheme::Trapezoidal, 0.8);
    p.gravity = [0.0, 0.0, -9.81];
    p.environment.fluid = Some(fluid(Flow::Vortex { center: [0.05; 3], axis: [0.0, 0.0, 1.0], rate: 3.0 }, DragLaw::Zohdi, 1.2));
    p.environment.coulomb = Some(Coulomb { cutoff: 0.02, permittivity: VACUUM_PERMITTIVITY });
    p.environment.magnetic_field = [0.0, 0.1, 0.2];
    let pos: Vec<[f64; 3]> =
        (0..27).map(|k| [0.02 + 0.03 * (k % 3) as f64, 0.02 + 0.03 * (k / 3 % 3) as f64, 0.02 + 0.03 * (k / 9) as f64]).collect();
    let vel: Vec<[f64; 3]> = (0..27).map(|k| [0.1 * ((k * 7 % 5) as f64 - 2.0), 0.05 * ((k % 4) as f64 - 1.5), 0.0]).collect();
    let mut st = state(&pos, &vel, &[R; 27], &[mass(); 27]);
    st.charge = (0..27).map(|k| if k % 2 == 0 { 1e-9 } else { -2e-9 }).collect();
    let make = || Simulation::new(st.clone(), open_box(0.1), p.clone()).unwrap();
    let mut a = make();
    a.advance_to(0.05).unwrap();
    let saved = a.checkpoint();
    a.advance_to(0.1).unwrap();
    let mut b = make();
    b.restore(&saved).unwrap();
    b.advance_to(0.1).unwrap();
    assert_eq!(a.state, b.state);
    assert_eq!(a.record().ledger, b.record().ledger);
    assert!(a.record().ledger[Entry::DragWork] < 0.0);
    // a run without the fluid refuses it, naming what differs
    let mut other = p.clone();
    other.environment.fluid = None;
    let mut c = Simulation::new(st.clone(), open_box(0.1), other).unwrap();
    let err = c.restore(&saved).unwrap_err().to_string();
    assert!(err.contains("fluid on"), "{err}");
}

#[test]
fn bad_environments_are_refused_in_one_line() {
    let mk = |f: &dyn Fn(&mut Params)| {
        let mut p = params(Scheme::Trapezoidal, 1.0);
        f(&mut p);
        Simulation::new(state(&[[0.5; 3]], &[[0.0; 3]], &[R], &[mass()]), open_box(1.0), p).err().map(|e| e.to_string())
    };
    let f = |density, viscosity| Some(Fluid { density, viscosity, flow: Flow::Uniform([0.0; 3]), drag: DragLaw::Zohdi, buoyancy: true });
    assert!(mk(&|p| p.environment.fluid = f(1000.0, 0.0)).unwrap().contains("fluid.viscosity"));
    assert!(mk(&|p| p.environment.fluid = f(-1.0, 1e-3)).unwrap().contains("fluid.density"));
    assert!(mk(&|p| p.environment.electric_field = [f64::NAN, 0.0, 0.0]).unwrap().contains("forces.electric_field"));
    assert!(mk(&|p| p.environment.coulomb = Some(Coulomb { cutoff: 0.0, permittivity: 1.0 })).unwrap().contains("coulomb.cutoff"));
    let grid = partflow_core::fluid::Grid { origin: [0.0; 3], spacing: [0.5; 3], shape: [2, 2, 2], velocity: vec![[0.0; 3]; 8] };
    let e = mk(&|p| p.environment.fluid = Some(Fluid { flow: Flow::Grid(Box::new(grid.clone())), ..f(1.0, 1e-3).unwrap() })).unwrap();
    assert!(e.contains("must cover the box"), "{e}");
    // the Coulomb cutoff against a periodic box
    let mut p = params(Scheme::Trapezoidal, 1.0);
    p.environment.coulomb = Some(Coulomb { cutoff: 0.6, permittivity: VACUUM_PERMITTIVITY });
    let e = Simulation::new(state(&[[0.5; 3]], &[[0.0; 3]], &[R], &[mass()]), periodic_box(1.0), p).err().unwrap().to_string();
    assert!(e.contains("periodic"), "{e}");
}

/// The fast path books the fluid's and the fields' work as the general pipeline does, bit for
/// bit: the explicit scheme with drag, buoyancy and both fields, and the trapezoidal one with
/// forces constant within a step (gravity and a uniform E: drag and B vary with v).
#[test]
fn both_schedules_book_the_fluid_and_the_fields_alike() {
    let cases: [(Scheme, bool); 2] = [(Scheme::Explicit, true), (Scheme::Trapezoidal, false)];
    for (scheme, drag) in cases {
        let mut p = params(scheme, 0.7);
        (p.contact.friction_static, p.contact.friction_dynamic) = (0.4, 0.3);
        p.walls = p.contact;
        p.gravity = [0.0, 0.0, -9.81];
        p.environment.electric_field = [300.0, 0.0, 100.0];
        if drag {
            p.environment.magnetic_field = [0.0, 0.2, 0.1];
            p.environment.fluid = Some(fluid(Flow::Shear { rate: 2.0, axis: 0, gradient: 2, offset: 0.0 }, DragLaw::Zohdi, 1.2));
        }
        let pos: Vec<[f64; 3]> =
            (0..64).map(|k| [0.01 + 0.012 * (k % 4) as f64, 0.01 + 0.012 * (k / 4 % 4) as f64, 0.004 + 0.012 * (k / 16) as f64]).collect();
        let vel: Vec<[f64; 3]> = (0..64).map(|k| [0.2 * ((k * 7 % 5) as f64 - 2.0), 0.1 * ((k % 4) as f64 - 1.5), -0.3]).collect();
        let mut st = state(&pos, &vel, &[0.004; 64], &[mass(); 64]);
        st.charge = (0..64).map(|k| if k % 3 == 0 { 2e-8 } else { -1e-8 }).collect();
        let make = || Simulation::new(st.clone(), open_box(0.06), p.clone()).unwrap();
        let (mut fast, mut general) = (make(), make());
        general.set_general_pipeline(true);
        for s in [&mut fast, &mut general] {
            s.advance_to(0.05).unwrap();
        }
        assert!(fast.fast_steps == fast.steps && fast.steps > 20, "{scheme:?}: {} of {} fast", fast.fast_steps, fast.steps);
        assert_eq!(general.fast_steps, 0);
        assert_eq!(fast.state, general.state, "{scheme:?}");
        let (a, b) = (fast.record(), general.record());
        assert_eq!(a.ledger, b.ledger, "{scheme:?}");
        assert!(a.ledger[Entry::FieldWork] != 0.0 && a.ledger[Entry::Impact] > 0.0);
        assert_eq!(a.ledger[Entry::DragWork] != 0.0, drag);
    }
}

#[test]
fn a_fixed_step_beyond_the_drags_relaxation_time_is_refused() {
    for scheme in [Scheme::Explicit, Scheme::Trapezoidal] {
        let mut p = fixed(3.0 * tau(), 1e-8);
        p.integrator.scheme = scheme;
        p.environment.fluid = Some(fluid(Flow::Uniform([0.0; 3]), DragLaw::Zohdi, 1000.0));
        let e = Simulation::new(state(&[[0.5; 3]], &[[0.0; 3]], &[R], &[mass()]), open_box(1.0), p.clone()).err().unwrap().to_string();
        assert!(e.contains("integrator.dt") && e.contains("relaxation time"), "{e}");
        p.integrator.dt = 0.5 * tau();
        assert!(Simulation::new(state(&[[0.5; 3]], &[[0.0; 3]], &[R], &[mass()]), open_box(1.0), p).is_ok());
    }
}

/// Charges poured in bring their Coulomb energy (booked in `added_energy`), and charges an
/// outlet removes take theirs (in `discharged_energy`): the balance stays closed.
#[test]
fn poured_and_discharged_charges_keep_the_balance() {
    let q = 2e-8;
    let mut sim = coulomb_run(&[[0.5, 0.5, 0.5]], &[q], 1.0, 1e-6, 0.09);
    sim.set_walls(vec![], vec![Outlet { lower: [0.53, 0.0, 0.0], upper: [1.0, 1.0, 1.0] }]).unwrap();
    let e0 = sim.record().total();
    let mut add = state(&[[0.51, 0.5, 0.5]], &[[0.0; 3]], &[R], &[mass()]);
    add.charge = vec![q];
    sim.add_particles_of(&add, &[0]).unwrap();
    let k = 1.0 / (4.0 * PI * VACUUM_PERMITTIVITY);
    let pair = k * q * q * (1.0 / 0.01 - 1.0 / 0.09);
    let r = sim.record();
    assert!(rel_err(r.added_energy, pair) < 1e-12, "{} vs {pair}", r.added_energy);
    // the pair flies apart; the outlet takes the second sphere while it still feels the first
    let balance = |r: &partflow_core::columns::Record| r.total() + r.discharged_energy - r.added_energy - r.ledger.external() - e0;
    while sim.record().discharged == 0 {
        let t = sim.time + 1e-3;
        sim.advance_to(t).unwrap();
    }
    let r = sim.record();
    assert_eq!(sim.len(), 1);
    assert!(balance(&r).abs() < 1e-4 * pair, "imbalance {} of {pair}", balance(&r));
}

/// A charged gas in a vortex with a magnetic field, large enough for every loop to split
/// (10,000 spheres): 1, 2 and 3 threads give the same bits, ledger included.
#[cfg(feature = "parallel")]
#[test]
fn a_charged_gas_in_a_fluid_runs_the_same_on_any_number_of_threads() {
    use partflow_core::generate::{group_rng, place, sphere_mass, Group};
    let dom = Domain::new([0.0; 3], [0.3, 0.3, 0.3], [false, false, true]).unwrap();
    let g = Group {
        count: 10_000,
        lower: [0.0; 3],
        upper: [0.3, 0.3, 0.3],
        radius_min: 0.002,
        radius_max: 0.003,
        velocity: [0.0; 3],
        velocity_spread: 0.2,
        lattice: false,
    };
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(7, 0), "p").unwrap();
    let mass: Vec<f64> = radius.iter().map(|&r| sphere_mass(2500.0, r)).collect();
    let mut st = State::new(position, velocity, radius, mass);
    st.charge = (0..10_000).map(|k| if k % 2 == 0 { 1e-9 } else { -1e-9 }).collect();
    let mut p = params(Scheme::Trapezoidal, 0.7);
    p.gravity = [0.0, 0.0, -9.81];
    p.environment.fluid = Some(fluid(Flow::Vortex { center: [0.15, 0.15, 0.0], axis: [0.0, 0.0, 1.0], rate: 5.0 }, DragLaw::Zohdi, 1.2));
    p.environment.magnetic_field = [0.0, 0.0, 0.5];
    p.environment.coulomb = Some(Coulomb { cutoff: 0.012, permittivity: VACUUM_PERMITTIVITY });
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut sim = Simulation::new(st.clone(), dom, p.clone()).unwrap();
            sim.advance_to(0.01).unwrap();
            let r = sim.record();
            (sim.state, r.ledger, sim.steps)
        })
    };
    let one = run(1);
    assert!(one.2 > 5 && one.1[Entry::DragWork] != 0.0);
    for threads in [2, 3] {
        let other = run(threads);
        assert!(other.0 == one.0 && other.1 == one.1 && other.2 == one.2, "{threads} threads differ from 1");
    }
}

/// Moving charges by hand books their pair energy as brought in; a drag with
/// `target_iterations = 1` is refused: its fixed point needs a second iterate.
#[test]
fn moved_charges_are_booked_and_a_velocity_force_needs_two_iterations() {
    let q = 2e-8;
    let mut p = params(Scheme::Trapezoidal, 1.0);
    p.environment.coulomb = Some(Coulomb { cutoff: 0.09, permittivity: VACUUM_PERMITTIVITY });
    let mut st = state(&[[0.5, 0.5, 0.5], [0.52, 0.5, 0.5]], &[[0.0; 3]; 2], &[R, R], &[mass(), mass()]);
    st.charge = vec![q, q];
    let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
    let e0 = sim.record().total();
    sim.set_positions(vec![[0.5, 0.5, 0.5], [0.505, 0.5, 0.5]]).unwrap();
    let r = sim.record();
    assert!((r.total() - r.added_energy - e0).abs() < 1e-12 * r.electric_energy, "{} {} {e0}", r.total(), r.added_energy);

    let mut p = params(Scheme::Trapezoidal, 1.0);
    p.integrator.target_iterations = 1;
    p.environment.fluid = Some(fluid(Flow::Uniform([0.01, 0.0, 0.0]), DragLaw::Stokes, 1000.0));
    let e = Simulation::new(state(&[[0.5; 3]], &[[0.0; 3]], &[R], &[mass()]), open_box(1.0), p).err().unwrap().to_string();
    assert!(e.contains("integrator.target_iterations") && e.contains("at least 2"), "{e}");
}
