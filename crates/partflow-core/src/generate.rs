//! Random, non-overlapping placement of generated particle groups.
use crate::domain::Domain;
use crate::error::Error;
use crate::Vec3;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

/// A generated group (`[[particles]]` with `count`).
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Number of spheres.
    pub count: usize,
    /// Region lower corner [length].
    pub lower: Vec3,
    /// Region upper corner [length].
    pub upper: Vec3,
    /// Radii are uniform in `[radius_min, radius_max]` [length].
    pub radius_min: f64,
    /// See `radius_min`.
    pub radius_max: f64,
    /// Mean velocity [length/time].
    pub velocity: Vec3,
    /// Standard deviation of each Gaussian velocity component [length/time].
    pub velocity_spread: f64,
    /// Place on face-centred cubic sites, filled from the bottom (lowest z) up, instead of at
    /// random.
    pub lattice: bool,
}

/// The random stream of group `index` under `seed` (PCG64, stable across platforms).
pub fn group_rng(seed: u64, index: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_add(1).wrapping_mul(0xD1B5_4A32_D192_ED03))
}

/// Places `group` at random inside its region, each sphere wholly inside it, overlapping
/// neither `existing` spheres nor each other (through periodic images). Returns positions
/// `[count, 3]`, radii `[count]` and velocities `[count, 3]`. `key` names the group in errors.
#[allow(clippy::type_complexity)]
pub fn place(
    group: &Group,
    existing: (&[Vec3], &[f64]),
    domain: &Domain,
    rng: &mut Pcg64,
    key: &str,
) -> Result<(Vec<Vec3>, Vec<f64>, Vec<Vec3>), Error> {
    let n = group.count;
    let mut radii: Vec<f64> = (0..n).map(|_| group.radius_min + (group.radius_max - group.radius_min) * rng.random::<f64>()).collect();
    // largest first: small spheres fill the gaps the large ones leave
    radii.sort_by(|a, b| b.partial_cmp(a).unwrap());
    let cannot = || Error::input(format!("{key}.count"), format!("cannot place {n} spheres of radius {} in the region", fmt_radius(group)));
    let mut vol_region = 1.0;
    let mut vol_spheres = 0.0;
    for a in 0..3 {
        let w = group.upper[a] - group.lower[a] - 2.0 * group.radius_min;
        if w < 0.0 {
            return Err(cannot());
        }
        vol_region *= group.upper[a] - group.lower[a];
    }
    for r in &radii {
        vol_spheres += 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    }
    // Random arrangements start from a lattice melted by Monte Carlo; above ~0.5 (the
    // hard-sphere freezing point) the melt keeps some order. FCC, the densest lattice, holds 0.74.
    if vol_spheres > if group.lattice { 0.7405 } else { 0.58 } * vol_region {
        return Err(cannot());
    }
    let rmax_all = existing.1.iter().cloned().fold(group.radius_max, f64::max);
    let len = domain.length();
    // cells at least 2 R_max wide, and no more than ~8 per sphere
    let mut h = 2.0 * rmax_all;
    let budget_cells = 8 * (n + existing.1.len()) as i64 + 1000;
    let dims: [i64; 3] = loop {
        let d: [i64; 3] = std::array::from_fn(|a| ((len[a] / h).floor() as i64).clamp(1, 1 << 20));
        if d[0].saturating_mul(d[1]).saturating_mul(d[2]) <= budget_cells {
            break d;
        }
        h *= 1.26;
    };
    // (`as i64` truncates: floor for x ≥ 0, and negatives clamp to 0 either way)
    let cell = |p: Vec3| -> [i64; 3] { std::array::from_fn(|a| (((p[a] - domain.lower[a]) / len[a] * dims[a] as f64) as i64).clamp(0, dims[a] - 1)) };
    // spheres 0..ne are the existing ones, ne + k the group's k-th
    let ne = existing.0.len();
    let mut grid = Grid::new(dims, ne + n);
    for (k, (p, &r)) in existing.0.iter().zip(existing.1).enumerate() {
        grid.insert(k, cell(*p), *p, r);
    }
    let fits = |grid: &Grid, p: Vec3, r: f64, me: usize| -> bool {
        let c = cell(p);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let mut q = [c[0] + dx, c[1] + dy, c[2] + dz];
                    let mut skip = false;
                    for a in 0..3 {
                        if q[a] < 0 || q[a] >= dims[a] {
                            if domain.periodic[a] {
                                q[a] = q[a].rem_euclid(dims[a]);
                            } else {
                                skip = true;
                            }
                        }
                    }
                    if skip {
                        continue;
                    }
                    let mut k = grid.head[grid.index(q)];
                    while k != NONE {
                        let o = k as usize;
                        if o != me {
                            let d = domain.delta(p, grid.pos[o]);
                            let s = r + grid.rad[o];
                            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < s * s {
                                return false;
                            }
                        }
                        k = grid.next[o];
                    }
                }
            }
        }
        true
    };
    let mut pos: Vec<Vec3> = Vec::with_capacity(n);
    if !group.lattice && vol_spheres <= 0.2 * vol_region {
        // random sequential addition: uniform, independent trial positions
        let mut budget: u64 = 2000 * n as u64 + 1_000_000;
        for &r in &radii {
            loop {
                if budget == 0 {
                    return Err(cannot());
                }
                budget -= 1;
                let p: Vec3 = std::array::from_fn(|a| {
                    let lo = group.lower[a] + r;
                    let hi = group.upper[a] - r;
                    lo + (hi - lo) * rng.random::<f64>()
                });
                let p = domain.wrap(p);
                if fits(&grid, p, r, usize::MAX) {
                    grid.insert(ne + pos.len(), cell(p), p, r);
                    pos.push(p);
                    break;
                }
            }
        }
    } else {
        // face-centred cubic sites (nearest distance 2 R_max · scale), lowest first
        let a0 = 2.0 * std::f64::consts::SQRT_2 * group.radius_max * (1.0 + 1e-9);
        let rm = group.radius_max;
        let basis = [[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]];
        let lattice_sites = |a0: f64| -> Vec<Vec3> {
            let m: [usize; 3] = std::array::from_fn(|a| ((group.upper[a] - group.lower[a] - 2.0 * rm) / a0).floor().max(0.0) as usize + 2);
            let mut sites = Vec::new();
            for z in 0..m[2] {
                for bz in [0.0, 0.5] {
                    for y in 0..m[1] {
                        for x in 0..m[0] {
                            for b in basis.iter().filter(|b| b[2] == bz) {
                                let c = [x as f64 + b[0], y as f64 + b[1], z as f64 + b[2]];
                                let p: Vec3 = std::array::from_fn(|a| group.lower[a] + rm + a0 * c[a]);
                                if (0..3).any(|a| p[a] + rm > group.upper[a] * (1.0 + 1e-12) + 1e-300) {
                                    continue;
                                }
                                let p = domain.wrap(p);
                                if fits(&grid, p, rm, usize::MAX) {
                                    sites.push(p);
                                }
                            }
                        }
                    }
                }
            }
            sites
        };
        // A random arrangement starts from the lattice expanded to ~5 % more sites than
        // spheres: no two spheres start in contact, so the melt below is not jammed (from the
        // touching lattice, measured: 0.5 touching pairs per sphere left after 15 sweeps).
        let mut scale: f64 = if group.lattice { 1.0 } else { (vol_region / (vol_spheres / 0.7405 * 1.05)).cbrt().max(1.0) };
        let mut sites = lattice_sites(a0 * scale);
        while sites.len() < n && scale > 1.0 {
            scale = (scale * 0.98).max(1.0);
            sites = lattice_sites(a0 * scale);
        }
        if sites.len() < n {
            return Err(cannot());
        }
        if group.lattice {
            pos.extend_from_slice(&sites[..n]);
            let vel = velocities(group, n, rng);
            return Ok((pos, radii, vel));
        }
        for k in 0..n {
            let pick = k + (rng.random::<f64>() * (sites.len() - k) as f64) as usize;
            let last = sites.len() - 1;
            sites.swap(k, pick.min(last));
        }
        // the chosen sites in cell order (the sweeps then walk memory in order), the radii
        // shuffled over them
        let chosen = &mut sites[..n];
        chosen.sort_by_key(|&p| {
            let c = cell(p);
            (c[2] * dims[1] + c[1]) * dims[0] + c[0]
        });
        for k in (1..n).rev() {
            let j = ((rng.random::<f64>() * (k + 1) as f64) as usize).min(k);
            radii.swap(k, j);
        }
        for (k, &r) in radii.iter().enumerate() {
            grid.insert(ne + k, cell(sites[k]), sites[k], r);
            pos.push(sites[k]);
        }
        // random sites, then hard-sphere Monte Carlo moves melt the lattice
        let step = 0.5 * group.radius_max;
        let sweeps = if vol_spheres < 0.35 * vol_region { 15 } else { 40 };
        for _sweep in 0..sweeps {
            for k in 0..n {
                let r = radii[k];
                let old = pos[k];
                let p: Vec3 = std::array::from_fn(|a| old[a] + step * (2.0 * rng.random::<f64>() - 1.0));
                if (0..3).any(|a| p[a] - r < group.lower[a] || p[a] + r > group.upper[a]) {
                    continue;
                }
                let p = domain.wrap(p);
                if fits(&grid, p, r, ne + k) {
                    grid.remove(ne + k, cell(old));
                    grid.insert(ne + k, cell(p), p, r);
                    pos[k] = p;
                }
            }
        }
    }
    // neighbours in space become neighbours in memory: order by cell (z, then y, then x)
    let mut order: Vec<usize> = (0..n).collect();
    let key = |p: Vec3| -> i64 {
        let c = cell(p);
        (c[2] * dims[1] + c[1]) * dims[0] + c[0]
    };
    order.sort_by_key(|&k| key(pos[k]));
    let pos: Vec<Vec3> = order.iter().map(|&k| pos[k]).collect();
    let radii: Vec<f64> = order.iter().map(|&k| radii[k]).collect();
    let vel = velocities(group, n, rng);
    Ok((pos, radii, vel))
}

