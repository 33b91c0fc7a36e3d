//! Closed-loop execution (paper Algorithm 2; docs/design.md §5) and the pre-programmed
//! baseline, against the simulator library, with every step recorded.
//!
//! Ours: from s0, Approach (the one primitive s0 allows); ground the image; plan to the
//! goal (the *first plan*); execute its primitives one by one, grounding each
//! observation and comparing it with the plan's prediction by KL; re-plan when it
//! deviates or the plan is used up; stop at the goal, when no plan exists, or when the
//! step budget is spent. The baseline: Approach, Insert (and Disassemble for s2) at the
//! perceived position, with no look at the image.
//!
//! Metrics per episode: success (goal reached), first success (reached with the first
//! plan or policy, no re-plan), rectified success (reached after re-planning), rigorous
//! success (reached with no unnecessary primitive: each one what the expert would have
//! done in the true state it was taken in — Push only while blocked, Mate only while
//! misaligned and clear, Insert only while aligned and clear), strict rigorous success
//! (reached with as many primitives as the minimal sequence fixed after Approach:
//! Approach, Push if blocked after it, Mate if misaligned after it, Insert, and
//! Disassemble for s2), and whether the step budget ran out.

use serde::{Deserialize, Serialize};
use unbolt_run::Checked;
use unbolt_schemas::Primitive;
use unbolt_sim::Simulator;

use crate::cell::{Cell, CellFault, SimulatedCell};
use unbolt_symbols::{Familiarity, PlannerParams};

pub use unbolt_params::{ExecParams, Goal, LoopResponse};

use crate::AgentError;
use crate::episode::Episode;
use crate::grounding::Ground;

/// Who decides the primitives (declared with the tables, which store it by name).
pub use unbolt_schemas::Policy;

/// The true state after a step, for the record (never used to decide).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthRecord {
    /// Tool-to-bolt distance (mm).
    pub misalignment_mm: f64,
    /// Within the Insert tolerance.
    pub aligned: bool,
    /// An obstacle blocks.
    pub blocked: bool,
}

/// One executed primitive and what followed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// 1, 2, ….
    pub step: usize,
    /// The primitive executed.
    pub action: Primitive,
    /// Whether it was necessary in the true state it was taken in (what the expert would
    /// have done there); None where the cell's truth is not known.
    pub necessary: Option<bool>,
    /// "image", or the symbol observed.
    pub observed: String,
    /// The camera image (row-major RGB) when one was observed.
    #[serde(skip)]
    pub image: Option<unbolt_sim::RgbImage>,
    /// μ of the image.
    pub mu: Option<Vec<f32>>,
    /// How familiar the image was to the grounding: log p(μ) under the operators'
    /// mixture and whether it fell below the floor of the images they were learned
    /// from (ours, images only).
    #[serde(default)]
    pub familiarity: Option<Familiarity>,
    /// The observed distribution over states (PSG, or the one-hot symbol).
    pub observed_distribution: Vec<f64>,
    /// What the episode took the observation to be when it doubted some of the states
    /// (`execute.on_loop = "doubt"` or `"escalate"`): for an image grounded in a doubted
    /// state, the model's prediction (at the step of an escalation, the PSG over the
    /// states left); otherwise the PSG over the states it still trusts. None when it took
    /// the observation as it was.
    #[serde(default)]
    pub believed_distribution: Option<Vec<f64>>,
    /// The state the episode began to doubt at this step, if any.
    #[serde(default)]
    pub doubted: Option<usize>,
    /// The belief after this step (ours): the filter's prediction, the observation's
    /// likelihood and the belief planned from (`execute.belief`).
    #[serde(default)]
    pub belief: Option<BeliefRecord>,
    /// What the plan predicted for this step, if it came from a plan.
    pub predicted: Option<Vec<f64>>,
    /// The deviation of the observation by `plan.deviation_test` (nats): from the
    /// sequence's prediction, or from the policy branch it matched.
    pub kl_deviation: Option<f64>,
    /// Contingent mode: the state whose branch of the policy the observation matched.
    pub branch: Option<usize>,
    /// Whether a new plan was made after this step.
    pub replanned: bool,
    /// The plan in force after this step (what remains to execute).
    pub plan: Vec<Primitive>,
    /// Whether that plan met the goal test.
    pub plan_meets_goal: bool,
    /// Goal probability that plan predicts.
    pub plan_goal_probability: f64,
    /// The true state after the step, from the evaluator (None where the cell's truth
    /// is not known).
    pub truth: Option<TruthRecord>,
}

