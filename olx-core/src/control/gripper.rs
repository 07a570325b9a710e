//! The parallel gripper's controller: a PID on the finger width, or the originals' binary
//! open/close force.
//!
//! The Panda of `models/panda_robot.xml` has two slide fingers coupled by an equality and one
//! force motor on the tendon `width = finger_joint1 + finger_joint2` (the gap between the pads,
//! 0–0.08 m). The motor's ctrl is the force each finger applies (N; + opens, − closes). This
//! module turns a [`GripperCommand`] into that force:
//!
//! - [`GripperCommand::Width`]: `F = kp e + ki ∫e − kd ẇ` with `e = w_cmd − w` (derivative on
//!   the measured width, so a new command does not kick), clamped to ±`max_force`, with the
//!   integral frozen while the output saturates (anti-windup). Grasping an object with a
//!   command below its width squeezes it with `kp · (w − w_cmd)`, up to `max_force`.
//! - [`GripperCommand::Open`] / [`GripperCommand::Close`]: a constant ±`binary_force`, as
//!   FurnitureBench drives its fingers (±13 N effort) and as IsaacLab's binary gripper action.

use std::sync::Arc;

use super::error::{check_finite, ControlError, Result};
use crate::mj::{ActuatorId, Data, JointId, Model};

/// What the gripper should do.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum GripperCommand {
    /// Servo the finger width to this value (m, clamped to `[0, max_width]`).
    Width(f64),
    /// Push the fingers open with the binary force.
    Open,
    /// Squeeze the fingers closed with the binary force.
    Close,
}

/// Gains and limits of the [`GripperPid`]. `Default` suits the Panda model (0.115 kg effective
/// mass per finger with armature): critically damped, about 10 ms rise time.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct GripperConfig {
    /// Proportional gain (N per m of width error).
    pub kp: f64,
    /// Integral gain (N per m·s).
    pub ki: f64,
    /// Derivative gain on the width rate (N per m/s).
    pub kd: f64,
    /// Output limit (N per finger); the model's ctrlrange is ±70.
    pub max_force: f64,
    /// Force of the binary open/close modes (N per finger).
    pub binary_force: f64,
    /// Widest command (m): the fully open width.
    pub max_width: f64,
}

impl Default for GripperConfig {
    fn default() -> Self {
        GripperConfig {
            kp: 1000.0,
            ki: 200.0,
            kd: 12.0,
            max_force: 70.0,
            binary_force: 13.0,
            max_width: 0.08,
        }
    }
}

impl GripperConfig {
    /// Errors with [`ControlError::InvalidConfig`] for negative or non-finite gains or
    /// non-positive limits.
    pub fn validate(&self) -> Result<()> {
        for (what, v, positive) in [
            ("kp", self.kp, false),
            ("ki", self.ki, false),
            ("kd", self.kd, false),
            ("max_force", self.max_force, true),
            ("binary_force", self.binary_force, true),
            ("max_width", self.max_width, true),
        ] {
            let ok = v.is_finite() && if positive { v > 0.0 } else { v >= 0.0 };
            if !ok {
                return Err(ControlError::InvalidConfig {
                    what: what.into(),
                    value: v,
                    why: if positive {
                        "must be > 0"
                    } else {
                        "must be >= 0"
                    }
                    .into(),
                });
            }
        }
        Ok(())
    }
}

/// PID on the finger width with binary modes; holds the integral between calls.
#[derive(Debug, Clone)]
pub struct GripperPid {
    config: GripperConfig,
    integral: f64,
}

