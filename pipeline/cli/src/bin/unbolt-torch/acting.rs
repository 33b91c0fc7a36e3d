//! The commands that act with the learned operators: plan, execute, evaluate.

use std::cell::{Cell, RefCell};
use std::path::Path;

use anyhow::Context;
use unbolt_agent::{
    ABLATION, AblationParams, AblationStage, CompareParams, CompareStage, CurveParams,
    EpisodeTrace, EvalConfig, EvaluateStage, Experiment, Grounder, Imitator, LEARNING_CURVE,
    LearningCurveStage, Policy, compare_artifact, point_dir, run_episode, run_imitation_episode,
};
use unbolt_run::{Check, RunDir, layout};
use unbolt_schemas::{ImageRow, Table, for_each_batch};
use unbolt_sim::Simulator;
use unbolt_symbols::{PlanOutcome, plan as plan_search};

use unbolt::args::{EvaluateArgs, ExecuteArgs, ExperimentArg, GlobalArgs, PlanArgs};
use unbolt::config::Config;
use unbolt::exit::classified;
use unbolt::progress;
use unbolt::registry::Context as CommandContext;

fn device(config: &Config) -> anyhow::Result<tch::Device> {
    Ok(unbolt_learn::select_device(config.embed.device)?)
}

/// "c1 0.93, c0 0.05": the states holding most of a distribution.
fn top_states(names: &[String], s: &[f64]) -> String {
    let mut idx: Vec<usize> = (0..s.len()).collect();
    idx.sort_by(|a, b| s[*b].total_cmp(&s[*a]));
    idx.iter()
        .take(3)
        .filter(|i| s[**i] >= 0.01)
        .map(|i| format!("{} {:.2}", names[*i], s[*i]))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The learned operators and encoder of the run directory, one consistent version of
/// them even while a stage commits new ones.
pub fn load_grounder(run: &RunDir, config: &Config) -> anyhow::Result<Grounder> {
    let device = device(config)?;
    run.read_consistently(|| Grounder::load(run, device))
        .map(|g| g.with_views(config.execute.views))
        .map_err(|e| {
            unbolt::exit::classified(
                e,
                format!(
                    "loading the operators and encoder of {}",
                    run.root().display()
                ),
            )
        })
}

/// `unbolt plan`: grounds one image and prints the plan with each prediction.
pub fn plan(global: &GlobalArgs, config: &Config, args: &PlanArgs) -> anyhow::Result<()> {
    let planner = config
        .plan
        .checked()
        .map_err(|e| unbolt::exit::bad_config(e.into()))?;
    if let Some(path) = &args.json {
        unbolt::stages::check_output_file(path, "--json")?;
    }
    let run = RunDir::new(&global.run_dir);
    let grounder = load_grounder(&run, config)?;
    let grounding = ground_requested(&run, &grounder, args)?;
    let ops = grounder.operators();
    let space = ops.space();
    let names = &ops.display_names();
    let goal_symbol = config.execute.goal.symbol();
    let goal = space.one_hot(space.symbol(goal_symbol));
    let start = grounding.distribution.as_slice().unwrap_or_default();
    let f = grounding.familiarity;
    println!(
        "grounded: {} (log p(μ) {:.1}{})",
        top_states(names, start),
        f.log_likelihood,
        if f.unfamiliar {
            ": UNFAMILIAR, below the images the operators were learned from"
        } else {
            ""
        }
    );
    let outcome = plan_search(
        grounding.distribution.view(),
        goal.view(),
        &ops.transitions(),
        space.bottom(),
        &planner,
    )?;
    print_plan(&outcome, goal_symbol, names);
    if let Some(path) = &args.json {
        let json = serde_json::to_vec_pretty(&plan_json(&outcome, ops.state_names()))?;
        unbolt_run::write_atomic(path, &json)
            .with_context(|| format!("writing the plan to {}", path.display()))?;
    }
    Ok(())
}

/// Most decisions of a policy tree printed or written (a deeper tree is cut, marked).
const TREE_MAX_NODES: usize = 400;

/// The planner's answer as JSON: a sequence with its predictions, or a policy tree.
fn plan_json(outcome: &PlanOutcome, names: &[String]) -> serde_json::Value {
    let dist = |s: &ndarray::Array1<f64>| -> serde_json::Map<String, serde_json::Value> {
        names
            .iter()
            .zip(s.iter())
            .map(|(n, p)| (n.clone(), serde_json::json!(p)))
            .collect()
    };
    match outcome {
        PlanOutcome::Plan(p) => serde_json::json!({
            "kind": "sequence",
            "actions": p.actions,
            "predicted": p.predicted.iter().map(dist).collect::<Vec<_>>(),
            "meets_goal": p.meets_goal,
            "goal_probability": p.goal_probability,
            "expanded": p.expanded,
        }),
        PlanOutcome::Policy(policy) => {
            let mut v = serde_json::json!({ "kind": "policy" });
            v["policy"] = serde_json::json!(policy.tree(names, TREE_MAX_NODES));
            v
        }
        PlanOutcome::NoPlan { expanded } => {
            serde_json::json!({ "kind": "none", "expanded": expanded })
        }
    }
}

/// Grounds the image `unbolt plan` names: a file, or an image of the run's dataset.
fn ground_requested(
    run: &RunDir,
    grounder: &Grounder,
    args: &PlanArgs,
) -> anyhow::Result<unbolt_agent::Grounding> {
    match (&args.image, &args.episode, args.step) {
        (Some(file), _, _) => {
            let img = image::open(file)
                .with_context(|| format!("reading image {}", file.display()))?
                .to_rgb8();
            grounder
                .ground_decoded(img)
                .with_context(|| format!("grounding {}", file.display()))
        }
        (None, Some(episode), Some(step)) => {
            // The dataset's images are already prepared: as the model's were, or wrong.
            grounder.check_dataset(run)?;
            let row = dataset_image(run, episode, step)?;
            Ok(grounder.ground_prepared(&row.data)?)
        }
        _ => anyhow::bail!("give --image FILE, or --episode E with --step T"),
    }
}

/// The dataset's image of `episode` at `step`.
fn dataset_image(run: &RunDir, episode: &str, step: u32) -> anyhow::Result<ImageRow> {
    let images = run.path(ImageRow::PATH);
    let mut found = None;
    for_each_batch(&images, |b| -> anyhow::Result<()> {
        for r in ImageRow::from_batch(&b)? {
            if r.episode_id == episode && r.step == step {
                found = Some(r);
            }
        }
        Ok(())
    })
    .with_context(|| format!("reading {}", images.display()))?;
    found.with_context(|| {
        format!(
            "{} has no image for episode {episode} step {step}",
            images.display()
        )
    })
}

/// What a plan's goal test says, for the plan's headline.
fn goal_test(meets_goal: bool) -> &'static str {
    if meets_goal {
        "meets the goal test"
    } else {
        "BELOW the goal threshold: act, observe, re-plan"
    }
}

