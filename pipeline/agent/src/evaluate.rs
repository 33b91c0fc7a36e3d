//! The paper's experiments (§5; DESIGN.md §5), each writing `eval/<experiment>/`: the
//! episodes table, a Markdown and JSON summary with the paper's figures beside ours, and
//! a PNG plot. Evaluation episodes use `evaluate.seed`, disjoint from the seed of the
//! training demonstrations (`simulate.seed`).
//!
//! - static: Table 2 (AI, API, AMI, APMI and the summary; first, rectified, overall SR);
//! - k-sweep: first and overall SR vs k (Fig. 5b), with the run's encoder and operators
//!   learned again for every k;
//! - dynamic: SSR and RSR vs σ for bolt shift and for obstacles, ours vs the baseline
//!   (Fig. 4).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use unbolt_run::{Input, Outcome, RunDir, RunError, StageSpec, run_stage};
use unbolt_schemas::{EvalEpisodeRow, write_table};
use unbolt_sim::{ScenarioKind, SimParams, Simulator};
use unbolt_symbols::{GmmParams, PlannerParams, Series, operators_for_k, plot_lines};

use crate::AgentError;
use crate::execute::{EpisodeTrace, ExecParams, Policy, run_episode};
use crate::grounding::Grounder;

/// The experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Experiment {
    /// Table 2.
    Static,
    /// Fig. 5b.
    KSweep,
    /// Fig. 4.
    Dynamic,
}

impl Experiment {
    /// Its name (and directory under eval/).
    pub fn name(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::KSweep => "k-sweep",
            Self::Dynamic => "dynamic",
        }
    }
}

/// The `[evaluate]` config table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalParams {
    /// Seed of the evaluation episodes (keep it apart from simulate.seed). Default 1000.
    pub seed: u64,
    /// Episodes of the static experiment (types drawn with sim.scenario.static_mix).
    /// Default 3000, about the paper's 3004.
    pub static_episodes: usize,
    /// Static episodes per k in the k sweep. Default 400.
    pub k_sweep_episodes: usize,
    /// k values of the k sweep. Default 2..=8.
    pub k_sweep: Vec<usize>,
    /// Episodes per σ in the dynamic experiment. Default 200.
    pub dynamic_episodes: usize,
    /// σ of the bolt shift (mm). Default 0.5, 1, 2, 3, 4.
    pub bolt_shift_sigmas_mm: Vec<f64>,
    /// σ of the obstacle position around the bolt (mm). Default 5, 10, 15, 20, 25.
    pub obstacle_sigmas_mm: Vec<f64>,
}

impl Default for EvalParams {
    fn default() -> Self {
        Self {
            seed: 1000,
            static_episodes: 3000,
            k_sweep_episodes: 400,
            k_sweep: (2..=8).collect(),
            dynamic_episodes: 200,
            bolt_shift_sigmas_mm: vec![0.5, 1.0, 2.0, 3.0, 4.0],
            obstacle_sigmas_mm: vec![5.0, 10.0, 15.0, 20.0, 25.0],
        }
    }
}

impl EvalParams {
    /// Validates the values.
    pub fn check(&self) -> Result<(), AgentError> {
        let bad = |name: &'static str, reason: String| Err(AgentError::Param { name, reason });
        if self.static_episodes == 0 || self.k_sweep_episodes == 0 || self.dynamic_episodes == 0 {
            return bad(
                "evaluate.*_episodes",
                "every episode count must be at least 1".into(),
            );
        }
        if self.k_sweep.is_empty() || self.k_sweep.contains(&0) {
            return bad(
                "evaluate.k_sweep",
                format!("needs k values >= 1, got {:?}", self.k_sweep),
            );
        }
        for s in self
            .bolt_shift_sigmas_mm
            .iter()
            .chain(&self.obstacle_sigmas_mm)
        {
            if !(s.is_finite() && *s >= 0.0) {
                return bad(
                    "evaluate.*_sigmas_mm",
                    format!("σ must be finite and >= 0, got {s}"),
                );
            }
        }
        Ok(())
    }
}

