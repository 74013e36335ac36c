#![allow(dead_code)]
use partflow_core::*;

pub fn params(scheme: Scheme, e: f64) -> Params {
    let mut integrator = Integrator { scheme, ..Integrator::default() };
    if scheme == Scheme::Explicit {
        integrator.adaptive = false;
        integrator.dt = 1e-5;
    }
    Params {
        integrator,
        gravity: [0.0; 3],
        contact: Material::elastic(e),
        walls: Material::elastic(e),
        nearfield: None,
        environment: Default::default(),
    }
}

pub fn state(pos: &[[f64; 3]], vel: &[[f64; 3]], radius: &[f64], mass: &[f64]) -> State {
    State::new(pos.to_vec(), vel.to_vec(), radius.to_vec(), mass.to_vec())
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

/// 300 spheres (radius 4–6 mm, density 2500) of alternating glass and rubber, placed at random
/// in a walled 0.1 × 0.1 × 0.2 m box under gravity, on the explicit scheme at a fixed 2e-5 s
/// step (the pair's law: the mean of the two; each material's own against the walls).
pub fn two_material_bed() -> Simulation {
    use partflow_core::generate::{group_rng, place, sphere_mass, Group};
    let dom = Domain::new([0.0; 3], [0.1, 0.1, 0.2], [false; 3]).unwrap();
    let g = Group {
        count: 300,
        lower: [0.0; 3],
        upper: [0.1, 0.1, 0.2],
        radius_min: 0.004,
        radius_max: 0.006,
        velocity: [0.0; 3],
        velocity_spread: 0.1,
        lattice: false,
    };
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(3, 0), "p").unwrap();
    let mass = radius.iter().map(|&r| sphere_mass(2500.0, r)).collect();
    let material = (0..300).map(|i| (i % 2) as u16).collect();
    let mut glass = Material::elastic(0.7);
    (glass.friction_static, glass.friction_dynamic) = (0.4, 0.3);
    let mut rubber = Material::elastic(0.3);
    (rubber.friction_static, rubber.friction_dynamic) = (0.8, 0.6);
    let mix = Material {
        restitution: 0.5,
        restitution_velocity: f64::INFINITY,
        restitution_min: 0.0,
        friction_static: 0.6,
        friction_dynamic: 0.45,
        rolling_friction: 0.0,
        twisting_friction: 0.0,
    };
    let table = Materials {
        names: vec!["glass".into(), "rubber".into()],
        pair: vec![glass, mix, mix, rubber],
        wall: vec![glass, rubber],
        nearfield: vec![None; 4],
    };
    let mut p = params(Scheme::Explicit, 0.5);
    p.gravity = [0.0, 0.0, -9.81];
    p.integrator.dt = 2e-5;
    Simulation::with_materials(State::new(position, velocity, radius, mass), material, dom, p, table).unwrap()
}
