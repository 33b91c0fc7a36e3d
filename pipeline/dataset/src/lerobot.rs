//! `unbolt export lerobot`: a run's dataset (simulated demonstrations or ingested bags)
//! as a LeRobot dataset, format v3.0 as `lerobot` 0.4.4 reads it (docs/guide/lerobot.md).
//!
//! One frame per camera image: `observation.image` (PNG, as the `datasets` Image
//! feature stores it: `struct<bytes, path>`), `observation.last_primitive` (the
//! primitive that led to the image) and `action` (the primitive run next: what a policy
//! imitating the demonstrations predicts), both indices into
//! [`Primitive::ALL`]; `next.reading` (the symbolic reading that followed the action:
//! -1 none, else the index into [`Symbol::ALL`]) and `next.done`. Where the dataset has
//! ground truth, `observation.truth.*` carries the true misalignment, alignment and
//! blocking after the image (for analysis only, as in unbolt's own tables). The
//! primitives' and readings' names are in `info.json` under `unbolt`.
//!
//! A frame whose image is the last observation of its episode has no next primitive:
//! its action is -1 (this happens only in episodes that did not end in a reading).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    ArrayRef, BinaryArray, BooleanArray, Float32Array, Int64Array, StringArray, StructArray,
};
use arrow::datatypes::{DataType, Field, Fields};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use serde_json::{Value, json};
use unbolt_schemas::{
    EpisodeRow, GroundTruthRow, ImageRow, ObservationKind, Primitive, StepRow, Symbol, read_rows,
};

use crate::DatasetError;

/// The LeRobot format written.
pub const CODEBASE_VERSION: &str = "v3.0";
/// Frames per second recorded in `info.json`: one frame per primitive, so time counts
/// primitives.
pub const FPS: u32 = 1;
/// The task every episode is given.
pub const TASK: &str = "Remove the bolt: approach, clear and align the socket, fit it, unscrew";

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct LeRobotSummary {
    /// Episodes.
    pub episodes: usize,
    /// Frames (camera images).
    pub frames: usize,
    /// Frames with no next primitive (action -1).
    pub frames_without_action: usize,
    /// Whether the ground-truth features were written.
    pub ground_truth: bool,
}

/// One frame, before it becomes a row.
struct Frame {
    image_id: u64,
    width: u32,
    height: u32,
    png: Vec<u8>,
    last_primitive: i64,
    action: i64,
    next_reading: i64,
    done: bool,
    truth: Option<(f32, bool, bool)>,
    episode_index: i64,
    frame_index: i64,
}

fn index_of<T: PartialEq>(all: &[T], x: &T) -> i64 {
    all.iter().position(|a| a == x).map_or(-1, |i| i as i64)
}

