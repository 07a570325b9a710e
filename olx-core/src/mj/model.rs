//! `Model`: a compiled MuJoCo model (`mjModel`), loaded from MJCF or MJB, read-only afterwards.

use std::ffi::{c_char, c_int};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU64, Ordering};

use mujoco_sys as sys;

use super::error::{Error, Result};
use super::ffi::{self, c_string, view, Vfs, MSG_LEN, STATUS_ERROR};
use super::ids::{ActuatorId, BodyId, CameraId, JointId};

/// Source of the unique model numbers that typed ids carry.
static NEXT_MODEL_UID: AtomicU64 = AtomicU64::new(1);

/// A joint's type (`mjtJoint`), which fixes its widths in qpos and qvel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointType {
    /// Free joint: 7 qpos (position, quaternion w-x-y-z), 6 dof.
    Free,
    /// Ball joint: 4 qpos (quaternion), 3 dof.
    Ball,
    /// Slide joint: 1 qpos (m), 1 dof.
    Slide,
    /// Hinge joint: 1 qpos (rad), 1 dof.
    Hinge,
}

impl JointType {
    /// Number of qpos entries of this joint type.
    pub fn nq(self) -> usize {
        match self {
            JointType::Free => 7,
            JointType::Ball => 4,
            JointType::Slide | JointType::Hinge => 1,
        }
    }

    /// Number of dofs (qvel entries) of this joint type.
    pub fn nv(self) -> usize {
        match self {
            JointType::Free => 6,
            JointType::Ball => 3,
            JointType::Slide | JointType::Hinge => 1,
        }
    }
}

/// A compiled MuJoCo 2.2.2 model.
///
/// Read-only after loading, `Send + Sync`; share it between simulations as `Arc<Model>` and make
/// one [`crate::mj::Data`] per simulation. Each load mints a unique number ([`Model::uid`]) that
/// typed ids carry, so ids cannot be mixed up between models.
pub struct Model {
    ptr: NonNull<sys::mjModel>,
    uid: u64,
    origin: String,
    warnings: Vec<String>,
}

// SAFETY: the mjModel is owned by this value and never mutated after loading (every method takes
// &self and MuJoCo's top-level API treats mjModel as const, see MuJoCo's multi-threading notes),
// so it may move between threads and be read from several at once.
unsafe impl Send for Model {}
// SAFETY: see above; shared access is read-only.
unsafe impl Sync for Model {}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("uid", &self.uid)
            .field("origin", &self.origin)
            .field("nq", &self.nq())
            .field("nv", &self.nv())
            .field("nu", &self.nu())
            .field("nbody", &self.nbody())
            .finish()
    }
}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: the pointer came from mj_loadXML/mj_loadModel and is freed exactly once.
        unsafe { sys::mj_deleteModel(self.ptr.as_ptr()) }
    }
}

impl Model {
    /// Loads and compiles an MJCF file. Relative asset paths resolve against the file's
    /// directory, as in MuJoCo.
    ///
    /// Errors: [`Error::Load`] with MuJoCo's message and the path (malformed XML, missing file,
    /// schema violations, ...); [`Error::VersionMismatch`] when the library is not 2.2.2.
    pub fn from_xml_path(path: impl AsRef<Path>) -> Result<Model> {
        ffi::init()?;
        let path = path.as_ref();
        let origin = path.display().to_string();
        let c_path = path_c_string(path)?;
        Self::load_xml(&c_path, None, origin)
    }

    /// Compiles an MJCF document held in memory, through MuJoCo's VFS.
    ///
    /// With `asset_dir`, the document is treated as if it were a file in that directory: relative
    /// mesh, texture, height-field, skin and `<include>` paths (and `meshdir`/`texturedir`)
    /// resolve against `asset_dir` and are read from disk by MuJoCo. Nothing is written to disk.
    /// Without it, relative paths resolve against the current directory.
    ///
    /// Errors: [`Error::Load`] with MuJoCo's message; [`Error::InvalidArgument`] for an XML string
    /// or path with a NUL byte.
    pub fn from_xml_str(xml: &str, asset_dir: Option<&Path>) -> Result<Model> {
        ffi::init()?;
        if xml.contains('\0') {
            return Err(Error::InvalidArgument(
                "the MJCF string contains a NUL byte".into(),
            ));
        }
        let serial = NEXT_MODEL_UID.load(Ordering::Relaxed);
        // A unique name so that it cannot shadow an asset the document names.
        let file_name = format!("olx-inline-model-{serial}.xml");
        let mut vfs = Vfs::new();
        vfs.add(&file_name, xml.as_bytes())?;
        // MuJoCo finds the document in the VFS by its stripped name and takes the model
        // directory (for relative asset paths) from the directory part of this name.
        let (load_name, origin) = match asset_dir {
            Some(dir) => {
                let full = dir.join(&file_name);
                (
                    path_c_string(&full)?,
                    format!("an MJCF string (assets in {})", dir.display()),
                )
            }
            None => (
                c_string("file name", &file_name)?,
                "an MJCF string".to_string(),
            ),
        };
        Self::load_xml(&load_name, Some(&vfs), origin)
    }

