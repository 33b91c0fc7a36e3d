//! `unbolt agent`: Algorithm 2 against a cell over ROS 2. For each episode it asks the
//! cell to start one (`StartEpisode`), then runs the episode as `execute` does
//! (`unbolt_agent::run_in_cell`: ground, update the belief, plan and re-plan), each
//! primitive a `RunPrimitive` goal, each observation the first camera image stamped
//! after the primitive (or the reading its result carries); after every step it
//! publishes what it believes and plans (`Belief`), and the episode's start, primitives,
//! readings and end on the demonstration topics. A fault of the cell ends the episode
//! with its reason and the agent goes on with the next one.

use std::ops::Range;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use ros2_client::{Context, Node, NodeName, NodeOptions, Publisher};
use serde::Serialize;
use unbolt_agent::{CellRun, EpisodeTrace, ExecParams, Ground, Policy, StepRecord, run_in_cell};
use unbolt_params::RosParams;
use unbolt_run::Checked;
use unbolt_schemas::{
    ActionPrimitiveMsg, BeliefMsg, EpisodeEndMsg, EpisodeStartMsg, MessageType, Primitive, Symbol,
    SymbolicReadingMsg, TimeMsg, Topics,
};
use unbolt_symbols::PlannerParams;

use crate::bag::LiveBag;
use crate::interface::{Names, message_type, reliable_qos};
use crate::remote::{Link, RemoteCell, StepTiming};
use crate::{RosError, clock};

/// What the agent runs.
pub struct AgentOptions {
    /// How it meets the cell.
    pub ros: Checked<RosParams>,
    /// The demonstration topics it publishes on (and the camera's).
    pub topics: Topics,
    /// The episode indices it asks the cell for, in order.
    pub episodes: Range<u64>,
    /// Ours, or the pre-programmed baseline.
    pub policy: Policy,
    /// How episodes run.
    pub exec: Checked<ExecParams>,
    /// How ours plans.
    pub planner: Checked<PlannerParams>,
    /// Where to write the bag of the run, if anywhere.
    pub bag: Option<PathBuf>,
}

/// One episode as the agent ran it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeOutcome {
    /// The index asked for.
    pub index: u64,
    /// The cell's id of it.
    pub episode_id: String,
    /// Its condition: the requested static type (AI, API, AMI, APMI), else the
    /// scenario and σ the cell reported (`obstacle σ=10`), else the scenario's name.
    pub condition: String,
    /// The primitives' initials, e.g. AMPI.
    pub sequence: String,
    /// The goal was observed.
    pub success: bool,
    /// With the first plan.
    pub first_success: bool,
    /// Primitives run.
    pub actions: usize,
    /// Plans made after the first.
    pub replans: usize,
    /// Per image grounded, in order, the first 16 hex digits of the BLAKE3 hash of its
    /// pixels: which images the episode saw.
    pub images: Vec<String>,
    /// What ended it early (`FaultKind::name`), if anything did.
    pub fault: Option<String>,
    /// The fault in words.
    pub reason: Option<String>,
}

/// Latencies over the run's steps (milliseconds).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Latency {
    /// How many steps were measured.
    pub steps: usize,
    /// Median.
    pub p50_ms: f64,
    /// 99th percentile.
    pub p99_ms: f64,
    /// Largest.
    pub max_ms: f64,
}

impl Latency {
    fn of(mut ms: Vec<f64>) -> Self {
        if ms.is_empty() {
            return Self::default();
        }
        ms.sort_by(f64::total_cmp);
        let at = |q: f64| ms[((q * ms.len() as f64).ceil() as usize).clamp(1, ms.len()) - 1];
        Self {
            steps: ms.len(),
            p50_ms: at(0.5),
            p99_ms: at(0.99),
            max_ms: ms[ms.len() - 1],
        }
    }
}

