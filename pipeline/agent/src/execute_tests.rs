//! Tests of `execute.rs`.

use std::cell::RefCell;
use std::collections::VecDeque;
use unbolt_run::{Check, Checked};
use unbolt_schemas::Symbol;

use ndarray::{Array1, Array2};
use unbolt_sim::{RgbImage, SimParams, StaticType};
use unbolt_symbols::{
    DemoStep, EncoderRef, GmmParams, Observed, Operators, OperatorsFile, build_matrices, fit_gmm,
};

use super::*;
use crate::grounding::Grounding;
use unbolt_belief::{BeliefMode, BeliefParams, BottomRule};
use unbolt_params::GroundingViews;

/// Operators over two clusters, c0 "misaligned" and c1 "aligned", from AID and AMID
/// demonstrations.
fn operators() -> Operators {
    operators_from(false)
}

/// The same, with an AMMID demonstration too when `retry` (a Mate that left the
/// tool misaligned): Mate from c0 then leads to c1 with 2/3 and to c0 with 1/3.
fn operators_from(retry: bool) -> Operators {
    let step = |a: Option<Primitive>, o| DemoStep {
        action: a,
        observed: o,
    };
    let tail = |d: &mut Vec<DemoStep>| {
        d.push(step(Some(Primitive::Insert), Observed::Symbol(Symbol::S1)));
        d.push(step(
            Some(Primitive::Disassemble),
            Observed::Symbol(Symbol::S2),
        ));
    };
    let mut aid = vec![
        step(None, Observed::Symbol(Symbol::S0)),
        step(Some(Primitive::Approach), Observed::Image(1)),
    ];
    tail(&mut aid);
    let mut amid = vec![
        step(None, Observed::Symbol(Symbol::S0)),
        step(Some(Primitive::Approach), Observed::Image(0)),
        step(Some(Primitive::Mate), Observed::Image(1)),
    ];
    tail(&mut amid);
    let mut demos = vec![aid, amid];
    if retry {
        let mut ammid = vec![
            step(None, Observed::Symbol(Symbol::S0)),
            step(Some(Primitive::Approach), Observed::Image(0)),
            step(Some(Primitive::Mate), Observed::Image(0)),
            step(Some(Primitive::Mate), Observed::Image(1)),
        ];
        tail(&mut ammid);
        demos.push(ammid);
    }
    let m = build_matrices(2, &demos).unwrap();
    let points = Array2::from_shape_fn((40, 2), |(i, j)| {
        (i % 2) as f64 * 5.0 + ((i * 7 + j * 3) % 11) as f64 * 0.1
    });
    let gmm = fit_gmm(&points, 2, &GmmParams::default(), 0).unwrap();
    let file = OperatorsFile::new(
        &m,
        gmm,
        EncoderRef {
            path: "model".into(),
            hash: "test".into(),
        },
        serde_json::json!({}),
    );
    Operators::from_file(file).unwrap()
}

/// Operators of three clusters (c0 misaligned and clear, c1 aligned and clear, c2
/// blocked) from the four minimal demonstrations AID, AMID, APID, APMID.
fn three_states() -> Operators {
    use Primitive::*;
    let demo = |images: &[(Primitive, usize)]| {
        let mut d = vec![DemoStep {
            action: None,
            observed: Observed::Symbol(Symbol::S0),
        }];
        d.extend(images.iter().map(|&(a, c)| DemoStep {
            action: Some(a),
            observed: Observed::Image(c),
        }));
        d.extend(
            [(Insert, Symbol::S1), (Disassemble, Symbol::S2)].map(|(a, s)| DemoStep {
                action: Some(a),
                observed: Observed::Symbol(s),
            }),
        );
        d
    };
    let demos = [
        demo(&[(Approach, 1)]),
        demo(&[(Approach, 0), (Mate, 1)]),
        demo(&[(Approach, 2), (Push, 1)]),
        demo(&[(Approach, 2), (Push, 0), (Mate, 1)]),
    ];
    let m = build_matrices(3, &demos).unwrap();
    let points = Array2::from_shape_fn((60, 2), |(i, j)| {
        (i % 3) as f64 * 5.0 + ((i * 7 + j * 3) % 11) as f64 * 0.1
    });
    let gmm = fit_gmm(&points, 3, &GmmParams::default(), 0).unwrap();
    let encoder = EncoderRef {
        path: "model".into(),
        hash: "test".into(),
    };
    let file = OperatorsFile::new(&m, gmm, encoder, serde_json::json!({}));
    Operators::from_file(file).unwrap()
}

