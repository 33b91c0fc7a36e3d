//! What each experiment runs: its conditions (simulator parameters, episode indices,
//! the label of their rows, the policies, the operators), and running them into rows of
//! the episodes table in a fixed order (condition, episode, policy), every episode
//! seeded by `evaluate.seed` and its index.

use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};
use unbolt_params::ExecParams;
use unbolt_run::layout::{self, Artifact};
use unbolt_run::{Check, Checked, ParamError};
use unbolt_schemas::{EvalEpisodeRow, PerStep};
use unbolt_sim::{ScenarioKind, SimParams, Simulator};
use unbolt_symbols::{Operators, PlannerParams, operators_for_k};

use super::{EvalConfig, EvaluateStage, TraceHook, sim_param_error};
use crate::AgentError;
use crate::execute::{EpisodeTrace, Policy, run_episode};
use crate::grounding::Grounder;
use crate::imitation::{Imitator, run_imitation_episode};

/// The experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Experiment {
    /// Table 2.
    Static,
    /// Fig. 5b.
    KSweep,
    /// Fig. 4.
    Dynamic,
}

impl Experiment {
    /// Its name (and directory under eval/).
    pub fn name(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::KSweep => "k-sweep",
            Self::Dynamic => "dynamic",
        }
    }

    /// Its directory under eval/, the evaluate stage's output.
    pub fn artifact(self) -> Artifact {
        let path = match self {
            Self::Static => "eval/static",
            Self::KSweep => "eval/k-sweep",
            Self::Dynamic => "eval/dynamic",
        };
        Artifact::new(layout::stage::EVALUATE, path)
    }
}

#[cfg(test)]
#[test]
fn an_experiments_directory_is_named_after_it_under_eval() {
    for e in [Experiment::Static, Experiment::KSweep, Experiment::Dynamic] {
        assert_eq!(e.artifact().rel(), layout::EVAL.join(e.name()));
    }
}

/// Both policies, ours first.
const BOTH: &[Policy] = &[Policy::Ours, Policy::Baseline];
/// Those and the behaviour-cloning policy (`evaluate.imitation`).
const WITH_IMITATION: &[Policy] = &[Policy::Ours, Policy::Baseline, Policy::Imitation];
/// Ours alone.
const OURS: &[Policy] = &[Policy::Ours];

/// The condition column of a condition's rows.
#[derive(Debug, Clone, PartialEq)]
pub enum Label {
    /// Each episode's requested static type (AI, …; empty when none).
    RequestedType,
    /// This text.
    Fixed(String),
}

/// The operators a condition plans with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OperatorsFor {
    /// The run's (operators/operators.json).
    Run,
    /// Learned again for this k from the run's latents.
    K(usize),
}

/// One set of episodes of an experiment.
#[derive(Debug, Clone)]
pub struct Condition {
    /// The simulator's parameters.
    pub sim: Checked<SimParams>,
    /// How episodes are executed.
    pub execute: Checked<ExecParams>,
    /// How ours plans.
    pub plan: Checked<PlannerParams>,
    /// The episode indices (with `evaluate.seed`, what each episode is).
    pub episodes: Range<u64>,
    /// The rows' condition.
    pub label: Label,
    /// The policies run on every episode, in this order.
    pub policies: &'static [Policy],
    /// The operators ours plans with.
    pub operators: OperatorsFor,
}

impl EvalConfig {
    /// The configured simulator with the scenario `kind` (static: types drawn with
    /// sim.scenario.static_mix).
    fn sim_for(&self, kind: ScenarioKind) -> SimParams {
        let mut sim = self.sim.clone();
        sim.scenario.kind = kind;
        if kind == ScenarioKind::Static {
            sim.scenario.static_type = None;
        }
        sim
    }

