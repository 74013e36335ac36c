//! Impacts and stick–slip friction as impulses resolved within a step (docs/model.md §3–4).
//!
//! A contact delivers, over one step Δt, the impulse of a collision of duration δt = γΔt
//! (2.20: Ψ^con = Ī_n δt/Δt). Written with the closing velocity w = (v_i − v_j)·n_ij
//! (n_ij from i to j), its value at the start of the step w0, and the closing acceleration
//! `a` that the smooth forces (gravity, near-field: the E terms of §3) give the pair, the
//! book's compression/recovery split (2.5–2.19) gives the compression
//! impulse m*(w0 + a δt1) and the closing velocity at the end of the step
//!
//! ```text
//!     w_end = −e (w0 + a δt1) + a (Δt − δt1),    δt1 = δt / (1 + e)
//! ```
//!
//! (δt2 = e δt1: the recovery time vanishes as e → 0, as the book notes). The normal impulse
//! is the one that brings the pair to that `w_end`. When `w_end` would still be closing, the
//! rebound cannot leave the contact within the step (the bounce sequence completes inside it)
//! and the contact is *resting*: its target is w_end = 0. This is what lets a bed under
//! gravity come exactly to rest.
//!
//! Friction first tries sticking (a common tangential velocity, 2.32–2.37); if that needs more
//! than μ_s times the normal impulse it slides with μ_d times the normal impulse (2.39), in the
//! direction that opposes the sliding, and never more than the sticking impulse, so friction
//! never reverses the tangential motion (2.46–2.49).
//!
//! Simultaneous contacts are coupled through the fixed point, not through `a`: each contact's
//! target must hold with all impulses applied. `simulation.rs` solves it by one Jacobi sweep
//! (under-relaxed by 1/k for a particle with k contacts), then Gauss–Seidel sweeps over the
//! coupled contacts.
use crate::domain::Domain;
use crate::law::ContactLaw;
use crate::ledger::NS;
use crate::state::State;
use crate::{add, cross, dot, norm, par, scale, sub, Vec3};

/// Partner index of a wall contact: `WALL + feature`, features 0..6 the box faces
/// (`face = 2 axis + side`, side 0 lower, 1 upper), then those of the walls
/// ([`crate::walls`]). Particle indices stay below it.
pub const WALL: u32 = 1 << 31;

/// Overlap correction: overlaps beyond `SLOP` × the smaller radius are pushed apart at
/// `BETA` × overlap per step. The energy this adds is booked in the ledger.
pub const BETA: f64 = 0.2;
/// See [`BETA`]. 4e-3 (1e-3 until 2026-12-25): a resting contact's overlap wanders by up to
/// the sweeps' floor each step, and each time it passed the slop the correction pushed it
/// back, paying energy; with four times the room the rotating drum's correction fell from
/// 2.7 % to 0.15 % of its impacts' dissipation at the same sweeps (its largest overlap 0.16 →
/// 0.41 % R; the dense bed's heights within 0.5 %: benchmarks/RESULTS.md).
pub const SLOP: f64 = 4e-3;

