//! Every subcommand declared once: the registry below lists them in help order, each
//! with its flags' type, and that type's [`Verb`] says its name, whether it runs the
//! network and how it runs. [`Command`] (clap's subcommand enum), its `name()`,
//! `runs_network()` and `run()`, the flags' subcommands and the chains that `demo` and
//! `evaluate ablation` run all follow from it.
//!
//! The front binary runs a command with [`NoNetwork`]; `unbolt-torch` runs it with its
//! own [`Network`], the one place that links libtorch. A command whose `runs_network()`
//! is true reaches the network only through that trait.

use crate::args::{
    AgentArgs, AuditArgs, CellArgs, ClusterArgs, ConfigArgs, DemoArgs, EmbedArgs, EvaluateArgs,
    ExecuteArgs, ExperimentArg, ExportArgs, GlobalArgs, ImitateArgs, IngestArgs, InspectArgs,
    OperatorsArgs, PlanArgs, RelateArgs, ReportArgs, SimulateArgs, TrainArgs, ViewArgs,
    ViewSinkArgs, ViewWhat,
};
use crate::config::Config;
use crate::{stages, view};
use unbolt_run::layout::stage;

/// A subcommand: its name, whether it needs libtorch, and what it does.
pub trait Verb {
    /// The subcommand's name (a stage's is its manifest name, `layout::stage`).
    const NAME: &'static str;

    /// Whether the command runs the network (libtorch): those run in unbolt-torch.
    const NETWORK: bool = false;

    /// Whether this invocation runs the network: [`Verb::NETWORK`] unless it depends
    /// on the flags.
    fn runs_network(&self) -> bool {
        Self::NETWORK
    }

    /// Runs it.
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()>;
}

/// What a command runs with.
#[derive(Clone, Copy)]
pub struct Context<'a> {
    /// The global flags (run directory, --force, -j, --quiet).
    pub global: &'a GlobalArgs,
    /// The resolved configuration.
    pub config: &'a Config,
    /// The commands that need libtorch.
    pub network: &'a dyn Network,
    /// Whether the command runs as a step of a chain (demo, ablation): a step does not
    /// print the reports its own subcommand prints (the audit's Markdown).
    pub chained: bool,
}

impl<'a> Context<'a> {
    /// The same context for `global` and `config`, as a step of a chain.
    pub fn step(&self, global: &'a GlobalArgs, config: &'a Config) -> Context<'a> {
        Context {
            global,
            config,
            network: self.network,
            chained: true,
        }
    }

    /// Runs `chain` in order; the first failure stops it.
    pub fn run_chain(&self, chain: &[Command]) -> anyhow::Result<()> {
        chain.iter().try_for_each(|c| c.run(self))
    }
}

/// The commands that run the network. Each default fails: the front binary, which
/// does not link libtorch, hands those commands over to unbolt-torch before running
/// anything, so reaching a default is a bug.
pub trait Network {
    /// `unbolt train`.
    fn train(&self, cx: &Context<'_>, args: &TrainArgs) -> anyhow::Result<()> {
        not_here(cx, args)
    }
    /// `unbolt embed`.
    fn embed(&self, cx: &Context<'_>, args: &EmbedArgs) -> anyhow::Result<()> {
        not_here(cx, args)
    }
    /// `unbolt imitate`.
    fn imitate(&self, cx: &Context<'_>, args: &ImitateArgs) -> anyhow::Result<()> {
        not_here(cx, args)
    }
    /// `unbolt plan`.
    fn plan(&self, cx: &Context<'_>, args: &PlanArgs) -> anyhow::Result<()> {
        not_here(cx, args)
    }
    /// `unbolt execute`.
    fn execute(&self, cx: &Context<'_>, args: &ExecuteArgs) -> anyhow::Result<()> {
        not_here(cx, args)
    }
    /// `unbolt evaluate`.
    fn evaluate(&self, cx: &Context<'_>, args: &EvaluateArgs) -> anyhow::Result<()> {
        not_here(cx, args)
    }
    /// `unbolt cell`.
    fn cell(&self, cx: &Context<'_>, args: &CellArgs) -> anyhow::Result<()> {
        not_here(cx, args)
    }
    /// `unbolt agent`.
    fn agent(&self, cx: &Context<'_>, args: &AgentArgs) -> anyhow::Result<()> {
        not_here(cx, args)
    }
    /// `unbolt view training`.
    fn view_training(&self, cx: &Context<'_>, out: &ViewSinkArgs) -> anyhow::Result<()> {
        let _ = (cx, out);
        anyhow::bail!(
            "view training runs the network: it is {}'s to run (a bug: it should have been handed over)",
            crate::TORCH_BIN
        )
    }
}

