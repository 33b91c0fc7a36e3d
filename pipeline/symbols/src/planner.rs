//! Planning over distributions (paper §4.3, Algorithm 1; docs/design.md §5).
//!
//! **KL**: D(p ‖ q) = Σ p_i · ln(p_i / q_i) in nats, after smoothing both sides as
//! p' = (p + δ) / (1 + n·δ), so a one-hot or zero entry never makes it infinite. The
//! goal test is D(goal ‖ predicted) ≤ ε_goal: with a one-hot goal this is about
//! −ln(predicted goal probability), so ε_goal = 0.1 asks for roughly 90 % on the goal.
//! The deviation test during execution is D(observed ‖ predicted given an outcome that
//! was demonstrated) > ε_deviation ([`deviation`]).
//!
//! **Planner**: breadth-first over action sequences up to a maximum depth, each node's
//! distribution predicted with P^a. A prediction is pruned when ⊥ holds at least
//! `bottom_prune` of its mass (no demonstrated outcome) or when it repeats a
//! distribution already reached at the same or a smaller depth (within an L1 distance
//! of `repeat_tolerance`); the first sequence that passes the goal test is the
//! shortest plan. When none does within the depth, the sequence with the highest goal
//! probability is returned, flagged as below the threshold, so execution can act,
//! observe and re-plan. `best-first` mode instead expands the most goal-probable
//! prediction first, for comparison.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, VecDeque};
use unbolt_run::Checked;
use unbolt_schemas::{Valid, params};

use ndarray::{Array1, Array2, ArrayView1};
use serde::{Deserialize, Serialize};
use unbolt_schemas::Primitive;

use crate::SymbolsError;
use crate::contingent::{ContingentPlan, plan_contingent};

/// D(p ‖ q) in nats with both sides smoothed by `delta`.
pub fn kl_divergence(p: ArrayView1<f64>, q: ArrayView1<f64>, delta: f64) -> f64 {
    let n = p.len() as f64;
    p.iter()
        .zip(q.iter())
        .map(|(pi, qi)| {
            let ps = (pi + delta) / (1.0 + n * delta);
            let qs = (qi + delta) / (1.0 + n * delta);
            ps * (ps / qs).ln()
        })
        .sum::<f64>()
        .max(0.0)
}

/// The deviation measure of execution: D(observed ‖ predicted) with the prediction's
/// mass on ⊥ (index `bottom`) removed and the rest renormalised. An observation is never
/// ⊥, so it is compared with the prediction given that the outcome was one the
/// demonstrations know; without that, a plan through a mixture (after Push: aligned or
/// not?) whose prediction carries ⊥ mass for the branch it cannot follow would
/// "deviate" even when the hoped-for outcome is observed.
pub fn deviation(
    observed: ArrayView1<f64>,
    predicted: ArrayView1<f64>,
    bottom: usize,
    delta: f64,
) -> f64 {
    let mut p = predicted.to_owned();
    let lost = p[bottom];
    p[bottom] = 0.0;
    if lost < 1.0 {
        p /= 1.0 - lost;
    }
    kl_divergence(observed, p.view(), delta)
}

/// How the planner searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SearchMode {
    /// Algorithm 1: breadth-first, the shortest plan that meets the goal.
    #[default]
    BreadthFirst,
    /// Expand the most goal-probable prediction first.
    BestFirst,
    /// A policy that branches on the state observed after each primitive
    /// ([`crate::contingent`]).
    Contingent,
}

unbolt_schemas::vocabulary!(SearchMode {
    BreadthFirst => "breadth-first": "Algorithm 1: the shortest sequence that meets the goal test",
    BestFirst => "best-first": "the most goal-probable prediction expanded first",
    Contingent => "contingent": "a policy that branches on what grounding returns after each primitive",
});

impl SearchMode {
    /// The name of the evaluation's first-success column for this planner, and a
    /// sentence on what it means where it is not the paper's first-plan success: a
    /// policy's first success is the goal reached without building a new policy, and a
    /// whole policy tree counts as one plan.
    pub fn first_success_column(self) -> (&'static str, Option<&'static str>) {
        match self {
            Self::Contingent => (
                "first-policy SR",
                Some(
                    "First-policy SR: the goal reached by the first policy, without building a new one (a whole policy tree counts as one plan, so it is not the paper's first-plan success).",
                ),
            ),
            Self::BreadthFirst | Self::BestFirst => ("first SR", None),
        }
    }
}