/// Exports the dataset in `dataset_dir` (the run's `dataset/`) to `out`, which must not
/// exist: it is written beside it under a temporary name and renamed into place.
pub fn export_lerobot(dataset_dir: &Path, out: &Path) -> Result<LeRobotSummary, DatasetError> {
    if out.exists() {
        return Err(DatasetError::File {
            path: out.to_path_buf(),
            problem: "already exists: the export writes a new directory".into(),
        });
    }
    let table = |t: &str| dataset_dir.join(t);
    let episodes = read_rows::<EpisodeRow>(&table("episodes.parquet")).map_err(art)?;
    let steps = read_rows::<StepRow>(&table("steps.parquet")).map_err(art)?;
    let images = read_rows::<ImageRow>(&table("images")).map_err(art)?;
    let truth_path = table("ground_truth.parquet");
    let truth = if truth_path.exists() {
        Some(read_rows::<GroundTruthRow>(&truth_path).map_err(art)?)
    } else {
        None
    };
    let frames = frames(&episodes, &steps, &images, truth.as_deref())?;
    let tmp = out.with_file_name(format!(
        ".{}.tmp-{}",
        out.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&tmp);
    let written = write_dataset(&tmp, &episodes, &frames, &images, truth.is_some());
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, out).map_err(|source| DatasetError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    Ok(LeRobotSummary {
        episodes: episodes.len(),
        frames: frames.len(),
        frames_without_action: frames.iter().filter(|f| f.action < 0).count(),
        ground_truth: truth.is_some(),
    })
}

fn art(e: unbolt_schemas::TableIoError) -> DatasetError {
    DatasetError::Artifact(unbolt_run::ArtifactError::ReadTable(e))
}

/// Every image of every episode as a frame, in episode then step order.
fn frames(
    episodes: &[EpisodeRow],
    steps: &[StepRow],
    images: &[ImageRow],
    truth: Option<&[GroundTruthRow]>,
) -> Result<Vec<Frame>, DatasetError> {
    let image_of: BTreeMap<u64, &ImageRow> = images.iter().map(|i| (i.image_id, i)).collect();
    let mut by_episode: BTreeMap<&str, Vec<&StepRow>> = BTreeMap::new();
    for s in steps {
        by_episode.entry(s.episode_id.as_str()).or_default().push(s);
    }
    let truth_of: BTreeMap<(&str, u32), &GroundTruthRow> = truth
        .unwrap_or_default()
        .iter()
        .map(|t| ((t.episode_id.as_str(), t.step), t))
        .collect();
    let mut frames = Vec::new();
    for (e, episode) in episodes.iter().enumerate() {
        let mut steps = by_episode
            .remove(episode.episode_id.as_str())
            .unwrap_or_default();
        steps.sort_by_key(|s| s.step);
        let mut frame_index = 0;
        for (k, step) in steps.iter().enumerate() {
            if step.observation != ObservationKind::Image {
                continue;
            }
            let image = step
                .image_id
                .and_then(|id| image_of.get(&id))
                .ok_or_else(|| DatasetError::File {
                    path: PathBuf::from("dataset/images"),
                    problem: format!(
                        "episode {} step {}: its image is not in the images table",
                        episode.episode_id, step.step
                    ),
                })?;
            let next = steps.get(k + 1);
            let next_action = next.and_then(|n| n.action);
            frames.push(Frame {
                image_id: image.image_id,
                width: image.width,
                height: image.height,
                png: png(image)?,
                last_primitive: step.action.map_or(-1, |a| index_of(&Primitive::ALL, &a)),
                action: next_action.map_or(-1, |a| index_of(&Primitive::ALL, &a)),
                next_reading: next
                    .and_then(|n| n.symbol)
                    .map_or(-1, |s| index_of(&Symbol::ALL, &s)),
                done: k + 2 >= steps.len(),
                truth: truth.map(|_| {
                    truth_of
                        .get(&(episode.episode_id.as_str(), step.step))
                        .map_or((f32::NAN, false, false), |t| {
                            (t.misalignment_mm as f32, t.aligned, t.blocked)
                        })
                }),
                episode_index: e as i64,
                frame_index,
            });
            frame_index += 1;
        }
    }
    Ok(frames)
}

/// The image as an 8-bit RGB PNG.
fn png(image: &ImageRow) -> Result<Vec<u8>, DatasetError> {
    let bad = |problem: String| DatasetError::File {
        path: PathBuf::from("dataset/images"),
        problem: format!("image {}: {problem}", image.image_id),
    };
    let rgb = image::RgbImage::from_raw(image.width, image.height, image.data.clone())
        .ok_or_else(|| bad("its buffer does not match its size".into()))?;
    let mut bytes = Vec::new();
    rgb.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| bad(e.to_string()))?;
    Ok(bytes)
}

fn write_dataset(
    root: &Path,
    episodes: &[EpisodeRow],
    frames: &[Frame],
    images: &[ImageRow],
    with_truth: bool,
) -> Result<(), DatasetError> {
    let first = frames.first().ok_or_else(|| DatasetError::File {
        path: root.to_path_buf(),
        problem: "the dataset has no camera image to export".into(),
    })?;
    let (height, width) = (first.height, first.width);
    write_parquet(
        &root.join("data/chunk-000/file-000.parquet"),
        data_batch(frames, with_truth)?,
        None,
    )?;
    write_parquet(
        &root.join("meta/episodes/chunk-000/file-000.parquet"),
        episodes_batch(episodes, frames)?,
        None,
    )?;
    let pandas_index = json!({
        "index_columns": ["task"],
        "columns": [{"name": "task", "field_name": "task", "pandas_type": "unicode",
                     "numpy_type": "object", "metadata": null}]
    });
    write_parquet(
        &root.join("meta/tasks.parquet"),
        tasks_batch()?,
        Some(("pandas", pandas_index.to_string())),
    )?;
    let info = info_json(episodes.len(), frames.len(), height, width, with_truth);
    write_json(&root.join("meta/info.json"), &info)?;
    write_json(
        &root.join("meta/stats.json"),
        &stats_json(frames, images, with_truth),
    )
}

