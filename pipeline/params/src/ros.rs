//! The `[ros]` config table: how `unbolt cell` and `unbolt agent` meet over ROS 2
//! (docs/guide/ros2.md).

use std::net::IpAddr;

use serde::{Deserialize, Serialize};
use unbolt_run::{Check, ParamError, ensure};
use unbolt_schemas::{Valid, params};

/// Which network interfaces DDS may use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RosNetwork {
    /// 127.0.0.1 only: discovery by unicast to the local host, no multicast. Nodes on
    /// other machines cannot see this one.
    #[default]
    Loopback,
    /// The interfaces whose addresses `ros.interfaces` lists (a cell's network):
    /// discovery by multicast on them, as ROS 2 nodes do by default.
    Interfaces,
}

unbolt_schemas::vocabulary!(RosNetwork {
    Loopback => "loopback": "127.0.0.1 only, unicast discovery on this host, no multicast",
    Interfaces => "interfaces": "the addresses in ros.interfaces (a cell's network, multicast discovery on them)",
});

/// How the camera's images travel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraTransport {
    /// `sensor_msgs/msg/Image` on `topics.image`.
    #[default]
    Raw,
    /// `sensor_msgs/msg/CompressedImage` (PNG or JPEG) on `topics.compressed_image`.
    Compressed,
}

unbolt_schemas::vocabulary!(CameraTransport {
    Raw => "raw": "sensor_msgs/msg/Image on topics.image",
    Compressed => "compressed": "sensor_msgs/msg/CompressedImage on topics.compressed_image",
});

/// How ROS 2 services and actions carry a request's identity over DDS: each ROS 2
/// middleware does it its own way, and the cell's driver and the agent must agree.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ServiceMapping {
    /// rmw_fastrtps (ROS 2's default middleware): the request id in the sample identity.
    #[default]
    Enhanced,
    /// rmw_cyclonedds: the request id in a header before the request.
    Cyclone,
}

unbolt_schemas::vocabulary!(ServiceMapping {
    Enhanced => "enhanced": "as rmw_fastrtps, ROS 2's default middleware",
    Cyclone => "cyclone": "as rmw_cyclonedds",
});

params! {
    /// The `[ros]` config table.
    #[derive(Debug, Clone, PartialEq)]
    pub struct RosParams in "ros" {
        /// The ROS 2 domain id (ROS_DOMAIN_ID); the cell and the agent must share it. DDS's
        /// ports run out above 232.
        pub domain_id: u16 = 0; valid: Valid::Between(0.0, 232.0),
        /// The namespace of the interface's own names: the primitive action
        /// (`<namespace>/run_primitive`), the episode service (`<namespace>/start_episode`)
        /// and the agent's belief topic (`<namespace>/belief`).
        pub namespace: String = "/unbolt".into(),
        /// Which network DDS uses.
        pub network: RosNetwork = RosNetwork::Loopback,
        /// With `ros.network = "interfaces"`: the local addresses of the interfaces DDS may
        /// use (e.g. ["192.168.10.2"]).
        pub interfaces: Vec<IpAddr> = Vec::new(),
        /// How the camera's images travel.
        pub camera: CameraTransport = CameraTransport::Raw,
        /// How the action and the service carry request ids: as the middleware of the cell's
        /// driver does (both unbolt nodes use the same).
        pub service_mapping: ServiceMapping = ServiceMapping::Enhanced,
        /// The simulated cell's camera rate (Hz): it publishes the current frame at this rate,
        /// each with its own stamp, as a camera streams.
        pub camera_rate_hz: f64 = 20.0; valid: Valid::Positive,
        /// How long the agent waits for the camera's first image after a primitive (s).
        pub camera_timeout_s: f64 = 5.0; valid: Valid::Positive,
        /// How long the agent waits for a primitive's result before it cancels the goal (s).
        pub primitive_timeout_s: f64 = 60.0; valid: Valid::Positive,
        /// How long the agent waits for the cell to answer a new episode (s).
        pub start_timeout_s: f64 = 60.0; valid: Valid::Positive,
        /// How long the agent waits to discover the cell's service and action (s).
        pub discovery_timeout_s: f64 = 30.0; valid: Valid::Positive,
    }
}

impl Check for RosParams {
    type Error = ParamError;

    fn check(&self) -> Result<(), ParamError> {
        self.check_declared()?;
        ensure(
            self.namespace.starts_with('/')
                && (self.namespace.len() == 1 || !self.namespace.ends_with('/'))
                && self
                    .namespace
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/'),
            "ros.namespace",
            || {
                format!(
                    "must be an absolute ROS 2 name (/a/b: letters, digits, _), got {:?}",
                    self.namespace
                )
            },
        )?;
        ensure(
            self.network == RosNetwork::Loopback || !self.interfaces.is_empty(),
            "ros.interfaces",
            || "ros.network = \"interfaces\" needs at least one address".into(),
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_pass_and_each_bad_value_is_named() {
        assert!(RosParams::default().checked().is_ok());
        let bad = |f: fn(&mut RosParams)| {
            let mut p = RosParams::default();
            f(&mut p);
            p.check().unwrap_err().key
        };
        assert_eq!(bad(|p| p.domain_id = 233), "ros.domain_id");
        assert_eq!(bad(|p| p.namespace = "unbolt".into()), "ros.namespace");
        assert_eq!(bad(|p| p.namespace = "/unbolt/".into()), "ros.namespace");
        assert_eq!(bad(|p| p.namespace = "/un-bolt".into()), "ros.namespace");
        assert_eq!(
            bad(|p| p.network = RosNetwork::Interfaces),
            "ros.interfaces"
        );
        assert_eq!(bad(|p| p.camera_timeout_s = 0.0), "ros.camera_timeout_s");
        assert_eq!(
            bad(|p| p.primitive_timeout_s = f64::NAN),
            "ros.primitive_timeout_s"
        );
        let lan = RosParams {
            network: RosNetwork::Interfaces,
            interfaces: vec!["192.168.10.2".parse().unwrap()],
            ..RosParams::default()
        };
        assert!(lan.check().is_ok());
    }
}
