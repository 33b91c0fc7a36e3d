//! The task's vocabulary: the five action primitives, the symbolic states s0–s2,
//! sequence types such as AMID, and the words the tables store by name (how two images
//! relate, what a step observed, which policy acted).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// A name that is not one of the task's primitives, symbols or sequence letters.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{value}` is not a known {what} (expected one of: {expected})")]
pub struct ParseError {
    /// What was being parsed.
    pub what: &'static str,
    /// The text that failed.
    pub value: String,
    /// The accepted values.
    pub expected: &'static str,
}

/// Declares closed sets of words stored by name: each enum (small, `Copy`, ordered by
/// declaration), `ALL` in declaration order, `name()`, `Display` and a `FromStr` that
/// names the accepted values when it fails.
macro_rules! words {
    ($(
        $(#[$meta:meta])*
        $vis:vis enum $name:ident as $what:literal {
            $(#[$first_meta:meta])* $first:ident = $first_name:literal,
            $( $(#[$variant_meta:meta])* $variant:ident = $variant_name:literal, )*
        }
    )+) => {$(
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        $vis enum $name {
            $(#[$first_meta])* $first,
            $( $(#[$variant_meta])* $variant, )*
        }

        impl $name {
            /// All of them, in a fixed order.
            pub const ALL: [Self; [$first_name $(, $variant_name)*].len()] =
                [Self::$first $(, Self::$variant)*];

            /// Its name as logged and stored in tables.
            pub fn name(self) -> &'static str {
                match self {
                    Self::$first => $first_name,
                    $( Self::$variant => $variant_name, )*
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }

        impl FromStr for $name {
            type Err = ParseError;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                Self::ALL
                    .into_iter()
                    .find(|v| v.name() == s)
                    .ok_or_else(|| ParseError {
                        what: $what,
                        value: s.to_owned(),
                        expected: concat!($first_name $(, ", ", $variant_name)*),
                    })
            }
        }
    )+};
}

words! {
    /// The five action primitives of bolt removal (paper §3).
    #[derive(Serialize, Deserialize)]
    pub enum Primitive as "action primitive" {
        /// Move the nut runner to the bolt's coarse position.
        Approach = "Approach",
        /// Align the nut runner's axis with the bolt's axis (visual alignment).
        Mate = "Mate",
        /// Push an obstacle out of the clearance zone around the bolt.
        Push = "Push",
        /// Fit the socket over the bolt head.
        Insert = "Insert",
        /// Unscrew and remove the bolt.
        Disassemble = "Disassemble",
    }
}

impl Primitive {
    /// The letter it has in sequence types (A, M, P, I, D).
    pub fn letter(self) -> char {
        match self {
            Self::Approach => 'A',
            Self::Mate => 'M',
            Self::Push => 'P',
            Self::Insert => 'I',
            Self::Disassemble => 'D',
        }
    }

    /// Its letter in an evaluated episode's `sequence`: upper case where it was
    /// necessary in the true state it was taken in, lower case where it was not.
    pub fn marked_letter(self, necessary: bool) -> char {
        if necessary {
            self.letter()
        } else {
            self.letter().to_ascii_lowercase()
        }
    }

    /// The primitive a sequence-type letter stands for.
    pub fn from_letter(letter: char) -> Result<Self, ParseError> {
        Self::ALL
            .into_iter()
            .find(|p| p.letter() == letter)
            .ok_or_else(|| ParseError {
                what: "sequence letter",
                value: letter.to_string(),
                expected: "A, M, P, I, D",
            })
    }
}

words! {
    /// The symbolic observations of the task (paper Table 1).
    #[derive(Serialize, Deserialize)]
    pub enum Symbol as "symbol" {
        /// s0: the bolt's coarse position is known.
        S0 = "s0",
        /// s1: the socket is fitted over the bolt head.
        S1 = "s1",
        /// s2: the bolt is removed.
        S2 = "s2",
    }

    /// How two images relate (paper §4.2).
    pub enum Relation as "relation" {
        /// Same class: should map to the same state.
        Inclusive = "inclusive",
        /// Classes seen at different positions of one demonstration: different states.
        Exclusive = "exclusive",
        /// Neither.
        Independent = "independent",
    }

    /// What a step of a demonstration observed.
    pub enum ObservationKind as "observation kind" {
        /// A camera image.
        Image = "image",
        /// A symbolic reading.
        Symbol = "symbol",
    }

    /// Who decides the primitives.
    #[derive(Serialize, Deserialize)]
    #[serde(rename_all = "lowercase")]
    pub enum Policy as "policy" {
        /// Learned operators, planning and re-planning.
        Ours = "ours",
        /// Approach, Insert (, Disassemble), blind.
        Baseline = "baseline",
        /// Behaviour cloning: a network trained on the same demonstrations maps the image
        /// and the primitive just run to the next primitive (`unbolt imitate`).
        Imitation = "imitation",
    }
}

/// A sequence of primitives written as their letters, e.g. `AMID`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct SequenceType(Vec<Primitive>);

impl SequenceType {
    /// The sequence of these primitives.
    pub fn new(primitives: Vec<Primitive>) -> Self {
        Self(primitives)
    }

    /// Its primitives.
    pub fn primitives(&self) -> &[Primitive] {
        &self.0
    }

    /// True when some primitive follows itself (AMMID, APPID): a retried primitive.
    pub fn has_repeats(&self) -> bool {
        self.0.windows(2).any(|w| w[0] == w[1])
    }
}

impl fmt::Display for SequenceType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.iter().try_for_each(|p| write!(f, "{}", p.letter()))
    }
}

impl FromStr for SequenceType {
    type Err = ParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        s.chars()
            .map(Primitive::from_letter)
            .collect::<Result<_, _>>()
            .map(Self)
    }
}

impl Serialize for SequenceType {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for SequenceType {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for p in Primitive::ALL {
            assert_eq!(p.name().parse::<Primitive>().unwrap(), p);
            assert_eq!(Primitive::from_letter(p.letter()).unwrap(), p);
        }
        for s in Symbol::ALL {
            assert_eq!(s.name().parse::<Symbol>().unwrap(), s);
        }
        for r in Relation::ALL {
            assert_eq!(r.name().parse::<Relation>().unwrap(), r);
        }
        for o in ObservationKind::ALL {
            assert_eq!(o.name().parse::<ObservationKind>().unwrap(), o);
        }
        for p in Policy::ALL {
            assert_eq!(p.name().parse::<Policy>().unwrap(), p);
        }
        assert!(
            "Unscrew"
                .parse::<Primitive>()
                .unwrap_err()
                .to_string()
                .contains("Unscrew")
        );
    }

    #[test]
    fn regression_stored_spellings_unchanged() {
        let names = |all: &[&'static str]| all.join(" ");
        assert_eq!(
            names(&Primitive::ALL.map(Primitive::name)),
            "Approach Mate Push Insert Disassemble"
        );
        assert_eq!(names(&Symbol::ALL.map(Symbol::name)), "s0 s1 s2");
        assert_eq!(
            names(&Relation::ALL.map(Relation::name)),
            "inclusive exclusive independent"
        );
        assert_eq!(
            names(&ObservationKind::ALL.map(ObservationKind::name)),
            "image symbol"
        );
        assert_eq!(
            names(&Policy::ALL.map(Policy::name)),
            "ours baseline imitation"
        );
        let err = "S0".parse::<Symbol>().unwrap_err();
        assert_eq!(
            err.to_string(),
            "`S0` is not a known symbol (expected one of: s0, s1, s2)"
        );
    }

    #[test]
    fn sequence_types_parse_and_print() {
        let t: SequenceType = "APMID".parse().unwrap();
        assert_eq!(t.primitives().len(), 5);
        assert_eq!(t.to_string(), "APMID");
        assert!(!t.has_repeats());
        assert!("AMMID".parse::<SequenceType>().unwrap().has_repeats());
        assert!("AXID".parse::<SequenceType>().is_err());
    }
}
