//! Tests of `stage.rs`.

use serde::Serialize;

use super::*;
use crate::layout::Artifact;
use crate::protocol::{Done, ParamError, Params, Stage, run};

#[derive(Debug, Clone, Serialize)]
struct MakeParams {
    k: u32,
}

impl Params for MakeParams {
    fn check(&self) -> Result<(), ParamError> {
        crate::ensure(self.k < 100, "make.k", || {
            format!("must be < 100, got {}", self.k)
        })
    }
}

/// A stage that writes `out/a.txt` with `content`, or fails after writing it.
struct Make {
    params: MakeParams,
    inputs: Vec<Input>,
    outputs: Vec<&'static str>,
    /// The stage its outputs claim to be made by (None: this one).
    made_by: Option<&'static str>,
    content: &'static str,
    fail: bool,
}

impl Make {
    fn new(k: u32, content: &'static str) -> Self {
        Self {
            params: MakeParams { k },
            inputs: vec![],
            outputs: vec!["out"],
            made_by: None,
            content,
            fail: false,
        }
    }
}

impl Stage for Make {
    type Params = MakeParams;
    type Summary = String;
    type Error = std::io::Error;
    const NAME: &'static str = "make";
    const VERSION: u32 = 1;

    fn params(&self) -> &MakeParams {
        &self.params
    }
    fn inputs(&self) -> Vec<Input> {
        self.inputs.clone()
    }
    fn outputs(&self) -> Vec<crate::layout::Artifact> {
        let made_by = self.made_by.unwrap_or(Self::NAME);
        self.outputs
            .iter()
            .map(|p| crate::layout::Artifact::new(made_by, p))
            .collect()
    }
    fn run(&self, ctx: &mut StageContext) -> Result<String, std::io::Error> {
        let path = ctx.output("out/a.txt").map_err(std::io::Error::other)?;
        std::fs::write(path, self.content)?;
        if self.fail {
            return Err(std::io::Error::other("boom"));
        }
        Ok(format!("wrote {}", self.content))
    }
}

fn opts() -> RunOptions {
    RunOptions::new("test", "build-1")
}

fn ran(done: &Done<String>) -> bool {
    done.ran
}

#[test]
#[should_panic(expected = "stage `make` declares out as its output, which `other` makes")]
fn a_stage_cannot_declare_another_stages_artifact_as_its_output() {
    let dir = tempfile::tempdir().unwrap();
    let stage = Make {
        made_by: Some("other"),
        ..Make::new(1, "x")
    };
    let _ = run(&RunDir::new(dir.path()), &stage, &opts());
}

#[test]
fn missing_input_names_the_stage_that_makes_it() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = RunDir::new(dir.path());
    let mut s = Make::new(1, "x");
    s.inputs = vec![Artifact::new("simulate", "raw").into()];
    let err = run(&run_dir, &s, &opts()).unwrap_err();
    assert!(
        matches!(&err, StageError::Run(RunError::MissingInput { made_by: Some(m), .. }) if m == "simulate"),
        "{err}"
    );
    assert!(format!("{err}").contains("unbolt simulate"), "{err}");
}

#[test]
fn a_bad_parameter_stops_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = RunDir::new(dir.path());
    let err = run(&run_dir, &Make::new(500, "x"), &opts()).unwrap_err();
    assert!(
        matches!(&err, StageError::Params { source, .. } if source.key == "make.k"),
        "{err}"
    );
    assert!(!dir.path().join("out").exists());
    assert!(!dir.path().join("manifests").exists());
}