const NONE: u32 = u32::MAX;

/// Spheres binned in the cells of a dense grid as linked lists: `head[cell]` is the first
/// sphere of a cell, `next[sphere]` the following one (8 bytes per cell and sphere, no
/// allocation per cell).
struct Grid {
    dims: [i64; 3],
    head: Vec<u32>,
    next: Vec<u32>,
    pos: Vec<Vec3>,
    rad: Vec<f64>,
}

impl Grid {
    fn new(dims: [i64; 3], spheres: usize) -> Self {
        Grid { dims, head: vec![NONE; (dims[0] * dims[1] * dims[2]) as usize], next: vec![NONE; spheres], pos: vec![[0.0; 3]; spheres], rad: vec![0.0; spheres] }
    }
    fn index(&self, c: [i64; 3]) -> usize {
        ((c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]) as usize
    }
    fn insert(&mut self, k: usize, c: [i64; 3], p: Vec3, r: f64) {
        let at = self.index(c);
        self.next[k] = self.head[at];
        self.head[at] = k as u32;
        self.pos[k] = p;
        self.rad[k] = r;
    }
    fn remove(&mut self, k: usize, c: [i64; 3]) {
        let at = self.index(c);
        if self.head[at] == k as u32 {
            self.head[at] = self.next[k];
            return;
        }
        let mut q = self.head[at] as usize;
        while self.next[q] != k as u32 {
            q = self.next[q] as usize;
        }
        self.next[q] = self.next[k];
    }
}

fn velocities(group: &Group, n: usize, rng: &mut Pcg64) -> Vec<Vec3> {
    (0..n)
        .map(|_| {
            std::array::from_fn(|a| {
                let z: f64 = rng.sample(StandardNormal);
                group.velocity[a] + group.velocity_spread * z
            })
        })
        .collect()
}

fn fmt_radius(g: &Group) -> String {
    if g.radius_min == g.radius_max {
        format!("{}", g.radius_min)
    } else {
        format!("[{}, {}]", g.radius_min, g.radius_max)
    }
}
