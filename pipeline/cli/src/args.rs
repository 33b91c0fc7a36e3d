//! The command line as clap sees it: global flags and one subcommand per stage.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

pub use crate::registry::Command;

/// unbolt learns symbolic operators for robotic bolt removal from demonstrations and
/// plans with them in closed loop.
///
/// The pipeline is a chain of stages, each one subcommand, each reading and writing the
/// run directory (default data/runs/default):
///
///   simulate → ingest → relate → train → embed → cluster → operators → evaluate
///
/// `unbolt demo` runs the whole chain on built-in defaults. Every stage records a
/// manifest in <run-dir>/manifests/ and is skipped when its inputs and config have not
/// changed since (use --force to run it again).
#[derive(Debug, Parser)]
#[command(
    name = "unbolt",
    version,
    about,
    long_about,
    propagate_version = true,
    max_term_width = 100
)]
pub struct Cli {
    /// The flags every subcommand takes.
    #[command(flatten)]
    pub global: GlobalArgs,

    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// Flags every subcommand takes.
#[derive(Debug, Clone, Args)]
pub struct GlobalArgs {
    /// A TOML file with stage parameters ([simulate], …); anything it leaves out keeps
    /// its default. `unbolt config` prints the resolved configuration.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,

    /// The run directory every stage reads from and writes to.
    #[arg(
        long,
        global = true,
        value_name = "DIR",
        default_value = "data/runs/default"
    )]
    pub run_dir: PathBuf,

    /// Set any config key for this run, e.g. `--set train.loss.alpha=0` or
    /// `--set cluster.k=` (empty: back to the default). Repeatable; applied after
    /// --config and before the subcommand's own flags, which are shortcuts for keys.
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    pub set: Vec<String>,

    /// Run stages even when their inputs and config are unchanged.
    #[arg(long, global = true)]
    pub force: bool,

    /// Workers for `evaluate` (each with its own encoder and one libtorch thread); the
    /// results are the same for any number. Default: the machine's cores.
    #[arg(long, short = 'j', global = true, value_name = "N")]
    pub jobs: Option<usize>,

    /// Print only warnings and errors; no progress bars.
    #[arg(long, short, global = true, conflicts_with = "verbose")]
    pub quiet: bool,

    /// More log output (-v: debug, -vv: trace).
    #[arg(long, short, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
}

