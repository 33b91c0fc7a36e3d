//! The DDS participant of a node, on the network `[ros]` allows: by default the loopback
//! interface alone (ROS 2's `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`): RustDDS then
//! advertises only 127.0.0.1 locators, joins no multicast group (Linux's `lo` carries
//! none) and finds the other participants on this host by unicast to the well-known
//! discovery ports of 127.0.0.1. A cell's network is the explicit opt-in
//! `ros.network = "interfaces"` with the addresses of the interfaces to use.

use std::net::{IpAddr, Ipv4Addr};

use ros2_client::Context;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use unbolt_params::{RosNetwork, RosParams};
use unbolt_run::Checked;

use crate::RosError;

/// A ROS 2 context on `ros.domain_id`, on the network `ros.network` allows.
pub fn open_context(ros: &Checked<RosParams>) -> Result<Context, RosError> {
    let builder = DomainParticipantBuilder::new(ros.domain_id);
    let builder = match ros.network {
        RosNetwork::Loopback => builder
            .with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)])
            .same_host_loopback(true),
        RosNetwork::Interfaces => builder.with_only_networks(ros.interfaces.iter().copied()),
    };
    let participant = builder
        .build()
        .map_err(|e| RosError::dds(format!("opening DDS domain {}", ros.domain_id), e))?;
    Context::from_domain_participant(participant)
        .map_err(|e| RosError::dds("creating the ROS 2 context", e))
}
