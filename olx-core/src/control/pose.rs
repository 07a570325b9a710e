//! End-effector poses and the pose error the task-space controllers track.
//!
//! Frames and units: positions in meters in the world frame, orientations as unit quaternions
//! w-x-y-z (MuJoCo's order) mapping the end-effector frame to the world frame. A 6-vector
//! ("twist", "task error") is `[linear xyz, angular xyz]`, both in the world frame, the row
//! order of MuJoCo's site Jacobians (`jacp` over `jacr`).

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3, Vector6};

use super::error::{check_finite, Result};

/// A pose: position (m, world) and orientation (unit quaternion w-x-y-z, end effector → world).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// Position (m, world frame).
    pub pos: [f64; 3],
    /// Orientation as a quaternion w-x-y-z; normalized when used.
    pub quat: [f64; 4],
}

impl Pose {
    /// A pose from a position and a quaternion w-x-y-z.
    pub fn new(pos: [f64; 3], quat: [f64; 4]) -> Pose {
        Pose { pos, quat }
    }

    /// A pose from a position and a 3×3 row-major rotation matrix (MuJoCo's `xmat` layout).
    pub fn from_pos_mat(pos: [f64; 3], mat: &[f64; 9]) -> Pose {
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(mat));
        let q = UnitQuaternion::from_rotation_matrix(&rot);
        Pose {
            pos,
            quat: [q.w, q.i, q.j, q.k],
        }
    }

    /// The orientation as a unit quaternion (normalized). Errors with
    /// [`ControlError::NonFinite`](super::ControlError::NonFinite) for NaN/Inf values or a
    /// zero quaternion.
    pub fn rotation(&self) -> Result<UnitQuaternion<f64>> {
        check_finite("pose quaternion", &self.quat)?;
        let [w, x, y, z] = self.quat;
        let q = Quaternion::new(w, x, y, z);
        if q.norm() == 0.0 {
            return Err(super::ControlError::NonFinite {
                what: "pose quaternion norm".into(),
                index: 0,
                value: 0.0,
            });
        }
        Ok(UnitQuaternion::from_quaternion(q))
    }

    /// The position as a vector. Errors with
    /// [`ControlError::NonFinite`](super::ControlError::NonFinite) for NaN/Inf values.
    pub fn position(&self) -> Result<Vector3<f64>> {
        check_finite("pose position", &self.pos)?;
        Ok(Vector3::from(self.pos))
    }

    /// This pose displaced by `dpos` (m, world) and rotated by the rotation vector `drot`
    /// (rad, world frame, applied on the left: `R' = exp(drot) R`).
    pub fn offset(&self, dpos: [f64; 3], drot: [f64; 3]) -> Result<Pose> {
        let p = self.position()? + Vector3::from(dpos);
        check_finite("rotation offset", &drot)?;
        let r = UnitQuaternion::from_scaled_axis(Vector3::from(drot)) * self.rotation()?;
        Ok(Pose {
            pos: p.into(),
            quat: [r.w, r.i, r.j, r.k],
        })
    }
}

/// The error from `current` to `target` as `[p_t − p_c, θ]` (m, rad; world frame), where θ is
/// the rotation vector of `R_t R_cᵀ` (the world-frame rotation that takes the current
/// orientation to the target, angle in [0, π]). Errors on NaN/Inf or zero quaternions.
pub fn pose_error(current: &Pose, target: &Pose) -> Result<Vector6<f64>> {
    let dp = target.position()? - current.position()?;
    let dr = (target.rotation()? * current.rotation()?.inverse()).scaled_axis();
    Ok(Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_of_an_offset_pose_is_the_offset() {
        let a = Pose::new([0.1, -0.2, 0.3], [0.9, 0.1, -0.3, 0.2]);
        let b = a.offset([0.01, 0.02, -0.03], [0.1, -0.2, 0.05]).unwrap();
        let e = pose_error(&a, &b).unwrap();
        let want = [0.01, 0.02, -0.03, 0.1, -0.2, 0.05];
        for (got, want) in e.iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{e:?}");
        }
    }

    #[test]
    fn matrix_and_quaternion_agree() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.5, 1.2);
        let m = q.to_rotation_matrix();
        let mut rows = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                rows[i * 3 + j] = m[(i, j)];
            }
        }
        let p = Pose::from_pos_mat([0.0; 3], &rows);
        let e = pose_error(&p, &Pose::new([0.0; 3], [q.w, q.i, q.j, q.k])).unwrap();
        assert!(e.norm() < 1e-12, "{e:?}");
    }

    #[test]
    fn nan_and_zero_quaternions_are_errors() {
        let good = Pose::new([0.0; 3], [1.0, 0.0, 0.0, 0.0]);
        assert!(pose_error(&good, &Pose::new([f64::NAN, 0.0, 0.0], good.quat)).is_err());
        assert!(pose_error(&good, &Pose::new([0.0; 3], [0.0; 4])).is_err());
    }
}
