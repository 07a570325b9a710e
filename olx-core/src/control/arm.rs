//! Which joints, actuators and site a controller drives, and the arm's state read from MuJoCo.
//!
//! An [`Arm`] is looked up by name once ([`Arm::new`], [`Arm::panda`]) and keeps typed ids and
//! the joints' limits; [`Arm::state`] reads an [`ArmState`] (joint positions and velocities,
//! site pose, site Jacobian, mass matrix and bias forces restricted to the arm's dofs) from a
//! [`Data`] whose kinematics are current (after `forward` or `step1`).

use std::sync::Arc;

use nalgebra::{SMatrix, SVector};

use super::error::{ControlError, Result};
use super::pose::Pose;
use crate::mj::{ActuatorId, Data, JointId, JointType, Model, SiteId};

/// Joint and torque limits of an arm with `N` hinge or slide joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLimits<const N: usize> {
    /// Lower joint position limits (rad or m).
    pub q_min: [f64; N],
    /// Upper joint position limits (rad or m).
    pub q_max: [f64; N],
    /// Lower actuator limits (N·m or N): the actuators' `ctrlrange` low end.
    pub tau_min: [f64; N],
    /// Upper actuator limits (N·m or N): the actuators' `ctrlrange` high end.
    pub tau_max: [f64; N],
    /// Joint speed limits (rad/s or m/s), symmetric.
    pub qd_max: [f64; N],
}

/// Joint speed limits of the Franka Panda (rad/s, joints 1-7; Franka's datasheet).
pub const PANDA_QD_MAX: [f64; 7] = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];

/// The Franka Panda's arm joint names in `models/panda_robot.xml`.
pub const PANDA_JOINTS: [&str; 7] = [
    "joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7",
];

/// The Panda's arm torque motors in `models/panda_robot.xml`.
pub const PANDA_ACTUATORS: [&str; 7] = [
    "actuator1",
    "actuator2",
    "actuator3",
    "actuator4",
    "actuator5",
    "actuator6",
    "actuator7",
];

/// The Panda's tool-centre-point site (hand + 0.1034 m along its z).
pub const PANDA_TCP: &str = "tcp";

/// An arm of `N` single-dof joints driven by `N` torque motors (gear 1: ctrl = joint torque),
/// with an end-effector site. Position servos work too (e.g. the ARX-5's): then `ctrl` is a
/// joint target and [`ArmLimits::tau_min`]/[`ArmLimits::tau_max`] hold the servos' ctrlrange.
#[derive(Debug, Clone)]
pub struct Arm<const N: usize> {
    model: Arc<Model>,
    joints: [JointId; N],
    qpos_adr: [usize; N],
    dof_adr: [usize; N],
    actuators: [ActuatorId; N],
    site: SiteId,
    limits: ArmLimits<N>,
}

impl Arm<7> {
    /// The Panda of `models/panda_robot.xml` (joints `joint1..7`, motors `actuator1..7`, site
    /// `tcp`, speed limits [`PANDA_QD_MAX`]). Errors as [`Arm::new`].
    pub fn panda(model: &Arc<Model>) -> Result<Arm<7>> {
        Arm::new(
            model,
            PANDA_JOINTS,
            PANDA_ACTUATORS,
            PANDA_TCP,
            PANDA_QD_MAX,
        )
    }
}

impl<const N: usize> Arm<N> {
    /// Looks the arm up by name. Joint limits come from the joints' `range`, torque limits from
    /// the motors' `ctrlrange`.
    ///
    /// Errors: [`ControlError::Mujoco`] for a missing name; [`ControlError::BadJoint`] for a
    /// joint that is not a hinge or slide, has no range, or whose motor has no `ctrlrange`;
    /// [`ControlError::InvalidConfig`] for a non-positive speed limit.
    pub fn new(
        model: &Arc<Model>,
        joint_names: [&str; N],
        actuator_names: [&str; N],
        site_name: &str,
        qd_max: [f64; N],
    ) -> Result<Arm<N>> {
        let mut joints = Vec::with_capacity(N);
        let mut actuators = Vec::with_capacity(N);
        let mut limits = ArmLimits {
            q_min: [0.0; N],
            q_max: [0.0; N],
            tau_min: [0.0; N],
            tau_max: [0.0; N],
            qd_max,
        };
        let mut qpos_adr = [0; N];
        let mut dof_adr = [0; N];
        for i in 0..N {
            let joint = model.joint(joint_names[i])?;
            let bad = |why: &str| ControlError::BadJoint {
                joint: joint_names[i].to_string(),
                why: why.to_string(),
            };
            match model.joint_type(joint)? {
                JointType::Hinge | JointType::Slide => {}
                other => return Err(bad(&format!("is a {other:?} joint, not a hinge or slide"))),
            }
            let [lo, hi] = model
                .joint_range(joint)?
                .ok_or_else(|| bad("has no range (limited=\"false\")"))?;
            let actuator = model.actuator(actuator_names[i])?;
            let [tlo, thi] = model.actuator_ctrlrange(actuator)?.ok_or_else(|| {
                bad(&format!(
                    "its motor {:?} has no ctrlrange (torque limit)",
                    actuator_names[i]
                ))
            })?;
            if !(qd_max[i] > 0.0 && qd_max[i].is_finite()) {
                return Err(ControlError::InvalidConfig {
                    what: format!("qd_max[{i}]"),
                    value: qd_max[i],
                    why: "joint speed limits must be positive and finite".into(),
                });
            }
            limits.q_min[i] = lo;
            limits.q_max[i] = hi;
            limits.tau_min[i] = tlo;
            limits.tau_max[i] = thi;
            qpos_adr[i] = model.joint_qposadr(joint)?;
            dof_adr[i] = model.joint_dofadr(joint)?;
            joints.push(joint);
            actuators.push(actuator);
        }
        let site = model.site(site_name)?;
        Ok(Arm {
            model: Arc::clone(model),
            joints: joints.try_into().expect("N joints"),
            qpos_adr,
            dof_adr,
            actuators: actuators.try_into().expect("N actuators"),
            site,
            limits,
        })
    }

