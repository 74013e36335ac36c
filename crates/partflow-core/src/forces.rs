//! Smooth forces (docs/model.md §1–2): a list of [`Term`]s, each adding its force on a particle,
//! each saying whether it changes within a step (depends on positions or velocities). The
//! step evaluates the list at the start of a step and, when a term changes within it, at
//! every fixed-point iterate; the fast path applies whenever the list does not change within
//! the step (or the scheme is explicit). A new smooth force (fluid drag, charges, a swarm's
//! propulsion) is one more variant of [`Term`], with its `add` and its two flags.
use crate::domain::Domain;
use crate::error::Error;
use crate::fluid::{Flow, Fluid};
use crate::ledger::Entry;
use crate::neighbor::Neighbors;
use crate::{cross, par, Vec3};

/// The most ledger entries the terms book their work into ([`Forces::booked`]: the fluid's
/// and the fields'); the schedules' per-step buffers are arrays of this size.
pub const MAX_BOOKED: usize = 2;

/// The vacuum permittivity ε₀ [F/m] (CODATA 2018).
pub const VACUUM_PERMITTIVITY: f64 = 8.8541878128e-12;

/// The Coulomb force between charges closer than a cutoff: F_i = k q_i q_j (r_i − r_j)/d³
/// with k = 1/(4π ε), from the potential k q_i q_j (1/d − 1/r_c), shifted to zero at the
/// cutoff so that a pair crossing it keeps the energy (the force itself jumps there).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coulomb {
    /// r_c [m], the centre-to-centre cutoff.
    pub cutoff: f64,
    /// ε [F/m] (default [`VACUUM_PERMITTIVITY`]).
    pub permittivity: f64,
}

impl Coulomb {
    /// k = 1/(4π ε) [N m²/C²].
    #[inline]
    pub fn k(&self) -> f64 {
        1.0 / (4.0 * std::f64::consts::PI * self.permittivity)
    }

    /// The pair potential of charges `qq` = q_i q_j at distance `d` < r_c [J].
    #[inline]
    pub fn potential(&self, qq: f64, d: f64) -> f64 {
        self.k() * qq * (1.0 / d - 1.0 / self.cutoff)
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.cutoff > 0.0 && self.cutoff.is_finite()) {
            return Err(Error::input("coulomb.cutoff", format!("{} must be a finite number > 0 (m)", self.cutoff)));
        }
        if !(self.permittivity > 0.0 && self.permittivity.is_finite() && self.k().is_finite()) {
            return Err(Error::input("coulomb.permittivity", format!("{} must be a finite number > 0 (F/m)", self.permittivity)));
        }
        Ok(())
    }
}

/// Near-field pair law: f(d) = α1 d^(−β1) − α2 d^(−β2) along n_ij (positive attracts),
/// acting for centre distance d < `cutoff`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NearField {
    /// α1 [force·length^β1], attraction.
    pub alpha1: f64,
    /// β1 [-].
    pub beta1: f64,
    /// α2 [force·length^β2], repulsion.
    pub alpha2: f64,
    /// β2 [-].
    pub beta2: f64,
    /// d_c [length], centre-to-centre cutoff.
    pub cutoff: f64,
}

/// d^(−β): by multiplication for whole β up to 16 (the book's laws have β = 1, 2), `powf`
/// otherwise. `powf` took ~12 % of the default scenario's samples (two calls per pair and
/// iteration); the products and the reciprocal round within a few ulps of it.
#[inline(always)]
fn inv_pow(d: f64, beta: f64) -> f64 {
    if beta == 1.0 {
        1.0 / d
    } else if beta == 2.0 {
        1.0 / (d * d)
    } else if beta == beta.trunc() && beta.abs() <= 16.0 {
        d.powi(-(beta as i32))
    } else {
        d.powf(-beta)
    }
}

impl NearField {
    /// Force magnitude f(d) [force]; positive pulls the pair together.
    #[inline]
    pub fn force(&self, d: f64) -> f64 {
        self.alpha1 * inv_pow(d, self.beta1) - self.alpha2 * inv_pow(d, self.beta2)
    }

    #[inline]
    fn antiderivative(alpha: f64, beta: f64, d: f64) -> f64 {
        if (beta - 1.0).abs() < 1e-12 {
            alpha * d.ln()
        } else {
            alpha * inv_pow(d, beta - 1.0) / (1.0 - beta)
        }
    }

