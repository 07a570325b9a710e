//! What a GearInsertion episode is about, apart from the physics: the scene's geometry in the
//! frames of `models/gear_insertion.xml`, the reset distribution and the success test
//! (dm_control's `Task`).
//!
//! Frames: world = robot base frame (x forward, z up, table top at z = 0). The gear base is
//! fixed at [`BASE_POS`] with yaw [`BASE_YAW`]. Gear poses are those of the large gear's
//! *root* frame, IsaacLab's convention: the root coincides with the base frame when the gear
//! is assembled, and the bore axis passes through the root's local [`LARGE_GEAR_OFFSET`]
//! (also the large shaft's offset in the base frame). A gear resting flat on the table has its
//! root at z = [`GEAR_REST_Z`].

use olx_core::control::nalgebra::{UnitQuaternion, Vector3};
use olx_core::env::EnvError;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Gear base position (m, world): IsaacLab's (0.5, 0) on the table top.
pub const BASE_POS: [f64; 3] = [0.5, 0.0, 0.0];
/// Gear base yaw (rad): IsaacLab's 90°, so the base's local x runs along world +y.
pub const BASE_YAW: f64 = PI / 2.0;
/// Offset of the large gear's shaft in the base frame, and of the large gear's bore axis in
/// the gear's root frame (m): IsaacLab's `gear_offsets["gear_large"]`, 1.5× Factory's.
pub const LARGE_GEAR_OFFSET: [f64; 3] = [-0.045375, 0.0, 0.0];
/// Offset of the medium gear's shaft in the base frame (m).
pub const MEDIUM_GEAR_OFFSET: [f64; 3] = [0.030375, 0.0, 0.0];
/// Root height (m) of a large gear lying flat on the table: its bottom face sits 7.5 mm (the
/// base plate's thickness) above the root.
pub const GEAR_REST_Z: f64 = -0.0075;
/// Height of the shaft tops above the base origin (m).
pub const SHAFT_TOP: f64 = 0.0375;
/// Teeth of the large gear (IsaacLab's `LARGE_GEAR_NUM_TEETH`): 6° per tooth.
pub const LARGE_GEAR_TEETH: u32 = 60;
/// Half extents (m) of the base plate in its own frame (along its local x and y).
pub const BASE_HALF_EXTENTS: [f64; 2] = [0.09, 0.045];
/// Radius (m) of the large gear's footprint around its bore (the corners of its disc).
pub const LARGE_GEAR_RADIUS: f64 = 0.0423;

/// Rejection-sampling budget of [`GearTask::sample_start`].
const MAX_DRAWS: usize = 100_000;

/// IsaacLab's `gear_on_shaft` thresholds (m).
const SUCCESS_XY: f64 = 0.005;
const SUCCESS_Z: f64 = 0.003;
const SUCCESS_Z_FLOOR: f64 = 0.04;

/// Where one episode starts: the large gear's root on the table (m, rad, world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GearStart {
    /// Root x (m).
    pub x: f64,
    /// Root y (m).
    pub y: f64,
    /// Yaw about world z (rad, in [−π, π)).
    pub yaw: f64,
}

impl GearStart {
    /// The root position (m, world) of a gear lying flat at this start.
    pub fn position(&self) -> [f64; 3] {
        [self.x, self.y, GEAR_REST_Z]
    }

    /// The root orientation (w-x-y-z) of a gear lying flat at this start.
    pub fn quaternion(&self) -> [f64; 4] {
        let (s, c) = (self.yaw / 2.0).sin_cos();
        [c, 0.0, 0.0, s]
    }
}

/// `offset` (a point in the frame at `pos`, `quat` w-x-y-z) in world coordinates (m).
pub fn frame_point(pos: [f64; 3], quat: [f64; 4], offset: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = quat;
    let q =
        UnitQuaternion::from_quaternion(olx_core::control::nalgebra::Quaternion::new(w, x, y, z));
    let p = Vector3::from(pos) + q * Vector3::from(offset);
    [p.x, p.y, p.z]
}

