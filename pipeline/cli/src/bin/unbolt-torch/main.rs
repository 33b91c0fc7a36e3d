//! `unbolt-torch`: the command line linked with libtorch. It runs every command; the
//! front binary `unbolt` hands it those that run the network (see the library's lib.rs).
//! What it adds to the library is [`Torch`], the commands behind `registry::Network`.

mod acting;
mod network;
mod ros;
mod traces;

use std::process::ExitCode;

use unbolt::args::{
    AgentArgs, CellArgs, EmbedArgs, EvaluateArgs, ExecuteArgs, ImitateArgs, PlanArgs, TrainArgs,
    ViewSinkArgs,
};
use unbolt::registry::{Context, Network};
use unbolt::view;

fn main() -> ExitCode {
    let invocation = unbolt::parse();
    let result = unbolt::check_front_build()
        .and_then(|()| invocation.configure())
        .and_then(|config| unbolt::run(&invocation.cli, &config, &Torch));
    unbolt::finish(result)
}

/// The network commands, with libtorch.
struct Torch;

impl Network for Torch {
    fn train(&self, cx: &Context<'_>, args: &TrainArgs) -> anyhow::Result<()> {
        network::train(cx.global, cx.config, args.resume)
    }

    fn embed(&self, cx: &Context<'_>, _: &EmbedArgs) -> anyhow::Result<()> {
        network::embed(cx.global, cx.config)
    }

    fn imitate(&self, cx: &Context<'_>, _: &ImitateArgs) -> anyhow::Result<()> {
        network::imitate(cx.global, cx.config)
    }

    fn plan(&self, cx: &Context<'_>, args: &PlanArgs) -> anyhow::Result<()> {
        acting::plan(cx.global, cx.config, args)
    }

    fn execute(&self, cx: &Context<'_>, args: &ExecuteArgs) -> anyhow::Result<()> {
        acting::execute(cx.global, cx.config, args)
    }

    fn evaluate(&self, cx: &Context<'_>, args: &EvaluateArgs) -> anyhow::Result<()> {
        acting::evaluate_command(cx, args)
    }

    fn cell(&self, cx: &Context<'_>, args: &CellArgs) -> anyhow::Result<()> {
        ros::cell(cx, args)
    }

    fn agent(&self, cx: &Context<'_>, args: &AgentArgs) -> anyhow::Result<()> {
        ros::agent(cx, args)
    }

    fn view_training(&self, cx: &Context<'_>, out: &ViewSinkArgs) -> anyhow::Result<()> {
        traces::training(cx.global, cx.config, view::sink_of(out))
    }
}
