//! What an experiment's rows say: success rates per policy and condition, a Markdown
//! table with the paper's figures beside ours, and a PNG plot.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use unbolt_schemas::{EvalEpisodeRow, Primitive};
use unbolt_sim::ScenarioKind;
use unbolt_symbols::{Series, plot_lines};

use super::Experiment;
use crate::AgentError;
use crate::execute::Policy;

/// Success rates of a set of episodes (a summary written before a field existed reads
/// it as 0).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Rates {
    /// Episodes.
    pub episodes: usize,
    /// First success rate (%).
    pub first: f64,
    /// Rectified success rate (%).
    pub rectified: f64,
    /// Overall (standard) success rate (%).
    pub overall: f64,
    /// Rigorous success rate (%): no unnecessary primitive.
    pub rigorous: f64,
    /// Strict rigorous success rate (%): no more primitives than the minimal sequence.
    pub strict_rigorous: f64,
    /// Episodes with a plan below the goal threshold (%).
    pub below_threshold: f64,
    /// Episodes whose step budget ran out (%).
    pub budget_exhausted: f64,
    /// Episodes that met at least one unfamiliar image (%).
    #[serde(default)]
    pub met_unfamiliar: f64,
    /// Overall success among those episodes (%; 0 when there are none).
    #[serde(default)]
    pub overall_when_unfamiliar: f64,
    /// Wilson 95 % intervals (%) of the success rates.
    pub wilson_95: Intervals,
    /// Per primitive, the successful episodes that took it at least once where it was
    /// not necessary (from the episodes' `sequence`): what RSR loses, and to what.
    #[serde(default)]
    pub unnecessary: BTreeMap<String, usize>,
}

/// Wilson 95 % intervals `[low, high]` (%) of the success rates of [`Rates`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Intervals {
    /// First success.
    pub first: [f64; 2],
    /// Rectified success.
    pub rectified: [f64; 2],
    /// Overall success.
    pub overall: [f64; 2],
    /// Rigorous success.
    pub rigorous: [f64; 2],
    /// Strict rigorous success.
    pub strict_rigorous: [f64; 2],
}

/// The Wilson score interval (z = 1.96) of `hits` in `n`, in %; [0, 100] for n = 0.
pub fn wilson_95(hits: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 100.0];
    }
    let (z, n) = (1.959_963_984_540_054_f64, n as f64);
    let p = hits as f64 / n;
    let denominator = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denominator;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denominator;
    [
        100.0 * (centre - half).max(0.0),
        100.0 * (centre + half).min(1.0),
    ]
}

/// The rates of `rows`.
pub fn rates<'a>(rows: impl IntoIterator<Item = &'a EvalEpisodeRow>) -> Rates {
    let rows: Vec<_> = rows.into_iter().collect();
    let n = rows.len();
    let count = |f: &dyn Fn(&EvalEpisodeRow) -> bool| rows.iter().filter(|r| f(r)).count();
    let pct = |hits: usize| {
        if n == 0 {
            0.0
        } else {
            100.0 * hits as f64 / n as f64
        }
    };
    let first = count(&|r| r.first_success);
    let rectified = count(&|r| r.rectified_success);
    let overall = count(&|r| r.success);
    let rigorous = count(&|r| r.rigorous_success);
    let strict_rigorous = count(&|r| r.strict_rigorous_success);
    let unfamiliar = count(&|r| r.unfamiliar_images > 0);
    let unfamiliar_success = count(&|r| r.unfamiliar_images > 0 && r.success);
    Rates {
        episodes: n,
        first: pct(first),
        rectified: pct(rectified),
        overall: pct(overall),
        rigorous: pct(rigorous),
        strict_rigorous: pct(strict_rigorous),
        below_threshold: pct(count(&|r| r.below_threshold_plans > 0)),
        budget_exhausted: pct(count(&|r| r.budget_exhausted)),
        met_unfamiliar: pct(unfamiliar),
        overall_when_unfamiliar: if unfamiliar == 0 {
            0.0
        } else {
            100.0 * unfamiliar_success as f64 / unfamiliar as f64
        },
        wilson_95: Intervals {
            first: wilson_95(first, n),
            rectified: wilson_95(rectified, n),
            overall: wilson_95(overall, n),
            rigorous: wilson_95(rigorous, n),
            strict_rigorous: wilson_95(strict_rigorous, n),
        },
        unnecessary: unnecessary(rows.iter().copied()),
    }
}