fn write_json(path: &Path, value: &Value) -> Result<(), DatasetError> {
    let text = serde_json::to_vec_pretty(value).map_err(|e| DatasetError::File {
        path: path.to_path_buf(),
        problem: e.to_string(),
    })?;
    std::fs::write(path, text).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn write_parquet(
    path: &Path,
    batch: RecordBatch,
    metadata: Option<(&str, String)>,
) -> Result<(), DatasetError> {
    let fail = |problem: String| DatasetError::File {
        path: path.to_path_buf(),
        problem,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| DatasetError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let schema = match metadata {
        Some((k, v)) => Arc::new(
            batch
                .schema()
                .as_ref()
                .clone()
                .with_metadata([(k.to_owned(), v)].into()),
        ),
        None => batch.schema(),
    };
    let batch = batch
        .with_schema(schema.clone())
        .map_err(|e| fail(e.to_string()))?;
    let file = File::create(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut writer = ArrowWriter::try_new(file, schema, None).map_err(|e| fail(e.to_string()))?;
    writer.write(&batch).map_err(|e| fail(e.to_string()))?;
    writer.close().map_err(|e| fail(e.to_string()))?;
    Ok(())
}

fn batch(columns: Vec<(&str, ArrayRef)>) -> Result<RecordBatch, DatasetError> {
    RecordBatch::try_from_iter(columns).map_err(|e| DatasetError::File {
        path: PathBuf::from("(LeRobot export)"),
        problem: e.to_string(),
    })
}

fn ints(v: impl Iterator<Item = i64>) -> ArrayRef {
    Arc::new(Int64Array::from_iter_values(v))
}

fn data_batch(frames: &[Frame], with_truth: bool) -> Result<RecordBatch, DatasetError> {
    let image_fields = Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ]);
    let bytes = BinaryArray::from_iter_values(frames.iter().map(|f| f.png.as_slice()));
    let paths = StringArray::from(vec![None::<&str>; frames.len()]);
    let image = StructArray::new(
        image_fields,
        vec![Arc::new(bytes) as ArrayRef, Arc::new(paths)],
        None,
    );
    let mut columns: Vec<(&str, ArrayRef)> = vec![
        ("observation.image", Arc::new(image)),
        (
            "observation.last_primitive",
            ints(frames.iter().map(|f| f.last_primitive)),
        ),
        ("action", ints(frames.iter().map(|f| f.action))),
        ("next.reading", ints(frames.iter().map(|f| f.next_reading))),
        (
            "next.done",
            Arc::new(BooleanArray::from_iter(frames.iter().map(|f| Some(f.done)))),
        ),
        (
            "timestamp",
            Arc::new(Float32Array::from_iter_values(
                frames.iter().map(|f| f.frame_index as f32 / FPS as f32),
            )),
        ),
        ("frame_index", ints(frames.iter().map(|f| f.frame_index))),
        (
            "episode_index",
            ints(frames.iter().map(|f| f.episode_index)),
        ),
        ("index", ints(0..frames.len() as i64)),
        ("task_index", ints(frames.iter().map(|_| 0))),
    ];
    if with_truth {
        let t = |f: &Frame| f.truth.unwrap_or((f32::NAN, false, false));
        columns.push((
            "observation.truth.misalignment_mm",
            Arc::new(Float32Array::from_iter_values(
                frames.iter().map(|f| t(f).0),
            )),
        ));
        columns.push((
            "observation.truth.aligned",
            Arc::new(BooleanArray::from_iter(frames.iter().map(|f| Some(t(f).1)))),
        ));
        columns.push((
            "observation.truth.blocked",
            Arc::new(BooleanArray::from_iter(frames.iter().map(|f| Some(t(f).2)))),
        ));
    }
    batch(columns)
}

fn episodes_batch(episodes: &[EpisodeRow], frames: &[Frame]) -> Result<RecordBatch, DatasetError> {
    let mut lengths = vec![0_i64; episodes.len()];
    for f in frames {
        lengths[f.episode_index as usize] += 1;
    }
    let ends: Vec<i64> = lengths
        .iter()
        .scan(0, |acc, n| {
            *acc += n;
            Some(*acc)
        })
        .collect();
    let starts: Vec<i64> = ends.iter().zip(&lengths).map(|(e, n)| e - n).collect();
    let mut tasks = arrow::array::ListBuilder::new(arrow::array::StringBuilder::new());
    for _ in episodes {
        tasks.values().append_value(TASK);
        tasks.append(true);
    }
    let zeros = || ints(episodes.iter().map(|_| 0));
    batch(vec![
        ("episode_index", ints(0..episodes.len() as i64)),
        ("tasks", Arc::new(tasks.finish())),
        ("length", ints(lengths.iter().copied())),
        ("data/chunk_index", zeros()),
        ("data/file_index", zeros()),
        ("dataset_from_index", ints(starts.into_iter())),
        ("dataset_to_index", ints(ends.into_iter())),
        ("meta/episodes/chunk_index", zeros()),
        ("meta/episodes/file_index", zeros()),
        (
            "unbolt.episode_id",
            Arc::new(StringArray::from_iter_values(
                episodes.iter().map(|e| e.episode_id.as_str()),
            )),
        ),
    ])
}

fn tasks_batch() -> Result<RecordBatch, DatasetError> {
    batch(vec![
        ("task_index", ints(std::iter::once(0))),
        ("task", Arc::new(StringArray::from(vec![TASK]))),
    ])
}

fn scalar(dtype: &str, names: Value) -> Value {
    json!({"dtype": dtype, "shape": [1], "names": names})
}

fn info_json(episodes: usize, frames: usize, height: u32, width: u32, with_truth: bool) -> Value {
    let mut features = serde_json::Map::new();
    features.insert(
        "observation.image".into(),
        json!({"dtype": "image", "shape": [height, width, 3], "names": ["height", "width", "channels"]}),
    );
    features.insert(
        "observation.last_primitive".into(),
        scalar("int64", json!(["primitive"])),
    );
    features.insert("action".into(), scalar("int64", json!(["primitive"])));
    features.insert("next.reading".into(), scalar("int64", json!(["reading"])));
    features.insert("next.done".into(), scalar("bool", Value::Null));
    features.insert("timestamp".into(), scalar("float32", Value::Null));
    for key in ["frame_index", "episode_index", "index", "task_index"] {
        features.insert(key.into(), scalar("int64", Value::Null));
    }
    if with_truth {
        features.insert(
            "observation.truth.misalignment_mm".into(),
            scalar("float32", Value::Null),
        );
        features.insert(
            "observation.truth.aligned".into(),
            scalar("bool", Value::Null),
        );
        features.insert(
            "observation.truth.blocked".into(),
            scalar("bool", Value::Null),
        );
    }
    json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": null,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": FPS,
        "splits": {"train": format!("0:{episodes}")},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": features,
        "unbolt": {
            "primitives": Primitive::ALL.iter().map(|p| p.name()).collect::<Vec<_>>(),
            "readings": Symbol::ALL.iter().map(|s| s.name()).collect::<Vec<_>>(),
            "action": "index into unbolt.primitives of the primitive run after the image; -1 when the episode ended with the image",
            "next.reading": "index into unbolt.readings of the symbolic reading that followed the action; -1 when the camera showed what followed",
        },
    })
}

