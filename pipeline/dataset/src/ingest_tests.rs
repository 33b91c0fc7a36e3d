//! Ingest against hand-made bags: the round trip from the simulator, a bag written with
//! another writer's layout, and every bad-input case: each must fail with
//! the file (and episode or message) named and leave no Parquet file behind, or, under
//! --skip-bad-episodes, be skipped and reported.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use serde::Serialize;
use unbolt_run::{RunDir, RunError, RunOptions, StageError};
use unbolt_schemas::{
    EpisodeRow, ImageRow, MessageType, StepRow, SymbolicReadingMsg, TimeMsg, Topics, schema_text,
};

use crate::test_msgs as msgs;
use crate::{DatasetError, Ingest, IngestConfig, IngestParams, IngestSummary, read_rows};

/// Writes bags message by message, with rosbag2's layout but none of unbolt's recorder
/// code, so tests can make broken ones.
pub(crate) struct Bag {
    writer: mcap::Writer<Cursor<Vec<u8>>>,
    channels: BTreeMap<String, u16>,
    t: u64,
    seq: u32,
}

impl Bag {
    pub(crate) fn new() -> Self {
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .create(Cursor::new(Vec::new()))
            .unwrap();
        Self {
            writer,
            channels: BTreeMap::new(),
            t: 1_000_000_000,
            seq: 0,
        }
    }

    fn channel(&mut self, topic: &str, ty: MessageType) -> u16 {
        if let Some(id) = self.channels.get(topic) {
            return *id;
        }
        let schema = self
            .writer
            .add_schema(ty.name, "ros2msg", schema_text(ty).unwrap().as_bytes())
            .unwrap();
        let id = self
            .writer
            .add_channel(schema, topic, "cdr", &BTreeMap::new())
            .unwrap();
        self.channels.insert(topic.to_owned(), id);
        id
    }

    fn put<T: Serialize>(&mut self, topic: &str, ty: MessageType, msg: &T) -> &mut Self {
        let channel_id = self.channel(topic, ty);
        let data = cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite).unwrap();
        self.t += 1_000_000;
        self.seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.seq,
            log_time: self.t,
            publish_time: self.t,
        };
        self.writer.write_to_known_channel(&header, &data).unwrap();
        self
    }

    fn start(&mut self, id: &str) -> &mut Self {
        self.put(
            "/unbolt/episode_start",
            MessageType::EPISODE_START,
            &msgs::start(id),
        )
    }

    fn symbol(&mut self, id: &str, step: u32, symbol: &str) -> &mut Self {
        let msg = msgs::symbol(id, step, symbol);
        self.put("/unbolt/symbol", MessageType::SYMBOLIC_READING, &msg)
    }

    fn action(&mut self, id: &str, step: u32, primitive: &str) -> &mut Self {
        let msg = msgs::action(id, step, primitive);
        self.put("/unbolt/action", MessageType::ACTION_PRIMITIVE, &msg)
    }

    fn image_with(
        &mut self,
        encoding: &str,
        width: u32,
        height: u32,
        step: u32,
        data: Vec<u8>,
    ) -> &mut Self {
        let msg = msgs::image(encoding, width, height, step, data);
        self.put("/camera/image_raw", MessageType::IMAGE, &msg)
    }

    fn image(&mut self) -> &mut Self {
        self.image_with("bgr8", 4, 3, 12, (0..36).collect())
    }

    fn end(&mut self, id: &str, sequence_type: &str) -> &mut Self {
        let msg = msgs::end(id, sequence_type);
        self.put("/unbolt/episode_end", MessageType::EPISODE_END, &msg)
    }

    /// A whole AID episode.
    pub(crate) fn episode(&mut self, id: &str) -> &mut Self {
        self.start(id)
            .symbol(id, 0, "s0")
            .action(id, 1, "Approach")
            .image()
            .action(id, 2, "Insert")
            .symbol(id, 2, "s1")
            .action(id, 3, "Disassemble")
            .symbol(id, 3, "s2")
            .end(id, "AID")
    }

    pub(crate) fn save(&mut self, path: &Path) -> PathBuf {
        self.writer.finish().unwrap();
        let bytes = std::mem::replace(
            &mut self.writer,
            mcap::Writer::new(Cursor::new(Vec::new())).unwrap(),
        )
        .into_inner()
        .into_inner();
        std::fs::write(path, bytes).unwrap();
        path.to_path_buf()
    }
}

