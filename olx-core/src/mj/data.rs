//! `Data`: the state of one simulation (`mjData`), stepped through the error shim.

use std::ffi::{c_char, c_int};
use std::ptr::NonNull;
use std::sync::Arc;

use mujoco_sys as sys;

use super::error::{Error, Result, StepError, Warning};
use super::ffi::{self, view, view_mut, MSG_LEN, STATUS_ERROR, STATUS_WARNED};
use super::ids::{JointId, KeyId, SensorId};
use super::model::Model;

/// How many warning texts a `Data` keeps (older ones are dropped first).
const MAX_KEPT_WARNINGS: usize = 256;

/// One simulation of a [`Model`]: positions, velocities, controls and everything MuJoCo derives.
///
/// `Send` but not `Sync`: one thread at a time. All calls into MuJoCo that can raise
/// `mju_error` go through the C shim; such an error returns [`Error::Mujoco`] and *poisons* the
/// data: every later call that computes or writes returns [`Error::NeedsReset`] until
/// [`Data::reset`] (or [`Data::reset_keyframe`]) succeeds. Plain slice views stay memory-safe
/// while poisoned, but their contents are unspecified.
///
/// Physics warnings are never silent: [`Data::step`] returns [`StepError`] when MuJoCo reset the
/// simulation (bad qpos/qvel/qacc), dropped contacts or constraints, or zeroed bad controls.
pub struct Data {
    ptr: NonNull<sys::mjData>,
    model: Arc<Model>,
    poisoned: Option<String>,
    msg: Box<[c_char; MSG_LEN]>,
    warnings: Vec<String>,
}

// SAFETY: the mjData is owned exclusively by this value and only touched through &self/&mut
// self; the model is Send + Sync. The shim's per-thread state is drained within each call, so
// moving the value between calls is fine.
unsafe impl Send for Data {}

impl Drop for Data {
    fn drop(&mut self) {
        // SAFETY: the pointer came from mj_makeData and is freed exactly once.
        unsafe { sys::mj_deleteData(self.ptr.as_ptr()) }
    }
}

impl std::fmt::Debug for Data {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Data")
            .field("model", &self.model.uid())
            .field("time", &self.time())
            .field("poisoned", &self.poisoned)
            .finish()
    }
}

impl Data {
    /// Allocates a simulation of `model` in its default state (`qpos0`, zero velocity, time 0).
    ///
    /// Errors with [`Error::Mujoco`] when MuJoCo cannot allocate the data.
    pub fn new(model: &Arc<Model>) -> Result<Data> {
        let mut msg = Box::new([0 as c_char; MSG_LEN]);
        let mut out: *mut sys::mjData = std::ptr::null_mut();
        // SAFETY: the model is valid; the shim catches mju_error and leaves `out` null then.
        let status = unsafe {
            sys::olx_shim_make_data(model.as_raw(), &mut out, msg.as_mut_ptr(), MSG_LEN as c_int)
        };
        let mut warnings = Vec::new();
        if status & STATUS_WARNED != 0 {
            ffi::drain_thread_warnings(&mut warnings);
        }
        if status & STATUS_ERROR != 0 {
            return Err(Error::Mujoco(ffi::message_from(&msg[..])));
        }
        let ptr = NonNull::new(out)
            .ok_or_else(|| Error::Mujoco("mj_makeData returned no data".to_string()))?;
        Ok(Data {
            ptr,
            model: Arc::clone(model),
            poisoned: None,
            msg,
            warnings,
        })
    }

    /// A deep copy of this simulation (`mj_copyData`), sharing the model.
    ///
    /// Errors with [`Error::NeedsReset`] when poisoned and [`Error::Mujoco`] when MuJoCo fails.
    pub fn try_clone(&self) -> Result<Data> {
        self.usable()?;
        let mut copy = Data::new(&self.model)?;
        // SAFETY: both datas were made from the same model, so their sizes match; the shim
        // catches mju_error (e.g. a size or stack mismatch).
        let status = unsafe {
            sys::olx_shim_copy_data(
                copy.ptr.as_ptr(),
                self.model.as_raw(),
                self.ptr.as_ptr(),
                copy.msg.as_mut_ptr(),
                MSG_LEN as c_int,
            )
        };
        copy.finish_call(status)?;
        copy.warnings = self.warnings.clone();
        Ok(copy)
    }