/// The flags of the stages and commands that take none of their own (their config
/// shortcuts, `flags::FLAGS`, are added to them by name).
macro_rules! no_flags {
    ($($(#[$doc:meta])* $name:ident,)*) => {
        $(
            $(#[$doc])*
            #[derive(Debug, Clone, Default, Args)]
            pub struct $name {}
        )*
    };
}

no_flags! {
    /// `unbolt relate`.
    RelateArgs,
    /// `unbolt audit`.
    AuditArgs,
    /// `unbolt embed`.
    EmbedArgs,
    /// `unbolt imitate`.
    ImitateArgs,
    /// `unbolt cluster`.
    ClusterArgs,
    /// `unbolt operators`.
    OperatorsArgs,
    /// `unbolt demo`.
    DemoArgs,
}

/// `unbolt export`: what to export the run's dataset as.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The format.
    #[command(subcommand)]
    pub format: ExportFormat,
}

/// The formats `unbolt export` writes.
#[derive(Debug, Subcommand)]
pub enum ExportFormat {
    /// A LeRobot dataset (format v3.0, as the `lerobot` package 0.4.4 reads it): one
    /// frame per camera image, the primitive run next as the action (docs/guide/lerobot.md).
    Lerobot {
        /// The dataset's directory (must not exist).
        out: PathBuf,
    },
}

/// `unbolt config`.
#[derive(Debug, Clone, Default, Args)]
pub struct ConfigArgs {
    /// Print the configuration reference instead (every table and key with its default
    /// and meaning, as Markdown: what docs/guide/configuration.md holds).
    #[arg(long)]
    pub reference: bool,
}

/// How a stage that can be split runs: whole (the default), one shard of it, or the
/// gather of its shards. docs/guide/scaling-out.md shows it with GNU parallel, a Slurm
/// array and a Kubernetes indexed Job.
#[derive(Debug, Clone, Default, Args)]
pub struct ShardArgs {
    /// Run only shard I of N (0 ≤ I < N): a fixed, contiguous part of the work, written
    /// to <run-dir>/shards/<stage>/I-of-N/ (<stage>: simulate, ingest, evaluate-static,
    /// …); shards run side by side, and then --gather N puts them together.
    #[arg(long, value_name = "I/N", conflicts_with = "gather")]
    pub shard: Option<unbolt_run::Shard>,
    /// Put shards 0..N (each run with --shard I/N, the same config and this build)
    /// together into the run directory: the same outputs as one run of the stage.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub gather: Option<u32>,
}

impl ShardArgs {
    /// The sharding asked for; `None` runs the stage whole.
    pub fn sharding(&self) -> Option<unbolt_run::Sharding> {
        match (self.shard, self.gather) {
            (Some(shard), _) => Some(unbolt_run::Sharding::Part(shard)),
            (None, Some(shards)) => Some(unbolt_run::Sharding::Gather { shards }),
            (None, None) => None,
        }
    }
}

/// `unbolt simulate`: sharding; its other flags are `--set simulate.…` keys.
#[derive(Debug, Default, Args)]
pub struct SimulateArgs {
    /// Shard I of N records whole MCAP files: those of a contiguous part of the
    /// episodes (file k holds episodes k·P..(k+1)·P, P = sim.recorder.episodes_per_file).
    #[command(flatten)]
    pub shards: ShardArgs,
}

/// `unbolt ingest`: the inputs; its other flags are shortcuts for `[ingest]` keys.
#[derive(Debug, Default, Args)]
pub struct IngestArgs {
    /// MCAP files, rosbag2 bag directories (metadata.yaml and its splits) or
    /// directories of them (default: the run directory's raw/). Bags from other ROS 2
    /// software: see [ingest.source] (`unbolt inspect` shows what a bag holds).
    #[arg(value_name = "FILES|DIRS")]
    pub inputs: Vec<std::path::PathBuf>,
    /// Shard I of N reads a contiguous part of the input files (bags) in the order ingest
    /// reads them (as given, a directory's sorted by name).
    #[command(flatten)]
    pub shards: ShardArgs,
}

/// `unbolt inspect`: the bags to look at.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// MCAP files, rosbag2 bag directories, or directories of them.
    #[arg(value_name = "BAGS", required = true)]
    pub bags: Vec<std::path::PathBuf>,
    /// Print the reports as JSON (`{"bags": [...], "ingest": {...}}`) instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `unbolt train`: --resume; its other flags are shortcuts for `[train]` keys.
#[derive(Debug, Default, Args)]
pub struct TrainArgs {
    /// Continue from the last checkpoint in checkpoints/train/ (it must have been made
    /// with the same config, apart from the number of epochs).
    #[arg(long)]
    pub resume: bool,
}

/// `unbolt execute`: the episode and where its trace goes; --scenario, --seed, --type,
/// --sigma-mm and --goal are shortcuts for config keys.
#[derive(Debug, Args)]
pub struct ExecuteArgs {
    /// Episode index under the seed.
    #[arg(long, value_name = "I", default_value_t = 0)]
    pub index: u64,
    /// Run the pre-programmed baseline (Approach, Insert, Disassemble; no image).
    #[arg(long)]
    pub baseline: bool,
    /// Run the behaviour-cloning policy (`unbolt imitate`'s imitation/).
    #[arg(long, conflicts_with = "baseline")]
    pub imitation: bool,
    /// Also write the trace as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Where its Rerun recording goes.
    #[command(flatten)]
    pub sink: SinkArgs,
}

/// `unbolt cell`: the simulator as a ROS 2 cell; --scenario, --seed, --sigma-mm,
/// --domain-id and --camera are shortcuts for config keys.
#[derive(Debug, Args)]
pub struct CellArgs {}

/// `unbolt agent`: which episodes to ask the cell for and where the run's record goes;
/// --domain-id, --camera and --goal are shortcuts for config keys.
#[derive(Debug, Args)]
pub struct AgentArgs {
    /// How many episodes to run.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub episodes: u64,
    /// The index of the first episode asked for (a simulated cell starts episode I under
    /// its seed; a real cell may ignore it).
    #[arg(long, value_name = "I", default_value_t = 0)]
    pub first: u64,
    /// Run the pre-programmed baseline (Approach, Insert, Disassemble; no image).
    #[arg(long, conflicts_with = "dry_run")]
    pub baseline: bool,
    /// Send nothing to the cell: ground the camera's newest image, plan from it and
    /// publish the Belief with the primitive the agent would run, image after image (a
    /// first run next to a real robot). --images says how many.
    #[arg(long, conflicts_with_all = ["bag", "episodes", "first"])]
    pub dry_run: bool,
    /// With --dry-run: how many images to decide on (0: until Ctrl-C).
    #[arg(long, value_name = "N", default_value_t = 0, requires = "dry_run")]
    pub images: u64,
    /// Record the run as a ROS 2 MCAP bag in the demonstration format, plus the
    /// agent's belief topic (`unbolt ingest` reads it).
    #[arg(long, value_name = "FILE.mcap")]
    pub bag: Option<PathBuf>,
    /// Write the run's summary (every episode's sequence, success and fault; the
    /// latencies) as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Where the Rerun recording of the episodes goes.
    #[command(flatten)]
    pub sink: SinkArgs,
}

/// Where a Rerun recording goes (at most one).
#[derive(Debug, Clone, Args)]
#[group(multiple = false)]
pub struct SinkArgs {
    /// Show it in the native Rerun viewer (`rerun` on PATH, version 0.36.3).
    #[arg(long)]
    pub spawn: bool,
    /// Write it to an .rrd file.
    #[arg(long, value_name = "FILE.rrd")]
    pub save: Option<PathBuf>,
    /// Serve it over gRPC with the web viewer, on 127.0.0.1 (until Ctrl-C).
    #[arg(long)]
    pub serve: bool,
}

/// Where `unbolt view` sends its recording.
#[derive(Debug, Args)]
pub struct ViewSinkArgs {
    /// Where its Rerun recording goes.
    #[command(flatten)]
    pub sink: SinkArgs,
    /// gRPC port for --serve.
    #[arg(long, default_value_t = 9876)]
    pub grpc_port: u16,
    /// Web viewer port for --serve.
    #[arg(long, default_value_t = 9090)]
    pub web_port: u16,
}

/// `unbolt view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// What to show.
    #[command(subcommand)]
    pub what: ViewWhat,
}

/// What `unbolt view` shows.
#[derive(Debug, Subcommand)]
pub enum ViewWhat {
    /// A dataset episode: images per step, primitives, readings, ground truth.
    Episode {
        /// The episode id (see dataset/episodes.parquet or the audit report).
        id: String,
        /// Where the recording goes.
        #[command(flatten)]
        out: ViewSinkArgs,
    },
    /// The audit's latents: every image's μ in a 2-D PCA, coloured by relation class and
    /// by GMM cluster.
    Latents {
        /// Where the recording goes.
        #[command(flatten)]
        out: ViewSinkArgs,
    },
    /// The training log: loss terms and L1 per relation over epochs, and a few
    /// validation images beside the trained network's reconstructions.
    Training {
        /// Where the recording goes.
        #[command(flatten)]
        out: ViewSinkArgs,
    },
}

/// `unbolt report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// What to do.
    #[command(subcommand)]
    pub what: ReportWhat,
}

