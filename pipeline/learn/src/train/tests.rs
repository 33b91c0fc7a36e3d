//! The train stage on the fixture run directory: same seed, same bytes; resuming; the
//! recorded config; refused and damaged checkpoints.

use indicatif::ProgressBar;
use unbolt_run::{Classify, Failure, RunDir, RunOptions, StageError, layout};
use unbolt_schemas::{TrainLogRow, read_rows};

use super::*;
use crate::fixture;

fn options() -> RunOptions {
    RunOptions::new("test", "test").forced(true)
}

#[allow(clippy::result_large_err)]
fn train(
    run: &RunDir,
    params: TrainParams,
    resume: bool,
) -> Result<TrainSummary, StageError<LearnError>> {
    let _rng = crate::tch_rng_lock();
    let bar = ProgressBar::hidden();
    unbolt_run::run(run, &TrainStage::new(params, resume, &bar), &options()).map(|d| d.summary)
}

fn bytes(run: &RunDir, rel: &str) -> Vec<u8> {
    std::fs::read(run.path(rel)).unwrap()
}

/// The log without its timing column.
fn log_values(run: &RunDir, rel: &str) -> Vec<(u32, Vec<u64>)> {
    read_rows::<TrainLogRow>(&run.path(rel))
        .unwrap()
        .into_iter()
        .map(|r| {
            (
                r.epoch,
                r.measures()[..11]
                    .iter()
                    .map(|(_, v)| v.to_bits())
                    .collect(),
            )
        })
        .collect()
}

/// What this guarantees: on one machine, the same seed, config and build train the same
/// weights to the bit (libtorch on the CPU, in one process or two). Not across CPU types:
/// libtorch picks its kernels by what the CPU has, so another CPU trains other last bits
/// (docs/guide/libtorch-and-gpus.md, results across machines).
#[test]
fn regression_training_is_bit_identical_for_one_seed() {
    let (_a, run_a) = fixture::run_dir();
    let (_b, run_b) = fixture::run_dir();
    let sa = train(&run_a, fixture::train_params(2), false).unwrap();
    let sb = train(&run_b, fixture::train_params(2), false).unwrap();
    assert_eq!(
        sa.final_train_total.to_bits(),
        sb.final_train_total.to_bits()
    );
    assert!(sa.final_train_total.is_finite());
    for rel in [
        "model/vae.safetensors",
        "model/config.json",
        "checkpoints/train/latest.json",
        "checkpoints/train/epoch-0001/vae.safetensors",
    ] {
        assert_eq!(bytes(&run_a, rel), bytes(&run_b, rel), "{rel}");
    }
    let log = log_values(&run_a, "model/training_log.parquet");
    assert_eq!(log, log_values(&run_b, "model/training_log.parquet"));
    assert_eq!(log.len(), 3, "the row before training and one per epoch");
    let mut other = fixture::train_params(2);
    other.seed = 1;
    let (_c, run_c) = fixture::run_dir();
    train(&run_c, other, false).unwrap();
    assert_ne!(
        bytes(&run_a, "model/vae.safetensors"),
        bytes(&run_c, "model/vae.safetensors"),
        "another seed trains another network"
    );
}

#[test]
fn resuming_continues_after_the_latest_checkpoint_and_keeps_the_last_two() {
    let (_dir, run) = fixture::run_dir();
    train(&run, fixture::train_params(2), false).unwrap();
    let s = train(&run, fixture::train_params(4), true).unwrap();
    assert_eq!((s.resumed_from_epoch, s.epochs), (2, 4));
    let root = run.path(layout::CHECKPOINTS.path);
    let mut kept: Vec<String> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    kept.sort();
    assert_eq!(kept, ["epoch-0003", "epoch-0004", "latest.json"]);
    let latest: serde_json::Value =
        serde_json::from_slice(&bytes(&run, "checkpoints/train/latest.json")).unwrap();
    assert_eq!(latest["epoch"], 4);
    assert_eq!(latest["dir"], "epoch-0004");
    let epochs: Vec<u32> = log_values(&run, "model/training_log.parquet")
        .into_iter()
        .map(|r| r.0)
        .collect();
    assert_eq!(
        epochs,
        [0, 1, 2, 3, 4],
        "the resumed log goes on from the old one"
    );
}

