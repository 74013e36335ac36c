//! What a run records at one time ([`Record`]) and the one list of its columns
//! ([`series_columns`]: name, unit, meaning, kind). series.csv, the binding's record dict, the
//! H5MD observables and the Python package's column tuples all derive from that list; the
//! ledger's entries ([`crate::ledger::ENTRIES`]) take their place in it by name, and an entry
//! not placed there joins the end (a new column; existing columns keep their names and order,
//! a public contract).
use crate::ledger::{Entry, Ledger, Role, ENTRIES};
use crate::observables::Observables;

/// Everything the recorder writes for one time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Record {
    /// Simulated time [s].
    pub time: f64,
    /// Last step [s].
    pub dt: f64,
    /// Iterations of the last step.
    pub iterations: u32,
    /// Kinetic, bulk, relative energies, temperature, momentum.
    pub obs: Observables,
    /// Σ ½ I |ω|² (0 without rotation) [J].
    pub rotational_energy: f64,
    /// Gravity + near-field potential energy (gravity relative to z-free origin: −Σ m g·r) [J].
    pub potential_energy: f64,
    /// Near-field part of `potential_energy` [J].
    pub nearfield_energy: f64,
    /// Coulomb part of `potential_energy` (shifted pair potential) [J].
    pub electric_energy: f64,
    /// Cumulative ledger.
    pub ledger: Ledger,
    /// Contacts that carried an impulse in the last step (particle pairs and walls).
    pub contacts: usize,
    /// Kinetic + gravitational energy brought in by added particles (pours) [J].
    pub added_energy: f64,
    /// Particles removed by the outlets so far.
    pub discharged: u64,
    /// Their mass [kg].
    pub discharged_mass: f64,
    /// Kinetic + gravitational energy they carried out [J].
    pub discharged_energy: f64,
}

impl Record {
    /// Net energy removed by the ledger's entries (dissipated − supplied) [J].
    pub fn dissipated(&self) -> f64 {
        self.ledger.dissipated()
    }
    /// Kinetic (translational + rotational) + potential + dissipated [J].
    pub fn total(&self) -> f64 {
        self.obs.kinetic_energy + self.rotational_energy + self.potential_energy + self.dissipated()
    }
}

/// One recorded number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A float (written in its shortest round-trip form).
    F(f64),
    /// A count.
    I(u64),
}

/// Where a column's value comes from.
#[derive(Debug, Clone, Copy)]
enum Source {
    Get(fn(&Record) -> Value),
    Entry(Entry),
}

/// One recorded column.
#[derive(Debug, Clone, Copy)]
pub struct Column {
    /// Its name (series.csv's header, the record dict's key).
    pub name: &'static str,
    /// Its unit, SI ("" for a count).
    pub unit: &'static str,
    /// What it is.
    pub meaning: &'static str,
    /// Whether trajectory.h5 keeps it as an observable.
    pub h5md: bool,
    /// The physics flags the column needs (`state::ROTATION`, `CHARGE`, `FLUID`; 0: always).
    pub needs: u8,
    source: Source,
}

impl Column {
    /// Its value in record `r`.
    pub fn value(&self, r: &Record) -> Value {
        match self.source {
            Source::Get(f) => f(r),
            Source::Entry(e) => Value::F(r.ledger[e]),
        }
    }
    /// Whether its values are counts.
    pub fn is_count(&self) -> bool {
        matches!(self.value(&Record::default()), Value::I(_))
    }
}

const fn col(name: &'static str, unit: &'static str, h5md: bool, meaning: &'static str, get: fn(&Record) -> Value) -> Column {
    Column { name, unit, meaning, h5md, needs: 0, source: Source::Get(get) }
}

const fn entry(e: Entry, h5md: bool) -> Column {
    let s = &ENTRIES[e as usize];
    Column { name: s.name, unit: "J", meaning: s.meaning, h5md, needs: s.needs, source: Source::Entry(e) }
}

/// Columns after the contract's, before the ledger entries not placed among them.
const EXTRA: &[Column] = &[
    Column {
        needs: crate::state::ROTATION,
        ..col("rotational_energy", "J", true, "rotational kinetic energy, Σ I ω²/2 (with rotation on)", |r| {
            Value::F(r.rotational_energy)
        })
    },
    Column {
        needs: crate::state::CHARGE,
        ..col("electric_energy", "J", true, "Coulomb pair potential energy, shifted to 0 at the cutoff (part of potential_energy)", |r| {
            Value::F(r.electric_energy)
        })
    },
];

