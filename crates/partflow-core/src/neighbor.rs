//! Cell-list neighbour search, O(N): bin the particles into cells at least as wide as the
//! largest search distance, then scan the 27 surrounding cells (periodic images wrapped).
use crate::domain::Domain;
use crate::{par, Vec3};

/// A neighbour list in compressed rows: the neighbours of `i` are `list[start[i]..start[i+1]]`,
/// sorted; each pair appears in both rows (full) or only in the row of its lower index (half).
#[derive(Debug, Clone, Default)]
pub struct Neighbors {
    /// Row offsets, length `n + 1`.
    pub start: Vec<u32>,
    /// Neighbour indices.
    pub list: Vec<u32>,
}

impl Neighbors {
    /// The neighbours of particle `i`.
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.list[self.start[i] as usize..self.start[i + 1] as usize]
    }
}

/// Scratch buffers of the cell list, kept between builds (no allocation per step once warm).
#[derive(Debug, Clone, Default)]
pub struct CellList {
    dims: [usize; 3],
    width: Vec3,
    cell_start: Vec<u32>,
    order: Vec<u32>,
    cell_of: Vec<u32>,
    /// Positions and radii in cell order (the scan then reads memory in sequence).
    sorted: Vec<(Vec3, f64)>,
}

impl CellList {
    /// Bytes of its buffers (capacities).
    pub fn heap_bytes(&self) -> usize {
        4 * (self.cell_start.capacity() + self.order.capacity() + self.cell_of.capacity()) + 32 * self.sorted.capacity()
    }

    /// Builds the list of pairs with centre distance below
    /// `max(base, R_i + R_j) + skin`, where `base` is the near-field cutoff (or 0).
    /// `base` and `skin` are [length]; cells are at least `max(base, 2 R_max) + skin` wide.
    pub fn build(&mut self, position: &[Vec3], radius: &[f64], domain: &Domain, base: f64, skin: f64, out: &mut Neighbors) {
        self.build_rows(position, radius, domain, base, skin, false, out);
    }

    /// Like [`build`](Self::build), but each pair only in the row of its lower index (`j > i`):
    /// half the memory, for passes that visit each pair once.
    pub fn build_half(&mut self, position: &[Vec3], radius: &[f64], domain: &Domain, base: f64, skin: f64, out: &mut Neighbors) {
        self.build_rows(position, radius, domain, base, skin, true, out);
    }