/// How execution decides that an observation deviates from the plan's prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DeviationTest {
    /// D(observed ‖ prediction without ⊥, renormalised) > `plan.deviation_epsilon`
    /// ([`deviation`]).
    #[default]
    Conditioned,
    /// The paper's: D(observed ‖ prediction) > `plan.goal_epsilon`, the goal test's ε.
    Paper,
}

unbolt_schemas::vocabulary!(DeviationTest {
    Conditioned => "conditioned": "KL to the prediction without ⊥, against plan.deviation_epsilon",
    Paper => "paper": "KL to the whole prediction, against plan.goal_epsilon (the paper's test)",
});

params! {
    /// The `[plan]` config table.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct PlannerParams in "plan" {
        /// Longest plan considered.
        pub max_depth: usize = 6; valid: Valid::Between(1.0, 20.0),
        /// Goal test: D(goal ‖ predicted) ≤ this (nats).
        pub goal_epsilon: f64 = 0.1; valid: Valid::Positive,
        /// Deviation test: D(observed ‖ predicted) > this (nats) triggers a re-plan.
        pub deviation_epsilon: f64 = 1.0; valid: Valid::Positive,
        /// KL smoothing δ added to every probability.
        pub smoothing_delta: f64 = 1e-3; valid: Valid::Positive,
        /// Predictions with at least this mass on ⊥ are pruned. The default is high: a mixture
        /// that only half leads somewhere demonstrated is still worth acting on and re-planning.
        pub bottom_prune: f64 = 0.95; valid: Valid::Above(0.0, 1.0),
        /// Predictions within this L1 distance of one already reached are pruned.
        pub repeat_tolerance: f64 = 1e-6; valid: Valid::Positive,
        /// Search mode.
        pub mode: SearchMode = SearchMode::BreadthFirst,
        /// Contingent mode: outcomes less probable than this get no branch of their own (observing
        /// one means planning again). A floor of 0.02 left out Mate's 1.2 % chance of showing
        /// the blocked cluster and cost 3.0 to 3.5 points of first-plan success on each of three
        /// demonstration sets (docs/experiments/2026-12-14-planners.md).
        pub branch_floor: f64 = 0.005; valid: Valid::Open(0.0, 1.0),
        /// How execution tests an observation against the prediction.
        pub deviation_test: DeviationTest = DeviationTest::Conditioned,
    }
}

impl unbolt_run::Check for PlannerParams {
    type Error = SymbolsError;

    /// Validates the values.
    fn check(&self) -> Result<(), SymbolsError> {
        Ok(self.check_declared()?)
    }
}

impl PlannerParams {
    /// The deviation of `observed` from `predicted` by the configured test, and whether
    /// it calls for a new plan.
    pub fn deviation(
        &self,
        observed: ArrayView1<f64>,
        predicted: ArrayView1<f64>,
        bottom: usize,
    ) -> (f64, bool) {
        match self.deviation_test {
            DeviationTest::Conditioned => {
                let d = deviation(observed, predicted, bottom, self.smoothing_delta);
                (d, d > self.deviation_epsilon)
            }
            DeviationTest::Paper => {
                let d = kl_divergence(observed, predicted, self.smoothing_delta);
                (d, d > self.goal_epsilon)
            }
        }
    }
}

impl PlannerParams {
    /// The deviation of `observed` from a policy's decision whose branches are the
    /// states `branches`, and whether it calls for a new plan. Conditioned: −ln of the
    /// observation's mass on the branches (the KL from the observation to the nearest
    /// distribution the policy has a branch for every state of), so a soft PSG spread
    /// over anticipated outcomes is no deviation. Paper: the KL from the branch the
    /// observation matches (its most probable state) taken as that one state, against
    /// the goal test's ε; None when it matches none, for the caller to compare with the
    /// whole prediction.
    pub fn branch_deviation(
        &self,
        observed: ArrayView1<f64>,
        branches: &[usize],
    ) -> Option<(f64, bool)> {
        match self.deviation_test {
            DeviationTest::Conditioned => {
                let anticipated: f64 = branches.iter().map(|&j| observed[j]).sum();
                let d = -anticipated.max(f64::MIN_POSITIVE).ln();
                Some((d, d > self.deviation_epsilon))
            }
            DeviationTest::Paper => {
                let state = crate::argmax(observed);
                if !branches.contains(&state) {
                    return None;
                }
                let mut branch = Array1::zeros(observed.len());
                branch[state] = 1.0;
                let d = kl_divergence(observed, branch.view(), self.smoothing_delta);
                Some((d, d > self.goal_epsilon))
            }
        }
    }
}