    /// f(d)/d from d² (the factor of the separation vector), for d² < cutoff² and d² > 0.
    /// For β1 = 1, β2 = 2 (the book's laws) with one reciprocal: f(d)/d = (α1 − α2/d)/d² =
    /// s (α1 − α2 s) s with s = 1/d; this is most of the near-field's cost (the square root
    /// and three divisions per pair before; within a few ulps of [`force`](Self::force)/d).
    #[inline(always)]
    pub fn force_over_d(&self, d2: f64) -> f64 {
        let dist = d2.sqrt();
        if self.beta1 == 1.0 && self.beta2 == 2.0 {
            let s = 1.0 / dist;
            s * s * (self.alpha1 - self.alpha2 * s)
        } else {
            self.force(dist) / dist
        }
    }

    /// Pair potential V(d) [energy] with dV/dd = f(d), shifted so V(d_c) = 0.
    #[inline]
    pub fn potential(&self, d: f64) -> f64 {
        let v = |d| Self::antiderivative(self.alpha1, self.beta1, d) - Self::antiderivative(self.alpha2, self.beta2, d);
        v(d) - v(self.cutoff)
    }

    /// d_e = (α2/α1)^(1/(β2−β1)), where the force vanishes; `None` without both terms.
    pub fn equilibrium(&self) -> Option<f64> {
        (self.alpha1 > 0.0 && self.alpha2 > 0.0 && self.beta1 != self.beta2)
            .then(|| (self.alpha2 / self.alpha1).powf(1.0 / (self.beta2 - self.beta1)))
    }

    /// d_+ = (β2 α2 / (β1 α1))^(1/(β2−β1)), the loss of convexity.
    pub fn inflection(&self) -> Option<f64> {
        (self.alpha1 > 0.0 && self.alpha2 > 0.0 && self.beta1 > 0.0 && self.beta1 != self.beta2)
            .then(|| (self.beta2 * self.alpha2 / (self.beta1 * self.alpha1)).powf(1.0 / (self.beta2 - self.beta1)))
    }

    /// Checks ranges, and that the cutoff does not cut off the equilibrium neighbours.
    pub fn validate(&self) -> Result<(), Error> {
        self.validate_as("nearfield")
    }

    /// [`validate`](Self::validate) with errors under `key` (`interactions[1].nearfield`).
    pub fn validate_as(&self, key: &str) -> Result<(), Error> {
        for (k, v) in [("alpha1", self.alpha1), ("beta1", self.beta1), ("alpha2", self.alpha2), ("beta2", self.beta2)] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(Error::input(format!("{key}.{k}"), format!("{v} must be a finite number ≥ 0")));
            }
        }
        if !(self.cutoff > 0.0 && self.cutoff.is_finite()) {
            return Err(Error::input(format!("{key}.cutoff"), format!("{} must be a finite number > 0", self.cutoff)));
        }
        if let Some(de) = self.equilibrium() {
            if self.cutoff < de {
                return Err(Error::input(
                    format!("{key}.cutoff"),
                    format!("{} is below the equilibrium separation d_e = {de:.6e}; choose d_e ≤ cutoff ≤ d_+", self.cutoff),
                ));
            }
        }
        Ok(())
    }
}

/// The near-field laws of every pair of materials: `table[a * nm + b]` (`None`: no force).
#[derive(Debug, Clone, PartialEq)]
pub struct PairNearField {
    /// Materials.
    pub nm: usize,
    /// `nm²` laws, symmetric.
    pub table: Vec<Option<NearField>>,
}

impl PairNearField {
    /// The law between particles `i` and `j` (the material array is not read with one
    /// material).
    #[inline(always)]
    fn of(&self, material: &[u16], i: usize, j: usize) -> Option<&NearField> {
        if self.nm == 1 {
            self.table[0].as_ref()
        } else {
            self.table[material[i] as usize * self.nm + material[j] as usize].as_ref()
        }
    }

    /// The largest cutoff [length].
    pub fn reach(&self) -> f64 {
        self.table.iter().flatten().map(|nf| nf.cutoff).fold(0.0, f64::max)
    }
}

/// Pairs of a row taken at a time by [`nearfield_row`].
const ROW_CHUNK: usize = 32;

/// Particles per block of the force pass (its sums, 64 × 24 bytes, stay in the L1 cache).
const FORCE_BLOCK: usize = 64;

/// A row chunk's separations and factors: the caller's, for a block of rows (zeroing them for
/// every row was 1 % of the default scenario's instructions).
type RowScratch = ([Vec3; ROW_CHUNK], [f64; ROW_CHUNK]);

/// A zeroed [`RowScratch`] (every row writes an entry before it reads it).
fn row_scratch() -> RowScratch {
    ([[0.0; 3]; ROW_CHUNK], [0.0; ROW_CHUNK])
}

