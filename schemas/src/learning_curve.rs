//! The learning curve's data and what is made of it: one demonstration set's curve as
//! `evaluate learning-curve` keeps it (`eval/learning-curve/summary.json`), and the
//! table, the findings in words and the plot's panels over one set or several (mean,
//! lowest and highest set, pooled Wilson intervals), the same for the stage and for
//! `report tables`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::{MarkdownTable, Policy, Rates, hits, wilson_95};

/// A policy's rates at one point, over an experiment's episodes (a dynamic scenario's
/// over all its σ).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CurveRates {
    /// Episodes.
    pub episodes: usize,
    /// First success (%): Algorithm 1's first plan, the contingent planner's first
    /// policy; for a policy that never plans, its overall success.
    pub first: f64,
    /// Overall success (%).
    pub overall: f64,
    /// Fair rigorous success (%): no unnecessary primitive.
    pub rigorous: f64,
}

impl CurveRates {
    /// The rates of several conditions' episodes together.
    pub fn pooled<'a>(conditions: impl IntoIterator<Item = &'a Rates>) -> Self {
        let (mut n, mut first, mut overall, mut rigorous) = (0usize, 0usize, 0usize, 0usize);
        for r in conditions {
            n += r.episodes;
            first += hits(r.first, r.episodes);
            overall += hits(r.overall, r.episodes);
            rigorous += hits(r.rigorous, r.episodes);
        }
        let pct = |h: usize| {
            if n == 0 {
                0.0
            } else {
                100.0 * h as f64 / n as f64
            }
        };
        Self {
            episodes: n,
            first: pct(first),
            overall: pct(overall),
            rigorous: pct(rigorous),
        }
    }
}

/// One point of the curve: what was learned from how many demonstrations, how long it
/// took and how each policy did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Demonstrations asked for (`simulate.episodes`).
    pub demonstrations: u64,
    /// Demonstrations kept (the simulator drops retried ones unless told to keep them).
    pub demonstrations_kept: u64,
    /// Camera images in them.
    pub images: u64,
    /// Seconds to learn ours: train, embed, cluster and operators.
    pub ours_learning_secs: f64,
    /// Seconds to train the clone (`imitate`).
    pub imitation_learning_secs: f64,
    /// Per group of conditions ([`CURVE_GROUPS`]), per policy (`ours`, `imitation`).
    pub rates: BTreeMap<String, BTreeMap<String, CurveRates>>,
}

/// The curve of one demonstration set, as `eval/learning-curve/summary.json` keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearningCurve {
    /// The evaluation seed of every point.
    pub evaluate_seed: u64,
    /// The demonstrations' simulate seed.
    pub simulate_seed: u64,
    /// The points, by increasing demonstrations.
    pub points: Vec<CurvePoint>,
}

impl LearningCurve {
    fn point(&self, n: u64) -> Option<&CurvePoint> {
        self.points.iter().find(|p| p.demonstrations == n)
    }
}

/// What the table's cells are.
pub const CURVE_CELLS: &str = "A cell is the mean over the demonstration sets with the lowest and highest set in parentheses (one set: its value), and in brackets the Wilson 95 % interval of all sets' episodes pooled. Rates in %. First-plan SR: Algorithm 1's first plan reached the goal. RSR: no unnecessary primitive. Dynamic cells are over all σ of the scenario (SSR / RSR). Learning: seconds to train, embed, cluster and learn operators (ours) or to train the clone, on the machine that ran the point.";

/// One panel of a plot of curves: a title, the y axis and its lines.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePanel {
    /// The panel's title.
    pub title: String,
    /// The y axis' description.
    pub y_desc: String,
    /// Whether y is a rate in % (the axis ends at 100), else a positive quantity.
    pub percent: bool,
    /// The lines.
    pub series: Vec<CurveSeries>,
}

/// A line of a [`CurvePanel`]: per x its value and, where known, a range drawn as an
/// error bar.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveSeries {
    /// The legend's name.
    pub name: String,
    /// (x, value, range).
    pub points: Vec<(f64, f64, Option<[f64; 2]>)>,
}

/// Every set's rates of `policy` in `group` at `n` demonstrations.
fn at<'a>(
    curves: &[&'a LearningCurve],
    n: u64,
    group: &str,
    policy: Policy,
) -> Vec<&'a CurveRates> {
    curves
        .iter()
        .filter_map(|c| c.point(n)?.rates.get(group)?.get(policy.name()))
        .collect()
}

