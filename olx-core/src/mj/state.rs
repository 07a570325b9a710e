//! State snapshots: everything a step reads, so that stepping from a restored state repeats the
//! original trajectory bit for bit (MuJoCo 2.2.2 has no `mj_getState`).

use super::data::Data;
use super::error::{Error, Result};
use super::ffi::{view, view_mut};

/// A copy of a simulation's integration state and inputs.
///
/// Holds time, qpos, qvel, act, ctrl, mocap poses, `qacc_warmstart` (the constraint solver's
/// warm start, which changes the next step's result), the applied forces, user data and the
/// warning counters (MuJoCo prints a warning text only when its counter is 0). Derived
/// quantities (poses, contacts, sensors) are not stored: they are recomputed by the next step
/// or forward.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    model_uid: u64,
    /// Simulation time (s).
    pub time: f64,
    /// Generalized positions (nq).
    pub qpos: Vec<f64>,
    /// Generalized velocities (nv).
    pub qvel: Vec<f64>,
    /// Actuator activations (na).
    pub act: Vec<f64>,
    /// Controls (nu).
    pub ctrl: Vec<f64>,
    /// Mocap positions (nmocap × 3).
    pub mocap_pos: Vec<f64>,
    /// Mocap quaternions (nmocap × 4).
    pub mocap_quat: Vec<f64>,
    /// Constraint solver warm start (nv).
    pub qacc_warmstart: Vec<f64>,
    /// Applied generalized forces (nv).
    pub qfrc_applied: Vec<f64>,
    /// Applied Cartesian wrenches (nbody × 6).
    pub xfrc_applied: Vec<f64>,
    /// User data (nuserdata).
    pub userdata: Vec<f64>,
    /// MuJoCo's warning counters as `(lastinfo, number)`, in `mjtWarning` order.
    pub warnings: [(i32, i32); 8],
}

impl State {
    /// Unique number of the model the snapshot was taken from.
    pub fn model_uid(&self) -> u64 {
        self.model_uid
    }
}

impl Data {
    fn qacc_warmstart(&self) -> &[f64] {
        // SAFETY: qacc_warmstart holds nv values.
        unsafe { view(self.raw().qacc_warmstart, self.model().nv()) }
    }

    fn qacc_warmstart_mut(&mut self) -> &mut [f64] {
        let nv = self.model().nv();
        // SAFETY: qacc_warmstart holds nv values; &mut self makes the view exclusive.
        unsafe { view_mut((*self.as_raw_mut()).qacc_warmstart, nv) }
    }

    fn nuserdata(&self) -> usize {
        self.model().raw().nuserdata.max(0) as usize
    }

    fn userdata(&self) -> &[f64] {
        // SAFETY: userdata holds nuserdata values.
        unsafe { view(self.raw().userdata, self.nuserdata()) }
    }

    fn userdata_mut(&mut self) -> &mut [f64] {
        let n = self.nuserdata();
        // SAFETY: userdata holds nuserdata values; &mut self makes the view exclusive.
        unsafe { view_mut((*self.as_raw_mut()).userdata, n) }
    }

    /// Copies the current state. Errors with [`Error::NeedsReset`] while poisoned.
    pub fn snapshot(&self) -> Result<State> {
        self.usable()?;
        let raw_warnings = self.raw().warning;
        Ok(State {
            model_uid: self.model().uid(),
            time: self.time(),
            qpos: self.qpos().to_vec(),
            qvel: self.qvel().to_vec(),
            act: self.act().to_vec(),
            ctrl: self.ctrl().to_vec(),
            mocap_pos: self.mocap_pos().to_vec(),
            mocap_quat: self.mocap_quat().to_vec(),
            qacc_warmstart: self.qacc_warmstart().to_vec(),
            qfrc_applied: self.qfrc_applied().to_vec(),
            xfrc_applied: self.xfrc_applied().to_vec(),
            userdata: self.userdata().to_vec(),
            warnings: raw_warnings.map(|w| (w.lastinfo, w.number)),
        })
    }

    /// Restores a snapshot of this model (values are copied verbatim, NaNs included, so the
    /// round trip is exact). Derived quantities are stale until the next forward or step.
    ///
    /// Errors: [`Error::ForeignState`] for a snapshot of another model,
    /// [`Error::LengthMismatch`] if its vectors were resized, [`Error::NeedsReset`].
    pub fn restore(&mut self, state: &State) -> Result<()> {
        self.usable()?;
        let uid = self.model().uid();
        if state.model_uid != uid {
            return Err(Error::ForeignState {
                state_model: state.model_uid,
                model: uid,
            });
        }
        let m = self.model();
        let nbody = m.nbody();
        let nmocap = m.nmocap();
        let expected = [
            ("qpos", m.nq(), state.qpos.len()),
            ("qvel", m.nv(), state.qvel.len()),
            ("act", m.na(), state.act.len()),
            ("ctrl", m.nu(), state.ctrl.len()),
            ("mocap_pos", nmocap * 3, state.mocap_pos.len()),
            ("mocap_quat", nmocap * 4, state.mocap_quat.len()),
            ("qacc_warmstart", m.nv(), state.qacc_warmstart.len()),
            ("qfrc_applied", m.nv(), state.qfrc_applied.len()),
            ("xfrc_applied", nbody * 6, state.xfrc_applied.len()),
            ("userdata", self.nuserdata(), state.userdata.len()),
        ];
        // Check everything before writing anything, so a failed restore changes nothing.
        for (what, expected, got) in expected {
            if expected != got {
                return Err(Error::LengthMismatch {
                    what: format!("state {what}"),
                    expected,
                    got,
                });
            }
        }
        self.qpos_mut().copy_from_slice(&state.qpos);
        self.qvel_mut().copy_from_slice(&state.qvel);
        self.act_mut().copy_from_slice(&state.act);
        self.ctrl_mut().copy_from_slice(&state.ctrl);
        self.mocap_pos_mut().copy_from_slice(&state.mocap_pos);
        self.mocap_quat_mut().copy_from_slice(&state.mocap_quat);
        self.qacc_warmstart_mut()
            .copy_from_slice(&state.qacc_warmstart);
        self.qfrc_applied_mut().copy_from_slice(&state.qfrc_applied);
        self.xfrc_applied_mut().copy_from_slice(&state.xfrc_applied);
        self.userdata_mut().copy_from_slice(&state.userdata);
        // SAFETY: &mut self gives exclusive access to the data.
        unsafe {
            let d = &mut *self.as_raw_mut();
            d.time = state.time;
            for (w, &(lastinfo, number)) in d.warning.iter_mut().zip(state.warnings.iter()) {
                w.lastinfo = lastinfo;
                w.number = number;
            }
        }
        Ok(())
    }
}