/// Adds to `f` the near-field force of one law on particle `i` from its whole neighbour row,
/// in row order. The row goes in chunks: separations first, then f(d)/d of the whole chunk
/// with no branch (pairs beyond the cutoff get 0), which the compiler turns into paired
/// square roots and divisions; a branch per pair on the cutoff and one square root and
/// division after another left the loop waiting on each (~19 ns a pair on the default
/// scenario). Adding 0 for a pair beyond the cutoff leaves the sum as it was. `P`: whether
/// the box has a periodic axis ([`Domain::delta_if`]: without one, no test per pair and axis,
/// 22 % of the row's instructions on the default scenario).
#[inline(always)]
fn nearfield_row<const P: bool>(nf: &NearField, i: usize, at: &At, f: &mut Vec3, (d, s): &mut RowScratch) {
    let (ri, c2) = (at.position[i], nf.cutoff * nf.cutoff);
    let book = nf.beta1 == 1.0 && nf.beta2 == 2.0;
    // (the sum in registers, and the chunk's arrays cut to the chunk: no bounds checks)
    let mut acc = *f;
    for row in at.nb.of(i).chunks(ROW_CHUNK) {
        let n = row.len();
        let (dn, sn) = (&mut d[..n], &mut s[..n]);
        for k in 0..n {
            let dk = at.domain.delta_if::<P>(ri, at.position[row[k] as usize]);
            dn[k] = dk;
            sn[k] = dk[0] * dk[0] + dk[1] * dk[1] + dk[2] * dk[2];
        }
        if book {
            for x in &mut s[..n] {
                let inside = *x < c2 && *x > 0.0;
                let v = nf.force_over_d(if inside { *x } else { 1.0 });
                *x = if inside { v } else { 0.0 };
            }
        } else {
            for x in &mut s[..n] {
                *x = if *x < c2 && *x > 0.0 { nf.force_over_d(*x) } else { 0.0 };
            }
        }
        for (sk, dk) in s[..n].iter().zip(&d[..n]) {
            acc[0] += sk * dk[0];
            acc[1] += sk * dk[1];
            acc[2] += sk * dk[2];
        }
    }
    *f = acc;
}

/// Whether this CPU has AVX2 (detected at run time, once: the standard library caches it).
#[inline(always)]
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`nearfield_row`], compiled for AVX2 where the CPU has it ([`has_avx2`]):
/// the same code, four square roots and divisions per instruction instead of two, and the
/// same sums bit for bit (Rust never fuses a multiply and an add, and every operation
/// rounds as IEEE 754 says on either path; tested). The build itself targets the baseline
/// x86-64, so the library runs on any x86-64 CPU.
#[inline(always)]
fn nearfield_row_fast<const P: bool>(nf: &NearField, i: usize, at: &At, f: &mut Vec3, buf: &mut RowScratch) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU has AVX2
        return unsafe { nearfield_row_avx2::<P>(nf, i, at, f, buf) };
    }
    nearfield_row::<P>(nf, i, at, f, buf)
}

/// [`nearfield_row`] with AVX2 enabled (see [`nearfield_row_fast`]).
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn nearfield_row_avx2<const P: bool>(nf: &NearField, i: usize, at: &At, f: &mut Vec3, buf: &mut RowScratch) {
    nearfield_row::<P>(nf, i, at, f, buf)
}

/// Adds to `f` the Coulomb force on particle `i` from its whole neighbour row, in row order
/// and in chunks as [`nearfield_row`] does (branch-free: a pair beyond the cutoff, or an
/// uncharged partner, adds 0). F_i = k q_i q_j (r_i − r_j)/d³, and d = r_j − r_i here.
#[inline(always)]
fn coulomb_row(cl: &Coulomb, i: usize, at: &At, f: &mut Vec3) {
    let qi = at.charge[i];
    if qi == 0.0 {
        return;
    }
    let (ri, c2, kq) = (at.position[i], cl.cutoff * cl.cutoff, -cl.k() * qi);
    let (mut d, mut s) = ([[0.0; 3]; ROW_CHUNK], [0.0; ROW_CHUNK]);
    let mut q = [0.0; ROW_CHUNK];
    for row in at.nb.of(i).chunks(ROW_CHUNK) {
        let n = row.len();
        for (k, &j) in row.iter().enumerate() {
            d[k] = at.domain.delta(ri, at.position[j as usize]);
            s[k] = d[k][0] * d[k][0] + d[k][1] * d[k][1] + d[k][2] * d[k][2];
            q[k] = at.charge[j as usize];
        }
        for k in 0..n {
            let x = s[k];
            let inside = x < c2 && x > 0.0;
            let y = if inside { x } else { 1.0 };
            let v = kq * q[k] / (y * y.sqrt());
            s[k] = if inside { v } else { 0.0 };
        }
        for k in 0..n {
            f[0] += s[k] * d[k][0];
            f[1] += s[k] * d[k][1];
            f[2] += s[k] * d[k][2];
        }
    }
}

