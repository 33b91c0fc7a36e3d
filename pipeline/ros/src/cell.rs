//! `unbolt cell`: the simulator as a ROS 2 cell, with exactly the interface a cell driver
//! exposes (docs/guide/ros2.md): the `StartEpisode` service starts episode `index`
//! under the cell's seed, as `evaluate` draws it; the `RunPrimitive` action runs one
//! primitive; the camera streams the current frame at `ros.camera_rate_hz`, each
//! publication with its own stamp, the first one after a primitive stamped with the
//! primitive's `settled` time.

use std::time::Duration;

use futures::{FutureExt as _, StreamExt as _};
use ros2_client::action::{AsyncActionServer, GoalEndStatus};
use ros2_client::{Node, NodeName, NodeOptions, Publisher};
use smol::future::FutureExt as _;
use unbolt_params::{CameraTransport, RosParams};
use unbolt_run::Checked;
use unbolt_schemas::{
    CompressedImageMsg, EpisodeStartMsg, HeaderMsg, ImageMsg, Primitive, TimeMsg, Topics,
};
use unbolt_sim::{CAMERA_FRAME, Observation, RgbImage, SimParams, Simulator};

use crate::fault::{InjectedFault, InjectedKind};
use crate::interface::{
    Names, Refusal, RunPrimitiveFeedback, RunPrimitiveGoal, RunPrimitiveResult,
    StartEpisodeRequest, StartEpisodeResponse, action_server_qos, camera_topic, reliable_qos,
    run_primitive_type, start_episode_type,
};
use crate::{RosError, clock};

/// What the simulated cell runs.
pub struct CellOptions {
    /// The simulator (its scenario: static, bolt-shift or obstacle).
    pub sim: Checked<SimParams>,
    /// The seed of its episodes (episode `index` under it is the episode `evaluate`
    /// runs as episode `index` under `evaluate.seed` = this seed).
    pub seed: u64,
    /// How it meets the agent.
    pub ros: Checked<RosParams>,
    /// The camera's topic names.
    pub topics: Topics,
    /// A fault to have (tests).
    pub fault: Option<InjectedFault>,
}

/// What the cell did.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct CellSummary {
    /// Episodes started.
    pub episodes: u64,
    /// Goals received.
    pub goals: u64,
    /// Goals refused or failed.
    pub refused: u64,
}

/// The episode in progress.
struct Running {
    sim: Simulator,
    episode_id: String,
    /// The last step run (0: none yet).
    step: u32,
}

/// The cell's endpoints.
struct Endpoints {
    camera: Camera,
    episodes: ros2_client::Server<StartEpisodeRequest, StartEpisodeResponse>,
    primitives: AsyncActionServer<RunPrimitiveGoal, RunPrimitiveResult, RunPrimitiveFeedback>,
}

/// The camera's publisher, raw or compressed.
enum Camera {
    Raw(Publisher<ImageMsg>),
    Compressed(Publisher<CompressedImageMsg>),
}

impl Camera {
    fn new(node: &mut Node, names: &Names) -> Result<Self, RosError> {
        let topic = camera_topic(node, names)?;
        let failed = |e| RosError::dds(format!("the camera topic {}", names.camera), e);
        Ok(match names.camera_transport {
            CameraTransport::Raw => Self::Raw(node.create_publisher(&topic, None).map_err(failed)?),
            CameraTransport::Compressed => {
                Self::Compressed(node.create_publisher(&topic, None).map_err(failed)?)
            }
        })
    }

    /// Publishes `image` stamped `stamp`; `malformed` truncates its buffer.
    fn publish(&self, image: &RgbImage, stamp: TimeMsg, malformed: bool) -> Result<(), RosError> {
        let header = HeaderMsg {
            stamp,
            frame_id: CAMERA_FRAME.to_owned(),
        };
        let sent = match self {
            Self::Raw(p) => {
                let mut msg = image.to_image_msg(header);
                if malformed {
                    msg.data.truncate(msg.data.len() / 2);
                }
                p.publish(msg).map_err(|e| e.to_string())
            }
            Self::Compressed(p) => {
                let mut data = image.to_png()?;
                if malformed {
                    data.truncate(data.len() / 2);
                }
                p.publish(CompressedImageMsg {
                    header,
                    format: "png".into(),
                    data,
                })
                .map_err(|e| e.to_string())
            }
        };
        sent.map_err(|e| RosError::dds("publishing a camera image", e))
    }
}