/// One candidate contact of a step: particle `i` with particle `j`, or with wall feature
/// `j − WALL`.
#[derive(Debug, Clone, Copy, Default)]
// (C layout, hot fields first: a contact of a run without rotation is read and written in
// its first 168 bytes, as before rotation's fields joined it)
#[repr(C)]
pub struct Contact {
    /// First particle.
    pub i: u32,
    /// Second particle, or `WALL + face`.
    pub j: u32,
    /// Index of the pair's law in the run's [`crate::law::LawTable`].
    pub law: u32,
    /// Whether the gap closes within this step (once true, stays true for the step).
    pub active: bool,
    /// Whether the contact is resting (rather than an impact) at the last update.
    pub resting: bool,
    /// Whether friction has slid in this step (then it slides for the rest of it).
    pub slipping: bool,
    /// Whether `resting` is fixed for the rest of the step (after the first iteration).
    pub frozen: bool,
    /// Unit normal from i to j at the start of the step.
    pub n: Vec3,
    /// Normal impulse magnitude λ ≥ 0 [mass·length/time], pushing i away from j.
    pub lambda: f64,
    /// Closing velocity at the start of the step [length/time].
    pub w0: f64,
    /// Correction velocity for an overlap [length/time] (≥ 0).
    pub bias: f64,
    /// Reduced mass m_i m_j / (m_i + m_j) (m_i for a wall) [mass].
    pub m_eff: f64,
    /// Tangential effective mass m_t, 1/m_t = 1/m_eff + ρ_i²/I_i + ρ_j²/I_j (m_eff without
    /// rotation) [kg].
    pub m_t: f64,
    /// Friction impulse on i [mass·length/time] (tangential).
    pub ft: Vec3,
    /// Relative velocity v_i − v_j at the start of the step [length/time].
    pub dv0: Vec3,
    /// |impulse change|² of the last update [(mass·length/time)²].
    pub change: f64,
    /// Gap d − R_i − R_j at the start of the step [length] (negative: overlap).
    pub gap0: f64,
    /// Velocity of the wall's material at the contact point (zero for a pair and for the box
    /// faces) [length/time]: the relative velocity is v_i − vw.
    pub vw: Vec3,
    /// ρ_i, ρ_j: the lever arms r_i = ρ_i n and r_j = −ρ_j n from the centres to the contact
    /// point (ρ_j = 0 for a wall) [m]. Read only when the spheres rotate.
    pub rho: [f64; 2],
    /// R_eff = R_i R_j / (R_i + R_j) (R_i against a wall) [m]: the lever of the rolling and
    /// twisting bounds.
    pub r_eff: f64,
    /// Resisting angular impulse (rolling + twisting) on i, its opposite on j [N m s].
    pub mr: Vec3,
    /// Angular velocity of the wall (zero for a pair and the box faces) [rad/s]: rolling and
    /// twisting are relative to it.
    pub ww: Vec3,
}

/// What a contact's update sees of the rotation of its ends: ω_i − ω_j at the end of the step
/// with the current impulses [rad/s], and 1/I_i, 1/I_j (0 for a wall) [1/(kg m²)].
#[derive(Debug, Clone, Copy)]
pub struct Spin {
    /// ω_i − ω_j (ω_i − ω_wall against a wall).
    pub dw: Vec3,
    /// 1/I of each end.
    pub inv_i: [f64; 2],
}

/// What one [`Contact::update`] changed: the friction impulse's change Δf_t and the resisting
/// impulse's ΔM [N s, N m s] (zero unless `m_moved`).
#[derive(Debug, Clone, Copy)]
pub struct Change {
    /// Δf_t.
    pub ft: Vec3,
    /// ΔM.
    pub mr: Vec3,
    /// Whether M was updated: rolling or twisting resistance acts (else M stays 0).
    pub m_moved: bool,
}

impl Contact {
    /// Is the partner a wall?
    #[inline]
    pub fn is_wall(&self) -> bool {
        self.j >= WALL
    }

    /// Impulse on particle i: −λ n + f_t.
    #[inline]
    pub fn impulse(&self) -> Vec3 {
        [self.ft[0] - self.lambda * self.n[0], self.ft[1] - self.lambda * self.n[1], self.ft[2] - self.lambda * self.n[2]]
    }

    /// Angular impulse on end `e` (0: i, 1: j) [N m s]: r × P of the friction impulse at the
    /// contact point (ρ_e n × f_t on both ends: r_i = ρ_i n carries P, r_j = −ρ_j n carries
    /// −P) and the resisting impulse (+M on i, −M on j), so that the pair's angular momentum
    /// about any point is kept (x_i + r_i = x_j + r_j).
    #[inline(always)]
    pub fn angular(&self, e: usize) -> Vec3 {
        let (t, sign) = (cross(self.n, self.ft), if e == 0 { 1.0 } else { -1.0 });
        std::array::from_fn(|a| t[a] * self.rho[e] + sign * self.mr[a])
    }

