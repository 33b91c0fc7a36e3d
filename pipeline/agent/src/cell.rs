//! What the agent may touch of the cell it acts in: run a primitive and see what
//! follows (a camera image, or the socket's reading). The cell's ground truth is not
//! part of it: the evaluator reads that from the simulator apart, for the metrics only,
//! so no decision of the agent can depend on it.
//!
//! A cell outside the process (a robot over ROS 2) can fail where the simulator cannot:
//! [`CellFault`] is how it says so, and the episode ends with that reason.

use unbolt_schemas::Primitive;
use unbolt_sim::{Observation, Simulator};

/// A cell the agent acts in.
pub trait Cell {
    /// Runs `primitive` and returns what the cell shows after it, or why it cannot.
    fn apply(&mut self, primitive: Primitive) -> Result<Observation, CellFault>;
}

/// Why a cell could not run a primitive or show what followed it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}: {reason}", kind.name())]
pub struct CellFault {
    /// What kind of failure it is.
    pub kind: FaultKind,
    /// What happened, in words (the cell's reason where it gave one).
    pub reason: String,
}

impl CellFault {
    /// A fault of `kind` for `reason`.
    pub fn new(kind: FaultKind, reason: impl Into<String>) -> Self {
        Self {
            kind,
            reason: reason.into(),
        }
    }
}

/// The kinds of [`CellFault`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// No camera image arrived in time after a primitive.
    CameraSilent,
    /// The cell did not answer a primitive in time (the goal was cancelled).
    PrimitiveUnanswered,
    /// The cell refused, aborted or failed the primitive.
    PrimitiveFailed,
    /// The cell no longer knows the episode (it restarted).
    CellRestarted,
    /// A camera image that cannot be decoded or has the wrong size or encoding.
    MalformedImage,
    /// The agent was asked to stop (Ctrl-C).
    Interrupted,
}

impl FaultKind {
    /// The name written in traces and logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::CameraSilent => "camera-silent",
            Self::PrimitiveUnanswered => "primitive-unanswered",
            Self::PrimitiveFailed => "primitive-failed",
            Self::CellRestarted => "cell-restarted",
            Self::MalformedImage => "malformed-image",
            Self::Interrupted => "interrupted",
        }
    }
}

/// The simulator as the agent sees it: its observations and nothing else.
pub struct SimulatedCell<'a> {
    sim: &'a mut Simulator,
}

impl<'a> SimulatedCell<'a> {
    /// The simulator `sim`, seen as a cell.
    pub fn new(sim: &'a mut Simulator) -> Self {
        Self { sim }
    }
}

impl Cell for SimulatedCell<'_> {
    fn apply(&mut self, primitive: Primitive) -> Result<Observation, CellFault> {
        Ok(self.sim.apply(primitive))
    }
}
