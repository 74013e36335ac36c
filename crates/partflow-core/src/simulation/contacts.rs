//! The step's contacts, for both schedules: the candidate list (every pair and wall whose gap
//! is below a skin wider than the step's, from the Verlet rows, kept while the displacement
//! bound allows) and the scan that makes the step's contacts from it, warm-starting last
//! step's resting ones. The general pipeline takes every candidate within the skin (its solve
//! activates them at each iterate's free velocities); the fast path only those that close
//! within the step under the smooth forces at its start, and, without a near-field, scans
//! just the candidates its last state pass kept.
use super::*;
use crate::contact::WALL;
use crate::walls::BOX_FEATURES;

/// Fewest candidate entries of a scan chunk (one task each) of the full list.
const SCAN: usize = 2048;
/// Particles per refresh chunk (at most: [`par::chunk_len`]).
const REFRESH: usize = 2048;

/// Candidates ahead whose partner's position is prefetched.
pub(super) const PREFETCH: usize = 24;

/// Hints the cache to fetch `x` (no effect on results; a no-op off x86-64).
#[inline(always)]
pub(super) fn prefetch<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetching is a hint: it never faults and does not access memory observably
    unsafe {
        std::arch::x86_64::_mm_prefetch(x as *const T as *const i8, std::arch::x86_64::_MM_HINT_T0);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}

/// The general pipeline's v_free when the smooth force `f` does not change within the step
/// (F_new = F_start = f): the same kernel, so the rounding is the same.
#[inline(always)]
pub(super) fn v_free(v: Vec3, m: f64, f: Vec3, dt: f64, phi: f64) -> Vec3 {
    crate::integrate::v_free(v, m, f, f, dt, phi)
}

/// The smooth force on i: m g (the gravity term, computed where it is used), or the force
/// pass's result.
#[inline(always)]
pub(super) fn force(f0: Option<&[Vec3]>, m: &[f64], g: Vec3, i: usize) -> Vec3 {
    match f0 {
        Some(f) => f[i],
        None => [m[i] * g[0], m[i] * g[1], m[i] * g[2]],
    }
}

/// Whether a pair at squared distance `d2` with R_i + R_j = `rsum` is farther apart than the
/// reach `close` allows (the scan's filter and its slack).
#[inline(always)]
pub(super) fn beyond_reach(d2: f64, rsum: f64, close: f64) -> bool {
    let far = (rsum + close) * (1.0 + 1e-9);
    d2 > far * far
}

/// Whether a pair at separation `d` (squared `d2`), R_i + R_j = `rsum`, with relative free
/// velocity `dv` is apart and not closing: it cannot close within the step.
#[inline(always)]
pub(super) fn apart_not_closing(d: Vec3, d2: f64, rsum: f64, dv: Vec3) -> bool {
    let touch = rsum * (1.0 + 1e-9);
    d2 > touch * touch && dot(dv, d) <= 0.0
}

/// `out` = the sorted union of the pairs `a` and the pairs of the contacts `b` (both sorted),
/// a wall contact's partner as its wall's candidate id (`cand_of`; several contacts of one
/// mesh give one entry).
fn merge_pairs(a: &[(u32, u32)], b: &[Contact], cand_of: &dyn Fn(u32) -> u32, out: &mut Vec<(u32, u32)>) {
    out.clear();
    out.reserve(a.len() + b.len());
    let (mut x, mut y) = (0, 0);
    while x < a.len() || y < b.len() {
        let pb = b.get(y).map(|c| (c.i, if c.is_wall() { cand_of(c.j) } else { c.j }));
        match (a.get(x), pb) {
            (Some(&p), Some(q)) if p == q => {
                out.push(p);
                x += 1;
                y += 1;
            }
            (Some(&p), Some(q)) if p > q => {
                out.push(q);
                y += 1;
            }
            (Some(&p), _) => {
                out.push(p);
                x += 1;
            }
            (None, Some(q)) => {
                out.push(q);
                y += 1;
            }
            (None, None) => unreachable!(),
        }
    }
    out.dedup();
}