/// Prints a plan with the prediction after each of its primitives.
fn print_plan(outcome: &PlanOutcome, goal_symbol: impl std::fmt::Display, names: &[String]) {
    match outcome {
        PlanOutcome::Plan(p) => {
            println!(
                "plan to {goal_symbol} ({}; goal probability {:.3}; {} predictions computed):",
                goal_test(p.meets_goal),
                p.goal_probability,
                p.expanded
            );
            for (i, (a, s)) in p.actions.iter().zip(&p.predicted).enumerate() {
                println!(
                    "  {}. {a:<12} → {}",
                    i + 1,
                    top_states(names, s.as_slice().unwrap_or_default())
                );
            }
        }
        PlanOutcome::Policy(policy) => {
            println!(
                "policy to {goal_symbol} ({}; goal probability {:.3}; {:.2} primitives expected; {} predictions computed):",
                goal_test(policy.meets_goal),
                policy.goal_probability,
                policy.expected_primitives,
                policy.expanded
            );
            print!("{}", policy.tree(names, TREE_MAX_NODES).render());
        }
        PlanOutcome::NoPlan { expanded } => {
            println!("no plan: every prediction from this state leads to ⊥ ({expanded} computed)");
        }
    }
}

/// `unbolt execute`: one closed-loop episode, its trace printed.
pub fn execute(global: &GlobalArgs, config: &Config, args: &ExecuteArgs) -> anyhow::Result<()> {
    let bad_config = |e: anyhow::Error| unbolt::exit::bad_config(e);
    let exec = config.execute.checked().map_err(|e| bad_config(e.into()))?;
    let planner = config.plan.checked().map_err(|e| bad_config(e.into()))?;
    let sim_params = config
        .sim
        .clone()
        .checked()
        .map_err(|e| bad_config(e.into()))?;
    if let Some(path) = &args.json {
        unbolt::stages::check_output_file(path, "--json")?;
    }
    let run = RunDir::new(&global.run_dir);
    let policy = match (args.baseline, args.imitation) {
        (true, _) => Policy::Baseline,
        (_, true) => Policy::Imitation,
        _ => Policy::Ours,
    };
    let grounder = match policy {
        Policy::Ours => Some(load_grounder(&run, config)?),
        Policy::Baseline | Policy::Imitation => None,
    };
    let mut sim = Simulator::start(&sim_params, config.evaluate.seed, args.index)
        .map_err(|e| unbolt::exit::classified(e, "starting the simulated cell"))?;
    let trace = if policy == Policy::Imitation {
        let imitator = Imitator::load(&run, device(config)?)
            .map_err(|e| classified(e, "loading the behaviour-cloning policy"))?;
        run_imitation_episode(&mut sim, &imitator, &exec)?
    } else {
        run_episode(
            &mut sim,
            policy,
            grounder.as_ref().map(|g| g as &dyn unbolt_agent::Ground),
            &exec,
            &planner,
        )?
    };
    let names = grounder
        .as_ref()
        .map(|g| g.operators().display_names())
        .unwrap_or_default();
    print_trace(&trace, policy, &names);
    if let Some(sink) = unbolt::view::sink(&args.sink, 9876, 9090) {
        let space = grounder
            .as_ref()
            .and_then(|g| crate::traces::latent_space(&run, g));
        crate::traces::trace(&trace, grounder.as_ref(), space.as_ref(), &sink)?;
    }
    if let Some(path) = &args.json {
        let json = serde_json::to_vec_pretty(&trace)?;
        unbolt_run::write_atomic(path, &json)
            .with_context(|| format!("writing the trace to {}", path.display()))?;
    }
    Ok(())
}

