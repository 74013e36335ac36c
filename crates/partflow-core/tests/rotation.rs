//! Rotating spheres against rigid-body mechanics: rolling and sliding on an incline, a spun
//! sphere that ends rolling, oblique impacts (Chung & Ooi 2011, tests 4 and 7), rolling
//! resistance, and a frictional cluster's momenta and energy; on both schedules of the step.
mod common;
use common::*;
use partflow_core::ledger::Entry;
use partflow_core::*;

const G: f64 = 9.81;

/// One sphere (R = 0.01 m, m = 0.01 kg) on the floor of a box periodic in x and y, friction
/// μ_s = μ_d = `mu`, rolling resistance `mu_r`, gravity `g`, spin `w0`, velocity `v0`; the
/// general pipeline with `general`.
fn on_floor(mu: f64, mu_r: f64, g: Vec3, v0: Vec3, w0: Vec3, general: bool) -> Simulation {
    on_floor_with(Scheme::Trapezoidal, mu, mu_r, g, v0, w0, general)
}

fn on_floor_with(scheme: Scheme, mu: f64, mu_r: f64, g: Vec3, v0: Vec3, w0: Vec3, general: bool) -> Simulation {
    let mut p = params(scheme, 0.0);
    p.integrator.rotation = true;
    p.gravity = g;
    p.walls.friction_static = mu;
    p.walls.friction_dynamic = mu;
    p.walls.rolling_friction = mu_r;
    let dom = Domain::new([0.0; 3], [1.0, 1.0, 0.5], [true, true, false]).unwrap();
    let mut st = state(&[[0.5, 0.5, 0.01]], &[v0], &[0.01], &[0.01]);
    st.angular_velocity = vec![w0];
    let mut sim = Simulation::new(st, dom, p).unwrap();
    sim.set_general_pipeline(general);
    sim
}

/// Runs `sim` to `t` and checks that it took the schedule it was set to.
fn run_to(sim: &mut Simulation, t: f64, general: bool) {
    sim.advance_to(t).unwrap();
    if general {
        assert_eq!(sim.fast_steps, 0, "the general pipeline ran");
    } else {
        assert!(sim.fast_steps == sim.steps, "the fast path ran ({} of {} steps)", sim.fast_steps, sim.steps);
    }
}

/// Below tan θ = 3.5 μ a sphere rolls down without slipping: a = 5/7 g sin θ, ω = v / R;
/// above it slides: a = g (sin θ − μ cos θ), dω/dt = 5/2 μ g cos θ / R.
#[test]
fn incline_rolls_below_the_threshold_and_slides_above() {
    let mu = 0.2; // threshold tan θ = 0.7, θ = 35°
    let t = 0.2;
    for general in [false, true] {
        for theta_deg in [10.0f64, 25.0, 45.0, 60.0] {
            let th = theta_deg.to_radians();
            let g = [G * th.sin(), 0.0, -G * th.cos()];
            let mut sim = on_floor(mu, 0.0, g, [0.0; 3], [0.0; 3], general);
            run_to(&mut sim, t, general);
            let (v, w) = (sim.state.velocity[0], sim.state.angular_velocity[0]);
            let (a, alpha) = if th.tan() < 3.5 * mu {
                (5.0 / 7.0 * G * th.sin(), 5.0 / 7.0 * G * th.sin() / 0.01)
            } else {
                (G * (th.sin() - mu * th.cos()), 2.5 * mu * G * th.cos() / 0.01)
            };
            assert!(rel_err(v[0], a * t) < 1e-6, "θ = {theta_deg}°: v = {} against {}", v[0], a * t);
            assert!(rel_err(w[1], alpha * t) < 1e-6, "θ = {theta_deg}°: ω = {} against {}", w[1], alpha * t);
            assert!(v[2].abs() < 1e-9 && w[0].abs() < 1e-12 && w[2].abs() < 1e-12, "{v:?} {w:?}");
        }
    }
}

/// The explicit scheme rolls the sphere down the incline too (its first-order position update
/// aside, the velocities are exact: a constant acceleration).
#[test]
fn explicit_scheme_rolls_down_the_incline() {
    let th = 20.0f64.to_radians();
    let g = [G * th.sin(), 0.0, -G * th.cos()];
    for general in [false, true] {
        let mut sim = on_floor_with(Scheme::Explicit, 0.2, 0.0, g, [0.0; 3], [0.0; 3], general);
        run_to(&mut sim, 0.1, general);
        let a = 5.0 / 7.0 * G * th.sin();
        assert!(rel_err(sim.state.velocity[0][0], a * 0.1) < 1e-6, "{:?}", sim.state.velocity[0]);
        assert!(rel_err(sim.state.angular_velocity[0][1] * 0.01, a * 0.1) < 1e-6);
    }
}

