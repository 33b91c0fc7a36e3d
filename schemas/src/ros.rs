//! The ROS 2 messages of demonstration logs: Rust mirrors of the `.msg` files (serialised
//! as CDR through serde), and the `ros2msg` schema text that MCAP files carry, generated
//! from those same `.msg` files.

use serde::{Deserialize, Serialize};

/// A message type whose definition text this crate holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageType {
    /// The full ROS 2 name, e.g. `unbolt_msgs/msg/ActionPrimitive`.
    pub name: &'static str,
    /// The `.msg` file's text.
    pub definition: &'static str,
}

macro_rules! msg_file {
    ($pkg:literal, $ty:literal, $dir:literal) => {
        MessageType {
            name: concat!($pkg, "/msg/", $ty),
            definition: include_str!(concat!("../ros/", $dir, $pkg, "/msg/", $ty, ".msg")),
        }
    };
}

impl MessageType {
    /// `builtin_interfaces/msg/Time`.
    pub const TIME: Self = msg_file!("builtin_interfaces", "Time", "deps/");
    /// `std_msgs/msg/Header`.
    pub const HEADER: Self = msg_file!("std_msgs", "Header", "deps/");
    /// `sensor_msgs/msg/Image`.
    pub const IMAGE: Self = msg_file!("sensor_msgs", "Image", "deps/");
    /// `sensor_msgs/msg/CompressedImage`.
    pub const COMPRESSED_IMAGE: Self = msg_file!("sensor_msgs", "CompressedImage", "deps/");
    /// `unbolt_msgs/msg/ActionPrimitive`.
    pub const ACTION_PRIMITIVE: Self = msg_file!("unbolt_msgs", "ActionPrimitive", "");
    /// `unbolt_msgs/msg/SymbolicReading`.
    pub const SYMBOLIC_READING: Self = msg_file!("unbolt_msgs", "SymbolicReading", "");
    /// `unbolt_msgs/msg/EpisodeStart`.
    pub const EPISODE_START: Self = msg_file!("unbolt_msgs", "EpisodeStart", "");
    /// `unbolt_msgs/msg/EpisodeEnd`.
    pub const EPISODE_END: Self = msg_file!("unbolt_msgs", "EpisodeEnd", "");
    /// `unbolt_msgs/msg/GroundTruth`.
    pub const GROUND_TRUTH: Self = msg_file!("unbolt_msgs", "GroundTruth", "");
    /// `unbolt_msgs/msg/Belief`.
    pub const BELIEF: Self = msg_file!("unbolt_msgs", "Belief", "");

    /// Every type this crate knows.
    pub const ALL: [Self; 10] = [
        Self::TIME,
        Self::HEADER,
        Self::IMAGE,
        Self::COMPRESSED_IMAGE,
        Self::ACTION_PRIMITIVE,
        Self::SYMBOLIC_READING,
        Self::EPISODE_START,
        Self::EPISODE_END,
        Self::GROUND_TRUTH,
        Self::BELIEF,
    ];

    /// The type called `name` (`pkg/msg/Type` or `pkg/Type`).
    pub fn by_name(name: &str) -> Option<Self> {
        let full = normalise(name);
        Self::ALL.into_iter().find(|t| t.name == full)
    }

    fn package(&self) -> &'static str {
        self.name.split('/').next().unwrap_or("")
    }
}

/// A `.msg` definition refers to a type this crate does not hold.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("message type {referrer} uses {missing}, whose definition is not known")]
pub struct SchemaError {
    /// The type whose definition has the reference.
    pub referrer: String,
    /// The referenced type.
    pub missing: String,
}

const SEPARATOR: &str =
    "================================================================================";

const PRIMITIVE_TYPES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// The `ros2msg` schema text of `ty`, as `ros2 bag record` writes it into MCAP: the
/// type's own definition, then each type it depends on (depth first, each once), after a
/// line of 80 `=` and a `MSG: pkg/Type` line.
pub fn schema_text(ty: MessageType) -> Result<String, SchemaError> {
    let mut text = ty.definition.trim_end().to_owned();
    let mut seen = vec![ty.name];
    append_dependencies(ty, &mut seen, &mut text)?;
    text.push('\n');
    Ok(text)
}