    #[allow(clippy::too_many_arguments)]
    fn build_rows(&mut self, position: &[Vec3], radius: &[f64], domain: &Domain, base: f64, skin: f64, half: bool, out: &mut Neighbors) {
        let n = position.len();
        let rmax = radius.iter().cloned().fold(0.0, f64::max);
        let reach = base.max(2.0 * rmax) + skin;
        let len = domain.length();
        // Cells no narrower than reach / 2, scanned ±2 (a stencil of 5³ half-width cells
        // covers 42 % less volume than 3³ full-width ones), or no narrower than `reach`,
        // scanned ±1, where the particle budget makes them that wide anyway; never more than
        // ~2 cells per particle. (No particles, or all of zero reach: one cell.)
        let mut k = 2;
        let mut h = if reach > 0.0 { reach / 2.0 } else { len[0].max(len[1]).max(len[2]) };
        loop {
            let mut total = 1usize;
            for a in 0..3 {
                self.dims[a] = ((len[a] / h).floor() as usize).clamp(1, 1 << 20);
                total = total.saturating_mul(self.dims[a]);
            }
            if total <= 2 * n + 64 {
                for a in 0..3 {
                    self.width[a] = len[a] / self.dims[a] as f64;
                }
                if k == 1 || (0..3).all(|a| self.width[a] >= reach) {
                    k = 1;
                    break;
                }
                // the budget made the cells wide: (5 w)³ beats (3 reach)³ only below w = 0.6 reach
                if (0..3).all(|a| self.width[a] <= 0.6 * reach || self.dims[a] == 1) {
                    break;
                }
                k = 1;
                h = reach;
                continue;
            }
            h *= 1.26;
        }
        let ncell = self.dims[0] * self.dims[1] * self.dims[2];
        self.cell_of.resize(n, 0);
        let (dims, width, lower) = (self.dims, self.width, domain.lower);
        par::fill(&mut self.cell_of, |i| {
            let mut c = [0usize; 3];
            for a in 0..3 {
                // (as usize truncates: floor for x ≥ 0, and negatives clamp to 0)
                let x = (position[i][a] - lower[a]) / width[a];
                c[a] = (x.max(0.0) as usize).min(dims[a] - 1);
            }
            ((c[2] * dims[1] + c[1]) * dims[0] + c[0]) as u32
        });
        // Counting sort of particles by cell (stable: index order within a cell).
        let cell_of = &self.cell_of;
        group_by_key(ncell, || cell_of.iter().enumerate().map(|(i, &c)| (c as usize, i as u32)), &mut self.cell_start, &mut self.order);
        self.sorted.clear();
        self.sorted.extend(self.order.iter().map(|&j| (position[j as usize], radius[j as usize])));
        // Half rows from half a stencil: each pair once, from the cell that comes first in
        // the stencil's order; needs every periodic axis to hold the whole stencil (no cell
        // reached twice)
        if half && (0..3).all(|a| !domain.periodic[a] || dims[a] > 2 * k) {
            self.half_rows(domain, base, skin, k, out);
            self.sorted = Vec::new();
            return;
        }
        // the stencil's cells along each axis, per cell coordinate: looked up per particle
        // instead of found by modulo arithmetic (with the branch-free test below, ~5 % less
        // build time at 125,000, ~9 % with the adaptive run's wide skin)
        let ys: Vec<([usize; 5], usize)> = (0..dims[1]).map(|c| axis_cells(dims[1], domain.periodic[1], c, k)).collect();
        let zs: Vec<([usize; 5], usize)> = (0..dims[2]).map(|c| axis_cells(dims[2], domain.periodic[2], c, k)).collect();
        let xr: Vec<([(usize, usize); 2], usize)> = (0..dims[0]).map(|c| x_runs(dims[0], domain.periodic[0], c, k)).collect();
        // Rows in chunks, each chunk scanned serially; chunks concatenated in order.
        let ch_len = par::chunk_len(n, 2048);
        let nch = n.div_ceil(ch_len);
        let mut chunks: Vec<(Vec<u32>, Vec<u32>)> = vec![(Vec::new(), Vec::new()); nch];
        let (cell_start, order, cell_of, sorted) = (&self.cell_start, &self.order, &self.cell_of, &self.sorted);
        // ~27 cells scanned per particle: heavy elements
        par::fill_blocks(&mut chunks, 16 * n, |ch| {
            // (a copy in registers: read through the reference, the box was loaded anew for
            // every candidate)
            let domain = *domain;
            let periodic = domain.any_periodic();
            let mut counts = Vec::with_capacity(ch_len);
            let mut list = Vec::with_capacity(ch_len * 16);
            for i in ch * ch_len..((ch + 1) * ch_len).min(n) {
                let before = list.len();
                let c = cell_of[i] as usize;
                let (x, yz) = (c % dims[0], c / dims[0]);
                let (xr, nx) = &xr[x];
                let (ys, ny) = &ys[yz % dims[1]];
                let (zs, nz) = &zs[yz / dims[1]];
                let (ri, rad_i) = (position[i], radius[i]);
                for &z in &zs[..*nz] {
                    for &y in &ys[..*ny] {
                        let row = (z * dims[1] + y) * dims[0];
                        for &(x0, x1) in &xr[..*nx] {
                            let run = cell_start[row + x0] as usize..cell_start[row + x1 + 1] as usize;
                            let (js, ps) = (&order[run.clone()], &sorted[run]);
                            if periodic {
                                neighbours_in::<true>(&domain, (i, ri, rad_i), (base, skin, half), js, ps, &mut list);
                            } else {
                                neighbours_in::<false>(&domain, (i, ri, rad_i), (base, skin, half), js, ps, &mut list);
                            }
                        }
                    }
                }
                list[before..].sort_unstable();
                counts.push((list.len() - before) as u32);
            }
            (counts, list)
        });
        // the cell-ordered copy is only for the scan above: give its 32 bytes per particle back
        self.sorted = Vec::new();
        join_rows(n, &chunks, out);
    }
}

/// Appends to `list` those of the candidates `js` (at `ps`: position, radius) that are
/// neighbours of particle `i` (at `ri`, radius `rad_i`): centre distance below
/// `max(base, R_i + R_j) + skin`, not i itself, and above i when `half`. Branch-free (every
/// candidate stored, the count advanced only for a neighbour): whether one is, or lies below
/// i, is close to a coin toss for the branch predictor. `P`: whether the box has a periodic
/// axis ([`Domain::delta_if`]).
#[inline(always)]
fn neighbours_in<const P: bool>(
    domain: &Domain,
    (i, ri, rad_i): (usize, Vec3, f64),
    (base, skin, half): (f64, f64, bool),
    js: &[u32],
    ps: &[(Vec3, f64)],
    list: &mut Vec<u32>,
) {
    let mut w = list.len();
    list.resize(w + js.len(), 0);
    for (&j, &(pj, rad_j)) in js.iter().zip(ps) {
        let d = domain.delta_if::<P>(ri, pj);
        let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let r = pair_reach(base, rad_i + rad_j, skin);
        let ju = j as usize;
        list[w] = j;
        w += ((d2 < r * r) & (ju != i) & (!half | (ju > i))) as usize;
    }
    list.truncate(w);
}

