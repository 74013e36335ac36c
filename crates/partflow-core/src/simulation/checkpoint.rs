//! Checkpoints: everything needed to continue bit for bit (the state, the clock, counters and
//! step size, the ledger and the resting contacts that warm-start the next step), versioned
//! and checksummed. The scalars are in [`FLOATS`] and [`INTEGERS`], the one list both writing
//! and reading go through; the caches are not saved (a restored run rebuilds them, and results
//! never depend on their history).
//!
//! Layout (little-endian, 8-byte words): magic, version, n, the number of per-particle fields,
//! each field as its name (length, then the bytes padded to a word) and its n × width words
//! (the fields [`crate::state::FIELDS`] marks saved, in their order), the floats (the ledger's
//! sums among them; with rotation on, then the entries of rotation), the integers, the wall loads, the number of warm contacts and each one's
//! (i, j, λ, f_t, and with rotation the resisting impulse), then an FNV-1a checksum of all that. A field the file does not hold takes
//! its declared fill (a checkpoint written before the field existed still resumes); a field
//! this build does not know is refused. Format 3 (the particles' fields interleaved) is read
//! too.
use super::{Entry, Simulation};
use crate::contact::{warms, Contact};
use crate::error::Error;
use crate::state::{State, SAVED};
use crate::Vec3;

const MAGIC: &[u8] = b"PARTFLOW-CHECKPOINT\0";
/// Bumped whenever the layout changes (2: the material of each particle; 3: its id, the wall
/// work, the outlets' counts and the wall loads; 4: the particles' fields by name, from their
/// declaration; 5: the contact updates counter; 6: the initial kinetic energy; 7: the run's
/// physics flags after n, and the entries of every physics on after the floats).
pub const VERSION: u64 = 7;
/// The oldest format this build still reads.
const OLDEST: u64 = 3;

type Field<T> = (fn(&Simulation) -> T, fn(&mut Simulation, T));
/// A [`Field`] with the format that added it.
type Since<T> = (fn(&Simulation) -> T, fn(&mut Simulation, T), u64);

/// The floating-point scalars, in file order.
const FLOATS: [Field<f64>; 15] = [
    (|s| s.time, |s, x| s.time = x),
    (|s| s.dt_next, |s, x| s.dt_next = x),
    (|s| s.prev_dt, |s, x| s.prev_dt = x),
    (|s| s.accel_max, |s, x| s.accel_max = x),
    (|s| s.gravity_potential0, |s, x| s.gravity_potential0 = x),
    (|s| s.added_kinetic, |s, x| s.added_kinetic = x),
    (|s| s.last.dt, |s, x| s.last.dt = x),
    (|s| s.added_potential, |s, x| s.added_potential = x),
    (|s| s.ledger[Entry::Impact], |s, x| s.ledger[Entry::Impact] = x),
    (|s| s.ledger[Entry::Friction], |s, x| s.ledger[Entry::Friction] = x),
    (|s| s.ledger[Entry::Correction], |s, x| s.ledger[Entry::Correction] = x),
    (|s| s.ledger[Entry::GravityPotential], |s, x| s.ledger[Entry::GravityPotential] = x),
    (|s| s.ledger[Entry::WallWork], |s, x| s.ledger[Entry::WallWork] = x),
    (|s| s.discharged_mass, |s, x| s.discharged_mass = x),
    (|s| s.discharged_energy, |s, x| s.discharged_energy = x),
];

/// A float added in a later format: getter, setter, the format, its value for older files.
type Later = (fn(&Simulation) -> f64, fn(&mut Simulation, f64), u64, f64);

/// Floating-point scalars added after format 4, in file order (after [`FLOATS`] and the
/// entries of rotation), each with the format that added it and its value for an older file.
const LATER_FLOATS: [Later; 2] = [
    // (unknown in an older file: the correction's guard is off for such a resumed run)
    (|s| s.kinetic0, |s, x| s.kinetic0 = x, 6, f64::INFINITY),
    (|s| s.pair_potential0, |s, x| s.pair_potential0 = x, 7, f64::INFINITY),
];

