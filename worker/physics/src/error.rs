//! The physics library's one error type. Every variant names the field and the rule, so a
//! caller (command line, HTTP) can show it unchanged.

/// Everything that can go wrong in the physics library.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// An input value breaks a rule; `field` is its dotted path as in API.md.
    #[error("{field}: {rule}")]
    Invalid {
        /// Dotted path of the offending field, e.g. `column.k` or `densities[3]`.
        field: String,
        /// The rule it breaks, with the value seen.
        rule: String,
    },
    /// A request exceeds a configured resource cap.
    #[error("{field}: {rule}")]
    TooLarge {
        /// The field whose size is over the cap.
        field: String,
        /// The cap and the value seen.
        rule: String,
    },
    /// The simulation did not converge or went unstable.
    #[error("simulation: {0}")]
    Simulation(String),
    /// The work was stopped through its [`crate::Cancel`] token (a deadline, a caller that
    /// went away, a shutdown) before it finished; the message says where it stopped.
    #[error("cancelled: {0}")]
    Cancelled(String),
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(field: impl Into<String>, rule: impl Into<String>) -> Self {
        Error::Invalid {
            field: field.into(),
            rule: rule.into(),
        }
    }

    /// Shorthand for [`Error::TooLarge`].
    pub fn too_large(field: impl Into<String>, rule: impl Into<String>) -> Self {
        Error::TooLarge {
            field: field.into(),
            rule: rule.into(),
        }
    }

    /// The field the error is about, if any.
    pub fn field(&self) -> Option<&str> {
        match self {
            Error::Invalid { field, .. } | Error::TooLarge { field, .. } => Some(field),
            Error::Simulation(_) | Error::Cancelled(_) => None,
        }
    }
}

/// Result alias for the physics library.
pub type Result<T, E = Error> = std::result::Result<T, E>;
