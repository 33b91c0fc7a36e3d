//! unbolt over ROS 2: `unbolt cell` and `unbolt agent` as separate processes talking
//! DDS. Every test that runs DDS runs inside a network namespace of its own that holds
//! only the loopback interface (`unshare --net`, then `ip link set lo up`), so that no
//! DDS packet can leave the machine whatever interface a DDS implementation picks, and
//! tests running side by side cannot see each other's nodes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;

use unbolt_schemas::{EvalEpisodeRow, Policy, read_rows};

use crate::support::unbolt_in;

const TINY: &str = "[train]\nepochs = 1\nbatch_size = 4\npairs_per_epoch = 8\nvalidation_fraction = 0.3\n[train.arch]\ninput_px = 64\nheader_channels = 4\nencoder_modules = 3\nencoder_downsamplings = 3\npool_kernel_px = 2\nlatent_dim = 4\ncbam_reduction = 4\n[cluster]\nk_min = 2\nk_max = 4\n[cluster.gmm]\nreg_covariance = 0.01\n";

/// A run directory with a tiny model and its operators, and its config file.
fn trained_run(dir: &Path) -> (PathBuf, PathBuf) {
    let config = dir.join("unbolt.toml");
    std::fs::write(&config, TINY).unwrap();
    let run = dir.join("run");
    unbolt_in(&run)
        .args(["-q", "simulate", "--episodes", "30"])
        .assert()
        .success();
    for stage in ["ingest", "relate", "train", "embed", "cluster", "operators"] {
        unbolt_in(&run)
            .arg("-q")
            .arg("--config")
            .arg(&config)
            .arg(stage)
            .assert()
            .success();
    }
    (run, config)
}

/// Runs `script` with `sh` in a new network namespace holding only loopback; `$UNBOLT`
/// is the binary. Fails the test when the namespace cannot be made (root is needed).
/// Stops the scripts' background processes (`cell=$!`, `dry=$!`, …) when the script exits
/// early: they hold its output pipes, so a script that fails before it stops them would
/// otherwise leave the test waiting on them for ever.
const STOP_LEFT_BEHIND: &str = "trap 'kill $cell $dry $agent $cyclone 2>/dev/null' EXIT";

fn in_loopback_namespace(script: &str, env: &[(&str, &str)]) -> Output {
    let mut cmd = std::process::Command::new("unshare");
    cmd.args(["--net", "sh", "-c"])
        .arg(format!(
            "ip link set lo up || exit 97\n[ \"$(ip -o link show | wc -l)\" = 1 ] || exit 98\n{STOP_LEFT_BEHIND}\n{script}"
        ))
        .env("UNBOLT", env!("CARGO_BIN_EXE_unbolt"))
        .env_remove("RUST_LOG");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().expect("running unshare (util-linux)");
    assert!(
        !matches!(out.status.code(), Some(97 | 98)),
        "the loopback-only network namespace could not be set up"
    );
    out
}

/// The cell in the background, the agent with `agent_args`, then the cell stopped; the
/// script's status is the agent's, and the cell's must be 0.
fn cell_and_agent(run: &Path, config: &Path, agent_args: &str, env: &[(&str, &str)]) -> Output {
    let common = format!(
        "\"$UNBOLT\" -q --run-dir '{}' --config '{}'",
        run.display(),
        config.display()
    );
    let cell_err = run.with_file_name("cell.err");
    let cell_err = cell_err.display();
    let script = format!(
        "{common} cell 2> '{cell_err}' & cell=$!\n{common} agent {agent_args}\nrc=$?\nkill -TERM $cell\nwait $cell || {{ echo \"the cell exited with $?\" >&2; cat '{cell_err}' >&2; exit 99; }}\nexit $rc"
    );
    in_loopback_namespace(&script, env)
}

