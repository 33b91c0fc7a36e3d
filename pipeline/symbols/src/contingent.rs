//! Contingent planning (docs/design.md §5, `plan.mode = "contingent"`): a policy that branches
//! on the state grounding returns after each primitive, instead of one sequence.
//!
//! After primitive a from state i, the next observation is one of the states j with
//! P^a[i, j] ≥ `plan.branch_floor`; ⊥ is never observed (it is the mass no demonstration
//! knows). Outcomes below the floor are left out of the policy: they count as not
//! reaching the goal, and an observation there falls outside the tree, so execution
//! plans again. The AND-OR search over (state, primitives left) is solved exactly by
//! dynamic programming:
//!
//! V_d(goal) = 1,  V_0(i) = 0,  V_d(i) = max_a Σ_{j ∈ branches(i, a)} P^a[i, j] · V_{d−1}(j)
//!
//! the probability of observing the goal within d primitives; ties (within 1e-12) go to
//! the smaller expected number of primitives E_d(i) = 1 + Σ_j P^a[i, j] · E_{d−1}(j)
//! (E of the goal and of a leaf is 0), then to the earlier primitive. The first primitive
//! is chosen the same way on the start distribution s (s·P^a), which need not be one
//! state; every later decision is from one state, the branch that was observed.
//! Predictions with at least `plan.bottom_prune` on ⊥ are never chosen, as in the linear
//! modes. The policy meets the goal test when D(goal ‖ (V on the goal, 1 − V on ⊥)) ≤
//! `plan.goal_epsilon`, the test of Algorithm 1 applied to the policy's outcome.

use ndarray::{Array1, Array2, ArrayView1};
use serde::Serialize;
use unbolt_schemas::Primitive;

use crate::kl_divergence;
use crate::planner::PlannerParams;

/// One decision of a policy: the primitive, its prediction and the branches after it.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The primitive.
    pub action: Primitive,
    /// The distribution it predicts (s·P^a).
    pub predicted: Array1<f64>,
    /// The states that may be observed after it (probability ≥ the floor), most
    /// probable first.
    pub branches: Vec<(usize, f64)>,
    /// Probability of reaching the goal from here under the policy.
    pub goal_probability: f64,
    /// Expected number of primitives from here, this one included.
    pub expected_primitives: f64,
}

/// What the policy says after a decision was followed by an observed state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Next<'a> {
    /// The goal was observed.
    Goal,
    /// The branch's decision.
    Act(&'a Decision),
    /// The state is not one of the decision's branches: plan again.
    Outside,
    /// The depth bound is used up: plan again.
    Horizon,
    /// No primitive leads to the goal from the observed state within what is left.
    Stuck,
}

/// A policy over what grounding returns, with its probability of reaching the goal.
#[derive(Debug, Clone, PartialEq)]
pub struct ContingentPlan {
    /// The first decision, from the start distribution; none when the start already
    /// meets the goal test.
    pub root: Option<Decision>,
    /// `decisions[d][i]`: the decision from state i with d primitives left (none: the
    /// goal, ⊥, or no primitive reaches the goal within d).
    decisions: Vec<Vec<Option<Decision>>>,
    /// The goal state.
    pub goal_state: usize,
    /// Probability that the policy reaches the goal (1 when the start meets the test).
    pub goal_probability: f64,
    /// Expected number of primitives under the policy.
    pub expected_primitives: f64,
    /// Whether that probability passes the goal test.
    pub meets_goal: bool,
    /// Predictions computed.
    pub expanded: usize,
    /// The depth bound the root was planned with.
    pub max_depth: usize,
}

/// The values V_{d−1} and E_{d−1} a decision with d primitives left is chosen against.
struct Values {
    value: Vec<f64>,
    expected: Vec<f64>,
}

