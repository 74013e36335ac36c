//! The explicit scheme's fast path: the same step as the general pipeline with one
//! fixed-point iteration (the tests check bit for bit), done in two passes over the particles.
//!
//! ```text
//! scan the Verlet rows: the pairs (and walls) whose gap closes within the step under the
//!     smooth forces, plus last step's resting contacts          (parallel, by chunks)
//! solve the contacts on a compact copy of only their particles   (usually a few per mille)
//! one fused pass: v' = v + Δt F/m + Σ impulses/m, r' = wrap(r + Δt v'), and the block sums
//!     and maxima the step needs (max displacement, gravity work, max |v'|, Verlet drift)
//! ```
//!
//! Nothing is allocated per step once the buffers are warm, and there are no per-particle
//! arrays of the contact solver: a particle-step of a dilute gas touches its own 72 bytes of
//! state and its neighbour row.
use super::*;

const NONE: u32 = u32::MAX;
/// Particles per scan chunk (one task each).
const SCAN: usize = 1024;
/// Block of the fused pass; the same 4096 as [`par::sum`], so its sums are the same numbers.
const BLOCK: usize = 4096;

/// Buffers of the fast path, kept between steps.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    /// Global → compact index (`NONE` without a contact this step).
    local: Vec<u32>,
    /// Compact → global index.
    glob: Vec<u32>,
    /// Masses of the compact particles.
    mass: Vec<f64>,
    chunks: Vec<Vec<Contact>>,
    blocks: Vec<BlockOut>,
    r_new: Vec<Vec3>,
    v_new: Vec<Vec3>,
}

/// What one block of the fused pass found.
#[derive(Debug, Clone, Copy, Default)]
struct BlockOut {
    vsum: f64,
    gravity_work: f64,
    max_disp: f64,
    vmax: f64,
    drift: f64,
    amax: f64,
}

/// v + Δt/m (0·F + 1·F): the general pipeline's v_free for φ = 0, written the same way so the
/// rounding is the same.
#[inline(always)]
fn v_free(v: Vec3, m: f64, f: Vec3, dt: f64) -> Vec3 {
    let s = dt / m;
    std::array::from_fn(|c| v[c] + s * (0.0 * f[c] + 1.0 * f[c]))
}

/// The smooth force on i: m g, or the near-field pass's result.
#[inline(always)]
fn force(f0: Option<&[Vec3]>, m: &[f64], g: Vec3, i: usize) -> Vec3 {
    match f0 {
        Some(f) => f[i],
        None => [m[i] * g[0], m[i] * g[1], m[i] * g[2]],
    }
}

impl Simulation {
    /// One explicit step of `dt` with candidate skin `skin`; commits when accepted.
    pub(super) fn attempt_explicit(&mut self, dt: f64, skin: f64) -> Result<Attempt, Error> {
        let n = self.len();
        let ip = self.params.integrator;
        let base = self.params.nearfield.map_or(0.0, |nf| nf.cutoff);
        for a in 0..3 {
            if self.domain.periodic[a] && n > 0 && self.domain.length()[a] < 2.0 * (base.max(2.0 * self.rmax) + skin) {
                return Err(Error::Diverged { time: self.time, step: self.steps, reason: "particles move too far in one step for the periodic box".into() });
            }
        }
        let t0 = Instant::now();
        self.ensure_neighbors(base, skin);
        let t1 = Instant::now();
        let nf = self.params.nearfield;
        let g = self.params.gravity;
        if nf.is_some() {
            self.f0.resize(n, [0.0; 3]);
            smooth_forces(&self.state.position, &self.state.mass, g, nf.as_ref(), &self.nb, &self.domain, &mut self.f0);
        }
        let t2 = Instant::now();
        self.scan_contacts(dt, skin);
        self.localize(dt);
        self.sv.sum_impulses();
        let law = (ip.gamma, self.params.contact, self.params.walls);
        self.sweeps_total += self.sv.solve(&self.fast.mass, dt, 1.0, &law, SWEEP_TOL * ip.tol, MAX_SWEEPS, true) as u64;
        let t3 = Instant::now();
        self.fused_update(dt);
        let b = &self.fast.blocks;
        let vsum: f64 = b.iter().map(|o| o.vsum).sum();
        let max_disp = b.iter().map(|o| o.max_disp).fold(0.0, f64::max);
        self.times.neighbor += (t1 - t0).as_secs_f64();
        self.times.forces += (t2 - t1).as_secs_f64();
        self.times.contacts += (t3 - t2).as_secs_f64();
        let outcome = if !vsum.is_finite() {
            Attempt::NonFinite
        } else if max_disp >= 0.5 * skin {
            Attempt::MovedTooFar { max_disp }
        } else {
            self.commit_explicit(dt);
            Attempt::Accepted { iterations: 1, eps: 0.0, eps0: 0.0 }
        };
        for &p in &self.fast.glob {
            self.fast.local[p as usize] = NONE;
        }
        self.times.integration += t3.elapsed().as_secs_f64();
        Ok(outcome)
    }

