//! What the two ARX-5 scenes share: the simulation, its control stack, the arms' home joints,
//! the cameras, and the observation and driving helpers built on them.

use std::sync::Arc;

use olx_core::control::nalgebra::{UnitQuaternion, Vector3};
use olx_core::control::Pose;
use olx_core::env::{ArraySpec, CameraFrame, EnvError};
use olx_core::mj::{Data, JointId, Model};

use super::{BimanualStack, Side, StackConfig, HOME, MAX_GRIPPER_GAP};
use crate::camera::{CameraRig, ImageObsConfig};
use crate::panda::control_error;

/// The default camera list of a scene's [`ImageObsConfig`]: the two wrist cameras and the
/// overhead.
pub const DEFAULT_CAMERAS: [&str; 3] = ["left_wrist", "right_wrist", "overhead"];

/// Values of a scene's `proprio` observation: per arm the tool position (3), orientation (4)
/// and gripper gap (1).
pub const PROPRIO_LEN: usize = 16;

/// The simulation of a two-arm scene with its stack (see the module docs).
pub(crate) struct Hands {
    pub(crate) data: Data,
    pub(crate) stack: BimanualStack,
    /// Joints 1–8 of each arm (left first) with their home positions.
    arm_joints: Vec<(JointId, f64)>,
    cameras: Option<CameraRig>,
    /// The scene's name, for errors.
    what: &'static str,
}

impl Hands {
    /// The simulation of `model`. Errors with [`EnvError::InvalidSpec`] for a bad stack or
    /// camera setting and [`EnvError::Physics`] for a model without the arms' names.
    pub(crate) fn new(
        model: &Arc<Model>,
        stack: StackConfig,
        images: Option<&ImageObsConfig>,
        what: &'static str,
    ) -> Result<Self, EnvError> {
        let stack = BimanualStack::new(model, stack).map_err(control_error(what))?;
        let mut arm_joints = Vec::new();
        for side in Side::BOTH {
            for (i, q) in HOME.iter().enumerate() {
                arm_joints.push((
                    model.joint(&format!("{}joint{}", side.prefix(), i + 1))?,
                    *q,
                ));
            }
        }
        let cameras = match images {
            Some(im) => Some(CameraRig::from_config(
                &format!("{what}.images"),
                model,
                im,
                &DEFAULT_CAMERAS,
            )?),
            None => None,
        };
        Ok(Self {
            data: Data::new(model)?,
            stack,
            arm_joints,
            cameras,
            what,
        })
    }

    /// The action spec: per arm a delta position (±`max_delta[0]` m), a delta rotation
    /// vector (±`max_delta[1]` rad) and a gripper gap (0 to [`MAX_GRIPPER_GAP`]).
    pub(crate) fn action_spec(max_delta: [f64; 2]) -> Result<ArraySpec, EnvError> {
        let (dp, dr) = (max_delta[0], max_delta[1]);
        let low = [-dp, -dp, -dp, -dr, -dr, -dr, 0.0];
        let high = [dp, dp, dp, dr, dr, dr, MAX_GRIPPER_GAP];
        ArraySpec::new("action", [low, low].concat(), [high, high].concat())
    }

    /// The image specs of the cameras (none without images).
    pub(crate) fn image_specs(&self) -> Vec<ArraySpec> {
        self.cameras.as_ref().map_or_else(Vec::new, |c| c.specs())
    }

    /// Resets the simulation and puts both arms at [`HOME`]; the caller places its objects,
    /// then calls [`Hands::start`].
    pub(crate) fn home(&mut self) -> Result<(), EnvError> {
        self.data.reset()?;
        for &(j, q) in &self.arm_joints {
            self.data.set_joint_qpos(j, &[q])?;
        }
        Ok(())
    }

    /// Computes the kinematics and starts the stack at the hands' current poses.
    pub(crate) fn start(&mut self) -> Result<(), EnvError> {
        self.data.forward()?;
        self.stack
            .reset(&self.data)
            .map_err(control_error(self.what))
    }

    /// Commands one 14-value action and runs the stack for one policy period.
    pub(crate) fn control(&mut self, action: &[f64]) -> Result<(), EnvError> {
        let f = control_error(self.what);
        self.stack.command(&self.data, action).map_err(f)?;
        self.stack.run_period(&mut self.data).map_err(f)?;
        self.data.forward()?;
        Ok(())
    }

    /// Drives both hands (left first) to tool positions `targets` (world) in `periods` policy
    /// periods, keeping their orientation and holding the gripper gaps `grips`; the last four
    /// periods hold still.
    pub(crate) fn drive_to(
        &mut self,
        targets: [[f64; 3]; 2],
        grips: [f64; 2],
        periods: usize,
    ) -> Result<(), EnvError> {
        let starts = [
            self.stack.target(Side::Left).0.pos,
            self.stack.target(Side::Right).0.pos,
        ];
        let moves = periods.saturating_sub(4).max(1);
        for k in 0..periods {
            let mut a = [0.0; 14];
            for (arm, (t, s)) in targets.iter().zip(starts).enumerate() {
                if k < moves {
                    for i in 0..3 {
                        a[7 * arm + i] = (t[i] - s[i]) / moves as f64;
                    }
                }
                a[7 * arm + 6] = grips[arm];
            }
            self.control(&a)?;
        }
        Ok(())
    }

    /// The tool pose of `side` as a position and a rotation.
    pub(crate) fn tool(&self, side: Side) -> Result<(Vector3<f64>, UnitQuaternion<f64>), EnvError> {
        let f = control_error(self.what);
        let p: Pose = self.stack.tcp_pose(&self.data, side).map_err(f)?;
        Ok((p.position().map_err(f)?, p.rotation().map_err(f)?))
    }

    /// Per arm (left first) the tool position (m), orientation (quaternion w-x-y-z, w ≥ 0)
    /// and gripper gap (m): [`PROPRIO_LEN`] values.
    pub(crate) fn proprio(&self) -> Result<Vec<f64>, EnvError> {
        let mut proprio = Vec::with_capacity(PROPRIO_LEN);
        for side in Side::BOTH {
            let p = self
                .stack
                .tcp_pose(&self.data, side)
                .map_err(control_error(self.what))?;
            let mut q = p.quat;
            if q[0] < 0.0 {
                q.iter_mut().for_each(|v| *v = -*v);
            }
            proprio.extend_from_slice(&p.pos);
            proprio.extend_from_slice(&q);
            let fingers = &self.arm_joints[side as usize * 8 + 6..side as usize * 8 + 8];
            let p7 = self.data.joint_qpos(fingers[0].0)?[0];
            let p8 = self.data.joint_qpos(fingers[1].0)?[0];
            proprio.push(p7 - p8);
        }
        Ok(proprio)
    }

    /// The camera images (none without images).
    pub(crate) fn images(&self) -> Result<Vec<CameraFrame>, EnvError> {
        match &self.cameras {
            Some(rig) => rig.render(&self.data),
            None => Ok(Vec::new()),
        }
    }

    /// The physics snapshot restore of a scene: the state twice around a forward pass (so
    /// derived quantities match), then the stack's state.
    pub(crate) fn restore(
        &mut self,
        physics: &olx_core::mj::State,
        stack: &[f64],
    ) -> Result<(), EnvError> {
        self.data.restore(physics)?;
        self.data.forward()?;
        self.data.restore(physics)?;
        self.stack
            .set_state(stack)
            .map_err(control_error(self.what))
    }
}