/// The integer scalars, in file order, each with the format that added it (older files do
/// not hold it: it reads as 0).
const INTEGERS: [Since<u64>; 15] = [
    (|s| s.steps, |s, x| s.steps = x, 3),
    (|s| s.rejected, |s, x| s.rejected = x, 3),
    (|s| s.iterations_total, |s, x| s.iterations_total = x, 3),
    (|s| s.unconverged, |s, x| s.unconverged = x, 3),
    (|s| s.sweeps_total, |s, x| s.sweeps_total = x, 3),
    (|s| s.last.iterations as u64, |s, x| s.last.iterations = x as u32, 3),
    (|s| s.last.rejected as u64, |s, x| s.last.rejected = x as u32, 3),
    (|s| s.active_contacts as u64, |s, x| s.active_contacts = x as usize, 3),
    (|s| s.solves_total, |s, x| s.solves_total = x, 3),
    (|s| s.solves_capped, |s, x| s.solves_capped = x, 3),
    (|s| s.discharged, |s, x| s.discharged = x, 3),
    (|s| s.next_id, |s, x| s.next_id = x, 3),
    (|s| s.particle_steps, |s, x| s.particle_steps = x, 3),
    (|s| s.fast_steps, |s, x| s.fast_steps = x, 4),
    (|s| s.updates_total, |s, x| s.updates_total = x, 5),
];

/// Words per particle in format 3: position, velocity, radius, mass, material, id.
const V3_WORDS: usize = 10;

impl Simulation {
    /// The ledger entries of the physics on (rotation, charges, a fluid), saved after
    /// [`FLOATS`] in entry order (format 6 held only rotation's: the same words).
    fn physics_entries(&self) -> impl Iterator<Item = Entry> + 'static {
        let physics = self.physics();
        Entry::ALL.iter().copied().filter(move |&e| {
            let needs = crate::ledger::ENTRIES[e as usize].needs;
            needs != 0 && needs & !physics == 0
        })
    }
}

/// Bytes of a field's name in the file: its length word, then the name padded to words.
fn name_len(name: &str) -> usize {
    8 + name.len().div_ceil(8) * 8
}

