//! Ground truth stays out of learning: relate → train → embed → cluster → operators on a
//! run directory whose `dataset/ground_truth.parquet` was removed gives the same
//! operators file, byte for byte, as on the run that has it.

use std::path::Path;

use crate::support::unbolt_in;

const CONFIG: &str = "[train]\nepochs = 1\nbatch_size = 4\npairs_per_epoch = 8\nvalidation_fraction = 0.3\n[train.arch]\ninput_px = 64\nheader_channels = 4\nencoder_modules = 3\nencoder_downsamplings = 3\npool_kernel_px = 2\nlatent_dim = 4\ncbam_reduction = 4\n[cluster]\nk_min = 2\nk_max = 3\n[cluster.gmm]\nreg_covariance = 0.01\n[cluster.discovery]\nmin_class_images = 3\n";

fn learn(run: &Path, config: &Path) {
    for stage in ["relate", "train", "embed", "cluster", "operators"] {
        unbolt_in(run)
            .arg("--config")
            .arg(config)
            .args(["-q", stage])
            .assert()
            .success();
    }
}

#[test]
fn operators_are_the_same_without_the_ground_truth_table() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("unbolt.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let with = dir.path().join("with");
    let without = dir.path().join("without");
    for run in [&with, &without] {
        unbolt_in(run)
            .args(["-q", "simulate", "--episodes", "24"])
            .assert()
            .success();
        unbolt_in(run).args(["-q", "ingest"]).assert().success();
    }
    let truth = without.join("dataset/ground_truth.parquet");
    assert!(
        truth.exists(),
        "ingest of simulated bags writes the ground truth"
    );
    std::fs::remove_file(&truth).unwrap();
    learn(&with, &config);
    learn(&without, &config);
    assert!(!truth.exists(), "no stage of learning brought it back");
    let ops = |run: &Path| std::fs::read(run.join("operators/operators.json")).unwrap();
    assert!(
        ops(&with) == ops(&without),
        "operators.json differs when the ground truth is removed"
    );
}
