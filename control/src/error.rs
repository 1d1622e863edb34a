//! The one error type of `dsas-control`.

use thiserror::Error;

/// Why a problem cannot be synthesised (or a gain set retargeted).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ControlError {
    /// A problem field is out of its domain; `field` is its proto path, e.g. `vehicle.mass_kg`.
    #[error("{field} {message}")]
    InvalidField {
        /// The field's proto path.
        field: String,
        /// What is wrong with its value.
        message: String,
    },

    /// Theorem 1 has no solution for this design at the requested wind bound.
    #[error(
        "design infeasible: solver status {solver_status} at wind bound {wind_bound_n:.3} N; \
         the largest admissible wind bound over the tau_1 candidates is {max_wind_bound_n:.3} N"
    )]
    Infeasible {
        /// Clarabel's status for the gamma problem.
        solver_status: String,
        /// The wind bound asked for, N.
        wind_bound_n: f64,
        /// The largest admissible wind bound over the `tau_1` candidates, N.
        max_wind_bound_n: f64,
    },

    /// A curve channel's explicit bound is at or beyond what Theorem 1 admits (docs/theorem1.md, "Bounds").
    #[error(
        "design infeasible: {field} asks for a bound of {bound:.4}; the largest admissible over the tau_1 candidates is {capacity:.4}"
    )]
    InfeasibleCurve {
        /// The design field, e.g. `design.lateral_jerk_bound_mps3`.
        field: String,
        /// The bound asked for.
        bound: f64,
        /// The largest admissible bound over the `tau_1` candidates.
        capacity: f64,
    },

    /// The solver returned a point that does not pass the independent verification.
    #[error("solution failed verification: {0}")]
    VerificationFailed(String),

    /// The solver could not be set up or failed numerically.
    #[error("solver failure: {0}")]
    Solver(String),
}

impl ControlError {
    /// An [`ControlError::InvalidField`] for `field`.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::InvalidField {
            field: field.into(),
            message: message.into(),
        }
    }
}
