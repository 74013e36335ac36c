//! A surrounding fluid (docs/model.md §9, `[fluid]`): its flow u(r), the drag laws C_D(Re)
//! and buoyancy. The drag on a sphere of radius R moving at v is
//! F = ½ ρ_f C_D(Re) π R² |u − v| (u − v), Re = 2 R ρ_f |u − v| / μ_f, written as
//! F = 6π μ_f R (u − v) · C_D Re / 24 so that it is finite and exact at u = v (the Stokes
//! limit C_D = 24/Re gives the factor 1). The fluid is one-way coupled: it moves the particles,
//! they do not change its flow.
use crate::error::Error;
use crate::{cross, Vec3};

/// C_D(Re) of a sphere.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DragLaw {
    /// The book's piecewise law: 24/Re to Re 1, 24/Re^0.646 to 400, 0.5 to 3·10⁵,
    /// 3.66·10⁻⁴ Re^0.4275 to 2·10⁶, 0.18 above.
    Zohdi,
    /// Stokes: C_D = 24/Re at every Re (F = 6π μ_f R (u − v)).
    Stokes,
    /// Schiller & Naumann (1933): 24/Re (1 + 0.15 Re^0.687) below Re 1000, 0.44 above.
    SchillerNaumann,
}

impl DragLaw {
    /// C_D Re / 24 at Reynolds number `re` ≥ 0 (1 in the Stokes limit).
    #[inline]
    pub fn stokes_factor(self, re: f64) -> f64 {
        match self {
            DragLaw::Stokes => 1.0,
            DragLaw::Zohdi => {
                if re <= 1.0 {
                    1.0
                } else if re <= 400.0 {
                    re.powf(0.354)
                } else if re <= 3e5 {
                    0.5 * re / 24.0
                } else if re <= 2e6 {
                    3.66e-4 * re.powf(1.4275) / 24.0
                } else {
                    0.18 * re / 24.0
                }
            }
            DragLaw::SchillerNaumann => {
                if re < 1000.0 {
                    1.0 + 0.15 * re.powf(0.687)
                } else {
                    0.44 * re / 24.0
                }
            }
        }
    }

    /// C_D at `re` > 0.
    pub fn coefficient(self, re: f64) -> f64 {
        24.0 / re * self.stokes_factor(re)
    }
}

/// A velocity grid: `shape` = [nx, ny, nz] nodes at `origin + (i, j, k) × spacing`, the
/// velocity of node (i, j, k) at `velocity[(i * ny + j) * nz + k]` (C order, z fastest).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// The first node [m].
    pub origin: Vec3,
    /// Node spacing per axis [m], > 0.
    pub spacing: Vec3,
    /// Nodes per axis, ≥ 2 each.
    pub shape: [usize; 3],
    /// Node velocities [m/s], nx·ny·nz of them.
    pub velocity: Vec<Vec3>,
}

impl Grid {
    /// The far corner [m].
    pub fn upper(&self) -> Vec3 {
        std::array::from_fn(|a| self.origin[a] + (self.shape[a] - 1) as f64 * self.spacing[a])
    }

    /// Trilinear interpolation at `r` (clamped to the grid: the run checks that it covers the
    /// box, so a position outside is round-off).
    #[inline]
    pub fn at(&self, r: Vec3) -> Vec3 {
        let mut idx = [0usize; 3];
        let mut w = [0.0; 3];
        for a in 0..3 {
            let s = ((r[a] - self.origin[a]) / self.spacing[a]).clamp(0.0, (self.shape[a] - 1) as f64);
            let i = (s.floor() as usize).min(self.shape[a] - 2);
            idx[a] = i;
            w[a] = s - i as f64;
        }
        let (ny, nz) = (self.shape[1], self.shape[2]);
        let mut u = [0.0; 3];
        for (di, wi) in [(0, 1.0 - w[0]), (1, w[0])] {
            for (dj, wj) in [(0, 1.0 - w[1]), (1, w[1])] {
                for (dk, wk) in [(0, 1.0 - w[2]), (1, w[2])] {
                    let f = wi * wj * wk;
                    let v = self.velocity[((idx[0] + di) * ny + idx[1] + dj) * nz + idx[2] + dk];
                    for c in 0..3 {
                        u[c] += f * v[c];
                    }
                }
            }
        }
        u
    }
}

