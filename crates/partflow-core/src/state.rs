//! Particle state, one array per field (struct of arrays).
use crate::error::Error;
use crate::Vec3;

/// The particles. All arrays have length `n`; `position`/`velocity` are `[n, 3]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct State {
    /// Centre positions r_i [length], wrapped into the box on periodic axes.
    pub position: Vec<Vec3>,
    /// Velocities v_i [length/time].
    pub velocity: Vec<Vec3>,
    /// Radii R_i [length].
    pub radius: Vec<f64>,
    /// Masses m_i [mass].
    pub mass: Vec<f64>,
}

impl State {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }
    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
    /// Checks that all arrays agree in length and hold finite, positive values.
    pub fn validate(&self) -> Result<(), Error> {
        let n = self.len();
        if self.velocity.len() != n || self.radius.len() != n || self.mass.len() != n {
            return Err(Error::input("particles", "position, velocity, radius and mass differ in length"));
        }
        for i in 0..n {
            if !(self.radius[i] > 0.0 && self.radius[i].is_finite()) {
                return Err(Error::input(format!("particles.radius[{i}]"), "must be a finite number > 0"));
            }
            if !(self.mass[i] > 0.0 && self.mass[i].is_finite()) {
                return Err(Error::input(format!("particles.mass[{i}]"), "must be a finite number > 0"));
            }
            if !self.position[i].iter().chain(self.velocity[i].iter()).all(|x| x.is_finite()) {
                return Err(Error::input(format!("particles[{i}]"), "position and velocity must be finite"));
            }
        }
        Ok(())
    }
}
