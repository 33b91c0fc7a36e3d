//! The `operators` stage: the demonstrations with each image replaced by its GMM
//! cluster, turned into N_cs, Q, K, T^a and P^a, and written with the GMM and the
//! encoder's hash as `operators/operators.json`, with a heatmap of P^a per primitive.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use unbolt_run::{Input, Outcome, RunDir, RunError, StageSpec, hash_path, run_stage};
use unbolt_schemas::{Primitive, PsgRow, read_rows};

use crate::SymbolsError;
use crate::cluster_stage::{CLUSTERS_DIR, GMM_FILE, load_gmm_file};
use crate::demos::{LATENTS, LatentSet, STEPS, demonstrations, load_episodes, load_latents};
use crate::gmm::{GmmModel, GmmParams, Psg, argmax_rows, fit_gmm};
use crate::matrices::build_matrices;
use crate::operators::{EncoderRef, Operators, OperatorsFile};
use crate::plots::plot_transition;

/// The stage's name.
pub const OPERATORS_STAGE: &str = "operators";
/// Its output directory, relative to the run directory.
pub const OPERATORS_DIR: &str = "operators";
/// The operators file inside it.
pub const OPERATORS_FILE: &str = "operators.json";
const STAGE_VERSION: u32 = 1;

/// What operators did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OperatorsSummary {
    /// Image clusters.
    pub k: usize,
    /// States (k + s0, s1, s2, ⊥).
    pub states: usize,
    /// Groups (sequence type, position).
    pub groups: usize,
    /// Demonstrations used.
    pub demonstrations: usize,
    /// Group-to-group transitions in T^a, per primitive.
    pub transitions: Vec<(Primitive, usize)>,
    /// The encoder's hash.
    pub encoder_hash: String,
}

/// The encoder's hash, checked against the hash the latents (and, when given, the GMM)
/// were made with.
fn checked_encoder_hash(
    encoder_path: &Path,
    made_with: &[(PathBuf, &str)],
) -> Result<String, SymbolsError> {
    let encoder_hash = hash_path(encoder_path).map_err(|e| SymbolsError::File {
        path: encoder_path.to_path_buf(),
        problem: e.to_string(),
    })?;
    for (what, hash) in made_with {
        if *hash != encoder_hash {
            return Err(SymbolsError::File {
                path: what.clone(),
                problem: format!(
                    "was made with encoder {hash}, but {} is {encoder_hash}; re-run `unbolt embed` and `unbolt cluster`",
                    encoder_path.display()
                ),
            });
        }
    }
    Ok(encoder_hash)
}

/// What learning operators produced: the checked operators and how many demonstrations
/// they came from.
struct Learned {
    operators: Operators,
    demonstrations: usize,
}

/// The demonstrations (images replaced by `cluster_of`) → matrices → the operators file,
/// checked the way a planner's load checks it.
#[allow(clippy::too_many_arguments)]
fn learn(
    steps_path: &Path,
    latents: &LatentSet,
    cluster_of: &[usize],
    gmm: GmmModel,
    encoder: EncoderRef,
    config: serde_json::Value,
    file_path: &Path,
) -> Result<Learned, SymbolsError> {
    let episodes = load_episodes(steps_path)?;
    let demos = demonstrations(steps_path, &episodes, latents, cluster_of)?;
    let matrices = build_matrices(gmm.weights.len(), &demos)?;
    let file = OperatorsFile::new(&matrices, gmm, encoder, config);
    let operators = Operators::from_file(file).map_err(|problem| SymbolsError::File {
        path: file_path.to_path_buf(),
        problem,
    })?;
    Ok(Learned {
        operators,
        demonstrations: demos.len(),
    })
}

/// Operators learned for `k` clusters from a run's latents and demonstrations (a GMM
/// fitted at that k, each image in its most probable component): what the k-sweep
/// experiment plans with. `encoder` is the weights file relative to the run directory.
pub fn operators_for_k(
    run: &RunDir,
    k: usize,
    gmm_params: &GmmParams,
    seed: u64,
    encoder: &Path,
) -> Result<Operators, SymbolsError> {
    let latents = load_latents(&run.path(LATENTS))?;
    let hash = checked_encoder_hash(
        &run.path(encoder),
        &[(run.path(LATENTS), latents.model_hash.as_str())],
    )?;
    let gmm = fit_gmm(&latents.points, k, gmm_params, seed)?;
    let cluster_of = argmax_rows(&Psg::new(&gmm)?.posteriors(&latents.points)?);
    let encoder = EncoderRef {
        path: encoder.to_path_buf(),
        hash,
    };
    let config = serde_json::json!({ "k": k, "seed": seed });
    Ok(learn(
        &run.path(STEPS),
        &latents,
        &cluster_of,
        gmm,
        encoder,
        config,
        &run.path(LATENTS),
    )?
    .operators)
}

