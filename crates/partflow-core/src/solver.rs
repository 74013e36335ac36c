//! The contact sub-problem of one step: the candidate contacts, the per-particle contact rows,
//! the impulse sums, and the sweeps that converge the impulses (one projected-Jacobi sweep
//! over every contact, then Gauss–Seidel sweeps over the coupled ones).
//!
//! Particle indices here are those of the arrays handed in (`mass`, `v_free`): the general
//! pipeline passes the whole state, the explicit fast path a compact copy of only the
//! particles that are in a contact this step. The results do not depend on the numbering:
//! every sum runs over a particle's contacts in contact order.
use crate::contact::Contact;
use crate::integrate::v_end;
use crate::law::LawTable;
use crate::par::{self, Shared};
use crate::{norm, sub, Vec3};

/// Contacts a colour needs before its Gauss–Seidel updates run in parallel pieces.
pub(crate) static PARALLEL_COLOUR_MIN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(4096);

/// When a contact's impulse has converged: its last change is at most `rel` of itself, or
/// changes the pair's relative velocity by at most `vel` [length/time].
#[derive(Debug, Clone, Copy)]
pub(crate) struct SweepTol {
    pub rel: f64,
    pub vel: f64,
}

/// `Solver::colour_of` of a contact that is not coupled.
const NO_COLOUR: u8 = u8::MAX;

/// The laws the contacts index (and γ).
pub(crate) type Law = LawTable;

/// Contacts and the scratch of their solution; kept between steps (no allocation once warm).
#[derive(Debug, Clone, Default)]
pub(crate) struct Solver {
    /// Candidate contacts, sorted by (i, j).
    pub contacts: Vec<Contact>,
    /// `pc_list[pc_start[i]..pc_start[i + 1]]`: the contacts of particle i, as
    /// `index << 1 | is_second`, in contact order.
    pub pc_start: Vec<u32>,
    pub pc_list: Vec<u32>,
    /// Active contacts per particle.
    pub kcount: Vec<u32>,
    /// Active contacts with a particle in more than one contact.
    pub coupled: Vec<u32>,
    /// Particles of the coupled contacts (sorted, unique).
    pub touched: Vec<u32>,
    /// The coupled contacts by colour (`by_colour[colour_start[c]..colour_start[c + 1]]`,
    /// ascending): no two contacts of a colour share a particle, so a colour's updates are
    /// independent and may run in any order, on any number of threads.
    by_colour: Vec<u32>,
    colour_start: Vec<u32>,
    /// Colours taken at each particle (bit c), while colouring.
    taken: Vec<u64>,
    colour: Vec<u8>,
    /// This sweep's contacts by colour (`work[work_start[c]..work_start[c + 1]]`): the
    /// coupled contacts of the particles whose impulses changed in the last sweep.
    work: Vec<u32>,
    work_start: Vec<u32>,
    /// Colour of each contact while it is coupled (`NO_COLOUR` otherwise), and whether it is
    /// already in the next sweep's work.
    colour_of: Vec<u8>,
    queued: Vec<bool>,
    sub_work: Vec<u32>,
    /// The particles marked in `next_dirty` during a sweep.
    marked: Vec<u32>,
    ones: Vec<u32>,
    next_dirty: Vec<bool>,
    sub_imp: Vec<(Vec3, Vec3)>,
    /// End-of-step velocity without impulses, per particle [length/time].
    pub v_free: Vec<Vec3>,
    /// Σ of the contact impulses on each particle [mass·length/time].
    pub imp: Vec<Vec3>,
    /// Σ of the resting contacts' impulses on each particle.
    pub imp_rest: Vec<Vec3>,
    /// Whether the last solve stopped at its sweep cap with impulses still changing.
    pub capped: bool,
}

