//! Reading what the symbolic stages learn from: the latents (one μ per image, all from
//! one encoder) and the demonstrations (the dataset's steps, per episode, in order).

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use ndarray::Array2;
use unbolt_schemas::{LatentRow, Primitive, StepRow, Symbol, read_rows};

use crate::SymbolsError;
use crate::matrices::{DemoStep, Demonstration, Observed};
use crate::sweep::{Successor, Transition};

/// Every image's μ, as clustering sees it.
#[derive(Debug, Clone)]
pub struct LatentSet {
    /// The image of each row.
    pub ids: Vec<u64>,
    /// μ, one row per image (n × D).
    pub points: Array2<f64>,
    /// The hash of the encoder that made them.
    pub model_hash: String,
    /// Row of each image.
    pub row_of: HashMap<u64, usize>,
}

/// Reads `latents.parquet`: non-empty, one encoder, one dimension, finite values.
pub fn load_latents(path: &Path) -> Result<LatentSet, SymbolsError> {
    let bad = |problem: String| SymbolsError::File {
        path: path.to_path_buf(),
        problem,
    };
    let rows = read_rows::<LatentRow>(path)?;
    let first = rows.first().ok_or_else(|| bad("has no latents".into()))?;
    let (dim, model_hash) = (first.mu.len(), first.model_hash.clone());
    let mut values = Vec::with_capacity(rows.len() * dim);
    let mut row_of = HashMap::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        if r.model_hash != model_hash {
            return Err(bad(format!(
                "mixes latents of two encoders ({} and {}); re-run `unbolt embed --force`",
                model_hash, r.model_hash
            )));
        }
        if r.mu.len() != dim {
            return Err(bad(format!(
                "image {} has a {}-D latent, not {dim}-D",
                r.image_id,
                r.mu.len()
            )));
        }
        if r.mu.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!(
                "image {} has a latent that is not finite",
                r.image_id
            )));
        }
        if row_of.insert(r.image_id, i).is_some() {
            return Err(bad(format!("image {} appears twice", r.image_id)));
        }
        values.extend(r.mu.iter().map(|v| f64::from(*v)));
    }
    let points =
        Array2::from_shape_vec((rows.len(), dim), values).map_err(|e| bad(e.to_string()))?;
    Ok(LatentSet {
        ids: rows.iter().map(|r| r.image_id).collect(),
        points,
        model_hash,
        row_of,
    })
}

/// One episode's steps, in step order.
#[derive(Debug, Clone)]
pub(crate) struct Episode {
    /// Its id.
    pub id: String,
    /// Its steps.
    pub steps: Vec<StepRow>,
}

/// Reads `dataset/steps.parquet` grouped by episode (sorted by id, steps in order).
pub(crate) fn load_episodes(path: &Path) -> Result<Vec<Episode>, SymbolsError> {
    let mut by_id: BTreeMap<String, Vec<StepRow>> = BTreeMap::new();
    for s in read_rows::<StepRow>(path)? {
        by_id.entry(s.episode_id.clone()).or_default().push(s);
    }
    Ok(by_id
        .into_iter()
        .map(|(id, mut steps)| {
            steps.sort_by_key(|s| s.step);
            Episode { id, steps }
        })
        .collect())
}

/// What a step observed, with its image as a latent row; a clear error when the step's
/// image has no latent or it observed nothing.
fn observed(
    path: &Path,
    episode: &Episode,
    step: &StepRow,
    latents: &LatentSet,
) -> Result<(Option<Primitive>, Result<usize, Symbol>), SymbolsError> {
    let bad = |problem: String| SymbolsError::File {
        path: path.to_path_buf(),
        problem: format!("episode {} step {}: {problem}", episode.id, step.step),
    };
    let action = step.action;
    let what = match (step.image_id, step.symbol) {
        (Some(id), _) => Ok(*latents.row_of.get(&id).ok_or_else(|| {
            bad(format!(
                "image {id} has no latent in latents.parquet; re-run `unbolt embed` after ingest"
            ))
        })?),
        (None, Some(s)) => Err(s),
        (None, None) => return Err(bad("observed neither an image nor a symbol".into())),
    };
    Ok((action, what))
}