/// What `EvalContext::on_trace` is: called with each of our episodes and the grounder.
pub type TraceHook<'a> = dyn Fn(&EpisodeTrace, &Grounder) -> Result<(), String> + 'a;

/// Everything an experiment runs with.
pub struct EvalContext<'a> {
    /// The run directory.
    pub run: &'a RunDir,
    /// The simulator's parameters.
    pub sim: &'a SimParams,
    /// The experiment's parameters.
    pub eval: &'a EvalParams,
    /// Execution.
    pub exec: &'a ExecParams,
    /// Planning.
    pub planner: &'a PlannerParams,
    /// The GMM settings and seed used to learn operators for other k.
    pub gmm: (&'a GmmParams, u64),
    /// Where the encoder runs.
    pub device: tch::Device,
    /// Called with every episode our policy runs (e.g. to record traces in Rerun); an
    /// error stops the experiment.
    pub on_trace: Option<&'a TraceHook<'a>>,
}

/// Success rates of a set of episodes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Rates {
    /// Episodes.
    pub episodes: usize,
    /// First success rate (%).
    pub first: f64,
    /// Rectified success rate (%).
    pub rectified: f64,
    /// Overall (standard) success rate (%).
    pub overall: f64,
    /// Rigorous success rate (%).
    pub rigorous: f64,
    /// Episodes with a plan below the goal threshold (%).
    pub below_threshold: f64,
}

/// The rates of `rows`.
pub fn rates<'a>(rows: impl IntoIterator<Item = &'a EvalEpisodeRow>) -> Rates {
    let rows: Vec<_> = rows.into_iter().collect();
    let n = rows.len();
    let pct = |f: &dyn Fn(&EvalEpisodeRow) -> bool| {
        if n == 0 {
            0.0
        } else {
            100.0 * rows.iter().filter(|r| f(r)).count() as f64 / n as f64
        }
    };
    Rates {
        episodes: n,
        first: pct(&|r| r.first_success),
        rectified: pct(&|r| r.rectified_success),
        overall: pct(&|r| r.success),
        rigorous: pct(&|r| r.rigorous_success),
        below_threshold: pct(&|r| r.below_threshold_plans > 0),
    }
}

fn row(
    experiment: Experiment,
    trace: &EpisodeTrace,
    sim: &Simulator,
    condition: &str,
    k: usize,
) -> EvalEpisodeRow {
    let info = sim.info();
    EvalEpisodeRow {
        experiment: experiment.name().into(),
        policy: trace.policy.name().into(),
        scenario: info.scenario.name().into(),
        condition: condition.into(),
        sigma_mm: info.sigma_mm,
        k: k as u32,
        episode_id: trace.episode_id.clone(),
        success: trace.success,
        first_success: trace.first_success,
        rectified_success: trace.rectified_success,
        rigorous_success: trace.rigorous_success,
        actions: trace.actions as u32,
        minimal_actions: trace.minimal_actions as u32,
        replans: trace.replans as u32,
        below_threshold_plans: trace.below_threshold_plans as u32,
        no_plan: trace.no_plan,
    }
}

