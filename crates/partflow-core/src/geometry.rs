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
