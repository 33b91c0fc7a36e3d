//! The configuration reference (`docs/guide/configuration.md`, between its
//! `config:reference` markers), generated from the `params!` declarations: every
//! table, every key with its default (as `unbolt config` prints it), the values it may
//! take where its declaration gives a range, and its doc.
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
        table::<unbolt_schemas::Topics>(),
        table::<unbolt_sim::WorldParams>(),
        table::<unbolt_sim::PrimitiveParams>(),
        table::<unbolt_sim::CameraParams>(),
        table::<unbolt_sim::ScenarioParams>(),
        table::<unbolt_sim::RecorderParams>(),
        table::<unbolt_sim::SimulateParams>(),
        table::<unbolt_dataset::IngestParams>(),
        table::<unbolt_dataset::ImagePrep>(),
        table::<unbolt_dataset::SourceParams>(),
        table::<unbolt_dataset::RelateParams>(),
        table::<unbolt_params::TrainParams>(),
        table::<unbolt_params::LossParams>(),
        table::<unbolt_params::JitterParams>(),
        table::<unbolt_params::EmbedParams>(),
        table::<unbolt_symbols::ClusterParams>(),
        table::<unbolt_symbols::GmmParams>(),
        table::<unbolt_symbols::DiscoveryParams>(),
        table::<unbolt_symbols::PlannerParams>(),
        table::<unbolt_params::ExecParams>(),
        table::<unbolt_params::BeliefParams>(),
        table::<unbolt_params::EvalParams>(),
        table::<unbolt_params::LearningCurveParams>(),
        table::<unbolt_params::ImitateParams>(),
        table::<unbolt_params::RosParams>(),
    ]
}

/// A table's dotted name and keys, from its declaration.
fn table<T: Documented>() -> (&'static str, &'static [FieldDoc]) {
    (T::TABLE, T::FIELDS)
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
        let mut table = MarkdownTable::new(["key", "default", "valid", "meaning"]);
        for field in fields
            .iter()
            .filter(|f| !is_table(&format!("{name}.{}", f.key)))
        {
            let key = format!("{name}.{}", field.key);
            let default = match defaults.get(&key)? {
                Some(v) => format!("`{}`", crate::flags::render(&v)),
                None => "unset".to_owned(),
            };
            let valid = field.valid.map_or_else(String::new, |v| v.to_string());
            table.row([
                format!("`{}`", field.key),
                default,
                valid,
                one_line(field.doc),
            ]);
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
