use super::Pose;
use crate::force_law::ContactGeom;
use crate::math::{Scalar, Vector3, V3};
use crate::params::Triangle;
use crate::shape::ConvexShape;

/// Contacts of a polyhedron's vertices (body 1) with a triangle of a mesh
/// wall (body 2): each vertex behind the triangle's plane (on the far side
/// from the polyhedron's centre), less than the bounding radius deep, whose
/// projection falls inside the triangle grown by the vertex's depth, is a
/// vertex-face contact with the triangle's normal, as for plane walls.
///
/// The growth closes the gap at a concave edge (a wall meeting a floor): a
/// vertex pushed into both a little past their common edge projects outside
/// both triangles and would go unseen until it came back deep (a measured
/// failure in the corn hopper). At a convex edge (an outlet's rim) it rounds
/// the edge by a 45-degree cone. Edges of the polyhedron crossing a
/// triangle's edge are not detected (the paper's vertex-only world
/// contact); they are caught once a vertex passes the face.
#[inline(always)]
pub fn contact_polyhedron_triangle<R: Scalar, F: FnMut(ContactGeom<R>)>(
    s1: &ConvexShape<R>,
    pose1: &Pose<R>,
    tri: &Triangle<R>,
    mut f: F,
) {
    // The side the centre is on faces outward.
    let side = (pose1.pos - tri.a).dot(tri.normal);
    let n = if side >= R::ZERO {
        tri.normal
    } else {
        -tri.normal
    };
    let e0 = tri.b - tri.a;
    let e1 = tri.c - tri.b;
    let e2 = tri.a - tri.c;
    let (l0, l1, l2) = (e0.length(), e1.length(), e2.length());
    // In-plane distance inside each edge, times the edge's length, against
    // the grown margin.
    let inside = |p: V3<R>, grow: R| {
        let s0 = e0.cross(p - tri.a).dot(tri.normal);
        let s1 = e1.cross(p - tri.b).dot(tri.normal);
        let s2 = e2.cross(p - tri.c).dot(tri.normal);
        s0 >= -grow * l0 && s1 >= -grow * l1 && s2 >= -grow * l2
    };
    let mut k = 0;
    while k < s1.n_vertices as usize {
        if let Some(v) = s1.vertex(k) {
            let w = pose1.to_world(v);
            let dist = (w - tri.a).dot(n);
            if dist < R::ZERO && -dist < s1.bound_radius && inside(w, -dist) {
                let depth = -dist;
                f(ContactGeom {
                    normal12: -n,
                    depth,
                    point: w + n * (depth * R::HALF),
                });
            }
        }
        k += 1;
    }
}
