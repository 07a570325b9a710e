//! What a FurnitureSimOneLeg episode is about, apart from the physics: the scene's geometry in
//! the frames of `models/furniture_one_leg.xml`, the reset distribution and the success test
//! (dm_control's `Task`).
//!
//! Frames: world = robot base frame (x forward, z up, table surface at z = 0). The table top
//! ("plate") frame sits at the plate's centre with z up; the leg frame at the centre of the
//! leg's square body with z along the leg toward its top (the stud points along −z). A leg
//! assembled into hole `i` has the plate's orientation and sits at the plate-frame offset
//! `(HOLES[i], LEG_ASSEMBLED_Z)` (FurnitureBench's `default_assembled_pose`s, re-expressed with z
//! up).

use olx_core::control::nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use olx_core::env::EnvError;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Half width of the square plate (m).
pub const PLATE_HALF: f64 = 0.08125;
/// Half thickness of the plate (m): its centre's height when it lies on the table.
pub const PLATE_HALF_THICKNESS: f64 = 0.015625;
/// Hole axes in the plate frame (m): `hole_pp`, `hole_mp`, `hole_mm`, `hole_pm`.
pub const HOLES: [[f64; 2]; 4] = [
    [0.05625, 0.05625],
    [-0.05625, 0.05625],
    [-0.05625, -0.05625],
    [0.05625, -0.05625],
];
/// The hole the experts screw into: `hole_pp`, the one that lands in the fixture's corner.
pub const TARGET_HOLE: usize = 0;
/// Height of an assembled leg's frame above the plate's (m): half the plate plus half the leg's
/// body (FurnitureBench's 0.046875).
pub const LEG_ASSEMBLED_Z: f64 = 0.046875;
/// Half length of the leg's square body (m).
pub const LEG_HALF_LENGTH: f64 = 0.03125;
/// Half width of the leg's square body (m).
pub const LEG_HALF_WIDTH: f64 = 0.015;
/// Distance from the leg frame to the stud tip along −z (m; FurnitureBench's `_LEG_TIP_OFFSET`).
pub const LEG_TIP: f64 = 0.05625;
/// Plate centre at reset before randomization (m, world): FurnitureBench's, in the robot frame.
pub const PLATE_START: [f64; 2] = [0.5415, 0.0];
/// Leg centre at reset before randomization (m, world).
pub const LEG_START: [f64; 2] = [0.3715, 0.20];
/// Inner face of the fixture's front wall (m, world x).
pub const FIXTURE_FRONT_X: f64 = 0.6715;
/// Inner faces of the fixture's side walls (m, world ±y).
pub const FIXTURE_SIDE_Y: f64 = 0.165;
/// The plate's centre when it is seated in the fixture's +y corner (m, world).
pub const PLATE_SEATED: [f64; 2] = [FIXTURE_FRONT_X - PLATE_HALF, FIXTURE_SIDE_Y - PLATE_HALF];
/// Footprints of the fixture's walls `[x_min, x_max, y_min, y_max]` (m, world; the capsules'
/// extent), for the reset's overlap test.
pub const FIXTURE_RECTS: [[f64; 4]; 3] = [
    [0.6715, 0.6915, -0.185, 0.185],
    [0.5215, 0.6915, 0.165, 0.185],
    [0.5215, 0.6915, -0.185, -0.165],
];
/// Footprint half extents of the lying leg for the overlap test (m; FurnitureBench's 0.0875 ×
/// 0.05 box, along and across the leg).
pub const LEG_FOOTPRINT_HALF: [f64; 2] = [0.04375, 0.025];

/// FurnitureBench's `assembled_pos_threshold` (m, per axis) and `ori_bound` (cosine).
const SUCCESS_POS: f64 = 0.005;
const SUCCESS_COS: f64 = 0.94;
/// Rejection-sampling budget of [`OneLegTask::sample_start`].
const MAX_DRAWS: usize = 100_000;

/// A rigid pose: position (m, world) and orientation (unit quaternion w-x-y-z).
pub type PartPose = ([f64; 3], [f64; 4]);

/// Where one episode starts: each part's centre on the table and its yaw about world z (m, rad,
/// world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OneLegStart {
    /// Plate centre x, y (m).
    pub plate_xy: [f64; 2],
    /// Plate yaw (rad).
    pub plate_yaw: f64,
    /// Leg centre x, y (m).
    pub leg_xy: [f64; 2],
    /// Yaw of the lying leg's axis (rad; 0 = its top toward +x).
    pub leg_yaw: f64,
}

