//! The behaviour-cloning baseline in closed loop: after each primitive, the camera's
//! image (prepared as ingest prepared the demonstrations' images) and the primitive just
//! run go through the trained network, whose most probable primitive runs next; after an
//! observation that is no image (s0, a symbol reading) the policy does what the
//! demonstrations did after it. No symbols, operators, planner or loop rules: the
//! episode ends at the goal, where the demonstrations never went on, or at the step
//! budget. Its episodes are recorded and scored like ours.

use std::path::Path;

use unbolt_dataset::ImagePrep;
use unbolt_learn::LoadedPolicy;
use unbolt_run::{Checked, RunDir, layout};
use unbolt_schemas::{Primitive, Symbol};
use unbolt_sim::{Observation, RgbImage, Simulator};

use crate::AgentError;
use crate::execute::{EpisodeTrace, ExecParams, Policy, StepRecord, assess_step, finish};
use crate::grounding::prepared_rgb;

/// What the episode needs of an imitation policy.
pub trait Imitate {
    /// The next primitive after `previous`, from the camera's image.
    fn choose(&self, image: &RgbImage, previous: Primitive) -> Result<Primitive, AgentError>;
    /// The next primitive after reading `symbol` (None: stop there).
    fn after_symbol(&self, symbol: Symbol) -> Option<Primitive>;
}

/// A trained policy (`imitation/`) with the image preparation of its images.
pub struct Imitator {
    policy: LoadedPolicy,
    prep: ImagePrep,
}

impl Imitator {
    /// Loads the run's `imitation/` onto `device`.
    pub fn load(run: &RunDir, device: tch::Device) -> Result<Self, AgentError> {
        Self::load_dir(&run.path(layout::IMITATION.path), device)
    }

    /// Loads a policy directory onto `device`.
    pub fn load_dir(dir: &Path, device: tch::Device) -> Result<Self, AgentError> {
        let policy = LoadedPolicy::load(dir, device)?;
        let prep = policy.record.image.unwrap_or_default();
        Ok(Self { policy, prep })
    }
}

impl Imitate for Imitator {
    fn choose(&self, image: &RgbImage, previous: Primitive) -> Result<Primitive, AgentError> {
        let rgb = prepared_rgb(image, self.prep)?;
        Ok(self.policy.choose(&rgb, previous)?)
    }

    fn after_symbol(&self, symbol: Symbol) -> Option<Primitive> {
        self.policy.after_symbol(symbol)
    }
}

/// Runs one episode with the imitation policy; scored as [`crate::run_episode`] scores
/// ours (it never plans, so a success is a first success).
pub fn run_imitation_episode(
    sim: &mut Simulator,
    policy: &dyn Imitate,
    exec: &Checked<ExecParams>,
) -> Result<EpisodeTrace, AgentError> {
    let goal = exec.goal.symbol();
    let mut trace = EpisodeTrace::new(sim.info().episode_id.clone(), Policy::Imitation, exec.goal);
    let mut next = policy.after_symbol(Symbol::S0);
    while let Some(action) = next
        && trace.actions < exec.step_budget
    {
        let necessary = sim.expert_action() == action;
        trace.actions += 1;
        let (observed, image, reached) = match sim.apply(action) {
            Observation::Symbol(s) => {
                next = if s == goal {
                    None
                } else {
                    policy.after_symbol(s)
                };
                (s.name().to_owned(), None, s == goal)
            }
            Observation::Image(img) => {
                next = Some(policy.choose(&img, action)?);
                ("image".to_owned(), Some(img), false)
            }
        };
        trace.steps.push(StepRecord {
            step: trace.actions,
            action,
            necessary: None,
            observed,
            image,
            mu: None,
            familiarity: None,
            observed_distribution: Vec::new(),
            believed_distribution: None,
            doubted: None,
            belief: None,
            predicted: None,
            kl_deviation: None,
            branch: None,
            replanned: false,
            plan: next.into_iter().collect(),
            plan_meets_goal: false,
            plan_goal_probability: 0.0,
            truth: None,
        });
        assess_step(&mut trace, sim, necessary, exec.goal);
        if reached {
            trace.success = true;
            break;
        }
    }
    Ok(finish(trace, exec.step_budget))
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_run::Check;
    use unbolt_sim::{ScenarioKind, SimParams, StaticType};

    /// The expert's rule read off the simulator's truth would be cheating; this policy
    /// follows a fixed sequence instead, so the episode loop itself is what is tested.
    struct Scripted(Vec<Primitive>);

    impl Imitate for Scripted {
        fn choose(&self, _: &RgbImage, previous: Primitive) -> Result<Primitive, AgentError> {
            let at = self.0.iter().position(|p| *p == previous).unwrap_or(0);
            Ok(self.0.get(at + 1).copied().unwrap_or(Primitive::Insert))
        }
        fn after_symbol(&self, symbol: Symbol) -> Option<Primitive> {
            (symbol == Symbol::S0).then_some(self.0[0])
        }
    }

    fn sim(kind: StaticType, seed: u64) -> Simulator {
        let mut p = SimParams::default();
        p.scenario.kind = ScenarioKind::Static;
        p.scenario.static_type = Some(kind);
        Simulator::start(&p.checked().unwrap(), seed, 0).unwrap()
    }

    #[test]
    fn the_policys_primitives_run_until_the_goal_and_are_scored() {
        use Primitive::*;
        let exec = ExecParams::default().checked().unwrap();
        // AI from an aligned, clear start: Approach, Insert reaches s1.
        let mut s = sim(StaticType::Ai, 1);
        let t = run_imitation_episode(&mut s, &Scripted(vec![Approach, Insert]), &exec).unwrap();
        assert!(t.success && t.first_success, "{}", t.sequence());
        assert_eq!(t.policy, Policy::Imitation);
        assert_eq!(t.sequence(), "AI");
        assert!(t.rigorous_success);
        // An AMI start with a policy that never mates: Insert fails until the budget.
        let mut s = sim(StaticType::Ami, 1);
        let t = run_imitation_episode(&mut s, &Scripted(vec![Approach, Insert]), &exec).unwrap();
        assert!(!t.success, "{}", t.sequence());
        assert!(t.budget_exhausted);
        assert_eq!(t.actions, exec.step_budget);
        assert!(t.unnecessary_actions > 0);
    }
}
