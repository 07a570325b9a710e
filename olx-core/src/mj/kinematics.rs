//! Poses, Jacobians, the mass matrix and ray casts of a [`Data`], from its last forward or step.
//!
//! Frames: everything is in the world frame; rotation matrices are 3×3 row-major (the columns
//! are the object's axes in world coordinates); quaternions are w-x-y-z; lengths in meters.

use mujoco_sys as sys;

use super::data::{check_finite, Data};
use super::error::{Error, Result};
use super::ffi::view;
use super::ids::{BodyId, GeomId, ObjectId, SiteId};

/// A 3×nv point Jacobian pair, both row-major: `pos` maps qvel to the point's linear velocity
/// (m/s), `rot` to the frame's angular velocity (rad/s), in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Jacobian {
    /// Translational Jacobian, 3 × nv row-major.
    pub pos: Vec<f64>,
    /// Rotational Jacobian, 3 × nv row-major.
    pub rot: Vec<f64>,
}

/// Which geoms a ray may hit (see [`Data::ray`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayFilter {
    /// Geom groups 0..5 that count; `None` means all groups.
    pub geom_groups: Option<[bool; 6]>,
    /// Whether geoms of static bodies (attached to the world) count.
    pub include_static: bool,
    /// A body whose geoms the ray ignores (e.g. the camera's own body).
    pub exclude_body: Option<BodyId>,
}

impl Default for RayFilter {
    fn default() -> Self {
        RayFilter {
            geom_groups: None,
            include_static: true,
            exclude_body: None,
        }
    }
}

/// The nearest geom a ray hits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance along the ray in units of the direction vector's length (m for a unit vector).
    pub distance: f64,
    /// The geom that was hit.
    pub geom: GeomId,
}

impl Data {
    /// Reads row `index` of a data array with `W` values per row and `n` rows.
    fn data_row<const W: usize>(&self, ptr: *const f64, n: usize, index: usize) -> [f64; W] {
        // SAFETY: callers pass an array with n*W values and an index checked against n.
        let all = unsafe { view(ptr, n * W) };
        let mut out = [0.0; W];
        out.copy_from_slice(&all[index * W..index * W + W]);
        out
    }

    /// Position of a body's frame (m, world). Errors with [`Error::ForeignId`].
    pub fn body_xpos(&self, body: BodyId) -> Result<[f64; 3]> {
        let b = self.model().check(body)?;
        Ok(self.data_row(self.raw().xpos, self.model().nbody(), b))
    }

    /// Orientation of a body's frame (w-x-y-z). Errors with [`Error::ForeignId`].
    pub fn body_xquat(&self, body: BodyId) -> Result<[f64; 4]> {
        let b = self.model().check(body)?;
        Ok(self.data_row(self.raw().xquat, self.model().nbody(), b))
    }

    /// Orientation of a body's frame (3×3 row-major). Errors with [`Error::ForeignId`].
    pub fn body_xmat(&self, body: BodyId) -> Result<[f64; 9]> {
        let b = self.model().check(body)?;
        Ok(self.data_row(self.raw().xmat, self.model().nbody(), b))
    }

    /// Position of a body's center of mass (m, world). Errors with [`Error::ForeignId`].
    pub fn body_xipos(&self, body: BodyId) -> Result<[f64; 3]> {
        let b = self.model().check(body)?;
        Ok(self.data_row(self.raw().xipos, self.model().nbody(), b))
    }

    /// Position of a site (m, world). Errors with [`Error::ForeignId`].
    pub fn site_xpos(&self, site: SiteId) -> Result<[f64; 3]> {
        let s = self.model().check(site)?;
        Ok(self.data_row(self.raw().site_xpos, self.model().nsite(), s))
    }

    /// Orientation of a site (3×3 row-major). Errors with [`Error::ForeignId`].
    pub fn site_xmat(&self, site: SiteId) -> Result<[f64; 9]> {
        let s = self.model().check(site)?;
        Ok(self.data_row(self.raw().site_xmat, self.model().nsite(), s))
    }

    /// Orientation of a site as a unit quaternion (w-x-y-z). Errors with [`Error::ForeignId`].
    pub fn site_xquat(&self, site: SiteId) -> Result<[f64; 4]> {
        let mat = self.site_xmat(site)?;
        let mut quat = [0.0; 4];
        // SAFETY: both arrays have the sizes mju_mat2Quat expects.
        unsafe { sys::mju_mat2Quat(quat.as_mut_ptr(), mat.as_ptr()) };
        Ok(quat)
    }

