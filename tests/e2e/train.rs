//! `unbolt train` on tiny data: the model directory and its manifest, resuming from the
//! last checkpoint, a damaged checkpoint, and a network that does not fit the images.

use std::path::Path;

use predicates::prelude::*;

use crate::support::unbolt_in;

/// A config for a very small training run (one epoch of two batches, a tiny network).
pub const TINY_TRAIN: &str = "[train]\nepochs = 1\nbatch_size = 4\npairs_per_epoch = 8\nvalidation_fraction = 0.3\n[train.arch]\ninput_px = 64\nheader_channels = 4\nencoder_modules = 3\nencoder_downsamplings = 3\npool_kernel_px = 2\nlatent_dim = 8\ncbam_reduction = 4\n";

/// A run directory with 12 simulated episodes ingested and related, and a config for a
/// very small training run.
fn prepared() -> (tempfile::TempDir, std::path::PathBuf) {
    prepared_with("12")
}

/// [`prepared`] with another number of episodes.
fn prepared_with(episodes: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("unbolt.toml");
    std::fs::write(&config, TINY_TRAIN).unwrap();
    let run = dir.path().join("run");
    unbolt_in(&run)
        .args(["-q", "simulate", "--episodes", episodes])
        .assert()
        .success();
    for stage in ["ingest", "relate"] {
        unbolt_in(&run).args(["-q", stage]).assert().success();
    }
    (dir, config)
}

fn train(run: &Path, config: &Path, extra: &[&str]) -> assert_cmd::assert::Assert {
    unbolt_in(run)
        .arg("--config")
        .arg(config)
        .arg("train")
        .args(extra)
        .assert()
}

fn log_epochs(run: &Path) -> usize {
    // The training log has one row per epoch plus the row before training.
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("manifests/train.json")).unwrap()).unwrap();
    manifest["summary"]["epochs"].as_u64().unwrap() as usize
}

#[test]
fn train_writes_a_model_and_resumes_from_its_checkpoint() {
    let (dir, config) = prepared();
    let run = dir.path().join("run");
    train(&run, &config, &["--device", "cpu"])
        .success()
        .stderr(predicate::str::contains("trained 1 epochs"));
    for file in [
        "model/vae.safetensors",
        "model/config.json",
        "model/training_log.parquet",
        "checkpoints/train/latest.json",
    ] {
        assert!(run.join(file).exists(), "{file}");
    }
    assert_eq!(log_epochs(&run), 1);
    unbolt_in(&run)
        .args(["embed", "--device", "cpu"])
        .assert()
        .success()
        .stderr(predicate::str::contains("latents of 8 dimensions"));
    let embed: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("manifests/embed.json")).unwrap()).unwrap();
    let ingest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("manifests/ingest.json")).unwrap()).unwrap();
    assert_eq!(
        embed["summary"]["images"], ingest["summary"]["images"],
        "one latent per image"
    );
    assert_eq!(embed["summary"]["model_hash"].as_str().unwrap().len(), 64);
    train(&run, &config, &["--device", "cpu"])
        .success()
        .stderr(predicate::str::contains("up to date"));
    // Two more epochs from the checkpoint of epoch 1.
    train(
        &run,
        &config,
        &["--device", "cpu", "--epochs", "3", "--resume"],
    )
    .success()
    .stderr(predicate::str::contains("epoch 3/3"));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("manifests/train.json")).unwrap()).unwrap();
    assert_eq!(manifest["summary"]["resumed_from_epoch"], 1);
    assert_eq!(manifest["summary"]["epochs"], 3);
    assert!(
        !run.join("checkpoints/train/epoch-0001").exists(),
        "only the last two checkpoints are kept"
    );
}

