//! Errors of the MuJoCo layer: loading, MuJoCo's own `mju_error`, bad ids and bad input, and the
//! physics warnings that a step reports instead of resetting silently.

use std::fmt;

use mujoco_sys as sys;

/// Result alias of the MuJoCo layer.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// The kinds of named MuJoCo objects that have typed ids (see [`crate::mj::ids`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjKind {
    /// A body (`mjOBJ_BODY`).
    Body,
    /// A joint (`mjOBJ_JOINT`).
    Joint,
    /// A geom (`mjOBJ_GEOM`).
    Geom,
    /// A site (`mjOBJ_SITE`).
    Site,
    /// An actuator (`mjOBJ_ACTUATOR`).
    Actuator,
    /// A camera (`mjOBJ_CAMERA`).
    Camera,
    /// A sensor (`mjOBJ_SENSOR`).
    Sensor,
    /// A keyframe (`mjOBJ_KEY`).
    Key,
}

impl ObjKind {
    /// MuJoCo's `mjtObj` value of this kind, as the C API takes it.
    pub fn mjt_obj(self) -> i32 {
        (match self {
            ObjKind::Body => sys::mjtObj__mjOBJ_BODY,
            ObjKind::Joint => sys::mjtObj__mjOBJ_JOINT,
            ObjKind::Geom => sys::mjtObj__mjOBJ_GEOM,
            ObjKind::Site => sys::mjtObj__mjOBJ_SITE,
            ObjKind::Actuator => sys::mjtObj__mjOBJ_ACTUATOR,
            ObjKind::Camera => sys::mjtObj__mjOBJ_CAMERA,
            ObjKind::Sensor => sys::mjtObj__mjOBJ_SENSOR,
            ObjKind::Key => sys::mjtObj__mjOBJ_KEY,
        }) as i32
    }

    /// Lower-case name used in messages ("joint", "keyframe", ...).
    pub fn name(self) -> &'static str {
        match self {
            ObjKind::Body => "body",
            ObjKind::Joint => "joint",
            ObjKind::Geom => "geom",
            ObjKind::Site => "site",
            ObjKind::Actuator => "actuator",
            ObjKind::Camera => "camera",
            ObjKind::Sensor => "sensor",
            ObjKind::Key => "keyframe",
        }
    }
}

impl fmt::Display for ObjKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// MuJoCo's warning kinds (`mjtWarning`), counted per `mjData` in `d->warning[i].number`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Warning {
    /// `mjWARN_INERTIA`: mass matrix close to singular at a dof.
    Inertia,
    /// `mjWARN_CONTACTFULL`: more contacts than `nconmax`; the rest were dropped.
    ContactFull,
    /// `mjWARN_CNSTRFULL`: more constraint rows than `njmax`; the rest were dropped.
    ConstraintFull,
    /// `mjWARN_VGEOMFULL`: the visual scene ran out of geoms (rendering only).
    VisualGeomFull,
    /// `mjWARN_BADQPOS`: NaN/Inf/huge qpos; MuJoCo reset the simulation.
    BadQpos,
    /// `mjWARN_BADQVEL`: NaN/Inf/huge qvel; MuJoCo reset the simulation.
    BadQvel,
    /// `mjWARN_BADQACC`: NaN/Inf/huge qacc; MuJoCo reset the simulation.
    BadQacc,
    /// `mjWARN_BADCTRL`: NaN/Inf/huge ctrl; MuJoCo zeroed all controls for the step.
    BadCtrl,
}

impl Warning {
    /// All warnings in `mjtWarning` order (index = MuJoCo's value).
    pub const ALL: [Warning; 8] = [
        Warning::Inertia,
        Warning::ContactFull,
        Warning::ConstraintFull,
        Warning::VisualGeomFull,
        Warning::BadQpos,
        Warning::BadQvel,
        Warning::BadQacc,
        Warning::BadCtrl,
    ];

    /// MuJoCo's `mjtWarning` value (index into `d->warning`).
    pub fn index(self) -> usize {
        self as usize
    }

    /// MuJoCo's constant name, e.g. `"mjWARN_BADQACC"`.
    pub fn c_name(self) -> &'static str {
        match self {
            Warning::Inertia => "mjWARN_INERTIA",
            Warning::ContactFull => "mjWARN_CONTACTFULL",
            Warning::ConstraintFull => "mjWARN_CNSTRFULL",
            Warning::VisualGeomFull => "mjWARN_VGEOMFULL",
            Warning::BadQpos => "mjWARN_BADQPOS",
            Warning::BadQvel => "mjWARN_BADQVEL",
            Warning::BadQacc => "mjWARN_BADQACC",
            Warning::BadCtrl => "mjWARN_BADCTRL",
        }
    }

    /// Whether MuJoCo resets the simulation when it raises this warning during a step.
    pub fn resets_simulation(self) -> bool {
        matches!(self, Warning::BadQpos | Warning::BadQvel | Warning::BadQacc)
    }
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.c_name())
    }
}