/// The large gear's bore point (m, world): the gear root at `pos`, `quat` (w-x-y-z) plus the
/// rotated [`LARGE_GEAR_OFFSET`], at the root's height (so it sits at the base origin's
/// height when the gear is seated).
pub fn bore_position(pos: [f64; 3], quat: [f64; 4]) -> [f64; 3] {
    frame_point(pos, quat, LARGE_GEAR_OFFSET)
}

/// The large shaft's foot (m, world) for a base at `pos`, `quat` (w-x-y-z).
pub fn shaft_position(pos: [f64; 3], quat: [f64; 4]) -> [f64; 3] {
    frame_point(pos, quat, LARGE_GEAR_OFFSET)
}

/// The gear base's orientation (w-x-y-z) from [`BASE_YAW`].
pub fn base_quaternion() -> [f64; 4] {
    let (s, c) = (BASE_YAW / 2.0).sin_cos();
    [c, 0.0, 0.0, s]
}

/// IsaacLab's `gear_on_shaft` (`mdp/terminations.py`), on the points of [`bore_position`] and
/// [`shaft_position`]: the bore is within 5 mm of the shaft in xy, its height within 3 mm of
/// the shaft foot's, and above `shaft − 0.04` (fully seated).
pub fn gear_on_shaft(bore: [f64; 3], shaft: [f64; 3]) -> bool {
    let xy = (bore[0] - shaft[0]).hypot(bore[1] - shaft[1]);
    let dz = bore[2] - shaft[2];
    xy < SUCCESS_XY && dz.abs() < SUCCESS_Z && bore[2] > shaft[2] - SUCCESS_Z_FLOOR
}

/// Reset distribution of the large gear (IsaacLab's `randomize_object_pose` ranges for the
/// root, in the world frame of `models/gear_insertion.xml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ResetRanges {
    /// Root x range (m): IsaacLab's U(0.25, 0.45).
    pub x: [f64; 2],
    /// Root y range (m): IsaacLab's U(−0.30, −0.05).
    pub y: [f64; 2],
    /// Yaw range (rad): U(−π, π).
    pub yaw: [f64; 2],
    /// Smallest gap (m) between the gear's footprint and the base plate; closer samples are
    /// drawn again (IsaacLab keeps its objects 5 cm apart; here the gear may start next to the
    /// plate but never on it).
    pub clearance: f64,
}

impl Default for ResetRanges {
    fn default() -> Self {
        Self {
            x: [0.25, 0.45],
            y: [-0.30, -0.05],
            yaw: [-PI, PI],
            clearance: 0.01,
        }
    }
}

/// The reset distribution and the success test of GearInsertion.
#[derive(Debug, Clone, PartialEq)]
pub struct GearTask {
    ranges: ResetRanges,
}

impl GearTask {
    /// A task with these reset ranges.
    pub fn new(ranges: ResetRanges) -> Self {
        Self { ranges }
    }

    /// The reset ranges.
    pub fn ranges(&self) -> &ResetRanges {
        &self.ranges
    }

    /// The large shaft's foot (m, world) of the fixed gear base.
    pub fn shaft(&self) -> [f64; 3] {
        shaft_position(BASE_POS, base_quaternion())
    }

    /// Distance (m) from the bore axis of a gear started at `start` to the base plate's
    /// footprint (0 when the axis is over the plate).
    pub fn distance_to_plate(start: &GearStart) -> f64 {
        let bore = bore_position(start.position(), start.quaternion());
        // The bore in the base's own frame (the base is yawed by BASE_YAW).
        let (s, c) = BASE_YAW.sin_cos();
        let (dx, dy) = (bore[0] - BASE_POS[0], bore[1] - BASE_POS[1]);
        let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
        let ox = (lx.abs() - BASE_HALF_EXTENTS[0]).max(0.0);
        let oy = (ly.abs() - BASE_HALF_EXTENTS[1]).max(0.0);
        ox.hypot(oy)
    }

