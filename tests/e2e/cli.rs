//! The command line itself: help texts, usage errors, configuration.

use assert_cmd::Command;
use predicates::prelude::*;

fn unbolt() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_unbolt"));
    cmd.env_remove("RUST_LOG");
    cmd
}

const SUBCOMMANDS: &[&str] = &[
    "simulate",
    "ingest",
    "inspect",
    "relate",
    "audit",
    "train",
    "embed",
    "imitate",
    "cluster",
    "operators",
    "plan",
    "execute",
    "evaluate",
    "view",
    "demo",
    "report",
    "config",
];

#[test]
fn help_lists_every_stage_and_the_global_flags() {
    let out = unbolt()
        .arg("--help")
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let text = String::from_utf8(out).unwrap();
    // The description above the lists names most stages and several flags too (the
    // pipeline's chain, "use --force", "--config" in --set's help), so each must be
    // an entry of its list: `  NAME  about` for a subcommand, a line beginning with the
    // flag (or `-x, ` and the flag) for an option.
    for sub in SUBCOMMANDS {
        let listed = text.lines().any(|l| {
            l.strip_prefix("  ")
                .and_then(|l| l.strip_prefix(sub))
                .is_some_and(|rest| rest.starts_with("  "))
        });
        assert!(listed, "--help does not list {sub}:\n{text}");
    }
    for flag in ["--config", "--run-dir", "--quiet", "--verbose", "--force"] {
        let listed = text.lines().any(|l| {
            let l = l.trim_start();
            l.starts_with(flag)
                || (l.starts_with('-') && l.get(4..).is_some_and(|rest| rest.starts_with(flag)))
        });
        assert!(listed, "--help does not list {flag}:\n{text}");
    }
    assert!(
        text.contains("[default: data/runs/default]"),
        "--help does not give the run directory's default:\n{text}"
    );
}

#[test]
fn every_subcommand_has_help() {
    for sub in SUBCOMMANDS {
        unbolt()
            .args([sub, "--help"])
            .assert()
            .success()
            .stdout(predicate::str::contains(format!("Usage: unbolt {sub}")));
    }
}

#[test]
fn an_unknown_subcommand_is_a_usage_error() {
    unbolt()
        .arg("unbolt-everything")
        .assert()
        .code(2)
        .stderr(predicate::str::contains("unrecognized subcommand"));
}

#[test]
fn a_config_with_an_unknown_key_names_the_file_and_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "[no_such_stage]\nx = 1\n").unwrap();
    unbolt()
        .arg("--config")
        .arg(&path)
        .arg("config")
        .assert()
        .code(2)
        .stderr(
            predicate::str::contains("bad.toml").and(predicate::str::contains("no_such_stage")),
        );
}

#[test]
fn an_execute_setting_that_makes_no_sense_is_a_config_error_naming_its_key() {
    // Checked before any run directory, model or simulator is looked at.
    let dir = tempfile::tempdir().unwrap();
    for (set, key) in [
        ("execute.step_budget=0", "execute.step_budget"),
        ("execute.experience_weight=-1", "execute.experience_weight"),
        ("plan.branch_floor=0", "plan.branch_floor"),
    ] {
        unbolt()
            .arg("--run-dir")
            .arg(dir.path())
            .args(["--set", set, "execute"])
            .assert()
            .code(2)
            .stderr(predicate::str::contains(key));
    }
}

#[test]
fn a_missing_config_file_is_an_error_naming_it() {
    unbolt()
        .args(["--config", "/nonexistent/unbolt.toml", "config"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("/nonexistent/unbolt.toml"));
}

/// `unbolt config` as a TOML table.
fn resolved_config(args: &[&str]) -> toml::Table {
    let out = unbolt().args(args).arg("config").assert().success();
    toml::from_str(&String::from_utf8(out.get_output().stdout.clone()).unwrap()).unwrap()
}

fn at<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let (first, rest) = key
        .split_once('.')
        .map_or((key, None), |(a, b)| (a, Some(b)));
    let v = table.get(first)?;
    match rest {
        None => Some(v),
        Some(rest) => at(v.as_table()?, rest),
    }
}

