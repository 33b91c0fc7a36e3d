//! The MCAP recorder, writing episodes the way `ros2 bag record -s mcap` does: profile
//! `ros2`, one `ros2msg` schema per message type (its definition with dependencies
//! appended), CDR messages, rosbag2's QoS metadata on every channel, zstd chunks.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde::Serialize;
use unbolt_schemas::{
    ActionPrimitiveMsg, CompressedImageMsg, EpisodeEndMsg, EpisodeStartMsg, GroundTruthMsg,
    HeaderMsg, MessageType, Primitive, SymbolicReadingMsg, TimeMsg, Topics, schema_text,
};

use crate::SimError;
use crate::episode::{EpisodeLog, GroundTruth, Observation};
use crate::params::ImageEncoding;
use crate::render::RgbImage;

/// The QoS profile rosbag2 records for a default publisher (reliable, volatile, keep
/// last), as YAML in the channel's `offered_qos_profiles` metadata.
const OFFERED_QOS_PROFILES: &str = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";

/// The camera's optical frame, written in image headers.
pub const CAMERA_FRAME: &str = "eye_in_hand_camera_optical_frame";

/// How long each primitive takes in simulated time (drives log times only).
fn duration_nanos(primitive: Primitive) -> u64 {
    let ms: u64 = match primitive {
        Primitive::Approach => 4000,
        Primitive::Mate => 2000,
        Primitive::Push => 3000,
        Primitive::Insert => 2000,
        Primitive::Disassemble => 5000,
    };
    ms * 1_000_000
}

struct Channels {
    image: u16,
    action: u16,
    symbol: u16,
    start: u16,
    end: u16,
    truth: u16,
}

/// A ROS 2 MCAP file as `ros2 bag record -s mcap` writes it: profile `ros2`, one
/// `ros2msg` schema per channel's type, CDR messages, rosbag2's QoS metadata on every
/// channel, zstd chunks compressed on one thread (the bytes do not depend on the
/// machine).
pub struct Ros2Bag<W: Write + Seek> {
    writer: mcap::Writer<W>,
    sequence: u32,
}

impl<W: Write + Seek> Ros2Bag<W> {
    /// Starts a file on `out`, written by `library` (e.g. "unbolt-sim 0.1.0").
    pub fn new(out: W, library: &str, chunk_size_bytes: u64) -> Result<Self, SimError> {
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .library(library)
            .compression(Some(mcap::Compression::Zstd))
            // One compression thread: the output must not depend on the machine.
            .compression_threads(0)
            .chunk_size(Some(chunk_size_bytes));
        Ok(Self {
            writer: mcap::Writer::with_options(out, options)?,
            sequence: 0,
        })
    }

    /// Registers a channel of `ty` on `topic` and returns its id.
    pub fn channel(&mut self, ty: MessageType, topic: &str) -> Result<u16, SimError> {
        let metadata = BTreeMap::from([(
            "offered_qos_profiles".to_owned(),
            OFFERED_QOS_PROFILES.to_owned(),
        )]);
        let schema = schema_text(ty)?;
        let schema_id = self
            .writer
            .add_schema(ty.name, "ros2msg", schema.as_bytes())?;
        Ok(self
            .writer
            .add_channel(schema_id, topic, "cdr", &metadata)?)
    }

