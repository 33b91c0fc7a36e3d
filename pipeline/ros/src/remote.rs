//! The cell as the agent's episode sees it over DDS: a [`Link`] holds the agent's end
//! of the interface (the StartEpisode client, the RunPrimitive client, the camera's
//! subscription), and a [`RemoteCell`] runs one episode's primitives through it, as
//! `unbolt_agent::Cell`. Every wait has its timeout from `[ros]`; every failure of the
//! cell is a [`CellFault`] that ends the episode with its reason.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ros2_client::action::ActionClient;
use ros2_client::{Client, Node, Subscription};
use smol::future::FutureExt as _;
use unbolt_agent::{Cell, CellFault, FaultKind};
use unbolt_params::{CameraTransport, RosParams};
use unbolt_run::Checked;
use unbolt_schemas::{CompressedImageMsg, ImageMsg, Primitive, Symbol, TimeMsg};
use unbolt_sim::{Observation, RgbImage};

use crate::RosError;
use crate::interface::{
    CameraImage, Names, Refusal, RunPrimitiveFeedback, RunPrimitiveGoal, RunPrimitiveResult,
    StartEpisodeRequest, StartEpisodeResponse, action_client_qos, camera_topic, reliable_qos,
    run_primitive_type, start_episode_type,
};

/// The camera's subscription, raw or compressed.
enum CameraSubscription {
    Raw(Subscription<ImageMsg>),
    Compressed(Subscription<CompressedImageMsg>),
}

/// How often a wait looks at the stop flag.
const POLL: Duration = Duration::from_millis(50);

/// How long the agent waits for an answer to one StartEpisode request before it sends
/// the request again.
const START_RETRY: Duration = Duration::from_secs(2);

/// The agent's end of the interface.
pub(crate) struct Link {
    names: Names,
    ros: Checked<RosParams>,
    episodes: Client<StartEpisodeRequest, StartEpisodeResponse>,
    primitives: ActionClient<RunPrimitiveGoal, RunPrimitiveResult, RunPrimitiveFeedback>,
    camera: CameraSubscription,
}

/// When a step's goal went out and what it saw arrived, for the latency figures and
/// the bag.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepTiming {
    /// When the previous step's image was taken from the subscription (None for the
    /// first step and after a symbolic reading).
    pub image_received: Option<Instant>,
    /// When the goal went out.
    pub goal_sent: Instant,
    /// The same, as a stamp.
    pub goal_stamp: TimeMsg,
    /// When what followed arrived (the image taken, or the result with a reading).
    pub observed: Option<Instant>,
    /// The stamp of what followed: the image's header, or the result's `settled`.
    pub observed_stamp: Option<TimeMsg>,
}

impl Link {
    /// Creates the agent's endpoints on `node`.
    pub(crate) fn new(
        node: &mut Node,
        names: Names,
        ros: Checked<RosParams>,
    ) -> Result<Self, RosError> {
        let episodes = node
            .create_client(
                crate::interface::service_mapping(&ros),
                &names.start_episode,
                &start_episode_type(),
                reliable_qos(10),
                reliable_qos(10),
            )
            .map_err(|e| RosError::dds(format!("the client of {}", names.start_episode), e))?;
        let primitives = node
            .create_action_client(
                crate::interface::service_mapping(&ros),
                &names.run_primitive,
                &run_primitive_type(),
                action_client_qos(),
            )
            .map_err(|e| RosError::dds(format!("the client of {}", names.run_primitive), e))?;
        let topic = camera_topic(node, &names)?;
        let failed = |e| RosError::dds(format!("the camera topic {}", names.camera), e);
        let camera = match names.camera_transport {
            CameraTransport::Raw => {
                CameraSubscription::Raw(node.create_subscription(&topic, None).map_err(failed)?)
            }
            CameraTransport::Compressed => CameraSubscription::Compressed(
                node.create_subscription(&topic, None).map_err(failed)?,
            ),
        };
        Ok(Self {
            names,
            ros,
            episodes,
            primitives,
            camera,
        })
    }

    /// Waits until the cell's service and action are matched (the node's spinner must
    /// run).
    pub(crate) fn wait_for_cell(&self, node: &Node) -> Result<(), RosError> {
        let seconds = self.ros.discovery_timeout_s;
        let timeout = |service: String| {
            let domain_id = self.ros.domain_id;
            async move {
                smol::Timer::after(Duration::from_secs_f64(seconds)).await;
                Err(RosError::NoCell {
                    service,
                    domain_id,
                    seconds,
                })
            }
        };
        smol::block_on(
            async {
                self.episodes.wait_for_service(node).await;
                Ok(())
            }
            .or(timeout(self.names.start_episode.to_string())),
        )?;
        smol::block_on(
            async {
                self.primitives.goal_client().wait_for_service(node).await;
                self.primitives.result_client().wait_for_service(node).await;
                Ok(())
            }
            .or(timeout(self.names.run_primitive.to_string())),
        )
    }