    /// The arm's joint and torque limits.
    pub fn limits(&self) -> &ArmLimits<N> {
        &self.limits
    }

    /// The arm's joints, in order.
    pub fn joints(&self) -> &[JointId; N] {
        &self.joints
    }

    /// The end-effector site.
    pub fn site(&self) -> SiteId {
        self.site
    }

    /// The dof (qvel) index of each joint.
    pub fn dofs(&self) -> &[usize; N] {
        &self.dof_adr
    }

    /// Reads the arm's state. `data` must have current kinematics and dynamics (call it after
    /// [`Data::forward`] or [`Data::step1`]; after [`Data::step`] they describe the state
    /// before that step). Errors with [`ControlError::Mujoco`] for data of another model or a
    /// poisoned simulation.
    pub fn state(&self, data: &Data) -> Result<ArmState<N>> {
        let model = data.model();
        if model.uid() != self.model.uid() {
            // A foreign id error carries both model numbers.
            model.check(self.site)?;
        }
        let nv = model.nv();
        let qpos = data.qpos();
        let qvel = data.qvel();
        let q = SVector::<f64, N>::from_fn(|i, _| qpos[self.qpos_adr[i]]);
        let qd = SVector::<f64, N>::from_fn(|i, _| qvel[self.dof_adr[i]]);
        let mut jacp = vec![0.0; 3 * nv];
        let mut jacr = vec![0.0; 3 * nv];
        data.jac_site_into(self.site, &mut jacp, &mut jacr)?;
        let jac = SMatrix::<f64, 6, N>::from_fn(|r, c| {
            let col = self.dof_adr[c];
            if r < 3 {
                jacp[r * nv + col]
            } else {
                jacr[(r - 3) * nv + col]
            }
        });
        let full_m = data.mass_matrix()?;
        let mass =
            SMatrix::<f64, N, N>::from_fn(|r, c| full_m[self.dof_adr[r] * nv + self.dof_adr[c]]);
        let bias_all = data.qfrc_bias();
        let bias = SVector::<f64, N>::from_fn(|i, _| bias_all[self.dof_adr[i]]);
        let pose = Pose::from_pos_mat(data.site_xpos(self.site)?, &data.site_xmat(self.site)?);
        Ok(ArmState {
            q,
            qd,
            pose,
            jac,
            jdot_qdot: SVector::zeros(),
            mass,
            bias,
        })
    }

    /// Writes joint torques (N·m) into the arm's motors' `ctrl` (for position servos: joint
    /// targets). Errors with
    /// [`ControlError::NonFinite`] for NaN/Inf torques and [`ControlError::Mujoco`] for data of
    /// another model.
    pub fn apply(&self, data: &mut Data, tau: &[f64; N]) -> Result<()> {
        super::error::check_finite("joint torques", tau)?;
        let mut index = [0; N];
        for (i, a) in self.actuators.iter().enumerate() {
            index[i] = data.model().check(*a)?;
        }
        let ctrl = data.ctrl_mut();
        for (i, &t) in tau.iter().enumerate() {
            ctrl[index[i]] = t;
        }
        Ok(())
    }
}

/// The arm's state at one instant, restricted to its `N` dofs.
///
/// Built by [`Arm::state`] from MuJoCo, or by hand (tests, other simulators).
#[derive(Debug, Clone, PartialEq)]
pub struct ArmState<const N: usize> {
    /// Joint positions (rad).
    pub q: SVector<f64, N>,
    /// Joint velocities (rad/s).
    pub qd: SVector<f64, N>,
    /// End-effector site pose (world frame).
    pub pose: Pose,
    /// Site Jacobian, rows `[linear xyz; angular xyz]` (world frame), columns the arm's dofs.
    pub jac: SMatrix<f64, 6, N>,
    /// The velocity-product acceleration `J̇ q̇` of the site (`[m/s²; rad/s²]`, world frame).
    /// MuJoCo 2.2.2 has no `mj_jacDot`, so [`Arm::state`] sets it to zero (as FurnitureBench's
    /// and robosuite's OSCs do: at the arm's speeds it is small next to the feedback terms); a
    /// caller with an estimate (e.g. a finite difference of `J` over one step) may fill it in.
    pub jdot_qdot: SVector<f64, 6>,
    /// Joint-space mass matrix of the arm's dofs (kg·m², armature included).
    pub mass: SMatrix<f64, N, N>,
    /// Bias forces `C(q, q̇) q̇ + g(q)` on the arm's dofs (N·m; MuJoCo's `qfrc_bias`).
    pub bias: SVector<f64, N>,
}

impl<const N: usize> ArmState<N> {
    /// End-effector twist `J q̇` (`[m/s; rad/s]`, world frame).
    pub fn twist(&self) -> SVector<f64, 6> {
        self.jac * self.qd
    }

    /// Errors with [`ControlError::NonFinite`] at the first NaN/Inf of any field.
    pub fn check_finite(&self) -> Result<()> {
        use super::error::check_finite as cf;
        cf("q", self.q.as_slice())?;
        cf("qd", self.qd.as_slice())?;
        cf("pose position", &self.pose.pos)?;
        cf("pose quaternion", &self.pose.quat)?;
        cf("jacobian", self.jac.as_slice())?;
        cf("jdot_qdot", self.jdot_qdot.as_slice())?;
        cf("mass matrix", self.mass.as_slice())?;
        cf("bias forces", self.bias.as_slice())
    }
}