/// The free velocity of a charge q (mass m) under the φ-scheme's magnetic force taken
/// implicitly: the x with x = y + x × b, b = φ Δt q B / m, where y holds everything else
/// (its exact solution, the Cayley map: x = (y + y × b + (y·b) b) / (1 + |b|²)). With the
/// trapezoidal rule a lone charge's speed is kept to round-off: the field does no work.
#[inline(always)]
pub fn magnetic_turn(y: Vec3, b: Vec3) -> Vec3 {
    let yb = cross(y, b);
    let (d, bb) = (y[0] * b[0] + y[1] * b[1] + y[2] * b[2], b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    let s = 1.0 / (1.0 + bb);
    std::array::from_fn(|c| (y[c] + yb[c] + d * b[c]) * s)
}

/// One smooth force.
#[derive(Debug, Clone, PartialEq)]
pub enum Term {
    /// m_i g: a uniform field.
    Gravity(Vec3),
    /// The near-field attraction–repulsion of every pair within its cutoff (2.4).
    NearField(PairNearField),
    /// The fluid's drag on each sphere (docs/model.md §9).
    Drag(Fluid),
    /// Buoyancy −ρ_f V g = `c` R³ with c = −(4π/3) ρ_f g.
    Buoyancy(Vec3),
    /// q E + q v × B of the external fields (`[forces]`).
    Field {
        /// E [V/m].
        e: Vec3,
        /// B [T].
        b: Vec3,
    },
    /// The Coulomb force between charges within the cutoff.
    Coulomb(Coulomb),
}

/// What a term may read of particle `i`.
#[derive(Clone, Copy)]
pub struct At<'a> {
    /// Positions (of the iterate).
    pub position: &'a [Vec3],
    /// Velocities (of the iterate).
    pub velocity: &'a [Vec3],
    /// Masses.
    pub mass: &'a [f64],
    /// Radii.
    pub radius: &'a [f64],
    /// Charges (empty without charges).
    pub charge: &'a [f64],
    /// Material indices.
    pub material: &'a [u16],
    /// Neighbour rows (within [`Forces::reach`] + skin).
    pub nb: &'a Neighbors,
    /// The box.
    pub domain: &'a Domain,
}

impl<'a> At<'a> {
    /// The state's own positions, velocities and masses (the start of a step, or a record).
    pub fn of_state(st: &'a crate::state::State, material: &'a [u16], nb: &'a Neighbors, domain: &'a Domain) -> Self {
        At::iterate(st, &st.position, &st.velocity, material, nb, domain)
    }

    /// The state's masses, radii and charges at the positions and velocities of an iterate.
    pub fn iterate(
        st: &'a crate::state::State,
        position: &'a [Vec3],
        velocity: &'a [Vec3],
        material: &'a [u16],
        nb: &'a Neighbors,
        domain: &'a Domain,
    ) -> Self {
        At { position, velocity, mass: &st.mass, radius: &st.radius, charge: &st.charge, material, nb, domain }
    }
}

impl Term {
    /// Whether the force changes with the positions within a step.
    pub fn depends_on_position(&self) -> bool {
        match self {
            Term::NearField(_) | Term::Coulomb(_) => true,
            Term::Drag(f) => f.flow.varies_in_space(),
            _ => false,
        }
    }

    /// Whether the force changes with the velocities within a step.
    pub fn depends_on_velocity(&self) -> bool {
        match self {
            Term::Drag(_) => true,
            Term::Field { b, .. } => *b != [0.0; 3],
            _ => false,
        }
    }

    /// The neighbour range the term needs [length] (0: none).
    pub fn reach(&self) -> f64 {
        match self {
            Term::NearField(nf) => nf.reach(),
            Term::Coulomb(c) => c.cutoff,
            _ => 0.0,
        }
    }

    /// The ledger entry the term's work goes to, step by step (None: gravity's work is its
    /// potential's change, booked along the path; a pair term's energy is its potential, a
    /// function of the state).
    pub fn entry(&self) -> Option<Entry> {
        match self {
            Term::Drag(_) | Term::Buoyancy(_) => Some(Entry::DragWork),
            Term::Field { .. } => Some(Entry::FieldWork),
            _ => None,
        }
    }

    /// Adds the term's force on particle `i` to `f`, neighbours in row order.
    pub fn add(&self, i: usize, at: &At, f: &mut Vec3) {
        self.add_block(i..i + 1, at, std::slice::from_mut(f), None, false)
    }