    /// Asks the cell for episode `index`; None when `stop` was set meanwhile. The
    /// request is sent again every [`START_RETRY`] until `ros.start_timeout_s`: a cell
    /// that restarted between episodes never saw the first one.
    pub(crate) fn start_episode(
        &self,
        index: u64,
        stop: &AtomicBool,
    ) -> Result<Option<StartEpisodeResponse>, RosError> {
        let seconds = self.ros.start_timeout_s;
        let service = self.names.start_episode.to_string();
        let deadline = Instant::now() + Duration::from_secs_f64(seconds);
        let response = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(RosError::NoCell {
                    service,
                    domain_id: self.ros.domain_id,
                    seconds,
                });
            }
            let call = self
                .episodes
                .async_call_service(StartEpisodeRequest { index });
            match wait(stop, START_RETRY.min(left), call) {
                Ok(Some(Ok(response))) => break response,
                Ok(Some(Err(e))) => {
                    return Err(RosError::dds(
                        format!("calling {service}"),
                        format!("{e:?}"),
                    ));
                }
                Ok(None) => tracing::info!(%service, "no answer yet; asking again"),
                Err(_) => return Ok(None),
            }
        };
        if !response.accepted {
            return Err(RosError::Refused {
                index,
                reason: response.reason,
            });
        }
        Ok(Some(response))
    }

    /// Runs `goal` and returns what followed it, or the fault.
    fn run(
        &self,
        goal: RunPrimitiveGoal,
        stop: &AtomicBool,
        timing: &mut Vec<StepTiming>,
    ) -> Result<(Observation, Option<Instant>), CellFault> {
        let timeout = Duration::from_secs_f64(self.ros.primitive_timeout_s);
        let unanswered = |what: &str| {
            CellFault::new(
                FaultKind::PrimitiveUnanswered,
                format!("{what} within {} s", self.ros.primitive_timeout_s),
            )
        };
        let primitive = goal.primitive.clone();
        timing.push(StepTiming {
            image_received: None,
            goal_sent: Instant::now(),
            goal_stamp: crate::clock::now(),
            observed: None,
            observed_stamp: None,
        });
        let (goal_id, response) = wait(stop, timeout, self.primitives.async_send_goal(goal))?
            .ok_or_else(|| unanswered(&format!("the cell did not accept {primitive}")))?
            .map_err(|e| {
                CellFault::new(
                    FaultKind::PrimitiveFailed,
                    format!("sending the goal: {e:?}"),
                )
            })?;
        if !response.accepted {
            return Err(CellFault::new(
                FaultKind::PrimitiveFailed,
                format!("the cell rejected {primitive}"),
            ));
        }
        let outcome = wait(stop, timeout, self.primitives.async_request_result(goal_id));
        let (_status, result) = match outcome {
            Ok(Some(Ok(r))) => r,
            Ok(Some(Err(e))) => {
                return Err(CellFault::new(
                    FaultKind::PrimitiveFailed,
                    format!("reading the result of {primitive}: {e:?}"),
                ));
            }
            Ok(None) | Err(_) => {
                self.cancel(goal_id);
                return match outcome {
                    Err(interrupted) => Err(interrupted),
                    _ => Err(unanswered(&format!("{primitive} was not answered"))),
                };
            }
        };
        if !result.done {
            let kind = match Refusal::parse(&result.fault) {
                Refusal::UnknownEpisode => FaultKind::CellRestarted,
                _ => FaultKind::PrimitiveFailed,
            };
            return Err(CellFault::new(
                kind,
                format!("{primitive}: {}", result.reason),
            ));
        }
        if !result.reading.is_empty() {
            let symbol = result.reading.parse::<Symbol>().ok().ok_or_else(|| {
                CellFault::new(
                    FaultKind::PrimitiveFailed,
                    format!(
                        "{primitive} ended in an unknown reading {:?}",
                        result.reading
                    ),
                )
            })?;
            if let Some(t) = timing.last_mut() {
                (t.observed, t.observed_stamp) = (Some(Instant::now()), Some(result.settled));
            }
            return Ok((Observation::Symbol(symbol), None));
        }
        let (image, received, stamp) = self.image_after(result.settled, stop)?;
        if let Some(t) = timing.last_mut() {
            (t.observed, t.observed_stamp) = (Some(received), Some(stamp));
        }
        Ok((Observation::Image(image), Some(received)))
    }

    /// Cancels `goal_id`, waiting a second at most for the cell's answer.
    fn cancel(&self, goal_id: ros2_client::action::GoalId) {
        let cancelled = smol::block_on(
            async {
                Some(
                    self.primitives
                        .async_cancel_goal(goal_id, ros2_client::builtin_interfaces::Time::ZERO)
                        .await,
                )
            }
            .or(async {
                smol::Timer::after(Duration::from_secs(1)).await;
                None
            }),
        );
        if !matches!(cancelled, Some(Ok(_))) {
            tracing::warn!("the cell did not answer the cancel of an unanswered goal");
        }
    }

    /// The first camera image stamped at or after `settled`, decoded.
    fn image_after(
        &self,
        settled: TimeMsg,
        stop: &AtomicBool,
    ) -> Result<(RgbImage, Instant, TimeMsg), CellFault> {
        let deadline = Instant::now() + Duration::from_secs_f64(self.ros.camera_timeout_s);
        let silent = || {
            CellFault::new(
                FaultKind::CameraSilent,
                format!(
                    "no image on {} stamped after the primitive within {} s",
                    self.names.camera, self.ros.camera_timeout_s
                ),
            )
        };
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(silent());
            }
            let Some(taken) = wait(stop, left, self.take_image())? else {
                return Err(silent());
            };
            let image = taken.map_err(|e| CellFault::new(FaultKind::MalformedImage, e))?;
            let stamp = image.stamp();
            if stamp.to_nanos() < settled.to_nanos() {
                continue; // from before the primitive ended: late, or the previous step's
            }
            let received = Instant::now();
            return decode(image).map(|i| (i, received, stamp));
        }
    }

    /// The newest camera image, waiting up to `ros.camera_timeout_s` for one: the image
    /// and its stamp.
    pub(crate) fn newest_image(&self, stop: &AtomicBool) -> Result<(RgbImage, TimeMsg), CellFault> {
        let timeout = Duration::from_secs_f64(self.ros.camera_timeout_s);
        let first = wait(stop, timeout, self.take_image())?.ok_or_else(|| {
            CellFault::new(
                FaultKind::CameraSilent,
                format!(
                    "no image on {} within {} s",
                    self.names.camera, self.ros.camera_timeout_s
                ),
            )
        })?;
        let mut image = first.map_err(|e| CellFault::new(FaultKind::MalformedImage, e))?;
        // Whatever else is already there is newer: the last one counts.
        while let Some(Ok(newer)) = wait(stop, Duration::ZERO, self.take_image())? {
            image = newer;
        }
        let stamp = image.stamp();
        decode(image).map(|i| (i, stamp))
    }

    async fn take_image(&self) -> Result<CameraImage, String> {
        match &self.camera {
            CameraSubscription::Raw(s) => s
                .async_take()
                .await
                .map(|(m, _)| CameraImage::Raw(m))
                .map_err(|e| format!("an image that cannot be read: {e}")),
            CameraSubscription::Compressed(s) => s
                .async_take()
                .await
                .map(|(m, _)| CameraImage::Compressed(m))
                .map_err(|e| format!("an image that cannot be read: {e}")),
        }
    }
}

