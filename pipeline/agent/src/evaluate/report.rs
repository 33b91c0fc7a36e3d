//! What an experiment's rows say: success rates per policy and condition, a Markdown
//! table with the paper's figures beside ours, and a PNG plot.

use std::collections::BTreeMap;
use std::path::Path;

use unbolt_schemas::{
    EvalEpisodeRow, EvalSummary, Intervals, MarkdownTable, PAPER_STATIC, Primitive, Rates,
    difference_95, dynamic_condition, paper_dynamic, wilson_95, with_interval,
};
use unbolt_sim::ScenarioKind;
use unbolt_symbols::{Bars, SearchMode, Series, plot_grouped_bars, plot_lines};

use super::Experiment;
use crate::AgentError;
use crate::execute::Policy;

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

/// A Markdown table of `a` − `b` for our policy, condition by condition (those both
/// have): first, overall and rigorous success, each difference with its 95 % interval,
/// marked where the interval excludes 0.
pub fn compare(a: &EvalSummary, b: &EvalSummary, names: (&str, &str)) -> String {
    let ours = Policy::Ours.name();
    let md = format!(
        "# {} − {} ({})\n\nDifferences in percentage points with 95 % intervals (Newcombe's hybrid score); * where the interval excludes 0.\n\n",
        names.0, names.1, a.experiment
    );
    let mut table = MarkdownTable::new([
        "condition",
        "episodes",
        "first SR: a, b, a − b",
        "overall SR: a, b, a − b",
        "RSR: a, b, a − b",
    ]);
    let (Some(ra), Some(rb)) = (a.rates.get(ours), b.rates.get(ours)) else {
        return md + &table.render();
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
        table.row([
            condition.clone(),
            format!("{} / {}", x.episodes, y.episodes),
            cell(x.first, y.first),
            cell(x.overall, y.overall),
            cell(x.rigorous, y.rigorous),
        ]);
    }
    md + &table.render()
}

impl Experiment {
    /// The experiment's summary of `rows`, its plot written to `plot`.
    /// A policy's first success (`mode` contingent) is success without building a new
    /// policy, which is not the paper's first-plan success: its column says so.
    pub fn report(
        self,
        rows: &[EvalEpisodeRow],
        plot: &Path,
        mode: SearchMode,
    ) -> Result<EvalSummary, AgentError> {
        let (mut rates, mut markdown) = match self {
            Self::Static => static_report(rows, plot, mode)?,
            Self::KSweep => k_sweep_report(rows, plot)?,
            Self::Dynamic => dynamic_report(rows, plot)?,
        };
        if let Some((imitation, md)) = imitation_report(rows) {
            rates.insert(Policy::Imitation.name().into(), imitation);
            markdown.push_str(&md);
        }
        Ok(EvalSummary {
            experiment: self.name().into(),
            rates,
            markdown,
        })
    }
}

/// The behaviour-cloning policy's rates per condition (the static experiment's types,
/// the dynamic experiment's scenario and σ) and over all its episodes, beside ours, and
/// their Markdown table; None when the rows have none of its episodes.
fn imitation_report(rows: &[EvalEpisodeRow]) -> Option<(BTreeMap<String, Rates>, String)> {
    if !rows.iter().any(|r| is_policy(r, Policy::Imitation)) {
        return None;
    }
    let key = |r: &EvalEpisodeRow| {
        if r.scenario == ScenarioKind::Static.name() {
            r.condition.clone()
        } else {
            dynamic_condition(&r.scenario, r.sigma_mm)
        }
    };
    let group = |policy| {
        let mut groups: BTreeMap<String, Vec<&EvalEpisodeRow>> = BTreeMap::new();
        for r in rows.iter().filter(|r| is_policy(r, policy)) {
            groups.entry(key(r)).or_default().push(r);
        }
        let mut out: BTreeMap<String, Rates> =
            groups.into_iter().map(|(c, v)| (c, rates(v))).collect();
        out.insert(
            "summary".into(),
            rates(rows.iter().filter(|r| is_policy(r, policy))),
        );
        out
    };
    let (imitation, ours) = (group(Policy::Imitation), group(Policy::Ours));
    let mut table = MarkdownTable::new([
        "condition",
        "episodes",
        "imitation SR",
        "imitation RSR",
        "imitation strict RSR",
        "imitation budget exhausted",
        "ours SR",
        "ours RSR",
    ]);
    for (condition, r) in &imitation {
        let o = ours.get(condition).cloned().unwrap_or_default();
        table.row([
            condition.clone(),
            r.episodes.to_string(),
            with_interval(r.overall, r.wilson_95.overall),
            with_interval(r.rigorous, r.wilson_95.rigorous),
            format!("{:.1}", r.strict_rigorous),
            format!("{:.1}", r.budget_exhausted),
            with_interval(o.overall, o.wilson_95.overall),
            with_interval(o.rigorous, o.wilson_95.rigorous),
        ]);
    }
    let md = format!(
        "\n## Behaviour cloning (`unbolt imitate`) on the same episodes\n\nA network trained on the same demonstrations maps the image and the primitive just run to the next primitive; it never plans, so its first success is its success. Rates in %, with Wilson 95 % intervals in brackets.\n\n{table}"
    );
    Some((imitation, md))
}

