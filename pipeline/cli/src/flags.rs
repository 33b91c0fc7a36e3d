//! Flags that are shortcuts for config keys, declared once: each names the subcommand
//! that takes it, its long name and the config field it sets (`key!(train.epochs)`, a
//! typed setter: a flag naming a field the config does not have does not compile). Its
//! help ends with the key and the key's default, taken from `Config::default()`, so the
//! help cannot disagree with the code; its value is parsed as the field's own type.
//! `--set KEY=VALUE` reaches every other key by its dotted name ([`Config::set`]).

use clap::builder::{PossibleValue, PossibleValuesParser};
use clap::{Arg, ArgAction, ArgMatches, Command};
use unbolt_schemas::Vocabulary;

use crate::args::{
    AgentArgs, CellArgs, ClusterArgs, EmbedArgs, EvaluateArgs, ExecuteArgs, ImitateArgs,
    IngestArgs, PlanArgs, RelateArgs, SimulateArgs, TrainArgs,
};
use crate::config::{Config, Key};
use crate::key;
use crate::registry::Verb;

/// One flag that sets a config key.
pub struct Flag {
    /// The subcommand that takes it.
    pub command: &'static str,
    /// Its long name (`--episodes`).
    pub long: &'static str,
    /// The config key it sets.
    pub key: Key,
    /// The value's placeholder in the help (empty for a switch).
    pub value_name: &'static str,
    /// What it does.
    pub help: &'static str,
    /// The values it accepts, when they are a fixed set.
    pub choices: Option<fn() -> Vec<PossibleValue>>,
    /// What its use unsets (the preset replaces `[train.arch]`).
    pub unsets: Option<fn(&mut Config)>,
}

impl Flag {
    const fn value(
        command: &'static str,
        long: &'static str,
        key: Key,
        value_name: &'static str,
        help: &'static str,
    ) -> Self {
        Self {
            command,
            long,
            key,
            value_name,
            help,
            choices: None,
            unsets: None,
        }
    }

    const fn choice(
        command: &'static str,
        long: &'static str,
        key: Key,
        value_name: &'static str,
        help: &'static str,
        choices: fn() -> Vec<PossibleValue>,
    ) -> Self {
        Self {
            choices: Some(choices),
            ..Self::value(command, long, key, value_name, help)
        }
    }

    const fn switch(
        command: &'static str,
        long: &'static str,
        key: Key,
        help: &'static str,
    ) -> Self {
        Self::value(command, long, key, "", help)
    }

    /// The value's own name when `raw` is an alias of one of the choices (AMID → AMI).
    fn canonical(&self, raw: &str) -> String {
        self.choices
            .and_then(|choices| {
                choices()
                    .into_iter()
                    .find(|v| v.matches(raw, false))
                    .map(|v| v.get_name().to_owned())
            })
            .unwrap_or_else(|| raw.to_owned())
    }

    fn is_switch(&self) -> bool {
        self.value_name.is_empty() && self.choices.is_none()
    }

    /// The clap argument, its help ending with `[config: KEY, default: VALUE]`.
    fn arg(&self, defaults: &Config) -> Arg {
        let default = (self.key.get)(defaults).map_or_else(|| "none".to_owned(), |v| render(&v));
        let help = format!(
            "{} [config: {}, default: {default}]",
            self.help, self.key.name
        );
        let arg = Arg::new(self.long)
            .long(self.long)
            .help(help)
            .help_heading("Config shortcuts (each sets the key named; see also --set)");
        if self.is_switch() {
            return arg.action(ArgAction::SetTrue);
        }
        let arg = arg.action(ArgAction::Set);
        match self.choices {
            Some(choices) => arg
                .value_name(self.value_name)
                .value_parser(PossibleValuesParser::new(choices())),
            None => arg.value_name(self.value_name),
        }
    }
}

