//! Where a bag's episodes, primitives and camera images come from (`[ingest.source]`):
//! unbolt's own messages, a `std_msgs/msg/String` topic of primitive names, or a labels
//! table beside the bags. The two foreign kinds are read by [`crate::foreign`].

use std::collections::BTreeMap;
use unbolt_schemas::params;

use serde::{Deserialize, Serialize};
use unbolt_run::ParamError;
use unbolt_schemas::{Primitive, Symbol, Topics};

/// Where episodes and primitives come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// unbolt's own messages (`unbolt_msgs/msg/EpisodeStart`, `ActionPrimitive`, …) on
    /// the `[topics]`. The default.
    #[default]
    Unbolt,
    /// A topic (`action_topic`, `std_msgs/msg/String` or a string field of any message)
    /// whose messages name the primitive that has just ended (through `names`); episodes are one per bag, or run from a
    /// message on `episode_start_topic` to one on `episode_end_topic`.
    StringTopic,
    /// A labels table (`labels`, CSV or Parquet): one row per primitive with its bag,
    /// episode, start and end time and, optionally, the symbol it ended in.
    Labels,
}

params! {
    /// `[ingest.source]`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct SourceParams in "ingest.source" {
        /// Where episodes and primitives come from.
        pub kind: SourceKind = SourceKind::Unbolt,
        /// The camera topic (`sensor_msgs/msg/Image` or `CompressedImage`, either type spelling).
        /// Empty: `topics.image` and `topics.compressed_image`. Foreign kinds.
        pub camera_topic: String = String::new(),
        /// `string-topic`: the topic of primitive (and symbol) names: `std_msgs/msg/String`, or any
        /// message type with a string field (`action_field`).
        pub action_topic: String = String::new(),
        /// `string-topic`: the string field of the action topic's messages that holds the name,
        /// dotted for a nested one (`result.label`). The default is std_msgs String's; other
        /// types are read with the bag's own message definition.
        pub action_field: String = "data".into(),
        /// `string-topic`: a message on this topic starts an episode. Empty, with
        /// `episode_end_topic` empty too: each bag is one episode.
        pub episode_start_topic: String = String::new(),
        /// `string-topic`: a message on this topic ends the open episode.
        pub episode_end_topic: String = String::new(),
        /// `labels`: the labels table, a `.csv` or `.parquet` file with the columns `bag`,
        /// `episode`, `primitive`, `start_time_ns`, `end_time_ns` and optionally `symbol` (log
        /// times in ns since the epoch; `bag` is a bag file's stem or a bag directory's name). A
        /// relative path is taken from the working directory.
        pub labels: String = String::new(),
        /// The image that follows a primitive is the first camera image logged at or after the
        /// primitive's end, and at most this long after it.
        pub image_tolerance_ms: u64 = 500,
        /// 16-bit mono images (`mono16`, `16UC1`) are scaled to 8 bits as value × 255 / this
        /// (clamped); 0, the default, refuses them, since no scale fits every camera.
        pub mono16_max: u16 = 0,
        /// Names in the bags or the labels → the task's primitives (`Approach`, `Mate`, `Push`,
        /// `Insert`, `Disassemble`) or symbols (`s0`, `s1`, `s2`), e.g. `approach_bolt =
        /// "Approach"`. A name not in the table is taken as it is (case ignored, a primitive's
        /// letter too).
        pub names: BTreeMap<String, String> = BTreeMap::new(),
        /// The scenario recorded for these episodes.
        pub scenario: String = "recorded".into(),
    }
}

/// What a name in a bag or a labels table stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Word {
    /// A primitive.
    Primitive(Primitive),
    /// A symbolic reading.
    Symbol(Symbol),
}

