//! The box: each axis periodic or bounded by two walls.
use crate::error::Error;
use crate::Vec3;

/// An axis-aligned box `[lower, upper)`; faces of non-periodic axes are walls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    /// Lower corner [length].
    pub lower: Vec3,
    /// Upper corner [length].
    pub upper: Vec3,
    /// Which axes are periodic.
    pub periodic: [bool; 3],
}

impl Domain {
    /// A checked box.
    pub fn new(lower: Vec3, upper: Vec3, periodic: [bool; 3]) -> Result<Self, Error> {
        for a in 0..3 {
            if !(lower[a].is_finite() && upper[a].is_finite()) {
                return Err(Error::input(format!("domain.lower[{a}]"), "must be finite"));
            }
            if !(upper[a] > lower[a]) {
                return Err(Error::input(
                    format!("domain.upper[{a}]"),
                    format!("{} is not above lower[{a}] = {} (inverted domain)", upper[a], lower[a]),
                ));
            }
            if !(upper[a] - lower[a]).is_finite() {
                // (an edge beyond the floats: lengths, cells and the minimum image need it)
                return Err(Error::input(format!("domain.upper[{a}]"), "the box's edge upper − lower is beyond the floats"));
            }
        }
        Ok(Domain { lower, upper, periodic })
    }

    /// Edge lengths [length].
    #[inline]
    pub fn length(&self) -> Vec3 {
        [self.upper[0] - self.lower[0], self.upper[1] - self.lower[1], self.upper[2] - self.lower[2]]
    }

    /// `b − a` by the minimum image on periodic axes.
    #[inline(always)]
    pub fn delta(&self, a: Vec3, b: Vec3) -> Vec3 {
        let mut d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        for k in 0..3 {
            if self.periodic[k] {
                let l = self.upper[k] - self.lower[k];
                // positions are wrapped, so |d| < l: one correction suffices (a branch: nearly
                // every pair takes the same way, and a branch-free form measured 15 % slower
                // on the Coulomb gas's rows)
                if d[k] > 0.5 * l {
                    d[k] -= l;
                } else if d[k] < -0.5 * l {
                    d[k] += l;
                }
            }
        }
        d
    }

    /// Whether any axis is periodic (else [`delta`](Self::delta) is b − a, with no test).
    #[inline(always)]
    pub fn any_periodic(&self) -> bool {
        self.periodic.iter().any(|&p| p)
    }

    /// [`delta`](Self::delta) for a caller that knows [`any_periodic`](Self::any_periodic)
    /// (`P`): b − a without one, the same bits as `delta`, with no test per axis (a loop over
    /// neighbour rows, compiled once per case).
    #[inline(always)]
    pub fn delta_if<const P: bool>(&self, a: Vec3, b: Vec3) -> Vec3 {
        if P {
            self.delta(a, b)
        } else {
            crate::sub(b, a)
        }
    }

    /// The wall faces (`2 axis + side`) of the non-periodic axes, in order.
    #[inline(always)]
    pub fn wall_faces(&self) -> impl Iterator<Item = usize> + '_ {
        (0..3).filter(|&a| !self.periodic[a]).flat_map(|a| [2 * a, 2 * a + 1])
    }

    /// Gap between a sphere (centre `r`, radius `rad`) and wall `face` (= 2 axis + side, side
    /// 0 the lower wall), and the sign of the wall's normal seen from the sphere (−1 lower,
    /// +1 upper) [length].
    #[inline(always)]
    pub fn wall_gap(&self, r: Vec3, rad: f64, face: usize) -> (f64, f64) {
        let a = face / 2;
        if face.is_multiple_of(2) {
            (r[a] - rad - self.lower[a], -1.0)
        } else {
            (self.upper[a] - r[a] - rad, 1.0)
        }
    }

    /// Maps a position into `[lower, upper)` on periodic axes; a coordinate already inside is
    /// returned as it is. One box length out (what a step can do) costs a comparison and an
    /// addition; farther, a division. Non-finite coordinates are returned unchanged.
    #[inline(always)]
    pub fn wrap(&self, mut r: Vec3) -> Vec3 {
        for k in 0..3 {
            let (lo, hi, x) = (self.lower[k], self.upper[k], r[k]);
            if !self.periodic[k] || (x >= lo && x < hi) {
                continue;
            }
            let l = hi - lo;
            let y = if x < lo { x + l } else { x - l };
            r[k] = if y >= lo && y < hi { y } else { wrap_far(x, lo, hi) };
        }
        r
    }
}

/// [`Domain::wrap`] of one coordinate more than one box length out (or rounding onto `hi`).
#[cold]
fn wrap_far(x: f64, lo: f64, hi: f64) -> f64 {
    if !x.is_finite() {
        return x;
    }
    let l = hi - lo;
    let mut z = (x - lo) - l * ((x - lo) / l).floor();
    if !(0.0..l).contains(&z) {
        z = 0.0;
    }
    let y = lo + z;
    if y < hi {
        y
    } else {
        lo
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The minimum image is the nearest copy on a periodic axis, and the plain difference
    /// (its sign of zero too) on the others; a box whose edge overflows is refused (its
    /// length would be ∞, and the image ∞ · 0).
    #[test]
    fn delta_is_the_minimum_image_and_an_edge_beyond_the_floats_is_refused() {
        let d = Domain::new([0.0; 3], [1.0, 2.0, 4.0], [true, true, false]).unwrap();
        assert_eq!(d.delta([0.1, 0.1, 0.1], [0.9, 1.95, 3.9]), [0.9 - 0.1 - 1.0, 1.95 - 0.1 - 2.0, 3.9 - 0.1]);
        assert_eq!(d.delta([0.9, 1.9, 0.5], [0.1, 0.1, 0.5]), [0.1 - 0.9 + 1.0, 0.1 - 1.9 + 2.0, 0.0]);
        assert_eq!(d.delta([0.5, 0.5, 0.5], [0.7, 0.2, 0.5])[1], 0.2 - 0.5);
        let z = d.delta([0.5, 0.5, -0.0], [0.5, 0.5, 0.0]);
        assert!(z[0] == 0.0 && z[2].to_bits() == (0.0f64 - -0.0).to_bits());
        assert!(Domain::new([-1e308, 0.0, 0.0], [1e308, 1.0, 1.0], [true, false, false]).is_err());
    }
}