/// Runs the stage. `encoder` is the encoder's weights file relative to the run
/// directory (the latents and the GMM must come from it); `config` is recorded in the
/// operators file (the resolved config of the stages that made them).
pub fn run_operators(
    run: &RunDir,
    encoder: &Path,
    config: &serde_json::Value,
    force: bool,
    unbolt_version: &str,
) -> Result<(Outcome, OperatorsSummary), RunError> {
    let spec = StageSpec {
        name: OPERATORS_STAGE.into(),
        version: STAGE_VERSION,
        unbolt_version: unbolt_version.into(),
        inputs: vec![
            Input::from_stage(CLUSTERS_DIR, "cluster"),
            Input::from_stage(LATENTS, "embed"),
            Input::from_stage(STEPS, "ingest"),
            Input::from_stage(encoder, "train"),
        ],
        outputs: vec![PathBuf::from(OPERATORS_DIR)],
        config: config.clone(),
        force,
    };
    let mut summary = OperatorsSummary::default();
    let outcome = run_stage(run, &spec, |ctx| -> Result<(), SymbolsError> {
        let clusters = PathBuf::from(CLUSTERS_DIR);
        let gmm_path = ctx.input(clusters.join(GMM_FILE));
        let gmm = load_gmm_file(&gmm_path)?;
        let latents = load_latents(&ctx.input(LATENTS))?;
        let encoder_hash = checked_encoder_hash(
            &ctx.input(encoder),
            &[
                (ctx.input(LATENTS), latents.model_hash.as_str()),
                (gmm_path.clone(), gmm.model_hash.as_str()),
            ],
        )?;
        let psg_path = ctx.input(clusters.join("psg.parquet"));
        let mut cluster_of = vec![usize::MAX; latents.ids.len()];
        for r in read_rows(&psg_path, PsgRow::from_batch)? {
            let row = latents
                .row_of
                .get(&r.image_id)
                .ok_or_else(|| SymbolsError::File {
                    path: psg_path.clone(),
                    problem: format!(
                        "image {} has no latent; re-run `unbolt cluster`",
                        r.image_id
                    ),
                })?;
            if r.cluster as usize >= gmm.k {
                return Err(SymbolsError::File {
                    path: psg_path.clone(),
                    problem: format!(
                        "image {} is in cluster {} of k = {}",
                        r.image_id, r.cluster, gmm.k
                    ),
                });
            }
            cluster_of[*row] = r.cluster as usize;
        }
        if let Some(row) = cluster_of.iter().position(|c| *c == usize::MAX) {
            return Err(SymbolsError::File {
                path: psg_path,
                problem: format!(
                    "image {} has no cluster; re-run `unbolt cluster`",
                    latents.ids[row]
                ),
            });
        }
        let file_path = run.path(OPERATORS_DIR).join(OPERATORS_FILE);
        let k = gmm.k;
        let encoder_ref = EncoderRef {
            path: encoder.to_path_buf(),
            hash: encoder_hash.clone(),
        };
        let learned = learn(
            &ctx.input(STEPS),
            &latents,
            &cluster_of,
            gmm.gmm,
            encoder_ref,
            config.clone(),
            &file_path,
        )?;
        let operators = &learned.operators;
        let out = |name: &str| -> Result<PathBuf, SymbolsError> {
            ctx.output(PathBuf::from(OPERATORS_DIR).join(name))
                .map_err(|e| SymbolsError::File {
                    path: run.path(OPERATORS_DIR),
                    problem: e.to_string(),
                })
        };
        let path = out(OPERATORS_FILE)?;
        let json = serde_json::to_vec_pretty(operators.file()).map_err(|e| SymbolsError::File {
            path: path.clone(),
            problem: e.to_string(),
        })?;
        std::fs::write(&path, json).map_err(|e| SymbolsError::File {
            path: path.clone(),
            problem: e.to_string(),
        })?;
        for primitive in Primitive::ALL {
            let path = out(&format!("P-{}.png", primitive.name()))?;
            plot_transition(
                &path,
                primitive,
                operators.transition(primitive),
                operators.state_names(),
            )?;
        }
        let file = operators.file();
        summary = OperatorsSummary {
            k,
            states: file.states.len(),
            groups: file.groups.len(),
            demonstrations: learned.demonstrations,
            transitions: file
                .actions
                .iter()
                .map(|(a, m)| (*a, m.t.iter().flatten().sum::<f64>() as usize))
                .collect(),
            encoder_hash,
        };
        ctx.set_summary(serde_json::to_value(&summary).unwrap_or_default());
        Ok(())
    })?;
    let summary = outcome.summary_or(summary);
    Ok((outcome, summary))
}
