//! The topic names of demonstration logs. The simulator records on them and ingest reads
//! from them; both take them from the `[topics]` table of the config.

use serde::{Deserialize, Serialize};

/// Topic names, with the defaults the simulator records on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Topics {
    /// Camera images as `sensor_msgs/msg/Image`. Default `/camera/image_raw`.
    pub image: String,
    /// Camera images as `sensor_msgs/msg/CompressedImage`. Default
    /// `/camera/image_raw/compressed`.
    pub compressed_image: String,
    /// Action primitives (`unbolt_msgs/msg/ActionPrimitive`). Default `/unbolt/action`.
    pub action: String,
    /// Symbolic readings (`unbolt_msgs/msg/SymbolicReading`). Default `/unbolt/symbol`.
    pub symbol: String,
    /// Episode starts (`unbolt_msgs/msg/EpisodeStart`). Default `/unbolt/episode_start`.
    pub episode_start: String,
    /// Episode ends (`unbolt_msgs/msg/EpisodeEnd`). Default `/unbolt/episode_end`.
    pub episode_end: String,
    /// Simulator ground truth (`unbolt_msgs/msg/GroundTruth`). Default
    /// `/unbolt/ground_truth`.
    pub ground_truth: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            image: "/camera/image_raw".into(),
            compressed_image: "/camera/image_raw/compressed".into(),
            action: "/unbolt/action".into(),
            symbol: "/unbolt/symbol".into(),
            episode_start: "/unbolt/episode_start".into(),
            episode_end: "/unbolt/episode_end".into(),
            ground_truth: "/unbolt/ground_truth".into(),
        }
    }
}
