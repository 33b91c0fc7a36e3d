//! `unbolt report`: the results tables as Markdown, generated from evaluations.
//!
//! `report record` turns one run directory's evaluations (`eval/static`, `eval/dynamic`)
//! into a small record: the configuration's label, the planner, the evaluation seed and
//! its role, the demonstrations' simulate seeds and the rates. `report tables` groups
//! records by configuration and planner (one record per demonstration set) and writes
//! the tables: each cell is the mean over the sets with the lowest and highest set in
//! parentheses, and rates pooled over every set's episodes carry a Wilson 95 % interval.
//! The README's headline table and `docs/results.md` are its output for the records
//! committed in `docs/results/`; `--check` says whether they are up to date.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};
use unbolt_params::EvalParams;
use unbolt_run::RunDir;
use unbolt_run::layout::{EPISODES, EVAL};
use unbolt_schemas::{
    CURVE_CELLS, EpisodeRow, EvalSummary, LearningCurve, MarkdownTable, PAPER_STATIC, Policy,
    Rates, Vocabulary, curve_plot, curve_table, dynamic_condition_sigma, findings, hits,
    paper_dynamic, read_rows, spread, wilson_95, with_interval,
};
use unbolt_sim::ScenarioKind;
use unbolt_symbols::SearchMode;

/// The experiments a record holds, in report order.
const EXPERIMENTS: [&str; 2] = ["static", "dynamic"];
/// The dynamic scenarios, with their names in the tables.
const SCENARIOS: [(ScenarioKind, &str); 2] = [
    (ScenarioKind::BoltShift, "bolt shift"),
    (ScenarioKind::Obstacle, "obstacle"),
];
/// The README's markers around the generated headline table.
pub const HEADLINE_BEGIN: &str = "<!-- report:headline:begin -->";
/// See [`HEADLINE_BEGIN`].
pub const HEADLINE_END: &str = "<!-- report:headline:end -->";

/// Rates per policy and condition (as in `summary.json`).
type PolicyRates = BTreeMap<String, BTreeMap<String, Rates>>;

/// One configuration evaluated on one set of demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResultRecord {
    /// The configuration's name (`defaults`, `paper-method`, …).
    pub label: String,
    /// The planner (`plan.mode`).
    pub planner: SearchMode,
    /// The evaluation seed (`evaluate.seed`).
    pub evaluate_seed: u64,
    /// Its role: `tuning` or `report`.
    pub seed_role: unbolt_params::SeedRole,
    /// The simulate seeds of the demonstrations learned from (empty when the dataset
    /// does not say).
    pub demonstration_seeds: Vec<u64>,
    /// Per experiment (`static`, `dynamic`), the rates per policy and condition.
    pub experiments: BTreeMap<String, PolicyRates>,
    /// The run's learning curve (`evaluate learning-curve`), where it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learning_curve: Option<LearningCurve>,
}

impl ResultRecord {
    /// The record of `run`'s evaluations, labelled `label`.
    pub fn of_run(run: &RunDir, label: &str) -> anyhow::Result<Self> {
        let mut experiments = BTreeMap::new();
        let mut seen: Option<(u64, unbolt_params::SeedRole, SearchMode)> = None;
        for experiment in EXPERIMENTS {
            let path = run.path(EVAL.join(experiment).join("summary.json"));
            if !path.exists() {
                continue;
            }
            let summary: EvalSummary = read_json(&path)?;
            let provenance = evaluation_provenance(run, experiment)?;
            if let Some(first) = seen {
                ensure!(
                    first == provenance,
                    "{}: evaluate {experiment} ran with seed {} and planner {}, the other experiment with seed {} and planner {}: a record holds one configuration",
                    run.root().display(),
                    provenance.0,
                    provenance.2.name(),
                    first.0,
                    first.2.name()
                );
            }
            seen = Some(provenance);
            experiments.insert(experiment.to_owned(), summary.rates);
        }
        let Some((evaluate_seed, seed_role, planner)) = seen else {
            bail!(
                "{}: no evaluation to report (run `unbolt evaluate static` or `evaluate dynamic` first)",
                run.path(EVAL.rel()).display()
            );
        };
        let curve_path = run.path(EVAL.join("learning-curve/summary.json"));
        let learning_curve: Option<LearningCurve> = if curve_path.exists() {
            let curve: LearningCurve = read_json(&curve_path)?;
            ensure!(
                curve.evaluate_seed == evaluate_seed,
                "{}: the learning curve was evaluated on seed {}, the run's experiments on {evaluate_seed}: a record holds one seed",
                curve_path.display(),
                curve.evaluate_seed
            );
            Some(curve)
        } else {
            None
        };
        Ok(Self {
            label: label.to_owned(),
            planner,
            evaluate_seed,
            seed_role,
            demonstration_seeds: demonstration_seeds(run)?,
            experiments,
            learning_curve,
        })
    }

