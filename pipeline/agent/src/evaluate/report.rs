//! What an experiment's rows say: success rates per policy and condition, a Markdown
//! table with the paper's figures beside ours, and a PNG plot.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use unbolt_schemas::EvalEpisodeRow;
use unbolt_sim::ScenarioKind;
use unbolt_symbols::{Series, plot_lines};

use super::Experiment;
use crate::AgentError;
use crate::execute::Policy;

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

impl Experiment {
    /// The experiment's summary of `rows`, its plot written to `plot`.
    pub fn report(self, rows: &[EvalEpisodeRow], plot: &Path) -> Result<EvalSummary, AgentError> {
        let (rates, markdown) = match self {
            Self::Static => static_report(rows, plot)?,
            Self::KSweep => k_sweep_report(rows, plot)?,
            Self::Dynamic => dynamic_report(rows, plot)?,
        };
        Ok(EvalSummary {
            experiment: self.name().into(),
            rates,
            markdown,
        })
    }
}

/// Rates per policy and condition, and the Markdown table.
type Report = (BTreeMap<String, BTreeMap<String, Rates>>, String);

/// Whether `row` is an episode of `policy`.
fn is_policy(row: &EvalEpisodeRow, policy: Policy) -> bool {
    row.policy == policy
}

const PAPER_STATIC: [(&str, f64, f64, f64); 5] = [
    ("AI", 89.4, 10.5, 99.9),
    ("API", 80.9, 13.9, 94.8),
    ("AMI", 74.2, 17.1, 91.3),
    ("APMI", 67.6, 27.5, 95.1),
    ("summary", 79.3, 16.1, 95.4),
];

/// The rates of `policy`'s rows per condition, and over all of them as "summary".
fn by_condition(rows: &[EvalEpisodeRow], policy: Policy) -> BTreeMap<String, Rates> {
    let mut groups: BTreeMap<String, Vec<&EvalEpisodeRow>> = BTreeMap::new();
    for r in rows.iter().filter(|r| is_policy(r, policy)) {
        groups.entry(r.condition.clone()).or_default().push(r);
    }
    let mut out: BTreeMap<String, Rates> = groups.into_iter().map(|(c, v)| (c, rates(v))).collect();
    out.insert(
        "summary".into(),
        rates(rows.iter().filter(|r| is_policy(r, policy))),
    );
    out
}

fn static_report(rows: &[EvalEpisodeRow], plot: &Path) -> Result<Report, AgentError> {
    let ours = by_condition(rows, Policy::Ours);
    let baseline = by_condition(rows, Policy::Baseline);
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
    let paper = |t: &str, f: fn(&(&str, f64, f64, f64)) -> f64| {
        PAPER_STATIC.iter().find(|p| p.0 == t).map_or(0.0, f)
    };
    plot_lines(
        plot,
        "Static environment: success rate per type",
        ("sequence type", "success rate (%)"),
        Some(&labels),
        105.0,
        &[
            line("ours, first", &|t| get(&ours, t).first),
            line("ours, overall", &|t| get(&ours, t).overall),
            line("baseline", &|t| get(&baseline, t).overall),
            line("paper, first", &|t| paper(t, |p| p.1)),
            line("paper, overall", &|t| paper(t, |p| p.3)),
        ],
    )?;
    let rates = BTreeMap::from([
        (Policy::Ours.name().into(), ours),
        (Policy::Baseline.name().into(), baseline),
    ]);
    Ok((rates, md))
}

fn k_sweep_report(rows: &[EvalEpisodeRow], plot: &Path) -> Result<Report, AgentError> {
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
        plot,
        "Success rate vs k",
        ("k (clusters)", "success rate (%)"),
        None,
        105.0,
        &[line("first", |r| r.first), line("overall", |r| r.overall)],
    )?;
    let ours = per_k
        .into_iter()
        .map(|(k, r)| (format!("k={k}"), r))
        .collect();
    Ok((BTreeMap::from([(Policy::Ours.name().into(), ours)]), md))
}

/// The dynamic experiment's rows of one scenario: its Markdown rows, its rates per
/// policy, and its plot's lines.
struct ScenarioReport {
    markdown: String,
    rates: Vec<(Policy, String, Rates)>,
    series: Vec<Series>,
}

fn scenario_report(rows: &[EvalEpisodeRow], scenario: ScenarioKind) -> ScenarioReport {
    let scenario = scenario.name();
    let mut sigmas: Vec<f64> = rows
        .iter()
        .filter(|r| r.scenario == scenario)
        .map(|r| r.sigma_mm)
        .collect();
    sigmas.sort_by(f64::total_cmp);
    sigmas.dedup();
    let mut out = ScenarioReport {
        markdown: String::new(),
        rates: Vec::new(),
        series: Vec::new(),
    };
    let mut lines: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for sigma in sigmas {
        let of =
            |policy| {
                rates(rows.iter().filter(|r| {
                    r.scenario == scenario && r.sigma_mm == sigma && is_policy(r, policy)
                }))
            };
        let (o, b) = (of(Policy::Ours), of(Policy::Baseline));
        out.markdown.push_str(&format!(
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
        let condition = format!("{scenario} σ={sigma}");
        out.rates.push((Policy::Ours, condition.clone(), o));
        out.rates.push((Policy::Baseline, condition, b));
    }
    out.series = lines
        .into_iter()
        .map(|(name, points)| Series { name, points })
        .collect();
    out
}

fn dynamic_report(rows: &[EvalEpisodeRow], plot: &Path) -> Result<Report, AgentError> {
    let mut md = String::from(
        "# Dynamic environment (paper Fig. 4: ours SSR 93 % / RSR 90 % with bolt shift, 99 % / 94 % with obstacles, on average)\n\n| scenario | σ (mm) | episodes | ours SSR % | ours RSR % | baseline SSR % | baseline RSR % |\n|---|---|---|---|---|---|---|\n",
    );
    let mut rates_out: BTreeMap<String, BTreeMap<String, Rates>> = BTreeMap::new();
    let mut series = Vec::new();
    for scenario in [ScenarioKind::BoltShift, ScenarioKind::Obstacle] {
        let report = scenario_report(rows, scenario);
        md.push_str(&report.markdown);
        for (policy, condition, r) in report.rates {
            rates_out
                .entry(policy.name().into())
                .or_default()
                .insert(condition, r);
        }
        series.extend(report.series);
    }
    plot_lines(
        plot,
        "Dynamic environment: SSR and RSR vs σ",
        ("σ (mm)", "success rate (%)"),
        None,
        105.0,
        &series,
    )?;
    Ok((rates_out, md))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(first: bool, rectified: bool, rigorous: bool, below: u32) -> EvalEpisodeRow {
        EvalEpisodeRow {
            experiment: Experiment::Static.name().into(),
            policy: Policy::Ours,
            scenario: ScenarioKind::Static.name().into(),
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
        mixed[3].policy = Policy::Baseline;
        let ours = by_condition(&mixed, Policy::Ours);
        assert_eq!(ours["AI"].episodes, 3);
        assert_eq!(ours["summary"].episodes, 3);
        assert!(!ours.contains_key("AMI"));
    }
}