/// Runs `n` episodes of `sim` under both policies (or ours only).
#[allow(clippy::too_many_arguments)]
fn episodes(
    cx: &EvalContext<'_>,
    experiment: Experiment,
    sim: &SimParams,
    first_index: u64,
    n: usize,
    grounder: &Grounder,
    with_baseline: bool,
    condition: Option<&str>,
    progress: &indicatif::ProgressBar,
) -> Result<Vec<EvalEpisodeRow>, AgentError> {
    let k = grounder.operators().space().k;
    let mut rows = Vec::with_capacity(n * 2);
    for i in 0..n as u64 {
        let index = first_index + i;
        let policies: &[Policy] = if with_baseline {
            &[Policy::Ours, Policy::Baseline]
        } else {
            &[Policy::Ours]
        };
        for &policy in policies {
            let mut s = Simulator::start(sim, cx.eval.seed, index)?;
            let condition = condition.map(str::to_owned).unwrap_or_else(|| {
                s.info()
                    .requested_type
                    .map_or_else(String::new, |t| t.name().to_owned())
            });
            let trace = run_episode(
                &mut s,
                policy,
                Some(grounder as &dyn crate::Ground),
                cx.exec,
                cx.planner,
            )?;
            if let (Policy::Ours, Some(hook)) = (policy, cx.on_trace) {
                hook(&trace, grounder).map_err(|problem| AgentError::Run {
                    path: cx.run.path("eval"),
                    problem: format!("recording the trace of {}: {problem}", trace.episode_id),
                })?;
            }
            let kk = if policy == Policy::Ours { k } else { 0 };
            rows.push(row(experiment, &trace, &s, &condition, kk));
        }
        progress.inc(1);
    }
    Ok(rows)
}

/// What an experiment reports.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// The experiment.
    pub experiment: String,
    /// Rates per (policy, condition); the condition "summary" is over all episodes.
    pub rates: BTreeMap<String, BTreeMap<String, Rates>>,
    /// The Markdown report.
    pub markdown: String,
}

const PAPER_STATIC: [(&str, f64, f64, f64); 5] = [
    ("AI", 89.4, 10.5, 99.9),
    ("API", 80.9, 13.9, 94.8),
    ("AMI", 74.2, 17.1, 91.3),
    ("APMI", 67.6, 27.5, 95.1),
    ("summary", 79.3, 16.1, 95.4),
];

fn by_condition(rows: &[EvalEpisodeRow], policy: &str) -> BTreeMap<String, Rates> {
    let mut groups: BTreeMap<String, Vec<&EvalEpisodeRow>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.policy == policy) {
        groups.entry(r.condition.clone()).or_default().push(r);
    }
    let mut out: BTreeMap<String, Rates> = groups.into_iter().map(|(c, v)| (c, rates(v))).collect();
    out.insert(
        "summary".into(),
        rates(rows.iter().filter(|r| r.policy == policy)),
    );
    out
}

fn static_report(rows: &[EvalEpisodeRow], path: &Path) -> Result<EvalSummary, AgentError> {
    let ours = by_condition(rows, "ours");
    let baseline = by_condition(rows, "baseline");
    let mut md = String::from(
        "# Static environment (paper Table 2)\n\n| type | episodes | first SR % | rectified SR % | overall SR % | rigorous SR % | below-threshold plans % | baseline SR % | paper first / rectified / overall % |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for (t, pf, pr, po) in PAPER_STATIC {
        let r = ours.get(t).cloned().unwrap_or_default();
        let b = baseline.get(t).map_or(0.0, |b| b.overall);
        md.push_str(&format!(
            "| {t} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {b:.1} | {pf} / {pr} / {po} |\n",
            r.episodes, r.first, r.rectified, r.overall, r.rigorous, r.below_threshold
        ));
    }
    let labels: Vec<String> = PAPER_STATIC.iter().map(|p| p.0.to_owned()).collect();
    let line = |name: &str, f: &dyn Fn(&str) -> f64| Series {
        name: name.into(),
        points: labels
            .iter()
            .enumerate()
            .map(|(i, l)| (i as f64, f(l)))
            .collect(),
    };
    let get = |m: &BTreeMap<String, Rates>, t: &str| m.get(t).cloned().unwrap_or_default();
    plot_lines(
        path,
        "Static environment: success rate per type",
        ("sequence type", "success rate (%)"),
        Some(&labels),
        105.0,
        &[
            line("ours, first", &|t| get(&ours, t).first),
            line("ours, overall", &|t| get(&ours, t).overall),
            line("baseline", &|t| get(&baseline, t).overall),
            line("paper, first", &|t| {
                PAPER_STATIC.iter().find(|p| p.0 == t).map_or(0.0, |p| p.1)
            }),
            line("paper, overall", &|t| {
                PAPER_STATIC.iter().find(|p| p.0 == t).map_or(0.0, |p| p.3)
            }),
        ],
    )?;
    Ok(EvalSummary {
        experiment: "static".into(),
        rates: BTreeMap::from([("ours".into(), ours), ("baseline".into(), baseline)]),
        markdown: md,
    })
}

