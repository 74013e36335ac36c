//! The contact law of a pair, composed of sub-models as LAMMPS's `granular` pair style
//! composes normal, damping, tangential, rolling and heat models: a [`NormalLaw`] (what end
//! velocity an impact aims at), a [`FrictionLaw`] (how much tangential impulse the normal
//! impulse allows) and a [`Resistance`] (rolling and twisting, for rotating spheres).
//! [`crate::contact::Contact::update`] is the one place that calls them; a new sub-model
//! (heat from dissipation) is one more field here and one more call there. Dispatch is static (enums), so the solver's inner loop still inlines.
//!
//! Laws are looked up per contact in a [`LawTable`]: one entry per ordered pair of materials
//! and one per material against the walls (docs/model.md §3–5), made from the
//! [`Materials`] that [`resolve`] completes from what a scenario gives: each material's own law, the pairs `[[interactions]]` names
//! (some keys each), `[domain.walls]`'s keys; a pair without an entry gets [`mix`] of its
//! two materials.
use crate::error::Error;
use crate::forces::NearField;
use crate::params::{Material, Materials};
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

/// The law of a pair of materials without an `[[interactions]]` entry: the arithmetic mean of
/// each coefficient, and of 1/v* (a constant law, v* = ∞, has slope 0). The mean is symmetric,
/// gives a material's own law against itself, and keeps every range both laws satisfy
/// (e⁻ ≤ e, μ_d ≤ μ_s), which a geometric or harmonic mean of μ_d and μ_s need not order the
/// same way as the mean of the ranges' ends.
pub fn mix(a: &Material, b: &Material) -> Material {
    let (va, vb) = (a.restitution_velocity, b.restitution_velocity);
    let slope = 0.5 * (1.0 / va + 1.0 / vb);
    let v_star = if slope.is_infinite() {
        // (a v* near the floats' least: 1/v* overflows, the mean of the slopes does not)
        if va.is_infinite() {
            2.0 * vb
        } else if vb.is_infinite() {
            2.0 * va
        } else {
            2.0 * va * (vb / (va + vb))
        }
    } else if slope > 0.0 {
        1.0 / slope
    } else {
        f64::INFINITY
    };
    let mut m = LawKeys::default();
    for ((name, x), (_, y)) in law_values(a).into_iter().zip(law_values(b)) {
        m.set(name, if name == "restitution_velocity" { v_star } else { 0.5 * (x + y) });
    }
    m.complete().expect("every key set")
}

/// The keys of a contact law, declared once: [`LawKeys`] (some of them given), its names, and
/// the (name, value) list of a [`Material`] follow. A new key is a field of [`Material`] and a
/// line here (and its line in the scenario schema); [`mix`] takes its mean.
macro_rules! law_keys {
    ($($name:ident: $doc:literal),* $(,)?) => {
        /// Some keys of a contact law (`None`: not given): an `[[interactions]]` entry's or
        /// `[domain.walls]`'s, each replacing the same key of the law it overrides.
        #[derive(Debug, Clone, Copy, Default, PartialEq)]
        pub struct LawKeys {
            $(#[doc = $doc] pub $name: Option<f64>,)*
        }

        impl LawKeys {
            /// The names of the keys, as the scenario writes them.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($name)),*];

            /// Sets key `name` (one of [`LawKeys::NAMES`]); false for an unknown name.
            pub fn set(&mut self, name: &str, v: f64) -> bool {
                match name {
                    $(stringify!($name) => self.$name = Some(v),)*
                    _ => return false,
                }
                true
            }

            /// `base` with the given keys replaced.
            pub fn over(&self, base: &Material) -> Material {
                Material { $($name: self.$name.unwrap_or(base.$name),)* }
            }

            /// The law of these keys when every one is given, else the name of one missing.
            pub fn complete(&self) -> Result<Material, &'static str> {
                Ok(Material { $($name: self.$name.ok_or(stringify!($name))?,)* })
            }
        }

        /// Each key of law `m` with its value, in [`LawKeys::NAMES`]' order.
        pub fn law_values(m: &Material) -> Vec<(&'static str, f64)> {
            vec![$((stringify!($name), m.$name)),*]
        }
    };
}

law_keys! {
    restitution: "e_o.",
    restitution_velocity: "v* [length/time].",
    restitution_min: "e⁻.",
    friction_static: "μ_s.",
    friction_dynamic: "μ_d.",
    rolling_friction: "μ_r.",
    twisting_friction: "μ_tw.",
}

