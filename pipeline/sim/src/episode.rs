//! The simulator as a library: start an episode, apply primitives, observe, read the
//! ground truth; and expert demonstrations built on it.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use unbolt_run::Checked;
use unbolt_schemas::{Primitive, SequenceType, Symbol};

use crate::SimError;
use crate::expert::expert_action;
use crate::params::{ScenarioKind, SimParams, StaticType};
use crate::render::{RgbImage, render};
use crate::scenario::{
    EpisodeSetup, Scene, Stream, episode_rng, setup_demonstration, setup_episode,
};
use crate::world::{Obstacle, Vec2, World, sub};

/// What identifies an episode and how it was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    /// `<scenario>-s<seed>-e<index>`, unique per scenario, seed and index.
    pub episode_id: String,
    /// The scenario family.
    pub scenario: ScenarioKind,
    /// The global seed.
    pub seed: u64,
    /// The episode's index under the seed.
    pub index: u64,
    /// The scenario's σ (mm), 0 for static episodes.
    pub sigma_mm: f64,
    /// For static episodes, the requested type.
    pub requested_type: Option<StaticType>,
}

/// What the robot observes after a step (paper Table 1).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Observation {
    /// An eye-in-hand camera image.
    Image(RgbImage),
    /// A symbolic reading.
    Symbol(Symbol),
}

/// The true state after a step, relative to the bolt (for audit and evaluation only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// The step it follows (0: the start).
    pub step: u32,
    /// True bolt minus tool (mm).
    pub bolt_offset_mm: Vec2,
    /// Length of that offset (mm).
    pub misalignment_mm: f64,
    /// Within the Insert tolerance.
    pub aligned: bool,
    /// An obstacle intrudes into the clearance zone.
    pub blocked: bool,
    /// s1.
    pub socket_fitted: bool,
    /// s2.
    pub bolt_removed: bool,
    /// The obstacle with its centre relative to the true bolt.
    pub obstacle: Option<Obstacle>,
}

/// One running episode.
pub struct Simulator {
    params: SimParams,
    info: EpisodeInfo,
    world: World,
    scene: Scene,
    dynamics: ChaCha8Rng,
    camera: ChaCha8Rng,
    first_approach_error_mm: Option<Vec2>,
    approached: bool,
    step: u32,
}

impl Simulator {
    /// Starts episode `index` under `seed`, at s0, as evaluation draws it.
    pub fn start(params: &Checked<SimParams>, seed: u64, index: u64) -> Result<Self, SimError> {
        Self::start_drawn(params, setup_episode(params, seed, index), seed, index)
    }

    /// Starts episode `index` under `seed`, at s0, as the demonstrations draw it (a
    /// blocked static episode's block over the bolt with probability
    /// `covering_block_share`).
    pub fn start_demonstration(
        params: &Checked<SimParams>,
        covering_block_share: f64,
        seed: u64,
        index: u64,
    ) -> Result<Self, SimError> {
        let setup = setup_demonstration(params, covering_block_share, seed, index);
        Self::start_drawn(params, setup, seed, index)
    }

    fn start_drawn(
        params: &Checked<SimParams>,
        setup: EpisodeSetup,
        seed: u64,
        index: u64,
    ) -> Result<Self, SimError> {
        let kind = params.scenario.kind;
        let info = EpisodeInfo {
            episode_id: format!("{}-s{seed}-e{index:06}", kind.name()),
            scenario: kind,
            seed,
            index,
            sigma_mm: if kind == ScenarioKind::Static {
                0.0
            } else {
                params.scenario.sigma_mm
            },
            requested_type: setup.requested_type,
        };
        Ok(Self {
            params: SimParams::clone(params),
            info,
            world: setup.world,
            scene: setup.scene,
            dynamics: episode_rng(seed, index, Stream::Dynamics),
            camera: episode_rng(seed, index, Stream::Camera),
            first_approach_error_mm: setup.first_approach_error_mm,
            approached: false,
            step: 0,
        })
    }

    /// The episode's identity.
    pub fn info(&self) -> &EpisodeInfo {
        &self.info
    }

