//! One episode in progress (paper Algorithm 2): the next primitive (the plan's or the
//! baseline's), grounding what the simulator shows after it, following the plan or
//! planning again, and the record of every step.

use ndarray::Array1;
use unbolt_belief::{Filter, Update, entropy_bits};
use unbolt_run::{Check, Checked};
use unbolt_schemas::{Primitive, Symbol};
use unbolt_sim::Observation;
use unbolt_symbols::{
    Familiarity, Next, PlanOutcome, PlannerParams, SearchMode, StateSpace, argmax, plan,
};

use crate::AgentError;
use crate::cell::Cell;
use crate::episode_model::EpisodeModel;
use crate::execute::{
    BeliefRecord, EpisodeTrace, ExecParams, Goal, LoopResponse, Policy, StepRecord,
};
use crate::following::Following;
use crate::grounding::Ground;

/// What an observation was, grounded.
struct Seen {
    /// "image", or the symbol's name.
    observed: String,
    image: Option<unbolt_sim::RgbImage>,
    mu: Option<Vec<f32>>,
    /// The distribution over states (empty for the baseline, which never looks).
    distribution: Array1<f64>,
    /// How familiar the image is to the grounding (ours, images only).
    familiarity: Option<Familiarity>,
    /// The clusters' log scores (ours, images only).
    log_scores: Option<Array1<f64>>,
    /// The goal symbol was observed.
    reached: bool,
}

/// One episode in progress: who decides, with what, and the plan being followed.
pub(crate) struct Episode<'a> {
    policy: Policy,
    ops: Option<&'a dyn Ground>,
    exec: &'a ExecParams,
    planner: &'a Checked<PlannerParams>,
    space: StateSpace,
    goal_symbol: Symbol,
    goal: Array1<f64>,
    model: EpisodeModel,
    /// The baseline's fixed sequence.
    baseline: Vec<Primitive>,
    following: Option<Following>,
    /// What the episode believes the state is (s0 at the start): the last observation,
    /// or the filter's posterior (`execute.belief.mode`).
    belief: Array1<f64>,
    /// The belief's filter (ours).
    filter: Option<Filter>,
    /// How often each (grounded state, primitive) left the grounded state unchanged.
    loops: std::collections::HashMap<(usize, Primitive), usize>,
    /// Per cluster: the episode doubts the camera's reading of it (`execute.on_loop`).
    doubted: Vec<bool>,
    plans_made: usize,
    pub(crate) trace: EpisodeTrace,
}