/// min, max, mean, std and count of `values`.
fn moments(values: impl Iterator<Item = f64>) -> Value {
    let v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    json!({"min": [min], "max": [max], "mean": [mean], "std": [var.sqrt()], "count": [v.len()]})
}

fn stats_json(frames: &[Frame], images: &[ImageRow], with_truth: bool) -> Value {
    let mut stats = serde_json::Map::new();
    stats.insert("observation.image".into(), image_stats(frames, images));
    let int_stats = |f: fn(&Frame) -> i64| moments(frames.iter().map(|x| f(x) as f64));
    stats.insert(
        "observation.last_primitive".into(),
        int_stats(|f| f.last_primitive),
    );
    stats.insert("action".into(), int_stats(|f| f.action));
    stats.insert("next.reading".into(), int_stats(|f| f.next_reading));
    stats.insert("frame_index".into(), int_stats(|f| f.frame_index));
    stats.insert("episode_index".into(), int_stats(|f| f.episode_index));
    stats.insert(
        "timestamp".into(),
        moments(frames.iter().map(|f| f.frame_index as f64 / f64::from(FPS))),
    );
    if with_truth {
        stats.insert(
            "observation.truth.misalignment_mm".into(),
            moments(
                frames
                    .iter()
                    .filter_map(|f| f.truth)
                    .map(|t| f64::from(t.0)),
            ),
        );
    }
    Value::Object(stats)
}