/// For the k sweep: the demonstration of every latent row and the demonstrated
/// transitions that start from an image.
pub(crate) fn sweep_inputs(
    path: &Path,
    episodes: &[Episode],
    latents: &LatentSet,
) -> Result<(Vec<usize>, Vec<Transition>), SymbolsError> {
    let mut episode_of = vec![usize::MAX; latents.ids.len()];
    let mut transitions = Vec::new();
    for (e, episode) in episodes.iter().enumerate() {
        let obs: Vec<_> = episode
            .steps
            .iter()
            .map(|s| observed(path, episode, s, latents))
            .collect::<Result<_, _>>()?;
        for (i, (action, what)) in obs.iter().enumerate() {
            if let Ok(row) = what {
                episode_of[*row] = e;
            }
            let (Some(action), Some((_, Ok(from)))) = (action, i.checked_sub(1).map(|j| &obs[j]))
            else {
                continue;
            };
            transitions.push(Transition {
                from: *from,
                action: *action as u8,
                to: match what {
                    Ok(row) => Successor::Image(*row),
                    Err(s) => Successor::Symbol(*s as u8),
                },
            });
        }
    }
    if let Some(row) = episode_of.iter().position(|e| *e == usize::MAX) {
        return Err(SymbolsError::File {
            path: path.to_path_buf(),
            problem: format!(
                "image {} of latents.parquet is in no episode of the dataset; re-run `unbolt embed` after ingest",
                latents.ids[row]
            ),
        });
    }
    Ok((episode_of, transitions))
}

/// The class of every latent row: the letters of the actions after its image in its
/// demonstration (empty for an image the dataset does not place, which
/// [`sweep_inputs`] reports first).
pub(crate) fn image_classes(episodes: &[Episode], latents: &LatentSet) -> Vec<String> {
    let mut classes = vec![String::new(); latents.ids.len()];
    for episode in episodes {
        for (i, step) in episode.steps.iter().enumerate() {
            let Some(row) = step.image_id.and_then(|id| latents.row_of.get(&id)) else {
                continue;
            };
            classes[*row] = episode.steps[i + 1..]
                .iter()
                .filter_map(|s| s.action.map(Primitive::letter))
                .collect();
        }
    }
    classes
}

/// What the k sweep runs on: the latents, the demonstration of every latent row, and the
/// demonstrated transitions that start from an image.
#[derive(Debug, Clone)]
pub struct SweepInputs {
    /// The latents (`latents.parquet`).
    pub latents: LatentSet,
    /// The demonstration (index in episode-id order) of every latent row.
    pub episode_of: Vec<usize>,
    /// The demonstrated transitions from an image.
    pub transitions: Vec<Transition>,
    /// The class of every latent row: the letters of the actions that followed the
    /// image in its demonstration (its suffix, as `relate` names classes).
    pub classes: Vec<String>,
}

impl SweepInputs {
    /// Reads them from `latents.parquet` and `dataset/steps.parquet`.
    pub fn load(latents: &Path, steps: &Path) -> Result<Self, SymbolsError> {
        let latents = load_latents(latents)?;
        let episodes = load_episodes(steps)?;
        let (episode_of, transitions) = sweep_inputs(steps, &episodes, &latents)?;
        let classes = image_classes(&episodes, &latents);
        Ok(Self {
            latents,
            episode_of,
            transitions,
            classes,
        })
    }
}

/// The demonstrations with each image replaced by its cluster (`cluster_of[row]`).
pub(crate) fn demonstrations(
    path: &Path,
    episodes: &[Episode],
    latents: &LatentSet,
    cluster_of: &[usize],
) -> Result<Vec<Demonstration>, SymbolsError> {
    episodes
        .iter()
        .map(|episode| {
            episode
                .steps
                .iter()
                .map(|s| {
                    let (action, what) = observed(path, episode, s, latents)?;
                    Ok(DemoStep {
                        action,
                        observed: match what {
                            Ok(row) => Observed::Image(cluster_of[row]),
                            Err(symbol) => Observed::Symbol(symbol),
                        },
                    })
                })
                .collect()
        })
        .collect()
}