    /// Loads a compiled binary model (MJB, as written by [`Model::to_binary`] or `mj_saveModel`).
    ///
    /// Errors with [`Error::Load`] carrying MuJoCo's reason (it reports MJB problems only as
    /// warnings, which the shim captures).
    pub fn from_binary(bytes: &[u8]) -> Result<Model> {
        ffi::init()?;
        let origin = format!("an MJB buffer of {} bytes", bytes.len());
        let serial = NEXT_MODEL_UID.load(Ordering::Relaxed);
        let file_name = format!("olx-inline-model-{serial}.mjb");
        let mut vfs = Vfs::new();
        vfs.add(&file_name, bytes)?;
        let c_name = c_string("file name", &file_name)?;
        let mut msg = [0 as c_char; MSG_LEN];
        let mut out: *mut sys::mjModel = std::ptr::null_mut();
        ffi::clear_thread_warnings();
        // SAFETY: the VFS and name are valid for the call; the shim catches mju_error.
        let status = unsafe {
            sys::olx_shim_load_model(
                c_name.as_ptr(),
                vfs.as_ptr(),
                &mut out,
                msg.as_mut_ptr(),
                MSG_LEN as c_int,
            )
        };
        let mut warnings = Vec::new();
        ffi::drain_thread_warnings(&mut warnings);
        if status & STATUS_ERROR != 0 {
            return Err(Error::Load {
                origin,
                message: ffi::message_from(&msg),
            });
        }
        match NonNull::new(out) {
            Some(ptr) => Ok(Self::wrap(ptr, origin, warnings)),
            None => {
                let message = if warnings.is_empty() {
                    "mj_loadModel returned no model and gave no reason".to_string()
                } else {
                    warnings.join("; ")
                };
                Err(Error::Load { origin, message })
            }
        }
    }

    /// Serializes the model as MJB bytes (`mj_saveModel`), loadable with [`Model::from_binary`].
    pub fn to_binary(&self) -> Vec<u8> {
        // SAFETY: the model is valid; the buffer has exactly mj_sizeModel bytes.
        unsafe {
            let size = sys::mj_sizeModel(self.as_raw()).max(0);
            let mut buf = vec![0u8; size as usize];
            sys::mj_saveModel(
                self.as_raw(),
                std::ptr::null(),
                buf.as_mut_ptr().cast(),
                size,
            );
            buf
        }
    }

    fn load_xml(name: &std::ffi::CStr, vfs: Option<&Vfs>, origin: String) -> Result<Model> {
        let mut err = vec![0 as c_char; MSG_LEN];
        ffi::clear_thread_warnings();
        let vfs_ptr = vfs.map_or(std::ptr::null(), Vfs::as_ptr);
        // SAFETY: name is NUL-terminated, the VFS (if any) outlives the call and the error
        // buffer has MSG_LEN bytes. mj_loadXML reports errors through the buffer and never calls
        // mju_error (it catches its own), so it is not wrapped in the setjmp guard, which must
        // not jump over its C++ frames.
        let ptr =
            unsafe { sys::mj_loadXML(name.as_ptr(), vfs_ptr, err.as_mut_ptr(), MSG_LEN as c_int) };
        let mut warnings = Vec::new();
        let message = ffi::message_from(&err);
        match NonNull::new(ptr) {
            Some(ptr) => {
                // A message on success is a compiler warning.
                if !message.is_empty() {
                    warnings.push(message);
                }
                ffi::drain_thread_warnings(&mut warnings);
                Ok(Self::wrap(ptr, origin, warnings))
            }
            None => {
                ffi::clear_thread_warnings();
                let message = if message.is_empty() {
                    "mj_loadXML failed without a message".to_string()
                } else {
                    message
                };
                Err(Error::Load { origin, message })
            }
        }
    }

    fn wrap(ptr: NonNull<sys::mjModel>, origin: String, warnings: Vec<String>) -> Model {
        let uid = NEXT_MODEL_UID.fetch_add(1, Ordering::Relaxed);
        Model {
            ptr,
            uid,
            origin,
            warnings,
        }
    }

