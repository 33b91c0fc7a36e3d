//! The `operators` stage: the demonstrations with each image replaced by its GMM
//! cluster, turned into N_cs, Q, K, T^a and P^a, and written with the GMM and the
//! encoder's hash as `operators/operators.json`, with a heatmap of P^a per primitive.
//! The file records, for provenance, the configs of the stages that made its inputs as
//! those stages recorded them (train's `model/config.json`, embed's and cluster's
//! manifests), not the config of the command that ran it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use unbolt_run::layout::{self, Artifact, CLUSTERS, LATENTS, OPERATORS, PSG, STEPS, WEIGHTS};
use unbolt_run::{Input, ParamError, Params, RunDir, Stage, StageContext, hash_path};
use unbolt_schemas::{Primitive, PsgRow, read_rows};

use crate::SymbolsError;
use crate::cluster_stage::{GMM_FILE, load_gmm_file};
use crate::demos::{LatentSet, demonstrations, load_episodes, load_latents};
use crate::gmm::{GmmModel, GmmParams, Psg, argmax_rows, fit_gmm, set_familiarity_floor};
use crate::matrices::build_matrices;
use crate::operators::{EncoderRef, Operators, OperatorsFile};
use crate::plots::plot_transition;

/// The stage's name.
pub const OPERATORS_STAGE: &str = layout::stage::OPERATORS;
/// Its output directory, relative to the run directory.
pub const OPERATORS_DIR: &str = OPERATORS.path;
/// The operators file inside it.
pub const OPERATORS_FILE: &str = "operators.json";
/// The trained model's config (train writes it beside the weights): its `train` table
/// is what operators.json records of training.
const MODEL_CONFIG: Artifact = Artifact::new(layout::stage::TRAIN, "model/config.json");

/// The operators stage's parameters: none. What the operators depend on (the
/// clustering, the latents, the demonstrations, the encoder) are its inputs, whose hashes
/// the manifest keeps; recorded as `{}`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorsParams {}