fn append_dependencies(
    ty: MessageType,
    seen: &mut Vec<&'static str>,
    text: &mut String,
) -> Result<(), SchemaError> {
    for field_type in field_types(ty.definition) {
        if PRIMITIVE_TYPES.contains(&field_type) {
            continue;
        }
        let qualified = if field_type == "Header" {
            "std_msgs/Header".to_owned()
        } else if field_type.contains('/') {
            field_type.to_owned()
        } else {
            format!("{}/{field_type}", ty.package())
        };
        let dep = MessageType::by_name(&qualified).ok_or_else(|| SchemaError {
            referrer: ty.name.to_owned(),
            missing: qualified.clone(),
        })?;
        if seen.contains(&dep.name) {
            continue;
        }
        seen.push(dep.name);
        text.push('\n');
        text.push_str(SEPARATOR);
        text.push_str("\nMSG: ");
        text.push_str(&dep.name.replace("/msg/", "/"));
        text.push('\n');
        text.push_str(dep.definition.trim_end());
        append_dependencies(dep, seen, text)?;
    }
    Ok(())
}

/// The field types of a definition, array suffixes removed; constants are skipped.
fn field_types(definition: &str) -> impl Iterator<Item = &str> {
    definition.lines().filter_map(|line| {
        let line = line.split('#').next().unwrap_or("").trim();
        let mut words = line.split_whitespace();
        let ty = words.next()?;
        let rest = words.next()?;
        if rest.contains('=') || words.next().is_some_and(|w| w.starts_with('=')) {
            return None;
        }
        Some(ty.split('[').next().unwrap_or(ty))
    })
}