/// One `[[interactions]]` entry: a pair of materials, the keys of its law it gives, and its
/// near-field (`None`: the run's `[nearfield]`; `Some(None)`: none for this pair).
#[derive(Debug, Clone, PartialEq)]
pub struct Interaction {
    /// The two materials (indices into [`LawSpec::names`]).
    pub pair: [usize; 2],
    /// The keys it gives, over the pair's mix.
    pub law: LawKeys,
    /// Its near-field: `None` when not given.
    pub nearfield: Option<Option<NearField>>,
}

/// What a scenario gives of its laws, before [`resolve`] completes them.
#[derive(Debug, Clone, PartialEq)]
pub struct LawSpec {
    /// Material names, by index.
    pub names: Vec<String>,
    /// Each material's own law (its contacts with its own kind).
    pub own: Vec<Material>,
    /// The run's near-field (`[nearfield]`), for every pair without its own.
    pub nearfield: Option<NearField>,
    /// The `[[interactions]]` entries, in the scenario's order (errors name them by index).
    pub interactions: Vec<Interaction>,
    /// `[domain.walls] material`: the walls meet material a with the law of the pair (a, it)
    /// instead of a's own.
    pub wall_material: Option<usize>,
    /// The keys `[domain.walls]` gives, over each material's wall law.
    pub wall: LawKeys,
}