    /// The raw model, for FFI calls (render module). Valid as long as `self`; do not mutate.
    pub fn as_raw(&self) -> *const sys::mjModel {
        self.ptr.as_ptr()
    }

    pub(crate) fn raw(&self) -> &sys::mjModel {
        // SAFETY: the pointer is valid for the model's lifetime and never mutated.
        unsafe { self.ptr.as_ref() }
    }

    /// Unique number of this loaded model (typed ids carry it).
    pub fn uid(&self) -> u64 {
        self.uid
    }

    /// Where the model came from (the path, or a description of the in-memory source).
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Compiler and loader warnings (empty for a clean model).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Number of generalized coordinates (length of qpos).
    pub fn nq(&self) -> usize {
        self.raw().nq as usize
    }
    /// Number of degrees of freedom (length of qvel).
    pub fn nv(&self) -> usize {
        self.raw().nv as usize
    }
    /// Number of actuators (length of ctrl).
    pub fn nu(&self) -> usize {
        self.raw().nu as usize
    }
    /// Number of activation states (length of act).
    pub fn na(&self) -> usize {
        self.raw().na as usize
    }
    /// Number of bodies, world included.
    pub fn nbody(&self) -> usize {
        self.raw().nbody as usize
    }
    /// Number of joints.
    pub fn njnt(&self) -> usize {
        self.raw().njnt as usize
    }
    /// Number of geoms.
    pub fn ngeom(&self) -> usize {
        self.raw().ngeom as usize
    }
    /// Number of sites.
    pub fn nsite(&self) -> usize {
        self.raw().nsite as usize
    }
    /// Number of cameras.
    pub fn ncam(&self) -> usize {
        self.raw().ncam as usize
    }
    /// Number of keyframes.
    pub fn nkey(&self) -> usize {
        self.raw().nkey as usize
    }
    /// Number of mocap bodies.
    pub fn nmocap(&self) -> usize {
        self.raw().nmocap as usize
    }
    /// Number of sensors.
    pub fn nsensor(&self) -> usize {
        self.raw().nsensor as usize
    }
    /// Total length of the sensor data vector.
    pub fn nsensordata(&self) -> usize {
        self.raw().nsensordata as usize
    }
    /// Contact capacity of each `Data` (`<size nconmax>`).
    pub fn nconmax(&self) -> usize {
        self.raw().nconmax as usize
    }
    /// Constraint-row capacity of each `Data` (`<size njmax>`).
    pub fn njmax(&self) -> usize {
        self.raw().njmax as usize
    }
    /// Physics time step (s).
    pub fn timestep(&self) -> f64 {
        self.raw().opt.timestep
    }
    /// Gravity vector (m/s², world frame).
    pub fn gravity(&self) -> [f64; 3] {
        self.raw().opt.gravity
    }
    /// `stat.extent`: the model's spatial extent (m), the unit of `znear`/`zfar`.
    pub fn extent(&self) -> f64 {
        self.raw().stat.extent
    }
    /// `vis.map.znear`: near clipping plane as a fraction of [`Model::extent`].
    pub fn znear(&self) -> f32 {
        self.raw().vis.map.znear
    }
    /// `vis.map.zfar`: far clipping plane as a fraction of [`Model::extent`].
    pub fn zfar(&self) -> f32 {
        self.raw().vis.map.zfar
    }
    /// Offscreen framebuffer width (pixels, `<visual><global offwidth>`).
    pub fn offwidth(&self) -> usize {
        self.raw().vis.global.offwidth.max(0) as usize
    }
    /// Offscreen framebuffer height (pixels, `<visual><global offheight>`).
    pub fn offheight(&self) -> usize {
        self.raw().vis.global.offheight.max(0) as usize
    }

    /// Reads element `index` of a model array of `n` rows of `width` values.
    fn row<const W: usize>(&self, ptr: *const f64, n: usize, index: usize) -> [f64; W] {
        // SAFETY: model arrays hold n*W values; callers pass an index checked against n.
        let all = unsafe { view(ptr, n * W) };
        let mut out = [0.0; W];
        out.copy_from_slice(&all[index * W..index * W + W]);
        out
    }

    /// Reads integer element `index` of a model array of `n` values.
    fn int_at(&self, ptr: *const c_int, n: usize, index: usize) -> i32 {
        // SAFETY: model arrays hold n values; callers pass an index checked against n.
        unsafe { view(ptr, n)[index] }
    }