/// What went wrong physically during a step (or `forward`), read from MuJoCo's warning counters.
///
/// The call itself completed: the `Data` stays usable (it is not poisoned), but the trajectory is
/// no longer what the caller asked for, so the episode should be flagged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// MuJoCo found NaN, Inf or huge values in qpos/qvel/qacc and **reset the simulation** to
    /// qpos0 (MuJoCo does this on its own and only counts it).
    #[error(
        "simulation unstable at t = {time} s: {warning} ({message}); MuJoCo reset the state to \
         the model's initial configuration"
    )]
    Unstable {
        /// `BadQpos`, `BadQvel` or `BadQacc`.
        warning: Warning,
        /// MuJoCo's `lastinfo`: the dof index where the bad value was found.
        info: i32,
        /// Simulation time (s) when the step started, before MuJoCo reset it.
        time: f64,
        /// MuJoCo's warning text.
        message: String,
    },
    /// Contacts (`ContactFull`, capacity `nconmax`) or constraint rows (`ConstraintFull`,
    /// capacity `njmax`) did not fit and were dropped for this step.
    #[error(
        "{warning} at t = {time} s: {message}; contacts or constraints were dropped (raise \
         <size nconmax=.. njmax=..>, now nconmax = {nconmax}, njmax = {njmax})"
    )]
    Overflow {
        /// `ContactFull` or `ConstraintFull`.
        warning: Warning,
        /// MuJoCo's `lastinfo` for the warning.
        info: i32,
        /// Simulation time (s) when the step started.
        time: f64,
        /// The model's contact capacity.
        nconmax: usize,
        /// The model's constraint-row capacity.
        njmax: usize,
        /// MuJoCo's warning text.
        message: String,
    },
    /// A control was NaN, Inf or huge; MuJoCo replaced **all** controls by 0 for this step.
    #[error("bad control at t = {time} s: {message}; MuJoCo zeroed all controls for this step")]
    BadControl {
        /// MuJoCo's `lastinfo`: the actuator index.
        info: i32,
        /// Simulation time (s) when the step started.
        time: f64,
        /// MuJoCo's warning text.
        message: String,
    },
}

/// Errors of the MuJoCo layer. Every variant carries the offending values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The MuJoCo library found at run time is not 2.2.2.
    #[error(
        "MuJoCo library version {found} does not match the 2.2.2 (222) headers olx was built \
         against; install Debian's libmujoco2.2.2"
    )]
    VersionMismatch {
        /// `mj_version()` of the loaded library.
        found: i32,
    },
    /// A model could not be loaded; `message` is MuJoCo's reason.
    #[error("cannot load MuJoCo model from {origin}: {message}")]
    Load {
        /// The file, or a description of the in-memory source.
        origin: String,
        /// MuJoCo's error message.
        message: String,
    },
    /// MuJoCo raised `mju_error` during the call (caught by the shim, the process goes on).
    #[error("MuJoCo error: {0}")]
    Mujoco(String),
    /// An earlier MuJoCo error left this `Data` inconsistent; call `reset()` first.
    #[error("this simulation needs reset() after an earlier MuJoCo error: {cause}")]
    NeedsReset {
        /// The earlier error's message.
        cause: String,
    },
    /// No object of this kind has this name.
    #[error("no {kind} named {name:?} in the model ({available})")]
    NotFound {
        /// What was looked up.
        kind: ObjKind,
        /// The name asked for.
        name: String,
        /// A short list of the names that do exist.
        available: String,
    },
    /// An index beyond the number of objects of its kind.
    #[error("{kind} index {index} is out of range: the model has {count} of them")]
    IndexOutOfRange {
        /// What was indexed.
        kind: ObjKind,
        /// The index asked for.
        index: usize,
        /// How many objects of this kind the model has.
        count: usize,
    },
    /// A contact index beyond the contacts of the last forward or step.
    #[error("contact index {index} is out of range: there are {ncon} contacts")]
    ContactOutOfRange {
        /// The index asked for.
        index: usize,
        /// Number of current contacts.
        ncon: usize,
    },
    /// A typed id that was made for a different model.
    #[error("{kind} id {index} was made for model #{id_model}, but is used with model #{model}")]
    ForeignId {
        /// Kind of the id.
        kind: ObjKind,
        /// Its index.
        index: usize,
        /// Unique id of the model the id came from.
        id_model: u64,
        /// Unique id of the model it was used with.
        model: u64,
    },
    /// A state snapshot restored into a simulation of a different model.
    #[error("state snapshot of model #{state_model} cannot be restored into model #{model}")]
    ForeignState {
        /// Model the snapshot came from.
        state_model: u64,
        /// Model of the target simulation.
        model: u64,
    },
    /// A slice of the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    LengthMismatch {
        /// What was written or passed.
        what: String,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A NaN or infinite input.
    #[error("{what}[{index}] = {value} is not a finite number")]
    NonFinite {
        /// What was written or passed.
        what: String,
        /// Position of the first bad value.
        index: usize,
        /// The bad value.
        value: f64,
    },
    /// Any other invalid argument (e.g. a NUL byte in a name or path).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A physics warning that a step (or forward) reports.
    #[error(transparent)]
    Step(#[from] StepError),
}
