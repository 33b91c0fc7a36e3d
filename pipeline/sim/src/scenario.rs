//! The scenario families: how an episode's initial world, its scene (texture, neighbours,
//! lighting) and, for static episodes, its first Approach error follow from
//! (global seed, episode index) alone.

use rand::distributions::{Distribution, WeightedIndex};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::params::{ScenarioKind, SimParams, StaticType};
use crate::primitives::{gaussian2, polar};
use crate::world::{Obstacle, Vec2, World, add};

/// The independent random streams of one episode, so that changing how images look
/// does not change what happens, and the reverse.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Stream {
    /// The scenario draw: world and scene.
    Setup,
    /// The primitives' outcomes.
    Dynamics,
    /// Per-image lighting and sensor noise.
    Camera,
    /// The episode's look: cover, brushing, neighbours, light direction, wood.
    Scene,
}

/// The random stream `stream` of episode `index` under `seed`.
pub(crate) fn episode_rng(seed: u64, index: u64, stream: Stream) -> ChaCha8Rng {
    let salt = match stream {
        Stream::Setup => 0x5eed_0001_u64,
        Stream::Dynamics => 0x5eed_0002,
        Stream::Camera => 0x5eed_0003,
        Stream::Scene => 0x5eed_0004,
    };
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed.rotate_left(17) ^ salt.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    rng.set_stream(index);
    rng
}

/// One brushed-metal streak, anchored on the cover.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Streak {
    /// Start point (mm).
    pub start_mm: Vec2,
    /// Length (mm).
    pub length_mm: f64,
    /// Direction (rad).
    pub angle_rad: f64,
    /// Brightness change: positive lighter, negative darker (0–255 scale).
    pub shade: f64,
}

/// What the camera sees besides the state: the cover's look and the features around
/// the bolt. Fixed for an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// The cover's base grey level (0–255).
    pub cover_level: f64,
    /// Per-channel tint added to the base (RGB).
    pub cover_tint: [f64; 3],
    /// The brushing direction (rad).
    pub brush_angle_rad: f64,
    /// Streaks of the brushed finish.
    pub streaks: Vec<Streak>,
    /// Rotation of the target bolt's hex head (rad).
    pub bolt_yaw_rad: f64,
    /// A neighbouring bolt, if one is near enough to be seen sometimes.
    pub neighbour_mm: Option<Vec2>,
    /// Its hex rotation (rad).
    pub neighbour_yaw_rad: f64,
    /// A stamped rib on the cover: a point on it and its direction.
    pub rib: Option<(Vec2, f64)>,
    /// Direction the light comes from (rad).
    pub light_angle_rad: f64,
    /// Wood colour of the obstacle (RGB).
    pub wood_rgb: [f64; 3],
    /// Grain phases of the obstacle.
    pub grain_phases: Vec<f64>,
}

/// An episode's starting point.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSetup {
    /// The world at s0.
    pub world: World,
    /// The scene the camera renders.
    pub scene: Scene,
    /// For static episodes, the error of the first Approach, drawn so that the episode
    /// is of its requested type.
    pub first_approach_error_mm: Option<Vec2>,
    /// For static episodes, the requested type.
    pub requested_type: Option<StaticType>,
}

/// Draws episode `index` under `seed`, as evaluation draws it (no block over the bolt).
pub fn setup_episode(params: &SimParams, seed: u64, index: u64) -> EpisodeSetup {
    setup_demonstration(params, 0.0, seed, index)
}