/// The fluid's velocity field u(r).
#[derive(Debug, Clone, PartialEq)]
pub enum Flow {
    /// u = constant [m/s].
    Uniform(Vec3),
    /// Linear shear u = rate (r[gradient] − offset) e[axis] [1/s, m].
    Shear {
        /// γ̇ [1/s].
        rate: f64,
        /// The axis the flow runs along (0, 1, 2).
        axis: usize,
        /// The axis it varies along (≠ `axis`).
        gradient: usize,
        /// Where u = 0 along the gradient axis [m].
        offset: f64,
    },
    /// Solid-body rotation u = Ω a × (r − c) about the unit axis a through c.
    Vortex {
        /// c [m].
        center: Vec3,
        /// a, a unit vector.
        axis: Vec3,
        /// Ω [rad/s].
        rate: f64,
    },
    /// A velocity grid, trilinearly interpolated.
    Grid(Box<Grid>),
}

impl Flow {
    /// u(r) [m/s].
    #[inline]
    pub fn at(&self, r: Vec3) -> Vec3 {
        match self {
            Flow::Uniform(u) => *u,
            Flow::Shear { rate, axis, gradient, offset } => {
                let mut u = [0.0; 3];
                u[*axis] = rate * (r[*gradient] - offset);
                u
            }
            Flow::Vortex { center, axis, rate } => {
                let w = [rate * axis[0], rate * axis[1], rate * axis[2]];
                cross(w, [r[0] - center[0], r[1] - center[1], r[2] - center[2]])
            }
            Flow::Grid(g) => g.at(r),
        }
    }

    /// Whether u depends on the position (else the drag changes within a step only with v).
    pub fn varies_in_space(&self) -> bool {
        !matches!(self, Flow::Uniform(_))
    }
}

/// The fluid (`[fluid]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Fluid {
    /// ρ_f [kg/m³], ≥ 0.
    pub density: f64,
    /// μ_f [Pa s], > 0.
    pub viscosity: f64,
    /// u(r).
    pub flow: Flow,
    /// C_D(Re).
    pub drag: DragLaw,
    /// Whether the particles feel buoyancy −ρ_f V g.
    pub buoyancy: bool,
}

impl Fluid {
    /// The drag on a sphere of radius `r` [m] at `pos` moving at `v` [N].
    #[inline]
    pub fn drag(&self, r: f64, pos: Vec3, v: Vec3) -> Vec3 {
        self.drag_at(r, self.flow.at(pos), v)
    }

