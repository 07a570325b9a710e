//! Typed object ids (`BodyId`, `JointId`, ...), looked up once by name or checked index.
//!
//! An id remembers the unique number of the [`Model`] it came from (MuJoCo 2.2.2 has no model
//! signature, so olx mints one per load); using it with another model is an
//! [`Error::ForeignId`], never an out-of-bounds read.

use std::ffi::CStr;

use mujoco_sys as sys;

use super::error::{Error, ObjKind, Result};
use super::ffi::c_string;
use super::model::Model;

/// Common interface of the typed ids.
pub trait ObjectId: Copy + std::fmt::Debug + Eq + std::hash::Hash {
    /// The kind of object this id names.
    const KIND: ObjKind;
    /// Builds an id without checks (used by [`Model::id_at`] after checking).
    #[doc(hidden)]
    fn from_parts(index: usize, model_uid: u64) -> Self;
    /// Index of the object in the model's arrays.
    fn index(self) -> usize;
    /// Unique number of the model the id belongs to.
    fn model_uid(self) -> u64;
}

macro_rules! typed_id {
    ($(#[$doc:meta])* $name:ident, $kind:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub struct $name {
            index: u32,
            model: u64,
        }

        impl ObjectId for $name {
            const KIND: ObjKind = $kind;
            fn from_parts(index: usize, model_uid: u64) -> Self {
                $name { index: index as u32, model: model_uid }
            }
            fn index(self) -> usize {
                self.index as usize
            }
            fn model_uid(self) -> u64 {
                self.model
            }
        }

        impl $name {
            /// Index of the object in the model's arrays.
            pub fn index(self) -> usize {
                self.index as usize
            }
        }
    };
}

typed_id!(
    /// A body of a specific model (index into `nbody` arrays; 0 is the world).
    BodyId,
    ObjKind::Body
);
typed_id!(
    /// A joint of a specific model (index into `njnt` arrays).
    JointId,
    ObjKind::Joint
);
typed_id!(
    /// A geom of a specific model (index into `ngeom` arrays).
    GeomId,
    ObjKind::Geom
);
typed_id!(
    /// A site of a specific model (index into `nsite` arrays).
    SiteId,
    ObjKind::Site
);
typed_id!(
    /// An actuator of a specific model (index into `nu` arrays, i.e. into `ctrl`).
    ActuatorId,
    ObjKind::Actuator
);
typed_id!(
    /// A camera of a specific model (index into `ncam` arrays).
    CameraId,
    ObjKind::Camera
);
typed_id!(
    /// A sensor of a specific model (index into `nsensor` arrays).
    SensorId,
    ObjKind::Sensor
);
typed_id!(
    /// A keyframe of a specific model (index into `nkey` arrays).
    KeyId,
    ObjKind::Key
);

/// How many names an error message lists before "...".
const NAMES_IN_ERRORS: usize = 12;

impl Model {
    /// Number of objects of `kind` in the model.
    pub fn count(&self, kind: ObjKind) -> usize {
        let m = self.raw();
        (match kind {
            ObjKind::Body => m.nbody,
            ObjKind::Joint => m.njnt,
            ObjKind::Geom => m.ngeom,
            ObjKind::Site => m.nsite,
            ObjKind::Actuator => m.nu,
            ObjKind::Camera => m.ncam,
            ObjKind::Sensor => m.nsensor,
            ObjKind::Key => m.nkey,
        }) as usize
    }

    /// Looks up the object of type `I` called `name`.
    ///
    /// Errors: [`Error::NotFound`] (listing some existing names) when there is none,
    /// [`Error::InvalidArgument`] when `name` has a NUL byte.
    pub fn id<I: ObjectId>(&self, name: &str) -> Result<I> {
        let c_name = c_string("object name", name)?;
        // SAFETY: the model is valid and c_name is NUL-terminated.
        let index = unsafe { sys::mj_name2id(self.as_raw(), I::KIND.mjt_obj(), c_name.as_ptr()) };
        if index < 0 {
            return Err(Error::NotFound {
                kind: I::KIND,
                name: name.to_string(),
                available: self.name_list(I::KIND),
            });
        }
        Ok(I::from_parts(index as usize, self.uid()))
    }