/// A sphere spun at ω0 and set down at rest slides until it rolls, at v = 2/7 R ω0, after
/// t = 2 R ω0 / (7 μ g); friction dissipates m R² ω0² / 7 of its 1/5 m R² ω0².
#[test]
fn a_spun_sphere_ends_rolling_at_two_sevenths() {
    let (mu, w0, r, m) = (0.3, 100.0, 0.01, 0.01);
    let t_roll = 2.0 * r * w0 / (7.0 * mu * G);
    for general in [false, true] {
        let mut sim = on_floor(mu, 0.0, [0.0, 0.0, -G], [0.0; 3], [0.0, w0, 0.0], general);
        run_to(&mut sim, 0.5 * t_roll, general);
        // sliding: the friction force μ m g accelerates it
        assert!(rel_err(sim.state.velocity[0][0], mu * G * 0.5 * t_roll) < 1e-6, "{:?}", sim.state.velocity[0]);
        run_to(&mut sim, 2.0 * t_roll, general);
        let (v, w) = (sim.state.velocity[0], sim.state.angular_velocity[0]);
        assert!(rel_err(v[0], 2.0 / 7.0 * r * w0) < 1e-6, "v = {} against {}", v[0], 2.0 / 7.0 * r * w0);
        assert!(rel_err(w[1], v[0] / r) < 1e-9, "rolls: ω R = {} against v = {}", w[1] * r, v[0]);
        let rec = sim.record();
        let lost = m * r * r * w0 * w0 / 7.0;
        assert!(rel_err(rec.ledger[Entry::Friction], lost) < 1e-6, "friction {} against {lost}", rec.ledger[Entry::Friction]);
        let e0 = 0.5 * 0.4 * m * r * r * w0 * w0;
        assert!((rec.total() - rec.potential_energy - e0).abs() < 1e-9 * e0, "the ledger closes: {} against {e0}", rec.total());
    }
}

/// A rolling sphere decelerates at 5/7 μ_r g under rolling resistance, then stays at rest.
#[test]
fn rolling_resistance_stops_a_rolling_sphere_and_holds_it() {
    let (mu, mu_r, v0, r) = (0.5, 0.05, 0.2, 0.01);
    let decel = 5.0 / 7.0 * mu_r * G;
    let t_stop = v0 / decel;
    for general in [false, true] {
        let mut sim = on_floor(mu, mu_r, [0.0, 0.0, -G], [v0, 0.0, 0.0], [0.0, v0 / r, 0.0], general);
        run_to(&mut sim, 0.5 * t_stop, general);
        let v = sim.state.velocity[0][0];
        assert!(rel_err(v, v0 - decel * 0.5 * t_stop) < 1e-6, "v = {v} against {}", v0 - decel * 0.5 * t_stop);
        run_to(&mut sim, 1.5 * t_stop, general);
        let (v, w) = (sim.state.velocity[0], sim.state.angular_velocity[0]);
        assert!(v[0].abs() < 1e-12 && w[1].abs() < 1e-10, "at rest: {v:?} {w:?}");
        let x = sim.state.position[0][0];
        run_to(&mut sim, 2.0 * t_stop, general);
        assert!((sim.state.position[0][0] - x).abs() < 1e-12, "no creep");
        let rec = sim.record();
        let e0 = 0.5 * 0.01 * v0 * v0 * 1.4;
        assert!(rel_err(rec.ledger[Entry::Rolling] + rec.ledger[Entry::Friction], e0) < 1e-6, "{:?}", rec.ledger);
    }
}