    /// The drag on a sphere of radius `r` [m] moving at `v` where the flow is `u` [N].
    #[inline(always)]
    pub fn drag_at(&self, r: f64, u: Vec3, v: Vec3) -> Vec3 {
        let w = [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
        let factor = match self.drag {
            // (no Reynolds number needed)
            DragLaw::Stokes => 1.0,
            law => law.stokes_factor(self.reynolds(r, (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt())),
        };
        let c = 6.0 * std::f64::consts::PI * self.viscosity * r * factor;
        [c * w[0], c * w[1], c * w[2]]
    }

    /// Re = 2 R ρ_f |u − v| / μ_f of a sphere of radius `r` at relative speed `speed`.
    #[inline]
    pub fn reynolds(&self, r: f64, speed: f64) -> f64 {
        2.0 * r * self.density * speed / self.viscosity
    }

    /// Checks ranges, and that a grid covers the box `[lower, upper]`.
    pub fn validate(&self, lower: Vec3, upper: Vec3) -> Result<(), Error> {
        if !(self.density >= 0.0 && self.density.is_finite()) {
            return Err(Error::input("fluid.density", format!("{} must be a finite number ≥ 0 (kg/m³)", self.density)));
        }
        if !(self.viscosity > 0.0 && self.viscosity.is_finite()) {
            return Err(Error::input("fluid.viscosity", format!("{} must be a finite number > 0 (Pa s)", self.viscosity)));
        }
        match &self.flow {
            Flow::Uniform(u) if !u.iter().all(|x| x.is_finite()) => Err(Error::input("fluid.velocity", "must be finite")),
            Flow::Shear { rate, axis, gradient, offset } => {
                if !(rate.is_finite() && offset.is_finite()) {
                    Err(Error::input("fluid.field", "rate and offset must be finite"))
                } else if axis == gradient || *axis > 2 || *gradient > 2 {
                    Err(Error::input("fluid.field", "axis and gradient_axis must be two different axes"))
                } else {
                    Ok(())
                }
            }
            Flow::Vortex { center, axis, rate } => {
                let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
                if !(center.iter().all(|x| x.is_finite()) && rate.is_finite()) {
                    Err(Error::input("fluid.field", "center and angular_velocity must be finite"))
                } else if !((n - 1.0).abs() < 1e-9) {
                    Err(Error::input("fluid.field.axis", "must be a unit vector"))
                } else {
                    Ok(())
                }
            }
            Flow::Grid(g) => {
                let n = g.shape.iter().product::<usize>();
                if g.shape.iter().any(|&s| s < 2) {
                    return Err(Error::input("fluid.field.file", format!("the grid has {:?} nodes; at least 2 per axis", g.shape)));
                }
                if g.velocity.len() != n {
                    return Err(Error::input("fluid.field.file", format!("{} velocities for {n} nodes", g.velocity.len())));
                }
                if !g.spacing.iter().all(|&h| h > 0.0 && h.is_finite()) || !g.origin.iter().all(|x| x.is_finite()) {
                    return Err(Error::input("fluid.field.file", "the spacing must be > 0 and the origin finite"));
                }
                if let Some(k) = g.velocity.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
                    return Err(Error::input("fluid.field.file", format!("velocity of node {k} is not finite")));
                }
                let hi = g.upper();
                for a in 0..3 {
                    let tol = 1e-9 * (upper[a] - lower[a]).abs().max(g.spacing[a]);
                    if g.origin[a] > lower[a] + tol || hi[a] < upper[a] - tol {
                        return Err(Error::input(
                            "fluid.field.file",
                            format!(
                                "the grid spans [{:e}, {:e}] m along {} but the box is [{:e}, {:e}] m: it must cover the box",
                                g.origin[a],
                                hi[a],
                                ["x", "y", "z"][a],
                                lower[a],
                                upper[a]
                            ),
                        ));
                    }
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The book's law is continuous where its pieces meet within its rounded constants (a
    /// few per cent at Re 1 and 400), and every law has the Stokes limit.
    #[test]
    fn drag_laws_meet_the_stokes_limit_and_their_pieces() {
        for law in [DragLaw::Zohdi, DragLaw::Stokes, DragLaw::SchillerNaumann] {
            assert!((law.stokes_factor(1e-9) - 1.0).abs() < 1e-5, "{law:?}");
        }
        let z = DragLaw::Zohdi;
        assert_eq!(z.coefficient(0.5), 48.0);
        assert!((z.coefficient(400.0) - 24.0 / 400f64.powf(0.646)).abs() < 1e-12);
        assert!((z.coefficient(400.0) / 0.5 - 1.0).abs() < 0.03);
        assert!((z.coefficient(2e6) / 0.18 - 1.0).abs() < 0.1);
        assert_eq!(z.coefficient(1e7), 0.18);
        assert!((DragLaw::SchillerNaumann.coefficient(999.0) / 0.44 - 1.0).abs() < 0.02);
    }

    /// Trilinear interpolation reproduces a linear field exactly.
    #[test]
    fn a_grid_interpolates_a_linear_field_exactly() {
        let f = |r: Vec3| [1.0 + 2.0 * r[0] - r[2], 3.0 * r[1], 0.5 * r[0] + r[1] + r[2]];
        let (origin, spacing, shape) = ([-1.0, 0.0, 0.5], [0.5, 0.25, 1.0], [5, 4, 3]);
        let mut velocity = Vec::new();
        for i in 0..5 {
            for j in 0..4 {
                for k in 0..3 {
                    velocity.push(f([origin[0] + i as f64 * 0.5, j as f64 * 0.25, 0.5 + k as f64]));
                }
            }
        }
        let g = Grid { origin, spacing, shape, velocity };
        for r in [[-1.0, 0.0, 0.5], [0.3, 0.6, 1.7], [1.0, 0.75, 2.5], [-0.2, 0.1, 2.0]] {
            let (a, b) = (g.at(r), f(r));
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-12, "{r:?}: {a:?} vs {b:?}");
            }
        }
        assert_eq!(g.upper(), [1.0, 0.75, 2.5]);
    }
}