/// The columns in their contract order (series.csv's first 23).
const BASE: &[Column] = &[
    col("time", "s", false, "simulated time", |r| Value::F(r.time)),
    col("dt", "s", false, "the last accepted step", |r| Value::F(r.dt)),
    col("iterations", "", false, "fixed-point iterations of the last step", |r| Value::I(r.iterations as u64)),
    col("kinetic_energy", "J", true, "translational kinetic energy, Σ m v²/2", |r| Value::F(r.obs.kinetic_energy)),
    col("bulk_kinetic_energy", "J", true, "kinetic energy of the centre of mass, M v_cm²/2", |r| Value::F(r.obs.bulk_kinetic_energy)),
    col("relative_kinetic_energy", "J", true, "kinetic energy relative to the centre of mass", |r| Value::F(r.obs.relative_kinetic_energy)),
    col("granular_temperature", "J", true, "granular temperature, Σ m (v − v_cm)² / (3N) (an energy)", |r| {
        Value::F(r.obs.granular_temperature)
    }),
    col("potential_energy", "J", true, "gravitational (−Σ m g·r) plus near-field and Coulomb potential energy", |r| {
        Value::F(r.potential_energy)
    }),
    col("dissipated_energy", "J", true, "net energy the contacts removed (dissipated less supplied)", |r| Value::F(r.dissipated())),
    col("momentum_x", "kg m s-1", false, "total momentum, x", |r| Value::F(r.obs.momentum[0])),
    col("momentum_y", "kg m s-1", false, "total momentum, y", |r| Value::F(r.obs.momentum[1])),
    col("momentum_z", "kg m s-1", false, "total momentum, z", |r| Value::F(r.obs.momentum[2])),
    col("contacts", "", true, "contacts that carried an impulse in the last step", |r| Value::I(r.contacts as u64)),
    entry(Entry::Impact, true),
    entry(Entry::Friction, true),
    entry(Entry::Correction, true),
    col("nearfield_energy", "J", false, "near-field part of potential_energy", |r| Value::F(r.nearfield_energy)),
    col("total_energy", "J", true, "kinetic + potential + dissipated", |r| Value::F(r.total())),
    col("added_energy", "J", false, "kinetic + gravitational energy the pours brought in", |r| Value::F(r.added_energy)),
    entry(Entry::WallWork, false),
    col("discharged", "", false, "particles the outlets removed", |r| Value::I(r.discharged)),
    col("discharged_mass", "kg", false, "their mass", |r| Value::F(r.discharged_mass)),
    col("discharged_energy", "J", false, "kinetic + gravitational energy they carried out", |r| Value::F(r.discharged_energy)),
];

/// Every column a run with the physics flags `physics` records, in series.csv's order: the
/// contract's columns, the later ones, then each ledger entry not among them (a potential's
/// change excepted: it is inside `potential_energy`). A column of a physics is left out of a
/// run without it.
pub fn series_columns(physics: u8) -> Vec<Column> {
    let mut cols = BASE.to_vec();
    cols.extend_from_slice(EXTRA);
    for &e in Entry::ALL {
        let spec = &ENTRIES[e as usize];
        if spec.role != Role::Potential && !cols.iter().any(|c| c.name == spec.name) {
            cols.push(entry(e, true));
        }
    }
    cols.retain(|c| c.needs & !physics == 0);
    cols
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_contract_columns_keep_their_order_and_every_entry_is_a_column() {
        let names: Vec<&str> = series_columns(crate::state::PHYSICS).iter().map(|c| c.name).collect();
        assert_eq!(names[..5], ["time", "dt", "iterations", "kinetic_energy", "bulk_kinetic_energy"]);
        assert_eq!(names[13..16], ["dissipated_impact", "dissipated_friction", "correction_energy"]);
        assert_eq!(names[22], "discharged_energy");
        for s in ENTRIES.iter().filter(|s| s.role != Role::Potential) {
            assert_eq!(names.iter().filter(|&&n| n == s.name).count(), 1, "{}", s.name);
        }
        let mut r = Record::default();
        r.ledger[Entry::Friction] = 2.5;
        r.contacts = 7;
        let c = series_columns(0);
        assert!(c.iter().all(|c| c.needs == 0) && c.len() == 23);
        let all: Vec<&str> = series_columns(crate::state::PHYSICS).iter().map(|c| c.name).collect();
        assert_eq!(all[23..], ["rotational_energy", "electric_energy", "dissipated_rolling", "drag_work", "field_work"]);
        let rot: Vec<&str> = series_columns(crate::state::ROTATION).iter().map(|c| c.name).collect();
        assert_eq!(rot[23..], ["rotational_energy", "dissipated_rolling"]);
        let get = |n: &str| c.iter().find(|c| c.name == n).unwrap().value(&r);
        assert_eq!(get("dissipated_friction"), Value::F(2.5));
        assert_eq!(get("contacts"), Value::I(7));
        assert!(c.iter().find(|c| c.name == "contacts").unwrap().is_count());
    }
}