impl Params for OperatorsParams {
    fn check(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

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
    let encoder_hash = hash_path(encoder_path)?;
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

/// What operators are learned from: the demonstrations' steps table, the latents, the
/// cluster of every latent row, and the GMM whose components those clusters are.
struct Sources<'a> {
    steps: &'a Path,
    latents: &'a LatentSet,
    cluster_of: &'a [usize],
    gmm: GmmModel,
}

/// What learning operators produced: the checked operators and how many demonstrations
/// they came from.
struct Learned {
    operators: Operators,
    demonstrations: usize,
}

/// The demonstrations (images replaced by their clusters) → matrices → the operators
/// file, checked the way a planner's load checks it (`file_path` names it in errors).
fn learn(
    sources: Sources<'_>,
    encoder: EncoderRef,
    config: serde_json::Value,
    file_path: &Path,
) -> Result<Learned, SymbolsError> {
    let episodes = load_episodes(sources.steps)?;
    let demos = demonstrations(
        sources.steps,
        &episodes,
        sources.latents,
        sources.cluster_of,
    )?;
    let matrices = build_matrices(sources.gmm.weights.len(), &demos)?;
    let file = OperatorsFile::new(&matrices, sources.gmm, encoder, config);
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
    let latents = load_latents(&run.path(LATENTS.path))?;
    let hash = checked_encoder_hash(
        &run.path(encoder),
        &[(run.path(LATENTS.path), latents.model_hash.as_str())],
    )?;
    let mut gmm = fit_gmm(&latents.points, k, gmm_params, seed)?;
    set_familiarity_floor(&mut gmm, &latents.points)?;
    let cluster_of = argmax_rows(&Psg::new(&gmm)?.posteriors(&latents.points)?);
    let encoder = EncoderRef {
        path: encoder.to_path_buf(),
        hash,
    };
    let config = serde_json::json!({ "k": k, "seed": seed });
    let sources = Sources {
        steps: &run.path(STEPS.path),
        latents: &latents,
        cluster_of: &cluster_of,
        gmm,
    };
    Ok(learn(sources, encoder, config, &run.path(LATENTS.path))?.operators)
}

/// The cluster of every latent row, from the cluster stage's PSG table: every image in
/// exactly one of the `k` clusters.
fn clusters_of(psg_path: &Path, latents: &LatentSet, k: usize) -> Result<Vec<usize>, SymbolsError> {
    let bad = |problem: String| SymbolsError::File {
        path: psg_path.to_path_buf(),
        problem,
    };
    let mut cluster_of = vec![usize::MAX; latents.ids.len()];
    for r in read_rows::<PsgRow>(psg_path)? {
        let row = latents.row_of.get(&r.image_id).ok_or_else(|| {
            bad(format!(
                "image {} has no latent; re-run `unbolt cluster`",
                r.image_id
            ))
        })?;
        if r.cluster as usize >= k {
            return Err(bad(format!(
                "image {} is in cluster {} of k = {k}",
                r.image_id, r.cluster
            )));
        }
        cluster_of[*row] = r.cluster as usize;
    }
    if let Some(row) = cluster_of.iter().position(|c| *c == usize::MAX) {
        return Err(bad(format!(
            "image {} has no cluster; re-run `unbolt cluster`",
            latents.ids[row]
        )));
    }
    Ok(cluster_of)
}

/// The `key` table of the config `stage` recorded in its manifest.
fn recorded_config(
    run: &RunDir,
    stage: &str,
    key: &str,
) -> Result<serde_json::Value, SymbolsError> {
    let path = run.manifest_path(stage);
    let manifest = run.manifest(stage)?.ok_or_else(|| SymbolsError::File {
        path: path.clone(),
        problem: format!(
            "is missing: operators.json records the {key} config from it (run `unbolt {stage}`)"
        ),
    })?;
    manifest
        .config
        .get(key)
        .cloned()
        .ok_or_else(|| SymbolsError::File {
            path,
            problem: format!("records no `{key}` config"),
        })
}

/// The configs of the stages that made the inputs, as they recorded them:
/// `{"train": …, "embed": …, "cluster": …}`.
fn provenance(run: &RunDir) -> Result<serde_json::Value, SymbolsError> {
    let path = run.path(MODEL_CONFIG.path);
    let model: serde_json::Value = unbolt_run::read_json(&path)?;
    let train = model
        .get("train")
        .cloned()
        .ok_or_else(|| SymbolsError::File {
            path,
            problem: "has no `train` config".into(),
        })?;
    Ok(serde_json::json!({
        "train": train,
        "embed": recorded_config(run, layout::stage::EMBED, "embed")?,
        "cluster": recorded_config(run, layout::stage::CLUSTER, "cluster")?,
    }))
}

/// The operators stage.
#[derive(Debug, Clone, Default)]
pub struct OperatorsStage {
    params: OperatorsParams,
}

impl OperatorsStage {
    /// The stage.
    pub fn new() -> Self {
        Self::default()
    }
}

impl Stage for OperatorsStage {
    type Params = OperatorsParams;
    type Summary = OperatorsSummary;
    type Error = SymbolsError;
    const NAME: &'static str = OPERATORS_STAGE;
    const VERSION: u32 = 1;

