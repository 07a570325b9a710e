//! Low-level robot controllers: operational-space control and differential IK as Clarabel QPs,
//! and the gripper PID.
//!
//! - [`arm`]: which joints, motors and site a controller drives ([`Arm`]) and the state it
//!   reads from MuJoCo ([`ArmState`]: q, q̇, site pose, Jacobian, mass matrix, bias forces).
//! - [`osc`]: operational-space control ([`Osc`]): closed form, and a QP with torque and
//!   joint-limit constraints, with the closed form as the fast path.
//! - [`ik`]: differential IK ([`DiffIk`]): joint velocities tracking a twist within speed and
//!   position limits.
//! - [`interp`]: linear interpolation between consecutive end-effector targets
//!   ([`PoseInterpolator`]; the 125 Hz stage of the ARX-5 stack).
//! - [`gripper`]: finger-width PID with binary open/close modes ([`Gripper`], [`GripperPid`]).
//! - [`pose`]: poses and the pose error both task-space controllers use.
//!
//! Frames and units: world frame; meters, radians, seconds, N·m; quaternions w-x-y-z; task
//! vectors `[linear xyz; angular xyz]`.
//!
//! Run the controllers between [`Data::step1`](crate::mj::Data::step1) and
//! [`Data::step2`](crate::mj::Data::step2), so they see the kinematics of the state the step
//! integrates from:
//!
//! ```
//! use std::sync::Arc;
//! use olx_core::control::{Arm, Osc, OscConfig, OscTarget};
//! use olx_core::mj::{Data, Model};
//!
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.xml");
//! let model = Arc::new(Model::from_xml_path(path)?);
//! let arm = Arm::panda(&model)?;
//! let mut data = Data::new(&model)?;
//! data.reset_keyframe("home")?;
//! data.forward()?;
//! let start = arm.state(&data)?.pose;
//! let osc = Osc::new(OscConfig::default(), *arm.limits(), arm.state(&data)?.q.into())?;
//! // Move the tool centre point 5 cm down and hold it there for one second.
//! let target = OscTarget::hold(start.offset([0.0, 0.0, -0.05], [0.0; 3])?);
//! for _ in 0..500 {
//!     data.step1()?;
//!     let command = osc.compute(&arm.state(&data)?, &target)?;
//!     arm.apply(&mut data, &command.tau)?;
//!     data.step2()?;
//! }
//! data.forward()?;
//! let z = arm.state(&data)?.pose.pos[2];
//! assert!((z - (start.pos[2] - 0.05)).abs() < 0.005, "z = {z}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

/// The linear-algebra crate of the controllers' public types (`SMatrix`, `SVector`).
pub use nalgebra;

pub mod arm;
pub mod error;
pub mod gripper;
pub mod ik;
pub mod interp;
pub mod log;
pub mod osc;
pub mod pose;
mod qp;

pub use arm::{Arm, ArmLimits, ArmState, PANDA_QD_MAX};
pub use error::{ControlError, Result};
pub use gripper::{Gripper, GripperCommand, GripperConfig, GripperPid};
pub use ik::{DiffIk, IkCommand, IkConfig, VelocityBounds};
pub use interp::PoseInterpolator;
pub use log::ControlLog;
pub use osc::{AccelBounds, Osc, OscCommand, OscConfig, OscPath, OscTarget};
pub use pose::{pose_error, Pose};
pub use qp::QpSettings;
