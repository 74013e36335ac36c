#![allow(dead_code)]
use partflow_core::*;

pub fn params(scheme: Scheme, e: f64) -> Params {
    let mut integrator = Integrator { scheme, ..Integrator::default() };
    if scheme == Scheme::Explicit {
        integrator.adaptive = false;
        integrator.dt = 1e-5;
    }
    Params { integrator, gravity: [0.0; 3], contact: Material::elastic(e), walls: Material::elastic(e), nearfield: None }
}

pub fn state(pos: &[[f64; 3]], vel: &[[f64; 3]], radius: &[f64], mass: &[f64]) -> State {
    State { position: pos.to_vec(), velocity: vel.to_vec(), radius: radius.to_vec(), mass: mass.to_vec() }
}

pub fn open_box(l: f64) -> Domain {
    Domain::new([0.0; 3], [l; 3], [false; 3]).unwrap()
}

pub fn periodic_box(l: f64) -> Domain {
    Domain::new([0.0; 3], [l; 3], [true; 3]).unwrap()
}

pub fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}
