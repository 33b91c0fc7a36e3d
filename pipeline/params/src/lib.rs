//! The config tables of the stages that run the network or the closed loop — `[train]`
//! (with `[train.arch]`, `[train.loss]`, `[train.jitter]`), `[embed]`, `[execute]`,
//! `[evaluate]`, `[learning_curve]`, `[imitate]` and `[ros]` — with their defaults and checks, apart from the code that runs them.
//!
//! They live here, not beside their stages in unbolt-learn and unbolt-agent, so that the
//! commands that never run the network (the front binary `unbolt`) read, check and print
//! the whole config without linking libtorch. The stage crates re-export them.
//!
//! `arch` (the network's architecture values and their shape check), `train`, `device`
//! (which device a stage asks for), `embed`, `execute`, `evaluate`.

mod arch;
mod device;
mod embed;
mod evaluate;
mod execute;
mod imitate;
mod learning_curve;
mod ros;
mod train;

pub use arch::{ArchParams, Preset, Shapes};
pub use device::DeviceChoice;
pub use embed::EmbedParams;
pub use evaluate::{EvalParams, SeedRole};
pub use execute::{ExecParams, Goal, GroundingViews, LoopResponse};
pub use imitate::ImitateParams;
pub use learning_curve::{CurveTraining, LearningCurveParams};
pub use ros::{CameraTransport, RosNetwork, RosParams, ServiceMapping};
pub use train::{JitterParams, LossParams, MemoryFormat, Precision, Schedule, TrainParams};
pub use unbolt_belief::{BeliefMode, BeliefParams, BottomRule};