    fn params(&self) -> &OperatorsParams {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![
            CLUSTERS.into(),
            LATENTS.into(),
            STEPS.into(),
            WEIGHTS.into(),
            MODEL_CONFIG.into(),
        ]
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![OPERATORS]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<OperatorsSummary, SymbolsError> {
        let gmm_path = ctx.input(CLUSTERS.join(GMM_FILE));
        let gmm = load_gmm_file(&gmm_path)?;
        let latents = load_latents(&ctx.input(LATENTS.path))?;
        let encoder_hash = checked_encoder_hash(
            &ctx.input(WEIGHTS.path),
            &[
                (ctx.input(LATENTS.path), latents.model_hash.as_str()),
                (gmm_path, gmm.model_hash.as_str()),
            ],
        )?;
        let cluster_of = clusters_of(&ctx.input(PSG.path), &latents, gmm.k)?;
        let encoder = EncoderRef {
            path: WEIGHTS.rel().to_path_buf(),
            hash: encoder_hash.clone(),
        };
        let sources = Sources {
            steps: &ctx.input(STEPS.path),
            latents: &latents,
            cluster_of: &cluster_of,
            gmm: gmm.gmm,
        };
        let file_path = ctx.input(layout::OPERATORS_FILE.path);
        // The stage context lends no manifests: read them from the run directory it is in.
        let mut config = provenance(&RunDir::new(ctx.input("")))?;
        // Which rule chose the states ("given" when k was): the config alone does not say.
        config["states_chosen_by"] = serde_json::Value::from(gmm.chosen_by.clone());
        let learned = learn(sources, encoder, config, &file_path)?;
        write_outputs(ctx, &learned.operators)?;
        let file = learned.operators.file();
        Ok(OperatorsSummary {
            k: gmm.k,
            states: file.states.len(),
            groups: file.groups.len(),
            demonstrations: learned.demonstrations,
            transitions: file
                .actions
                .iter()
                .map(|(a, m)| (*a, m.t.iter().flatten().sum::<f64>() as usize))
                .collect(),
            encoder_hash,
        })
    }
}

/// operators.json and a heatmap of P^a per primitive.
fn write_outputs(ctx: &StageContext, operators: &Operators) -> Result<(), SymbolsError> {
    unbolt_run::write_json(&ctx.output(layout::OPERATORS_FILE.path)?, operators.file())?;
    for primitive in Primitive::ALL {
        let path = ctx.output(OPERATORS.join(format!("P-{}.png", primitive.name())))?;
        plot_transition(
            &path,
            primitive,
            operators.transition(primitive),
            &operators.display_names(),
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use unbolt_run::Classify;

    use super::*;

    #[test]
    fn the_operators_file_lies_in_the_operators_directory() {
        assert_eq!(
            Path::new(OPERATORS_DIR).join(OPERATORS_FILE),
            layout::OPERATORS_FILE.rel()
        );
    }

    fn write(path: PathBuf, value: serde_json::Value) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, serde_json::to_vec(&value).unwrap()).unwrap();
    }

    fn manifest(stage: &str, config: serde_json::Value) -> serde_json::Value {
        serde_json::json!({
            "stage": stage, "stage_version": 1, "unbolt_version": "test", "build": "",
            "config": config, "inputs": {}, "outputs": {}, "started_unix_secs": 0,
            "duration_secs": 0.0, "summary": null,
        })
    }

    #[test]
    fn provenance_comes_from_what_the_stages_recorded() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        write(
            run.path(MODEL_CONFIG.path),
            serde_json::json!({ "train": { "epochs": 2 }, "arch": {} }),
        );
        write(
            run.manifest_path("cluster"),
            manifest("cluster", serde_json::json!({ "cluster": { "k_min": 3 } })),
        );
        let err = provenance(&run).unwrap_err();
        assert!(err.to_string().contains("unbolt embed"), "{err}");
        assert_eq!(err.failure(), unbolt_run::Failure::BadInput);
        write(
            run.manifest_path("embed"),
            manifest("embed", serde_json::json!({ "embed": { "batch_size": 7 } })),
        );
        assert_eq!(
            provenance(&run).unwrap(),
            serde_json::json!({
                "train": { "epochs": 2 },
                "embed": { "batch_size": 7 },
                "cluster": { "k_min": 3 },
            })
        );
    }

    #[test]
    fn operators_record_no_config_of_their_own() {
        assert_eq!(
            serde_json::to_value(OperatorsStage::new().params()).unwrap(),
            serde_json::json!({})
        );
    }
}