    /// Reads a record file, or records a run directory (labelled by its name).
    pub fn load(source: &Path) -> anyhow::Result<Self> {
        if source.is_dir() {
            let label = source
                .file_name()
                .map_or_else(|| "ours".into(), |n| n.to_string_lossy().into_owned());
            return Self::of_run(&RunDir::new(source), &label);
        }
        read_json(source)
    }

    fn rates(&self, experiment: &str, policy: &str) -> Option<&BTreeMap<String, Rates>> {
        self.experiments.get(experiment)?.get(policy)
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not valid", path.display()))
}

/// The seed, its role and the planner an experiment ran with, from its manifest.
fn evaluation_provenance(
    run: &RunDir,
    experiment: &str,
) -> anyhow::Result<(u64, unbolt_params::SeedRole, SearchMode)> {
    let name = format!("evaluate-{experiment}");
    let path = run.manifest_path(&name);
    let manifest = run
        .manifest(&name)
        .with_context(|| format!("reading {}", path.display()))?
        .with_context(|| {
            format!(
                "{}: missing, so the evaluation's seed and planner are unknown",
                path.display()
            )
        })?;
    let config = &manifest.config;
    let evaluate: EvalParams = serde_json::from_value(config["evaluate"].clone())
        .with_context(|| format!("{}: config.evaluate is not valid", path.display()))?;
    let planner: SearchMode = serde_json::from_value(config["plan"]["mode"].clone())
        .with_context(|| format!("{}: config.plan.mode is not valid", path.display()))?;
    Ok((evaluate.seed, evaluate.seed_role(), planner))
}

/// The distinct simulate seeds of `run`'s demonstrations, sorted.
fn demonstration_seeds(run: &RunDir) -> anyhow::Result<Vec<u64>> {
    let path = run.path(EPISODES.rel());
    if !path.exists() {
        return Ok(Vec::new());
    }
    let rows =
        read_rows::<EpisodeRow>(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut seeds: Vec<u64> = rows.iter().filter_map(|r| r.seed).collect();
    seeds.sort_unstable();
    seeds.dedup();
    Ok(seeds)
}

/// Records of one configuration and planner, one per demonstration set.
struct Group<'a> {
    label: &'a str,
    planner: SearchMode,
    records: Vec<&'a ResultRecord>,
}

impl Group<'_> {
    fn name(&self) -> String {
        format!("{}, {}", self.label, planner_name(self.planner))
    }
}

fn planner_name(mode: SearchMode) -> &'static str {
    match mode {
        SearchMode::BreadthFirst => "Algorithm 1",
        SearchMode::BestFirst => "best-first",
        SearchMode::Contingent => "contingent policy",
    }
}

/// The records grouped by (label, planner): labels in the order they first appear, and
/// within a label Algorithm 1 before best-first before the contingent planner.
fn groups(records: &[ResultRecord]) -> Vec<Group<'_>> {
    let mut out: Vec<Group> = Vec::new();
    for r in records {
        match out
            .iter_mut()
            .find(|g| g.label == r.label && g.planner == r.planner)
        {
            Some(g) => g.records.push(r),
            None => out.push(Group {
                label: &r.label,
                planner: r.planner,
                records: vec![r],
            }),
        }
    }
    let first_seen = |label: &str| records.iter().position(|r| r.label == label);
    let planner_order = |mode: SearchMode| SearchMode::ALL.iter().position(|m| *m == mode);
    out.sort_by_key(|g| (first_seen(g.label), planner_order(g.planner)));
    out
}