    /// Type of a joint. Errors with [`Error::ForeignId`] for an id of another model.
    pub fn joint_type(&self, joint: JointId) -> Result<JointType> {
        let j = self.check(joint)?;
        Ok(
            match self.int_at(self.raw().jnt_type, self.njnt(), j) as u32 {
                sys::mjtJoint__mjJNT_FREE => JointType::Free,
                sys::mjtJoint__mjJNT_BALL => JointType::Ball,
                sys::mjtJoint__mjJNT_SLIDE => JointType::Slide,
                _ => JointType::Hinge,
            },
        )
    }

    /// First qpos index of a joint (`jnt_qposadr`). Errors as [`Model::joint_type`].
    pub fn joint_qposadr(&self, joint: JointId) -> Result<usize> {
        let j = self.check(joint)?;
        Ok(self.int_at(self.raw().jnt_qposadr, self.njnt(), j) as usize)
    }

    /// First dof (qvel) index of a joint (`jnt_dofadr`). Errors as [`Model::joint_type`].
    pub fn joint_dofadr(&self, joint: JointId) -> Result<usize> {
        let j = self.check(joint)?;
        Ok(self.int_at(self.raw().jnt_dofadr, self.njnt(), j) as usize)
    }

    /// Joint limits `[lo, hi]` (rad or m), or `None` when the joint is not limited.
    /// Errors as [`Model::joint_type`].
    pub fn joint_range(&self, joint: JointId) -> Result<Option<[f64; 2]>> {
        let j = self.check(joint)?;
        // SAFETY: jnt_limited holds njnt bytes; j < njnt.
        let limited = unsafe { view(self.raw().jnt_limited, self.njnt())[j] } != 0;
        Ok(limited.then(|| self.row::<2>(self.raw().jnt_range, self.njnt(), j)))
    }

    /// Body a joint belongs to. Errors as [`Model::joint_type`].
    pub fn joint_body(&self, joint: JointId) -> Result<BodyId> {
        let j = self.check(joint)?;
        self.id_at(self.int_at(self.raw().jnt_bodyid, self.njnt(), j) as usize)
    }

    /// Control range `[lo, hi]` of an actuator, or `None` when its control is not limited.
    /// Errors with [`Error::ForeignId`] for an id of another model.
    pub fn actuator_ctrlrange(&self, actuator: ActuatorId) -> Result<Option<[f64; 2]>> {
        let a = self.check(actuator)?;
        // SAFETY: actuator_ctrllimited holds nu bytes; a < nu.
        let limited = unsafe { view(self.raw().actuator_ctrllimited, self.nu())[a] } != 0;
        Ok(limited.then(|| self.row::<2>(self.raw().actuator_ctrlrange, self.nu(), a)))
    }

    /// Bias parameters of an actuator (`biasprm`, 10 values; for a position servo written as
    /// `biastype="affine" biasprm="0 -kp -kv"`, `-kv` is the third). Errors with
    /// [`Error::ForeignId`] for an id of another model.
    pub fn actuator_biasprm(&self, actuator: ActuatorId) -> Result<[f64; 10]> {
        let a = self.check(actuator)?;
        Ok(self.row::<10>(self.raw().actuator_biasprm, self.nu(), a))
    }

    /// Mass of a body (kg). Errors with [`Error::ForeignId`] for an id of another model.
    pub fn body_mass(&self, body: BodyId) -> Result<f64> {
        let b = self.check(body)?;
        Ok(self.row::<1>(self.raw().body_mass, self.nbody(), b)[0])
    }

    /// Index of a body among the mocap bodies (into `mocap_pos`/`mocap_quat` rows), or `None`
    /// when the body is not a mocap body. Errors as [`Model::body_mass`].
    pub fn body_mocap_index(&self, body: BodyId) -> Result<Option<usize>> {
        let b = self.check(body)?;
        let id = self.int_at(self.raw().body_mocapid, self.nbody(), b);
        Ok((id >= 0).then_some(id as usize))
    }

    /// Vertical field of view of a camera (degrees). Errors with [`Error::ForeignId`] for an id
    /// of another model.
    pub fn camera_fovy(&self, camera: CameraId) -> Result<f64> {
        let c = self.check(camera)?;
        Ok(self.row::<1>(self.raw().cam_fovy, self.ncam(), c)[0])
    }
}

/// Converts a path to a C string (UTF-8 only, no NUL bytes).
fn path_c_string(path: &Path) -> Result<std::ffi::CString> {
    let s = path
        .to_str()
        .ok_or_else(|| Error::InvalidArgument(format!("path {} is not UTF-8", path.display())))?;
    c_string("path", s)
}