/// Per primitive, the successful episodes of `rows` that took it where it was not
/// necessary ([`Rates::unnecessary`]).
fn unnecessary<'a>(rows: impl IntoIterator<Item = &'a EvalEpisodeRow>) -> BTreeMap<String, usize> {
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for r in rows.into_iter().filter(|r| r.success) {
        for p in Primitive::ALL
            .into_iter()
            .filter(|&p| r.took_unnecessary(p))
        {
            *counts.entry(p.name().to_owned()).or_default() += 1;
        }
    }
    counts
}

/// "Mate 20, Push 34" (in the primitives' order), or "none".
fn unnecessary_counts(unnecessary: &BTreeMap<String, usize>) -> String {
    let counts: Vec<String> = Primitive::ALL
        .iter()
        .filter_map(|p| {
            unnecessary
                .get(p.name())
                .map(|n| format!("{} {n}", p.name()))
        })
        .collect();
    if counts.is_empty() {
        "none".into()
    } else {
        counts.join(", ")
    }
}

/// The Markdown paragraph that counts our unnecessary primitives per group.
fn unnecessary_paragraph<'a>(
    groups: impl IntoIterator<Item = (&'a str, &'a BTreeMap<String, usize>)>,
) -> String {
    let parts: Vec<String> = groups
        .into_iter()
        .map(|(name, counts)| format!("{name}: {}", unnecessary_counts(counts)))
        .collect();
    format!(
        "\nOur successful episodes with an unnecessary primitive (what RSR loses), by that primitive (an episode with two kinds counts under both): {}.\n",
        parts.join("; ")
    )
}

/// "72.8 [69.1, 76.2]": a rate with its interval.
fn with_interval(rate: f64, interval: [f64; 2]) -> String {
    format!("{rate:.1} [{:.1}, {:.1}]", interval[0], interval[1])
}

/// The 95 % interval (percentage points) of the difference a − b of two independent
/// rates (%) over `na` and `nb` episodes: Newcombe's hybrid score interval from the two
/// Wilson intervals.
pub fn difference_95(a: f64, na: usize, b: f64, nb: usize) -> [f64; 2] {
    let hits = |rate: f64, n: usize| (rate * n as f64 / 100.0).round() as usize;
    let ([la, ua], [lb, ub]) = (wilson_95(hits(a, na), na), wilson_95(hits(b, nb), nb));
    let d = a - b;
    [
        d - ((a - la).powi(2) + (ub - b).powi(2)).sqrt(),
        d + ((ua - a).powi(2) + (b - lb).powi(2)).sqrt(),
    ]
}

