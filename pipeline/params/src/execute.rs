//! The `[execute]` config table: the goal, the step budget, what an episode's own
//! experience weighs when planning again, and its belief (`[execute.belief]`).

use serde::{Deserialize, Serialize};
use unbolt_belief::BeliefParams;
use unbolt_schemas::Symbol;
use unbolt_schemas::{Valid, params};

/// Which symbolic state ends an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Goal {
    /// Socket fitted (the paper's experiments).
    #[default]
    S1,
    /// Bolt removed.
    S2,
}

unbolt_schemas::vocabulary!(Goal {
    S1 => "s1": "socket fitted (the paper's experiments)",
    S2 => "s2": "bolt removed",
});

impl Goal {
    /// The symbol.
    pub fn symbol(self) -> Symbol {
        match self {
            Self::S1 => Symbol::S1,
            Self::S2 => Symbol::S2,
        }
    }
}

/// What an episode does when a primitive has left the grounded state unchanged
/// `execute.loop_fallback` times (Insert: `execute.insert_loop_fallback`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoopResponse {
    /// Contingent mode: plan that state with Algorithm 1's sequence instead of the
    /// policy (whose branch would repeat the primitive); a sequence goes on as it is.
    Sequence,
    /// Either mode: doubt the camera's reading of that state for the rest of the
    /// episode and plan again. An image grounded in a doubted state then tells nothing:
    /// it is taken to be what the episode's model predicts after the primitive from the
    /// last belief (at the step the doubt begins, without the state just ruled out).
    Doubt,
    /// Doubt as above, and when the loop comes back on a state already doubted (the
    /// state the doubt fell back to misleads as well), also doubt the state the episode
    /// believed most, among those it still trusts, before the looping primitive: the
    /// image is then the PSG over the states left.
    #[default]
    Escalate,
}

unbolt_schemas::vocabulary!(LoopResponse {
    Sequence => "sequence": "contingent mode: plan the state with Algorithm 1's sequence",
    Doubt => "doubt": "doubt the camera's reading of the state for the rest of the episode (such an image is taken to be what the model predicts) and plan again",
    Escalate => "escalate": "doubt, and when the loop comes back on a doubted state, also doubt the trusted state believed most before it",
});

/// Which views of each camera image are grounded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GroundingViews {
    /// The image alone (the paper).
    Image,
    /// The image and its three mirror images (left–right, top–bottom and both, which is
    /// the image turned half a turn), encoded in one batch; the PSG is the mean of the
    /// four PSGs (test-time augmentation). Sound where the states do not depend on the
    /// side the scene is seen from; for a view with a fixed side, train with
    /// `train.jitter.mirror` too, so that the encoder has seen mirror images.
    #[default]
    Mirrors,
}

unbolt_schemas::vocabulary!(GroundingViews {
    Image => "image": "the image alone (the paper)",
    Mirrors => "mirrors": "the image and its three mirror images, their PSGs averaged (test-time augmentation)",
});

params! {
    /// The `[execute]` config table.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ExecParams in "execute" {
        /// The goal.
        pub goal: Goal = Goal::S1,
        /// Most primitives per episode, Approach included.
        pub step_budget: usize = 10; valid: Valid::AtLeast(1.0),
        /// Weight w of one observed transition, against the learned P^a row as one, when planning
        /// again within an episode: row i of a becomes (P^a\[i\] + w·n^a\[i\]) / (1 + w·Σ
        /// n^a\[i\]), n^a the episode's own counts. 0: the learned P^a alone.
        pub experience_weight: f64 = 0.25; valid: Valid::NonNegative,
        /// After a primitive has left the grounded state unchanged this many times in an episode,
        /// the episode responds by `execute.on_loop`; 0 never does.
        pub loop_fallback: usize = 3,
        /// The same count for Insert. Insert fits whenever the tool is aligned and nothing blocks,
        /// so an Insert that leaves the grounded state unchanged has already shown that the
        /// camera's reading of that state is wrong. The smaller of the two applies, only while
        /// `execute.loop_fallback` > 0; 0 leaves it alone.
        pub insert_loop_fallback: usize = 1,
        /// What an episode does then.
        pub on_loop: LoopResponse = LoopResponse::Escalate,
        /// Which views of each camera image are grounded: `image`, or `mirrors` (the image and
        /// its mirror images, their PSGs averaged; four encodings per image, about twice the
        /// evaluation time; with `train.jitter.mirror`, 4 points of RSR over the image alone:
        /// docs/experiments/2026-12-25-grounding-near-boundaries.md).
        pub views: GroundingViews = GroundingViews::Mirrors,
        /// What the episode plans from after each observation (`[execute.belief]`).
        pub belief: BeliefParams = BeliefParams::default(),
    }
}

impl unbolt_run::Check for ExecParams {
    type Error = unbolt_run::ParamError;

    /// Validates the values.
    fn check(&self) -> Result<(), unbolt_run::ParamError> {
        self.check_declared()?;
        self.belief.check()
    }
}
