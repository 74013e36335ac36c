//! What both schedules of the step share, written once: the neighbour rows and their Verlet
//! validity, the walls' rows, the smooth forces at the start, warm starts, the contact
//! solve's call and counters, ε's rule, the verdict on an attempt, the sums of the accepted
//! step and its commit (booking, spins, clock, the contacts kept for the next step, the
//! displacement bounds), the scheme's weights, the periodic checks. The schedules differ
//! only in the order they call these and the data layout they solve on.
use super::*;
use crate::forces::MAX_BOOKED;
pub(super) use crate::par::BLOCK;

/// What one block of [`BLOCK`] particles adds to the accepted step's sums (each schedule
/// fills the blocks in its own pass, with [`BlockSums::add`], in index order).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct BlockSums {
    /// Σ m g·(r' − r) [energy].
    pub gravity_work: f64,
    /// max |v'|² [velocity²].
    pub vmax2: f64,
    /// The work of each of `Forces::booked`'s entries' terms (impulse × mean velocity)
    /// [energy].
    pub booked: [f64; MAX_BOOKED],
}

impl BlockSums {
    /// Adds a particle of mass `m` moved from (`r`, `v`) to (`r1`, `v1`) (unwrapped): gravity's
    /// work where `gravity`, and the work of each booked term from its force at the last
    /// iterate and at the start (`forces[q].0[i]`, `forces[q].1[i]`).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn add(
        &mut self,
        (m, g, gravity): (f64, Vec3, bool),
        (r, r1): (Vec3, Vec3),
        (v, v1): (Vec3, Vec3),
        forces: &[(&[Vec3], &[Vec3])],
        i: usize,
        (dt, phi): (f64, f64),
    ) {
        if gravity {
            self.gravity_work += m * dot(g, sub(r1, r));
        }
        for (q, (new, start)) in forces.iter().enumerate() {
            self.booked[q] += integrate::work(new[i], start[i], dt, phi, v, v1);
        }
        let q = dot(v1, v1);
        if q > self.vmax2 {
            self.vmax2 = q;
        }
    }
}

/// How an attempt ended, for [`Simulation::verdict`].
pub(super) struct Ending {
    /// Whether the end state came out finite.
    pub finite: bool,
    /// Whether the fixed point met the tolerance, and its ε_K, ε_1.
    pub converged: bool,
    pub eps: f64,
    pub eps0: f64,
    /// The largest displacement of the step [length].
    pub max_disp: f64,
}

impl Simulation {
    /// Keeps the neighbour rows valid for this step: they were built with skin
    /// `nb_skin`, so while 2 × (largest displacement since) + `skin` ≤ `nb_skin` they still hold
    /// every pair this step can need; otherwise they are rebuilt with a wider skin (a Verlet
    /// list). Rows are sorted, so results do not depend on when they were built.
    pub(super) fn ensure_neighbors(&mut self, base: f64, skin: f64) {
        if self.cache.nb_valid && 2.0 * self.cache.drift + skin <= self.cache.nb_skin {
            return;
        }
        // margin: at least 0.3 R_min, and twice the skin for large steps (rebuilds every few
        // steps instead of every one)
        let wide = (skin + (0.3 * self.rmin).max(2.0 * skin)).min(self.periodic_room(base)).max(skin);
        if base > 0.0 {
            // the force terms read every neighbour of a particle
            self.cache.cells.build(&self.state.position, &self.state.radius, &self.domain, base, wide, &mut self.cache.nb);
        } else {
            // only the contact scan reads the rows, and it visits each pair once
            self.cache.cells.build_half(&self.state.position, &self.state.radius, &self.domain, base, wide, &mut self.cache.nb);
        }
        if !self.walls.is_empty() {
            self.wall_rows(wide);
        }
        self.cache.nb_skin = wide;
        self.cache.nb_valid = true;
        self.cache.drift = 0.0;
        self.rebuilds += 1;
    }

