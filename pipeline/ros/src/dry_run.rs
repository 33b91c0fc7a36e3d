//! `unbolt agent --dry-run`: for a first run next to a real robot. The agent watches
//! the camera, grounds the newest image, plans from it as `unbolt plan` does, and
//! publishes the `Belief` with the primitive it would run, without ever calling the
//! cell's service or sending a goal.

use std::sync::atomic::{AtomicBool, Ordering};

use serde::Serialize;
use unbolt_agent::{FaultKind, Ground};
use unbolt_schemas::{BeliefMsg, Primitive, TimeMsg};
use unbolt_sim::RgbImage;
use unbolt_symbols::{PlanOutcome, argmax, plan};

use crate::agent::{AgentOptions, Monitor, agent_node, publish};
use crate::remote::Link;
use crate::{RosError, clock};

/// One image the dry run looked at.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DryDecision {
    /// The image's stamp (ns since the Unix epoch).
    pub stamp_ns: u64,
    /// The state it was most probably in.
    pub state: String,
    /// The plan from it (a policy: its first primitive).
    pub plan: Vec<String>,
    /// The primitive the agent would run; None when no plan is needed or found.
    pub next_primitive: Option<String>,
}

/// What the dry run saw.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DrySummary {
    /// Every image decided on, in order.
    pub decisions: Vec<DryDecision>,
    /// Waits in which no image came (`ros.camera_timeout_s` each).
    pub silent_waits: usize,
}

/// Decides on `images` camera images (0: until `stop` is set).
pub fn run_dry(
    options: &AgentOptions,
    grounder: &dyn Ground,
    images: u64,
    stop: &AtomicBool,
) -> Result<DrySummary, RosError> {
    let (_context, names, mut node) = agent_node(options)?;
    let link = Link::new(&mut node, names.clone(), options.ros.clone())?;
    let monitor = Monitor::new(&mut node, &names)?;
    let mut summary = DrySummary {
        decisions: Vec::new(),
        silent_waits: 0,
    };
    while (images == 0 || (summary.decisions.len() as u64) < images)
        && !stop.load(Ordering::Relaxed)
    {
        let (image, stamp) = match link.newest_image(stop) {
            Ok(seen) => seen,
            Err(f) if f.kind == FaultKind::Interrupted => break,
            Err(f) => {
                summary.silent_waits += usize::from(f.kind == FaultKind::CameraSilent);
                tracing::warn!("{f}");
                continue;
            }
        };
        let step = summary.decisions.len() as u32 + 1;
        let (belief, decision) = decide(options, grounder, &image, stamp, step)?;
        publish(&monitor.belief, belief, "belief");
        tracing::info!(
            state = %decision.state,
            next = decision.next_primitive.as_deref().unwrap_or("none"),
            "dry run: would run"
        );
        summary.decisions.push(decision);
    }
    Ok(summary)
}

/// What the agent would do from `image`: the Belief it publishes and the decision.
fn decide(
    options: &AgentOptions,
    grounder: &dyn Ground,
    image: &RgbImage,
    stamp: TimeMsg,
    step: u32,
) -> Result<(BeliefMsg, DryDecision), RosError> {
    let ops = grounder.operators();
    let states = ops.state_names().to_vec();
    let space = ops.space();
    let goal = space.one_hot(space.symbol(options.exec.goal.symbol()));
    let grounding = grounder.ground(image)?;
    let distribution = grounding.distribution.view();
    let outcome = plan(
        distribution,
        goal.view(),
        &ops.transitions(),
        space.bottom(),
        &options.planner,
    )
    .map_err(unbolt_agent::AgentError::from)?;
    let (plan_left, goal_probability) = planned(&outcome);
    let plan_names: Vec<String> = plan_left.iter().map(|p| p.name().to_owned()).collect();
    let next = plan_left.first().map(|p| p.name().to_owned());
    let belief = BeliefMsg {
        stamp: clock::now(),
        episode_id: "dry-run".into(),
        step,
        primitive: String::new(),
        observed: "image".into(),
        states: states.clone(),
        prediction: Vec::new(),
        likelihood: Vec::new(),
        posterior: distribution.to_vec(),
        entropy_bits: unbolt_belief::entropy_bits(distribution),
        log_density: grounding.familiarity.log_likelihood,
        unfamiliar: grounding.familiarity.unfamiliar,
        replanned: true,
        plan: plan_names.clone(),
        plan_goal_probability: goal_probability,
        next_primitive: next.clone().unwrap_or_default(),
    };
    let decision = DryDecision {
        stamp_ns: stamp.to_nanos(),
        state: states
            .get(argmax(distribution))
            .cloned()
            .unwrap_or_default(),
        plan: plan_names,
        next_primitive: next,
    };
    Ok((belief, decision))
}

/// The primitives a plan leaves (a policy: its first decision) and its goal probability.
fn planned(outcome: &PlanOutcome) -> (Vec<Primitive>, f64) {
    match outcome {
        PlanOutcome::Plan(p) => (p.actions.clone(), p.goal_probability),
        PlanOutcome::Policy(c) => (
            c.root.iter().map(|d| d.action).collect(),
            c.goal_probability,
        ),
        PlanOutcome::NoPlan { .. } => (Vec::new(), 0.0),
    }
}
