//! The safe MuJoCo 2.2.2 wrapper: the model describes, the data moves.
//!
//! - [`Model`] (`mjModel`): loaded from MJCF ([`Model::from_xml_path`], [`Model::from_xml_str`])
//!   or MJB ([`Model::from_binary`]); read-only, `Send + Sync`, shared as `Arc<Model>`.
//! - [`Data`] (`mjData`): one simulation, `Send`; [`Data::step`], [`Data::forward`],
//!   [`Data::reset`], state views and checked setters, poses, Jacobians, mass matrix, contacts,
//!   ray casts, [`State`] snapshots.
//! - Typed ids ([`BodyId`], [`JointId`], [`SiteId`], ...) looked up by name once, tied to the
//!   model they came from.
//!
//! Errors never exit the process: every MuJoCo call that can raise `mju_error` runs inside the
//! C shim of `mujoco-sys` (thread-local error hook + `setjmp`/`longjmp`, the scheme of MuJoCo's
//! Python bindings) and becomes [`Error::Mujoco`]. Warnings are collected per simulation
//! ([`Data::warnings`], [`Model::warnings`]) instead of being written to `MUJOCO_LOG.TXT`, and
//! the physics warnings that change a trajectory come back from the step as [`StepError`].
//!
//! Do not install `mjcb_*` callbacks written in Rust: a `longjmp` out of a guarded call must
//! not cross Rust frames.
//!
//! ```
//! use std::sync::Arc;
//! use olx_core::mj::{Data, Model};
//!
//! let xml = r#"<mujoco><worldbody><body name="ball" pos="0 0 1">
//!   <freejoint/><geom type="sphere" size="0.1"/></body></worldbody></mujoco>"#;
//! let model = Arc::new(Model::from_xml_str(xml, None)?);
//! let ball = model.body("ball")?;
//! let mut data = Data::new(&model)?;
//! for _ in 0..100 {
//!     data.step()?;
//! }
//! assert!(data.body_xpos(ball)?[2] < 1.0); // it fell
//! # Ok::<(), olx_core::mj::Error>(())
//! ```

mod contact;
mod data;
mod error;
mod ffi;
pub mod ids;
mod kinematics;
mod model;
mod state;

pub use contact::Contact;
pub use data::{Data, KeySelector};
pub use error::{Error, ObjKind, Result, StepError, Warning};
pub use ffi::REQUIRED_VERSION;
pub use ids::{ActuatorId, BodyId, CameraId, GeomId, JointId, KeyId, ObjectId, SensorId, SiteId};
pub use kinematics::{Jacobian, RayFilter, RayHit};
pub use model::{JointType, Model};
pub use state::State;

/// The raw bindings, for code that needs a MuJoCo function the wrapper lacks (and for the
/// step benchmark's raw baseline). Everything there is `unsafe`.
pub use mujoco_sys as sys;

/// Version of the MuJoCo library loaded at run time (`mj_version()`, 222 for 2.2.2).
pub fn mj_version() -> i32 {
    // SAFETY: mj_version only returns a constant.
    unsafe { sys::mj_version() }
}

/// Checks that the loaded library is MuJoCo 2.2.2 and installs olx's process-wide MuJoCo
/// warning and error handlers. Loading a model does this too; call it first if you use
/// [`sys`] directly. Errors with [`Error::VersionMismatch`].
pub fn init() -> Result<()> {
    ffi::init()
}