    /// The contact-point velocity of the rotation, (ρ_i ω_i + ρ_j ω_j) × n, from the ends'
    /// angular velocities (ω_j zero for a wall).
    #[inline(always)]
    pub fn spin_velocity(&self, wi: Vec3, wj: Vec3) -> Vec3 {
        let w = add(scale(wi, self.rho[0]), scale(wj, self.rho[1]));
        cross(w, self.n)
    }

    /// Does the gap close within the step under smooth forces alone (`dv_free`: v_i − v_j at
    /// the end of the step without impulses)? A pair that only another impact drives together
    /// meets in a later step, as an impact of its own. `theta` weighs the end velocity in the
    /// position update (φ, or 1 for the explicit scheme).
    #[inline]
    pub fn closes(&self, dv_free: Vec3, dt: f64, theta: f64) -> bool {
        let w = dot(dv_free, self.n);
        self.gap0 <= 0.0 || self.gap0 <= dt * (theta * w + (1.0 - theta) * self.w0)
    }

    /// What an update takes from the smooth forces alone (`dv_free`: v_i − v_j at the end of
    /// the step without impulses): fixed while the iterate's smooth forces are, so computed
    /// once per solve and read by every sweep.
    #[inline]
    pub fn target(&self, dv_free: Vec3, dt: f64, gamma: f64, law: &ContactLaw) -> Target {
        let n = self.n;
        let w_free = dot(dv_free, n);
        let a = (w_free - self.w0) / dt;
        let u0 = sub(self.dv0, scale(n, self.w0));
        let u_free = sub(dv_free, scale(n, w_free));
        Target {
            w_free,
            w_bounce: law.normal.bounce(self.w0, a, dt, gamma),
            du_free: sub(u_free, u0),
            inv_m_eff: 1.0 / self.m_eff,
            inv_m_t: 1.0 / self.m_t,
        }
    }

