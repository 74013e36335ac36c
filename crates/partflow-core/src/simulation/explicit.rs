//! The fast path of the explicit scheme, and of the trapezoidal one without a near-field: the
//! same step as the general pipeline (the tests check bit for bit), touching each particle
//! once per step (twice for the trapezoidal scheme's first-iteration measure).
//!
//! ```text
//! candidates: the pairs (and walls) with a gap below s_c > skin, from the Verlet rows; kept
//!     while 2 × (displacement bound since) + skin ≤ s_c, so they hold every pair whose gap
//!     is below the skin now                                     (refreshed every ~20 steps)
//! scan the candidates: those whose gap is below the skin and closes within the step under
//!     the smooth forces, plus last step's resting contacts (without a near-field, only the
//!     candidates the last state pass kept, below)
//! solve the contacts on a compact copy of only their particles   (usually a few per mille)
//! the moves of the contact particles; reject if one moves too far (the others cannot: their
//!     move is bounded by Δt v_max + Δt² a_max < skin / 2)
//! one pass over the state, in place: v' = v + Δt F/m (+ Σ impulses/m), r' = wrap(r + Δt v'),
//!     with the block sums the step needs (finiteness, gravity work, max |v'|); trailing it,
//!     the candidates the next step's reach filter can keep          (a few per cent of them)
//! ```
//!
//! Nothing is allocated per step once the buffers are warm but the state pass's list of its
//! segments' slices (a few entries; it borrows the state). A particle-step of a dilute gas
//! reads and writes its own 64 bytes of state and 4 bytes of contact index, and its ~0.3
//! candidates' 16 bytes each.
use super::contacts::{apart_not_closing, beyond_reach, force, v_free};
use super::shared::{BlockSums, Ending, BLOCK};
use super::*;
use crate::contact::WALL;
use crate::forces::MAX_BOOKED;
use crate::integrate::{moved, v_end};

const NONE: u32 = u32::MAX;
/// Pairs `(i, j)` of particle indices (j ≥ `WALL`: a wall face).
type Pairs = Vec<(u32, u32)>;

/// Buffers of the fast path, kept between steps.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    /// Candidate pairs `(i, j)`, j > i or `WALL + face`, sorted.
    pub(super) cand: Vec<(u32, u32)>,
    /// How far (particles) the state pass's candidate filter trails the particles it has
    /// moved: 9 in 10 candidates have their partner j > i at most this far ahead (for
    /// particles ordered by cell, a plane of cells); kept small so that both are still in
    /// the caches.
    pub(super) trail: usize,
    /// R_i + R_j of each candidate (0 for a wall), aligned with `cand`.
    pub(super) cand_rsum: Vec<f64>,
    /// Per refresh chunk: its candidates and their R_i + R_j.
    pub(super) cand_chunks: Vec<(Pairs, Vec<f64>)>,
    /// Gap below which the candidates were taken [length]; 0 when there are none.
    pub(super) cand_skin: f64,
    /// Bound on the displacement since the candidates were taken [length].
    pub(super) cand_drift: f64,
    /// Global → compact index (`NONE` without a contact this step).
    pub(super) local: Vec<u32>,
    /// Compact → global index.
    pub(super) glob: Vec<u32>,
    /// Masses and start positions of the compact particles.
    pub(super) mass: Vec<f64>,
    pub(super) pos: Vec<Vec3>,
    /// End-of-step velocity and (unwrapped) position of the compact particles.
    pub(super) v_end: Vec<Vec3>,
    pub(super) r_end: Vec<Vec3>,
    pub(super) chunks: Vec<Vec<Contact>>,
    /// The candidates that the next step's scan cannot rule out with its reach filter when
    /// its `close` is at most `near_close` (walls included), sorted; found by the state pass
    /// while the new positions are in the caches. Valid for the step whose count is
    /// `near_steps` and while the candidates are not refreshed.
    pub(super) near: Vec<(u32, u32)>,
    pub(super) near_close: f64,
    pub(super) near_steps: Option<u64>,
    /// Per segment of the state pass: candidates kept, and those whose partner the segment
    /// had not moved yet (tested after the pass).
    pub(super) seg_lists: Vec<(Pairs, Vec<u32>)>,
    /// Blocks of each segment of the state pass.
    pub(super) seg_blocks: Vec<usize>,
    /// What the scan goes through: `near` merged with last step's contacts.
    pub(super) scan_list: Vec<(u32, u32)>,
}

