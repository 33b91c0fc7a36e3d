//! Shards: one stage's work split by a deterministic rule into N parts that run as
//! separate processes (GNU parallel, a Slurm array, a Kubernetes indexed Job: no
//! scheduler of our own), then gathered into the output one run would have made.
//!
//! Shard I of N of a stage runs in a run directory of its own,
//! `<run>/shards/<stage>/<I>-of-<N>/` (own lock, staging, manifest and recovery), reading
//! its inputs from the parent run directory, on which it holds a *shared* lock: shards
//! run side by side, while a stage that writes the parent directory (which takes the
//! exclusive lock) cannot start meanwhile, nor can a shard start while one runs. The
//! gather is the stage run once more with [`Sharding::Gather`]: its inputs are the N
//! shards' outputs, each shard's manifest must have been made by the same build with the
//! same config (the gather's, with the shard's place) from the same inputs, and it writes
//! the stage's usual outputs and manifest in the parent directory, so the stages after it
//! read one table as always. The config recorded in a manifest says how it was made
//! (`"sharding"`), so an unsharded run and a gathered one are never taken for each other.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The key under which a manifest's config records its sharding.
pub const SHARDING_KEY: &str = "sharding";

/// The key under which the config of a sharded run records its declared inputs, in
/// order (the order can decide the output, e.g. ingest's part numbers), so that a gather
/// takes only shards that read the same inputs in the same order.
pub const SHARDED_INPUTS_KEY: &str = "sharded_inputs";

/// Where shard run directories live, relative to the parent run directory.
pub const SHARDS_DIR: &str = "shards";

/// Shard `index` of `count` (0-based), written and parsed as `I/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Shard {
    /// Which one, 0 ≤ index < count.
    pub index: u32,
    /// How many in all, ≥ 1.
    pub count: u32,
}

impl Shard {
    /// Shard `index` of `count`; `None` unless 0 ≤ index < count.
    pub fn new(index: u32, count: u32) -> Option<Self> {
        (index < count).then_some(Self { index, count })
    }

    /// Its contiguous part of `0..len`: the parts of the N shards are disjoint, in shard
    /// order, cover `0..len`, and differ in length by at most one.
    pub fn range(&self, len: u64) -> Range<u64> {
        let (i, n) = (u64::from(self.index), u64::from(self.count));
        let at = |k: u64| ((u128::from(len) * u128::from(k)) / u128::from(n)) as u64;
        at(i)..at(i + 1)
    }

    /// Every shard of `count`, in order.
    pub fn all(count: u32) -> impl Iterator<Item = Shard> {
        (0..count).map(move |index| Shard { index, count })
    }

    /// Its directory's name, `<I>-of-<N>`.
    pub fn dir_name(&self) -> String {
        format!("{}-of-{}", self.index, self.count)
    }

    /// Its run directory for the stage whose manifest is `stage`, relative to the parent
    /// run directory: `shards/<stage>/<I>-of-<N>`.
    pub fn rel_dir(&self, stage: &str) -> PathBuf {
        Path::new(SHARDS_DIR).join(stage).join(self.dir_name())
    }
}

