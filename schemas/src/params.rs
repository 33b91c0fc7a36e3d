//! `params!`: a config table declared once. Each field is written with its doc, its
//! type, its default and, where it has one, the range of values it may take; the macro
//! makes the struct (serde: every key optional, unknown keys refused), its `Default`, a
//! doc line naming each default and range, `check_declared` (every value against its
//! range, the error naming the config key), and [`Documented`], from which
//! `docs/guide/configuration.md` is generated. What relates two values, or the items of
//! a list, stays in the table's own `check`, which calls `check_declared` first.

use std::fmt;

/// One key of a config table, for the configuration reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldDoc {
    /// The key inside its table.
    pub key: &'static str,
    /// Its doc comment, one line per source line.
    pub doc: &'static str,
    /// Its Rust type, as written in the declaration.
    pub ty: &'static str,
    /// The values it may take, where the declaration gives a range.
    pub valid: Option<Valid>,
}

/// A config table whose keys are documented by their declaration.
pub trait Documented {
    /// Its dotted name in the configuration (`train.loss`).
    const TABLE: &'static str;
    /// Its keys, in declaration order.
    const FIELDS: &'static [FieldDoc];
}

/// The values a numeric key may take (bounds are as written; integers compare exactly
/// up to 2^53).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Valid {
    /// A finite number > 0.
    Positive,
    /// A finite number >= 0.
    NonNegative,
    /// A number in [0, 1].
    Probability,
    /// At least this much.
    AtLeast(f64),
    /// In [low, high].
    Between(f64, f64),
    /// In [low, high).
    From(f64, f64),
    /// In (low, high).
    Open(f64, f64),
    /// In (low, high].
    Above(f64, f64),
}

impl Valid {
    /// Whether `v` is one of the values.
    pub fn contains(self, v: f64) -> bool {
        match self {
            Self::Positive => v.is_finite() && v > 0.0,
            Self::NonNegative => v.is_finite() && v >= 0.0,
            Self::Probability => (0.0..=1.0).contains(&v),
            Self::AtLeast(lo) => v >= lo,
            Self::Between(lo, hi) => (lo..=hi).contains(&v),
            Self::From(lo, hi) => (lo..hi).contains(&v),
            Self::Open(lo, hi) => v > lo && v < hi,
            Self::Above(lo, hi) => v > lo && v <= hi,
        }
    }

    /// `Ok` when `value` is one of the values, else the error for `key`.
    pub fn test(self, key: &'static str, value: &impl Number) -> Result<(), OutOfRange> {
        let v = value.as_f64();
        if self.contains(v) {
            Ok(())
        } else {
            Err(OutOfRange {
                key,
                reason: format!("must be {self}, got {v}"),
            })
        }
    }
}

/// "a positive number", "at least 1", "in [0, 1)": what the reference and the errors say.
impl fmt::Display for Valid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Positive => write!(f, "a finite number > 0"),
            Self::NonNegative => write!(f, "a finite number >= 0"),
            Self::Probability => write!(f, "a probability in [0, 1]"),
            Self::AtLeast(lo) => write!(f, "at least {lo}"),
            Self::Between(lo, hi) => write!(f, "in [{lo}, {hi}]"),
            Self::From(lo, hi) => write!(f, "in [{lo}, {hi})"),
            Self::Open(lo, hi) => write!(f, "in ({lo}, {hi})"),
            Self::Above(lo, hi) => write!(f, "in ({lo}, {hi}]"),
        }
    }
}

/// A value outside its declared range, named by its config key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct OutOfRange {
    /// The config key, e.g. `train.epochs`.
    pub key: &'static str,
    /// What is wrong with the value.
    pub reason: String,
}

/// A value a range can be checked on: the numbers, and an optional number (an unset
/// value is in range).
pub trait Number {
    /// The value as f64.
    fn as_f64(&self) -> f64;
    /// Whether it is set (an optional value that is `None` is not checked).
    fn is_set(&self) -> bool {
        true
    }
}

macro_rules! number {
    ($($t:ty),*) => {
        $(impl Number for $t {
            #[allow(clippy::cast_precision_loss, clippy::cast_lossless)]
            fn as_f64(&self) -> f64 {
                *self as f64
            }
        })*
    };
}
number!(u8, u16, u32, u64, usize, i32, i64, f32, f64);

impl<T: Number> Number for Option<T> {
    fn as_f64(&self) -> f64 {
        self.as_ref().map_or(f64::NAN, Number::as_f64)
    }

    fn is_set(&self) -> bool {
        self.is_some()
    }
}

/// `Ok` when `value` is unset or in `valid` (for `params!`).
#[doc(hidden)]
pub fn test_declared(
    valid: Valid,
    key: &'static str,
    value: &impl Number,
) -> Result<(), OutOfRange> {
    if value.is_set() {
        valid.test(key, value)
    } else {
        Ok(())
    }
}