    /// The true world state.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The parameters it runs with.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// Primitives applied so far.
    pub fn step(&self) -> u32 {
        self.step
    }

    /// Whether Approach has been applied (s0 allows nothing else).
    pub fn approached(&self) -> bool {
        self.approached
    }

    /// The observation at the start: the reading s0.
    pub fn initial_observation(&self) -> Observation {
        Observation::Symbol(Symbol::S0)
    }

    /// Applies `primitive` and returns what is observed after it: s1 after an Insert
    /// that fitted the socket, s2 after a Disassemble that removed the bolt, otherwise a
    /// camera image.
    pub fn apply(&mut self, primitive: Primitive) -> Observation {
        let error = match primitive {
            Primitive::Approach if !self.approached => self.first_approach_error_mm.take(),
            _ => None,
        };
        crate::primitives::apply(
            &mut self.world,
            primitive,
            &self.params,
            &mut self.dynamics,
            error,
        );
        if primitive == Primitive::Approach {
            self.approached = true;
        }
        self.step += 1;
        match primitive {
            Primitive::Insert if self.world.socket_fitted => Observation::Symbol(Symbol::S1),
            Primitive::Disassemble if self.world.bolt_removed => Observation::Symbol(Symbol::S2),
            _ => Observation::Image(self.camera_image()),
        }
    }

    /// Renders what the camera sees now (advances the camera's noise stream).
    pub fn camera_image(&mut self) -> RgbImage {
        render(&self.world, &self.scene, &self.params, &mut self.camera)
    }

    /// The true state now.
    pub fn truth(&self) -> GroundTruth {
        let w = &self.world;
        GroundTruth {
            step: self.step,
            bolt_offset_mm: w.bolt_offset_mm(),
            misalignment_mm: w.misalignment_mm(),
            aligned: w.misalignment_mm() < self.params.primitives.insert_tolerance_mm,
            blocked: w.blocked(self.params.world.clearance_radius_mm),
            socket_fitted: w.socket_fitted,
            bolt_removed: w.bolt_removed,
            obstacle: w.obstacle.map(|o| Obstacle {
                center_mm: sub(o.center_mm, w.bolt_true_mm),
                ..o
            }),
        }
    }

    /// The primitive the expert would choose now.
    pub fn expert_action(&self) -> Primitive {
        expert_action(&self.world, self.approached, &self.params)
    }
}

/// One step of a recorded episode: the primitive (none at step 0), what followed it,
/// and the true state.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLog {
    /// 0 for the start, then 1, 2, ….
    pub step: u32,
    /// The primitive applied, none at step 0.
    pub action: Option<Primitive>,
    /// The observation after it.
    pub observation: Observation,
    /// The true state after it.
    pub truth: GroundTruth,
}

/// A whole demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeLog {
    /// Its identity.
    pub info: EpisodeInfo,
    /// Its steps, from s0.
    pub steps: Vec<StepLog>,
}

impl EpisodeLog {
    /// The primitives' letters, e.g. AMID.
    pub fn sequence_type(&self) -> SequenceType {
        SequenceType::new(self.steps.iter().filter_map(|s| s.action).collect())
    }

    /// The last symbolic state reached.
    pub fn final_symbol(&self) -> Symbol {
        self.steps
            .iter()
            .rev()
            .find_map(|s| match s.observation {
                Observation::Symbol(sym) => Some(sym),
                Observation::Image(_) => None,
            })
            .unwrap_or(Symbol::S0)
    }

    /// Whether the bolt was removed.
    pub fn completed(&self) -> bool {
        self.final_symbol() == Symbol::S2
    }
}