/// One step of a trace: the primitive, what was observed and believed, the truth, and
/// the plan in force.
fn print_step(s: &unbolt_agent::StepRecord, names: &[String]) {
    let dist = |v: &[f64]| {
        if names.is_empty() {
            String::from("-")
        } else {
            top_states(names, v)
        }
    };
    let believed = |s: &unbolt_agent::StepRecord| {
        let doubt = s
            .doubted
            .and_then(|j| names.get(j))
            .map_or(String::new(), |d| format!("  DOUBT {d}"));
        let taken_as = match &s.believed_distribution {
            Some(b) => format!("{doubt}  taken as [{}]", dist(b)),
            None => doubt,
        };
        let taken = s
            .believed_distribution
            .as_ref()
            .unwrap_or(&s.observed_distribution);
        // The filter's posterior, where it moved the belief off what was observed.
        match &s.belief {
            Some(b) if b.posterior != *taken => {
                format!("{taken_as}  belief [{}]", dist(&b.posterior))
            }
            _ => taken_as,
        }
    };
    println!(
        "  {:>2}. {:<12} observed {:<5} [{}]{}{}{}{}{}{}{}",
        s.step,
        s.action.name(),
        s.observed,
        dist(&s.observed_distribution),
        s.familiarity
            .filter(|f| f.unfamiliar)
            .map_or(String::new(), |f| format!(
                "  UNFAMILIAR (log p {:.1})",
                f.log_likelihood
            )),
        s.kl_deviation
            .map_or(String::new(), |d| format!("  KL {d:.2}")),
        s.branch
            .and_then(|j| names.get(j))
            .map_or(String::new(), |b| format!("  branch {b}")),
        believed(s),
        if s.replanned { "  RE-PLAN" } else { "" },
        s.truth.map_or(String::new(), |t| format!(
            "  truth: {:.2} mm {}{}",
            t.misalignment_mm,
            if t.aligned { "aligned" } else { "misaligned" },
            if t.blocked { ", blocked" } else { "" }
        )),
        if s.necessary == Some(false) {
            "  (unnecessary)"
        } else {
            ""
        },
    );
    if !s.plan.is_empty() {
        let plan: Vec<&str> = s.plan.iter().map(|p| p.name()).collect();
        println!(
            "      plan: {}{}",
            plan.join(" → "),
            if s.plan_meets_goal {
                String::new()
            } else {
                format!(" (below threshold, goal p {:.2})", s.plan_goal_probability)
            }
        );
    }
}

