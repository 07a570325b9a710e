//! What a Push-T episode is about, apart from the physics: the two variants' layouts, reset
//! distributions and success tests (dm_control's `Task`).

use super::geometry::{tee_distance, tee_vertices, Pose2, PUSHER_RADIUS};
use super::overlap::OverlapRaster;
pub use crate::camera::ImageObsConfig;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// The two Push-T variants of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Variant {
    /// ManiSkill-like: 2-D delta xy actions (≤ 5 cm per step), success = overlap ≥ 0.75,
    /// 200 steps.
    M,
    /// Drake-like: absolute xy targets, success = T within 1.5 cm and 3.5° of the goal with
    /// the pusher back within 4 cm of its start, 750 steps (75 s at 10 Hz).
    D,
}

/// Layout, limits and thresholds of one Push-T variant. Lengths in m, angles in rad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PushTConfig {
    /// Which variant (action semantics and success test).
    pub variant: Variant,
    /// Goal pose of the T (world frame).
    pub goal: Pose2,
    /// Pusher position at reset (and the return target of variant D).
    pub pusher_start: [f64; 2],
    /// Time limit in control steps.
    pub max_steps: usize,
    /// Physics steps per control step (the MJCF timestep is 5 ms; 20 gives 10 Hz).
    pub substeps: usize,
    /// Largest per-step displacement of variant M's delta action (m).
    pub max_delta: f64,
    /// Variant M: overlap threshold for success.
    pub overlap_threshold: f64,
    /// Variant D: position tolerance of the T (m).
    pub position_tolerance: f64,
    /// Variant D: yaw tolerance of the T (rad).
    pub yaw_tolerance: f64,
    /// Variant D: how close the pusher must be to its start (m).
    pub pusher_tolerance: f64,
    /// Camera images in every observation (needs olx-tasks' `render` feature); `None` (the
    /// default) for state-only observations.
    #[serde(default)]
    pub images: Option<ImageObsConfig>,
}

/// The cameras of [`ImageObsConfig::default`]'s laptop preset, in observation order: the
/// MJCF's `overhead` and `wrist` (on the pusher; the paper's two Push-T views). The model
/// also has `front`.
pub const DEFAULT_CAMERAS: [&str; 2] = ["overhead", "wrist"];

impl PushTConfig {
    /// ManiSkill's Planar-PushT numbers: goal (−0.156, −0.1) at yaw 300°, pusher start
    /// (−0.321, 0.284), overlap ≥ 0.75 (the evaluation threshold), 200 steps.
    pub fn m() -> Self {
        Self {
            variant: Variant::M,
            goal: Pose2::new(-0.156, -0.1, 5.0 * PI / 3.0 - TAU),
            pusher_start: [-0.321, 0.284],
            max_steps: 200,
            substeps: 20,
            max_delta: 0.05,
            overlap_threshold: 0.75,
            position_tolerance: 0.015,
            yaw_tolerance: 3.5_f64.to_radians(),
            pusher_tolerance: 0.04,
            images: None,
        }
    }

    /// The same config with image observations `images` (builder style).
    pub fn with_images(mut self, images: ImageObsConfig) -> Self {
        self.images = Some(images);
        self
    }

    /// The Drake layout on the same table: goal at (−0.156, −0.1) with the stem pointing −y
    /// (Drake's θ = 0 for its T), pusher start 0.22 m in +y of the goal (on the bar side, as
    /// in Drake), tolerances 1.5 cm / 3.5° / 4 cm, 750 steps.
    pub fn d() -> Self {
        Self {
            variant: Variant::D,
            goal: Pose2::new(-0.156, -0.1, PI),
            pusher_start: [-0.156, 0.12],
            max_steps: 750,
            ..Self::m()
        }
    }

    /// The config of a variant.
    pub fn of(variant: Variant) -> Self {
        match variant {
            Variant::M => Self::m(),
            Variant::D => Self::d(),
        }
    }
}

/// The success test and reset distribution of a variant.
#[derive(Debug, Clone)]
pub struct PushTTask {
    config: PushTConfig,
    raster: OverlapRaster,
}

/// Clearance between the pusher and the T required at reset (m).
const RESET_CLEARANCE: f64 = 0.02;

impl PushTTask {
    /// A task for `config`.
    pub fn new(config: PushTConfig) -> Self {
        Self {
            config,
            raster: OverlapRaster::new(),
        }
    }

    /// The config.
    pub fn config(&self) -> &PushTConfig {
        &self.config
    }

