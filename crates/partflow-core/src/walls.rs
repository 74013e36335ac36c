//! Walls beyond the box faces (docs/model.md §5): planes (optionally with a circular hole),
//! tubes (cylinders and cones: a straight meridian from (t0, r0) to (t1, r1) swept about an
//! axis) and triangle meshes, each optionally in rigid motion.
//!
//! A wall meets a sphere at the point of its surface nearest the centre: the contact's normal
//! is the direction from the centre to that point, its gap the distance less the radius, and
//! the law sees the velocity of the wall's material there ([`Motion::velocity_at`]), so a
//! turning drum drags its bed by the same friction law a still one applies. A wall is an
//! infinite-mass partner: the contact's reduced mass is the particle's.
//!
//! Contacts carry `j = WALL + feature`: features 0..6 are the box faces
//! ([`crate::domain::Domain::wall_faces`]), then each wall's features in order (one for an
//! analytic wall; faces, edges and vertices for a mesh, see [`crate::mesh`]). Feature ids are
//! stable from step to step, so a resting contact warm-starts its successor.
use crate::contact::{Contact, Context, WALL};
use crate::error::Error;
pub(crate) use crate::geometry::touch_point;
use crate::geometry::Bins;
pub use crate::geometry::{Motion, Touch};
use crate::law::LawTable;
use crate::mesh::Mesh;
use crate::state::State;
use crate::{add, cross, dot, norm, scale, sub, Vec3};

/// Features of the box: its six faces.
pub const BOX_FEATURES: u32 = 6;

/// A circular orifice in a plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hole {
    /// Centre (projected onto the plane) [length].
    pub center: Vec3,
    /// Radius [length].
    pub radius: f64,
}

/// The geometry of a wall.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A half-space boundary: particles live on the side `normal` points to. With a hole it
    /// is a thin plate (both faces act; the hole's rim is a circle particles can touch).
    Plane {
        /// A point of the plane [length].
        point: Vec3,
        /// Unit normal, towards the particles.
        normal: Vec3,
        /// Optional orifice.
        hole: Option<Hole>,
    },
    /// A cylinder (`radii[0] == radii[1]`) or a cone: the surface at distance r(t) from the
    /// axis, r linear from `radii[0]` at `extent[0]` to `radii[1]` at `extent[1]` (t along
    /// `axis` from `point`). Without an extent, an infinite cylinder. Both faces act; `inside`
    /// says where particles are placed (inside: a drum, a silo, a hopper; outside: a post).
    Tube {
        /// A point on the axis [length].
        point: Vec3,
        /// Unit axis.
        axis: Vec3,
        /// Radii at the two ends [length].
        radii: [f64; 2],
        /// From–to along the axis [length]; `None`: infinite (then the radii are equal).
        extent: Option<[f64; 2]>,
        /// Particles inside.
        inside: bool,
    },
    /// A triangle mesh (both faces act).
    Mesh(Box<Mesh>),
}

/// One wall: geometry at t = 0, rigid motion, and the material its contacts use (`None`: the
/// box walls' law of the particle's material).
#[derive(Debug, Clone, PartialEq)]
pub struct Wall {
    /// Geometry at t = 0.
    pub shape: Shape,
    /// Rigid motion.
    pub motion: Motion,
    /// Material index (into the run's materials), or `None`.
    pub material: Option<u16>,
}