/// Runs the simulated cell until `stop` resolves.
pub fn serve_cell(
    options: &CellOptions,
    stop: smol::channel::Receiver<()>,
) -> Result<CellSummary, RosError> {
    let context = crate::open_context(&options.ros)?;
    let names = Names::new(&options.ros, &options.topics)
        .map_err(|e| RosError::dds("the interface's names", e))?;
    let mut node = context
        .new_node(
            NodeName::new(&options.ros.namespace, "cell")
                .map_err(|e| RosError::dds("the cell's node name", e))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(|e| RosError::dds("creating the cell's node", e))?;
    let endpoints = Endpoints {
        camera: Camera::new(&mut node, &names)?,
        episodes: node
            .create_server(
                crate::interface::service_mapping(&options.ros),
                &names.start_episode,
                &start_episode_type(),
                reliable_qos(10),
                reliable_qos(10),
            )
            .map_err(|e| RosError::dds(format!("the service {}", names.start_episode), e))?,
        primitives: AsyncActionServer::new(
            node.create_action_server(
                crate::interface::service_mapping(&options.ros),
                &names.run_primitive,
                &run_primitive_type(),
                action_server_qos(),
            )
            .map_err(|e| RosError::dds(format!("the action {}", names.run_primitive), e))?,
        ),
    };
    tracing::info!(
        domain = options.ros.domain_id,
        service = %names.start_episode,
        action = %names.run_primitive,
        camera = %names.camera,
        "cell ready"
    );
    smol::block_on(CellLoop::new(options, &endpoints).run(stop))
}

/// The cell's state between events.
struct CellLoop<'a> {
    options: &'a CellOptions,
    endpoints: &'a Endpoints,
    running: Option<Running>,
    /// What the camera shows now (none at s0 and after a symbolic reading).
    frame: Option<RgbImage>,
    summary: CellSummary,
}

impl<'a> CellLoop<'a> {
    fn new(options: &'a CellOptions, endpoints: &'a Endpoints) -> Self {
        Self {
            options,
            endpoints,
            running: None,
            frame: None,
            summary: CellSummary::default(),
        }
    }

    async fn run(mut self, stop: smol::channel::Receiver<()>) -> Result<CellSummary, RosError> {
        let period = Duration::from_secs_f64(1.0 / self.options.ros.camera_rate_hz);
        let mut ticks = futures::StreamExt::fuse(smol::Timer::interval(period));
        let stop = stop.recv().fuse();
        futures::pin_mut!(stop);
        loop {
            let e = self.endpoints;
            futures::select! {
                _ = stop => break,
                request = e.episodes.async_receive_request().fuse() => {
                    let (id, request) = request
                        .map_err(|e| RosError::dds("reading a StartEpisode request", e))?;
                    let response = self.start(request.index);
                    e.episodes
                        .async_send_response(id, response)
                        .await
                        .map_err(|e| RosError::dds("answering StartEpisode", e))?;
                }
                goal = e.primitives.receive_new_goal().fuse() => {
                    let handle = goal.map_err(|e| RosError::dds("reading a RunPrimitive goal", e))?;
                    self.goal(handle).await?;
                }
                _ = ticks.next() => {
                    if let Some(frame) = &self.frame {
                        e.camera.publish(frame, clock::now(), false)?;
                    }
                }
            }
        }
        Ok(self.summary)
    }

    fn start(&mut self, index: u64) -> StartEpisodeResponse {
        let refuse = |reason: String| StartEpisodeResponse {
            accepted: false,
            reason,
            start: EpisodeStartMsg {
                stamp: clock::now(),
                episode_id: String::new(),
                scenario: String::new(),
                seed: 0,
                episode_index: index,
                sigma_mm: 0.0,
                requested_type: String::new(),
            },
        };
        let sim = match Simulator::start(&self.options.sim, self.options.seed, index) {
            Ok(sim) => sim,
            Err(e) => return refuse(e.to_string()),
        };
        let info = sim.info();
        let start = EpisodeStartMsg {
            stamp: clock::now(),
            episode_id: info.episode_id.clone(),
            scenario: info.scenario.name().to_owned(),
            seed: info.seed,
            episode_index: info.index,
            sigma_mm: info.sigma_mm,
            requested_type: info
                .requested_type
                .map(|t| t.name().to_owned())
                .unwrap_or_default(),
        };
        tracing::info!(episode = %start.episode_id, "episode started");
        self.running = Some(Running {
            episode_id: start.episode_id.clone(),
            sim,
            step: 0,
        });
        self.frame = None;
        self.summary.episodes += 1;
        StartEpisodeResponse {
            accepted: true,
            reason: String::new(),
            start,
        }
    }

