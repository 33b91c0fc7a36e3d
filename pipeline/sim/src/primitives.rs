//! What each action primitive does to the world, with its seeded stochastic outcome.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use unbolt_schemas::Primitive;

use crate::params::SimParams;
use crate::world::{Vec2, World, add, norm, sub};

/// A sample of N(0, σ²) per axis.
pub(crate) fn gaussian2(rng: &mut impl Rng, sigma_mm: f64) -> Vec2 {
    let x: f64 = StandardNormal.sample(rng);
    let y: f64 = StandardNormal.sample(rng);
    [x * sigma_mm, y * sigma_mm]
}

/// A vector of length `r` in a uniformly random direction.
pub(crate) fn polar(rng: &mut impl Rng, r: f64) -> Vec2 {
    let angle = rng.gen_range(0.0..std::f64::consts::TAU);
    [r * angle.cos(), r * angle.sin()]
}

/// Applies `primitive`. `approach_error_mm` is the error of this Approach when the
/// scenario fixed it in advance (static episodes of a requested type); otherwise it is
/// drawn here.
pub(crate) fn apply(
    world: &mut World,
    primitive: Primitive,
    params: &SimParams,
    rng: &mut impl Rng,
    approach_error_mm: Option<Vec2>,
) {
    let p = &params.primitives;
    let clearance = params.world.clearance_radius_mm;
    match primitive {
        Primitive::Approach => {
            let error = approach_error_mm.unwrap_or_else(|| gaussian2(rng, p.approach_sigma_mm));
            world.tool_mm = add(world.bolt_nominal_mm, error);
        }
        Primitive::Mate => {
            // Visual alignment needs the bolt in view; it then centres on it, leaving a
            // residual, and sometimes stops short of the tolerance.
            if world.misalignment_mm() <= p.mate_view_radius_mm {
                let residual = if rng.gen_bool(p.mate_failure_rate) {
                    let r = p.insert_tolerance_mm * rng.gen_range(1.05..2.0);
                    polar(rng, r)
                } else {
                    gaussian2(rng, p.mate_residual_sigma_mm)
                };
                world.tool_mm = sub(world.bolt_true_mm, residual);
            }
        }
        Primitive::Push => {
            if let Some(obstacle) = world.obstacle.as_mut()
                && obstacle.distance_to(world.bolt_true_mm) < clearance
            {
                let away = sub(obstacle.center_mm, world.bolt_true_mm);
                let direction = if norm(away) > 1e-9 {
                    [away[0] / norm(away), away[1] / norm(away)]
                } else {
                    polar(rng, 1.0)
                };
                let margin = rng.gen_range(p.push_clear_margin_mm[0]..=p.push_clear_margin_mm[1]);
                let full =
                    distance_to_clear(obstacle, world.bolt_true_mm, direction, clearance + margin);
                let moved = if rng.gen_bool(p.push_success_rate) {
                    full
                } else {
                    // A partial push: the block moves, but not out of the zone.
                    let needed =
                        distance_to_clear(obstacle, world.bolt_true_mm, direction, clearance);
                    needed * rng.gen_range(0.2..0.7)
                };
                obstacle.center_mm = add(
                    obstacle.center_mm,
                    [direction[0] * moved, direction[1] * moved],
                );
            }
            if rng.gen_bool(p.push_disturb_rate) {
                world.tool_mm = add(world.tool_mm, gaussian2(rng, p.push_disturb_sigma_mm));
            }
        }
        Primitive::Insert => {
            if world.misalignment_mm() < p.insert_tolerance_mm && !world.blocked(clearance) {
                world.socket_fitted = true;
            }
        }
        Primitive::Disassemble => {
            if world.socket_fitted {
                world.bolt_removed = true;
            }
        }
    }
}

