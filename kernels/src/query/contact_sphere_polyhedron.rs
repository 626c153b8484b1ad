use super::Pose;
use crate::force_law::ContactGeom;
use crate::math::{Rotation, Scalar, Vector3, V3};
use crate::shape::ConvexShape;

/// Closest point of segment a-b to p.
#[inline(always)]
fn closest_on_segment<R: Scalar>(p: V3<R>, a: V3<R>, b: V3<R>) -> V3<R> {
    let ab = b - a;
    let l2 = ab.length_squared();
    if !(l2 > R::ZERO) {
        return a;
    }
    let t = ((p - a).dot(ab) / l2).max(R::ZERO).min(R::ONE);
    a + ab * t
}

/// Contact of a sphere (body 1, centre `pos1`, radius `r1`) with a convex
/// polyhedron (body 2). Outside the polyhedron the nearest surface point is
/// found over the faces (projection inside the face polygon) and the edges
/// (vertices are edge ends); a centre inside takes the face it is least
/// deep behind. The normal points from the sphere into the polyhedron.
pub fn contact_sphere_polyhedron<R: Scalar>(
    pos1: V3<R>,
    r1: R,
    s2: &ConvexShape<R>,
    pose2: &Pose<R>,
) -> Option<ContactGeom<R>> {
    let p = pose2.to_body(pos1);
    let mut max_s = -R::MAX;
    let mut max_f = 0;
    let mut f = 0;
    while f < s2.n_faces as usize {
        if let Some((n, d)) = s2.face(f) {
            let s = n.dot(p) - d;
            if s > max_s {
                max_s = s;
                max_f = f;
            }
        }
        f += 1;
    }
    if max_s > r1 {
        return None;
    }
    if !(max_s > R::ZERO) {
        // Centre inside: push out through the nearest face.
        let (n, _) = s2.face(max_f)?;
        let depth = r1 - max_s;
        let normal12 = -pose2.rot.rotate(n);
        return Some(ContactGeom {
            normal12,
            depth,
            overlap: depth,
            point: pos1 + normal12 * (r1 - depth * R::HALF),
            spread2: R::ZERO,
        });
    }
    let mut best_d2 = R::MAX;
    let mut best = p;
    let mut f = 0;
    while f < s2.n_faces as usize {
        let face = f;
        f += 1;
        let Some((n, d)) = s2.face(face) else {
            continue;
        };
        let s = n.dot(p) - d;
        if !(s > R::ZERO) || s * s >= best_d2 {
            continue;
        }
        let q = p - n * s;
        let m = s2.face_len(face);
        let mut inside = m >= 3;
        let mut e = 0;
        while e < m && inside {
            if let (Some(v0), Some(v1)) =
                (s2.face_vertex(face, e), s2.face_vertex(face, (e + 1) % m))
            {
                inside = (v1 - v0).cross(n).dot(q - v0) <= R::ZERO;
            }
            e += 1;
        }
        if inside {
            best_d2 = s * s;
            best = q;
        }
    }
    let mut e = 0;
    while e < s2.n_edges as usize {
        if let Some((a, b)) = s2.edge_ends(e) {
            let c = closest_on_segment::<R>(p, a, b);
            let d2 = (c - p).length_squared();
            if d2 < best_d2 {
                best_d2 = d2;
                best = c;
            }
        }
        e += 1;
    }
    let dist = best_d2.sqrt();
    if !(dist < r1) || !(dist > R::ZERO) {
        return None;
    }
    let normal12 = pose2.rot.rotate((best - p) / dist);
    let depth = r1 - dist;
    Some(ContactGeom {
        normal12,
        depth,
        overlap: depth,
        point: pos1 + normal12 * (r1 - depth * R::HALF),
        spread2: R::ZERO,
    })
}