    /// The walls within `reach` of each particle, and their mesh triangles, into the rows
    /// `wall_rows`, `tri_start`/`tri_list`.
    pub(super) fn wall_rows(&mut self, reach: f64) {
        let n = self.len();
        self.walls.prepare(&self.domain, reach + self.rmax);
        let (st, walls) = (&self.state, &self.walls);
        let ch_len = par::chunk_len(n, 1024);
        // per chunk: row lengths, rows, triangle-row lengths, triangles
        type Chunk = (Vec<u32>, Vec<u32>, Vec<u32>, Vec<(u32, u32)>);
        let mut chunks: Vec<Chunk> = vec![Default::default(); n.div_ceil(ch_len)];
        par::fill_blocks(&mut chunks, 8 * n * walls.list.len(), |ch| {
            let (mut counts, mut rows, mut tcounts, mut tris) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for i in ch * ch_len..((ch + 1) * ch_len).min(n) {
                let (r0, t0) = (rows.len(), tris.len());
                walls.near(st.position[i], st.radius[i], reach, &mut rows, &mut tris);
                counts.push((rows.len() - r0) as u32);
                tcounts.push((tris.len() - t0) as u32);
            }
            (counts, rows, tcounts, tris)
        });
        let c = &mut self.cache;
        for v in [&mut c.wall_rows.start, &mut c.tri_start] {
            v.clear();
            v.push(0);
        }
        c.wall_rows.list.clear();
        c.tri_list.clear();
        for (counts, rows, tcounts, tris) in chunks {
            for (k, t) in counts.into_iter().zip(tcounts) {
                c.wall_rows.start.push(c.wall_rows.start.last().unwrap() + k);
                c.tri_start.push(c.tri_start.last().unwrap() + t);
            }
            c.wall_rows.list.extend(rows);
            c.tri_list.extend(tris);
        }
    }

    /// F(t): the smooth forces at the start of the step, into `f0` (from the rows `nb`); returns
    /// max |F_i| / m_i, NaN if a force is not finite.
    pub(super) fn forces_at_start(&mut self) -> f64 {
        let n = self.len();
        self.cache.f0.resize(n, [0.0; 3]);
        let nb = self.forces.booked().len();
        for list in [&mut self.cache.booked0, &mut self.cache.booked_it] {
            list.resize(nb, Vec::new());
            for a in list.iter_mut() {
                a.resize(n, [0.0; 3]);
            }
        }
        let at = At::of_state(&self.state, &self.state.material, &self.cache.nb, &self.domain);
        self.forces.evaluate_parts_accel(&at, &mut self.cache.f0, &mut self.cache.booked0)
    }

    /// The factor of last step's impulses that warm-starts this step's: Δt / Δt_prev (a resting
    /// contact's impulse grows with the step), or 0, no warm start, after a step below 1 % of
    /// this one (a step shortened to land on a time): the ratio then multiplied impulses
    /// that are mostly the overlap correction's, which does not shrink with the step (2e-5 s
    /// after a 5e-11 s landing: 4e5 times) and flung the spheres of a bed. (A cap at 2 instead
    /// slowed the default scenario's fixed points: 189 rejected steps against none.)
    pub(super) fn warm_ratio(&self, dt: f64) -> f64 {
        if self.prev_dt >= 1e-2 * dt {
            dt / self.prev_dt
        } else {
            0.0
        }
    }

    /// One contact solve of the step's contacts (`compact`: on the fast path's compact copy of
    /// their particles, else on the whole state), booked in the counters.
    pub(super) fn solve_contacts(&mut self, dt: f64, theta: f64, first: bool, compact: bool) {
        let tol = self.sweep_tol(dt);
        let (m, pos) =
            if compact { (&self.cache.fast.mass[..], &self.cache.fast.pos[..]) } else { (&self.state.mass[..], &self.state.position[..]) };
        let before = self.cache.sv.updates;
        let sweeps = self.cache.sv.solve(m, pos, dt, theta, &self.laws, tol, MAX_SWEEPS, first);
        self.updates_total += self.cache.sv.updates - before;
        self.sweeps_total += sweeps as u64;
        self.solves_total += 1;
        self.solves_capped += self.cache.sv.capped as u64;
    }

    /// Keeps the contacts of the accepted step that carried an impulse, as the next step's
    /// warm starts and for `last_contacts` (sorted by (i, j); `index` maps the solver's
    /// particle numbering to the state's).
    pub(super) fn keep_contacts(&mut self, index: impl Fn(u32) -> u32) {
        // the impulses a solve left unsettled at its cap are no start for the next: where they
        // cannot settle (friction beyond μ = 1 in a wedge feeding its own normal impulse),
        // each step's sweeps grew the last step's self-stress further (a drum's bed of 0.2 J
        // booked 10⁵ J of impact and correction energy, which cancelled in the balance)
        let mut cold = Vec::new();
        if self.cache.sv.capped {
            cold.resize(self.cache.sv.contacts.len(), false);
            for &k in self.cache.sv.unsettled() {
                cold[k as usize] = true;
            }
        }
        self.prev_contacts.clear();
        self.prev_contacts.extend(self.cache.sv.contacts.iter().enumerate().filter(|(_, c)| c.lambda > 0.0).map(|(k, c)| {
            let mut c = *c;
            c.resting &= !cold.get(k).copied().unwrap_or(false);
            c.i = index(c.i);
            if !c.is_wall() {
                c.j = index(c.j);
            }
            c
        }));
        self.active_contacts = self.prev_contacts.len();
    }

