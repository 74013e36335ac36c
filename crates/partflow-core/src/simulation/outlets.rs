//! Walls beyond the box and outlets: setting them, drawing them, the wall loads and wall
//! work an accepted step books, and the discharge of the particles an outlet takes
//! (compacted by the field declaration, `State::compact`).
use super::*;

impl Simulation {
    /// Adds walls besides the box faces, and outlets (regions whose particles leave the run).
    /// Every wall must lie in the box; every particle on the particles' side of every wall
    /// (else an error naming the first such particle and wall, `walls[k]`). Before the first
    /// step.
    pub fn set_walls(&mut self, walls: Vec<Wall>, outlets: Vec<Outlet>) -> Result<(), Error> {
        let w = Walls::new(walls, &self.domain)?;
        for (k, o) in outlets.iter().enumerate() {
            if !(0..3).all(|a| o.lower[a].is_finite() && o.upper[a].is_finite() && o.upper[a] > o.lower[a]) {
                return Err(Error::input(format!("outlets[{k}].region"), "upper must exceed lower, all finite"));
            }
        }
        for i in 0..self.len() {
            if let Some(k) = w.outside(self.state.position[i], self.state.radius[i]) {
                return Err(Error::input(format!("particles.position[{i}]"), format!("outside walls[{k}]")));
            }
        }
        self.wall_load = vec![[0.0; 6]; w.list.len()];
        self.walls = w;
        self.outlets = outlets;
        self.drop_caches();
        Ok(())
    }

    /// Checks that the moving walls stay in the box until `t_end` ([`Walls::check_until`]) and
    /// that the adaptive steps can follow their surfaces ([`Walls::check_speeds`]).
    pub fn check_walls_until(&self, t_end: f64) -> Result<(), Error> {
        self.walls.check_until(&self.domain, t_end)?;
        // (the adaptive steps keep a wall's move below R_min/8; a fixed step's is checked
        // step by step, against R_min/2)
        let ip = self.params.integrator;
        if self.rmin.is_finite() && ip.adaptive && ip.scheme == Scheme::Trapezoidal {
            self.walls.check_speeds(ip.dt_min, 0.125 * self.rmin)?;
        }
        Ok(())
    }

    /// The walls (besides the box faces).
    pub fn walls(&self) -> &Walls {
        &self.walls
    }

    /// The walls' surfaces at the current time, for drawing (see [`Walls::surfaces`]).
    pub fn wall_surfaces(&mut self) -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<u32>) {
        // (the next step starts from this time too: nothing it computes changes)
        self.walls.set_time(self.time);
        self.walls.surfaces(&self.domain)
    }

    /// Books the accepted step's wall loads and wall work, and the walls' own motion in the
    /// rows' displacement bound.
    pub(super) fn book_walls(&mut self, dt: f64) {
        if self.walls.is_empty() {
            return;
        }
        for (l, p) in self.wall_load.iter_mut().zip(&self.pending_load) {
            for k in 0..6 {
                l[k] += p[k];
            }
        }
        self.ledger[Entry::WallWork] += self.pending_work;
        let d = self.walls.surface_speed() * dt;
        self.cache.drift += d;
        self.cache.fast.add_drift(d);
    }

    /// Removes the particles whose centre lies in an outlet (after an accepted step), booking
    /// their number, mass and energy.
    pub(super) fn discharge(&mut self) {
        let outlets = std::mem::take(&mut self.outlets);
        let inside = |r: Vec3| outlets.iter().any(|o| (0..3).all(|a| r[a] >= o.lower[a] && r[a] < o.upper[a]));
        let st = &self.state;
        if !(0..st.len()).any(|i| inside(st.position[i])) {
            self.outlets = outlets;
            return;
        }
        let g = self.params.gravity;
        let n = st.len();
        // the pair terms' energy the leaving particles take with them (near-field, Coulomb)
        let pair_before = self.pair_energy();
        let st = &self.state;
        let mut map = vec![u32::MAX; n];
        let mut keep = vec![true; n];
        let mut kept = 0u32;
        for i in 0..n {
            let (r, v, m) = (st.position[i], st.velocity[i], st.mass[i]);
            if inside(r) {
                let potential = -m * dot(g, r);
                self.discharged += 1;
                self.discharged_mass += m;
                self.discharged_energy += 0.5 * m * dot(v, v) + st.rotational_energy(i) + potential;
                self.gravity_potential0 -= potential;
                keep[i] = false;
            } else {
                map[i] = kept;
                kept += 1;
            }
        }
        self.outlets = outlets;
        self.state.compact(&keep);
        if let Some(change) = self.pair_change_since(pair_before) {
            self.discharged_energy -= change;
        }
        self.prev_contacts.retain(|c| map[c.i as usize] != u32::MAX && (c.is_wall() || map[c.j as usize] != u32::MAX));
        for c in &mut self.prev_contacts {
            c.i = map[c.i as usize];
            if !c.is_wall() {
                c.j = map[c.j as usize];
            }
        }
        self.active_contacts = self.prev_contacts.len();
        self.state_changed();
    }
}

/// The loads of an attempt's contacts on the walls (into `load`, one entry per wall) and the
/// walls' work on the particles, Σ P·v_wall; `global` maps the contacts' particle numbers to
/// the state's. Summed in contact order.
pub(super) fn wall_pending(walls: &Walls, cs: &[Contact], st: &State, global: &dyn Fn(u32) -> usize, load: &mut Vec<[f64; 6]>) -> f64 {
    load.clear();
    load.resize(walls.list.len(), [0.0; 6]);
    if walls.is_empty() {
        return 0.0;
    }
    let mut work = 0.0;
    let t = walls.time();
    for c in cs.iter().filter(|c| c.is_wall() && c.j - crate::contact::WALL >= BOX_FEATURES && c.lambda > 0.0) {
        let w = walls.wall_of(c.j - crate::contact::WALL);
        let i = global(c.i);
        let p = c.impulse();
        // (a turning wall's resisting angular impulse −M works at its rotation too)
        work += dot(p, c.vw) + dot(c.mr, c.ww);
        let point = add(st.position[i], scale(c.n, st.radius[i] + c.gap0));
        let m = &walls.list[w].motion;
        let centre = add(m.center, scale(m.velocity, t));
        let torque = sub(cross(sub(point, centre), scale(p, -1.0)), c.mr);
        let l = &mut load[w];
        for k in 0..3 {
            l[k] -= p[k];
            l[3 + k] += torque[k];
        }
    }
    work
}

/// Particle `i`'s mesh triangles `(wall, triangle)` in the rows `tri_start`/`tri_list` (none
/// before the rows are built).
#[inline]
pub(super) fn tri_row<'a>(tri_start: &[u32], tri_list: &'a [(u32, u32)], i: usize) -> &'a [(u32, u32)] {
    match tri_start.get(i..i + 2) {
        Some(&[a, b]) => &tri_list[a as usize..b as usize],
        _ => &[],
    }
}
