//! Request types are JSON objects and nothing else.
//!
//! A derived `Deserialize` for a struct also accepts a sequence of its fields in declaration
//! order (`"column": [3, 50, 2, 8, 38]`), which would let a positional array run an
//! experiment nobody spelled out and bypass the field names that `deny_unknown_fields`
//! checks. So each request type derives only `Serialize`; its deserialization is derived on a
//! private mirror struct with `#[serde(remote = "Type", ...)]` (which builds `Type` directly,
//! so a field missing from the mirror is a compile error), and [`map_only!`] implements
//! `Deserialize` for the type by asking the deserializer for a map only and handing that map
//! to the mirror's derived code. The serde container and field attributes that matter for
//! reading (`default`, `deny_unknown_fields`) live on the mirror.

/// Implements a map-only `Deserialize` for `$ty` through the mirror `$mirror`, which derives
/// `Deserialize` with `#[serde(remote = "$ty")]`.
macro_rules! map_only {
    ($ty:ident, $mirror:ident) => {
        impl<'de> ::serde::Deserialize<'de> for $ty {
            fn deserialize<D: ::serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct MapOnly;
                impl<'de> ::serde::de::Visitor<'de> for MapOnly {
                    type Value = $ty;
                    fn expecting(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                        write!(f, "an object (struct {})", stringify!($ty))
                    }
                    fn visit_map<A: ::serde::de::MapAccess<'de>>(
                        self,
                        map: A,
                    ) -> Result<$ty, A::Error> {
                        $mirror::deserialize(::serde::de::value::MapAccessDeserializer::new(map))
                    }
                }
                d.deserialize_map(MapOnly)
            }
        }
    };
}

pub(crate) use map_only;