/// Rates per policy and condition, and the Markdown table.
type Report = (BTreeMap<String, BTreeMap<String, Rates>>, String);

/// Whether `row` is an episode of `policy`.
fn is_policy(row: &EvalEpisodeRow, policy: Policy) -> bool {
    row.policy == policy
}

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

/// The static experiment's table: a row per type, ours against the baseline and the
/// paper.
fn static_table(
    ours: &BTreeMap<String, Rates>,
    baseline: &BTreeMap<String, Rates>,
    first_column: &str,
) -> MarkdownTable {
    let mut table = MarkdownTable::new([
        "type",
        "episodes",
        first_column,
        "rectified SR",
        "overall SR",
        "RSR",
        "strict RSR",
        "below-threshold plans",
        "budget exhausted",
        "met an unfamiliar image (their overall SR)",
        "baseline SR",
        "paper first / rectified / overall",
    ]);
    for (t, pf, pr, po) in PAPER_STATIC {
        let r = ours.get(t).cloned().unwrap_or_default();
        let b = baseline.get(t).map_or(0.0, |b| b.overall);
        let i = &r.wilson_95;
        table.row([
            (*t).to_owned(),
            r.episodes.to_string(),
            with_interval(r.first, i.first),
            format!("{:.1}", r.rectified),
            with_interval(r.overall, i.overall),
            format!("{:.1}", r.rigorous),
            format!("{:.1}", r.strict_rigorous),
            format!("{:.1}", r.below_threshold),
            format!("{:.1}", r.budget_exhausted),
            format!("{:.1} ({:.1})", r.met_unfamiliar, r.overall_when_unfamiliar),
            format!("{b:.1}"),
            format!("{pf} / {pr} / {po}"),
        ]);
    }
    table
}