/// The laws of every pair and of every material against the walls: a pair named by an
/// `[[interactions]]` entry has [`mix`] of its materials overridden by the entry's keys (and
/// its near-field, when it gives one); any other pair has the mix (a material against itself:
/// its own law) and the run's near-field. The walls meet material a with a's own law, or the
/// pair's (a, `wall_material`), overridden by `[domain.walls]`'s keys (e⁻ then at most e).
/// Every completed law is checked, naming the scenario table it came from.
pub fn resolve(spec: &LawSpec) -> Result<Materials, Error> {
    let nm = spec.names.len();
    if nm == 0 || nm > u16::MAX as usize || spec.own.len() != nm {
        return Err(Error::input("materials", format!("{nm} materials with {} laws (1 to {} allowed)", spec.own.len(), u16::MAX)));
    }
    let (own, both) = (&spec.own, |k: usize| (k / nm, k % nm));
    let mut pair: Vec<Material> = (0..nm * nm)
        .map(|k| match both(k) {
            (a, b) if a == b => own[a],
            (a, b) => mix(&own[a], &own[b]),
        })
        .collect();
    let mut nearfield = vec![spec.nearfield; nm * nm];
    let mut named = vec![usize::MAX; nm * nm];
    for (k, x) in spec.interactions.iter().enumerate() {
        let key = format!("interactions[{k}]");
        let [a, b] = x.pair;
        if a >= nm || b >= nm {
            return Err(Error::input(format!("{key}.pair"), format!("material index out of range (there are {nm})")));
        }
        if named[a * nm + b] != usize::MAX {
            return Err(Error::input(format!("{key}.pair"), format!("the pair is already interactions[{}]", named[a * nm + b])));
        }
        // (over the mix even for a material with itself, as the scenario layer did)
        let law = x.law.over(&mix(&own[a], &own[b]));
        law.validate(&key)?;
        for (i, j) in [(a, b), (b, a)] {
            named[i * nm + j] = k;
            pair[i * nm + j] = law;
            if let Some(nf) = x.nearfield {
                nearfield[i * nm + j] = nf;
            }
        }
        if let Some(Some(nf)) = &x.nearfield {
            nf.validate_as(&format!("{key}.nearfield"))?;
        }
    }
    if let Some(w) = spec.wall_material {
        if w >= nm {
            return Err(Error::input("domain.walls.material", format!("material index {w} out of range (there are {nm})")));
        }
    }
    let wall = (0..nm)
        .map(|a| {
            let base = spec.wall_material.map_or(own[a], |w| pair[a * nm + w]);
            let mut law = spec.wall.over(&base);
            law.restitution_min = law.restitution_min.min(law.restitution);
            law.validate("domain.walls").map(|()| law)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let table = Materials { names: spec.names.clone(), pair, wall, nearfield };
    table.validate()?;
    Ok(table)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law(e: f64, v_star: f64, mu_s: f64, mu_d: f64) -> Material {
        Material {
            restitution_velocity: v_star,
            friction_static: mu_s,
            friction_dynamic: mu_d,
            restitution_min: 0.1,
            ..Material::elastic(e)
        }
    }

    #[test]
    fn the_mix_is_the_mean_symmetric_and_keeps_the_ranges() {
        let (a, b) = (law(0.9, f64::INFINITY, 0.8, 0.6), law(0.4, 2.0, 0.2, 0.2));
        let m = mix(&a, &b);
        assert_eq!(m, mix(&b, &a));
        assert_eq!((m.restitution, m.friction_static, m.friction_dynamic), (0.65, 0.5, 0.4));
        // the mean of the slopes 1/v*: (0 + 1/2) / 2
        assert_eq!(m.restitution_velocity, 4.0);
        assert!(m.friction_dynamic <= m.friction_static && m.restitution_min <= m.restitution);
        // two constant laws mix to a constant one; a v* whose slope overflows still mixes
        assert_eq!(mix(&a, &a).restitution_velocity, f64::INFINITY);
        let tiny = law(0.5, 1e-310, 0.0, 0.0);
        assert_eq!(mix(&tiny, &a).restitution_velocity, 2e-310);
        assert!(mix(&tiny, &tiny).restitution_velocity > 0.0);
    }

    fn spec() -> LawSpec {
        LawSpec {
            names: vec!["glass".into(), "rubber".into(), "steel".into()],
            own: vec![law(0.9, f64::INFINITY, 0.4, 0.3), law(0.4, f64::INFINITY, 0.8, 0.8), law(0.7, f64::INFINITY, 0.2, 0.1)],
            nearfield: None,
            interactions: vec![],
            wall_material: None,
            wall: LawKeys::default(),
        }
    }

    #[test]
    fn pairs_take_the_mix_unless_an_interaction_gives_keys() {
        let mut s = spec();
        s.interactions.push(Interaction { pair: [1, 0], law: LawKeys { restitution: Some(0.55), ..LawKeys::default() }, nearfield: None });
        let t = resolve(&s).unwrap();
        let nm = 3;
        assert_eq!(t.pair[0], s.own[0]);
        assert_eq!(t.pair[nm + 2], mix(&s.own[1], &s.own[2]));
        // the interaction's key over the mix, both ways round
        let given = LawKeys { restitution: Some(0.55), ..LawKeys::default() }.over(&mix(&s.own[0], &s.own[1]));
        assert_eq!((t.pair[1], t.pair[nm]), (given, given));
        assert_eq!((given.restitution, given.friction_static), (0.55, 0.6000000000000001));
        // the walls: each material's own law, overridden
        assert_eq!(t.wall[1], s.own[1]);
    }

    #[test]
    fn the_walls_take_their_materials_pair_and_their_keys() {
        let mut s = spec();
        s.wall_material = Some(2);
        s.wall.restitution = Some(0.05);
        let t = resolve(&s).unwrap();
        let w0 = mix(&s.own[0], &s.own[2]);
        assert_eq!(t.wall[0].friction_static, w0.friction_static);
        // e⁻ is held to at most the walls' e
        assert_eq!((t.wall[0].restitution, t.wall[0].restitution_min), (0.05, 0.05));
        assert_eq!(t.wall[2].friction_dynamic, s.own[2].friction_dynamic);
    }

    #[test]
    fn a_completed_law_out_of_range_is_refused_naming_its_table() {
        let mut s = spec();
        // μ_d given above the mixed μ_s (0.6 for glass–rubber)
        s.interactions.push(Interaction {
            pair: [0, 1],
            law: LawKeys { friction_dynamic: Some(0.7), ..LawKeys::default() },
            nearfield: None,
        });
        let e = resolve(&s).unwrap_err().to_string();
        assert_eq!(e, "interactions[0].friction_dynamic: 0.7 exceeds friction_static = 0.6000000000000001");
        let mut s = spec();
        // (glass, the first material, has μ_d = 0.3)
        s.wall.friction_static = Some(0.25);
        let e = resolve(&s).unwrap_err().to_string();
        assert_eq!(e, "domain.walls.friction_dynamic: 0.3 exceeds friction_static = 0.25");
        let mut s = spec();
        s.interactions.push(Interaction { pair: [0, 2], law: LawKeys::default(), nearfield: Some(None) });
        s.interactions.push(Interaction { pair: [2, 0], law: LawKeys::default(), nearfield: None });
        assert_eq!(resolve(&s).unwrap_err().to_string(), "interactions[1].pair: the pair is already interactions[0]");
    }
}