impl Simulation {
    /// Everything needed to continue bit for bit: state, clock, counters, step size, ledger,
    /// and the resting contacts that warm-start the next step. See [`restore`](Self::restore).
    pub fn checkpoint(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.checkpoint_len());
        self.write_checkpoint(&mut |b| out.extend_from_slice(b));
        out
    }

    /// Length of [`checkpoint`](Self::checkpoint)'s bytes.
    pub fn checkpoint_len(&self) -> usize {
        let warm = self.prev_contacts.iter().filter(|c| warms(c)).count();
        let saved = || self.fields().filter(|f| f.has(SAVED));
        MAGIC.len()
            + 32
            + saved().map(|f| name_len(f.name)).sum::<usize>()
            + 8 * saved().map(|f| f.width).sum::<usize>() * self.len()
            + 8 * (FLOATS.len() + self.physics_entries().count() + LATER_FLOATS.len() + INTEGERS.len() + 2)
            + 48 * self.wall_load.len()
            + (48 + 24 * self.rotates() as usize) * warm
            + 8
    }

    /// Streams [`checkpoint`](Self::checkpoint)'s bytes into `sink`, in pieces (no copy of the
    /// whole).
    pub fn write_checkpoint(&self, sink: &mut dyn FnMut(&[u8])) {
        let mut w = Writer { hash: FNV_OFFSET, sink };
        w.bytes(MAGIC);
        w.u64(VERSION);
        let st = &self.state;
        w.u64(st.len() as u64);
        w.u64(self.physics() as u64);
        w.u64(self.fields().filter(|f| f.has(SAVED)).count() as u64);
        st.write_saved(self.physics(), &mut |name, words| {
            w.u64(name.len() as u64);
            let mut b = name.as_bytes().to_vec();
            b.resize(name.len().div_ceil(8) * 8, 0);
            w.bytes(&b);
            // (words in batches: one sink call per word costs the streamed write its speed)
            let mut buf: Vec<u8> = Vec::with_capacity(8192);
            words(&mut |x| {
                buf.extend_from_slice(&x.to_le_bytes());
                if buf.len() == 8192 {
                    w.bytes(&buf);
                    buf.clear();
                }
            });
            w.bytes(&buf);
        });
        for (get, _) in FLOATS {
            w.f(get(self));
        }
        for e in self.physics_entries() {
            w.f(self.ledger[e]);
        }
        for (get, _, _, _) in LATER_FLOATS {
            w.f(get(self));
        }
        for (get, _, _) in INTEGERS {
            w.u64(get(self));
        }
        w.u64(self.wall_load.len() as u64);
        for l in &self.wall_load {
            for &x in l {
                w.f(x);
            }
        }
        let warm = || self.prev_contacts.iter().filter(|c| warms(c));
        w.u64(warm().count() as u64);
        for c in warm() {
            w.u64(c.i as u64);
            w.u64(c.j as u64);
            w.f(c.lambda);
            w.v3(c.ft);
            if self.rotates() {
                w.v3(c.mr);
            }
        }
        let sum = w.hash;
        (w.sink)(&sum.to_le_bytes());
    }

    /// Restores a [`checkpoint`](Self::checkpoint) into a simulation built with the same
    /// domain, parameters and materials. Errors name what is wrong (foreign file, other
    /// version, corrupt); on an error nothing is changed.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), Error> {
        let bad = |w: &str| Error::input("checkpoint", w.to_string());
        if bytes.len() < MAGIC.len() + 16 || &bytes[..MAGIC.len()] != MAGIC {
            return Err(bad("not a partflow checkpoint"));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        if fnv1a(body) != u64::from_le_bytes(tail.try_into().unwrap()) {
            return Err(bad("corrupted (checksum mismatch)"));
        }
        let mut r = Reader { b: body, at: MAGIC.len() };
        let version = r.u64()?;
        if !(OLDEST..=VERSION).contains(&version) {
            return Err(bad(&format!("written by checkpoint format {version}, this partflow reads formats {OLDEST} to {VERSION}")));
        }
        let n = r.u64()? as usize;
        let mut st = State::default();
        // (before format 7: the physics of the fields the file holds, rotation's)
        let mut physics = if version >= 7 { Some(r.u64()?) } else { None };
        let mut rotating = false;
        if version == 3 {
            if n > (body.len() - r.at) / (8 * V3_WORDS) {
                return Err(bad("corrupted (truncated)"));
            }
            for _ in 0..n {
                st.position.push(r.v3()?);
                st.velocity.push(r.v3()?);
                st.radius.push(r.f()?);
                st.mass.push(r.f()?);
                st.material.push(r.u64()?.min(u16::MAX as u64) as u16);
                st.id.push(r.u64()?);
            }
        } else {
            let fields = r.u64()?;
            if fields > 4096 {
                return Err(bad("corrupted (field count)"));
            }
            for _ in 0..fields {
                let len = r.u64()? as usize;
                if len > 256 {
                    return Err(bad("corrupted (field name)"));
                }
                let mut name = Vec::with_capacity(len.div_ceil(8) * 8);
                for _ in 0..len.div_ceil(8) {
                    name.extend_from_slice(&r.take()?);
                }
                name.truncate(len);
                let name = String::from_utf8(name).map_err(|_| bad("corrupted (field name)"))?;
                let width = State::spec(&name).filter(|f| f.has(SAVED)).map_or(1, |f| f.width);
                if n > (body.len() - r.at) / (8 * width) {
                    return Err(bad("corrupted (truncated)"));
                }
                if !st.read_saved(&name, n, &mut || r.u64())? {
                    return Err(bad(&format!("holds the particle field {name:?}, which this partflow does not know")));
                }
                rotating |= State::spec(&name).is_some_and(|f| f.has(crate::state::ROTATION));
            }
        }
        let file = *physics.get_or_insert(if rotating { crate::state::ROTATION as u64 } else { 0 });
        for (flag, name) in crate::state::PHYSICS_NAMES {
            let (a, b) = (file & flag as u64 != 0, self.physics() & flag != 0);
            if a != b {
                let on = |b: bool| if b { "on" } else { "off" };
                let key = match name {
                    "rotation" => "[integrator] rotation",
                    "charge" => "charges",
                    _ => "[fluid]",
                };
                return Err(bad(&format!("written by a run with {name} {}; this scenario has {key} {}", on(a), on(b))));
            }
        }
        // fields the file does not hold take their declared fill
        st.complete(0).map_err(|e| bad(&format!("corrupted ({e})")))?;
        if let Some(&m) = st.material.iter().find(|&&m| m as usize >= self.materials.len()) {
            return Err(bad(&format!("material {m} of a particle is not among the scenario's {}", self.materials.len())));
        }
        let floats: Vec<f64> = FLOATS.iter().map(|_| r.f()).collect::<Result<_, _>>()?;
        let rot_entries: Vec<(Entry, f64)> = self.physics_entries().map(|e| Ok((e, r.f()?))).collect::<Result<_, Error>>()?;
        let later: Vec<f64> =
            LATER_FLOATS.iter().map(|&(_, _, since, old)| if since <= version { r.f() } else { Ok(old) }).collect::<Result<_, _>>()?;
        let ints: Vec<u64> =
            INTEGERS.iter().map(|&(_, _, since)| if since <= version { r.u64() } else { Ok(0) }).collect::<Result<_, _>>()?;
        let nw = r.u64()? as usize;
        if nw != self.wall_load.len() {
            return Err(bad(&format!("holds loads of {nw} walls, the scenario has {}", self.wall_load.len())));
        }
        let mut wall_load = vec![[0.0; 6]; nw];
        for l in &mut wall_load {
            for x in l.iter_mut() {
                *x = r.f()?;
            }
        }
        let m = r.u64()? as usize;
        let rot = self.rotates();
        if m > (body.len() - r.at) / (48 + 24 * rot as usize) {
            return Err(bad("corrupted (truncated)"));
        }
        let mut prev = Vec::with_capacity(m);
        for _ in 0..m {
            let i = r.u64()? as u32;
            let j = r.u64()? as u32;
            let lambda = r.f()?;
            let ft = r.v3()?;
            let mr = if rot { r.v3()? } else { [0.0; 3] };
            prev.push(Contact { i, j, lambda, ft, mr, resting: true, ..Default::default() });
        }
        if r.at != body.len() {
            return Err(bad("corrupted (trailing bytes)"));
        }
        if st.len() != n {
            return Err(bad(&format!("corrupted (holds {} particles, says {n})", st.len())));
        }
        let features = self.walls.features();
        let valid =
            |c: &Contact| (c.i as usize) < n && if c.is_wall() { c.j - crate::contact::WALL < features } else { (c.j as usize) < n };
        if !prev.iter().all(valid) {
            return Err(bad("corrupted (a contact names a particle or wall that is not there)"));
        }
        // every scalar is overwritten below (append books the particles' energy)
        self.state = State::default();
        self.append(st);
        for ((_, set), x) in FLOATS.iter().zip(floats) {
            set(self, x);
        }
        for (e, x) in rot_entries {
            self.ledger[e] = x;
        }
        for ((_, set, _, _), x) in LATER_FLOATS.iter().zip(later) {
            set(self, x);
        }
        for ((_, set, _), x) in INTEGERS.iter().zip(ints) {
            set(self, x);
        }
        self.wall_load = wall_load;
        // restored law indices (the checkpoint does not store them: they follow the materials)
        for c in &mut prev {
            c.law = if c.is_wall() {
                self.walls.law(&self.laws, &self.state.material, c.i as usize, c.j - crate::contact::WALL)
            } else {
                self.laws.pair(&self.state.material, c.i as usize, c.j as usize)
            };
        }
        self.prev_contacts = prev;
        self.drop_caches();
        Ok(())
    }
}