/// The belief's update at one step ([`unbolt_belief::Filter`]): in `last-image` mode the
/// belief is the observation itself, and the prediction and likelihood are what the
/// filter would have combined.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeliefRecord {
    /// The filter's prediction b·P^a after the primitive, over every state.
    pub prediction: Vec<f64>,
    /// The observation's likelihood over every state (normalised to sum to 1).
    pub likelihood: Vec<f64>,
    /// The belief the episode planned from after the step.
    pub posterior: Vec<f64>,
    /// Its entropy (bits): 0 when the episode was sure of the state.
    pub entropy_bits: f64,
}

/// A whole episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeTrace {
    /// The simulator's episode id.
    pub episode_id: String,
    /// Who decided.
    pub policy: Policy,
    /// The goal.
    pub goal: Goal,
    /// Every step.
    pub steps: Vec<StepRecord>,
    /// The goal was reached.
    pub success: bool,
    /// Reached with the first plan.
    pub first_success: bool,
    /// Reached after at least one re-plan.
    pub rectified_success: bool,
    /// Reached with no unnecessary primitive (each one what the expert would have done in
    /// the true state it was taken in).
    pub rigorous_success: bool,
    /// Reached with no more primitives than the minimal sequence fixed after Approach
    /// (the strict figure: a retry after a partial Push or a missed Mate fails it).
    pub strict_rigorous_success: bool,
    /// Primitives executed.
    pub actions: usize,
    /// Primitives that were not necessary in the true state they were taken in.
    pub unnecessary_actions: usize,
    /// The true minimal number of primitives.
    pub minimal_actions: usize,
    /// Re-plans.
    pub replans: usize,
    /// Plans that were below the goal threshold.
    pub below_threshold_plans: usize,
    /// The planner found nothing at some point (the episode stopped there).
    pub no_plan: bool,
    /// The step budget ran out before the goal.
    pub budget_exhausted: bool,
    /// Images grounded as unfamiliar (below the operators' familiarity floor).
    #[serde(default)]
    pub unfamiliar_images: usize,
    /// States the episode came to doubt the camera's reading of (`execute.on_loop`).
    #[serde(default)]
    pub doubted_states: usize,
}

impl EpisodeTrace {
    /// The primitives' letters in order, an unnecessary one in lower case (`APpMID`: the
    /// second Push was not needed).
    pub fn sequence(&self) -> String {
        self.steps
            .iter()
            .map(|s| s.action.marked_letter(s.necessary != Some(false)))
            .collect()
    }

    /// An episode with no step yet.
    pub(crate) fn new(episode_id: String, policy: Policy, goal: Goal) -> Self {
        Self {
            episode_id,
            policy,
            goal,
            steps: Vec::new(),
            success: false,
            first_success: false,
            rectified_success: false,
            rigorous_success: false,
            strict_rigorous_success: false,
            actions: 0,
            unnecessary_actions: 0,
            minimal_actions: 0,
            replans: 0,
            below_threshold_plans: 0,
            no_plan: false,
            budget_exhausted: false,
            unfamiliar_images: 0,
            doubted_states: 0,
        }
    }
}

/// The evaluator's part of a step just taken: whether its primitive was necessary in
/// the true state, the true state after it, and (after Approach) the minimal number of
/// primitives from there.
pub(crate) fn assess_step(trace: &mut EpisodeTrace, sim: &Simulator, necessary: bool, goal: Goal) {
    let t = sim.truth();
    if !necessary {
        trace.unnecessary_actions += 1;
    }
    if trace.actions == 1
        && trace
            .steps
            .first()
            .is_some_and(|s| s.action == Primitive::Approach)
    {
        trace.minimal_actions = 1
            + usize::from(t.blocked)
            + usize::from(!t.aligned)
            + 1
            + usize::from(goal == Goal::S2);
    }
    if let Some(step) = trace.steps.last_mut() {
        step.necessary = Some(necessary);
        step.truth = Some(TruthRecord {
            misalignment_mm: t.misalignment_mm,
            aligned: t.aligned,
            blocked: t.blocked,
        });
    }
}

