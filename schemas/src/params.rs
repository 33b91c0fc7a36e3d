//! `params!`: a config table declared once. Each field is written with its doc, its
//! type and its default; the macro makes the struct (serde: every key optional, unknown
//! keys refused), its `Default`, a doc line naming each default, and [`Documented`],
//! from which `docs/guide/configuration.md` is generated. The checks stay beside the
//! declaration, in the table's `check`.

/// One key of a config table, for the configuration reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldDoc {
    /// The key inside its table.
    pub key: &'static str,
    /// Its doc comment, one line per source line.
    pub doc: &'static str,
    /// Its Rust type, as written in the declaration.
    pub ty: &'static str,
}

/// A config table whose keys are documented by their declaration.
pub trait Documented {
    /// Its keys, in declaration order.
    const FIELDS: &'static [FieldDoc];
}

/// Declares a config table: the struct with its doc comments and derives, each field
/// as `pub name: Type = default` after its doc comment and attributes.
#[macro_export]
macro_rules! params {
    (
        $(#[$smeta:meta])*
        $vis:vis struct $name:ident {
            $(
                $(#[$($fattr:tt)*])*
                $fvis:vis $field:ident : $ty:ty = $default:expr
            ),* $(,)?
        }
    ) => {
        $(#[$smeta])*
        #[derive(::serde::Serialize, ::serde::Deserialize)]
        #[serde(default, deny_unknown_fields)]
        $vis struct $name {
            $(
                $(#[$($fattr)*])*
                #[doc = ""]
                #[doc = concat!("Default: `", stringify!($default), "`.")]
                $fvis $field: $ty,
            )*
        }

        impl ::std::default::Default for $name {
            fn default() -> Self {
                Self {
                    $($field: $default,)*
                }
            }
        }

        impl $crate::Documented for $name {
            const FIELDS: &'static [$crate::FieldDoc] = &[
                $(
                    $crate::FieldDoc {
                        key: stringify!($field),
                        doc: $crate::__doc_text!($(#[$($fattr)*])*),
                        ty: stringify!($ty),
                    },
                )*
            ];
        }
    };
}

/// The doc comments among attributes, one line each (for `params!`).
#[doc(hidden)]
#[macro_export]
macro_rules! __doc_text {
    () => { "" };
    (#[doc = $doc:literal] $($rest:tt)*) => {
        concat!($doc, "\n", $crate::__doc_text!($($rest)*))
    };
    (#[$($other:tt)*] $($rest:tt)*) => {
        $crate::__doc_text!($($rest)*)
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    params! {
        /// A table for the test.
        #[derive(Debug, Clone, PartialEq)]
        pub struct Sample {
            /// How many.
            /// Two lines.
            pub count: u32 = 3,
            /// A pair.
            pub pair_mm: [f64; 2] = [1.0, 2.5],
        }
    }

    #[test]
    fn the_declaration_gives_default_serde_and_docs() {
        assert_eq!(
            Sample::default(),
            Sample {
                count: 3,
                pair_mm: [1.0, 2.5]
            }
        );
        let partial: Sample = serde_json::from_str(r#"{"count": 5}"#).unwrap();
        assert_eq!(partial.pair_mm, [1.0, 2.5]);
        assert!(serde_json::from_str::<Sample>(r#"{"counts": 5}"#).is_err());
        assert_eq!(
            Sample::FIELDS[0],
            FieldDoc {
                key: "count",
                doc: " How many.\n Two lines.\n",
                ty: "u32"
            }
        );
        assert_eq!(Sample::FIELDS[1].ty, "[f64; 2]");
    }
}