fn read_summary(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn show(out: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

#[test]
fn the_loop_over_dds_runs_the_episodes_evaluate_runs() {
    let dir = tempfile::tempdir().unwrap();
    let (run, config) = trained_run(dir.path());
    let episodes = 200;
    unbolt_in(&run)
        .arg("-q")
        .arg("--config")
        .arg(&config)
        .args(["evaluate", "static", "--episodes", &episodes.to_string()])
        .assert()
        .success();
    let rows = read_rows::<EvalEpisodeRow>(&run.join("eval/static/episodes.parquet")).unwrap();
    type Outcome = (String, String, bool, bool);
    let in_process: BTreeMap<String, Outcome> = rows
        .into_iter()
        .filter(|r| r.policy == Policy::Ours)
        .map(|r| {
            let outcome = (
                r.condition,
                r.sequence.to_uppercase(),
                r.success,
                r.first_success,
            );
            (r.episode_id, outcome)
        })
        .collect();
    assert_eq!(in_process.len(), episodes);

    let summary = dir.path().join("agent.json");
    let bag = dir.path().join("live.mcap");
    let out = cell_and_agent(
        &run,
        &config,
        &format!(
            "--episodes {episodes} --json '{}' --bag '{}'",
            summary.display(),
            bag.display()
        ),
        &[],
    );
    assert!(out.status.success(), "{}", show(&out));
    let summary = read_summary(&summary);
    let over_dds: BTreeMap<String, Outcome> = summary["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| {
            assert!(o["fault"].is_null(), "{o}");
            let text = |k: &str| o[k].as_str().unwrap().to_owned();
            let flag = |k: &str| o[k].as_bool().unwrap();
            let outcome = (
                text("condition"),
                text("sequence"),
                flag("success"),
                flag("first_success"),
            );
            (text("episode_id"), outcome)
        })
        .collect();
    assert_eq!(
        over_dds, in_process,
        "the same conditions, sequences and successes"
    );
    // The experiment's rates through the cell are the in-process ones.
    let eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("eval/static/summary.json")).unwrap())
            .unwrap();
    let all = summary["conditions"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .clone();
    assert_eq!(all["condition"], "all");
    let ours = &eval["rates"]["ours"]["summary"];
    for key in ["first", "rectified", "overall"] {
        let (a, b) = (all[key].as_f64().unwrap(), ours[key].as_f64().unwrap());
        assert!(
            (a - b).abs() < 1e-9,
            "{key}: {a} over DDS, {b} in process ({eval})"
        );
    }
    assert!(summary["decide"]["steps"].as_u64().unwrap() > 0);

    // The reference MCAP readers decode every message of the live bag, the agent's
    // Belief included, from its schema text alone.
    if let Some(python) = crate::support::interop_python() {
        let out = std::process::Command::new(python)
            .arg(crate::support::repo_root().join("tools/mcap_interop_check.py"))
            .arg(&bag)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", show(&out));
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["episodes"], episodes);
        let steps: u64 = summary["outcomes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|o| o["actions"].as_u64().unwrap())
            .sum();
        assert_eq!(report["messages_per_topic"]["/unbolt/belief"], steps);
    } else {
        eprintln!("SKIPPED: the reference MCAP readers (set UNBOLT_PYTHON)");
    }
    // The live run's bag reads like a demonstration: ingest, relate, audit.
    let live = dir.path().join("live-run");
    for args in [
        vec!["ingest", bag.to_str().unwrap()],
        vec!["relate"],
        vec!["audit"],
    ] {
        unbolt_in(&live).arg("-q").args(&args).assert().success();
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(live.join("audit/report.json")).unwrap()).unwrap();
    assert_eq!(report["episodes"], episodes, "{report}");
}

