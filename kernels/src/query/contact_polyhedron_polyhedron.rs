use super::patch::{pressure_centre, Patch};
use crate::force_law::ContactGeom;
use crate::math::{Rotation, Scalar, Vector3, Q, V3};
use crate::shape::{ConvexShape, EDGE_OPPOSITE, EDGE_OWN, MAX_VERTICES};

/// Where a body is: centre of mass and orientation (body to world).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose<R: Scalar> {
    pub pos: V3<R>,
    pub rot: Q<R>,
}

impl<R: Scalar> Pose<R> {
    #[inline(always)]
    pub fn to_world(&self, v: V3<R>) -> V3<R> {
        self.rot.rotate(v) + self.pos
    }
    #[inline(always)]
    pub fn to_body(&self, v: V3<R>) -> V3<R> {
        self.rot.inverse_rotate(v - self.pos)
    }
}

/// The map from one body's frame to another's (`x_to = rot x_from +
/// trans`). The queries below carry this instead of copies of the other
/// body's vertices: per-thread arrays live in local memory on the GPU,
/// whose traffic, not arithmetic, bounded the pair test.
#[derive(Clone, Copy)]
struct Relative<R: Scalar> {
    rot: Q<R>,
    trans: V3<R>,
}

impl<R: Scalar> Relative<R> {
    /// From `from`'s body frame to `to`'s.
    #[inline(always)]
    fn between(from: &Pose<R>, to: &Pose<R>) -> Self {
        Relative {
            rot: to.rot.conjugate().compose(from.rot),
            trans: to.rot.inverse_rotate(from.pos - to.pos),
        }
    }
    #[inline(always)]
    fn point(&self, v: V3<R>) -> V3<R> {
        self.rot.rotate(v) + self.trans
    }
}

/// Separation of `b` (posed in `a`'s frame by `ba`) from the plane of face
/// `f` of `a`; positive: separated. The face normal is turned into `b`'s
/// frame once, so `b`'s vertices are read as stored. The scan stops once
/// the separation is at most `floor` (then the value returned is too, but
/// is not the separation): the caller wants only one above it.
#[inline(always)]
fn face_separation<R: Scalar>(
    a: &ConvexShape<R>,
    f: usize,
    b: &ConvexShape<R>,
    ba: &Relative<R>,
    floor: R,
) -> Option<R> {
    let (n, d) = a.face(f)?;
    let n_b = ba.rot.inverse_rotate(n);
    let base = n.dot(ba.trans) - d;
    let mut lowest = R::MAX;
    let mut k = 0;
    while let Some(v) = b.vertex(k) {
        lowest = lowest.min(n_b.dot(v));
        // The same sum as returned, so that a value above `floor` is final.
        if lowest + base <= floor {
            break;
        }
        k += 1;
    }
    Some(lowest + base)
}

/// Largest separation of `b` from a face plane of `a`, and that face, or
/// the first positive one.
#[inline(always)]
fn face_query<R: Scalar>(a: &ConvexShape<R>, b: &ConvexShape<R>, ba: &Relative<R>) -> (R, usize) {
    let mut best = (-R::MAX, 0usize);
    let mut f = 0;
    while f < a.n_faces as usize {
        if let Some(sep) = face_separation(a, f, b, ba, best.0) {
            if sep > best.0 {
                best = (sep, f);
                // A separating face settles it; no need for the largest.
                if sep > R::ZERO {
                    return best;
                }
            }
        }
        f += 1;
    }
    best
}

/// Separation of `b` from the one face of `a` that `b`'s centre stands
/// highest above: the likeliest separating face, a cheap first probe for
/// the many candidate pairs whose bounding spheres overlap and whose bodies
/// do not. The same number as [`face_query`] finds for that face where it
/// is positive; at most zero otherwise.
#[inline(always)]
fn face_probe<R: Scalar>(a: &ConvexShape<R>, b: &ConvexShape<R>, ba: &Relative<R>) -> R {
    let mut top = (-R::MAX, 0usize);
    let mut f = 0;
    while let Some((n, d)) = a.face(f) {
        let h = n.dot(ba.trans) - d;
        if h > top.0 {
            top = (h, f);
        }
        f += 1;
    }
    face_separation(a, top.1, b, ba, R::ZERO).unwrap_or(-R::MAX)
}

struct EdgeHit<R: Scalar> {
    sep: R,
    axis: V3<R>,
    a0: V3<R>,
    a1: V3<R>,
    b0: V3<R>,
    b1: V3<R>,
}