/// Per channel over every pixel of the frames' images (their RGB bytes, not the PNGs
/// again), scaled to 0..1, each as shape (3, 1, 1).
fn image_stats(frames: &[Frame], images: &[ImageRow]) -> Value {
    let pixels: BTreeMap<u64, &[u8]> = images
        .iter()
        .map(|i| (i.image_id, i.data.as_slice()))
        .collect();
    let mut sum = [0.0_f64; 3];
    let mut sq = [0.0_f64; 3];
    let mut min = [f64::INFINITY; 3];
    let mut max = [f64::NEG_INFINITY; 3];
    let mut n = 0_u64;
    for rgb in frames.iter().filter_map(|f| pixels.get(&f.image_id)) {
        for p in rgb.chunks_exact(3) {
            for c in 0..3 {
                let x = f64::from(p[c]) / 255.0;
                sum[c] += x;
                sq[c] += x * x;
                min[c] = min[c].min(x);
                max[c] = max[c].max(x);
            }
            n += 1;
        }
    }
    let n_f = (n.max(1)) as f64;
    let per = |v: [f64; 3]| json!(v.map(|x| [[x]]));
    let mean = sum.map(|s| s / n_f);
    let std = [0, 1, 2].map(|c| (sq[c] / n_f - mean[c] * mean[c]).max(0.0).sqrt());
    json!({"min": per(min), "max": per(max), "mean": per(mean), "std": per(std), "count": [frames.len()]})
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_schemas::SequenceType;

    fn step(
        step: u32,
        action: Option<Primitive>,
        image: Option<u64>,
        symbol: Option<Symbol>,
    ) -> StepRow {
        StepRow {
            episode_id: "e".into(),
            step,
            action,
            observation: if image.is_some() {
                ObservationKind::Image
            } else {
                ObservationKind::Symbol
            },
            symbol,
            image_id: image,
            log_time_ns: i64::from(step),
        }
    }

    #[test]
    fn an_amid_demonstration_is_two_frames_with_the_next_primitives() {
        use Primitive::{Approach as A, Disassemble as D, Insert as I, Mate as M};
        let episode = EpisodeRow {
            episode_id: "e".into(),
            source_file: "f.mcap".into(),
            scenario: "static".into(),
            seed: None,
            episode_index: None,
            sigma_mm: None,
            requested_type: None,
            sequence_type: SequenceType::new(vec![A, M, I, D]),
            num_steps: 5,
            num_images: 2,
            final_symbol: Symbol::S2,
            start_time_ns: 0,
        };
        let steps = vec![
            step(0, None, None, Some(Symbol::S0)),
            step(1, Some(A), Some(10), None),
            step(2, Some(M), Some(11), None),
            step(3, Some(I), None, Some(Symbol::S1)),
            step(4, Some(D), None, Some(Symbol::S2)),
        ];
        let image = |id| ImageRow {
            image_id: id,
            episode_id: "e".into(),
            step: 0,
            width: 2,
            height: 2,
            encoding: "rgb8".into(),
            data: vec![7; 12],
        };
        let frames = frames(&[episode], &steps, &[image(10), image(11)], None).unwrap();
        let p = |x: Primitive| index_of(&Primitive::ALL, &x);
        let got: Vec<_> = frames
            .iter()
            .map(|f| {
                (
                    f.frame_index,
                    f.last_primitive,
                    f.action,
                    f.next_reading,
                    f.done,
                )
            })
            .collect();
        let s1 = index_of(&Symbol::ALL, &Symbol::S1);
        assert_eq!(
            got,
            vec![(0, p(A), p(M), -1, false), (1, p(M), p(I), s1, false)]
        );
        assert!(frames.iter().all(|f| f.png.starts_with(b"\x89PNG")));
    }
}
