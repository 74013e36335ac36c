//! The contact sub-problem of one step: the candidate contacts, the per-particle contact rows,
//! the impulse sums, and the sweeps that converge the impulses (one projected-Jacobi sweep
//! over every contact, then Gauss–Seidel sweeps over the coupled ones, in slab groups that
//! run in parallel; each sweep visits only the contacts of particles the last one changed).
//!
//! Particle indices here are those of the arrays handed in (`mass`, `v_free`): the general
//! pipeline passes the whole state, the explicit fast path a compact copy of only the
//! particles that are in a contact this step. The results do not depend on the numbering:
//! every sum runs over a particle's contacts in contact order.
use crate::contact::{after_stick, Change, Contact, Spin, Target};
use crate::integrate::v_end;
use crate::law::LawTable;
use crate::par::{self, Shared};
use crate::{cross, dot, sub, Vec3};

/// Contacts a phase of a sweep needs before its groups run in parallel.
pub(crate) static PARALLEL_SWEEP_MIN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(1024);

/// When a contact's impulse has converged: its last change is at most `rel` of itself, or
/// changes the pair's relative velocity by at most `vel` [length/time] (`vel_wall` for a
/// wall's contact).
#[derive(Debug, Clone, Copy)]
pub(crate) struct SweepTol {
    pub rel: f64,
    pub vel: f64,
    pub vel_wall: f64,
}

/// `Solver::group_of` of a contact that is not coupled.
const NO_GROUP: u16 = u16::MAX;

/// Weights of the solver's per-element loops against [`par::fill`]'s few ns: a contact's
/// update ~40 ns, a particle's impulse sums over its ~6 contacts ~25 ns (so the Jacobi pass
/// and the sums of a 2,500-sphere bed run on every thread).
const UPDATE_WEIGHT: usize = 8;
const SUM_WEIGHT: usize = 4;