    /// The first wall contact of this step's `contacts` whose particle would end the step (at
    /// `end(c)`, unwrapped) on the far side of its wall ([`Walls::crossed`](crate::walls::Walls::crossed)),
    /// as (particle in the state's numbering from `index`, feature).
    pub(super) fn crossing(&self, index: &dyn Fn(u32) -> usize, end: &dyn Fn(&Contact) -> Vec3, dt: f64) -> Option<(usize, u32)> {
        let t = self.time + dt;
        self.cache.sv.contacts.iter().filter(|c| c.is_wall()).find_map(|c| {
            let i = index(c.i);
            let f = c.j - crate::contact::WALL;
            let r = end(c);
            let d = crate::sub(r, self.state.position[i]);
            self.walls.crossed(&self.domain, c, f, r, d, self.state.radius[i], t, dt).then_some((i, f))
        })
    }

    /// A bound on the displacement of a step whose largest displacement was computed as `d`
    /// (round-off of the positions included).
    pub(super) fn drift_step(&self, d: f64) -> f64 {
        let ext = (0..3).map(|a| self.domain.lower[a].abs().max(self.domain.upper[a].abs())).fold(0.0, f64::max);
        d * (1.0 + 1e-9) + 1e-14 * ext
    }

    /// Whether the scheme is explicit, the weight φ of the new smooth force in v_free, and the
    /// weight θ of the end velocity in the position update (explicit: 0 and 1).
    pub(super) fn weights(&self) -> (bool, f64, f64) {
        let explicit = self.params.integrator.scheme == Scheme::Explicit;
        let phi = if explicit { 0.0 } else { self.params.integrator.phi };
        (explicit, phi, if explicit { 1.0 } else { phi })
    }

    /// The widest skin the minimum image allows: half the shortest periodic axis less the
    /// interaction reach (infinite without periodic axes) [length].
    pub(super) fn periodic_room(&self, base: f64) -> f64 {
        let (len, reach) = (self.domain.length(), base.max(2.0 * self.rmax));
        (0..3).filter(|&a| self.domain.periodic[a]).map(|a| 0.5 * len[a] - reach).fold(f64::INFINITY, f64::min)
    }

    /// ε = `num` / max(`den`, 1e-6 N R_min): the floor keeps a bed at rest from dividing by
    /// zero (docs/model.md §6).
    pub(super) fn eps(&self, num: f64, den: f64) -> f64 {
        num / den.max(1e-6 * self.len() as f64 * self.rmin)
    }

    /// The verdict on an attempt, the same for both schedules and in this order: a state that
    /// is not finite; a fixed point short of the tolerance where the steps adapt (retried
    /// shorter; a fixed step goes on, counted in `unconverged`); a move beyond half the skin;
    /// a particle that would cross a wall (`crossed`, asked last). `None`: accepted.
    pub(super) fn verdict(&self, e: &Ending, skin: f64, crossed: impl FnOnce() -> Option<(usize, u32)>) -> Option<Attempt> {
        if !e.finite {
            Some(Attempt::NonFinite)
        } else if !e.converged && self.params.integrator.adaptive {
            Some(Attempt::Unconverged { eps: e.eps, eps0: e.eps0 })
        } else if e.max_disp >= 0.5 * skin {
            Some(Attempt::MovedTooFar { max_disp: e.max_disp })
        } else {
            crossed().map(|(particle, feature)| Attempt::CrossedWall { particle, feature })
        }
    }

