//! The interface between the agent and a cell (docs/guide/ros2.md): the Rust mirrors of
//! `unbolt_msgs/action/RunPrimitive` and `unbolt_msgs/srv/StartEpisode` (CDR through
//! serde, in the `.action` / `.srv` field order), the names of the topics, the action and
//! the service, and the QoS of each.

use ros2_client::names::NameError;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    ActionTypeName, Message, MessageTypeName, Name, QosProfile, ServiceTypeName, action,
};
use serde::{Deserialize, Serialize};
use unbolt_params::{CameraTransport, RosParams};
use unbolt_schemas::{CompressedImageMsg, EpisodeStartMsg, ImageMsg, MessageType, TimeMsg, Topics};

/// The ROS 2 package of unbolt's own types.
pub const PACKAGE: &str = "unbolt_msgs";

/// `unbolt_msgs/action/RunPrimitive` goal.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunPrimitiveGoal {
    /// The episode the primitive belongs to.
    pub episode_id: String,
    /// 1 for the first primitive.
    pub step: u32,
    /// Approach, Mate, Push, Insert or Disassemble.
    pub primitive: String,
}

/// `unbolt_msgs/action/RunPrimitive` result.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunPrimitiveResult {
    /// The primitive ran to completion.
    pub done: bool,
    /// Why not, as one word: [`Refusal::name`]; empty when done.
    pub fault: String,
    /// Why not, in words.
    pub reason: String,
    /// "s1" or "s2" when the primitive ended in a symbolic reading; empty when the camera
    /// shows what follows.
    pub reading: String,
    /// When the primitive finished: the first image stamped at or after it shows what
    /// followed.
    pub settled: TimeMsg,
}

/// `unbolt_msgs/action/RunPrimitive` feedback.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunPrimitiveFeedback {
    /// What the cell is doing.
    pub phase: String,
}

/// `unbolt_msgs/srv/StartEpisode` request.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StartEpisodeRequest {
    /// The episode's index under the simulated cell's seed (a real cell may ignore it).
    pub index: u64,
}

/// `unbolt_msgs/srv/StartEpisode` response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartEpisodeResponse {
    /// The cell started the episode.
    pub accepted: bool,
    /// Why not.
    pub reason: String,
    /// The episode, as a demonstration log opens it.
    pub start: EpisodeStartMsg,
}

impl Message for RunPrimitiveGoal {}
impl Message for RunPrimitiveResult {}
impl Message for RunPrimitiveFeedback {}
impl Message for StartEpisodeRequest {}
impl Message for StartEpisodeResponse {}

/// Why a cell did not run a goal, as the result's `fault` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The goal's episode is not the cell's current one: the cell restarted, or no
    /// episode was started.
    UnknownEpisode,
    /// The goal's step is not the next step of the episode.
    WrongStep,
    /// Not a primitive's name.
    UnknownPrimitive,
    /// The cell tried and failed (a real cell's hardware fault, a stop).
    Failed,
}

impl Refusal {
    /// The word in the result's `fault`.
    pub fn name(self) -> &'static str {
        match self {
            Self::UnknownEpisode => "unknown-episode",
            Self::WrongStep => "wrong-step",
            Self::UnknownPrimitive => "unknown-primitive",
            Self::Failed => "failed",
        }
    }

    /// The refusal a result's `fault` names (an unknown word is a failure).
    pub fn parse(word: &str) -> Self {
        [
            Self::UnknownEpisode,
            Self::WrongStep,
            Self::UnknownPrimitive,
        ]
        .into_iter()
        .find(|r| r.name() == word)
        .unwrap_or(Self::Failed)
    }
}

/// Every name of the interface, from `[ros]` and `[topics]`.
#[derive(Debug, Clone)]
pub struct Names {
    /// The camera's topic (raw or compressed, by `ros.camera`).
    pub camera: Name,
    /// How images travel on it.
    pub camera_transport: CameraTransport,
    /// The primitive action.
    pub run_primitive: Name,
    /// The episode service.
    pub start_episode: Name,
    /// The agent's belief topic.
    pub belief: Name,
    /// The agent's monitoring topics, as demonstration logs name them.
    pub action: Name,
    /// Symbolic readings.
    pub symbol: Name,
    /// Episode starts.
    pub episode_start: Name,
    /// Episode ends.
    pub episode_end: Name,
}

impl Names {
    /// The names `ros` and `topics` give.
    pub fn new(ros: &RosParams, topics: &Topics) -> Result<Self, NameError> {
        let own =
            |base: &str| Name::parse(&format!("{}/{base}", ros.namespace.trim_end_matches('/')));
        let camera_topic = match ros.camera {
            CameraTransport::Raw => &topics.image,
            CameraTransport::Compressed => &topics.compressed_image,
        };
        Ok(Self {
            camera: Name::parse(camera_topic)?,
            camera_transport: ros.camera,
            run_primitive: own("run_primitive")?,
            start_episode: own("start_episode")?,
            belief: own("belief")?,
            action: Name::parse(&topics.action)?,
            symbol: Name::parse(&topics.symbol)?,
            episode_start: Name::parse(&topics.episode_start)?,
            episode_end: Name::parse(&topics.episode_end)?,
        })
    }
}