    /// One update of an active contact. `dv` is v_i − v_j at the end of the step with the
    /// current impulses, `t` the contact's [`target`](Self::target), `dv_rest` (asked only
    /// while `resting` is not frozen) v_i − v_j with smooth forces and the impulses of the
    /// resting contacts; `after_stick` = [`after_stick`]`(dt, γ)`; `omega` in (0, 1] is the
    /// relaxation. Returns what it changed ([`Change`]).
    ///
    /// Impacts elsewhere are simultaneous impacts, not forces during this collision: they
    /// enter through the fixed point (the end velocity meets the target with all impulses
    /// applied), not through E, so an elastic gas keeps its energy exactly. Resting contacts
    /// (the floor under a stack) do count for the resting test: a rebound that they push back
    /// within the step cannot leave the contact.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        dv: Vec3,
        dv_rest: impl FnOnce() -> Vec3,
        t: &Target,
        after_stick: [f64; 2],
        law: &ContactLaw,
        omega: f64,
        spin: Option<Spin>,
    ) -> Change {
        let n = self.n;
        let p_old = self.impulse();
        let res = &law.resistance;
        // this contact's own share of the relative velocity at the contact point: K · (its
        // impulses); and, rotating with rolling or twisting resistance (`resist`), the rolling
        // (tangential) and twisting (normal) parts of ω_i − ω_j without this contact's own
        // impulses (without resistance the update needs ω only in `dv`)
        let (own, coupling, resist, roll_wo, twist_wo) = match spin {
            None => (scale(p_old, t.inv_m_eff), [0.0; 2], false, [0.0; 3], [0.0; 3]),
            Some(sp) => {
                let [ai, aj] = sp.inv_i;
                let b = ai + aj;
                let c = self.rho[0] * ai - self.rho[1] * aj;
                let mut own = sub(scale(self.ft, t.inv_m_t), scale(n, self.lambda * t.inv_m_eff));
                if res.acts() && b > 0.0 {
                    if self.mr != [0.0; 3] {
                        own = add(own, scale(cross(n, self.mr), -c));
                    }
                    let own_w = add(scale(cross(n, self.ft), c), scale(self.mr, b));
                    let dw_wo = sub(sp.dw, own_w);
                    let wn = dot(dw_wo, n);
                    (own, [b, c], true, sub(dw_wo, scale(n, wn)), scale(n, wn))
                } else {
                    (own, [b, c], false, [0.0; 3], [0.0; 3])
                }
            }
        };
        // relative end velocity without this contact's own impulse
        let dv_wo = sub(dv, own);
        let w_wo = dot(dv_wo, n);
        if !self.frozen {
            let dv_rest = dv_rest();
            let w_rest = dot(if self.resting { sub(dv_rest, own) } else { dv_rest }, n);
            self.resting = !(self.w0 > 0.0 && t.w_bounce + (w_rest - t.w_free) < 0.0);
        }
        // the overlap correction belongs to persistent contacts; an impact separates anyway
        let w_target = if self.resting { -self.bias } else { t.w_bounce };
        let lam_j = (self.m_eff * (w_wo - w_target)).max(0.0);
        let lam = self.lambda + omega * (lam_j - self.lambda);
        let mut ft_j = [0.0; 3];
        let [b, c] = coupling;
        let roll_bound = if resist { res.rolling * self.r_eff * lam } else { 0.0 };
        // the resisting impulse that stops the rolling given the friction impulse f, and that
        // impulse within its bound
        let roll_stick = |f: Vec3| scale(add(roll_wo, scale(cross(n, f), c)), -1.0 / b);
        let roll_of = |f: Vec3| crate::law::Resistance::limit(roll_stick(f), roll_bound);
        let mut mr_j = [0.0; 3];
        if law.friction.acts(lam) {
            let u_wo = sub(dv_wo, scale(n, w_wo));
            // smooth forces keep acting on the tangential motion after the sticking instant
            let u_target = scale(t.du_free, after_stick[self.resting as usize]);
            let slip = sub(u_wo, u_target);
            if resist && res.rolling > 0.0 {
                // both stick: f_t and the rolling impulse M solve u + f/m_t − c n×M = u_target,
                // ρ + c n×f + B M = 0 together (the pair rolls on as one body)
                let mut slipping = self.slipping;
                let js = scale(add(slip, scale(cross(n, roll_wo), c / b)), 1.0 / (1.0 / self.m_t - c * c / b));
                ft_j = law.friction.impulse(js, lam, &mut slipping);
                let stuck = roll_stick(ft_j);
                if norm(stuck) <= roll_bound {
                    self.slipping = slipping;
                    mr_j = stuck;
                } else {
                    // the rolling slides at its bound: friction for that impulse, then the
                    // impulse for that friction
                    let m_b = crate::law::Resistance::limit(stuck, roll_bound);
                    let js = scale(sub(slip, scale(cross(n, m_b), c)), self.m_t);
                    ft_j = law.friction.impulse(js, lam, &mut self.slipping);
                    mr_j = roll_of(ft_j);
                }
            } else {
                let js = scale(slip, self.m_t);
                ft_j = law.friction.impulse(js, lam, &mut self.slipping);
            }
        } else if resist {
            mr_j = roll_of([0.0; 3]);
        }
        if resist && res.twisting > 0.0 {
            mr_j = add(mr_j, crate::law::Resistance::limit(scale(twist_wo, -1.0 / b), res.twisting * self.r_eff * lam));
        }
        self.lambda = lam;
        // (a contact whose law has no resistance has M = 0: made so, and a warm start under
        // such a law leaves M out, see `warm_start`)
        debug_assert!(resist || self.mr == [0.0; 3]);
        let mut change = Change { ft: [0.0; 3], mr: [0.0; 3], m_moved: resist };
        for k in 0..3 {
            change.ft[k] = omega * (ft_j[k] - self.ft[k]);
            self.ft[k] += change.ft[k];
        }
        if resist {
            for k in 0..3 {
                change.mr[k] = omega * (mr_j[k] - self.mr[k]);
                self.mr[k] += change.mr[k];
            }
        }
        change
    }
}