    /// The model this simulation runs.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The raw data, for FFI calls that only read (render module). Valid as long as `self`.
    pub fn as_raw(&self) -> *const sys::mjData {
        self.ptr.as_ptr()
    }

    /// The raw data, for FFI calls that write (render module: `mjv_updateScene`). Valid as
    /// long as `self`; calls that can raise `mju_error` must go through the shim.
    pub fn as_raw_mut(&mut self) -> *mut sys::mjData {
        self.ptr.as_ptr()
    }

    pub(crate) fn raw(&self) -> &sys::mjData {
        // SAFETY: the pointer is valid for self's lifetime; &self excludes writers.
        unsafe { self.ptr.as_ref() }
    }

    /// Whether an earlier MuJoCo error requires a [`Data::reset`].
    pub fn needs_reset(&self) -> bool {
        self.poisoned.is_some()
    }

    /// Errors with [`Error::NeedsReset`] while poisoned.
    pub(crate) fn usable(&self) -> Result<()> {
        match &self.poisoned {
            None => Ok(()),
            Some(cause) => Err(Error::NeedsReset {
                cause: cause.clone(),
            }),
        }
    }

    /// Handles a shim status: collects warnings, turns an error into `Error::Mujoco` and
    /// poisons the data.
    #[cold]
    fn finish_call_slow(&mut self, status: c_int) -> Result<()> {
        if status & STATUS_WARNED != 0 {
            ffi::drain_thread_warnings(&mut self.warnings);
            if self.warnings.len() > MAX_KEPT_WARNINGS {
                let excess = self.warnings.len() - MAX_KEPT_WARNINGS;
                self.warnings.drain(..excess);
            }
        }
        if status & STATUS_ERROR != 0 {
            let message = ffi::message_from(&self.msg[..]);
            self.poisoned = Some(message.clone());
            return Err(Error::Mujoco(message));
        }
        Ok(())
    }

    #[inline]
    fn finish_call(&mut self, status: c_int) -> Result<()> {
        if status == 0 {
            Ok(())
        } else {
            self.finish_call_slow(status)
        }
    }

    /// MuJoCo's warning counters (`d->warning[i].number`), in [`Warning::ALL`] order.
    #[inline]
    pub fn warning_counts(&self) -> [i32; 8] {
        let w = &self.raw().warning;
        [
            w[0].number,
            w[1].number,
            w[2].number,
            w[3].number,
            w[4].number,
            w[5].number,
            w[6].number,
            w[7].number,
        ]
    }

    /// Compares counters after a call with those before it and reports new physics warnings.
    #[inline]
    fn check_warnings(&self, before: &[i32; 8], time: f64) -> Result<()> {
        if self.warning_counts() == *before {
            Ok(())
        } else {
            self.report_warnings(before, time)
        }
    }

    #[cold]
    fn report_warnings(&self, before: &[i32; 8], time: f64) -> Result<()> {
        let after = self.warning_counts();
        let raised = |w: Warning| after[w.index()] != before[w.index()];
        let info = |w: Warning| self.raw().warning[w.index()].lastinfo;
        let text = |w: Warning| {
            // SAFETY: mju_warningText returns a pointer to a static, NUL-terminated buffer.
            unsafe {
                let p = sys::mju_warningText(w.index() as c_int, info(w));
                if p.is_null() {
                    String::new()
                } else {
                    std::ffi::CStr::from_ptr(p).to_string_lossy().into_owned()
                }
            }
        };
        for w in [Warning::BadQpos, Warning::BadQvel, Warning::BadQacc] {
            if raised(w) {
                return Err(StepError::Unstable {
                    warning: w,
                    info: info(w),
                    time,
                    message: text(w),
                }
                .into());
            }
        }
        for w in [Warning::ContactFull, Warning::ConstraintFull] {
            if raised(w) {
                return Err(StepError::Overflow {
                    warning: w,
                    info: info(w),
                    time,
                    nconmax: self.model.nconmax(),
                    njmax: self.model.njmax(),
                    message: text(w),
                }
                .into());
            }
        }
        if raised(Warning::BadCtrl) {
            let w = Warning::BadCtrl;
            return Err(StepError::BadControl {
                info: info(w),
                time,
                message: text(w),
            }
            .into());
        }
        // Inertia and visual-geom warnings do not change the trajectory; their text is kept in
        // `warnings()`.
        Ok(())
    }

