use crate::force_law::ContactGeom;
use crate::math::{Scalar, Vector3, V3};
use crate::params::Plane;

/// Contact of a sphere (body 1) with a plane wall (body 2). The normal points
/// from the sphere into the wall; the contact point is the middle of the
/// overlap. A sphere off the plane by less than `margin` is a near
/// contact, of negative depth ([`window`](crate::force_law::window)); 0
/// for touching ones only.
#[inline(always)]
pub fn contact_sphere_plane<R: Scalar>(
    pos1: V3<R>,
    r1: R,
    plane: &Plane<R>,
    margin: R,
) -> Option<ContactGeom<R>> {
    let dist = (pos1 - plane.point).dot(plane.normal);
    let depth = r1 - dist;
    if !(depth > -margin) {
        return None;
    }
    let normal12 = -plane.normal;
    Some(ContactGeom {
        normal12,
        depth,
        overlap: depth,
        point: pos1 + normal12 * (r1 - depth * R::HALF),
        spread2: R::ZERO,
    })
}
