//! Faults the simulated cell can be told to have, so that the agent's handling of each
//! is tested against a real cell process: `unbolt cell` reads `UNBOLT_CELL_FAULT` as
//! `KIND@N` (N: the cell's N-th goal since it started, from 1).

use std::str::FromStr;

/// One fault, at one goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InjectedFault {
    /// What goes wrong.
    pub kind: InjectedKind,
    /// At which goal (1 = the first goal the cell receives).
    pub at_goal: u64,
}

/// The faults [`InjectedFault`] can give.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InjectedKind {
    /// The camera publishes nothing after the primitive.
    CameraSilent,
    /// The goal is accepted and never answered.
    NoAnswer,
    /// The image after the primitive has a buffer that does not match its size.
    MalformedImage,
    /// The cell forgets its episode before the goal, as a restarted cell would.
    Restart,
    /// Before the image after the primitive, a different image stamped earlier arrives.
    StaleImage,
    /// The image after the primitive arrives twice with one stamp.
    DuplicateImage,
    /// The cell tries the primitive and fails (the goal is aborted).
    Abort,
}

impl InjectedKind {
    const ALL: [(Self, &'static str); 7] = [
        (Self::CameraSilent, "camera-silent"),
        (Self::NoAnswer, "no-answer"),
        (Self::MalformedImage, "malformed-image"),
        (Self::Restart, "restart"),
        (Self::StaleImage, "stale-image"),
        (Self::DuplicateImage, "duplicate-image"),
        (Self::Abort, "abort"),
    ];
}

/// The variable `unbolt cell` reads the fault from.
pub const FAULT_VAR: &str = "UNBOLT_CELL_FAULT";

impl FromStr for InjectedFault {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let names = || {
            InjectedKind::ALL
                .iter()
                .map(|(_, n)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        };
        let (kind, at) = s.split_once('@').ok_or_else(|| {
            format!(
                "{FAULT_VAR}={s:?}: expected KIND@N, KIND one of {}",
                names()
            )
        })?;
        let kind = InjectedKind::ALL
            .iter()
            .find(|(_, n)| *n == kind)
            .map(|(k, _)| *k)
            .ok_or_else(|| {
                format!(
                    "{FAULT_VAR}={s:?}: unknown fault {kind:?} (one of {})",
                    names()
                )
            })?;
        let at_goal = at
            .parse::<u64>()
            .ok()
            .filter(|n| *n >= 1)
            .ok_or_else(|| format!("{FAULT_VAR}={s:?}: N must be a goal number from 1"))?;
        Ok(Self { kind, at_goal })
    }
}

impl InjectedFault {
    /// The fault `UNBOLT_CELL_FAULT` names, if it is set.
    pub fn from_env() -> Result<Option<Self>, String> {
        match std::env::var(FAULT_VAR) {
            Ok(v) if !v.is_empty() => v.parse().map(Some),
            _ => Ok(None),
        }
    }

    /// Whether it strikes `kind` at goal `goal`.
    pub fn strikes(self, kind: InjectedKind, goal: u64) -> bool {
        self.kind == kind && self.at_goal == goal
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_bad_ones_are_named() {
        let f: InjectedFault = "camera-silent@3".parse().unwrap();
        assert_eq!(f.kind, InjectedKind::CameraSilent);
        assert!(f.strikes(InjectedKind::CameraSilent, 3));
        assert!(!f.strikes(InjectedKind::CameraSilent, 2));
        assert!(
            "melt@1"
                .parse::<InjectedFault>()
                .unwrap_err()
                .contains("melt")
        );
        assert!("restart@0".parse::<InjectedFault>().is_err());
        assert!("restart".parse::<InjectedFault>().is_err());
    }
}
