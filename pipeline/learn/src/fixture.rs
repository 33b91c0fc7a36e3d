//! A tiny seeded run directory for the stages' tests: six three-step episodes of 16×16
//! noise images, one class per step, every pair of classes exclusive and every class
//! inclusive with itself (the images table in one part per episode); and a network small
//! enough to train in seconds.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unbolt_run::{RunDir, layout};
use unbolt_schemas::{ClassRelationRow, ClassRow, ImageRow, Relation, Table, write_table};

use crate::train::TrainParams;
use unbolt_params::ArchParams;

/// Side of the fixture's images.
pub(crate) const PX: u32 = 16;
/// Steps (and classes) per episode.
const STEPS: u32 = 3;

/// Writes the fixture's dataset and relation tables into a fresh temporary run directory.
pub(crate) fn run_dir() -> (tempfile::TempDir, RunDir) {
    let dir = tempfile::tempdir().unwrap();
    let run = RunDir::new(dir.path());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut images, mut classes) = (Vec::new(), Vec::new());
    for e in 0..6u64 {
        for step in 0..STEPS {
            let image_id = e << 32 | u64::from(step);
            let episode_id = format!("ep-{e}");
            images.push(ImageRow {
                image_id,
                episode_id: episode_id.clone(),
                step,
                width: PX,
                height: PX,
                encoding: "rgb8".into(),
                data: (0..PX * PX * 3).map(|_| rng.r#gen::<u8>()).collect(),
            });
            classes.push(ClassRow {
                image_id,
                episode_id,
                step,
                suffix: "AID"[step as usize..].into(),
                class_id: step,
                sequence_type: "AID".parse().unwrap(),
                position: step,
                group_id: step,
            });
        }
    }
    let mut relations = Vec::new();
    for a in 0..STEPS {
        for b in a..STEPS {
            relations.push(ClassRelationRow {
                class_a: a,
                class_b: b,
                suffix_a: "AID"[a as usize..].into(),
                suffix_b: "AID"[b as usize..].into(),
                relation: if a == b {
                    Relation::Inclusive
                } else {
                    Relation::Exclusive
                },
                image_pairs: if a == b { 15 } else { 36 },
            });
        }
    }
    let images_dir = run.path(layout::IMAGES.path);
    std::fs::create_dir_all(&images_dir).unwrap();
    let write = |path: std::path::PathBuf, batch| {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        write_table(&path, &batch).unwrap();
    };
    // One part (and row group) per episode, so that the loader's windows have groups
    // to choose among.
    for (e, episode) in images.chunks(STEPS as usize).enumerate() {
        write(
            images_dir.join(format!("part-{e:04}.parquet")),
            ImageRow::to_batch(episode, ()).unwrap(),
        );
    }
    write(
        run.path(layout::CLASSES.path),
        ClassRow::to_batch(&classes, ()).unwrap(),
    );
    write(
        run.path(layout::CLASS_RELATIONS.path),
        ClassRelationRow::to_batch(&relations, ()).unwrap(),
    );
    (dir, run)
}

/// Training parameters for the fixture: a 16 px network, two batches of four pairs per
/// epoch, on the CPU.
pub(crate) fn train_params(epochs: u32) -> TrainParams {
    TrainParams {
        arch: Some(ArchParams {
            input_px: i64::from(PX),
            header_channels: 2,
            encoder_modules: 2,
            encoder_downsamplings: 2,
            pool_kernel_px: 2,
            latent_dim: 4,
            cbam_reduction: 2,
        }),
        epochs,
        batch_size: 4,
        pairs_per_epoch: 8,
        validation_fraction: 0.3,
        device: crate::DeviceChoice::Cpu,
        // The unit tests train alike on every CPU; bf16 has tests of its own.
        precision: unbolt_params::Precision::Fp32,
        ..TrainParams::default()
    }
}

/// The stage's own error inside `err`; any other failure fails the test.
pub(crate) fn stage_failure(err: &unbolt_run::StageError<crate::LearnError>) -> &crate::LearnError {
    match err {
        unbolt_run::StageError::Failed { source, .. } => source,
        other => panic!("expected the stage's own failure, got: {other}"),
    }
}