fn k_sweep_report(rows: &[EvalEpisodeRow], path: &Path) -> Result<EvalSummary, AgentError> {
    let mut per_k: BTreeMap<u32, Vec<&EvalEpisodeRow>> = BTreeMap::new();
    for r in rows {
        per_k.entry(r.k).or_default().push(r);
    }
    let per_k: BTreeMap<u32, Rates> = per_k.into_iter().map(|(k, v)| (k, rates(v))).collect();
    let mut md = String::from(
        "# Success rate vs k (paper Fig. 5b: both rates best at k = 4 or 5)\n\n| k | episodes | first SR % | overall SR % | rigorous SR % |\n|---|---|---|---|---|\n",
    );
    for (k, r) in &per_k {
        md.push_str(&format!(
            "| {k} | {} | {:.1} | {:.1} | {:.1} |\n",
            r.episodes, r.first, r.overall, r.rigorous
        ));
    }
    let line = |name: &str, f: fn(&Rates) -> f64| Series {
        name: name.into(),
        points: per_k.iter().map(|(k, r)| (f64::from(*k), f(r))).collect(),
    };
    plot_lines(
        path,
        "Success rate vs k",
        ("k (clusters)", "success rate (%)"),
        None,
        105.0,
        &[line("first", |r| r.first), line("overall", |r| r.overall)],
    )?;
    Ok(EvalSummary {
        experiment: "k-sweep".into(),
        rates: BTreeMap::from([(
            "ours".into(),
            per_k
                .into_iter()
                .map(|(k, r)| (format!("k={k}"), r))
                .collect(),
        )]),
        markdown: md,
    })
}

fn dynamic_report(rows: &[EvalEpisodeRow], path: &Path) -> Result<EvalSummary, AgentError> {
    let mut md = String::from(
        "# Dynamic environment (paper Fig. 4: ours SSR 93 % / RSR 90 % with bolt shift, 99 % / 94 % with obstacles, on average)\n\n| scenario | σ (mm) | episodes | ours SSR % | ours RSR % | baseline SSR % | baseline RSR % |\n|---|---|---|---|---|---|---|\n",
    );
    let mut rates_out: BTreeMap<String, BTreeMap<String, Rates>> = BTreeMap::new();
    let mut series = Vec::new();
    for scenario in ["bolt-shift", "obstacle"] {
        let mut sigmas: Vec<f64> = rows
            .iter()
            .filter(|r| r.scenario == scenario)
            .map(|r| r.sigma_mm)
            .collect();
        sigmas.sort_by(f64::total_cmp);
        sigmas.dedup();
        let mut lines: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
        for sigma in sigmas {
            let of = |policy: &str| {
                rates(rows.iter().filter(|r| {
                    r.scenario == scenario && r.sigma_mm == sigma && r.policy == policy
                }))
            };
            let (o, b) = (of("ours"), of("baseline"));
            md.push_str(&format!(
                "| {scenario} | {sigma} | {} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
                o.episodes, o.overall, o.rigorous, b.overall, b.rigorous
            ));
            for (name, v) in [
                ("ours SSR", o.overall),
                ("ours RSR", o.rigorous),
                ("baseline SSR", b.overall),
                ("baseline RSR", b.rigorous),
            ] {
                lines
                    .entry(format!("{scenario}: {name}"))
                    .or_default()
                    .push((sigma, v));
            }
            for (policy, r) in [("ours", o), ("baseline", b)] {
                rates_out
                    .entry(policy.into())
                    .or_default()
                    .insert(format!("{scenario} σ={sigma}"), r);
            }
        }
        series.extend(
            lines
                .into_iter()
                .map(|(name, points)| Series { name, points }),
        );
    }
    plot_lines(
        path,
        "Dynamic environment: SSR and RSR vs σ",
        ("σ (mm)", "success rate (%)"),
        None,
        105.0,
        &series,
    )?;
    Ok(EvalSummary {
        experiment: "dynamic".into(),
        rates: rates_out,
        markdown: md,
    })
}