/// The Wilson 95 % interval of a rate pooled over every set's episodes.
fn pooled(rates: &[&Rates], rate: fn(&Rates) -> f64) -> String {
    let n: usize = rates.iter().map(|r| r.episodes).sum();
    if n == 0 {
        return String::new();
    }
    let hit: usize = rates.iter().map(|r| hits(rate(r), r.episodes)).sum();
    let [lo, hi] = wilson_95(hit, n);
    format!("[{lo:.1}, {hi:.1}]")
}

/// Each set's rates of `policy` under `condition` of `experiment`.
fn per_set<'a>(
    group: &Group<'a>,
    experiment: &str,
    policy: &str,
    condition: &str,
) -> Vec<&'a Rates> {
    group
        .records
        .iter()
        .filter_map(|r| r.rates(experiment, policy)?.get(condition))
        .collect()
}

/// The σ values of `scenario` in a group's dynamic experiment, sorted.
fn sigmas(group: &Group, scenario: &str) -> Vec<(f64, String)> {
    let mut out: Vec<(f64, String)> = group
        .records
        .iter()
        .filter_map(|r| r.rates("dynamic", Policy::Ours.name()))
        .flat_map(|m| m.keys())
        .filter_map(|c| Some((dynamic_condition_sigma(c, scenario)?, c.clone())))
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out.dedup_by(|a, b| a.1 == b.1);
    out
}

/// Per set, the mean over σ of `rate` for `policy` in `scenario` (the paper's Fig. 4
/// averages); None for a set without that scenario.
fn dynamic_average(
    group: &Group,
    scenario: &str,
    policy: &str,
    rate: fn(&Rates) -> f64,
) -> Vec<f64> {
    let sigmas = sigmas(group, scenario);
    group
        .records
        .iter()
        .filter_map(|r| {
            let m = r.rates("dynamic", policy)?;
            let values: Vec<f64> = sigmas
                .iter()
                .filter_map(|(_, c)| m.get(c).map(rate))
                .collect();
            (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
        })
        .collect()
}

fn values(rates: &[&Rates], rate: fn(&Rates) -> f64) -> Vec<f64> {
    rates.iter().map(|r| rate(r)).collect()
}

/// The first group with a baseline in `experiment` (the baseline does not learn, so
/// every configuration evaluated on the same seed has the same).
fn baseline_group<'a, 'b>(groups: &'b [Group<'a>], experiment: &str) -> Option<&'b Group<'a>> {
    groups.iter().find(|g| {
        g.records
            .iter()
            .any(|r| r.rates(experiment, Policy::Baseline.name()).is_some())
    })
}

