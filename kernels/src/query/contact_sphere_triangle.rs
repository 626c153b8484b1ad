use crate::force_law::ContactGeom;
use crate::math::{Scalar, Vector3, V3};
use crate::params::{Triangle, TRI_OWNS_EDGE0, TRI_OWNS_VERTEX0};

/// The feature of a triangle a closest point lies on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TriangleFeature {
    Face,
    /// Edge ab (0), bc (1) or ca (2).
    Edge(u32),
    /// Vertex a (0), b (1) or c (2).
    Vertex(u32),
}

/// Closest point of triangle abc to `p`, and the feature it lies on
/// (Ericson, Real-Time Collision Detection, 5.1.5: Voronoi regions).
#[inline(always)]
pub fn closest_point_triangle<R: Scalar>(
    p: V3<R>,
    a: V3<R>,
    b: V3<R>,
    c: V3<R>,
) -> (V3<R>, TriangleFeature) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= R::ZERO && d2 <= R::ZERO {
        return (a, TriangleFeature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= R::ZERO && d4 <= d3 {
        return (b, TriangleFeature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= R::ZERO && d1 >= R::ZERO && d3 <= R::ZERO {
        let den = d1 - d3;
        let v = if den > R::ZERO { d1 / den } else { R::ZERO };
        return (a + ab * v, TriangleFeature::Edge(0));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= R::ZERO && d5 <= d6 {
        return (c, TriangleFeature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= R::ZERO && d2 >= R::ZERO && d6 <= R::ZERO {
        let den = d2 - d6;
        let w = if den > R::ZERO { d2 / den } else { R::ZERO };
        return (a + ac * w, TriangleFeature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= R::ZERO && (d4 - d3) >= R::ZERO && (d5 - d6) >= R::ZERO {
        let den = (d4 - d3) + (d5 - d6);
        let w = if den > R::ZERO {
            (d4 - d3) / den
        } else {
            R::ZERO
        };
        return (b + (c - b) * w, TriangleFeature::Edge(1));
    }
    let sum = va + vb + vc;
    if !(sum > R::ZERO) {
        // Degenerate (zero-area) triangle: the host refuses these; a vertex
        // keeps the kernel total.
        return (a, TriangleFeature::Vertex(0));
    }
    let v = vb / sum;
    let w = vc / sum;
    (a + ab * v + ac * w, TriangleFeature::Face)
}

/// Does the triangle own this feature (see [`Triangle::flags`])?
#[inline(always)]
pub fn owns_feature<R: Scalar>(t: &Triangle<R>, f: TriangleFeature) -> bool {
    match f {
        TriangleFeature::Face => true,
        TriangleFeature::Edge(k) => t.flags & (TRI_OWNS_EDGE0 << k) != 0,
        TriangleFeature::Vertex(k) => t.flags & (TRI_OWNS_VERTEX0 << k) != 0,
    }
}

/// Contact of a sphere (body 1) with a triangle of a mesh wall (body 2),
/// from either side: the normal points from the centre to the closest
/// point. A contact on an edge or vertex counts only for the triangle that
/// owns it. A sphere off the triangle by less than `margin` is a near
/// contact, of negative depth ([`window`](crate::force_law::window)), as
/// on a plane ([`contact_sphere_plane`](super::contact_sphere_plane)).
#[inline(always)]
pub fn contact_sphere_triangle<R: Scalar>(
    pos1: V3<R>,
    r1: R,
    tri: &Triangle<R>,
    margin: R,
) -> Option<ContactGeom<R>> {
    let (q, feature) = closest_point_triangle::<R>(pos1, tri.a, tri.b, tri.c);
    let d: V3<R> = q - pos1;
    let dist2 = d.length_squared();
    let near = r1 + margin;
    if !(dist2 < near * near) || !owns_feature::<R>(tri, feature) {
        return None;
    }
    let dist = dist2.sqrt();
    let normal12 = if dist > R::lit(1e-9) * r1 {
        d / dist
    } else {
        // Centre on the triangle: push along the face normal.
        -tri.normal
    };
    let depth = r1 - dist;
    Some(ContactGeom {
        normal12,
        depth,
        overlap: depth,
        point: pos1 + normal12 * (r1 - depth * R::HALF),
        spread2: R::ZERO,
    })
}
