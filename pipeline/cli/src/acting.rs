//! The commands that act with the learned operators: plan, execute, evaluate.

use anyhow::Context;
use unbolt_agent::{EvalContext, Grounder, Policy, run_episode, run_evaluate};
use unbolt_run::RunDir;
use unbolt_schemas::{ImageRow, Table, for_each_batch};
use unbolt_sim::Simulator;
use unbolt_symbols::{PlanOutcome, plan as plan_search};

use crate::args::{ExecuteArgs, GlobalArgs, PlanArgs};
use crate::config::Config;
use crate::progress;
use crate::stages::UNBOLT_VERSION;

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

/// `unbolt plan`: grounds one image and prints the plan with each prediction.
pub fn plan(global: &GlobalArgs, config: &Config, args: &PlanArgs) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let grounder = Grounder::load(&run, device(config)?).with_context(|| {
        format!(
            "loading the operators and encoder of {}",
            run.root().display()
        )
    })?;
    let grounding = match (&args.image, &args.episode, args.step) {
        (Some(file), _, _) => {
            let img = image::open(file)
                .with_context(|| format!("reading image {}", file.display()))?
                .to_rgb8();
            grounder
                .ground_decoded(img)
                .with_context(|| format!("grounding {}", file.display()))?
        }
        (None, Some(episode), Some(step)) => {
            let images = run.path(ImageRow::PATH);
            let mut found = None;
            for_each_batch(&images, |b| -> anyhow::Result<()> {
                for r in ImageRow::from_batch(&b)? {
                    if &r.episode_id == episode && r.step == step {
                        found = Some(r);
                    }
                }
                Ok(())
            })
            .with_context(|| format!("reading {}", images.display()))?;
            let row = found.with_context(|| {
                format!(
                    "{} has no image for episode {episode} step {step}",
                    images.display()
                )
            })?;
            grounder.ground_prepared(&row.data)?
        }
        _ => anyhow::bail!("give --image FILE, or --episode E with --step T"),
    };
    let ops = grounder.operators();
    let space = ops.space();
    let names = ops.state_names().to_vec();
    let goal_symbol = config.execute.goal.symbol();
    let goal = space.one_hot(space.symbol(goal_symbol));
    let mats = ops.transitions();
    println!(
        "grounded: {}",
        top_states(
            &names,
            grounding.distribution.as_slice().unwrap_or_default()
        )
    );
    match plan_search(
        grounding.distribution.view(),
        goal.view(),
        &mats,
        space.bottom(),
        &config.plan,
    )? {
        PlanOutcome::Plan(p) => {
            println!(
                "plan to {goal_symbol} ({}; goal probability {:.3}; {} predictions computed):",
                if p.meets_goal {
                    "meets the goal test"
                } else {
                    "BELOW the goal threshold: act, observe, re-plan"
                },
                p.goal_probability,
                p.expanded
            );
            for (i, (a, s)) in p.actions.iter().zip(&p.predicted).enumerate() {
                println!(
                    "  {}. {a:<12} → {}",
                    i + 1,
                    top_states(&names, s.as_slice().unwrap_or_default())
                );
            }
        }
        PlanOutcome::NoPlan { expanded } => {
            println!("no plan: every prediction from this state leads to ⊥ ({expanded} computed)");
        }
    }
    Ok(())
}

