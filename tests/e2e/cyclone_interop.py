"""An independent DDS implementation (Eclipse Cyclone DDS, the `cyclonedds` wheel from
PyPI) between unbolt's cell and agent: it subscribes to the simulated cell's camera on
IN_TOPIC and publishes every image again on OUT_TOPIC (the camera topic the agent
grounds), and it listens to the agent's Belief and EpisodeEnd topics, decoding each by
its ROS 2 type name, and the RunPrimitive action's goal requests and result replies on
their service topics. It exits once EPISODES EpisodeEnd messages have arrived (status 0)
or after TIMEOUT seconds (status 1), writing what it heard to OUT as JSON.

Cyclone is kept on the loopback interface: interface lo, no multicast, the peer
127.0.0.1 (what ROS 2's localhost-only discovery sets up).

usage: cyclone_interop.py IN_TOPIC OUT_TOPIC EPISODES TIMEOUT OUT
"""

import json
import os
import sys
import time
from dataclasses import dataclass

os.environ["CYCLONEDDS_URI"] = (
    "<CycloneDDS><Domain Id='any'><General><Interfaces>"
    "<NetworkInterface name='lo'/></Interfaces><AllowMulticast>false</AllowMulticast>"
    "</General><Discovery><Peers><Peer address='127.0.0.1'/></Peers>"
    "<ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>20</MaxAutoParticipantIndex></Discovery></Domain></CycloneDDS>"
)

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float64, int8, int32, sequence, uint8, uint32  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class Belief(IdlStruct, typename="unbolt_msgs::msg::dds_::Belief_"):
    stamp: Time
    episode_id: str
    step: uint32
    primitive: str
    observed: str
    states: sequence[str]
    prediction: sequence[float64]
    likelihood: sequence[float64]
    posterior: sequence[float64]
    entropy_bits: float64
    log_density: float64
    unfamiliar: bool
    replanned: bool
    plan: sequence[str]
    plan_goal_probability: float64
    next_primitive: str


@dataclass
class EpisodeEnd(IdlStruct, typename="unbolt_msgs::msg::dds_::EpisodeEnd_"):
    stamp: Time
    episode_id: str
    sequence_type: str
    num_actions: uint32
    final_symbol: str


@dataclass
class UUID(IdlStruct, typename="unique_identifier_msgs::msg::dds_::UUID_"):
    uuid: array[uint8, 16]


@dataclass
class Goal(IdlStruct, typename="unbolt_msgs::action::dds_::RunPrimitive_Goal_"):
    episode_id: str
    step: uint32
    primitive: str


@dataclass
class SendGoalRequest(
    IdlStruct, typename="unbolt_msgs::action::dds_::RunPrimitive_SendGoal_Request_"
):
    goal_id: UUID
    goal: Goal


@dataclass
class Result(IdlStruct, typename="unbolt_msgs::action::dds_::RunPrimitive_Result_"):
    done: bool
    fault: str
    reason: str
    reading: str
    settled: Time


@dataclass
class GetResultResponse(
    IdlStruct, typename="unbolt_msgs::action::dds_::RunPrimitive_GetResult_Response_"
):
    status: int8
    result: Result


def main():
    in_topic, out_topic, episodes, timeout, out = sys.argv[1:6]
    episodes, timeout = int(episodes), float(timeout)
    dp = DomainParticipant(0)
    sensor = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5))
    reliable = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepAll)
    camera_in = DataReader(dp, Topic(dp, "rt" + in_topic, Image), qos=sensor)
    camera_out = DataWriter(dp, Topic(dp, "rt" + out_topic, Image), qos=sensor)
    beliefs = DataReader(dp, Topic(dp, "rt/unbolt/belief", Belief), qos=reliable)
    ends = DataReader(dp, Topic(dp, "rt/unbolt/episode_end", EpisodeEnd), qos=reliable)
    # The action's goal requests and result replies, on the service topics rosidl names
    # (rq/<action>/_action/send_goalRequest, rr/<action>/_action/get_resultReply).
    action = "/unbolt/run_primitive/_action/"
    goals = DataReader(
        dp, Topic(dp, "rq" + action + "send_goalRequest", SendGoalRequest), qos=reliable
    )
    results = DataReader(
        dp, Topic(dp, "rr" + action + "get_resultReply", GetResultResponse), qos=reliable
    )
    heard = {"images_relayed": 0, "beliefs": [], "ends": [], "goals": [], "results": []}
    deadline = time.monotonic() + timeout
    print("ready", flush=True)
    while len(heard["ends"]) < episodes and time.monotonic() < deadline:
        # take() also returns InvalidSample notices (a writer that went away): skipped.
        for image in camera_in.take(N=10):
            if not isinstance(image, Image):
                continue
            camera_out.write(image)
            heard["images_relayed"] += 1
        for b in beliefs.take(N=10):
            if not isinstance(b, Belief):
                continue
            heard["beliefs"].append(
                {
                    "episode_id": b.episode_id,
                    "step": b.step,
                    "primitive": b.primitive,
                    "observed": b.observed,
                    "states": list(b.states),
                    "posterior": list(b.posterior),
                    "plan": list(b.plan),
                    "next_primitive": b.next_primitive,
                }
            )
        for e in ends.take(N=10):
            if not isinstance(e, EpisodeEnd):
                continue
            heard["ends"].append(
                {
                    "episode_id": e.episode_id,
                    "sequence_type": e.sequence_type,
                    "num_actions": e.num_actions,
                    "final_symbol": e.final_symbol,
                }
            )
        for g in goals.take(N=10):
            if isinstance(g, SendGoalRequest):
                heard["goals"].append(
                    {"episode_id": g.goal.episode_id, "step": g.goal.step, "primitive": g.goal.primitive}
                )
        for r in results.take(N=10):
            if isinstance(r, GetResultResponse):
                heard["results"].append(
                    {"status": r.status, "done": r.result.done, "reading": r.result.reading}
                )
        time.sleep(0.002)
    with open(out, "w") as f:
        json.dump(heard, f)
    sys.exit(0 if len(heard["ends"]) >= episodes else 1)


if __name__ == "__main__":
    main()