/// Prints an episode's trace: per step the primitive, what was observed and believed,
/// the truth, and the plan in force; then the outcome.
fn print_trace(trace: &EpisodeTrace, policy: Policy, names: &[String]) {
    println!(
        "{} ({}, goal {:?})",
        trace.episode_id,
        policy.name(),
        trace.goal
    );
    for s in &trace.steps {
        print_step(s, names);
    }
    println!(
        "  {}: {} primitives (minimal {}, {} unnecessary), {} re-plans; first {}, rectified {}, rigorous {}, strict rigorous {}{}",
        if trace.success { "SUCCESS" } else { "FAILED" },
        trace.actions,
        trace.minimal_actions,
        trace.unnecessary_actions,
        trace.replans,
        trace.first_success,
        trace.rectified_success,
        trace.rigorous_success,
        trace.strict_rigorous_success,
        if trace.budget_exhausted {
            "; step budget exhausted"
        } else {
            ""
        }
    );
}

/// The config field of an experiment's episode count (what `evaluate --episodes` sets).
fn episodes_of(config: &mut Config, experiment: Experiment) -> &mut usize {
    let e = &mut config.evaluate;
    match experiment {
        Experiment::Static => &mut e.static_episodes,
        Experiment::KSweep => &mut e.k_sweep_episodes,
        Experiment::Dynamic => &mut e.dynamic_episodes,
    }
}

/// `unbolt evaluate`: its flags checked and applied, then the experiment (and the
/// comparison), or the ablation.
pub fn evaluate_command(cx: &CommandContext<'_>, args: &EvaluateArgs) -> anyhow::Result<()> {
    if args.experiment == ExperimentArg::LearningCurve {
        if args.episodes.is_some() || args.trace.is_some() || args.compare.is_some() {
            return Err(unbolt::exit::bad_config(anyhow::anyhow!(
                "--episodes, --trace and --compare are for one experiment: the learning curve runs static and dynamic at each point with evaluate.static_episodes and evaluate.dynamic_episodes (--set)"
            )));
        }
        return learning_curve(cx, args.shards.sharding());
    }
    let experiment = match args.experiment {
        ExperimentArg::Static | ExperimentArg::Ablation => Experiment::Static,
        ExperimentArg::LearningCurve => unreachable!("the learning curve returned above"),
        ExperimentArg::KSweep => Experiment::KSweep,
        ExperimentArg::Dynamic => Experiment::Dynamic,
    };
    let mut config = cx.config.clone();
    if let Some(n) = args.episodes {
        *episodes_of(&mut config, experiment) = n;
    }
    let sharding = args.shards.sharding();
    if sharding.is_some() && (args.experiment == ExperimentArg::Ablation || args.compare.is_some())
    {
        return Err(unbolt::exit::bad_config(anyhow::anyhow!(
            "--shard and --gather split static, k-sweep and dynamic; the ablation and --compare run whole"
        )));
    }
    if args.shards.gather.is_some() && args.trace.is_some() {
        return Err(unbolt::exit::bad_config(anyhow::anyhow!(
            "--gather runs no episode, so it has no trace to save: give --trace to the shards (each saves its own first episodes) or to a whole run"
        )));
    }
    if args.experiment == ExperimentArg::Ablation {
        return ablation(&cx.step(cx.global, &config));
    }
    let trace = args.trace.as_deref().map(|dir| (dir, args.trace_episodes));
    evaluate(cx.global, &config, experiment, trace, sharding)?;
    if let Some(other) = &args.compare {
        compare(cx.global, experiment, other)?;
    }
    Ok(())
}