/// Edges closer to parallel than this (the sine of their angle) make an
/// ill-conditioned contact: the normal could be either adjacent face's, and
/// the closest points of the two lines slide along the edges by the depth
/// over the sine. About 3 degrees.
pub const NEAR_PARALLEL_SIN: f64 = 0.05;

/// An edge of `b`'s arc on the Gauss map in `a`'s frame: its faces'
/// normals negated (the Minkowski difference's) and their cross product.
#[inline(always)]
fn posed_arc<R: Scalar>(
    b: &ConvexShape<R>,
    j: usize,
    ba: &Relative<R>,
) -> Option<(V3<R>, V3<R>, V3<R>)> {
    let &[mc, md, _] = b.edge_gauss.get(j)?;
    let c = -ba.rot.rotate(mc);
    let d = -ba.rot.rotate(md);
    Some((c, d, d.cross(c)))
}

/// Largest separation over the edge pairs that form Minkowski faces, all in
/// `a`'s frame, or the first positive one found. Exactly parallel pairs are
/// skipped: their cross product has no direction, and a face axis covers
/// them.
///
/// `b`'s edges are the outer loop, their arcs posed once each, their ends
/// only where an arc crosses one of `a`'s. An edge's arc on the
/// Gauss map can cross `b`'s arc only if its two faces' normals lie on
/// opposite sides of the plane of `b`'s arc (half of Gregorius's test).
/// That side is found once a face of `a`, and the edges with one face
/// strictly on each side are the XOR of those faces' edge masks: the inner
/// loop visits only them (a handful of `a`'s 18-62 edges), in order, and
/// only they read their cross product, then their vertices. Parallel edges
/// of `b` share that plane, so the faces are sorted once per run of them
/// ([`ConvexShape::edge_turn`]): 4 times for a hexagonal prism's 18 edges.
///
/// The second value is false when no edge of `a` is within
/// [`NEAR_PARALLEL_SIN`] of parallel to one of `b`'s, so that
/// [`parallel_edges_within`] need not look: an edge of `a` within that
/// sine of parallel to an edge of `b` has both its faces' normals within
/// that sine of perpendicular to it (its direction is the cross product of
/// its faces' normals). That is tested with twice the margin, in the same
/// loop over faces.
///
/// `RUNS` false ignores the runs, for a `b` without parallel edges, which
/// so pays nothing for them (3 % of a 16-face pebble's instructions).
#[inline(always)]
fn edge_query<R: Scalar, const RUNS: bool>(
    a: &ConvexShape<R>,
    b: &ConvexShape<R>,
    ba: &Relative<R>,
) -> (Option<EdgeHit<R>>, bool) {
    let mut best: Option<EdgeHit<R>> = None;
    let mut may_parallel = false;
    let near2 = R::lit(4.0 * NEAR_PARALLEL_SIN * NEAR_PARALLEL_SIN);
    // Faces of a strictly above the plane of (c, d) of the run's first
    // edge, and the edges with exactly one face above and one below: the
    // same for every edge of a run of parallel edges, with above and below
    // swapped where the direction is opposite.
    let (mut above, mut run_crossing) = (0u32, 0u64);
    let mut j = 0;
    while j < b.n_edges as usize {
        let Some((c, d, d_x_c)) = posed_arc(b, j, ba) else {
            break;
        };
        let turn = if RUNS { b.edge_turn(j) } else { EDGE_OWN };
        let edge_b = j;
        j += 1;
        if turn == EDGE_OWN {
            // Branch-free: the sides are a coin toss, a branch a mispredict.
            let (mut one_above, mut one_below) = (0u64, 0u64);
            // Edges with a face near perpendicular to b's edge, and with one.
            let (mut any_near, mut one_near) = (0u64, 0u64);
            let near = near2 * d_x_c.length_squared();
            above = 0;
            let mut f = 0;
            while let Some((n, _)) = a.face(f) {
                let side = n.dot(d_x_c);
                let edges = a.face_edges(f);
                above |= ((side > R::ZERO) as u32) << (f & 31);
                one_above ^= edges & 0u64.wrapping_sub((side > R::ZERO) as u64);
                one_below ^= edges & 0u64.wrapping_sub((side < R::ZERO) as u64);
                let near_mask = edges & 0u64.wrapping_sub((side * side <= near) as u64);
                any_near |= near_mask;
                one_near ^= near_mask;
                f += 1;
            }
            may_parallel |= any_near & !one_near != 0;
            run_crossing = one_above & one_below;
        }
        // A crossing edge's faces are strictly on either side of the plane.
        let flip = turn == EDGE_OPPOSITE;
        // The edge's ends, posed once the Gauss-map test first passes.
        let mut ends: Option<(V3<R>, V3<R>)> = None;
        let mut crossing = run_crossing;
        while crossing != 0 {
            let i = crossing.trailing_zeros() as usize;
            crossing &= crossing - 1;
            let Some((_, fb)) = a.edge_faces(i) else {
                break;
            };
            let b_above = (above.wrapping_shr(fb as u32) & 1 != 0) != flip;
            // Then c and d on opposite sides of the plane of (na, nb), c on
            // nb's side of (c, d)'s.
            let Some(&[_, _, b_x_a]) = a.edge_gauss.get(i) else {
                continue;
            };
            let cba = c.dot(b_x_a);
            let dba = d.dot(b_x_a);
            let c_with_b = if b_above {
                cba > R::ZERO
            } else {
                cba < R::ZERO
            };
            if !(cba * dba < R::ZERO && c_with_b) {
                continue;
            }
            // The vertices only now: the Gauss-map test ends almost every pair.
            let Some((a0, a1)) = a.edge_ends(i) else {
                continue;
            };
            let (b0, b1) = match ends {
                Some(e) => e,
                None => {
                    let Some((v0, v1)) = b.edge_ends(edge_b) else {
                        continue;
                    };
                    let e = (ba.point(v0), ba.point(v1));
                    ends = Some(e);
                    e
                }
            };
            let (da, db) = (a1 - a0, b1 - b0);
            let axis = da.cross(db);
            let len = axis.length();
            if !(len > R::lit(1e-5) * da.length() * db.length()) {
                continue;
            }
            let mut axis = axis / len;
            // Outward from a, whose centre of mass is the origin of its frame.
            if axis.dot(a0) < R::ZERO {
                axis = -axis;
            }
            let sep = axis.dot(b0 - a0);
            if best.as_ref().is_none_or(|h| sep > h.sep) {
                best = Some(EdgeHit {
                    sep,
                    axis,
                    a0,
                    a1,
                    b0,
                    b1,
                });
                // A separating axis settles it; no need for the largest.
                if sep > R::ZERO {
                    return (best, true);
                }
            }
        }
    }
    (best, may_parallel)
}

