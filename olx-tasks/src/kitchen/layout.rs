//! Where things are in the Kitchen's state vectors and observations.
//!
//! `qpos` (30): 0–6 arm joints (rad), 7–8 fingers (m, 0–0.04 each), 9 `knob_Joint_1`,
//! 10 its burner, 11 `knob_Joint_2`, 12 its burner, 13 `knob_Joint_3`, 14 its burner,
//! 15 `knob_Joint_4`, 16 its burner, 17 `light_switch`, 18 `light_joint`, 19 `slide_cabinet`,
//! 20 `left_hinge_cabinet`, 21 `right_hinge_cabinet`, 22 `microwave`, 23–29 the kettle's free
//! joint (x, y, z in m, world; quaternion w-x-y-z). `qvel` (29): the same joints' velocities,
//! the kettle's 6 (linear then angular).
//!
//! The observation's `proprio` (9) is the noisy robot `qpos[0..9]` (what the action is
//! integrated from, and the policy's `agent_pos`). Its `privileged` vector (122) is, in order:
//!
//! | slice | content |
//! |---|---|
//! | [`OBJ_NOISY`] (21) | noisy object `qpos[9..30]`: with `proprio`, the original's 30-D state |
//! | [`QPOS`] (30) | true `qpos` |
//! | [`QVEL`] (29) | true `qvel` |
//! | [`PLAN`] (28) | the episode's plan, one-hot (4 slots × 7 ids; `subtask_sequence`) |
//! | [`STAGE`] (7) | one-hot id of the plan's current subtask (the oracle label `current_subtask`; all zero once the plan is through) |
//! | [`ACHIEVED`] (7) | flags by id of the subtasks achieved so far in the episode |
//!
//! A policy conditioned as the authors' reads `proprio`, the images and `privileged[PLAN]`.

use std::ops::Range;

/// Entries of `qpos`.
pub const NQ: usize = 30;
/// Entries of `qvel`.
pub const NV: usize = 29;
/// Robot entries of `qpos` (7 arm joints and 2 fingers), also the action's length.
pub const ROBOT_DOF: usize = 9;
/// Arm joints.
pub const ARM_DOF: usize = 7;

/// Noisy object positions in `privileged`.
pub const OBJ_NOISY: Range<usize> = 0..21;
/// True `qpos` in `privileged`.
pub const QPOS: Range<usize> = 21..51;
/// True `qvel` in `privileged`.
pub const QVEL: Range<usize> = 51..80;
/// The plan's one-hot in `privileged`.
pub const PLAN: Range<usize> = 80..108;
/// The current subtask's one-hot in `privileged`.
pub const STAGE: Range<usize> = 108..115;
/// Achieved-subtask flags in `privileged`.
pub const ACHIEVED: Range<usize> = 115..122;
/// Length of `privileged`.
pub const PRIVILEGED_LEN: usize = 122;