#[test]
fn every_default_printed_by_help_is_the_configs_default() {
    let defaults = resolved_config(&[]);
    let mut checked = 0;
    for sub in SUBCOMMANDS {
        let out = unbolt().args([sub, "--help"]).assert().success();
        // Help lines are wrapped: join them before looking for the brackets.
        let text = String::from_utf8(out.get_output().stdout.clone())
            .unwrap()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        for part in text.split("[config: ").skip(1) {
            let inner = &part[..part.find(']').expect("a closing bracket")];
            let (key, default) = inner.split_once(", default: ").expect("key and default");
            let expected = match at(&defaults, key) {
                Some(toml::Value::String(s)) => s.clone(),
                Some(v) => v.to_string(),
                None => "none".to_owned(),
            };
            assert_eq!(default, expected, "`unbolt {sub} --help` on {key}");
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} flags name their config key");
}

#[test]
fn flags_and_set_are_shortcuts_for_the_same_keys() {
    let by_flag = resolved_config(&["--set", "simulate.episodes=7"]);
    assert_eq!(
        at(&by_flag, "simulate.episodes").unwrap().as_integer(),
        Some(7)
    );
    let set = resolved_config(&["--set", "train.loss.alpha=0", "--set", "cluster.k=4"]);
    assert_eq!(at(&set, "train.loss.alpha").unwrap().as_float(), Some(0.0));
    assert_eq!(at(&set, "cluster.k").unwrap().as_integer(), Some(4));
    unbolt()
        .args(["--set", "train.epochz=3", "config"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("epochz"));
    unbolt()
        .args(["--set", "train.epochs=many", "config"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("train.epochs"));
}

#[test]
fn a_bad_flag_value_names_the_flag_and_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    unbolt()
        .arg("--run-dir")
        .arg(dir.path())
        .args(["simulate", "--episodes=-3"])
        .assert()
        .code(2)
        .stderr(
            predicate::str::contains("--episodes")
                .and(predicate::str::contains("simulate.episodes")),
        );
    unbolt()
        .arg("--run-dir")
        .arg(dir.path())
        .args(["simulate", "--episodes", "0"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("simulate.episodes"));
    assert!(!dir.path().join("raw").exists());
}

#[test]
fn config_refuses_a_value_the_stages_would_refuse() {
    unbolt()
        .args(["--set", "execute.belief.trust=1.7", "config"])
        .assert()
        .code(2)
        .stdout(predicate::str::is_empty())
        .stderr(predicate::str::contains(
            "execute.belief.trust: must be a probability in [0, 1], got 1.7",
        ));
}

#[test]
fn a_missing_input_is_bad_input_and_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    unbolt()
        .arg("--run-dir")
        .arg(dir.path())
        .arg("relate")
        .assert()
        .code(3)
        .stderr(predicate::str::contains("unbolt ingest"));
}

/// Every command, with arguments that get it past its usage checks: whether it writes
/// the run directory (takes its lock) and whether it needs inputs a fresh run
/// directory lacks.
const COMMANDS: &[(&[&str], bool, bool)] = &[
    (&["simulate", "--episodes", "2"], true, false),
    (&["ingest"], true, true),
    (&["inspect", "missing.mcap"], false, true),
    (&["relate"], true, true),
    (&["audit"], true, true),
    (&["train"], true, true),
    (&["embed"], true, true),
    (&["imitate"], true, true),
    (&["cluster"], true, true),
    (&["operators"], true, true),
    (&["plan", "--image", "missing.png"], false, true),
    (&["execute", "--type", "AID"], false, true),
    (&["evaluate", "static"], true, true),
    (&["agent"], false, true),
    (&["export", "lerobot", "out"], false, true),
    (&["view", "training", "--save", "t.rrd"], false, true),
    (
        &["report", "record", "--label", "x", "-o", "r.json"],
        false,
        true,
    ),
    (&["report", "tables", "missing.json"], false, true),
    (&["config"], false, false),
];

/// The table of docs/guide/exit-codes.md, command by command: 2 for a bad config key,
/// 3 for inputs that are not there, 4 for a writer while another process holds the run
/// directory, 0 for what succeeds.
#[test]
fn every_command_exits_with_the_documented_code() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let in_run = |args: &[&str]| {
        let mut cmd = unbolt();
        cmd.current_dir(dir.path())
            .arg("--run-dir")
            .arg(&run)
            .args(args);
        cmd
    };
    for (args, _, needs_input) in COMMANDS {
        let name = args.join(" ");
        in_run(&["--set", "nonsense.key=1"])
            .args(*args)
            .assert()
            .code(2)
            .stderr(predicate::str::contains("nonsense"));
        if *needs_input {
            let out = in_run(args).assert().code(3);
            let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
            assert!(stderr.starts_with("error: "), "{name}: {stderr}");
        }
    }
    in_run(&["config"]).assert().success();
    // `unbolt cell` runs until stopped: only its config check is run here (the ROS 2
    // tests run it, in a network namespace of their own).
    in_run(&["--set", "nonsense.key=1", "cell"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("nonsense"));

    // Another process holds the run directory's lock (flock(1), as unbolt's own lock):
    // every writer is refused with 4 before it reads anything; readers are not.
    std::fs::create_dir_all(&run).unwrap();
    let mut holder = std::process::Command::new("flock")
        .arg(run.join(".lock"))
        .args(["sleep", "60"])
        .spawn()
        .expect("flock(1) runs");
    // Until flock(1) holds it: a non-blocking try then fails.
    let started = std::time::Instant::now();
    while std::process::Command::new("flock")
        .args(["-n"])
        .arg(run.join(".lock"))
        .arg("true")
        .status()
        .unwrap()
        .success()
    {
        assert!(
            started.elapsed() < std::time::Duration::from_secs(30),
            "flock(1) never held the lock"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    for (args, writes, _) in COMMANDS {
        let out = in_run(args).assert();
        let code = out.get_output().status.code();
        let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
        if *writes {
            assert_eq!(code, Some(4), "{}: {stderr}", args.join(" "));
            assert!(stderr.contains("in use"), "{}: {stderr}", args.join(" "));
        } else {
            assert_ne!(code, Some(4), "{}: {stderr}", args.join(" "));
        }
    }
    holder.kill().unwrap();
    let _ = holder.wait();
}
