//! The agent's record of a live run: a ROS 2 MCAP bag in the demonstration format (the
//! camera images the agent grounded as `sensor_msgs/msg/Image` rgb8, the primitives,
//! the symbolic readings, the episodes' starts and ends, on `[topics]`), plus the
//! agent's `Belief` topic, so that `unbolt ingest` reads a live run like a
//! demonstration. Messages are logged at the time the agent saw or sent them.
//!
//! The bag is built in memory and written whole when the run ends (also after Ctrl-C),
//! so a file that exists is complete.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use unbolt_schemas::{
    ActionPrimitiveMsg, BeliefMsg, EpisodeEndMsg, EpisodeStartMsg, HeaderMsg, MessageType,
    SymbolicReadingMsg, TimeMsg, Topics,
};
use unbolt_sim::{CAMERA_FRAME, RgbImage, Ros2Bag};

use crate::RosError;

/// The chunk size of the agent's bag (bytes).
const CHUNK_SIZE_BYTES: u64 = 4 * 1024 * 1024;

struct Channels {
    image: u16,
    action: u16,
    symbol: u16,
    start: u16,
    end: u16,
    belief: u16,
}

/// The bag being recorded.
pub(crate) struct LiveBag {
    dest: PathBuf,
    bag: Ros2Bag<Cursor<Vec<u8>>>,
    channels: Channels,
}

impl LiveBag {
    /// Starts the bag that will be written at `dest`.
    pub(crate) fn new(dest: &Path, topics: &Topics, belief_topic: &str) -> Result<Self, RosError> {
        let mut bag = Ros2Bag::new(
            Cursor::new(Vec::new()),
            concat!("unbolt-ros ", env!("CARGO_PKG_VERSION")),
            CHUNK_SIZE_BYTES,
        )?;
        let channels = Channels {
            image: bag.channel(MessageType::IMAGE, &topics.image)?,
            action: bag.channel(MessageType::ACTION_PRIMITIVE, &topics.action)?,
            symbol: bag.channel(MessageType::SYMBOLIC_READING, &topics.symbol)?,
            start: bag.channel(MessageType::EPISODE_START, &topics.episode_start)?,
            end: bag.channel(MessageType::EPISODE_END, &topics.episode_end)?,
            belief: bag.channel(MessageType::BELIEF, belief_topic)?,
        };
        Ok(Self {
            dest: dest.to_path_buf(),
            bag,
            channels,
        })
    }

    pub(crate) fn start(&mut self, msg: &EpisodeStartMsg) -> Result<(), RosError> {
        Ok(self
            .bag
            .write(self.channels.start, msg.stamp.to_nanos(), msg)?)
    }

    pub(crate) fn action(&mut self, msg: &ActionPrimitiveMsg) -> Result<(), RosError> {
        Ok(self
            .bag
            .write(self.channels.action, msg.stamp.to_nanos(), msg)?)
    }

    pub(crate) fn symbol(&mut self, msg: &SymbolicReadingMsg) -> Result<(), RosError> {
        Ok(self
            .bag
            .write(self.channels.symbol, msg.stamp.to_nanos(), msg)?)
    }

    pub(crate) fn end(&mut self, msg: &EpisodeEndMsg) -> Result<(), RosError> {
        Ok(self
            .bag
            .write(self.channels.end, msg.stamp.to_nanos(), msg)?)
    }

    pub(crate) fn belief(&mut self, msg: &BeliefMsg) -> Result<(), RosError> {
        Ok(self
            .bag
            .write(self.channels.belief, msg.stamp.to_nanos(), msg)?)
    }

    /// The image the agent grounded, stamped `stamp`.
    pub(crate) fn image(&mut self, image: &RgbImage, stamp: TimeMsg) -> Result<(), RosError> {
        let msg = image.to_image_msg(HeaderMsg {
            stamp,
            frame_id: CAMERA_FRAME.to_owned(),
        });
        Ok(self
            .bag
            .write(self.channels.image, stamp.to_nanos(), &msg)?)
    }

    /// Writes the bag whole; returns its path.
    pub(crate) fn finish(self) -> Result<PathBuf, RosError> {
        let bytes = self.bag.finish()?.into_inner();
        Ok(
            unbolt_run::write_atomic(&self.dest, &bytes)
                .map_err(unbolt_run::ArtifactError::from)?,
        )
    }
}
