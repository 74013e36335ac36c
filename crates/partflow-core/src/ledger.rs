//! The energy ledger (docs/model.md §3–4): named entries, each booked by the force term or
//! contact sub-model that moves the energy, and summed by role without knowing them.
//!
//! [`ledger_entries!`] below is the one list of entries: name (the series column), the
//! summary's name, its role in the balance and what it means. `total_energy` and
//! `dissipated_energy` ([`Ledger::dissipated`]) sum the entries by role; the checkpoint saves
//! every entry; the series columns, the summary and the H5MD observables list them
//! ([`crate::columns`]). A new entry (rolling resistance, heat) is one line there and one
//! booking in its kernel. Each contact's share is [`crate::contact::energy`], the one formula
//! both schedules of the step book with, through `contact::book`.

/// How an entry enters the balance `total = kinetic + potential + dissipated`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Energy removed from the particles (counts into `dissipated_energy`).
    Dissipated,
    /// Energy a sub-model gave the particles (subtracted from `dissipated_energy`).
    Supplied,
    /// The change of a potential energy (counts into `potential_energy`).
    Potential,
    /// Work done on the particles from outside the system (the moving walls): it joins the
    /// balance's reference, not the total.
    External,
}

/// The declaration of one ledger entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EntrySpec {
    /// Its name: the series.csv column and H5MD observable (none for a potential's change,
    /// which is inside `potential_energy`).
    pub name: &'static str,
    /// Its key in summary.json's `energy` (None: not listed there).
    pub summary: Option<&'static str>,
    /// Its role in the balance.
    pub role: Role,
    /// What it is.
    pub meaning: &'static str,
    /// The physics flags the entry needs (`state::ROTATION`, `CHARGE`, `FLUID`; 0: always).
    pub needs: u8,
}

