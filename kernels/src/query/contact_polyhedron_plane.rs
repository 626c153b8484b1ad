use super::patch::pressure_centre;
use super::Pose;
use crate::force_law::ContactGeom;
use crate::math::{Rotation, Scalar, Vector3};
use crate::params::Plane;
use crate::shape::ConvexShape;

/// Contact of a polyhedron (body 1) with a plane wall (body 2), by the law
/// of its contacts with other polyhedra: one patch contact over the
/// vertices behind the plane, whose stiffness they share
/// ([`pressure_centre`]). A face resting on a wall is then held with the
/// stiffness of a face resting on a particle, and pushed back when tilted.
/// `None` when no vertex is behind the plane.
#[inline(always)]
pub fn contact_polyhedron_plane<R: Scalar>(
    s1: &ConvexShape<R>,
    pose1: &Pose<R>,
    plane: &Plane<R>,
) -> Option<ContactGeom<R>> {
    // The plane in body 1's frame: a vertex v is `d - n . v` behind it.
    let n = pose1.rot.inverse_rotate(plane.normal);
    let d = (plane.point - pose1.pos).dot(plane.normal);
    let patch = pressure_centre(s1.vertices.get(..s1.n_vertices as usize)?, n, d)?;
    Some(ContactGeom {
        normal12: -plane.normal,
        depth: patch.depth,
        overlap: patch.deepest,
        point: pose1.to_world(patch.point),
        spread2: patch.spread2,
    })
}
