//! Errors of the controllers: every variant carries the offending values.

use crate::mj;

/// What can go wrong when a controller computes a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// Reading the robot's state from MuJoCo failed (foreign id, poisoned data, ...).
    #[error(transparent)]
    Mujoco(#[from] mj::Error),
    /// A NaN or infinite number in an input (state, target, gains).
    #[error("{what}[{index}] = {value} is not a finite number")]
    NonFinite {
        /// Which input.
        what: String,
        /// Position of the first bad value.
        index: usize,
        /// The bad value.
        value: f64,
    },
    /// An input of the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    LengthMismatch {
        /// Which input.
        what: String,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A configuration value outside its valid range.
    #[error("invalid controller configuration: {what} = {value} ({why})")]
    InvalidConfig {
        /// Which setting.
        what: String,
        /// The value given.
        value: f64,
        /// What it must satisfy.
        why: String,
    },
    /// A joint the controller needs has no range (`limited="false"`), or a limit is unusable.
    #[error("joint {joint:?}: {why}")]
    BadJoint {
        /// The joint's name.
        joint: String,
        /// What is wrong with it.
        why: String,
    },
    /// A matrix that must be positive definite (mass matrix, task-space inertia) is not.
    #[error("{what} is not positive definite (smallest diagonal entry {min_diagonal})")]
    NotPositiveDefinite {
        /// Which matrix.
        what: String,
        /// Its smallest diagonal entry, to tell a singular Jacobian from garbage.
        min_diagonal: f64,
    },
    /// Clarabel could not be set up (dimension or settings check).
    #[error("QP setup failed for {problem}: {message}")]
    SolverSetup {
        /// Which QP.
        problem: &'static str,
        /// Clarabel's message.
        message: String,
    },
    /// Clarabel ended with a status other than `Solved`.
    #[error(
        "QP {problem} ended with status {status} after {iterations} iterations \
         (primal residual {r_prim:e}, dual residual {r_dual:e})"
    )]
    NotSolved {
        /// Which QP.
        problem: &'static str,
        /// Clarabel's status, e.g. `PrimalInfeasible`, `MaxIterations`.
        status: String,
        /// Interior-point iterations taken.
        iterations: u32,
        /// Final primal residual.
        r_prim: f64,
        /// Final dual residual.
        r_dual: f64,
    },
}

/// Result of the controllers.
pub type Result<T> = std::result::Result<T, ControlError>;

/// Errors with [`ControlError::NonFinite`] at the first NaN/Inf of `values`.
pub fn check_finite(what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(ControlError::NonFinite {
            what: what.to_string(),
            index,
            value: values[index],
        }),
    }
}