    /// What the experiment runs, in order, with every condition's parameters checked
    /// (the error names the key).
    pub fn conditions(&self) -> Result<Vec<Condition>, ParamError> {
        let execute = self.execute.checked()?;
        let plan = self
            .plan
            .checked()
            .map_err(|e| e.into_param_error("plan"))?;
        let condition = |sim: SimParams, episodes, label, policies, operators| {
            Ok(Condition {
                sim: sim.checked().map_err(sim_param_error)?,
                execute: execute.clone(),
                plan: plan.clone(),
                episodes,
                label,
                policies,
                operators,
            })
        };
        let e = &self.evaluate;
        let compared = if e.imitation { WITH_IMITATION } else { BOTH };
        let static_condition = |n: usize, policies, operators| {
            condition(
                self.sim_for(ScenarioKind::Static),
                0..n as u64,
                Label::RequestedType,
                policies,
                operators,
            )
        };
        match self.experiment {
            Experiment::Static => Ok(vec![static_condition(
                e.static_episodes,
                compared,
                OperatorsFor::Run,
            )?]),
            Experiment::KSweep => e
                .k_sweep
                .iter()
                .map(|k| static_condition(e.k_sweep_episodes, OURS, OperatorsFor::K(*k)))
                .collect(),
            Experiment::Dynamic => {
                let bolt_shift = e
                    .bolt_shift_sigmas_mm
                    .iter()
                    .map(|s| (ScenarioKind::BoltShift, *s));
                let obstacle = e
                    .obstacle_sigmas_mm
                    .iter()
                    .map(|s| (ScenarioKind::Obstacle, *s));
                let n = e.dynamic_episodes as u64;
                (0u64..)
                    .zip(bolt_shift.chain(obstacle))
                    .map(|(i, (kind, sigma))| {
                        let mut sim = self.sim_for(kind);
                        sim.scenario.sigma_mm = sigma;
                        condition(
                            sim,
                            i * n..(i + 1) * n,
                            Label::Fixed(format!("{sigma}")),
                            compared,
                            OperatorsFor::Run,
                        )
                    })
                    .collect()
            }
        }
    }
}

/// Shard `shard`'s part of `conditions`: a contiguous part of their episode indices in
/// the experiment's order (condition, then episode), so the shards' rows joined in shard
/// order are the rows of one run.
pub(super) fn shard_of(
    conditions: Vec<Condition>,
    shard: unbolt_run::Shard,
) -> Result<Vec<Condition>, unbolt_run::ParamError> {
    let total: u64 = conditions
        .iter()
        .map(|c| c.episodes.end - c.episodes.start)
        .sum();
    unbolt_run::ensure(u64::from(shard.count) <= total, "--shard", || {
        format!(
            "{} shards, but the experiment has only {total} episodes",
            shard.count
        )
    })?;
    let part = shard.range(total);
    let mut at = 0;
    let mut mine = Vec::new();
    for mut condition in conditions {
        let len = condition.episodes.end - condition.episodes.start;
        let (from, to) = (part.start.max(at), part.end.min(at + len));
        if from < to {
            let first = condition.episodes.start;
            condition.episodes = first + (from - at)..first + (to - at);
            mine.push(condition);
        }
        at += len;
    }
    Ok(mine)
}

/// The episodes table's row of one episode.
fn row(
    experiment: Experiment,
    trace: &EpisodeTrace,
    sim: &Simulator,
    condition: String,
    k: usize,
) -> EvalEpisodeRow {
    let info = sim.info();
    EvalEpisodeRow {
        experiment: experiment.name().into(),
        policy: trace.policy,
        scenario: info.scenario.name().into(),
        condition,
        sigma_mm: info.sigma_mm,
        k: k as u32,
        episode_id: trace.episode_id.clone(),
        success: trace.success,
        first_success: trace.first_success,
        rectified_success: trace.rectified_success,
        rigorous_success: trace.rigorous_success,
        strict_rigorous_success: trace.strict_rigorous_success,
        actions: trace.actions as u32,
        sequence: trace.sequence(),
        unnecessary_actions: trace.unnecessary_actions as u32,
        minimal_actions: trace.minimal_actions as u32,
        replans: trace.replans as u32,
        below_threshold_plans: trace.below_threshold_plans as u32,
        budget_exhausted: trace.budget_exhausted,
        unfamiliar_images: trace.unfamiliar_images as u32,
        doubted_states: trace.doubted_states as u32,
        belief_entropy_bits: belief_entropy_per_step(trace),
        no_plan: trace.no_plan,
    }
}