impl Default for OneLegStart {
    /// The unrandomized reset (FurnitureBench's part poses).
    fn default() -> Self {
        Self {
            plate_xy: PLATE_START,
            plate_yaw: 0.0,
            leg_xy: LEG_START,
            leg_yaw: 0.0,
        }
    }
}

/// Quaternion (w-x-y-z) of a rotation by `angle` (rad) about world z.
pub fn yaw_quat(angle: f64) -> [f64; 4] {
    let (s, c) = (angle / 2.0).sin_cos();
    [c, 0.0, 0.0, s]
}

/// `UnitQuaternion` from w-x-y-z (normalized).
pub fn unit(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

impl OneLegStart {
    /// The plate's pose lying flat at this start.
    pub fn plate_pose(&self) -> PartPose {
        let [x, y] = self.plate_xy;
        ([x, y, PLATE_HALF_THICKNESS], yaw_quat(self.plate_yaw))
    }

    /// The leg's pose lying on its side at this start: its axis horizontal at `leg_yaw`, one
    /// face down (`Rz(leg_yaw)·Ry(π/2)`).
    pub fn leg_pose(&self) -> PartPose {
        let [x, y] = self.leg_xy;
        let q = unit(yaw_quat(self.leg_yaw))
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), PI / 2.0);
        ([x, y, LEG_HALF_WIDTH], [q.w, q.i, q.j, q.k])
    }
}

/// The world pose of `offset` (a point in the frame `frame`).
pub fn frame_point(frame: &PartPose, offset: [f64; 3]) -> [f64; 3] {
    let p = Vector3::from(frame.0) + unit(frame.1) * Vector3::from(offset);
    [p.x, p.y, p.z]
}

/// The world position of hole `i`'s axis on the plate's top surface (m).
pub fn hole_position(plate: &PartPose, i: usize) -> [f64; 3] {
    let [x, y] = HOLES[i % 4];
    frame_point(plate, [x, y, PLATE_HALF_THICKNESS])
}

/// The world position of the leg's stud tip (m).
pub fn leg_tip(leg: &PartPose) -> [f64; 3] {
    frame_point(leg, [0.0, 0.0, -LEG_TIP])
}

/// The pose a leg has when it is assembled into hole `i` of a plate at `plate`.
pub fn assembled_leg_pose(plate: &PartPose, i: usize) -> PartPose {
    let [x, y] = HOLES[i % 4];
    (frame_point(plate, [x, y, LEG_ASSEMBLED_Z]), plate.1)
}

/// FurnitureBench's `is_assembled` for one hole: the leg's pose in the plate's frame is within
/// 5 mm per axis of the assembled offset of hole `i`, and each column of the relative rotation
/// matrix has cosine ≥ 0.94 with the identity's (the leg upright and yaw-aligned, within
/// about 20°).
pub fn assembled_into(plate: &PartPose, leg: &PartPose, i: usize) -> bool {
    let rp = unit(plate.1);
    let rel = rp.inverse() * (Vector3::from(leg.0) - Vector3::from(plate.0));
    let [hx, hy] = HOLES[i % 4];
    let want = [hx, hy, LEG_ASSEMBLED_Z];
    if (0..3).any(|k| (rel[k] - want[k]).abs() > SUCCESS_POS) {
        return false;
    }
    let r: Matrix3<f64> = (rp.inverse() * unit(leg.1))
        .to_rotation_matrix()
        .into_inner();
    (0..3).all(|k| r[(k, k)] >= SUCCESS_COS)
}

/// The success test: the leg assembled into any of the four holes.
pub fn leg_assembled(plate: &PartPose, leg: &PartPose) -> bool {
    (0..4).any(|i| assembled_into(plate, leg, i))
}

