//! Names of enumerated values (a task word, a configuration choice) for the places that
//! show or read them: the command line's possible values and help, error messages.
//! The library enums implement [`Vocabulary`], so that the command line needs no copies
//! of them and only the CLI crate depends on clap.

/// An enum whose values have stable names (the same as in the config file).
pub trait Vocabulary: Copy + Sized + 'static {
    /// Every value, in the order they are listed.
    const ALL: &'static [Self];

    /// The value's name, as in the config file.
    fn name(self) -> &'static str;

    /// One line on what the value means.
    fn help(self) -> &'static str;

    /// Other names accepted for the value.
    fn aliases(self) -> &'static [&'static str] {
        &[]
    }

    /// The value with this name (or alias).
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .iter()
            .copied()
            .find(|v| v.name() == name || v.aliases().contains(&name))
    }
}

/// Implements [`Vocabulary`] for a fieldless enum: each variant with its name, any
/// aliases, and a line of help. The names must be the enum's serde names (a test per
/// enum checks it with [`assert_serde_names`]).
///
/// ```
/// # #[derive(Clone, Copy, serde::Serialize)] #[serde(rename_all = "lowercase")]
/// # enum Goal { S1, S2 }
/// unbolt_schemas::vocabulary!(Goal {
///     S1 => "s1": "socket fitted",
///     S2 => "s2" | "removed": "bolt removed",
/// });
/// # use unbolt_schemas::Vocabulary;
/// assert_eq!(Goal::from_name("removed").map(Vocabulary::name), Some("s2"));
/// ```
#[macro_export]
macro_rules! vocabulary {
    ($ty:ty { $($variant:ident => $name:literal $(| $alias:literal)* : $help:literal),+ $(,)? }) => {
        impl $crate::Vocabulary for $ty {
            const ALL: &'static [Self] = &[$(Self::$variant),+];
            fn name(self) -> &'static str {
                match self { $(Self::$variant => $name),+ }
            }
            fn help(self) -> &'static str {
                match self { $(Self::$variant => $help),+ }
            }
            fn aliases(self) -> &'static [&'static str] {
                match self { $(Self::$variant => &[$($alias),*]),+ }
            }
        }
    };
}

/// Panics unless every value's [`Vocabulary::name`] is its serde name: for the tests of
/// the enums that implement [`Vocabulary`].
pub fn assert_serde_names<T: Vocabulary + serde::Serialize + std::fmt::Debug>() {
    for v in T::ALL {
        let serde_name = serde_json_name(v);
        assert_eq!(
            serde_name.as_deref(),
            Some(v.name()),
            "{v:?}: the config file calls it {serde_name:?}"
        );
    }
}

fn serde_json_name<T: serde::Serialize>(v: &T) -> Option<String> {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(name)) => Some(name),
        _ => None,
    }
}
