//! Errors of the core, each naming what is wrong in one line.
use std::fmt;

/// An error of the engine. `Input` names a key path as the scenario spells it.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// Bad input: `(key path, what is wrong)`.
    Input(String, String),
    /// The run went non-finite or the step fell below `dt_min`.
    Diverged {
        /// Simulated time at which it happened.
        time: f64,
        /// Accepted steps before it happened.
        step: u64,
        /// What happened.
        reason: String,
    },
}

impl Error {
    /// Bad input at `key`.
    pub fn input(key: impl Into<String>, what: impl Into<String>) -> Self {
        Error::Input(key.into(), what.into())
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Input(k, w) => write!(f, "{k}: {w}"),
            Error::Diverged { time, step, reason } => {
                write!(f, "run: {reason} at t = {time:.6e} (step {step})")
            }
        }
    }
}

impl std::error::Error for Error {}
