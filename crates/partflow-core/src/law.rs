//! The contact law of a pair, composed of sub-models as LAMMPS's `granular` pair style
//! composes normal, damping, tangential, rolling and heat models: a [`NormalLaw`] (what end
//! velocity an impact aims at), a [`FrictionLaw`] (how much tangential impulse the normal
//! impulse allows) and a [`Resistance`] (rolling and twisting, for rotating spheres).
//! [`crate::contact::Contact::update`] is the one place that calls them; a new sub-model
//! (heat from dissipation) is one more field here and one more call there. Dispatch is static (enums), so the solver's inner loop still inlines.
//!
//! Laws are looked up per contact in a [`LawTable`]: one entry per ordered pair of materials
//! and one per material against the walls (docs/model.md §3–5; the scenario layer resolves
//! the table, mixing two materials without an `[[interactions]]` entry).
use crate::params::Material;
use crate::{scale, Vec3};

/// The normal sub-model: the end-of-step closing velocity an impact aims at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NormalLaw {
    /// Restitution with a finite contact time δt = γΔt (2.5–2.19, 2.50).
    Restitution(Restitution),
}

/// e(Δv_n) = max(e_o (1 − Δv_n / v*), e⁻) (2.50); constant e where v* = ∞.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Restitution {
    /// e_o, the low-speed coefficient, in [0, 1].
    pub e: f64,
    /// v* [length/time]; `f64::INFINITY`: constant e.
    pub v_star: f64,
    /// e⁻, the lower bound of the velocity-dependent law.
    pub e_min: f64,
}

impl Restitution {
    /// e at approach speed `dvn` ≥ 0.
    #[inline]
    pub fn at(&self, dvn: f64) -> f64 {
        if self.v_star.is_finite() {
            (self.e * (1.0 - dvn / self.v_star)).max(self.e_min)
        } else {
            self.e
        }
    }
}

impl NormalLaw {
    /// The closing velocity at the end of the step of an impact that starts closing at `w0`
    /// under the closing acceleration `a` of the smooth forces:
    /// w_end = −e (w0 + a δt1) + a (Δt − δt1), δt1 = γΔt / (1 + e).
    #[inline]
    pub fn bounce(&self, w0: f64, a: f64, dt: f64, gamma: f64) -> f64 {
        match self {
            NormalLaw::Restitution(r) => {
                let e = r.at(w0.max(0.0));
                let dt1 = gamma * dt / (1.0 + e);
                -e * (w0 + a * dt1) + a * (dt - dt1)
            }
        }
    }
}

/// The tangential sub-model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrictionLaw {
    /// No tangential impulse.
    Frictionless,
    /// Stick–slip (2.31–2.49): stick while the sticking impulse is at most μ_s λ, else slide
    /// with μ_d λ (never more than the sticking impulse, so friction never reverses the
    /// sliding).
    StickSlip {
        /// μ_s > 0.
        mu_s: f64,
        /// μ_d ∈ [0, μ_s].
        mu_d: f64,
    },
}

impl FrictionLaw {
    /// Whether the law can give a tangential impulse at normal impulse `lam`.
    #[inline]
    pub fn acts(&self, lam: f64) -> bool {
        matches!(self, FrictionLaw::StickSlip { .. }) && lam > 0.0
    }

    /// The friction impulse on i, given the sticking impulse `js` (the one that gives the pair
    /// its sticking tangential velocity, pushing i) and the normal impulse `lam`. Once a
    /// contact slides in a step it keeps sliding for the rest of it (`slipping`): the jump
    /// from μ_s to μ_d would otherwise make the iteration flip-flop.
    #[inline]
    pub fn impulse(&self, js: Vec3, lam: f64, slipping: &mut bool) -> Vec3 {
        match *self {
            FrictionLaw::Frictionless => [0.0; 3],
            FrictionLaw::StickSlip { mu_s, mu_d } => {
                let js_n = crate::norm(js);
                if !*slipping && js_n <= mu_s * lam {
                    scale(js, -1.0)
                } else if js_n > 0.0 {
                    *slipping = true;
                    scale(js, -(mu_d * lam).min(js_n) / js_n)
                } else {
                    [0.0; 3]
                }
            }
        }
    }
}

/// The rolling and twisting sub-model (read only when the spheres rotate): a resisting
/// angular impulse that stops the relative rolling (tangential part of ω_i − ω_j) and
/// twisting (normal part) when it can within μ_r R_eff λ and μ_tw R_eff λ, else acts at
/// the bound (the constant-torque model of Ai et al. 2011 as an impulse with stick: no creep
/// and no oscillation at rest).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resistance {
    /// μ_r ≥ 0.
    pub rolling: f64,
    /// μ_tw ≥ 0.
    pub twisting: f64,
}

impl Resistance {
    /// Whether the sub-model can give an angular impulse.
    #[inline]
    pub fn acts(&self) -> bool {
        self.rolling > 0.0 || self.twisting > 0.0
    }

    /// The angular impulse that stops `stick` (the one that gives a common angular velocity)
    /// within `bound` (μ R_eff λ), else `bound` along it.
    #[inline]
    pub fn limit(stick: Vec3, bound: f64) -> Vec3 {
        let s = crate::norm(stick);
        if s <= bound {
            stick
        } else {
            scale(stick, bound / s)
        }
    }
}

/// The law of one pair of materials (or of a material against the walls).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    /// Normal sub-model.
    pub normal: NormalLaw,
    /// Tangential sub-model.
    pub friction: FrictionLaw,
    /// Rolling and twisting resistance (with rotation on).
    pub resistance: Resistance,
}

impl From<&Material> for ContactLaw {
    fn from(m: &Material) -> Self {
        ContactLaw {
            normal: NormalLaw::Restitution(Restitution { e: m.restitution, v_star: m.restitution_velocity, e_min: m.restitution_min }),
            friction: if m.friction_static > 0.0 {
                FrictionLaw::StickSlip { mu_s: m.friction_static, mu_d: m.friction_dynamic }
            } else {
                FrictionLaw::Frictionless
            },
            resistance: Resistance { rolling: m.rolling_friction, twisting: m.twisting_friction },
        }
    }
}

/// The contact laws of a run: `nm × nm` pair entries (row-major, symmetric), then `nm` wall
/// entries. A contact carries its entry's index ([`LawTable::pair`], [`LawTable::wall`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LawTable {
    /// Materials.
    pub nm: usize,
    /// γ = δt / Δt.
    pub gamma: f64,
    /// The laws.
    pub laws: Vec<ContactLaw>,
}

impl LawTable {
    /// Index of the law between particles `i` and `j` of materials `material` (not read with
    /// one material).
    #[inline(always)]
    pub fn pair(&self, material: &[u16], i: usize, j: usize) -> u32 {
        if self.nm == 1 {
            0
        } else {
            (material[i] as usize * self.nm + material[j] as usize) as u32
        }
    }
    /// Index of the law between particle `i` and the walls.
    #[inline(always)]
    pub fn wall(&self, material: &[u16], i: usize) -> u32 {
        if self.nm == 1 {
            1
        } else {
            (self.nm * self.nm + material[i] as usize) as u32
        }
    }
}
