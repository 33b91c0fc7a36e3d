//! unbolt over ROS 2 (docs/guide/ros2.md): the interface between the agent and a cell
//! (`interface`: the camera topic, the `RunPrimitive` action, the `StartEpisode`
//! service, the agent's `Belief` topic, their QoS), the DDS participant kept on the
//! loopback interface unless a cell's network is configured (`network`), the simulator
//! as a cell node (`cell`), and the agent node that runs Algorithm 2 against any cell
//! (`agent`, with `remote`: the cell as the episode sees it, over DDS; `dry_run`: the
//! agent deciding on the camera's images without acting).
//!
//! The client is ros2-client over RustDDS: pure Rust, so neither a ROS installation nor
//! a C toolchain is needed, and it speaks the ROS 2 wire conventions (topic prefixes,
//! type names `pkg::msg::dds_::T_`, the action's five endpoints) that rclcpp and rclpy
//! nodes on Fast DDS or Cyclone DDS use.

mod agent;
mod bag;
mod cell;
mod clock;
mod dry_run;
mod fault;
mod interface;
mod network;
mod remote;

pub use agent::{AgentOptions, AgentSummary, ConditionRates, EpisodeOutcome, Latency, run_agent};
pub use cell::{CellOptions, CellSummary, serve_cell};
pub use dry_run::{DryDecision, DrySummary, run_dry};
pub use fault::{FAULT_VAR, InjectedFault, InjectedKind};
pub use interface::{
    Names, PACKAGE, Refusal, RunPrimitiveFeedback, RunPrimitiveGoal, RunPrimitiveResult,
    StartEpisodeRequest, StartEpisodeResponse,
};
pub use network::open_context;

use unbolt_run::{Classify, Failure};

/// What can go wrong in a node.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    /// Creating or using a DDS entity failed.
    #[error("{what}: {problem}")]
    Dds {
        /// What was being done.
        what: String,
        /// What DDS reported.
        problem: String,
    },
    /// No cell answered in time.
    #[error(
        "no cell answered {service} on ROS domain {domain_id} within {seconds} s (is `unbolt cell` running, with the same ros.domain_id and ros.network?)"
    )]
    NoCell {
        /// The service or action waited for.
        service: String,
        /// The domain.
        domain_id: u16,
        /// How long the agent waited.
        seconds: f64,
    },
    /// The cell refused to start an episode.
    #[error("the cell did not start episode {index}: {reason}")]
    Refused {
        /// The episode index asked for.
        index: u64,
        /// The cell's reason.
        reason: String,
    },
    /// A value of `[ros]` (or another table the node uses) that makes no sense.
    #[error(transparent)]
    Param(#[from] unbolt_run::ParamError),
    /// The simulator.
    #[error(transparent)]
    Sim(#[from] unbolt_sim::SimError),
    /// Acting (grounding, planning).
    #[error(transparent)]
    Agent(#[from] unbolt_agent::AgentError),
    /// Writing the run's record.
    #[error(transparent)]
    Artifact(#[from] unbolt_run::ArtifactError),
}

impl RosError {
    /// A DDS failure while doing `what`.
    pub(crate) fn dds(what: impl Into<String>, problem: impl std::fmt::Display) -> Self {
        Self::Dds {
            what: what.into(),
            problem: problem.to_string(),
        }
    }
}

impl Classify for RosError {
    fn failure(&self) -> Failure {
        match self {
            Self::Param(_) => Failure::BadConfig,
            Self::Sim(e) => e.failure(),
            Self::Agent(e) => e.failure(),
            Self::Artifact(e) => e.failure(),
            Self::NoCell { .. } | Self::Refused { .. } => Failure::BadInput,
            Self::Dds { .. } => Failure::Internal,
        }
    }
}