/// A Markdown table of `a` − `b` for our policy, condition by condition (those both
/// have): first, overall and rigorous success, each difference with its 95 % interval,
/// marked where the interval excludes 0.
pub fn compare(a: &EvalSummary, b: &EvalSummary, names: (&str, &str)) -> String {
    let ours = Policy::Ours.name();
    let mut md = format!(
        "# {} − {} ({})\n\nDifferences in percentage points with 95 % intervals (Newcombe's hybrid score); * where the interval excludes 0.\n\n| condition | episodes | first SR: a, b, a − b | overall SR: a, b, a − b | RSR: a, b, a − b |\n|---|---|---|---|---|\n",
        names.0, names.1, a.experiment
    );
    let (Some(ra), Some(rb)) = (a.rates.get(ours), b.rates.get(ours)) else {
        return md;
    };
    for (condition, x) in ra {
        let Some(y) = rb.get(condition) else {
            continue;
        };
        let cell = |p: f64, q: f64| {
            let [lo, hi] = difference_95(p, x.episodes, q, y.episodes);
            let mark = if lo > 0.0 || hi < 0.0 { " *" } else { "" };
            format!("{p:.1}, {q:.1}, {:+.1} [{lo:+.1}, {hi:+.1}]{mark}", p - q)
        };
        md.push_str(&format!(
            "| {condition} | {} / {} | {} | {} | {} |\n",
            x.episodes,
            y.episodes,
            cell(x.first, y.first),
            cell(x.overall, y.overall),
            cell(x.rigorous, y.rigorous),
        ));
    }
    md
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
        "# Static environment (paper Table 2)\n\nRates in %, with Wilson 95 % intervals in brackets. RSR: no unnecessary primitive; strict RSR: no more primitives than the minimal sequence.\n\n| type | episodes | first SR | rectified SR | overall SR | RSR | strict RSR | below-threshold plans | budget exhausted | met an unfamiliar image (their overall SR) | baseline SR | paper first / rectified / overall |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (t, pf, pr, po) in PAPER_STATIC {
        let r = ours.get(t).cloned().unwrap_or_default();
        let b = baseline.get(t).map_or(0.0, |b| b.overall);
        let i = &r.wilson_95;
        md.push_str(&format!(
            "| {t} | {} | {} | {:.1} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} ({:.1}) | {b:.1} | {pf} / {pr} / {po} |\n",
            r.episodes,
            with_interval(r.first, i.first),
            r.rectified,
            with_interval(r.overall, i.overall),
            r.rigorous,
            r.strict_rigorous,
            r.below_threshold,
            r.budget_exhausted,
            r.met_unfamiliar,
            r.overall_when_unfamiliar,
        ));
    }
    md.push_str(&unnecessary_paragraph(
        PAPER_STATIC
            .iter()
            .filter_map(|p| ours.get(p.0).map(|r| (p.0, &r.unnecessary))),
    ));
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
        "# Success rate vs k (paper Fig. 5b: both rates best at k = 4 or 5)\n\nRates in %, with Wilson 95 % intervals in brackets.\n\n| k | episodes | first SR | overall SR | RSR | strict RSR | budget exhausted |\n|---|---|---|---|---|---|---|\n",
    );
    for (k, r) in &per_k {
        md.push_str(&format!(
            "| {k} | {} | {} | {} | {:.1} | {:.1} | {:.1} |\n",
            r.episodes,
            with_interval(r.first, r.wilson_95.first),
            with_interval(r.overall, r.wilson_95.overall),
            r.rigorous,
            r.strict_rigorous,
            r.budget_exhausted,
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
            "| {scenario} | {sigma} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
            o.episodes,
            with_interval(o.overall, o.wilson_95.overall),
            with_interval(o.rigorous, o.wilson_95.rigorous),
            o.strict_rigorous,
            o.budget_exhausted,
            b.overall,
            b.rigorous,
            b.strict_rigorous,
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
        "# Dynamic environment (paper Fig. 4: ours SSR 93 % / RSR 90 % with bolt shift, 99 % / 94 % with obstacles, on average)\n\nRates in %, with Wilson 95 % intervals in brackets. RSR: no unnecessary primitive; strict RSR: no more primitives than the minimal sequence.\n\n| scenario | σ (mm) | episodes | ours SSR | ours RSR | ours strict RSR | ours budget exhausted | baseline SSR | baseline RSR | baseline strict RSR |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut rates_out: BTreeMap<String, BTreeMap<String, Rates>> = BTreeMap::new();
    let mut series = Vec::new();
    let scenarios = [ScenarioKind::BoltShift, ScenarioKind::Obstacle];
    for scenario in scenarios {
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
    let per_scenario: Vec<(&str, BTreeMap<String, usize>)> = scenarios
        .iter()
        .map(|s| {
            let of_ours =
                |r: &&EvalEpisodeRow| r.scenario == s.name() && is_policy(r, Policy::Ours);
            (s.name(), unnecessary(rows.iter().filter(of_ours)))
        })
        .collect();
    md.push_str(&unnecessary_paragraph(
        per_scenario.iter().map(|(s, counts)| (*s, counts)),
    ));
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
#[path = "report_tests.rs"]
mod tests;