/// What every table rests on: the seed, its role and the demonstration sets.
fn provenance(records: &[ResultRecord]) -> anyhow::Result<String> {
    let first = records.first().context("no records to report")?;
    for r in records {
        ensure!(
            r.evaluate_seed == first.evaluate_seed,
            "records of evaluation seeds {} and {} cannot share one table: compare results on one seed",
            first.evaluate_seed,
            r.evaluate_seed
        );
    }
    let mut seeds: Vec<u64> = records
        .iter()
        .flat_map(|r| r.demonstration_seeds.iter().copied())
        .collect();
    seeds.sort_unstable();
    seeds.dedup();
    let role = match first.seed_role {
        unbolt_params::SeedRole::Report => "the report seed: no setting was chosen on it",
        unbolt_params::SeedRole::Tuning => {
            "a tuning seed: settings were compared on it, so these figures may flatter them"
        }
    };
    let sets = if seeds.is_empty() {
        "demonstrations of unknown simulate seeds".to_owned()
    } else {
        format!(
            "demonstration sets of simulate {} {}",
            if seeds.len() == 1 { "seed" } else { "seeds" },
            seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    Ok(format!(
        "Evaluation seed {} ({role}); {sets}. A cell is the mean over the demonstration sets, with the lowest and highest set in parentheses. Rates in %.",
        first.evaluate_seed
    ))
}

/// A headline cell of `policy`'s dynamic averages in `scenario` (SSR / RSR), or "—".
fn dynamic_cell(g: &Group, scenario: ScenarioKind, policy: &str) -> String {
    let ssr = dynamic_average(g, scenario.name(), policy, |r| r.overall);
    let rsr = dynamic_average(g, scenario.name(), policy, |r| r.rigorous);
    if ssr.is_empty() {
        "—".to_owned()
    } else {
        format!("{} / {}", spread(&ssr), spread(&rsr))
    }
}

/// The headline row of a policy that never plans (the pre-programmed baseline, the
/// behaviour-cloning policy): no first-plan or first-policy figure.
fn unplanned_row(name: String, sets: usize, g: &Group, policy: &str) -> [String; 9] {
    let s = per_set(g, "static", policy, "summary");
    [
        name,
        sets.to_string(),
        "—".to_owned(),
        "—".to_owned(),
        spread(&values(&s, |r| r.overall)),
        spread(&values(&s, |r| r.rigorous)),
        spread(&values(&s, |r| r.strict_rigorous)),
        dynamic_cell(g, ScenarioKind::BoltShift, policy),
        dynamic_cell(g, ScenarioKind::Obstacle, policy),
    ]
}

/// The headline table: every configuration's static summary and dynamic averages, the
/// baseline's, and the paper's.
pub fn headline(records: &[ResultRecord]) -> anyhow::Result<String> {
    let groups = groups(records);
    let mut md = format!("{}\n\n", provenance(records)?);
    let mut table = MarkdownTable::new([
        "method",
        "sets",
        "first-plan SR",
        "first-policy SR",
        "overall SR",
        "RSR",
        "strict RSR",
        "bolt shift SSR / RSR",
        "obstacle SSR / RSR",
    ]);
    for g in &groups {
        let s = per_set(g, "static", Policy::Ours.name(), "summary");
        let first = spread(&values(&s, |r| r.first));
        let (first_plan, first_policy) = match g.planner {
            SearchMode::Contingent => ("—".to_owned(), first),
            SearchMode::BreadthFirst | SearchMode::BestFirst => (first, "—".to_owned()),
        };
        table.row([
            g.name(),
            g.records.len().to_string(),
            first_plan,
            first_policy,
            spread(&values(&s, |r| r.overall)),
            spread(&values(&s, |r| r.rigorous)),
            spread(&values(&s, |r| r.strict_rigorous)),
            dynamic_cell(g, ScenarioKind::BoltShift, Policy::Ours.name()),
            dynamic_cell(g, ScenarioKind::Obstacle, Policy::Ours.name()),
        ]);
    }
    // The behaviour-cloning policy, where a configuration's records ran it: it is
    // trained on each set's demonstrations, so each configuration has its own.
    let imitation = Policy::Imitation.name();
    let mut cloned = false;
    for g in groups.iter().filter(|g| {
        g.records
            .iter()
            .any(|r| r.rates("static", imitation).is_some())
    }) {
        let sets = per_set(g, "static", imitation, "summary").len();
        cloned = true;
        let name = format!("behaviour cloning on the demonstrations of {}", g.label);
        table.row(unplanned_row(name, sets, g, imitation));
    }
    if let Some(g) =
        baseline_group(&groups, "static").or_else(|| baseline_group(&groups, "dynamic"))
    {
        let name = "pre-programmed baseline".to_owned();
        table.row(unplanned_row(
            name,
            g.records.len(),
            g,
            Policy::Baseline.name(),
        ));
    }
    let paper_static = PAPER_STATIC
        .iter()
        .find(|p| p.0 == "summary")
        .context("the paper's summary row")?;
    let paper_cell = |scenario: ScenarioKind| {
        paper_dynamic(scenario.name()).map_or_else(|| "—".to_owned(), |(s, r)| format!("{s} / {r}"))
    };
    table.row([
        "the paper (its Gazebo cell, as reported)".to_owned(),
        "—".to_owned(),
        paper_static.1.to_string(),
        "—".to_owned(),
        paper_static.3.to_string(),
        "—".to_owned(),
        "—".to_owned(),
        paper_cell(ScenarioKind::BoltShift),
        paper_cell(ScenarioKind::Obstacle),
    ]);
    md.push_str(&table.render());
    md.push_str("\nFirst-plan SR: the goal reached by Algorithm 1's first plan, with no re-plan (the paper's first success). First-policy SR: the goal reached by the contingent planner's first policy, without building a new one; a whole policy tree counts as one plan, so it is not comparable with first-plan SR. RSR: no unnecessary primitive; strict RSR: no more primitives than the minimal sequence. Dynamic cells are averages over σ (SSR / RSR).");
    if cloned {
        md.push_str(" Behaviour cloning: a network trained on the same demonstrations to map the image and the primitive just run to the next primitive (`unbolt imitate`); it never plans, so it has no first-plan figure.");
    }
    md.push('\n');
    Ok(md)
}

/// The link from a page written at `page` (relative to the repository root, where
/// `report` runs; None for standard output) to docs/design.md.
pub fn design_link(page: Option<&Path>) -> String {
    let Some(parent) = page.and_then(Path::parent).filter(|p| p.is_relative()) else {
        return "docs/design.md".to_owned();
    };
    let depth = parent
        .components()
        .filter(|c| matches!(c, std::path::Component::Normal(_)))
        .count();
    if parent.starts_with("docs") {
        format!("{}design.md", "../".repeat(depth - 1))
    } else {
        format!("{}docs/design.md", "../".repeat(depth))
    }
}

/// The whole results page, its link to docs/design.md being `design`.
pub fn results_page(
    records: &[ResultRecord],
    command: &str,
    design: &str,
) -> anyhow::Result<String> {
    let groups = groups(records);
    let mut md = format!(
        "# Results\n\nGenerated by `{command}`; do not edit by hand. How each rate is defined: [design.md §5]({design}#5-planning-and-execution).\n\n## Summary\n\n{}",
        headline(records)?
    );
    md.push_str("\n## Static environment (paper Table 2)\n\nBrackets hold the Wilson 95 % interval of the episodes of all sets pooled.\n");
    for g in &groups {
        static_table(&mut md, g)?;
    }
    md.push_str("\n## Static environment, per demonstration set\n\nEach run's summary row with its own Wilson 95 % interval.\n\n");
    md.push_str(&per_set_table(&groups).render());
    md.push_str("\n## Dynamic environment (paper Fig. 4)\n");
    for g in &groups {
        dynamic_table(&mut md, g)?;
    }
    md.push_str("\n## Dynamic averages over σ\n\n");
    md.push_str(&dynamic_averages(&groups).render());
    for (g, curves) in curve_groups(&groups) {
        write!(
            md,
            "\n## Learning curve: {} against behaviour cloning\n\nFrom `unbolt evaluate learning-curve` in each set's run: at each count, ours and the clone learned from the first N demonstrations of the set and evaluated on the static and dynamic experiments. {CURVE_CELLS}\n\n![The learning curves]({LEARNING_CURVE_PNG})\n\n{}\n{}",
            g.name(),
            curve_table(&curves).render(),
            findings(&curves)
        )?;
    }
    Ok(md)
}

/// The plot of the first group's learning curve, beside the results page.
const LEARNING_CURVE_PNG: &str = "learning-curve.png";

/// The groups whose records have learning curves, with those curves.
fn curve_groups<'a, 'b>(groups: &'b [Group<'a>]) -> Vec<(&'b Group<'a>, Vec<&'a LearningCurve>)> {
    groups
        .iter()
        .filter_map(|g| {
            let curves: Vec<&LearningCurve> = g
                .records
                .iter()
                .filter_map(|r| r.learning_curve.as_ref())
                .collect();
            (!curves.is_empty()).then_some((g, curves))
        })
        .collect()
}

/// Each run's static summary row with its own interval.
fn per_set_table(groups: &[Group]) -> MarkdownTable {
    let mut per_set_table = MarkdownTable::new([
        "method",
        "simulate seed",
        "episodes",
        "first SR",
        "overall SR",
        "RSR",
        "strict RSR",
    ]);
    for g in groups {
        for r in &g.records {
            let Some(s) = r
                .rates("static", Policy::Ours.name())
                .and_then(|m| m.get("summary"))
            else {
                continue;
            };
            let seeds: Vec<String> = r.demonstration_seeds.iter().map(u64::to_string).collect();
            let (i, cell) = (&s.wilson_95, with_interval);
            per_set_table.row([
                g.name(),
                seeds.join(", "),
                s.episodes.to_string(),
                cell(s.first, i.first),
                cell(s.overall, i.overall),
                cell(s.rigorous, i.rigorous),
                cell(s.strict_rigorous, i.strict_rigorous),
            ]);
        }
    }
    per_set_table
}

/// Every configuration's dynamic rates averaged over σ, the baseline's and the paper's.
fn dynamic_averages(groups: &[Group]) -> MarkdownTable {
    let mut averages = MarkdownTable::new([
        "method",
        "bolt shift SSR",
        "RSR",
        "strict RSR",
        "obstacle SSR",
        "RSR",
        "strict RSR",
    ]);
    let average_row = |table: &mut MarkdownTable, name: &str, g: &Group, policy: &str| {
        let mut cells = vec![name.to_owned()];
        for (scenario, _) in SCENARIOS {
            let scenario = scenario.name();
            for rate in [
                (|r: &Rates| r.overall) as fn(&Rates) -> f64,
                |r| r.rigorous,
                |r| r.strict_rigorous,
            ] {
                cells.push(spread(&dynamic_average(g, scenario, policy, rate)));
            }
        }
        table.row(cells);
    };
    for g in groups.iter().filter(|g| {
        g.records
            .iter()
            .any(|r| r.experiments.contains_key("dynamic"))
    }) {
        average_row(&mut averages, &g.name(), g, Policy::Ours.name());
    }
    if let Some(g) = baseline_group(groups, "dynamic") {
        average_row(
            &mut averages,
            "pre-programmed baseline",
            g,
            Policy::Baseline.name(),
        );
    }
    let mut paper = vec!["the paper (as reported)".to_owned()];
    for (s, _) in SCENARIOS {
        let (ssr, rsr) = paper_dynamic(s.name()).map_or_else(
            || ("—".into(), "—".into()),
            |(ssr, rsr)| (ssr.to_string(), rsr.to_string()),
        );
        paper.extend([ssr, rsr, "—".to_owned()]);
    }
    averages.row(paper);
    averages
}

fn static_table(md: &mut String, g: &Group) -> anyhow::Result<()> {
    if per_set(g, "static", Policy::Ours.name(), "summary").is_empty() {
        return Ok(());
    }
    let (first_column, first_meaning) = g.planner.first_success_column();
    let first_meaning = first_meaning.map_or_else(String::new, |m| format!("{m}\n\n"));
    write!(md, "\n### {}\n\n{first_meaning}", g.name())?;
    let mut table = MarkdownTable::new([
        "type",
        "episodes per set",
        first_column,
        "rectified SR",
        "overall SR",
        "RSR",
        "strict RSR",
        "budget exhausted",
        "baseline SR",
        "paper first / rectified / overall",
    ]);
    for (t, pf, pr, po) in PAPER_STATIC {
        let s = per_set(g, "static", Policy::Ours.name(), t);
        let b = per_set(g, "static", Policy::Baseline.name(), t);
        let episodes: Vec<String> = s.iter().map(|r| r.episodes.to_string()).collect();
        table.row([
            (*t).to_owned(),
            episodes.join(", "),
            format!(
                "{} {}",
                spread(&values(&s, |r| r.first)),
                pooled(&s, |r| r.first)
            ),
            spread(&values(&s, |r| r.rectified)),
            format!(
                "{} {}",
                spread(&values(&s, |r| r.overall)),
                pooled(&s, |r| r.overall)
            ),
            spread(&values(&s, |r| r.rigorous)),
            spread(&values(&s, |r| r.strict_rigorous)),
            spread(&values(&s, |r| r.budget_exhausted)),
            spread(&values(&b, |r| r.overall)),
            format!("{pf} / {pr} / {po}"),
        ]);
    }
    md.push_str(&table.render());
    Ok(())
}

fn dynamic_table(md: &mut String, g: &Group) -> anyhow::Result<()> {
    let rows: Vec<(&str, f64, String)> = SCENARIOS
        .iter()
        .flat_map(|(s, name)| {
            sigmas(g, s.name())
                .into_iter()
                .map(move |(sigma, c)| (*name, sigma, c))
        })
        .collect();
    if rows.is_empty() {
        return Ok(());
    }
    write!(md, "\n### {}\n\n", g.name())?;
    let mut table = MarkdownTable::new([
        "scenario",
        "σ (mm)",
        "episodes per set",
        "ours SSR",
        "ours RSR",
        "ours strict RSR",
        "baseline SSR",
        "baseline RSR",
    ]);
    for (name, sigma, c) in rows {
        let s = per_set(g, "dynamic", Policy::Ours.name(), &c);
        let b = per_set(g, "dynamic", Policy::Baseline.name(), &c);
        let episodes: Vec<String> = s.iter().map(|r| r.episodes.to_string()).collect();
        table.row([
            name.to_owned(),
            sigma.to_string(),
            episodes.join(", "),
            spread(&values(&s, |r| r.overall)),
            spread(&values(&s, |r| r.rigorous)),
            spread(&values(&s, |r| r.strict_rigorous)),
            spread(&values(&b, |r| r.overall)),
            spread(&values(&b, |r| r.rigorous)),
        ]);
    }
    md.push_str(&table.render());
    Ok(())
}

/// `readme` with the text between its headline markers replaced by `table`.
pub fn with_headline(readme: &str, table: &str, path: &Path) -> anyhow::Result<String> {
    let (Some(begin), Some(end)) = (readme.find(HEADLINE_BEGIN), readme.find(HEADLINE_END)) else {
        bail!(
            "{}: has no `{HEADLINE_BEGIN}` … `{HEADLINE_END}` markers for the headline table",
            path.display()
        );
    };
    ensure!(
        begin < end,
        "{}: `{HEADLINE_END}` comes before `{HEADLINE_BEGIN}`",
        path.display()
    );
    let start = begin + HEADLINE_BEGIN.len();
    Ok(format!("{}\n{table}{}", &readme[..start], &readme[end..]))
}

/// What `report tables` writes: (path, new content) for each file asked for; with the
/// results page, the learning curve's plot beside it where a record has a curve.
pub fn outputs(
    records: &[ResultRecord],
    command: &str,
    out: Option<&Path>,
    readme: Option<&Path>,
) -> anyhow::Result<Vec<(PathBuf, Vec<u8>)>> {
    let mut files = Vec::new();
    if let Some(path) = out {
        let page = results_page(records, command, &design_link(Some(path)))?;
        files.push((path.to_path_buf(), page.into_bytes()));
        if let Some((_, curves)) = curve_groups(&groups(records)).first() {
            let png = unbolt_symbols::plot_curves("demonstrations", &curve_plot(curves))
                .map_err(|e| anyhow::anyhow!("drawing the learning curve: {e}"))?;
            files.push((path.with_file_name(LEARNING_CURVE_PNG), png));
        }
    }
    if let Some(path) = readme {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        files.push((
            path.to_path_buf(),
            with_headline(&text, &headline(records)?, path)?.into_bytes(),
        ));
    }
    Ok(files)
}

#[cfg(test)]
#[path = "report_tests.rs"]
mod tests;