impl EvaluateStage<'_> {
    /// Runs every condition: for each, every episode under each of its policies.
    pub(super) fn run_conditions(
        &self,
        conditions: &[Condition],
    ) -> Result<Vec<EvalEpisodeRow>, AgentError> {
        let total: u64 = conditions
            .iter()
            .map(|c| c.episodes.end - c.episodes.start)
            .sum();
        self.progress.set_length(total);
        // One libtorch thread per worker, one worker included: inference on one 64×64
        // image gains nothing from more, and idle OpenMP threads spin on the cores the
        // other workers (or shards run side by side) need.
        let threads = tch::get_num_threads();
        tch::set_num_threads(1);
        let rows = if self.jobs > 1 && self.on_trace.is_none() {
            self.run_in_parallel(conditions)
        } else {
            self.run_in_sequence(conditions)
        };
        tch::set_num_threads(threads);
        rows
    }

    fn run_in_sequence(&self, conditions: &[Condition]) -> Result<Vec<EvalEpisodeRow>, AgentError> {
        let mut grounder =
            Grounder::load(self.run, self.device)?.with_views(self.params.execute.views);
        let imitator = imitator_for(self.run, self.device, conditions)?;
        let mut rows = Vec::new();
        // The grounder starts with the run's operators; those of a k are learned again
        // for every condition that asks for them.
        let mut current = OperatorsFor::Run;
        for condition in conditions {
            let wanted = condition.operators;
            if matches!(wanted, OperatorsFor::K(_)) || wanted != current {
                grounder.set_operators(self.operators(wanted)?)?;
                current = wanted;
            }
            for index in condition.episodes.clone() {
                for &policy in condition.policies {
                    let policies = Policies {
                        grounder: &grounder,
                        imitator: imitator.as_ref(),
                    };
                    rows.push(self.episode(condition, index, policy, policies)?);
                }
                self.progress.inc(1);
            }
        }
        Ok(rows)
    }

    /// [`Self::run_conditions`] on `jobs` workers: the (condition, episode, policy)
    /// triples are handed out one at a time, in the sequential order, to workers that
    /// each load the encoder once and switch operators when a condition asks for others;
    /// the rows are put back in that order. libtorch runs one thread per worker meanwhile
    /// (two threads per inference on two cores mostly wait on each other).
    fn run_in_parallel(&self, conditions: &[Condition]) -> Result<Vec<EvalEpisodeRow>, AgentError> {
        let operators = self.operators_per_condition(conditions)?;
        let work: Vec<(usize, u64, Policy)> = conditions
            .iter()
            .enumerate()
            .flat_map(|(c, condition)| {
                condition
                    .episodes
                    .clone()
                    .flat_map(move |i| condition.policies.iter().map(move |p| (c, i, *p)))
            })
            .collect();
        let next = AtomicUsize::new(0);
        // Only what is Sync goes to the workers (not the trace hook: there is none here).
        let (run, device, params, progress) = (self.run, self.device, &self.params, self.progress);
        let worker = || -> Result<Vec<(usize, EvalEpisodeRow)>, AgentError> {
            let mut grounder = Grounder::load(run, device)?.with_views(params.execute.views);
            let imitator = imitator_for(run, device, conditions)?;
            let mut current: Option<usize> = None;
            let mut rows = Vec::new();
            loop {
                let at = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(c, index, policy)) = work.get(at) else {
                    return Ok(rows);
                };
                let condition = &conditions[c];
                if current != Some(c) {
                    grounder.set_operators(operators[c].clone())?;
                    current = Some(c);
                }
                let policies = Policies {
                    grounder: &grounder,
                    imitator: imitator.as_ref(),
                };
                let row = episode_row(params, condition, index, policy, policies, None);
                match row {
                    Ok(row) => rows.push((at, row)),
                    Err(e) => {
                        next.store(work.len(), Ordering::Relaxed); // the others stop too
                        return Err(e);
                    }
                }
                if condition.policies.last() == Some(&policy) {
                    progress.inc(1);
                }
            }
        };
        let jobs = self.jobs.min(work.len()).max(1);
        let outcomes: Vec<_> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..jobs).map(|_| scope.spawn(worker)).collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
                })
                .collect()
        });
        let mut rows = Vec::with_capacity(work.len());
        for outcome in outcomes {
            rows.extend(outcome?);
        }
        rows.sort_by_key(|(at, _)| *at);
        Ok(rows.into_iter().map(|(_, row)| row).collect())
    }

    /// Each condition's operators: the run's loaded once, a k's learned for its condition.
    fn operators_per_condition(
        &self,
        conditions: &[Condition],
    ) -> Result<Vec<Operators>, AgentError> {
        let mut run_operators: Option<Operators> = None;
        let mut operators = Vec::with_capacity(conditions.len());
        for c in conditions {
            operators.push(match c.operators {
                OperatorsFor::Run => match &run_operators {
                    Some(o) => o.clone(),
                    None => run_operators
                        .insert(self.operators(OperatorsFor::Run)?)
                        .clone(),
                },
                k => self.operators(k)?,
            });
        }
        Ok(operators)
    }

    /// The operators `which` names.
    fn operators(&self, which: OperatorsFor) -> Result<Operators, AgentError> {
        Ok(match which {
            OperatorsFor::Run => {
                Operators::load(&self.run.path(unbolt_run::layout::OPERATORS_FILE.path))?
            }
            OperatorsFor::K(k) => operators_for_k(
                self.run,
                k,
                &self.params.gmm,
                self.params.seed,
                unbolt_run::layout::WEIGHTS.rel(),
            )?,
        })
    }

    /// One episode of `condition` under `policy`, handed to the trace hook when ours.
    fn episode(
        &self,
        condition: &Condition,
        index: u64,
        policy: Policy,
        policies: Policies<'_>,
    ) -> Result<EvalEpisodeRow, AgentError> {
        episode_row(
            &self.params,
            condition,
            index,
            policy,
            policies,
            self.on_trace,
        )
    }
}