/// Returns the scripted distributions, one per image, in order.
struct Scripted {
    operators: Operators,
    /// PSG over the clusters, one per image.
    queue: RefCell<VecDeque<Vec<f64>>>,
}

impl Ground for Scripted {
    fn operators(&self) -> &Operators {
        &self.operators
    }
    fn ground(&self, _image: &RgbImage) -> Result<Grounding, AgentError> {
        let psg = self
            .queue
            .borrow_mut()
            .pop_front()
            .expect("script too short");
        let mut distribution = Array1::zeros(self.operators.space().len());
        for (c, p) in psg.iter().enumerate() {
            distribution[c] = *p;
        }
        Ok(Grounding {
            mu: vec![0.0, 0.0],
            distribution,
            log_scores: psg.iter().map(|p| p.ln()).collect(),
            familiarity: Familiarity {
                log_likelihood: 0.0,
                unfamiliar: false,
            },
        })
    }
}

/// `p`, checked (the tests' parameters are valid).
fn checked<P: Check>(p: P) -> Checked<P>
where
    P::Error: std::fmt::Debug,
{
    p.checked().unwrap()
}

fn sim(ty: StaticType, index: u64) -> Simulator {
    let mut p = SimParams::default();
    p.scenario.static_type = Some(ty);
    Simulator::start(&checked(p), 77, index).unwrap()
}

#[test]
fn an_observation_that_deviates_triggers_a_replan() {
    // After Approach: misaligned; after the first Mate: still misaligned (the plan
    // predicted aligned); after the second Mate: aligned.
    let g = scripted(false, &[0, 0, 1]);
    let params = PlannerParams::default();
    // The learned P^a alone (what the episode shows would change the second plan).
    let t = ami(&g, &LEARNED_ONLY, &params);
    let actions: Vec<Primitive> = t.steps.iter().map(|s| s.action).collect();
    use Primitive::*;
    assert_eq!(actions, [Approach, Mate, Mate, Insert], "{t:#?}");
    assert!(t.steps[0].predicted.is_none() && !t.steps[0].replanned);
    assert_eq!(t.steps[0].plan, [Mate, Insert]);
    assert!(t.steps[0].plan_meets_goal);
    // The first Mate's outcome deviates from the prediction: a re-plan.
    assert!(t.steps[1].kl_deviation.unwrap() > params.deviation_epsilon);
    assert!(t.steps[1].replanned);
    assert!(!t.steps[2].replanned && t.steps[2].kl_deviation.unwrap() < 1e-6);
    assert_eq!(t.replans, 1);
    // The simulator's truth decides the end: AMI, in fact aligned after the first
    // Mate (the script misreported it), so the second Mate was unnecessary and the
    // episode is rigorous by neither definition.
    assert!(t.success && t.rectified_success && !t.first_success);
    assert_eq!(t.minimal_actions, 3);
    let necessary: Vec<bool> = t.steps.iter().map(|s| s.necessary.unwrap()).collect();
    assert_eq!(necessary, [true, true, false, true]);
    assert_eq!(t.unnecessary_actions, 1);
    assert_eq!(t.sequence(), "AMmI");
    assert!(!t.rigorous_success && !t.strict_rigorous_success);
    assert!(!t.budget_exhausted);
}

/// One-hot grounding into `clusters`, one per image.
fn scripted(retry: bool, clusters: &[usize]) -> Scripted {
    let psgs: Vec<[f64; 2]> = clusters
        .iter()
        .map(|&c| if c == 0 { [1.0, 0.0] } else { [0.0, 1.0] })
        .collect();
    scripted_psg(retry, &psgs)
}

/// Grounding into the PSGs `psgs` (over c0 misaligned, c1 aligned), one per image.
fn scripted_psg(retry: bool, psgs: &[[f64; 2]]) -> Scripted {
    Scripted {
        operators: operators_from(retry),
        queue: RefCell::new(psgs.iter().map(|p| p.to_vec()).collect()),
    }
}

/// The learned P^a alone (no update from what the episode shows).
const LEARNED_ONLY: ExecParams = ExecParams {
    goal: Goal::S1,
    step_budget: 10,
    experience_weight: 0.0,
    loop_fallback: 3,
    insert_loop_fallback: 0,
    on_loop: LoopResponse::Sequence,
    views: GroundingViews::Image,
    belief: LAST_IMAGE,
};