/// `unbolt evaluate <experiment>`: runs it (or finds it up to date) and prints its table;
/// with `trace` = (dir, n) it also saves the Rerun traces of our first n episodes into
/// dir (and then runs even when up to date); `sharding` runs one shard of it or gathers
/// the shards.
pub fn evaluate(
    global: &GlobalArgs,
    config: &Config,
    experiment: Experiment,
    trace: Option<(&Path, usize)>,
    sharding: Option<unbolt_run::Sharding>,
) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let bar = progress::bar(global.quiet, &format!("evaluate {}", experiment.name()));
    if let Some((dir, _)) = trace {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let recorder = TraceRecorder::new(&run, trace);
    let hook = |t: &EpisodeTrace, g: &Grounder| recorder.record(t, g);
    let params = EvalConfig {
        experiment,
        evaluate: config.evaluate.clone(),
        execute: config.execute,
        plan: config.plan,
        sim: config.sim.clone(),
        gmm: config.cluster.gmm,
        seed: config.cluster.seed,
    };
    let jobs = global.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let mut stage = EvaluateStage::new(&run, params, device(config)?, &bar)
        .with_jobs(jobs)
        .sharded(sharding);
    if trace.is_some() {
        stage = stage.with_trace(&hook);
    }
    let forced = GlobalArgs {
        force: global.force || trace.is_some(),
        ..global.clone()
    };
    let started = std::time::Instant::now();
    let done = unbolt::stages::run(&forced, &stage)?;
    bar.finish_and_clear();
    if !global.quiet {
        println!("{}", done.summary.markdown);
    }
    if let Some((dir, _)) = trace {
        tracing::info!("evaluate: {} traces in {}", recorder.count(), dir.display());
    }
    tracing::info!(
        "evaluate {}: {} in {:.1} s; table, plot and episodes in {}",
        experiment.name(),
        if done.ran {
            "ran"
        } else {
            "up to date (use --force to run it again)"
        },
        started.elapsed().as_secs_f64(),
        unbolt::stages::written_to(global, &stage, layout::EVAL.join(experiment.name())).display()
    );
    Ok(())
}

/// `unbolt evaluate <experiment> --compare OTHER`: this run's result minus OTHER's (a
/// run directory, or a summary.json), printed and written to
/// `eval/<experiment>-compare/compare.md` by the comparison's stage.
pub fn compare(global: &GlobalArgs, experiment: Experiment, other: &Path) -> anyhow::Result<()> {
    let params = CompareParams {
        experiment,
        other: std::path::absolute(other)
            .with_context(|| format!("resolving {}", other.display()))?,
        names: (
            global.run_dir.display().to_string(),
            other.display().to_string(),
        ),
    };
    let stage = CompareStage::new(params);
    let done = unbolt::stages::run(global, &stage)?;
    publish(
        global,
        &done.summary.markdown,
        "evaluate: comparison",
        &unbolt::stages::written_to(global, &stage, compare_artifact(experiment).path),
    );
    Ok(())
}

/// Prints a stage's Markdown table unless quiet, and says where it is.
fn publish(global: &GlobalArgs, md: &str, what: &str, dir: &Path) {
    if !global.quiet {
        println!("{md}");
    }
    tracing::info!("{what} in {}", dir.display());
}

/// Saves the Rerun traces of the first episodes of our policy, with the latent-space
/// view of the operators in use (one per k in the k sweep).
struct TraceRecorder<'a> {
    run: &'a RunDir,
    trace: Option<(&'a Path, usize)>,
    recorded: Cell<usize>,
    space: RefCell<Option<(usize, Option<unbolt_viewer::LatentSpace>)>>,
}

impl<'a> TraceRecorder<'a> {
    fn new(run: &'a RunDir, trace: Option<(&'a Path, usize)>) -> Self {
        Self {
            run,
            trace,
            recorded: Cell::new(0),
            space: RefCell::new(None),
        }
    }

    fn count(&self) -> usize {
        self.recorded.get()
    }

    fn record(&self, t: &EpisodeTrace, g: &Grounder) -> Result<(), String> {
        let Some((dir, limit)) = self.trace else {
            return Ok(());
        };
        if self.recorded.get() >= limit {
            return Ok(());
        }
        self.recorded.set(self.recorded.get() + 1);
        let k = g.operators().space().k;
        let sink = unbolt_viewer::Sink::Save(dir.join(format!("{}-k{k}.rrd", t.episode_id)));
        let mut cached = self.space.borrow_mut();
        if cached.as_ref().is_none_or(|(ck, _)| *ck != k) {
            *cached = Some((k, crate::traces::latent_space(self.run, g)));
        }
        let latent = cached.as_ref().and_then(|(_, s)| s.as_ref());
        crate::traces::trace(t, Some(g), latent, &sink).map_err(|e| format!("{e:#}"))
    }
}