/// The demonstration counts any curve has, increasing.
fn counts(curves: &[&LearningCurve]) -> Vec<u64> {
    let mut n: Vec<u64> = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.demonstrations))
        .collect();
    n.sort_unstable();
    n.dedup();
    n
}

/// The mean, lowest and highest of `values`.
fn mean_range(values: &[f64]) -> Option<(f64, f64, f64)> {
    if values.is_empty() {
        return None;
    }
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some((mean, lo, hi))
}

/// A rate over the demonstration sets: the mean, the lowest and highest set in
/// parentheses (just the value when every set has the same, as one set does; "—" for
/// none). The cell of every table over sets.
pub fn spread(values: &[f64]) -> String {
    match mean_range(values) {
        None => "—".into(),
        Some((mean, lo, hi)) if format!("{lo:.1}") == format!("{hi:.1}") => format!("{mean:.1}"),
        Some((mean, lo, hi)) => format!("{mean:.1} ({lo:.1}–{hi:.1})"),
    }
}

/// A count's cell: the mean rounded (lowest–highest), or the one value.
fn count_spread(values: &[f64]) -> String {
    match mean_range(values) {
        None => "—".into(),
        Some((mean, lo, hi)) if lo == hi => format!("{mean:.0}"),
        Some((mean, lo, hi)) => format!("{mean:.0} ({lo:.0}–{hi:.0})"),
    }
}

/// The Wilson 95 % interval of the sets' episodes pooled.
fn pooled_95(rates: &[&CurveRates], rate: fn(&CurveRates) -> f64) -> Option<[f64; 2]> {
    let n: usize = rates.iter().map(|r| r.episodes).sum();
    let hit: usize = rates.iter().map(|r| hits(rate(r), r.episodes)).sum();
    (n > 0).then(|| wilson_95(hit, n))
}

fn rate_cell(rates: &[&CurveRates], rate: fn(&CurveRates) -> f64) -> String {
    let values: Vec<f64> = rates.iter().map(|r| rate(r)).collect();
    match pooled_95(rates, rate) {
        Some([lo, hi]) => format!("{} [{lo:.1}, {hi:.1}]", spread(&values)),
        None => spread(&values),
    }
}

fn dynamic_cell(rates: &[&CurveRates]) -> String {
    if rates.is_empty() {
        return "—".into();
    }
    let of = |rate: fn(&CurveRates) -> f64| rates.iter().map(|r| rate(r)).collect::<Vec<_>>();
    format!(
        "{} / {}",
        spread(&of(|r| r.overall)),
        spread(&of(|r| r.rigorous))
    )
}

/// A column of every set's points at `n`.
fn point_values(curves: &[&LearningCurve], n: u64, value: fn(&CurvePoint) -> f64) -> Vec<f64> {
    curves
        .iter()
        .filter_map(|c| c.point(n))
        .map(value)
        .collect()
}

/// The learning-curve table over one or more demonstration sets: a row per count.
pub fn curve_table(curves: &[&LearningCurve]) -> MarkdownTable {
    let mut table = MarkdownTable::new([
        "demonstrations",
        "sets",
        "images",
        "ours SR",
        "clone SR",
        "ours first-plan SR",
        "ours RSR",
        "clone RSR",
        "ours bolt shift SSR / RSR",
        "clone bolt shift SSR / RSR",
        "ours obstacle SSR / RSR",
        "clone obstacle SSR / RSR",
        "learning s, ours / clone",
    ]);
    for n in counts(curves) {
        let ours = |g| at(curves, n, g, Policy::Ours);
        let clone = |g| at(curves, n, g, Policy::Imitation);
        let learning = format!(
            "{} / {}",
            spread(&point_values(curves, n, |p| p.ours_learning_secs)),
            spread(&point_values(curves, n, |p| p.imitation_learning_secs))
        );
        table.row([
            n.to_string(),
            curves
                .iter()
                .filter(|c| c.point(n).is_some())
                .count()
                .to_string(),
            count_spread(&point_values(curves, n, |p| p.images as f64)),
            rate_cell(&ours("static"), |r| r.overall),
            rate_cell(&clone("static"), |r| r.overall),
            rate_cell(&ours("static"), |r| r.first),
            rate_cell(&ours("static"), |r| r.rigorous),
            rate_cell(&clone("static"), |r| r.rigorous),
            dynamic_cell(&ours("bolt-shift")),
            dynamic_cell(&clone("bolt-shift")),
            dynamic_cell(&ours("obstacle")),
            dynamic_cell(&clone("obstacle")),
            learning,
        ]);
    }
    table
}