/// The command that makes `shard` of the stage run by `command` (e.g. `evaluate static`).
pub(crate) fn shard_command(command: &str, shard: Shard) -> String {
    format!("{command} --shard {shard}")
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Why `I/N` is not a shard.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{text}` is not a shard: {reason} (write I/N, 0 ≤ I < N, e.g. 0/4)")]
pub struct ShardParseError {
    text: String,
    reason: &'static str,
}

impl FromStr for Shard {
    type Err = ShardParseError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let fail = |reason| ShardParseError {
            text: text.to_owned(),
            reason,
        };
        let (i, n) = text.split_once('/').ok_or_else(|| fail("no `/`"))?;
        let index: u32 = i.trim().parse().map_err(|_| fail("I is not a number"))?;
        let count: u32 = n.trim().parse().map_err(|_| fail("N is not a number"))?;
        if count == 0 {
            return Err(fail("N must be at least 1"));
        }
        Shard::new(index, count).ok_or_else(|| fail("I must be below N (shards count from 0)"))
    }
}

/// How a stage's run is split: one shard of it, or the gather of all of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sharding {
    /// Runs one shard's part of the work in the shard's run directory.
    Part(Shard),
    /// Puts the outputs of shards 0..N together into the run directory.
    Gather {
        /// N.
        shards: u32,
    },
}

#[cfg(test)]
mod tests {

    use super::*;
    use crate::{
        Input, ParamError, Params, RunDir, RunError, RunOptions, Stage, StageContext, StageError,
        run,
    };

    #[derive(Debug, Clone, Serialize)]
    struct CountParams {
        n: u64,
    }

    impl Params for CountParams {
        fn check(&self) -> Result<(), ParamError> {
            Ok(())
        }
    }

    /// Writes `out/numbers.txt`: the numbers 0..n prefixed by the content of `in.txt`,
    /// one per line: a shard its part, a gather the shards' files joined.
    struct Count {
        params: CountParams,
        sharding: Option<Sharding>,
    }

    impl Stage for Count {
        type Params = CountParams;
        type Summary = u64;
        type Error = std::io::Error;
        const NAME: &'static str = "count";
        const VERSION: u32 = 1;

        fn sharding(&self) -> Option<Sharding> {
            self.sharding
        }
        fn params(&self) -> &CountParams {
            &self.params
        }
        fn inputs(&self) -> Vec<Input> {
            vec![Input::external("in.txt")]
        }
        fn outputs(&self) -> Vec<crate::layout::Artifact> {
            vec![crate::layout::Artifact::new(Self::NAME, "out")]
        }
        fn run(&self, ctx: &mut StageContext) -> Result<u64, std::io::Error> {
            let out = ctx
                .output("out/numbers.txt")
                .map_err(std::io::Error::other)?;
            let text = match self.sharding {
                Some(Sharding::Gather { .. }) => ctx
                    .shards()
                    .iter()
                    .map(|s| std::fs::read_to_string(s.root.join("out/numbers.txt")))
                    .collect::<Result<String, _>>()?,
                sharding => {
                    let prefix = std::fs::read_to_string(ctx.input("in.txt"))?;
                    let range = match sharding {
                        Some(Sharding::Part(shard)) => shard.range(self.params.n),
                        _ => 0..self.params.n,
                    };
                    range.map(|i| format!("{prefix}{i}\n")).collect()
                }
            };
            std::fs::write(out, &text)?;
            Ok(text.lines().count() as u64)
        }
    }

    fn count(n: u64, sharding: Option<Sharding>) -> Count {
        Count {
            params: CountParams { n },
            sharding,
        }
    }

    fn part(index: u32, of: u32) -> Option<Sharding> {
        Some(Sharding::Part(Shard::new(index, of).unwrap()))
    }

    const GATHER_3: Option<Sharding> = Some(Sharding::Gather { shards: 3 });

    fn opts() -> RunOptions {
        RunOptions::new("test", "build-1")
    }

    fn setup() -> (tempfile::TempDir, RunDir) {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("in.txt"), "n").unwrap();
        let run_dir = RunDir::new(dir.path());
        (dir, run_dir)
    }

    #[test]
    fn gathered_shards_make_what_one_run_makes() {
        let (dir, run_dir) = setup();
        for i in [2, 0, 1] {
            let done = run(&run_dir, &count(10, part(i, 3)), &opts()).unwrap();
            assert!(done.ran);
            let own = dir.path().join(format!("shards/count/{i}-of-3"));
            assert!(own.join("out/numbers.txt").is_file());
            assert!(own.join("manifests/count.json").is_file());
        }
        assert!(
            !dir.path().join("out").exists(),
            "a shard writes only its own directory"
        );
        let gathered = run(&run_dir, &count(10, GATHER_3), &opts()).unwrap();
        assert_eq!(gathered.summary, 10);
        let text = std::fs::read_to_string(dir.path().join("out/numbers.txt")).unwrap();
        let whole_dir = tempfile::tempdir().unwrap();
        std::fs::write(whole_dir.path().join("in.txt"), "n").unwrap();
        run(&RunDir::new(whole_dir.path()), &count(10, None), &opts()).unwrap();
        let whole = std::fs::read_to_string(whole_dir.path().join("out/numbers.txt")).unwrap();
        assert_eq!(text, whole);
        let manifest = run_dir.manifest("count").unwrap().unwrap();
        assert_eq!(
            manifest.config,
            serde_json::json!({
                "n": 10,
                "sharding": {"gather": {"shards": 3}},
                "sharded_inputs": ["in.txt"],
            })
        );
        assert!(manifest.inputs.contains_key("shards/count/1-of-3/out"));
        assert!(!run(&run_dir, &count(10, GATHER_3), &opts()).unwrap().ran);
    }

    #[test]
    fn a_gather_names_the_shard_that_is_missing_or_made_otherwise() {
        let (dir, run_dir) = setup();
        run(&run_dir, &count(10, part(0, 3)), &opts()).unwrap();
        run(&run_dir, &count(10, part(2, 3)), &opts()).unwrap();
        let err = run(&run_dir, &count(10, GATHER_3), &opts()).unwrap_err();
        assert!(
            matches!(&err, StageError::Run(RunError::MissingInput { made_by: Some(m), .. }) if m == "count --shard 1/3"),
            "{err}"
        );
        assert!(
            err.to_string().contains("unbolt count --shard 1/3"),
            "{err}"
        );

        let mismatch = |err: StageError<std::io::Error>, index: u32, problem: &str| match err {
            StageError::Run(RunError::ShardMismatch {
                shard, problem: p, ..
            }) => {
                assert_eq!(shard.index, index);
                assert!(p.contains(problem), "{p}");
            }
            other => panic!("{other}"),
        };
        run(&run_dir, &count(11, part(1, 3)), &opts()).unwrap();
        let err = run(&run_dir, &count(10, GATHER_3), &opts()).unwrap_err();
        mismatch(err, 1, "another config");

        run(&run_dir, &count(10, part(1, 3)), &opts()).unwrap();
        let other_build = RunOptions::new("test", "build-2");
        let err = run(&run_dir, &count(10, GATHER_3), &other_build).unwrap_err();
        mismatch(err, 0, "another build");

        std::fs::write(dir.path().join("shards/count/2-of-3/out/numbers.txt"), "x").unwrap();
        let err = run(&run_dir, &count(10, GATHER_3), &opts()).unwrap_err();
        mismatch(err, 2, "changed since");
        run(&run_dir, &count(10, part(2, 3)), &opts()).unwrap();

        std::fs::write(dir.path().join("in.txt"), "m").unwrap();
        let err = run(&run_dir, &count(10, GATHER_3), &opts()).unwrap_err();
        mismatch(err, 0, "another in.txt");
        assert!(!dir.path().join("out").exists(), "nothing gathered");
    }

    #[test]
    fn no_stage_writes_the_directory_while_shards_read_it() {
        let (dir, run_dir) = setup();
        let shards_reading = crate::lock::acquire_shared(dir.path(), "count").unwrap();
        // Shards share the lock ...
        assert!(run(&run_dir, &count(4, part(0, 2)), &opts()).is_ok());
        // ... and a stage that writes the directory waits for none of them.
        let err = run(&run_dir, &count(4, None), &opts()).unwrap_err();
        assert!(
            matches!(err, StageError::Run(RunError::Busy { .. })),
            "{err}"
        );
        drop(shards_reading);
        assert!(run(&run_dir, &count(4, None), &opts()).is_ok());
    }

    #[test]
    fn shard_ranges_partition_in_order() {
        for len in [0u64, 1, 5, 600, 601] {
            for count in [1u32, 2, 3, 7] {
                let ranges: Vec<_> = Shard::all(count).map(|s| s.range(len)).collect();
                assert_eq!(ranges[0].start, 0);
                assert_eq!(ranges.last().unwrap().end, len);
                for w in ranges.windows(2) {
                    assert_eq!(w[0].end, w[1].start);
                }
                let sizes: Vec<u64> = ranges.iter().map(|r| r.end - r.start).collect();
                let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
                assert!(hi - lo <= 1, "{len} in {count}: {sizes:?}");
            }
        }
        assert_eq!(Shard::new(1, 4).unwrap().range(10), 2..5);
    }

    #[test]
    fn shards_parse_as_i_of_n_and_say_what_is_wrong() {
        assert_eq!("2/4".parse::<Shard>(), Ok(Shard { index: 2, count: 4 }));
        assert_eq!(Shard::new(2, 4).unwrap().to_string(), "2/4");
        for (text, reason) in [
            ("4/4", "below N"),
            ("1/0", "at least 1"),
            ("2-4", "no `/`"),
            ("a/4", "I is not"),
            ("1/-2", "N is not"),
        ] {
            let e = text.parse::<Shard>().unwrap_err().to_string();
            assert!(e.contains(text) && e.contains(reason), "{text}: {e}");
        }
    }

    #[test]
    fn sharding_is_recorded_by_kind() {
        let part = Sharding::Part(Shard::new(1, 3).unwrap());
        assert_eq!(
            serde_json::to_value(part).unwrap(),
            serde_json::json!({"part": {"index": 1, "count": 3}})
        );
        assert_eq!(
            serde_json::to_value(Sharding::Gather { shards: 3 }).unwrap(),
            serde_json::json!({"gather": {"shards": 3}})
        );
    }
}
