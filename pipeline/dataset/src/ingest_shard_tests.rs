//! Ingest in shards: the gathered tables are the tables of one run, value for value and
//! byte for byte, and what one run refuses across files the gather refuses across shards.

use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use unbolt_run::{RunDir, RunOptions, Shard, Sharding, StageError};
use unbolt_schemas::{EpisodeRow, GroundTruthRow, ImageRow, StepRow, Table};

use crate::ingest_tests::{Bag, simulate_into};
use crate::{DatasetError, Ingest, IngestConfig, IngestSummary, read_rows};

fn run_ingest(
    run: &Path,
    inputs: &[PathBuf],
    sharding: Option<Sharding>,
) -> Result<IngestSummary, StageError<DatasetError>> {
    let bar = ProgressBar::hidden();
    let stage = Ingest::new(IngestConfig::default(), inputs.to_vec(), &bar).sharded(sharding);
    let options = RunOptions::new("t", "");
    unbolt_run::run(&RunDir::new(run), &stage, &options).map(|done| done.summary)
}

fn in_shards(
    run: &Path,
    inputs: &[PathBuf],
    count: u32,
) -> Result<IngestSummary, StageError<DatasetError>> {
    for shard in Shard::all(count) {
        run_ingest(run, inputs, Some(Sharding::Part(shard)))?;
    }
    run_ingest(run, inputs, Some(Sharding::Gather { shards: count }))
}

fn simulate(run: &Path) {
    simulate_into(run, 10, 3, 6);
}

fn same_rows<T: Table + PartialEq + std::fmt::Debug>(a: &Path, b: &Path) {
    let rows = |root: &Path| read_rows::<T>(&root.join(T::PATH)).unwrap();
    assert_eq!(rows(a), rows(b), "{}", T::NAME);
}

#[test]
fn gathered_shards_are_the_tables_of_one_run() {
    let (one, sharded) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    simulate(one.path());
    simulate(sharded.path());
    let whole = run_ingest(one.path(), &[], None).unwrap();
    let gathered = in_shards(sharded.path(), &[], 3).unwrap();
    assert_eq!(gathered, whole);
    assert_eq!(whole.files.len(), 4, "10 episodes at 3 per file");
    let (a, b) = (one.path(), sharded.path());
    same_rows::<EpisodeRow>(a, b);
    same_rows::<StepRow>(a, b);
    same_rows::<GroundTruthRow>(a, b);
    same_rows::<ImageRow>(a, b);
    for table in [EpisodeRow::PATH, StepRow::PATH, GroundTruthRow::PATH] {
        let (x, y) = (std::fs::read(a.join(table)), std::fs::read(b.join(table)));
        assert!(x.unwrap() == y.unwrap(), "{table} differs in bytes");
    }
    let parts = |root: &Path| {
        let mut names: Vec<_> = std::fs::read_dir(root.join(ImageRow::PATH))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        names
    };
    assert_eq!(parts(a), parts(b));
}

#[test]
fn shards_refuse_more_shards_than_files_and_duplicates_across_shards() {
    let dir = tempfile::tempdir().unwrap();
    let a = Bag::new().episode("same").save(&dir.path().join("a.mcap"));
    let b = Bag::new().episode("same").save(&dir.path().join("b.mcap"));
    let run = tempfile::tempdir().unwrap();
    let inputs = [a, b];
    let err = in_shards(run.path(), &inputs, 2).unwrap_err();
    assert!(
        matches!(&err, StageError::Failed { source: DatasetError::DuplicateEpisode { first, second, .. }, .. }
            if first.ends_with("a.mcap") && second.ends_with("b.mcap")),
        "{err}"
    );
    assert!(!run.path().join("dataset").exists());
    let three = Some(Sharding::Part(Shard::new(0, 3).unwrap()));
    let err = run_ingest(run.path(), &inputs, three).unwrap_err();
    assert!(
        matches!(
            &err,
            StageError::Failed {
                source: DatasetError::TooManyShards {
                    shards: 3,
                    files: 2
                },
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_gather_takes_only_shards_that_read_the_same_inputs_in_the_same_order() {
    let dir = tempfile::tempdir().unwrap();
    let bag = |name: &str| {
        Bag::new()
            .episode(name)
            .save(&dir.path().join(format!("{name}.mcap")))
    };
    let (a, b, c, d, e) = (bag("a"), bag("b"), bag("c"), bag("d"), bag("e"));
    let run = tempfile::tempdir().unwrap();
    let part = |i| Some(Sharding::Part(Shard::new(i, 2).unwrap()));
    let gather = Some(Sharding::Gather { shards: 2 });
    let mismatch = |err: StageError<DatasetError>| {
        assert!(
            matches!(&err, StageError::Run(unbolt_run::RunError::ShardMismatch { shard, .. }) if shard.index == 1),
            "{err}"
        );
    };
    let abcd = [a.clone(), b.clone(), c.clone(), d.clone()];
    run_ingest(run.path(), &abcd, part(0)).unwrap();
    // Other inputs for the second shard: its part would be other files.
    run_ingest(run.path(), &[a.clone(), b.clone(), c.clone(), e], part(1)).unwrap();
    mismatch(run_ingest(run.path(), &abcd, gather).unwrap_err());
    // The same files in another order: another file in each part.
    run_ingest(
        run.path(),
        &[a.clone(), b.clone(), d.clone(), c.clone()],
        part(1),
    )
    .unwrap();
    mismatch(run_ingest(run.path(), &abcd, gather).unwrap_err());
    assert!(!run.path().join("dataset").exists());
    run_ingest(run.path(), &abcd, part(1)).unwrap();
    assert_eq!(run_ingest(run.path(), &abcd, gather).unwrap().episodes, 4);
}