/// Oblique impacts on a wall, rigid-body impulse theory (Chung & Ooi 2011, test 4): below
/// tan θ* = 3.5 μ (1 + e) the contact sticks (v_t' = 5/7 v_t, ω' = v_t' / R), above it slides
/// (v_t' = v_t − μ (1 + e) v_n, ω' = 5/2 μ (1 + e) v_n / R).
#[test]
fn oblique_impacts_stick_below_and_slide_above_the_critical_angle() {
    let (e, mu, speed, r) = (0.5, 0.3, 2.0, 0.01);
    for general in [false, true] {
        for deg in [5.0f64, 20.0, 45.0, 55.0, 65.0, 85.0] {
            let th = deg.to_radians();
            let (vt, vn) = (speed * th.sin(), speed * th.cos());
            let mut p = params(Scheme::Trapezoidal, e);
            p.integrator.rotation = true;
            (p.walls.friction_static, p.walls.friction_dynamic) = (mu, mu);
            let mut st = state(&[[0.5, 0.5, 0.011]], &[[vt, 0.0, -vn]], &[r], &[0.01]);
            st.angular_velocity = vec![[0.0; 3]];
            let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
            sim.set_general_pipeline(general);
            run_to(&mut sim, 0.05, general);
            let (v, w) = (sim.state.velocity[0], sim.state.angular_velocity[0]);
            let (vt1, w1) = if th.tan() < 3.5 * mu * (1.0 + e) {
                (5.0 / 7.0 * vt, 5.0 / 7.0 * vt / r)
            } else {
                (vt - mu * (1.0 + e) * vn, 2.5 * mu * (1.0 + e) * vn / r)
            };
            assert!(rel_err(v[2], e * vn) < 1e-9, "{deg}°: v_n' = {}", v[2]);
            assert!(rel_err(v[0], vt1) < 1e-9, "{deg}°: v_t' = {} against {vt1}", v[0]);
            assert!(rel_err(w[1], w1) < 1e-9, "{deg}°: ω' = {} against {w1}", w[1]);
        }
    }
}

/// Two equal spheres meet head on with opposite spins whose contact points move together
/// (no slip): friction does nothing, they keep their spins (Chung & Ooi 2011, test 7).
#[test]
fn opposite_spins_without_slip_are_kept() {
    let mut p = params(Scheme::Trapezoidal, 0.8);
    p.integrator.rotation = true;
    (p.contact.friction_static, p.contact.friction_dynamic) = (0.4, 0.4);
    let mut st = state(&[[0.4, 0.5, 0.5], [0.6, 0.5, 0.5]], &[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], &[0.05, 0.05], &[1.0, 1.0]);
    let w = [0.0, 0.0, 30.0];
    st.angular_velocity = vec![w, [0.0, 0.0, -30.0]];
    let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
    sim.advance_to(0.1).unwrap();
    assert!(sim.record().ledger[Entry::Impact] > 0.0, "they collided");
    assert_eq!(sim.state.angular_velocity[0], w);
    assert!(sim.state.velocity[0][1].abs() < 1e-15 && rel_err(sim.state.velocity[0][0], -0.8) < 1e-9);
}

/// Σ m x × v + I ω of a set of spheres [kg m² s⁻¹].
fn angular_momentum(st: &State) -> Vec3 {
    let mut l = [0.0; 3];
    for i in 0..st.len() {
        let (x, v, m) = (st.position[i], st.velocity[i], st.mass[i]);
        let orbit = [x[1] * v[2] - x[2] * v[1], x[2] * v[0] - x[0] * v[2], x[0] * v[1] - x[1] * v[0]];
        for a in 0..3 {
            l[a] += m * orbit[a] + st.inertia(i) * st.angular_velocity[i][a];
        }
    }
    l
}

