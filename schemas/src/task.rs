//! The task's vocabulary: the five action primitives, the symbolic states s0–s2, and
//! sequence types such as AMID.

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

/// The five action primitives of bolt removal (paper §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Primitive {
    /// Move the nut runner to the bolt's coarse position.
    Approach,
    /// Align the nut runner's axis with the bolt's axis (visual alignment).
    Mate,
    /// Push an obstacle out of the clearance zone around the bolt.
    Push,
    /// Fit the socket over the bolt head.
    Insert,
    /// Unscrew and remove the bolt.
    Disassemble,
}

impl Primitive {
    /// All primitives, in a fixed order.
    pub const ALL: [Primitive; 5] = [
        Self::Approach,
        Self::Mate,
        Self::Push,
        Self::Insert,
        Self::Disassemble,
    ];

    /// The primitive's name as logged ("Approach", …).
    pub fn name(self) -> &'static str {
        match self {
            Self::Approach => "Approach",
            Self::Mate => "Mate",
            Self::Push => "Push",
            Self::Insert => "Insert",
            Self::Disassemble => "Disassemble",
        }
    }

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

impl fmt::Display for Primitive {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Primitive {
    type Err = ParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| ParseError {
                what: "action primitive",
                value: s.to_owned(),
                expected: "Approach, Mate, Push, Insert, Disassemble",
            })
    }
}

/// The symbolic observations of the task (paper Table 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Symbol {
    /// s0: the bolt's coarse position is known.
    S0,
    /// s1: the socket is fitted over the bolt head.
    S1,
    /// s2: the bolt is removed.
    S2,
}

impl Symbol {
    /// All symbols, in order.
    pub const ALL: [Symbol; 3] = [Self::S0, Self::S1, Self::S2];

    /// The symbol's name as logged ("s0", …).
    pub fn name(self) -> &'static str {
        match self {
            Self::S0 => "s0",
            Self::S1 => "s1",
            Self::S2 => "s2",
        }
    }
}

impl fmt::Display for Symbol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Symbol {
    type Err = ParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| ParseError {
                what: "symbol",
                value: s.to_owned(),
                expected: "s0, s1, s2",
            })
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
        assert!(
            "Unscrew"
                .parse::<Primitive>()
                .unwrap_err()
                .to_string()
                .contains("Unscrew")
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
