//! The one error type of sim-core: a parameter that failed validation.
//!
//! Physics outcomes (missing the trace, hitting a storage limit, bogging down)
//! are never errors; they are metrics. Only invalid input is refused, and the
//! refusal names the field so that a user can find it in their file.

use std::fmt;

/// A parameter or input datum that cannot be simulated, with the dotted path
/// of the field that holds it (`engine.displacement_m3`, `cycle.speed_mps[12]`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamError {
    pub field: String,
    pub reason: String,
}

impl ParamError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// Prefixes the field path, so that a component's own error can be placed
    /// inside the structure that holds it (`motor` + `peak_torque_nm`).
    pub fn within(mut self, parent: &str) -> Self {
        self.field = if self.field.is_empty() {
            parent.to_string()
        } else {
            format!("{parent}.{}", self.field)
        };
        self
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid {}: {}", self.field, self.reason)
    }
}

impl std::error::Error for ParamError {}

/// Refuses NaN and infinities.
pub fn finite(field: &str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ParamError::new(
            field,
            format!("must be finite, got {value}"),
        ))
    }
}

/// Refuses anything that is not a finite number greater than zero.
pub fn positive(field: &str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ParamError::new(
            field,
            format!("must be greater than zero, got {value}"),
        ))
    }
}

/// Refuses anything that is not a finite number at or above zero.
pub fn non_negative(field: &str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ParamError::new(
            field,
            format!("must be zero or more, got {value}"),
        ))
    }
}

/// Refuses a value outside the closed interval `[lo, hi]` (and NaN).
pub fn in_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(value)
    } else {
        Err(ParamError::new(
            field,
            format!("must be between {lo} and {hi}, got {value}"),
        ))
    }
}