/// Runs ingest of `inputs` (none: `raw/`) in `run_dir`, forced.
fn ingest(
    run_dir: &Path,
    inputs: &[PathBuf],
    skip: bool,
) -> Result<IngestSummary, StageError<DatasetError>> {
    let config = IngestConfig {
        ingest: IngestParams {
            skip_bad_episodes: skip,
            ..IngestParams::default()
        },
        topics: Topics::default(),
    };
    let bar = ProgressBar::hidden();
    let stage = Ingest::new(config, inputs.to_vec(), &bar);
    let options = RunOptions::new("test", "").forced(true);
    unbolt_run::run(&RunDir::new(run_dir), &stage, &options).map(|done| done.summary)
}

/// The whole error chain as one string.
fn chain(err: &StageError<DatasetError>) -> String {
    let mut text = err.to_string();
    let mut source = std::error::Error::source(err);
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

/// The stage's own error, if that is why it failed.
fn own(err: &StageError<DatasetError>) -> Option<&DatasetError> {
    match err {
        StageError::Failed { source, .. } => Some(source),
        _ => None,
    }
}

/// Ingest of `inputs` fails with an error `expected` accepts, all of `needles` in its
/// message, and no dataset left.
fn fails_with(
    inputs: &[PathBuf],
    expected: impl FnOnce(&StageError<DatasetError>) -> bool,
    needles: &[&str],
) {
    let run = tempfile::tempdir().unwrap();
    let err = ingest(run.path(), inputs, false).unwrap_err();
    let text = chain(&err);
    assert!(expected(&err), "unexpected error: {err:?}");
    // inspect's dry run fails with the very same error, and writes nothing either.
    if let (Some(own), Ok(bags)) = (own(&err), crate::bags(inputs)) {
        let dry = crate::dry_run::dry_run(&IngestConfig::default(), &bags, &ProgressBar::hidden());
        let verdict = dry.overall.expect_err("the dry run fails too");
        assert_eq!(verdict.to_string(), own.to_string());
    }
    for needle in needles {
        assert!(text.contains(needle), "error lacks `{needle}`: {text}");
    }
    assert!(
        !run.path().join("dataset").exists(),
        "a dataset was left behind after: {text}"
    );
    assert!(!run.path().join(".staging").exists());
}

/// Records `episodes` demonstrations of `seed`, `per_file` to a file, into `run`'s raw/;
/// returns the simulator parameters the demonstrations were drawn with.
pub(crate) fn simulate_into(
    run: &Path,
    episodes: u64,
    per_file: u32,
    seed: u64,
) -> unbolt_sim::Demonstrations {
    let sim = unbolt_sim::SimParams {
        recorder: unbolt_sim::RecorderParams {
            episodes_per_file: per_file,
            ..Default::default()
        },
        ..Default::default()
    };
    let simulate = unbolt_sim::SimulateConfig {
        simulate: unbolt_sim::SimulateParams {
            episodes,
            seed,
            ..Default::default()
        },
        sim,
        topics: Topics::default(),
    };
    // The simulator the demonstrations come from (the covering blocks included).
    let demonstrations = simulate.demonstrations().unwrap();
    let bar = ProgressBar::hidden();
    let stage = unbolt_sim::Simulate::new(simulate, &bar);
    unbolt_run::run(&RunDir::new(run), &stage, &RunOptions::new("t", "")).unwrap();
    demonstrations
}

#[test]
fn simulated_bags_round_trip_into_the_tables() {
    let run = tempfile::tempdir().unwrap();
    let rd = RunDir::new(run.path());
    let sim = simulate_into(run.path(), 12, 5, 4);
    let bar = ProgressBar::hidden();
    let options = RunOptions::new("t", "");
    let done = unbolt_run::run(
        &rd,
        &Ingest::new(IngestConfig::default(), vec![], &bar),
        &options,
    )
    .unwrap();
    assert!(done.ran);
    let summary = done.summary;
    assert_eq!(summary.files.len(), 3);
    // inspect's dry run counts what ingest wrote.
    let bags = crate::bags(&[run.path().join("raw")]).unwrap();
    let dry = crate::dry_run::dry_run(&IngestConfig::default(), &bags, &ProgressBar::hidden())
        .overall
        .unwrap();
    assert_eq!(
        (dry.episodes, dry.steps, dry.images, dry.ground_truth_rows),
        (
            summary.episodes,
            summary.steps,
            summary.images,
            summary.ground_truth_rows
        )
    );

    let episodes = read_rows::<EpisodeRow>(&run.path().join("dataset/episodes.parquet")).unwrap();
    let steps = read_rows::<StepRow>(&run.path().join("dataset/steps.parquet")).unwrap();
    let images = read_rows::<ImageRow>(&run.path().join("dataset/images")).unwrap();
    assert_eq!(episodes.len(), 12);
    for (i, e) in episodes.iter().enumerate() {
        let log = sim.demonstrate(4, i as u64).unwrap();
        assert_eq!(e.episode_id, log.info.episode_id);
        assert_eq!(e.sequence_type, log.sequence_type());
        assert_eq!(e.num_steps as usize, log.steps.len());
        assert_eq!(e.final_symbol, unbolt_schemas::Symbol::S2);
        let ep_steps: Vec<&StepRow> = steps
            .iter()
            .filter(|s| s.episode_id == e.episode_id)
            .collect();
        assert_eq!(ep_steps.len(), log.steps.len());
        for (row, step) in ep_steps.iter().zip(&log.steps) {
            assert_eq!(row.action, step.action);
            match &step.observation {
                unbolt_sim::Observation::Image(img) => {
                    let stored = images
                        .iter()
                        .find(|i| Some(i.image_id) == row.image_id)
                        .unwrap();
                    assert_eq!(
                        stored.data, img.data,
                        "pixels of {} step {}",
                        e.episode_id, row.step
                    );
                    assert_eq!(
                        (stored.width, stored.height, stored.encoding.as_str()),
                        (64, 64, "rgb8")
                    );
                }
                unbolt_sim::Observation::Symbol(s) => {
                    assert_eq!(row.symbol, Some(*s))
                }
            }
        }
    }
    assert_eq!(images.len() as u64, summary.images);
    let truth = read_rows::<unbolt_schemas::GroundTruthRow>(
        &run.path().join("dataset/ground_truth.parquet"),
    )
    .unwrap();
    assert_eq!(truth.len(), steps.len());
}

#[test]
fn a_bag_from_another_writer_ingests_with_converted_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let bag = Bag::new()
        .episode("robot-1")
        .episode("robot-2")
        .save(&dir.path().join("robot.mcap"));
    let run = tempfile::tempdir().unwrap();
    let summary = ingest(run.path(), &[bag], false).unwrap();
    assert_eq!(summary.episodes, 2);
    let images = read_rows::<ImageRow>(&run.path().join("dataset/images")).unwrap();
    assert_eq!(images.len(), 2);
    // bgr8 0,1,2 → rgb8 2,1,0
    assert_eq!(&images[0].data[..3], &[2, 1, 0]);
    assert!(
        !run.path().join("dataset/ground_truth.parquet").exists(),
        "no ground truth logged, no table"
    );
}