impl Scratch {
    /// Adds `d` to the candidates' displacement bound (a wall surface moved).
    pub(super) fn add_drift(&mut self, d: f64) {
        self.cand_drift += d;
    }

    /// Bytes of its buffers (capacities).
    pub(super) fn heap_bytes(&self) -> usize {
        fn b<T>(v: &Vec<T>) -> usize {
            v.capacity() * std::mem::size_of::<T>()
        }
        b(&self.cand)
            + b(&self.cand_rsum)
            + self.cand_chunks.iter().map(|(a, r)| b(a) + b(r)).sum::<usize>()
            + b(&self.local)
            + b(&self.glob)
            + b(&self.mass)
            + b(&self.pos)
            + b(&self.v_end)
            + b(&self.r_end)
            + b(&self.near)
            + self.seg_lists.iter().map(|(a, d)| b(a) + b(d)).sum::<usize>()
            + b(&self.scan_list)
            + b(&self.seg_blocks)
    }
}

/// Whether the next step's scan can keep candidate pair `(ri, vi)`, `(rj, vj)` (new state)
/// with R_i + R_j = `rsum`: not if beyond the reach `close` (≥ the scan's). With `free` (no
/// force at all: the scan's v_free is v + 0 whatever the step), not either if apart and not
/// closing; last step's resting contacts are merged back in by the scan. The scan's own
/// tests and numbers; NaN is kept: the scan decides.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn keep(dom: &Domain, ri: Vec3, rj: Vec3, vi: Vec3, vj: Vec3, rsum: f64, close: f64, free: bool) -> bool {
    let d = dom.delta(ri, rj);
    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    if beyond_reach(d2, rsum, close) {
        return false;
    }
    !(free && apart_not_closing(d, d2, rsum, sub([vi[0] + 0.0, vi[1] + 0.0, vi[2] + 0.0], [vj[0] + 0.0, vj[1] + 0.0, vj[2] + 0.0])))
}

/// The candidates `c..` of particles below `upto`: walls and pairs that pass [`keep`] kept,
/// pairs whose partner is at or beyond `moved` (not moved yet) deferred by index; returns
/// the next `c`. `rs`, `vs` start at particle `start`.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn filter_run(
    cand: &[(u32, u32)],
    rsum: &[f64],
    mut c: usize,
    upto: usize,
    (rs, vs): (&[Vec3], &[Vec3]),
    start: usize,
    moved: usize,
    dom: &Domain,
    (close, free): (f64, bool),
    kept: &mut Vec<(u32, u32)>,
    deferred: &mut Vec<u32>,
) -> usize {
    while c < cand.len() && (cand[c].0 as usize) < upto {
        let (i, j) = cand[c];
        let (iu, ju) = (i as usize - start, j as usize);
        if j >= WALL {
            kept.push((i, j));
        } else if ju < moved {
            let ju = ju - start;
            if keep(dom, rs[iu], rs[ju], vs[iu], vs[ju], rsum[c], close, free) {
                kept.push((i, j));
            }
        } else {
            deferred.push(c as u32);
        }
        c += 1;
    }
    c
}

