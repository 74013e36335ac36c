//! Particle state, one array per field (struct of arrays), every field declared once.
//!
//! [`particle_fields!`] below is the one list of per-particle fields, as LAMMPS's `AtomVec`
//! declares its per-atom fields: name, element type (and so width), unit, column names, what a
//! particle gets when its creator does not give the field, and whether the field is saved in
//! checkpoints, written to the outputs, exported to Python, and changes with time. Everything
//! that touches every field is derived from it: growth by pours ([`State::extend`]),
//! compaction by outlets ([`State::compact`]), checkpoints ([`State::write_saved`],
//! [`State::read_saved`]), the memory a particle costs ([`State::BYTES`]), the binding's numpy
//! export and the writers' columns ([`State::column`], [`FIELDS`]). A new per-particle
//! quantity (angular velocity, temperature, charge) is one entry there plus its kernels.
use crate::error::Error;
use crate::Vec3;

/// Element type of a per-particle field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A 64-bit float per particle.
    F64,
    /// Three 64-bit floats per particle (a vector).
    Vec3,
    /// A 16-bit unsigned integer per particle (an index).
    U16,
    /// A 64-bit unsigned integer per particle.
    U64,
}

/// What a particle gets for a field its creator does not give (an empty array).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fill {
    /// The field must be given.
    Required,
    /// Zero (or the first index).
    Zero,
    /// The particle's persistent id, assigned as it joins the run.
    Id,
    /// This value (every number of the element).
    Value(f64),
}

/// A field is saved in checkpoints.
pub const SAVED: u8 = 1;
/// A field is written to the outputs (final.csv, H5MD, VTK).
pub const OUTPUT: u8 = 2;
/// A field is exported to Python as a numpy array.
pub const EXPORTED: u8 = 4;
/// A field changes with time (H5MD writes it per frame; else once per particle).
pub const VARIES: u8 = 8;
/// Physics flag: the spheres rotate (`[integrator] rotation`). A field, ledger entry or
/// column marked with a physics flag exists only while that physics is on: otherwise its array
/// is empty, costs nothing, and no output, export or checkpoint lists it.
pub const ROTATION: u8 = 16;
/// Physics flag: the particles carry charges (any charge, `[coulomb]` or an electric or
/// magnetic field).
pub const CHARGE: u8 = 32;
/// Physics flag: the particles move in a fluid (`[fluid]`).
pub const FLUID: u8 = 64;
/// Every physics flag.
pub const PHYSICS: u8 = ROTATION | CHARGE | FLUID;
/// The physics flags by name (the names Python uses).
pub const PHYSICS_NAMES: [(u8, &str); 3] = [(ROTATION, "rotation"), (CHARGE, "charge"), (FLUID, "fluid")];

/// Whether a field (entry, column) of `flags` is held by a run with the physics `physics` on:
/// every physics it needs is on.
#[inline]
pub const fn held_by(flags: u8, physics: u8) -> bool {
    flags & PHYSICS & !physics == 0
}

/// The declaration of one per-particle field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSpec {
    /// The field's name (the `State` member, the numpy getter, the H5MD and VTK array).
    pub name: &'static str,
    /// Element type.
    pub kind: Kind,
    /// Numbers per particle (3 for a vector).
    pub width: usize,
    /// SI unit (UDUNITS form, as H5MD's `unit` attribute takes it; "1" for a pure number).
    pub unit: &'static str,
    /// Column names in final.csv and the text exports, one per component.
    pub columns: &'static [&'static str],
    /// What a particle gets when the field is not given.
    pub fill: Fill,
    /// [`SAVED`] | [`OUTPUT`] | [`EXPORTED`] | [`VARIES`], and the physics it needs
    /// ([`ROTATION`], [`CHARGE`], [`FLUID`]).
    pub flags: u8,
    /// What the field is.
    pub doc: &'static str,
}

impl FieldSpec {
    /// Whether the field has all of `flags`.
    pub fn has(&self, flags: u8) -> bool {
        self.flags & flags == flags
    }
    /// Whether a run with the physics flags `physics` on holds the field.
    pub fn held(&self, physics: u8) -> bool {
        held_by(self.flags, physics)
    }
    /// The physics flags the field needs (0: always held).
    pub fn physics(&self) -> u8 {
        self.flags & PHYSICS
    }
}