/// A config value as the help shows it: `600`, `0.5`, `static`, `[0.5, 1.0]`.
pub(crate) fn render(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The possible values of a library enum, with their help.
pub fn choices<T: Vocabulary>() -> Vec<PossibleValue> {
    T::ALL
        .iter()
        .map(|v| {
            PossibleValue::new(v.name())
                .help(v.help())
                .aliases(v.aliases().iter().copied())
        })
        .collect()
}

use unbolt_params::{CameraTransport, DeviceChoice, Goal, MemoryFormat, Precision, Preset};
use unbolt_sim::{ImageEncoding, ScenarioKind, StaticType};
use unbolt_symbols::KRule;

/// Every flag that is a config shortcut.
pub const FLAGS: &[Flag] = &[
    Flag::value(
        SimulateArgs::NAME,
        "episodes",
        key!(simulate.episodes),
        "N",
        "Demonstrations to generate.",
    ),
    Flag::value(
        SimulateArgs::NAME,
        "seed",
        key!(simulate.seed),
        "S",
        "Global seed; episode i is made from (seed, i) alone.",
    ),
    Flag::choice(
        SimulateArgs::NAME,
        "scenario",
        key!(sim.scenario.kind),
        "KIND",
        "Scenario family.",
        choices::<ScenarioKind>,
    ),
    Flag::choice(
        SimulateArgs::NAME,
        "type",
        key!(sim.scenario.static_type),
        "TYPE",
        "For static episodes, make every episode this type instead of the paper's mix (the full sequence is accepted too: AMID = AMI).",
        choices::<StaticType>,
    ),
    Flag::value(
        SimulateArgs::NAME,
        "sigma-mm",
        key!(sim.scenario.sigma_mm),
        "X",
        "σ of the bolt shift or obstacle placement, millimetres.",
    ),
    Flag::value(
        SimulateArgs::NAME,
        "resolution-px",
        key!(sim.camera.resolution_px),
        "PX",
        "Camera resolution, pixels (square): 64 for the CPU, 256 is the paper's.",
    ),
    Flag::choice(
        SimulateArgs::NAME,
        "encoding",
        key!(sim.camera.encoding),
        "ENCODING",
        "How images are logged.",
        choices::<ImageEncoding>,
    ),
    Flag::switch(
        IngestArgs::NAME,
        "skip-bad-episodes",
        key!(ingest.skip_bad_episodes),
        "Leave out incomplete or inconsistent episodes instead of failing; each skip is reported.",
    ),
    Flag::value(
        IngestArgs::NAME,
        "crop-px",
        key!(ingest.image.crop_px),
        "PX",
        "Crop a centred square of this many pixels from every image (the paper crops 180).",
    ),
    Flag::value(
        IngestArgs::NAME,
        "resize-px",
        key!(ingest.image.resize_px),
        "PX",
        "Resize every image to this square size after the crop (the paper resizes to 256).",
    ),
    Flag::value(
        RelateArgs::NAME,
        "pairs-cap",
        key!(relate.pairs_cap),
        "N",
        "Materialise every image pair up to this many; above it write a stratified sample of cap/3 per relation.",
    ),
    Flag::choice(
        RelateArgs::NAME,
        "retries",
        key!(relate.retries),
        "HOW",
        "What a retried primitive (MMID, PPMID) does to an image's class.",
        choices::<unbolt_dataset::Retries>,
    ),
    Flag::value(
        TrainArgs::NAME,
        "epochs",
        key!(train.epochs),
        "N",
        "Epochs (the paper trains 75).",
    ),
    Flag::choice(
        TrainArgs::NAME,
        "device",
        key!(train.device),
        "DEVICE",
        "Where to train: auto picks CUDA when libtorch sees a device.",
        choices::<DeviceChoice>,
    ),
    Flag::choice(
        TrainArgs::NAME,
        "precision",
        key!(train.precision),
        "PRECISION",
        "The forward passes' arithmetic: bf16 runs convolutions and matrix products in bfloat16 (libtorch autocast; weights, gradients and loss stay fp32).",
        choices::<Precision>,
    ),
    Flag::choice(
        TrainArgs::NAME,
        "memory-format",
        key!(train.memory_format),
        "FORMAT",
        "How images and convolution weights lie in memory while training: channels-last takes oneDNN's NHWC kernels (a faster step on CPUs with AVX-512 and no AMX, other rounding); the saved weights are contiguous either way.",
        choices::<MemoryFormat>,
    ),
    Flag {
        unsets: Some(|c| c.train.arch = None),
        ..Flag::choice(
            TrainArgs::NAME,
            "preset",
            key!(train.preset),
            "PRESET",
            "Architecture preset; replaces any [train.arch] values. It changes the network only (input size, modules): the paper's recipe also needs --epochs 75 --set train.learning_rate=1e-4 --precision fp32 (batch 24 is the default), simulate --resolution-px 256 and ingest --resize-px 256 --crop-px 180.",
            choices::<Preset>,
        )
    },
    Flag::value(
        TrainArgs::NAME,
        "alpha",
        key!(train.loss.alpha),
        "X",
        "Weight of the relation loss; 0 trains a plain β-VAE, the ablation.",
    ),
    Flag::choice(
        EmbedArgs::NAME,
        "device",
        key!(embed.device),
        "DEVICE",
        "Where to run the encoder.",
        choices::<DeviceChoice>,
    ),
    Flag::value(
        ImitateArgs::NAME,
        "epochs",
        key!(imitate.epochs),
        "N",
        "Epochs of the behaviour-cloning policy.",
    ),
    Flag::choice(
        ImitateArgs::NAME,
        "device",
        key!(imitate.device),
        "DEVICE",
        "Where to train it.",
        choices::<DeviceChoice>,
    ),
    Flag::switch(
        EvaluateArgs::NAME,
        "imitation",
        key!(evaluate.imitation),
        "Also run the behaviour-cloning policy (`unbolt imitate`) on every static and dynamic episode.",
    ),
    Flag::value(
        ClusterArgs::NAME,
        "k",
        key!(cluster.k),
        "K",
        "Use this number of clusters instead of the rule's choice.",
    ),
    Flag::choice(
        ClusterArgs::NAME,
        "rule",
        key!(cluster.rule),
        "RULE",
        "The rule that chooses the states.",
        choices::<KRule>,
    ),
    Flag::value(
        ClusterArgs::NAME,
        "k-min",
        key!(cluster.k_min),
        "K",
        "Smallest k of the sweep.",
    ),
    Flag::value(
        ClusterArgs::NAME,
        "k-max",
        key!(cluster.k_max),
        "K",
        "Largest k of the sweep.",
    ),
    Flag::value(
        ClusterArgs::NAME,
        "threshold",
        key!(cluster.incorrect_threshold),
        "X",
        "Highest incorrect-sequence rate (0–1) a chosen k may have.",
    ),
    Flag::choice(
        ExecuteArgs::NAME,
        "scenario",
        key!(sim.scenario.kind),
        "KIND",
        "Scenario family.",
        choices::<ScenarioKind>,
    ),
    Flag::value(
        ExecuteArgs::NAME,
        "seed",
        key!(evaluate.seed),
        "S",
        "Seed of the episode (the evaluation seed, apart from the training demonstrations' simulate.seed).",
    ),
    Flag::choice(
        ExecuteArgs::NAME,
        "type",
        key!(sim.scenario.static_type),
        "TYPE",
        "For static episodes, this type instead of one drawn from the paper's mix.",
        choices::<StaticType>,
    ),
    Flag::value(
        ExecuteArgs::NAME,
        "sigma-mm",
        key!(sim.scenario.sigma_mm),
        "X",
        "σ of the bolt shift or obstacle placement, millimetres.",
    ),
    Flag::choice(
        ExecuteArgs::NAME,
        "goal",
        key!(execute.goal),
        "GOAL",
        "The goal.",
        choices::<Goal>,
    ),
    Flag::choice(
        CellArgs::NAME,
        "scenario",
        key!(sim.scenario.kind),
        "KIND",
        "Scenario family.",
        choices::<ScenarioKind>,
    ),
    Flag::value(
        CellArgs::NAME,
        "seed",
        key!(evaluate.seed),
        "S",
        "Seed of the cell's episodes: episode I is the episode evaluate runs as I under this seed.",
    ),
    Flag::value(
        CellArgs::NAME,
        "sigma-mm",
        key!(sim.scenario.sigma_mm),
        "X",
        "σ of the bolt shift or obstacle placement, millimetres.",
    ),
    Flag::value(
        CellArgs::NAME,
        "domain-id",
        key!(ros.domain_id),
        "D",
        "ROS 2 domain id.",
    ),
    Flag::choice(
        CellArgs::NAME,
        "camera",
        key!(ros.camera),
        "TRANSPORT",
        "How the camera's images travel.",
        choices::<CameraTransport>,
    ),
    Flag::value(
        AgentArgs::NAME,
        "domain-id",
        key!(ros.domain_id),
        "D",
        "ROS 2 domain id.",
    ),
    Flag::choice(
        AgentArgs::NAME,
        "camera",
        key!(ros.camera),
        "TRANSPORT",
        "How the camera's images travel.",
        choices::<CameraTransport>,
    ),
    Flag::choice(
        AgentArgs::NAME,
        "goal",
        key!(execute.goal),
        "GOAL",
        "The goal.",
        choices::<Goal>,
    ),
    Flag::choice(
        PlanArgs::NAME,
        "goal",
        key!(execute.goal),
        "GOAL",
        "The goal.",
        choices::<Goal>,
    ),
];

/// The command line with every config flag added to its subcommand.
pub fn command(base: Command) -> Command {
    let defaults = Config::default();
    FLAGS.iter().fold(base, |cmd, flag| {
        cmd.mut_subcommand(flag.command, |sub| sub.arg(flag.arg(&defaults)))
    })
}

/// Applies `--set KEY=VALUE` (in order), then the flags of the subcommand that ran.
pub fn apply(config: &mut Config, sets: &[String], matches: &ArgMatches) -> anyhow::Result<()> {
    for set in sets {
        let (key, raw) = set
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("--set {set}: expected KEY=VALUE"))?;
        config.set(key.trim(), raw.trim())?;
    }
    let Some((name, sub)) = matches.subcommand() else {
        return Ok(());
    };
    for flag in FLAGS.iter().filter(|f| f.command == name) {
        let raw = if flag.is_switch() {
            sub.get_flag(flag.long).then(|| "true".to_owned())
        } else {
            sub.get_one::<String>(flag.long)
                .map(|raw| flag.canonical(raw))
        };
        if let Some(raw) = raw {
            if let Some(unset) = flag.unsets {
                unset(config);
            }
            (flag.key.set)(config, &raw).map_err(|e| {
                e.context(format!("--{} {raw} (config: {})", flag.long, flag.key.name))
            })?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choice_names_are_the_config_names() {
        unbolt_schemas::assert_serde_names::<DeviceChoice>();
        unbolt_schemas::assert_serde_names::<Preset>();
        unbolt_schemas::assert_serde_names::<KRule>();
        unbolt_schemas::assert_serde_names::<unbolt_dataset::Retries>();
        unbolt_schemas::assert_serde_names::<Goal>();
    }

    #[test]
    fn every_flag_belongs_to_a_registered_command() {
        for flag in FLAGS {
            assert!(
                crate::registry::Command::NAMES.contains(&flag.command),
                "--{}: no command {}",
                flag.long,
                flag.command
            );
        }
    }

    /// The name a flag's key shows (in its help, and that `--set` takes) is its field's:
    /// the typed setter and `--set NAME=…` give the same configuration.
    #[test]
    fn every_flag_key_is_named_as_its_field() {
        let defaults = Config::default();
        for flag in FLAGS {
            let name = flag.key.name;
            assert_eq!(
                defaults.get(name).unwrap(),
                (flag.key.get)(&defaults),
                "--{}: {name}",
                flag.long
            );
            let raw = match ((flag.key.get)(&defaults), flag.choices) {
                (_, Some(choices)) => choices()[1.min(choices().len() - 1)].get_name().to_owned(),
                (Some(v), None) if flag.is_switch() => (!v.as_bool().unwrap_or(false)).to_string(),
                (Some(v), None) => render(&v),
                (None, None) => "1".to_owned(),
            };
            let (mut typed, mut by_name) = (defaults.clone(), defaults.clone());
            (flag.key.set)(&mut typed, &raw)
                .unwrap_or_else(|e| panic!("--{} {raw} ({name}): {e:#}", flag.long));
            by_name
                .set(name, &raw)
                .unwrap_or_else(|e| panic!("--set {name}={raw}: {e:#}"));
            assert_eq!(typed, by_name, "--{} {raw}", flag.long);
        }
    }

    #[test]
    fn the_preset_flag_unsets_the_architecture() {
        let defaults = Config::default();
        let mut c = defaults.clone();
        c.train.arch = Some(unbolt_params::ArchParams::preset(Preset::Paper));
        let preset = FLAGS.iter().find(|f| f.long == "preset").unwrap();
        (preset.unsets.unwrap())(&mut c);
        assert_eq!(c.train.arch, None);
    }
}
