//! The 6-D rotation representation of FurnitureBench's policies (pytorch3d's
//! `matrix_to_rotation_6d`): the first two *rows* of the rotation matrix, and back by
//! Gram–Schmidt (`rotation_6d_to_matrix`).

use olx_core::control::nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The first two rows of `r`'s rotation matrix, row-major (6 values).
pub fn to_rot6d(r: &UnitQuaternion<f64>) -> [f64; 6] {
    let m = r.to_rotation_matrix();
    let m = m.matrix();
    [
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
    ]
}

/// The rotation whose first two rows are `v` after Gram–Schmidt: row 0 = v[0..3] normalized,
/// row 1 = v[3..6] minus its row-0 component, normalized, row 2 = row 0 × row 1. Errors with a
/// message quoting `v` when a row vanishes or the two are parallel (no rotation is defined).
pub fn from_rot6d(v: &[f64]) -> Result<UnitQuaternion<f64>, String> {
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        return Err(format!("rot6d {v:?} is not 6 finite values"));
    }
    let a1 = Vector3::new(v[0], v[1], v[2]);
    let a2 = Vector3::new(v[3], v[4], v[5]);
    let n1 = a1.norm();
    if n1 < 1e-9 {
        return Err(format!("rot6d {v:?}: the first row vanishes"));
    }
    let b1 = a1 / n1;
    let a2p = a2 - b1 * b1.dot(&a2);
    let n2 = a2p.norm();
    if n2 < 1e-9 * a2.norm().max(1.0) {
        return Err(format!(
            "rot6d {v:?}: the rows are parallel or the second vanishes"
        ));
    }
    let b2 = a2p / n2;
    let b3 = b1.cross(&b2);
    let m = Matrix3::from_rows(&[b1.transpose(), b2.transpose(), b3.transpose()]);
    Ok(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(m),
    ))
}

/// The identity rotation in 6-D.
pub const IDENTITY: [f64; 6] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_degenerate_inputs() {
        let r = UnitQuaternion::from_euler_angles(0.3, -0.7, 2.0);
        let back = from_rot6d(&to_rot6d(&r)).unwrap();
        assert!(r.angle_to(&back) < 1e-12);
        assert!(from_rot6d(&IDENTITY).unwrap().angle() < 1e-12);
        // Unnormalized, non-orthogonal rows still define a rotation.
        let v = [2.0, 0.0, 0.0, 0.3, 5.0, 0.0];
        assert!(from_rot6d(&v).unwrap().angle() < 1e-12);
        assert!(from_rot6d(&[0.0; 6]).is_err());
        assert!(from_rot6d(&[1.0, 0.0, 0.0, 2.0, 0.0, 0.0]).is_err());
        assert!(from_rot6d(&[f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0]).is_err());
    }
}