/// The part of a contact's update fixed while the iterate's smooth forces are
/// ([`Contact::target`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct Target {
    /// Closing velocity at the end of the step under smooth forces alone [length/time].
    pub w_free: f64,
    /// Closing velocity at the end of the step after an impact (restitution) [length/time].
    pub w_bounce: f64,
    /// u_free − u0: the tangential relative velocity the smooth forces add over the step
    /// [length/time].
    pub du_free: Vec3,
    /// 1/m_eff [1/mass].
    pub inv_m_eff: f64,
    /// 1/m_t [1/mass].
    pub inv_m_t: f64,
}

/// (Δt − t_stick)/Δt of an impact (t_stick = γΔt) and of a resting contact (t_stick = Δt,
/// so exactly 0): the share of the step in which the smooth forces act on a stuck pair's
/// tangential motion.
#[inline]
pub fn after_stick(dt: f64, gamma: f64) -> [f64; 2] {
    [(dt - gamma * dt) / dt, 0.0]
}

/// Whether a contact of the last step warm-starts its successor (a resting contact that
/// carried an impulse).
#[inline]
pub fn warms(p: &Contact) -> bool {
    p.resting && p.lambda > 0.0
}

/// One end of a contact as the law's sub-models see it when the contact is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct End {
    /// The particle's index, or `WALL + feature` for a wall.
    pub id: u32,
    /// Radius [m] (∞ for a wall).
    pub radius: f64,
    /// Mass [kg] (∞ for a wall).
    pub mass: f64,
    /// 1/I, the inverse moment of inertia [1/(kg m²)] (0 for a wall, and when the spheres do
    /// not rotate).
    pub inv_inertia: f64,
    /// From the end's centre to the contact point [m] (zero for a wall).
    pub lever: Vec3,
    /// |lever| [m].
    pub arm: f64,
    /// The end's velocity at the contact point [m/s]: v + ω × lever (for a wall, its
    /// material's there).
    pub velocity: Vec3,
    /// Its angular velocity [rad/s] (a wall's rotation; zero when the spheres do not rotate).
    pub spin: Vec3,
}

impl End {
    /// Particle `i` of `st` with lever arm `lever` (of length `arm`): its velocity at the
    /// contact point is its centre's, plus ω × lever when the spheres rotate.
    #[inline(always)]
    pub fn particle(st: &State, i: usize, lever: Vec3, arm: f64) -> End {
        let (velocity, inv_inertia, spin) = if st.angular_velocity.is_empty() {
            (st.velocity[i], 0.0, [0.0; 3])
        } else {
            let w = st.angular_velocity[i];
            (add(st.velocity[i], cross(w, lever)), 1.0 / st.inertia(i), w)
        };
        End { id: i as u32, radius: st.radius[i], mass: st.mass[i], inv_inertia, lever, arm, velocity, spin }
    }
    /// Wall feature `feature` whose material moves at `velocity` at the contact point and
    /// turns at `spin`.
    #[inline(always)]
    pub fn wall(feature: u32, velocity: Vec3, spin: Vec3) -> End {
        End { id: WALL + feature, radius: f64::INFINITY, mass: f64::INFINITY, inv_inertia: 0.0, lever: [0.0; 3], arm: 0.0, velocity, spin }
    }
    /// Whether the end is a wall.
    #[inline(always)]
    pub fn is_wall(&self) -> bool {
        self.id >= WALL
    }
}

