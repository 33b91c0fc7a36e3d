//! The topic names of demonstration logs. The simulator records on them and ingest reads
//! from them; both take them from the `[topics]` table of the config.

crate::params! {
    /// Topic names, with the defaults the simulator records on.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct Topics in "topics" {
        /// Camera images as `sensor_msgs/msg/Image`.
        pub image: String = "/camera/image_raw".into(),
        /// Camera images as `sensor_msgs/msg/CompressedImage`.
        pub compressed_image: String = "/camera/image_raw/compressed".into(),
        /// Action primitives (`unbolt_msgs/msg/ActionPrimitive`).
        pub action: String = "/unbolt/action".into(),
        /// Symbolic readings (`unbolt_msgs/msg/SymbolicReading`).
        pub symbol: String = "/unbolt/symbol".into(),
        /// Episode starts (`unbolt_msgs/msg/EpisodeStart`).
        pub episode_start: String = "/unbolt/episode_start".into(),
        /// Episode ends (`unbolt_msgs/msg/EpisodeEnd`).
        pub episode_end: String = "/unbolt/episode_end".into(),
        /// Simulator ground truth (`unbolt_msgs/msg/GroundTruth`).
        pub ground_truth: String = "/unbolt/ground_truth".into(),
    }
}
