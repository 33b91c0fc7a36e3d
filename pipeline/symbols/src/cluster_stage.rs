//! The `cluster` stage: K-means on μ for every k of a range, each k scored by the
//! incorrect-sequence rate and the transition entropy; k chosen by the configured rule
//! (or given); a GMM with that k for PSG. Writes `clusters/`: the sweep table and plot,
//! the K-means labels of every k, the chosen clustering's PSG per image and the GMM.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use unbolt_run::{Input, Outcome, RunDir, RunError, StageSpec, run_stage};
use unbolt_schemas::{ClusterLabelRow, PsgRow, SweepTableRow, write_table};

use crate::SymbolsError;
use crate::demos::{LATENTS, STEPS, load_episodes, load_latents, sweep_inputs};
use crate::gmm::{GmmModel, GmmParams, Psg, argmax_rows, fit_gmm};
use crate::plots::plot_sweep;
use crate::sweep::{
    SweepRow, choose_k_by_entropy, choose_k_by_incorrect, demonstrations, sweep_with,
};

/// The stage's name.
pub const CLUSTER_STAGE: &str = "cluster";
/// Its output directory, relative to the run directory.
pub const CLUSTERS_DIR: &str = "clusters";
/// The GMM file inside it.
pub const GMM_FILE: &str = "gmm.json";
const STAGE_VERSION: u32 = 1;

/// How k is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KRule {
    /// The paper's: the smallest k whose incorrect-sequence rate is under the threshold.
    #[default]
    IncorrectSequences,
    /// DESIGN.md §4's: among the k under the threshold, the lowest transition entropy.
    TransitionEntropy,
}

/// The `[cluster]` config table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterParams {
    /// Smallest k of the sweep. Default 2.
    pub k_min: usize,
    /// Largest k of the sweep. Default 8.
    pub k_max: usize,
    /// Use this k instead of a rule's choice (it need not lie in the sweep).
    pub k: Option<usize>,
    /// The rule that chooses k. Default incorrect-sequences (the paper's).
    pub rule: KRule,
    /// Highest incorrect-sequence rate a k may have to be chosen. Default 0.2.
    pub incorrect_threshold: f64,
    /// Seed of K-means and the GMM. Default 0.
    pub seed: u64,
    /// The GMM (`[cluster.gmm]`).
    pub gmm: GmmParams,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self {
            k_min: 2,
            k_max: 8,
            k: None,
            rule: KRule::default(),
            incorrect_threshold: 0.2,
            seed: 0,
            gmm: GmmParams::default(),
        }
    }
}

impl ClusterParams {
    /// Validates the values before any work.
    pub fn check(&self) -> Result<(), SymbolsError> {
        let bad = |name, reason: String| Err(SymbolsError::Param { name, reason });
        if self.k_min < 1 || self.k_max < self.k_min {
            return bad(
                "cluster.k_min/k_max",
                format!(
                    "need 1 <= k_min <= k_max, got {}..={}",
                    self.k_min, self.k_max
                ),
            );
        }
        if self.k == Some(0) {
            return bad("cluster.k", "must be at least 1".into());
        }
        if !(0.0..=1.0).contains(&self.incorrect_threshold) {
            return bad(
                "cluster.incorrect_threshold",
                format!("must lie in [0, 1], got {}", self.incorrect_threshold),
            );
        }
        self.gmm.check()
    }
}

/// What the GMM file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GmmFile {
    /// The chosen number of clusters.
    pub k: usize,
    /// How it was chosen: "given", or the rule.
    pub chosen_by: String,
    /// The hash of the encoder whose latents were clustered.
    pub model_hash: String,
    /// The latent dimension.
    pub latent_dim: usize,
    /// The mixture.
    pub gmm: GmmModel,
}

/// What cluster did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ClusterSummary {
    /// Latents clustered.
    pub latents: usize,
    /// Demonstrations they come from.
    pub demonstrations: usize,
    /// The sweep.
    pub sweep: Vec<SweepRow>,
    /// The k each rule picks (None: no k under the threshold).
    pub k_by_incorrect: Option<usize>,
    /// The k the entropy rule picks.
    pub k_by_entropy: Option<usize>,
    /// The k used.
    pub k: usize,
    /// How: "given", "incorrect-sequences", "transition-entropy", or
    /// "lowest-incorrect-rate" when no k met the threshold.
    pub chosen_by: String,
    /// Images per GMM cluster.
    pub cluster_sizes: Vec<usize>,
    /// Mean of each image's highest PSG probability (how confident grounding is).
    pub mean_max_psg: f64,
}

