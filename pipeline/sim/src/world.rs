//! The world's state: where the bolt really is, where the tool is, the obstacle, and
//! whether the socket is fitted or the bolt removed. Positions are in the cover plane,
//! millimetres; angles in radians.

use serde::{Deserialize, Serialize};

/// A 2-D point or vector in the cover plane (millimetres).
pub type Vec2 = [f64; 2];

pub(crate) fn sub(a: Vec2, b: Vec2) -> Vec2 {
    [a[0] - b[0], a[1] - b[1]]
}

pub(crate) fn add(a: Vec2, b: Vec2) -> Vec2 {
    [a[0] + b[0], a[1] + b[1]]
}

pub(crate) fn norm(a: Vec2) -> f64 {
    a[0].hypot(a[1])
}

/// The wood block: a rectangle on the cover.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// Centre position (mm).
    pub center_mm: Vec2,
    /// Length along its own x axis (mm).
    pub length_mm: f64,
    /// Width along its own y axis (mm).
    pub width_mm: f64,
    /// Rotation of its x axis from the cover's x axis (rad).
    pub yaw_rad: f64,
}

impl Obstacle {
    /// The shortest distance from `point` to the block (0 inside it).
    pub fn distance_to(&self, point: Vec2) -> f64 {
        let d = sub(point, self.center_mm);
        let (s, c) = self.yaw_rad.sin_cos();
        // The point in the block's own frame.
        let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
        let dx = (local[0].abs() - self.length_mm / 2.0).max(0.0);
        let dy = (local[1].abs() - self.width_mm / 2.0).max(0.0);
        dx.hypot(dy)
    }

    /// The block's corners (mm), counter-clockwise.
    pub fn corners(&self) -> [Vec2; 4] {
        let (s, c) = self.yaw_rad.sin_cos();
        let (hl, hw) = (self.length_mm / 2.0, self.width_mm / 2.0);
        [[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]].map(|[x, y]| {
            [
                self.center_mm[0] + c * x - s * y,
                self.center_mm[1] + s * x + c * y,
            ]
        })
    }
}

/// The simulator's true state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    /// Where perception believes the bolt is (s0's coarse position).
    pub bolt_nominal_mm: Vec2,
    /// Where the bolt really is (nominal plus the scenario's shift).
    pub bolt_true_mm: Vec2,
    /// The nut runner's axis in the cover plane; the camera looks down it.
    pub tool_mm: Vec2,
    /// The wood block, if any.
    pub obstacle: Option<Obstacle>,
    /// s1: the socket is fitted over the bolt head.
    pub socket_fitted: bool,
    /// s2: the bolt is removed.
    pub bolt_removed: bool,
}

impl World {
    /// The true bolt position relative to the tool (mm): where the bolt appears from the
    /// image centre.
    pub fn bolt_offset_mm(&self) -> Vec2 {
        sub(self.bolt_true_mm, self.tool_mm)
    }

    /// Distance between the tool axis and the bolt axis (mm).
    pub fn misalignment_mm(&self) -> f64 {
        norm(self.bolt_offset_mm())
    }

    /// True when the obstacle intrudes into the clearance zone around the bolt.
    pub fn blocked(&self, clearance_radius_mm: f64) -> bool {
        self.obstacle
            .is_some_and(|o| o.distance_to(self.bolt_true_mm) < clearance_radius_mm)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_to_a_rotated_block() {
        let block = Obstacle {
            center_mm: [10.0, 0.0],
            length_mm: 4.0,
            width_mm: 2.0,
            yaw_rad: 0.0,
        };
        assert!((block.distance_to([0.0, 0.0]) - 8.0).abs() < 1e-12);
        assert_eq!(block.distance_to([10.5, 0.5]), 0.0);
        let turned = Obstacle {
            yaw_rad: std::f64::consts::FRAC_PI_2,
            ..block
        };
        assert!((turned.distance_to([0.0, 0.0]) - 9.0).abs() < 1e-12);
        let corners = turned.corners();
        assert!((corners[0][0] - 11.0).abs() < 1e-12 && (corners[0][1] + 2.0).abs() < 1e-12);
    }

    #[test]
    fn blocking_follows_the_clearance_radius() {
        let mut w = World {
            bolt_nominal_mm: [0.0, 0.0],
            bolt_true_mm: [0.0, 0.0],
            tool_mm: [0.0, 0.0],
            obstacle: Some(Obstacle {
                center_mm: [15.0, 0.0],
                length_mm: 10.0,
                width_mm: 4.0,
                yaw_rad: 0.0,
            }),
            socket_fitted: false,
            bolt_removed: false,
        };
        assert!(w.blocked(11.0));
        assert!(!w.blocked(9.0));
        w.obstacle = None;
        assert!(!w.blocked(11.0));
    }
}