/// `unbolt execute`: one closed-loop episode, its trace printed.
pub fn execute(global: &GlobalArgs, config: &Config, args: &ExecuteArgs) -> anyhow::Result<()> {
    let seed = config.evaluate.seed;
    let run = RunDir::new(&global.run_dir);
    let policy = if args.baseline {
        Policy::Baseline
    } else {
        Policy::Ours
    };
    let grounder = match policy {
        Policy::Ours => Some(Grounder::load(&run, device(config)?).with_context(|| {
            format!(
                "loading the operators and encoder of {}",
                run.root().display()
            )
        })?),
        Policy::Baseline => None,
    };
    let mut sim = Simulator::start(&config.sim, seed, args.index)?;
    let trace = run_episode(
        &mut sim,
        policy,
        grounder.as_ref().map(|g| g as &dyn unbolt_agent::Ground),
        &config.execute,
        &config.plan,
    )?;
    let names: Vec<String> = grounder
        .as_ref()
        .map(|g| g.operators().state_names().to_vec())
        .unwrap_or_default();
    println!(
        "{} ({}, goal {:?})",
        trace.episode_id,
        policy.name(),
        trace.goal
    );
    for s in &trace.steps {
        let dist = |v: &[f64]| {
            if names.is_empty() {
                String::from("-")
            } else {
                top_states(&names, v)
            }
        };
        println!(
            "  {:>2}. {:<12} observed {:<5} [{}]{}{}  truth: {:.2} mm{}{}",
            s.step,
            s.action.name(),
            s.observed,
            dist(&s.observed_distribution),
            s.kl_deviation
                .map_or(String::new(), |d| format!("  KL {d:.2}")),
            if s.replanned { "  RE-PLAN" } else { "" },
            s.truth.misalignment_mm,
            if s.truth.aligned {
                " aligned"
            } else {
                " misaligned"
            },
            if s.truth.blocked { ", blocked" } else { "" },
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
    println!(
        "  {}: {} primitives (minimal {}), {} re-plans; first {}, rectified {}, rigorous {}",
        if trace.success { "SUCCESS" } else { "FAILED" },
        trace.actions,
        trace.minimal_actions,
        trace.replans,
        trace.first_success,
        trace.rectified_success,
        trace.rigorous_success
    );
    if let Some(sink) = crate::view::sink(&args.sink, 9876, 9090) {
        let space = grounder
            .as_ref()
            .and_then(|g| crate::view::latent_space(&run, g));
        crate::view::trace(&trace, grounder.as_ref(), space.as_ref(), &sink)?;
    }
    if let Some(path) = &args.json {
        let json = serde_json::to_vec_pretty(&trace)?;
        unbolt_run::write_atomic(path, &json)
            .with_context(|| format!("writing the trace to {}", path.display()))?;
    }
    Ok(())
}

/// `unbolt evaluate <experiment>`: runs it (or finds it up to date) and prints its table.
pub fn evaluate(
    global: &GlobalArgs,
    config: &mut Config,
    experiment: unbolt_agent::Experiment,
    episodes: Option<usize>,
) -> anyhow::Result<()> {
    evaluate_traced(global, config, experiment, episodes, None)
}

/// The same, saving the Rerun traces of the first `trace.1` episodes of our policy into
/// the directory `trace.0` (the experiment then runs even when up to date).
pub fn evaluate_traced(
    global: &GlobalArgs,
    config: &mut Config,
    experiment: unbolt_agent::Experiment,
    episodes: Option<usize>,
    trace: Option<(&std::path::Path, usize)>,
) -> anyhow::Result<()> {
    if let Some(n) = episodes {
        match experiment {
            unbolt_agent::Experiment::Static => config.evaluate.static_episodes = n,
            unbolt_agent::Experiment::KSweep => config.evaluate.k_sweep_episodes = n,
            unbolt_agent::Experiment::Dynamic => config.evaluate.dynamic_episodes = n,
        }
    }
    let run = RunDir::new(&global.run_dir);
    let bar = progress::bar(global.quiet, &format!("evaluate {}", experiment.name()));
    if let Some((dir, _)) = trace {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let recorded = std::cell::Cell::new(0usize);
    // The latent-space view of the operators in use (one per k in the k sweep).
    let space: std::cell::RefCell<Option<(usize, Option<unbolt_viewer::LatentSpace>)>> =
        std::cell::RefCell::new(None);
    let hook = |t: &unbolt_agent::EpisodeTrace, g: &Grounder| -> Result<(), String> {
        let Some((dir, limit)) = trace else {
            return Ok(());
        };
        if recorded.get() >= limit {
            return Ok(());
        }
        recorded.set(recorded.get() + 1);
        let sink = unbolt_viewer::Sink::Save(dir.join(format!(
            "{}-k{}.rrd",
            t.episode_id,
            g.operators().space().k
        )));
        let k = g.operators().space().k;
        let mut cached = space.borrow_mut();
        if cached.as_ref().is_none_or(|(ck, _)| *ck != k) {
            *cached = Some((k, crate::view::latent_space(&run, g)));
        }
        let latent = cached.as_ref().and_then(|(_, s)| s.as_ref());
        crate::view::trace(t, Some(g), latent, &sink).map_err(|e| format!("{e:#}"))
    };
    let force = global.force || trace.is_some();
    let cx = EvalContext {
        run: &run,
        sim: &config.sim,
        eval: &config.evaluate,
        exec: &config.execute,
        planner: &config.plan,
        gmm: (&config.cluster.gmm, config.cluster.seed),
        device: device(config)?,
        on_trace: trace.map(|_| {
            &hook as &dyn Fn(&unbolt_agent::EpisodeTrace, &Grounder) -> Result<(), String>
        }),
    };
    let started = std::time::Instant::now();
    let (outcome, summary) = run_evaluate(&cx, experiment, force, UNBOLT_VERSION, &bar)
        .with_context(|| {
            format!(
                "evaluating {} in {}",
                experiment.name(),
                run.root().display()
            )
        })?;
    if !global.quiet {
        println!("{}", summary.markdown);
    }
    if let Some((dir, _)) = trace {
        tracing::info!("evaluate: {} traces in {}", recorded.get(), dir.display());
    }
    let dir = run.path("eval").join(experiment.name());
    tracing::info!(
        "evaluate {}: {} in {:.1} s; table, plot and episodes in {}",
        experiment.name(),
        match outcome {
            unbolt_run::Outcome::Ran(_) => "ran",
            unbolt_run::Outcome::Skipped(_) => "up to date (use --force to run it again)",
        },
        started.elapsed().as_secs_f64(),
        dir.display()
    );
    Ok(())
}

/// `unbolt evaluate ablation`: the static experiment with the configured loss and with a
/// plain β-VAE (α = 0) trained, embedded, clustered and turned into operators in
/// `<run-dir>/ablation-alpha0/` from a copy of this run's dataset and relations; both
/// tables side by side in `eval/ablation/summary.md`.
pub fn ablation(
    global: &GlobalArgs,
    config: &Config,
    episodes: Option<usize>,
) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let sub_dir = run.path("ablation-alpha0");
    for rel in ["dataset", "relations"] {
        let (from, to) = (run.path(rel), sub_dir.join(rel));
        anyhow::ensure!(
            from.exists(),
            "{} is missing: run `unbolt ingest` and `unbolt relate` first",
            from.display()
        );
        copy_tree(&from, &to)
            .with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
    }
    for stage in ["simulate", "ingest", "relate"] {
        let (from, to) = (
            run.manifest_path(stage),
            RunDir::new(&sub_dir).manifest_path(stage),
        );
        if from.exists() {
            std::fs::create_dir_all(to.parent().unwrap_or(&sub_dir))?;
            std::fs::copy(&from, &to).with_context(|| format!("copying {}", from.display()))?;
        }
    }
    let mut ours_config = config.clone();
    evaluate(
        global,
        &mut ours_config,
        unbolt_agent::Experiment::Static,
        episodes,
    )?;
    let mut plain = config.clone();
    plain.train.loss.alpha = 0.0;
    let sub = GlobalArgs {
        run_dir: sub_dir.clone(),
        ..global.clone()
    };
    crate::stages::train(&sub, &plain, false)?;
    crate::stages::embed(&sub, &plain)?;
    crate::stages::cluster(&sub, &plain)?;
    crate::stages::operators(&sub, &plain)?;
    evaluate(&sub, &mut plain, unbolt_agent::Experiment::Static, episodes)?;
    let read = |dir: &std::path::Path| -> anyhow::Result<serde_json::Value> {
        let path = dir.join("eval/static/summary.json");
        Ok(serde_json::from_slice(
            &std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?,
        )?)
    };
    let (a, b) = (read(run.root())?, read(&sub_dir)?);
    let mut md = format!(
        "# Ablation: the relation loss (α = {}) against a plain β-VAE (α = 0), static environment\n\n| type | episodes | ours first % | ours overall % | plain VAE first % | plain VAE overall % | plain VAE k |\n|---|---|---|---|---|---|---|\n",
        config.train.loss.alpha
    );
    let k_plain = RunDir::new(&sub_dir)
        .manifest("cluster")?
        .map_or(0, |m| m.summary["k"].as_u64().unwrap_or(0));
    for t in ["AI", "API", "AMI", "APMI", "summary"] {
        let (x, y) = (&a["rates"]["ours"][t], &b["rates"]["ours"][t]);
        md.push_str(&format!(
            "| {t} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {k_plain} |\n",
            x["episodes"],
            x["first"].as_f64().unwrap_or(0.0),
            x["overall"].as_f64().unwrap_or(0.0),
            y["first"].as_f64().unwrap_or(0.0),
            y["overall"].as_f64().unwrap_or(0.0)
        ));
    }
    let out = run.path("eval/ablation/summary.md");
    std::fs::create_dir_all(out.parent().unwrap_or(run.root()))?;
    unbolt_run::write_atomic(&out, md.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    if !global.quiet {
        println!("{md}");
    }
    tracing::info!("evaluate ablation: table in {}", out.display());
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