/// The best decision from `s` against `next`, or none when no primitive reaches the goal.
fn decide(
    s: ArrayView1<f64>,
    actions: &[(Primitive, &Array2<f64>)],
    next: &Values,
    bottom: usize,
    params: &PlannerParams,
    expanded: &mut usize,
) -> Option<Decision> {
    let mut best: Option<Decision> = None;
    for (action, p) in actions {
        let predicted = s.dot(*p);
        *expanded += 1;
        if predicted[bottom] >= params.bottom_prune {
            continue;
        }
        let mut branches: Vec<(usize, f64)> = predicted
            .iter()
            .enumerate()
            .filter(|(j, q)| *j != bottom && **q >= params.branch_floor && **q > 0.0)
            .map(|(j, q)| (j, *q))
            .collect();
        branches.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let goal_probability: f64 = branches.iter().map(|(j, q)| q * next.value[*j]).sum();
        let expected_primitives = 1.0
            + branches
                .iter()
                .map(|(j, q)| q * next.expected[*j])
                .sum::<f64>();
        let wins = best.as_ref().is_none_or(|b| {
            goal_probability > b.goal_probability + 1e-12
                || (goal_probability > b.goal_probability - 1e-12
                    && expected_primitives < b.expected_primitives - 1e-12)
        });
        if wins {
            best = Some(Decision {
                action: *action,
                predicted,
                branches,
                goal_probability,
                expected_primitives,
            });
        }
    }
    best.filter(|d| d.goal_probability > 0.0)
}

/// Plans a policy from `start` to the one-hot `goal` (its largest entry is the goal
/// state) with the transition matrices of `actions`; `bottom` is the index of ⊥.
/// `params` are checked by the caller ([`crate::plan`]).
pub(crate) fn plan_contingent(
    start: ArrayView1<f64>,
    goal: ArrayView1<f64>,
    actions: &[(Primitive, &Array2<f64>)],
    bottom: usize,
    params: &PlannerParams,
) -> ContingentPlan {
    let n = start.len();
    let goal_state = crate::argmax(goal);
    let mut expanded = 0usize;
    let mut plan = ContingentPlan {
        root: None,
        decisions: vec![vec![None; n]],
        goal_state,
        goal_probability: 1.0,
        expected_primitives: 0.0,
        meets_goal: true,
        expanded: 0,
        max_depth: params.max_depth,
    };
    if kl_divergence(goal, start, params.smoothing_delta) <= params.goal_epsilon {
        return plan;
    }
    let mut values = Values {
        value: (0..n)
            .map(|i| f64::from(u8::from(i == goal_state)))
            .collect(),
        expected: vec![0.0; n],
    };
    for _left in 1..params.max_depth {
        let mut row = vec![None; n];
        let mut next = Values {
            value: values.value.clone(),
            expected: values.expected.clone(),
        };
        for (i, slot) in row.iter_mut().enumerate() {
            if i == goal_state || i == bottom {
                continue;
            }
            let mut one = Array1::zeros(n);
            one[i] = 1.0;
            *slot = decide(one.view(), actions, &values, bottom, params, &mut expanded);
            let (v, e) = slot
                .as_ref()
                .map_or((0.0, 0.0), |d| (d.goal_probability, d.expected_primitives));
            next.value[i] = v;
            next.expected[i] = e;
        }
        plan.decisions.push(row);
        values = next;
    }
    plan.root = decide(start, actions, &values, bottom, params, &mut expanded);
    plan.expanded = expanded;
    let (v, e) = plan
        .root
        .as_ref()
        .map_or((0.0, 0.0), |d| (d.goal_probability, d.expected_primitives));
    plan.goal_probability = v;
    plan.expected_primitives = e;
    let mut outcome = Array1::zeros(n);
    outcome[goal_state] = v;
    outcome[bottom] = 1.0 - v;
    plan.meets_goal =
        kl_divergence(goal, outcome.view(), params.smoothing_delta) <= params.goal_epsilon;
    plan
}