/// Whether an edge of `a` and an edge of `b` within [`NEAR_PARALLEL_SIN`]
/// of parallel lie within `reach` of each other. Asked only of bodies in
/// contact, so a separated pair never pays for it.
#[inline(always)]
fn parallel_edges_within<R: Scalar>(
    a: &ConvexShape<R>,
    b: &ConvexShape<R>,
    ba: &Relative<R>,
    reach: R,
) -> bool {
    let sin2 = R::lit(NEAR_PARALLEL_SIN * NEAR_PARALLEL_SIN);
    let mut j = 0;
    while j < b.n_edges as usize {
        let Some((v0, v1)) = b.edge_ends(j) else {
            break;
        };
        j += 1;
        let (b0, b1) = (ba.point(v0), ba.point(v1));
        if !segment_within(a, b0, b1, reach) {
            continue;
        }
        let db = b1 - b0;
        let mut i = 0;
        while i < a.n_edges as usize {
            let Some((a0, a1)) = a.edge_ends(i) else {
                break;
            };
            i += 1;
            let da = a1 - a0;
            if da.cross(db).length_squared() < sin2 * da.length_squared() * db.length_squared() {
                let (p, q) = segment_closest::<R>(a0, a1, b0, b1);
                if (p - q).length() <= reach {
                    return true;
                }
            }
        }
    }
    false
}

/// False when the segment b0-b1 is certainly farther than `reach` from the
/// convex body `a`: both ends lie beyond one face plane by more than that.
/// Most of a body's edges are far from the contact, and this rejects them
/// with a dot product a face.
#[inline(always)]
fn segment_within<R: Scalar>(a: &ConvexShape<R>, b0: V3<R>, b1: V3<R>, reach: R) -> bool {
    let mut f = 0;
    while let Some((n, d)) = a.face(f) {
        if n.dot(b0) - d > reach && n.dot(b1) - d > reach {
            return false;
        }
        f += 1;
    }
    true
}