/// Draws episode `index` under `seed` as the demonstrations do: a blocked static
/// episode's block lies over the bolt itself with probability `covering_block_share`
/// (`simulate.covering_block_share`); 0 draws what [`setup_episode`] draws.
pub fn setup_demonstration(
    params: &SimParams,
    covering_block_share: f64,
    seed: u64,
    index: u64,
) -> EpisodeSetup {
    let mut rng = episode_rng(seed, index, Stream::Setup);
    let nominal = params.world.bolt_nominal_mm;
    let s = &params.scenario;
    let (bolt_true, obstacle, first_error, requested) = match s.kind {
        ScenarioKind::Static => {
            let ty = s
                .static_type
                .unwrap_or_else(|| draw_static_type(&mut rng, s.static_mix));
            let error = static_approach_error(params, ty.aligned(), &mut rng);
            let clearance = params.world.clearance_radius_mm;
            let washer_r = params.world.washer_diameter_mm / 2.0;
            let obstacle = if ty.blocked() {
                // Drawn only when asked for, so that share 0 keeps every episode as it was.
                let covering = covering_block_share > 0.0 && rng.gen_bool(covering_block_share);
                Some(if covering {
                    cover_bolt(params, nominal, &mut rng)
                } else {
                    let gap = rng.gen_range(washer_r + 0.5..clearance - 0.5);
                    place_obstacle(params, nominal, gap, &mut rng)
                })
            } else {
                let distractor =
                    (s.distractor_obstacle_rate * 2.0 * params.camera.difficulty).min(1.0);
                rng.gen_bool(distractor).then(|| {
                    let gap = rng.gen_range(clearance + 1.0..clearance + 7.0);
                    place_obstacle(params, nominal, gap, &mut rng)
                })
            };
            (nominal, obstacle, Some(error), Some(ty))
        }
        ScenarioKind::BoltShift => (
            add(nominal, gaussian2(&mut rng, s.sigma_mm)),
            None,
            None,
            None,
        ),
        ScenarioKind::Obstacle => {
            let center = add(nominal, gaussian2(&mut rng, s.sigma_mm));
            let mut block = random_block(params, &mut rng);
            block.center_mm = center;
            (nominal, Some(block), None, None)
        }
    };
    let scene = if params.camera.fixed_scene {
        // One look for every episode: the scene stream of episode 0, around this bolt.
        draw_scene(params, bolt_true, &mut episode_rng(seed, 0, Stream::Scene))
    } else {
        draw_scene(
            params,
            bolt_true,
            &mut episode_rng(seed, index, Stream::Scene),
        )
    };
    EpisodeSetup {
        world: World {
            bolt_nominal_mm: nominal,
            bolt_true_mm: bolt_true,
            // Before Approach the tool is away from the bolt, out of view.
            tool_mm: add(nominal, [0.0, -80.0]),
            obstacle,
            socket_fitted: false,
            bolt_removed: false,
        },
        scene,
        first_approach_error_mm: first_error,
        requested_type: requested,
    }
}

fn draw_static_type(rng: &mut ChaCha8Rng, mix: [f64; 4]) -> StaticType {
    // The mix is validated to have a positive sum, so the index is always built.
    match WeightedIndex::new(mix) {
        Ok(dist) => StaticType::ALL[dist.sample(rng)],
        Err(_) => StaticType::Ai,
    }
}

/// An Approach error inside (aligned) or outside (misaligned) the Insert tolerance.
fn static_approach_error(params: &SimParams, aligned: bool, rng: &mut ChaCha8Rng) -> Vec2 {
    let p = &params.primitives;
    let tol = p.insert_tolerance_mm;
    // Misaligned episodes keep the bolt where Mate can see it.
    let max_r = p.mate_view_radius_mm - 1.0;
    if rng.gen_bool(params.scenario.near_tolerance_share) {
        let r = if aligned {
            tol * rng.gen_range(0.8..0.98)
        } else {
            tol * rng.gen_range(1.02..1.2)
        };
        return polar(rng, r);
    }
    for _ in 0..10_000 {
        let e = gaussian2(rng, p.approach_sigma_mm);
        let r = e[0].hypot(e[1]);
        if (aligned && r < tol) || (!aligned && r >= tol && r <= max_r) {
            return e;
        }
    }
    // Only reached when σ makes the class nearly impossible: draw it directly.
    let r = if aligned {
        tol * rng.gen_range(0.0..0.95)
    } else {
        rng.gen_range(tol * 1.05..max_r.max(tol * 1.1))
    };
    polar(rng, r)
}