impl ContingentPlan {
    /// What to do after `decision`, taken with `left` primitives left (itself
    /// included), was followed by the observed state `observed`.
    pub fn after(&self, decision: &Decision, left: usize, observed: usize) -> Next<'_> {
        if !decision.branches.iter().any(|(j, _)| *j == observed) {
            return Next::Outside;
        }
        if observed == self.goal_state {
            return Next::Goal;
        }
        let Some(remaining) = left.checked_sub(1).filter(|r| *r > 0) else {
            return Next::Horizon;
        };
        match self
            .decisions
            .get(remaining)
            .and_then(|row| row.get(observed))
        {
            Some(Some(d)) => Next::Act(d),
            _ => Next::Stuck,
        }
    }

    /// The most probable line of the policy from `decision` (with `left` primitives
    /// left): its primitives, following the most probable branch each time.
    pub fn likely_line(&self, decision: &Decision, left: usize) -> Vec<Primitive> {
        let mut line = vec![decision.action];
        let (mut at, mut left) = (decision, left);
        while let Some((j, _)) = at.branches.first() {
            match self.after(at, left, *j) {
                Next::Act(d) => {
                    line.push(d.action);
                    at = d;
                    left -= 1;
                }
                _ => break,
            }
        }
        line
    }

    /// The policy as a tree with state names, at most `max_nodes` decisions (deeper
    /// branches are marked truncated).
    pub fn tree(&self, names: &[String], max_nodes: usize) -> PolicyTree {
        let mut budget = max_nodes;
        PolicyTree {
            goal_probability: self.goal_probability,
            expected_primitives: self.expected_primitives,
            meets_goal: self.meets_goal,
            expanded: self.expanded,
            root: self
                .root
                .as_ref()
                .map(|d| self.node(d, self.max_depth, names, &mut budget)),
        }
    }

    fn node(
        &self,
        decision: &Decision,
        left: usize,
        names: &[String],
        budget: &mut usize,
    ) -> PolicyNode {
        *budget = budget.saturating_sub(1);
        let name = |j: usize| names.get(j).cloned().unwrap_or_else(|| format!("#{j}"));
        let branches = decision
            .branches
            .iter()
            .map(|(j, q)| {
                let then = match self.after(decision, left, *j) {
                    Next::Goal => Then::Goal,
                    Next::Act(_) if *budget == 0 => Then::Truncated,
                    Next::Act(d) => Then::Act(Box::new(self.node(d, left - 1, names, budget))),
                    Next::Horizon => Then::Replan {
                        reason: "depth bound".into(),
                    },
                    Next::Stuck | Next::Outside => Then::Replan {
                        reason: "no primitive reaches the goal within the depth left".into(),
                    },
                };
                PolicyBranch {
                    state: name(*j),
                    probability: *q,
                    then,
                }
            })
            .collect();
        PolicyNode {
            action: decision.action,
            goal_probability: decision.goal_probability,
            expected_primitives: decision.expected_primitives,
            branches,
        }
    }
}

/// A policy written out as a tree (what `unbolt plan` prints and `--json` writes).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyTree {
    /// Probability of reaching the goal.
    pub goal_probability: f64,
    /// Expected number of primitives.
    pub expected_primitives: f64,
    /// Whether it passes the goal test.
    pub meets_goal: bool,
    /// Predictions computed.
    pub expanded: usize,
    /// The first decision (none: the start meets the goal test).
    pub root: Option<PolicyNode>,
}

/// One decision of a [`PolicyTree`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyNode {
    /// The primitive.
    pub action: Primitive,
    /// Probability of reaching the goal from here.
    pub goal_probability: f64,
    /// Expected number of primitives from here.
    pub expected_primitives: f64,
    /// What may be observed after it.
    pub branches: Vec<PolicyBranch>,
}

/// One observed state after a decision, and what follows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyBranch {
    /// The state's name.
    pub state: String,
    /// Its predicted probability.
    pub probability: f64,
    /// What the policy does then.
    pub then: Then,
}

/// What follows a branch.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum Then {
    /// The goal is reached.
    Goal,
    /// The next decision.
    Act(Box<PolicyNode>),
    /// Execution plans again there.
    Replan {
        /// Why.
        reason: String,
    },
    /// Left out of the written tree (too many decisions).
    Truncated,
}