    /// The contacts of the step, sorted by (i, j), global indices: the candidates of the
    /// general pipeline (gap below `skin`) that close within the step under the smooth
    /// forces, and the warm-started resting ones. Those the general pipeline would also hold
    /// but never activate carry no impulse and change no sum, so leaving them out changes
    /// nothing.
    fn scan_contacts(&mut self, dt: f64, skin: f64) {
        let n = self.len();
        let (st, dom, nb, prev) = (&self.state, &self.domain, &self.nb, &self.prev_contacts);
        let (m, g) = (&st.mass, self.params.gravity);
        let f0 = if self.params.nearfield.is_some() { Some(&self.f0[..]) } else { None };
        let half = f0.is_none();
        let ratio = if self.prev_dt > 0.0 { dt / self.prev_dt } else { 0.0 };
        self.fast.chunks.resize(n.div_ceil(SCAN), Vec::new());
        self.fast.chunks.truncate(n.div_ceil(SCAN));
        par::update_blocks(&mut self.fast.chunks, n, |ch, out| {
            out.clear();
            let mut cursor = prev.partition_point(|p| (p.i as usize) < ch * SCAN);
            for i in ch * SCAN..((ch + 1) * SCAN).min(n) {
                let (ri, rad) = (st.position[i], st.radius[i]);
                // the free velocity only where a pair is near (most particles have none)
                let vfi = || v_free(st.velocity[i], m[i], force(f0, m, g, i), dt);
                let from = cursor;
                while cursor < prev.len() && prev[cursor].i as usize == i {
                    cursor += 1;
                }
                let mine = &prev[from..cursor];
                let keep = |mut c: Contact, dv_free: Vec3, out: &mut Vec<Contact>| {
                    let warm = match mine.binary_search_by(|p| p.j.cmp(&c.j)) {
                        Ok(k) if mine[k].resting && mine[k].lambda > 0.0 => Some(&mine[k]),
                        _ => None,
                    };
                    if let Some(p) = warm {
                        c.lambda = p.lambda * ratio;
                        c.ft = [p.ft[0] * ratio, p.ft[1] * ratio, p.ft[2] * ratio];
                        c.resting = true;
                        c.active = true;
                    } else {
                        c.active = c.closes(dv_free, dt, 1.0);
                    }
                    if c.active {
                        out.push(c);
                    }
                };
                // rows hold j > i only without a near-field (half list); skip the rest otherwise
                let row = nb.of(i);
                let after = if half { 0 } else { row.partition_point(|&j| j as usize <= i) };
                for &j in &row[after..] {
                    let ju = j as usize;
                    let d = dom.delta(ri, st.position[ju]);
                    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    let reach = (rad + st.radius[ju] + skin) * (1.0 + 1e-9);
                    if d2 >= reach * reach {
                        continue;
                    }
                    let dist = norm(d);
                    let gap = dist - rad - st.radius[ju];
                    if gap < skin && dist > 0.0 {
                        let nrm = [d[0] / dist, d[1] / dist, d[2] / dist];
                        let (mi, mj) = (m[i], m[ju]);
                        let c = new_contact(i as u32, j, nrm, gap, sub(st.velocity[i], st.velocity[ju]), mi * mj / (mi + mj), rad.min(st.radius[ju]), dt);
                        let vfj = v_free(st.velocity[ju], mj, force(f0, m, g, ju), dt);
                        keep(c, sub(vfi(), vfj), out);
                    }
                }
                for a in 0..3 {
                    if dom.periodic[a] {
                        continue;
                    }
                    for side in 0..2 {
                        let (gap, sign) = if side == 0 { (ri[a] - rad - dom.lower[a], -1.0) } else { (dom.upper[a] - ri[a] - rad, 1.0) };
                        if gap < skin {
                            let mut nrm = [0.0; 3];
                            nrm[a] = sign;
                            keep(new_contact(i as u32, WALL + (2 * a + side) as u32, nrm, gap, st.velocity[i], m[i], rad, dt), vfi(), out);
                        }
                    }
                }
            }
        });
        self.sv.contacts.clear();
        for ch in &self.fast.chunks {
            self.sv.contacts.extend_from_slice(ch);
        }
    }

