//! Random, non-overlapping placement of generated particle groups.
use crate::domain::Domain;
use crate::error::Error;
use crate::walls::Walls;
use crate::Vec3;
use crate::{neighbor, par};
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

/// Mass of a sphere of density `density` and radius `r`: ρ 4/3 π r³ [mass].
pub fn sphere_mass(density: f64, r: f64) -> f64 {
    density * 4.0 / 3.0 * std::f64::consts::PI * (r * r * r)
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
    // on a pool worker with the others as its team, as the step loop: the melt's 36 or more
    // parallel phases then start at once instead of each waking a sleeping worker (measured
    // 125,000 spheres, 2 threads: the second worker began 2.5 ms into a 5 ms phase)
    place_within(group, existing, domain, &Walls::default(), rng, key)
}

/// [`place`] where only the room the `walls` leave counts: every sphere lies wholly on the
/// particles' side of every wall.
#[allow(clippy::type_complexity)]
pub fn place_within(
    group: &Group,
    existing: (&[Vec3], &[f64]),
    domain: &Domain,
    walls: &Walls,
    rng: &mut Pcg64,
    key: &str,
) -> Result<(Vec<Vec3>, Vec<f64>, Vec<Vec3>), Error> {
    par::on_worker(|| place_here(group, existing, domain, walls, rng, key))
}

#[allow(clippy::type_complexity)]
fn place_here(
    group: &Group,
    existing: (&[Vec3], &[f64]),
    domain: &Domain,
    walls: &Walls,
    rng: &mut Pcg64,
    key: &str,
) -> Result<(Vec<Vec3>, Vec<f64>, Vec<Vec3>), Error> {
    let n = group.count;
    let mut radii: Vec<f64> = (0..n).map(|_| group.radius_min + (group.radius_max - group.radius_min) * rng.random::<f64>()).collect();
    // largest first: small spheres fill the gaps the large ones leave
    radii.sort_by(|a, b| b.partial_cmp(a).unwrap());
    let within = if walls.is_empty() { "" } else { " within the walls" };
    let cannot =
        || Error::input(format!("{key}.count"), format!("cannot place {n} spheres of radius {} in the region{within}", fmt_radius(group)));
    let allowed = |p: Vec3, r: f64| walls.is_empty() || walls.outside(p, r).is_none();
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
    let cell = |p: Vec3| -> [i64; 3] {
        std::array::from_fn(|a| (((p[a] - domain.lower[a]) / len[a] * dims[a] as f64) as i64).clamp(0, dims[a] - 1))
    };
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
                if allowed(p, r) && fits(&grid, p, r, usize::MAX) {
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
                                // (the grid holds the existing spheres only: none, none to overlap)
                                if allowed(p, rm) && (existing.0.is_empty() || fits(&grid, p, rm, usize::MAX)) {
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
        // the chosen sites in cell order (the melt's binning then walks memory in order: in
        // random order it missed the caches at every sphere, measured 3.5 s of 4.2 at 10^6),
        // the radii shuffled over them
        sites[..n].sort_by_cached_key(|&p| {
            let c = cell(p);
            (c[2] * dims[1] + c[1]) * dims[0] + c[0]
        });
        for k in (1..n).rev() {
            let j = ((rng.random::<f64>() * (k + 1) as f64) as usize).min(k);
            radii.swap(k, j);
        }
        pos.extend_from_slice(&sites[..n]);
        drop(sites);
        drop(grid);
        // random sites, then hard-sphere Monte Carlo moves melt the lattice
        // (measured at volume fraction 0.3: rms displacement from the sites 0.36 diameters after 15
        // sweeps of 0.5 R, 0.40 after 18 of 0.6 R, 0.46 after 30 of 0.7 R)
        let dilute = vol_spheres < 0.35 * vol_region;
        let (sweeps, step) = if dilute { (18, 0.6) } else { (40, 0.5) };
        let melt = Melt { group, domain, walls, existing, h, step: step * group.radius_max };
        melt.run(&mut pos, &radii, sweeps, rng);
    }
    // neighbours in space become neighbours in memory: order by cell (z, then y, then x)
    let mut order: Vec<(i64, usize)> = pos
        .iter()
        .enumerate()
        .map(|(k, &p)| {
            let c = cell(p);
            ((c[2] * dims[1] + c[1]) * dims[0] + c[0], k)
        })
        .collect();
    order.sort_unstable();
    let order: Vec<usize> = order.into_iter().map(|(_, k)| k).collect();
    let pos: Vec<Vec3> = order.iter().map(|&k| pos[k]).collect();
    let radii: Vec<f64> = order.iter().map(|&k| radii[k]).collect();
    let vel = velocities(group, n, rng);
    Ok((pos, radii, vel))
}

const NONE: u32 = u32::MAX;

/// Most slabs (one task each) a melt sweep cuts the grid into.
const MELT_SLABS: usize = 24;

/// Hard-sphere Monte Carlo that melts the starting lattice, with the same result for any
/// thread count. Each sweep bins all spheres into cells at least `h` (≥ 2 R_max) wide on a
/// grid shifted by a random offset, cuts the grid into slabs of whole z-planes of cells
/// (at most [`MELT_SLABS`], fixed by the grid), and moves the spheres one colour of slabs at a
/// time (alternate slabs; 3 colours on a periodic z with an odd slab count), each slab
/// serially in cell order, its slabs in parallel: a trial move that leaves its cell is
/// rejected, so spheres of slabs of one colour are at least a cell apart and cannot meet.
/// The trial displacement of sphere `k` in sweep `s` is drawn from its own counter-based
/// stream (`move_stream`). Rejecting moves out of the cell is a symmetric rule, so each
/// sweep keeps the uniform distribution over non-overlapping arrangements; the shifted grid
/// lets spheres cross cell boundaries from sweep to sweep. (Slab by slab, a task walks three
/// planes of cells in sequence, which stay in the caches; the earlier 8 checkerboard phases
/// over the whole grid each walked nine short rows per cell, which the prefetchers could
/// not follow: measured 125,000 spheres, 1 thread, ~25 % less time, same rms displacement
/// from the sites, 0.40 diameters.)
struct Melt<'a> {
    group: &'a Group,
    domain: &'a Domain,
    walls: &'a Walls,
    existing: (&'a [Vec3], &'a [f64]),
    /// Smallest cell width [length].
    h: f64,
    /// Largest trial displacement per axis [length].
    step: f64,
}

