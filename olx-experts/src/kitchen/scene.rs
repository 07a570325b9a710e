//! What the Kitchen expert reads off one observation: the true joint state (the observation's
//! privileged `qpos`/`qvel`), and from a forward pass of the model at that state the end
//! effector's pose and Jacobian, the arm's bias forces and the handle points of the subtasks.

use olx_core::control::nalgebra::{Matrix3, Rotation3, Vector3};
use olx_core::env::Observation;
use olx_core::mj::{self, Data, Model, SiteId};
use olx_tasks::kitchen::subtask::NUM_SUBTASKS;
use olx_tasks::kitchen::{layout, Subtask, EE_SITE};
use std::sync::Arc;

/// The handle site of each subtask (by id): the point the expert grasps or pushes.
const HANDLE_SITES: [&str; NUM_SUBTASKS] = [
    "microhandle_site",
    "kettle_site",
    "slide_site",
    "light_site",
    "knob4_site",
    "knob2_site",
    "hinge_site",
];

/// One observation's state, as the expert uses it (m, rad, world frame).
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// True joint positions (30).
    pub q: Vec<f64>,
    /// True joint velocities (29).
    pub qd: Vec<f64>,
    /// End-effector position.
    pub ee_pos: Vector3<f64>,
    /// End-effector orientation.
    pub ee_rot: Rotation3<f64>,
    /// End-effector Jacobian over the 7 arm joints, rows `[linear; angular]`.
    pub jac: [[f64; 7]; 6],
    /// Bias forces (gravity, Coriolis) on the 7 arm joints (N·m).
    pub bias: [f64; 7],
    /// Handle points by subtask id.
    pub handles: [Vector3<f64>; NUM_SUBTASKS],
    /// The plan's current subtask (the observation's stage), `None` when the plan is through.
    pub stage: Option<Subtask>,
}

impl Scene {
    /// Finger gap (m): the sum of the two finger joints.
    pub fn width(&self) -> f64 {
        self.q[7] + self.q[8]
    }

    /// The handle point of `task`.
    pub fn handle(&self, task: Subtask) -> Vector3<f64> {
        self.handles[task.id()]
    }

    /// The kettle's position (m).
    pub fn kettle(&self) -> Vector3<f64> {
        Vector3::new(self.q[23], self.q[24], self.q[25])
    }
}

/// Computes [`Scene`]s with a scratch simulation of the Kitchen model.
#[derive(Debug)]
pub struct SceneReader {
    data: Data,
    ee: SiteId,
    handles: [SiteId; NUM_SUBTASKS],
}

impl SceneReader {
    /// A reader for the Kitchen `model`. Errors with [`mj::Error`] when a site is missing.
    pub fn new(model: &Arc<Model>) -> Result<Self, mj::Error> {
        let mut handles = [model.site(EE_SITE)?; NUM_SUBTASKS];
        for (h, name) in handles.iter_mut().zip(HANDLE_SITES) {
            *h = model.site(name)?;
        }
        Ok(Self {
            data: Data::new(model)?,
            ee: model.site(EE_SITE)?,
            handles,
        })
    }

    /// The scene of `obs`. Errors with [`mj::Error::InvalidArgument`] when `obs` is not a
    /// Kitchen observation (privileged vector of the wrong length).
    pub fn read(&mut self, obs: &Observation) -> Result<Scene, mj::Error> {
        if obs.privileged.len() != layout::PRIVILEGED_LEN {
            return Err(mj::Error::InvalidArgument(format!(
                "a Kitchen observation has {} privileged values, got {}",
                layout::PRIVILEGED_LEN,
                obs.privileged.len()
            )));
        }
        let q = obs.privileged[layout::QPOS].to_vec();
        let qd = obs.privileged[layout::QVEL].to_vec();
        self.data.set_qpos(&q)?;
        self.data.set_qvel(&qd)?;
        self.data.forward()?;
        let p = self.data.site_xpos(self.ee)?;
        let m = self.data.site_xmat(self.ee)?;
        let ee_rot = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(&m));
        let j = self.data.jac_site(self.ee)?;
        let nv = layout::NV;
        let jac = std::array::from_fn(|r| {
            std::array::from_fn(|c| {
                if r < 3 {
                    j.pos[r * nv + c]
                } else {
                    j.rot[(r - 3) * nv + c]
                }
            })
        });
        let b = self.data.qfrc_bias();
        let bias = std::array::from_fn(|i| b[i]);
        let mut handles = [Vector3::zeros(); NUM_SUBTASKS];
        for (h, site) in handles.iter_mut().zip(self.handles) {
            *h = Vector3::from(self.data.site_xpos(site)?);
        }
        let stage = obs.privileged[layout::STAGE]
            .iter()
            .position(|&f| f > 0.5)
            .and_then(Subtask::from_id);
        Ok(Scene {
            q,
            qd,
            ee_pos: Vector3::from(p),
            ee_rot,
            jac,
            bias,
            handles,
            stage,
        })
    }
}
