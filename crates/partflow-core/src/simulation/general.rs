//! The general pipeline: one attempt at a step as docs/model.md states it (every iterate's
//! smooth forces, the contact solve on the whole state, the φ-scheme's fixed point), on the
//! whole state's arrays. The reference the fast path (`explicit.rs`) is tested against; both
//! take their contacts from `contacts.rs` and call the bookkeeping of `shared.rs`.
use super::shared::{BlockSums, Ending, BLOCK};
use super::*;

impl Simulation {
    /// One attempt at a step of `dt` with neighbour skin `skin`; commits the state when
    /// accepted.
    pub(super) fn attempt(&mut self, dt: f64, skin: f64) -> Result<Attempt, Error> {
        let n = self.len();
        let ip = self.params.integrator;
        let (explicit, phi, theta) = self.weights();
        let base = self.forces.reach();
        for b in [
            &mut self.cache.f0,
            &mut self.cache.fit,
            &mut self.cache.vf_prev,
            &mut self.cache.v_new,
            &mut self.cache.r_it,
            &mut self.cache.r_prev,
        ] {
            b.resize(n, [0.0; 3]);
        }
        let t0 = Instant::now();
        if base > 0.0 {
            // the force passes read the rows at every iterate
            self.ensure_neighbors(base, skin);
        }
        self.ensure_candidates(base, skin);
        let t1 = Instant::now();
        let vary = self.forces.vary_within_step();
        let velocity = self.forces.velocity_dependent();
        let kmax = if explicit { 1 } else { ip.target_iterations };
        // (the φ-scheme's magnetic force, solved for per particle; the explicit one has φ = 0)
        let bfield = if explicit || phi == 0.0 { None } else { self.forces.magnetic_field() };
        let amax = self.forces_at_start();
        let t2 = Instant::now();
        self.scan_contacts::<true>(dt, skin, 0.0, phi, theta);
        self.cache.sv.rotation = self.rotates();
        self.cache.sv.index(n);
        self.cache.sv.load_spins(&self.state, |i| i);
        let t3 = Instant::now();
        self.times.neighbor += (t1 - t0).as_secs_f64();
        self.times.forces += (t2 - t1).as_secs_f64();
        self.times.contacts += (t3 - t2).as_secs_f64();

        let mut eps = 0.0;
        let mut eps0 = 0.0;
        let mut converged = false;
        let mut iterations = 0;
        self.cache.sv.sum_impulses();
        self.cache.r_it.copy_from_slice(&self.state.position);
        for k in 1..=kmax {
            iterations = k;
            if k > 1 && !vary && !self.cache.sv.capped {
                // forces that do not vary within the step give the same free velocities at
                // every iterate, so the contact solve (converged by its sweeps) and the move
                // are those of K − 1: ε_K = 0 without solving again (a solve that stopped at
                // its cap goes on below)
                eps = 0.0;
                converged = true;
                break;
            }
            let ta = Instant::now();
            if k > 1 && vary {
                // the forces at the last iterate (r^(K−1), v^(K−1)); the magnetic one apart
                let st = &self.state;
                let at = At::iterate(st, &self.cache.r_it, &self.cache.v_new, &st.material, &self.cache.nb, &self.domain);
                if bfield.is_some() {
                    self.forces.evaluate_parts_without_b(&at, &mut self.cache.fit, &mut self.cache.booked_it);
                } else {
                    self.forces.evaluate_parts(&at, &mut self.cache.fit, &mut self.cache.booked_it);
                }
            } else if k == 1 && bfield.is_some() {
                let st = &self.state;
                let at = At::of_state(st, &st.material, &self.cache.nb, &self.domain);
                self.forces.evaluate_parts_without_b(&at, &mut self.cache.fit, &mut self.cache.booked_it);
            } else if k == 1 {
                self.cache.fit.copy_from_slice(&self.cache.f0);
                for q in 0..self.forces.booked().len() {
                    self.cache.booked_it[q].copy_from_slice(&self.cache.booked0[q]);
                }
            }
            let tb = Instant::now();
            std::mem::swap(&mut self.cache.vf_prev, &mut self.cache.sv.v_free);
            {
                let (v, m, f0, fit) = (&self.state.velocity, &self.state.mass, &self.cache.f0, &self.cache.fit);
                par::fill(&mut self.cache.sv.v_free, |i| integrate::v_free(v[i], m[i], fit[i], f0[i], dt, phi));
            }
            if let Some(b) = bfield {
                // q v × B at the new velocity, implicitly: v_free = y + v_free × b with
                // b = φ Δt q B / m, the last iterate's contact impulses P lagged (y gains
                // P/m × b); its share joins the fields' booked force of this iterate
                let (st, imp) = (&self.state, &self.cache.sv.imp);
                par::update(&mut self.cache.sv.v_free, |i, vf| {
                    let q = st.charge[i];
                    if q != 0.0 {
                        let s = phi * dt * q / st.mass[i];
                        let bi = [s * b[0], s * b[1], s * b[2]];
                        let y = add(*vf, cross(per_mass(imp[i], st.mass[i]), bi));
                        *vf = crate::forces::magnetic_turn(y, bi);
                    }
                });
                if let Some(qf) = self.forces.booked().iter().position(|&e| e == Entry::FieldWork) {
                    let (vf, part) = (&self.cache.sv.v_free, &mut self.cache.booked_it[qf]);
                    par::update(part, |i, p| {
                        let q = st.charge[i];
                        if q != 0.0 {
                            let u = add(vf[i], per_mass(imp[i], st.mass[i]));
                            let f = cross(u, b);
                            *p = [p[0] + q * f[0], p[1] + q * f[1], p[2] + q * f[2]];
                        }
                    });
                }
            }
            // inner projected-Jacobi sweeps: the contact impulses converge for this iterate's
            // smooth forces (their convergence rate does not improve with a smaller step)
            // The first sweep visits every candidate; isolated contacts (no particle in two)
            // are then solved exactly, and later sweeps visit only the coupled ones.
            self.solve_contacts(dt, theta, k == 1, false);
            let tc = Instant::now();
            {
                let (m, v_free, imp) = (&self.state.mass, &self.cache.sv.v_free, &self.cache.sv.imp);
                par::fill(&mut self.cache.v_new, |i| integrate::v_end(v_free[i], imp[i], 1.0 / m[i]));
            }
            std::mem::swap(&mut self.cache.r_prev, &mut self.cache.r_it);
            {
                let (r, v, vn) = (&self.state.position, &self.state.velocity, &self.cache.v_new);
                par::fill(&mut self.cache.r_it, |i| integrate::moved(r[i], vn[i], v[i], dt, theta));
            }
            let (r, ri, rp) = (&self.state.position, &self.cache.r_it, &self.cache.r_prev);
            // K = 1: the whole first move; later: the change the smooth forces make (the
            // contact impulses are converged by the sweeps above, which a smaller step does
            // not speed up, so they do not drive the step size)
            let num = if explicit {
                0.0
            } else if k == 1 {
                par::sum(n, |i| norm(sub(ri[i], rp[i])))
            } else {
                let (vf, vp) = (&self.cache.sv.v_free, &self.cache.vf_prev);
                dt * theta * par::sum(n, |i| norm(sub(vf[i], vp[i])))
            };
            let den = if explicit { 1.0 } else { par::sum(n, |i| norm(sub(ri[i], r[i]))) };
            let td = Instant::now();
            self.times.forces += (tb - ta).as_secs_f64();
            self.times.contacts += (tc - tb).as_secs_f64();
            self.times.integration += (td - tc).as_secs_f64();
            if !(num.is_finite() && den.is_finite()) {
                return Ok(Attempt::NonFinite);
            }
            eps = self.eps(num, den);
            if k == 1 {
                eps0 = eps;
            }
            // a force that depends on v (drag, q v × B) converges on the free velocities too,
            // relative to their size (the positions' measure misses a drag that decides a
            // speed far below the step's moves, and a field's turn of v): K = 1 is no fixed
            // point of it
            let v_open = velocity && !explicit && k == 1;
            if velocity && !explicit && k > 1 {
                let (vf, vp) = (&self.cache.sv.v_free, &self.cache.vf_prev);
                let d = par::sum(n, |i| norm(sub(vf[i], vp[i])));
                // (relative alone: a settling speed far below any absolute floor is what the
                // drag decides; d = 0 when nothing moves)
                let size = par::sum(n, |i| norm(vf[i]));
                let ev = if d > 0.0 && size > 0.0 {
                    d / size
                } else if d > 0.0 {
                    f64::INFINITY
                } else {
                    0.0
                };
                eps = eps.max(ev);
            }
            if explicit || (eps <= ip.tol && !v_open) {
                converged = true;
                break;
            }
        }
        let te = Instant::now();
        let vsum = par::sum(n, |i| self.cache.v_new[i][0] + self.cache.v_new[i][1] + self.cache.v_new[i][2]);
        let max_disp = {
            let (r, ri) = (&self.state.position, &self.cache.r_it);
            par::max(n, |i| norm(sub(ri[i], r[i])))
        };
        let ending = Ending { finite: vsum.is_finite(), converged, eps, eps0, max_disp };
        if let Some(a) = self.verdict(&ending, skin, || self.crossing(&|i| i as usize, &|c| self.cache.r_it[c.i as usize], dt)) {
            return Ok(a);
        }
        self.pending_work = wall_pending(&self.walls, &self.cache.sv.contacts, &self.state, &|i| i as usize, &mut self.pending_load);
        self.commit(dt, amax, converged, max_disp);
        self.times.integration += te.elapsed().as_secs_f64();
        Ok(Attempt::Accepted { iterations, eps, eps0 })
    }