impl Simulation {
    /// One step of `dt` with candidate skin `skin`, explicit or trapezoidal without a
    /// near-field; `vmax` is max |v| of the state. Commits when accepted.
    ///
    /// Without a near-field the smooth force (gravity) is the same at every iterate, so the
    /// φ-scheme's fixed point settles at K = 2 (ε_2 = 0: the free velocities do not change,
    /// nor then the converged contact impulses) unless K = 1 already meets the tolerance.
    pub(super) fn attempt_fast(&mut self, dt: f64, skin: f64, vmax: f64) -> Result<Attempt, Error> {
        let ip = self.params.integrator;
        let (explicit, phi, theta) = self.weights();
        let base = self.forces.reach();
        let t0 = Instant::now();
        let gravity_only = self.forces.gravity_only();
        if base > 0.0 {
            // the force pass reads the rows every step
            self.ensure_neighbors(base, skin);
        }
        self.ensure_candidates(base, skin);
        let t1 = Instant::now();
        let amax = if !gravity_only {
            // (NaN where a force is not finite: it sends the step to the buffered pass, which
            // checks everything)
            self.forces_at_start()
        } else {
            self.cache.gravity_accel
        };
        let t2 = Instant::now();
        self.scan_contacts::<false>(dt, skin, dt * (vmax + dt * amax), phi, theta);
        self.localize(dt, phi);
        self.cache.sv.sum_impulses();
        self.solve_contacts(dt, theta, true, true);
        let (mut finite, mut max_contact) = self.contact_moves(dt, theta);
        let (mut iterations, mut eps, mut eps0) = (1, 0.0, 0.0);
        if !explicit && finite {
            // ε_1 = Σ|r¹ − r⁰| / max(Σ|r¹ − r|, floor) with r⁰ = r: the numerator is the
            // denominator's sum
            let den = self.first_move_sum(dt, phi, theta);
            eps0 = self.eps(den, den);
            eps = eps0;
            if !den.is_finite() {
                finite = false;
            } else if eps0 > ip.tol && ip.target_iterations >= 2 {
                // K = 2 needs no second solve when the first converged: the same free
                // velocities, the same impulses (see `attempt`); one that stopped at its cap
                // goes on from where it stopped
                if self.cache.sv.capped {
                    self.solve_contacts(dt, theta, false, true);
                    (finite, max_contact) = self.contact_moves(dt, theta);
                }
                (iterations, eps) = (2, 0.0);
            }
        }
        let converged = explicit || eps <= ip.tol;
        if !self.walls.is_empty() {
            // (before the state pass moves the particles: the loads' lever arms are at r(t))
            let glob = &self.cache.fast.glob;
            self.pending_work =
                wall_pending(&self.walls, &self.cache.sv.contacts, &self.state, &|l| glob[l as usize] as usize, &mut self.pending_load);
        }
        let t3 = Instant::now();
        self.times.neighbor += (t1 - t0).as_secs_f64();
        self.times.forces += (t2 - t1).as_secs_f64();
        self.times.contacts += (t3 - t2).as_secs_f64();
        // how far a particle without a contact can move: |Δt v'| ≤ Δt (v_max + Δt a_max)
        let others = self.drift_step(dt * vmax + dt * dt * amax);
        let mut ending = Ending { finite, converged, eps, eps0, max_disp: max_contact };
        // where the particles without contacts might move too far (rare): every particle
        // into new buffers first, for the exact largest move (the wall crossings are asked at
        // the start positions, before they move)
        let buffered = finite && !(others < 0.5 * skin);
        let (crossed, saved) = if buffered {
            let crossed = self.crossing_fast(dt);
            let (r0, v0) = (self.state.position.clone(), self.state.velocity.clone());
            self.cache.fast.near_steps = None;
            self.state_pass(dt, phi, theta, None);
            let vn = &self.state.velocity;
            ending.max_disp = par::max(r0.len(), |i| norm(sub(moved(r0[i], vn[i], v0[i], dt, theta), r0[i])));
            ending.finite = par::sum(vn.len(), |i| vn[i][0] + vn[i][1] + vn[i][2]).is_finite();
            (Some(crossed), Some((r0, v0)))
        } else {
            (None, None)
        };
        let outcome = match self.verdict(&ending, skin, || crossed.unwrap_or_else(|| self.crossing_fast(dt))) {
            Some(rejected) => {
                if let Some(s) = saved {
                    (self.state.position, self.state.velocity) = s;
                }
                rejected
            }
            None => {
                let moved_at_most = if buffered {
                    self.drift_step(ending.max_disp)
                } else {
                    // finite: the contact particles were checked, and the others move by
                    // finite velocities and forces from a finite state.
                    // The next step's reach filter, bounded: its Δt, and its v_max from the
                    // contact particles' end speeds and the others' free flight (checked when
                    // it is used). (The next step's a_max: gravity's is this one; another
                    // force's is taken as at most twice this step's, a guess the next scan
                    // checks: where it fell short, the scan goes through every candidate.)
                    let a_b = if gravity_only { amax } else { 2.0 * amax };
                    let dt_b = if ip.adaptive { ip.dt_max.max(dt) } else { ip.dt.max(dt) };
                    let v_b = self.cache.fast.v_end.iter().map(|&v| norm(v)).fold(vmax + dt * amax, f64::max) * (1.0 + 1e-6);
                    let close_next = Some(2.0 * dt_b * (v_b + dt_b * a_b) * (1.0 + 1e-6));
                    self.state_pass(dt, phi, theta, close_next);
                    self.cache.fast.near_steps = Some(self.steps + 1);
                    self.drift_step(max_contact).max(others)
                };
                self.commit_step(dt, amax, moved_at_most, converged, true);
                Attempt::Accepted { iterations, eps, eps0 }
            }
        };
        for &p in &self.cache.fast.glob {
            self.cache.fast.local[p as usize] = NONE;
        }
        self.times.integration += t3.elapsed().as_secs_f64();
        Ok(outcome)
    }