/// A message type's ROS 2 name (`pkg/msg/Type`).
pub fn message_type(full: &str) -> MessageTypeName {
    let mut parts = full.split('/');
    let package = parts.next().unwrap_or_default();
    let name = parts.next_back().unwrap_or_default();
    MessageTypeName::new(package, name)
}

/// ros2-client's mapping for `ros.service_mapping`.
pub fn service_mapping(ros: &RosParams) -> ros2_client::ServiceMapping {
    match ros.service_mapping {
        unbolt_params::ServiceMapping::Enhanced => ros2_client::ServiceMapping::Enhanced,
        unbolt_params::ServiceMapping::Cyclone => ros2_client::ServiceMapping::Cyclone,
    }
}

/// `unbolt_msgs/action/RunPrimitive`.
pub fn run_primitive_type() -> ActionTypeName {
    ActionTypeName::new(PACKAGE, "RunPrimitive")
}

/// `unbolt_msgs/srv/StartEpisode`.
pub fn start_episode_type() -> ServiceTypeName {
    ServiceTypeName::new(PACKAGE, "StartEpisode")
}

/// The camera's topic on `node`, of the type `names.camera_transport` says.
pub fn camera_topic(
    node: &mut ros2_client::Node,
    names: &Names,
) -> Result<ros2_client::dds::rustdds::Topic, crate::RosError> {
    let ty = match names.camera_transport {
        CameraTransport::Raw => MessageType::IMAGE,
        CameraTransport::Compressed => MessageType::COMPRESSED_IMAGE,
    };
    node.create_topic(&names.camera, message_type(ty.name), &camera_qos())
        .map_err(|e| crate::RosError::dds(format!("the camera topic {}", names.camera), e))
}

/// The camera's QoS: ROS 2's sensor-data profile (best effort, volatile, the last five
/// images).
pub fn camera_qos() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 5 })
}

/// Commands, services and monitoring topics: reliable, volatile.
pub fn reliable_qos(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// The action's QoS as a client uses it: ROS 2's defaults (reliable services and
/// feedback, transient-local status).
pub fn action_client_qos() -> action::ActionClientQosPolicies {
    let service = reliable_qos(10);
    action::ActionClientQosPolicies {
        goal_service: service.clone(),
        result_service: service.clone(),
        cancel_service: service.clone(),
        feedback_subscription: service.clone(),
        status_subscription: service.durability(Durability::TransientLocal),
    }
}

/// The action's QoS as a server uses it.
pub fn action_server_qos() -> action::ActionServerQosPolicies {
    let service = reliable_qos(10);
    action::ActionServerQosPolicies {
        goal_service: service.clone(),
        result_service: service.clone(),
        cancel_service: service.clone(),
        feedback_publisher: service.clone(),
        status_publisher: reliable_qos(1).durability(Durability::TransientLocal),
    }
}

/// A camera image as it travels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CameraImage {
    /// `sensor_msgs/msg/Image`.
    Raw(ImageMsg),
    /// `sensor_msgs/msg/CompressedImage`.
    Compressed(CompressedImageMsg),
}

impl CameraImage {
    /// Its stamp.
    pub fn stamp(&self) -> TimeMsg {
        match self {
            Self::Raw(m) => m.header.stamp,
            Self::Compressed(m) => m.header.stamp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_read_back_and_an_unknown_word_is_a_failure() {
        for r in [
            Refusal::UnknownEpisode,
            Refusal::WrongStep,
            Refusal::UnknownPrimitive,
            Refusal::Failed,
        ] {
            assert_eq!(Refusal::parse(r.name()), r);
        }
        assert_eq!(Refusal::parse("jammed"), Refusal::Failed);
    }

    #[test]
    fn the_default_names_are_the_documented_ones() {
        let names = Names::new(&RosParams::default(), &Topics::default()).unwrap();
        assert_eq!(names.camera.to_string(), "/camera/image_raw");
        assert_eq!(names.run_primitive.to_string(), "/unbolt/run_primitive");
        assert_eq!(names.start_episode.to_string(), "/unbolt/start_episode");
        assert_eq!(names.belief.to_string(), "/unbolt/belief");
        let image = message_type("sensor_msgs/msg/Image");
        assert_eq!(image.dds_msg_type(), "sensor_msgs::msg::dds_::Image_");
        assert_eq!(
            message_type(unbolt_schemas::MessageType::BELIEF.name).dds_msg_type(),
            "unbolt_msgs::msg::dds_::Belief_"
        );
    }
}