/// One field's array, borrowed, by element type.
#[derive(Debug, Clone, Copy)]
pub enum Col<'a> {
    /// See [`Kind::F64`].
    F64(&'a [f64]),
    /// See [`Kind::Vec3`].
    Vec3(&'a [Vec3]),
    /// See [`Kind::U16`].
    U16(&'a [u16]),
    /// See [`Kind::U64`].
    U64(&'a [u64]),
}

impl Col<'_> {
    /// The field's numbers of particle `i` as floats (width of them), for text columns.
    pub fn floats(&self, i: usize, out: &mut [f64]) {
        match self {
            Col::F64(a) => out[0] = a[i],
            Col::Vec3(a) => out.copy_from_slice(&a[i]),
            Col::U16(a) => out[0] = a[i] as f64,
            Col::U64(a) => out[0] = a[i] as f64,
        }
    }
}

/// An element type a field can hold: its kind, its checkpoint words and its checks.
pub trait Elem: Copy + Default + PartialEq + Send + Sync + std::fmt::Debug + 'static {
    /// The kind.
    const KIND: Kind;
    /// Numbers (and 8-byte checkpoint words) per element.
    const WIDTH: usize;
    /// The checkpoint words of the element.
    fn words(&self, out: &mut dyn FnMut(u64));
    /// The element from its checkpoint words.
    fn from_words(next: &mut dyn FnMut() -> Result<u64, Error>) -> Result<Self, Error>;
    /// The element for a new particle of persistent id `id` ([`Fill::Id`]).
    fn from_id(id: u64) -> Self;
    /// The element whose every number is `x` ([`Fill::Value`]).
    fn from_value(x: f64) -> Self;
    /// The element from its `WIDTH` numbers.
    fn from_floats(x: &[f64]) -> Self;
    /// Whether every number is finite.
    fn finite(&self) -> bool;
    /// The array borrowed as a [`Col`].
    fn col(a: &[Self]) -> Col<'_>;
}

impl Elem for f64 {
    const KIND: Kind = Kind::F64;
    const WIDTH: usize = 1;
    fn words(&self, out: &mut dyn FnMut(u64)) {
        out(self.to_bits())
    }
    fn from_words(next: &mut dyn FnMut() -> Result<u64, Error>) -> Result<Self, Error> {
        Ok(f64::from_bits(next()?))
    }
    fn from_id(_: u64) -> Self {
        0.0
    }
    fn from_value(x: f64) -> Self {
        x
    }
    fn from_floats(x: &[f64]) -> Self {
        x[0]
    }
    fn finite(&self) -> bool {
        self.is_finite()
    }
    fn col(a: &[Self]) -> Col<'_> {
        Col::F64(a)
    }
}

impl Elem for Vec3 {
    const KIND: Kind = Kind::Vec3;
    const WIDTH: usize = 3;
    fn words(&self, out: &mut dyn FnMut(u64)) {
        for x in self {
            out(x.to_bits())
        }
    }
    fn from_words(next: &mut dyn FnMut() -> Result<u64, Error>) -> Result<Self, Error> {
        Ok([f64::from_bits(next()?), f64::from_bits(next()?), f64::from_bits(next()?)])
    }
    fn from_id(_: u64) -> Self {
        [0.0; 3]
    }
    fn from_value(x: f64) -> Self {
        [x; 3]
    }
    fn from_floats(x: &[f64]) -> Self {
        [x[0], x[1], x[2]]
    }
    fn finite(&self) -> bool {
        self.iter().all(|x| x.is_finite())
    }
    fn col(a: &[Self]) -> Col<'_> {
        Col::Vec3(a)
    }
}

impl Elem for u16 {
    const KIND: Kind = Kind::U16;
    const WIDTH: usize = 1;
    fn words(&self, out: &mut dyn FnMut(u64)) {
        out(*self as u64)
    }
    fn from_words(next: &mut dyn FnMut() -> Result<u64, Error>) -> Result<Self, Error> {
        let w = next()?;
        u16::try_from(w).map_err(|_| Error::input("checkpoint", format!("corrupted (index {w} out of range)")))
    }
    fn from_id(_: u64) -> Self {
        0
    }
    fn from_value(x: f64) -> Self {
        x as u16
    }
    fn from_floats(x: &[f64]) -> Self {
        x[0] as u16
    }
    fn finite(&self) -> bool {
        true
    }
    fn col(a: &[Self]) -> Col<'_> {
        Col::U16(a)
    }
}

