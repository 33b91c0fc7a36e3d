//! Sample rows of every table, for the tables' tests: a null in each nullable column
//! somewhere, and each word of the small vocabularies.

use crate::*;

pub(crate) fn episodes() -> Vec<EpisodeRow> {
    vec![
        EpisodeRow {
            episode_id: "static-s0-e000001".into(),
            source_file: "raw/demos-0000.mcap".into(),
            scenario: "static".into(),
            seed: Some(7),
            episode_index: Some(1),
            sigma_mm: None,
            requested_type: Some("AMI".parse().unwrap()),
            sequence_type: "AMID".parse().unwrap(),
            num_steps: 5,
            num_images: 2,
            final_symbol: Symbol::S2,
            start_time_ns: 17,
        },
        EpisodeRow {
            episode_id: "obstacle-s0-e000002".into(),
            source_file: "raw/demos-0001.mcap".into(),
            scenario: "obstacle".into(),
            seed: None,
            episode_index: None,
            sigma_mm: Some(2.5),
            requested_type: None,
            sequence_type: "APMID".parse().unwrap(),
            num_steps: 6,
            num_images: 3,
            final_symbol: Symbol::S1,
            start_time_ns: -3,
        },
    ]
}

pub(crate) fn steps() -> Vec<StepRow> {
    let step = |step, action, observation, symbol, image_id, log_time_ns| StepRow {
        episode_id: "e".into(),
        step,
        action,
        observation,
        symbol,
        image_id,
        log_time_ns,
    };
    vec![
        step(0, None, ObservationKind::Symbol, Some(Symbol::S0), None, 1),
        step(
            1,
            Some(Primitive::Approach),
            ObservationKind::Image,
            None,
            Some(4),
            2,
        ),
        step(
            2,
            Some(Primitive::Disassemble),
            ObservationKind::Symbol,
            Some(Symbol::S2),
            None,
            3,
        ),
    ]
}

pub(crate) fn images() -> Vec<ImageRow> {
    vec![
        ImageRow {
            image_id: 4,
            episode_id: "e".into(),
            step: 1,
            width: 1,
            height: 1,
            encoding: "rgb8".into(),
            data: vec![1, 2, 3],
        },
        ImageRow {
            image_id: 1 << 32,
            episode_id: "f".into(),
            step: 2,
            width: 2,
            height: 1,
            encoding: "rgb8".into(),
            data: vec![9, 8, 7, 6, 5, 4],
        },
    ]
}

pub(crate) fn truth() -> Vec<GroundTruthRow> {
    vec![
        GroundTruthRow {
            episode_id: "e".into(),
            step: 1,
            bolt_offset_x_mm: 0.5,
            bolt_offset_y_mm: -0.25,
            misalignment_mm: 0.56,
            aligned: true,
            blocked: false,
            socket_fitted: false,
            bolt_removed: false,
            obstacle_present: true,
        },
        GroundTruthRow {
            episode_id: "e".into(),
            step: 2,
            bolt_offset_x_mm: 0.0,
            bolt_offset_y_mm: 1.0,
            misalignment_mm: 1.0,
            aligned: false,
            blocked: true,
            socket_fitted: true,
            bolt_removed: true,
            obstacle_present: false,
        },
    ]
}

pub(crate) fn classes() -> Vec<ClassRow> {
    let class = |image_id, step, suffix: &str, class_id, group_id| ClassRow {
        image_id,
        episode_id: "e".into(),
        step,
        suffix: suffix.into(),
        class_id,
        sequence_type: "AMID".parse().unwrap(),
        position: step,
        group_id,
    };
    vec![class(4, 1, "MID", 2, 0), class(5, 2, "ID", 1, 1)]
}

pub(crate) fn class_relations() -> Vec<ClassRelationRow> {
    let rel = |class_a, class_b, suffix_a: &str, suffix_b: &str, relation, image_pairs| {
        ClassRelationRow {
            class_a,
            class_b,
            suffix_a: suffix_a.into(),
            suffix_b: suffix_b.into(),
            relation,
            image_pairs,
        }
    };
    vec![
        rel(0, 0, "D", "D", Relation::Inclusive, 10),
        rel(0, 1, "D", "ID", Relation::Exclusive, 3),
        rel(1, 2, "ID", "MID", Relation::Independent, 0),
    ]
}