    /// Overlap of a T at `tee` with the goal (in `[0, 1]`).
    pub fn overlap(&self, tee: &Pose2) -> f64 {
        self.raster.overlap(tee, &self.config.goal)
    }

    /// Whether the T pose alone satisfies the variant's T criterion (M: overlap; D: position
    /// and yaw tolerances).
    pub fn tee_placed(&self, tee: &Pose2) -> bool {
        let c = &self.config;
        match c.variant {
            Variant::M => self.overlap(tee) >= c.overlap_threshold,
            Variant::D => {
                tee.distance(&c.goal) <= c.position_tolerance
                    && tee.yaw_error(&c.goal) <= c.yaw_tolerance
            }
        }
    }

    /// The full success test (D adds the pusher-back-at-start condition).
    pub fn success(&self, tee: &Pose2, pusher: [f64; 2]) -> bool {
        let c = &self.config;
        let back = (pusher[0] - c.pusher_start[0]).hypot(pusher[1] - c.pusher_start[1])
            <= c.pusher_tolerance;
        self.tee_placed(tee) && (c.variant == Variant::M || back)
    }

    /// Samples the initial T pose from `seed` (ChaCha8): M as ManiSkill (x ∈ goal ± 0.1,
    /// y ∈ [goal − 0.1, goal + 0.2], yaw uniform), D as Drake (a 0.4 × 0.3 box centred on
    /// the goal with every T vertex inside it, yaw within ±(π − 0.01) of the goal). Poses that
    /// already satisfy the T criterion or come within 2 cm of the pusher are resampled.
    pub fn sample_tee(&self, seed: u64) -> Pose2 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let g = self.config.goal;
        let start = self.config.pusher_start;
        loop {
            let pose = match self.config.variant {
                Variant::M => Pose2::new(
                    g.x + rng.random_range(-0.1..0.1),
                    g.y + rng.random_range(-0.1..0.2),
                    rng.random_range(-PI..PI),
                ),
                Variant::D => {
                    let p = Pose2::new(
                        g.x + rng.random_range(-0.2..0.2),
                        g.y + rng.random_range(-0.15..0.15),
                        super::geometry::wrap_angle(
                            g.yaw + rng.random_range(-PI + 0.01..PI - 0.01),
                        ),
                    );
                    let inside = tee_vertices(&p)
                        .iter()
                        .all(|v| (v[0] - g.x).abs() <= 0.2 && (v[1] - g.y).abs() <= 0.15);
                    if !inside {
                        continue;
                    }
                    p
                }
            };
            if tee_distance(&pose, start) < PUSHER_RADIUS + RESET_CLEARANCE
                || self.tee_placed(&pose)
            {
                continue;
            }
            return pose;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_samples_are_seeded_and_in_range() {
        for variant in [Variant::M, Variant::D] {
            let task = PushTTask::new(PushTConfig::of(variant));
            let g = task.config().goal;
            for seed in 0..50 {
                let a = task.sample_tee(seed);
                assert_eq!(a, task.sample_tee(seed));
                assert!(!task.tee_placed(&a));
                match variant {
                    Variant::M => {
                        assert!((a.x - g.x).abs() <= 0.1 && a.y - g.y >= -0.1 && a.y - g.y <= 0.2)
                    }
                    Variant::D => assert!(tee_vertices(&a)
                        .iter()
                        .all(|v| (v[0] - g.x).abs() <= 0.2 && (v[1] - g.y).abs() <= 0.15)),
                }
            }
            assert_ne!(task.sample_tee(1), task.sample_tee(2));
        }
    }

    #[test]
    fn d_success_needs_pusher_back() {
        let task = PushTTask::new(PushTConfig::d());
        let c = task.config().clone();
        let near = Pose2::new(c.goal.x + 0.01, c.goal.y, c.goal.yaw + 3.0_f64.to_radians());
        assert!(task.tee_placed(&near));
        assert!(task.success(&near, c.pusher_start));
        assert!(task.success(&near, [c.pusher_start[0] + 0.039, c.pusher_start[1]]));
        assert!(!task.success(&near, [c.pusher_start[0] + 0.05, c.pusher_start[1]]));
        let rotated = Pose2::new(c.goal.x, c.goal.y, c.goal.yaw + 4.0_f64.to_radians());
        assert!(!task.success(&rotated, c.pusher_start));
        let shifted = Pose2::new(c.goal.x, c.goal.y + 0.016, c.goal.yaw);
        assert!(!task.success(&shifted, c.pusher_start));
    }
}