    async fn goal(
        &mut self,
        handle: ros2_client::action::NewGoalHandle<RunPrimitiveGoal>,
    ) -> Result<(), RosError> {
        let server = &self.endpoints.primitives;
        self.summary.goals += 1;
        let n = self.summary.goals;
        let strikes = |kind| self.options.fault.is_some_and(|f| f.strikes(kind, n));
        let Some(goal) = server.get_new_goal(handle.clone()) else {
            return Ok(()); // the goal was withdrawn before it was read
        };
        let accepted = server
            .accept_goal(handle)
            .await
            .map_err(|e| RosError::dds("accepting a goal", format!("{e:?}")))?;
        let executing = server
            .start_executing_goal(accepted)
            .await
            .map_err(|e| RosError::dds("executing a goal", format!("{e:?}")))?;
        if strikes(InjectedKind::NoAnswer) {
            tracing::warn!(goal = n, "injected fault: the goal is never answered");
            return Ok(());
        }
        if strikes(InjectedKind::Restart) {
            tracing::warn!(goal = n, "injected fault: the cell forgets its episode");
            self.running = None;
            self.frame = None;
        }
        let outcome = if strikes(InjectedKind::Abort) {
            Err((
                Refusal::Failed,
                "injected fault: the primitive failed".to_owned(),
            ))
        } else {
            self.run_goal(&goal)
        };
        let result = match outcome {
            Ok(observation) => self.show(observation, n)?,
            Err((refusal, reason)) => {
                self.summary.refused += 1;
                tracing::warn!(goal = n, fault = refusal.name(), %reason, "goal refused");
                RunPrimitiveResult {
                    done: false,
                    fault: refusal.name().into(),
                    reason,
                    reading: String::new(),
                    settled: clock::now(),
                }
            }
        };
        let status = if result.done {
            GoalEndStatus::Succeeded
        } else {
            GoalEndStatus::Aborted
        };
        let timeout = async {
            smol::Timer::after(Duration::from_secs_f64(
                self.options.ros.primitive_timeout_s,
            ))
            .await;
            Err(ros2_client::action::GoalError::NoSuchGoal)
        };
        if let Err(e) = server
            .send_result_response(executing, status, result)
            .or(timeout)
            .await
        {
            tracing::warn!(goal = n, "the result of a goal was not delivered: {e:?}");
        }
        Ok(())
    }

    /// Runs `goal` in the episode, or says why not.
    fn run_goal(&mut self, goal: &RunPrimitiveGoal) -> Result<Observation, (Refusal, String)> {
        let running = self.running.as_mut().ok_or_else(|| {
            (
                Refusal::UnknownEpisode,
                format!(
                    "no episode is running (the goal is for {})",
                    goal.episode_id
                ),
            )
        })?;
        if running.episode_id != goal.episode_id {
            return Err((
                Refusal::UnknownEpisode,
                format!(
                    "the goal is for episode {}, the cell runs {}",
                    goal.episode_id, running.episode_id
                ),
            ));
        }
        if goal.step != running.step + 1 {
            return Err((
                Refusal::WrongStep,
                format!(
                    "the goal is step {}, the next step is {}",
                    goal.step,
                    running.step + 1
                ),
            ));
        }
        let primitive = goal.primitive.parse::<Primitive>().ok().ok_or_else(|| {
            (
                Refusal::UnknownPrimitive,
                format!("{:?} is not a primitive", goal.primitive),
            )
        })?;
        running.step += 1;
        Ok(running.sim.apply(primitive))
    }

    /// What follows a primitive: the camera's image (published at once, stamped with
    /// the result's `settled`) or the symbolic reading.
    fn show(&mut self, observation: Observation, n: u64) -> Result<RunPrimitiveResult, RosError> {
        let strikes = |kind| self.options.fault.is_some_and(|f| f.strikes(kind, n));
        let settled = clock::now();
        let reading = match observation {
            Observation::Image(image) => {
                let camera = &self.endpoints.camera;
                if strikes(InjectedKind::CameraSilent) {
                    tracing::warn!(goal = n, "injected fault: the camera falls silent");
                    self.frame = None;
                    return Ok(done(String::new(), settled));
                }
                if strikes(InjectedKind::StaleImage) {
                    let stale = TimeMsg::from_nanos(settled.to_nanos().saturating_sub(1_000_000));
                    let mut other = image.clone();
                    other.data.iter_mut().for_each(|b| *b = 255 - *b);
                    camera.publish(&other, stale, false)?;
                }
                let malformed = strikes(InjectedKind::MalformedImage);
                camera.publish(&image, settled, malformed)?;
                if strikes(InjectedKind::DuplicateImage) {
                    camera.publish(&image, settled, false)?;
                }
                self.frame = (!malformed).then_some(image);
                String::new()
            }
            Observation::Symbol(symbol) => {
                self.frame = None;
                symbol.name().to_owned()
            }
        };
        Ok(done(reading, settled))
    }
}

fn done(reading: String, settled: TimeMsg) -> RunPrimitiveResult {
    RunPrimitiveResult {
        done: true,
        fault: String::new(),
        reason: String::new(),
        reading,
        settled,
    }
}