    /// Adds the term's force on particles `range` to `f` (`f[t]` for particle
    /// `range.start + t`), and to `part` where given (the increment alone, for the term's
    /// ledger entry); leaves out the magnetic force q v × B when `no_b` (the general pipeline
    /// takes it implicitly: [`magnetic_turn`]). One loop per term over a block of particles:
    /// the variant is decided once, and each particle's sum is the same, bit for bit, as the
    /// particle-by-particle one.
    #[inline]
    fn add_block(&self, range: std::ops::Range<usize>, at: &At, f: &mut [Vec3], part: Option<&mut [Vec3]>, no_b: bool) {
        // the kernel `k(i, f)` adds the force on particle i to f
        #[inline(always)]
        fn each(range: std::ops::Range<usize>, f: &mut [Vec3], part: Option<&mut [Vec3]>, mut k: impl FnMut(usize, &mut Vec3)) {
            let f = &mut f[..range.len()];
            match part {
                Some(p) => {
                    let p = &mut p[..range.len()];
                    for ((i, f), p) in range.zip(f.iter_mut()).zip(p.iter_mut()) {
                        let mut d = [0.0; 3];
                        k(i, &mut d);
                        *f = [f[0] + d[0], f[1] + d[1], f[2] + d[2]];
                        *p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
                    }
                }
                None => {
                    for (i, f) in range.zip(f.iter_mut()) {
                        k(i, f);
                    }
                }
            }
        }
        match self {
            Term::Gravity(g) => each(range, f, part, |i, f| {
                let m = at.mass[i];
                *f = [f[0] + m * g[0], f[1] + m * g[1], f[2] + m * g[2]];
            }),
            Term::NearField(table) => match (table.nm, table.table.first()) {
                // (one material: the law is looked up once, not per pair)
                // (and the box's periodicity decided once, not per pair)
                (1, Some(Some(nf))) => {
                    let mut buf = row_scratch();
                    if at.domain.any_periodic() {
                        each(range, f, part, |i, f| nearfield_row_fast::<true>(nf, i, at, f, &mut buf))
                    } else {
                        each(range, f, part, |i, f| nearfield_row_fast::<false>(nf, i, at, f, &mut buf))
                    }
                }
                (1, _) => {}
                _ => each(range, f, part, |i, f| {
                    let ri = at.position[i];
                    for &j in at.nb.of(i) {
                        if let Some(nf) = table.of(at.material, i, j as usize) {
                            let d = at.domain.delta(ri, at.position[j as usize]);
                            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                            if d2 < nf.cutoff * nf.cutoff && d2 > 0.0 {
                                let s = nf.force_over_d(d2);
                                f[0] += s * d[0];
                                f[1] += s * d[1];
                                f[2] += s * d[2];
                            }
                        }
                    }
                }),
            },
            Term::Drag(fluid) => match fluid.flow {
                // (a uniform flow read once for the block)
                Flow::Uniform(u) => each(range, f, part, |i, f| {
                    let d = fluid.drag_at(at.radius[i], u, at.velocity[i]);
                    *f = [f[0] + d[0], f[1] + d[1], f[2] + d[2]];
                }),
                _ => each(range, f, part, |i, f| {
                    let d = fluid.drag(at.radius[i], at.position[i], at.velocity[i]);
                    *f = [f[0] + d[0], f[1] + d[1], f[2] + d[2]];
                }),
            },
            Term::Buoyancy(c) => each(range, f, part, |i, f| {
                let r3 = at.radius[i] * at.radius[i] * at.radius[i];
                *f = [f[0] + c[0] * r3, f[1] + c[1] * r3, f[2] + c[2] * r3];
            }),
            Term::Field { e, b } => each(range, f, part, |i, f| {
                let q = at.charge[i];
                if q != 0.0 {
                    let vb = if no_b { [0.0; 3] } else { cross(at.velocity[i], *b) };
                    *f = std::array::from_fn(|c| f[c] + q * (e[c] + vb[c]));
                }
            }),
            Term::Coulomb(cl) => each(range, f, part, |i, f| coulomb_row(cl, i, at, f)),
        }
    }

    /// The term's potential energy [energy], if it has one that the ledger does not book
    /// along the path (gravity's is booked step by step): Σ_{i<j} V(d_ij) for the near-field.
    pub fn pair_energy(&self, at: &At) -> f64 {
        match self {
            Term::Coulomb(cl) => pair_sum(at, |i, j, d2| {
                let (qi, qj) = (at.charge[i], at.charge[j]);
                (qi != 0.0 && qj != 0.0 && d2 < cl.cutoff * cl.cutoff).then(|| cl.potential(qi * qj, d2.sqrt()))
            }),
            Term::NearField(table) => pair_sum(at, |i, j, d2| {
                let nf = table.of(at.material, i, j)?;
                (d2 < nf.cutoff * nf.cutoff).then(|| nf.potential(d2.sqrt()))
            }),
            _ => 0.0,
        }
    }
}