/// The mean over sets of `policy`'s static overall success at each count.
fn static_means(curves: &[&LearningCurve], policy: Policy) -> Vec<(u64, f64)> {
    counts(curves)
        .into_iter()
        .filter_map(|n| {
            let values: Vec<f64> = at(curves, n, "static", policy)
                .iter()
                .map(|r| r.overall)
                .collect();
            mean_range(&values).map(|(mean, _, _)| (n, mean))
        })
        .collect()
}

/// What the curve says, in words: the fewest demonstrations at which ours reaches 99 %
/// overall static success (and the clone's figure there), and the fewest at which ours
/// matches the clone's best.
pub fn findings(curves: &[&LearningCurve]) -> String {
    let ours = static_means(curves, Policy::Ours);
    let clone = static_means(curves, Policy::Imitation);
    let clone_at = |n: u64| clone.iter().find(|(m, _)| *m == n).map(|(_, v)| *v);
    let mut text = String::new();
    match ours.iter().find(|(_, v)| *v >= 99.0) {
        Some((n, v)) => text.push_str(&format!(
            "Ours reaches 99 % overall static success (mean over sets) first at {n} demonstrations ({v:.1} %), where the clone has {}.",
            clone_at(*n).map_or_else(|| "no figure".to_owned(), |c| format!("{c:.1} %"))
        )),
        None => text.push_str("Ours does not reach 99 % overall static success (mean over sets) at any count."),
    }
    if let Some((best_n, best)) = clone
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
    {
        text.push(' ');
        match ours.iter().find(|(_, v)| *v >= best) {
            Some((n, v)) => text.push_str(&format!(
                "The clone's best is {best:.1} % (at {best_n}); ours matches or beats it from {n} demonstrations ({v:.1} %)."
            )),
            None => text.push_str(&format!(
                "The clone's best is {best:.1} % (at {best_n}); ours does not reach it at any count."
            )),
        }
    }
    text.push('\n');
    text
}

/// The plot's panels over one or more sets: overall and first-plan success, RSR and
/// learning time against the demonstrations; the range is the sets' lowest and highest,
/// or for one set the Wilson interval.
pub fn curve_plot(curves: &[&LearningCurve]) -> Vec<CurvePanel> {
    let line = |name: &str, policy: Policy, rate: fn(&CurveRates) -> f64| CurveSeries {
        name: name.to_owned(),
        points: counts(curves)
            .into_iter()
            .filter_map(|n| {
                let rates = at(curves, n, "static", policy);
                let values: Vec<f64> = rates.iter().map(|r| rate(r)).collect();
                let (mean, lo, hi) = mean_range(&values)?;
                let range = if curves.len() == 1 {
                    pooled_95(&rates, rate)
                } else {
                    Some([lo, hi])
                };
                Some((n as f64, mean, range))
            })
            .collect(),
    };
    let time = |name: &str, value: fn(&CurvePoint) -> f64| CurveSeries {
        name: name.to_owned(),
        points: counts(curves)
            .into_iter()
            .filter_map(|n| {
                let (mean, lo, hi) = mean_range(&point_values(curves, n, value))?;
                Some((n as f64, mean, (curves.len() > 1).then_some([lo, hi])))
            })
            .collect(),
    };
    let panel = |title: &str, y: &str, percent, series| CurvePanel {
        title: title.to_owned(),
        y_desc: y.to_owned(),
        percent,
        series,
    };
    vec![
        panel(
            "static overall success",
            "SR (%)",
            true,
            vec![
                line("ours", Policy::Ours, |r| r.overall),
                line("behaviour cloning", Policy::Imitation, |r| r.overall),
            ],
        ),
        panel(
            "static first-plan success (ours)",
            "first-plan SR (%)",
            true,
            vec![line("ours", Policy::Ours, |r| r.first)],
        ),
        panel(
            "static fair RSR",
            "RSR (%)",
            true,
            vec![
                line("ours", Policy::Ours, |r| r.rigorous),
                line("behaviour cloning", Policy::Imitation, |r| r.rigorous),
            ],
        ),
        panel(
            "learning time",
            "seconds",
            false,
            vec![
                time("ours", |p| p.ours_learning_secs),
                time("behaviour cloning", |p| p.imitation_learning_secs),
            ],
        ),
    ]
}

#[cfg(test)]
#[path = "learning_curve_tests.rs"]
mod tests;
