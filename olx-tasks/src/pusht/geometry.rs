//! Planar geometry of Push-T: 2-D poses, the T shape (two rectangles in the T frame) and the
//! pusher. Meters and radians; yaw counter-clockwise about world +z.

use serde::{Deserialize, Serialize};

/// Radius of the cylindrical pusher tip (m).
pub const PUSHER_RADIUS: f64 = 0.012;
/// Height of the T block's centre above the table (m): half its 0.04 m thickness.
pub const TEE_HALF_THICKNESS: f64 = 0.02;

/// Wraps an angle to `(-π, π]` (rad).
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// A planar pose: position (m) and yaw (rad) in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Yaw (rad), counter-clockwise about +z.
    pub yaw: f64,
}

impl Pose2 {
    /// A pose from its components.
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// Maps a point from this pose's local frame to the world frame.
    pub fn to_world(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }

    /// Maps a world point into this pose's local frame.
    pub fn to_local(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p[0] - self.x, p[1] - self.y);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// Rotates a world direction into this pose's local frame.
    pub fn dir_to_local(&self, v: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [c * v[0] + s * v[1], -s * v[0] + c * v[1]]
    }

    /// Rotates a local direction into the world frame.
    pub fn dir_to_world(&self, v: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [c * v[0] - s * v[1], s * v[0] + c * v[1]]
    }

    /// This pose expressed in the frame of `frame` (yaw wrapped to `(-π, π]`).
    pub fn relative_to(&self, frame: &Pose2) -> Pose2 {
        let p = frame.to_local([self.x, self.y]);
        Pose2::new(p[0], p[1], wrap_angle(self.yaw - frame.yaw))
    }

    /// Distance between the positions (m).
    pub fn distance(&self, other: &Pose2) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }

    /// Absolute yaw difference wrapped to `[0, π]` (rad).
    pub fn yaw_error(&self, other: &Pose2) -> f64 {
        wrap_angle(self.yaw - other.yaw).abs()
    }
}

/// An axis-aligned rectangle in the T frame: centre and half sizes (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Centre (m).
    pub center: [f64; 2],
    /// Half sizes along x and y (m).
    pub half: [f64; 2],
}

impl Rect {
    /// Whether a point lies inside or on the rectangle grown by `margin` on every side.
    pub fn contains(&self, p: [f64; 2], margin: f64) -> bool {
        (p[0] - self.center[0]).abs() <= self.half[0] + margin
            && (p[1] - self.center[1]).abs() <= self.half[1] + margin
    }

    /// Euclidean distance from a point to the rectangle (0 inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let dx = ((p[0] - self.center[0]).abs() - self.half[0]).max(0.0);
        let dy = ((p[1] - self.center[1]).abs() - self.half[1]).max(0.0);
        dx.hypot(dy)
    }

    /// Whether the segment `a`–`b` passes through the interior of the rectangle grown by
    /// `margin` (slab test).
    pub fn intersects_segment(&self, a: [f64; 2], b: [f64; 2], margin: f64) -> bool {
        let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
        for k in 0..2 {
            let lo = self.center[k] - self.half[k] - margin;
            let hi = self.center[k] + self.half[k] + margin;
            let d = b[k] - a[k];
            if d.abs() < 1e-12 {
                if a[k] <= lo || a[k] >= hi {
                    return false;
                }
            } else {
                let (mut ta, mut tb) = ((lo - a[k]) / d, (hi - a[k]) / d);
                if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                }
                t0 = t0.max(ta);
                t1 = t1.min(tb);
                if t0 >= t1 {
                    return false;
                }
            }
        }
        true
    }
}

/// The T block of ManiSkill's Planar-PushT: bar 0.20 × 0.05 centred at y = −0.0375 and stem
/// 0.05 × 0.15 centred at y = +0.0625 in the T frame (the frame the simulator reports).
pub const TEE_RECTS: [Rect; 2] = [
    Rect {
        center: [0.0, -0.0375],
        half: [0.1, 0.025],
    },
    Rect {
        center: [0.0, 0.0625],
        half: [0.025, 0.075],
    },
];

/// Area of the T (m²).
pub const TEE_AREA: f64 = 0.2 * 0.05 + 0.05 * 0.15;

/// Outline of the T in the T frame, counter-clockwise (8 vertices, m).
pub const TEE_OUTLINE: [[f64; 2]; 8] = [
    [-0.1, -0.0625],
    [0.1, -0.0625],
    [0.1, -0.0125],
    [0.025, -0.0125],
    [0.025, 0.1375],
    [-0.025, 0.1375],
    [-0.025, -0.0125],
    [-0.1, -0.0125],
];

/// Whether a point given in the T frame lies inside the T.
pub fn tee_contains_local(p: [f64; 2]) -> bool {
    TEE_RECTS.iter().any(|r| r.contains(p, 0.0))
}

/// Distance from a point in the T frame to the T (0 inside).
pub fn tee_distance_local(p: [f64; 2]) -> f64 {
    TEE_RECTS
        .iter()
        .map(|r| r.distance(p))
        .fold(f64::INFINITY, f64::min)
}

/// Distance from a world point to the T at `pose` (0 inside).
pub fn tee_distance(pose: &Pose2, p: [f64; 2]) -> f64 {
    tee_distance_local(pose.to_local(p))
}

/// The T outline's vertices in the world frame for a T at `pose`.
pub fn tee_vertices(pose: &Pose2) -> [[f64; 2]; 8] {
    TEE_OUTLINE.map(|v| pose.to_world(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trip_and_relative() {
        let pose = Pose2::new(0.3, -0.2, 1.1);
        let p = [0.05, 0.07];
        let w = pose.to_world(p);
        let back = pose.to_local(w);
        assert!((back[0] - p[0]).abs() < 1e-12 && (back[1] - p[1]).abs() < 1e-12);
        let rel = pose.relative_to(&pose);
        assert!(rel.x.abs() < 1e-12 && rel.y.abs() < 1e-12 && rel.yaw.abs() < 1e-12);
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
    }

    #[test]
    fn tee_shape_membership_and_distance() {
        assert!(tee_contains_local([0.09, -0.05]));
        assert!(tee_contains_local([0.0, 0.13]));
        assert!(!tee_contains_local([0.05, 0.05]));
        assert!((tee_distance_local([0.05, 0.0]) - 0.0125).abs() < 1e-12);
        assert!((tee_distance_local([0.0, 0.2]) - 0.0625).abs() < 1e-12);
        // The outline's shoelace area equals the two rectangles' area.
        let mut a = 0.0;
        for i in 0..8 {
            let (p, q) = (TEE_OUTLINE[i], TEE_OUTLINE[(i + 1) % 8]);
            a += p[0] * q[1] - q[0] * p[1];
        }
        assert!((a / 2.0 - TEE_AREA).abs() < 1e-12);
    }

    #[test]
    fn segment_slab_test() {
        let r = Rect {
            center: [0.0, 0.0],
            half: [0.1, 0.05],
        };
        assert!(r.intersects_segment([-0.2, 0.0], [0.2, 0.0], 0.0));
        assert!(!r.intersects_segment([-0.2, 0.06], [0.2, 0.06], 0.0));
        assert!(r.intersects_segment([-0.2, 0.06], [0.2, 0.06], 0.02));
        assert!(!r.intersects_segment([0.2, 0.2], [0.3, -0.3], 0.0));
    }
}
