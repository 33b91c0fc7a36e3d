//! Every entity path and timeline unbolt logs, in one place, so the loggers, the
//! blueprints and the tests agree. Timelines that carry a table column are named after
//! it.

use unbolt_schemas::{StepRow, TrainLogRow, column};

/// The step of an episode (0 = the initial reading).
pub const STEP: &str = column::<StepRow>("step");
/// The log time of a dataset episode's step (ns).
pub const LOG_TIME_NS: &str = column::<StepRow>("log_time_ns");

/// The training epoch (0 = before training).
pub const EPOCH: &str = column::<TrainLogRow>("epoch");
/// Training: loss terms and L1 distances under `training/<name>`, reconstructions under
/// `training/reconstruction/<i>/{input,output}`.
pub const TRAINING: &str = "training";

/// A recorded or executed episode's camera image.
pub const CAMERA: &str = "camera/image";
/// The primitives on a state timeline.
pub const ACTIONS: &str = "actions";
/// Symbolic readings (s0, s1, s2) and other per-step text.
pub const READINGS: &str = "readings";
/// Ground truth: tool-to-bolt distance.
pub const TRUTH_MISALIGNMENT: &str = "truth/misalignment_mm";
/// Ground truth: 1 when an obstacle blocks, else 0.
pub const TRUTH_BLOCKED: &str = "truth/blocked";
/// Ground truth: 1 when within the Insert tolerance, else 0.
pub const TRUTH_ALIGNED: &str = "truth/aligned";
/// The encoder's μ of the current image.
pub const LATENT_MU: &str = "latent/mu";
/// The observed distribution over states (PSG, or a one-hot symbol).
pub const PSG_OBSERVED: &str = "distribution/observed";
/// The distribution the plan predicted for this step.
pub const PSG_PREDICTED: &str = "distribution/predicted";
/// What the episode took the observation to be (the observed distribution, or, while it
/// doubts the camera's reading of some states, its belief over the others).
pub const PSG_BELIEVED: &str = "distribution/believed";
/// The belief filter's prediction b·P^a after the primitive, over the states.
pub const BELIEF_PREDICTION: &str = "belief/prediction";
/// The observation's likelihood over the states (normalised).
pub const BELIEF_LIKELIHOOD: &str = "belief/likelihood";
/// The belief the episode planned from after the step.
pub const BELIEF_POSTERIOR: &str = "belief/posterior";
/// The entropy of that belief (bits) per step.
pub const BELIEF_ENTROPY: &str = "belief/entropy_bits";
/// The state names of the distribution bar charts, as text.
pub const STATE_NAMES: &str = "distribution/states";
/// D(observed ‖ predicted) per step.
pub const KL_DEVIATION: &str = "kl/deviation";
/// The plan in force, as Markdown.
pub const PLAN: &str = "plan";
/// Re-plan and other execution events.
pub const EVENTS: &str = "events";
/// The 2-D projection of the latent space: training latents, coloured by cluster.
pub const SPACE_TRAINING: &str = "latent_space/training";
/// Cluster centres in the projection.
pub const SPACE_CENTRES: &str = "latent_space/centres";
/// The current latent in the projection.
pub const SPACE_CURRENT: &str = "latent_space/current";
/// The path of the latents so far.
pub const SPACE_PATH: &str = "latent_space/path";
/// The audit's latents in the PCA plane, coloured by relation class.
pub const LATENTS_BY_CLASS: &str = "latents/by_class";
/// The same, coloured by GMM cluster.
pub const LATENTS_BY_CLUSTER: &str = "latents/by_cluster";