/// The belief of the paper: the last observation.
const LAST_IMAGE: BeliefParams = BeliefParams {
    mode: BeliefMode::LastImage,
    trust: 0.5,
    bottom: BottomRule::Stay,
    unfamiliar_weight: 0.5,
};

/// The learned P^a alone, the belief filtered with trust `trust`.
fn filtered(trust: f64) -> ExecParams {
    ExecParams {
        belief: BeliefParams {
            mode: BeliefMode::Filter,
            trust,
            ..LAST_IMAGE
        },
        ..LEARNED_ONLY
    }
}

/// AMI, in truth aligned after the first Mate; the camera reads the image after it as
/// 0.6 misaligned, then the one after a second Mate as aligned.
const UNSURE_AFTER_MATE: [[f64; 2]; 3] = [[0.9, 0.1], [0.6, 0.4], [0.1, 0.9]];

#[test]
fn the_filter_trusts_the_operators_over_an_unsure_image() {
    use Primitive::*;
    let planner = PlannerParams::default();
    let alone = ami(
        &scripted_psg(false, &UNSURE_AFTER_MATE),
        &LEARNED_ONLY,
        &planner,
    );
    assert_eq!(alone.sequence(), "AMmI", "{alone:#?}");
    // Mate from a misaligned state always aligned in the demonstrations: with trust
    // 0.8 the belief after it is aligned, whatever the unsure image says.
    let t = ami(
        &scripted_psg(false, &UNSURE_AFTER_MATE),
        &filtered(0.8),
        &planner,
    );
    let actions: Vec<Primitive> = t.steps.iter().map(|s| s.action).collect();
    assert_eq!(actions, [Approach, Mate, Insert], "{t:#?}");
    assert!(t.rigorous_success && t.first_success);
    let after_mate = t.steps[1].belief.as_ref().unwrap();
    assert!(after_mate.prediction[1] > 0.99, "{after_mate:?}");
    assert!(after_mate.likelihood[0] > after_mate.likelihood[1]);
    assert!(after_mate.posterior[1] > 0.8, "{after_mate:?}");
    assert!((after_mate.posterior.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    assert_eq!(
        t.steps[1].observed_distribution[0], 0.6,
        "the camera's reading is kept"
    );
    // s1 is read exactly: the belief is sure.
    assert_eq!(t.steps[2].belief.as_ref().unwrap().entropy_bits, 0.0);
}

#[test]
fn a_filter_with_no_trust_decides_as_the_last_image() {
    let planner = PlannerParams::default();
    let alone = ami(
        &scripted_psg(false, &UNSURE_AFTER_MATE),
        &LEARNED_ONLY,
        &planner,
    );
    let untrusting = ami(
        &scripted_psg(false, &UNSURE_AFTER_MATE),
        &filtered(0.0),
        &planner,
    );
    assert_eq!(alone.sequence(), untrusting.sequence());
    for (a, b) in alone.steps.iter().zip(&untrusting.steps) {
        let (pa, pb) = (
            &a.belief.as_ref().unwrap().posterior,
            &b.belief.as_ref().unwrap().posterior,
        );
        assert!(
            pa.iter().zip(pb).all(|(x, y)| (x - y).abs() < 1e-9),
            "{pa:?} {pb:?}"
        );
    }
}

/// The default planner settings in contingent mode.
fn contingent() -> PlannerParams {
    PlannerParams {
        mode: unbolt_symbols::SearchMode::Contingent,
        ..PlannerParams::default()
    }
}

/// Our policy on static AMI episode 0 (seed 77) with scripted grounding.
fn ami(g: &Scripted, exec: &ExecParams, planner: &PlannerParams) -> EpisodeTrace {
    run_episode(
        &mut sim(StaticType::Ami, 0),
        Policy::Ours,
        Some(g),
        &checked(*exec),
        &checked(*planner),
    )
    .unwrap()
}

#[test]
fn a_policy_follows_its_branches_where_a_sequence_replans() {
    use Primitive::*;
    // After Approach: misaligned; after the first Mate still misaligned; then aligned.
    let clusters = [0, 0, 1];
    let contingent = contingent();
    let run =
        |planner: &PlannerParams| ami(&scripted(true, &clusters), &ExecParams::default(), planner);
    let t = run(&contingent);
    let actions: Vec<Primitive> = t.steps.iter().map(|s| s.action).collect();
    assert_eq!(actions, [Approach, Mate, Mate, Insert], "{t:#?}");
    // The misaligned outcome of Mate is a branch of the policy: no re-plan.
    assert_eq!(t.replans, 0, "{t:#?}");
    assert!(t.success && t.first_success);
    assert_eq!(t.steps[1].branch, Some(0));
    assert_eq!(t.steps[2].branch, Some(1));
    assert_eq!(
        t.steps[0].plan,
        [Mate, Insert],
        "the policy's most probable line"
    );
    // Algorithm 1's sequence Mate → Insert predicts aligned after Mate (2/3): the
    // misaligned image deviates (KL ≈ 1.1 > 1) and it plans again.
    let line = run(&PlannerParams::default());
    assert_eq!(line.replans, 1);
    assert!(line.success && !line.first_success);
}

#[test]
fn a_soft_observation_over_a_policys_branches_is_not_a_deviation() {
    use Primitive::*;
    // Calibrated PSG: after Approach more misaligned than not, after Mate more
    // aligned than not; both outcomes of Mate are branches of the policy.
    let psgs = [[0.7, 0.3], [0.35, 0.65]];
    let contingent = contingent();
    let t = ami(
        &scripted_psg(true, &psgs),
        &ExecParams::default(),
        &contingent,
    );
    let actions: Vec<Primitive> = t.steps.iter().map(|s| s.action).collect();
    assert_eq!(actions, [Approach, Mate, Insert], "{t:#?}");
    // All of the observation's mass is on anticipated states: −ln 1 = 0.
    assert!(t.steps[1].kl_deviation.unwrap() < 1e-9, "{t:#?}");
    assert_eq!((t.replans, t.steps[1].branch), (0, Some(1)));
    assert!(t.first_success);
    // The paper's test compares it with the branch's one state and plans again.
    let paper = PlannerParams {
        deviation_test: unbolt_symbols::DeviationTest::Paper,
        ..contingent
    };
    let t = ami(&scripted_psg(true, &psgs), &ExecParams::default(), &paper);
    assert!(t.steps[1].replanned && !t.first_success, "{t:#?}");
}

#[test]
fn a_policy_that_loops_gives_way_to_a_sequence() {
    use Primitive::*;
    // Mate keeps "failing" three times (grounded misaligned again), then aligned.
    let contingent = contingent();
    let clusters = [0, 0, 0, 0, 1];
    let exec = ExecParams {
        on_loop: LoopResponse::Sequence,
        ..ExecParams::default()
    };
    let t = ami(&scripted(true, &clusters), &exec, &contingent);
    let actions: Vec<Primitive> = t.steps.iter().map(|s| s.action).collect();
    assert_eq!(
        actions,
        [Approach, Mate, Mate, Mate, Mate, Insert],
        "{t:#?}"
    );
    // The third time Mate leaves c0 as it was, the policy gives way: one re-plan.
    assert_eq!(exec.loop_fallback, 3);
    let replanned: Vec<bool> = t.steps.iter().map(|s| s.replanned).collect();
    assert_eq!(
        replanned,
        [false, false, false, true, false, false],
        "{t:#?}"
    );
    assert!(t.success && t.rectified_success);
    // Without the fallback the policy's own branch retries Mate: no re-plan at all.
    let never = ExecParams {
        loop_fallback: 0,
        ..exec
    };
    let t = ami(&scripted(true, &clusters), &never, &contingent);
    assert_eq!(t.replans, 0, "{t:#?}");
}

#[test]
fn a_state_the_camera_keeps_misreading_is_doubted() {
    use Primitive::*;
    // AMI: the first Mate aligns the tool, but the camera keeps reading "misaligned".
    let clusters = [0; 8];
    let contingent = contingent();
    let doubt = ExecParams::default();
    assert_eq!(doubt.on_loop, LoopResponse::Escalate);
    let t = ami(&scripted(true, &clusters), &doubt, &contingent);
    let actions: Vec<Primitive> = t.steps.iter().map(|s| s.action).collect();
    // The third Mate that leaves c0 as it was: c0 is doubted, and the image is
    // taken to be what Mate from c0 predicts among the trusted states (c1 alone).
    assert_eq!(actions, [Approach, Mate, Mate, Mate, Insert], "{t:#?}");
    let doubted: Vec<Option<usize>> = t.steps.iter().map(|s| s.doubted).collect();
    assert_eq!(doubted, [None, None, None, Some(0), None], "{t:#?}");
    let believed = t.steps[3].believed_distribution.as_ref().unwrap();
    assert!((believed[1] - 1.0).abs() < 1e-12, "{believed:?}");
    // The raw reading is kept beside it.
    assert_eq!(t.steps[3].observed_distribution[0], 1.0);
    assert!(t.steps[3].replanned);
    assert_eq!(t.doubted_states, 1);
    assert!(t.success && !t.budget_exhausted, "{t:#?}");
    // Falling back to a sequence instead (Mate → Insert from c0) costs one Mate more.
    let sequence = ExecParams {
        on_loop: LoopResponse::Sequence,
        ..ExecParams::default()
    };
    let t = ami(&scripted(true, &clusters), &sequence, &contingent);
    let actions: Vec<Primitive> = t.steps.iter().map(|s| s.action).collect();
    assert_eq!(
        actions,
        [Approach, Mate, Mate, Mate, Mate, Insert],
        "{t:#?}"
    );
    assert_eq!(t.doubted_states, 0);
}

#[test]
fn a_loop_that_comes_back_on_a_doubted_state_escalates_the_doubt() {
    use Primitive::*;
    // API: the bolt is blocked, but every image reads "aligned and clear" (c1), the
    // second reading "misaligned" (c0) just above "blocked" (c2).
    let misread = || Scripted {
        operators: three_states(),
        queue: RefCell::new(vec![vec![0.06, 0.9, 0.04]; 12].into()),
    };
    let run = |on_loop| {
        let exec = ExecParams {
            on_loop,
            ..ExecParams::default()
        };
        let mut sim = sim(StaticType::Api, 0);
        run_episode(
            &mut sim,
            Policy::Ours,
            Some(&misread()),
            &checked(exec),
            &checked(contingent()),
        )
        .unwrap()
    };
    // Doubt: three failed Inserts rule c1 out, the second reading says Mate, and from
    // there the prediction (Mate aligns) brings c1 back: Push is never tried.
    let t = run(LoopResponse::Doubt);
    assert!(
        !t.steps.iter().any(|s| s.action == Push),
        "{}",
        t.sequence()
    );
    assert!(!t.success && t.budget_exhausted && t.doubted_states == 1);
    // Escalate: the loop on c1 comes back after Mate, so c0 is doubted too (the
    // state the episode believed most among the trusted ones), c2 is left, and the
    // agent pushes.
    let t = run(LoopResponse::Escalate);
    let doubted: Vec<usize> = t.steps.iter().filter_map(|s| s.doubted).collect();
    assert_eq!(doubted, [1, 0], "{}", t.sequence());
    let first_push = t.steps.iter().position(|s| s.action == Push);
    let escalated = t.steps.iter().position(|s| s.doubted == Some(0));
    assert_eq!(first_push, escalated.map(|i| i + 1), "{}", t.sequence());
    assert_eq!(
        t.steps[first_push.unwrap()].necessary,
        Some(true),
        "{}",
        t.sequence()
    );
}

#[test]
fn a_failed_insert_doubts_the_reading_at_once() {
    use Primitive::*;
    // API: the bolt is blocked, but every image reads "aligned and clear" (c1).
    let run = |insert_loop_fallback| {
        let exec = ExecParams {
            insert_loop_fallback,
            ..ExecParams::default()
        };
        let misread = Scripted {
            operators: three_states(),
            queue: RefCell::new(vec![vec![0.06, 0.9, 0.04]; 12].into()),
        };
        run_episode(
            &mut sim(StaticType::Api, 0),
            Policy::Ours,
            Some(&misread),
            &checked(exec),
            &checked(PlannerParams::default()),
        )
        .unwrap()
    };
    let doubt_at = |t: &EpisodeTrace| t.steps.iter().position(|s| s.doubted == Some(1));
    // The default: the first Insert that leaves c1 as it was rules c1 out.
    assert_eq!(ExecParams::default().insert_loop_fallback, 1);
    let t = run(1);
    assert_eq!(t.steps[1].action, Insert, "{}", t.sequence());
    assert_eq!(doubt_at(&t), Some(1), "{}", t.sequence());
    assert_ne!(t.steps[2].action, Insert, "{}", t.sequence());
    // 0: Insert counts as any primitive, three unchanged outcomes
    // (`execute.loop_fallback`).
    let t = run(0);
    assert!(t.sequence().starts_with("Aiii"), "{}", t.sequence());
    assert_eq!(doubt_at(&t), Some(3), "{}", t.sequence());
}

#[test]
fn the_last_trusted_state_is_never_doubted() {
    let g = scripted(false, &[0]);
    let (exec, planner) = (ExecParams::default(), checked(PlannerParams::default()));
    let mut episode = Episode::new("e".into(), Policy::Ours, Some(&g), &exec, &planner).unwrap();
    assert!(episode.doubt_for_test(0), "c0 of two clusters");
    assert!(!episode.doubt_for_test(0), "c0 again");
    assert!(!episode.doubt_for_test(1), "c1 is the last trusted one");
    let s0 = g.operators.space().symbol(Symbol::S0);
    assert!(!episode.doubt_for_test(s0), "a symbol is no cluster");
    assert_eq!(episode.trace.doubted_states, 1);
}

#[test]
fn an_episode_that_never_gets_there_exhausts_its_budget() {
    // Every Mate "fails" (the grounding keeps saying misaligned), and the agent plans
    // with the learned P^a alone, which says Mate always aligns: it re-plans Mate
    // until the budget runs out.
    let t = ami(
        &scripted(false, &[0; 12]),
        &LEARNED_ONLY,
        &PlannerParams::default(),
    );
    assert!(!t.success && t.budget_exhausted && !t.no_plan, "{t:#?}");
    assert_eq!(t.actions, LEARNED_ONLY.step_budget);
    // What the episode shows breaks the loop: after a few failed Mates, "misaligned"
    // is what Mate is expected to give, the plan goes on to Insert, and here the
    // tool was in fact aligned.
    let t = ami(
        &scripted(false, &[0; 12]),
        &ExecParams::default(),
        &PlannerParams::default(),
    );
    assert!(
        !t.budget_exhausted && t.actions < LEARNED_ONLY.step_budget,
        "{t:#?}"
    );
}

#[test]
fn what_an_episode_shows_updates_its_transition_model() {
    // Mate from c0 was demonstrated to reach c1 always; after it is seen to leave c0
    // twice, with w = 0.25 the row is (e_c1 + 0.25·2·e_c0) / (1 + 0.25·2).
    let g = scripted(false, &[0]);
    let exec = ExecParams::default();
    let planner = checked(PlannerParams::default());
    let mut episode = Episode::new("e".into(), Policy::Ours, Some(&g), &exec, &planner).unwrap();
    let space = g.operators.space();
    let c0 = space.one_hot(0);
    episode.observe_for_test(Primitive::Mate, &c0, &c0);
    episode.observe_for_test(Primitive::Mate, &c0, &c0);
    let mate = episode.transition_for_test(Primitive::Mate);
    assert!((mate[[0, 0]] - 0.5 / 1.5).abs() < 1e-12, "{mate}");
    assert!((mate[[0, 1]] - 1.0 / 1.5).abs() < 1e-12, "{mate}");
    assert!((mate.row(0).sum() - 1.0).abs() < 1e-12);
    // Other rows keep the learned values.
    assert_eq!(mate.row(1), g.operators.transition(Primitive::Mate).row(1));
}

#[test]
fn a_state_with_no_demonstrated_way_out_ends_with_no_plan() {
    // ⊥ as the goal of nothing: ground into ⊥ itself.
    let operators = operators();
    let bottom = operators.space().bottom();
    let mut into_bottom = vec![0.0; bottom + 1];
    into_bottom[bottom] = 1.0;
    let g = Scripted {
        operators,
        queue: RefCell::new(VecDeque::from([into_bottom])),
    };
    let t = run_episode(
        &mut sim(StaticType::Ai, 1),
        Policy::Ours,
        Some(&g),
        &checked(ExecParams::default()),
        &checked(PlannerParams::default()),
    )
    .unwrap();
    assert!(t.no_plan && !t.success);
    assert_eq!(t.actions, 1);
}

#[test]
fn the_baseline_never_looks() {
    let run = |t, policy| {
        run_episode(
            &mut sim(t, 2),
            policy,
            None,
            &checked(ExecParams::default()),
            &checked(PlannerParams::default()),
        )
    };
    let ai = run(StaticType::Ai, Policy::Baseline).unwrap();
    assert!(ai.success && ai.rigorous_success && ai.actions == 2);
    let ami = run(StaticType::Ami, Policy::Baseline).unwrap();
    assert!(!ami.success && ami.actions == 2);
    assert!(run(StaticType::Ai, Policy::Ours).is_err());
}