pub(crate) fn pairs() -> Vec<PairRow> {
    vec![
        PairRow {
            image_a: 1,
            image_b: 2,
            relation: Relation::Inclusive,
        },
        PairRow {
            image_a: 1,
            image_b: 3,
            relation: Relation::Independent,
        },
    ]
}

pub(crate) fn log_row(epoch: u32, v: [f64; 12]) -> TrainLogRow {
    TrainLogRow {
        epoch,
        train_total: v[0],
        train_reconstruction: v[1],
        train_kl: v[2],
        train_relation: v[3],
        val_total: v[4],
        val_reconstruction: v[5],
        val_kl: v[6],
        val_relation: v[7],
        l1_inclusive: v[8],
        l1_exclusive: v[9],
        l1_independent: v[10],
        images_per_sec: v[11],
    }
}

pub(crate) fn training_log(nan: f64) -> Vec<TrainLogRow> {
    let first = [nan, nan, nan, nan, nan, nan, nan, nan, 1.0, 2.0, 3.0, nan];
    vec![
        log_row(0, first),
        log_row(1, std::array::from_fn(|i| i as f64 * 0.5)),
    ]
}

pub(crate) fn latents() -> Vec<LatentRow> {
    vec![
        LatentRow {
            image_id: 1,
            mu: vec![0.5, -1.0],
            logvar: vec![0.0, 0.1],
            model_hash: "h".into(),
        },
        LatentRow {
            image_id: 2,
            mu: vec![1.5, 2.0],
            logvar: vec![-0.3, 0.2],
            model_hash: "h".into(),
        },
    ]
}

pub(crate) fn sweep() -> Vec<SweepTableRow> {
    vec![
        SweepTableRow {
            k: 4,
            inertia: 1.5,
            incorrect: 3,
            incorrect_rate: 0.01,
            transition_entropy_bits: 0.2,
        },
        SweepTableRow {
            k: 5,
            inertia: 1.25,
            incorrect: 0,
            incorrect_rate: 0.0,
            transition_entropy_bits: 0.1,
        },
    ]
}

pub(crate) fn labels() -> Vec<ClusterLabelRow> {
    let label = |k, image_id, cluster| ClusterLabelRow {
        k,
        image_id,
        cluster,
    };
    vec![label(2, 7, 1), label(3, 7, 2)]
}

pub(crate) fn psg() -> Vec<PsgRow> {
    vec![
        PsgRow {
            image_id: 7,
            cluster: 1,
            psg: vec![0.25, 0.75, 0.0],
        },
        PsgRow {
            image_id: 8,
            cluster: 0,
            psg: vec![0.5, 0.25, 0.25],
        },
    ]
}

pub(crate) fn evaluations() -> Vec<EvalEpisodeRow> {
    let ours = EvalEpisodeRow {
        experiment: "static".into(),
        policy: Policy::Ours,
        scenario: "static".into(),
        condition: "AMI".into(),
        sigma_mm: 0.0,
        k: 4,
        episode_id: "static-s1-e000001".into(),
        success: true,
        first_success: false,
        rectified_success: true,
        rigorous_success: false,
        strict_rigorous_success: false,
        actions: 5,
        sequence: "AMmID".into(),
        unnecessary_actions: 1,
        minimal_actions: 3,
        replans: 1,
        below_threshold_plans: 0,
        no_plan: false,
        budget_exhausted: false,
        unfamiliar_images: 1,
        doubted_states: 1,
        belief_entropy_bits: PerStep(vec![0.2, 1.1, 0.4, 0.0, 0.0]),
    };
    let baseline = EvalEpisodeRow {
        experiment: "dynamic".into(),
        policy: Policy::Baseline,
        scenario: "bolt-shift".into(),
        condition: "2.5".into(),
        sigma_mm: 2.5,
        k: 0,
        episode_id: "bolt-shift-s1-e000002".into(),
        success: false,
        first_success: false,
        rectified_success: false,
        rigorous_success: false,
        strict_rigorous_success: false,
        actions: 10,
        sequence: "AMIiiiiiii".into(),
        unnecessary_actions: 7,
        minimal_actions: 4,
        replans: 0,
        below_threshold_plans: 2,
        no_plan: false,
        budget_exhausted: true,
        unfamiliar_images: 0,
        doubted_states: 0,
        belief_entropy_bits: PerStep::default(),
    };
    vec![ours, baseline]
}