/// What `unbolt report` does.
#[derive(Debug, Subcommand)]
pub enum ReportWhat {
    /// Keep the run directory's evaluations (eval/static, eval/dynamic) as one JSON
    /// record: label, planner, evaluation seed and its role, the demonstrations' simulate
    /// seeds, the rates.
    Record {
        /// The configuration's name in the tables (e.g. defaults, paper-method).
        #[arg(long)]
        label: String,
        /// The record file to write.
        #[arg(long, short)]
        out: std::path::PathBuf,
    },
    /// Make the results tables from records (report record's files) or run
    /// directories (labelled by their name); one record per demonstration set, grouped
    /// by label and planner. Prints the results page unless --out or --readme is given.
    Tables {
        /// Record files or run directories.
        #[arg(value_name = "RECORDS|RUNS", required = true)]
        sources: Vec<std::path::PathBuf>,
        /// Write the results page (every table) here.
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Replace the headline table between this file's `<!-- report:headline:begin -->`
        /// and `<!-- report:headline:end -->` markers.
        #[arg(long)]
        readme: Option<std::path::PathBuf>,
        /// Write nothing; fail (exit 3) when --out or --readme differs from what would
        /// be written.
        #[arg(long)]
        check: bool,
    },
}

/// `unbolt evaluate`'s flags.
#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// The experiment.
    #[arg(value_enum)]
    pub experiment: ExperimentArg,
    /// Episodes: static in all, per k for k-sweep, per σ for dynamic (sets
    /// evaluate.static_episodes, k_sweep_episodes or dynamic_episodes).
    #[arg(long, value_name = "N")]
    pub episodes: Option<usize>,
    /// Save the Rerun traces of the first --trace-episodes episodes of our policy as
    /// DIR/<episode>.rrd (runs the experiment even when it is up to date).
    #[arg(long, value_name = "DIR")]
    pub trace: Option<PathBuf>,
    /// How many episodes --trace records.
    #[arg(long, value_name = "N", default_value_t = TRACE_EPISODES)]
    pub trace_episodes: usize,
    /// Then compare with another result of the same experiment: a run directory, or a
    /// summary.json kept from another config. Prints this − OTHER per condition with
    /// 95 % intervals and writes it to eval/<experiment>-compare/compare.md (a stage of its
    /// own, skipped when neither result changed).
    #[arg(long, value_name = "OTHER")]
    pub compare: Option<PathBuf>,
    /// Shard I of N runs a contiguous part of the experiment's episodes (in the order
    /// condition, episode) and reports on those alone; the gather reports on all.
    #[command(flatten)]
    pub shards: ShardArgs,
}