/// Runs the rows of an experiment.
fn run_rows(
    cx: &EvalContext<'_>,
    experiment: Experiment,
    progress: &indicatif::ProgressBar,
) -> Result<Vec<EvalEpisodeRow>, AgentError> {
    let mut grounder = Grounder::load(cx.run, cx.device)?;
    match experiment {
        Experiment::Static => {
            let mut sim = cx.sim.clone();
            sim.scenario.kind = ScenarioKind::Static;
            sim.scenario.static_type = None;
            progress.set_length(cx.eval.static_episodes as u64);
            episodes(
                cx,
                experiment,
                &sim,
                0,
                cx.eval.static_episodes,
                &grounder,
                true,
                None,
                progress,
            )
        }
        Experiment::KSweep => {
            let mut sim = cx.sim.clone();
            sim.scenario.kind = ScenarioKind::Static;
            sim.scenario.static_type = None;
            progress.set_length((cx.eval.k_sweep.len() * cx.eval.k_sweep_episodes) as u64);
            let encoder = PathBuf::from(unbolt_learn::MODEL_DIR).join(unbolt_learn::WEIGHTS_FILE);
            let mut rows = Vec::new();
            for &k in &cx.eval.k_sweep {
                grounder
                    .set_operators(operators_for_k(cx.run, k, cx.gmm.0, cx.gmm.1, &encoder)?)?;
                rows.extend(episodes(
                    cx,
                    experiment,
                    &sim,
                    0,
                    cx.eval.k_sweep_episodes,
                    &grounder,
                    false,
                    None,
                    progress,
                )?);
            }
            Ok(rows)
        }
        Experiment::Dynamic => {
            let conditions: Vec<(ScenarioKind, f64)> = cx
                .eval
                .bolt_shift_sigmas_mm
                .iter()
                .map(|s| (ScenarioKind::BoltShift, *s))
                .chain(
                    cx.eval
                        .obstacle_sigmas_mm
                        .iter()
                        .map(|s| (ScenarioKind::Obstacle, *s)),
                )
                .collect();
            progress.set_length((conditions.len() * cx.eval.dynamic_episodes) as u64);
            let mut rows = Vec::new();
            for (i, (kind, sigma)) in conditions.into_iter().enumerate() {
                let mut sim = cx.sim.clone();
                sim.scenario.kind = kind;
                sim.scenario.sigma_mm = sigma;
                let first = (i * cx.eval.dynamic_episodes) as u64;
                rows.extend(episodes(
                    cx,
                    experiment,
                    &sim,
                    first,
                    cx.eval.dynamic_episodes,
                    &grounder,
                    true,
                    Some(&format!("{sigma}")),
                    progress,
                )?);
            }
            Ok(rows)
        }
    }
}

