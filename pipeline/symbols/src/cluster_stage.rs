//! The `cluster` stage: K-means on μ for every k of a range, each k scored by the
//! incorrect-sequence rate and the transition entropy, and the state discovery by
//! distinguishable classes; the states chosen by the configured rule (or k given). The
//! discovery's states are grounded by their own tied-covariance mixture with a fitted
//! temperature; a k of the sweep by a full-covariance GMM with that k (the paper's).
//! Writes `clusters/`: the sweep table and plot, the K-means labels of every k, the
//! chosen states' PSG per image and the GMM.

use std::path::Path;
use unbolt_schemas::{Valid, params};

use indicatif::ProgressBar;
use ndarray::Array2;
use serde::{Deserialize, Serialize};
use unbolt_run::layout::{self, CLUSTER_LABELS, CLUSTER_SWEEP, CLUSTERS, LATENTS, PSG, STEPS};
use unbolt_run::{Input, ParamError, Params, Stage, StageContext, ensure};
use unbolt_schemas::{ClusterLabelRow, PsgRow, SweepTableRow, Vocabulary};

use crate::SymbolsError;
use crate::demos::{LatentSet, image_classes, load_episodes, load_latents, sweep_inputs};
use crate::discover::{DiscoveryParams, DiscoveryReport, discover};
use crate::gmm::{GmmModel, GmmParams, Psg, argmax_rows, fit_gmm, set_familiarity_floor};
use crate::plots::plot_sweep;
use crate::sweep::{
    SweepRow, choose_k_by_entropy, choose_k_by_incorrect, demonstrations, sweep_with,
};

/// The stage's name.
pub const CLUSTER_STAGE: &str = layout::stage::CLUSTER;
/// Its output directory, relative to the run directory.
pub const CLUSTERS_DIR: &str = CLUSTERS.path;
/// The GMM file inside it.
pub const GMM_FILE: &str = "gmm.json";

/// How the states are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KRule {
    /// The paper's: the smallest k whose incorrect-sequence rate is under the threshold
    /// (`configs/paper-method.toml`).
    IncorrectSequences,
    /// Demonstrated classes merged while the image cannot tell them apart
    /// (`discover`), grounded by their own calibrated mixture: the four image states on
    /// the default data, with honest PSG (docs/experiments/2026-12-15-state-discovery.md).
    /// The default.
    #[default]
    DistinguishableClasses,
    /// docs/design.md §4's: among the k under the threshold, the lowest transition entropy.
    TransitionEntropy,
}

unbolt_schemas::vocabulary!(KRule {
    IncorrectSequences => "incorrect-sequences": "the paper's: the smallest k whose incorrect-sequence rate is under the threshold",
    DistinguishableClasses => "distinguishable-classes": "demonstrated classes merged while the image cannot tell them apart, with calibrated PSG (the default)",
    TransitionEntropy => "transition-entropy": "among the k under the threshold, the most predictable transitions",
});

params! {
    /// The `[cluster]` config table.
    #[derive(Debug, Clone, PartialEq)]
    pub struct ClusterParams in "cluster" {
        /// Smallest k of the sweep.
        pub k_min: usize = 2,
        /// Largest k of the sweep.
        pub k_max: usize = 8,
        /// Use this k instead of a rule's choice (it need not lie in the sweep).
        pub k: Option<usize> = None; valid: Valid::AtLeast(1.0),
        /// The rule that chooses the states (the paper's is incorrect-sequences).
        pub rule: KRule = KRule::default(),
        /// Highest incorrect-sequence rate a k may have to be chosen.
        pub incorrect_threshold: f64 = 0.2; valid: Valid::Probability,
        /// Seed of K-means and the GMM.
        pub seed: u64 = 0,
        /// The GMM of a k of the sweep (`[cluster.gmm]`).
        pub gmm: GmmParams = GmmParams::default(),
        /// The state discovery (`[cluster.discovery]`).
        pub discovery: DiscoveryParams = DiscoveryParams::default(),
    }
}