impl Simulation {
    /// Keeps the candidate list valid: every pair and wall with a gap below `skin` now is in
    /// it. Taken with a gap s_c > skin, it stays valid while 2 × drift + skin ≤ s_c.
    pub(super) fn ensure_candidates(&mut self, base: f64, skin: f64) {
        let fs = &self.cache.fast;
        if fs.cand_skin > 0.0 && 2.0 * fs.cand_drift + skin <= fs.cand_skin {
            return;
        }
        let n = self.len();
        // s_c − s ≥ 2 s: refreshed every ~4 steps of large moves (measured on the adaptive
        // gas: 16 → 10 rebuilds, ~9 % less time than with s_c − s ≥ s; 3 s gained nothing)
        let s_c = (skin + (2.0 * skin).max(0.05 * self.rmin)).min(self.periodic_room(base)).max(skin);
        self.ensure_neighbors(base, s_c);
        let (st, dom, nb) = (&self.state, &self.domain, &self.cache.nb);
        let wall_rows = (!self.walls.is_empty()).then_some(&self.cache.wall_rows);
        let (walls, tri_start, tri_list) = (&self.walls, &self.cache.tri_start, &self.cache.tri_list);
        let half = base == 0.0;
        let faces: Vec<usize> = self.domain.wall_faces().collect();
        let slack = 1.0 + 1e-9;
        let fs = &mut self.cache.fast;
        let ch_len = par::chunk_len(n, REFRESH);
        fs.cand_chunks.resize(n.div_ceil(ch_len), (Vec::new(), Vec::new()));
        fs.cand_chunks.truncate(n.div_ceil(ch_len));
        par::update_blocks(&mut fs.cand_chunks, 4 * n, |ch, (out, rsum)| {
            out.clear();
            rsum.clear();
            for i in ch * ch_len..((ch + 1) * ch_len).min(n) {
                let (ri, rad) = (st.position[i], st.radius[i]);
                let row = nb.of(i);
                let after = if half { 0 } else { row.partition_point(|&j| j as usize <= i) };
                for &j in &row[after..] {
                    let d = dom.delta(ri, st.position[j as usize]);
                    let sum = rad + st.radius[j as usize];
                    let reach = (sum + s_c) * slack;
                    if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach {
                        out.push((i as u32, j));
                        rsum.push(sum);
                    }
                }
                for &face in &faces {
                    let (gap, _) = dom.wall_gap(ri, rad, face);
                    let a = face / 2;
                    if gap < s_c * slack + 1e-12 * (dom.upper[a] - dom.lower[a]) {
                        out.push((i as u32, WALL + face as u32));
                        rsum.push(0.0);
                    }
                }
                // the walls (of those within the rows' wider skin) within s_c
                if let Some(rows) = wall_rows {
                    let tris = tri_row(tri_start, tri_list, i);
                    for &j in rows.of(i) {
                        if walls.within(j, ri, rad, tris, s_c * slack) {
                            out.push((i as u32, j));
                            rsum.push(0.0);
                        }
                    }
                }
            }
        });
        fs.cand.clear();
        fs.cand_rsum.clear();
        for (ch, rsum) in &fs.cand_chunks {
            fs.cand.extend_from_slice(ch);
            fs.cand_rsum.extend_from_slice(rsum);
        }
        fs.cand_skin = s_c;
        fs.cand_drift = 0.0;
        fs.near_steps = None;
        let step = (fs.cand.len() / 4096).max(1);
        let mut span: Vec<u32> = fs.cand.iter().step_by(step).filter(|p| p.1 < WALL).map(|p| p.1 - p.0).collect();
        fs.trail = if span.is_empty() {
            0
        } else {
            let k = span.len() * 9 / 10;
            let p90 = *span.select_nth_unstable(k).1 as usize;
            p90 + p90 / 8 + 64
        };
    }