/// SplitMix64's output function: a bijection of u64 that mixes every bit into every bit.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Three uniform numbers in [−1, 1) for sphere `k` in the sweep of key `sweep_key`.
fn move_stream(sweep_key: u64, k: usize) -> Vec3 {
    let s = mix(sweep_key ^ (k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
    std::array::from_fn(|c| {
        let u = mix(s.wrapping_add(c as u64 + 1));
        2.0 * ((u >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) - 1.0
    })
}

impl Melt<'_> {
    /// `sweeps` sweeps over the group's spheres `pos` (radii `radii`), in place.
    fn run(&self, pos: &mut [Vec3], radii: &[f64], sweeps: usize, rng: &mut Pcg64) {
        let (domain, group) = (self.domain, self.group);
        let ne = self.existing.0.len();
        let total = ne + pos.len();
        let len = domain.length();
        let lo = domain.lower;
        // m cells of width len/m ≥ h per axis (or one narrower); a walled axis takes one
        // more, as the shifted grid overhangs it
        let m: [usize; 3] = std::array::from_fn(|a| ((len[a] / self.h).floor() as usize).clamp(1, 1 << 20));
        let w: Vec3 = std::array::from_fn(|a| len[a] / m[a] as f64);
        let dims: [usize; 3] = std::array::from_fn(|a| if domain.periodic[a] { m[a] } else { m[a] + 1 });
        let ncell = dims[0] * dims[1] * dims[2];
        let plane = dims[0] * dims[1];
        // slabs of whole z-planes of cells, coloured alternately (3 colours on a periodic z
        // of an odd slab count); fixed by the grid alone, never by the thread count
        let nslab = dims[2].min(MELT_SLABS);
        let slab_planes = |k: usize| (k * dims[2] / nslab, (k + 1) * dims[2] / nslab);
        let ncolour = if nslab == 1 {
            1
        } else if domain.periodic[2] && nslab % 2 == 1 {
            3
        } else {
            2
        };
        let slab_colour = |k: usize| if ncolour == 3 && k == nslab - 1 { 2 } else { k % 2 };
        // the distinct cells c − 1, c, c + 1 along an axis (along x as runs of the cell order)
        let axis = |a: usize, c: usize| neighbor::axis_cells(dims[a], domain.periodic[a], c, 1);
        let x_runs = |c: usize| neighbor::x_runs(dims[0], domain.periodic[0], c, 1);
        // per slab: its spheres' positions as moved so far in the sweep
        let mut slab_pos: Vec<Vec<Vec3>> = vec![Vec::new(); nslab];
        let mut all: Vec<Vec3> = Vec::with_capacity(total);
        all.extend_from_slice(self.existing.0);
        all.extend_from_slice(pos);
        let rad = |k: usize| if k < ne { self.existing.1[k] } else { radii[k - ne] };
        let mut cell_id = vec![0u32; total];
        let mut start = vec![0u32; ncell + 1];
        let mut slot_of = vec![0u32; total];
        let mut spos: Vec<Vec3> = vec![[0.0; 3]; total];
        let mut srad = vec![0.0; total];
        let mut sidx = vec![0u32; total];
        let stream = rng.random::<u64>();
        for sweep in 0..sweeps {
            let off: Vec3 = std::array::from_fn(|a| rng.random::<f64>() * w[a]);
            let cell3 = |p: Vec3| -> [usize; 3] {
                std::array::from_fn(|a| {
                    let mut t = p[a] - lo[a] + off[a];
                    if domain.periodic[a] && t >= len[a] {
                        t -= len[a];
                    }
                    // (as usize truncates: floor for t ≥ 0, and negatives clamp to 0)
                    ((t / w[a]).max(0.0) as usize).min(dims[a] - 1)
                })
            };
            let flat = |c: [usize; 3]| (c[2] * dims[1] + c[1]) * dims[0] + c[0];
            // counting sort by cell (stable: sphere order within a cell)
            start.iter_mut().for_each(|x| *x = 0);
            par::fill(&mut cell_id, |k| flat(cell3(all[k])) as u32);
            for &c in &cell_id {
                start[c as usize + 1] += 1;
            }
            for c in 0..ncell {
                start[c + 1] += start[c];
            }
            let mut fill = start.clone();
            for k in 0..total {
                let c = cell_id[k] as usize;
                let s = fill[c] as usize;
                fill[c] += 1;
                (spos[s], srad[s], sidx[s]) = (all[k], rad(k), k as u32);
                slot_of[k] = s as u32;
            }
            let sweep_key = mix(stream ^ mix(sweep as u64));
            for colour in 0..ncolour {
                let (spos_r, srad_r, sidx_r, start_r) = (&spos, &srad, &sidx, &start);
                let mut mine: Vec<(usize, &mut Vec<Vec3>)> =
                    slab_pos.iter_mut().enumerate().filter(|(k, _)| slab_colour(*k) == colour).collect();
                // whether sphere `s` of radius `r` fits at `p` among the spheres of the cells
                // (zs, ys, xr) around its own; the own slab's spheres (slots s0..s1) as moved
                // so far, in `local`
                let fits = |p: Vec3,
                            r: f64,
                            s: usize,
                            (s0, s1, local): (usize, usize, &[Vec3]),
                            (zs, ys, xr): (&[usize], &[usize], &[(usize, usize)])| {
                    for &z in zs {
                        for &y in ys {
                            let row = (z * dims[1] + y) * dims[0];
                            for &(x0, x1) in xr {
                                for o in start_r[row + x0] as usize..start_r[row + x1 + 1] as usize {
                                    let po = if o >= s0 && o < s1 { local[o - s0] } else { spos_r[o] };
                                    let d = domain.delta(p, po);
                                    let sum = r + srad_r[o];
                                    if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < sum * sum && o != s {
                                        return false;
                                    }
                                }
                            }
                        }
                    }
                    true
                };
                // ~30 spheres looked at per sphere moved
                par::update_blocks(&mut mine, 8 * total / ncolour, |_, (k, local)| {
                    let (z0, z1) = slab_planes(*k);
                    let (s0, s1) = (start_r[z0 * plane] as usize, start_r[z1 * plane] as usize);
                    local.clear();
                    local.extend_from_slice(&spos_r[s0..s1]);
                    for z in z0..z1 {
                        let (zs, nz) = axis(2, z);
                        for y in 0..dims[1] {
                            let (ys, ny) = axis(1, y);
                            for x in 0..dims[0] {
                                let c = (z * dims[1] + y) * dims[0] + x;
                                let (xr, nx) = x_runs(x);
                                for s in start_r[c] as usize..start_r[c + 1] as usize {
                                    let k = sidx_r[s] as usize;
                                    if k < ne {
                                        continue;
                                    }
                                    let r = srad_r[s];
                                    let old = local[s - s0];
                                    let u = move_stream(sweep_key, k - ne);
                                    let p: Vec3 = std::array::from_fn(|a| old[a] + self.step * u[a]);
                                    if (0..3).any(|a| p[a] - r < group.lower[a] || p[a] + r > group.upper[a]) {
                                        continue;
                                    }
                                    let p = domain.wrap(p);
                                    if cell3(p) == [x, y, z]
                                        && (self.walls.is_empty() || self.walls.outside(p, r).is_none())
                                        && fits(p, r, s, (s0, s1, local), (&zs[..nz], &ys[..ny], &xr[..nx]))
                                    {
                                        local[s - s0] = p;
                                    }
                                }
                            }
                        }
                    }
                });
                for (k, local) in mine {
                    let s0 = start[slab_planes(k).0 * plane] as usize;
                    spos[s0..s0 + local.len()].copy_from_slice(local);
                }
            }
            par::update(&mut all[ne..], |k, a| *a = spos[slot_of[ne + k] as usize]);
        }
        pos.copy_from_slice(&all[ne..]);
    }
}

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
        Grid {
            dims,
            head: vec![NONE; (dims[0] * dims[1] * dims[2]) as usize],
            next: vec![NONE; spheres],
            pos: vec![[0.0; 3]; spheres],
            rad: vec![0.0; spheres],
        }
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
    // (short whatever the size: `{}` writes 1e308 with all its 309 digits)
    let short = |x: f64| if x != 0.0 && !(1e-6..1e16).contains(&x.abs()) { format!("{x:e}") } else { format!("{x}") };
    if g.radius_min == g.radius_max {
        short(g.radius_min)
    } else {
        format!("[{}, {}]", short(g.radius_min), short(g.radius_max))
    }
}