    /// The object of type `I` at `index`.
    ///
    /// Errors with [`Error::IndexOutOfRange`] when `index >= count`.
    pub fn id_at<I: ObjectId>(&self, index: usize) -> Result<I> {
        let count = self.count(I::KIND);
        if index >= count {
            return Err(Error::IndexOutOfRange {
                kind: I::KIND,
                index,
                count,
            });
        }
        Ok(I::from_parts(index, self.uid()))
    }

    /// Checks that `id` belongs to this model and returns its index.
    ///
    /// Errors with [`Error::ForeignId`] for an id of another model.
    pub fn check<I: ObjectId>(&self, id: I) -> Result<usize> {
        if id.model_uid() != self.uid() {
            return Err(Error::ForeignId {
                kind: I::KIND,
                index: id.index(),
                id_model: id.model_uid(),
                model: self.uid(),
            });
        }
        let count = self.count(I::KIND);
        if id.index() >= count {
            return Err(Error::IndexOutOfRange {
                kind: I::KIND,
                index: id.index(),
                count,
            });
        }
        Ok(id.index())
    }

    /// The name of `id` (empty when the object is unnamed).
    ///
    /// Errors with [`Error::ForeignId`] for an id of another model.
    pub fn name_of<I: ObjectId>(&self, id: I) -> Result<&str> {
        let index = self.check(id)?;
        Ok(self.raw_name(I::KIND, index))
    }

    /// All ids of type `I`, in index order.
    pub fn ids<I: ObjectId>(&self) -> impl Iterator<Item = I> + '_ {
        (0..self.count(I::KIND)).map(|i| I::from_parts(i, self.uid()))
    }

    /// The body called `name`. Errors as [`Model::id`].
    pub fn body(&self, name: &str) -> Result<BodyId> {
        self.id(name)
    }
    /// The joint called `name`. Errors as [`Model::id`].
    pub fn joint(&self, name: &str) -> Result<JointId> {
        self.id(name)
    }
    /// The geom called `name`. Errors as [`Model::id`].
    pub fn geom(&self, name: &str) -> Result<GeomId> {
        self.id(name)
    }
    /// The site called `name`. Errors as [`Model::id`].
    pub fn site(&self, name: &str) -> Result<SiteId> {
        self.id(name)
    }
    /// The actuator called `name`. Errors as [`Model::id`].
    pub fn actuator(&self, name: &str) -> Result<ActuatorId> {
        self.id(name)
    }
    /// The camera called `name`. Errors as [`Model::id`].
    pub fn camera(&self, name: &str) -> Result<CameraId> {
        self.id(name)
    }
    /// The sensor called `name`. Errors as [`Model::id`].
    pub fn sensor(&self, name: &str) -> Result<SensorId> {
        self.id(name)
    }
    /// The keyframe called `name`. Errors as [`Model::id`].
    pub fn key(&self, name: &str) -> Result<KeyId> {
        self.id(name)
    }

    /// Name of object `index` of `kind`, "" if unnamed or invalid.
    fn raw_name(&self, kind: ObjKind, index: usize) -> &str {
        // SAFETY: mj_id2name returns NULL for an invalid id, or a NUL-terminated string inside
        // the model's `names` buffer, which lives as long as the model.
        unsafe {
            let p = sys::mj_id2name(self.as_raw(), kind.mjt_obj(), index as i32);
            if p.is_null() {
                ""
            } else {
                CStr::from_ptr(p).to_str().unwrap_or("")
            }
        }
    }

    /// "it has 3 joints: a, b, c" style summary for error messages.
    fn name_list(&self, kind: ObjKind) -> String {
        let count = self.count(kind);
        let names: Vec<String> = (0..count.min(NAMES_IN_ERRORS))
            .map(|i| match self.raw_name(kind, i) {
                "" => format!("#{i} (unnamed)"),
                name => format!("{name:?}"),
            })
            .collect();
        let more = if count > NAMES_IN_ERRORS { ", ..." } else { "" };
        if count == 0 {
            format!("it has no {kind} objects")
        } else {
            format!("it has {count} {kind} objects: {}{more}", names.join(", "))
        }
    }
}