/// Runs `future` until it resolves (Some), `timeout` passes (None) or `stop` is set.
fn wait<T>(
    stop: &AtomicBool,
    timeout: Duration,
    future: impl Future<Output = T>,
) -> Result<Option<T>, CellFault> {
    let deadline = Instant::now() + timeout;
    let watch = async {
        loop {
            if stop.load(Ordering::Relaxed) {
                return Err(CellFault::new(
                    FaultKind::Interrupted,
                    "the agent was asked to stop",
                ));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            smol::Timer::after(POLL.min(deadline.saturating_duration_since(Instant::now()))).await;
        }
    };
    smol::block_on(async { Ok(Some(future.await)) }.or(watch))
}

/// A camera image as RGB, or why it cannot be used.
fn decode(image: CameraImage) -> Result<RgbImage, CellFault> {
    let decoded = match image {
        CameraImage::Raw(m) => unbolt_dataset::decode_raw(m),
        CameraImage::Compressed(m) => unbolt_dataset::decode_compressed(&m),
    }
    .map_err(|e| CellFault::new(FaultKind::MalformedImage, e.to_string()))?;
    Ok(RgbImage {
        width: decoded.width(),
        height: decoded.height(),
        data: decoded.into_raw(),
    })
}

/// One episode's cell, over the link.
pub(crate) struct RemoteCell<'a> {
    pub link: &'a Link,
    pub episode_id: String,
    pub stop: &'a AtomicBool,
    /// The steps run so far.
    pub step: u32,
    /// Per step, when its goal went out and when its image arrived.
    pub timing: Vec<StepTiming>,
    /// When the image of the last step arrived.
    pub last_image: Option<Instant>,
}

impl Cell for RemoteCell<'_> {
    fn apply(&mut self, primitive: Primitive) -> Result<Observation, CellFault> {
        if self.stop.load(Ordering::Relaxed) {
            return Err(CellFault::new(
                FaultKind::Interrupted,
                "the agent was asked to stop",
            ));
        }
        self.step += 1;
        let goal = RunPrimitiveGoal {
            episode_id: self.episode_id.clone(),
            step: self.step,
            primitive: primitive.name().to_owned(),
        };
        let before = self.timing.len();
        let (observation, received) = self.link.run(goal, self.stop, &mut self.timing)?;
        if let Some(t) = self.timing.get_mut(before) {
            t.image_received = self.last_image;
        }
        self.last_image = received;
        Ok(observation)
    }
}