fn not_here<V: Verb>(_: &Context<'_>, _: &V) -> anyhow::Result<()> {
    anyhow::bail!(
        "{} runs the network: it is {}'s to run (a bug: it should have been handed over)",
        V::NAME,
        crate::TORCH_BIN
    )
}

/// The front binary's network: none.
pub struct NoNetwork;

impl Network for NoNetwork {}

macro_rules! registry {
    ($($(#[$doc:meta])* $variant:ident($args:ty),)*) => {
        /// The stages, in pipeline order, and the commands around them.
        #[derive(Debug, clap::Subcommand)]
        pub enum Command {
            $(
                $(#[$doc])*
                #[command(name = <$args as Verb>::NAME)]
                $variant($args),
            )*
        }

        impl Command {
            /// Every subcommand's name, in help order.
            pub const NAMES: &[&str] = &[$(<$args as Verb>::NAME),*];

            /// The subcommand's name.
            pub fn name(&self) -> &'static str {
                match self {
                    $(Self::$variant(_) => <$args as Verb>::NAME,)*
                }
            }

            /// Whether it runs the network (libtorch): those run in unbolt-torch.
            pub fn runs_network(&self) -> bool {
                match self {
                    $(Self::$variant(a) => a.runs_network(),)*
                }
            }

            /// Runs it.
            pub fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
                match self {
                    $(Self::$variant(a) => a.run(cx),)*
                }
            }
        }
    };
}

registry! {
    /// Record expert demonstrations in the bolt-removal simulator as ROS 2 MCAP bags
    /// (writes raw/).
    Simulate(SimulateArgs),
    /// Read MCAP bags (from the simulator or a real robot) into Parquet tables
    /// (raw/ → dataset/).
    Ingest(IngestArgs),
    /// Show what bags hold (files, profile, writer, time range, compression, per topic
    /// its type, encoding, count, rate and first image) and what ingest would make of
    /// them with the current config: ingest runs on them without writing, and the
    /// command exits as ingest would (0 ready, 3 not). Reads only the bags.
    Inspect(InspectArgs),
    /// Derive each image's class and group and the inclusive / exclusive / independent
    /// pair relations (dataset/ → relations/).
    Relate(RelateArgs),
    /// Report a dataset's sequence types, classes, relations and anomalies, in the
    /// terminal and as Markdown (dataset/ + relations/ → audit/report.md, report.json).
    Audit(AuditArgs),
    /// Train the augmented VAE on image pairs from the relation tables
    /// (relations/ → model/).
    Train(TrainArgs),
    /// Encode every image into a latent vector with the trained VAE
    /// (model/ → latents.parquet).
    Embed(EmbedArgs),
    /// Find the symbolic image states (by default the demonstrated classes the image can
    /// tell apart; K-means with the paper's k rule by `cluster.rule`) and fit the mixture
    /// that grounds images into them (latents.parquet → clusters/).
    Cluster(ClusterArgs),
    /// Learn the symbolic operators: per-primitive state-transition matrices
    /// (clusters/ → operators.json).
    Operators(OperatorsArgs),
    /// Train the behaviour-cloning baseline on the same demonstrations: a network from
    /// the image and the primitive just run to the expert's next primitive
    /// (dataset/ → imitation/; `evaluate.imitation` runs it beside ours).
    Imitate(ImitateArgs),
    /// Plan a primitive sequence from one image or dataset step with the learned
    /// operators.
    Plan(PlanArgs),
    /// Run one closed-loop episode in the simulator and print its trace.
    Execute(ExecuteArgs),
    /// Run the paper's experiments (static, k-sweep, dynamic) and write tables and plots
    /// (eval/).
    Evaluate(EvaluateArgs),
    /// The simulator as a ROS 2 cell: the camera topic, the RunPrimitive action and the
    /// StartEpisode service that a cell driver exposes (loopback only unless
    /// `ros.network` says otherwise; until Ctrl-C).
    Cell(CellArgs),
    /// Run episodes against a ROS 2 cell (`unbolt cell` or a robot's driver) with the
    /// run's model and operators, publishing the belief and plan after every step.
    Agent(AgentArgs),
    /// Show a dataset episode in Rerun (execution traces: `unbolt execute` with --spawn,
    /// --save or --serve).
    View(ViewArgs),
    /// Run the whole chain on the configured defaults: simulate, ingest, relate, audit,
    /// train, embed, cluster, operators, evaluate static.
    Demo(DemoArgs),
    /// The results tables as Markdown, from evaluations: `report record` keeps a run's
    /// evaluations as a small JSON record, `report tables` makes the tables (mean and
    /// spread over demonstration sets, Wilson intervals, the paper's figures beside).
    Report(ReportArgs),
    /// Export the run's dataset (simulated demonstrations or ingested bags) in another
    /// tool's format: `export lerobot OUT` (dataset/ → OUT).
    Export(ExportArgs),
    /// Print the resolved configuration (defaults merged with --config) as TOML, after
    /// checking every value as the stages would (a bad one exits 2, naming its key).
    Config(ConfigArgs),
}

/// What `unbolt demo` runs, each step as its subcommand on the configured defaults.
pub fn demo_chain() -> Vec<Command> {
    vec![
        Command::Simulate(SimulateArgs::default()),
        Command::Ingest(IngestArgs::default()),
        Command::Relate(RelateArgs {}),
        Command::Audit(AuditArgs {}),
        Command::Train(TrainArgs::default()),
        Command::Embed(EmbedArgs {}),
        Command::Cluster(ClusterArgs {}),
        Command::Operators(OperatorsArgs {}),
        Command::Evaluate(EvaluateArgs::of(ExperimentArg::Static)),
    ]
}

/// What `evaluate ablation` runs again with α = 0 on a copy of the dataset and
/// relations.
pub fn learn_and_evaluate_chain() -> Vec<Command> {
    demo_chain()
        .into_iter()
        .skip_while(|c| !matches!(c, Command::Train(_)))
        .collect()
}

/// What `evaluate learning-curve` runs in each point's run directory: the demonstrations
/// recorded and ingested, ours and the clone learned, both experiments evaluated.
pub fn learning_curve_chain() -> Vec<Command> {
    let mut chain: Vec<Command> = demo_chain()
        .into_iter()
        .filter(|c| !matches!(c, Command::Audit(_) | Command::Evaluate(_)))
        .collect();
    chain.push(Command::Imitate(ImitateArgs::default()));
    chain.push(Command::Evaluate(EvaluateArgs::of(ExperimentArg::Static)));
    chain.push(Command::Evaluate(EvaluateArgs::of(ExperimentArg::Dynamic)));
    chain
}

impl Verb for SimulateArgs {
    const NAME: &'static str = stage::SIMULATE;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        stages::simulate(cx.global, cx.config, self.shards.sharding())
    }
}