/// A unit vector perpendicular to unit `a`.
fn perpendicular(a: Vec3) -> Vec3 {
    let t = if a[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let p = sub(t, scale(a, dot(t, a)));
    scale(p, 1.0 / norm(p))
}

impl Shape {
    /// Where a sphere of centre `r`, radius `rad` meets this (analytic) shape.
    pub fn touch(&self, r: Vec3, rad: f64) -> Touch {
        match self {
            Shape::Plane { point, normal, hole } => {
                let s = dot(sub(r, *point), *normal);
                if let Some(h) = hole {
                    let q = sub(sub(r, h.center), scale(*normal, dot(sub(r, h.center), *normal)));
                    let rho = norm(q);
                    if rho < h.radius {
                        let e = if rho > 0.0 { scale(q, 1.0 / rho) } else { perpendicular(*normal) };
                        let mut t = touch_point(r, rad, add(h.center, scale(e, h.radius)));
                        t.allowed = s >= 0.0;
                        return t;
                    }
                    // a plate: the face on the centre's side
                    let n = if s >= 0.0 { scale(*normal, -1.0) } else { *normal };
                    return Touch { gap: s.abs() - rad, n, point: sub(r, scale(*normal, s)), allowed: s >= 0.0 };
                }
                Touch { gap: s - rad, n: scale(*normal, -1.0), point: sub(r, scale(*normal, s)), allowed: s >= 0.0 }
            }
            Shape::Tube { point, axis, radii, extent, inside } => {
                let d = sub(r, *point);
                let t = dot(d, *axis);
                let q = sub(d, scale(*axis, t));
                let rho = norm(q);
                let e = if rho > 0.0 { scale(q, 1.0 / rho) } else { perpendicular(*axis) };
                let (a, b) = match extent {
                    Some(x) => ([x[0], radii[0]], [x[1], radii[1]]),
                    None => ([t - 1.0, radii[0]], [t + 1.0, radii[0]]),
                };
                // the meridian segment A→B in (t, ρ); P the centre's (t, ρ)
                let (ut, ur) = (b[0] - a[0], b[1] - a[1]);
                let l2 = ut * ut + ur * ur;
                let tau = ((t - a[0]) * ut + (rho - a[1]) * ur) / l2;
                if (0.0..=1.0).contains(&tau) {
                    let l = l2.sqrt();
                    // unit meridian normal towards the axis side: (ur, −ut)/l has ρ-part −ut/l…
                    let (nt, nr) = (ur / l, -ut / l);
                    // signed distance, positive on the axis side when ut > 0
                    let (nt, nr) = if nr <= 0.0 { (nt, nr) } else { (-nt, -nr) };
                    let sigma = (t - a[0]) * nt + (rho - a[1]) * nr;
                    let nu = add(scale(*axis, nt), scale(e, nr)); // towards the axis side
                    let toward_axis = sigma >= 0.0;
                    let n = if toward_axis { scale(nu, -1.0) } else { nu };
                    let point = add(r, scale(n, sigma.abs()));
                    return Touch { gap: sigma.abs() - rad, n, point, allowed: toward_axis == *inside };
                }
                let c = if tau < 0.0 { a } else { b };
                touch_point(r, rad, add(add(*point, scale(*axis, c[0])), scale(e, c[1])))
            }
            Shape::Mesh(_) => unreachable!("meshes meet spheres through crate::mesh"),
        }
    }

    /// This shape at time `t` under `motion`.
    pub fn moved(&self, motion: &Motion, t: f64) -> Shape {
        match self {
            Shape::Plane { point, normal, hole } => Shape::Plane {
                point: motion.place(*point, t),
                normal: motion.turn(*normal, t),
                hole: hole.map(|h| Hole { center: motion.place(h.center, t), radius: h.radius }),
            },
            Shape::Tube { point, axis, radii, extent, inside } => {
                Shape::Tube { point: motion.place(*point, t), axis: motion.turn(*axis, t), radii: *radii, extent: *extent, inside: *inside }
            }
            Shape::Mesh(m) => Shape::Mesh(Box::new(m.moved(motion, t))),
        }
    }

    /// Whether `motion` moves this shape's surface (a turning drum about its own axis, or a
    /// turntable about its normal, does not: only its material moves).
    pub fn moves_under(&self, motion: &Motion) -> bool {
        if motion.velocity != [0.0; 3] {
            return true;
        }
        let w = motion.angular_velocity;
        if w == [0.0; 3] {
            return false;
        }
        let parallel = |a: Vec3| norm(cross(w, a)) <= 1e-12 * norm(w);
        match self {
            Shape::Plane { point, normal, hole } => {
                !(parallel(*normal) && dot(sub(motion.center, *point), *normal).abs() <= 1e-12 * (1.0 + norm(*point)))
                    || hole.is_some_and(|h| norm(cross(sub(h.center, motion.center), *normal)) > 1e-12 * (1.0 + norm(h.center)))
            }
            Shape::Tube { point, axis, .. } => {
                let off = sub(motion.center, *point);
                !(parallel(*axis) && norm(cross(off, *axis)) <= 1e-12 * (1.0 + norm(*point)))
            }
            Shape::Mesh(_) => true,
        }
    }
}

/// A box region whose particles leave the run (centre in `[lower, upper)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outlet {
    /// Lower corner [length].
    pub lower: Vec3,
    /// Upper corner [length].
    pub upper: Vec3,
}

/// The walls of a run, their geometry now, and the feature numbering.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Walls {
    /// As given (t = 0).
    pub list: Vec<Wall>,
    /// Geometry at `at_time`.
    now: Vec<Shape>,
    at_time: f64,
    /// Feature id (after the box faces) of each wall's first feature, and one past the last.
    first: Vec<u32>,
    /// Whether each wall's surface moves.
    moving: Vec<bool>,
    /// Bound on the speed of any moving surface point inside the box [length/time].
    surface_speed: f64,
    /// Each wall's bound (0 for a wall whose surface does not move), as (translation |V|,
    /// turn |ω| × its reach).
    speeds: Vec<(f64, f64)>,
    /// Which still walls come near each cell of a coarse grid over the box.
    grid: WallGrid,
}