/// Σ_{i<j} of `v(i, j, d²)` over the neighbour rows' pairs apart (d² > 0) where it is Some,
/// summed per particle in row order and over particles as `par::sum` does: a pair term's
/// energy, near-field and Coulomb alike.
fn pair_sum(at: &At, v: impl Fn(usize, usize, f64) -> Option<f64> + Sync + Send) -> f64 {
    par::sum(at.position.len(), |i| {
        let mut e = 0.0;
        for &j in at.nb.of(i) {
            let j = j as usize;
            if j > i {
                let d = at.domain.delta(at.position[i], at.position[j]);
                let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if d2 > 0.0 {
                    if let Some(x) = v(i, j, d2) {
                        e += x;
                    }
                }
            }
        }
        e
    })
}

/// The smooth forces of a run: gravity first, then the other terms, summed in that order.
#[derive(Debug, Clone, PartialEq)]
pub struct Forces {
    terms: Vec<Term>,
    // what the step asks every step, from the terms (they do not change after `new`)
    vary: bool,
    gravity_only: bool,
    reach: f64,
    booked: Vec<Entry>,
    /// Per term: the index in `booked` of its entry.
    slots: Vec<Option<usize>>,
}

impl Forces {
    /// Gravity `g`, the near-field `table` where any pair has one, and what `env` holds
    /// (drag, buoyancy, the external fields, the Coulomb force).
    pub fn new(g: Vec3, nearfield: PairNearField, env: &Environment) -> Self {
        let mut terms = vec![Term::Gravity(g)];
        if nearfield.table.iter().any(|x| x.is_some()) {
            terms.push(Term::NearField(nearfield));
        }
        if let Some(fluid) = &env.fluid {
            terms.push(Term::Drag(fluid.clone()));
            if fluid.buoyancy && fluid.density > 0.0 && g != [0.0; 3] {
                let c = -4.0 / 3.0 * std::f64::consts::PI * fluid.density;
                terms.push(Term::Buoyancy([c * g[0], c * g[1], c * g[2]]));
            }
        }
        if env.electric_field != [0.0; 3] || env.magnetic_field != [0.0; 3] {
            terms.push(Term::Field { e: env.electric_field, b: env.magnetic_field });
        }
        if let Some(c) = env.coulomb {
            terms.push(Term::Coulomb(c));
        }
        let vary = terms.iter().any(|t| t.depends_on_position() || t.depends_on_velocity());
        let gravity_only = terms.iter().all(|t| matches!(t, Term::Gravity(_)));
        let reach = terms.iter().map(Term::reach).fold(0.0, f64::max);
        let mut booked: Vec<Entry> = Vec::new();
        for e in terms.iter().filter_map(Term::entry) {
            if !booked.contains(&e) {
                booked.push(e);
            }
        }
        assert!(booked.len() <= MAX_BOOKED);
        let slots = terms.iter().map(|t| t.entry().and_then(|e| booked.iter().position(|&b| b == e))).collect();
        Forces { terms, vary, gravity_only, reach, booked, slots }
    }

    /// The ledger entries the terms book their work into, each once, in term order.
    pub fn booked(&self) -> &[Entry] {
        &self.booked
    }

    /// The terms, in summation order.
    pub fn terms(&self) -> &[Term] {
        &self.terms
    }

    /// Whether some term changes within a step (then the φ-scheme re-evaluates the forces at
    /// every iterate).
    pub fn vary_within_step(&self) -> bool {
        self.vary
    }

    /// Whether some term changes with the velocities (drag, a magnetic field): the fixed
    /// point then also converges on the free velocities.
    pub fn velocity_dependent(&self) -> bool {
        self.terms.iter().any(Term::depends_on_velocity)
    }

    /// Whether the forces are m g alone (computed where they are used, no array).
    pub fn gravity_only(&self) -> bool {
        self.gravity_only
    }

    /// The neighbour range the terms need [length].
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// The potential energies of the pair terms [energy]: (near-field, Coulomb).
    pub fn pair_energies(&self, at: &At) -> (f64, f64) {
        let mut e = (0.0, 0.0);
        for t in &self.terms {
            match t {
                Term::NearField(_) => e.0 += t.pair_energy(at),
                Term::Coulomb(_) => e.1 += t.pair_energy(at),
                _ => {}
            }
        }
        e
    }

    /// Whether a term acts between charges (`[coulomb]`).
    pub fn coulomb(&self) -> bool {
        self.terms.iter().any(|t| matches!(t, Term::Coulomb(_)))
    }

    /// `force[i]` = Σ of the terms on particle i, for every particle (deterministic: each
    /// particle's sum in term and neighbour order).
    pub fn evaluate(&self, at: &At, force: &mut [Vec3]) {
        self.evaluate_parts(at, force, &mut []);
    }

