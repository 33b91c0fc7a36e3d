//! The configuration file: one TOML table per stage, each with documented defaults, so
//! that an empty file (or none) means "all defaults". Unknown keys are errors, so a typo
//! cannot silently fall back to a default.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};

/// Every stage's parameters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Topic names of demonstration logs (`[topics]`), shared by simulate and ingest.
    pub topics: unbolt_schemas::Topics,
    /// The simulator (`[sim.world]`, `[sim.primitives]`, `[sim.camera]`,
    /// `[sim.scenario]`, `[sim.recorder]`), shared by simulate, execute and evaluate.
    pub sim: unbolt_sim::SimParams,
    /// The simulate stage (`[simulate]`).
    pub simulate: unbolt_sim::SimulateParams,
    /// The ingest stage (`[ingest]`, `[ingest.image]`).
    pub ingest: unbolt_dataset::IngestParams,
    /// The relate stage (`[relate]`).
    pub relate: unbolt_dataset::RelateParams,
    /// The train stage (`[train]`, `[train.loss]`, `[train.jitter]`, `[train.arch]`).
    pub train: unbolt_params::TrainParams,
    /// The embed stage (`[embed]`).
    pub embed: unbolt_params::EmbedParams,
    /// The cluster stage (`[cluster]`, `[cluster.gmm]`).
    pub cluster: unbolt_symbols::ClusterParams,
    /// The planner (`[plan]`): depth, KL smoothing, goal and deviation ε, pruning.
    pub plan: unbolt_symbols::PlannerParams,
    /// Execution (`[execute]`): goal and step budget.
    pub execute: unbolt_params::ExecParams,
    /// The experiments (`[evaluate]`).
    pub evaluate: unbolt_params::EvalParams,
    /// The demonstration counts of `evaluate learning-curve` (`[learning_curve]`).
    pub learning_curve: unbolt_params::LearningCurveParams,
    /// The behaviour-cloning baseline (`[imitate]`, `[imitate.jitter]`).
    pub imitate: unbolt_params::ImitateParams,
    /// How `unbolt cell` and `unbolt agent` meet over ROS 2 (`[ros]`).
    pub ros: unbolt_params::RosParams,
}

impl Config {
    /// Reads `path`, or the defaults when there is none.
    pub fn load(path: Option<&Path>) -> anyhow::Result<Self> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading config {}", path.display()))?;
        toml::from_str(&text).with_context(|| format!("config {} is not valid", path.display()))
    }

    /// Checks every table as the stage that reads it checks it before it runs; the error
    /// names the first key whose value makes no sense.
    pub fn check(&self) -> Result<(), unbolt_run::ParamError> {
        use unbolt_run::{Check, ParamError, Params};
        Check::check(&self.sim).map_err(|e| match e {
            unbolt_sim::SimError::Param { name, reason } => ParamError::new(name, reason),
            other => ParamError::new("sim", other.to_string()),
        })?;
        self.simulate.check_declared()?;
        unbolt_dataset::IngestConfig {
            ingest: self.ingest.clone(),
            topics: self.topics.clone(),
        }
        .check()?;
        unbolt_dataset::RelateConfig {
            relate: self.relate,
        }
        .check()?;
        self.train.check()?;
        self.embed.check()?;
        Params::check(&self.cluster)?;
        Check::check(&self.plan).map_err(|e| e.into_param_error("plan"))?;
        Check::check(&self.execute)?;
        Params::check(&self.evaluate)?;
        self.learning_curve.check()?;
        self.imitate.check()?;
        Check::check(&self.ros)
    }

    /// The configuration as TOML.
    pub fn to_toml(&self) -> anyhow::Result<String> {
        toml::to_string_pretty(self).context("rendering the configuration as TOML")
    }

    /// The value at a dotted key (`train.loss.alpha`); `None` when the key is unset (an
    /// optional value without a default) or not a key of the configuration.
    pub fn get(&self, key: &str) -> anyhow::Result<Option<toml::Value>> {
        let mut value = toml::Value::try_from(self).context("rendering the configuration")?;
        for part in key.split('.') {
            match value.get(part) {
                Some(v) => value = v.clone(),
                None => return Ok(None),
            }
        }
        Ok(Some(value))
    }

    /// Sets the value at a dotted key from its text on the command line: a TOML value
    /// (`600`, `0.5`, `true`, `[1, 2]`, `"text"`), a bare word as a string (`static`,
    /// `AMID`), or nothing to unset the key (back to its default). The result must still
    /// be a valid configuration: an unknown key or a value of the wrong type is an error
    /// naming the key.
    pub fn set(&mut self, key: &str, raw: &str) -> anyhow::Result<()> {
        let mut root = toml::Value::try_from(&*self).context("rendering the configuration")?;
        let parts: Vec<&str> = key.split('.').collect();
        anyhow::ensure!(
            !key.is_empty() && parts.iter().all(|p| !p.is_empty()),
            "`{key}` is not a config key (keys look like train.loss.alpha)"
        );
        let (last, parents) = parts.split_last().context("an empty key")?;
        let mut table = root
            .as_table_mut()
            .context("the configuration is not a table")?;
        for (i, part) in parents.iter().enumerate() {
            let entry = table
                .entry((*part).to_owned())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = entry.as_table_mut().with_context(|| {
                format!(
                    "`{}` is a value, not a table of keys",
                    parts[..=i].join(".")
                )
            })?;
        }
        if raw.is_empty() {
            table.remove(*last);
        } else {
            table.insert((*last).to_owned(), parse_value(raw));
        }
        *self = root
            .try_into()
            .with_context(|| format!("`{key} = {raw}` does not fit the configuration"))?;
        Ok(())
    }
}