impl<'a> Episode<'a> {
    pub(crate) fn new(
        episode_id: String,
        policy: Policy,
        grounder: Option<&'a dyn Ground>,
        exec: &'a ExecParams,
        planner: &'a Checked<PlannerParams>,
    ) -> Result<Self, AgentError> {
        let ops = match (policy, grounder) {
            (Policy::Ours, Some(g)) => Some(g),
            (Policy::Ours, None) => {
                return Err(AgentError::Image(
                    "executing with the learned operators needs a grounder".into(),
                ));
            }
            (Policy::Baseline, _) => None,
            (Policy::Imitation, _) => {
                return Err(AgentError::Image(
                    "the imitation policy runs its own episode (run_imitation_episode)".into(),
                ));
            }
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
        let learned = ops.map(|g| g.operators().transitions()).unwrap_or_default();
        let filter = match ops {
            Some(g) => Some(Filter::new(
                &exec.belief.checked()?,
                &g.operators().file().gmm.weights,
                space.len(),
                space.bottom(),
            )?),
            None => None,
        };
        Ok(Self {
            policy,
            ops,
            exec,
            planner,
            space,
            goal_symbol,
            goal: space.one_hot(space.symbol(goal_symbol)),
            model: EpisodeModel::new(learned, exec.experience_weight),
            baseline,
            following: None,
            belief: if ops.is_some() {
                space.one_hot(space.symbol(Symbol::S0))
            } else {
                Array1::zeros(0)
            },
            filter,
            loops: std::collections::HashMap::new(),
            doubted: vec![false; space.k],
            plans_made: 0,
            trace: EpisodeTrace::new(episode_id, policy, exec.goal),
        })
    }

    /// The next primitive, or None when the episode stops here.
    pub(crate) fn next_action(&self) -> Option<Primitive> {
        match (self.policy, &self.following) {
            (Policy::Baseline, _) => self.baseline.get(self.trace.actions).copied(),
            (Policy::Ours, _) if self.trace.actions == 0 => Some(Primitive::Approach),
            (Policy::Ours, Some(f)) => f.action(),
            (Policy::Ours, None) | (Policy::Imitation, _) => None,
        }
    }

    /// What the plan predicts the next observation to be (none for the first step).
    fn prediction(&self) -> Option<Array1<f64>> {
        match (&self.following, self.trace.actions) {
            (Some(f), n) if n > 0 => f.prediction().cloned(),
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
                familiarity: None,
                log_scores: None,
                distribution: if self.space.k > 0 {
                    self.space.one_hot(self.space.symbol(s))
                } else {
                    Array1::zeros(0)
                },
                reached: s == self.goal_symbol,
            },
            Observation::Image(img) => {
                let (mu, distribution, familiarity, log_scores) = match self.ops {
                    Some(g) => {
                        let gr = g.ground(&img)?;
                        (
                            Some(gr.mu),
                            gr.distribution,
                            Some(gr.familiarity),
                            Some(gr.log_scores),
                        )
                    }
                    None => (None, Array1::zeros(0), None, None),
                };
                Seen {
                    observed: "image".to_owned(),
                    image: Some(img),
                    mu,
                    distribution,
                    familiarity,
                    log_scores,
                    reached: false,
                }
            }
        })
    }

    /// What the episode takes an observation after `action` to be while it doubts some
    /// clusters (None when it doubts none, or for a symbol). An image grounded in a
    /// doubted cluster tells nothing the episode trusts, so it is taken to be what the
    /// model predicts after `action` from the last belief, over the clusters; the
    /// prediction keeps the doubted clusters (the state may have changed into one of
    /// them since) except `just_doubted`, the one the loop has just ruled out. Where
    /// that prediction has no mass on the clusters, and for an image grounded in a
    /// trusted cluster, it is the PSG over the trusted clusters, from the mixture's
    /// scores.
    fn believed(
        &self,
        seen: &Seen,
        action: Primitive,
        just_doubted: Option<usize>,
    ) -> Option<Array1<f64>> {
        if !self.doubted.contains(&true) {
            return None;
        }
        seen.log_scores.as_ref()?;
        let misread = self.doubted.get(argmax(seen.distribution.view())) == Some(&true);
        if misread && let Some(predicted) = self.predicted_on_clusters(action, just_doubted) {
            return Some(predicted);
        }
        self.trusted_psg(seen)
    }

    /// The PSG of `seen` over the trusted clusters, from the mixture's scores (None for
    /// a symbol or without operators).
    fn trusted_psg(&self, seen: &Seen) -> Option<Array1<f64>> {
        let scores = seen.log_scores.as_ref()?;
        self.ops?
            .operators()
            .ground_excluding(scores.view(), &self.doubted)
    }

    /// The response to a loop of `action` from cluster `from` (`execute.on_loop`): the
    /// cluster the episode begins to doubt and what it takes the observation to be then;
    /// None when it doubts nothing new. `doubt` and `escalate` doubt `from`; when `from`
    /// is doubted already, `escalate` doubts the trusted cluster the last belief held
    /// most and takes the image as the PSG over the clusters left.
    fn respond_to_loop(
        &mut self,
        from: usize,
        seen: &Seen,
        action: Primitive,
    ) -> Option<(usize, Option<Array1<f64>>)> {
        if self.exec.on_loop == LoopResponse::Sequence {
            return None;
        }
        if self.doubt(from) {
            return Some((from, self.believed(seen, action, Some(from))));
        }
        if self.exec.on_loop != LoopResponse::Escalate || self.doubted.get(from) != Some(&true) {
            return None;
        }
        let next = self.most_believed_trusted()?;
        self.doubt(next).then(|| (next, self.trusted_psg(seen)))
    }

    /// The last belief times the episode's P^action, kept to the clusters other than
    /// `left_out` and renormalised; None when it has no mass there.
    fn predicted_on_clusters(
        &self,
        action: Primitive,
        left_out: Option<usize>,
    ) -> Option<Array1<f64>> {
        let mut predicted = self.belief.dot(self.model.transition(action)?);
        for (state, v) in predicted.iter_mut().enumerate() {
            if state >= self.space.k || Some(state) == left_out {
                *v = 0.0;
            }
        }
        let total = predicted.sum();
        (total > 0.0).then(|| predicted / total)
    }

    /// The trusted cluster the last belief holds most mass on (None when it holds none on
    /// any).
    fn most_believed_trusted(&self) -> Option<usize> {
        (0..self.space.k)
            .filter(|&c| !self.doubted[c] && self.belief[c] > 0.0)
            .max_by(|&a, &b| self.belief[a].total_cmp(&self.belief[b]))
    }

    /// Begins to doubt cluster `state`; false when it is no cluster, is doubted already
    /// or is the last one trusted.
    fn doubt(&mut self, state: usize) -> bool {
        let trusted = self.doubted.iter().filter(|d| !**d).count();
        match self.doubted.get_mut(state) {
            Some(d) if !*d && trusted > 1 => {
                *d = true;
                self.trace.doubted_states += 1;
                true
            }
            _ => false,
        }
    }

    /// How many unchanged outcomes of `action` make a loop: `execute.loop_fallback`,
    /// for Insert `execute.insert_loop_fallback` where that is smaller; 0 never.
    fn loop_fallback(&self, action: Primitive) -> usize {
        let usual = self.exec.loop_fallback;
        let insert = self.exec.insert_loop_fallback;
        if usual > 0 && action == Primitive::Insert && insert > 0 {
            usual.min(insert)
        } else {
            usual
        }
    }

    /// The filter's prediction of the state after `action` from the belief, with the
    /// episode's P^action (None for the baseline).
    fn predict_belief(&self, action: Primitive) -> Result<Option<Array1<f64>>, AgentError> {
        let (Some(filter), Some(p)) = (&self.filter, self.model.transition(action)) else {
            return Ok(None);
        };
        Ok(Some(filter.predict(self.belief.view(), p.view())?))
    }

    /// The belief after `seen`, taken as `observed` (its PSG, or what a doubt takes it
    /// to be), from the filter's `prediction`: a symbol is read exactly, an image
    /// corrects the prediction by its likelihood (None for the baseline).
    fn correct(
        &self,
        prediction: Option<&Array1<f64>>,
        seen: &Seen,
        observed: &Array1<f64>,
    ) -> Option<Update> {
        let (filter, prediction) = (self.filter.as_ref()?, prediction?.clone());
        Some(if seen.image.is_some() {
            let unfamiliar = seen.familiarity.is_some_and(|f| f.unfamiliar);
            filter.image(prediction, observed.view(), unfamiliar)
        } else {
            filter.symbol(prediction, argmax(seen.distribution.view()))
        })
    }

    /// A plan from `s` to the goal, or None when there is none.
    fn make_plan(&self, s: &Array1<f64>) -> Result<Option<Following>, AgentError> {
        self.make_plan_with(s, self.planner)
    }

    /// The same with other planner settings.
    fn make_plan_with(
        &self,
        s: &Array1<f64>,
        planner: &Checked<PlannerParams>,
    ) -> Result<Option<Following>, AgentError> {
        let outcome = plan(
            s.view(),
            self.goal.view(),
            &self.model.transitions(),
            self.space.bottom(),
            planner,
        )?;
        Ok(match outcome {
            PlanOutcome::Plan(p) => Some(Following::Line {
                actions: p.actions,
                predicted: p.predicted,
                meets_goal: p.meets_goal,
                goal_probability: p.goal_probability,
                next: 0,
            }),
            PlanOutcome::Policy(policy) => policy.root.clone().map(|at| Following::Tree {
                left: policy.max_depth,
                at,
                policy: Box::new(policy),
            }),
            PlanOutcome::NoPlan { .. } => None,
        })
    }

    /// How `observed` compares with what was expected: for a sequence, the plan's
    /// prediction; for a policy, the branches it anticipated
    /// ([`PlannerParams::branch_deviation`]). Returns the deviation, whether it calls
    /// for a new plan, and the branch.
    fn judge(&self, observed: &Array1<f64>, predicted: Option<&Array1<f64>>) -> Judged {
        let bottom = self.space.bottom();
        let Some(predicted) = predicted else {
            return Judged::default();
        };
        if let Some(Following::Tree { at, .. }) = &self.following {
            let branches: Vec<usize> = at.branches.iter().map(|(j, _)| *j).collect();
            if let Some((kl, deviates)) = self.planner.branch_deviation(observed.view(), &branches)
            {
                let state = argmax(observed.view());
                return Judged {
                    kl: Some(kl),
                    deviates,
                    branch: branches.contains(&state).then_some(state),
                };
            }
        }
        let (kl, deviates) = self
            .planner
            .deviation(observed.view(), predicted.view(), bottom);
        Judged {
            kl: Some(kl),
            deviates,
            branch: None,
        }
    }

    /// Moves on in what is followed after an observation short of the goal whose most
    /// probable state is `observed_state`; false when it must plan again (the sequence is used up, the observation is
    /// outside the policy or the policy ends there).
    fn advance(&mut self, observed_state: usize) -> bool {
        match &mut self.following {
            None => false,
            Some(Following::Line { actions, next, .. }) => {
                *next += 1;
                *next < actions.len()
            }
            Some(Following::Tree { policy, at, left }) => {
                match policy.after(at, *left, observed_state) {
                    Next::Act(d) => {
                        *at = d.clone();
                        *left -= 1;
                        true
                    }
                    Next::Goal | Next::Outside | Next::Horizon | Next::Stuck => false,
                }
            }
        }
    }

    /// Ours after a step short of the goal: moves on in the plan, and plans again from
    /// `distribution` when there is none, it is used up, or the observation deviated.
    /// A policy is also solved again from the observed state with what the episode has
    /// shown so far (when `execute.experience_weight` > 0): if it still takes the
    /// branch's primitive the episode goes on with it, not counted as a re-plan; if the
    /// experience changed the primitive, that is a re-plan. Returns whether this was a
    /// re-plan.
    fn follow(
        &mut self,
        distribution: &Array1<f64>,
        deviates: bool,
        looping: bool,
        doubted: bool,
    ) -> Result<bool, AgentError> {
        if doubted {
            let fresh = self.make_plan(distribution)?;
            return Ok(self.adopt(fresh));
        }
        if looping && matches!(self.following, Some(Following::Tree { .. })) {
            let sequence = PlannerParams {
                mode: SearchMode::BreadthFirst,
                ..**self.planner
            }
            .checked()?;
            let fresh = self.make_plan_with(distribution, &sequence)?;
            return Ok(self.adopt(fresh));
        }
        if !deviates && self.advance(argmax(distribution.view())) {
            let revise =
                self.model.learns() && matches!(self.following, Some(Following::Tree { .. }));
            if !revise {
                return Ok(false);
            }
            let fresh = self.make_plan(distribution)?;
            let same_action = fresh.as_ref().and_then(Following::action)
                == self.following.as_ref().and_then(Following::action);
            if same_action {
                self.following = fresh;
                return Ok(false);
            }
            return Ok(self.adopt(fresh));
        }
        let fresh = self.make_plan(distribution)?;
        Ok(self.adopt(fresh))
    }

    /// Makes `fresh` the plan followed, counting it; returns whether it is a re-plan.
    fn adopt(&mut self, fresh: Option<Following>) -> bool {
        self.following = fresh;
        self.plans_made += 1;
        let replanned = self.plans_made > 1;
        if replanned {
            self.trace.replans += 1;
        }
        match &self.following {
            Some(f) if !f.meets_goal() => self.trace.below_threshold_plans += 1,
            Some(_) => {}
            None => self.trace.no_plan = true,
        }
        replanned
    }

    /// Executes `action` in `cell` and records the step (without the cell's truth,
    /// which the evaluator adds: [`crate::execute::run_episode`]); returns whether the
    /// goal was reached.
    pub(crate) fn step(
        &mut self,
        cell: &mut dyn Cell,
        action: Primitive,
    ) -> Result<bool, AgentError> {
        let predicted = self.prediction();
        let observation = cell.apply(action)?;
        self.trace.actions += 1;
        let seen = self.see(observation)?;
        let mut believed = self.believed(&seen, action, None);
        let observed = believed.as_ref().unwrap_or(&seen.distribution).clone();
        let filtered = self.predict_belief(action)?;
        let mut update = self.correct(filtered.as_ref(), &seen, &observed);
        let mut distribution = update
            .as_ref()
            .map_or_else(|| observed.clone(), |u| u.posterior.clone());
        let judged = self.judge(&distribution, predicted.as_ref());
        let (mut looping, mut doubted) = (false, None);
        if self.policy == Policy::Ours {
            self.model.observe(action, &self.belief, &observed);
            let from = argmax(self.belief.view());
            if from == argmax(distribution.view()) {
                let fallback = self.loop_fallback(action);
                let n = self.loops.entry((from, action)).or_default();
                *n += 1;
                looping = fallback > 0 && *n >= fallback;
            }
            if looping && let Some((state, taken_as)) = self.respond_to_loop(from, &seen, action) {
                doubted = Some(state);
                believed = taken_as;
                if let Some(b) = &believed {
                    update = self.correct(filtered.as_ref(), &seen, b);
                    distribution = update
                        .as_ref()
                        .map_or_else(|| b.clone(), |u| u.posterior.clone());
                }
            }
            self.belief = distribution.clone();
        }
        let belief = update.map(|u| BeliefRecord {
            prediction: u.prediction.to_vec(),
            likelihood: u.likelihood.to_vec(),
            entropy_bits: entropy_bits(distribution.view()),
            posterior: distribution.to_vec(),
        });
        let replanned = if !seen.reached && self.policy == Policy::Ours {
            self.follow(&distribution, judged.deviates, looping, doubted.is_some())?
        } else {
            false
        };
        let (plan_actions, plan_meets_goal, plan_goal_probability) = match &self.following {
            Some(f) if !seen.reached => (f.remaining(), f.meets_goal(), f.goal_probability()),
            _ => (Vec::new(), false, 0.0),
        };
        if seen.familiarity.is_some_and(|f| f.unfamiliar) {
            self.trace.unfamiliar_images += 1;
        }
        self.trace.steps.push(StepRecord {
            step: self.trace.actions,
            action,
            necessary: None,
            observed: seen.observed,
            image: seen.image,
            mu: seen.mu,
            familiarity: seen.familiarity,
            observed_distribution: seen.distribution.to_vec(),
            believed_distribution: believed.map(|b| b.to_vec()),
            doubted,
            belief,
            predicted: predicted.map(|p| p.to_vec()),
            kl_deviation: judged.kl,
            branch: judged.branch,
            replanned,
            plan: plan_actions,
            plan_meets_goal,
            plan_goal_probability,
            truth: None,
        });
        Ok(seen.reached)
    }
}

#[cfg(test)]
impl Episode<'_> {
    pub(crate) fn doubt_for_test(&mut self, state: usize) -> bool {
        self.doubt(state)
    }

    pub(crate) fn observe_for_test(
        &mut self,
        a: Primitive,
        before: &Array1<f64>,
        after: &Array1<f64>,
    ) {
        self.model.observe(a, before, after);
    }

    pub(crate) fn transition_for_test(&self, a: Primitive) -> ndarray::Array2<f64> {
        self.model.transition(a).cloned().unwrap_or_default()
    }
}

/// An observation compared with what was expected ([`Episode::judge`]).
#[derive(Debug, Default)]
struct Judged {
    kl: Option<f64>,
    deviates: bool,
    branch: Option<usize>,
}