/// Touched particles per slab (at most [`MAX_SLABS`]; one slab below twice this).
const SLAB_PARTICLES: usize = 512;
const MAX_SLABS: usize = 64;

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
    /// `crow_list[crow_start[i]..crow_start[i + 1]]`: the coupled contacts of particle i, in
    /// contact order (what a sweep queues when i changes).
    crow_start: Vec<u32>,
    crow_list: Vec<u32>,
    /// The coupled contacts by group (`by_group[group_start[g]..group_start[g + 1]]`, in
    /// contact order); see [`Solver::group`].
    by_group: Vec<u32>,
    group_start: Vec<u32>,
    /// The groups of each phase: `phase_start[p]..phase_start[p + 1]`.
    phase_start: [usize; 5],
    /// Slab of each touched particle, while grouping.
    slab: Vec<u16>,
    /// This sweep's contacts by group (`work[work_start[g]..work_start[g + 1]]`): the
    /// coupled contacts of the particles whose impulses changed in the last sweep.
    work: Vec<u32>,
    work_start: Vec<u32>,
    /// Group of each contact while it is coupled (`NO_GROUP` otherwise), and whether it is
    /// already in the next sweep's work.
    group_of: Vec<u16>,
    queued: Vec<bool>,
    /// The next sweep's work of each group, while it is gathered.
    sub_work: Vec<Vec<u32>>,
    /// The particles marked in the last sweep, in update order.
    marked: Vec<u32>,
    /// Per group, the particles its updates marked in `next_dirty` during a sweep.
    marks: Vec<Vec<u32>>,
    next_dirty: Vec<bool>,
    sub_imp: Vec<(Vec3, Vec3, Vec3)>,
    /// Per contact, the part of its update this solve's smooth forces fix.
    targets: Vec<Target>,
    /// 1/m per particle, for this step's solves [1/mass].
    inv_m: Vec<f64>,
    /// End-of-step velocity without impulses, per particle [length/time].
    pub v_free: Vec<Vec3>,
    /// Σ of the contact impulses on each particle [mass·length/time].
    pub imp: Vec<Vec3>,
    /// Σ of the resting contacts' impulses on each particle.
    pub imp_rest: Vec<Vec3>,
    /// Whether the spheres rotate: then `w_free`, `inv_i` and `aimp` hold one entry per
    /// particle (else they are empty).
    pub rotation: bool,
    /// Angular velocity at the end of the step without impulses (the start's: no smooth
    /// force has a torque), per particle [rad/s].
    pub w_free: Vec<Vec3>,
    /// 1/I per particle [1/(kg m²)].
    pub inv_i: Vec<f64>,
    /// Σ of the contact angular impulses on each particle [N m s].
    pub aimp: Vec<Vec3>,
    /// Whether the last solve stopped at its sweep cap with impulses still changing.
    pub capped: bool,
    /// Contact updates of the Gauss–Seidel sweeps so far (their work: what a sweep costs).
    pub updates: u64,
    /// The free velocities of the last solve [length/time].
    v_last: Vec<Vec3>,
    /// Whether an active contact of this solve decides resting at each update (one that
    /// became active after the step's first solve).
    unfrozen: bool,
    /// Per particle, whether a contact of it changed since its sums were last summed exactly
    /// (set by the updates; the particles so marked, in index order, in `stale_list`).
    stale: Flags,
    stale_list: Vec<u32>,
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
        self.next_dirty.resize(n, false);
        self.stale.0.resize_with(n, Default::default);
        for b in [&mut self.v_free, &mut self.imp, &mut self.imp_rest] {
            b.resize(n, [0.0; 3]);
        }
        let nr = if self.rotation { n } else { 0 };
        for b in [&mut self.w_free, &mut self.aimp] {
            b.resize(nr, [0.0; 3]);
        }
        self.inv_i.resize(nr, 0.0);
    }

    /// With rotation on, takes each solver particle `l`'s start angular velocity and 1/I from
    /// particle `particle(l)` of `st` (both schedules: the whole state, or the fast path's
    /// compact copy).
    pub(crate) fn load_spins(&mut self, st: &crate::state::State, particle: impl Fn(usize) -> usize + Sync) {
        if self.rotation {
            par::fill(&mut self.w_free, |l| st.angular_velocity[particle(l)]);
            par::fill(&mut self.inv_i, |l| 1.0 / st.inertia(particle(l)));
        }
    }

    /// ω at the end of the step of particle `i` with the current angular impulse sums.
    #[inline(always)]
    pub fn w_end(&self, i: usize) -> Vec3 {
        v_end(self.w_free[i], self.aimp[i], self.inv_i[i])
    }

    /// The contacts still changing when the last solve stopped at its cap (empty otherwise).
    pub fn unsettled(&self) -> &[u32] {
        if self.capped {
            &self.work
        } else {
            &[]
        }
    }

    /// Bytes of the private scratch (capacities).
    pub fn scratch_bytes(&self) -> usize {
        std::mem::size_of::<Target>() * self.targets.capacity()
            + self.next_dirty.capacity()
            + 72 * self.sub_imp.capacity()
            + 4 * (self.work.capacity()
                + self.sub_work.iter().map(Vec::capacity).sum::<usize>()
                + self.by_group.capacity()
                + self.marked.capacity())
            + 4 * (self.crow_start.capacity() + self.crow_list.capacity())
            + self.stale.0.capacity()
            + 4 * self.stale_list.capacity()
            + 2 * (self.group_of.capacity() + self.slab.capacity())
            + self.queued.capacity()
            + 8 * self.inv_m.capacity()
            + 24 * self.v_last.capacity()
    }

    /// `imp[i]` = Σ of the current contact impulses on i, in the fixed contact order.
    pub fn sum_impulses(&mut self) {
        let n = self.pc_start.len().saturating_sub(1);
        sums_into(&mut self.sub_imp, n, self.rotation, (&self.contacts, &self.pc_start, &self.pc_list), |i| i);
        for i in 0..n {
            (self.imp[i], self.imp_rest[i]) = (self.sub_imp[i].0, self.sub_imp[i].1);
        }
        if self.rotation {
            for i in 0..n {
                self.aimp[i] = self.sub_imp[i].2;
            }
        }
    }

    /// One fixed-point iteration's contact solve for the current `v_free`: activation, one
    /// Jacobi sweep (relaxed by 1/k), then Gauss–Seidel sweeps over the coupled contacts until
    /// every contact meets `tol` (at most `max_sweeps` sweeps in all; `pos`: the particles'
    /// positions, for the slab groups). A later solve of the step solves again only around
    /// the particles [`mark_moved`](Solver::mark_moved) marks.
    /// `first` marks the step's first iteration, whose first sweep decides impact or resting
    /// for the rest of the step. Expects `imp`/`imp_rest` summed ([`sum_impulses`] after the
    /// step's contacts were built) and leaves them summed; returns the sweeps done.
    ///
    /// [`sum_impulses`]: Solver::sum_impulses
    #[allow(clippy::too_many_arguments)]
    pub fn solve(&mut self, m: &[f64], pos: &[Vec3], dt: f64, theta: f64, law: &Law, tol: SweepTol, max_sweeps: u32, first: bool) -> u32 {
        if first {
            // (the masses are those of the whole step)
            self.inv_m.resize(m.len(), 0.0);
            par::fill(&mut self.inv_m, |i| 1.0 / m[i]);
        }
        let activated = self.activate(dt, theta);
        // (contacts stay active for the step; those activated after its first solve decide
        // resting at every update)
        self.unfrozen = !first && (self.unfrozen || activated);
        if !first {
            // (the tighter floor: a particle of a wall contact moved by more than it)
            self.mark_moved(tol.vel_wall.min(tol.vel));
        }
        self.jacobi(dt, law, first || activated, !first);
        if first {
            par::update(&mut self.contacts, |_, c| c.frozen = c.active);
        }
        // (the caller summed the step's candidates before its first solve)
        self.resum_stale();
        let mut sweeps = 1;
        self.capped = false;
        if first {
            self.group_of.clear();
            self.group_of.resize(self.contacts.len(), NO_GROUP);
            self.queued.resize(self.contacts.len(), false);
        }
        // the same active contacts as the last solve of this step: the same coupled set
        if first || activated {
            self.collect_coupled(pos);
        }
        if !self.coupled.is_empty() {
            // the first solve sweeps every coupled contact; a later one of the same step
            // starts from the contacts of the particles `mark_moved` marked
            let mut changing = first || !self.marked.is_empty();
            if first {
                self.work.clone_from(&self.by_group);
                self.work_start.clone_from(&self.group_start);
            } else if changing {
                self.next_work();
            }
            while changing && sweeps < max_sweeps {
                sweeps += 1;
                changing = if self.rotation { self.sweep_coupled::<true>(dt, tol, law) } else { self.sweep_coupled::<false>(dt, tol, law) };
            }
            self.capped = changing;
            self.resum_stale();
        }
        for &i in &self.marked {
            self.next_dirty[i as usize] = false;
        }
        self.marked.clear();
        self.v_last.clone_from(&self.v_free);
        sweeps
    }

    /// Marks, for a later solve of the step, the particles around which it must solve again:
    /// those whose free velocity moved by more than half the sweeps' velocity floor `vel`
    /// since the last solve (a pair of unmarked particles changed its relative free velocity
    /// by less than the floor: its contact is as converged as the sweeps leave it), those of
    /// contacts activated after the step's first solve, and those of the contacts the last
    /// solve left unsettled at its cap. Re-solving everything instead turned the sweeps' own
    /// tolerance into noise between iterates, on which the fixed point stalled (settled
    /// cohesive bed: K up to 10 and rejected steps).
    fn mark_moved(&mut self, vel: f64) {
        let (dirty, marked) = (&mut self.next_dirty, &mut self.marked);
        let mut mark = |p: u32| {
            if !dirty[p as usize] {
                dirty[p as usize] = true;
                marked.push(p);
            }
        };
        let floor = 0.25 * vel * vel;
        for (i, (v, w)) in self.v_free.iter().zip(&self.v_last).enumerate() {
            let d = sub(*v, *w);
            if dot(d, d) > floor {
                mark(i as u32);
            }
        }
        let cs = &self.contacts;
        let mut pair = |c: &Contact| {
            mark(c.i);
            if !c.is_wall() {
                mark(c.j);
            }
        };
        if self.unfrozen {
            cs.iter().filter(|c| c.active && !c.frozen).for_each(&mut pair);
        }
        if self.capped {
            self.work.iter().for_each(|&k| pair(&cs[k as usize]));
        }
    }

    /// Activates the contacts whose gap closes within the step under this iterate's free
    /// velocities; returns whether one did.
    fn activate(&mut self, dt: f64, theta: f64) -> bool {
        let v_free = &self.v_free;
        let activated = std::sync::atomic::AtomicBool::new(false);
        par::update(&mut self.contacts, |_, c| {
            if !c.active {
                c.active = c.closes(pair_of(c, &|i| v_free[i]), dt, theta);
                if c.active {
                    activated.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
        });
        activated.into_inner()
    }

    /// One Jacobi sweep over the active contacts, each from the previous iterate's impulses
    /// and this iterate's smooth forces (the per-particle counts recounted first when
    /// `recount`). With `only_marked`, a coupled contact neither of whose particles is
    /// marked keeps its impulse (see [`Solver::mark_moved`]); every contact's target is
    /// computed anew.
    fn jacobi(&mut self, dt: f64, law: &Law, recount: bool, only_marked: bool) {
        if recount {
            let (cs, st, list) = (&self.contacts, &self.pc_start, &self.pc_list);
            par::fill(&mut self.kcount, |i| {
                list[st[i] as usize..st[i + 1] as usize].iter().filter(|&&e| cs[(e >> 1) as usize].active).count() as u32
            });
        }
        let (v_free, imp, imp_rest, inv_m) = (&self.v_free, &self.imp, &self.imp_rest, &self.inv_m);
        let (kc, dirty, stale) = (&self.kcount, &self.next_dirty, &self.stale);
        let rot = self.rotation.then_some((&self.w_free[..], &self.inv_i[..]));
        let aimp = &self.aimp;
        let after = after_stick(dt, law.gamma);
        self.targets.resize(self.contacts.len(), Target::default());
        let targets = Shared(self.targets.as_mut_ptr());
        par::update_heavy(&mut self.contacts, UPDATE_WEIGHT, |k, c| {
            if c.active {
                // SAFETY: one task per contact k, and k < contacts.len() = targets.len()
                let t = unsafe { &mut *targets.at(k) };
                let mut free = pair_of(c, &|i| v_free[i]);
                if let Some((w_free, _)) = rot {
                    // (no smooth torque: the free angular velocity is the start's)
                    free =
                        crate::add(free, c.spin_velocity(w_free[c.i as usize], if c.is_wall() { [0.0; 3] } else { w_free[c.j as usize] }));
                }
                *t = c.target(free, dt, law.gamma, &law.laws[c.law as usize]);
                let n = if c.is_wall() { kc[c.i as usize] } else { kc[c.i as usize].max(kc[c.j as usize]) };
                if only_marked && n > 1 && !dirty[c.i as usize] && (c.is_wall() || !dirty[c.j as usize]) {
                    c.change = 0.0;
                } else {
                    update_one(c, t, (inv_m, v_free), |i| imp[i], |i| imp_rest[i], (rot, |i| aimp[i]), 1.0 / n.max(1) as f64, after, law);
                    mark_stale(stale, c.i as usize, (!c.is_wall()).then_some(c.j as usize));
                }
            }
            // (an inactive contact is left alone: never updated, its `change` is still the
            // scan's 0, and writing it reached into a cache line of each of the general
            // pipeline's many inactive candidates at every solve)
        });
    }

    /// The active contacts with a particle in more than one contact (sorted), and their
    /// particles (sorted, unique), then their [groups](Solver::group).
    fn collect_coupled(&mut self, pos: &[Vec3]) {
        for &k in &self.coupled {
            if let Some(g) = self.group_of.get_mut(k as usize) {
                *g = NO_GROUP;
            }
        }
        let kc = &self.kcount;
        self.coupled.clear();
        for (k, c) in self.contacts.iter().enumerate() {
            if c.active && (kc[c.i as usize] > 1 || (!c.is_wall() && kc[c.j as usize] > 1)) {
                self.coupled.push(k as u32);
            }
        }
        let (cs, coupled) = (&self.contacts, &self.coupled);
        crate::neighbor::group_by_key(
            self.kcount.len(),
            || {
                coupled.iter().flat_map(|&k| {
                    let c = &cs[k as usize];
                    std::iter::once((c.i as usize, k)).chain((!c.is_wall()).then_some((c.j as usize, k)))
                })
            },
            &mut self.crow_start,
            &mut self.crow_list,
        );
        let st = &self.crow_start;
        self.touched.clear();
        self.touched.extend((0..st.len() - 1).filter(|&i| st[i + 1] > st[i]).map(|i| i as u32));
        self.group(pos);
    }

    /// Splits the coupled contacts into groups swept one after the other within a group (in
    /// contact order) and in parallel across the groups of a phase. The touched particles are
    /// cut into B slabs of about equal counts across the widest axis of their extent
    /// (B from their count only, never from the threads: the result is the same on any
    /// number). Phase 0: the contacts within each slab; phase 1: those across boundaries
    /// 0|1, 2|3, …; phase 2: across 1|2, 3|4, …; phase 3 (one group): any contact spanning
    /// more than one boundary. No two groups of a phase share a particle.
    fn group(&mut self, pos: &[Vec3]) {
        let nslab = (self.touched.len() / SLAB_PARTICLES).clamp(1, MAX_SLABS);
        self.slab.resize(self.kcount.len(), 0);
        if nslab > 1 {
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for &i in &self.touched {
                let r = pos[i as usize];
                for a in 0..3 {
                    lo[a] = lo[a].min(r[a]);
                    hi[a] = hi[a].max(r[a]);
                }
            }
            let axis = (0..3).fold(0, |b, a| if hi[a] - lo[a] > hi[b] - lo[b] { a } else { b });
            // equal counts from a histogram of 16 bins per slab
            let nbin = 16 * nslab;
            let w = (hi[axis] - lo[axis]).max(f64::MIN_POSITIVE) / nbin as f64;
            let bin = |i: u32| (((pos[i as usize][axis] - lo[axis]) / w) as usize).min(nbin - 1);
            let mut count = vec![0usize; nbin];
            for &i in &self.touched {
                count[bin(i)] += 1;
            }
            let (mut slab_of_bin, mut seen) = (vec![0u16; nbin], 0usize);
            for b in 0..nbin {
                slab_of_bin[b] = ((seen * nslab) / self.touched.len()).min(nslab - 1) as u16;
                seen += count[b];
            }
            for &i in &self.touched {
                self.slab[i as usize] = slab_of_bin[bin(i)];
            }
        } else {
            for &i in &self.touched {
                self.slab[i as usize] = 0;
            }
        }
        let (even, odd) = (nslab / 2, (nslab - 1) / 2);
        self.phase_start = [0, nslab, nslab + even, nslab + even + odd, nslab + even + odd + 1];
        let ngroup = self.phase_start[4];
        for &k in &self.coupled {
            let c = &self.contacts[k as usize];
            let si = self.slab[c.i as usize] as usize;
            let sj = if c.is_wall() { si } else { self.slab[c.j as usize] as usize };
            let g = match si.abs_diff(sj) {
                0 => si,
                1 if si.min(sj) % 2 == 0 => nslab + si.min(sj) / 2,
                1 => nslab + even + si.min(sj) / 2,
                _ => ngroup - 1,
            };
            self.group_of[k as usize] = g as u16;
        }
        let (coupled, group_of) = (&self.coupled, &self.group_of);
        crate::neighbor::group_by_key(
            ngroup,
            || coupled.iter().map(|&k| (group_of[k as usize] as usize, k)),
            &mut self.group_start,
            &mut self.by_group,
        );
    }

    /// One Gauss–Seidel sweep over this sweep's work, phase by phase (each contact sees
    /// every update before it in its group and in the phases before; the groups of a phase
    /// share no particle, so the result does not depend on the thread count). A contact that
    /// has not converged ([`SweepTol`]) marks its particles for the next sweep; returns
    /// whether any did.
    fn sweep_coupled<const ROT: bool>(&mut self, dt: f64, tol: SweepTol, law: &Law) -> bool {
        self.updates += self.work.len() as u64;
        let (contacts, imp, imp_rest, next_dirty, aimp) = (
            Shared(self.contacts.as_mut_ptr()),
            Shared(self.imp.as_mut_ptr()),
            Shared(self.imp_rest.as_mut_ptr()),
            Shared(self.next_dirty.as_mut_ptr()),
            Shared(self.aimp.as_mut_ptr()),
        );
        let (nc, np) = (self.contacts.len(), self.imp.len());
        // (every per-particle slice cut to np and the targets to nc: with the checks at the
        // top of an update, the compiler drops the bounds checks of its reads)
        let (v_free, targets, inv_m, stale) = (&self.v_free[..np], &self.targets[..nc], &self.inv_m[..np], &self.stale);
        // (one copy of the sweep per case: the rotation's branches resolved at compile time)
        let rot = if ROT { Some((&self.w_free[..np], &self.inv_i[..np])) } else { None };
        let unfrozen = self.unfrozen;
        let after = after_stick(dt, law.gamma);
        // SAFETY (every access below): indices are in range (k < nc, particles < np: checked
        // at the top of each update); the groups of a phase share no contact and no particle,
        // and the phases run one after the other
        let update = |k: usize, marked: &mut Vec<u32>| {
            assert!(k < nc);
            let c = unsafe { &mut *contacts.at(k) };
            let (i, j, wall) = (c.i as usize, c.j as usize, c.is_wall());
            assert!(i < np && (wall || j < np));
            let (p_old, rest_old) = (c.impulse(), c.resting);
            // (read element by element: other tasks write other particles' sums meanwhile)
            let change = update_one(
                c,
                &targets[k],
                (inv_m, v_free),
                |p| unsafe { *imp.at(p) },
                |p| unsafe { *imp_rest.at(p) },
                (rot, |p| unsafe { *aimp.at(p) }),
                1.0,
                after,
                law,
            );
            let (p_new, rest_new) = (c.impulse(), c.resting);
            mark_stale(stale, i, (!wall).then_some(j));
            // (squared: |Δp| > rel |p| and |Δp| > vel m_eff)
            if c.change > tol.rel * tol.rel * dot(p_new, p_new)
                && c.change > ((if wall { tol.vel_wall } else { tol.vel }) * c.m_eff).powi(2)
            {
                for p in [i, j].into_iter().take(if wall { 1 } else { 2 }) {
                    let flag = unsafe { &mut *next_dirty.at(p) };
                    if !*flag {
                        *flag = true;
                        marked.push(p as u32);
                    }
                }
            }
            // the change on i, and its opposite on j
            let apply = |sums: &Shared<Vec3>, d: Vec3| unsafe {
                let si = &mut *sums.at(i);
                for a in 0..3 {
                    si[a] += d[a];
                }
                if !wall {
                    let sj = &mut *sums.at(j);
                    for a in 0..3 {
                        sj[a] -= d[a];
                    }
                }
            };
            apply(&imp, sub(p_new, p_old));
            if ROT {
                // the change of the angular impulses (see `angular`: ρ n × f_t on both ends,
                // ±M), from the changes of f_t and M (ρ read before the writes: through raw
                // pointers, which might alias the contact, they would make it a reload)
                let (t, dm, rho) = (cross(c.n, change.ft), change.mr, c.rho);
                let si = unsafe { &mut *aimp.at(i) };
                for a in 0..3 {
                    si[a] += rho[0] * t[a] + dm[a];
                }
                if !wall {
                    let sj = unsafe { &mut *aimp.at(j) };
                    for a in 0..3 {
                        sj[a] += rho[1] * t[a] - dm[a];
                    }
                }
            }
            // (only a contact whose resting is not frozen reads the resting sums; they are
            // summed exactly after the sweeps)
            if unfrozen {
                apply(&imp_rest, sub(if rest_new { p_new } else { [0.0; 3] }, if rest_old { p_old } else { [0.0; 3] }));
            }
        };
        let ngroup = self.phase_start[4];
        let mut marks = std::mem::take(&mut self.marks);
        marks.resize_with(ngroup, Vec::new);
        let (work, ws) = (&self.work, &self.work_start);
        let min = PARALLEL_SWEEP_MIN.load(std::sync::atomic::Ordering::Relaxed);
        for ph in 0..4 {
            let (g0, g1) = (self.phase_start[ph], self.phase_start[ph + 1]);
            let size = (ws[g1] - ws[g0]) as usize;
            if size == 0 {
                continue;
            }
            // a contact update is ~25 ns; a phase's parallel loop costs a few microseconds
            // to start and end. One task per thread, each a run of neighbouring groups of
            // about equal work: the same thread tends to take the same run every sweep, so
            // its slabs stay in its caches (one task per group, claimed in any order, moved
            // them between the cores)
            let mut nt = if g1 - g0 > 1 && size >= min { par::threads().min(g1 - g0).min(64) } else { 1 };
            let mut cuts = [g1; 65];
            cuts[0] = g0;
            for r in 1..nt {
                let target = ws[g0] + (size * r / nt) as u32;
                cuts[r] = (g0 + ws[g0..g1].partition_point(|&w| w < target)).clamp(cuts[r - 1], g1);
            }
            // a run much heavier than its share (the work of a sweep gathers where the bed
            // moves) would keep the others waiting: then one thread does it all
            let heaviest = (0..nt).map(|r| (ws[cuts[r + 1]] - ws[cuts[r]]) as usize).max().unwrap_or(0);
            if heaviest * 4 > size * 3 {
                (nt, cuts[1]) = (1, g1);
            }
            let bufs = Shared(marks.as_mut_ptr());
            let mut tasks = vec![(); nt];
            par::update_blocks(&mut tasks, if nt > 1 { usize::MAX } else { 0 }, |r, _| {
                for g in cuts[r]..cuts[r + 1] {
                    // SAFETY: the runs of groups are disjoint, so each buffer has one task
                    let buf = unsafe { &mut *bufs.at(g) };
                    buf.clear();
                    for &k in &work[ws[g] as usize..ws[g + 1] as usize] {
                        update(k as usize, buf);
                    }
                }
            });
            for b in &marks[g0..g1] {
                self.marked.extend_from_slice(b);
            }
        }
        self.marks = marks;
        if self.marked.is_empty() {
            false
        } else {
            self.next_work();
            true
        }
    }

    /// The next sweep's work: the coupled contacts of the `marked` particles (it clears
    /// them and their `next_dirty`), by group, in the order they were marked.
    fn next_work(&mut self) {
        let ngroup = self.phase_start[4];
        let by = &mut self.sub_work;
        by.resize_with(ngroup, Vec::new);
        by.iter_mut().for_each(Vec::clear);
        for &i in &self.marked {
            let i = i as usize;
            self.next_dirty[i] = false;
            for &k in &self.crow_list[self.crow_start[i] as usize..self.crow_start[i + 1] as usize] {
                let q = &mut self.queued[k as usize];
                if !*q {
                    *q = true;
                    by[self.group_of[k as usize] as usize].push(k);
                }
            }
        }
        self.marked.clear();
        self.work.clear();
        self.work_start.clear();
        self.work_start.push(0);
        for b in &by[..ngroup] {
            for &k in b {
                self.queued[k as usize] = false;
            }
            self.work.extend_from_slice(b);
            self.work_start.push(self.work.len() as u32);
        }
    }

    /// Takes the stale particles into `stale_list` (in index order) and clears their flags.
    fn collect_stale(&mut self) {
        use std::sync::atomic::Ordering::Relaxed;
        self.stale_list.clear();
        for (i, f) in self.stale.0.iter().enumerate() {
            if f.load(Relaxed) {
                f.store(false, Relaxed);
                self.stale_list.push(i as u32);
            }
        }
    }

    /// Re-sums exactly, in contact order, the impulses of the particles whose contacts changed
    /// since their last exact sum (the others' sums are still exact: the same terms in the
    /// same order).
    fn resum_stale(&mut self) {
        self.collect_stale();
        let stale = &self.stale_list;
        sums_into(&mut self.sub_imp, stale.len(), self.rotation, (&self.contacts, &self.pc_start, &self.pc_list), |t| stale[t] as usize);
        for (t, &i) in self.stale_list.iter().enumerate() {
            self.imp[i as usize] = self.sub_imp[t].0;
            self.imp_rest[i as usize] = self.sub_imp[t].1;
            if self.rotation {
                self.aimp[i as usize] = self.sub_imp[t].2;
            }
        }
    }
}

impl Solver {
    /// What the ledger books contact `c` with ([`crate::contact::energy`]): its relative
    /// end velocity at the contact point from the end velocities `v1` (with the rotation's
    /// share when the spheres rotate), and the sum of its start and end ω_i − ω_j.
    pub(crate) fn end_velocities(&self, c: &Contact, v1: &dyn Fn(usize) -> Vec3) -> (Vec3, Vec3) {
        let d1 = pair_of(c, v1);
        if !self.rotation {
            return (d1, [0.0; 3]);
        }
        let (i, j, wall) = (c.i as usize, c.j as usize, c.is_wall());
        let (wi, wj) = (self.w_end(i), if wall { c.ww } else { self.w_end(j) });
        let (w0i, w0j) = (self.w_free[i], if wall { c.ww } else { self.w_free[j] });
        (crate::add(d1, c.spin_velocity(wi, wj)), crate::add(sub(wi, wj), sub(w0i, w0j)))
    }
}

/// v_i − v_j (v_i − v_wall for a wall) of a contact, from a per-particle velocity.
#[inline]
pub(crate) fn pair_of(c: &Contact, f: &dyn Fn(usize) -> Vec3) -> Vec3 {
    ends(c)(f)
}

/// [`pair_of`] for contact `c`, holding a copy of its ends (so it can be used while the
/// contact itself is borrowed for its update).
#[inline(always)]
fn ends(c: &Contact) -> impl Fn(&dyn Fn(usize) -> Vec3) -> Vec3 {
    let (i, j, vw) = (c.i as usize, c.j as usize, c.is_wall().then_some(c.vw));
    move |f| match vw {
        Some(vw) => sub(f(i), vw),
        None => sub(f(i), f(j)),
    }
}

/// Flags a contact's particle `i` and, unless the contact is a wall's, `j` as
/// [stale](Solver::stale).
#[inline(always)]
fn mark_stale(stale: &Flags, i: usize, j: Option<usize>) {
    use std::sync::atomic::Ordering::Relaxed;
    // (written once per solve: a store at every update kept the flags' cache lines moving
    // between the cores of a parallel sweep)
    for p in std::iter::once(i).chain(j) {
        let f = &stale.0[p];
        if !f.load(Relaxed) {
            f.store(true, Relaxed);
        }
    }
}

/// Per-particle flags that the parallel updates of contacts sharing a particle may set at
/// once.
#[derive(Debug, Default)]
struct Flags(Vec<std::sync::atomic::AtomicBool>);

impl Clone for Flags {
    fn clone(&self) -> Flags {
        use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
        Flags(self.0.iter().map(|f| AtomicBool::new(f.load(Relaxed))).collect())
    }
}

/// Σ of the impulses on particle i, Σ of those of its resting contacts and, with `ROT`, Σ of
/// its angular impulses ([`Contact::angular`]; zero otherwise), each in contact order, in one
/// pass over its contacts.
#[inline]
fn impulse_sums<const ROT: bool>(cs: &[Contact], start: &[u32], list: &[u32], i: usize) -> (Vec3, Vec3, Vec3) {
    let (mut s, mut r, mut w) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    for &e in &list[start[i] as usize..start[i + 1] as usize] {
        let c = &cs[(e >> 1) as usize];
        // (an inactive contact carries no impulse: adding its zeros leaves a sum that starts
        // at +0 as it is, bit for bit; the general pipeline's rows hold many)
        if !c.active {
            continue;
        }
        let p = c.impulse();
        let sign = if e & 1 == 0 { 1.0 } else { -1.0 };
        s = [s[0] + sign * p[0], s[1] + sign * p[1], s[2] + sign * p[2]];
        if c.resting {
            r = [r[0] + sign * p[0], r[1] + sign * p[1], r[2] + sign * p[2]];
        }
        if ROT {
            let a = c.angular((e & 1) as usize);
            w = [w[0] + a[0], w[1] + a[1], w[2] + a[2]];
        }
    }
    (s, r, w)
}

/// `sub[t]` = [`impulse_sums`] of particle `particle(t)` for t < `len`, in parallel (`sub`
/// grown, never shrunk: every entry read afterwards is written here first).
fn sums_into(
    sub: &mut Vec<(Vec3, Vec3, Vec3)>,
    len: usize,
    rotation: bool,
    (cs, start, list): (&[Contact], &[u32], &[u32]),
    particle: impl Fn(usize) -> usize + Sync + Send,
) {
    if sub.len() < len {
        sub.resize(len, ([0.0; 3], [0.0; 3], [0.0; 3]));
    }
    let sub = &mut sub[..len];
    if rotation {
        par::fill_heavy(sub, SUM_WEIGHT, |t| impulse_sums::<true>(cs, start, list, particle(t)));
    } else {
        par::fill_heavy(sub, SUM_WEIGHT, |t| impulse_sums::<false>(cs, start, list, particle(t)));
    }
}

/// The free angular velocities and inverse inertias of a rotating solve.
type Rot<'a> = Option<(&'a [Vec3], &'a [f64])>;

/// The update of one active contact from the impulse sums `imp`/`imp_rest` (and, rotating,
/// the angular sums `rot.1`) of its particles (the previous sweep's in the Jacobi sweep, the
/// current ones in Gauss–Seidel sweeps), with relaxation `omega`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn update_one<A: Fn(usize) -> Vec3>(
    c: &mut Contact,
    t: &Target,
    (inv_m, v_free): (&[f64], &[Vec3]),
    imp: impl Fn(usize) -> Vec3,
    imp_rest: impl Fn(usize) -> Vec3,
    rot: (Rot<'_>, A),
    omega: f64,
    after_stick: [f64; 2],
    law: &Law,
) -> Change {
    let vpre = |i: usize| v_end(v_free[i], imp(i), inv_m[i]);
    let vrest = |i: usize| v_end(v_free[i], imp_rest(i), inv_m[i]);
    let pair = ends(c);
    let old = c.impulse();
    let mut dv = pair(&vpre);
    let spin = rot.0.map(|(w_free, inv_i)| {
        let (i, j, wall) = (c.i as usize, c.j as usize, c.is_wall());
        let wi = v_end(w_free[i], (rot.1)(i), inv_i[i]);
        let wj = if wall { c.ww } else { v_end(w_free[j], (rot.1)(j), inv_i[j]) };
        dv = crate::add(dv, c.spin_velocity(wi, wj));
        Spin { dw: sub(wi, wj), inv_i: [inv_i[i], if wall { 0.0 } else { inv_i[j] }] }
    });
    let change = c.update(dv, || pair(&vrest), t, after_stick, &law.laws[c.law as usize], omega, spin);
    let d = sub(c.impulse(), old);
    c.change = dot(d, d);
    if change.m_moved && c.r_eff > 0.0 {
        // (the resisting impulse's change as a force at the lever R_eff)
        c.change += dot(change.mr, change.mr) / (c.r_eff * c.r_eff);
    }
    change
}