/// A coarse grid over the box listing, per cell, the still walls that come within `reach` of
/// it: a sphere's wall candidates are then the walls of its cell (usually none) and the moving
/// ones, so 20 walls do not cost 20 tests per sphere at every row rebuild.
#[derive(Debug, Clone, Default, PartialEq)]
struct WallGrid {
    /// The still walls within reach of each cell.
    bins: Bins,
    /// The reach the grid was built for (0: not built) [length].
    reach: f64,
}

impl Walls {
    /// The walls `list` of a run in box `dom` (each checked: finite, unit directions, inside
    /// the box).
    pub fn new(mut list: Vec<Wall>, dom: &crate::Domain) -> Result<Walls, Error> {
        for (k, w) in list.iter_mut().enumerate() {
            normalise(&mut w.shape, k)?;
        }
        let mut first = vec![0u32];
        let mut moving = Vec::with_capacity(list.len());
        let (lo, hi) = (dom.lower, dom.upper);
        let diag = norm(sub(hi, lo));
        let mut speeds = vec![(0.0f64, 0.0f64); list.len()];
        for (k, w) in list.iter().enumerate() {
            check_wall(w, k, dom)?;
            let count = match &w.shape {
                Shape::Mesh(m) => m.features(),
                _ => 1,
            };
            first.push(first[k] + count);
            let mv = w.shape.moves_under(&w.motion);
            moving.push(mv);
            if mv {
                // how far from the centre of rotation a surface point inside the box can be (a
                // mesh's vertices keep their distance to the centre, which moves with them)
                let reach = match &w.shape {
                    Shape::Mesh(m) => m.vertices.iter().map(|&x| norm(sub(x, w.motion.center))).fold(0.0, f64::max),
                    _ => diag + norm(sub(w.motion.center, lo)).max(norm(sub(w.motion.center, hi))),
                };
                speeds[k] = (norm(w.motion.velocity), norm(w.motion.angular_velocity) * reach);
            }
        }
        let now = list.iter().map(|w| w.shape.clone()).collect();
        let surface_speed = speeds.iter().map(|&(v, w)| v + w).fold(0.0, f64::max);
        Ok(Walls { list, now, at_time: 0.0, first, moving, surface_speed, speeds, grid: WallGrid::default() })
    }