    /// Runs one guarded call and checks the warning counters around it.
    #[inline]
    fn guarded(
        &mut self,
        call: unsafe extern "C" fn(
            *const sys::mjModel,
            *mut sys::mjData,
            *mut c_char,
            c_int,
        ) -> c_int,
    ) -> Result<()> {
        self.usable()?;
        let before = self.warning_counts();
        let time = self.raw().time;
        // SAFETY: model and data are valid and belong together; the shim catches mju_error and
        // no Rust callback runs inside the call (olx installs no mjcb_* callbacks).
        let status = unsafe {
            call(
                self.model.as_raw(),
                self.ptr.as_ptr(),
                self.msg.as_mut_ptr(),
                MSG_LEN as c_int,
            )
        };
        self.finish_call(status)?;
        self.check_warnings(&before, time)
    }

    /// Advances the simulation by one time step (`mj_step`).
    ///
    /// Errors: [`Error::NeedsReset`] while poisoned; [`Error::Mujoco`] when MuJoCo raises an
    /// error (e.g. "Stack overflow"; the data is then poisoned); [`Error::Step`] when MuJoCo
    /// reset the simulation, dropped contacts/constraints or zeroed bad controls (the step
    /// completed and the data stays usable).
    #[inline]
    pub fn step(&mut self) -> Result<()> {
        self.guarded(sys::olx_shim_step)
    }

    /// First half of a step (`mj_step1`: positions, velocities, sensors); set controls and
    /// applied forces next, then call [`Data::step2`]. With the RK4 integrator MuJoCo integrates
    /// the split step with Euler. Errors as [`Data::step`].
    pub fn step1(&mut self) -> Result<()> {
        self.guarded(sys::olx_shim_step1)
    }

    /// Second half of a step (`mj_step2`: actuation, acceleration, constraints, integration).
    /// Errors as [`Data::step`].
    pub fn step2(&mut self) -> Result<()> {
        self.guarded(sys::olx_shim_step2)
    }

    /// Computes all derived quantities (poses, Jacobian inputs, mass matrix, contacts, sensors)
    /// from the current state without advancing time (`mj_forward`). Errors as [`Data::step`].
    pub fn forward(&mut self) -> Result<()> {
        self.guarded(sys::olx_shim_forward)
    }

    /// Resets to the model's default state (`mj_resetData`) and clears the poisoned flag.
    /// Derived quantities are stale until [`Data::forward`] or a step.
    ///
    /// Errors with [`Error::Mujoco`] if MuJoCo fails (the data stays poisoned then).
    pub fn reset(&mut self) -> Result<()> {
        // SAFETY: as in `guarded`.
        let status = unsafe {
            sys::olx_shim_reset_data(
                self.model.as_raw(),
                self.ptr.as_ptr(),
                self.msg.as_mut_ptr(),
                MSG_LEN as c_int,
            )
        };
        self.poisoned = None;
        self.finish_call(status)
    }

    /// Resets to a keyframe (`mj_resetDataKeyframe`): time, qpos, qvel, act, ctrl and mocap
    /// poses from the key. Clears the poisoned flag like [`Data::reset`].
    ///
    /// `key` is a [`KeyId`], a key name (`&str`) or an index (`usize`). Errors (before touching
    /// the data): [`Error::NotFound`], [`Error::IndexOutOfRange`] or [`Error::ForeignId`] for an
    /// invalid key (MuJoCo itself would silently do a plain reset), and [`Error::Mujoco`].
    pub fn reset_keyframe(&mut self, key: impl KeySelector) -> Result<()> {
        let key = key.select(&self.model)?;
        let index = self.model.check(key)?;
        // SAFETY: as in `guarded`; index < nkey.
        let status = unsafe {
            sys::olx_shim_reset_data_keyframe(
                self.model.as_raw(),
                self.ptr.as_ptr(),
                index as c_int,
                self.msg.as_mut_ptr(),
                MSG_LEN as c_int,
            )
        };
        self.poisoned = None;
        self.finish_call(status)
    }

    /// MuJoCo warning texts collected so far (first occurrence of each kind per reset, plus
    /// anything else MuJoCo reported on this simulation's calls), oldest first.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Takes the collected warning texts, leaving the list empty.
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    /// Simulation time (s).
    pub fn time(&self) -> f64 {
        self.raw().time
    }