/// A plan: the primitives and the distribution predicted after each.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The primitives, in order (empty when the start already meets the goal).
    pub actions: Vec<Primitive>,
    /// The predicted distribution after each primitive.
    pub predicted: Vec<Array1<f64>>,
    /// Whether the last prediction passes the goal test; false: the best sequence found
    /// below the threshold.
    pub meets_goal: bool,
    /// Goal probability of the last prediction (of the start when there are no actions).
    pub goal_probability: f64,
    /// Predictions computed.
    pub expanded: usize,
}

/// The planner's answer.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanOutcome {
    /// A plan (check `meets_goal`).
    Plan(Plan),
    /// A policy (contingent mode; check `meets_goal`, and `root` for none needed).
    Policy(ContingentPlan),
    /// Every prediction was pruned: nothing demonstrated leads anywhere from here.
    NoPlan {
        /// Predictions computed.
        expanded: usize,
    },
}

#[derive(Debug, Clone)]
struct Node {
    s: Array1<f64>,
    actions: Vec<Primitive>,
    predicted: Vec<Array1<f64>>,
    goal_probability: f64,
}

/// Best-first order: higher goal probability, then shorter plans.
struct Ranked(Node, usize);

impl PartialEq for Ranked {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Ranked {}
impl PartialOrd for Ranked {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Ranked {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0
            .goal_probability
            .total_cmp(&other.0.goal_probability)
            .then(other.0.actions.len().cmp(&self.0.actions.len()))
            .then(other.1.cmp(&self.1))
    }
}

/// The nodes still to expand, in the order of the search mode.
enum Frontier {
    /// Breadth-first: first in, first out.
    Queue(VecDeque<Node>),
    /// Best-first: the most goal-probable first, then the shorter, then the older.
    Heap(BinaryHeap<Ranked>, usize),
}

impl Frontier {
    fn new(mode: SearchMode, root: Node) -> Self {
        match mode {
            SearchMode::BreadthFirst => Self::Queue([root].into()),
            SearchMode::BestFirst | SearchMode::Contingent => {
                Self::Heap(BinaryHeap::from([Ranked(root, 0)]), 1)
            }
        }
    }

    fn pop(&mut self) -> Option<Node> {
        match self {
            Self::Queue(q) => q.pop_front(),
            Self::Heap(h, _) => h.pop().map(|r| r.0),
        }
    }

    fn push(&mut self, node: Node) {
        match self {
            Self::Queue(q) => q.push_back(node),
            Self::Heap(h, order) => {
                h.push(Ranked(node, *order));
                *order += 1;
            }
        }
    }
}

/// Whether `child` beats the best sequence so far: more goal-probable, or as probable
/// and shorter.
fn better(child: &Node, best: Option<&Node>) -> bool {
    best.is_none_or(|b| {
        child.goal_probability > b.goal_probability + 1e-12
            || (child.goal_probability > b.goal_probability - 1e-12
                && child.actions.len() < b.actions.len())
    })
}

/// Plans from `start` to the distribution `goal` with the transition matrices of
/// `actions`; `bottom` is the index of ⊥.
pub fn plan(
    start: ArrayView1<f64>,
    goal: ArrayView1<f64>,
    actions: &[(Primitive, &Array2<f64>)],
    bottom: usize,
    params: &Checked<PlannerParams>,
) -> Result<PlanOutcome, SymbolsError> {
    if params.mode == SearchMode::Contingent {
        let policy = plan_contingent(start, goal, actions, bottom, params);
        return Ok(if policy.root.is_none() && !policy.meets_goal {
            PlanOutcome::NoPlan {
                expanded: policy.expanded,
            }
        } else {
            PlanOutcome::Policy(policy)
        });
    }
    let goal_state = crate::argmax(goal);
    let meets =
        |s: ArrayView1<f64>| kl_divergence(goal, s, params.smoothing_delta) <= params.goal_epsilon;
    let root = Node {
        s: start.to_owned(),
        actions: Vec::new(),
        predicted: Vec::new(),
        goal_probability: start[goal_state],
    };
    if meets(start) {
        return Ok(root.into_plan(true, 0));
    }
    let mut seen: Vec<Array1<f64>> = vec![root.s.clone()];
    let mut best: Option<Node> = None;
    let mut expanded = 0usize;
    let mut frontier = Frontier::new(params.mode, root);
    while let Some(node) = frontier.pop() {
        if node.actions.len() >= params.max_depth {
            continue;
        }
        for (primitive, p) in actions {
            let s = node.s.dot(*p);
            expanded += 1;
            let repeated = || {
                seen.iter()
                    .any(|o| (o - &s).mapv(f64::abs).sum() <= params.repeat_tolerance)
            };
            if s[bottom] >= params.bottom_prune || repeated() {
                continue;
            }
            seen.push(s.clone());
            let child = node.child(*primitive, s, goal_state);
            if meets(child.s.view()) {
                return Ok(child.into_plan(true, expanded));
            }
            if better(&child, best.as_ref()) {
                best = Some(child.clone());
            }
            frontier.push(child);
        }
    }
    Ok(match best {
        Some(b) if b.goal_probability > 0.0 => b.into_plan(false, expanded),
        _ => PlanOutcome::NoPlan { expanded },
    })
}

impl Node {
    /// This node followed by `primitive`, which predicts `s`.
    fn child(&self, primitive: Primitive, s: Array1<f64>, goal_state: usize) -> Self {
        let mut child = self.clone();
        child.actions.push(primitive);
        child.predicted.push(s.clone());
        child.goal_probability = s[goal_state];
        child.s = s;
        child
    }