impl Verb for IngestArgs {
    const NAME: &'static str = stage::INGEST;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        stages::ingest(cx.global, cx.config, &self.inputs, self.shards.sharding())
    }
}

impl Verb for InspectArgs {
    const NAME: &'static str = "inspect";
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        stages::inspect(cx.global, cx.config, self)
    }
}

impl Verb for RelateArgs {
    const NAME: &'static str = stage::RELATE;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        stages::relate(cx.global, cx.config)
    }
}

impl Verb for AuditArgs {
    const NAME: &'static str = stage::AUDIT;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        stages::audit(cx.global, !cx.chained)
    }
}

impl Verb for TrainArgs {
    const NAME: &'static str = stage::TRAIN;
    const NETWORK: bool = true;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        cx.network.train(cx, self)
    }
}

impl Verb for EmbedArgs {
    const NAME: &'static str = stage::EMBED;
    const NETWORK: bool = true;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        cx.network.embed(cx, self)
    }
}

impl Verb for ImitateArgs {
    const NAME: &'static str = stage::IMITATE;
    const NETWORK: bool = true;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        cx.network.imitate(cx, self)
    }
}

impl Verb for ClusterArgs {
    const NAME: &'static str = stage::CLUSTER;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        stages::cluster(cx.global, cx.config)
    }
}

impl Verb for OperatorsArgs {
    const NAME: &'static str = stage::OPERATORS;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        stages::operators(cx.global)
    }
}

impl Verb for PlanArgs {
    const NAME: &'static str = "plan";
    const NETWORK: bool = true;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        cx.network.plan(cx, self)
    }
}

impl Verb for ExecuteArgs {
    const NAME: &'static str = "execute";
    const NETWORK: bool = true;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        cx.network.execute(cx, self)
    }
}

impl Verb for EvaluateArgs {
    const NAME: &'static str = stage::EVALUATE;
    const NETWORK: bool = true;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        cx.network.evaluate(cx, self)
    }
}

