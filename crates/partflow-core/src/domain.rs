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
                // positions are wrapped, so |d| < l: one correction suffices
                if d[k] > 0.5 * l {
                    d[k] -= l;
                } else if d[k] < -0.5 * l {
                    d[k] += l;
                }
            }
        }
        d
    }

    /// Maps a position into `[lower, upper)` on periodic axes. One box length out (what a
    /// step can do) costs a comparison and an addition; farther, a division.
    #[inline(always)]
    pub fn wrap(&self, mut r: Vec3) -> Vec3 {
        for k in 0..3 {
            if self.periodic[k] {
                let l = self.upper[k] - self.lower[k];
                let mut x = r[k] - self.lower[k];
                if x < 0.0 {
                    x += l;
                } else if x >= l {
                    x -= l;
                }
                if !(0.0..l).contains(&x) && x.is_finite() {
                    x -= l * (x / l).floor();
                    if x >= l {
                        x -= l;
                    }
                    x = x.max(0.0);
                }
                // lower + x can round up to upper
                let y = self.lower[k] + x;
                r[k] = if y < self.upper[k] { y } else { self.lower[k] };
            }
        }
        r
    }
}