/// Closest points of segments p0-p1 and q0-q1.
#[inline(always)]
fn segment_closest<R: Scalar>(p0: V3<R>, p1: V3<R>, q0: V3<R>, q1: V3<R>) -> (V3<R>, V3<R>) {
    let d1 = p1 - p0;
    let d2 = q1 - q0;
    let r = p0 - q0;
    let (a, e, f) = (d1.dot(d1), d2.dot(d2), d2.dot(r));
    let c = d1.dot(r);
    let b = d1.dot(d2);
    let denom = a * e - b * b;
    let clamp01 = |x: R| x.max(R::ZERO).min(R::ONE);
    let mut s = if denom > R::ZERO {
        clamp01((b * f - c * e) / denom)
    } else {
        R::ZERO
    };
    let mut t = if e > R::ZERO {
        (b * s + f) / e
    } else {
        R::ZERO
    };
    if t < R::ZERO {
        t = R::ZERO;
        s = if a > R::ZERO {
            clamp01(-c / a)
        } else {
            R::ZERO
        };
    } else if t > R::ONE {
        t = R::ONE;
        s = if a > R::ZERO {
            clamp01((b - c) / a)
        } else {
            R::ZERO
        };
    }
    (p0 + d1 * s, q0 + d2 * t)
}

const CLIP_MAX: usize = 2 * MAX_VERTICES;

/// The contact point of a face-face, edge-face or vertex-face patch: the
/// incident face of `inc` (posed in `refs`'s frame by `ir`) clipped by the
/// side planes of face `f` of `refs`, and its centre of pressure below the
/// face plane ([`pressure_centre`]). `None` when nothing survives (then
/// the caller uses the deepest vertex).
#[inline(always)]
fn clipped_patch<R: Scalar>(
    refs: &ConvexShape<R>,
    f: usize,
    inc: &ConvexShape<R>,
    ir: &Relative<R>,
) -> Option<Patch<R>> {
    let (n, d) = refs.face(f)?;
    // Incident face: most anti-parallel to n.
    let n_inc = ir.rot.inverse_rotate(n);
    let mut inc_face = 0;
    let mut lowest = R::MAX;
    let mut k = 0;
    while let Some((m, _)) = inc.face(k) {
        let c = m.dot(n_inc);
        if c < lowest {
            lowest = c;
            inc_face = k;
        }
        k += 1;
    }
    // Ping-pong between two buffers by swapping the references: swapping
    // the arrays copied all 1.5 KB per clipping edge (in GPU local memory).
    let (mut store_a, mut store_b) = ([V3::<R>::ZERO; CLIP_MAX], [V3::<R>::ZERO; CLIP_MAX]);
    let (mut buf_a, mut buf_b) = (&mut store_a, &mut store_b);
    let mut len = 0;
    while len < inc.face_len(inc_face) && len < CLIP_MAX {
        *buf_a.get_mut(len)? = ir.point(inc.face_vertex(inc_face, len)?);
        len += 1;
    }
    let m = refs.face_len(f);
    let mut e = 0;
    while e < m {
        let (Some(v0), Some(v1)) = (refs.face_vertex(f, e), refs.face_vertex(f, (e + 1) % m))
        else {
            return None;
        };
        e += 1;
        // Outward side normal of this edge of a counter-clockwise face.
        let side = (v1 - v0).cross(n);
        let mut out_len = 0;
        let mut k = 0;
        while k < len {
            let p = *buf_a.get(k)?;
            let q = *buf_a.get((k + 1) % len)?;
            let (dp, dq) = (side.dot(p - v0), side.dot(q - v0));
            if dp <= R::ZERO && out_len < CLIP_MAX {
                *buf_b.get_mut(out_len)? = p;
                out_len += 1;
            }
            if (dp < R::ZERO) != (dq < R::ZERO) && out_len < CLIP_MAX {
                let t = dp / (dp - dq);
                *buf_b.get_mut(out_len)? = p + (q - p) * t;
                out_len += 1;
            }
            k += 1;
        }
        core::mem::swap(&mut buf_a, &mut buf_b);
        len = out_len;
        if len == 0 {
            return None;
        }
    }
    pressure_centre(buf_a.get(..len)?, n, d)
}

/// Deepest vertex of `inc` (posed by `ir`) below face `f` of `refs`, lifted
/// half its depth.
#[inline(always)]
fn deepest_point<R: Scalar>(
    refs: &ConvexShape<R>,
    f: usize,
    inc: &ConvexShape<R>,
    ir: &Relative<R>,
) -> V3<R> {
    let (n, d) = refs.face(f).unwrap_or((V3::<R>::ZERO, R::ZERO));
    let mut best = (R::MAX, V3::<R>::ZERO);
    let mut k = 0;
    while let Some(v) = inc.vertex(k) {
        let v = ir.point(v);
        let h = n.dot(v) - d;
        if h < best.0 {
            best = (h, v);
        }
        k += 1;
    }
    best.1 - n * (R::HALF * best.0)
}