/// What the learned policies act with: ours grounds through the run's encoder and
/// operators, the behaviour-cloning policy (where a condition runs it) through its own
/// network.
#[derive(Clone, Copy)]
struct Policies<'a> {
    grounder: &'a Grounder,
    imitator: Option<&'a Imitator>,
}

/// The run's behaviour-cloning policy when one of `conditions` runs it.
fn imitator_for(
    run: &unbolt_run::RunDir,
    device: tch::Device,
    conditions: &[Condition],
) -> Result<Option<Imitator>, AgentError> {
    let wanted = conditions
        .iter()
        .any(|c| c.policies.contains(&Policy::Imitation));
    wanted.then(|| Imitator::load(run, device)).transpose()
}

/// One episode of `condition` under `policy`: its row, and the trace handed to `hook`
/// when the policy is ours.
fn episode_row(
    p: &EvalConfig,
    condition: &Condition,
    index: u64,
    policy: Policy,
    policies: Policies<'_>,
    hook: Option<&TraceHook<'_>>,
) -> Result<EvalEpisodeRow, AgentError> {
    let grounder = policies.grounder;
    let mut sim = Simulator::start(&condition.sim, p.evaluate.seed, index)?;
    let label = match &condition.label {
        Label::RequestedType => sim
            .info()
            .requested_type
            .map_or_else(String::new, |t| t.name().to_owned()),
        Label::Fixed(label) => label.clone(),
    };
    let trace = match (policy, policies.imitator) {
        (Policy::Imitation, Some(imitator)) => {
            run_imitation_episode(&mut sim, imitator, &condition.execute)?
        }
        (Policy::Imitation, None) => {
            return Err(AgentError::Image(
                "the imitation policy was not loaded for a condition that runs it".into(),
            ));
        }
        _ => run_episode(
            &mut sim,
            policy,
            Some(grounder as &dyn crate::Ground),
            &condition.execute,
            &condition.plan,
        )?,
    };
    let k = match policy {
        Policy::Ours => {
            if let Some(hook) = hook {
                hook(&trace, grounder).map_err(|problem| AgentError::Trace {
                    episode: trace.episode_id.clone(),
                    problem,
                })?;
            }
            grounder.operators().space().k
        }
        Policy::Baseline | Policy::Imitation => 0,
    };
    Ok(row(p.experiment, &trace, &sim, label, k))
}