    /// The first wall its contact particle would cross ([`Simulation::crossing`]), at the
    /// compact particles' end positions.
    fn crossing_fast(&self, dt: f64) -> Option<(usize, u32)> {
        let (glob, r_end) = (&self.cache.fast.glob, &self.cache.fast.r_end);
        self.crossing(&|l| glob[l as usize] as usize, &|c| r_end[c.i as usize], dt)
    }

    /// Renumbers the contacts' particles compactly (in order of first appearance) and sets up
    /// the solver on just those: masses, free velocities, contact rows.
    fn localize(&mut self, dt: f64, phi: f64) {
        let n = self.len();
        let fs = &mut self.cache.fast;
        if fs.local.len() != n {
            fs.local.clear();
            fs.local.resize(n, NONE);
        }
        fs.glob.clear();
        for c in &mut self.cache.sv.contacts {
            for p in [&mut c.i, &mut c.j] {
                if *p >= WALL {
                    continue;
                }
                let l = &mut fs.local[*p as usize];
                if *l == NONE {
                    *l = fs.glob.len() as u32;
                    fs.glob.push(*p);
                }
                *p = *l;
            }
        }
        let (st, g) = (&self.state, self.params.gravity);
        let f0 = if self.forces.gravity_only() { None } else { Some(&self.cache.f0[..]) };
        fs.mass.clear();
        fs.mass.extend(fs.glob.iter().map(|&p| st.mass[p as usize]));
        fs.pos.clear();
        fs.pos.extend(fs.glob.iter().map(|&p| st.position[p as usize]));
        self.cache.sv.rotation = self.params.integrator.rotation;
        self.cache.sv.index(fs.glob.len());
        for (l, &p) in fs.glob.iter().enumerate() {
            let p = p as usize;
            self.cache.sv.v_free[l] = v_free(st.velocity[p], st.mass[p], force(f0, &st.mass, g, p), dt, phi);
        }
        let glob = &fs.glob;
        self.cache.sv.load_spins(st, |l| glob[l] as usize);
    }

    /// End velocity and position of the contact particles; returns whether all are finite and
    /// the largest move among them.
    fn contact_moves(&mut self, dt: f64, theta: f64) -> (bool, f64) {
        let fs = &mut self.cache.fast;
        let (st, vf, imp) = (&self.state, &self.cache.sv.v_free, &self.cache.sv.imp);
        fs.v_end.clear();
        fs.r_end.clear();
        let (mut finite, mut max2) = (true, 0.0f64);
        for (l, &p) in fs.glob.iter().enumerate() {
            let (p, ml) = (p as usize, fs.mass[l]);
            let vn = v_end(vf[l], imp[l], 1.0 / ml);
            let ri = moved(st.position[p], vn, st.velocity[p], dt, theta);
            finite &= vn.iter().all(|x| x.is_finite());
            let dr = sub(ri, st.position[p]);
            max2 = max2.max(dot(dr, dr));
            fs.v_end.push(vn);
            fs.r_end.push(ri);
        }
        (finite, max2.sqrt())
    }