    /// Sets the simulation time (s). Errors with [`Error::NonFinite`] for NaN or infinity.
    pub fn set_time(&mut self, time: f64) -> Result<()> {
        self.usable()?;
        check_finite("time", &[time])?;
        // SAFETY: &mut self gives exclusive access to the data.
        unsafe { (*self.ptr.as_ptr()).time = time };
        Ok(())
    }

    /// Number of contacts found by the last step or forward.
    pub fn ncon(&self) -> usize {
        self.raw().ncon.max(0) as usize
    }

    /// Peak usage of the contact buffer, constraint rows and stack (mjtNums) since the last reset:
    /// `(maxuse_con, maxuse_efc, maxuse_stack)`, to size `<size nconmax njmax nstack>`.
    pub fn max_use(&self) -> (usize, usize, usize) {
        let d = self.raw();
        (
            d.maxuse_con as usize,
            d.maxuse_efc as usize,
            d.maxuse_stack as usize,
        )
    }
}

/// Argument of [`Data::reset_keyframe`]: a [`KeyId`], a key name or a key index.
pub trait KeySelector {
    /// Resolves to a validated key id of `model`.
    fn select(self, model: &Model) -> Result<KeyId>;
}

impl KeySelector for KeyId {
    fn select(self, model: &Model) -> Result<KeyId> {
        model.check(self)?;
        Ok(self)
    }
}

impl KeySelector for &str {
    fn select(self, model: &Model) -> Result<KeyId> {
        model.key(self)
    }
}

impl KeySelector for usize {
    fn select(self, model: &Model) -> Result<KeyId> {
        model.id_at(self)
    }
}

/// Errors with [`Error::NonFinite`] at the first NaN or infinity in `values`.
pub(crate) fn check_finite(what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(Error::NonFinite {
            what: what.to_string(),
            index,
            value: values[index],
        }),
    }
}