    /// [`evaluate`](Self::evaluate), and `parts[q][i]` = the share of the terms that book into
    /// `booked()[q]` (one evaluation of each term: its increment goes to both).
    pub fn evaluate_parts(&self, at: &At, force: &mut [Vec3], parts: &mut [Vec<Vec3>]) {
        self.evaluate_opt(at, force, parts, false, false);
    }

    /// [`evaluate_parts`](Self::evaluate_parts) without the magnetic force q v × B, which the
    /// general pipeline solves for implicitly ([`magnetic_turn`]).
    pub fn evaluate_parts_without_b(&self, at: &At, force: &mut [Vec3], parts: &mut [Vec<Vec3>]) {
        self.evaluate_opt(at, force, parts, true, false);
    }

    /// The magnetic field B of the terms [T] (None without one).
    pub fn magnetic_field(&self) -> Option<Vec3> {
        self.terms.iter().find_map(|t| match t {
            Term::Field { b, .. } if *b != [0.0; 3] => Some(*b),
            _ => None,
        })
    }

    /// [`evaluate_parts`](Self::evaluate_parts), and returns the largest acceleration
    /// max |F_i| / m_i [length/time²] of the sums, NaN if a force is not finite (the fast
    /// path's bound, in the same pass).
    pub fn evaluate_parts_accel(&self, at: &At, force: &mut [Vec3], parts: &mut [Vec<Vec3>]) -> f64 {
        self.evaluate_opt(at, force, parts, false, true)
    }

    fn evaluate_opt(&self, at: &At, force: &mut [Vec3], parts: &mut [Vec<Vec3>], no_b: bool, accel: bool) -> f64 {
        // (each particle reads its row: a few ns per neighbour, split from ~8192 / (1 + row)
        // particles; the default scenario's 2,500 spheres ran serially before)
        let weight = if self.reach() > 0.0 { 1 + at.nb.list.len() / force.len().max(1) } else { 1 };
        let np = parts.len().min(self.booked.len());
        let parts = &mut parts[..np];
        let slot = &self.slots;
        // blocks of particles short enough that their sums stay in the first-level cache
        par::blocks_with_parts::<Vec3, MAX_BOOKED, _>(force, parts, FORCE_BLOCK, weight, |range, f, ps| {
            let mut it = self.terms.iter().zip(slot);
            // the first term's force as it is (not 0 + it: the sign of a zero is kept)
            match it.next() {
                Some((Term::Gravity(g), _)) => {
                    for (i, f) in range.clone().zip(f.iter_mut()) {
                        let m = at.mass[i];
                        *f = [m * g[0], m * g[1], m * g[2]];
                    }
                }
                Some((t, _)) => {
                    f.fill([0.0; 3]);
                    t.add_block(range.clone(), at, f, None, no_b);
                }
                None => f.fill([0.0; 3]),
            }
            for p in ps.iter_mut() {
                p.fill([0.0; 3]);
            }
            for (t, q) in it {
                // a term with a ledger entry: its increment, added to the sum and its part
                let part = match q {
                    Some(q) if *q < ps.len() => Some(&mut *ps[*q]),
                    _ => None,
                };
                t.add_block(range.clone(), at, f, part, no_b);
            }
            if !accel {
                return 0.0;
            }
            let mut a = 0.0f64;
            for (i, f) in range.zip(f.iter()) {
                if !(f[0].is_finite() && f[1].is_finite() && f[2].is_finite()) {
                    return f64::NAN;
                }
                a = a.max(crate::norm(*f) / at.mass[i]);
            }
            a
        })
    }
}

/// What surrounds the particles besides gravity: a fluid (`[fluid]`), external electric and
/// magnetic fields (`[forces]`) and the charges' Coulomb force (`[coulomb]`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Environment {
    /// The fluid, if any.
    pub fluid: Option<Fluid>,
    /// E [V/m] (default zero).
    pub electric_field: Vec3,
    /// B [T] (default zero).
    pub magnetic_field: Vec3,
    /// The Coulomb force between charges within a cutoff, if any.
    pub coulomb: Option<Coulomb>,
    /// Hold the particles' charges even when no particle has one yet (pours bring them).
    pub charged: bool,
}

impl Environment {
    /// Whether the particles carry charges in this run (any field or force of charges, or
    /// `charged`).
    pub fn charges(&self) -> bool {
        self.charged || self.coulomb.is_some() || self.electric_field != [0.0; 3] || self.magnetic_field != [0.0; 3]
    }