    /// Whether a start keeps the gear's footprint `clearance` away from the base plate.
    pub fn admissible(&self, start: &GearStart) -> bool {
        Self::distance_to_plate(start) >= LARGE_GEAR_RADIUS + self.ranges.clearance
    }

    /// Samples the gear's start from `seed` (ChaCha8, stream 0): root x, y and yaw uniform in
    /// the ranges, drawn again while the start is not [admissible](Self::admissible).
    ///
    /// Errors with [`EnvError::InvalidSpec`] when 100 000 draws in a row are all too close to
    /// the plate (ranges that lie, or nearly lie, within its footprint); the default ranges
    /// reject about one draw in ten.
    pub fn sample_start(&self, seed: u64) -> Result<GearStart, EnvError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let r = &self.ranges;
        let draw = |rng: &mut ChaCha8Rng, [lo, hi]: [f64; 2]| {
            if lo < hi {
                rng.random_range(lo..hi)
            } else {
                lo
            }
        };
        for _ in 0..MAX_DRAWS {
            let start = GearStart {
                x: draw(&mut rng, r.x),
                y: draw(&mut rng, r.y),
                yaw: draw(&mut rng, r.yaw),
            };
            if self.admissible(&start) {
                return Ok(start);
            }
        }
        Err(EnvError::InvalidSpec {
            name: "ResetRanges".into(),
            reason: format!(
                "{MAX_DRAWS} draws from x {:?}, y {:?}, yaw {:?} all put the gear within {} m \
                 of the base plate",
                r.x, r.y, r.yaw, r.clearance
            ),
        })
    }

    /// The success test on a gear root pose (m, w-x-y-z quaternion, world): [`gear_on_shaft`]
    /// of its bore over the large shaft.
    pub fn success(&self, gear_pos: [f64; 3], gear_quat: [f64; 4]) -> bool {
        gear_on_shaft(bore_position(gear_pos, gear_quat), self.shaft())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shaft_lies_along_world_minus_y_of_the_base() {
        let s = GearTask::new(ResetRanges::default()).shaft();
        assert!((s[0] - 0.5).abs() < 1e-12 && (s[1] + 0.045375).abs() < 1e-12 && s[2] == 0.0);
    }

    #[test]
    fn ranges_inside_the_plate_are_an_error_not_a_hang() {
        let task = GearTask::new(ResetRanges {
            x: [0.5, 0.5],
            y: [0.0, 0.0],
            ..ResetRanges::default()
        });
        assert!(matches!(
            task.sample_start(0),
            Err(EnvError::InvalidSpec { .. })
        ));
        let ok = GearTask::new(ResetRanges::default());
        let start = ok.sample_start(0).unwrap();
        assert!(ok.admissible(&start));
    }

    #[test]
    fn success_thresholds_are_isaaclabs() {
        let shaft = [0.5, -0.045, 0.0];
        assert!(gear_on_shaft(shaft, shaft));
        assert!(gear_on_shaft([0.5 + 0.0049, -0.045, 0.0029], shaft));
        assert!(!gear_on_shaft([0.5 + 0.0051, -0.045, 0.0], shaft));
        assert!(!gear_on_shaft([0.5, -0.045, 0.0031], shaft));
        assert!(!gear_on_shaft([0.5, -0.045, -0.0031], shaft));
    }

    #[test]
    fn seated_gear_root_is_the_base_frame() {
        let task = GearTask::new(ResetRanges::default());
        assert!(task.success(BASE_POS, base_quaternion()));
        // The same gear turned by one tooth about its bore is still seated.
        let tooth = 2.0 * PI / LARGE_GEAR_TEETH as f64;
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, BASE_YAW + tooth);
        let bore = task.shaft();
        let root = Vector3::from(bore) - q * Vector3::from(LARGE_GEAR_OFFSET);
        assert!(task.success([root.x, root.y, root.z], [q.w, q.i, q.j, q.k]));
    }
}