/// A cluster of 64 spinning frictional spheres with rolling resistance thrown together in
/// free space keeps its linear momentum to round-off and its angular momentum to the
/// within-step geometry's bound; the ledger closes; both schedules agree bit for bit.
#[test]
fn a_frictional_cluster_keeps_its_momenta_and_closes_its_ledger() {
    let run = |general: bool, dt_max: f64| {
        let mut p = params(Scheme::Trapezoidal, 0.6);
        (p.integrator.dt_max, p.integrator.dt) = (dt_max, dt_max.min(1e-4));
        p.integrator.rotation = true;
        (p.contact.friction_static, p.contact.friction_dynamic) = (0.5, 0.4);
        (p.contact.rolling_friction, p.contact.twisting_friction) = (0.05, 0.05);
        let (mut pos, mut vel, mut rad, mut mass, mut spin) = (vec![], vec![], vec![], vec![], vec![]);
        let mut k = 0.0f64;
        for a in 0..4 {
            for b in 0..4 {
                for c in 0..4 {
                    k += 1.0;
                    let x = [0.4 + 0.025 * a as f64, 0.4 + 0.025 * b as f64, 0.4 + 0.025 * c as f64];
                    // towards the centre, with a swirl and spins of both senses
                    let d = [0.4375 - x[0], 0.4375 - x[1], 0.4375 - x[2]];
                    vel.push([5.0 * d[0] - 2.0 * d[1], 5.0 * d[1] + 2.0 * d[0], 5.0 * d[2]]);
                    spin.push([20.0 * (k * 1.3).sin(), 20.0 * (k * 2.1).cos(), 20.0 * (k * 0.7).sin()]);
                    pos.push(x);
                    let r = 0.009 + 0.002 * (k * 0.37).sin().abs();
                    rad.push(r);
                    mass.push(2500.0 * 4.19 * r * r * r);
                }
            }
        }
        let mut st = state(&pos, &vel, &rad, &mass);
        st.angular_velocity = spin;
        let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
        sim.set_general_pipeline(general);
        let (r0, l0) = (sim.record(), angular_momentum(&sim.state));
        run_to(&mut sim, 0.05, general);
        (sim, r0, l0)
    };
    let (mut fast, r0, l0) = run(false, 1e-3);
    let (general, _, _) = run(true, 1e-3);
    assert_eq!(fast.state, general.state, "the schedules agree bit for bit");
    let r1 = fast.record();
    assert!(r1.ledger[Entry::Friction] > 1e-4 * r0.total() && r1.ledger[Entry::Rolling] > 0.0, "{:?}", r1.ledger);
    let scale = fast.state.mass.iter().sum::<f64>() * 1.0;
    for a in 0..3 {
        assert!((r1.obs.momentum[a] - r0.obs.momentum[a]).abs() < 1e-14 * scale, "momentum {a}");
    }
    let l1 = angular_momentum(&fast.state);
    let lscale = l0.iter().map(|x| x.abs()).fold(0.0, f64::max);
    let dl = (0..3).map(|a| (l1[a] - l0[a]).abs()).fold(0.0, f64::max);
    // the position update moves each particle by Δt (v + v')/2 while its impulses act at
    // the step's start geometry: Σ m Δx × v' is first order in Δt (measured 8.5e-4 of |L| at
    // Δt ≤ 1e-3 s, 8.3e-5 at 1e-4 s, 8.4e-6 at 1e-5 s); a missing or wrong torque would not
    // shrink with the step
    let (fine, _, _) = run(false, 1e-4);
    let l2 = angular_momentum(&fine.state);
    let dl2 = (0..3).map(|a| (l2[a] - l0[a]).abs()).fold(0.0, f64::max);
    println!("angular momentum: {l0:?} → {l1:?}, |ΔL|/|L| = {:.2e} (Δt ≤ 1e-3 s), {:.2e} (1e-4 s)", dl / lscale, dl2 / lscale);
    assert!(dl < 2e-3 * lscale, "angular momentum moved by {dl:e} of {lscale:e}");
    assert!(dl2 < 0.2 * dl, "first order in the step: {dl2:e} against {dl:e}");
    assert!(rel_err(r1.total(), r0.total()) < 1e-9, "the ledger closes: {} against {}", r1.total(), r0.total());
}