/// A config key reached through its field: its dotted name and typed access, made by
/// [`key!`](crate::key) from the field's path, so a flag that names a key the config does
/// not have does not compile, and its value is parsed as the field's own type.
#[derive(Clone, Copy)]
pub struct Key {
    /// The dotted name (`train.epochs`), as `--set` and the config file spell it.
    pub name: &'static str,
    /// Sets the field from its text on the command line (see [`set_field`]).
    pub set: fn(&mut Config, &str) -> anyhow::Result<()>,
    /// The field's value as TOML; `None` for an optional value that is unset.
    pub get: fn(&Config) -> Option<toml::Value>,
}

/// The [`Key`] of a field of [`Config`]: `key!(train.loss.alpha)`.
#[macro_export]
macro_rules! key {
    ($first:ident $(. $rest:ident)*) => {
        $crate::config::Key {
            name: concat!(stringify!($first) $(, ".", stringify!($rest))*),
            set: |c, raw| $crate::config::set_field(&mut c.$first $(.$rest)*, raw),
            get: |c| $crate::config::field_value(&c.$first $(.$rest)*),
        }
    };
}

/// Sets a field from its text on the command line, read as the field's type: a TOML
/// value (`600`, `0.5`, `true`, `[1, 2]`), else the text as a string (`static`, `AMID`,
/// and a name that looks like a number where the field is text). On failure the field is
/// unchanged.
pub fn set_field<T: serde::de::DeserializeOwned>(slot: &mut T, raw: &str) -> anyhow::Result<()> {
    let typed = parse_value(raw).try_into::<T>();
    *slot = match typed {
        Ok(v) => v,
        Err(e) => toml::Value::String(raw.to_owned())
            .try_into::<T>()
            .map_err(|_| anyhow::anyhow!("`{raw}` is not a valid value: {}", e.message()))?,
    };
    Ok(())
}

/// A field's value as TOML (`None` for an unset optional value).
pub fn field_value<T: Serialize>(v: &T) -> Option<toml::Value> {
    toml::Value::try_from(v).ok()
}

/// A command-line value as TOML: what parses as a TOML value is one, anything else is a
/// string.
fn parse_value(raw: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_owned()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_reaches_nested_keys_and_checks_types() {
        let mut c = Config::default();
        c.set("train.loss.alpha", "2.5").unwrap();
        c.set("simulate.episodes", "12").unwrap();
        c.set("sim.scenario.kind", "bolt-shift").unwrap();
        c.set("sim.scenario.static_type", "APMI").unwrap();
        c.set("cluster.k", "4").unwrap();
        assert_eq!(c.train.loss.alpha, 2.5);
        assert_eq!(c.simulate.episodes, 12);
        assert_eq!(c.sim.scenario.kind, unbolt_sim::ScenarioKind::BoltShift);
        assert_eq!(c.cluster.k, Some(4));
        c.set("cluster.k", "").unwrap();
        assert_eq!(c.cluster.k, None, "an empty value unsets the key");

        let err = format!("{:#}", c.set("simulate.episodes", "many").unwrap_err());
        assert!(err.contains("simulate.episodes"), "{err}");
        let err = format!("{:#}", c.set("simulate.episodez", "1").unwrap_err());
        assert!(err.contains("episodez"), "{err}");
        let err = format!("{:#}", c.set("simulate.episodes.x", "1").unwrap_err());
        assert!(err.contains("not a table"), "{err}");
        assert_eq!(c.simulate.episodes, 12, "a failed set changes nothing");
    }

    #[test]
    fn a_key_sets_its_field_as_its_type() {
        let mut c = Config::default();
        let episodes = crate::key!(simulate.episodes);
        assert_eq!(episodes.name, "simulate.episodes");
        (episodes.set)(&mut c, "12").unwrap();
        assert_eq!(c.simulate.episodes, 12);
        assert_eq!((episodes.get)(&c), Some(toml::Value::Integer(12)));
        let err = format!("{:#}", (episodes.set)(&mut c, "many").unwrap_err());
        assert!(err.contains("`many` is not a valid value"), "{err}");
        assert_eq!(c.simulate.episodes, 12, "a failed set changes nothing");
        let kind = crate::key!(sim.scenario.kind);
        (kind.set)(&mut c, "bolt-shift").unwrap();
        assert_eq!(c.sim.scenario.kind, unbolt_sim::ScenarioKind::BoltShift);
        let k = crate::key!(cluster.k);
        assert_eq!((k.get)(&c), None, "an unset optional value");
        (k.set)(&mut c, "4").unwrap();
        assert_eq!(c.cluster.k, Some(4));
        // A text field takes a name that looks like a number.
        (crate::key!(ros.namespace).set)(&mut c, "7").unwrap();
        assert_eq!(c.ros.namespace, "7");
    }

    #[test]
    fn the_defaults_pass_every_check_and_a_bad_value_is_named() {
        Config::default().check().unwrap();
        for (key, raw) in [
            ("execute.belief.trust", "1.7"),
            ("sim.camera.resolution_px", "3"),
            ("relate.pairs_cap", "2"),
            ("plan.max_depth", "0"),
            ("imitate.epochs", "0"),
            ("ros.domain_id", "300"),
        ] {
            let mut c = Config::default();
            c.set(key, raw).unwrap();
            assert_eq!(c.check().unwrap_err().key, key, "{key} = {raw}");
        }
    }

    #[test]
    fn get_renders_defaults() {
        let c = Config::default();
        assert_eq!(
            c.get("train.loss.alpha").unwrap(),
            Some(toml::Value::Float(c.train.loss.alpha))
        );
        assert_eq!(c.get("cluster.k").unwrap(), None);
        assert_eq!(c.get("no.such.key").unwrap(), None);
    }
}