impl Solver {
    /// Builds the per-particle contact rows for `n` particles and sizes the scratch.
    pub fn index(&mut self, n: usize) {
        let cs = &self.contacts;
        let entries = || {
            cs.iter().enumerate().flat_map(|(k, c)| {
                std::iter::once((c.i as usize, (k as u32) << 1)).chain((!c.is_wall()).then_some((c.j as usize, ((k as u32) << 1) | 1)))
            })
        };
        crate::neighbor::group_by_key(n, entries, &mut self.pc_start, &mut self.pc_list);
        self.kcount.resize(n, 0);
        // Gauss-Seidel sweeps need no relaxation: k = 1 for everyone
        self.ones.resize(n, 1);
        self.next_dirty.resize(n, false);
        for b in [&mut self.v_free, &mut self.imp, &mut self.imp_rest] {
            b.resize(n, [0.0; 3]);
        }
    }

    /// Bytes of the private scratch (capacities).
    pub fn scratch_bytes(&self) -> usize {
        4 * self.ones.capacity()
            + self.next_dirty.capacity()
            + 48 * self.sub_imp.capacity()
            + 5 * self.work.capacity()
            + self.colour_of.capacity()
            + self.queued.capacity()
    }

    /// `imp[i]` = Σ of the current contact impulses on i, in the fixed contact order.
    pub fn sum_impulses(&mut self) {
        let (cs, st, list) = (&self.contacts, &self.pc_start, &self.pc_list);
        let n = self.pc_start.len().saturating_sub(1);
        self.sub_imp.resize(n, ([0.0; 3], [0.0; 3]));
        par::fill(&mut self.sub_imp, |i| impulse_sums(cs, st, list, i));
        for i in 0..n {
            (self.imp[i], self.imp_rest[i]) = self.sub_imp[i];
        }
    }