/// Picks k: given, else the rule's choice, else (nothing under the threshold) the
/// smallest k with the lowest incorrect rate.
fn choose_k(
    params: &ClusterParams,
    rows: &[SweepRow],
) -> (usize, String, Option<usize>, Option<usize>) {
    let by_incorrect = choose_k_by_incorrect(rows, params.incorrect_threshold);
    let by_entropy = choose_k_by_entropy(rows, params.incorrect_threshold);
    if let Some(k) = params.k {
        return (k, "given".into(), by_incorrect, by_entropy);
    }
    let chosen = match params.rule {
        KRule::IncorrectSequences => by_incorrect.map(|k| (k, "incorrect-sequences")),
        KRule::TransitionEntropy => by_entropy.map(|k| (k, "transition-entropy")),
    };
    let (k, how) = chosen.unwrap_or_else(|| {
        let best = rows
            .iter()
            .min_by(|a, b| {
                a.incorrect_rate
                    .total_cmp(&b.incorrect_rate)
                    .then(a.k.cmp(&b.k))
            })
            .map_or(params.k_min, |r| r.k);
        (best, "lowest-incorrect-rate")
    });
    (k, how.into(), by_incorrect, by_entropy)
}

/// Runs the stage.
pub fn run_cluster(
    run: &RunDir,
    params: &ClusterParams,
    force: bool,
    unbolt_version: &str,
    progress: &indicatif::ProgressBar,
) -> Result<(Outcome, ClusterSummary), RunError> {
    let spec = StageSpec {
        name: CLUSTER_STAGE.into(),
        version: STAGE_VERSION,
        unbolt_version: unbolt_version.into(),
        inputs: vec![
            Input::from_stage(LATENTS, "embed"),
            Input::from_stage(STEPS, "ingest"),
        ],
        outputs: vec![PathBuf::from(CLUSTERS_DIR)],
        config: serde_json::json!({ "cluster": params }),
        force,
    };
    let mut summary = ClusterSummary::default();
    let outcome = run_stage(run, &spec, |ctx| -> Result<(), SymbolsError> {
        params.check()?;
        let latents = load_latents(&ctx.input(LATENTS))?;
        let episodes = load_episodes(&ctx.input(STEPS))?;
        let (episode_of, transitions) = sweep_inputs(&ctx.input(STEPS), &episodes, &latents)?;
        let ks: Vec<usize> = (params.k_min..=params.k_max).collect();
        progress.set_length(ks.len() as u64 + 1);
        let demonstrations = demonstrations(&episode_of);
        let mut labels = Vec::with_capacity(ks.len() * latents.ids.len());
        let rows =
            sweep_with(
                &latents.points,
                &episode_of,
                &transitions,
                ks.iter().copied(),
                params.seed,
                |row, fit| {
                    labels.extend(latents.ids.iter().zip(&fit.labels).map(|(id, c)| {
                        ClusterLabelRow {
                            k: row.k as u32,
                            image_id: *id,
                            cluster: *c as u32,
                        }
                    }));
                    progress.inc(1);
                },
            )?;
        let (k, chosen_by, k_by_incorrect, k_by_entropy) = choose_k(params, &rows);
        let gmm = fit_gmm(&latents.points, k, &params.gmm, params.seed)?;
        let posteriors = Psg::new(&gmm)?.posteriors(&latents.points)?;
        let clusters = argmax_rows(&posteriors);
        progress.inc(1);

        let out = |name: &str| -> Result<PathBuf, SymbolsError> {
            ctx.output(PathBuf::from(CLUSTERS_DIR).join(name))
                .map_err(|e| SymbolsError::File {
                    path: run.path(CLUSTERS_DIR),
                    problem: e.to_string(),
                })
        };
        let table_err = |path: &PathBuf| {
            let path = path.clone();
            move |e: unbolt_schemas::TableError| SymbolsError::File {
                path,
                problem: e.to_string(),
            }
        };
        let path = out("sweep.parquet")?;
        let sweep_rows: Vec<SweepTableRow> = rows
            .iter()
            .map(|r| SweepTableRow {
                k: r.k as u32,
                inertia: r.inertia,
                incorrect: r.incorrect as u64,
                incorrect_rate: r.incorrect_rate,
                transition_entropy_bits: r.transition_entropy,
            })
            .collect();
        write_table(
            &path,
            &SweepTableRow::to_batch(&sweep_rows).map_err(table_err(&path))?,
        )?;
        let path = out("labels.parquet")?;
        write_table(
            &path,
            &ClusterLabelRow::to_batch(&labels).map_err(table_err(&path))?,
        )?;
        let path = out("psg.parquet")?;
        let psg_rows: Vec<PsgRow> = latents
            .ids
            .iter()
            .zip(posteriors.rows())
            .zip(&clusters)
            .map(|((id, p), c)| PsgRow {
                image_id: *id,
                cluster: *c as u32,
                psg: p.to_vec(),
            })
            .collect();
        write_table(
            &path,
            &PsgRow::to_batch(&psg_rows, k as i32).map_err(table_err(&path))?,
        )?;
        let path = out(GMM_FILE)?;
        let file = GmmFile {
            k,
            chosen_by: chosen_by.clone(),
            model_hash: latents.model_hash.clone(),
            latent_dim: latents.points.ncols(),
            gmm,
        };
        let json = serde_json::to_vec_pretty(&file).map_err(|e| SymbolsError::File {
            path: path.clone(),
            problem: e.to_string(),
        })?;
        std::fs::write(&path, json).map_err(|e| SymbolsError::File {
            path: path.clone(),
            problem: e.to_string(),
        })?;
        let path = out("sweep.png")?;
        plot_sweep(&path, &rows, k, params.incorrect_threshold)?;

        let mut cluster_sizes = vec![0; k];
        for c in &clusters {
            cluster_sizes[*c] += 1;
        }
        let mean_max_psg = posteriors
            .rows()
            .into_iter()
            .map(|r| r.iter().copied().fold(0.0, f64::max))
            .sum::<f64>()
            / posteriors.nrows().max(1) as f64;
        summary = ClusterSummary {
            latents: latents.ids.len(),
            demonstrations,
            sweep: rows,
            k_by_incorrect,
            k_by_entropy,
            k,
            chosen_by,
            cluster_sizes,
            mean_max_psg,
        };
        ctx.set_summary(serde_json::to_value(&summary).unwrap_or_default());
        Ok(())
    })?;
    progress.finish_and_clear();
    let summary = outcome.summary_or(summary);
    Ok((outcome, summary))
}