/// How many episodes `evaluate --trace` records unless told.
pub const TRACE_EPISODES: usize = 5;

impl EvaluateArgs {
    /// `unbolt evaluate <experiment>` with no other flag.
    pub fn of(experiment: ExperimentArg) -> Self {
        Self {
            experiment,
            episodes: None,
            trace: None,
            trace_episodes: TRACE_EPISODES,
            compare: None,
            shards: ShardArgs::default(),
        }
    }
}

/// `unbolt evaluate`'s experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExperimentArg {
    /// The paper's Table 2: first, rectified and overall success per sequence type.
    Static,
    /// Fig. 5b: first and overall success vs the number of clusters k.
    KSweep,
    /// Fig. 4: SSR and RSR vs σ for bolt shift and obstacles, ours vs the baseline.
    Dynamic,
    /// The static table with a plain β-VAE (α = 0) beside ours: trains, embeds,
    /// clusters and learns operators again in <run-dir>/ablation-alpha0/.
    Ablation,
    /// Ours and the behaviour-cloning baseline against the number of demonstrations:
    /// for each count of `learning_curve.demonstrations`, records that many, learns both
    /// and runs static and dynamic in <run-dir>/learning-curve/n<N>/, then the table and
    /// plot in eval/learning-curve/. --shard splits the counts, --gather makes the table.
    LearningCurve,
}

/// `unbolt plan`'s flags: one image, from a file or from the dataset.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["image", "episode"])))]
pub struct PlanArgs {
    /// A PNG or JPEG camera image (prepared as ingest prepares images).
    #[arg(long, value_name = "FILE")]
    pub image: Option<PathBuf>,
    /// A dataset episode id (with --step).
    #[arg(long, value_name = "E", requires = "step")]
    pub episode: Option<String>,
    /// The step of that episode whose image to plan from.
    #[arg(long, value_name = "T")]
    pub step: Option<u32>,
    /// Also write the plan (or, with plan.mode = "contingent", the policy tree) as JSON
    /// to FILE.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}