/// Contact of convex polyhedron 1 with convex polyhedron 2 by the separating
/// axis test over face normals of both and edge-edge cross products (the
/// axes on which a separating plane must lie, Cundall's common plane among
/// them). For touching bodies the axis of least penetration gives the
/// normal (from 1 to 2) and the depth, which for convex polyhedra is the
/// exact penetration depth.
///
/// Contact types (section 2.3): a face axis is vertex-face (type 1) or
/// edge-face/face-face (type 2); there the force acts at the centre of
/// pressure of the incident face clipped to the reference face
/// ([`pressure_centre`]), which moves towards the deeper side of a tilted
/// patch: the restoring moment the paper's single point at the patch's
/// centroid lacks. An edge axis is edge-edge: the
/// normal is the edges' cross product (exact, where the paper averages the
/// two centre-to-point directions) and the point is the midpoint of the
/// edges' closest points. Near-parallel edge pairs are left to the face
/// axes.
pub fn contact_polyhedron_polyhedron<R: Scalar>(
    s1: &ConvexShape<R>,
    pose1: &Pose<R>,
    s2: &ConvexShape<R>,
    pose2: &Pose<R>,
) -> Option<ContactGeom<R>> {
    contact_polyhedron_polyhedron_flagged(s1, pose1, s2, pose2).map(|(c, _)| c)
}

/// [`contact_polyhedron_polyhedron`], and whether the contact is
/// ill-conditioned: two edges within [`NEAR_PARALLEL_SIN`] of parallel lie
/// closer than twice the depth (they touch), so the normal and the point
/// jump between candidates under a small rotation.
pub fn contact_polyhedron_polyhedron_flagged<R: Scalar>(
    s1: &ConvexShape<R>,
    pose1: &Pose<R>,
    s2: &ConvexShape<R>,
    pose2: &Pose<R>,
) -> Option<(ContactGeom<R>, bool)> {
    let r21 = Relative::between(pose2, pose1);
    let r12 = Relative::between(pose1, pose2);
    if face_probe(s1, s2, &r21) > R::ZERO || face_probe(s2, s1, &r12) > R::ZERO {
        return None;
    }
    let (sep1, f1) = face_query(s1, s2, &r21);
    if sep1 > R::ZERO {
        return None;
    }
    let (sep2, f2) = face_query(s2, s1, &r12);
    if sep2 > R::ZERO {
        return None;
    }
    let (edge, may_parallel) = if s2.n_edge_runs < s2.n_edges {
        edge_query::<R, true>(s1, s2, &r21)
    } else {
        edge_query::<R, false>(s1, s2, &r21)
    };
    if let Some(h) = &edge {
        if h.sep > R::ZERO {
            return None;
        }
    }
    let tol = R::lit(1e-3) * (s1.bound_radius + s2.bound_radius) * R::lit(1e-2);
    let face_best = sep1.max(sep2);
    let flag = |depth: R| may_parallel && parallel_edges_within(s1, s2, &r21, R::TWO * depth + tol);
    if let Some(h) = edge {
        if h.sep > face_best + tol {
            let (p, q) = segment_closest::<R>(h.a0, h.a1, h.b0, h.b1);
            let c = ContactGeom {
                normal12: pose1.rot.rotate(h.axis),
                depth: -h.sep,
                overlap: -h.sep,
                point: pose1.to_world((p + q) * R::HALF),
                spread2: R::ZERO,
            };
            return Some((c, flag(c.depth)));
        }
    }
    if sep1 + tol >= sep2 {
        let patch = clipped_patch(s1, f1, s2, &r21).unwrap_or_else(|| Patch {
            point: deepest_point(s1, f1, s2, &r21),
            depth: -sep1,
            deepest: -sep1,
            spread2: R::ZERO,
        });
        let (n, _) = s1.face(f1)?;
        Some((
            ContactGeom {
                normal12: pose1.rot.rotate(n),
                depth: patch.depth,
                overlap: -sep1,
                point: pose1.to_world(patch.point),
                spread2: patch.spread2,
            },
            flag(-sep1),
        ))
    } else {
        let patch = clipped_patch(s2, f2, s1, &r12).unwrap_or_else(|| Patch {
            point: deepest_point(s2, f2, s1, &r12),
            depth: -sep2,
            deepest: -sep2,
            spread2: R::ZERO,
        });
        let (n, _) = s2.face(f2)?;
        Some((
            ContactGeom {
                normal12: -pose2.rot.rotate(n),
                depth: patch.depth,
                overlap: -sep2,
                point: pose2.to_world(patch.point),
                spread2: patch.spread2,
            },
            flag(-sep2),
        ))
    }
}