#[test]
fn a_damaged_checkpoint_is_a_clear_error() {
    let (dir, config) = prepared();
    let run = dir.path().join("run");
    train(&run, &config, &["--device", "cpu"]).success();
    std::fs::write(
        run.join("checkpoints/train/epoch-0001/vae.safetensors"),
        b"not weights",
    )
    .unwrap();
    train(
        &run,
        &config,
        &["--device", "cpu", "--epochs", "2", "--resume"],
    )
    .code(3)
    .stderr(
        predicate::str::contains("checkpoint").and(predicate::str::contains("vae.safetensors")),
    );
    // A checkpoint from another config is refused, not silently reused.
    train(
        &run,
        &config,
        &[
            "--device", "cpu", "--epochs", "2", "--resume", "--alpha", "0.5",
        ],
    )
    .code(3)
    .stderr(predicate::str::contains("another config"));
}

#[test]
fn resuming_on_other_data_is_refused_and_resuming_with_no_checkpoint_says_so() {
    let (dir, config) = prepared();
    let run = dir.path().join("run");
    train(&run, &config, &["--device", "cpu", "--resume"])
        .success()
        .stderr(predicate::str::contains("--resume found no checkpoint"));
    let model: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("model/config.json")).unwrap()).unwrap();
    let train_manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("manifests/train.json")).unwrap()).unwrap();
    assert_eq!(
        model["data"]["inputs"], train_manifest["inputs"],
        "the model records the hashes of what it was trained on"
    );
    assert!(
        model["data"]["image"].is_object(),
        "and the image preparation"
    );
    // The dataset is replaced by other demonstrations; the checkpoint stays.
    unbolt_in(&run)
        .args(["-q", "simulate", "--episodes", "12", "--seed", "8"])
        .assert()
        .success();
    for stage in ["ingest", "relate"] {
        unbolt_in(&run).args(["-q", stage]).assert().success();
    }
    train(
        &run,
        &config,
        &["--device", "cpu", "--epochs", "2", "--resume"],
    )
    .code(3)
    .stderr(
        predicate::str::contains("trained on other data")
            .and(predicate::str::contains("dataset/images")),
    );
}

#[test]
fn a_network_that_does_not_fit_the_images_is_named_before_training() {
    let (dir, config) = prepared();
    let run = dir.path().join("run");
    // The paper's preset replaces [train.arch]: a 256 px network for 64 px images.
    train(&run, &config, &["--preset", "paper"])
        .code(3)
        .stderr(predicate::str::contains(
            "is 64×64 rgb8, the network expects 256×256 rgb8",
        ));
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[train.arch]\ninput_px = 48\n").unwrap();
    unbolt_in(&run)
        .arg("--config")
        .arg(&bad)
        .arg("train")
        .assert()
        .code(2)
        .stderr(predicate::str::contains("arch.input_px"));
    let no_cuda_here = !std::path::Path::new("/dev/nvidia0").exists();
    if no_cuda_here {
        train(&run, &config, &["--device", "cuda"])
            .code(2)
            .stderr(predicate::str::contains("no CUDA device"));
    }
}

/// A dataset larger than the loader's buffer trains from windows of row groups, the
/// same weights for the same seed, and in bf16 as well.
#[test]
fn a_dataset_larger_than_the_loader_buffer_trains_from_windows() {
    // About 1.5 MiB of 64×64 images, above the 1 MiB buffer.
    let (dir, config) = prepared_with("60");
    let run = dir.path().join("run");
    let small_buffer = [
        "--device",
        "cpu",
        "--precision",
        "fp32",
        "--set",
        "train.loader_buffer_mib=1",
    ];
    train(&run, &config, &small_buffer)
        .success()
        .stderr(predicate::str::contains(
            "do not fit the loader's buffer of 1 MiB",
        ));
    let weights = || std::fs::read(run.join("model/vae.safetensors")).unwrap();
    let first = weights();
    train(&run, &config, &[&small_buffer[..], &["--force"]].concat()).success();
    assert_eq!(first, weights(), "another run of the same seed");
    train(
        &run,
        &config,
        &[
            &small_buffer[..2],
            &small_buffer[4..],
            &["--precision", "bf16"],
        ]
        .concat(),
    )
    .success()
    .stderr(predicate::str::contains("trained 1 epochs"));
    assert_ne!(first, weights(), "bf16 trains other weights");
    unbolt_in(&run)
        .args(["-q", "embed", "--device", "cpu"])
        .assert()
        .success();
}