    /// Makes r^K, v^K the new state, with the step's sums, and commits it.
    fn commit(&mut self, dt: f64, amax: f64, converged: bool, max_disp: f64) {
        let n = self.len();
        let (g, (_, phi, _)) = (self.params.gravity, self.weights());
        let (m, r, r1, v, v1) = (&self.state.mass, &self.state.position, &self.cache.r_it, &self.state.velocity, &self.cache.v_new);
        let nbk = self.forces.booked().len();
        let forces: Vec<(&[Vec3], &[Vec3])> = (0..nbk).map(|q| (&self.cache.booked_it[q][..], &self.cache.booked0[q][..])).collect();
        let gravity = g != [0.0; 3];
        self.cache.blocks.resize(n.div_ceil(BLOCK), BlockSums::default());
        par::fill(&mut self.cache.blocks, |b| {
            let mut o = BlockSums::default();
            for i in b * BLOCK..((b + 1) * BLOCK).min(n) {
                o.add((m[i], g, gravity), (r[i], r1[i]), (v[i], v1[i]), &forces, i, (dt, phi));
            }
            o
        });
        let dom = self.domain;
        std::mem::swap(&mut self.state.velocity, &mut self.cache.v_new);
        {
            let ri = &self.cache.r_it;
            par::fill(&mut self.state.position, |i| dom.wrap(ri[i]));
        }
        self.commit_step(dt, amax, self.drift_step(max_disp), converged, false);
    }
}

/// P/m, component by component (a division each, as the magnetic turn was written and tested).
#[inline(always)]
fn per_mass(p: Vec3, m: f64) -> Vec3 {
    [p[0] / m, p[1] / m, p[2] / m]
}