    /// Ends an accepted step whose new r, v the schedule has written into the state and
    /// whose sums are in `cache.blocks`: books the contacts' shares (`compact`: the contacts
    /// number the fast path's compact particles, with their end velocities there) and the
    /// smooth forces' work, sets the spins, advances the clock, keeps the contacts for the
    /// next step, and the bounds the next step starts from: the largest smooth acceleration
    /// `amax`, the largest speed, the displacement `moved` (a bound) the rows and candidates
    /// have drifted by.
    pub(super) fn commit_step(&mut self, dt: f64, amax: f64, moved: f64, converged: bool, compact: bool) {
        let n = self.len();
        let (sv, fs) = (&self.cache.sv, &self.cache.fast);
        let shares = if compact {
            let (glob, v1) = (&fs.glob, &fs.v_end);
            crate::contact::book(&sv.contacts, n, &|c| glob[c.i as usize] as usize, &|c| sv.end_velocities(c, &|l| v1[l]))
        } else {
            let v1 = &self.state.velocity;
            crate::contact::book(&sv.contacts, n, &|c| c.i as usize, &|c| sv.end_velocities(c, &|i| v1[i]))
        };
        if sv.rotation {
            if compact {
                for (l, &p) in fs.glob.iter().enumerate() {
                    self.state.angular_velocity[p as usize] = sv.w_end(l);
                }
            } else {
                par::fill(&mut self.state.angular_velocity, |i| sv.w_end(i));
            }
        }
        let b = &self.cache.blocks;
        self.ledger.book_contacts(shares);
        if self.params.gravity != [0.0; 3] {
            self.ledger[Entry::GravityPotential] += -b.iter().map(|o| o.gravity_work).sum::<f64>();
        }
        for (q, &e) in self.forces.booked().iter().enumerate() {
            self.ledger[e] += b.iter().map(|o| o.booked[q]).sum::<f64>();
        }
        self.accel_max = amax;
        self.cache.vmax_cache = Some(b.iter().map(|o| o.vmax2).fold(0.0, f64::max).sqrt());
        self.cache.drift += moved;
        self.cache.fast.cand_drift += moved;
        if !converged {
            self.unconverged += 1;
        }
        self.time += dt;
        if compact {
            // the compact contacts back in the state's numbering
            let glob = std::mem::take(&mut self.cache.fast.glob);
            self.keep_contacts(|l| glob[l as usize]);
            self.cache.fast.glob = glob;
        } else {
            self.keep_contacts(|i| i);
        }
        self.prev_dt = dt;
    }

    /// Periodic axes must be longer than twice the interaction reach plus the skin (for the
    /// minimum image); an error otherwise.
    pub(super) fn check_periodic_reach(&self, skin: f64) -> Result<(), Error> {
        let base = self.forces.reach();
        for a in 0..3 {
            if self.domain.periodic[a] && !self.is_empty() && self.domain.length()[a] < 2.0 * (base.max(2.0 * self.rmax) + skin) {
                return Err(Error::Diverged {
                    time: self.time,
                    step: self.steps,
                    reason: "particles move too far in one step for the periodic box".into(),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{Integrator, Material};

    fn sim(adaptive: bool) -> Simulation {
        let st = State::new(vec![[0.5; 3]], vec![[0.0; 3]], vec![0.01], vec![1.0]);
        let integrator = Integrator { adaptive, ..Integrator::default() };
        let params = Params {
            integrator,
            gravity: [0.0; 3],
            contact: Material::elastic(1.0),
            walls: Material::elastic(1.0),
            nearfield: None,
            environment: Default::default(),
        };
        Simulation::new(st, Domain::new([0.0; 3], [1.0; 3], [false; 3]).unwrap(), params).unwrap()
    }

    /// Both schedules take this one verdict: with every check failing at once, the first in
    /// its order decides; an unconverged fixed step goes on; `crossed` is asked last.
    #[test]
    fn verdict_has_one_order() {
        let (skin, far, near) = (1e-3, 1e-3, 1e-4);
        let e = |finite, converged, max_disp| Ending { finite, converged, eps: 0.5, eps0: 1.0, max_disp };
        let kind = |a: Option<Attempt>| match a {
            None => "accepted",
            Some(Attempt::NonFinite) => "non-finite",
            Some(Attempt::Unconverged { .. }) => "unconverged",
            Some(Attempt::MovedTooFar { .. }) => "moved too far",
            Some(Attempt::CrossedWall { .. }) => "crossed",
            Some(Attempt::Accepted { .. }) => unreachable!(),
        };
        let crossed = || Some((0, 0));
        for adaptive in [true, false] {
            let s = sim(adaptive);
            assert_eq!(kind(s.verdict(&e(false, false, far), skin, crossed)), "non-finite");
            let unconverged = kind(s.verdict(&e(true, false, far), skin, crossed));
            assert_eq!(unconverged, if adaptive { "unconverged" } else { "moved too far" });
            assert_eq!(kind(s.verdict(&e(true, true, far), skin, crossed)), "moved too far");
            assert_eq!(kind(s.verdict(&e(true, true, near), skin, crossed)), "crossed");
            assert_eq!(kind(s.verdict(&e(true, false, near), skin, || None)), if adaptive { "unconverged" } else { "accepted" });
            let asked = std::cell::Cell::new(false);
            let _ = s.verdict(&e(true, true, far), skin, || {
                asked.set(true);
                None
            });
            assert!(!asked.get(), "a step that moved too far asks no wall");
        }
    }
}