/// How close a pair must be to be neighbours, `max(base, R_i + R_j) + skin` with `sum` =
/// R_i + R_j [length]: the larger of two finite lengths by a comparison (`f64::max`'s NaN
/// handling cost ~12 % of the rows build).
#[inline(always)]
fn pair_reach(base: f64, sum: f64, skin: f64) -> f64 {
    (if base > sum { base } else { sum }) + skin
}

/// The rows of `n` particles from chunks of consecutive rows, each (row lengths, entries).
fn join_rows(n: usize, chunks: &[(Vec<u32>, Vec<u32>)], out: &mut Neighbors) {
    out.start.clear();
    out.start.reserve(n + 1);
    out.start.push(0);
    out.list.clear();
    let mut acc = 0u32;
    for (counts, list) in chunks {
        for &k in counts {
            acc += k;
            out.start.push(acc);
        }
        out.list.extend_from_slice(list);
    }
}

impl CellList {
    /// Half rows (each pair in the row of its lower index, sorted) from the cells binned by
    /// [`build_rows`](Self::build_rows): every particle against the later ones of its own
    /// cell and all of the cells after its own in the (2k+1)³ stencil's order (13 of 26 for
    /// k = 1, 62 of 124 for k = 2), so half the candidates of the full stencil; the pairs
    /// found are regrouped by lower index.
    fn half_rows(&self, domain: &Domain, base: f64, skin: f64, k: usize, out: &mut Neighbors) {
        let n = self.order.len();
        let (dims, cell_start, order, cell_of, sorted) = (self.dims, &self.cell_start, &self.order, &self.cell_of, &self.sorted);
        let ki = k as i64;
        // the later half of the stencil's offsets, in (z, y, x) order
        let mut fwd: Vec<[i64; 3]> = Vec::with_capacity(62);
        for dz in -ki..=ki {
            for dy in -ki..=ki {
                for dx in -ki..=ki {
                    if (dz, dy, dx) > (0, 0, 0) {
                        fwd.push([dx, dy, dz]);
                    }
                }
            }
        }
        let wrap = |c: i64, a: usize| -> Option<usize> {
            let d = dims[a] as i64;
            if (0..d).contains(&c) {
                Some(c as usize)
            } else if domain.periodic[a] {
                Some(c.rem_euclid(d) as usize)
            } else {
                None
            }
        };
        // slots (particles in cell order) in chunks, each emitting its pairs (lower, upper)
        let ch_len = par::chunk_len(n, 2048);
        let nch = n.div_ceil(ch_len);
        let mut chunks: Vec<Vec<(u32, u32)>> = vec![Vec::new(); nch];
        // ~13 cells scanned per particle (62 half-width ones for k = 2)
        par::update_blocks(&mut chunks, 8 * n, |ch, pairs| {
            let domain = *domain;
            pairs.clear();
            let mut cells: Vec<usize> = Vec::with_capacity(fwd.len());
            let mut last_cell = usize::MAX;
            for s in ch * ch_len..((ch + 1) * ch_len).min(n) {
                let (i, (ri, rad_i)) = (order[s] as usize, sorted[s]);
                let c = cell_of[i] as usize;
                if c != last_cell {
                    // the forward cells of c (once per cell, not per particle)
                    last_cell = c;
                    cells.clear();
                    let cc = [(c % dims[0]) as i64, ((c / dims[0]) % dims[1]) as i64, (c / (dims[0] * dims[1])) as i64];
                    for o in &fwd {
                        if let (Some(x), Some(y), Some(z)) = (wrap(cc[0] + o[0], 0), wrap(cc[1] + o[1], 1), wrap(cc[2] + o[2], 2)) {
                            cells.push((z * dims[1] + y) * dims[0] + x);
                        }
                    }
                }
                let mut test = |t: usize| {
                    let (pj, rad_j) = sorted[t];
                    let d = domain.delta(ri, pj);
                    let r = pair_reach(base, rad_i + rad_j, skin);
                    if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r * r {
                        let j = order[t];
                        pairs.push(((i as u32).min(j), (i as u32).max(j)));
                    }
                };
                for t in s + 1..cell_start[c + 1] as usize {
                    test(t);
                }
                for &c2 in &cells {
                    for t in cell_start[c2] as usize..cell_start[c2 + 1] as usize {
                        test(t);
                    }
                }
            }
        });
        // regrouped by lower index, then each row sorted
        group_by_key(n, || chunks.iter().flatten().map(|&(a, b)| (a as usize, b)), &mut out.start, &mut out.list);
        // rows sorted in blocks of rows, in parallel
        let mut blocks: Vec<&mut [u32]> = Vec::with_capacity(nch);
        let mut rest = &mut out.list[..];
        for ch in 0..nch {
            let len = (out.start[((ch + 1) * ch_len).min(n)] - out.start[ch * ch_len]) as usize;
            let (b, r) = std::mem::take(&mut rest).split_at_mut(len);
            blocks.push(b);
            rest = r;
        }
        let start = &out.start;
        par::update_blocks(&mut blocks, 4 * n, |ch, b| {
            let first = start[ch * ch_len];
            for i in ch * ch_len..((ch + 1) * ch_len).min(n) {
                b[(start[i] - first) as usize..(start[i + 1] - first) as usize].sort_unstable();
            }
        });
    }
}