/// Reset distribution (FurnitureBench's "low" randomness): every part's x, y shifted by
/// U(−`pos`, `pos`) and its yaw by U(−`yaw`, `yaw`), redrawn until no footprints overlap and
/// the centres lie in `limits`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ResetRanges {
    /// Position noise half range (m): FurnitureBench's 0.015.
    pub pos: f64,
    /// Yaw noise half range (rad): 15°.
    pub yaw: f64,
    /// Smallest gap between footprints (m): FurnitureBench's 0.01.
    pub margin: f64,
    /// Box `[x_min, x_max, y_min, y_max]` (m, world) the part centres must lie in:
    /// FurnitureBench's `position_limits` (april x ∈ [−0.21, 0.21], y ∈ [0.07, 0.37]) in the
    /// robot frame. It cuts the leg's x range to one side of its nominal start.
    pub limits: [f64; 4],
}

impl Default for ResetRanges {
    fn default() -> Self {
        Self {
            pos: 0.015,
            yaw: 15f64.to_radians(),
            margin: 0.01,
            limits: [0.3715, 0.6715, -0.21, 0.21],
        }
    }
}

impl ResetRanges {
    /// Errors with [`EnvError::InvalidSpec`] for negative or non-finite ranges or an empty box.
    pub fn validate(&self) -> Result<(), EnvError> {
        let ok = |v: f64| v >= 0.0 && v.is_finite();
        let l = self.limits;
        if !(ok(self.pos) && ok(self.yaw) && ok(self.margin))
            || l.iter().any(|v| !v.is_finite())
            || l[0] > l[1]
            || l[2] > l[3]
        {
            return Err(EnvError::InvalidSpec {
                name: "ResetRanges".into(),
                reason: format!(
                    "pos {}, yaw {}, margin {} must be finite and >= 0, limits {:?} a box",
                    self.pos, self.yaw, self.margin, self.limits
                ),
            });
        }
        Ok(())
    }
}

/// An oriented rectangle: centre, half extents along its own axes, yaw.
#[derive(Debug, Clone, Copy)]
struct Rect {
    c: [f64; 2],
    half: [f64; 2],
    yaw: f64,
}

impl Rect {
    fn axes(&self) -> [[f64; 2]; 2] {
        let (s, c) = self.yaw.sin_cos();
        [[c, s], [-s, c]]
    }

    /// Half the rectangle's extent along the unit direction `d`.
    fn radius(&self, d: [f64; 2]) -> f64 {
        let a = self.axes();
        (0..2)
            .map(|k| self.half[k] * (a[k][0] * d[0] + a[k][1] * d[1]).abs())
            .sum()
    }
}

/// Whether two oriented rectangles come closer than `margin` (separating-axis test on the four
/// edge normals; the margin is added to the extent along each axis).
fn overlap(a: &Rect, b: &Rect, margin: f64) -> bool {
    let d = [b.c[0] - a.c[0], b.c[1] - a.c[1]];
    a.axes().iter().chain(b.axes().iter()).all(|ax| {
        let dist = (d[0] * ax[0] + d[1] * ax[1]).abs();
        dist < a.radius(*ax) + b.radius(*ax) + margin
    })
}

/// The reset distribution and the success test of FurnitureSimOneLeg.
#[derive(Debug, Clone, PartialEq)]
pub struct OneLegTask {
    ranges: ResetRanges,
}

impl OneLegTask {
    /// A task with these reset ranges.
    pub fn new(ranges: ResetRanges) -> Self {
        Self { ranges }
    }

    /// The reset ranges.
    pub fn ranges(&self) -> &ResetRanges {
        &self.ranges
    }

    /// Whether a start keeps every pair of footprints (plate, leg, the three fixture walls)
    /// `margin` apart and both part centres inside `limits`.
    pub fn admissible(&self, s: &OneLegStart) -> bool {
        let r = &self.ranges;
        let l = r.limits;
        let inside = |[x, y]: [f64; 2]| x >= l[0] && x <= l[1] && y >= l[2] && y <= l[3];
        if !inside(s.plate_xy) || !inside(s.leg_xy) {
            return false;
        }
        let plate = Rect {
            c: s.plate_xy,
            half: [PLATE_HALF; 2],
            yaw: s.plate_yaw,
        };
        let leg = Rect {
            c: s.leg_xy,
            half: LEG_FOOTPRINT_HALF,
            yaw: s.leg_yaw,
        };
        if overlap(&plate, &leg, r.margin) {
            return false;
        }
        FIXTURE_RECTS.iter().all(|f| {
            let wall = Rect {
                c: [(f[0] + f[1]) / 2.0, (f[2] + f[3]) / 2.0],
                half: [(f[1] - f[0]) / 2.0, (f[3] - f[2]) / 2.0],
                yaw: 0.0,
            };
            !overlap(&plate, &wall, r.margin) && !overlap(&leg, &wall, r.margin)
        })
    }