macro_rules! ledger_entries {
    ($( $(#[doc = $doc:literal])* $var:ident => $name:literal, $summary:expr, $role:ident, $meaning:literal $(, $phys:ident)?; )*) => {
        /// A ledger entry (index into [`Ledger`] and [`ENTRIES`]).
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        #[repr(usize)]
        pub enum Entry {
            $( $(#[doc = $doc])* $var, )*
        }

        /// Every ledger entry, in [`Entry`] order.
        pub const ENTRIES: &[EntrySpec] = &[
            $( EntrySpec { name: $name, summary: $summary, role: Role::$role, meaning: $meaning, needs: 0 $(| crate::state::$phys)? }, )*
        ];

        impl Entry {
            /// Every entry, in order.
            pub const ALL: &[Entry] = &[$( Entry::$var ),*];
        }
    };
}

ledger_entries! {
    /// Kinetic energy removed by normal impacts (restitution), ≥ 0 up to round-off.
    Impact => "dissipated_impact", Some("dissipated_impact"), Dissipated,
        "kinetic energy removed by impacts (restitution e < 1)";
    /// Kinetic energy removed by friction, ≥ 0.
    Friction => "dissipated_friction", Some("dissipated_friction"), Dissipated,
        "kinetic energy removed by stick-slip friction";
    /// Energy added by the overlap correction, ≥ 0.
    Correction => "correction_energy", Some("overlap_correction"), Supplied,
        "energy the overlap correction gave the particles";
    /// Change of the gravitational potential energy since t = 0 (−Σ m g·Δr over the path,
    /// so periodic wrapping does not break it).
    GravityPotential => "gravity_potential_change", None, Potential,
        "change of the gravitational potential energy along the particles' paths";
    /// Work of the moving walls on the particles, Σ P·v_wall over their contacts' impulses P.
    WallWork => "wall_work", Some("wall_work"), External,
        "work of the moving walls on the particles";
    /// Kinetic energy removed by rolling and twisting resistance, ≥ 0 (with rotation on).
    Rolling => "dissipated_rolling", Some("dissipated_rolling"), Dissipated,
        "kinetic energy removed by rolling and twisting resistance", ROTATION;
    /// Work of the fluid on the particles (drag and buoyancy), Σ J·(v0 + v1)/2 over the
    /// steps' impulses J (with `[fluid]`; negative while the fluid slows them).
    DragWork => "drag_work", Some("drag_work"), External,
        "work of the fluid (drag and buoyancy) on the particles", FLUID;
    /// Work of the external electric and magnetic fields on the particles, Σ J·(v0 + v1)/2
    /// (with charges; the magnetic share is zero but for the fixed point's tolerance).
    FieldWork => "field_work", Some("field_work"), External,
        "work of the external electric and magnetic fields on the particles", CHARGE;
}

/// Number of ledger entries.
pub const N_ENTRIES: usize = ENTRIES.len();

/// Cumulative energy bookkeeping [J], one value per [`Entry`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Ledger {
    /// The entries' values, in [`Entry`] order.
    pub values: [f64; N_ENTRIES],
}

impl std::ops::Index<Entry> for Ledger {
    type Output = f64;
    fn index(&self, e: Entry) -> &f64 {
        &self.values[e as usize]
    }
}

impl std::ops::IndexMut<Entry> for Ledger {
    fn index_mut(&mut self, e: Entry) -> &mut f64 {
        &mut self.values[e as usize]
    }
}

impl Ledger {
    /// Net energy the entries removed: Σ dissipated − Σ supplied, in declaration order.
    pub fn dissipated(&self) -> f64 {
        self.sum_of(|r| match r {
            Role::Dissipated => Some(1.0),
            Role::Supplied => Some(-1.0),
            _ => None,
        })
    }

    /// Σ of the potential entries' changes.
    pub fn potential_change(&self) -> f64 {
        self.sum_of(|r| (r == Role::Potential).then_some(1.0))
    }

    /// Σ of the external entries (work done on the particles from outside).
    pub fn external(&self) -> f64 {
        self.sum_of(|r| (r == Role::External).then_some(1.0))
    }

    /// Σ sign(role) × value over the entries whose role has a sign, in declaration order,
    /// from the first such value (so that a single entry is returned exactly, −0 included).
    fn sum_of(&self, sign: impl Fn(Role) -> Option<f64>) -> f64 {
        let mut acc: Option<f64> = None;
        for (spec, &v) in ENTRIES.iter().zip(&self.values) {
            // (an entry of a physics in a run without it changes no bit of the sum)
            if spec.needs != 0 && v == 0.0 {
                continue;
            }
            if let Some(s) = sign(spec.role) {
                acc = Some(match acc {
                    None => s * v,
                    Some(a) if s < 0.0 => a - v,
                    Some(a) => a + v,
                });
            }
        }
        acc.unwrap_or(0.0)
    }

    /// Books one step's contact shares (as [`crate::contact::energy`] orders them).
    pub fn book_contacts(&mut self, shares: [f64; NS]) {
        for (e, x) in CONTACT_ENTRIES.iter().zip(shares) {
            self[*e] += x;
        }
    }
}

/// The entries a contact books, in the order of [`crate::contact::energy`]'s shares.
pub const CONTACT_ENTRIES: [Entry; 4] = [Entry::Impact, Entry::Correction, Entry::Friction, Entry::Rolling];

/// Shares per contact ([`CONTACT_ENTRIES`]).
pub const NS: usize = CONTACT_ENTRIES.len();

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_sum_without_naming_the_entries() {
        let mut l = Ledger::default();
        l[Entry::Impact] = 3.0;
        l[Entry::Friction] = 2.0;
        l[Entry::Correction] = 0.5;
        l[Entry::GravityPotential] = -7.0;
        l[Entry::WallWork] = 1.25;
        assert_eq!(l.dissipated(), 4.5);
        assert_eq!(l.potential_change(), -7.0);
        assert_eq!(l.external(), 1.25);
        // the order of the book's sum: (impact + friction) − correction
        l[Entry::Impact] = 0.1;
        l[Entry::Friction] = 0.2;
        l[Entry::Correction] = 0.3;
        assert_eq!(l.dissipated().to_bits(), ((0.1f64 + 0.2) - 0.3).to_bits());
        assert_eq!(ENTRIES.len(), Entry::ALL.len());
        for (k, e) in Entry::ALL.iter().enumerate() {
            assert_eq!(*e as usize, k);
        }
    }
}