/// What a contact's law sees when the contact is made: both ends (radii, masses, lever arms to
/// one common contact point, velocities there), the unit normal from the first end to the
/// second, the gap, the contact point, the pair's law, and read access to every per-particle
/// field of the state (`state.column(name)`, by the ends' ids; materials are
/// `state.material`). Every contact is made from one ([`Contact::new`]): a sub-model that
/// needs a particle quantity reads it here, in one place, instead of at each construction
/// site.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// The first end (a particle).
    pub a: End,
    /// The second end (a particle or a wall).
    pub b: End,
    /// Unit normal from `a` to `b`.
    pub n: Vec3,
    /// Gap d − R_a − R_b at the start of the step [m] (negative: overlap).
    pub gap: f64,
    /// The contact point [m] (unwrapped from `a`'s side).
    pub point: Vec3,
    /// Index of the pair's law in the run's [`crate::law::LawTable`].
    pub law: u32,
    /// The particles.
    pub state: &'a State,
}

/// The lever arm from particle i's centre to the contact point of a pair at distance `dist`
/// along the unit normal `n` (radii `ri`, `rj`): the gap split in proportion to the radii, so
/// that the point is the same seen from both centres.
#[inline(always)]
pub fn pair_lever(n: Vec3, ri: f64, rj: f64, dist: f64) -> Vec3 {
    scale(n, pair_arm(ri, rj, dist))
}

/// The length of [`pair_lever`] [m].
#[inline(always)]
fn pair_arm(ri: f64, rj: f64, dist: f64) -> f64 {
    let gap = dist - ri - rj;
    ri + gap * ri / (ri + rj)
}

impl<'a> Context<'a> {
    /// Particles `i` and `j` of `st`, `j` at `d` = r_j − r_i (minimum image, |d| = `dist`),
    /// normal `n`: the contact point splits the gap in proportion to the radii, so that it is
    /// the same point seen from both centres.
    #[inline(always)]
    pub fn pair(st: &'a State, (i, j, law): (usize, usize, u32), n: Vec3, dist: f64) -> Self {
        let (ri, rj) = (st.radius[i], st.radius[j]);
        let gap = dist - ri - rj;
        let arm = pair_arm(ri, rj, dist);
        let (li, lj) = (scale(n, arm), scale(n, arm - dist));
        Context {
            a: End::particle(st, i, li, arm),
            b: End::particle(st, j, lj, (dist - arm).abs()),
            n,
            gap,
            point: add(st.position[i], li),
            law,
            state: st,
        }
    }
    /// Particle `i` of `st` against wall feature `feature` at gap `gap`, normal `n`, the wall's
    /// material moving at `vw` at the contact point (on the wall), the wall turning at `ww`.
    /// The sphere's lever arm is R n, to the material point of its surface that meets the
    /// wall: a wall takes any angular impulse, so nothing asks for the pair's common point,
    /// and an impact that starts apart turns the sphere as rigid-body impulse theory says.
    #[inline(always)]
    pub fn wall(st: &'a State, (i, feature, law): (usize, u32, u32), n: Vec3, gap: f64, (vw, ww): (Vec3, Vec3)) -> Self {
        let (r, rad) = (st.position[i], st.radius[i]);
        Context {
            a: End::particle(st, i, scale(n, rad), rad),
            b: End::wall(feature, vw, ww),
            n,
            gap,
            point: add(r, scale(n, rad + gap)),
            law,
            state: st,
        }
    }
}