    fn into_plan(self, meets_goal: bool, expanded: usize) -> PlanOutcome {
        PlanOutcome::Plan(Plan {
            actions: self.actions,
            predicted: self.predicted,
            meets_goal,
            goal_probability: self.goal_probability,
            expanded,
        })
    }
}

/// A 5-state P^a for tests (0 misaligned, 1 aligned, 2 blocked, 3 s1, 4 ⊥): `rows` as
/// (from, to, probability), every row's missing mass on ⊥.
#[cfg(test)]
pub(crate) fn to_bottom(rows: &[(usize, usize, f64)]) -> Array2<f64> {
    let mut p = Array2::zeros((5, 5));
    for (i, j, v) in rows {
        p[[*i, *j]] = *v;
    }
    for i in 0..5 {
        let missing = 1.0 - p.row(i).sum();
        p[[i, 4]] += missing;
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use Primitive::*;
    use ndarray::array;
    use unbolt_run::Check;

    #[test]
    fn kl_edge_cases() {
        let one_hot = array![0.0, 1.0, 0.0];
        let zeros = array![0.0, 0.0, 0.0];
        assert!(kl_divergence(one_hot.view(), one_hot.view(), 1e-3) < 1e-12);
        // Against a distribution with no mass there: large but finite.
        let other = array![1.0, 0.0, 0.0];
        let d = kl_divergence(one_hot.view(), other.view(), 1e-3);
        assert!(d.is_finite() && d > 5.0, "{d}");
        // All zeros (no distribution at all) still gives a finite number.
        assert!(kl_divergence(zeros.view(), one_hot.view(), 1e-3).is_finite());
        assert!(kl_divergence(one_hot.view(), zeros.view(), 1e-3).is_finite());
        // With a one-hot goal, D ≈ −ln(goal probability).
        let half = array![0.5, 0.5, 0.0];
        let d = kl_divergence(one_hot.view(), half.view(), 1e-6);
        assert!((d - 2f64.ln()).abs() < 1e-3, "{d}");
    }

    /// States: 0 misaligned, 1 aligned, 2 blocked, 3 s1, 4 ⊥.
    fn matrices() -> Vec<(Primitive, Array2<f64>)> {
        vec![
            (Mate, to_bottom(&[(0, 1, 0.9), (0, 0, 0.1)])),
            (Push, to_bottom(&[(2, 0, 0.5), (2, 1, 0.5)])),
            (Insert, to_bottom(&[(1, 3, 1.0)])),
        ]
    }

    fn run(start: Array1<f64>, mode: SearchMode, depth: usize) -> PlanOutcome {
        let ms = matrices();
        let refs: Vec<(Primitive, &Array2<f64>)> = ms.iter().map(|(a, p)| (*a, p)).collect();
        let goal = array![0.0, 0.0, 0.0, 1.0, 0.0];
        let params = PlannerParams {
            max_depth: depth,
            mode,
            goal_epsilon: 0.2,
            ..PlannerParams::default()
        };
        plan(
            start.view(),
            goal.view(),
            &refs,
            4,
            &params.checked().unwrap(),
        )
        .unwrap()
    }

    #[test]
    fn shortest_plans() {
        let PlanOutcome::Plan(p) =
            run(array![0.0, 1.0, 0.0, 0.0, 0.0], SearchMode::BreadthFirst, 6)
        else {
            panic!()
        };
        assert_eq!(p.actions, [Insert]);
        assert!(p.meets_goal);
        // From "blocked", Push leaves a mixture (half misaligned, half aligned) from which
        // no sequence reaches the goal test: the answer is the best below the threshold.
        let PlanOutcome::Plan(p) =
            run(array![0.0, 0.0, 1.0, 0.0, 0.0], SearchMode::BreadthFirst, 6)
        else {
            panic!()
        };
        assert!(!p.meets_goal);
        assert_eq!(p.actions, [Push, Insert]);
        assert!((p.goal_probability - 0.5).abs() < 1e-12);
        // From misaligned: Mate → Insert reaches 0.9.
        let PlanOutcome::Plan(p) =
            run(array![1.0, 0.0, 0.0, 0.0, 0.0], SearchMode::BreadthFirst, 6)
        else {
            panic!()
        };
        assert_eq!(p.actions, [Mate, Insert]);
        assert!(p.meets_goal);
        assert_eq!(p.predicted.len(), 2);
        assert!((p.predicted[1][3] - 0.9).abs() < 1e-12);
    }

    #[test]
    fn no_plan_terminates_and_modes_agree() {
        // From ⊥ nothing leads anywhere: everything is pruned, quickly.
        let out = run(
            array![0.0, 0.0, 0.0, 0.0, 1.0],
            SearchMode::BreadthFirst,
            20,
        );
        assert!(matches!(out, PlanOutcome::NoPlan { expanded } if expanded <= 3));
        let out = run(array![0.0, 0.0, 0.0, 0.0, 1.0], SearchMode::BestFirst, 20);
        assert!(matches!(out, PlanOutcome::NoPlan { .. }));
        // Pruning repeated predictions does not change the answer; deep searches end.
        for start in [
            array![1.0, 0.0, 0.0, 0.0, 0.0],
            array![0.0, 1.0, 0.0, 0.0, 0.0],
        ] {
            let (PlanOutcome::Plan(a), PlanOutcome::Plan(b)) = (
                run(start.clone(), SearchMode::BreadthFirst, 20),
                run(start, SearchMode::BestFirst, 20),
            ) else {
                panic!()
            };
            assert_eq!(a.actions, b.actions);
        }
        let no_prune = PlannerParams {
            repeat_tolerance: 1e-300,
            ..PlannerParams::default()
        };
        let ms = matrices();
        let refs: Vec<(Primitive, &Array2<f64>)> = ms.iter().map(|(a, p)| (*a, p)).collect();
        let goal = array![0.0, 0.0, 0.0, 1.0, 0.0];
        let start = array![1.0, 0.0, 0.0, 0.0, 0.0];
        let PlanOutcome::Plan(p) = plan(
            start.view(),
            goal.view(),
            &refs,
            4,
            &no_prune.checked().unwrap(),
        )
        .unwrap() else {
            panic!()
        };
        assert_eq!(p.actions, [Mate, Insert]);
    }

    #[test]
    fn the_config_names_of_the_modes_and_tests_are_their_vocabulary() {
        unbolt_schemas::assert_serde_names::<SearchMode>();
        unbolt_schemas::assert_serde_names::<DeviationTest>();
    }

    #[test]
    fn the_two_deviation_tests() {
        let params = PlannerParams::default();
        // A prediction with ⊥ mass (index 2): the observed outcome is the one it hoped for.
        let predicted = array![0.0, 0.5, 0.5];
        let observed = array![0.0, 1.0, 0.0];
        let (d, replan) = params.deviation(observed.view(), predicted.view(), 2);
        assert!(d < 1e-2 && !replan, "conditioned: {d}");
        let paper = PlannerParams {
            deviation_test: DeviationTest::Paper,
            ..params
        };
        let (d, replan) = paper.deviation(observed.view(), predicted.view(), 2);
        assert!(
            (d - 2f64.ln()).abs() < 1e-2 && replan,
            "paper: {d} > ε_goal 0.1"
        );
    }

    #[test]
    fn a_start_at_the_goal_needs_no_action() {
        let PlanOutcome::Plan(p) =
            run(array![0.0, 0.0, 0.0, 1.0, 0.0], SearchMode::BreadthFirst, 3)
        else {
            panic!()
        };
        assert!(p.actions.is_empty() && p.meets_goal);
    }
}