impl Params for ClusterParams {
    fn check(&self) -> Result<(), ParamError> {
        self.check_declared()?;
        ensure(
            self.k_min >= 1 && self.k_max >= self.k_min,
            "cluster.k_min/k_max",
            || {
                format!(
                    "need 1 <= k_min <= k_max, got {}..={}",
                    self.k_min, self.k_max
                )
            },
        )?;
        self.gmm
            .check()
            .map_err(|e| e.into_param_error("cluster.gmm"))?;
        self.discovery
            .check()
            .map_err(|e| e.into_param_error("cluster.discovery"))
    }
}

/// What the cluster stage records as its config: `{"cluster": {…}}`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ClusterConfig {
    /// The `[cluster]` table.
    pub cluster: ClusterParams,
}

impl Params for ClusterConfig {
    fn check(&self) -> Result<(), ParamError> {
        self.cluster.check()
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
    /// The states the discovery found and the evidence for them (absent in files of
    /// older runs; recorded whatever the rule, for comparison).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub discovery: Option<DiscoveryReport>,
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
    /// The number of states the discovery finds (None: it could not run, e.g. no class
    /// with enough images).
    #[serde(default)]
    pub k_by_discovery: Option<usize>,
    /// The k used.
    pub k: usize,
    /// How: "given", "incorrect-sequences", "transition-entropy", or
    /// "lowest-incorrect-rate" when no k met the threshold.
    pub chosen_by: String,
    /// Images per GMM cluster.
    pub cluster_sizes: Vec<usize>,
    /// Mean of each image's highest PSG probability (how confident grounding is).
    pub mean_max_psg: f64,
    /// The temperature PSG divides its log-joints by (1: none).
    #[serde(default)]
    pub psg_temperature: f64,
    /// What the state discovery found (whatever the rule; None when it could not run).
    #[serde(default)]
    pub discovery: Option<DiscoveryReport>,
}

/// The k chosen and how, with what each rule would pick.
#[derive(Debug, Clone, PartialEq)]
struct Choice {
    k: usize,
    chosen_by: String,
    by_incorrect: Option<usize>,
    by_entropy: Option<usize>,
    by_discovery: Option<usize>,
}

impl Choice {
    /// Whether the states are the discovery's (not a k of the sweep).
    fn is_discovery(&self) -> bool {
        self.chosen_by == KRule::DistinguishableClasses.name()
    }
}

/// Picks k: given, else the rule's choice, else (nothing under the threshold, or the
/// discovery could not run) the smallest k with the lowest incorrect rate.
/// `by_discovery` is the number of states the discovery found.
fn choose_k(params: &ClusterParams, rows: &[SweepRow], by_discovery: Option<usize>) -> Choice {
    let by_incorrect = choose_k_by_incorrect(rows, params.incorrect_threshold);
    let by_entropy = choose_k_by_entropy(rows, params.incorrect_threshold);
    let choice = |k, how: &str| Choice {
        k,
        chosen_by: how.into(),
        by_incorrect,
        by_entropy,
        by_discovery,
    };
    if let Some(k) = params.k {
        return choice(k, "given");
    }
    let chosen = match params.rule {
        KRule::DistinguishableClasses => by_discovery.map(|k| (k, params.rule.name())),
        KRule::IncorrectSequences => by_incorrect.map(|k| (k, params.rule.name())),
        KRule::TransitionEntropy => by_entropy.map(|k| (k, params.rule.name())),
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
    choice(k, how)
}

/// The cluster stage: its parameters, and the bar it reports progress on (one step per
/// k of the sweep and one for the GMM; the caller clears it).
pub struct ClusterStage<'a> {
    params: ClusterConfig,
    progress: &'a ProgressBar,
}

impl<'a> ClusterStage<'a> {
    /// The stage with `params`, reporting on `progress`.
    pub fn new(params: ClusterParams, progress: &'a ProgressBar) -> Self {
        Self {
            params: ClusterConfig { cluster: params },
            progress,
        }
    }
}

/// What the sweep produced: its rows and the K-means label of every image for every k,
/// and what the discovery reads (every image's demonstration and class).
struct Swept {
    rows: Vec<SweepRow>,
    labels: Vec<ClusterLabelRow>,
    demonstrations: usize,
    episode_of: Vec<usize>,
    classes: Vec<String>,
}

/// The chosen clustering: the GMM and every image's PSG and most probable cluster, and
/// the discovery's report.
struct Clustering {
    choice: Choice,
    gmm: GmmModel,
    posteriors: Array2<f64>,
    clusters: Vec<usize>,
    discovery: Option<DiscoveryReport>,
}

impl ClusterStage<'_> {
    /// K-means for every k of the range, scored, keeping every k's labels.
    fn sweep(&self, ctx: &StageContext, latents: &LatentSet) -> Result<Swept, SymbolsError> {
        let p = &self.params.cluster;
        let steps = ctx.input(STEPS.path);
        let episodes = load_episodes(&steps)?;
        let (episode_of, transitions) = sweep_inputs(&steps, &episodes, latents)?;
        let ks: Vec<usize> = (p.k_min..=p.k_max).collect();
        self.progress.set_length(ks.len() as u64 + 1);
        let mut labels = Vec::with_capacity(ks.len() * latents.ids.len());
        let rows =
            sweep_with(
                &latents.points,
                &episode_of,
                &transitions,
                ks.iter().copied(),
                p.seed,
                |row, fit| {
                    labels.extend(latents.ids.iter().zip(&fit.labels).map(|(id, c)| {
                        ClusterLabelRow {
                            k: row.k as u32,
                            image_id: *id,
                            cluster: *c as u32,
                        }
                    }));
                    self.progress.inc(1);
                },
            )?;
        Ok(Swept {
            rows,
            labels,
            demonstrations: demonstrations(&episode_of),
            classes: image_classes(&episodes, latents),
            episode_of,
        })
    }