impl Contact {
    /// The candidate contact `ctx` describes, for a step of `dt`: its relative velocity is the
    /// ends' velocities at the contact point, its reduced mass m_a m_b / (m_a + m_b) (m_a
    /// against a wall), its tangential effective mass with the ends' rotation, and its overlap
    /// correction scales with the smaller radius.
    #[inline(always)]
    pub fn new(ctx: &Context<'_>, dt: f64) -> Contact {
        let (a, b) = (&ctx.a, &ctx.b);
        let m_eff = if b.is_wall() { a.mass } else { a.mass * b.mass / (a.mass + b.mass) };
        let dv0 = sub(a.velocity, b.velocity);
        let over = -ctx.gap - SLOP * a.radius.min(b.radius);
        let rho = [a.arm, b.arm];
        let rotates = a.inv_inertia > 0.0;
        let m_t = if rotates { 1.0 / (1.0 / m_eff + rho[0] * rho[0] * a.inv_inertia + rho[1] * rho[1] * b.inv_inertia) } else { m_eff };
        let r_eff = if b.is_wall() { a.radius } else { a.radius * b.radius / (a.radius + b.radius) };
        Contact {
            i: a.id,
            j: b.id,
            law: ctx.law,
            n: ctx.n,
            gap0: ctx.gap,
            bias: if over > 0.0 { BETA * over / dt } else { 0.0 },
            w0: dot(dv0, ctx.n),
            dv0,
            m_eff,
            vw: if b.is_wall() { b.velocity } else { [0.0; 3] },
            ww: if b.is_wall() && rotates { b.spin } else { [0.0; 3] },
            rho,
            m_t,
            r_eff,
            ..Default::default()
        }
    }

    /// The contact of particles i and j of `st` if their gap is below `skin`.
    #[inline]
    pub fn between(dom: &Domain, ids: (u32, u32, u32), st: &State, skin: f64, dt: f64) -> Option<Contact> {
        let d = dom.delta(st.position[ids.0 as usize], st.position[ids.1 as usize]);
        Contact::at_delta(d, ids, st, skin, dt)
    }

    /// [`between`](Self::between) for a pair whose separation `d` = r_j − r_i (minimum image)
    /// is known.
    #[inline(always)]
    pub fn at_delta(d: Vec3, (i, j, law): (u32, u32, u32), st: &State, skin: f64, dt: f64) -> Option<Contact> {
        let (rad_i, rad_j) = (st.radius[i as usize], st.radius[j as usize]);
        // (most pairs of a row are farther: rule them out without the square root; the
        // margin keeps the test below exact)
        let far = (rad_i + rad_j + skin) * (1.0 + 1e-9);
        if dot(d, d) > far * far {
            return None;
        }
        let dist = norm(d);
        let gap = dist - rad_i - rad_j;
        if !(gap < skin && dist > 0.0) {
            return None;
        }
        let nrm = [d[0] / dist, d[1] / dist, d[2] / dist];
        Some(Contact::new(&Context::pair(st, (i as usize, j as usize, law), nrm, dist), dt))
    }

    /// The contact of particle i of `st` with box face `face` if its gap is below `skin`.
    #[inline]
    pub fn with_wall(dom: &Domain, (i, face, law): (u32, usize, u32), st: &State, skin: f64, dt: f64) -> Option<Contact> {
        let (gap, sign) = dom.wall_gap(st.position[i as usize], st.radius[i as usize], face);
        if !(gap < skin) {
            return None;
        }
        let mut nrm = [0.0; 3];
        nrm[face / 2] = sign;
        Some(Contact::new(&Context::wall(st, (i as usize, face as u32, law), nrm, gap, ([0.0; 3], [0.0; 3])), dt))
    }

    /// Starts from last step's resting contact `p`, its impulses scaled by Δt / Δt_prev; its
    /// resisting impulse only if this step's law `law` has rolling or twisting resistance
    /// (the pair's law may have changed since: a sphere's material set between steps, a
    /// restore under other materials; an M without its law would hold the pair for good).
    #[inline]
    pub fn warm_start(&mut self, p: &Contact, ratio: f64, law: &ContactLaw) {
        self.lambda = p.lambda * ratio;
        self.ft = [p.ft[0] * ratio, p.ft[1] * ratio, p.ft[2] * ratio];
        self.mr = if law.resistance.acts() { scale(p.mr, ratio) } else { [0.0; 3] };
        self.active = true;
        self.resting = true;
    }
}

