//! Linear interpolation between consecutive end-effector targets: the 125 Hz interpolator of the
//! paper's hardware stack, which turns 10 Hz policy targets into a smooth stream of poses.
//!
//! [`PoseInterpolator::retarget`] starts a segment from wherever the stream is now to a new
//! target, spread over one policy period; [`PoseInterpolator::sample`] gives the pose at any
//! time (position linear, orientation by slerp, the gripper value linear), holding the target
//! once the segment is over. Sampling by time, not by tick count, lets a 125 Hz consumer follow
//! 10 Hz targets although 125 / 10 is not an integer.
//!
//! ```
//! use olx_core::control::{Pose, PoseInterpolator};
//! let start = Pose::new([0.3, 0.0, 0.2], [1.0, 0.0, 0.0, 0.0]);
//! let mut interp = PoseInterpolator::new(start, 0.04, 0.1)?;
//! interp.retarget(0.0, start.offset([0.02, 0.0, 0.0], [0.0; 3])?, 0.0)?;
//! let (halfway, gripper) = interp.sample(0.05)?;
//! assert!((halfway.pos[0] - 0.31).abs() < 1e-12 && (gripper - 0.02).abs() < 1e-12);
//! # Ok::<(), olx_core::control::ControlError>(())
//! ```

use super::error::{check_finite, ControlError, Result};
use super::pose::Pose;

/// A stream of end-effector poses (and one gripper value) interpolated linearly between
/// targets (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseInterpolator {
    from: (Pose, f64),
    to: (Pose, f64),
    start: f64,
    duration: f64,
}

impl PoseInterpolator {
    /// A stream holding `pose` and `gripper`, whose segments last `duration` seconds (one policy
    /// period, e.g. 0.1 s at 10 Hz). Errors with [`ControlError::InvalidConfig`] for a duration
    /// that is not positive and finite, [`ControlError::NonFinite`] for a bad pose.
    pub fn new(pose: Pose, gripper: f64, duration: f64) -> Result<PoseInterpolator> {
        if !(duration > 0.0 && duration.is_finite()) {
            return Err(ControlError::InvalidConfig {
                what: "duration".into(),
                value: duration,
                why: "the interpolation period must be > 0 s".into(),
            });
        }
        check_finite("gripper target", &[gripper])?;
        pose.rotation()?;
        Ok(PoseInterpolator {
            from: (pose, gripper),
            to: (pose, gripper),
            start: f64::NEG_INFINITY,
            duration,
        })
    }

    /// The segment's length (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The latest target.
    pub fn target(&self) -> (Pose, f64) {
        self.to
    }

    /// Starts a segment at time `now` (s) from the stream's pose at `now` to `pose` and
    /// `gripper`, reached at `now + duration`. Errors with [`ControlError::NonFinite`] for a bad
    /// target or time.
    pub fn retarget(&mut self, now: f64, pose: Pose, gripper: f64) -> Result<()> {
        check_finite("interpolation time", &[now])?;
        check_finite("gripper target", &[gripper])?;
        pose.rotation()?;
        self.from = self.sample(now)?;
        self.to = (pose, gripper);
        self.start = now;
        Ok(())
    }

    /// The stream's whole state as 17 numbers (segment start pose, gripper, target pose,
    /// gripper, start time), for snapshots; [`PoseInterpolator::from_state`] reads it back.
    pub fn state(&self) -> [f64; 17] {
        let mut out = [0.0; 17];
        let (a, ga) = &self.from;
        let (b, gb) = &self.to;
        out[..3].copy_from_slice(&a.pos);
        out[3..7].copy_from_slice(&a.quat);
        out[7] = *ga;
        out[8..11].copy_from_slice(&b.pos);
        out[11..15].copy_from_slice(&b.quat);
        out[15] = *gb;
        out[16] = self.start;
        out
    }

    /// The stream of [`PoseInterpolator::state`] with segments of `duration` seconds. Errors
    /// as [`PoseInterpolator::new`].
    pub fn from_state(state: &[f64; 17], duration: f64) -> Result<PoseInterpolator> {
        let pose = |s: &[f64]| Pose::new([s[0], s[1], s[2]], [s[3], s[4], s[5], s[6]]);
        let mut p = PoseInterpolator::new(pose(&state[8..15]), state[15], duration)?;
        p.from = (pose(&state[..7]), state[7]);
        p.from.0.rotation()?;
        check_finite("gripper target", &[state[7]])?;
        p.start = state[16];
        Ok(p)
    }

    /// The stream at time `t` (s): the segment's start before it began, the target after it
    /// ended, and in between position and gripper linear in time and the orientation by slerp
    /// (the shorter way). Errors with [`ControlError::NonFinite`] for a NaN time.
    pub fn sample(&self, t: f64) -> Result<(Pose, f64)> {
        check_finite("interpolation time", &[t])?;
        let s = ((t - self.start) / self.duration).clamp(0.0, 1.0);
        if s >= 1.0 {
            return Ok(self.to);
        }
        let (a, ga) = &self.from;
        let (b, gb) = &self.to;
        let pa = a.position()?;
        let pb = b.position()?;
        let p = pa + (pb - pa) * s;
        let r = a.rotation()?.slerp(&b.rotation()?, s);
        Ok((
            Pose {
                pos: p.into(),
                quat: [r.w, r.i, r.j, r.k],
            },
            ga + (gb - ga) * s,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Pose, b: &Pose) -> bool {
        let e = super::super::pose::pose_error(a, b).unwrap();
        e.norm() < 1e-9
    }

    #[test]
    fn segments_run_from_the_current_sample_to_the_target_in_one_period() {
        let a = Pose::new([0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]);
        let b = a.offset([0.1, -0.2, 0.0], [0.0, 0.0, 0.8]).unwrap();
        let mut s = PoseInterpolator::new(a, 0.0, 0.1).unwrap();
        // Before any segment: holds the start.
        assert!(close(&s.sample(5.0).unwrap().0, &a));
        s.retarget(1.0, b, 0.04).unwrap();
        assert!(close(&s.sample(1.0).unwrap().0, &a));
        assert!(close(&s.sample(1.1).unwrap().0, &b));
        assert!(close(&s.sample(7.0).unwrap().0, &b));
        let (mid, g) = s.sample(1.05).unwrap();
        assert!((g - 0.02).abs() < 1e-12);
        let want = a.offset([0.05, -0.1, 0.0], [0.0, 0.0, 0.4]).unwrap();
        assert!(close(&mid, &want), "{mid:?}");
        // A new target mid-segment starts from where the stream is, without a jump.
        let c = a.offset([0.0, 0.0, 0.1], [0.0; 3]).unwrap();
        s.retarget(1.05, c, 0.0).unwrap();
        assert!(close(&s.sample(1.05).unwrap().0, &mid));
        assert!(close(&s.sample(1.15).unwrap().0, &c));
        // Its state round-trips.
        let back = PoseInterpolator::from_state(&s.state(), 0.1).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn bad_periods_and_targets_are_named() {
        let a = Pose::new([0.0; 3], [1.0, 0.0, 0.0, 0.0]);
        let e = PoseInterpolator::new(a, 0.0, 0.0).unwrap_err();
        assert!(e.to_string().contains("duration"), "{e}");
        let mut s = PoseInterpolator::new(a, 0.0, 0.1).unwrap();
        assert!(s.retarget(0.0, a, f64::NAN).is_err());
        let bad = Pose::new([0.0; 3], [0.0; 4]);
        assert!(s.retarget(0.0, bad, 0.0).is_err());
        assert!(s.sample(f64::NAN).is_err());
    }
}
