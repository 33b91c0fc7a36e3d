//! What an evaluation reports (`eval/<experiment>/summary.json`): success rates with
//! Wilson 95 % intervals per policy and condition, and the figures the paper reports
//! for the same experiments. `evaluate` writes it; `report` reads it back.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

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

/// The episodes of `n` that a rate of `rate` % stands for.
pub fn hits(rate: f64, n: usize) -> usize {
    (rate * n as f64 / 100.0).round() as usize
}

/// "72.8 [69.1, 76.2]": a rate with its interval, as every table prints it.
pub fn with_interval(rate: f64, interval: [f64; 2]) -> String {
    format!("{rate:.1} [{:.1}, {:.1}]", interval[0], interval[1])
}

/// The 95 % interval (percentage points) of the difference a − b of two independent
/// rates (%) over `na` and `nb` episodes: Newcombe's hybrid score interval from the two
/// Wilson intervals.
pub fn difference_95(a: f64, na: usize, b: f64, nb: usize) -> [f64; 2] {
    let ([la, ua], [lb, ub]) = (wilson_95(hits(a, na), na), wilson_95(hits(b, nb), nb));
    let d = a - b;
    [
        d - ((a - la).powi(2) + (ub - b).powi(2)).sqrt(),
        d + ((ua - a).powi(2) + (b - lb).powi(2)).sqrt(),
    ]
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

/// The paper's Table 2: per sequence type (and "summary"), first, rectified and overall
/// success rate (%).
pub const PAPER_STATIC: [(&str, f64, f64, f64); 5] = [
    ("AI", 89.4, 10.5, 99.9),
    ("API", 80.9, 13.9, 94.8),
    ("AMI", 74.2, 17.1, 91.3),
    ("APMI", 67.6, 27.5, 95.1),
    ("summary", 79.3, 16.1, 95.4),
];

/// The paper's Fig. 4 averages over σ (%): per dynamic scenario (`bolt-shift`,
/// `obstacle`), our SSR and RSR as the paper reports them.
pub const PAPER_DYNAMIC: [(&str, f64, f64); 2] =
    [("bolt-shift", 93.0, 90.0), ("obstacle", 99.0, 94.0)];

/// The paper's (SSR, RSR) averages for the dynamic scenario named `scenario`.
pub fn paper_dynamic(scenario: &str) -> Option<(f64, f64)> {
    PAPER_DYNAMIC
        .iter()
        .find(|p| p.0 == scenario)
        .map(|p| (p.1, p.2))
}

/// The name of a dynamic experiment's condition in a summary: `bolt-shift σ=0.5`.
pub fn dynamic_condition(scenario: &str, sigma_mm: f64) -> String {
    format!("{scenario} σ={sigma_mm}")
}

/// σ (mm) of a condition of `scenario` named by [`dynamic_condition`]; None for any other.
pub fn dynamic_condition_sigma(condition: &str, scenario: &str) -> Option<f64> {
    condition
        .strip_prefix(scenario)?
        .strip_prefix(" σ=")?
        .parse()
        .ok()
}
