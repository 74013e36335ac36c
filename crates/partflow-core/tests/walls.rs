//! Walls beyond the box (planes, holes, tubes, meshes, moving walls, outlets) against the
//! closed-form laws and against the box faces.
mod common;
use common::*;
use partflow_core::ledger::Entry;
use partflow_core::*;

fn plane(point: [f64; 3], normal: [f64; 3]) -> Wall {
    Wall { shape: Shape::Plane { point, normal, hole: None }, motion: Motion::default(), material: None }
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / l, v[1] / l, v[2] / l]
}

fn dotp(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A sphere thrown at an inclined plane (no gravity, frictionless): its normal velocity in the
/// plane's frame reverses with factor e, its tangential velocity is kept.
#[test]
fn rebound_on_an_inclined_plane_is_the_restitution_law_in_its_frame() {
    for scheme in [Scheme::Trapezoidal, Scheme::Explicit] {
        // (not e = 0: the sphere then stays on the plane, and whatever overlap the landing step
        // leaves, the overlap correction, booked in the ledger, pushes out slowly)
        for e in [1.0, 0.7, 0.3] {
            let nrm = unit([0.0, 0.2, 1.0]);
            let v0 = [0.3, -0.4, -1.0];
            let st = state(&[[0.5, 0.5, 0.5]], &[v0], &[0.02], &[1.0]);
            let mut sim = Simulation::new(st, open_box(1.0), params(scheme, e)).unwrap();
            sim.set_walls(vec![plane([0.5, 0.5, 0.2], [0.0, 0.2, 1.0])], vec![]).unwrap();
            sim.advance_to(0.5).unwrap();
            let v = sim.state.velocity[0];
            let (vn0, vn) = (dotp(v0, nrm), dotp(v, nrm));
            assert!(rel_err(vn, -e * vn0) < 1e-9, "{scheme:?} e={e}: v_n {vn} vs {}", -e * vn0);
            let t0: Vec<f64> = (0..3).map(|k| v0[k] - vn0 * nrm[k]).collect();
            let t: Vec<f64> = (0..3).map(|k| v[k] - vn * nrm[k]).collect();
            for k in 0..3 {
                assert!((t[k] - t0[k]).abs() < 1e-12, "{scheme:?} e={e}: tangential {t:?} vs {t0:?}");
            }
            let lost = 0.5 * (1.0 - e * e) * vn0 * vn0;
            assert!((sim.ledger[Entry::Impact] - lost).abs() < 1e-9, "{} vs {lost}", sim.ledger[Entry::Impact]);
        }
    }
}

/// The unit cube (scaled by `l`, shifted by `o`) as 12 triangles.
fn cube_mesh(l: f64, o: f64) -> Mesh {
    let v: Vec<[f64; 3]> = (0..8).map(|c| [o + l * (c & 1) as f64, o + l * (c >> 1 & 1) as f64, o + l * (c >> 2 & 1) as f64]).collect();
    let quads = [[0u32, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
    let mut t = Vec::new();
    for q in quads {
        t.push([q[0], q[1], q[2]]);
        t.push([q[0], q[2], q[3]]);
    }
    Mesh::new(v, t)
}

/// Spheres bouncing in a closed mesh box give the rebounds of the same box's analytic faces,
/// including spheres sent into edges and corners, and none leaks.
#[test]
fn mesh_box_rebounds_as_the_analytic_box() {
    let (l, o) = (0.8, 0.1);
    let r = 0.03;
    // aimed at a face, at an edge (two faces at once), into a corner (three), and obliquely
    let pos = [[0.5, 0.5, 0.5], [0.3, 0.3, 0.6], [0.7, 0.7, 0.7], [0.25, 0.6, 0.4]];
    let vel = [[0.0, 0.0, -1.0], [-1.0, -1.0, 0.0], [1.0, 1.0, 1.0], [-0.7, 0.2, 0.9]];
    let rad = [r; 4];
    let mass = [1.0, 2.0, 1.5, 0.7];
    for scheme in [Scheme::Trapezoidal, Scheme::Explicit] {
        let p = params(scheme, 0.8);
        let inner = Domain::new([o; 3], [o + l; 3], [false; 3]).unwrap();
        let mut boxed = Simulation::new(state(&pos, &vel, &rad, &mass), inner, p.clone()).unwrap();
        let mut meshed = Simulation::new(state(&pos, &vel, &rad, &mass), open_box(1.0), p).unwrap();
        let mesh = Wall { shape: Shape::Mesh(Box::new(cube_mesh(l, o))), motion: Motion::default(), material: None };
        meshed.set_walls(vec![mesh], vec![]).unwrap();
        for t in [0.3, 0.6, 1.2, 2.0] {
            boxed.advance_to(t).unwrap();
            meshed.advance_to(t).unwrap();
            for i in 0..4 {
                for k in 0..3 {
                    let (a, b) = (boxed.state.velocity[i][k], meshed.state.velocity[i][k]);
                    assert!(
                        (a - b).abs() < 1e-9,
                        "{scheme:?} t={t} sphere {i}: box {:?} mesh {:?}",
                        boxed.state.velocity[i],
                        meshed.state.velocity[i]
                    );
                    let x = meshed.state.position[i][k];
                    assert!(x - r >= o - 1e-4 && x + r <= o + l + 1e-4, "leaked: {:?}", meshed.state.position[i]);
                }
            }
        }
        assert!((boxed.ledger[Entry::Impact] - meshed.ledger[Entry::Impact]).abs() < 1e-9 * boxed.ledger[Entry::Impact].max(1.0));
    }
}

/// A sphere dropped onto the shared edge of two coplanar triangles rebounds as from one plane.
#[test]
fn shared_edge_of_coplanar_triangles_is_one_plane() {
    let v = vec![[0.1, 0.1, 0.2], [0.9, 0.1, 0.2], [0.9, 0.9, 0.2], [0.1, 0.9, 0.2]];
    let tris = vec![[0, 1, 2], [0, 2, 3]];
    let e = 0.6;
    let mut p = params(Scheme::Trapezoidal, e);
    p.gravity = [0.0, 0.0, -9.81];
    // on the diagonal x = y, and just off it
    for x in [0.5, 0.5 + 1e-7] {
        let st = || state(&[[x, 0.5, 0.5]], &[[0.0; 3]], &[0.02], &[1.0]);
        let mut on_mesh = Simulation::new(st(), open_box(1.0), p.clone()).unwrap();
        let m = Wall { shape: Shape::Mesh(Box::new(Mesh::new(v.clone(), tris.clone()))), motion: Motion::default(), material: None };
        on_mesh.set_walls(vec![m], vec![]).unwrap();
        let mut on_plane = Simulation::new(st(), open_box(1.0), p.clone()).unwrap();
        on_plane.set_walls(vec![plane([0.5, 0.5, 0.2], [0.0, 0.0, 1.0])], vec![]).unwrap();
        for t in [0.2, 0.3, 0.5, 0.8] {
            on_mesh.advance_to(t).unwrap();
            on_plane.advance_to(t).unwrap();
            let (a, b) = (on_mesh.state.velocity[0], on_plane.state.velocity[0]);
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-9, "x={x} t={t}: mesh {a:?} plane {b:?}");
            }
        }
        assert!(on_mesh.last_contacts().len() <= 1, "{:?}", on_mesh.last_contacts());
    }
}

/// A drum turning about its axis drags a resting sphere along by friction; the walls' work on
/// the particles closes the energy balance.
#[test]
fn turning_drum_drags_a_sphere_and_the_ledger_closes() {
    let mut p = params(Scheme::Trapezoidal, 0.5);
    p.gravity = [0.0, 0.0, -9.81];
    p.walls.friction_static = 0.5;
    p.walls.friction_dynamic = 0.4;
    let r = 0.01;
    let drum = Wall {
        shape: Shape::Tube { point: [0.5, 0.5, 0.5], axis: [1.0, 0.0, 0.0], radii: [0.2, 0.2], extent: Some([-0.3, 0.3]), inside: true },
        motion: Motion { velocity: [0.0; 3], angular_velocity: [3.0, 0.0, 0.0], center: [0.5, 0.5, 0.5] },
        material: None,
    };
    let st = state(&[[0.5, 0.5, 0.3 + r + 1e-4]], &[[0.0; 3]], &[r], &[1.0]);
    let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
    sim.set_walls(vec![drum], vec![]).unwrap();
    let e0 = sim.record().total();
    sim.advance_to(0.3).unwrap();
    let v = sim.state.velocity[0];
    // the drum's bottom moves in +y at ω R = 0.6 m/s: the sphere is carried that way
    assert!(v[1] > 0.05, "sphere not dragged: {v:?}");
    assert!(sim.ledger[Entry::WallWork] > 0.0, "the drum did no work: {}", sim.ledger[Entry::WallWork]);
    let r = sim.record();
    let imbalance = r.total() - e0 - r.ledger[Entry::WallWork];
    assert!(
        imbalance.abs() < 1e-6 * r.ledger[Entry::WallWork].max(1e-3),
        "imbalance {imbalance:e}, wall work {}",
        r.ledger[Entry::WallWork]
    );
    // the drum feels the sphere's weight, on average, and a torque against its turning
    let load = sim.wall_load[0];
    assert!(load[2] < 0.0 && load[3] < 0.0, "{load:?}");
}

/// Spheres fall through a hole into an outlet: counted, removed, ids kept, balance closed.
#[test]
fn outlet_below_a_hole_discharges() {
    let mut p = params(Scheme::Trapezoidal, 0.5);
    p.gravity = [0.0, 0.0, -9.81];
    let plate = Wall {
        shape: Shape::Plane { point: [0.5, 0.5, 0.3], normal: [0.0, 0.0, 1.0], hole: Some(Hole { center: [0.5, 0.5, 0.3], radius: 0.05 }) },
        motion: Motion::default(),
        material: None,
    };
    let r = 0.01;
    // two above the hole, one beside it (stays on the plate)
    let st = state(&[[0.5, 0.5, 0.5], [0.52, 0.5, 0.6], [0.8, 0.5, 0.4]], &[[0.0; 3]; 3], &[r; 3], &[1.0, 2.0, 3.0]);
    let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
    sim.set_walls(vec![plate], vec![Outlet { lower: [0.0; 3], upper: [1.0, 1.0, 0.1] }]).unwrap();
    let e0 = sim.record().total();
    sim.advance_to(1.0).unwrap();
    assert_eq!(sim.discharged, 2);
    assert_eq!(sim.discharged_mass, 3.0);
    assert_eq!(sim.state.id, vec![2]);
    assert!((sim.state.position[0][2] - (0.3 + r)).abs() < 1e-3, "{:?}", sim.state.position);
    let rec = sim.record();
    let imbalance = rec.total() + rec.discharged_energy - e0;
    assert!(imbalance.abs() < 1e-9 * e0.abs(), "imbalance {imbalance:e}");
}

/// The fast path and the general pipeline agree bit for bit with walls, and a checkpoint
/// resumes bit for bit.
#[test]
fn walls_fast_path_general_pipeline_and_resume_agree() {
    let mut p = params(Scheme::Trapezoidal, 0.6);
    p.gravity = [0.0, 0.0, -9.81];
    p.contact.friction_static = 0.4;
    p.contact.friction_dynamic = 0.3;
    p.walls = p.contact;
    let walls = || {
        vec![
            Wall {
                shape: Shape::Tube {
                    point: [0.5, 0.5, 0.0],
                    axis: [0.0, 0.0, 1.0],
                    radii: [0.03, 0.3],
                    extent: Some([0.1, 0.5]),
                    inside: true,
                },
                motion: Motion::default(),
                material: None,
            },
            plane([0.5, 0.5, 0.62], [0.1, 0.0, -1.0]),
        ]
    };
    let mut pos = Vec::new();
    for k in 0..40 {
        let (a, z) = (k as f64 * 2.39996, 0.3 + 0.006 * k as f64);
        let rho = 0.03 + 0.004 * (k % 10) as f64;
        pos.push([0.5 + rho * a.cos(), 0.5 + rho * a.sin(), z]);
    }
    let n = pos.len();
    let st = state(&pos, &vec![[0.0; 3]; n], &vec![0.008; n], &vec![1e-3; n]);
    let dom = open_box(1.0);
    let outlets = vec![Outlet { lower: [0.0; 3], upper: [1.0, 1.0, 0.05] }];
    let resumed_params = p.clone();
    let mut fast = Simulation::new(st.clone(), dom, p.clone()).unwrap();
    fast.set_walls(walls(), outlets.clone()).unwrap();
    let mut general = Simulation::new(st, dom, p).unwrap();
    general.set_walls(walls(), outlets).unwrap();
    general.set_general_pipeline(true);
    fast.advance_to(0.2).unwrap();
    general.advance_to(0.2).unwrap();
    let ck = fast.checkpoint();
    fast.advance_to(0.4).unwrap();
    general.advance_to(0.4).unwrap();
    assert_eq!((fast.fast_steps, general.fast_steps), (fast.steps, 0), "schedules taken");
    assert_eq!(fast.state, general.state);
    assert_eq!(fast.ledger, general.ledger);
    assert_eq!(fast.wall_load, general.wall_load);
    assert!(fast.discharged > 0 && fast.discharged == general.discharged, "{} {}", fast.discharged, general.discharged);
    let mut resumed = Simulation::new(State::default(), dom, resumed_params).unwrap();
    resumed.set_walls(walls(), vec![Outlet { lower: [0.0; 3], upper: [1.0, 1.0, 0.05] }]).unwrap();
    resumed.restore(&ck).unwrap();
    resumed.advance_to(0.4).unwrap();
    assert_eq!(resumed.state, fast.state);
    assert_eq!(resumed.state.id, fast.state.id);
    assert_eq!(resumed.wall_load, fast.wall_load);
}

/// A wall outside the box, a particle through a wall: errors that name them.
#[test]
fn misplaced_walls_and_particles_are_errors() {
    let st = state(&[[0.5, 0.5, 0.1]], &[[0.0; 3]], &[0.02], &[1.0]);
    let mut sim = Simulation::new(st, open_box(1.0), params(Scheme::Trapezoidal, 1.0)).unwrap();
    let e = sim.set_walls(vec![plane([0.5, 0.5, 2.0], [0.0, 0.0, 1.0])], vec![]).unwrap_err();
    assert!(e.to_string().contains("walls[0]"), "{e}");
    let e = sim.set_walls(vec![plane([0.5, 0.5, 0.5], [0.0, 0.0, 1.0])], vec![]).unwrap_err();
    assert!(e.to_string().contains("outside walls[0]"), "{e}");
    let e = sim.set_walls(vec![plane([0.5, 0.5, 0.5], [0.0, 0.0, 0.0])], vec![]).unwrap_err();
    assert!(e.to_string().contains("walls[0].normal"), "{e}");
}

/// A piston (a plane moving at V) hits a sphere at rest: the sphere leaves at (1 + e) V, as
/// from an infinitely heavy partner, and the piston's work is the kinetic energy gained plus
/// what the impact dissipated.
#[test]
fn moving_piston_throws_a_sphere_at_one_plus_e_times_its_speed() {
    for scheme in [Scheme::Trapezoidal, Scheme::Explicit] {
        for e in [1.0, 0.6] {
            let v = 0.8;
            let piston = Wall {
                shape: Shape::Plane { point: [0.5, 0.5, 0.9], normal: [0.0, 0.0, -1.0], hole: None },
                motion: Motion { velocity: [0.0, 0.0, -v], angular_velocity: [0.0; 3], center: [0.5, 0.5, 0.9] },
                material: None,
            };
            let st = state(&[[0.5, 0.5, 0.6]], &[[0.0; 3]], &[0.02], &[2.0]);
            let mut sim = Simulation::new(st, open_box(1.0), params(scheme, e)).unwrap();
            sim.set_walls(vec![piston], vec![]).unwrap();
            // the piston reaches the sphere at t = (0.9 − 0.62)/0.8 = 0.35 s; the sphere (1.8 m/s
            // at e = 1) reaches the floor at 0.35 + 0.58/1.8 = 0.67 s
            sim.advance_to(0.5).unwrap();
            let vz = sim.state.velocity[0][2];
            assert!(rel_err(vz, -(1.0 + e) * v) < 1e-9, "{scheme:?} e={e}: {vz} vs {}", -(1.0 + e) * v);
            let ke = 0.5 * 2.0 * vz * vz;
            let r = sim.record();
            assert!(
                (r.ledger[Entry::WallWork] - ke - r.ledger[Entry::Impact]).abs() < 1e-9,
                "work {} vs {} + {}",
                r.ledger[Entry::WallWork],
                ke,
                r.ledger[Entry::Impact]
            );
            // the piston felt the impulse m (1 + e) V upwards (it pushes down)
            let p = sim.wall_load[0][2];
            assert!(rel_err(p, 2.0 * (1.0 + e) * v) < 1e-9, "{p}");
        }
    }
}

/// A mesh moves as the analytic wall it triangulates: a square of two triangles as a piston
/// throws the sphere as the moving plane does, and a square turning about its normal (a
/// turntable, geometry unmoved) drags a resting sphere as the turning plane does.
#[test]
fn moving_mesh_matches_the_moving_plane() {
    let square = |z: f64| Mesh::new(vec![[0.1, 0.1, z], [0.9, 0.1, z], [0.9, 0.9, z], [0.1, 0.9, z]], vec![[0, 1, 2], [0, 2, 3]]);
    let v = 0.8;
    let down = Motion { velocity: [0.0, 0.0, -v], angular_velocity: [0.0; 3], center: [0.5, 0.5, 0.9] };
    let spin = Motion { velocity: [0.0; 3], angular_velocity: [0.0, 0.0, 2.0], center: [0.5, 0.5, 0.2] };
    let cases = [
        // (the piston reaches the sphere at 0.35 s and throws it down: v_z)
        (
            Shape::Mesh(Box::new(square(0.9))),
            Shape::Plane { point: [0.5, 0.5, 0.9], normal: [0.0, 0.0, -1.0], hole: None },
            down,
            [0.0; 3],
            0.5,
            2,
        ),
        // (the sphere lands at 0.28 s, 0.1 m from the axis, where the table moves at 0.2 m/s in +y)
        (
            Shape::Mesh(Box::new(square(0.2))),
            Shape::Plane { point: [0.5, 0.5, 0.2], normal: [0.0, 0.0, 1.0], hole: None },
            spin,
            [0.0, 0.0, -9.81],
            0.6,
            1,
        ),
    ];
    for (mesh, plane, motion, g, t_end, moved) in cases {
        let run = |shape: Shape| {
            let mut p = params(Scheme::Trapezoidal, 0.7);
            // (fixed steps: the turning square's corners sweep space, which bounds an adaptive
            // step where the infinite plane's does not, and the two runs must take the same steps)
            (p.integrator.adaptive, p.integrator.dt) = (false, 2e-4);
            p.gravity = g;
            p.walls.friction_static = 0.5;
            p.walls.friction_dynamic = 0.4;
            let st = state(&[[0.6, 0.5, 0.6]], &[[0.0; 3]], &[0.02], &[1.0]);
            let mut sim = Simulation::new(st, open_box(1.0), p).unwrap();
            sim.set_walls(vec![Wall { shape, motion, material: None }], vec![]).unwrap();
            sim.advance_to(t_end).unwrap();
            (sim.state.velocity[0], sim.ledger[Entry::WallWork])
        };
        let ((vm, wm), (vp, wp)) = (run(mesh), run(plane));
        for k in 0..3 {
            assert!((vm[k] - vp[k]).abs() < 1e-9, "mesh {vm:?} plane {vp:?}");
        }
        assert!(vp[moved].abs() > 0.05, "the wall did nothing: {vp:?}");
        assert!((wm - wp).abs() < 1e-9 * wp.abs().max(1e-3), "{wm} vs {wp}");
    }
}

/// The end-of-step guard's predicate: a centre on the far side of a box face, a plane or a
/// tube (still, or where its motion has taken it by the step's end) has crossed it; one on the
/// particles' side, even overlapping, has not. For a mesh: a centre that moved towards it,
/// relative to it, by more than its distance from it at the start.
#[test]
fn a_centre_beyond_a_wall_has_crossed_it() {
    use partflow_core::contact::Contact;
    use partflow_core::walls::Walls;
    let dom = open_box(1.0);
    let tube = Wall {
        shape: Shape::Tube { point: [0.5, 0.5, 0.0], axis: [0.0, 0.0, 1.0], radii: [0.3, 0.3], extent: Some([0.0, 1.0]), inside: true },
        motion: Motion::default(),
        material: None,
    };
    let mut piston = plane([0.5, 0.5, 0.2], [0.0, 0.0, 1.0]);
    piston.motion.velocity = [0.0, 0.0, 1.0];
    let mut lid = Wall { shape: Shape::Mesh(Box::new(cube_mesh(0.5, 0.25))), motion: Motion::default(), material: None };
    lid.motion.velocity = [0.0, 0.0, -2.0];
    let walls = Walls::new(vec![tube, piston, lid], &dom).unwrap();
    let (tube_f, piston_f, mesh_f) = (walls.first_feature(0), walls.first_feature(1), walls.first_feature(2));
    let (r, c, none) = (0.01, Contact::default(), [0.0; 3]);
    let crossed = |f, x, t| walls.crossed(&dom, &c, f, x, none, r, t, 0.0);
    let moved_by = |f, x, d, t| walls.crossed(&dom, &c, f, x, d, r, t, 0.0);
    // box face 4 (z lower): overlapping is not crossing, a centre below it is
    assert!(!crossed(4, [0.5, 0.5, 0.005], 0.0) && crossed(4, [0.5, 0.5, -0.015], 0.0));
    // the tube of radius 0.3: inside (even touching) is fine, outside from inside has crossed;
    // a centre already outside at the start (gone around its end) has not crossed it now
    assert!(!crossed(tube_f, [0.5 + 0.295, 0.5, 0.5], 0.0));
    assert!(moved_by(tube_f, [0.5 + 0.305, 0.5, 0.5], [0.02, 0.0, 0.0], 0.0));
    assert!(!crossed(tube_f, [0.5 + 0.305, 0.5, 0.5], 0.0));
    // the piston rises at 1 m/s: above it at t = 0, below it by t = 0.1
    let x = [0.5, 0.5, 0.25];
    assert!(!crossed(piston_f, x, 0.0) && crossed(piston_f, x, 0.1));
    // the mesh's lid (z = 0.75) comes down at 2 m/s onto a sphere 0.005 below it (normal +z
    // from the sphere to the lid): rising 0.01 in a step of 0.001 s crosses it (0.012 of
    // relative move against 0.015 of room would not: its centre stays below)
    let mut c = Contact { n: [0.0, 0.0, 1.0], gap0: 0.005, vw: [0.0, 0.0, -2.0], ..Contact::default() };
    let x0 = [0.5, 0.5, 0.735];
    let moved = |c: &Contact, d: f64, dt: f64| walls.crossed(&dom, c, mesh_f, [x0[0], x0[1], x0[2] + d], [0.0, 0.0, d], r, 0.0, dt);
    assert!(!moved(&c, 0.010, 0.001), "0.012 of 0.015");
    assert!(moved(&c, 0.014, 0.001), "0.016 of 0.015");
    // a sphere overlapping it by 0.004 has 0.006 of room
    c.gap0 = -0.004;
    assert!(!moved(&c, 0.003, 0.001) && moved(&c, 0.0045, 0.001));
}

/// A wall whose surface a step of dt_min would move more than an eighth of the smallest
/// radius is refused at the start, naming its motion's key; a slower one is not.
#[test]
fn a_wall_too_fast_for_any_step_is_refused() {
    use partflow_core::walls::Walls;
    let dom = open_box(1.0);
    let spun = |w: f64| {
        let mut m = Wall { shape: Shape::Mesh(Box::new(cube_mesh(0.4, 0.3))), motion: Motion::default(), material: None };
        (m.motion.angular_velocity, m.motion.center) = ([0.0, 0.0, w], [0.5, 0.5, 0.5]);
        Walls::new(vec![m], &dom).unwrap()
    };
    // the cube's corners lie 0.2·√3 = 0.346 from its centre
    let (dt_min, most) = (1e-9, 1e-3);
    assert!(spun(1e3).check_speeds(dt_min, most).is_ok());
    let e = spun(1e7).check_speeds(dt_min, most).unwrap_err().to_string();
    assert!(e.contains("walls[0].angular_velocity") && e.contains("3.464e6"), "{e}");
}