    /// Samples the start from `seed` (ChaCha8, stream 0): plate x, y, yaw then leg x, y, yaw,
    /// each uniform in its range around the nominal start, redrawn while the start is not
    /// [admissible](Self::admissible).
    ///
    /// Errors with [`EnvError::InvalidSpec`] when 100 000 draws in a row are all rejected.
    pub fn sample_start(&self, seed: u64) -> Result<OneLegStart, EnvError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let r = &self.ranges;
        let draw = |rng: &mut ChaCha8Rng, half: f64| {
            if half > 0.0 {
                rng.random_range(-half..half)
            } else {
                0.0
            }
        };
        for _ in 0..MAX_DRAWS {
            let start = OneLegStart {
                plate_xy: [
                    PLATE_START[0] + draw(&mut rng, r.pos),
                    PLATE_START[1] + draw(&mut rng, r.pos),
                ],
                plate_yaw: draw(&mut rng, r.yaw),
                leg_xy: [
                    LEG_START[0] + draw(&mut rng, r.pos),
                    LEG_START[1] + draw(&mut rng, r.pos),
                ],
                leg_yaw: draw(&mut rng, r.yaw),
            };
            if self.admissible(&start) {
                return Ok(start);
            }
        }
        Err(EnvError::InvalidSpec {
            name: "ResetRanges".into(),
            reason: format!("{MAX_DRAWS} draws from {r:?} were all rejected (overlap or limits)"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seated_plate_puts_the_target_hole_at_the_screw_point() {
        let plate = (
            [PLATE_SEATED[0], PLATE_SEATED[1], PLATE_HALF_THICKNESS],
            [1.0, 0.0, 0.0, 0.0],
        );
        let h = hole_position(&plate, TARGET_HOLE);
        // FurnitureBench's hard-coded screw point (0.6453, 0.1375) is within 3 mm.
        assert!(
            (h[0] - 0.6465).abs() < 1e-9 && (h[1] - 0.14).abs() < 1e-9,
            "{h:?}"
        );
    }

    #[test]
    fn success_thresholds_are_furniturebenchs() {
        let plate = ([0.59, 0.08, PLATE_HALF_THICKNESS], yaw_quat(0.1));
        for i in 0..4 {
            let leg = assembled_leg_pose(&plate, i);
            assert!(leg_assembled(&plate, &leg));
        }
        let (p, q) = assembled_leg_pose(&plate, TARGET_HOLE);
        let up = |dz: f64| ([p[0], p[1], p[2] + dz], q);
        assert!(leg_assembled(&plate, &up(0.0049)));
        assert!(!leg_assembled(&plate, &up(0.006)));
        let turned = |deg: f64| {
            let r = unit(q) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians());
            (p, [r.w, r.i, r.j, r.k])
        };
        assert!(leg_assembled(&plate, &turned(19.0)));
        assert!(!leg_assembled(&plate, &turned(25.0)));
        let tilted = {
            let r =
                unit(q) * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 25f64.to_radians());
            (p, [r.w, r.i, r.j, r.k])
        };
        assert!(!leg_assembled(&plate, &tilted));
    }

    #[test]
    fn overlap_test_separates_and_detects() {
        let a = Rect {
            c: [0.0, 0.0],
            half: [0.1, 0.1],
            yaw: 0.0,
        };
        let b = Rect {
            c: [0.25, 0.0],
            half: [0.1, 0.1],
            yaw: 0.0,
        };
        assert!(!overlap(&a, &b, 0.01));
        assert!(overlap(&a, &b, 0.06));
        // Rotated 45°, b's corner reaches 0.25 − 0.1414 = 0.1086 < 0.1 + margin.
        let c = Rect { yaw: PI / 4.0, ..b };
        assert!(overlap(&a, &c, 0.01));
    }

    #[test]
    fn limits_with_no_room_are_an_error_not_a_hang() {
        let task = OneLegTask::new(ResetRanges {
            limits: [0.0, 0.1, 0.0, 0.1],
            ..ResetRanges::default()
        });
        assert!(matches!(
            task.sample_start(0),
            Err(EnvError::InvalidSpec { .. })
        ));
    }
}