/// Runs one episode with `policy` (the grounder is needed for `Ours`).
pub fn run_episode(
    sim: &mut Simulator,
    policy: Policy,
    grounder: Option<&dyn Ground>,
    exec: &Checked<ExecParams>,
    planner: &Checked<PlannerParams>,
) -> Result<EpisodeTrace, AgentError> {
    let mut episode = Episode::new(
        sim.info().episode_id.clone(),
        policy,
        grounder,
        exec,
        planner,
    )?;
    while episode.trace.actions < exec.step_budget {
        let Some(action) = episode.next_action() else {
            break;
        };
        // The agent acts through a cell that shows it observations only; the truth is
        // read here, apart, for the metrics.
        let necessary = sim.expert_action() == action;
        let reached = episode.step(&mut SimulatedCell::new(sim), action)?;
        assess_step(&mut episode.trace, sim, necessary, exec.goal);
        if episode_over(&mut episode.trace, reached) {
            break;
        }
    }
    Ok(finish(episode.trace, exec.step_budget))
}

/// An episode run in a cell whose truth is not known (a robot over ROS 2): its trace,
/// and the fault that ended it early, if one did.
#[derive(Debug, Clone)]
pub struct CellRun {
    /// The steps taken (the truth's fields stay empty: `necessary`, `truth`,
    /// `unnecessary_actions` and `minimal_actions`).
    pub trace: EpisodeTrace,
    /// What ended the episode before it reached the goal or gave up, if anything did.
    pub fault: Option<CellFault>,
}

/// Runs one episode `episode_id` with `policy` in `cell`, as [`run_episode`] runs it in
/// the simulator, calling `on_step` after each step with the step and the primitive
/// the episode will run next (None when it stops). A fault of the cell ends the
/// episode, with the steps before it kept.
pub fn run_in_cell(
    cell: &mut dyn Cell,
    episode_id: String,
    policy: Policy,
    grounder: Option<&dyn Ground>,
    exec: &Checked<ExecParams>,
    planner: &Checked<PlannerParams>,
    on_step: &mut dyn FnMut(&StepRecord, Option<Primitive>),
) -> Result<CellRun, AgentError> {
    let mut episode = Episode::new(episode_id, policy, grounder, exec, planner)?;
    let mut next = episode.next_action();
    let mut fault = None;
    while let Some(action) = next
        && episode.trace.actions < exec.step_budget
    {
        let reached = match episode.step(cell, action) {
            Ok(reached) => reached,
            Err(AgentError::Cell(f)) => {
                fault = Some(f);
                break;
            }
            Err(e) => return Err(e),
        };
        let over = episode_over(&mut episode.trace, reached);
        next = if over || episode.trace.actions >= exec.step_budget {
            None
        } else {
            episode.next_action()
        };
        if let Some(step) = episode.trace.steps.last() {
            on_step(step, next);
        }
    }
    Ok(CellRun {
        trace: finish(episode.trace, exec.step_budget),
        fault,
    })
}

/// Whether the step just taken ends the episode: the goal was observed (a success) or
/// no plan was left.
fn episode_over(trace: &mut EpisodeTrace, reached: bool) -> bool {
    if reached {
        trace.success = true;
    }
    reached || trace.no_plan
}

/// The episode's outcome flags from its steps.
pub(crate) fn finish(mut trace: EpisodeTrace, step_budget: usize) -> EpisodeTrace {
    trace.first_success = trace.success && trace.replans == 0;
    trace.rectified_success = trace.success && trace.replans > 0;
    trace.rigorous_success = trace.success && trace.unnecessary_actions == 0;
    trace.strict_rigorous_success = trace.success && trace.actions <= trace.minimal_actions;
    trace.budget_exhausted = !trace.success && !trace.no_plan && trace.actions >= step_budget;
    trace
}

#[cfg(test)]
#[path = "execute_tests.rs"]
mod tests;