/// `unbolt evaluate ablation`: the static experiment with the configured loss and with a
/// plain β-VAE (α = 0) trained, embedded, clustered and turned into operators in
/// `<run-dir>/ablation-alpha0/` from a copy of this run's dataset and relations; both
/// tables side by side in `eval/ablation/summary.md`.
fn ablation(cx: &CommandContext<'_>) -> anyhow::Result<()> {
    let (global, config) = (cx.global, cx.config);
    let run = RunDir::new(&global.run_dir);
    // It writes beside the stages (the copy, the table): one writer for all of it.
    let _lock = run
        .lock("evaluate ablation")
        .map_err(|e| classified(e, format!("locking {}", run.root().display())))?;
    let sub_dir = run.path("ablation-alpha0");
    copy_dataset(&run, &sub_dir)?;
    evaluate(global, config, Experiment::Static, None, None)?;
    let mut plain = config.clone();
    plain.train.loss.alpha = 0.0;
    let sub = GlobalArgs {
        run_dir: sub_dir.clone(),
        ..global.clone()
    };
    cx.step(&sub, &plain)
        .run_chain(&unbolt::registry::learn_and_evaluate_chain())?;
    let stage = AblationStage::new(AblationParams {
        alpha: config.train.loss.alpha,
        plain_run: sub_dir,
    });
    let done = unbolt::stages::run(global, &stage)?;
    publish(
        global,
        &done.summary.markdown,
        "evaluate ablation: table",
        &unbolt::stages::written_to(global, &stage, ABLATION.path),
    );
    Ok(())
}

/// `unbolt evaluate learning-curve`: each point of `learning_curve.demonstrations` (this
/// shard's, with --shard) taken through [`unbolt::registry::learning_curve_chain`] in
/// its own run directory, then (unless a shard) the curve's table and plot. The point
/// whose count is this run's own starts from hard links to this run's stages, so what
/// the run learned is not learned again.
fn learning_curve(
    cx: &CommandContext<'_>,
    sharding: Option<unbolt_run::Sharding>,
) -> anyhow::Result<()> {
    let (global, config) = (cx.global, cx.config);
    config
        .learning_curve
        .check()
        .map_err(|e| unbolt::exit::bad_config(e.into()))?;
    let run = RunDir::new(&global.run_dir);
    let counts = &config.learning_curve.demonstrations;
    let mine: Vec<u64> = match sharding {
        None => counts.clone(),
        Some(unbolt_run::Sharding::Gather { .. }) => Vec::new(),
        Some(unbolt_run::Sharding::Part(shard)) => counts
            .iter()
            .enumerate()
            .filter(|(i, _)| *i as u32 % shard.count == shard.index)
            .map(|(_, n)| *n)
            .collect(),
    };
    for (i, n) in mine.iter().enumerate() {
        tracing::info!(
            "learning curve: {n} demonstrations (point {} of {})",
            i + 1,
            mine.len()
        );
        let dir = run.path(point_dir(*n));
        if *n == config.simulate.episodes && !dir.exists() {
            link_stages(&run, &dir)?;
        }
        let mut point = config.clone();
        let (training, own) = (config.learning_curve.training, config.simulate.episodes);
        point.simulate.episodes = *n;
        point.train.epochs = training.epochs(config.train.epochs, *n, own);
        point.imitate.epochs = training.epochs(config.imitate.epochs, *n, own);
        point.evaluate.imitation = true;
        let sub = GlobalArgs {
            run_dir: dir,
            ..global.clone()
        };
        cx.step(&sub, &point)
            .run_chain(&unbolt::registry::learning_curve_chain())
            .with_context(|| format!("the learning curve's point of {n} demonstrations"))?;
    }
    if matches!(sharding, Some(unbolt_run::Sharding::Part(_))) {
        tracing::info!(
            "learning curve: this shard's points are done; `evaluate learning-curve --gather N` makes the table"
        );
        return Ok(());
    }
    let stage = LearningCurveStage::new(CurveParams {
        demonstrations: counts.clone(),
        root: run.root().to_path_buf(),
    });
    let done = unbolt::stages::run(global, &stage)?;
    publish(
        global,
        &done.summary.markdown,
        "evaluate learning-curve: table, plot and summary.json",
        &unbolt::stages::written_to(global, &stage, LEARNING_CURVE.path),
    );
    Ok(())
}