    /// Runs the discovery, chooses the states and fits their grounding: the
    /// discovery's own mixture, or a GMM with the chosen k. The discovery runs whatever
    /// the rule (its choice is reported beside the others); its failure is an error only
    /// when it is the rule.
    fn cluster(&self, latents: &LatentSet, swept: &Swept) -> Result<Clustering, SymbolsError> {
        let p = &self.params.cluster;
        let found = discover(
            &latents.points,
            &swept.episode_of,
            &swept.classes,
            &p.discovery,
        );
        let wanted = p.k.is_none() && p.rule == KRule::DistinguishableClasses;
        let found = match found {
            Ok(found) => Some(found),
            Err(e) if wanted => return Err(e),
            Err(_) => None,
        };
        let choice = choose_k(
            p,
            &swept.rows,
            found.as_ref().map(|f| f.report.states.len()),
        );
        let (gmm, discovery) = match found {
            Some(f) if choice.is_discovery() => (f.gmm, Some(f.report)),
            f => (
                fit_gmm(&latents.points, choice.k, &p.gmm, p.seed)?,
                f.map(|f| f.report),
            ),
        };
        let mut gmm = gmm;
        set_familiarity_floor(&mut gmm, &latents.points)?;
        let posteriors = Psg::new(&gmm)?.posteriors(&latents.points)?;
        let clusters = argmax_rows(&posteriors);
        self.progress.inc(1);
        Ok(Clustering {
            choice,
            gmm,
            posteriors,
            clusters,
            discovery,
        })
    }
}

