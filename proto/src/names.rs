//! Wire names of the status enums, both ways: one `Display` and one `FromStr` for every
//! enum that has `ALL` and `as_str` (statuses are stored as these names in SQLite too).

/// A string that is not one of a status enum's wire names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {kind} `{value}`")]
pub struct UnknownName {
    /// What was being parsed, e.g. `job status`.
    pub kind: &'static str,
    /// The string given.
    pub value: String,
}

/// Implements `Display` (the wire name) and `FromStr` (back from it, else [`UnknownName`])
/// for an enum with `const ALL` and `fn as_str(self) -> &'static str`.
macro_rules! wire_names {
    ($t:ty, $kind:literal) => {
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl std::str::FromStr for $t {
            type Err = $crate::names::UnknownName;

            fn from_str(s: &str) -> Result<Self, Self::Err> {
                <$t>::ALL
                    .into_iter()
                    .find(|v| v.as_str() == s)
                    .ok_or_else(|| $crate::names::UnknownName {
                        kind: $kind,
                        value: s.to_owned(),
                    })
            }
        }
    };
}
pub(crate) use wire_names;