/// Starts the run directory `to` from hard links to `run`'s stages before evaluate
/// (their outputs and manifests; copies where a link cannot be made). Stages replace
/// their outputs by renaming, so what runs in `to` never changes `run`'s files; a stage
/// whose config differs from the one that made the link runs again.
fn link_stages(run: &RunDir, to: &Path) -> anyhow::Result<()> {
    let _lock = run
        .lock("evaluate learning-curve")
        .map_err(|e| classified(e, format!("locking {}", run.root().display())))?;
    let staging = to.with_extension("linking");
    if staging.exists() {
        std::fs::remove_dir_all(&staging)
            .with_context(|| format!("removing {}", staging.display()))?;
    }
    let skipped = [
        "eval",
        "learning-curve",
        "ablation-alpha0",
        "shards",
        "manifests",
    ];
    for entry in std::fs::read_dir(run.root())
        .with_context(|| format!("reading {}", run.root().display()))?
    {
        let entry = entry?;
        let name = entry.file_name();
        let name_text = name.to_string_lossy();
        if name_text.starts_with('.') || skipped.contains(&name_text.as_ref()) {
            continue;
        }
        link_tree(&entry.path(), &staging.join(&name)).with_context(|| {
            format!(
                "linking {} into {}",
                entry.path().display(),
                staging.display()
            )
        })?;
    }
    let manifests = run.manifest_path(layout::stage::SIMULATE);
    if let Some(dir) = manifests.parent().filter(|d| d.is_dir()) {
        let into = staging.join(dir.strip_prefix(run.root()).unwrap_or(dir));
        std::fs::create_dir_all(&into).with_context(|| format!("creating {}", into.display()))?;
        for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
            let entry = entry?;
            if !entry
                .file_name()
                .to_string_lossy()
                .starts_with(layout::stage::EVALUATE)
            {
                link_tree(&entry.path(), &into.join(entry.file_name()))?;
            }
        }
    }
    std::fs::rename(&staging, to)
        .with_context(|| format!("moving {} to {}", staging.display(), to.display()))?;
    tracing::info!(
        "learning curve: {} starts from this run's stages (hard links)",
        to.display()
    );
    Ok(())
}

/// Hard-links the files of a tree (or one file) from `from` to `to`, copying where a
/// link cannot be made (another file system).
fn link_tree(from: &Path, to: &Path) -> std::io::Result<()> {
    if from.is_dir() {
        std::fs::create_dir_all(to)?;
        for entry in std::fs::read_dir(from)? {
            let entry = entry?;
            link_tree(&entry.path(), &to.join(entry.file_name()))?;
        }
        return Ok(());
    }
    if let Some(parent) = to.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::hard_link(from, to).or_else(|_| std::fs::copy(from, to).map(|_| ()))
}

/// Copies this run's dataset, relations and their manifests into `sub_dir`.
fn copy_dataset(run: &RunDir, sub_dir: &Path) -> anyhow::Result<()> {
    for artifact in [layout::DATASET, layout::RELATIONS] {
        let (from, to) = (run.path(artifact.path), sub_dir.join(artifact.path));
        anyhow::ensure!(
            from.exists(),
            "{} is missing: run `unbolt {}` first",
            from.display(),
            artifact.made_by
        );
        copy_tree(&from, &to)
            .with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
    }
    let sub = RunDir::new(sub_dir);
    for stage in [
        layout::stage::SIMULATE,
        layout::stage::INGEST,
        layout::stage::RELATE,
    ] {
        let (from, to) = (run.manifest_path(stage), sub.manifest_path(stage));
        if from.exists() {
            let parent = to.parent().unwrap_or(sub_dir);
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))?;
            std::fs::copy(&from, &to).with_context(|| format!("copying {}", from.display()))?;
        }
    }
    Ok(())
}

/// Copies a directory tree (files only), replacing what is there.
fn copy_tree(from: &std::path::Path, to: &std::path::Path) -> std::io::Result<()> {
    if to.exists() {
        std::fs::remove_dir_all(to)?;
    }
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let target = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            copy_tree(&entry.path(), &target)?;
        } else {
            std::fs::copy(entry.path(), target)?;
        }
    }
    Ok(())
}