impl Stage for ClusterStage<'_> {
    type Params = ClusterConfig;
    type Summary = ClusterSummary;
    type Error = SymbolsError;
    const NAME: &'static str = CLUSTER_STAGE;
    const VERSION: u32 = 1;

    fn params(&self) -> &ClusterConfig {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![LATENTS.into(), STEPS.into()]
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![CLUSTERS]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<ClusterSummary, SymbolsError> {
        let latents = load_latents(&ctx.input(LATENTS.path))?;
        let swept = self.sweep(ctx, &latents)?;
        let clustering = self.cluster(&latents, &swept)?;
        write_sweep(ctx, &swept)?;
        write_psg(ctx, &latents, &clustering)?;
        write_gmm_file(ctx, &latents, &clustering)?;
        let path = ctx.output(CLUSTERS.join("sweep.png"))?;
        let p = &self.params.cluster;
        let curve = clustering
            .discovery
            .as_ref()
            .map(|d| (d.curve(), p.discovery.distinguishable));
        plot_sweep(
            &path,
            &swept.rows,
            clustering.choice.k,
            p.incorrect_threshold,
            curve,
        )?;
        Ok(summarise(&latents, swept, clustering))
    }
}

/// The sweep table and every k's labels.
fn write_sweep(ctx: &StageContext, swept: &Swept) -> Result<(), SymbolsError> {
    let rows: Vec<SweepTableRow> = swept
        .rows
        .iter()
        .map(|r| SweepTableRow {
            k: r.k as u32,
            inertia: r.inertia,
            incorrect: r.incorrect as u64,
            incorrect_rate: r.incorrect_rate,
            transition_entropy_bits: r.transition_entropy,
        })
        .collect();
    ctx.write_rows(CLUSTER_SWEEP, &rows, ())?;
    Ok(ctx.write_rows(CLUSTER_LABELS, &swept.labels, ())?)
}

/// Every image's PSG and most probable cluster.
fn write_psg(
    ctx: &StageContext,
    latents: &LatentSet,
    clustering: &Clustering,
) -> Result<(), SymbolsError> {
    let rows: Vec<PsgRow> = latents
        .ids
        .iter()
        .zip(clustering.posteriors.rows())
        .zip(&clustering.clusters)
        .map(|((id, p), c)| PsgRow {
            image_id: *id,
            cluster: *c as u32,
            psg: p.to_vec(),
        })
        .collect();
    Ok(ctx.write_rows(PSG, &rows, clustering.choice.k as i32)?)
}

/// The GMM, with the k, how it was chosen and the encoder it belongs to.
fn write_gmm_file(
    ctx: &StageContext,
    latents: &LatentSet,
    clustering: &Clustering,
) -> Result<(), SymbolsError> {
    let file = GmmFile {
        k: clustering.choice.k,
        chosen_by: clustering.choice.chosen_by.clone(),
        model_hash: latents.model_hash.clone(),
        latent_dim: latents.points.ncols(),
        gmm: clustering.gmm.clone(),
        discovery: clustering.discovery.clone(),
    };
    let path = ctx.output(CLUSTERS.join(GMM_FILE))?;
    Ok(unbolt_run::write_json(&path, &file)?)
}

fn summarise(latents: &LatentSet, swept: Swept, clustering: Clustering) -> ClusterSummary {
    let Clustering {
        choice,
        posteriors,
        clusters,
        gmm,
        discovery,
    } = clustering;
    let mut cluster_sizes = vec![0; choice.k];
    for c in &clusters {
        cluster_sizes[*c] += 1;
    }
    let mean_max_psg = posteriors
        .rows()
        .into_iter()
        .map(|r| r.iter().copied().fold(0.0, f64::max))
        .sum::<f64>()
        / posteriors.nrows().max(1) as f64;
    ClusterSummary {
        latents: latents.ids.len(),
        demonstrations: swept.demonstrations,
        sweep: swept.rows,
        k_by_incorrect: choice.by_incorrect,
        k_by_entropy: choice.by_entropy,
        k_by_discovery: choice.by_discovery,
        k: choice.k,
        chosen_by: choice.chosen_by,
        cluster_sizes,
        mean_max_psg,
        psg_temperature: gmm.temperature,
        discovery,
    }
}

/// Reads a run's GMM file.
pub(crate) fn load_gmm_file(path: &Path) -> Result<GmmFile, SymbolsError> {
    Ok(unbolt_run::read_json(path)?)
}

#[cfg(test)]
#[path = "cluster_stage_tests.rs"]
mod tests;