#[test]
fn skips_when_unchanged_and_reruns_on_change() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = RunDir::new(dir.path());
    std::fs::write(dir.path().join("in.txt"), "1").unwrap();
    let with_input = |k, content| {
        let mut s = Make::new(k, content);
        s.inputs = vec![Input::external("in.txt")];
        s
    };
    assert!(ran(&run(&run_dir, &with_input(1, "a"), &opts()).unwrap()));
    let again = run(&run_dir, &with_input(1, "a"), &opts()).unwrap();
    assert!(!again.ran);
    assert_eq!(
        again.summary, "wrote a",
        "a skipped stage reports its summary"
    );

    assert!(ran(&run(&run_dir, &with_input(2, "b"), &opts()).unwrap()));
    assert_eq!(
        std::fs::read_to_string(dir.path().join("out/a.txt")).unwrap(),
        "b"
    );

    std::fs::write(dir.path().join("in.txt"), "2").unwrap();
    assert!(ran(&run(&run_dir, &with_input(2, "c"), &opts()).unwrap()));

    std::fs::write(dir.path().join("out/a.txt"), "tampered").unwrap();
    assert!(ran(&run(&run_dir, &with_input(2, "d"), &opts()).unwrap()));

    let forced = opts().forced(true);
    assert!(ran(&run(&run_dir, &with_input(2, "e"), &forced).unwrap()));
    let manifest = run_dir.manifest("make").unwrap().unwrap();
    assert_eq!(manifest.config, serde_json::json!({"k": 2}));
    assert_eq!(manifest.outputs.len(), 1);
    assert_eq!(manifest.summary, serde_json::json!("wrote e"));
}

#[test]
fn regression_stale_skip_another_build_is_never_up_to_date() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = RunDir::new(dir.path());
    assert!(run(&run_dir, &Make::new(1, "a"), &opts()).unwrap().ran);
    assert!(!run(&run_dir, &Make::new(1, "a"), &opts()).unwrap().ran);
    let other_build = RunOptions::new("test", "build-2");
    let done = run(&run_dir, &Make::new(1, "a"), &other_build).unwrap();
    assert!(
        done.ran,
        "a changed binary must not reuse results of the old one"
    );
    assert_eq!(done.manifest.build, "build-2");
}

#[test]
fn failure_keeps_the_previous_outputs_and_leaves_no_staging() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = RunDir::new(dir.path());
    run(&run_dir, &Make::new(1, "good"), &opts()).unwrap();
    let mut failing = Make::new(1, "half");
    failing.fail = true;
    let err = run(&run_dir, &failing, &opts().forced(true)).unwrap_err();
    assert!(matches!(err, StageError::Failed { .. }), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("out/a.txt")).unwrap(),
        "good"
    );
    assert!(!dir.path().join(".staging").exists());
}

#[test]
fn an_output_not_written_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = RunDir::new(dir.path());
    let mut s = Make::new(1, "x");
    s.outputs = vec!["out", "other"];
    let err = run(&run_dir, &s, &opts()).unwrap_err();
    assert!(
        matches!(err, StageError::Run(RunError::OutputNotWritten { .. })),
        "{err}"
    );
    assert!(!dir.path().join("out").exists());
    assert!(run_dir.manifest("make").unwrap().is_none());
}

#[test]
fn a_second_writer_fails_at_once_naming_the_holder() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = RunDir::new(dir.path());
    // Another process's lock: an open file description of its own.
    let other = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(dir.path().join(crate::LOCK_FILE))
        .unwrap();
    other.try_lock().unwrap();
    std::fs::write(dir.path().join(crate::LOCK_FILE), "4242 train\n").unwrap();
    let err = run(&run_dir, &Make::new(1, "x"), &opts()).unwrap_err();
    assert!(
        matches!(&err, StageError::Run(RunError::Busy { holder: Some(h), .. }) if h.pid == 4242 && h.what == "train"),
        "{err}"
    );
    assert!(
        format!("{err}").contains("process 4242 (running `train`)"),
        "{err}"
    );
    assert!(!dir.path().join("out").exists());
    // Readers are not stopped, and do not touch what the writer is doing.
    std::fs::create_dir_all(dir.path().join(".staging/train-4242")).unwrap();
    run_dir.settle().unwrap();
    assert!(dir.path().join(".staging/train-4242").exists());
    drop(other);
    run_dir.settle().unwrap();
    assert!(
        !dir.path().join(".staging").exists(),
        "an idle directory is settled"
    );
    assert!(run(&run_dir, &Make::new(1, "x"), &opts()).unwrap().ran);
}

#[test]
fn the_lock_is_reentrant_within_a_process_and_released_after() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = RunDir::new(dir.path());
    {
        let _chain = run_dir.lock("demo").unwrap();
        assert!(run(&run_dir, &Make::new(1, "a"), &opts()).unwrap().ran);
        assert!(run(&run_dir, &Make::new(2, "b"), &opts()).unwrap().ran);
    }
    let file = std::fs::File::open(dir.path().join(crate::LOCK_FILE)).unwrap();
    file.try_lock()
        .expect("released when the last holder is dropped");
}