    /// Position of a geom (m, world). Errors with [`Error::ForeignId`].
    pub fn geom_xpos(&self, geom: GeomId) -> Result<[f64; 3]> {
        let g = self.model().check(geom)?;
        Ok(self.data_row(self.raw().geom_xpos, self.model().ngeom(), g))
    }

    /// Orientation of a geom (3×3 row-major). Errors with [`Error::ForeignId`].
    pub fn geom_xmat(&self, geom: GeomId) -> Result<[f64; 9]> {
        let g = self.model().check(geom)?;
        Ok(self.data_row(self.raw().geom_xmat, self.model().ngeom(), g))
    }

    /// Checks Jacobian output lengths (3 × nv each).
    fn check_jac_lengths(&self, jacp: &[f64], jacr: &[f64]) -> Result<()> {
        let n = 3 * self.model().nv();
        for (what, got) in [
            ("translational Jacobian", jacp.len()),
            ("rotational Jacobian", jacr.len()),
        ] {
            if got != n {
                return Err(Error::LengthMismatch {
                    what: what.to_string(),
                    expected: n,
                    got,
                });
            }
        }
        Ok(())
    }

    /// Jacobian of a site (`mj_jacSite`) into caller buffers of 3 × nv each (row-major).
    ///
    /// Needs current kinematics (after forward or a step). Errors: [`Error::ForeignId`],
    /// [`Error::LengthMismatch`], [`Error::NeedsReset`].
    pub fn jac_site_into(&self, site: SiteId, jacp: &mut [f64], jacr: &mut [f64]) -> Result<()> {
        self.usable()?;
        let s = self.model().check(site)?;
        self.check_jac_lengths(jacp, jacr)?;
        // SAFETY: s < nsite (MuJoCo does not check), both buffers hold 3*nv values.
        unsafe {
            sys::mj_jacSite(
                self.model().as_raw(),
                self.as_raw(),
                jacp.as_mut_ptr(),
                jacr.as_mut_ptr(),
                s as i32,
            )
        };
        Ok(())
    }

    /// Jacobian of a site, allocated. Errors as [`Data::jac_site_into`].
    pub fn jac_site(&self, site: SiteId) -> Result<Jacobian> {
        let n = 3 * self.model().nv();
        let mut jac = Jacobian {
            pos: vec![0.0; n],
            rot: vec![0.0; n],
        };
        self.jac_site_into(site, &mut jac.pos, &mut jac.rot)?;
        Ok(jac)
    }

    /// Jacobian of a body's frame origin (`mj_jacBody`) into caller buffers of 3 × nv each.
    /// Errors as [`Data::jac_site_into`].
    pub fn jac_body_into(&self, body: BodyId, jacp: &mut [f64], jacr: &mut [f64]) -> Result<()> {
        self.usable()?;
        let b = self.model().check(body)?;
        self.check_jac_lengths(jacp, jacr)?;
        // SAFETY: b < nbody (MuJoCo does not check), both buffers hold 3*nv values.
        unsafe {
            sys::mj_jacBody(
                self.model().as_raw(),
                self.as_raw(),
                jacp.as_mut_ptr(),
                jacr.as_mut_ptr(),
                b as i32,
            )
        };
        Ok(())
    }

    /// Jacobian of a body's frame origin, allocated. Errors as [`Data::jac_site_into`].
    pub fn jac_body(&self, body: BodyId) -> Result<Jacobian> {
        let n = 3 * self.model().nv();
        let mut jac = Jacobian {
            pos: vec![0.0; n],
            rot: vec![0.0; n],
        };
        self.jac_body_into(body, &mut jac.pos, &mut jac.rot)?;
        Ok(jac)
    }

    /// The joint-space mass matrix M(q), nv × nv row-major (`mj_fullM`), into `out`.
    ///
    /// Needs a forward or step since the last change of qpos. Errors:
    /// [`Error::LengthMismatch`] unless `out.len() == nv*nv`, [`Error::NeedsReset`].
    pub fn mass_matrix_into(&self, out: &mut [f64]) -> Result<()> {
        self.usable()?;
        let nv = self.model().nv();
        if out.len() != nv * nv {
            return Err(Error::LengthMismatch {
                what: "mass matrix".to_string(),
                expected: nv * nv,
                got: out.len(),
            });
        }
        // SAFETY: out holds nv*nv values and d->qM holds nM values of this model.
        unsafe { sys::mj_fullM(self.model().as_raw(), out.as_mut_ptr(), self.raw().qM) };
        Ok(())
    }