/// One fault of the cell: the first episode ends with `kind` and the agent goes on.
fn ends_first_episode_with(run: &Path, config: &Path, dir: &Path, fault: &str, kind: &str) {
    let summary = dir.join(format!("{fault}.json"));
    let out = cell_and_agent(
        run,
        config,
        &format!(
            "--episodes 2 --json '{}' --set ros.camera_timeout_s=1 --set ros.primitive_timeout_s=2",
            summary.display()
        ),
        &[("UNBOLT_CELL_FAULT", fault)],
    );
    assert!(out.status.success(), "{fault}: {}", show(&out));
    let summary = read_summary(&summary);
    let outcomes = summary["outcomes"].as_array().unwrap();
    assert_eq!(outcomes.len(), 2, "{fault}: the agent went on: {summary}");
    assert_eq!(outcomes[0]["fault"], kind, "{fault}: {summary}");
    assert!(
        outcomes[0]["reason"].as_str().unwrap().len() > 10,
        "{summary}"
    );
    assert!(outcomes[1]["fault"].is_null(), "{fault}: {summary}");
}

#[test]
fn each_fault_of_the_cell_ends_its_episode_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let (run, config) = trained_run(dir.path());
    for (fault, kind) in [
        ("camera-silent@1", "camera-silent"),
        ("no-answer@2", "primitive-unanswered"),
        ("malformed-image@1", "malformed-image"),
        ("restart@2", "cell-restarted"),
        ("abort@3", "primitive-failed"),
    ] {
        ends_first_episode_with(&run, &config, dir.path(), fault, kind);
    }
    // The Rerun trace of each episode, as `execute --save` writes one.
    let traces = dir.path().join("traces");
    std::fs::create_dir_all(&traces).unwrap();
    let outcomes = dir.path().join("traced.json");
    let out = cell_and_agent(
        &run,
        &config,
        &format!(
            "--episodes 2 --json '{}' --save '{}'",
            outcomes.display(),
            traces.join("run.rrd").display()
        ),
        &[],
    );
    assert!(out.status.success(), "{}", show(&out));
    for o in read_summary(&outcomes)["outcomes"].as_array().unwrap() {
        let id = o["episode_id"].as_str().unwrap();
        let rrd = crate::support::read_rrd(&traces.join(format!("run-{id}.rrd")));
        for entity in ["/camera/image", "/belief/posterior", "/plan", "/events"] {
            assert!(
                rrd.entities.contains(entity),
                "{entity} in {:?}",
                rrd.entities
            );
        }
        assert_eq!(rrd.steps["/events"], o["actions"].as_u64().unwrap());
    }

    // Images by stamp, not by arrival: a stale image before the right one and a
    // duplicate of it change nothing.
    let plain = dir.path().join("plain.json");
    let out = cell_and_agent(
        &run,
        &config,
        &format!("--episodes 3 --json '{}'", plain.display()),
        &[],
    );
    assert!(out.status.success(), "{}", show(&out));
    // Ctrl-C: the agent stops, writing the bag and summary with every episode so far,
    // and the bag ingests.
    let (bag, interrupted) = (dir.path().join("cut.mcap"), dir.path().join("cut.json"));
    let common = format!(
        "\"$UNBOLT\" -q --run-dir '{}' --config '{}'",
        run.display(),
        config.display()
    );
    let out = in_loopback_namespace(
        &format!(
            "{common} cell & cell=$!\n\
             {common} agent --episodes 100000 --bag '{}' --json '{}' & agent=$!\n\
             sleep 6; kill -INT $agent; wait $agent; rc=$?\n\
             kill -TERM $cell; wait $cell; exit $rc",
            bag.display(),
            interrupted.display()
        ),
        &[],
    );
    assert_eq!(out.status.code(), Some(130), "{}", show(&out));
    let summary = read_summary(&interrupted);
    assert_eq!(summary["interrupted"], true, "{summary}");
    let ran = summary["episodes"].as_u64().unwrap();
    assert!(ran >= 1, "{summary}");
    let cut = dir.path().join("cut-run");
    unbolt_in(&cut)
        .args(["-q", "ingest"])
        .arg(&bag)
        .assert()
        .success();
    let episodes =
        read_rows::<unbolt_schemas::EpisodeRow>(&cut.join("dataset/episodes.parquet")).unwrap();
    assert_eq!(
        episodes.len() as u64,
        ran,
        "every episode the summary names is in the bag"
    );

    // The cell's process killed mid-run and started again: at most the episode in
    // progress ends with a fault, and the run goes on against the new process.
    let restarted = dir.path().join("restarted.json");
    let out = in_loopback_namespace(
        &format!(
            "{common} cell & cell=$!\n\
             {common} agent --episodes 400 --json '{}' --set ros.primitive_timeout_s=3 --set ros.camera_timeout_s=2 > /dev/null & agent=$!\n\
             sleep 3; kill -KILL $cell; wait $cell\n\
             {common} cell 2> '{second}' & cell=$!\n\
             wait $agent; rc=$?\n\
             kill -TERM $cell; wait $cell; cat '{second}'; exit $rc",
            restarted.display(),
            second = dir.path().join("second-cell.err").display()
        ),
        &[],
    );
    assert!(out.status.success(), "{}", show(&out));
    let second = String::from_utf8_lossy(&out.stdout);
    let goals: u64 = second
        .split(" goals")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(goals > 0, "the restart came while the agent ran: {second}");
    let summary = read_summary(&restarted);
    let outcomes = summary["outcomes"].as_array().unwrap();
    assert_eq!(outcomes.len(), 400, "{summary}");
    let faults: Vec<&str> = outcomes
        .iter()
        .filter_map(|o| o["fault"].as_str())
        .collect();
    assert!(faults.len() <= 1, "{faults:?}");
    assert!(
        faults
            .iter()
            .all(|f| ["cell-restarted", "primitive-unanswered", "camera-silent"].contains(f)),
        "{faults:?}"
    );

    // A dry run beside a real one: it decides on the camera's images and sends nothing
    // (the cell counts only the real agent's goals).
    let (dry, real) = (dir.path().join("dry.json"), dir.path().join("real.json"));
    let out = in_loopback_namespace(
        &format!(
            "{common} cell 2> '{err}' & cell=$!\n\
             {common} agent --dry-run --json '{}' > /dev/null & dry=$!\n\
             sleep 2\n\
             {common} agent --episodes 10 --json '{}' > /dev/null || exit 1\n\
             kill -INT $dry; wait $dry || exit 2\n\
             kill -TERM $cell; wait $cell; cat '{err}'",
            dry.display(),
            real.display(),
            err = dir.path().join("dry-cell.err").display()
        ),
        &[],
    );
    assert!(out.status.success(), "{}", show(&out));
    let decisions = read_summary(&dry)["decisions"].clone();
    let decisions = decisions.as_array().unwrap();
    assert!(!decisions.is_empty(), "the dry run saw the camera");
    assert!(
        decisions.iter().any(|d| d["next_primitive"].is_string()),
        "{decisions:?}"
    );
    let real_steps: u64 = read_summary(&real)["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["actions"].as_u64().unwrap())
        .sum();
    let cell_said = String::from_utf8_lossy(&out.stdout);
    assert!(
        cell_said.contains(&format!("10 episodes started, {real_steps} goals")),
        "{cell_said}"
    );

    // No cell on the agent's domain (the cell is on domain 0, the agent on 7): a clear
    // error, exit 3 (bad input), no hang.
    let out = in_loopback_namespace(
        &format!(
            "{common} cell & cell=$!\n\
             {common} agent --domain-id 7 --set ros.discovery_timeout_s=2; rc=$?\n\
             kill -TERM $cell; wait $cell; exit $rc"
        ),
        &[],
    );
    assert_eq!(out.status.code(), Some(3), "{}", show(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no cell answered"), "{stderr}");
    // The camera as CompressedImage (PNG, lossless): the same episodes.
    let compressed = dir.path().join("compressed.json");
    let compressed_config = dir.path().join("compressed.toml");
    std::fs::write(
        &compressed_config,
        format!("{TINY}[ros]\ncamera = \"compressed\"\n"),
    )
    .unwrap();
    let out = cell_and_agent(
        &run,
        &compressed_config,
        &format!("--episodes 3 --json '{}'", compressed.display()),
        &[],
    );
    assert!(out.status.success(), "{}", show(&out));
    assert_eq!(
        read_summary(&compressed)["outcomes"],
        read_summary(&plain)["outcomes"]
    );
    for fault in ["stale-image@1", "duplicate-image@1", "stale-image@3"] {
        let path = dir.path().join(format!("{fault}.json"));
        let out = cell_and_agent(
            &run,
            &config,
            &format!("--episodes 3 --json '{}'", path.display()),
            &[("UNBOLT_CELL_FAULT", fault)],
        );
        assert!(out.status.success(), "{fault}: {}", show(&out));
        assert_eq!(
            read_summary(&path)["outcomes"],
            read_summary(&plain)["outcomes"],
            "{fault}"
        );
    }
}

/// A Python with Eclipse Cyclone DDS (`cyclonedds`): `$UNBOLT_PYTHON` when set (CI
/// installs it there, and then the test must run), else `python3` if it has it.
fn cyclone_python() -> Option<String> {
    if let Ok(python) = std::env::var("UNBOLT_PYTHON") {
        return Some(python);
    }
    let ok = std::process::Command::new("python3")
        .args(["-c", "import cyclonedds"])
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then(|| "python3".to_owned())
}

#[test]
fn cyclone_dds_relays_the_camera_the_agent_grounds_and_reads_its_topics() {
    let Some(python) = cyclone_python() else {
        eprintln!("SKIPPED: no Python with cyclonedds (set UNBOLT_PYTHON)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (run, config) = trained_run(dir.path());
    let episodes = 10;
    let direct = dir.path().join("direct.json");
    let out = cell_and_agent(
        &run,
        &config,
        &format!("--episodes {episodes} --json '{}'", direct.display()),
        &[],
    );
    assert!(out.status.success(), "{}", show(&out));
    // The simulated cell publishes its camera on /sim/camera; Cyclone DDS reads it and
    // publishes every image again on the agent's camera topic, and listens to the agent.
    let script = crate::support::repo_root().join("tests/e2e/cyclone_interop.py");
    let heard = dir.path().join("heard.json");
    let relayed = dir.path().join("relayed.json");
    let common = format!(
        "\"$UNBOLT\" -q --run-dir '{}' --config '{}'",
        run.display(),
        config.display()
    );
    let out = in_loopback_namespace(
        &format!(
            "{common} --set topics.image=/sim/camera cell & cell=$!\n\
             '{python}' '{}' /sim/camera /camera/image_raw {episodes} 120 '{}' & cyclone=$!\n\
             sleep 3\n\
             {common} agent --episodes {episodes} --json '{}' || exit 1\n\
             wait $cyclone || exit 2\n\
             kill -TERM $cell; wait $cell || exit 3",
            script.display(),
            heard.display(),
            relayed.display()
        ),
        &[],
    );
    assert!(out.status.success(), "{}", show(&out));
    let (direct, relayed) = (read_summary(&direct), read_summary(&relayed));
    assert_eq!(
        relayed["outcomes"], direct["outcomes"],
        "the images Cyclone DDS published are the cell's, pixel for pixel"
    );
    let heard = read_summary(&heard);
    assert!(heard["images_relayed"].as_u64().unwrap() > 0);
    let ends: Vec<(String, String)> = heard["ends"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["episode_id"].as_str().unwrap().to_owned(),
                e["sequence_type"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    let expected: Vec<(String, String)> = direct["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| {
            (
                o["episode_id"].as_str().unwrap().to_owned(),
                o["sequence"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    assert_eq!(ends, expected, "EpisodeEnd decoded by Cyclone DDS");
    let beliefs = heard["beliefs"].as_array().unwrap();
    let steps: u64 = direct["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["actions"].as_u64().unwrap())
        .sum();
    assert_eq!(beliefs.len() as u64, steps, "one Belief per step");
    for b in beliefs {
        let posterior: Vec<f64> = serde_json::from_value(b["posterior"].clone()).unwrap();
        assert_eq!(
            posterior.len(),
            b["states"].as_array().unwrap().len(),
            "{b}"
        );
        assert!((posterior.iter().sum::<f64>() - 1.0).abs() < 1e-6, "{b}");
    }
}