/// Success rates of one condition (%), each with its Wilson 95 % interval.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConditionRates {
    /// The condition ("all" for every episode).
    pub condition: String,
    /// Episodes.
    pub episodes: usize,
    /// Reached with the first plan.
    pub first: f64,
    /// Reached after planning again.
    pub rectified: f64,
    /// Reached.
    pub overall: f64,
    /// The intervals of first, rectified and overall.
    pub wilson_95: [[f64; 2]; 3],
}

impl ConditionRates {
    fn of(condition: &str, outcomes: &[&EpisodeOutcome]) -> Self {
        let n = outcomes.len();
        let count = |f: &dyn Fn(&EpisodeOutcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
        let (first, overall) = (count(&|o| o.first_success), count(&|o| o.success));
        let rectified = overall - first;
        let pct = |k: usize| {
            if n == 0 {
                0.0
            } else {
                100.0 * k as f64 / n as f64
            }
        };
        Self {
            condition: condition.to_owned(),
            episodes: n,
            first: pct(first),
            rectified: pct(rectified),
            overall: pct(overall),
            wilson_95: [first, rectified, overall].map(|k| unbolt_schemas::wilson_95(k, n)),
        }
    }

    /// Per condition in order of first appearance, then "all".
    fn table(outcomes: &[EpisodeOutcome]) -> Vec<Self> {
        let mut names: Vec<&str> = Vec::new();
        for o in outcomes {
            if !names.contains(&o.condition.as_str()) {
                names.push(&o.condition);
            }
        }
        let mut rows: Vec<Self> = names
            .iter()
            .map(|c| {
                let of: Vec<&EpisodeOutcome> =
                    outcomes.iter().filter(|o| o.condition == *c).collect();
                Self::of(c, &of)
            })
            .collect();
        rows.push(Self::of("all", &outcomes.iter().collect::<Vec<_>>()));
        rows
    }
}

/// What the run did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentSummary {
    /// Episodes run.
    pub episodes: usize,
    /// Of those, reached the goal.
    pub successes: usize,
    /// Of those, ended by a fault of the cell.
    pub faults: usize,
    /// The agent was stopped (Ctrl-C) before it ran every episode.
    pub interrupted: bool,
    /// Image received → next goal sent: grounding, belief and planning.
    pub decide: Latency,
    /// Goal sent → what followed received: DDS and the cell's work.
    pub round_trip: Latency,
    /// The bag written, if any.
    pub bag: Option<PathBuf>,
    /// Per condition (and "all" last): first, rectified and overall success, as the
    /// static experiment reports them (without the rates that need the simulator's truth).
    pub conditions: Vec<ConditionRates>,
    /// Every episode.
    pub outcomes: Vec<EpisodeOutcome>,
}

/// The agent's publishers.
pub(crate) struct Monitor {
    /// `Belief`.
    pub belief: Publisher<BeliefMsg>,
    start: Publisher<EpisodeStartMsg>,
    end: Publisher<EpisodeEndMsg>,
    action: Publisher<ActionPrimitiveMsg>,
    symbol: Publisher<SymbolicReadingMsg>,
}

fn publisher<T: Serialize>(
    node: &mut Node,
    name: &ros2_client::Name,
    ty: MessageType,
) -> Result<Publisher<T>, RosError> {
    let what = || format!("the topic {name}");
    let topic = node
        .create_topic(name, message_type(ty.name), &reliable_qos(100))
        .map_err(|e| RosError::dds(what(), e))?;
    node.create_publisher(&topic, None)
        .map_err(|e| RosError::dds(what(), e))
}

impl Monitor {
    pub(crate) fn new(node: &mut Node, names: &Names) -> Result<Self, RosError> {
        Ok(Self {
            belief: publisher(node, &names.belief, MessageType::BELIEF)?,
            start: publisher(node, &names.episode_start, MessageType::EPISODE_START)?,
            end: publisher(node, &names.episode_end, MessageType::EPISODE_END)?,
            action: publisher(node, &names.action, MessageType::ACTION_PRIMITIVE)?,
            symbol: publisher(node, &names.symbol, MessageType::SYMBOLIC_READING)?,
        })
    }
}