    /// The joint-space mass matrix M(q), nv × nv row-major, allocated. Errors as
    /// [`Data::mass_matrix_into`].
    pub fn mass_matrix(&self) -> Result<Vec<f64>> {
        let nv = self.model().nv();
        let mut out = vec![0.0; nv * nv];
        self.mass_matrix_into(&mut out)?;
        Ok(out)
    }

    /// Solves `M x = y` for each of the `y.len() / nv` right-hand sides stored one after the
    /// other in `y` (`mj_solveM`, using the factorization from the last forward or step).
    ///
    /// Errors: [`Error::LengthMismatch`] unless `x.len() == y.len()` and both are a multiple of
    /// nv; [`Error::NonFinite`] for NaN/Inf in `y`; [`Error::NeedsReset`].
    pub fn solve_m_into(&self, x: &mut [f64], y: &[f64]) -> Result<()> {
        self.usable()?;
        let nv = self.model().nv();
        if x.len() != y.len() {
            return Err(Error::LengthMismatch {
                what: "solve_m solution buffer".to_string(),
                expected: y.len(),
                got: x.len(),
            });
        }
        let bad_multiple = if nv == 0 {
            !y.is_empty()
        } else {
            y.len() % nv != 0
        };
        if bad_multiple {
            return Err(Error::LengthMismatch {
                what: format!("solve_m right-hand sides (a multiple of nv = {nv})"),
                expected: if nv == 0 {
                    0
                } else {
                    y.len().div_ceil(nv) * nv
                },
                got: y.len(),
            });
        }
        check_finite("solve_m right-hand side", y)?;
        if y.is_empty() {
            return Ok(());
        }
        let n = (y.len() / nv) as i32;
        // SAFETY: x and y hold n*nv values; mj_solveM reads d->qLD/qLDiagInv and writes only x,
        // so passing the data as mutable for the call does not alias any Rust borrow.
        unsafe {
            sys::mj_solveM(
                self.model().as_raw(),
                self.as_raw() as *mut sys::mjData,
                x.as_mut_ptr(),
                y.as_ptr(),
                n,
            )
        };
        Ok(())
    }

    /// Solves `M x = y` (see [`Data::solve_m_into`]), allocated.
    pub fn solve_m(&self, y: &[f64]) -> Result<Vec<f64>> {
        let mut x = vec![0.0; y.len()];
        self.solve_m_into(&mut x, y)?;
        Ok(x)
    }

    /// Casts a ray from `origin` along `direction` (world frame) and returns the nearest geom
    /// hit (`mj_ray`), or `None`. Needs current geom poses (after forward or a step).
    ///
    /// Errors: [`Error::NonFinite`] for NaN/Inf inputs, [`Error::InvalidArgument`] for a zero
    /// direction, [`Error::ForeignId`] for an excluded body of another model,
    /// [`Error::NeedsReset`].
    pub fn ray(
        &self,
        origin: [f64; 3],
        direction: [f64; 3],
        filter: &RayFilter,
    ) -> Result<Option<RayHit>> {
        self.usable()?;
        check_finite("ray origin", &origin)?;
        check_finite("ray direction", &direction)?;
        if direction.iter().all(|&v| v == 0.0) {
            return Err(Error::InvalidArgument(
                "ray direction is the zero vector".to_string(),
            ));
        }
        let exclude = match filter.exclude_body {
            Some(body) => self.model().check(body)? as i32,
            None => -1,
        };
        let groups = filter.geom_groups.map(|g| g.map(u8::from));
        let groups_ptr = groups.as_ref().map_or(std::ptr::null(), |g| g.as_ptr());
        let mut geom = -1;
        // SAFETY: origin/direction hold 3 values, the group filter (if any) 6 (mjNGROUP), and
        // `exclude` is -1 or a valid body.
        let distance = unsafe {
            sys::mj_ray(
                self.model().as_raw(),
                self.as_raw(),
                origin.as_ptr(),
                direction.as_ptr(),
                groups_ptr,
                u8::from(filter.include_static),
                exclude,
                &mut geom,
            )
        };
        if geom < 0 || distance < 0.0 {
            return Ok(None);
        }
        Ok(Some(RayHit {
            distance,
            geom: GeomId::from_parts(geom as usize, self.model().uid()),
        }))
    }
}