impl Elem for u64 {
    const KIND: Kind = Kind::U64;
    const WIDTH: usize = 1;
    fn words(&self, out: &mut dyn FnMut(u64)) {
        out(*self)
    }
    fn from_words(next: &mut dyn FnMut() -> Result<u64, Error>) -> Result<Self, Error> {
        next()
    }
    fn from_id(id: u64) -> Self {
        id
    }
    fn from_value(x: f64) -> Self {
        x as u64
    }
    fn from_floats(x: &[f64]) -> Self {
        x[0] as u64
    }
    fn finite(&self) -> bool {
        true
    }
    fn col(a: &[Self]) -> Col<'_> {
        Col::U64(a)
    }
}

/// Keeps the elements of `a` whose `keep` is true, in order.
fn compact_vec<T: Copy>(a: &mut Vec<T>, keep: &[bool]) {
    let mut k = 0;
    for i in 0..a.len() {
        if keep[i] {
            a[k] = a[i];
            k += 1;
        }
    }
    a.truncate(k);
}

/// Declares the per-particle fields: the `State` struct, [`FIELDS`] and every operation that
/// goes over all fields. Each entry: doc comment, `name: Type`, unit, columns, fill, flags.
macro_rules! particle_fields {
    ($( $(#[doc = $doc:literal])* $name:ident : $ty:ty, $unit:literal, [$($col:literal),*], $fill:expr, $flags:expr; )*) => {
        /// The particles: one array per declared field, each of length `n` (see [`FIELDS`]).
        #[derive(Debug, Clone, Default, PartialEq)]
        pub struct State {
            $( $(#[doc = $doc])* #[doc = concat!("\n\nUnit: ", $unit, ".")] pub $name: Vec<$ty>, )*
        }

        /// Every per-particle field, in declaration order (the order of final.csv's columns
        /// and of the checkpoint's fields).
        pub const FIELDS: &[FieldSpec] = &[
            $( FieldSpec {
                name: stringify!($name),
                kind: <$ty as Elem>::KIND,
                width: <$ty as Elem>::WIDTH,
                unit: $unit,
                columns: &[$($col),*],
                fill: $fill,
                flags: $flags,
                doc: concat!($($doc),*),
            }, )*
        ];

        impl State {
            /// Heap bytes one particle's fields take.
            pub const BYTES: usize = 0 $( + std::mem::size_of::<$ty>() )*;

            /// Field `name`'s array, if there is such a field.
            pub fn column(&self, name: &str) -> Option<Col<'_>> {
                match name {
                    $( stringify!($name) => Some(<$ty as Elem>::col(&self.$name)), )*
                    _ => None,
                }
            }

            /// The lengths of the fields' arrays, in declaration order.
            fn lengths(&self) -> Vec<usize> {
                vec![$( self.$name.len() ),*]
            }

            /// Holds the fields of the physics in `physics` (given their [`Fill`] where empty)
            /// and empties those of the other physics.
            pub fn hold_physics(&mut self, physics: u8) {
                for (flag, _) in PHYSICS_NAMES {
                    self.hold(flag, physics & flag != 0);
                }
            }

            /// Gives the fields marked `flag` their [`Fill`] for every particle where they are
            /// empty (`on`), or empties them (not `on`).
            pub fn hold(&mut self, flag: u8, on: bool) {
                let n = self.len();
                $(
                    if ($flags) & flag != 0 {
                        if !on {
                            self.$name = Vec::new();
                        } else if self.$name.is_empty() {
                            if let Fill::Value(x) = $fill {
                                self.$name.resize(n, <$ty as Elem>::from_value(x));
                            } else {
                                self.$name.resize(n, <$ty>::default());
                            }
                        }
                    }
                )*
            }

            /// Appends `other`'s particles (every field; `other` complete).
            pub fn extend(&mut self, other: &State) {
                $( self.$name.extend_from_slice(&other.$name); )*
            }

            /// Keeps the particles whose `keep` is true, in order.
            pub fn compact(&mut self, keep: &[bool]) {
                $( compact_vec(&mut self.$name, keep); )*
            }

            /// Fills the fields left empty with their declared [`Fill`] for `n` particles, the
            /// first of persistent id `first_id`; an error names a required field left empty.
            fn fill(&mut self, n: usize, first_id: u64) -> Result<(), Error> {
                $(
                    if self.$name.is_empty() && n > 0 && ($flags) & PHYSICS == 0 {
                        match $fill {
                            Fill::Required => {
                                return Err(Error::input("particles", concat!("field ", stringify!($name), " is missing")));
                            }
                            Fill::Zero => self.$name.resize(n, <$ty>::default()),
                            Fill::Id => self.$name.extend((first_id..first_id + n as u64).map(<$ty as Elem>::from_id)),
                            Fill::Value(x) => self.$name.resize(n, <$ty as Elem>::from_value(x)),
                        }
                    }
                )*
                Ok(())
            }

            /// The first particle with a non-finite number, and its field.
            fn first_non_finite(&self) -> Option<(usize, &'static str)> {
                let mut best: Option<(usize, &'static str)> = None;
                $(
                    if let Some(i) = self.$name.iter().position(|x| !x.finite()) {
                        if best.is_none_or(|b| i < b.0) {
                            best = Some((i, stringify!($name)));
                        }
                    }
                )*
                best
            }

            /// Streams the [`SAVED`] fields a run with the physics `physics` holds, each as its
            /// name then its words, into `field`.
            pub(crate) fn write_saved(&self, physics: u8, field: &mut dyn FnMut(&'static str, &mut dyn FnMut(&mut dyn FnMut(u64)))) {
                $(
                    if ($flags) & SAVED != 0 && held_by($flags, physics) {
                        field(stringify!($name), &mut |out| {
                            for x in &self.$name {
                                x.words(out);
                            }
                        });
                    }
                )*
            }

            /// Reads field `name`'s `n` elements from `next` (a [`SAVED`] field); false for a
            /// name no saved field has.
            pub(crate) fn read_saved(&mut self, name: &str, n: usize, next: &mut dyn FnMut() -> Result<u64, Error>) -> Result<bool, Error> {
                match name {
                    $(
                        stringify!($name) if ($flags) & SAVED != 0 => {
                            self.$name.clear();
                            self.$name.reserve(n);
                            for _ in 0..n {
                                self.$name.push(<$ty as Elem>::from_words(next)?);
                            }
                            Ok(true)
                        }
                    )*
                    _ => Ok(false),
                }
            }


            /// Heap bytes one particle's fields take in a run with the physics `physics`.
            pub fn bytes(physics: u8) -> usize {
                0 $( + if held_by($flags, physics) { std::mem::size_of::<$ty>() } else { 0 } )*
            }

            /// Sets field `name` from `floats` (width numbers per particle, as
            /// [`Col::floats`] gives them); an error for a field not [`EXPORTED`] or a length
            /// that is not a multiple of its width.
            pub fn set_floats(&mut self, name: &str, floats: &[f64]) -> Result<(), Error> {
                match name {
                    $(
                        stringify!($name) if ($flags) & EXPORTED != 0 => {
                            let w = <$ty as Elem>::WIDTH;
                            if floats.len() % w != 0 {
                                return Err(Error::input(concat!("particles.", stringify!($name)), format!("expected {w} numbers per particle")));
                            }
                            self.$name = floats.chunks(w).map(<$ty as Elem>::from_floats).collect();
                            Ok(())
                        }
                    )*
                    _ => Err(Error::input("particles", format!("no settable field {name:?}"))),
                }
            }
        }
    };
}

particle_fields! {
    /// Persistent id: the particle's index when it joined the run (an outlet removes
    /// particles; the others keep their ids and their order).
    id: u64, "1", ["id"], Fill::Id, SAVED | OUTPUT | EXPORTED;
    /// Centre positions r_i, wrapped into the box on periodic axes `[n, 3]`.
    position: Vec3, "m", ["x", "y", "z"], Fill::Required, SAVED | OUTPUT | EXPORTED | VARIES;
    /// Velocities v_i `[n, 3]`.
    velocity: Vec3, "m s-1", ["vx", "vy", "vz"], Fill::Required, SAVED | OUTPUT | EXPORTED | VARIES;
    /// Radii R_i `[n]`.
    radius: f64, "m", ["radius"], Fill::Required, SAVED | OUTPUT | EXPORTED;
    /// Masses m_i `[n]`.
    mass: f64, "kg", ["mass"], Fill::Required, SAVED | OUTPUT | EXPORTED;
    /// Material index of each particle `[n]`, into the run's materials.
    material: u16, "1", ["material"], Fill::Zero, SAVED | OUTPUT | EXPORTED;
    /// Angular velocities ω_i `[n, 3]` (with rotation on).
    angular_velocity: Vec3, "rad s-1", ["wx", "wy", "wz"], Fill::Zero, SAVED | OUTPUT | EXPORTED | VARIES | ROTATION;
    /// k_i of the moment of inertia I_i = k_i m_i R_i² `[n]` (with rotation on; 0.4: a solid
    /// sphere, 2/3 a thin shell).
    inertia_factor: f64, "1", ["inertia_factor"], Fill::Value(0.4), SAVED | OUTPUT | EXPORTED | ROTATION;
    /// Charges q_i `[n]` (with charges on).
    charge: f64, "C", ["charge"], Fill::Zero, SAVED | OUTPUT | EXPORTED | CHARGE;
}

impl State {
    /// A state of the given particles (ids and materials filled when the state joins a run).
    pub fn new(position: Vec<Vec3>, velocity: Vec<Vec3>, radius: Vec<f64>, mass: Vec<f64>) -> Self {
        State { position, velocity, radius, mass, ..Default::default() }
    }
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }
    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
    /// Whether the state holds the fields of rotation ([`ROTATION`]; an empty state does).
    #[inline(always)]
    pub fn rotates(&self) -> bool {
        !self.angular_velocity.is_empty() || self.position.is_empty()
    }
    /// Whether the state holds the fields of charges ([`CHARGE`]; an empty state does).
    #[inline(always)]
    pub fn charged(&self) -> bool {
        !self.charge.is_empty() || self.position.is_empty()
    }
    /// Moment of inertia of particle `i`, I = k m R² [kg m²] (with rotation on).
    #[inline(always)]
    pub fn inertia(&self, i: usize) -> f64 {
        self.inertia_factor[i] * self.mass[i] * self.radius[i] * self.radius[i]
    }
    /// ½ I_i |ω_i|² of particle `i` [J] (0 without rotation).
    #[inline(always)]
    pub fn rotational_energy(&self, i: usize) -> f64 {
        match self.angular_velocity.get(i) {
            Some(&w) => 0.5 * self.inertia(i) * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]),
            None => 0.0,
        }
    }
    /// The declaration of field `name`.
    pub fn spec(name: &str) -> Option<&'static FieldSpec> {
        FIELDS.iter().find(|f| f.name == name)
    }

    /// Fills the fields left empty ([`Fill`]; ids from `first_id`), then checks that all
    /// arrays agree in length and hold finite values, radii and masses positive.
    pub fn complete(&mut self, first_id: u64) -> Result<(), Error> {
        let n = self.len();
        self.fill(n, first_id)?;
        if self.lengths().iter().zip(FIELDS).any(|(&l, f)| l != n && !(l == 0 && f.physics() != 0)) {
            let names: Vec<&str> = FIELDS.iter().map(|f| f.name).collect();
            return Err(Error::input("particles", format!("the fields {} differ in length", names.join(", "))));
        }
        if let Some(i) = self.inertia_factor.iter().position(|&k| !(k > 0.0 && k <= 1.0)) {
            return Err(Error::input(format!("particles.inertia_factor[{i}]"), "must lie in (0, 1]"));
        }
        if !self.inertia_factor.is_empty() && self.mass.len() == n && self.radius.len() == n {
            // I = k m R² and 1/I must be ordinary numbers (k = 1e-320 made I zero: 1/I = inf)
            if let Some(i) = (0..n).position(|i| !(self.inertia(i).is_normal() && (1.0 / self.inertia(i)).is_finite())) {
                return Err(Error::input(
                    format!("particles.inertia_factor[{i}]"),
                    format!("gives a moment of inertia k m R² = {:e} kg m², too small for a float", self.inertia(i)),
                ));
            }
            if self.angular_velocity.len() == n {
                if let Some(i) = (0..n).position(|i| !self.rotational_energy(i).is_finite()) {
                    return Err(Error::input(
                        format!("particles.angular_velocity[{i}]"),
                        "gives a rotational energy beyond the largest float",
                    ));
                }
            }
        }
        for i in 0..n {
            if !(self.radius[i] > 0.0 && self.radius[i].is_finite()) {
                return Err(Error::input(format!("particles.radius[{i}]"), "must be a finite number > 0"));
            }
            if !(self.mass[i] > 0.0 && self.mass[i].is_finite()) {
                return Err(Error::input(format!("particles.mass[{i}]"), "must be a finite number > 0"));
            }
        }
        if let Some((i, f)) = self.first_non_finite() {
            return Err(Error::input(format!("particles[{i}]"), format!("{f} must be finite")));
        }
        Ok(())
    }

    /// Checks the state as [`complete`](Self::complete) does, without changing it.
    pub fn validate(&self) -> Result<(), Error> {
        self.clone().complete(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two() -> State {
        State::new(vec![[0.0; 3], [1.0, 0.0, 0.0]], vec![[0.0; 3]; 2], vec![0.1, 0.2], vec![1.0, 2.0])
    }

    #[test]
    fn fields_fill_grow_and_compact_together() {
        let mut s = two();
        s.complete(7).unwrap();
        assert_eq!(s.id, vec![7, 8]);
        assert_eq!(s.material, vec![0, 0]);
        let mut t = two();
        t.complete(9).unwrap();
        t.material = vec![1, 1];
        s.extend(&t);
        assert_eq!(s.len(), 4);
        s.compact(&[true, false, false, true]);
        assert_eq!(s.id, vec![7, 10]);
        assert_eq!(s.radius, vec![0.1, 0.2]);
        assert_eq!(s.material, vec![0, 1]);
        assert_eq!(s.position, vec![[0.0; 3], [1.0, 0.0, 0.0]]);
        // every field has the same length after each operation (those of rotation are not
        // held here)
        assert!(s.lengths().iter().zip(FIELDS).all(|(&l, f)| l == 2 || (l == 0 && f.physics() != 0)));
        s.hold_physics(PHYSICS);
        s.compact(&[false, true]);
        assert!(s.lengths().iter().all(|&l| l == 1));
    }

    #[test]
    fn the_fields_of_rotation_are_held_only_while_it_is_on() {
        let mut s = two();
        s.complete(0).unwrap();
        assert!(s.angular_velocity.is_empty() && s.inertia_factor.is_empty());
        s.hold(ROTATION, true);
        assert_eq!(s.angular_velocity, vec![[0.0; 3]; 2]);
        assert_eq!(s.inertia_factor, vec![0.4; 2]);
        assert!((s.inertia(1) - 0.4 * 2.0 * 0.04).abs() < 1e-15);
        s.inertia_factor[0] = 2.0 / 3.0;
        s.hold(ROTATION, true);
        assert_eq!(s.inertia_factor[0], 2.0 / 3.0, "a given value stays");
        s.inertia_factor[1] = 1.5;
        assert!(s.validate().unwrap_err().to_string().contains("inertia_factor[1]"));
        s.hold(ROTATION, false);
        assert!(s.angular_velocity.is_empty());
        s.validate().unwrap();
    }

    #[test]
    fn a_required_field_must_be_given_and_all_must_agree() {
        let mut s = two();
        s.mass.clear();
        assert!(s.complete(0).unwrap_err().to_string().contains("mass"));
        let mut s = two();
        s.material = vec![0];
        assert!(s.complete(0).unwrap_err().to_string().contains("differ in length"));
        let mut s = two();
        s.velocity[1][2] = f64::NAN;
        assert!(s.complete(0).unwrap_err().to_string().contains("particles[1]"));
    }

    #[test]
    fn the_declaration_describes_every_member() {
        let s = two();
        for f in FIELDS {
            let col = s.column(f.name).unwrap_or_else(|| panic!("{}", f.name));
            let kind = match col {
                Col::F64(_) => Kind::F64,
                Col::Vec3(_) => Kind::Vec3,
                Col::U16(_) => Kind::U16,
                Col::U64(_) => Kind::U64,
            };
            assert_eq!(kind, f.kind, "{}", f.name);
            assert_eq!(f.columns.len(), f.width, "{}", f.name);
        }
        assert_eq!(State::BYTES, 8 + 24 + 24 + 8 + 8 + 2 + 24 + 8 + 8);
        assert_eq!(State::bytes(0), 8 + 24 + 24 + 8 + 8 + 2);
        assert_eq!(State::bytes(CHARGE), 8 + 24 + 24 + 8 + 8 + 2 + 8);
    }
}
