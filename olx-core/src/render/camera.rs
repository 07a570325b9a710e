//! Which viewpoint a frame is rendered from.

use crate::mj::{CameraId, Model};

use super::error::RenderError;

/// A free (orbiting) camera, as in MuJoCo's `mjCAMERA_FREE`: it looks at `lookat` from
/// `distance` away, turned by `azimuth` about the world z axis and tilted by `elevation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeCamera {
    /// Point looked at (world frame, meters).
    pub lookat: [f64; 3],
    /// Distance from the camera to `lookat` (meters, > 0).
    pub distance: f64,
    /// Azimuth (degrees) about the world z axis; 90 looks along +y.
    pub azimuth: f64,
    /// Elevation (degrees); negative looks down.
    pub elevation: f64,
}

impl Default for FreeCamera {
    /// Looks at the origin from 2 m, azimuth 90°, elevation −30°.
    fn default() -> Self {
        FreeCamera {
            lookat: [0.0; 3],
            distance: 2.0,
            azimuth: 90.0,
            elevation: -30.0,
        }
    }
}

impl FreeCamera {
    /// A view of the whole model: looks at the model's centre (`stat.center`) from 1.5 times
    /// its extent, azimuth 90°, elevation −30°.
    pub fn overview(model: &Model) -> FreeCamera {
        // SAFETY: reads two plain fields of a live, never-mutated mjModel.
        let center = unsafe { (*model.as_raw()).stat.center };
        FreeCamera {
            lookat: center,
            distance: 1.5 * model.extent(),
            azimuth: 90.0,
            elevation: -30.0,
        }
    }

    /// Checks that every field is finite and `distance > 0`.
    pub fn validate(&self) -> Result<(), RenderError> {
        const LOOKAT: [&str; 3] = ["lookat[0]", "lookat[1]", "lookat[2]"];
        for (i, &v) in self.lookat.iter().enumerate() {
            if !v.is_finite() {
                return Err(RenderError::InvalidCamera {
                    field: LOOKAT[i],
                    value: v,
                });
            }
        }
        if !(self.distance.is_finite() && self.distance > 0.0) {
            return Err(RenderError::InvalidCamera {
                field: "distance",
                value: self.distance,
            });
        }
        for (field, v) in [("azimuth", self.azimuth), ("elevation", self.elevation)] {
            if !v.is_finite() {
                return Err(RenderError::InvalidCamera { field, value: v });
            }
        }
        Ok(())
    }
}

/// The viewpoint of a rendered frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Camera {
    /// A camera defined in the MJCF (`<camera>`), moving with its body.
    Fixed(CameraId),
    /// A free camera given by its parameters.
    Free(FreeCamera),
}

impl From<CameraId> for Camera {
    fn from(id: CameraId) -> Self {
        Camera::Fixed(id)
    }
}

impl From<FreeCamera> for Camera {
    fn from(c: FreeCamera) -> Self {
        Camera::Free(c)
    }
}
