//! Inputs that used to hang or return wrong physics now stop with a clear error.
mod common;
use common::*;
use partflow_core::*;

/// One sphere at 1e200 m/s (|v|² overflows) or 1e20 m/s: the adaptive step cannot keep its
/// moves bounded with Δt ≥ dt_min, so the run stops with an error instead of taking
/// zero-length (or 1e-23 s) steps for ever.
#[test]
fn overflowing_speed_stops_instead_of_hanging() {
    for speed in [1e200, 1e20] {
        let st = state(&[[0.5; 3]], &[[speed, 0.0, 0.0]], &[0.01], &[1.0]);
        let mut sim = Simulation::new(st, open_box(1.0), params(Scheme::Trapezoidal, 0.5)).unwrap();
        let err = sim.advance_to(1.0).unwrap_err();
        assert!(matches!(err, Error::Diverged { .. }), "{err}");
        let msg = err.to_string();
        assert!(msg.contains("particle 0") && msg.contains("below dt_min"), "{msg}");
        assert!(sim.steps < 10, "{} steps taken", sim.steps);
    }
}

/// The explicit scheme at a fixed step far too long for the spheres (each would move more than
/// half its radius per step) stops at once, naming the particle and the step, instead of
/// exiting 0 with spheres through the walls and through each other.
#[test]
fn fixed_step_too_long_for_the_spheres_stops() {
    let mut p = params(Scheme::Explicit, 0.5);
    p.integrator.dt = 0.05;
    let st = state(&[[0.3, 0.5, 0.5], [0.7, 0.5, 0.5]], &[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], &[0.02, 0.02], &[1.0, 1.0]);
    let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
    let msg = sim.advance_to(1.0).unwrap_err().to_string();
    assert!(msg.contains("fixed step") && msg.contains("particle 0") && msg.contains("(step 0)"), "{msg}");
    // a step that keeps the moves small runs, and keeps both spheres inside the box
    let mut p = params(Scheme::Explicit, 0.5);
    p.integrator.dt = 1e-3;
    let st = state(&[[0.3, 0.5, 0.5], [0.7, 0.5, 0.5]], &[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], &[0.02, 0.02], &[1.0, 1.0]);
    let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
    sim.advance_to(1.0).unwrap();
    for r in &sim.state.position {
        assert!(r.iter().all(|&x| (0.02..=0.98).contains(&x)), "{r:?}");
    }
}

/// A settling bed on a fixed explicit step, landed on record times: the 12,500 steps to
/// t = 0.25 sum to a time 3e-14 s short of it, and the step after the 3e-14 s landing step
/// warm-started its contacts with 2e-5 / 3e-14 times the landing's impulses, which flung a
/// sphere to 104 m/s. Now slivers below 1e-6 Δt are absorbed, and a step after one below 1 %
/// of it starts its contacts cold: landing anywhere, even 2.5e-6 of a step, flings nothing.
#[test]
fn landing_on_record_times_flings_no_sphere() {
    let mut sim = two_material_bed();
    let vmax = |s: &Simulation| s.state.velocity.iter().map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).fold(0.0, f64::max);
    let mut fastest = 0.0f64;
    // 12,500 steps straight to 0.25 (its landing step was the 3e-14 s sliver), then targets
    // that cut steps short by arbitrary fractions, one to 2.5e-6 of a step (kept, not absorbed)
    for t in [0.25, 0.250_007_3, 0.260_011_1, 0.27, 0.28, 0.28 + 5e-11, 0.3] {
        sim.advance_to(t).unwrap();
        fastest = fastest.max(vmax(&sim));
    }
    assert!(fastest < 3.0, "a sphere reached {fastest} m/s");
    assert!(sim.last_contacts().iter().filter(|c| c.resting).count() > 100, "the bed must be resting");
}

/// The overlap correction's velocity is taken over the step the run would take, not over a
/// step shortened to land on a time: a sphere 2 % of its radius into the floor, landing 1e-9 s
/// later, was pushed out at 0.2 × overlap / 1e-9 s = 38,000 m/s (a hopper's bed gained 3 J of
/// correction energy in one landing step of 4e-8 s).
#[test]
fn landing_step_does_not_scale_the_overlap_correction() {
    for scheme in [Scheme::Trapezoidal, Scheme::Explicit] {
        let mut p = params(scheme, 0.5);
        p.gravity = [0.0, 0.0, -9.81];
        let r = 0.01;
        // (dropped from 0.8 m: the overlap written into the state below is outside the ledger,
        // and the explicit scheme's correction of it, 7.2 J, would otherwise exceed every real
        // source, 0.1 J from a 1 cm drop, and stop the run)
        let st = state(&[[0.5, 0.5, r + 0.8]], &[[0.0; 3]], &[r], &[1.0]);
        let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
        sim.advance_to(2.0).unwrap();
        sim.state.position[0][2] = 0.98 * r;
        sim.state_changed();
        let t = sim.time;
        // what a whole step does to the overlap, and what the landing step does
        let mut whole = sim.clone();
        whole.step(None).unwrap();
        sim.advance_to(t + 1e-9).unwrap();
        let (v, v_whole) = (sim.state.velocity[0][2], whole.state.velocity[0][2]);
        assert!(
            v_whole > 0.0 && v <= 1.01 * v_whole,
            "{scheme:?}: pushed out at {v} m/s by a 1e-9 s landing step ({v_whole} by a whole one)"
        );
        if scheme == Scheme::Trapezoidal {
            // (the explicit scheme keeps the correction's velocity: 0.2 × 2 % R / 1e-5 s flings
            // the sphere, landing or not)
            sim.advance_to(t + 0.05).unwrap();
            let z = sim.state.position[0][2];
            // (to the slop the correction leaves, and a little more)
            assert!((z - r).abs() < (partflow_core::contact::SLOP + 1e-3) * r, "{scheme:?}: the overlap is corrected to {z}");
        }
    }
}