/// Reads a run's GMM file.
pub(crate) fn load_gmm_file(path: &std::path::Path) -> Result<GmmFile, SymbolsError> {
    let bad = |problem: String| SymbolsError::File {
        path: path.to_path_buf(),
        problem,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    serde_json::from_slice(&bytes).map_err(|e| bad(format!("not a GMM file: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(k: usize, rate: f64, entropy: f64) -> SweepRow {
        SweepRow {
            k,
            inertia: 0.0,
            incorrect: 0,
            incorrect_rate: rate,
            transition_entropy: entropy,
        }
    }

    #[test]
    fn k_is_given_chosen_by_a_rule_or_the_lowest_rate() {
        let rows = [
            row(2, 0.5, 0.9),
            row(3, 0.1, 0.5),
            row(4, 0.05, 0.2),
            row(5, 0.04, 0.3),
        ];
        let mut p = ClusterParams {
            incorrect_threshold: 0.15,
            ..ClusterParams::default()
        };
        assert_eq!(choose_k(&p, &rows).0, 3);
        p.rule = KRule::TransitionEntropy;
        assert_eq!(choose_k(&p, &rows).0, 4);
        p.k = Some(7);
        assert_eq!(choose_k(&p, &rows).0, 7);
        p.k = None;
        p.incorrect_threshold = 0.01;
        let (k, how, ..) = choose_k(&p, &rows);
        assert_eq!((k, how.as_str()), (5, "lowest-incorrect-rate"));
    }

    #[test]
    fn params_are_checked() {
        assert!(ClusterParams::default().check().is_ok());
        let p = ClusterParams {
            k_min: 5,
            k_max: 3,
            ..ClusterParams::default()
        };
        assert!(p.check().unwrap_err().to_string().contains("k_min"));
        let p = ClusterParams {
            incorrect_threshold: 2.0,
            ..ClusterParams::default()
        };
        assert!(p.check().is_err());
    }
}