impl GripperPid {
    /// A controller with a zero integral. Errors as [`GripperConfig::validate`].
    pub fn new(config: GripperConfig) -> Result<GripperPid> {
        config.validate()?;
        Ok(GripperPid {
            config,
            integral: 0.0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &GripperConfig {
        &self.config
    }

    /// Clears the integral (at an episode reset).
    pub fn reset(&mut self) {
        self.integral = 0.0;
    }

    /// The finger force (N per finger, + opens) for `command`, given the measured width `width`
    /// (m), its rate `width_rate` (m/s) and the time since the last call `dt` (s).
    /// Errors with [`ControlError::NonFinite`] on NaN/Inf inputs and
    /// [`ControlError::InvalidConfig`] for `dt ≤ 0`.
    pub fn force(
        &mut self,
        command: GripperCommand,
        width: f64,
        width_rate: f64,
        dt: f64,
    ) -> Result<f64> {
        check_finite("gripper width, rate, dt", &[width, width_rate, dt])?;
        if dt <= 0.0 {
            return Err(ControlError::InvalidConfig {
                what: "gripper dt".into(),
                value: dt,
                why: "must be > 0 s".into(),
            });
        }
        let c = &self.config;
        match command {
            GripperCommand::Open => {
                self.integral = 0.0;
                Ok(c.binary_force)
            }
            GripperCommand::Close => {
                self.integral = 0.0;
                Ok(-c.binary_force)
            }
            GripperCommand::Width(target) => {
                check_finite("gripper width command", &[target])?;
                let e = target.clamp(0.0, c.max_width) - width;
                let unclamped = c.kp * e + c.ki * (self.integral + e * dt) - c.kd * width_rate;
                let force = unclamped.clamp(-c.max_force, c.max_force);
                // Integrate only while the output is not saturated (anti-windup).
                if force == unclamped {
                    self.integral += e * dt;
                }
                Ok(force)
            }
        }
    }
}

/// The gripper of a MuJoCo model: its two finger joints, its motor and a [`GripperPid`].
#[derive(Debug, Clone)]
pub struct Gripper {
    fingers: [JointId; 2],
    actuator: ActuatorId,
    pid: GripperPid,
}

impl Gripper {
    /// The Panda gripper of `models/panda_robot.xml` (`finger_joint1`, `finger_joint2`, motor
    /// `gripper`). Errors as [`Gripper::new`].
    pub fn panda(model: &Arc<Model>, config: GripperConfig) -> Result<Gripper> {
        Gripper::new(model, ["finger_joint1", "finger_joint2"], "gripper", config)
    }

    /// A gripper whose width is the sum of two slide joints, driven by a force motor (gear 1)
    /// on that sum. Errors: [`ControlError::Mujoco`] for a missing name,
    /// [`ControlError::InvalidConfig`] as [`GripperConfig::validate`].
    pub fn new(
        model: &Arc<Model>,
        fingers: [&str; 2],
        actuator: &str,
        config: GripperConfig,
    ) -> Result<Gripper> {
        Ok(Gripper {
            fingers: [model.joint(fingers[0])?, model.joint(fingers[1])?],
            actuator: model.actuator(actuator)?,
            pid: GripperPid::new(config)?,
        })
    }

    /// The finger width (m): the sum of the two finger joints. Errors with
    /// [`ControlError::Mujoco`] for data of another model.
    pub fn width(&self, data: &Data) -> Result<f64> {
        Ok(data.joint_qpos(self.fingers[0])?[0] + data.joint_qpos(self.fingers[1])?[0])
    }

    /// The width rate (m/s). Errors as [`Gripper::width`].
    pub fn width_rate(&self, data: &Data) -> Result<f64> {
        Ok(data.joint_qvel(self.fingers[0])?[0] + data.joint_qvel(self.fingers[1])?[0])
    }

    /// Computes the finger force for `command` from the data's current state and writes it to
    /// the gripper motor's ctrl; returns the force (N per finger). `dt` is the time since the
    /// last call (s). Errors as [`GripperPid::force`] and [`Gripper::width`].
    pub fn control(&mut self, data: &mut Data, command: GripperCommand, dt: f64) -> Result<f64> {
        let force = self
            .pid
            .force(command, self.width(data)?, self.width_rate(data)?, dt)?;
        let index = data.model().check(self.actuator)?;
        data.ctrl_mut()[index] = force;
        Ok(force)
    }

    /// The PID (to reset it at an episode start).
    pub fn pid_mut(&mut self) -> &mut GripperPid {
        &mut self.pid
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pid_pushes_toward_the_command_and_saturates() {
        let mut pid = GripperPid::new(GripperConfig::default()).unwrap();
        let f = pid
            .force(GripperCommand::Width(0.05), 0.04, 0.0, 0.002)
            .unwrap();
        assert!(f > 0.0 && f < 70.0, "{f}");
        let f = pid
            .force(GripperCommand::Width(0.0), 0.08, 0.0, 0.002)
            .unwrap();
        assert_eq!(f, -70.0);
        assert_eq!(
            pid.force(GripperCommand::Close, 0.08, 0.0, 0.002).unwrap(),
            -13.0
        );
        assert_eq!(
            pid.force(GripperCommand::Open, 0.0, 0.0, 0.002).unwrap(),
            13.0
        );
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut pid = GripperPid::new(GripperConfig::default()).unwrap();
        assert!(pid
            .force(GripperCommand::Width(f64::NAN), 0.0, 0.0, 0.002)
            .is_err());
        assert!(pid.force(GripperCommand::Open, 0.0, 0.0, 0.0).is_err());
        let cfg = GripperConfig {
            kp: -1.0,
            ..GripperConfig::default()
        };
        assert!(GripperPid::new(cfg).is_err());
    }
}
