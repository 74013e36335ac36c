//! Geometry both kinds of walls use: a wall's rigid motion, where a sphere touches a wall,
//! rotation of points and directions. `walls` (analytic shapes, the wall set) and `mesh`
//! (triangle meshes) both build on it and do not import each other's internals (`walls`
//! holds meshes as one of its shapes).
use crate::{add, cross, dot, norm, scale, sub, Vec3};

/// A rigid motion: the wall's material at x moves with `velocity + angular_velocity × (x − c)`,
/// `c` = `center` + `velocity` t.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Motion {
    /// Translation velocity [length/time].
    pub velocity: Vec3,
    /// Angular velocity vector [1/time].
    pub angular_velocity: Vec3,
    /// Centre of rotation at t = 0 [length].
    pub center: Vec3,
}

impl Motion {
    /// The velocity of the wall's material at point `x` at time `t` [length/time].
    #[inline]
    pub fn velocity_at(&self, x: Vec3, t: f64) -> Vec3 {
        let c = add(self.center, scale(self.velocity, t));
        let w = cross(self.angular_velocity, sub(x, c));
        add(self.velocity, w)
    }

    /// Whether the wall's material is at rest.
    pub fn is_still(&self) -> bool {
        self.velocity == [0.0; 3] && self.angular_velocity == [0.0; 3]
    }

    /// Maps a point of the wall at t = 0 to its place at time `t`.
    pub fn place(&self, x: Vec3, t: f64) -> Vec3 {
        let c = self.center;
        add(add(c, rotate(sub(x, c), self.angular_velocity, t)), scale(self.velocity, t))
    }

    /// Maps a direction of the wall at t = 0 to its direction at time `t`.
    pub fn turn(&self, d: Vec3, t: f64) -> Vec3 {
        rotate(d, self.angular_velocity, t)
    }
}

/// Where a sphere meets a wall: the gap, the unit normal from the centre towards the wall, and
/// the nearest point of the wall.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Touch {
    /// Distance less the radius [length] (negative: overlap).
    pub gap: f64,
    /// Unit normal from the sphere's centre to the wall.
    pub n: Vec3,
    /// The wall's nearest point [length].
    pub point: Vec3,
    /// Whether the centre is on the side particles belong to (placement).
    pub allowed: bool,
}

/// The contact of a centre `r` with the point `q` of a wall (a rim, an edge, a vertex).
#[inline]
pub(crate) fn touch_point(r: Vec3, rad: f64, q: Vec3) -> Touch {
    let d = sub(q, r);
    let dist = norm(d);
    let n = if dist > 0.0 { scale(d, 1.0 / dist) } else { [0.0, 0.0, -1.0] };
    Touch { gap: dist - rad, n, point: q, allowed: true }
}

/// `v` turned by the angle |ω| t about ω (Rodrigues).
pub(crate) fn rotate(v: Vec3, w: Vec3, t: f64) -> Vec3 {
    let wn = norm(w);
    if wn == 0.0 || t == 0.0 {
        return v;
    }
    let k = scale(w, 1.0 / wn);
    let (s, c) = (wn * t).sin_cos();
    add(add(scale(v, c), scale(cross(k, v), s)), scale(k, dot(k, v) * (1.0 - c)))
}

/// Objects (triangles of a mesh, walls) binned into the cells of a box grid, each cell listing
/// the objects that come near it: `list[start[c]..start[c + 1]]`, in the order given. The one
/// grid type of the wall set and of meshes.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Bins {
    /// The grid's lower corner [length].
    pub lower: Vec3,
    /// Cell widths [length].
    pub h: Vec3,
    pub dims: [usize; 3],
    start: Vec<u32>,
    list: Vec<u32>,
}

impl Bins {
    /// An empty grid of `dims` cells of widths `h` from `lower`.
    pub fn new(lower: Vec3, h: Vec3, dims: [usize; 3]) -> Bins {
        Bins { lower, h, dims, start: Vec::new(), list: Vec::new() }
    }

    /// Fills the cells from `(cell index, object)` pairs (each cell's objects in pair order).
    pub fn fill(&mut self, pairs: &[(usize, u32)]) {
        crate::neighbor::group_by_key(
            self.dims[0] * self.dims[1] * self.dims[2],
            || pairs.iter().copied(),
            &mut self.start,
            &mut self.list,
        );
    }

    /// Whether the grid was never filled.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.start.is_empty()
    }

    /// Index of cell `c`.
    #[inline]
    pub fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// The cell holding `p`, a point outside the grid taking the nearest cell.
    #[inline]
    pub fn cell_of(&self, p: Vec3) -> [usize; 3] {
        std::array::from_fn(|a| (((p[a] - self.lower[a]) / self.h[a]).max(0.0) as usize).min(self.dims[a] - 1))
    }

    /// The objects of cell index `c`.
    #[inline]
    pub fn at(&self, c: usize) -> &[u32] {
        &self.list[self.start[c] as usize..self.start[c + 1] as usize]
    }

    /// Calls `f` for each object listed in a cell the ball (`r`, `reach`) meets (an object may
    /// come more than once).
    pub fn visit(&self, r: Vec3, reach: f64, mut f: impl FnMut(u32)) {
        if self.start.is_empty() {
            return;
        }
        let lo: [i64; 3] = std::array::from_fn(|a| ((r[a] - reach - self.lower[a]) / self.h[a]).floor() as i64);
        let hi: [i64; 3] = std::array::from_fn(|a| ((r[a] + reach - self.lower[a]) / self.h[a]).floor() as i64);
        let clamp = |x: i64, a: usize| x.clamp(0, self.dims[a] as i64 - 1) as usize;
        for a in 0..3 {
            if hi[a] < 0 || lo[a] >= self.dims[a] as i64 {
                return;
            }
        }
        for z in clamp(lo[2], 2)..=clamp(hi[2], 2) {
            for y in clamp(lo[1], 1)..=clamp(hi[1], 1) {
                for x in clamp(lo[0], 0)..=clamp(hi[0], 0) {
                    for &t in self.at(self.index([x, y, z])) {
                        f(t);
                    }
                }
            }
        }
    }
}