    /// Checks ranges (a grid flow against the box `[lower, upper]`).
    pub fn validate(&self, lower: Vec3, upper: Vec3) -> Result<(), Error> {
        if let Some(f) = &self.fluid {
            f.validate(lower, upper)?;
        }
        for (key, v) in [("forces.electric_field", self.electric_field), ("forces.magnetic_field", self.magnetic_field)] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(Error::input(key, "must be finite"));
            }
        }
        if let Some(c) = &self.coulomb {
            c.validate()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-reciprocal form of f(d)/d agrees with f(d)/d to a few ulps of its terms (the
    /// two terms nearly cancel at d_e, so the bound is on them, not on their difference).
    #[test]
    fn force_over_d_matches_force() {
        let nf = NearField { alpha1: 1e-3, beta1: 1.0, alpha2: 1.1e-5, beta2: 2.0, cutoff: 0.02 };
        for d in [1e-4, 0.004, 0.0109, 0.011, 0.0137, 0.0199] {
            let (a, b) = (nf.force_over_d(d * d), nf.force(d) / d);
            let scale = nf.alpha1 / (d * d) + nf.alpha2 / (d * d * d);
            assert!((a - b).abs() <= 1e-15 * scale, "d {d}: {a} vs {b}");
        }
        let other = NearField { alpha1: 2.0, beta1: 1.5, alpha2: 0.1, beta2: 3.0, cutoff: 1.0 };
        assert_eq!(other.force_over_d(0.25), other.force(0.5) / 0.5);
    }

    /// The AVX2 build of the near-field row gives the baseline's sums bit for bit, and so does
    /// the row without periodic tests in a box without a periodic axis (all pairs of 300
    /// spheres scattered in a periodic and in a walled box, partly beyond the cutoff; the
    /// book's law and a `powf` one). On a CPU without AVX2 the fast row is the baseline's, and
    /// the walled box's comparison still tests the row without periodic tests.
    #[test]
    fn nearfield_row_avx2_is_bit_identical() {
        let n = 300;
        let mut x = 0x2545f4914f6cdd1du64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let position: Vec<Vec3> = (0..n).map(|_| [next() * 0.1, next() * 0.1, next() * 0.1]).collect();
        let (velocity, mass, radius) = (vec![[0.0; 3]; n], vec![1.0; n], vec![0.002; n]);
        let material = vec![0u16; n];
        let mut nb = Neighbors { start: vec![0], list: Vec::new() };
        for i in 0..n {
            nb.list.extend((0..n as u32).filter(|&j| j as usize != i));
            nb.start.push(nb.list.len() as u32);
        }
        for periodic in [[true; 3], [false; 3]] {
            let domain = Domain::new([0.0; 3], [0.1; 3], periodic).unwrap();
            let at = At {
                position: &position,
                velocity: &velocity,
                mass: &mass,
                radius: &radius,
                charge: &[],
                material: &material,
                nb: &nb,
                domain: &domain,
            };
            for nf in [
                NearField { alpha1: 1e-3, beta1: 1.0, alpha2: 1.1e-5, beta2: 2.0, cutoff: 0.03 },
                NearField { alpha1: 2e-4, beta1: 1.5, alpha2: 1e-7, beta2: 3.0, cutoff: 0.04 },
            ] {
                for i in 0..n {
                    let (mut a, mut b, mut c) = ([0.0; 3], [0.0; 3], [0.0; 3]);
                    let mut buf = row_scratch();
                    nearfield_row::<true>(&nf, i, &at, &mut a, &mut buf);
                    if domain.any_periodic() {
                        nearfield_row_fast::<true>(&nf, i, &at, &mut b, &mut buf);
                        c = b;
                    } else {
                        // (the row without the periodic tests gives the general one's bits)
                        nearfield_row_fast::<false>(&nf, i, &at, &mut b, &mut buf);
                        nearfield_row::<false>(&nf, i, &at, &mut c, &mut buf);
                    }
                    assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "particle {i}");
                    assert_eq!(a.map(f64::to_bits), c.map(f64::to_bits), "particle {i}");
                    assert!(a != [0.0; 3]);
                }
            }
        }
    }

    /// The multiplied powers agree with `powf` to a few ulps (whole β), and are `powf`
    /// itself otherwise. (That the potential stays the force's antiderivative, through these
    /// powers, is `nearfield_potential_matches_force` in tests/many_body.rs.)
    #[test]
    fn inv_pow_matches_powf() {
        for beta in [1.0, 2.0, 3.0, 6.0, 12.0, 16.0, -2.0, 0.0, 0.5, 1.5, 2.7, 17.0] {
            for d in [1e-3, 0.0137, 0.5, 1.0, 3.3, 250.0] {
                let (a, b) = (inv_pow(d, beta), d.powf(-beta));
                assert!((a - b).abs() <= 1e-14 * b.abs(), "beta {beta}, d {d}: {a} vs {b}");
            }
        }
    }
}
