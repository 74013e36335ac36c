//! Criterion benches of the kernels: `cargo bench -p partflow-core --bench kernels`.
//!
//! - `neighbour_build`: cell list + sorted half rows of the benchmark gas (volume fraction
//!   0.3, diameter 1, the skin of a Verlet rebuild), per particle count;
//! - `nearfield_pass`: smooth forces (gravity + near-field) over full rows, per particle count;
//! - `contact_pass`: one explicit step of a settled bed (every sphere in several resting
//!   contacts: the step is the contact solve), and one step of the gas (candidate scan,
//!   the few impacts, the state pass).
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use partflow_core::forces::{At, Forces, PairNearField};
use partflow_core::generate::{group_rng, place, Group};
use partflow_core::neighbor::{CellList, Neighbors};
use partflow_core::*;

fn gas(n: usize) -> (State, Domain) {
    let l = (n as f64 / 0.3 * 4.0 / 3.0 * std::f64::consts::PI * 0.125).cbrt();
    let dom = Domain::new([0.0; 3], [l; 3], [true; 3]).unwrap();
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
    let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(1, 0), "p").unwrap();
    (State::new(position, velocity, radius, vec![1.0; n]), dom)
}

fn params(scheme: Scheme, dt: f64) -> Params {
    let mut contact = Material::elastic(0.5);
    contact.friction_static = 0.5;
    contact.friction_dynamic = 0.5;
    Params {
        integrator: Integrator { scheme, adaptive: false, dt, ..Integrator::default() },
        gravity: [0.0; 3],
        contact,
        walls: contact,
        nearfield: None,
        environment: Default::default(),
    }
}

fn neighbour_build(c: &mut Criterion) {
    let mut grp = c.benchmark_group("neighbour_build");
    for n in [15_625usize, 125_000] {
        let (st, dom) = gas(n);
        let (mut cl, mut nb) = (CellList::default(), Neighbors::default());
        grp.throughput(Throughput::Elements(n as u64));
        grp.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| cl.build_half(&st.position, &st.radius, &dom, 0.0, 0.2, &mut nb))
        });
    }
    grp.finish();
}

fn nearfield_pass(c: &mut Criterion) {
    let mut grp = c.benchmark_group("nearfield_pass");
    let nf = NearField { alpha1: 1e-3, beta1: 1.0, alpha2: 1e-4, beta2: 2.0, cutoff: 1.3 };
    for n in [15_625usize, 125_000] {
        let (st, dom) = gas(n);
        let (mut cl, mut nb) = (CellList::default(), Neighbors::default());
        cl.build(&st.position, &st.radius, &dom, nf.cutoff, 0.1, &mut nb);
        let mut f = vec![[0.0; 3]; n];
        let forces = Forces::new([0.0, 0.0, -1.0], PairNearField { nm: 1, table: vec![Some(nf)] }, &Default::default());
        let material = vec![0u16; n];
        let at = At::of_state(&st, &material, &nb, &dom);
        grp.throughput(Throughput::Elements(n as u64));
        grp.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| b.iter(|| forces.evaluate(&at, &mut f)));
    }
    grp.finish();
}

fn contact_pass(c: &mut Criterion) {
    let mut grp = c.benchmark_group("contact_pass");
    grp.throughput(Throughput::Elements(2000));
    grp.bench_function("settled_bed_2000", |b| {
        // a bed settled under gravity in a walled box (built only when this bench runs)
        let dom = Domain::new([0.0; 3], [0.1, 0.1, 0.2], [false; 3]).unwrap();
        let g = Group {
            count: 2000,
            lower: [0.0; 3],
            upper: [0.1, 0.1, 0.2],
            radius_min: 0.003,
            radius_max: 0.004,
            velocity: [0.0; 3],
            velocity_spread: 0.0,
            lattice: false,
        };
        let (position, radius, velocity) = place(&g, (&[], &[]), &dom, &mut group_rng(2, 0), "p").unwrap();
        let mass = radius.iter().map(|r| 2500.0 * 4.19 * r * r * r).collect();
        let mut p = params(Scheme::Explicit, 2e-5);
        p.gravity = [0.0, 0.0, -9.81];
        let mut bed = Simulation::new(State::new(position, velocity, radius, mass), dom, p).unwrap();
        bed.advance_to(0.3).unwrap();
        b.iter(|| bed.step(None).unwrap())
    });
    grp.throughput(Throughput::Elements(15_625));
    grp.bench_function("gas_15625", |b| {
        let (st, dom) = gas(15_625);
        let mut sim = Simulation::new(st, dom, params(Scheme::Explicit, 1e-4)).unwrap();
        sim.advance_steps(f64::INFINITY, 50).unwrap();
        b.iter(|| sim.step(None).unwrap())
    });
    grp.finish();
}

criterion_group! {
    name = kernels;
    config = Criterion::default().sample_size(20);
    targets = neighbour_build, nearfield_pass, contact_pass
}
criterion_main!(kernels);