#[test]
fn no_input_at_all() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &[dir.path().to_path_buf()],
        |e| matches!(own(e), Some(DatasetError::NoInput { .. })),
        &["no MCAP files"],
    );
    fails_with(
        &[dir.path().join("missing.mcap")],
        |e| {
            matches!(
                e,
                StageError::Run(RunError::MissingInput { made_by: None, .. })
            )
        },
        &["missing.mcap"],
    );
}

#[test]
fn empty_random_truncated_and_corrupt_files() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    fails_with(
        &[empty],
        |e| matches!(own(e), Some(DatasetError::File { .. })),
        &["empty.mcap", "empty"],
    );

    let random = dir.path().join("random.mcap");
    std::fs::write(
        &random,
        (0..4000u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    fails_with(
        &[random],
        |e| matches!(own(e), Some(DatasetError::File { .. })),
        &["random.mcap", "not an MCAP file"],
    );

    let good = Bag::new()
        .episode("a")
        .episode("b")
        .save(&dir.path().join("good.mcap"));
    let bytes = std::fs::read(&good).unwrap();
    let truncated = dir.path().join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    fails_with(
        &[truncated],
        |e| matches!(own(e), Some(DatasetError::Mcap { .. })),
        &["truncated.mcap", "not a readable MCAP file"],
    );

    let mut corrupt = bytes.clone();
    for b in &mut corrupt[40..80] {
        *b ^= 0x5a;
    }
    let corrupt_path = dir.path().join("corrupt.mcap");
    std::fs::write(&corrupt_path, corrupt).unwrap();
    fails_with(
        &[corrupt_path],
        |e| matches!(own(e), Some(DatasetError::Mcap { .. })),
        &["corrupt.mcap"],
    );
}

#[test]
fn a_topic_with_another_message_type() {
    let dir = tempfile::tempdir().unwrap();
    let mut bag = Bag::new();
    bag.episode("a");
    // Symbolic readings published on the action topic.
    let msg = SymbolicReadingMsg {
        stamp: TimeMsg::default(),
        episode_id: "a".into(),
        step: 0,
        symbol: "s0".into(),
    };
    let mut other = Bag::new();
    other.put("/unbolt/action", MessageType::SYMBOLIC_READING, &msg);
    let path = other.save(&dir.path().join("mismatch.mcap"));
    fails_with(
        &[path],
        |e| matches!(own(e), Some(DatasetError::File { .. })),
        &[
            "mismatch.mcap",
            "/unbolt/action",
            "unbolt_msgs/msg/SymbolicReading",
            "expected `unbolt_msgs/msg/ActionPrimitive`",
        ],
    );
}

#[test]
fn an_image_with_a_wrong_size_or_encoding() {
    let dir = tempfile::tempdir().unwrap();
    let id = "bad-image";
    let mut bag = Bag::new();
    bag.start(id)
        .symbol(id, 0, "s0")
        .action(id, 1, "Approach")
        .image_with("rgb8", 4, 4, 12, vec![0; 40]);
    bag.action(id, 2, "Insert")
        .symbol(id, 2, "s1")
        .end(id, "AI");
    let path = bag.save(&dir.path().join("size.mcap"));
    fails_with(
        &[path],
        |e| matches!(own(e), Some(DatasetError::Episode { .. })),
        &["size.mcap", "episode bad-image", "needs 48 bytes, has 40"],
    );

    let mut bag = Bag::new();
    bag.start(id)
        .symbol(id, 0, "s0")
        .action(id, 1, "Approach")
        .image_with("16UC1", 2, 2, 4, vec![0; 8]);
    bag.action(id, 2, "Insert")
        .symbol(id, 2, "s1")
        .end(id, "AI");
    let path = bag.save(&dir.path().join("encoding.mcap"));
    fails_with(
        &[path],
        |e| matches!(own(e), Some(DatasetError::Episode { .. })),
        &["encoding.mcap", "16UC1"],
    );
}

#[test]
fn missing_topics() {
    let dir = tempfile::tempdir().unwrap();
    let id = "no-images";
    let mut bag = Bag::new();
    bag.start(id)
        .symbol(id, 0, "s0")
        .action(id, 1, "Insert")
        .symbol(id, 1, "s1")
        .end(id, "I");
    let path = bag.save(&dir.path().join("noimg.mcap"));
    fails_with(
        &[path],
        |e| matches!(own(e), Some(DatasetError::Episode { .. })),
        &["noimg.mcap"],
    );
}

#[test]
fn a_wrong_episode_start_topic_is_named_as_the_topic_without_messages() {
    let dir = tempfile::tempdir().unwrap();
    let path = Bag::new().episode("e").save(&dir.path().join("e.mcap"));
    let mut config = IngestConfig::default();
    config.topics.episode_start = "/cell/start".into();
    let bar = ProgressBar::hidden();
    let stage = Ingest::new(config, vec![path], &bar);
    let run = RunDir::new(dir.path());
    let err = unbolt_run::run(&run, &stage, &RunOptions::new("t", "")).unwrap_err();
    let text = chain(&err);
    assert!(
        text.contains("no messages for: episode starts (/cell/start)"),
        "{text}"
    );
    assert!(!text.contains("outside any episode"), "{text}");
    assert!(!text.contains("--skip-bad-episodes"), "{text}");
}

#[test]
fn episodes_without_end_or_without_images_and_skipping_them() {
    let dir = tempfile::tempdir().unwrap();
    let mut bag = Bag::new();
    bag.episode("good-1");
    bag.start("no-images")
        .symbol("no-images", 0, "s0")
        .action("no-images", 1, "Insert")
        .symbol("no-images", 1, "s1")
        .end("no-images", "I");
    bag.episode("good-2");
    bag.start("no-end")
        .symbol("no-end", 0, "s0")
        .action("no-end", 1, "Approach")
        .image();
    let path = bag.save(&dir.path().join("mixed.mcap"));
    fails_with(
        std::slice::from_ref(&path),
        |e| matches!(own(e), Some(DatasetError::Episode { .. })),
        &[
            "mixed.mcap",
            "episode no-images",
            "no camera images",
            "--skip-bad-episodes",
        ],
    );

    let run = tempfile::tempdir().unwrap();
    let summary = ingest(run.path(), &[path], true).unwrap();
    assert_eq!(summary.episodes, 2);
    let skipped: Vec<(&str, &str)> = summary
        .skipped
        .iter()
        .map(|s| (s.episode.as_str(), s.reason.as_str()))
        .collect();
    assert_eq!(skipped.len(), 2, "{skipped:?}");
    assert!(skipped[0].0 == "no-images" && skipped[0].1.contains("no camera images"));
    assert!(skipped[1].0 == "no-end" && skipped[1].1.contains("no EpisodeEnd"));
    let images = read_rows::<ImageRow>(&run.path().join("dataset/images")).unwrap();
    assert_eq!(images.len(), 2, "the skipped episodes' images are not kept");
}

#[test]
fn a_primitive_without_an_observation() {
    let dir = tempfile::tempdir().unwrap();
    let id = "double";
    let mut bag = Bag::new();
    bag.start(id)
        .symbol(id, 0, "s0")
        .action(id, 1, "Approach")
        .action(id, 2, "Mate")
        .image()
        .end(id, "AM");
    let path = bag.save(&dir.path().join("double.mcap"));
    fails_with(
        &[path],
        |e| matches!(own(e), Some(DatasetError::Episode { .. })),
        &["double.mcap", "episode double", "Mate follows Approach"],
    );
}

#[test]
fn duplicate_episode_ids_across_files() {
    let dir = tempfile::tempdir().unwrap();
    let a = Bag::new().episode("same").save(&dir.path().join("a.mcap"));
    let b = Bag::new().episode("same").save(&dir.path().join("b.mcap"));
    fails_with(
        &[a, b],
        |e| matches!(own(e), Some(DatasetError::DuplicateEpisode { .. })),
        &["episode same appears twice", "a.mcap", "b.mcap"],
    );
}

#[test]
fn failing_again_keeps_the_previous_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let good = Bag::new().episode("g").save(&dir.path().join("good.mcap"));
    let run = tempfile::tempdir().unwrap();
    ingest(run.path(), std::slice::from_ref(&good), false).unwrap();
    let before = std::fs::read(run.path().join("dataset/episodes.parquet")).unwrap();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let err = ingest(run.path(), &[good, empty], false).unwrap_err();
    assert!(
        matches!(own(&err), Some(DatasetError::File { path, .. }) if path.ends_with("empty.mcap")),
        "{err:?}"
    );
    assert_eq!(
        std::fs::read(run.path().join("dataset/episodes.parquet")).unwrap(),
        before
    );
}