#[test]
fn a_dataset_too_small_for_the_defaults_says_why_at_each_stage() {
    // Four demonstrations, 8 images: no independent pairs, and no class with the 12
    // images state discovery needs.
    let (dir, config) = prepared_with("4");
    let run = dir.path().join("run");
    let out = train(&run, &config, &["--device", "cpu"]).success();
    let log = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(log.contains("independent no validation pairs"), "{log}");
    assert!(!log.contains("NaN"), "{log}");
    unbolt_in(&run).args(["-q", "embed"]).assert().success();
    unbolt_in(&run).arg("cluster").assert().code(3).stderr(
        predicate::str::contains("cluster.discovery.min_class_images")
            .and(predicate::str::contains("at least 12 images"))
            .and(predicate::str::contains("has 4")),
    );
    // More states than the latents separate into: said, not only listed as sizes.
    unbolt_in(&run)
        .args([
            "--set",
            "cluster.rule=incorrect-sequences",
            "--set",
            "cluster.k=6",
        ])
        .arg("cluster")
        .assert()
        .success()
        .stderr(predicate::str::contains("clusters are empty"));
}

/// A re-train killed at each point of its first checkpoint save (the new checkpoint
/// written, moved into the place of the earlier run's, recorded in `latest.json`):
/// the earlier checkpoint or the new one is always complete, and `--resume` resumes.
#[test]
fn a_kill_inside_a_checkpoint_save_leaves_a_checkpoint_to_resume_from() {
    let (dir, config) = prepared();
    let template = dir.path().join("run");
    train(&template, &config, &["--device", "cpu"]).success();
    for step in 1..=3 {
        let work = tempfile::tempdir().unwrap();
        let run = work.path().join("run");
        crate::faults::copy_tree(&template, &run);
        unbolt_in(&run)
            .arg("--config")
            .arg(&config)
            .args(["--force", "train", "--device", "cpu", "--epochs", "2"])
            .env("UNBOLT_FAULT_CHECKPOINT_STEP", step.to_string())
            .assert()
            .failure()
            .stderr(predicate::str::contains(format!("checkpoint step {step}")));
        train(
            &run,
            &config,
            &["--device", "cpu", "--epochs", "2", "--resume"],
        )
        .success()
        .stderr(predicate::str::contains("trained 2 epochs"));
        assert_eq!(log_epochs(&run), 2, "step {step}");
    }
}

/// A dataset ingested again with another image preparation after training: embed, a
/// plan from a dataset image and the latents view refuse, naming both preparations and
/// the way out, instead of mixing cropped latents with an uncropped model.
#[test]
fn a_dataset_prepared_otherwise_than_the_model_was_trained_on_is_refused() {
    let (dir, config) = prepared();
    let run = dir.path().join("run");
    train(&run, &config, &["--device", "cpu"]).success();
    unbolt_in(&run).args(["-q", "embed"]).assert().success();
    unbolt_in(&run)
        .args(["-q", "ingest", "--crop-px", "48", "--resize-px", "64"])
        .assert()
        .success();
    let refused = || {
        predicate::str::contains("was trained on images prepared as")
            .and(predicate::str::contains("\"crop_px\":48"))
            .and(predicate::str::contains("run `unbolt train` again"))
    };
    unbolt_in(&run)
        .arg("embed")
        .assert()
        .code(3)
        .stderr(refused());
    unbolt_in(&run)
        .args(["view", "training", "--save"])
        .arg(dir.path().join("t.rrd"))
        .assert()
        .code(3)
        .stderr(refused());
    // Ingested again as the model was trained: accepted again.
    unbolt_in(&run).args(["-q", "ingest"]).assert().success();
    unbolt_in(&run).args(["-q", "embed"]).assert().success();
}