/// Generates the read view, mutable view and checked setter of one state array.
macro_rules! state_array {
    ($(#[$doc:meta])* $get:ident, $get_mut:ident, $set:ident, $field:ident, $len:expr) => {
        $(#[$doc])*
        pub fn $get(&self) -> &[f64] {
            let len = $len(&*self.model);
            // SAFETY: MuJoCo allocates this array with exactly `len` values in d->buffer; &self
            // excludes writers for the borrow.
            unsafe { view(self.raw().$field, len) }
        }

        /// Mutable view of the same array (no checks; prefer the setter for external input).
        pub fn $get_mut(&mut self) -> &mut [f64] {
            let len = $len(&*self.model);
            // SAFETY: as above, and &mut self makes the view exclusive.
            unsafe { view_mut((*self.ptr.as_ptr()).$field, len) }
        }

        /// Copies `values` into the array after checking the length and that every value is
        /// finite. Errors: [`Error::LengthMismatch`], [`Error::NonFinite`],
        /// [`Error::NeedsReset`].
        pub fn $set(&mut self, values: &[f64]) -> Result<()> {
            self.usable()?;
            let dst = self.$get_mut();
            if dst.len() != values.len() {
                return Err(Error::LengthMismatch {
                    what: stringify!($field).to_string(),
                    expected: dst.len(),
                    got: values.len(),
                });
            }
            check_finite(stringify!($field), values)?;
            dst.copy_from_slice(values);
            Ok(())
        }
    };
}

impl Data {
    state_array!(
        /// Generalized positions, length nq (m, rad, unit quaternions w-x-y-z for free/ball).
        qpos, qpos_mut, set_qpos, qpos, Model::nq
    );
    state_array!(
        /// Generalized velocities, length nv (m/s, rad/s).
        qvel, qvel_mut, set_qvel, qvel, Model::nv
    );
    state_array!(
        /// Actuator controls, length nu (units of each actuator's gain).
        ctrl, ctrl_mut, set_ctrl, ctrl, Model::nu
    );
    state_array!(
        /// Actuator activations, length na.
        act, act_mut, set_act, act, Model::na
    );
    state_array!(
        /// Applied generalized forces, length nv (N, N·m).
        qfrc_applied, qfrc_applied_mut, set_qfrc_applied, qfrc_applied, Model::nv
    );
    state_array!(
        /// Applied Cartesian wrenches at each body's center of mass, world frame, nbody × 6
        /// row-major (force N, then torque N·m).
        xfrc_applied, xfrc_applied_mut, set_xfrc_applied, xfrc_applied, |m: &Model| m.nbody() * 6
    );
    state_array!(
        /// Mocap body positions, nmocap × 3 row-major (m, world frame).
        mocap_pos, mocap_pos_mut, set_mocap_pos, mocap_pos, |m: &Model| m.nmocap() * 3
    );
    state_array!(
        /// Mocap body orientations, nmocap × 4 row-major (unit quaternions w-x-y-z).
        mocap_quat, mocap_quat_mut, set_mocap_quat, mocap_quat, |m: &Model| m.nmocap() * 4
    );

    /// Bias forces `C(q, v) + g(q)` (Coriolis, centrifugal, gravity), length nv, from the last
    /// forward or step.
    pub fn qfrc_bias(&self) -> &[f64] {
        // SAFETY: qfrc_bias has nv values.
        unsafe { view(self.raw().qfrc_bias, self.model.nv()) }
    }

    /// Generalized accelerations from the last forward or step, length nv.
    pub fn qacc(&self) -> &[f64] {
        // SAFETY: qacc has nv values.
        unsafe { view(self.raw().qacc, self.model.nv()) }
    }

    /// All sensor outputs, length nsensordata.
    pub fn sensordata(&self) -> &[f64] {
        // SAFETY: sensordata has nsensordata values.
        unsafe { view(self.raw().sensordata, self.model.nsensordata()) }
    }

    /// Output of one sensor (its `sensor_dim` values) from the last forward or step.
    /// Errors with [`Error::ForeignId`] for an id of another model.
    pub fn sensor(&self, sensor: SensorId) -> Result<&[f64]> {
        let s = self.model.check(sensor)?;
        let m = self.model.raw();
        let n = self.model.nsensor();
        // SAFETY: sensor_adr/sensor_dim hold nsensor values; s < nsensor.
        let (adr, dim) = unsafe {
            (
                view(m.sensor_adr, n)[s] as usize,
                view(m.sensor_dim, n)[s] as usize,
            )
        };
        Ok(&self.sensordata()[adr..adr + dim])
    }

    /// The qpos entries of one joint (7 free, 4 ball, 1 slide/hinge).
    /// Errors with [`Error::ForeignId`] for an id of another model.
    pub fn joint_qpos(&self, joint: JointId) -> Result<&[f64]> {
        let adr = self.model.joint_qposadr(joint)?;
        let n = self.model.joint_type(joint)?.nq();
        Ok(&self.qpos()[adr..adr + n])
    }

    /// The qvel entries of one joint (6 free, 3 ball, 1 slide/hinge). Errors as
    /// [`Data::joint_qpos`].
    pub fn joint_qvel(&self, joint: JointId) -> Result<&[f64]> {
        let adr = self.model.joint_dofadr(joint)?;
        let n = self.model.joint_type(joint)?.nv();
        Ok(&self.qvel()[adr..adr + n])
    }

    /// Sets the qpos entries of one joint. Errors: [`Error::ForeignId`],
    /// [`Error::LengthMismatch`], [`Error::NonFinite`], [`Error::NeedsReset`].
    pub fn set_joint_qpos(&mut self, joint: JointId, values: &[f64]) -> Result<()> {
        self.usable()?;
        let adr = self.model.joint_qposadr(joint)?;
        let n = self.model.joint_type(joint)?.nq();
        write_checked("joint qpos", &mut self.qpos_mut()[adr..adr + n], values)
    }

    /// Sets the qvel entries of one joint. Errors as [`Data::set_joint_qpos`].
    pub fn set_joint_qvel(&mut self, joint: JointId, values: &[f64]) -> Result<()> {
        self.usable()?;
        let adr = self.model.joint_dofadr(joint)?;
        let n = self.model.joint_type(joint)?.nv();
        write_checked("joint qvel", &mut self.qvel_mut()[adr..adr + n], values)
    }
}

/// Copies `values` into `dst` after length and finiteness checks.
pub(crate) fn write_checked(what: &str, dst: &mut [f64], values: &[f64]) -> Result<()> {
    if dst.len() != values.len() {
        return Err(Error::LengthMismatch {
            what: what.to_string(),
            expected: dst.len(),
            got: values.len(),
        });
    }
    check_finite(what, values)?;
    dst.copy_from_slice(values);
    Ok(())
}