#[test]
fn regression_the_recorded_config_keeps_its_shape() {
    // The manifest's config as the closure-API stage recorded it for default parameters
    // (d_m 40).
    let expected = serde_json::json!({"train": {
        "arch": null, "batch_size": 24, "device": "auto", "epochs": 10,
        "jitter": {"brightness": 0.04, "contrast": 0.08, "mirror": true}, "learning_rate": 0.001,
        "loss": {"alpha": 10.0, "beta": 1.0, "margin_dm": 40.0}, "pairs_per_epoch": 0,
        "preset": "small", "relation_mix": [1.0, 1.0, 1.0], "seed": 0,
        "validation_fraction": 0.1, "loader_buffer_mib": 512, "precision": "auto",
        "schedule": "constant", "warmup_share": 0.3, "patience": 0, "memory_format": "contiguous"
    }});
    let bar = ProgressBar::hidden();
    let stage = TrainStage::new(TrainParams::default(), false, &bar);
    assert_eq!(serde_json::to_value(stage.params()).unwrap(), expected);
    let (_dir, run) = fixture::run_dir();
    train(&run, fixture::train_params(1), false).unwrap();
    let manifest = run.manifest(TRAIN_STAGE).unwrap().unwrap();
    assert_eq!(
        manifest.config,
        serde_json::json!({ "train": fixture::train_params(1) })
    );
}

#[test]
fn a_bad_parameter_is_named_before_anything_runs() {
    let (_dir, run) = fixture::run_dir();
    let mut p = fixture::train_params(1);
    p.batch_size = 1;
    let err = train(&run, p, false).unwrap_err();
    assert!(
        matches!(&err, StageError::Params { source, .. } if source.key == "train.batch_size"),
        "{err}"
    );
    assert_eq!(err.failure(), Failure::BadConfig);
    assert!(!run.path(layout::CHECKPOINTS.path).exists());
}

#[test]
fn a_checkpoint_of_another_config_or_with_damaged_weights_is_refused() {
    let (_dir, run) = fixture::run_dir();
    train(&run, fixture::train_params(1), false).unwrap();
    let mut other = fixture::train_params(2);
    other.loss.alpha = 0.5;
    let err = train(&run, other, true).unwrap_err();
    assert!(
        matches!(fixture::stage_failure(&err), LearnError::OtherConfig { .. }),
        "{err}"
    );
    assert_eq!(err.failure(), Failure::BadInput);

    std::fs::write(
        run.path("checkpoints/train/epoch-0001/vae.safetensors"),
        b"not weights",
    )
    .unwrap();
    let err = train(&run, fixture::train_params(2), true).unwrap_err();
    let source = fixture::stage_failure(&err);
    assert!(matches!(source, LearnError::BadWeights { .. }), "{source}");
    assert!(
        std::error::Error::source(source).is_some(),
        "libtorch's reason is kept"
    );
    assert_eq!(err.failure(), Failure::BadInput);

    std::fs::write(run.path("checkpoints/train/latest.json"), b"{").unwrap();
    let err = train(&run, fixture::train_params(2), true).unwrap_err();
    assert!(
        matches!(fixture::stage_failure(&err), LearnError::BadRecord { .. }),
        "{err}"
    );
}

#[test]
fn regression_a_skipped_stage_reports_the_summary_it_ran_with() {
    // The fixture has no independent pairs: their L1 distances are NaN, null in JSON.
    let (_dir, run) = fixture::run_dir();
    let ran = train(&run, fixture::train_params(1), false).unwrap();
    assert!(ran.l1_after[2].is_nan());
    let _rng = crate::tch_rng_lock();
    let bar = ProgressBar::hidden();
    let stage = TrainStage::new(fixture::train_params(1), false, &bar);
    let skipped = unbolt_run::run(&run, &stage, &RunOptions::new("test", "test")).unwrap();
    assert!(!skipped.ran);
    assert_eq!(
        serde_json::to_value(&skipped.summary).unwrap(),
        serde_json::to_value(&ran).unwrap()
    );
}