/// A sphere carried round a turning drum in rigid co-rotation (gravity off: the wall gives the
/// centripetal impulses) keeps co-rotating: its spin equals the drum's, so neither friction
/// nor rolling resistance (relative to the wall's own rotation) acts, and the ledger closes
/// with the wall's work. Without the wall's spin in the rolling term, the resistance would
/// brake the sphere's ω = Ω.
#[test]
fn a_sphere_co_rotating_with_a_drum_stays_so() {
    let omega = 2.0;
    let c = [0.11, 0.03, 0.11];
    let drum = Wall {
        shape: Shape::Tube { point: [0.11, 0.0, 0.11], axis: [0.0, 1.0, 0.0], radii: [0.1, 0.1], extent: Some([0.0, 0.06]), inside: true },
        motion: Motion { angular_velocity: [0.0, omega, 0.0], center: [0.11, 0.0, 0.11], ..Motion::default() },
        material: None,
    };
    for general in [false, true] {
        let mut p = params(Scheme::Trapezoidal, 0.5);
        p.integrator.rotation = true;
        (p.walls.friction_static, p.walls.friction_dynamic, p.walls.rolling_friction) = (0.8, 0.8, 0.5);
        let x = [c[0], c[1], c[2] - 0.09];
        // ω × (x − c) with ω along y: (ω (x_z − c_z), 0, −ω (x_x − c_x))
        let v = [omega * (x[2] - c[2]), 0.0, -omega * (x[0] - c[0])];
        let mut st = state(&[x], &[v], &[0.01], &[0.01]);
        st.angular_velocity = vec![[0.0, omega, 0.0]];
        let dom = Domain::new([0.0; 3], [0.22, 0.06, 0.22], [false; 3]).unwrap();
        let mut sim = Simulation::new(st, dom, p).unwrap();
        sim.set_walls(vec![drum.clone()], vec![]).unwrap();
        sim.set_general_pipeline(general);
        let r0 = sim.record();
        run_to(&mut sim, 1.0, general);
        let (x1, w1) = (sim.state.position[0], sim.state.angular_velocity[0]);
        let rad = ((x1[0] - c[0]).powi(2) + (x1[2] - c[2]).powi(2)).sqrt();
        // (each step's start normal lags the circle: the pair closes at v²Δt/r and meets the
        // wall as a small impact, which the overlap correction does not act on; measured
        // 0.24 mm, 2.4 % of R, at Δt = 1e-3 s; the normal law's, not rotation's)
        assert!((rad - 0.09).abs() < 0.05 * 0.01, "it stays on the wall: {rad}");
        // a turn of 2 rad: the angle it travelled
        let angle = (-(x1[0] - c[0])).atan2(-(x1[2] - c[2]));
        // (on that slightly wider circle at the drum's speed: 0.13 % behind)
        assert!((angle.abs() - 2.0).abs() < 5e-3, "carried round by 2 rad: {angle}");
        assert!((w1[1] - omega).abs() < 1e-9 && w1[0].abs() < 1e-12 && w1[2].abs() < 1e-12, "spin kept: {w1:?}");
        let r1 = sim.record();
        assert!(r1.ledger[Entry::Rolling].abs() < 1e-12 && r1.ledger[Entry::Friction].abs() < 1e-9, "{:?}", r1.ledger);
        let drift = r1.total() - r0.total() - r1.ledger[Entry::WallWork];
        assert!(drift.abs() < 1e-9 * r0.total(), "the ledger closes: {drift:e} of {}", r0.total());
    }
}

/// A sphere held on a 0.05 slope by rolling resistance (μ_r = 0.1); its material then switched
/// to one without: it must roll down (both schedules).
#[test]
fn switching_off_rolling_resistance_releases_the_sphere() {
    for general in [false, true] {
        let g = 9.81;
        let th: f64 = 0.05f64.atan();
        let mut p = params(Scheme::Trapezoidal, 0.0);
        p.integrator.rotation = true;
        p.gravity = [g * th.sin(), 0.0, -g * th.cos()];
        let dom = Domain::new([0.0; 3], [1.0, 1.0, 0.5], [true, true, false]).unwrap();
        let st = state(&[[0.5, 0.5, 0.01]], &[[0.0; 3]], &[0.01], &[0.01]);
        let mut held = Material::elastic(0.0);
        (held.friction_static, held.friction_dynamic, held.rolling_friction) = (0.5, 0.5, 0.1);
        let mut free = held;
        free.rolling_friction = 0.0;
        let mats = Materials {
            names: vec!["a".into(), "b".into()],
            pair: vec![held, held, held, held],
            wall: vec![held, free],
            nearfield: vec![None; 4],
        };
        let mut sim = Simulation::with_materials(st, vec![0], dom, p, mats).unwrap();
        sim.set_general_pipeline(general);
        run_to(&mut sim, 0.2, general);
        let v_held = sim.state.velocity[0][0];
        sim.state.material[0] = 1;
        sim.state_changed();
        run_to(&mut sim, 0.4, general);
        let v = sim.state.velocity[0][0];
        // held at rest, then rolling freely: a = 5/7 g sin θ, v ≈ 0.07 m/s after 0.2 s (the
        // resisting impulse the contact carried from the first law must not outlive it)
        assert!(v_held.abs() < 1e-9, "general={general}: held at v = {v_held:e}");
        assert!(v > 0.5 * 5.0 / 7.0 * g * th.sin() * 0.2, "general={general}: v = {v:e}");
    }
}