    /// Renumbers the contacts' particles compactly (in order of first appearance) and sets up
    /// the solver on just those: masses, free velocities, contact rows.
    fn localize(&mut self, dt: f64) {
        let n = self.len();
        let fs = &mut self.fast;
        if fs.local.len() != n {
            fs.local.clear();
            fs.local.resize(n, NONE);
        }
        fs.glob.clear();
        for c in &mut self.sv.contacts {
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
        let f0 = if self.params.nearfield.is_some() { Some(&self.f0[..]) } else { None };
        fs.mass.clear();
        fs.mass.extend(fs.glob.iter().map(|&p| st.mass[p as usize]));
        self.sv.index(fs.glob.len());
        for (l, &p) in fs.glob.iter().enumerate() {
            let p = p as usize;
            self.sv.v_free[l] = v_free(st.velocity[p], st.mass[p], force(f0, &st.mass, g, p), dt);
        }
    }

    /// v' and r' of every particle into the new-state buffers, with the block sums.
    fn fused_update(&mut self, dt: f64) {
        let n = self.len();
        let fs = &mut self.fast;
        fs.r_new.resize(n, [0.0; 3]);
        fs.v_new.resize(n, [0.0; 3]);
        let (st, dom, g, r0) = (&self.state, &self.domain, self.params.gravity, &self.nb_ref);
        let (m, local, imp) = (&st.mass, &fs.local, &self.sv.imp);
        let f0 = if self.params.nearfield.is_some() { Some(&self.f0[..]) } else { None };
        par::zip_blocks(&mut fs.r_new, &mut fs.v_new, BLOCK, &mut fs.blocks, |k, rs, vs| {
            let mut o = BlockOut::default();
            for (t, (rn, vn_out)) in rs.iter_mut().zip(vs.iter_mut()).enumerate() {
                let i = k * BLOCK + t;
                let (r, v, mi) = (st.position[i], st.velocity[i], m[i]);
                let f = force(f0, m, g, i);
                let vf = v_free(v, mi, f, dt);
                let l = local[i];
                // + 0.0 without a contact: the general pipeline adds 0/m (and −0 + 0 = +0)
                let vn: Vec3 = if l != NONE {
                    let p = imp[l as usize];
                    std::array::from_fn(|c| vf[c] + p[c] / mi)
                } else {
                    std::array::from_fn(|c| vf[c] + 0.0)
                };
                let ri: Vec3 = std::array::from_fn(|c| r[c] + dt * (1.0 * vn[c] + 0.0 * v[c]));
                o.vsum += vn[0] + vn[1] + vn[2];
                let dr = sub(ri, r);
                // squared maxima, one square root per block: √ is monotone, so the same numbers
                o.max_disp = o.max_disp.max(dot(dr, dr));
                o.gravity_work += mi * dot(g, dr);
                if f0.is_some() {
                    o.amax = o.amax.max(norm(f) / mi);
                }
                let w = dom.wrap(ri);
                o.vmax = o.vmax.max(dot(vn, vn));
                let dd = dom.delta(r0[i], w);
                o.drift = o.drift.max(dot(dd, dd));
                *rn = w;
                *vn_out = vn;
            }
            o.max_disp = o.max_disp.sqrt();
            o.vmax = o.vmax.sqrt();
            o.drift = o.drift.sqrt();
            o
        });
    }

    /// Books the energy of the accepted step (the general pipeline's sums, over the compact
    /// contacts) and makes the new buffers the state.
    fn commit_explicit(&mut self, dt: f64) {
        let n = self.len();
        let fs = &self.fast;
        let (cs, glob, ml) = (&self.sv.contacts, &fs.glob, &fs.mass);
        let (vf, imp) = (&self.sv.v_free, &self.sv.imp);
        let v1 = |l: usize| -> Vec3 { std::array::from_fn(|c| vf[l][c] + imp[l][c] / ml[l]) };
        // Σ over particles in blocks of 4096 of Σ over their first contacts: par::sum's
        // grouping, without the particles that have none (they add exact zeros)
        let nb = n.div_ceil(BLOCK);
        let mut part = [vec![0.0; nb], vec![0.0; nb], vec![0.0; nb]];
        let mut k = 0;
        while k < cs.len() {
            let li = cs[k].i;
            let gi = glob[li as usize] as usize;
            let (mut s_imp, mut s_cor, mut s_fr) = (0.0, 0.0, 0.0);
            while k < cs.len() && cs[k].i == li {
                let c = &cs[k];
                s_imp += if c.lambda > 0.0 { c.lambda * (c.w0 + dot(pair_of(c, &v1), c.n) + c.bias) * 0.5 } else { 0.0 };
                s_cor += 0.5 * c.lambda * c.bias;
                s_fr += if c.ft != [0.0; 3] { -0.5 * (dot(c.ft, c.dv0) + dot(c.ft, pair_of(c, &v1))) } else { 0.0 };
                k += 1;
            }
            part[0][gi / BLOCK] += s_imp;
            part[1][gi / BLOCK] += s_cor;
            part[2][gi / BLOCK] += s_fr;
        }
        let [impact, correction, friction] = part.map(|p| p.iter().sum::<f64>());
        let b = &fs.blocks;
        let dpg = -b.iter().map(|o| o.gravity_work).sum::<f64>();
        self.ledger.impact += impact;
        self.ledger.friction += friction;
        self.ledger.correction += correction;
        self.ledger.gravity_potential_change += dpg;
        self.accel_max = if self.params.nearfield.is_some() { b.iter().map(|o| o.amax).fold(0.0, f64::max) } else { self.gravity_accel };
        self.vmax_cache = Some(b.iter().map(|o| o.vmax).fold(0.0, f64::max));
        self.dmax_cache = Some(b.iter().map(|o| o.drift).fold(0.0, f64::max));
        let fs = &mut self.fast;
        std::mem::swap(&mut self.state.position, &mut fs.r_new);
        std::mem::swap(&mut self.state.velocity, &mut fs.v_new);
        self.time += dt;
        self.prev_contacts.clear();
        self.prev_contacts.extend(self.sv.contacts.iter().filter(|c| c.lambda > 0.0).map(|c| {
            let mut c = *c;
            c.i = fs.glob[c.i as usize];
            if !c.is_wall() {
                c.j = fs.glob[c.j as usize];
            }
            c
        }));
        self.active_contacts = self.prev_contacts.len();
        self.prev_dt = dt;
    }
}