/// Publishes `msg`; monitoring is best kept going, so a failure is logged only.
pub(crate) fn publish<T: Serialize>(publisher: &Publisher<T>, msg: T, topic: &str) {
    if let Err(e) = publisher.publish(msg) {
        tracing::warn!(topic, "publishing failed: {e}");
    }
}

/// The agent's context, names and node.
pub(crate) fn agent_node(options: &AgentOptions) -> Result<(Context, Names, Node), RosError> {
    let context = crate::open_context(&options.ros)?;
    let names = Names::new(&options.ros, &options.topics)
        .map_err(|e| RosError::dds("the interface's names", e))?;
    let node = context
        .new_node(
            NodeName::new(&options.ros.namespace, "agent")
                .map_err(|e| RosError::dds("the agent's node name", e))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(|e| RosError::dds("creating the agent's node", e))?;
    Ok((context, names, node))
}

/// Runs the episodes of `options` against the cell, grounding with `grounder`;
/// `on_episode` sees each trace (the Rerun recording). Stops between steps when `stop`
/// is set, writing the bag with everything so far.
pub fn run_agent(
    options: &AgentOptions,
    grounder: &dyn Ground,
    stop: &AtomicBool,
    on_episode: &mut dyn FnMut(&EpisodeTrace) -> Result<(), RosError>,
) -> Result<AgentSummary, RosError> {
    let (_context, names, mut node) = agent_node(options)?;
    let spinner = node
        .spinner()
        .map_err(|e| RosError::dds("the agent's spinner", e))?;
    std::thread::spawn(move || {
        if let Err(e) = smol::block_on(spinner.spin()) {
            tracing::warn!("the agent's spinner stopped: {e}");
        }
    });
    let link = Link::new(&mut node, names.clone(), options.ros.clone())?;
    let monitor = Monitor::new(&mut node, &names)?;
    link.wait_for_cell(&node)?;
    tracing::info!(domain = options.ros.domain_id, "cell found");
    let mut bag = match &options.bag {
        Some(path) => Some(LiveBag::new(
            path,
            &options.topics,
            &names.belief.to_string(),
        )?),
        None => None,
    };
    let states = grounder.operators().state_names().to_vec();
    let mut run = Run::default();
    for index in options.episodes.clone() {
        if stop.load(Ordering::Relaxed) {
            run.interrupted = true;
            break;
        }
        let Some(start) = link.start_episode(index, stop)? else {
            run.interrupted = true;
            break;
        };
        let start = start.start;
        publish(&monitor.start, start.clone(), "episode_start");
        let mut cell = RemoteCell {
            link: &link,
            episode_id: start.episode_id.clone(),
            stop,
            step: 0,
            timing: Vec::new(),
            last_image: None,
        };
        let mut beliefs = Vec::new();
        let episode = run_in_cell(
            &mut cell,
            start.episode_id.clone(),
            options.policy,
            Some(grounder),
            &options.exec,
            &options.planner,
            &mut |step, next| {
                let msg = belief_msg(&start.episode_id, step, next, &states);
                publish(&monitor.belief, msg.clone(), "belief");
                beliefs.push(msg);
            },
        )?;
        let end = end_msg(&start.episode_id, &episode, options.exec.goal.symbol());
        publish(&monitor.end, end.clone(), "episode_end");
        if let Some(bag) = &mut bag {
            record(bag, &start, &episode.trace, &cell.timing, &beliefs, &end)?;
        }
        publish_steps(&monitor, &start.episode_id, &episode.trace, &cell.timing);
        on_episode(&episode.trace)?;
        run.add(index, &start, &episode, &cell.timing);
        if matches!(&episode.fault, Some(f) if f.kind == unbolt_agent::FaultKind::Interrupted) {
            run.interrupted = true;
            break;
        }
    }
    let bag = bag.map(LiveBag::finish).transpose()?;
    Ok(run.summary(bag))
}

/// The run so far.
#[derive(Default)]
struct Run {
    outcomes: Vec<EpisodeOutcome>,
    decide_ms: Vec<f64>,
    round_trip_ms: Vec<f64>,
    interrupted: bool,
}

impl Run {
    fn add(
        &mut self,
        index: u64,
        start: &EpisodeStartMsg,
        episode: &CellRun,
        timing: &[StepTiming],
    ) {
        let id = start.episode_id.as_str();
        let ms = |a: Instant, b: Instant| b.saturating_duration_since(a).as_secs_f64() * 1e3;
        for t in timing {
            if let Some(received) = t.image_received {
                self.decide_ms.push(ms(received, t.goal_sent));
            }
            if let Some(observed) = t.observed {
                self.round_trip_ms.push(ms(t.goal_sent, observed));
            }
        }
        let trace = &episode.trace;
        self.outcomes.push(EpisodeOutcome {
            index,
            episode_id: id.to_owned(),
            condition: condition(start),
            sequence: trace.sequence(),
            success: trace.success,
            first_success: trace.first_success,
            actions: trace.actions,
            replans: trace.replans,
            images: trace
                .steps
                .iter()
                .filter_map(|s| s.image.as_ref())
                .map(|i| blake3::hash(&i.data).to_hex()[..16].to_owned())
                .collect(),
            fault: episode.fault.as_ref().map(|f| f.kind.name().to_owned()),
            reason: episode.fault.as_ref().map(|f| f.reason.clone()),
        });
        tracing::info!(
            episode = id,
            sequence = %trace.sequence(),
            success = trace.success,
            fault = episode.fault.as_ref().map(ToString::to_string),
            "episode ended"
        );
    }

    fn summary(self, bag: Option<PathBuf>) -> AgentSummary {
        AgentSummary {
            episodes: self.outcomes.len(),
            successes: self.outcomes.iter().filter(|o| o.success).count(),
            faults: self.outcomes.iter().filter(|o| o.fault.is_some()).count(),
            interrupted: self.interrupted,
            decide: Latency::of(self.decide_ms),
            round_trip: Latency::of(self.round_trip_ms),
            bag,
            conditions: ConditionRates::table(&self.outcomes),
            outcomes: self.outcomes,
        }
    }
}

/// An episode's condition, from what the cell said when it started it.
fn condition(start: &EpisodeStartMsg) -> String {
    if !start.requested_type.is_empty() {
        start.requested_type.clone()
    } else if start.sigma_mm > 0.0 {
        format!("{} σ={}", start.scenario, start.sigma_mm)
    } else {
        start.scenario.clone()
    }
}

/// The Belief message of `step`.
fn belief_msg(
    episode_id: &str,
    step: &StepRecord,
    next: Option<Primitive>,
    states: &[String],
) -> BeliefMsg {
    let (prediction, likelihood, posterior, entropy_bits) = match &step.belief {
        Some(b) => (
            b.prediction.clone(),
            b.likelihood.clone(),
            b.posterior.clone(),
            b.entropy_bits,
        ),
        None => {
            let p = step
                .believed_distribution
                .clone()
                .unwrap_or_else(|| step.observed_distribution.clone());
            let h = unbolt_belief::entropy_bits(ndarray::ArrayView1::from(&p));
            (Vec::new(), Vec::new(), p, h)
        }
    };
    BeliefMsg {
        stamp: clock::now(),
        episode_id: episode_id.to_owned(),
        step: step.step as u32,
        primitive: step.action.name().to_owned(),
        observed: step.observed.clone(),
        states: states.to_vec(),
        prediction,
        likelihood,
        posterior,
        entropy_bits,
        log_density: step.familiarity.map_or(0.0, |f| f.log_likelihood),
        unfamiliar: step.familiarity.is_some_and(|f| f.unfamiliar),
        replanned: step.replanned,
        plan: step.plan.iter().map(|p| p.name().to_owned()).collect(),
        plan_goal_probability: step.plan_goal_probability,
        next_primitive: next.map(|p| p.name().to_owned()).unwrap_or_default(),
    }
}

/// The EpisodeEnd message of an episode.
fn end_msg(episode_id: &str, episode: &CellRun, goal: Symbol) -> EpisodeEndMsg {
    let trace = &episode.trace;
    let final_symbol = if trace.success {
        goal
    } else {
        trace
            .steps
            .iter()
            .rev()
            .find_map(|s| s.observed.parse::<Symbol>().ok())
            .unwrap_or(Symbol::S0)
    };
    EpisodeEndMsg {
        stamp: clock::now(),
        episode_id: episode_id.to_owned(),
        sequence_type: trace.sequence(),
        num_actions: trace.actions as u32,
        final_symbol: final_symbol.name().to_owned(),
    }
}

/// The primitives and readings of an episode on the demonstration topics.
fn publish_steps(monitor: &Monitor, id: &str, trace: &EpisodeTrace, timing: &[StepTiming]) {
    for (step, t) in trace.steps.iter().zip(timing) {
        publish(
            &monitor.action,
            action_msg(id, step, t.goal_stamp),
            "action",
        );
        if let (Some(symbol), Some(stamp)) =
            (step.observed.parse::<Symbol>().ok(), t.observed_stamp)
        {
            publish(
                &monitor.symbol,
                symbol_msg(id, step.step as u32, symbol, stamp),
                "symbol",
            );
        }
    }
}

fn action_msg(id: &str, step: &StepRecord, stamp: TimeMsg) -> ActionPrimitiveMsg {
    ActionPrimitiveMsg {
        stamp,
        episode_id: id.to_owned(),
        step: step.step as u32,
        primitive: step.action.name().to_owned(),
    }
}

fn symbol_msg(id: &str, step: u32, symbol: Symbol, stamp: TimeMsg) -> SymbolicReadingMsg {
    SymbolicReadingMsg {
        stamp,
        episode_id: id.to_owned(),
        step,
        symbol: symbol.name().to_owned(),
    }
}

/// Writes an episode into the bag as a demonstration log has it: its start, the s0
/// reading, each primitive with what followed and the belief after it, its end.
fn record(
    bag: &mut LiveBag,
    start: &EpisodeStartMsg,
    trace: &EpisodeTrace,
    timing: &[StepTiming],
    beliefs: &[BeliefMsg],
    end: &EpisodeEndMsg,
) -> Result<(), RosError> {
    let id = start.episode_id.as_str();
    bag.start(start)?;
    bag.symbol(&symbol_msg(id, 0, Symbol::S0, start.stamp))?;
    for ((step, t), belief) in trace.steps.iter().zip(timing).zip(beliefs) {
        bag.action(&action_msg(id, step, t.goal_stamp))?;
        let stamp = t.observed_stamp.unwrap_or(t.goal_stamp);
        match (&step.image, step.observed.parse::<Symbol>().ok()) {
            (Some(image), _) => bag.image(image, stamp)?,
            (None, Some(symbol)) => bag.symbol(&symbol_msg(id, step.step as u32, symbol, stamp))?,
            (None, None) => {}
        }
        bag.belief(belief)?;
    }
    bag.end(end)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let l = Latency::of((1..=100).map(f64::from).collect());
        assert_eq!(
            (l.steps, l.p50_ms, l.p99_ms, l.max_ms),
            (100, 50.0, 99.0, 100.0)
        );
        let one = Latency::of(vec![3.0]);
        assert_eq!((one.p50_ms, one.p99_ms), (3.0, 3.0));
        assert_eq!(Latency::of(Vec::new()), Latency::default());
    }
}