/// Runs the expert on episode `index` under `seed`, drawn as the demonstrations are
/// (`covering_block_share`: see [`Simulator::start_demonstration`]), until the bolt is
/// removed or `max_actions` primitives have been applied.
pub fn demonstrate(
    params: &Checked<SimParams>,
    covering_block_share: f64,
    seed: u64,
    index: u64,
) -> Result<EpisodeLog, SimError> {
    let mut sim = Simulator::start_demonstration(params, covering_block_share, seed, index)?;
    let mut steps = vec![StepLog {
        step: 0,
        action: None,
        observation: sim.initial_observation(),
        truth: sim.truth(),
    }];
    while sim.step() < params.primitives.max_actions && !sim.world().bolt_removed {
        let action = sim.expert_action();
        let observation = sim.apply(action);
        steps.push(StepLog {
            step: sim.step(),
            action: Some(action),
            observation,
            truth: sim.truth(),
        });
    }
    Ok(EpisodeLog {
        info: sim.info().clone(),
        steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;
    use unbolt_run::Check;

    fn checked(params: &SimParams) -> Checked<SimParams> {
        params.clone().checked().unwrap()
    }

    #[test]
    fn static_types_give_their_sequences() {
        let mut params = SimParams::default();
        params.primitives.mate_failure_rate = 0.0;
        params.primitives.push_success_rate = 1.0;
        params.primitives.push_disturb_rate = 0.0;
        for (ty, expected) in [
            (StaticType::Ai, "AID"),
            (StaticType::Api, "APID"),
            (StaticType::Ami, "AMID"),
            (StaticType::Apmi, "APMID"),
        ] {
            params.scenario.static_type = Some(ty);
            for index in 0..40 {
                let log = demonstrate(&checked(&params), 0.0, 5, index).unwrap();
                assert_eq!(
                    log.sequence_type().to_string(),
                    expected,
                    "{ty:?} episode {index}"
                );
                assert!(log.completed());
            }
        }
    }

    #[test]
    fn observations_follow_table_1() {
        let params = SimParams::default();
        let log = demonstrate(&checked(&params), 0.0, 11, 3).unwrap();
        assert_eq!(log.steps[0].observation, Observation::Symbol(Symbol::S0));
        for pair in log.steps.windows(2) {
            let after = &pair[1];
            match (after.action, &after.observation) {
                (Some(Primitive::Insert), Observation::Symbol(Symbol::S1)) => {
                    assert!(after.truth.socket_fitted)
                }
                (Some(Primitive::Disassemble), Observation::Symbol(Symbol::S2)) => {
                    assert!(after.truth.bolt_removed)
                }
                (
                    Some(Primitive::Approach | Primitive::Mate | Primitive::Push),
                    Observation::Image(img),
                ) => {
                    assert_eq!(img.data.len(), 64 * 64 * 3)
                }
                other => panic!("unexpected step {other:?}"),
            }
        }
    }

    /// With the default rates, each of the four main sequence types is common, and
    /// retries (AMMID, APPID …) happen but stay rare.
    #[test]
    fn default_mix_has_every_type_often() {
        let params = SimParams::default();
        let n = 600;
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        for index in 0..n {
            let log = demonstrate(&checked(&params), 0.0, 0, index).unwrap();
            assert!(
                log.completed(),
                "static episodes always finish: {}",
                log.sequence_type()
            );
            *counts.entry(log.sequence_type().to_string()).or_default() += 1;
        }
        for ty in ["AID", "AMID", "APID", "APMID"] {
            let share = counts.get(ty).copied().unwrap_or(0) as f64 / n as f64;
            assert!(share > 0.08, "{ty}: {share:.3} of {counts:?}");
        }
        let repeats: usize = counts
            .iter()
            .filter(|(t, _)| t.parse::<SequenceType>().unwrap().has_repeats())
            .map(|(_, c)| c)
            .sum();
        let share = repeats as f64 / n as f64;
        assert!(
            (0.02..0.25).contains(&share),
            "retried primitives in {share:.3} of episodes: {counts:?}"
        );
    }

    #[test]
    fn the_same_seed_and_index_replay_exactly() {
        let params = SimParams::default();
        assert_eq!(
            demonstrate(&checked(&params), 0.0, 42, 7).unwrap(),
            demonstrate(&checked(&params), 0.0, 42, 7).unwrap()
        );
        assert_ne!(
            demonstrate(&checked(&params), 0.0, 42, 7).unwrap().steps,
            demonstrate(&checked(&params), 0.0, 42, 8).unwrap().steps
        );
    }
}