#[test]
fn a_one_cycle_schedule_trains_other_weights_and_resumes_only_for_the_same_epochs() {
    let one_cycle = |epochs| TrainParams {
        schedule: unbolt_params::Schedule::OneCycle,
        ..fixture::train_params(epochs)
    };
    let (_a, constant) = fixture::run_dir();
    train(&constant, fixture::train_params(2), false).unwrap();
    let (_b, run) = fixture::run_dir();
    let s = train(&run, one_cycle(2), false).unwrap();
    assert!(s.final_train_total.is_finite());
    assert_ne!(
        bytes(&constant, "model/vae.safetensors"),
        bytes(&run, "model/vae.safetensors"),
        "the schedule changes the steps"
    );
    let (_c, again) = fixture::run_dir();
    train(&again, one_cycle(2), false).unwrap();
    assert_eq!(
        bytes(&run, "model/vae.safetensors"),
        bytes(&again, "model/vae.safetensors"),
        "the same seed, the same weights"
    );
    // Under a schedule the rate at a step depends on the number of epochs, so a
    // checkpoint of a two-epoch run does not continue into a four-epoch one.
    let err = train(&run, one_cycle(4), true).unwrap_err();
    assert!(
        matches!(fixture::stage_failure(&err), LearnError::OtherConfig { .. }),
        "{err}"
    );
}

fn log_row(epoch: u32, val_relation: f64) -> TrainLogRow {
    TrainLogRow {
        epoch,
        val_relation,
        ..before_row([0.0; 3])
    }
}

#[test]
fn patience_runs_out_that_many_epochs_after_the_lowest_validation_relation_loss() {
    let log: Vec<TrainLogRow> = [(0, f64::NAN), (1, 5.0), (2, 3.0), (3, 4.0), (4, 3.5)]
        .into_iter()
        .map(|(e, v)| log_row(e, v))
        .collect();
    assert!(!patience_ran_out(&log, 0), "0 trains every epoch");
    assert!(!patience_ran_out(&log, 3), "the best was two epochs ago");
    assert!(patience_ran_out(&log, 2));
    assert!(patience_ran_out(&log, 1));
    assert!(
        !patience_ran_out(&log[..3], 1),
        "the last epoch is the best"
    );
    assert!(!patience_ran_out(&log[..1], 1), "nothing trained yet");
}

#[test]
fn a_run_that_stops_early_ends_where_its_patience_ran_out() {
    let (_dir, run) = fixture::run_dir();
    let p = TrainParams {
        patience: 1,
        ..fixture::train_params(6)
    };
    let s = train(&run, p, false).unwrap();
    let log = read_rows::<TrainLogRow>(&run.path("model/training_log.parquet")).unwrap();
    let last = log.last().unwrap().epoch;
    assert_eq!(s.epochs, last);
    assert_eq!(s.stopped_early, last < 6);
    // Patience is looked at before each epoch: it had not run out before any epoch that
    // ran, and had after the last one when training stopped early.
    for end in 1..log.len() {
        assert!(!patience_ran_out(&log[..end], 1), "before epoch {end}");
    }
    if s.stopped_early {
        assert!(patience_ran_out(&log, 1));
    }
}

#[test]
fn the_summary_names_the_precision_auto_resolved_to() {
    let (_dir, run) = fixture::run_dir();
    let p = TrainParams {
        precision: unbolt_params::Precision::Auto,
        ..fixture::train_params(1)
    };
    let s = train(&run, p, false).unwrap();
    // The kernel's own list of the CPU's features, not the detection the stage uses.
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let has_bf16 = cpuinfo
        .lines()
        .filter(|l| l.starts_with("flags"))
        .any(|l| l.split_whitespace().any(|f| f == "avx512_bf16"));
    assert_eq!(s.precision, if has_bf16 { "bf16" } else { "fp32" });
}

#[test]
fn a_channels_last_run_trains_validates_and_writes_a_model_that_loads() {
    let (_dir, run) = fixture::run_dir();
    let p = TrainParams {
        memory_format: unbolt_params::MemoryFormat::ChannelsLast,
        ..fixture::train_params(2)
    };
    let s = train(&run, p, false).unwrap();
    assert_eq!(s.memory_format, "channels-last");
    // (The fixture's validation split has no independent pair: that one is NaN.)
    assert!(
        s.l1_after[..2].iter().all(|v| v.is_finite()),
        "{:?}",
        s.l1_after
    );
    // The model and the checkpoints are written contiguous, so they load as any model.
    let _rng = crate::tch_rng_lock();
    crate::load_model(&run.path(layout::MODEL.path), tch::Device::Cpu).unwrap();
    drop(_rng);
    let resumed = train(
        &run,
        TrainParams {
            memory_format: unbolt_params::MemoryFormat::ChannelsLast,
            ..fixture::train_params(3)
        },
        true,
    )
    .unwrap();
    assert_eq!(resumed.resumed_from_epoch, 2);
}