/// Declares a config table: the struct with its doc comments and derives, each field
/// as `pub name: Type = default` after its doc comment and attributes.
#[macro_export]
macro_rules! params {
    (
        $(#[$smeta:meta])*
        $vis:vis struct $name:ident in $table:literal {
            $(
                $(#[$($fattr:tt)*])*
                $fvis:vis $field:ident : $ty:ty = $default:expr $(; valid: $valid:expr)?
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
                $(#[doc = concat!("Valid: `", stringify!($valid), "`.")])?
                $fvis $field: $ty,
            )*
        }

        impl $name {
            /// Checks every value against the range its declaration gives; the error
            /// names the config key.
            pub fn check_declared(&self) -> ::std::result::Result<(), $crate::OutOfRange> {
                $($(
                    $crate::__test_declared(
                        $valid,
                        concat!($table, ".", stringify!($field)),
                        &self.$field,
                    )?;
                )?)*
                Ok(())
            }
        }

        impl ::std::default::Default for $name {
            fn default() -> Self {
                Self {
                    $($field: $default,)*
                }
            }
        }

        impl $crate::Documented for $name {
            const TABLE: &'static str = $table;
            const FIELDS: &'static [$crate::FieldDoc] = &[
                $(
                    $crate::FieldDoc {
                        key: stringify!($field),
                        doc: $crate::__doc_text!($(#[$($fattr)*])*),
                        ty: stringify!($ty),
                        valid: $crate::__valid!($($valid)?),
                    },
                )*
            ];
        }
    };
}

/// The declared range as an `Option<Valid>` (for `params!`).
#[doc(hidden)]
#[macro_export]
macro_rules! __valid {
    () => {
        None
    };
    ($valid:expr) => {
        Some($valid)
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
        pub struct Sample in "sample" {
            /// How many.
            /// Two lines.
            pub count: u32 = 3; valid: Valid::AtLeast(1.0),
            /// A pair.
            pub pair_mm: [f64; 2] = [1.0, 2.5],
            /// A share.
            pub share: Option<f64> = None; valid: Valid::Probability,
        }
    }

    #[test]
    fn the_declaration_gives_default_serde_and_docs() {
        assert_eq!(
            Sample::default(),
            Sample {
                count: 3,
                pair_mm: [1.0, 2.5],
                share: None,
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
                ty: "u32",
                valid: Some(Valid::AtLeast(1.0)),
            }
        );
        assert_eq!(Sample::FIELDS[1].ty, "[f64; 2]");
        assert_eq!(Sample::FIELDS[1].valid, None);
        assert_eq!(Sample::TABLE, "sample");
    }

    #[test]
    fn declared_ranges_are_checked_with_the_config_key() {
        let mut s = Sample::default();
        s.check_declared().unwrap();
        s.count = 0;
        let e = s.check_declared().unwrap_err();
        assert_eq!(e.key, "sample.count");
        assert_eq!(e.reason, "must be at least 1, got 0");
        s.count = 1;
        s.share = Some(1.5);
        assert_eq!(s.check_declared().unwrap_err().key, "sample.share");
        s.share = Some(f64::NAN);
        assert!(s.check_declared().is_err(), "NaN is in no range");
        s.share = Some(0.5);
        s.check_declared().unwrap();
    }

    #[test]
    fn ranges_say_what_they_hold() {
        let cases = [
            (
                Valid::Positive,
                [0.5, 0.0, f64::INFINITY],
                "a finite number > 0",
            ),
            (
                Valid::NonNegative,
                [0.0, -1.0, f64::NAN],
                "a finite number >= 0",
            ),
            (
                Valid::Probability,
                [1.0, 1.01, -0.1],
                "a probability in [0, 1]",
            ),
            (Valid::AtLeast(2.0), [2.0, 1.0, 1.5], "at least 2"),
            (
                Valid::Between(16.0, 1024.0),
                [1024.0, 15.0, 1025.0],
                "in [16, 1024]",
            ),
            (Valid::From(0.0, 1.0), [0.0, 1.0, -0.5], "in [0, 1)"),
            (Valid::Open(0.0, 1.0), [0.5, 0.0, 1.0], "in (0, 1)"),
            (Valid::Above(0.0, 1.0), [1.0, 0.0, 1.5], "in (0, 1]"),
        ];
        for (valid, [inside, out, also_out], text) in cases {
            assert!(valid.contains(inside), "{valid}: {inside}");
            assert!(!valid.contains(out), "{valid}: {out}");
            assert!(!valid.contains(also_out), "{valid}: {also_out}");
            assert_eq!(valid.to_string(), text);
        }
    }
}