    /// The contacts of the step into the solver, sorted by (i, j), global indices, last
    /// step's resting ones warm-started. `ALL` (the general pipeline): every candidate with a
    /// gap below `skin`, inactive until its solve activates it. Else (the fast path): those
    /// of them that close within the step under the smooth forces at its start, and the
    /// warm-started ones; those the general pipeline would also hold but never activate carry
    /// no impulse and change no sum, so leaving them out changes nothing.
    ///
    /// `reach` (fast path) bounds Δt |v_free| of every particle: a pair farther apart than
    /// 2 × reach cannot close within the step, which rules out nearly every candidate with
    /// one comparison.
    pub(super) fn scan_contacts<const ALL: bool>(&mut self, dt: f64, skin: f64, reach: f64, phi: f64, theta: f64) {
        let (st, dom, prev) = (&self.state, &self.domain, &self.prev_contacts);
        // (the per-particle slices cut to the particle count: with each candidate's indices
        // checked once, the compiler drops the reads' bounds checks)
        let np = st.len();
        let (m, g) = (&st.mass[..np], self.params.gravity);
        let (pos, radius, vel) = (&st.position[..np], &st.radius[..np], &st.velocity[..np]);
        let f0 = if self.forces.gravity_only() { None } else { Some(&self.cache.f0[..np]) };
        let (laws, mat) = (&self.laws, &self.state.material);
        let (walls, tri_start, tri_list) = (&self.walls, &self.cache.tri_start, &self.cache.tri_list);
        let ratio = self.warm_ratio(dt);
        let dtb = self.bias_dt;
        let close = 2.0 * reach * (1.0 + 1e-6);
        let fs = &mut self.cache.fast;
        // The state pass left the candidates that a filter with `near_close` ≥ close keeps:
        // every other one is farther than the filter below (and not last step's contact),
        // so going through `near` and last step's contacts finds the same contacts.
        let use_near = !ALL && fs.near_steps == Some(self.steps) && close <= fs.near_close;
        if use_near {
            merge_pairs(&fs.near, prev, &|j| walls.candidate_of(j), &mut fs.scan_list);
        }
        let cand: &[(u32, u32)] = if use_near { &fs.scan_list } else { &fs.cand };
        let nc = cand.len();
        // (measured: below ~16,000 entries of the full list a second thread costs more than
        // it saves. The state pass's entries nearly all pass the reach filter and each costs
        // ~100 ns, scattered reads of both particles: 590 of them at 125,000 particles took
        // 60 µs per step on one thread; with the team, in 4 chunks, 2 threads 61–70 → 36–42 µs)
        // The full list: one chunk per thread from 4,096 entries on (the built-in's 10,000 to
        // 17,500 ran serially below the old 16,384: 8 % of its loop on one thread). Every
        // chunk but the first is copied into the solver's list afterwards (~240 bytes a
        // contact), so there are no more chunks than threads.
        let (chunk, work) = if use_near { (nc.div_ceil(4).max(128), 32 * nc) } else { (nc.div_ceil(par::threads()).max(SCAN), 2 * nc) };
        // (run serially, the scan goes through one chunk, which then becomes the solver's
        // list: no copy of the contacts, 240 bytes each)
        let chunk = if par::worth(work) { chunk } else { nc.max(1) };
        fs.chunks.resize(nc.div_ceil(chunk), Vec::new());
        fs.chunks.truncate(nc.div_ceil(chunk));
        par::update_blocks(&mut fs.chunks, work, |ch, out| {
            out.clear();
            let mine = &cand[ch * chunk..((ch + 1) * chunk).min(nc)];
            let mut cursor = prev.partition_point(|p| (p.i, p.j) < mine[0]);
            // (the candidates come by i: its free velocity is kept for its run)
            let mut vf_of = (u32::MAX, [0.0; 3]);
            for (k, &(i, j)) in mine.iter().enumerate() {
                // partners lie ahead of the sequential stream (j > i): ask for them early
                if let Some(&(i_f, jf)) = mine.get(k + PREFETCH) {
                    if jf < WALL {
                        prefetch(&pos[jf as usize]);
                        prefetch(&radius[jf as usize]);
                        if use_near {
                            prefetch(&vel[jf as usize]);
                            prefetch(&m[jf as usize]);
                        }
                    }
                    if use_near {
                        let iu = i_f as usize;
                        prefetch(&pos[iu]);
                        prefetch(&radius[iu]);
                        prefetch(&vel[iu]);
                        prefetch(&m[iu]);
                    }
                }
                let iu = i as usize;
                assert!(iu < np && (j >= WALL || (j as usize) < np));
                while cursor < prev.len() && (prev[cursor].i, prev[cursor].j) < (i, j) {
                    cursor += 1;
                }
                let p = &prev[cursor.min(prev.len().saturating_sub(1))..];
                let warm = !p.is_empty() && (p[0].i, p[0].j) == (i, j) && warms(&p[0]);
                let (ri, rad) = (pos[iu], radius[iu]);
                if !ALL && !warm && j < WALL {
                    let ju = j as usize;
                    let d = dom.delta(ri, pos[ju]);
                    if beyond_reach(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], rad + radius[ju], close) {
                        continue;
                    }
                }
                // (the general pipeline's contacts are activated by its solve, at each
                // iterate's free velocities)
                if !ALL && vf_of.0 != i {
                    vf_of = (i, v_free(vel[iu], m[iu], force(f0, m, g, iu), dt, phi));
                }
                let vfi = vf_of.1;
                let (mut c, dv_free) = if j >= WALL {
                    if j - WALL >= BOX_FEATURES {
                        // a wall (a mesh: maybe several contacts), each warm-started from its own
                        // predecessor
                        let tris = tri_row(tri_start, tri_list, iu);
                        let from = out.len();
                        walls.contacts(dom, (i, j), laws, st, tris, skin, dtb, out);
                        let mut keep = from;
                        for k in from..out.len() {
                            let mut c = out[k];
                            match prev.binary_search_by(|p| (p.i, p.j).cmp(&(c.i, c.j))) {
                                Ok(q) if warms(&prev[q]) => c.warm_start(&prev[q], ratio, &laws.laws[c.law as usize]),
                                _ if !ALL => c.active = c.closes(sub(vfi, c.vw), dt, theta),
                                _ => {}
                            }
                            if ALL || c.active {
                                out[keep] = c;
                                keep += 1;
                            }
                        }
                        out.truncate(keep);
                        continue;
                    }
                    let face = (j - WALL) as usize;
                    let Some(c) = Contact::with_wall(dom, (i, face, laws.wall(mat, iu)), st, skin, dtb) else {
                        continue;
                    };
                    (c, vfi)
                } else {
                    let ju = j as usize;
                    let d = dom.delta(ri, pos[ju]);
                    let dv_free = if ALL { [0.0; 3] } else { sub(vfi, v_free(vel[ju], m[ju], force(f0, m, g, ju), dt, phi)) };
                    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    // apart and not closing (and not resting): cannot close within the step
                    if !ALL && !warm && apart_not_closing(d, d2, rad + radius[ju], dv_free) {
                        continue;
                    }
                    let ids = (i, j, laws.pair(mat, iu, ju));
                    let Some(c) = Contact::at_delta(d, ids, st, skin, dtb) else {
                        continue;
                    };
                    (c, dv_free)
                };
                if warm {
                    c.warm_start(&p[0], ratio, &laws.laws[c.law as usize]);
                } else if !ALL {
                    c.active = c.closes(dv_free, dt, theta);
                }
                if ALL || c.active {
                    out.push(c);
                }
            }
        });
        // (the first chunk becomes the list, the others follow it)
        if let [first, rest @ ..] = &mut fs.chunks[..] {
            std::mem::swap(&mut self.cache.sv.contacts, first);
            for ch in rest {
                self.cache.sv.contacts.extend_from_slice(ch);
            }
        } else {
            self.cache.sv.contacts.clear();
        }
    }
}
