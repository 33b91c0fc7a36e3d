//! Ingest in shards: shard I of N reads a contiguous part of the input files (bags) in
//! the order ingest reads them (as given, a directory's sorted by name), numbering its image parts by the file's place in the whole list;
//! the gather joins the shards' tables in shard order (so in file order, as one run
//! writes them), links their image parts into `dataset/images/`, and checks episode ids
//! across shards as one run checks them across files.

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use unbolt_run::{ShardRun, Sharding, StageContext, layout};
use unbolt_schemas::{EpisodeRow, GroundTruthRow, StepRow, Table};

use crate::ingest_stage::{Dataset, Ingest, IngestSummary};
use crate::{DatasetError, read_rows};

impl Ingest<'_> {
    /// The files (bags) of `0..len` this run reads: all, or its shard's part.
    pub(crate) fn part(&self, len: usize) -> Result<Range<usize>, DatasetError> {
        let Some(Sharding::Part(shard)) = self.sharding else {
            return Ok(0..len);
        };
        if shard.count as usize > len {
            return Err(DatasetError::TooManyShards {
                shards: shard.count,
                files: len,
            });
        }
        let part = shard.range(len as u64);
        Ok(part.start as usize..part.end as usize)
    }
}

/// The shards' rows joined in shard order, their image parts linked into the staging
/// area, and their summaries added up; fails on an episode id in two shards, or when no
/// shard kept an episode.
pub(crate) fn gather(ctx: &StageContext) -> Result<(Dataset, IngestSummary), DatasetError> {
    let mut dataset = Dataset::default();
    let mut summary = IngestSummary::default();
    let mut seen: HashMap<String, PathBuf> = HashMap::new();
    let images_dir = ctx.output(layout::IMAGES.path)?;
    std::fs::create_dir_all(&images_dir).map_err(|e| DatasetError::io(&images_dir, e))?;
    for shard in ctx.shards() {
        let part: IngestSummary = shard
            .summary()
            .map_err(|source| DatasetError::ShardSummary {
                path: shard.root.clone(),
                source,
            })?;
        let episodes = read_rows::<EpisodeRow>(&shard.root.join(EpisodeRow::PATH))?;
        for episode in &episodes {
            let file = ctx.input(&episode.source_file);
            if let Some(first) = seen.insert(episode.episode_id.clone(), file.clone()) {
                return Err(DatasetError::DuplicateEpisode {
                    episode: episode.episode_id.clone(),
                    first,
                    second: file,
                });
            }
        }
        dataset.episodes.extend(episodes);
        dataset
            .steps
            .extend(read_rows::<StepRow>(&shard.root.join(StepRow::PATH))?);
        let truth = shard.root.join(GroundTruthRow::PATH);
        if truth.exists() {
            dataset.truth.extend(read_rows::<GroundTruthRow>(&truth)?);
        }
        link_images(shard, &images_dir)?;
        summary.files.extend(part.files);
        summary.bytes_read += part.bytes_read;
        summary.images += part.images;
        summary.skipped.extend(part.skipped);
        for (topic, n) in part.ignored_topics {
            *summary.ignored_topics.entry(topic).or_default() += n;
        }
    }
    dataset.finish(summary)
}

/// Links every image part of `shard` into `to` (a copy where links cannot be made).
fn link_images(shard: &ShardRun, to: &Path) -> Result<(), DatasetError> {
    let from = shard.root.join(layout::IMAGES.path);
    let entries = std::fs::read_dir(&from).map_err(|e| DatasetError::io(&from, e))?;
    for entry in entries {
        let path = entry.map_err(|e| DatasetError::io(&from, e))?.path();
        let Some(name) = path.file_name() else {
            continue;
        };
        let target = to.join(name);
        shard
            .link(&path, &target)
            .map_err(|e| DatasetError::io(&target, e))?;
    }
    Ok(())
}