    /// Writes `msg` on `channel_id`, logged and published at `t_nanos`.
    pub fn write<T: Serialize>(
        &mut self,
        channel_id: u16,
        t_nanos: u64,
        msg: &T,
    ) -> Result<(), SimError> {
        let data = cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite)
            .map_err(|e| SimError::Cdr(e.to_string()))?;
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: t_nanos,
            publish_time: t_nanos,
        };
        self.writer.write_to_known_channel(&header, &data)?;
        Ok(())
    }

    /// Writes the summary and returns the output.
    pub fn finish(mut self) -> Result<W, SimError> {
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

/// Writes episodes into one MCAP file.
pub struct McapRecorder<W: Write + Seek> {
    bag: Ros2Bag<W>,
    channels: Channels,
    encoding: ImageEncoding,
}

impl<W: Write + Seek> McapRecorder<W> {
    /// Starts a file on `out`, registering the schemas and channels.
    pub fn new(
        out: W,
        topics: &Topics,
        encoding: ImageEncoding,
        chunk_size_bytes: u64,
    ) -> Result<Self, SimError> {
        let mut bag = Ros2Bag::new(
            out,
            concat!("unbolt-sim ", env!("CARGO_PKG_VERSION")),
            chunk_size_bytes,
        )?;
        let image = match encoding {
            ImageEncoding::Rgb8 => bag.channel(MessageType::IMAGE, &topics.image)?,
            ImageEncoding::Png => {
                bag.channel(MessageType::COMPRESSED_IMAGE, &topics.compressed_image)?
            }
        };
        let channels = Channels {
            image,
            action: bag.channel(MessageType::ACTION_PRIMITIVE, &topics.action)?,
            symbol: bag.channel(MessageType::SYMBOLIC_READING, &topics.symbol)?,
            start: bag.channel(MessageType::EPISODE_START, &topics.episode_start)?,
            end: bag.channel(MessageType::EPISODE_END, &topics.episode_end)?,
            truth: bag.channel(MessageType::GROUND_TRUTH, &topics.ground_truth)?,
        };
        Ok(Self {
            bag,
            channels,
            encoding,
        })
    }

    fn write<T: Serialize>(
        &mut self,
        channel_id: u16,
        t_nanos: u64,
        msg: &T,
    ) -> Result<(), SimError> {
        self.bag.write(channel_id, t_nanos, msg)
    }

    fn write_image(&mut self, t_nanos: u64, image: &RgbImage) -> Result<(), SimError> {
        let header = HeaderMsg {
            stamp: TimeMsg::from_nanos(t_nanos),
            frame_id: CAMERA_FRAME.to_owned(),
        };
        match self.encoding {
            ImageEncoding::Rgb8 => {
                let msg = image.to_image_msg(header);
                self.write(self.channels.image, t_nanos, &msg)
            }
            ImageEncoding::Png => {
                let msg = CompressedImageMsg {
                    header,
                    format: "png".into(),
                    data: image.to_png()?,
                };
                self.write(self.channels.image, t_nanos, &msg)
            }
        }
    }

    fn write_truth(
        &mut self,
        t_nanos: u64,
        episode_id: &str,
        truth: &GroundTruth,
    ) -> Result<(), SimError> {
        let o = truth.obstacle;
        let msg = GroundTruthMsg {
            stamp: TimeMsg::from_nanos(t_nanos),
            episode_id: episode_id.to_owned(),
            step: truth.step,
            bolt_offset_x_mm: truth.bolt_offset_mm[0],
            bolt_offset_y_mm: truth.bolt_offset_mm[1],
            misalignment_mm: truth.misalignment_mm,
            aligned: truth.aligned,
            blocked: truth.blocked,
            socket_fitted: truth.socket_fitted,
            bolt_removed: truth.bolt_removed,
            obstacle_present: o.is_some(),
            obstacle_offset_x_mm: o.map_or(0.0, |o| o.center_mm[0]),
            obstacle_offset_y_mm: o.map_or(0.0, |o| o.center_mm[1]),
            obstacle_length_mm: o.map_or(0.0, |o| o.length_mm),
            obstacle_width_mm: o.map_or(0.0, |o| o.width_mm),
            obstacle_yaw_rad: o.map_or(0.0, |o| o.yaw_rad),
        };
        self.write(self.channels.truth, t_nanos, &msg)
    }

    /// Writes one episode starting at `start_nanos`: EpisodeStart, the s0 reading, then
    /// for each step the primitive, its observation and the ground truth, and
    /// EpisodeEnd.
    pub fn write_episode(&mut self, log: &EpisodeLog, start_nanos: u64) -> Result<(), SimError> {
        let id = log.info.episode_id.as_str();
        let stamp = TimeMsg::from_nanos;
        let mut t = start_nanos;
        let start = EpisodeStartMsg {
            stamp: stamp(t),
            episode_id: id.to_owned(),
            scenario: log.info.scenario.name().to_owned(),
            seed: log.info.seed,
            episode_index: log.info.index,
            sigma_mm: log.info.sigma_mm,
            requested_type: log
                .info
                .requested_type
                .map(|t| t.name().to_owned())
                .unwrap_or_default(),
        };
        self.write(self.channels.start, t, &start)?;
        for step in &log.steps {
            if let Some(primitive) = step.action {
                t += 500_000_000;
                let msg = ActionPrimitiveMsg {
                    stamp: stamp(t),
                    episode_id: id.to_owned(),
                    step: step.step,
                    primitive: primitive.name().to_owned(),
                };
                self.write(self.channels.action, t, &msg)?;
                t += duration_nanos(primitive);
            } else {
                t += 1_000_000;
            }
            match &step.observation {
                Observation::Image(image) => self.write_image(t, image)?,
                Observation::Symbol(symbol) => {
                    let msg = SymbolicReadingMsg {
                        stamp: stamp(t),
                        episode_id: id.to_owned(),
                        step: step.step,
                        symbol: symbol.name().to_owned(),
                    };
                    self.write(self.channels.symbol, t, &msg)?;
                }
            }
            self.write_truth(t, id, &step.truth)?;
        }
        t += 1_000_000;
        let end = EpisodeEndMsg {
            stamp: stamp(t),
            episode_id: id.to_owned(),
            sequence_type: log.sequence_type().to_string(),
            num_actions: log.sequence_type().primitives().len() as u32,
            final_symbol: log.final_symbol().name().to_owned(),
        };
        self.write(self.channels.end, t, &end)
    }

    /// Writes the summary and returns the output.
    pub fn finish(self) -> Result<W, SimError> {
        self.bag.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::demonstrate;
    use crate::params::SimParams;
    use crate::summary_order::canonicalise_summary;
    use std::collections::BTreeMap;
    use std::io::Cursor;
    use unbolt_schemas::ImageMsg;

    fn record(params: &SimParams, episodes: u64) -> (Vec<u8>, Vec<EpisodeLog>) {
        let params = unbolt_run::Check::checked(params.clone()).unwrap();
        let logs: Vec<EpisodeLog> = (0..episodes)
            .map(|i| demonstrate(&params, 0.0, 8, i).unwrap())
            .collect();
        let mut rec = McapRecorder::new(
            Cursor::new(Vec::new()),
            &Topics::default(),
            params.camera.encoding,
            1 << 16,
        )
        .unwrap();
        for (i, log) in logs.iter().enumerate() {
            rec.write_episode(log, 1_000_000_000_000 + i as u64 * 100_000_000_000)
                .unwrap();
        }
        let mut out = rec.finish().unwrap();
        canonicalise_summary(&mut out).unwrap();
        (out.into_inner(), logs)
    }

    #[test]
    fn messages_round_trip_with_counts_per_topic() {
        let params = SimParams::default();
        let (bytes, logs) = record(&params, 12);
        let mut per_topic: BTreeMap<String, usize> = BTreeMap::new();
        let mut actions = Vec::new();
        let mut images = 0;
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            assert_eq!(message.channel.message_encoding, "cdr");
            let schema = message.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "ros2msg");
            *per_topic.entry(message.channel.topic.clone()).or_default() += 1;
            match schema.name.as_str() {
                "unbolt_msgs/msg/ActionPrimitive" => {
                    let msg: ActionPrimitiveMsg = cdr::deserialize(&message.data).unwrap();
                    actions.push((msg.episode_id, msg.step, msg.primitive));
                }
                "sensor_msgs/msg/Image" => {
                    let msg: ImageMsg = cdr::deserialize(&message.data).unwrap();
                    assert_eq!(
                        (msg.width, msg.height, msg.step, msg.encoding.as_str()),
                        (64, 64, 192, "rgb8")
                    );
                    assert_eq!(msg.data.len(), 64 * 64 * 3);
                    assert_eq!(msg.header.frame_id, CAMERA_FRAME);
                    images += 1;
                }
                _ => {}
            }
        }
        let steps: usize = logs.iter().map(|l| l.steps.len()).sum();
        let n_actions: usize = logs
            .iter()
            .map(|l| l.sequence_type().primitives().len())
            .sum();
        let n_images: usize = logs
            .iter()
            .flat_map(|l| &l.steps)
            .filter(|s| matches!(s.observation, Observation::Image(_)))
            .count();
        let t = Topics::default();
        assert_eq!(per_topic[&t.episode_start], 12);
        assert_eq!(per_topic[&t.episode_end], 12);
        assert_eq!(per_topic[&t.action], n_actions);
        assert_eq!(per_topic[&t.ground_truth], steps);
        assert_eq!(per_topic[&t.image] + per_topic[&t.symbol], steps);
        assert_eq!(images, n_images);
        let expected: Vec<_> = logs
            .iter()
            .flat_map(|l| {
                l.steps.iter().filter_map(|s| {
                    s.action
                        .map(|a| (l.info.episode_id.clone(), s.step, a.name().to_owned()))
                })
            })
            .collect();
        assert_eq!(actions, expected);
    }

    #[test]
    fn the_summary_has_the_ros2_profile_and_qos_metadata() {
        let params = SimParams::default();
        let (bytes, _) = record(&params, 2);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(
            !summary.chunk_indexes.is_empty(),
            "the messages are in chunks"
        );
        assert!(
            summary
                .chunk_indexes
                .iter()
                .all(|c| c.compression == "zstd")
        );
        assert_eq!(summary.channels.len(), 6);
        for channel in summary.channels.values() {
            assert!(channel.metadata["offered_qos_profiles"].contains("reliability: 1"));
        }
        assert_eq!(&bytes[..8], b"\x89MCAP0\r\n");
    }

    #[test]
    fn recording_twice_gives_the_same_bytes_and_a_valid_summary_crc() {
        let params = SimParams::default();
        let (a, _) = record(&params, 4);
        let (b, _) = record(&params, 4);
        assert!(a == b, "two recordings differ");
        // The reader checks the summary CRC.
        let summary = mcap::Summary::read(&a).unwrap().unwrap();
        let ids: Vec<u16> = summary
            .channels
            .keys()
            .copied()
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        assert_eq!(ids.len(), 6);
    }

    #[test]
    fn png_encoding_writes_compressed_images() {
        let mut params = SimParams::default();
        params.camera.encoding = ImageEncoding::Png;
        let (bytes, _) = record(&params, 3);
        let mut found = 0;
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            if message.channel.topic == Topics::default().compressed_image {
                let msg: CompressedImageMsg = cdr::deserialize(&message.data).unwrap();
                assert_eq!(msg.format, "png");
                assert_eq!(&msg.data[1..4], b"PNG");
                found += 1;
            }
        }
        assert!(found > 0);
    }
}