fn random_block(params: &SimParams, rng: &mut ChaCha8Rng) -> Obstacle {
    let w = &params.world;
    Obstacle {
        center_mm: [0.0, 0.0],
        length_mm: rng.gen_range(w.obstacle_length_mm[0]..=w.obstacle_length_mm[1]),
        width_mm: rng.gen_range(w.obstacle_width_mm[0]..=w.obstacle_width_mm[1]),
        yaw_rad: rng.gen_range(0.0..std::f64::consts::PI),
    }
}

/// A block lying over `bolt`: its centre within half its width of the bolt, in a random
/// direction, so the bolt is under it.
fn cover_bolt(params: &SimParams, bolt: Vec2, rng: &mut ChaCha8Rng) -> Obstacle {
    let mut block = random_block(params, rng);
    let offset_mm = rng.gen_range(0.0..block.width_mm / 2.0);
    block.center_mm = add(bolt, polar(rng, offset_mm));
    block
}

/// A block whose nearest point is `gap_mm` from `bolt`, in a random direction.
fn place_obstacle(params: &SimParams, bolt: Vec2, gap_mm: f64, rng: &mut ChaCha8Rng) -> Obstacle {
    let mut block = random_block(params, rng);
    let direction = polar(rng, 1.0);
    // Moving the block outward along a ray from the bolt never brings it closer
    // (it is convex), so bisection finds the distance.
    let (mut lo, mut hi) = (0.0, 200.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        block.center_mm = add(bolt, [direction[0] * mid, direction[1] * mid]);
        if block.distance_to(bolt) < gap_mm {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    block.center_mm = add(bolt, [direction[0] * hi, direction[1] * hi]);
    block
}

fn draw_scene(params: &SimParams, bolt: Vec2, rng: &mut ChaCha8Rng) -> Scene {
    let brush_angle_rad = rng.gen_range(-0.25..0.25);
    let streaks = (0..140)
        .map(|_| Streak {
            start_mm: add(
                bolt,
                [rng.gen_range(-45.0..45.0), rng.gen_range(-45.0..45.0)],
            ),
            length_mm: rng.gen_range(6.0..30.0),
            angle_rad: brush_angle_rad + rng.gen_range(-0.03..0.03),
            shade: rng.gen_range(-22.0..22.0),
        })
        .collect();
    let w = &params.world;
    let neighbour_mm = rng.gen_bool(0.85).then(|| {
        let r = rng.gen_range(w.neighbour_distance_mm[0]..=w.neighbour_distance_mm[1]);
        add(bolt, polar(rng, r))
    });
    let rib = rng.gen_bool(0.6).then(|| {
        let r = rng.gen_range(14.0..24.0);
        let at = polar(rng, r);
        let along = at[1].atan2(at[0]) + std::f64::consts::FRAC_PI_2;
        (add(bolt, at), along)
    });
    Scene {
        cover_level: rng.gen_range(125.0..170.0),
        cover_tint: [
            rng.gen_range(-6.0..4.0),
            rng.gen_range(-3.0..3.0),
            rng.gen_range(-2.0..8.0),
        ],
        brush_angle_rad,
        streaks,
        bolt_yaw_rad: rng.gen_range(0.0..std::f64::consts::FRAC_PI_3),
        neighbour_mm,
        neighbour_yaw_rad: rng.gen_range(0.0..std::f64::consts::FRAC_PI_3),
        rib,
        light_angle_rad: rng.gen_range(0.0..std::f64::consts::TAU),
        wood_rgb: [
            rng.gen_range(150.0..185.0),
            rng.gen_range(100.0..130.0),
            rng.gen_range(55.0..80.0),
        ],
        grain_phases: (0..7)
            .map(|_| rng.gen_range(0.0..std::f64::consts::TAU))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn static_types_hold_after_the_first_approach() {
        let mut params = SimParams::default();
        let tol = params.primitives.insert_tolerance_mm;
        let clearance = params.world.clearance_radius_mm;
        for ty in StaticType::ALL {
            params.scenario.static_type = Some(ty);
            for index in 0..200 {
                let setup = setup_episode(&params, 9, index);
                let e = setup.first_approach_error_mm.unwrap();
                assert_eq!(
                    e[0].hypot(e[1]) < tol,
                    ty.aligned(),
                    "{ty:?} episode {index}"
                );
                assert_eq!(
                    setup.world.blocked(clearance),
                    ty.blocked(),
                    "{ty:?} episode {index}"
                );
            }
        }
    }

    #[test]
    fn covering_blocks_lie_over_the_bolt_and_share_zero_changes_nothing() {
        let mut params = SimParams::default();
        params.scenario.static_type = Some(StaticType::Api);
        let washer_r = params.world.washer_diameter_mm / 2.0;
        let clearance = params.world.clearance_radius_mm;
        let gap = |share: f64, index| {
            let world = setup_demonstration(&params, share, 9, index).world;
            assert!(world.blocked(clearance), "episode {index}");
            world.obstacle.unwrap().distance_to(world.bolt_true_mm)
        };
        for index in 0..50 {
            assert!(gap(0.0, index) > washer_r, "episode {index}");
        }
        let before: Vec<_> = (0..20).map(|i| setup_episode(&params, 9, i)).collect();
        for index in 0..50 {
            assert_eq!(gap(1.0, index), 0.0, "episode {index}");
        }
        let after: Vec<_> = (0..20)
            .map(|i| setup_demonstration(&params, 0.0, 9, i))
            .collect();
        assert_eq!(before, after);
        let covered = (0..200).filter(|&i| gap(0.5, i) == 0.0).count();
        assert!((70..130).contains(&covered), "{covered} of 200");
    }

    #[test]
    fn an_episode_depends_only_on_seed_and_index() {
        let params = SimParams::default();
        assert_eq!(setup_episode(&params, 3, 17), setup_episode(&params, 3, 17));
        assert_ne!(
            setup_episode(&params, 3, 17).scene,
            setup_episode(&params, 3, 18).scene
        );
        assert_ne!(
            setup_episode(&params, 3, 17).scene,
            setup_episode(&params, 4, 17).scene
        );
    }

    #[test]
    fn a_fixed_scene_is_the_same_look_in_every_episode() {
        let mut params = SimParams::default();
        params.camera.fixed_scene = true;
        let (a, b) = (
            setup_episode(&params, 3, 1).scene,
            setup_episode(&params, 3, 2).scene,
        );
        assert_eq!(
            (a.cover_level, a.bolt_yaw_rad, a.light_angle_rad),
            (b.cover_level, b.bolt_yaw_rad, b.light_angle_rad)
        );
        assert_ne!(
            setup_episode(&params, 3, 1).first_approach_error_mm,
            setup_episode(&params, 3, 2).first_approach_error_mm
        );
    }

    #[test]
    fn bolt_shift_follows_sigma() {
        let mut params = SimParams::default();
        params.scenario.kind = ScenarioKind::BoltShift;
        params.scenario.sigma_mm = 2.0;
        let n = 2000;
        let var: f64 = (0..n)
            .map(|i| {
                let w = setup_episode(&params, 1, i).world;
                let d = crate::world::sub(w.bolt_true_mm, w.bolt_nominal_mm);
                d[0] * d[0]
            })
            .sum::<f64>()
            / n as f64;
        assert!((var.sqrt() - 2.0).abs() < 0.15, "σ estimate {}", var.sqrt());
    }
}
