//! One episode in progress (paper Algorithm 2): the next primitive (the plan's or the
//! baseline's), grounding what the simulator shows after it, following the plan or
//! planning again, and the record of every step.

use ndarray::Array1;
use unbolt_schemas::{Primitive, Symbol};
use unbolt_sim::{Observation, Simulator};
use unbolt_symbols::{PlanOutcome, PlannerParams, StateSpace, deviation, plan};

use crate::AgentError;
use crate::execute::{EpisodeTrace, ExecParams, Goal, Policy, StepRecord, TruthRecord};
use crate::grounding::Ground;

fn truth_record(sim: &Simulator) -> TruthRecord {
    let t = sim.truth();
    TruthRecord {
        misalignment_mm: t.misalignment_mm,
        aligned: t.aligned,
        blocked: t.blocked,
    }
}

/// Primitives the expert would need from the state right after Approach.
fn minimal_actions(sim: &Simulator, goal: Goal) -> usize {
    let t = sim.truth();
    1 + usize::from(t.blocked) + usize::from(!t.aligned) + 1 + usize::from(goal == Goal::S2)
}

/// The plan being followed.
struct Current {
    actions: Vec<Primitive>,
    predicted: Vec<Array1<f64>>,
    meets_goal: bool,
    goal_probability: f64,
}

/// What an observation was, grounded.
struct Seen {
    /// "image", or the symbol's name.
    observed: String,
    image: Option<unbolt_sim::RgbImage>,
    mu: Option<Vec<f32>>,
    /// The distribution over states (empty for the baseline, which never looks).
    distribution: Array1<f64>,
    /// The goal symbol was observed.
    reached: bool,
}

/// One episode in progress: who decides, with what, and the plan being followed.
pub(crate) struct Episode<'a> {
    policy: Policy,
    ops: Option<&'a dyn Ground>,
    exec: &'a ExecParams,
    planner: &'a PlannerParams,
    space: StateSpace,
    goal_symbol: Symbol,
    goal: Array1<f64>,
    transitions: Vec<(Primitive, &'a ndarray::Array2<f64>)>,
    /// The baseline's fixed sequence.
    baseline: Vec<Primitive>,
    current: Option<Current>,
    plans_made: usize,
    next_index: usize,
    pub(crate) trace: EpisodeTrace,
}

impl<'a> Episode<'a> {
    pub(crate) fn new(
        sim: &Simulator,
        policy: Policy,
        grounder: Option<&'a dyn Ground>,
        exec: &'a ExecParams,
        planner: &'a PlannerParams,
    ) -> Result<Self, AgentError> {
        let ops = match (policy, grounder) {
            (Policy::Ours, Some(g)) => Some(g),
            (Policy::Ours, None) => {
                return Err(AgentError::Image(
                    "executing with the learned operators needs a grounder".into(),
                ));
            }
            (Policy::Baseline, _) => None,
        };
        let goal_symbol = exec.goal.symbol();
        let space = ops.map_or(StateSpace { k: 0 }, |g| g.operators().space());
        let baseline = match exec.goal {
            Goal::S1 => vec![Primitive::Approach, Primitive::Insert],
            Goal::S2 => vec![
                Primitive::Approach,
                Primitive::Insert,
                Primitive::Disassemble,
            ],
        };
        Ok(Self {
            policy,
            ops,
            exec,
            planner,
            space,
            goal_symbol,
            goal: space.one_hot(space.symbol(goal_symbol)),
            transitions: ops.map(|g| g.operators().transitions()).unwrap_or_default(),
            baseline,
            current: None,
            plans_made: 0,
            next_index: 0,
            trace: EpisodeTrace {
                episode_id: sim.info().episode_id.clone(),
                policy,
                goal: exec.goal,
                steps: Vec::new(),
                success: false,
                first_success: false,
                rectified_success: false,
                rigorous_success: false,
                actions: 0,
                minimal_actions: 0,
                replans: 0,
                below_threshold_plans: 0,
                no_plan: false,
            },
        })
    }

    /// The next primitive, or None when the episode stops here.
    pub(crate) fn next_action(&self) -> Option<Primitive> {
        match (self.policy, &self.current) {
            (Policy::Baseline, _) => self.baseline.get(self.trace.actions).copied(),
            (Policy::Ours, _) if self.trace.actions == 0 => Some(Primitive::Approach),
            (Policy::Ours, Some(c)) => c.actions.get(self.next_index).copied(),
            (Policy::Ours, None) => None,
        }
    }

