//! Smooth forces: gravity and the near-field attraction–repulsion (MODEL.md §2, book 2.4).
use crate::domain::Domain;
use crate::error::Error;
use crate::neighbor::Neighbors;
use crate::{par, Vec3};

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
        for (k, v) in [("alpha1", self.alpha1), ("beta1", self.beta1), ("alpha2", self.alpha2), ("beta2", self.beta2)] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(Error::input(format!("nearfield.{k}"), format!("{v} must be a finite number ≥ 0")));
            }
        }
        if !(self.cutoff > 0.0 && self.cutoff.is_finite()) {
            return Err(Error::input("nearfield.cutoff", format!("{} must be a finite number > 0", self.cutoff)));
        }
        if let Some(de) = self.equilibrium() {
            if self.cutoff < de {
                return Err(Error::input(
                    "nearfield.cutoff",
                    format!("{} is below the equilibrium separation d_e = {de:.6e}; choose d_e ≤ cutoff ≤ d_+", self.cutoff),
                ));
            }
        }
        Ok(())
    }
}

/// Smooth force on every particle: `force[i] = m_i g + Σ_j f(d_ij) n_ij` over neighbours
/// closer than the cutoff, summed per particle in neighbour order (deterministic).
pub fn smooth_forces(
    position: &[Vec3],
    mass: &[f64],
    gravity: Vec3,
    nearfield: Option<&NearField>,
    nb: &Neighbors,
    domain: &Domain,
    force: &mut [Vec3],
) {
    // (each particle reads its row: a few ns per neighbour, split from ~8192 / (1 + row)
    // particles; the default scenario's 2,500 spheres ran serially before)
    let weight = if nearfield.is_some() { 1 + nb.list.len() / force.len().max(1) } else { 1 };
    par::fill_heavy(force, weight, |i| {
        let m = mass[i];
        let mut f = [m * gravity[0], m * gravity[1], m * gravity[2]];
        if let Some(nf) = nearfield {
            let ri = position[i];
            let c2 = nf.cutoff * nf.cutoff;
            for &j in nb.of(i) {
                let d = domain.delta(ri, position[j as usize]);
                let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if d2 < c2 && d2 > 0.0 {
                    let dist = d2.sqrt();
                    let s = nf.force(dist) / dist;
                    f[0] += s * d[0];
                    f[1] += s * d[1];
                    f[2] += s * d[2];
                }
            }
        }
        f
    });
}

/// Near-field potential energy Σ_{i<j} V(d_ij) [energy].
pub fn nearfield_energy(position: &[Vec3], nf: &NearField, nb: &Neighbors, domain: &Domain) -> f64 {
    let c2 = nf.cutoff * nf.cutoff;
    par::sum(position.len(), |i| {
        let mut e = 0.0;
        for &j in nb.of(i) {
            if (j as usize) > i {
                let d = domain.delta(position[i], position[j as usize]);
                let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if d2 < c2 && d2 > 0.0 {
                    e += nf.potential(d2.sqrt());
                }
            }
        }
        e
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