impl Verb for CellArgs {
    const NAME: &'static str = "cell";
    // unbolt-ros links the agent, hence libtorch.
    const NETWORK: bool = true;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        cx.network.cell(cx, self)
    }
}

impl Verb for AgentArgs {
    const NAME: &'static str = "agent";
    const NETWORK: bool = true;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        cx.network.agent(cx, self)
    }
}

impl Verb for ViewArgs {
    const NAME: &'static str = "view";
    fn runs_network(&self) -> bool {
        matches!(self.what, ViewWhat::Training { .. })
    }
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        match &self.what {
            ViewWhat::Episode { id, out } => view::episode(cx.global, id, view::sink_of(out)),
            ViewWhat::Latents { out } => view::latents(cx.global, view::sink_of(out)),
            ViewWhat::Training { out } => cx.network.view_training(cx, out),
        }
    }
}

impl Verb for DemoArgs {
    const NAME: &'static str = "demo";
    const NETWORK: bool = true;
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        // One writer for the whole chain: no other process slips in between stages.
        let run_dir = unbolt_run::RunDir::new(&cx.global.run_dir);
        let _lock = run_dir.lock(Self::NAME).map_err(|e| {
            crate::exit::classified(e, format!("locking {}", cx.global.run_dir.display()))
        })?;
        let chain = demo_chain();
        cx.step(cx.global, cx.config).run_chain(&chain)?;
        let names: Vec<&str> = chain.iter().map(Command::name).collect();
        tracing::info!("demo: ran {}", names.join(", "));
        Ok(())
    }
}

impl Verb for ReportArgs {
    const NAME: &'static str = "report";
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        stages::report(cx.global, &self.what)
    }
}

impl Verb for ExportArgs {
    const NAME: &'static str = "export";
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        match &self.format {
            crate::args::ExportFormat::Lerobot { out } => stages::export_lerobot(cx.global, out),
        }
    }
}

impl Verb for ConfigArgs {
    const NAME: &'static str = "config";
    fn run(&self, cx: &Context<'_>) -> anyhow::Result<()> {
        if self.reference {
            println!("{}", crate::reference::markdown()?);
        } else {
            cx.config
                .check()
                .map_err(|e| crate::exit::bad_config(e.into()))?;
            print!("{}", cx.config.to_toml()?);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn clap_knows_every_command_by_its_registered_name() {
        let cli = crate::args::Cli::command();
        let clap_names: Vec<&str> = cli.get_subcommands().map(|c| c.get_name()).collect();
        assert_eq!(clap_names, Command::NAMES);
    }

    #[test]
    fn the_chains_name_the_stages_in_pipeline_order() {
        let names = |c: Vec<Command>| c.iter().map(Command::name).collect::<Vec<_>>();
        assert_eq!(
            names(demo_chain()),
            [
                stage::SIMULATE,
                stage::INGEST,
                stage::RELATE,
                stage::AUDIT,
                stage::TRAIN,
                stage::EMBED,
                stage::CLUSTER,
                stage::OPERATORS,
                stage::EVALUATE
            ]
        );
        assert_eq!(
            names(learn_and_evaluate_chain()),
            [
                stage::TRAIN,
                stage::EMBED,
                stage::CLUSTER,
                stage::OPERATORS,
                stage::EVALUATE
            ]
        );
    }

    #[test]
    fn a_learning_curve_point_learns_both_policies_and_runs_both_experiments() {
        let names: Vec<&str> = learning_curve_chain().iter().map(Command::name).collect();
        assert_eq!(
            names,
            [
                stage::SIMULATE,
                stage::INGEST,
                stage::RELATE,
                stage::TRAIN,
                stage::EMBED,
                stage::CLUSTER,
                stage::OPERATORS,
                stage::IMITATE,
                stage::EVALUATE,
                stage::EVALUATE
            ]
        );
        let experiments: Vec<ExperimentArg> = learning_curve_chain()
            .iter()
            .filter_map(|c| match c {
                Command::Evaluate(a) => Some(a.experiment),
                _ => None,
            })
            .collect();
        assert_eq!(experiments, [ExperimentArg::Static, ExperimentArg::Dynamic]);
    }

    #[test]
    fn every_chain_step_that_runs_the_network_says_so() {
        for c in demo_chain() {
            let expected = matches!(
                c,
                Command::Train(_) | Command::Embed(_) | Command::Evaluate(_)
            );
            assert_eq!(c.runs_network(), expected, "{}", c.name());
        }
    }
}