fn normalise(name: &str) -> String {
    match name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, ty] => format!("{pkg}/msg/{ty}"),
        _ => name.to_owned(),
    }
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TimeMsg {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl TimeMsg {
    /// The time `t_nanos` nanoseconds after the Unix epoch.
    pub fn from_nanos(t_nanos: u64) -> Self {
        Self {
            sec: i32::try_from(t_nanos / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (t_nanos % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the Unix epoch (negative times clamp to 0).
    pub fn to_nanos(self) -> u64 {
        u64::try_from(self.sec).unwrap_or(0) * 1_000_000_000 + u64::from(self.nanosec)
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct HeaderMsg {
    /// Acquisition time.
    pub stamp: TimeMsg,
    /// The frame the data is in.
    pub frame_id: String,
}

/// `sensor_msgs/msg/Image`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageMsg {
    /// Time and optical frame.
    pub header: HeaderMsg,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding, e.g. `rgb8`.
    pub encoding: String,
    /// 1 when multi-byte pixel values are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// The pixels, `step * height` bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CompressedImageMsg {
    /// Time and optical frame.
    pub header: HeaderMsg,
    /// `png` or `jpeg` (optionally followed by `; …` parameters).
    pub format: String,
    /// The encoded image.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `unbolt_msgs/msg/ActionPrimitive`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActionPrimitiveMsg {
    /// When execution started.
    pub stamp: TimeMsg,
    /// The episode.
    pub episode_id: String,
    /// 1 for the first primitive.
    pub step: u32,
    /// The primitive's name.
    pub primitive: String,
}

/// `unbolt_msgs/msg/SymbolicReading`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SymbolicReadingMsg {
    /// When observed.
    pub stamp: TimeMsg,
    /// The episode.
    pub episode_id: String,
    /// The step observed (0 for s0).
    pub step: u32,
    /// `s0`, `s1` or `s2`.
    pub symbol: String,
}

/// `unbolt_msgs/msg/EpisodeStart`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStartMsg {
    /// When the episode started.
    pub stamp: TimeMsg,
    /// The episode.
    pub episode_id: String,
    /// static, bolt-shift, obstacle, or a free name.
    pub scenario: String,
    /// The global seed.
    pub seed: u64,
    /// The episode's index under the seed.
    pub episode_index: u64,
    /// The scenario's sigma (mm), 0 when unused.
    pub sigma_mm: f64,
    /// The requested static type, or empty.
    pub requested_type: String,
}

/// `unbolt_msgs/msg/EpisodeEnd`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeEndMsg {
    /// When the episode ended.
    pub stamp: TimeMsg,
    /// The episode.
    pub episode_id: String,
    /// The primitives' letters, e.g. AMID.
    pub sequence_type: String,
    /// Primitives executed.
    pub num_actions: u32,
    /// The last symbolic state reached.
    pub final_symbol: String,
}

/// `unbolt_msgs/msg/GroundTruth`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthMsg {
    /// When.
    pub stamp: TimeMsg,
    /// The episode.
    pub episode_id: String,
    /// The step it follows.
    pub step: u32,
    /// True bolt minus tool, x (mm).
    pub bolt_offset_x_mm: f64,
    /// True bolt minus tool, y (mm).
    pub bolt_offset_y_mm: f64,
    /// Length of the offset (mm).
    pub misalignment_mm: f64,
    /// Within the Insert tolerance.
    pub aligned: bool,
    /// An obstacle intrudes into the clearance zone.
    pub blocked: bool,
    /// s1.
    pub socket_fitted: bool,
    /// s2.
    pub bolt_removed: bool,
    /// Whether there is an obstacle.
    pub obstacle_present: bool,
    /// Obstacle centre minus true bolt, x (mm).
    pub obstacle_offset_x_mm: f64,
    /// Obstacle centre minus true bolt, y (mm).
    pub obstacle_offset_y_mm: f64,
    /// Obstacle length (mm).
    pub obstacle_length_mm: f64,
    /// Obstacle width (mm).
    pub obstacle_width_mm: f64,
    /// Obstacle yaw (rad).
    pub obstacle_yaw_rad: f64,
}

/// `unbolt_msgs/msg/Belief`: what the agent believes and plans after a step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeliefMsg {
    /// When the step's observation was grounded.
    pub stamp: TimeMsg,
    /// The episode.
    pub episode_id: String,
    /// The step it follows (1 for the first primitive).
    pub step: u32,
    /// The primitive just run.
    pub primitive: String,
    /// "image", or the symbolic reading.
    pub observed: String,
    /// The symbolic states, in the order of the distributions.
    pub states: Vec<String>,
    /// The filter's prediction (empty without the filter).
    pub prediction: Vec<f64>,
    /// The observation's likelihood (empty without the filter).
    pub likelihood: Vec<f64>,
    /// The belief planned from.
    pub posterior: Vec<f64>,
    /// Its entropy (bits).
    pub entropy_bits: f64,
    /// The image's log density under the operators' mixture (0 for a reading).
    pub log_density: f64,
    /// Below the floor of the images the operators were learned from.
    pub unfamiliar: bool,
    /// A new plan was made after this step.
    pub replanned: bool,
    /// The plan in force (what remains to run).
    pub plan: Vec<String>,
    /// The goal probability it predicts.
    pub plan_goal_probability: f64,
    /// The primitive run next; empty when the episode ends.
    pub next_primitive: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_schema_carries_its_dependencies_in_rosbag2_layout() {
        let text = schema_text(MessageType::IMAGE).unwrap();
        assert!(text.starts_with("# This message contains an uncompressed image"));
        let header_at = text
            .find("\nMSG: std_msgs/Header\n")
            .expect("Header appended");
        let time_at = text
            .find("\nMSG: builtin_interfaces/Time\n")
            .expect("Time appended");
        assert!(header_at < time_at, "depth first");
        assert_eq!(text.matches(SEPARATOR).count(), 2);
        assert!(text.contains(&format!("\n{SEPARATOR}\nMSG: std_msgs/Header")));
    }

    #[test]
    fn project_messages_depend_only_on_time() {
        for ty in [
            MessageType::ACTION_PRIMITIVE,
            MessageType::SYMBOLIC_READING,
            MessageType::EPISODE_START,
            MessageType::EPISODE_END,
            MessageType::GROUND_TRUTH,
        ] {
            let text = schema_text(ty).unwrap();
            assert_eq!(text.matches("\nMSG: ").count(), 1, "{}", ty.name);
            assert!(text.contains("MSG: builtin_interfaces/Time"));
        }
    }

    #[test]
    fn field_types_skip_comments_and_constants() {
        let def = "# c\nuint8 A=1\nint32 B = 2\nfloat64[] xs # trailing\nstd_msgs/Header h\nstring[<=3] s\n";
        assert_eq!(
            field_types(def).collect::<Vec<_>>(),
            ["float64", "std_msgs/Header", "string"]
        );
    }

    #[test]
    fn time_round_trips_through_nanos() {
        let t = TimeMsg::from_nanos(1_700_000_123_456_789_012);
        assert_eq!(t.to_nanos(), 1_700_000_123_456_789_012);
    }
}