/// Checkpoint bytes into a sink, hashed (FNV-1a) on the way.
struct Writer<'a> {
    hash: u64,
    sink: &'a mut dyn FnMut(&[u8]),
}
impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.hash = fnv1a_from(self.hash, b);
        (self.sink)(b);
    }
    fn u64(&mut self, x: u64) {
        self.bytes(&x.to_le_bytes());
    }
    fn f(&mut self, x: f64) {
        self.bytes(&x.to_le_bytes());
    }
    fn v3(&mut self, v: Vec3) {
        let mut b = [0u8; 24];
        for k in 0..3 {
            b[8 * k..8 * k + 8].copy_from_slice(&v[k].to_le_bytes());
        }
        self.bytes(&b);
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}
impl Reader<'_> {
    fn take(&mut self) -> Result<[u8; 8], Error> {
        let s = self.b.get(self.at..self.at + 8).ok_or_else(|| Error::input("checkpoint", "corrupted (truncated)"))?;
        self.at += 8;
        Ok(s.try_into().unwrap())
    }
    fn u64(&mut self) -> Result<u64, Error> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn f(&mut self) -> Result<f64, Error> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    fn v3(&mut self) -> Result<Vec3, Error> {
        Ok([self.f()?, self.f()?, self.f()?])
    }
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a 64-bit: a checksum against torn or damaged files (not a cryptographic hash).
fn fnv1a(b: &[u8]) -> u64 {
    fnv1a_from(FNV_OFFSET, b)
}

/// FNV-1a continued from `h` over `b`.
fn fnv1a_from(mut h: u64, b: &[u8]) -> u64 {
    for &x in b {
        h ^= x as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}
