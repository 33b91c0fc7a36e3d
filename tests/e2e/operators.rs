//! `unbolt cluster` and `unbolt operators` on tiny data: the sweep table and plot, the
//! GMM and PSG, the operators file's layout and invariants, bad config, and an encoder
//! that no longer matches the latents.

use std::path::Path;

use predicates::prelude::*;

use crate::support::{read_rrd, read_rrd_on, unbolt_in};

const CONFIG: &str = "[train]\nepochs = 1\nbatch_size = 4\npairs_per_epoch = 8\nvalidation_fraction = 0.3\n[train.arch]\ninput_px = 64\nheader_channels = 4\nencoder_modules = 3\nencoder_downsamplings = 3\npool_kernel_px = 2\nlatent_dim = 4\ncbam_reduction = 4\n[cluster]\nk_min = 2\nk_max = 4\n[cluster.gmm]\nreg_covariance = 0.01\n";

/// A run directory through simulate, ingest, relate, train (one tiny epoch) and embed.
fn embedded() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("unbolt.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let run = dir.path().join("run");
    unbolt_in(&run)
        .args(["-q", "simulate", "--episodes", "30"])
        .assert()
        .success();
    for stage in ["ingest", "relate", "train", "embed"] {
        unbolt_in(&run)
            .arg("--config")
            .arg(&config)
            .args(["-q", stage])
            .assert()
            .success();
    }
    (dir, run, config)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn stage(run: &Path, config: &Path, args: &[&str]) -> assert_cmd::assert::Assert {
    unbolt_in(run)
        .arg("--config")
        .arg(config)
        .args(args)
        .assert()
}

/// `--rule distinguishable-classes` (the default) on the same latents: the states are the
/// discovery's, recorded with their classes and a fitted temperature, and the operators
/// learned from them have as many states; then back to the paper's rule.
fn states_by_discovery(run: &Path, config: &Path) {
    let set = ["--set", "cluster.discovery.min_class_images=3"];
    let mut args = vec!["cluster", "--rule", "distinguishable-classes"];
    args.extend(set);
    stage(run, config, &args).success().stderr(
        predicate::str::contains("state discovery:")
            .and(predicate::str::contains("← chosen").not()),
    );
    let summary = &json(&run.join("manifests/cluster.json"))["summary"];
    assert_eq!(summary["chosen_by"], "distinguishable-classes");
    let gmm = json(&run.join("clusters/gmm.json"));
    let states = gmm["discovery"]["states"].as_array().unwrap();
    let k = gmm["k"].as_u64().unwrap() as usize;
    assert_eq!(states.len(), k);
    // Every image's class (its action suffix, e.g. "ID", "MID") is in one state at most.
    let classes: Vec<&str> = states
        .iter()
        .flat_map(|s| s.as_array().unwrap().iter().map(|c| c.as_str().unwrap()))
        .collect();
    assert!(classes.contains(&"ID"), "{classes:?}");
    let unique: std::collections::HashSet<_> = classes.iter().collect();
    assert_eq!(unique.len(), classes.len());
    let t = gmm["gmm"]["temperature"].as_f64().unwrap();
    // The mixture divides by the temperature the discovery fitted on held-out
    // demonstrations (1 when it could hold none out), and the summary reports that one.
    let discovery = &gmm["discovery"];
    assert_eq!(discovery["temperature"].as_f64(), Some(t), "{discovery}");
    assert_eq!(summary["psg_temperature"].as_f64(), Some(t));
    if discovery["heldout"].is_null() {
        assert_eq!(t, 1.0, "{discovery}");
    }
    stage(run, config, &["operators"]).success();
    let ops = json(&run.join("operators/operators.json"));
    assert_eq!(ops["states"].as_array().unwrap().len(), k + 4);
    assert_eq!(ops["config"]["cluster"]["rule"], "distinguishable-classes");
    assert_eq!(ops["config"]["states_chosen_by"], "distinguishable-classes");
    stage(run, config, &["cluster", "--rule", "incorrect-sequences"]).success();
    stage(run, config, &["operators"]).success();
    let gmm = json(&run.join("clusters/gmm.json"));
    // (On this tiny data the paper's rule may fall back to the lowest rate.)
    assert_ne!(gmm["chosen_by"], "distinguishable-classes");
    assert_eq!(gmm["gmm"]["temperature"].as_f64(), Some(1.0));
}

#[test]
fn cluster_and_operators_write_checked_artifacts() {
    let (_dir, run, config) = embedded();
    // The paper's rule: a k from the sweep (the default, the discovery, is checked by
    // `states_by_discovery` below).
    stage(&run, &config, &["cluster", "--rule", "incorrect-sequences"])
        .success()
        .stderr(predicate::str::contains("k = ").and(predicate::str::contains("← chosen")));
    for file in [
        "sweep.parquet",
        "labels.parquet",
        "psg.parquet",
        "gmm.json",
        "sweep.png",
    ] {
        assert!(run.join("clusters").join(file).exists(), "{file}");
    }
    let summary = &json(&run.join("manifests/cluster.json"))["summary"];
    let sweep = summary["sweep"].as_array().unwrap();
    assert_eq!(sweep.len(), 3, "k = 2, 3, 4");
    let k = summary["k"].as_u64().unwrap() as usize;
    // The paper's rule: the smallest k whose incorrect-sequence rate is at most the
    // threshold (0.2), else the k with the lowest rate, smallest first.
    let rows: Vec<(usize, f64)> = sweep
        .iter()
        .map(|r| {
            (
                r["k"].as_u64().unwrap() as usize,
                r["incorrect_rate"].as_f64().unwrap(),
            )
        })
        .collect();
    let expected = rows
        .iter()
        .filter(|(_, rate)| *rate <= 0.2)
        .map(|(k, _)| *k)
        .min()
        .unwrap_or_else(|| {
            rows.iter()
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                .unwrap()
                .0
        });
    assert_eq!(k, expected, "{rows:?}");

    stage(&run, &config, &["operators"])
        .success()
        .stderr(predicate::str::contains("operators.json"));
    let ops = json(&run.join("operators/operators.json"));
    assert_eq!(ops["k"].as_u64().unwrap() as usize, k);
    let states = ops["states"].as_array().unwrap();
    assert_eq!(states.len(), k + 4);
    assert_eq!(states.last().unwrap(), "⊥");
    assert_eq!(ops["operators"].as_array().unwrap().len(), 5);
    assert_eq!(
        ops["encoder"]["hash"],
        json(&run.join("manifests/embed.json"))["summary"]["model_hash"]
    );
    let s2 = k + 2;
    for primitive in ["Approach", "Mate", "Push", "Insert", "Disassemble"] {
        let p = ops["actions"][primitive]["P"].as_array().unwrap();
        assert_eq!(p.len(), k + 4);
        for row in p {
            let sum: f64 = row
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .sum();
            assert!((sum - 1.0).abs() < 1e-9, "{primitive}: row sums to {sum}");
        }
        // Nothing was ever done after the bolt came out: s2 goes to ⊥ under every action.
        assert_eq!(p[s2][k + 3].as_f64().unwrap(), 1.0, "{primitive}");
        assert!(run.join(format!("operators/P-{primitive}.png")).exists());
    }
    // Approach was only ever demonstrated from s0, and it always led to an image.
    let approach = ops["actions"]["Approach"]["P"].as_array().unwrap();
    let from_s0: f64 = approach[k].as_array().unwrap()[..k]
        .iter()
        .map(|v| v.as_f64().unwrap())
        .sum();
    assert!((from_s0 - 1.0).abs() < 1e-9);
    // Insert from s1 was never demonstrated either.
    assert_eq!(
        ops["actions"]["Insert"]["P"][k + 1][k + 3]
            .as_f64()
            .unwrap(),
        1.0
    );
    states_by_discovery(&run, &config);

    // Acting with them: one episode, one plan from a dataset image, a small evaluation.
    stage(&run, &config, &["execute", "--type", "AMI", "--json"])
        .failure()
        .stderr(predicate::str::contains("--json"));
    // One AMI episode of seed 5, its trace written to `path`, with `flags` before it.
    let ami_trace = |flags: &[&str], path: &Path| {
        let mut args = flags.to_vec();
        args.extend(["execute", "--type", "AMI", "--seed", "5", "--json"]);
        args.push(path.to_str().unwrap());
        stage(&run, &config, &args)
    };
    let trace_path = run.join("trace.json");
    ami_trace(&[], &trace_path).success().stdout(
        predicate::str::contains("1. Approach")
            .and(predicate::str::contains("primitives (minimal")),
    );
    let trace = json(&trace_path);
    assert_eq!(trace["steps"][0]["action"], "Approach");
    // The image after Approach was grounded with its familiarity.
    let familiarity = &trace["steps"][0]["familiarity"];
    assert!(familiarity["log_likelihood"].as_f64().unwrap().is_finite());
    assert!(familiarity["unfamiliar"].is_boolean());
    // The episode's counts are those of its steps: images flagged unfamiliar, steps at
    // which a state came to be doubted.
    let trace_steps = trace["steps"].as_array().unwrap();
    let flagged = trace_steps
        .iter()
        .filter(|s| s["familiarity"]["unfamiliar"] == true)
        .count();
    assert_eq!(
        trace["unfamiliar_images"].as_u64(),
        Some(flagged as u64),
        "{trace}"
    );
    let doubting = trace_steps
        .iter()
        .filter(|s| !s["doubted"].is_null())
        .count();
    assert_eq!(
        trace["doubted_states"].as_u64(),
        Some(doubting as u64),
        "{trace}"
    );
    // AMI is misaligned and clear after Approach: Approach, Mate, Insert to s1.
    assert_eq!(trace["minimal_actions"], 3, "AMI needs A, M, I");
    // The same episode grounded from the image alone and with its mirror images: the same
    // first image (its μ and familiarity are the image's own, up to the rounding of a
    // batch), and each gives a distribution. (This tiny model's PSG is near one-hot, so
    // the mean over the views need not move it; the unit tests of encode_rgb_mirrors and
    // ground_views pin the arithmetic.)
    let views = |name: &str| {
        let path = run.join(format!("trace-{name}.json"));
        ami_trace(&["--set", &format!("execute.views={name}")], &path).success();
        json(&path)
    };
    let (single, mirrored) = (views("image"), views("mirrors"));
    let (own, other) = (&single["steps"][0], &mirrored["steps"][0]);
    let numbers = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let near = |a: &[f64], b: &[f64], tol: f64| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    };
    assert!(
        near(&numbers(&own["mu"]), &numbers(&other["mu"]), 1e-5),
        "{own} {other}"
    );
    let log_likelihood =
        |s: &serde_json::Value| s["familiarity"]["log_likelihood"].as_f64().unwrap();
    assert!((log_likelihood(own) - log_likelihood(other)).abs() < 1e-3);
    for step in [own, other] {
        let total: f64 = numbers(&step["observed_distribution"]).iter().sum();
        assert!((total - 1.0).abs() < 1e-9, "{step}");
    }
    stage(&run, &config, &["execute", "--baseline", "--type", "AI"])
        .success()
        .stdout(
            predicate::str::contains("(baseline").and(predicate::str::contains("2 primitives")),
        );
    stage(
        &run,
        &config,
        &["plan", "--episode", "static-s0-e000000", "--step", "1"],
    )
    .success()
    .stdout(
        predicate::str::contains("grounded:").and(
            predicate::str::contains("\nplan to s1 (")
                .and(predicate::str::contains("  1. "))
                .or(predicate::str::contains("\nno plan: ")),
        ),
    );
    stage(
        &run,
        &config,
        &["plan", "--episode", "static-s0-e000000", "--step", "99"],
    )
    .failure()
    .stderr(predicate::str::contains(
        "no image for episode static-s0-e000000 step 99",
    ));
    stage(&run, &config, &["evaluate", "static", "--episodes", "8"])
        .success()
        .stdout(predicate::str::contains("| summary | 8 |"));
    for file in ["episodes.parquet", "summary.md", "summary.json", "plot.png"] {
        assert!(run.join("eval/static").join(file).exists(), "{file}");
    }
    let eval = json(&run.join("eval/static/summary.json"));
    assert_eq!(eval["rates"]["ours"]["summary"]["episodes"], 8);
    assert_eq!(eval["rates"]["baseline"]["summary"]["episodes"], 8);
    stage(&run, &config, &["evaluate", "static", "--episodes", "8"])
        .success()
        .stderr(predicate::str::contains("up to date"));
    // Any number of workers gives the same rows, byte for byte (on one machine: the
    // grounding runs libtorch, whose last bits are per CPU type).
    let table = |jobs: &str| {
        stage(
            &run,
            &config,
            &[
                "--force",
                "-j",
                jobs,
                "evaluate",
                "static",
                "--episodes",
                "8",
            ],
        )
        .success();
        std::fs::read(run.join("eval/static/episodes.parquet")).unwrap()
    };
    let one = table("1");
    assert!(one == table("3"), "3 workers gave other rows than 1");

    // The contingent planner: a policy tree printed and written, and the same episodes
    // evaluated with it and compared with the linear planner's result.
    let policy_path = run.join("policy.json");
    let planned = stage(
        &run,
        &config,
        &[
            "--set",
            "plan.mode=contingent",
            "plan",
            "--episode",
            "static-s0-e000000",
            "--step",
            "1",
            "--json",
            policy_path.to_str().unwrap(),
        ],
    )
    .success();
    // What is printed and what is written are the same answer.
    let printed = String::from_utf8(planned.get_output().stdout.clone()).unwrap();
    let policy = json(&policy_path);
    if printed.contains("\npolicy to s1 (") {
        assert_eq!(policy["kind"], "policy", "{printed}\n{policy}");
    } else {
        assert!(printed.contains("\nno plan: "), "{printed}");
        assert_eq!(policy["kind"], "none", "{printed}\n{policy}");
    }
    let linear = run.join("linear-summary.json");
    std::fs::copy(run.join("eval/static/summary.json"), &linear).unwrap();
    stage(
        &run,
        &config,
        &[
            "--set",
            "plan.mode=contingent",
            "evaluate",
            "static",
            "--episodes",
            "8",
            "--compare",
            linear.to_str().unwrap(),
        ],
    )
    .success()
    .stdout(predicate::str::contains("| summary | 8 / 8 |"));
    // The comparison is a stage of its own: its table and manifest beside the
    // experiment's, which it leaves as it was.
    assert!(run.join("eval/static-compare/compare.md").exists());
    assert!(!run.join("eval/static/compare.md").exists());
    let manifest = json(&run.join("manifests/evaluate-static-compare.json"));
    assert!(
        manifest["inputs"]
            .as_object()
            .unwrap()
            .keys()
            .any(|k| k.ends_with("linear-summary.json")),
        "{manifest}"
    );
    // The ablation: the same static experiment from a plain β-VAE trained on a copy of
    // the dataset, and its table as a stage with a manifest; this run's experiment is up
    // to date, so it is not run again.
    stage(
        &run,
        &config,
        &[
            "--set",
            "plan.mode=contingent",
            "evaluate",
            "ablation",
            "--episodes",
            "8",
        ],
    )
    .success()
    .stdout(predicate::str::contains("plain VAE overall %"));
    assert!(run.join("ablation-alpha0/manifests/train.json").exists());
    assert_eq!(
        json(&run.join("ablation-alpha0/manifests/train.json"))["config"]["train"]["loss"]["alpha"],
        0.0
    );
    let table = std::fs::read_to_string(run.join("eval/ablation/summary.md")).unwrap();
    assert!(table.contains("| summary | 8 |"), "{table}");
    let ablation = json(&run.join("manifests/evaluate-ablation.json"));
    assert_eq!(ablation["config"]["alpha"], 10.0, "{ablation}");
    assert!(ablation["summary"]["k_plain"].as_u64().unwrap() >= 1);
    let contingent = json(&run.join("eval/static/summary.json"));
    let summary = &contingent["rates"]["ours"]["summary"];
    assert_eq!(summary["episodes"], 8);
    // The interval is the Wilson interval of the rate's hits in 8 episodes.
    let first = summary["first"].as_f64().unwrap();
    let hits = (first * 8.0 / 100.0).round() as usize;
    let [lo, hi] = unbolt_schemas::wilson_95(hits, 8);
    let interval = &summary["wilson_95"]["first"];
    assert!(
        (interval[0].as_f64().unwrap() - lo).abs() < 1e-9,
        "{interval} vs {lo}"
    );
    assert!(
        (interval[1].as_f64().unwrap() - hi).abs() < 1e-9,
        "{interval} vs {hi}"
    );
    assert!(lo <= first && first <= hi, "{first} outside {interval}");
    assert!(
        std::fs::read_to_string(run.join("eval/static/summary.md"))
            .unwrap()
            .contains("| type | episodes | first-policy SR |"),
        "the contingent planner's first success is named for what it is"
    );

    // Its record and the tables made from it, on the report seed.
    let record = run.join("record.json");
    stage(
        &run,
        &config,
        &[
            "report",
            "record",
            "--label",
            "tiny",
            "-o",
            record.to_str().unwrap(),
        ],
    )
    .success();
    let kept = json(&record);
    assert_eq!(kept["planner"], "contingent");
    assert_eq!(kept["evaluate_seed"], 3000);
    assert_eq!(kept["seed_role"], "report");
    assert_eq!(kept["demonstration_seeds"], serde_json::json!([0]));
    assert_eq!(
        kept["experiments"]["static"]["ours"]["summary"]["episodes"],
        8
    );
    stage(
        &run,
        &config,
        &["report", "tables", record.to_str().unwrap()],
    )
    .success()
    .stdout(
        predicate::str::contains("| tiny, contingent policy | 1 | — | ").and(
            predicate::str::contains("Evaluation seed 3000 (the report seed"),
        ),
    );
    // The seed of the demonstrations is refused as an evaluation seed: those episodes
    // are the ones learned from.
    stage(
        &run,
        &config,
        &[
            "--set",
            "evaluate.seed=0",
            "evaluate",
            "static",
            "--episodes",
            "2",
        ],
    )
    .code(2)
    .stderr(
        predicate::str::contains("evaluate.seed").and(predicate::str::contains("demonstrations")),
    );
    // Exit codes of the commands that only read: a missing output directory and a bad
    // simulator value are usage (2), before any work; corrupt operators are bad input (3).
    let nowhere = run.join("no/such/dir/t.json");
    stage(
        &run,
        &config,
        &[
            "execute",
            "--type",
            "AI",
            "--json",
            nowhere.to_str().unwrap(),
        ],
    )
    .code(2)
    .stderr(predicate::str::contains("does not exist"));
    assert!(
        !run.join("no").exists(),
        "a missing output directory was created"
    );
    stage(
        &run,
        &config,
        &[
            "--set",
            "sim.scenario.sigma_mm=-1",
            "execute",
            "--type",
            "AI",
        ],
    )
    .code(2)
    .stderr(predicate::str::contains("sigma_mm"));
    let operators = run.join("operators/operators.json");
    let kept = std::fs::read(&operators).unwrap();
    std::fs::write(&operators, b"{ not json").unwrap();
    for command in [
        &["execute", "--type", "AI"][..],
        &["plan", "--episode", "static-s0-e000000", "--step", "1"],
    ] {
        stage(&run, &config, command)
            .code(3)
            .stderr(predicate::str::contains("operators.json"));
    }
    std::fs::write(&operators, kept).unwrap();

    // The same in Rerun: a dataset episode and an execution trace saved as .rrd files
    // and read back with the dataframe API.
    let episode_rrd = run.join("episode.rrd");
    stage(
        &run,
        &config,
        &[
            "view",
            "episode",
            "static-s0-e000000",
            "--save",
            episode_rrd.to_str().unwrap(),
        ],
    )
    .success();
    let rrd = read_rrd(&episode_rrd);
    assert!(rrd.timelines.contains("step"), "{:?}", rrd.timelines);
    for entity in ["/actions", "/camera/image", "/truth/misalignment_mm"] {
        assert!(
            rrd.entities.contains(entity),
            "{entity} in {:?}",
            rrd.entities
        );
    }
    // One state change per step; one image per image step (AID: 1, AMID: 2, …).
    let n_actions = rrd.steps["/actions"];
    assert!(n_actions >= 4, "{n_actions}");
    assert!(rrd.steps["/camera/image"] >= 1 && rrd.steps["/camera/image"] <= n_actions - 3);
    assert_eq!(rrd.steps["/truth/misalignment_mm"], n_actions);
    let trace_rrd = run.join("trace.rrd");
    stage(
        &run,
        &config,
        &[
            "execute",
            "--type",
            "AMI",
            "--seed",
            "5",
            "--save",
            trace_rrd.to_str().unwrap(),
        ],
    )
    .success();
    let rrd = read_rrd(&trace_rrd);
    let executed = trace["steps"].as_array().unwrap().len() as u64;
    for entity in [
        "/camera/image",
        "/latent/mu",
        "/distribution/observed",
        "/distribution/believed",
        "/belief/prediction",
        "/belief/likelihood",
        "/belief/posterior",
        "/belief/entropy_bits",
        "/plan",
        "/events",
        "/truth/aligned",
        "/latent_space/training",
        "/latent_space/current",
    ] {
        assert!(
            rrd.entities.contains(entity),
            "{entity} in {:?}",
            rrd.entities
        );
    }
    // Step 0 (start) plus every executed primitive on the state timeline; one event per step.
    assert_eq!(rrd.steps["/actions"], executed + 1);
    assert_eq!(rrd.steps["/events"], executed);
    assert_eq!(rrd.steps["/distribution/observed"], executed);
    assert_eq!(rrd.steps["/distribution/believed"], executed);
    // The belief's update is drawn at every step, as the trace records it.
    for entity in [
        "/belief/prediction",
        "/belief/likelihood",
        "/belief/posterior",
    ] {
        assert_eq!(rrd.steps[entity], executed, "{entity}");
    }
    assert!(
        trace["steps"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["belief"]["posterior"].is_array()),
        "{trace}"
    );

    let training_rrd = run.join("training.rrd");
    stage(
        &run,
        &config,
        &["view", "training", "--save", training_rrd.to_str().unwrap()],
    )
    .success();
    let rrd = read_rrd_on(&training_rrd, "epoch");
    assert!(rrd.timelines.contains("epoch"));
    // One epoch: the L1 distances are measured before and after it, the losses after.
    assert_eq!(rrd.steps["/training/l1_exclusive"], 2);
    assert_eq!(rrd.steps["/training/train_total"], 1);
    assert!(
        rrd.entities
            .iter()
            .any(|e| e.starts_with("/training/reconstruction/"))
    );

    let latents_rrd = run.join("latents.rrd");
    stage(
        &run,
        &config,
        &["view", "latents", "--save", latents_rrd.to_str().unwrap()],
    )
    .success();
    let rrd = read_rrd(&latents_rrd);
    assert!(
        rrd.entities.contains("/latents/by_class") && rrd.entities.contains("/latents/by_cluster")
    );
    let traces = run.join("traces");
    stage(
        &run,
        &config,
        &[
            "evaluate",
            "static",
            "--episodes",
            "4",
            "--trace",
            traces.to_str().unwrap(),
            "--trace-episodes",
            "2",
        ],
    )
    .success()
    .stderr(predicate::str::contains("2 traces in"));
    let saved: Vec<_> = std::fs::read_dir(&traces)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(saved.len(), 2, "{saved:?}");
    for path in saved {
        let rrd = read_rrd(&path);
        assert!(rrd.steps["/actions"] >= 2, "{}", path.display());
    }

    // Retrain: the encoder changes, the latents are stale, and operators says so.
    stage(&run, &config, &["-q", "--force", "train"]).success();
    // Retraining with the same seed and config reproduces the same weights, so change
    // the seed to get a different encoder.
    let reseeded = config.with_file_name("reseeded.toml");
    std::fs::write(
        &reseeded,
        CONFIG.replace("[train]\n", "[train]\nseed = 9\n"),
    )
    .unwrap();
    stage(&run, &reseeded, &["-q", "train"]).success();
    stage(&run, &reseeded, &["operators"]).failure().stderr(
        predicate::str::contains("latents.parquet")
            .and(predicate::str::contains("re-run `unbolt embed`")),
    );
}

#[test]
fn bad_cluster_config_is_an_error_that_writes_nothing() {
    let (_dir, run, config) = embedded();
    stage(&run, &config, &["cluster", "--k-min", "5", "--k-max", "3"])
        .failure()
        .stderr(predicate::str::contains("k_min"));
    assert!(!run.join("clusters").exists());
    stage(&run, &config, &["operators"])
        .failure()
        .stderr(predicate::str::contains("cluster"));
}