    /// Checks that every moving wall stays in the box `dom` until `t_end`, where its motion
    /// takes it (a translation's path is its ends, the box being convex; a rotation is sampled
    /// 64 times): a piston driven out of the box crushed the spheres below the floor.
    pub fn check_until(&self, dom: &crate::Domain, t_end: f64) -> Result<(), Error> {
        for (k, w) in self.list.iter().enumerate() {
            if !self.moving[k] || !(t_end > 0.0) {
                continue;
            }
            let (v, turn) = self.speeds[k];
            if !(v * t_end).is_finite() || !(turn * t_end).is_finite() {
                return Err(Error::input(
                    format!("walls[{k}].{}", motion_key(v * t_end, turn * t_end)),
                    format!("the motion it takes by t = {t_end:.6e} s is beyond the floats"),
                ));
            }
            let samples = if w.motion.angular_velocity == [0.0; 3] { 1 } else { 64 };
            for s in 1..=samples {
                let t = t_end * s as f64 / samples as f64;
                let moved = Wall { shape: w.shape.moved(&w.motion, t), motion: w.motion, material: w.material };
                if let Err(e) = check_wall(&moved, k, dom) {
                    let why = e.to_string();
                    let why = why.split_once(": ").map_or(why.as_str(), |x| x.1).to_string();
                    return Err(Error::input(
                        // (a translation takes a wall out: a turn about its own axis moves no
                        // geometry, however fast its surface)
                        format!("walls[{k}].{}", if v > 0.0 { "velocity" } else { "angular_velocity" }),
                        format!("its motion takes it outside the domain box by t = {t:.6e} s ({why})"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Whether there are walls besides the box faces.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// The time the geometry is at [time].
    pub fn time(&self) -> f64 {
        self.at_time
    }

    /// Bound on how fast any moving wall surface moves [length/time] (0: none moves).
    pub fn surface_speed(&self) -> f64 {
        self.surface_speed
    }

    /// The wall whose surface may move fastest and that bound [length/time] (None: no wall
    /// moves).
    pub fn fastest(&self) -> Option<(usize, f64)> {
        self.speeds.iter().map(|&(v, w)| v + w).enumerate().filter(|&(_, s)| s > 0.0).fold(None, |b, (k, s)| match b {
            Some((_, t)) if t >= s => b,
            _ => Some((k, s)),
        })
    }

    /// Refuses a wall whose surface moves so fast that a step of `dt_min` [time] moves it
    /// more than `most` [length] (the steps could not follow it: a mesh turning at 1e200
    /// rad/s gave a step bound of NaN).
    pub fn check_speeds(&self, dt_min: f64, most: f64) -> Result<(), Error> {
        for (k, &(v, w)) in self.speeds.iter().enumerate() {
            let s = v + w;
            if !(s * dt_min <= most) {
                return Err(Error::input(
                    format!("walls[{k}].{}", motion_key(v, w)),
                    if s.is_finite() {
                        format!(
                            "its surface moves at up to {s:.3e} (length/time): a step of dt_min = {dt_min:e} would move it {:.3e}, \
                             more than the {most:.3e} the smallest sphere allows (an eighth of its radius)",
                            s * dt_min
                        )
                    } else {
                        "its surface's speed is beyond the floats".into()
                    },
                ));
            }
        }
        Ok(())
    }

    /// Brings the geometry to time `t` (a no-op for walls whose surface does not move).
    pub fn set_time(&mut self, t: f64) {
        if self.at_time == t {
            return;
        }
        for (k, w) in self.list.iter().enumerate() {
            if self.moving[k] {
                self.now[k] = w.shape.moved(&w.motion, t);
            }
        }
        self.at_time = t;
    }

    /// The wall of feature `f` (≥ [`BOX_FEATURES`]).
    #[inline]
    pub fn wall_of(&self, f: u32) -> usize {
        self.first.partition_point(|&x| x <= f - BOX_FEATURES) - 1
    }

    /// Features in all: the box faces and every wall's.
    #[inline]
    pub fn features(&self) -> u32 {
        BOX_FEATURES + self.first.last().copied().unwrap_or(0)
    }

    /// The feature id of wall `w`'s first feature.
    #[inline]
    pub fn first_feature(&self, w: usize) -> u32 {
        BOX_FEATURES + self.first[w]
    }

    /// The partner index a candidate list uses for wall `w`: `WALL` + its first feature.
    #[inline]
    pub fn candidate(&self, w: usize) -> u32 {
        WALL + self.first_feature(w)
    }

    /// The candidate id of the wall a contact partner `j ≥ WALL` belongs to (`j` itself for box
    /// faces and analytic walls).
    #[inline]
    pub fn candidate_of(&self, j: u32) -> u32 {
        let f = j - WALL;
        if f < BOX_FEATURES || self.list.is_empty() {
            j
        } else {
            self.candidate(self.wall_of(f))
        }
    }

    /// Makes the coarse grid hold every still wall within `reach` (≥ radius + skin of any
    /// sphere [`near`](Self::near) will be asked about) of each cell; built once (again only
    /// for a wider reach, then with twice it).
    pub fn prepare(&mut self, dom: &crate::Domain, reach: f64) {
        if self.list.is_empty() || (self.grid.reach > 0.0 && reach <= self.grid.reach) {
            return;
        }
        let reach = if self.grid.reach > 0.0 { 2.0 * reach } else { 1.5 * reach };
        let len = dom.length();
        // cells about 4 reaches wide, at most 32 per axis
        let dims: [usize; 3] = std::array::from_fn(|a| ((len[a] / (4.0 * reach)).floor() as usize).clamp(1, 32));
        let h: Vec3 = std::array::from_fn(|a| len[a] / dims[a] as f64);
        let half = 0.5 * norm(h);
        let mut bins = Bins::new(dom.lower, h, dims);
        let mut pairs: Vec<(usize, u32)> = Vec::new();
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let c = [
                        dom.lower[0] + (x as f64 + 0.5) * h[0],
                        dom.lower[1] + (y as f64 + 0.5) * h[1],
                        dom.lower[2] + (z as f64 + 0.5) * h[2],
                    ];
                    let cell = bins.index([x, y, z]);
                    for (w, s) in self.now.iter().enumerate() {
                        if self.moving[w] {
                            continue;
                        }
                        let near = match s {
                            Shape::Mesh(m) => m.any_within(c, half + reach),
                            _ => s.touch(c, 0.0).gap.abs() <= half + reach,
                        };
                        if near {
                            pairs.push((cell, w as u32));
                        }
                    }
                }
            }
        }
        bins.fill(&pairs);
        self.grid = WallGrid { bins, reach };
    }

    /// Walls whose gap to the sphere (`r`, `rad`) is below `reach`, as candidate ids
    /// (ascending), into `out`; meshes add the triangles within reach to `tris` as
    /// `(wall, triangle)`. With the grid [`prepare`](Self::prepare)d for at least
    /// `rad + reach`, only the walls of the sphere's cell and the moving ones are tested.
    pub fn near(&self, r: Vec3, rad: f64, reach: f64, out: &mut Vec<u32>, tris: &mut Vec<(u32, u32)>) {
        if self.grid.reach >= rad + reach {
            let g = &self.grid.bins;
            let listed = g.at(g.index(g.cell_of(r)));
            let mut k = 0;
            for w in 0..self.now.len() {
                let take = if self.moving[w] {
                    true
                } else if k < listed.len() && listed[k] as usize == w {
                    k += 1;
                    true
                } else {
                    false
                };
                if take {
                    self.near_one(w, r, rad, reach, out, tris);
                }
            }
            return;
        }
        for w in 0..self.now.len() {
            self.near_one(w, r, rad, reach, out, tris);
        }
    }

    fn near_one(&self, w: usize, r: Vec3, rad: f64, reach: f64, out: &mut Vec<u32>, tris: &mut Vec<(u32, u32)>) {
        let near = match &self.now[w] {
            Shape::Mesh(m) => {
                let before = tris.len();
                m.near(r, rad + reach, w as u32, tris);
                tris.len() > before
            }
            s => s.touch(r, rad).gap < reach,
        };
        if near {
            out.push(self.candidate(w));
        }
    }

    /// Whether the wall of candidate id `j` comes within `gap` of the sphere (`r`, `rad`)
    /// (a mesh: through one of the sphere's triangles `tris`, `(wall, triangle)`).
    pub fn within(&self, j: u32, r: Vec3, rad: f64, tris: &[(u32, u32)], gap: f64) -> bool {
        let w = self.wall_of(j - WALL);
        match &self.now[w] {
            Shape::Mesh(m) => of_wall(tris, w).iter().any(|&(_, t)| m.gap(t as usize, r, rad) < gap),
            s => s.touch(r, rad).gap < gap,
        }
    }

    /// The law index of particle `i` (materials `mat`) against the wall of feature `f`.
    #[inline]
    pub fn law(&self, laws: &LawTable, mat: &[u16], i: usize, f: u32) -> u32 {
        if f < BOX_FEATURES {
            return laws.wall(mat, i);
        }
        match self.list[self.wall_of(f)].material {
            Some(m) => (mat.get(i).map_or(0, |&a| a as usize) * laws.nm + m as usize) as u32,
            None => laws.wall(mat, i),
        }
    }

    /// The contacts of particle `i` (centre `ri`, radius `rad`, velocity `vi`, mass `mi`,
    /// materials `mat`) with the wall of candidate id `j` whose gap is below `skin`, appended
    /// to `out` sorted by feature; `tris`: the particle's mesh triangles `(wall, triangle)`
    /// from [`near`](Self::near) (only read for a mesh). Box faces too (`j − WALL` < 6).
    #[allow(clippy::too_many_arguments)]
    pub fn contacts(
        &self,
        dom: &crate::Domain,
        (i, j): (u32, u32),
        laws: &LawTable,
        st: &State,
        tris: &[(u32, u32)],
        skin: f64,
        dt: f64,
        out: &mut Vec<Contact>,
    ) {
        let f = j - WALL;
        let mat = &st.material;
        if f < BOX_FEATURES {
            out.extend(Contact::with_wall(dom, (i, f as usize, laws.wall(mat, i as usize)), st, skin, dt));
            return;
        }
        let w = self.wall_of(f);
        let law = self.law(laws, mat, i as usize, f);
        let wall = &self.list[w];
        let (ri, rad) = (st.position[i as usize], st.radius[i as usize]);
        let mut push = |feature: u32, t: Touch| {
            if t.gap < skin {
                let vw = wall.motion.velocity_at(t.point, self.at_time);
                out.push(Contact::new(&Context::wall(st, (i as usize, feature, law), t.n, t.gap, (vw, wall.motion.angular_velocity)), dt));
            }
        };
        match &self.now[w] {
            Shape::Mesh(m) => {
                let first = self.first_feature(w);
                m.touches_each(ri, rad, skin, of_wall(tris, w).iter().map(|&(_, t)| t), |local, t| push(first + local, t));
            }
            s => push(f, s.touch(ri, rad)),
        }
    }

    /// Whether the centre of a sphere of radius `rad` in contact `c` with feature `f` (a box
    /// face, or a wall's) has crossed to the far side of it at time `t`, the end of a step of
    /// `dt` that moves the centre by `d` to `r`: a box face behind the centre, an analytic
    /// wall's surface between the centre and the particles' side where the start's centre
    /// (`r − d`) was on that side (one that went around a rim, out of a cone's open end and
    /// under its edge, is not crossing it); for a mesh, the centre
    /// beyond the plane that touched the sphere at the step's start (at the contact point,
    /// normal `c.n`, carried with the mesh's velocity there: the sphere moved towards the
    /// mesh, relative to it, by more than its centre's distance R + gap₀ from it).
    #[allow(clippy::too_many_arguments)]
    pub fn crossed(&self, dom: &crate::Domain, c: &Contact, f: u32, r: Vec3, d: Vec3, rad: f64, t: f64, dt: f64) -> bool {
        if f < BOX_FEATURES {
            return dom.wall_gap(r, rad, f as usize).0 < -rad;
        }
        let w = self.wall_of(f);
        let wall = &self.list[w];
        let beyond = |s: &Shape, x: Vec3| !s.touch(x, rad).allowed;
        match &self.now[w] {
            Shape::Mesh(_) => dot(d, c.n) - dt * dot(c.vw, c.n) > rad + c.gap0,
            s if beyond(s, sub(r, d)) => false,
            s if wall.motion.is_still() => beyond(s, r),
            _ => beyond(&wall.shape.moved(&wall.motion, t), r),
        }
    }

    /// Whether a sphere (`r`, `rad`) lies wholly on the particles' side of every wall; the
    /// first wall it does not, otherwise.
    pub fn outside(&self, r: Vec3, rad: f64) -> Option<usize> {
        self.now.iter().position(|s| match s {
            Shape::Mesh(m) => m.overlaps(r, rad),
            _ => {
                let t = s.touch(r, rad);
                t.gap < 0.0 || !t.allowed
            }
        })
    }
}

impl Walls {
    /// The walls' surfaces at the current time as triangles, for drawing: vertices, triangles
    /// and the wall of each triangle. Analytic walls are tessellated (64 segments around)
    /// and clipped to the box `dom`.
    pub fn surfaces(&self, dom: &crate::Domain) -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<u32>) {
        const SEG: usize = 64;
        let (mut v, mut t, mut w) = (Vec::new(), Vec::new(), Vec::new());
        // two rings of SEG points (as pushed), joined by quads
        let band = |v: &Vec<Vec3>, t: &mut Vec<[u32; 3]>, w: &mut Vec<u32>, base: usize, wall: usize| {
            for k in 0..SEG {
                let (a, b) = (base + k, base + (k + 1) % SEG);
                let (c, d) = (a + SEG, b + SEG);
                debug_assert!(d < v.len());
                t.push([a as u32, b as u32, d as u32]);
                t.push([a as u32, d as u32, c as u32]);
                w.extend([wall as u32; 2]);
            }
        };
        for (k, s) in self.now.iter().enumerate() {
            match s {
                Shape::Plane { point, normal, hole } => {
                    let e1 = perpendicular(*normal);
                    let e2 = cross(*normal, e1);
                    let c = match hole {
                        Some(h) => h.center,
                        None => plane_centroid(dom, *point, *normal).unwrap_or(*point),
                    };
                    let inner = hole.map_or(0.0, |h| h.radius);
                    let base = v.len();
                    for ring in 0..2 {
                        for j in 0..SEG {
                            let a = 2.0 * std::f64::consts::PI * j as f64 / SEG as f64;
                            let d = add(scale(e1, a.cos()), scale(e2, a.sin()));
                            let r = if ring == 0 { inner } else { exit_distance(dom, c, d).max(inner) };
                            v.push(add(c, scale(d, r)));
                        }
                    }
                    band(&v, &mut t, &mut w, base, k);
                }
                Shape::Tube { point, axis, radii, extent, .. } => {
                    let ext = extent.unwrap_or_else(|| axis_span(dom, *point, *axis));
                    let e1 = perpendicular(*axis);
                    let e2 = cross(*axis, e1);
                    let base = v.len();
                    for ring in 0..2 {
                        let c = add(*point, scale(*axis, ext[ring]));
                        for j in 0..SEG {
                            let a = 2.0 * std::f64::consts::PI * j as f64 / SEG as f64;
                            v.push(add(c, scale(add(scale(e1, a.cos()), scale(e2, a.sin())), radii[ring])));
                        }
                    }
                    band(&v, &mut t, &mut w, base, k);
                }
                Shape::Mesh(m) => {
                    let base = v.len() as u32;
                    v.extend_from_slice(&m.vertices);
                    t.extend(m.triangles.iter().map(|tr| tr.map(|x| x + base)));
                    w.extend(std::iter::repeat_n(k as u32, m.triangles.len()));
                }
            }
        }
        (v, t, w)
    }
}

/// The centroid of the polygon where a plane cuts the box (None if it does not).
fn plane_centroid(dom: &crate::Domain, p: Vec3, n: Vec3) -> Option<Vec3> {
    let corner = |c: usize| -> Vec3 { std::array::from_fn(|a| if c >> a & 1 == 0 { dom.lower[a] } else { dom.upper[a] }) };
    let (mut sum, mut k) = ([0.0; 3], 0.0);
    for c in 0..8 {
        for a in 0..3 {
            if c >> a & 1 == 0 {
                let (x, y) = (corner(c), corner(c | 1 << a));
                let (sx, sy) = (dot(sub(x, p), n), dot(sub(y, p), n));
                if (sx <= 0.0) != (sy <= 0.0) {
                    sum = add(sum, add(x, scale(sub(y, x), sx / (sx - sy))));
                    k += 1.0;
                }
            }
        }
    }
    (k > 0.0).then(|| scale(sum, 1.0 / k))
}

/// How far from `c` (inside the box) along unit `d` the box ends.
fn exit_distance(dom: &crate::Domain, c: Vec3, d: Vec3) -> f64 {
    (0..3)
        .map(|a| {
            if d[a] > 1e-300 {
                (dom.upper[a] - c[a]) / d[a]
            } else if d[a] < -1e-300 {
                (dom.lower[a] - c[a]) / d[a]
            } else {
                f64::INFINITY
            }
        })
        .fold(f64::INFINITY, f64::min)
        .max(0.0)
}

/// The range of t where the line `p + t a` is inside the box.
fn axis_span(dom: &crate::Domain, p: Vec3, a: Vec3) -> [f64; 2] {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        if a[k].abs() > 1e-300 {
            let (t0, t1) = ((dom.lower[k] - p[k]) / a[k], (dom.upper[k] - p[k]) / a[k]);
            lo = lo.max(t0.min(t1));
            hi = hi.min(t0.max(t1));
        }
    }
    if lo <= hi && lo.is_finite() && hi.is_finite() {
        [lo, hi]
    } else {
        [0.0, 0.0]
    }
}

/// The entries of wall `w` in a sphere's `(wall, triangle)` row (sorted by wall).
fn of_wall(tris: &[(u32, u32)], w: usize) -> &[(u32, u32)] {
    let from = tris.partition_point(|&(ww, _)| (ww as usize) < w);
    let to = tris.partition_point(|&(ww, _)| (ww as usize) <= w);
    &tris[from..to]
}

/// The key an error about a wall's motion names, from its surface speed's two parts (or their
/// products with a time): `velocity` (the translation `v`) or `angular_velocity` (the turn `w`,
/// |ω| × reach), whichever is the larger or beyond the floats.
fn motion_key(v: f64, w: f64) -> &'static str {
    if w > v || !w.is_finite() {
        "angular_velocity"
    } else {
        "velocity"
    }
}

/// Makes directions unit vectors and puts a hole's centre on its plane.
fn normalise(s: &mut Shape, k: usize) -> Result<(), Error> {
    let unit = |v: &mut Vec3, key: &str| -> Result<(), Error> {
        let l = norm(*v);
        if !(l > 0.0 && l.is_finite()) {
            return Err(Error::input(format!("walls[{k}].{key}"), "must be a finite non-zero vector"));
        }
        *v = scale(*v, 1.0 / l);
        Ok(())
    };
    match s {
        Shape::Plane { point, normal, hole } => {
            unit(normal, "normal")?;
            if let Some(h) = hole {
                h.center = sub(h.center, scale(*normal, dot(sub(h.center, *point), *normal)));
            }
        }
        Shape::Tube { axis, .. } => unit(axis, "axis")?,
        Shape::Mesh(_) => {}
    }
    Ok(())
}

fn check_wall(w: &Wall, k: usize, dom: &crate::Domain) -> Result<(), Error> {
    let key = |f: &str| format!("walls[{k}].{f}");
    let finite = |v: Vec3| v.iter().all(|x| x.is_finite());
    let unit = |v: Vec3| (norm(v) - 1.0).abs() < 1e-9;
    let inside =
        |p: Vec3| (0..3).all(|a| p[a] >= dom.lower[a] - 1e-9 * (1.0 + p[a].abs()) && p[a] <= dom.upper[a] + 1e-9 * (1.0 + p[a].abs()));
    let m = &w.motion;
    if !(finite(m.velocity) && finite(m.angular_velocity) && finite(m.center)) {
        return Err(Error::input(key("velocity"), "the motion must be finite"));
    }
    let corners: Vec<Vec3> = (0..8).map(|c| std::array::from_fn(|a| if c >> a & 1 == 0 { dom.lower[a] } else { dom.upper[a] })).collect();
    match &w.shape {
        Shape::Plane { point, normal, hole } => {
            if !(finite(*point) && unit(*normal)) {
                return Err(Error::input(key("normal"), "must be a finite non-zero vector"));
            }
            let s: Vec<f64> = corners.iter().map(|c| dot(sub(*c, *point), *normal)).collect();
            if s.iter().all(|&x| x >= 0.0) || s.iter().all(|&x| x <= 0.0) {
                return Err(Error::input(key("point"), "the plane does not cut the domain box (a wall outside the box)"));
            }
            if let Some(h) = hole {
                if !(finite(h.center) && h.radius > 0.0 && h.radius.is_finite()) {
                    return Err(Error::input(key("hole.radius"), "must be a finite number > 0"));
                }
            }
        }
        Shape::Tube { point, axis, radii, extent, .. } => {
            if !(finite(*point) && unit(*axis)) {
                return Err(Error::input(key("axis"), "must be a finite non-zero vector"));
            }
            if !radii.iter().all(|r| r.is_finite() && *r >= 0.0) || radii[0].max(radii[1]) <= 0.0 {
                return Err(Error::input(key("radius"), "must be finite, ≥ 0, and not both 0"));
            }
            match extent {
                Some(x) => {
                    if !(x[0].is_finite() && x[1].is_finite() && x[1] > x[0]) {
                        return Err(Error::input(key("extent"), "must be [from, to] with to > from"));
                    }
                    for (t, r) in x.iter().zip(radii) {
                        let c = add(*point, scale(*axis, *t));
                        if !inside(c) {
                            return Err(Error::input(key("extent"), "the axis leaves the domain box (a wall outside the box)"));
                        }
                        // the rim circle's extent along each axis: r √(1 − a_k²)
                        let ext: Vec3 = std::array::from_fn(|k| r * (1.0 - axis[k] * axis[k]).max(0.0).sqrt());
                        if !(inside(add(c, ext)) && inside(sub(c, ext))) {
                            return Err(Error::input(key("radius"), format!("the wall's rim (radius {r}) reaches outside the domain box")));
                        }
                    }
                }
                None => {
                    if radii[0] != radii[1] {
                        return Err(Error::input(key("extent"), "a cone needs an extent"));
                    }
                    if !inside(*point) {
                        return Err(Error::input(key("point"), "the axis point lies outside the domain box"));
                    }
                }
            }
        }
        Shape::Mesh(mesh) => {
            let (lo, hi) = mesh.bounds();
            if !(inside(lo) && inside(hi)) {
                return Err(Error::input(key("file"), format!("the mesh spans {lo:?}–{hi:?}, outside the domain box")));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_gap_and_normal() {
        let s = Shape::Plane { point: [0.0, 0.0, 1.0], normal: [0.0, 0.0, 1.0], hole: None };
        let t = s.touch([0.3, 0.2, 1.5], 0.1);
        assert!((t.gap - 0.4).abs() < 1e-15);
        assert_eq!(t.n, [0.0, 0.0, -1.0]);
        assert_eq!(t.point, [0.3, 0.2, 1.0]);
    }

    #[test]
    fn hole_rim_is_a_circle() {
        let h = Hole { center: [0.0; 3], radius: 1.0 };
        let s = Shape::Plane { point: [0.0; 3], normal: [0.0, 0.0, 1.0], hole: Some(h) };
        // above the hole, off-centre: the nearest rim point
        let t = s.touch([0.5, 0.0, 0.5], 0.1);
        assert!((t.gap - (0.5f64.hypot(0.5) - 0.1)).abs() < 1e-15);
        assert!((t.point[0] - 1.0).abs() < 1e-15);
        // below the plate, outside the hole: the lower face
        let t = s.touch([2.0, 0.0, -0.3], 0.1);
        assert!((t.gap - 0.2).abs() < 1e-15 && t.n == [0.0, 0.0, 1.0] && !t.allowed);
    }

    #[test]
    fn cylinder_and_cone() {
        let cyl = Shape::Tube { point: [0.0; 3], axis: [0.0, 0.0, 1.0], radii: [1.0, 1.0], extent: None, inside: true };
        let t = cyl.touch([0.5, 0.0, 7.0], 0.1);
        assert!((t.gap - 0.4).abs() < 1e-15 && (t.n[0] - 1.0).abs() < 1e-15 && t.allowed);
        let t = cyl.touch([1.5, 0.0, 7.0], 0.1);
        assert!((t.gap - 0.4).abs() < 1e-15 && (t.n[0] + 1.0).abs() < 1e-15 && !t.allowed);
        // a 45° cone r = t from t = 0 to 1: a centre on the axis at t = 0.5 is 0.5/√2 away
        let cone = Shape::Tube { point: [0.0; 3], axis: [0.0, 0.0, 1.0], radii: [0.0, 1.0], extent: Some([0.0, 1.0]), inside: true };
        let t = cone.touch([1e-3, 0.0, 0.5], 0.0);
        assert!((t.gap - (0.5 - 1e-3) / 2f64.sqrt()).abs() < 1e-12, "{t:?}");
        assert!(t.allowed);
        // beyond the wide end: the rim
        let t = cone.touch([0.5, 0.0, 1.5], 0.0);
        assert!((t.point[0] - 1.0).abs() < 1e-12 && (t.point[2] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rotation_turns_by_the_angle() {
        let m = Motion { velocity: [0.0; 3], angular_velocity: [0.0, 0.0, 2.0], center: [1.0, 0.0, 0.0] };
        let p = m.place([2.0, 0.0, 0.0], std::f64::consts::PI / 4.0);
        assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 1.0).abs() < 1e-12);
        let v = m.velocity_at([2.0, 0.0, 0.0], 0.0);
        assert!((v[1] - 2.0).abs() < 1e-15);
    }
}