/// Compressed rows of `(key, value)` pairs grouped by key, stable (in the order `items`
/// yields them): afterwards the values of key `k` are `list[start[k]..start[k + 1]]`, for
/// keys `0..keys`. `items` is gone through twice (count, then place).
pub(crate) fn group_by_key<I: Iterator<Item = (usize, u32)>>(
    keys: usize,
    items: impl Fn() -> I,
    start: &mut Vec<u32>,
    list: &mut Vec<u32>,
) {
    start.clear();
    start.resize(keys + 1, 0);
    // (internal iteration: `for_each` runs a chained or flattened sequence as plain nested
    // loops, where `for` stepped the adapters' state machine at every item: two thirds of
    // the solver's index, which runs every step)
    items().for_each(|(k, _)| start[k + 1] += 1);
    for k in 0..keys {
        start[k + 1] += start[k];
    }
    list.clear();
    list.resize(start[keys] as usize, 0);
    let mut next: Vec<u32> = start[..keys].to_vec();
    items().for_each(|(k, v)| {
        list[next[k] as usize] = v;
        next[k] += 1;
    });
}

/// The cells c − k ..= c + k (k ≤ 2) along an axis of `d` cells, wrapped where `periodic`,
/// without duplicates in small periodic boxes: (cells, count).
pub(crate) fn axis_cells(d: usize, periodic: bool, c: usize, k: usize) -> ([usize; 5], usize) {
    let mut v = [0usize; 5];
    let mut m = 0;
    if periodic && d <= 2 * k {
        // (d ≤ 2k ≤ 4)
        for x in 0..d {
            v[x] = x;
        }
        m = d;
    } else if periodic {
        for o in 0..=2 * k {
            v[o] = (c + d + o - k) % d;
        }
        m = 2 * k + 1;
    } else {
        for x in c.saturating_sub(k)..=(c + k).min(d - 1) {
            v[m] = x;
            m += 1;
        }
    }
    (v, m)
}

/// The same cells along x, where they are adjacent in the cell order (x fastest), as
/// inclusive ranges [first, last] (two where the row wraps): (ranges, count).
pub(crate) fn x_runs(d: usize, periodic: bool, c: usize, k: usize) -> ([(usize, usize); 2], usize) {
    if periodic && d > 2 * k {
        if c < k {
            ([(0, c + k), (d + c - k, d - 1)], 2)
        } else if c + k >= d {
            ([(c - k, d - 1), (0, c + k - d)], 2)
        } else {
            ([(c - k, c + k), (0, 0)], 1)
        }
    } else if periodic {
        ([(0, d - 1), (0, 0)], 1)
    } else {
        ([(c.saturating_sub(k), (c + k).min(d - 1)), (0, 0)], 1)
    }
}

/// All pairs within `max(base, R_i+R_j) + skin` by brute force, O(N²): the reference the
/// cell list is tested against.
pub fn brute_force(position: &[Vec3], radius: &[f64], domain: &Domain, base: f64, skin: f64) -> Vec<Vec<u32>> {
    let n = position.len();
    (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| {
                    let d = domain.delta(position[i], position[j]);
                    let r = base.max(radius[i] + radius[j]) + skin;
                    j != i && d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r * r
                })
                .map(|j| j as u32)
                .collect()
        })
        .collect()
}