/// What contact `c` did to the energy over its step, given the pair's relative end velocity
/// at the contact point `d1` (v_i − v_j, or v_i against a wall; with rotation, of the
/// material points at the contact) and, rotating, `dw` = the sum of its relative angular
/// velocities ω_i − ω_j at the start and the end; one share per [`CONTACT_ENTRIES`](crate::ledger::CONTACT_ENTRIES) entry:
/// `[impact, correction, friction, rolling]`. The work of an impulse is the impulse times the
/// mean of the start and end velocities: impact λ (w0 + w1 + bias)/2 (a resting contact's
/// bias is the correction's own share, booked apart as λ bias/2; an impact's target ignores
/// it, so it books none), friction −f_t·(dv0 + d1)/2, rolling
/// and twisting −M·dw/2.
#[inline(always)]
pub fn energy(c: &Contact, d1: Vec3, dw: Vec3) -> [f64; NS] {
    // (an impact's target is its rebound, whatever its overlap: only a resting contact's
    // impulse carries the correction)
    let bias = if c.resting { c.bias } else { 0.0 };
    [
        if c.lambda > 0.0 { c.lambda * (c.w0 + dot(d1, c.n) + bias) * 0.5 } else { 0.0 },
        0.5 * c.lambda * bias,
        if c.ft != [0.0; 3] { -0.5 * (dot(c.ft, c.dv0) + dot(c.ft, d1)) } else { 0.0 },
        if c.mr != [0.0; 3] { -0.5 * dot(c.mr, dw) } else { 0.0 },
    ]
}

/// Σ over a step's contacts of [`energy`], grouped as every sum over particles is:
/// per particle (its contacts as first particle, in order), then over the particles of a
/// block of 4096 in order, then over the blocks in order; so the result does not depend on
/// how many candidates the step held, nor on the schedule that solved it. `cs` is sorted by
/// its first particle, whose index in the state `first(c)` gives (the fast path solves on a
/// compact copy of its particles); `d1(c)` is the pair's relative end velocity at the contact
/// point and the sum of its start and end relative angular velocities ([`energy`]);
/// `n` the particles.
pub(crate) fn book(
    cs: &[Contact],
    n: usize,
    first: &(dyn Fn(&Contact) -> usize + Sync),
    d1: &(dyn Fn(&Contact) -> (Vec3, Vec3) + Sync),
) -> [f64; NS] {
    // The per-particle sums (the energies of a contact ~15 ns: the built-in's 10,000 kept a
    // second thread waiting ~5 % of its loop) in pieces cut at a particle's first contact, in
    // parallel; then added to their blocks in particle order, as one pass would (the same
    // additions in the same order).
    let pieces = if par::worth(4 * cs.len()) { 4 * par::threads() } else { 1 };
    let mut cut = vec![0; pieces + 1];
    cut[pieces] = cs.len();
    for p in 1..pieces {
        let mut k = (cs.len() * p / pieces).max(cut[p - 1]);
        while k > 0 && k < cs.len() && first(&cs[k]) == first(&cs[k - 1]) {
            k += 1;
        }
        cut[p] = k;
    }
    let mut runs: Vec<Vec<(usize, [f64; NS])>> = vec![Vec::new(); pieces];
    par::update_blocks(&mut runs, 4 * cs.len(), |p, out| {
        let (mut k, end) = (cut[p], cut[p + 1]);
        while k < end {
            let i = first(&cs[k]);
            let mut si = [0.0; NS];
            while k < end && first(&cs[k]) == i {
                let (v, w) = d1(&cs[k]);
                let x = energy(&cs[k], v, w);
                for q in 0..NS {
                    si[q] += x[q];
                }
                k += 1;
            }
            out.push((i, si));
        }
    });
    let mut part = vec![[0.0; NS]; n.div_ceil(par::BLOCK)];
    for &(i, si) in runs.iter().flatten() {
        let s = &mut part[i / par::BLOCK];
        for q in 0..NS {
            s[q] += si[q];
        }
    }
    std::array::from_fn(|q| part.iter().map(|p| p[q]).sum())
}
