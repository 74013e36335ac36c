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
