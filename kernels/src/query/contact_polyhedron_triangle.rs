use super::Pose;
use crate::force_law::ContactGeom;
use crate::math::{Rotation, Scalar, Vector3, V3};
use crate::params::{Triangle, TRI_EDGE_ABOVE0, TRI_EDGE_BELOW0, TRI_EDGE_FLAT0, TRI_OWNS_EDGE0};
use crate::shape::{ConvexShape, MAX_VERTICES};

/// Contacts of a polyhedron (body 1) with a triangle of a mesh wall
/// (body 2), each reported to `f`:
///
/// - Vertex-face: each vertex behind the triangle's plane (on the far side
///   from the polyhedron's centre), less than the bounding radius deep,
///   that went through the triangle (the segment from the centre to it
///   crosses the plane inside the triangle), with the triangle's normal, as
///   for plane walls. Testing the crossing rather than the vertex's
///   projection matters at a sheet's rim: a body sliding off the rim, its
///   centre near the sheet's plane, has vertices over the sheet on both
///   sides of the plane, and the side that faces outward flips as the
///   centre crosses; those vertices went past the rim, not through the
///   sheet, and the rim's edge contact holds the body. Across an edge whose neighbour rises towards the
///   centre (a concave crease: a wall meeting a floor) the triangle is grown
///   by the vertex's depth: a vertex pushed into both a little past their
///   common edge projects outside both triangles and would go unseen until
///   it came back deep (a measured failure in the corn hopper).
/// - Edge-face: an edge of the triangle that is a boundary (an outlet's
///   rim) or convex seen from the centre cuts into the polyhedron with no
///   vertex behind the triangle. The part of the edge inside the polyhedron
///   is found by clipping it with the face planes; its midpoint, pushed out
///   through the nearest face, is the contact, that face's normal the
///   direction. Growing the triangle there instead caught every vertex
///   falling past the rim within its depth of the edge and threw it back up
///   (the corn hopper's blow-up when its gate opened). A shared convex edge
///   is tested by the triangle that owns it.
///
/// Each contact comes with its feature: the vertex's index, or
/// `MAX_VERTICES` plus the edge's.
#[inline(always)]
pub fn contact_polyhedron_triangle<R: Scalar, F: FnMut(u32, ContactGeom<R>)>(
    s1: &ConvexShape<R>,
    pose1: &Pose<R>,
    tri: &Triangle<R>,
    mut f: F,
) {
    // The side the centre is on faces outward.
    let side = (pose1.pos - tri.a).dot(tri.normal);
    let height = side.abs();
    let (n, concave0) = if side >= R::ZERO {
        (tri.normal, TRI_EDGE_ABOVE0)
    } else {
        (-tri.normal, TRI_EDGE_BELOW0)
    };
    let corners = [tri.a, tri.b, tri.c];
    let mut edges = [V3::<R>::ZERO; 3];
    let mut lens = [R::ZERO; 3];
    let mut k = 0;
    while k < 3 {
        if let (Some(&p), Some(&q), Some(e), Some(l)) = (
            corners.get(k),
            corners.get((k + 1) % 3),
            edges.get_mut(k),
            lens.get_mut(k),
        ) {
            *e = q - p;
            *l = e.length();
        }
        k += 1;
    }
    let grows = |k: usize| tri.flags & (concave0 << k) != 0;
    // Inside every edge, each moved out by `grow` where the crease is concave.
    let inside = |p: V3<R>, grow: R| {
        let mut k = 0;
        while k < 3 {
            let (Some(&c), Some(&e), Some(&l)) = (corners.get(k), edges.get(k), lens.get(k)) else {
                return false;
            };
            let margin = if grows(k) { grow * l } else { R::ZERO };
            if e.cross(p - c).dot(tri.normal) < -margin {
                return false;
            }
            k += 1;
        }
        true
    };
    let mut k = 0;
    while k < s1.n_vertices as usize {
        if let Some(v) = s1.vertex(k) {
            let w = pose1.to_world(v);
            let dist = (w - tri.a).dot(n);
            let depth = -dist;
            // Where the segment from the centre to the vertex crosses the
            // plane (height + depth > 0 here).
            let through = depth > R::ZERO
                && depth < s1.bound_radius
                && inside(
                    pose1.pos + (w - pose1.pos) * (height / (height + depth)),
                    depth,
                );
            if through {
                f(
                    k as u32,
                    ContactGeom {
                        normal12: -n,
                        depth,
                        overlap: depth,
                        point: w + n * (depth * R::HALF),
                        spread2: R::ZERO,
                    },
                );
            }
        }
        k += 1;
    }
    let mut k = 0;
    while k < 3 {
        let neighbour = tri.flags & ((TRI_EDGE_FLAT0 | concave0) << k) != 0;
        if tri.flags & (TRI_OWNS_EDGE0 << k) != 0 && !neighbour {
            if let (Some(&p), Some(&q)) = (corners.get(k), corners.get((k + 1) % 3)) {
                if let Some(c) = edge_in_polyhedron(s1, pose1, p, q) {
                    f((MAX_VERTICES + k) as u32, c);
                }
            }
        }
        k += 1;
    }
}

/// The segment p-q (world frame) against polyhedron 1: where it runs inside,
/// the contact at the inside part's midpoint through the nearest face.
#[inline(always)]
fn edge_in_polyhedron<R: Scalar>(
    s1: &ConvexShape<R>,
    pose1: &Pose<R>,
    p: V3<R>,
    q: V3<R>,
) -> Option<ContactGeom<R>> {
    let p1 = pose1.to_body(p);
    let d1 = pose1.to_body(q) - p1;
    let (mut t0, mut t1) = (R::ZERO, R::ONE);
    let mut k = 0;
    while k < s1.n_faces as usize {
        let (m, off) = s1.face(k)?;
        // Inside face k where m . (p1 + t d1) <= off.
        let (h, slope) = (m.dot(p1) - off, m.dot(d1));
        if slope > R::ZERO {
            t1 = t1.min(-h / slope);
        } else if slope < R::ZERO {
            t0 = t0.max(-h / slope);
        } else if h > R::ZERO {
            return None;
        }
        if !(t0 < t1) {
            return None;
        }
        k += 1;
    }
    let mid1 = p1 + d1 * (R::HALF * (t0 + t1));
    let mut best = (R::MAX, V3::<R>::ZERO);
    let mut k = 0;
    while k < s1.n_faces as usize {
        let (m, off) = s1.face(k)?;
        let depth = off - m.dot(mid1);
        if depth < best.0 {
            best = (depth, m);
        }
        k += 1;
    }
    let (depth, normal1) = best;
    if !(depth > R::ZERO && depth < s1.bound_radius) {
        return None;
    }
    Some(ContactGeom {
        normal12: pose1.rot.rotate(normal1),
        depth,
        overlap: depth,
        point: pose1.to_world(mid1 + normal1 * (depth * R::HALF)),
        spread2: R::ZERO,
    })
}