fn static_report(
    rows: &[EvalEpisodeRow],
    plot: &Path,
    mode: SearchMode,
) -> Result<Report, AgentError> {
    let ours = by_condition(rows, Policy::Ours);
    let baseline = by_condition(rows, Policy::Baseline);
    let (first_column, first_meaning) = mode.first_success_column();
    let first_meaning = first_meaning.map_or_else(String::new, |m| format!(" {m}"));
    let mut md = format!(
        "# Static environment (paper Table 2)\n\nRates in %, with Wilson 95 % intervals in brackets. RSR: no unnecessary primitive; strict RSR: no more primitives than the minimal sequence.{first_meaning}\n\n",
    );
    md.push_str(&static_table(&ours, &baseline, first_column).render());
    md.push_str(&unnecessary_paragraph(
        PAPER_STATIC
            .iter()
            .filter_map(|p| ours.get(p.0).map(|r| (p.0, &r.unnecessary))),
    ));
    let labels: Vec<String> = PAPER_STATIC.iter().map(|p| p.0.to_owned()).collect();
    let get = |m: &BTreeMap<String, Rates>, t: &str| m.get(t).cloned().unwrap_or_default();
    // A bar per type of one rate, with its interval.
    type Rate = fn(&Rates) -> (f64, [f64; 2]);
    let with_ci = |name: String, m: &BTreeMap<String, Rates>, rate: Rate| Bars {
        name,
        values: PAPER_STATIC
            .iter()
            .map(|p| {
                let (v, ci) = rate(&get(m, p.0));
                (v, Some(ci))
            })
            .collect(),
    };
    let first: Rate = |r| (r.first, r.wilson_95.first);
    let overall: Rate = |r| (r.overall, r.wilson_95.overall);
    let paper = |name: &str, f: fn(&(&str, f64, f64, f64)) -> f64| Bars {
        name: name.into(),
        values: PAPER_STATIC.iter().map(|p| (f(p), None)).collect(),
    };
    plot_grouped_bars(
        plot,
        "Static environment: success rate per type (bars: Wilson 95 % intervals)",
        ("sequence type", "success rate (%)"),
        &labels,
        105.0,
        &[
            with_ci(format!("ours, {first_column}"), &ours, first),
            with_ci("ours, overall SR".into(), &ours, overall),
            with_ci("baseline, SR".into(), &baseline, overall),
            paper("paper, first SR", |p| p.1),
            paper("paper, overall SR", |p| p.3),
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
    let mut table = MarkdownTable::new([
        "k",
        "episodes",
        "first SR",
        "overall SR",
        "RSR",
        "strict RSR",
        "budget exhausted",
    ]);
    for (k, r) in &per_k {
        table.row([
            k.to_string(),
            r.episodes.to_string(),
            with_interval(r.first, r.wilson_95.first),
            with_interval(r.overall, r.wilson_95.overall),
            format!("{:.1}", r.rigorous),
            format!("{:.1}", r.strict_rigorous),
            format!("{:.1}", r.budget_exhausted),
        ]);
    }
    let md = format!(
        "# Success rate vs k (paper Fig. 5b: both rates best at k = 4 or 5)\n\nRates in %, with Wilson 95 % intervals in brackets.\n\n{table}"
    );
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

/// The dynamic experiment's rows of one scenario: its table rows, its rates per
/// policy, and its plot's lines.
struct ScenarioReport {
    rows: Vec<[String; 10]>,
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
        rows: Vec::new(),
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
        out.rows.push([
            scenario.to_owned(),
            sigma.to_string(),
            o.episodes.to_string(),
            with_interval(o.overall, o.wilson_95.overall),
            with_interval(o.rigorous, o.wilson_95.rigorous),
            format!("{:.1}", o.strict_rigorous),
            format!("{:.1}", o.budget_exhausted),
            format!("{:.1}", b.overall),
            format!("{:.1}", b.rigorous),
            format!("{:.1}", b.strict_rigorous),
        ]);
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
        let condition = dynamic_condition(scenario, sigma);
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
    let paper = |s: ScenarioKind| paper_dynamic(s.name()).unwrap_or_default();
    let ((bs_ssr, bs_rsr), (ob_ssr, ob_rsr)) = (
        paper(ScenarioKind::BoltShift),
        paper(ScenarioKind::Obstacle),
    );
    let mut md = format!(
        "# Dynamic environment (paper Fig. 4: ours SSR {bs_ssr} % / RSR {bs_rsr} % with bolt shift, {ob_ssr} % / {ob_rsr} % with obstacles, on average)\n\nRates in %, with Wilson 95 % intervals in brackets. RSR: no unnecessary primitive; strict RSR: no more primitives than the minimal sequence.\n\n",
    );
    let mut table = MarkdownTable::new([
        "scenario",
        "σ (mm)",
        "episodes",
        "ours SSR",
        "ours RSR",
        "ours strict RSR",
        "ours budget exhausted",
        "baseline SSR",
        "baseline RSR",
        "baseline strict RSR",
    ]);
    let mut rates_out: BTreeMap<String, BTreeMap<String, Rates>> = BTreeMap::new();
    let mut series = Vec::new();
    let scenarios = [ScenarioKind::BoltShift, ScenarioKind::Obstacle];
    for scenario in scenarios {
        let report = scenario_report(rows, scenario);
        for row in report.rows {
            table.row(row);
        }
        for (policy, condition, r) in report.rates {
            rates_out
                .entry(policy.name().into())
                .or_default()
                .insert(condition, r);
        }
        series.extend(report.series);
    }
    md.push_str(&table.render());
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
