//! Discharge: particles that fall below a plane (a hopper's outlet) are
//! counted, and where the scene says so removed. A removed particle keeps
//! its slot but gets the [`REMOVED`] bit in its type id: every pass that
//! looks its type up skips it, and the statistics count it with its mass.
//! It is parked at rest at the domain's lowest corner, a cell no active
//! particle comes near, so that removed particles do not crowd the cells
//! under the outlet that falling particles still search. Its potential
//! energy is kept at the park, lower than where it left: the energy guard's
//! bound stays valid, only looser.

use crate::math::{Scalar, TypeId, Vector3, V3};
use crate::params::Plane;

/// Set in a removed particle's type id.
pub const REMOVED: TypeId = 1 << 31;

/// Is `p` below the discharge plane (behind its normal)?
#[inline(always)]
pub fn below<R: Scalar>(p: V3<R>, plane: &Plane<R>) -> bool {
    (p - plane.point).dot(plane.normal) < R::ZERO
}

/// Removes the particle to `park` if it is below the plane.
#[inline(always)]
pub fn discharge_particle<R: Scalar>(
    pos: &mut V3<R>,
    vel: &mut V3<R>,
    acc: &mut V3<R>,
    angvel: &mut V3<R>,
    ptype: &mut TypeId,
    plane: &Plane<R>,
    park: V3<R>,
) {
    if *ptype & REMOVED == 0 && below(*pos, plane) {
        *ptype |= REMOVED;
        *pos = park;
        *vel = V3::<R>::ZERO;
        *acc = V3::<R>::ZERO;
        *angvel = V3::<R>::ZERO;
    }
}