impl PolicyTree {
    /// The tree as indented text, one decision or branch a line.
    pub fn render(&self) -> String {
        let mut out = String::new();
        if let Some(root) = &self.root {
            render_node(root, 1, &mut out);
        }
        out
    }
}

fn render_node(node: &PolicyNode, depth: usize, out: &mut String) {
    let pad = "  ".repeat(depth);
    out.push_str(&format!(
        "{pad}{} (goal p {:.3}, {:.2} primitives expected)\n",
        node.action, node.goal_probability, node.expected_primitives
    ));
    for b in &node.branches {
        let head = format!("{pad}  if {} ({:.2}):", b.state, b.probability);
        match &b.then {
            Then::Goal => out.push_str(&format!("{head} goal\n")),
            Then::Replan { reason } => out.push_str(&format!("{head} plan again ({reason})\n")),
            Then::Truncated => out.push_str(&format!("{head} …\n")),
            Then::Act(next) => {
                out.push_str(&format!("{head}\n"));
                render_node(next, depth + 2, out);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::to_bottom;
    use Primitive::*;
    use ndarray::array;

    /// States: 0 misaligned, 1 aligned, 2 blocked, 3 s1, 4 ⊥ (the planner tests' model,
    /// with a Push that may leave the bolt blocked).
    fn matrices() -> Vec<(Primitive, Array2<f64>)> {
        vec![
            (Mate, to_bottom(&[(0, 1, 0.9), (0, 0, 0.1)])),
            (Push, to_bottom(&[(2, 0, 0.5), (2, 1, 0.4), (2, 2, 0.1)])),
            (Insert, to_bottom(&[(1, 3, 1.0)])),
        ]
    }

    fn policy(start: Array1<f64>, depth: usize) -> ContingentPlan {
        let ms = matrices();
        let refs: Vec<(Primitive, &Array2<f64>)> = ms.iter().map(|(a, p)| (*a, p)).collect();
        let params = PlannerParams {
            max_depth: depth,
            branch_floor: 0.05,
            ..PlannerParams::default()
        };
        plan_contingent(
            start.view(),
            array![0.0, 0.0, 0.0, 1.0, 0.0].view(),
            &refs,
            4,
            &params,
        )
    }

    #[test]
    fn from_blocked_the_policy_branches_on_what_push_shows() {
        let p = policy(array![0.0, 0.0, 1.0, 0.0, 0.0], 4);
        let root = p.root.clone().unwrap();
        assert_eq!(root.action, Push);
        assert_eq!(root.branches, vec![(0, 0.5), (1, 0.4), (2, 0.1)]);
        // Misaligned: Mate, then Insert when aligned (depth 4: Push, Mate, Mate?, Insert).
        let Next::Act(mate) = p.after(&root, 4, 0) else {
            panic!("misaligned after Push must have a decision")
        };
        assert_eq!(mate.action, Mate);
        let Next::Act(insert) = p.after(mate, 3, 1) else {
            panic!()
        };
        assert_eq!(insert.action, Insert);
        assert_eq!(p.after(insert, 2, 3), Next::Goal);
        // Aligned: Insert at once.
        let Next::Act(insert) = p.after(&root, 4, 1) else {
            panic!()
        };
        assert_eq!(insert.action, Insert);
        // Still blocked: Push again.
        let Next::Act(again) = p.after(&root, 4, 2) else {
            panic!()
        };
        assert_eq!(again.action, Push);
        // s1 is not a branch of Push: outside the tree.
        assert_eq!(p.after(&root, 4, 3), Next::Outside);
    }

    #[test]
    fn the_policy_probability_is_the_one_computed_by_hand() {
        // Depth 3 from blocked: Push (0.5 misaligned, 0.4 aligned, 0.1 blocked), then
        // misaligned: Mate → aligned 0.9 (then Insert: 1 primitive left, reaches the goal
        // only if it is the last one) ... with 2 left after Push:
        //   V_2(misaligned) = 0.9 · V_1(aligned) = 0.9 · 1 = 0.9 (Mate, Insert)
        //   V_2(aligned)    = 1 (Insert)
        //   V_2(blocked)    = Push then one left: 0.4 · V_1(aligned) = 0.4
        // V_3(blocked) = 0.5 · 0.9 + 0.4 · 1 + 0.1 · 0.4 = 0.89.
        let p = policy(array![0.0, 0.0, 1.0, 0.0, 0.0], 3);
        assert!(
            (p.goal_probability - 0.89).abs() < 1e-12,
            "{}",
            p.goal_probability
        );
        // E: Push 1 + 0.5·E(Mate: 1 + 0.9·1 + 0.1·0) + 0.4·1 + 0.1·E(Push: 1 + 0.4·1 + ...)
        // with E_1(·) = 1 for a decision, 0 for the goal and for no decision.
        let e_mate = 1.0 + 0.9 * 1.0; // from misaligned with 2 left: Mate then aligned → Insert (1)
        let e_push = 1.0 + 0.4 * 1.0; // from blocked with 2 left: Push, then aligned → Insert
        let expected = 1.0 + 0.5 * e_mate + 0.4 * 1.0 + 0.1 * e_push;
        assert!((p.expected_primitives - expected).abs() < 1e-12);
        assert!(!p.meets_goal, "0.89 is below the 0.1-nat goal test");
        // Deeper, the retries make it better than any single sequence (0.5 at best).
        let deep = policy(array![0.0, 0.0, 1.0, 0.0, 0.0], 6);
        assert!(deep.goal_probability > 0.95, "{}", deep.goal_probability);
        assert!(deep.meets_goal);
    }

    #[test]
    fn no_policy_when_nothing_reaches_the_goal_and_none_needed_at_the_goal() {
        let stuck = policy(array![0.0, 0.0, 0.0, 0.0, 1.0], 6);
        assert!(stuck.root.is_none());
        assert_eq!(stuck.goal_probability, 0.0);
        assert!(!stuck.meets_goal);
        let done = policy(array![0.0, 0.0, 0.0, 1.0, 0.0], 6);
        assert!(done.root.is_none() && done.meets_goal);
        assert_eq!(done.goal_probability, 1.0);
    }

    #[test]
    fn the_depth_bound_ends_the_tree() {
        let p = policy(array![1.0, 0.0, 0.0, 0.0, 0.0], 1);
        // One primitive from misaligned cannot reach s1: no policy.
        assert!(p.root.is_none());
        let p = policy(array![1.0, 0.0, 0.0, 0.0, 0.0], 2);
        let root = p.root.clone().unwrap();
        assert_eq!(root.action, Mate);
        // After Mate with 1 left the tree still says Insert from aligned...
        assert!(matches!(p.after(&root, 2, 1), Next::Act(d) if d.action == Insert));
        // ...and nothing from misaligned (one primitive cannot do it).
        assert_eq!(p.after(&root, 2, 0), Next::Stuck);
        assert_eq!(p.likely_line(&root, 2), vec![Mate, Insert]);
        let text = p.tree(&names(), 100).render();
        assert!(text.contains("Mate (goal p 0.900"), "{text}");
        assert!(text.contains("if aligned (0.90):"), "{text}");
        assert!(text.contains("if s1 (1.00): goal"), "{text}");
    }

    fn names() -> Vec<String> {
        ["misaligned", "aligned", "blocked", "s1", "⊥"]
            .map(String::from)
            .to_vec()
    }

    #[test]
    fn the_written_tree_respects_its_node_budget() {
        let p = policy(array![0.0, 0.0, 1.0, 0.0, 0.0], 8);
        let small = p.tree(&names(), 2);
        let json = serde_json::to_string(&small).unwrap();
        assert!(json.contains("\"kind\":\"truncated\""), "{json}");
        assert!(p.tree(&names(), 10_000).render().lines().count() > small.render().lines().count());
    }
}
