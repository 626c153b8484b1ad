use super::Pose;
use crate::force_law::ContactGeom;
use crate::math::{Scalar, Vector3};
use crate::params::Plane;
use crate::shape::ConvexShape;

/// Contacts of a polyhedron's vertices (body 1) with a plane wall (body 2),
/// the paper's Check_WorldCollision: each vertex behind the plane is its
/// own vertex-face contact, so a face resting on a wall is held at its
/// corners and resists tipping. Calls `f` once per penetrating vertex, with
/// the vertex's index.
#[inline(always)]
pub fn contact_polyhedron_plane<R: Scalar, F: FnMut(u32, ContactGeom<R>)>(
    s1: &ConvexShape<R>,
    pose1: &Pose<R>,
    plane: &Plane<R>,
    mut f: F,
) {
    let mut k = 0;
    while k < s1.n_vertices as usize {
        if let Some(v) = s1.vertex(k) {
            let w = pose1.to_world(v);
            let dist = (w - plane.point).dot(plane.normal);
            if dist < R::ZERO {
                let depth = -dist;
                f(
                    k as u32,
                    ContactGeom {
                        normal12: -plane.normal,
                        depth,
                        point: w + plane.normal * (depth * R::HALF),
                    },
                );
            }
        }
        k += 1;
    }
}