    /// Σ |r¹ − r| over all particles after the first iteration, in the general pipeline's
    /// blocks and order (particles without contacts move by their free velocity).
    fn first_move_sum(&self, dt: f64, phi: f64, theta: f64) -> f64 {
        let (st, fs, g) = (&self.state, &self.cache.fast, self.params.gravity);
        let (m, local, r_end) = (&st.mass, &fs.local, &fs.r_end);
        let f0 = if self.forces.gravity_only() { None } else { Some(&self.cache.f0[..]) };
        par::sum(st.len(), |i| {
            let r = st.position[i];
            let ri = match local[i] {
                NONE => {
                    let vf = v_free(st.velocity[i], m[i], force(f0, m, g, i), dt, phi);
                    moved(r, [vf[0] + 0.0, vf[1] + 0.0, vf[2] + 0.0], st.velocity[i], dt, theta)
                }
                l => r_end[l as usize],
            };
            norm(sub(ri, r))
        })
    }

    /// The step's pass over the state, in place (the step is known to be accepted unless a
    /// value comes out non-finite, which ends an explicit run anyway).
    ///
    /// With `close_next`, it also filters the candidates for the next step's scan (`near`):
    /// those not farther apart than R_i + R_j + `close_next` at the new positions, and the
    /// walls. Each segment of the pass (~8 × `trail` particles, one task) tests a candidate
    /// once both of its particles have moved, trailing its progress by `trail` particles, so
    /// the positions are read while still in the caches; pairs whose partner lies beyond the
    /// segment are tested after the pass. The list is the same for any number of segments.
    fn state_pass(&mut self, dt: f64, phi: f64, theta: f64, close_next: Option<f64>) {
        let n = self.len();
        let fs = &mut self.cache.fast;
        let (dom, g) = (&self.domain, self.params.gravity);
        let st = &mut self.state;
        let (pos, vel, m) = (&mut st.position, &mut st.velocity, &st.mass);
        let (local, v_end, r_end, cand, rsum, trail) = (&fs.local, &fs.v_end, &fs.r_end, &fs.cand, &fs.cand_rsum, fs.trail);
        let f0 = if self.forces.gravity_only() { None } else { Some(&self.cache.f0[..]) };
        // without forces v_free = v + Δt/m (0·0 + 1·0) = v + 0 exactly (for g = +0 bits)
        let free = f0.is_none() && g.iter().all(|x| x.to_bits() == 0);
        let gravity = g != [0.0; 3];
        // the terms booked apart: their force is the same at every iterate (the general
        // pipeline's work with F_new = F_start)
        let nbk = self.forces.booked().len();
        let b0 = &self.cache.booked0;
        let forces: [(&[Vec3], &[Vec3]); MAX_BOOKED] =
            std::array::from_fn(|q| if q < nbk { (&b0[q][..], &b0[q][..]) } else { (&[][..], &[][..]) });
        let update = |k: usize, rs: &mut [Vec3], vs: &mut [Vec3]| -> BlockSums {
            // (a copy in registers: through the reference the box was loaded anew for every
            // particle, as the writes through `rs` might alias it)
            let dom = *dom;
            let mut o = BlockSums::default();
            for (t, (rp, vp)) in rs.iter_mut().zip(vs.iter_mut()).enumerate() {
                let i = k * BLOCK + t;
                let (r, v) = (*rp, *vp);
                let l = local[i];
                let (vn, ri) = if l != NONE {
                    (v_end[l as usize], r_end[l as usize])
                } else if free && theta == 1.0 {
                    // v' = (v + 0) + 0/m = v + 0; r' = r + Δt (1·v' + 0·v) = r + Δt v' since
                    // v' is never −0
                    let vn = [v[0] + 0.0, v[1] + 0.0, v[2] + 0.0];
                    (vn, [r[0] + dt * vn[0], r[1] + dt * vn[1], r[2] + dt * vn[2]])
                } else {
                    // + 0.0 without a contact: the general pipeline adds 0/m (and −0 + 0 = +0)
                    let vf = if free { [v[0] + 0.0, v[1] + 0.0, v[2] + 0.0] } else { v_free(v, m[i], force(f0, m, g, i), dt, phi) };
                    let vn = [vf[0] + 0.0, vf[1] + 0.0, vf[2] + 0.0];
                    (vn, moved(r, vn, v, dt, theta))
                };
                // (NaN cannot reach here: contact particles were checked, the others stay finite)
                o.add((m[i], g, gravity), (r, ri), (v, vn), &forces[..nbk], i, (dt, phi));
                *rp = dom.wrap(ri);
                *vp = vn;
            }
            o
        };
        let nb = n.div_ceil(BLOCK);
        // Segments of whole blocks, one task each, in parallel above 8,192 particles
        // (measured with the step loop on a pool worker: 15,625 particles, 2 threads, 8.05 →
        // 5.45 ns per particle-step; before that, from the Python thread, a second thread lost
        // below ~40,000), long against the index span of a pair (~ a plane of the cells the
        // particles were ordered by) so that few pairs cross into the next one.
        // Guided: each segment takes 1/(2 × threads) of the blocks left, at most ~8 × trail
        // particles and at least one block, so the pass ends on segments of one block (one
        // thread ran up to half a segment of 5 blocks alone at the end: perf on the 125,000
        // gas, 2 threads, showed the other spinning ~60 µs per step).
        let most = (8 * fs.trail).div_ceil(BLOCK).max(1);
        let share = 2 * par::threads();
        fs.seg_blocks.clear();
        if par::worth(n) {
            let mut left = nb;
            while left > 0 {
                let b = left.div_ceil(share).min(most);
                fs.seg_blocks.push(b);
                left -= b;
            }
        } else {
            fs.seg_blocks.push(nb.max(1));
        }
        let nseg = fs.seg_blocks.len();
        // (one task per segment: in parallel whenever there are several)
        let seg_work = if nseg > 1 { usize::MAX } else { 0 };
        let blocks = &mut self.cache.blocks;
        blocks.resize(nb, BlockSums::default());
        fs.seg_lists.resize(nseg, (Vec::new(), Vec::new()));
        fs.seg_lists.truncate(nseg);
        {
            let (mut pr, mut vr, mut br) = (&mut pos[..], &mut vel[..], &mut blocks[..]);
            let mut segs = Vec::with_capacity(nseg);
            let mut first = 0;
            for (lists, &blocks) in fs.seg_lists.iter_mut().zip(&fs.seg_blocks) {
                let blocks = blocks.min(br.len());
                let len = (blocks * BLOCK).min(pr.len());
                let (p, p_rest) = std::mem::take(&mut pr).split_at_mut(len);
                let (v, v_rest) = std::mem::take(&mut vr).split_at_mut(len);
                let (b, b_rest) = std::mem::take(&mut br).split_at_mut(blocks);
                (pr, vr, br) = (p_rest, v_rest, b_rest);
                segs.push((first * BLOCK, p, v, b, lists));
                first += blocks;
            }
            par::update_blocks(&mut segs, seg_work, |_, (start, rs, vs, bo, (kept, deferred))| {
                let (start, len) = (*start, rs.len());
                kept.clear();
                deferred.clear();
                let (mut c, c_end) = match close_next {
                    Some(_) => (cand.partition_point(|p| (p.0 as usize) < start), cand.partition_point(|p| (p.0 as usize) < start + len)),
                    None => (0, 0),
                };
                let close = close_next.unwrap_or(0.0);
                for (bk, o) in bo.iter_mut().enumerate() {
                    let (lo, hi) = (bk * BLOCK, ((bk + 1) * BLOCK).min(len));
                    *o = update(start / BLOCK + bk, &mut rs[lo..hi], &mut vs[lo..hi]);
                    // the candidates of particles `trail` behind the moved ones (all at the end)
                    let upto = if hi == len { start + len } else { (start + hi).saturating_sub(trail) };
                    c = filter_run(&cand[..c_end], rsum, c, upto, (rs, vs), start, start + hi, dom, (close, free), kept, deferred);
                }
            });
        }
        if let Some(close) = close_next {
            // the pairs that reach beyond their segment, now that every particle has moved
            let (pos, vel) = (&*pos, &*vel);
            par::update_blocks(&mut fs.seg_lists, seg_work, |_, (kept, deferred)| {
                for &c in deferred.iter() {
                    let (i, j) = cand[c as usize];
                    let (iu, ju) = (i as usize, j as usize);
                    if keep(dom, pos[iu], pos[ju], vel[iu], vel[ju], rsum[c as usize], close, free) {
                        kept.push((i, j));
                    }
                }
            });
            fs.near.clear();
            let mut late = false;
            for (kept, deferred) in &fs.seg_lists {
                fs.near.extend_from_slice(kept);
                late |= !deferred.is_empty();
            }
            if late {
                fs.near.sort_unstable();
            }
            fs.near_close = close;
        }
    }
}
