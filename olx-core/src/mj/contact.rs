//! Contacts of a [`Data`] from its last forward or step, and their forces.

use std::ffi::{c_char, c_int};

use mujoco_sys as sys;

use super::data::Data;
use super::error::{Error, Result};
use super::ffi::{self, view, MSG_LEN, STATUS_ERROR};
use super::ids::{GeomId, ObjectId};

/// One active contact (a copy of the useful fields of `mjContact`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Index among the current contacts (argument of [`Data::contact_force`]).
    pub index: usize,
    /// First geom.
    pub geom1: GeomId,
    /// Second geom.
    pub geom2: GeomId,
    /// Contact point, midway between the surfaces (m, world).
    pub pos: [f64; 3],
    /// Contact frame, 3×3 row-major: row 0 is the normal (pointing from geom1 to geom2), rows
    /// 1–2 the tangent directions.
    pub frame: [f64; 9],
    /// Signed distance between the surfaces (m); negative means penetration.
    pub dist: f64,
    /// Contact dimensionality (`condim`: 1, 3, 4 or 6).
    pub dim: usize,
    /// Friction coefficients: tangent 1, tangent 2, spin, roll 1, roll 2.
    pub friction: [f64; 5],
    /// Whether the contact is excluded from the constraint solver (in the margin gap etc.).
    pub excluded: bool,
}

impl Data {
    /// Contact `index` (< [`Data::ncon`]). Errors with [`Error::ContactOutOfRange`].
    pub fn contact(&self, index: usize) -> Result<Contact> {
        let ncon = self.ncon();
        if index >= ncon {
            return Err(Error::ContactOutOfRange { index, ncon });
        }
        // SAFETY: d->contact holds nconmax >= ncon entries; index < ncon.
        let c = unsafe { &view(self.raw().contact, ncon)[index] };
        let uid = self.model().uid();
        Ok(Contact {
            index,
            geom1: GeomId::from_parts(c.geom1 as usize, uid),
            geom2: GeomId::from_parts(c.geom2 as usize, uid),
            pos: c.pos,
            frame: c.frame,
            dist: c.dist,
            dim: c.dim.max(0) as usize,
            friction: c.friction,
            excluded: c.exclude != 0,
        })
    }

    /// All current contacts, in MuJoCo's order.
    pub fn contacts(&self) -> impl Iterator<Item = Contact> + '_ {
        (0..self.ncon()).filter_map(move |i| self.contact(i).ok())
    }

    /// Force and torque of contact `index` in its contact frame (`mj_contactForce`): normal
    /// force first (N), then two tangential forces, then torques (N·m).
    ///
    /// The force is the one geom1 exerts on geom2 (a positive normal force pushes them apart).
    ///
    /// Errors: [`Error::ContactOutOfRange`],
    /// [`Error::NeedsReset`], [`Error::Mujoco`].
    pub fn contact_force(&self, index: usize) -> Result<[f64; 6]> {
        self.usable()?;
        let ncon = self.ncon();
        if index >= ncon {
            return Err(Error::ContactOutOfRange { index, ncon });
        }
        let mut out = [0.0; 6];
        let mut msg = [0 as c_char; MSG_LEN];
        // SAFETY: index < ncon; the output holds 6 values; the shim catches mju_error.
        let status = unsafe {
            sys::olx_shim_contact_force(
                self.model().as_raw(),
                self.as_raw(),
                index as c_int,
                out.as_mut_ptr(),
                msg.as_mut_ptr(),
                MSG_LEN as c_int,
            )
        };
        if status & STATUS_ERROR != 0 {
            return Err(Error::Mujoco(ffi::message_from(&msg)));
        }
        Ok(out)
    }

    /// Force of contact `index` on geom2 in the world frame (N): the contact-frame force of
    /// [`Data::contact_force`] rotated by the contact frame. Errors as [`Data::contact_force`].
    pub fn contact_force_world(&self, index: usize) -> Result<[f64; 3]> {
        let local = self.contact_force(index)?;
        let frame = self.contact(index)?.frame;
        let mut world = [0.0; 3];
        for (k, w) in world.iter_mut().enumerate() {
            *w = (0..3).map(|r| frame[3 * r + k] * local[r]).sum();
        }
        Ok(world)
    }
}
