//! What a controller did inside an env's physics loop: how often the OSC fell back to its QP,
//! and (optionally) the controls and external wrenches written at every physics step, so that
//! a benchmark can replay the very same trajectory with raw `mj_step` as its baseline.

use super::osc::OscPath;

/// Counts of the OSC paths taken, and the controls written, per physics step.
///
/// ```
/// use olx_core::control::{ControlLog, OscPath};
///
/// let mut log = ControlLog::recording();
/// log.record(&OscPath::ClosedForm, &[0.5, -0.5]);
/// log.record(&OscPath::Qp { iterations: 9, joint_limits_relaxed: false }, &[0.1, 0.2]);
/// assert_eq!((log.substeps, log.qp_solves, log.qp_iterations), (2, 1, 9));
/// assert_eq!(log.ctrls.as_deref(), Some(&[0.5, -0.5, 0.1, 0.2][..]));
/// let old = log.take(false);
/// assert_eq!((old.substeps, log.substeps, log.ctrls), (2, 0, None));
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ControlLog {
    /// Physics steps controlled.
    pub substeps: u64,
    /// Of those, the steps on which the Clarabel QP ran (a limit would have bound).
    pub qp_solves: u64,
    /// Interior-point iterations over all QP solves.
    pub qp_iterations: u64,
    /// `ctrl` after each controlled physics step, concatenated (`nu` values each); `None`
    /// when not recording.
    pub ctrls: Option<Vec<f64>>,
    /// `xfrc_applied` of each controlled physics step, concatenated (`6·nbody` values each),
    /// for envs that apply external wrenches (FurnitureSimOneLeg's screw thread); `None` when
    /// not recording, empty for envs that apply none.
    pub wrenches: Option<Vec<f64>>,
}

impl ControlLog {
    /// A log that also keeps every step's controls.
    pub fn recording() -> Self {
        Self {
            ctrls: Some(Vec::new()),
            wrenches: Some(Vec::new()),
            ..Self::default()
        }
    }

    /// Returns this log and starts a new one in its place, recording every step's controls
    /// if `record`.
    pub fn take(&mut self, record: bool) -> ControlLog {
        let next = if record {
            Self::recording()
        } else {
            Self::default()
        };
        std::mem::replace(self, next)
    }

    /// Appends the external wrenches of the step just recorded (if recording).
    pub fn record_wrenches(&mut self, xfrc_applied: &[f64]) {
        if let Some(w) = &mut self.wrenches {
            w.extend_from_slice(xfrc_applied);
        }
    }

    /// Counts one physics step that took `path` and wrote `ctrl`.
    pub fn record(&mut self, path: &OscPath, ctrl: &[f64]) {
        self.substeps += 1;
        if let OscPath::Qp { iterations, .. } = path {
            self.qp_solves += 1;
            self.qp_iterations += u64::from(*iterations);
        }
        if let Some(c) = &mut self.ctrls {
            c.extend_from_slice(ctrl);
        }
    }
}
