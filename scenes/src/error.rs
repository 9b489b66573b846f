//! Errors of bed generation: parameters out of range, named by their key.

/// An invalid bed parameter. The string names the key as it appears in a scenario
/// file (e.g. `bed.length_m`), so the user can find it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// A parameter is outside its valid range.
    #[error("invalid value for `{key}`: {value} ({reason})")]
    OutOfRange {
        /// Dotted key of the parameter.
        key: String,
        /// The value as given.
        value: String,
        /// What the valid range is.
        reason: String,
    },
    /// The bed would not fit in memory: the message gives the estimate and the limit.
    #[error("`{key}`: {message}")]
    TooLarge {
        /// The key that drives the largest part of the estimate.
        key: String,
        /// The estimate, the limit and what to change.
        message: String,
    },
}

pub(crate) fn check(ok: bool, key: &str, value: f64, reason: &str) -> Result<(), SceneError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(SceneError::OutOfRange { key: key.to_owned(), value: value.to_string(), reason: reason.to_owned() })
    }
}
