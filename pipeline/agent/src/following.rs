//! The plan an episode is following: a sequence and its next primitive, or a policy and
//! its decision now.

use ndarray::Array1;
use unbolt_schemas::Primitive;
use unbolt_symbols::{ContingentPlan, Decision};

/// The plan being followed.
pub(crate) enum Following {
    /// A sequence (breadth-first, best-first) and the index of its next primitive.
    Line {
        actions: Vec<Primitive>,
        predicted: Vec<Array1<f64>>,
        meets_goal: bool,
        goal_probability: f64,
        next: usize,
    },
    /// A policy (contingent) and its decision now, with `left` primitives left.
    Tree {
        policy: Box<ContingentPlan>,
        at: Decision,
        left: usize,
    },
}

impl Following {
    pub(crate) fn action(&self) -> Option<Primitive> {
        match self {
            Self::Line { actions, next, .. } => actions.get(*next).copied(),
            Self::Tree { at, .. } => Some(at.action),
        }
    }

    pub(crate) fn prediction(&self) -> Option<&Array1<f64>> {
        match self {
            Self::Line {
                predicted, next, ..
            } => predicted.get(*next),
            Self::Tree { at, .. } => Some(&at.predicted),
        }
    }

    pub(crate) fn meets_goal(&self) -> bool {
        match self {
            Self::Line { meets_goal, .. } => *meets_goal,
            Self::Tree { policy, .. } => policy.meets_goal,
        }
    }

    pub(crate) fn goal_probability(&self) -> f64 {
        match self {
            Self::Line {
                goal_probability, ..
            } => *goal_probability,
            Self::Tree { at, .. } => at.goal_probability,
        }
    }

    /// What is left to execute: the rest of the sequence, or the policy's most probable
    /// line from its decision now.
    pub(crate) fn remaining(&self) -> Vec<Primitive> {
        match self {
            Self::Line { actions, next, .. } => actions.get(*next..).unwrap_or_default().to_vec(),
            Self::Tree { policy, at, left } => policy.likely_line(at, *left),
        }
    }
}
