//! Ingest without writing: every bag read exactly as the `ingest` stage reads it (the
//! same readers, the same checks, `--skip-bad-episodes` the same), the images decoded
//! and prepared, but nothing written anywhere. It is `inspect`'s verdict, so that
//! "ready" means what ingest will do.

use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::Serialize;

use crate::bags::Bag;
use crate::ingest_stage::{Dataset, IngestConfig, IngestSummary, check_label_bags};
use crate::labels::{LabelRow, read_labels};
use crate::reader::FileRows;
use crate::source::SourceKind;
use crate::{DatasetError, Skip};

/// What ingest would make of one bag.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Verdict {
    /// Ingest reads it.
    Ready {
        /// Episodes it would write.
        episodes: u64,
        /// Their steps.
        steps: u64,
        /// Their images.
        images: u64,
        /// Episodes it would leave out (under `--skip-bad-episodes`), and why.
        skipped: Vec<Skip>,
    },
    /// Ingest fails on it, with ingest's own message.
    Fails {
        /// The error, as ingest reports it.
        error: String,
    },
}

impl Verdict {
    /// Whether ingest reads it.
    pub fn is_ready(&self) -> bool {
        matches!(self, Self::Ready { .. })
    }

    fn of(rows: &Result<FileRows, DatasetError>) -> Self {
        match rows {
            Ok(rows) => Self::Ready {
                episodes: rows.episodes.len() as u64,
                steps: rows.steps.len() as u64,
                images: rows.images,
                skipped: rows.skipped.clone(),
            },
            Err(e) => Self::Fails {
                error: e.to_string(),
            },
        }
    }
}

/// What ingest would make of a set of bags.
#[derive(Debug)]
pub struct DryRun {
    /// Per bag, in input order.
    pub bags: Vec<Verdict>,
    /// The whole input: the summary ingest would record, or the error it would stop
    /// with (a bag's, the labels table's, an episode in two bags, nothing left).
    pub overall: Result<IngestSummary, DatasetError>,
    /// The labels table's rows, when the source is one and it was read.
    pub labels: Option<Vec<LabelRow>>,
}

/// Reads `bags` as `ingest` with `config` would, writing nothing, and the labels table
/// first when the source is one (its path as given, from the current directory, as
/// `unbolt ingest` resolves it). Counts bags on `progress`.
pub fn dry_run(config: &IngestConfig, bags: &[Bag], progress: &ProgressBar) -> DryRun {
    let labels = if config.ingest.source.kind == SourceKind::Labels {
        let path = Path::new(&config.ingest.source.labels);
        if !path.exists() {
            let problem = "the labels table ([ingest.source] labels) is missing".into();
            let error = DatasetError::File {
                path: path.to_path_buf(),
                problem,
            };
            return fails_whole(bags, error);
        }
        match read_labels(path).and_then(|rows| check_label_bags(path, &rows, bags).map(|()| rows))
        {
            Ok(rows) => Some(rows),
            Err(e) => return fails_whole(bags, e),
        }
    } else {
        None
    };
    let rows = labels.as_deref().unwrap_or_default();
    progress.set_length(bags.len() as u64);
    let hidden = ProgressBar::hidden();
    // The unbolt source reads files, numbered across bags as ingest numbers them.
    let first_file: Vec<usize> = bags
        .iter()
        .scan(0, |n, b| {
            let first = *n;
            *n += b.files.len();
            Some(first)
        })
        .collect();
    let results: Vec<Result<FileRows, DatasetError>> = (0..bags.len())
        .into_par_iter()
        .map(|i| {
            let result = if config.ingest.source.kind == SourceKind::Unbolt {
                let files = &bags[i].files;
                let none = vec![None; files.len()];
                config
                    .read_files(files, first_file[i], &none, &hidden)
                    .map(concat)
            } else {
                config
                    .read_bags(bags, i..i + 1, rows, &[None], &hidden)
                    .map(concat)
            };
            progress.inc(1);
            result
        })
        .collect();
    progress.finish_and_clear();
    let verdicts = results.iter().map(Verdict::of).collect();
    let root = std::env::current_dir().unwrap_or_default();
    let paths: Vec<PathBuf> = bags.iter().map(|b| b.path.clone()).collect();
    let overall = results
        .into_iter()
        .collect::<Result<Vec<FileRows>, DatasetError>>()
        .and_then(|all| Dataset::merge(&root, &paths, all, false))
        .map(|(_, summary)| summary);
    DryRun {
        bags: verdicts,
        overall,
        labels,
    }
}

/// A failure before any bag is read: every bag fails with it.
fn fails_whole(bags: &[Bag], error: DatasetError) -> DryRun {
    DryRun {
        bags: bags
            .iter()
            .map(|_| Verdict::Fails {
                error: error.to_string(),
            })
            .collect(),
        overall: Err(error),
        labels: None,
    }
}

/// One bag's files' rows as one.
fn concat(files: Vec<FileRows>) -> FileRows {
    let mut out = FileRows::default();
    for f in files {
        out.episodes.extend(f.episodes);
        out.steps.extend(f.steps);
        out.truth.extend(f.truth);
        out.images += f.images;
        out.skipped.extend(f.skipped);
        for (topic, n) in f.ignored {
            *out.ignored.entry(topic).or_default() += n;
        }
        out.bytes += f.bytes;
    }
    out
}