    /// One fixed-point iteration's contact solve for the current `v_free`: activation, one
    /// Jacobi sweep (relaxed by 1/k), then Gauss–Seidel sweeps over the coupled contacts until
    /// no impulse changes by more than `thr` of itself (at most `max_sweeps` sweeps in all).
    /// `first` marks the step's first iteration, whose first sweep decides impact or resting
    /// for the rest of the step. Leaves `imp`/`imp_rest` summed; returns the sweeps done.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(&mut self, m: &[f64], dt: f64, theta: f64, law: &Law, tol: SweepTol, max_sweeps: u32, first: bool) -> u32 {
        let activated = self.update_contacts(m, dt, theta, law, first);
        self.sum_impulses();
        let mut sweeps = 1;
        self.capped = false;
        if first {
            par::update(&mut self.contacts, |_, c| c.frozen = c.active);
            self.colour_of.clear();
            self.colour_of.resize(self.contacts.len(), NO_COLOUR);
            self.queued.resize(self.contacts.len(), false);
        }
        // the same active contacts as the last solve of this step: the same coupled set
        if first || activated {
            self.collect_coupled();
        }
        if !self.coupled.is_empty() {
            self.work.clone_from(&self.by_colour);
            self.work_start.clone_from(&self.colour_start);
            let mut changing = true;
            for _ in 2..=max_sweeps {
                sweeps += 1;
                changing = self.sweep_coupled(m, dt, tol, law);
                if !changing {
                    break;
                }
            }
            self.capped = changing;
            self.resum_touched();
        }
        sweeps
    }

    /// One Jacobi sweep over the contacts: activation, then the impulse update, each from the
    /// previous iterate's impulses and this iterate's smooth forces. Returns whether a contact
    /// became active (the per-particle counts are recounted then, and on the `first` solve).
    fn update_contacts(&mut self, m: &[f64], dt: f64, theta: f64, law: &Law, first: bool) -> bool {
        let (v_free, imp, imp_rest) = (&self.v_free, &self.imp, &self.imp_rest);
        let activated = std::sync::atomic::AtomicBool::new(false);
        par::update(&mut self.contacts, |_, c| {
            if !c.active {
                c.active = c.closes(pair_of(c, &|i| v_free[i]), dt, theta);
                if c.active {
                    activated.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
        });
        let activated = activated.into_inner();
        if first || activated {
            let (cs, st, list) = (&self.contacts, &self.pc_start, &self.pc_list);
            par::fill(&mut self.kcount, |i| {
                list[st[i] as usize..st[i + 1] as usize].iter().filter(|&&e| cs[(e >> 1) as usize].active).count() as u32
            });
        }
        let kc = &self.kcount;
        par::update(&mut self.contacts, |_, c| {
            if c.active {
                update_one(c, m, v_free, |i| imp[i], |i| imp_rest[i], kc, dt, law);
            } else {
                c.change = 0.0;
            }
        });
        activated
    }

    /// The active contacts with a particle in more than one contact (sorted), and their
    /// particles (sorted, unique).
    fn collect_coupled(&mut self) {
        for &k in &self.coupled {
            if let Some(c) = self.colour_of.get_mut(k as usize) {
                *c = NO_COLOUR;
            }
        }
        let kc = &self.kcount;
        self.coupled.clear();
        for (k, c) in self.contacts.iter().enumerate() {
            if c.active && (kc[c.i as usize] > 1 || (!c.is_wall() && kc[c.j as usize] > 1)) {
                self.coupled.push(k as u32);
            }
        }
        self.touched.clear();
        for &k in &self.coupled {
            let c = &self.contacts[k as usize];
            self.touched.push(c.i);
            if !c.is_wall() {
                self.touched.push(c.j);
            }
        }
        self.touched.sort_unstable();
        self.touched.dedup();
        // Greedy colouring in contact order: each contact takes the lowest colour free at
        // both its particles (at most 63; the rest share colour 63, swept one by one).
        self.taken.resize(self.kcount.len(), 0);
        self.colour.clear();
        let mut counts = [0u32; 64];
        for &k in &self.coupled {
            let c = &self.contacts[k as usize];
            let (i, j) = (c.i as usize, c.j as usize);
            let used = self.taken[i] | if c.is_wall() { 0 } else { self.taken[j] };
            let col = (used.trailing_ones() as usize).min(63);
            if col < 63 {
                self.taken[i] |= 1 << col;
                if !c.is_wall() {
                    self.taken[j] |= 1 << col;
                }
            }
            self.colour.push(col as u8);
            counts[col] += 1;
        }
        for &i in &self.touched {
            self.taken[i as usize] = 0;
        }
        let ncol = counts.iter().rposition(|&x| x > 0).map_or(0, |c| c + 1);
        self.colour_start.clear();
        self.colour_start.push(0);
        for &k in &counts[..ncol] {
            let last = *self.colour_start.last().unwrap();
            self.colour_start.push(last + k);
        }
        self.by_colour.resize(self.coupled.len(), 0);
        let mut next: Vec<u32> = self.colour_start[..ncol].to_vec();
        for (t, &k) in self.coupled.iter().enumerate() {
            let col = self.colour[t] as usize;
            self.by_colour[next[col] as usize] = k;
            self.colour_of[k as usize] = col as u8;
            next[col] += 1;
        }
    }

    /// One Gauss–Seidel sweep over the coupled contacts that touch a particle whose impulse
    /// changed in the last sweep, colour by colour (each contact sees the impulses of the
    /// colours before its own; within a colour no two share a particle, so the result does
    /// not depend on the order or the thread count; colour 63, the overflow, one by one). A
    /// contact whose impulse changes by more than `thr` of itself marks its particles for the
    /// next sweep; returns whether any did.
    fn sweep_coupled(&mut self, m: &[f64], dt: f64, tol: SweepTol, law: &Law) -> bool {
        let ncol = self.colour_start.len().saturating_sub(1);
        let (contacts, imp, imp_rest, next_dirty) = (
            Shared(self.contacts.as_mut_ptr()),
            Shared(self.imp.as_mut_ptr()),
            Shared(self.imp_rest.as_mut_ptr()),
            Shared(self.next_dirty.as_mut_ptr()),
        );
        let (v_free, ones) = (&self.v_free, &self.ones);
        let (nc, np) = (self.contacts.len(), self.imp.len());
        // SAFETY (every access below): indices are in range (k < nc, particles < np); within
        // one colour each contact and each particle is touched by one update only, and the
        // colours run one after the other
        let update = |k: usize, marked: &mut Vec<u32>| {
            debug_assert!(k < nc);
            let c = unsafe { &mut *contacts.at(k) };
            let (i, j, wall) = (c.i as usize, c.j as usize, c.is_wall());
            debug_assert!(i < np && (wall || j < np));
            let (p_old, rest_old) = (c.impulse(), c.resting);
            // (read element by element: other tasks write other particles' sums meanwhile)
            update_one(c, m, v_free, |p| unsafe { *imp.at(p) }, |p| unsafe { *imp_rest.at(p) }, ones, dt, law);
            let (p_new, rest_new) = (c.impulse(), c.resting);
            if c.change > tol.rel * norm(p_new) && c.change > tol.vel * c.m_eff {
                for p in [i, j].into_iter().take(if wall { 1 } else { 2 }) {
                    let flag = unsafe { &mut *next_dirty.at(p) };
                    if !*flag {
                        *flag = true;
                        marked.push(p as u32);
                    }
                }
            }
            let dp = sub(p_new, p_old);
            let dr = sub(if rest_new { p_new } else { [0.0; 3] }, if rest_old { p_old } else { [0.0; 3] });
            unsafe {
                let (pi, ri) = (&mut *imp.at(i), &mut *imp_rest.at(i));
                for a in 0..3 {
                    pi[a] += dp[a];
                    ri[a] += dr[a];
                }
                if !wall {
                    let (pj, rj) = (&mut *imp.at(j), &mut *imp_rest.at(j));
                    for a in 0..3 {
                        pj[a] -= dp[a];
                        rj[a] -= dr[a];
                    }
                }
            }
        };
        let mut marked = std::mem::take(&mut self.marked);
        marked.clear();
        for col in 0..ncol {
            let list = &self.work[self.work_start[col] as usize..self.work_start[col + 1] as usize];
            let split = list.len() >= PARALLEL_COLOUR_MIN.load(std::sync::atomic::Ordering::Relaxed);
            if col == 63 || !split {
                list.iter().for_each(|&k| update(k as usize, &mut marked));
                continue;
            }
            // a contact update is ~50 ns: pieces of 64, in parallel only from PARALLEL_COLOUR_MIN
            // contacts (measured, a settling bed of 2,197 spheres, 2 threads against 1: with
            // colours of a few hundred contacts split, 0.8x, the start and end of each
            // colour's parallel loop outweighing its work; from 4,096, 1.0x)
            const PIECE: usize = 64;
            let mut pieces = vec![Vec::new(); list.len().div_ceil(PIECE)];
            par::update_blocks(&mut pieces, usize::MAX, |t, buf| {
                for &k in &list[t * PIECE..((t + 1) * PIECE).min(list.len())] {
                    update(k as usize, buf);
                }
            });
            for b in &pieces {
                marked.extend_from_slice(b);
            }
        }
        self.marked = marked;
        if self.marked.is_empty() {
            false
        } else {
            self.next_work();
            true
        }
    }

    /// The next sweep's work: the coupled contacts of the `marked` particles (it clears their
    /// `next_dirty`), by colour; the overflow colour in ascending order, as it is swept
    /// one by one.
    fn next_work(&mut self) {
        let ncol = self.colour_start.len() - 1;
        let mut counts = [0u32; 64];
        self.work.clear();
        for &i in &self.marked {
            let i = i as usize;
            self.next_dirty[i] = false;
            for &e in &self.pc_list[self.pc_start[i] as usize..self.pc_start[i + 1] as usize] {
                let k = (e >> 1) as usize;
                let col = self.colour_of[k];
                if col != NO_COLOUR && !self.queued[k] {
                    self.queued[k] = true;
                    counts[col as usize] += 1;
                    self.work.push(k as u32);
                }
            }
        }
        self.work_start.clear();
        self.work_start.push(0);
        for &c in &counts[..ncol] {
            let last = *self.work_start.last().unwrap();
            self.work_start.push(last + c);
        }
        let mut next: [u32; 64] = [0; 64];
        next[..ncol].copy_from_slice(&self.work_start[..ncol]);
        self.sub_work.resize(self.work.len(), 0);
        for &k in &self.work {
            self.queued[k as usize] = false;
            let col = self.colour_of[k as usize] as usize;
            self.sub_work[next[col] as usize] = k;
            next[col] += 1;
        }
        std::mem::swap(&mut self.work, &mut self.sub_work);
        if ncol == 64 {
            self.work[self.work_start[63] as usize..].sort_unstable();
        }
    }

    /// Re-sums the impulses of the touched particles exactly, in contact order.
    fn resum_touched(&mut self) {
        let (cs, st, list, touched) = (&self.contacts, &self.pc_start, &self.pc_list, &self.touched);
        self.sub_imp.resize(touched.len(), ([0.0; 3], [0.0; 3]));
        par::fill(&mut self.sub_imp, |t| impulse_sums(cs, st, list, touched[t] as usize));
        for (t, &i) in self.touched.iter().enumerate() {
            self.imp[i as usize] = self.sub_imp[t].0;
            self.imp_rest[i as usize] = self.sub_imp[t].1;
        }
    }
}

/// v_i − v_j (v_i − v_wall for a wall) of a contact, from a per-particle velocity.
#[inline]
pub(crate) fn pair_of(c: &Contact, f: &dyn Fn(usize) -> Vec3) -> Vec3 {
    if c.is_wall() {
        sub(f(c.i as usize), c.vw)
    } else {
        sub(f(c.i as usize), f(c.j as usize))
    }
}

/// Σ of the impulses on particle i, and Σ of those of its resting contacts, in contact order.
#[inline]
fn impulse_sums(cs: &[Contact], start: &[u32], list: &[u32], i: usize) -> (Vec3, Vec3) {
    let (mut s, mut r) = ([0.0; 3], [0.0; 3]);
    for &e in &list[start[i] as usize..start[i + 1] as usize] {
        let c = &cs[(e >> 1) as usize];
        let p = c.impulse();
        let sign = if e & 1 == 0 { 1.0 } else { -1.0 };
        s = [s[0] + sign * p[0], s[1] + sign * p[1], s[2] + sign * p[2]];
        if c.resting {
            r = [r[0] + sign * p[0], r[1] + sign * p[1], r[2] + sign * p[2]];
        }
    }
    (s, r)
}

/// The Jacobi update of one active contact from the previous sweep's impulses.
#[allow(clippy::too_many_arguments)]
#[inline]
fn update_one(
    c: &mut Contact,
    m: &[f64],
    v_free: &[Vec3],
    imp: impl Fn(usize) -> Vec3,
    imp_rest: impl Fn(usize) -> Vec3,
    kc: &[u32],
    dt: f64,
    law: &Law,
) {
    // (imp, imp_rest: the impulse sums of the contact's own particles)
    let vpre = |i: usize| v_end(v_free[i], imp(i), m[i]);
    let vrest = |i: usize| v_end(v_free[i], imp_rest(i), m[i]);
    let k = if c.is_wall() { kc[c.i as usize] } else { kc[c.i as usize].max(kc[c.j as usize]) };
    let old = c.impulse();
    let (dv, dvf, dvr) = (pair_of(c, &vpre), pair_of(c, &|i| v_free[i]), pair_of(c, &vrest));
    c.update(dv, dvf, dvr, dt, law.gamma, &law.laws[c.law as usize], 1.0 / k.max(1) as f64);
    c.change = norm(sub(c.impulse(), old));
}