/// The belief's entropy at every step of `trace`, NaN at a step whose primitive has no
/// learned P^a (no filter update); empty for an episode that kept no belief (the
/// baseline), so that the list lines up with the steps or is absent.
fn belief_entropy_per_step(trace: &EpisodeTrace) -> PerStep {
    if trace.steps.iter().all(|s| s.belief.is_none()) {
        return PerStep::default();
    }
    PerStep(
        trace
            .steps
            .iter()
            .map(|s| s.belief.as_ref().map_or(f64::NAN, |b| b.entropy_bits))
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::{EvalParams, test_config as config};

    #[test]
    fn regression_conditions_keep_the_episode_order_and_indices() {
        let e = EvalParams {
            static_episodes: 5,
            k_sweep_episodes: 3,
            k_sweep: vec![4, 2],
            dynamic_episodes: 2,
            bolt_shift_sigmas_mm: vec![0.5, 1.0],
            obstacle_sigmas_mm: vec![5.0],
            ..EvalParams::default()
        };
        let c = config(Experiment::Static, e.clone()).conditions().unwrap();
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].episodes, 0..5);
        assert_eq!(c[0].policies, [Policy::Ours, Policy::Baseline]);
        assert_eq!(
            (c[0].label.clone(), c[0].operators),
            (Label::RequestedType, OperatorsFor::Run)
        );
        assert_eq!(c[0].sim.scenario.kind, ScenarioKind::Static);
        assert_eq!(c[0].sim.scenario.static_type, None);

        let c = config(Experiment::KSweep, e.clone()).conditions().unwrap();
        let ks: Vec<_> = c
            .iter()
            .map(|c| (c.operators, c.episodes.clone()))
            .collect();
        assert_eq!(ks, [(OperatorsFor::K(4), 0..3), (OperatorsFor::K(2), 0..3)]);
        assert!(c.iter().all(|c| c.policies == [Policy::Ours]));

        let c = config(Experiment::Dynamic, e).conditions().unwrap();
        let got: Vec<_> = c
            .iter()
            .map(|c| {
                (
                    c.sim.scenario.kind,
                    c.sim.scenario.sigma_mm,
                    c.episodes.clone(),
                    c.label.clone(),
                )
            })
            .collect();
        let fixed = |s: &str| Label::Fixed(s.into());
        assert_eq!(
            got,
            [
                (ScenarioKind::BoltShift, 0.5, 0..2, fixed("0.5")),
                (ScenarioKind::BoltShift, 1.0, 2..4, fixed("1")),
                (ScenarioKind::Obstacle, 5.0, 4..6, fixed("5")),
            ]
        );
        assert!(
            c.iter()
                .all(|c| c.policies == [Policy::Ours, Policy::Baseline])
        );
    }

    #[test]
    fn shards_split_the_episodes_in_order_across_conditions() {
        let e = EvalParams {
            dynamic_episodes: 4,
            bolt_shift_sigmas_mm: vec![0.5, 1.0],
            obstacle_sigmas_mm: vec![5.0],
            ..EvalParams::default()
        };
        let all = config(Experiment::Dynamic, e).conditions().unwrap();
        let parts: Vec<Vec<(f64, std::ops::Range<u64>)>> = unbolt_run::Shard::all(5)
            .map(|s| {
                shard_of(all.clone(), s)
                    .unwrap()
                    .iter()
                    .map(|c| (c.sim.scenario.sigma_mm, c.episodes.clone()))
                    .collect()
            })
            .collect();
        // 12 episodes in 5 shards: 2, 2, 3, 2, 3 (condition 0.5 holds 0..4, 1 holds
        // 4..8, 5 holds 8..12).
        assert_eq!(
            parts,
            [
                vec![(0.5, 0..2)],
                vec![(0.5, 2..4)],
                vec![(1.0, 4..7)],
                vec![(1.0, 7..8), (5.0, 8..9)],
                vec![(5.0, 9..12)],
            ]
        );
        let err = shard_of(all, unbolt_run::Shard::new(0, 13).unwrap()).unwrap_err();
        assert_eq!(err.key, "--shard");
    }
}
