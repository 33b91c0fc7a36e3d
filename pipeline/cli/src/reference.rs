//! The configuration reference (`docs/guide/configuration.md`, between its
//! `config:reference` markers), generated from the `params!` declarations: every
//! table, every key with its default (as `unbolt config` prints it) and its doc.
//! `unbolt config --reference` prints it; a test keeps the guide current.

use unbolt_schemas::{Documented, FieldDoc, MarkdownTable};

use crate::config::Config;

/// Where the generated part of the guide begins.
pub const BEGIN: &str = "<!-- config:reference:begin -->";
/// Where it ends.
pub const END: &str = "<!-- config:reference:end -->";

/// Every documented config table, by its dotted name, in the order `unbolt config`
/// prints them. (`[train.arch]` is absent by default: its keys are the presets',
/// `ArchParams`.)
pub fn tables() -> Vec<(&'static str, &'static [FieldDoc])> {
    vec![
        ("topics", unbolt_schemas::Topics::FIELDS),
        ("sim.world", unbolt_sim::WorldParams::FIELDS),
        ("sim.primitives", unbolt_sim::PrimitiveParams::FIELDS),
        ("sim.camera", unbolt_sim::CameraParams::FIELDS),
        ("sim.scenario", unbolt_sim::ScenarioParams::FIELDS),
        ("sim.recorder", unbolt_sim::RecorderParams::FIELDS),
        ("simulate", unbolt_sim::SimulateParams::FIELDS),
        ("ingest", unbolt_dataset::IngestParams::FIELDS),
        ("ingest.image", unbolt_dataset::ImagePrep::FIELDS),
        ("ingest.source", unbolt_dataset::SourceParams::FIELDS),
        ("relate", unbolt_dataset::RelateParams::FIELDS),
        ("train", unbolt_params::TrainParams::FIELDS),
        ("train.loss", unbolt_params::LossParams::FIELDS),
        ("train.jitter", unbolt_params::JitterParams::FIELDS),
        ("embed", unbolt_params::EmbedParams::FIELDS),
        ("cluster", unbolt_symbols::ClusterParams::FIELDS),
        ("cluster.gmm", unbolt_symbols::GmmParams::FIELDS),
        ("cluster.discovery", unbolt_symbols::DiscoveryParams::FIELDS),
        ("plan", unbolt_symbols::PlannerParams::FIELDS),
        ("execute", unbolt_params::ExecParams::FIELDS),
        ("execute.belief", unbolt_params::BeliefParams::FIELDS),
        ("evaluate", unbolt_params::EvalParams::FIELDS),
        ("ros", unbolt_params::RosParams::FIELDS),
    ]
}

/// The reference, as the guide holds it between the markers.
pub fn markdown() -> anyhow::Result<String> {
    let defaults = Config::default();
    let mut out = String::from(
        "The tables and keys, generated from their declarations (`unbolt config --reference`). \
         Defaults are as `unbolt config` prints them; a key without one is unset by default.\n",
    );
    let tables = tables();
    // A key that is a table of its own has its own section.
    let is_table = |dotted: &str| tables.iter().any(|(name, _)| *name == dotted);
    for &(name, fields) in &tables {
        let mut table = MarkdownTable::new(["key", "default", "meaning"]);
        for field in fields
            .iter()
            .filter(|f| !is_table(&format!("{name}.{}", f.key)))
        {
            let key = format!("{name}.{}", field.key);
            let default = match defaults.get(&key)? {
                Some(v) => format!("`{}`", crate::flags::render(&v)),
                None => "unset".to_owned(),
            };
            table.row([format!("`{}`", field.key), default, one_line(field.doc)]);
        }
        out.push_str(&format!("\n### `[{name}]`\n\n{table}"));
    }
    Ok(out)
}

/// A doc comment as one line of a table cell.
fn one_line(doc: &str) -> String {
    doc.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// `text` with the part between the markers replaced by `generated`; `None` when the
/// markers are missing.
pub fn replace_between_markers(text: &str, generated: &str) -> Option<String> {
    let start = text.find(BEGIN)? + BEGIN.len();
    let end = start + text[start..].find(END)?;
    Some(format!("{}\n{generated}\n{}", &text[..start], &text[end..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The config's keys that are tables' keys (leaves), dotted, as `unbolt config`
    /// prints them.
    fn leaf_keys(value: &toml::Value, prefix: &str, out: &mut Vec<String>) {
        let Some(table) = value.as_table() else {
            return;
        };
        for (k, v) in table {
            let dotted = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            let documented_table = tables().iter().any(|(name, _)| *name == dotted);
            if v.is_table() && (prefix.is_empty() || documented_table) {
                leaf_keys(v, &dotted, out);
            } else {
                out.push(dotted);
            }
        }
    }

    #[test]
    fn every_key_of_the_config_is_documented_and_every_documented_key_exists() {
        let defaults = toml::Value::try_from(Config::default()).unwrap();
        let mut keys = Vec::new();
        leaf_keys(&defaults, "", &mut keys);
        let documented: Vec<String> = tables()
            .iter()
            .flat_map(|(name, fields)| fields.iter().map(move |f| format!("{name}.{}", f.key)))
            .collect();
        for key in &keys {
            assert!(
                documented.contains(key),
                "{key} has no declaration in the reference"
            );
        }
        for (key, ty) in tables().iter().flat_map(|(name, fields)| {
            fields
                .iter()
                .map(move |f| (format!("{name}.{}", f.key), f.ty))
        }) {
            // Optional keys are unset by default, nested tables have their own section.
            let known = keys.contains(&key)
                || ty.starts_with("Option<")
                || tables().iter().any(|(name, _)| *name == key);
            assert!(known, "{key} is documented but not a key of the config");
        }
    }

    #[test]
    fn the_guide_holds_the_current_reference() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../docs/guide/configuration.md"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let expected = replace_between_markers(&text, &markdown().unwrap())
            .expect("the guide has the config:reference markers");
        assert!(
            text == expected,
            "docs/guide/configuration.md is not current: replace what lies between its markers with the output of `unbolt config --reference`"
        );
    }
}