    /// What the plan predicts the next observation to be (none for the first step).
    fn prediction(&self) -> Option<Array1<f64>> {
        match (&self.current, self.trace.actions) {
            (Some(c), n) if n > 0 => c.predicted.get(self.next_index).cloned(),
            _ => None,
        }
    }

    /// An observation as a distribution over the states.
    fn see(&self, observation: Observation) -> Result<Seen, AgentError> {
        Ok(match observation {
            Observation::Symbol(s) => Seen {
                observed: s.name().to_owned(),
                image: None,
                mu: None,
                distribution: if self.space.k > 0 {
                    self.space.one_hot(self.space.symbol(s))
                } else {
                    Array1::zeros(0)
                },
                reached: s == self.goal_symbol,
            },
            Observation::Image(img) => {
                let (mu, distribution) = match self.ops {
                    Some(g) => {
                        let gr = g.ground(&img)?;
                        (Some(gr.mu), gr.distribution)
                    }
                    None => (None, Array1::zeros(0)),
                };
                Seen {
                    observed: "image".to_owned(),
                    image: Some(img),
                    mu,
                    distribution,
                    reached: false,
                }
            }
        })
    }

    /// A plan from `s` to the goal, or None when there is none.
    fn make_plan(&self, s: &Array1<f64>) -> Result<Option<Current>, AgentError> {
        let outcome = plan(
            s.view(),
            self.goal.view(),
            &self.transitions,
            self.space.bottom(),
            self.planner,
        )?;
        Ok(match outcome {
            PlanOutcome::Plan(p) => Some(Current {
                actions: p.actions,
                predicted: p.predicted,
                meets_goal: p.meets_goal,
                goal_probability: p.goal_probability,
            }),
            PlanOutcome::NoPlan { .. } => None,
        })
    }

    /// Ours after a step short of the goal: moves on in the plan, and plans again from
    /// `distribution` when there is none, it is used up, or the observation deviated by
    /// more than plan.deviation_epsilon. Returns whether this was a re-plan.
    fn follow(&mut self, distribution: &Array1<f64>, kl: Option<f64>) -> Result<bool, AgentError> {
        self.next_index += 1;
        let used_up = self
            .current
            .as_ref()
            .is_none_or(|c| self.next_index >= c.actions.len());
        let deviates = kl.is_some_and(|d| d > self.planner.deviation_epsilon);
        if !(self.current.is_none() || used_up || deviates) {
            return Ok(false);
        }
        self.current = self.make_plan(distribution)?;
        self.next_index = 0;
        self.plans_made += 1;
        let replanned = self.plans_made > 1;
        if replanned {
            self.trace.replans += 1;
        }
        match &self.current {
            Some(c) if !c.meets_goal => self.trace.below_threshold_plans += 1,
            Some(_) => {}
            None => self.trace.no_plan = true,
        }
        Ok(replanned)
    }

    /// Executes `action` and records the step; returns whether the goal was reached.
    pub(crate) fn step(
        &mut self,
        sim: &mut Simulator,
        action: Primitive,
    ) -> Result<bool, AgentError> {
        let predicted = self.prediction();
        let observation = sim.apply(action);
        self.trace.actions += 1;
        if action == Primitive::Approach && self.trace.actions == 1 {
            self.trace.minimal_actions = minimal_actions(sim, self.exec.goal);
        }
        let seen = self.see(observation)?;
        let kl = predicted.as_ref().map(|p| {
            deviation(
                seen.distribution.view(),
                p.view(),
                self.space.bottom(),
                self.planner.smoothing_delta,
            )
        });
        let replanned = if !seen.reached && self.policy == Policy::Ours {
            self.follow(&seen.distribution, kl)?
        } else {
            false
        };
        let (plan_actions, plan_meets_goal, plan_goal_probability) = match &self.current {
            Some(c) if !seen.reached => (
                c.actions
                    .get(self.next_index..)
                    .unwrap_or_default()
                    .to_vec(),
                c.meets_goal,
                c.goal_probability,
            ),
            _ => (Vec::new(), false, 0.0),
        };
        self.trace.steps.push(StepRecord {
            step: self.trace.actions,
            action,
            observed: seen.observed,
            image: seen.image,
            mu: seen.mu,
            observed_distribution: seen.distribution.to_vec(),
            predicted: predicted.map(|p| p.to_vec()),
            kl_deviation: kl,
            replanned,
            plan: plan_actions,
            plan_meets_goal,
            plan_goal_probability,
            truth: truth_record(sim),
        });
        Ok(seen.reached)
    }
}