impl SourceParams {
    /// Fails naming the first key whose value makes no sense for the kind.
    pub fn check(&self) -> Result<(), ParamError> {
        let need = |ok: bool, key: &str, why: &str| unbolt_run::ensure(ok, key, || why.to_owned());
        match self.kind {
            SourceKind::Unbolt => {}
            SourceKind::StringTopic => {
                need(
                    !self.action_topic.is_empty(),
                    "ingest.source.action_topic",
                    "kind string-topic needs the topic of primitive names",
                )?;
                need(
                    !self.action_field.is_empty(),
                    "ingest.source.action_field",
                    "name the string field that holds the primitive's name (default data)",
                )?;
                need(
                    self.episode_start_topic.is_empty() == self.episode_end_topic.is_empty(),
                    "ingest.source.episode_end_topic",
                    "give both episode_start_topic and episode_end_topic, or neither (one episode per bag)",
                )?;
            }
            SourceKind::Labels => need(
                !self.labels.is_empty(),
                "ingest.source.labels",
                "kind labels needs the labels table (a .csv or .parquet file)",
            )?,
        }
        need(
            self.image_tolerance_ms > 0,
            "ingest.source.image_tolerance_ms",
            "must be at least 1 ms",
        )?;
        for (name, word) in &self.names {
            if parse_word(word).is_none() {
                return Err(ParamError::new(
                    format!("ingest.source.names.{name}"),
                    format!(
                        "`{word}` is neither a primitive (Approach, Mate, Push, Insert, Disassemble) nor a symbol (s0, s1, s2)"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// What `name` stands for: through `names`, else the name itself.
    pub fn word(&self, name: &str) -> Option<Word> {
        let name = name.trim();
        parse_word(self.names.get(name).map_or(name, String::as_str))
    }

    /// The camera's topics: `camera_topic` for a foreign source that names one, else
    /// `topics.image` and `topics.compressed_image`.
    pub fn camera_topics<'a>(&'a self, topics: &'a Topics) -> Vec<&'a str> {
        if self.kind == SourceKind::Unbolt || self.camera_topic.is_empty() {
            vec![&topics.image, &topics.compressed_image]
        } else {
            vec![&self.camera_topic]
        }
    }

    /// The image tolerance in ns.
    pub fn tolerance_ns(&self) -> i64 {
        i64::try_from(self.image_tolerance_ms.saturating_mul(1_000_000)).unwrap_or(i64::MAX)
    }
}

/// A primitive (its name or letter, any case) or a symbol.
fn parse_word(word: &str) -> Option<Word> {
    let word = word.trim();
    Primitive::ALL
        .into_iter()
        .find(|p| p.name().eq_ignore_ascii_case(word) || word == p.letter().to_string())
        .map(Word::Primitive)
        .or_else(|| {
            Symbol::ALL
                .into_iter()
                .find(|s| s.name().eq_ignore_ascii_case(word))
                .map(Word::Symbol)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_map_through_the_table_or_stand_for_themselves() {
        let mut p = SourceParams {
            kind: SourceKind::StringTopic,
            action_topic: "/cell/primitive".into(),
            ..SourceParams::default()
        };
        p.names.insert("approach_bolt".into(), "Approach".into());
        p.names.insert("bolt_out".into(), "s2".into());
        p.check().unwrap();
        assert_eq!(
            p.word("approach_bolt"),
            Some(Word::Primitive(Primitive::Approach))
        );
        assert_eq!(p.word(" insert "), Some(Word::Primitive(Primitive::Insert)));
        assert_eq!(p.word("M"), Some(Word::Primitive(Primitive::Mate)));
        assert_eq!(p.word("bolt_out"), Some(Word::Symbol(Symbol::S2)));
        assert_eq!(p.word("wave"), None);
        p.names.insert("wave".into(), "Wave".into());
        assert_eq!(p.check().unwrap_err().key, "ingest.source.names.wave");
    }

    #[test]
    fn each_kind_needs_its_keys() {
        let labels = SourceParams {
            kind: SourceKind::Labels,
            ..SourceParams::default()
        };
        assert_eq!(labels.check().unwrap_err().key, "ingest.source.labels");
        let string = SourceParams {
            kind: SourceKind::StringTopic,
            action_topic: "/a".into(),
            episode_start_topic: "/start".into(),
            ..SourceParams::default()
        };
        assert_eq!(
            string.check().unwrap_err().key,
            "ingest.source.episode_end_topic"
        );
        SourceParams::default().check().unwrap();
    }
}