/// How far the block must move along `direction` until it is `target_mm` from `bolt`.
fn distance_to_clear(
    obstacle: &crate::world::Obstacle,
    bolt: Vec2,
    direction: Vec2,
    target_mm: f64,
) -> f64 {
    let step_mm = 0.25;
    let mut moved = 0.0;
    let mut probe = *obstacle;
    while probe.distance_to(bolt) < target_mm && moved < 200.0 {
        moved += step_mm;
        probe.center_mm = add(
            obstacle.center_mm,
            [direction[0] * moved, direction[1] * moved],
        );
    }
    moved
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Obstacle;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn world(tool: Vec2, obstacle: Option<Obstacle>) -> World {
        World {
            bolt_nominal_mm: [0.0, 0.0],
            bolt_true_mm: [0.0, 0.0],
            tool_mm: tool,
            obstacle,
            socket_fitted: false,
            bolt_removed: false,
        }
    }

    fn blocking_block() -> Obstacle {
        Obstacle {
            center_mm: [12.0, 0.0],
            length_mm: 10.0,
            width_mm: 6.0,
            yaw_rad: 0.0,
        }
    }

    #[test]
    fn insert_fits_only_when_aligned_and_clear() {
        let params = SimParams::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut w = world([0.5, 0.0], None);
        apply(&mut w, Primitive::Insert, &params, &mut rng, None);
        assert!(w.socket_fitted);

        let mut misaligned = world([2.0, 0.0], None);
        apply(&mut misaligned, Primitive::Insert, &params, &mut rng, None);
        assert!(!misaligned.socket_fitted);

        let mut blocked = world([0.5, 0.0], Some(blocking_block()));
        assert!(blocked.blocked(params.world.clearance_radius_mm));
        apply(&mut blocked, Primitive::Insert, &params, &mut rng, None);
        assert!(!blocked.socket_fitted);
    }

    #[test]
    fn disassemble_needs_the_socket_fitted() {
        let params = SimParams::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut w = world([0.0, 0.0], None);
        apply(&mut w, Primitive::Disassemble, &params, &mut rng, None);
        assert!(!w.bolt_removed);
        w.socket_fitted = true;
        apply(&mut w, Primitive::Disassemble, &params, &mut rng, None);
        assert!(w.bolt_removed);
    }

    #[test]
    fn a_successful_push_clears_and_a_partial_one_does_not() {
        let mut params = SimParams::default();
        params.primitives.push_disturb_rate = 0.0;
        let clearance = params.world.clearance_radius_mm;
        params.primitives.push_success_rate = 1.0;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut w = world([0.0, 0.0], Some(blocking_block()));
        apply(&mut w, Primitive::Push, &params, &mut rng, None);
        assert!(!w.blocked(clearance));
        assert_eq!(w.tool_mm, [0.0, 0.0]);

        params.primitives.push_success_rate = 0.0;
        let mut w = world([0.0, 0.0], Some(blocking_block()));
        let before = w.obstacle.unwrap().distance_to([0.0, 0.0]);
        apply(&mut w, Primitive::Push, &params, &mut rng, None);
        let after = w.obstacle.unwrap().distance_to([0.0, 0.0]);
        assert!(w.blocked(clearance) && after > before);
    }

    #[test]
    fn mate_aligns_when_the_bolt_is_in_view() {
        let mut params = SimParams::default();
        params.primitives.mate_failure_rate = 0.0;
        let tol = params.primitives.insert_tolerance_mm;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..50 {
            let mut w = world([3.0, -2.0], None);
            apply(&mut w, Primitive::Mate, &params, &mut rng, None);
            assert!(w.misalignment_mm() < tol, "{}", w.misalignment_mm());
        }
        let mut out_of_view = world([30.0, 0.0], None);
        apply(&mut out_of_view, Primitive::Mate, &params, &mut rng, None);
        assert_eq!(out_of_view.tool_mm, [30.0, 0.0]);

        params.primitives.mate_failure_rate = 1.0;
        let mut failing = world([3.0, 0.0], None);
        apply(&mut failing, Primitive::Mate, &params, &mut rng, None);
        assert!(failing.misalignment_mm() >= tol);
    }

    #[test]
    fn approach_uses_a_given_error() {
        let params = SimParams::default();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut w = world([50.0, 50.0], None);
        apply(
            &mut w,
            Primitive::Approach,
            &params,
            &mut rng,
            Some([0.3, -0.2]),
        );
        assert_eq!(w.tool_mm, [0.3, -0.2]);
    }
}