/// Runs an experiment as a stage writing `eval/<experiment>/`.
pub fn run_evaluate(
    cx: &EvalContext<'_>,
    experiment: Experiment,
    force: bool,
    unbolt_version: &str,
    progress: &indicatif::ProgressBar,
) -> Result<(Outcome, EvalSummary), RunError> {
    let dir = PathBuf::from("eval").join(experiment.name());
    let spec = StageSpec {
        name: format!("evaluate-{}", experiment.name()),
        version: 1,
        unbolt_version: unbolt_version.into(),
        inputs: vec![
            Input::from_stage(unbolt_symbols::OPERATORS_DIR, "operators"),
            Input::from_stage(unbolt_learn::MODEL_DIR, "train"),
            Input::from_stage(unbolt_learn::LATENTS_FILE, "embed"),
        ],
        outputs: vec![dir.clone()],
        config: serde_json::json!({
            "evaluate": cx.eval, "execute": cx.exec, "plan": cx.planner, "sim": cx.sim,
            "gmm": cx.gmm.0, "seed": cx.gmm.1,
        }),
        force,
    };
    let mut summary = EvalSummary::default();
    let outcome = run_stage(cx.run, &spec, |ctx| -> Result<(), AgentError> {
        cx.eval.check()?;
        let rows = run_rows(cx, experiment, progress)?;
        let out = |name: &str| ctx.output(dir.join(name)).map_err(AgentError::from);
        let path = out("episodes.parquet")?;
        write_table(
            &path,
            &EvalEpisodeRow::to_batch(&rows).map_err(|e| AgentError::Run {
                path: path.clone(),
                problem: e.to_string(),
            })?,
        )?;
        let plot = out("plot.png")?;
        summary = match experiment {
            Experiment::Static => static_report(&rows, &plot)?,
            Experiment::KSweep => k_sweep_report(&rows, &plot)?,
            Experiment::Dynamic => dynamic_report(&rows, &plot)?,
        };
        let io = |path: &Path, e: std::io::Error| AgentError::Run {
            path: path.to_path_buf(),
            problem: e.to_string(),
        };
        let md = out("summary.md")?;
        std::fs::write(&md, &summary.markdown).map_err(|e| io(&md, e))?;
        let js = out("summary.json")?;
        let json = serde_json::to_vec_pretty(&summary).map_err(|e| AgentError::Run {
            path: js.clone(),
            problem: e.to_string(),
        })?;
        std::fs::write(&js, json).map_err(|e| io(&js, e))?;
        ctx.set_summary(serde_json::to_value(&summary).unwrap_or_default());
        Ok(())
    })?;
    progress.finish_and_clear();
    let summary = outcome.summary_or(summary);
    Ok((outcome, summary))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(first: bool, rectified: bool, rigorous: bool, below: u32) -> EvalEpisodeRow {
        EvalEpisodeRow {
            experiment: "static".into(),
            policy: "ours".into(),
            scenario: "static".into(),
            condition: "AI".into(),
            sigma_mm: 0.0,
            k: 4,
            episode_id: "e".into(),
            success: first || rectified,
            first_success: first,
            rectified_success: rectified,
            rigorous_success: rigorous,
            actions: 3,
            minimal_actions: 3,
            replans: u32::from(rectified),
            below_threshold_plans: below,
            no_plan: false,
        }
    }

    #[test]
    fn rates_of_hand_made_episodes() {
        let rows = [
            ep(true, false, true, 0),
            ep(true, false, false, 1),
            ep(false, true, false, 0),
            ep(false, false, false, 2),
        ];
        let r = rates(&rows);
        assert_eq!(r.episodes, 4);
        assert_eq!(
            (
                r.first,
                r.rectified,
                r.overall,
                r.rigorous,
                r.below_threshold
            ),
            (50.0, 25.0, 75.0, 25.0, 50.0)
        );
        assert_eq!(rates(&[]).overall, 0.0);
        let mut mixed = rows.to_vec();
        mixed[3].condition = "AMI".into();
        mixed[3].policy = "baseline".into();
        let ours = by_condition(&mixed, "ours");
        assert_eq!(ours["AI"].episodes, 3);
        assert_eq!(ours["summary"].episodes, 3);
        assert!(!ours.contains_key("AMI"));
    }
}
