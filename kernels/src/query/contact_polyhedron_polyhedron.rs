use crate::force_law::ContactGeom;
use crate::math::{Rotation, Scalar, Vector3, Q, V3};
use crate::shape::{ConvexShape, MAX_VERTICES};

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

/// Vertices of `s`, posed by `from`, in the body frame of `to`.
#[inline(always)]
fn vertices_in<R: Scalar>(
    s: &ConvexShape<R>,
    from: &Pose<R>,
    to: &Pose<R>,
) -> [V3<R>; MAX_VERTICES] {
    let mut out = [V3::<R>::ZERO; MAX_VERTICES];
    let mut k = 0;
    while k < s.n_vertices as usize && k < MAX_VERTICES {
        if let (Some(v), Some(o)) = (s.vertex(k), out.get_mut(k)) {
            *o = to.to_body(from.to_world(v));
        }
        k += 1;
    }
    out
}

/// Largest separation of `b` (vertices `vb` in `a`'s frame) from a face
/// plane of `a`, and that face. Positive: separated.
#[inline(always)]
fn face_query<R: Scalar>(a: &ConvexShape<R>, vb: &[V3<R>; MAX_VERTICES], nb: usize) -> (R, usize) {
    let mut best = (-R::MAX, 0usize);
    let mut f = 0;
    while f < a.n_faces as usize {
        if let Some((n, d)) = a.face(f) {
            let mut lowest = R::MAX;
            let mut k = 0;
            while k < nb {
                if let Some(v) = vb.get(k) {
                    lowest = lowest.min(n.dot(*v));
                }
                k += 1;
            }
            let sep = lowest - d;
            if sep > best.0 {
                best = (sep, f);
            }
        }
        f += 1;
    }
    best
}

/// Gauss-map test: do the arcs (a, b) and (c, d) of two edges cross, making
/// the edge pair a face of the Minkowski difference (Gregorius)?
#[inline(always)]
fn is_minkowski_face<R: Scalar>(
    a: V3<R>,
    b: V3<R>,
    b_x_a: V3<R>,
    c: V3<R>,
    d: V3<R>,
    d_x_c: V3<R>,
) -> bool {
    let cba = c.dot(b_x_a);
    let dba = d.dot(b_x_a);
    let adc = a.dot(d_x_c);
    let bdc = b.dot(d_x_c);
    cba * dba < R::ZERO && adc * bdc < R::ZERO && cba * bdc > R::ZERO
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

/// Largest separation over the edge pairs that form Minkowski faces, all in
/// `a`'s frame, and the smallest gap between near-parallel edges. Exactly
/// parallel pairs are skipped: their cross product has no direction, and a
/// face axis covers them.
#[inline(always)]
fn edge_query<R: Scalar>(
    a: &ConvexShape<R>,
    b: &ConvexShape<R>,
    vb: &[V3<R>; MAX_VERTICES],
    b_rot: Q<R>,
) -> (Option<EdgeHit<R>>, R) {
    let mut best: Option<EdgeHit<R>> = None;
    let mut parallel_gap = R::MAX;
    let mut i = 0;
    while i < a.n_edges as usize {
        let (Some(ea), Some(fa)) = (a.edges.get(i), a.edge_faces.get(i)) else {
            break;
        };
        i += 1;
        let (Some(a0), Some(a1)) = (a.vertex(ea[0] as usize), a.vertex(ea[1] as usize)) else {
            continue;
        };
        let (Some((na, _)), Some((nb, _))) = (a.face(fa[0] as usize), a.face(fa[1] as usize))
        else {
            continue;
        };
        let da = a1 - a0;
        let mut j = 0;
        while j < b.n_edges as usize {
            let (Some(eb), Some(fb)) = (b.edges.get(j), b.edge_faces.get(j)) else {
                break;
            };
            j += 1;
            let (Some(&b0), Some(&b1)) = (vb.get(eb[0] as usize), vb.get(eb[1] as usize)) else {
                continue;
            };
            let (Some((mc, _)), Some((md, _))) = (b.face(fb[0] as usize), b.face(fb[1] as usize))
            else {
                continue;
            };
            // b's face normals in a's frame, negated (the Minkowski difference).
            let c = -b_rot.rotate(mc);
            let d = -b_rot.rotate(md);
            let db = b1 - b0;
            let cross = da.cross(db);
            if cross.length_squared()
                < R::lit(NEAR_PARALLEL_SIN * NEAR_PARALLEL_SIN)
                    * da.length_squared()
                    * db.length_squared()
            {
                let (p, q) = segment_closest::<R>(a0, a1, b0, b1);
                parallel_gap = parallel_gap.min((p - q).length());
            }
            if !is_minkowski_face::<R>(na, nb, nb.cross(na), c, d, d.cross(c)) {
                continue;
            }
            let axis = cross;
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
            }
        }
    }
    (best, parallel_gap)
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

/// One contact point for a face-face or edge-face patch: the incident face
/// of `inc` (vertices `vi`, in `refs`'s frame, rotation `inc_rot`) clipped
/// by the side planes of face `f` of `refs`; the centroid of the clipped
/// points below the face plane, lifted half their mean depth. `None` when
/// nothing survives (then the caller uses the deepest vertex).
#[inline(always)]
fn clipped_patch<R: Scalar>(
    refs: &ConvexShape<R>,
    f: usize,
    inc: &ConvexShape<R>,
    vi: &[V3<R>; MAX_VERTICES],
    inc_rot: Q<R>,
) -> Option<V3<R>> {
    let (n, d) = refs.face(f)?;
    // Incident face: most anti-parallel to n.
    let mut inc_face = 0;
    let mut lowest = R::MAX;
    let mut k = 0;
    while k < inc.n_faces as usize {
        if let Some((m, _)) = inc.face(k) {
            let c = inc_rot.rotate(m).dot(n);
            if c < lowest {
                lowest = c;
                inc_face = k;
            }
        }
        k += 1;
    }
    let mut buf_a = [V3::<R>::ZERO; CLIP_MAX];
    let mut buf_b = [V3::<R>::ZERO; CLIP_MAX];
    let mut len = 0;
    let first = *inc.face_first.get(inc_face)? as usize;
    while len < inc.face_len(inc_face) && len < CLIP_MAX {
        let slot = *inc.face_slots.get(first + len)? as usize;
        *buf_a.get_mut(len)? = *vi.get(slot)?;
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
    let mut sum = V3::<R>::ZERO;
    let mut depth = R::ZERO;
    let mut count = 0u32;
    let mut k = 0;
    while k < len {
        let p = *buf_a.get(k)?;
        let below = d - n.dot(p);
        if below > R::ZERO {
            sum += p;
            depth += below;
            count += 1;
        }
        k += 1;
    }
    if count == 0 {
        return None;
    }
    let c = R::from_u32(count);
    Some(sum / c + n * (R::HALF * depth / c))
}

/// Deepest vertex of `vi` below face `f` of `refs`, lifted half its depth.
#[inline(always)]
fn deepest_point<R: Scalar>(
    refs: &ConvexShape<R>,
    f: usize,
    vi: &[V3<R>; MAX_VERTICES],
    ni: usize,
) -> V3<R> {
    let (n, d) = refs.face(f).unwrap_or((V3::<R>::ZERO, R::ZERO));
    let mut best = (R::MAX, V3::<R>::ZERO);
    let mut k = 0;
    while k < ni {
        if let Some(&v) = vi.get(k) {
            let h = n.dot(v) - d;
            if h < best.0 {
                best = (h, v);
            }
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
/// edge-face/face-face (type 2); there the contact point is the centroid of
/// the incident face clipped to the reference face, one point for the
/// whole patch (the paper's single-point assumption: it carries the right
/// force and torque for a patch pressed evenly, and misses the restoring
/// torque of an unevenly pressed one). An edge axis is edge-edge: the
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
    let v2in1 = vertices_in(s2, pose2, pose1);
    let (sep1, f1) = face_query(s1, &v2in1, s2.n_vertices as usize);
    if sep1 > R::ZERO {
        return None;
    }
    let v1in2 = vertices_in(s1, pose1, pose2);
    let (sep2, f2) = face_query(s2, &v1in2, s1.n_vertices as usize);
    if sep2 > R::ZERO {
        return None;
    }
    // Rotation taking body-2 directions to body-1 directions.
    let rot21 = pose1.rot.conjugate().compose(pose2.rot);
    let (edge, parallel_gap) = edge_query(s1, s2, &v2in1, rot21);
    if let Some(h) = &edge {
        if h.sep > R::ZERO {
            return None;
        }
    }
    let tol = R::lit(1e-3) * (s1.bound_radius + s2.bound_radius) * R::lit(1e-2);
    let face_best = sep1.max(sep2);
    let flag = |depth: R| parallel_gap <= R::TWO * depth + tol;
    if let Some(h) = edge {
        if h.sep > face_best + tol {
            let (p, q) = segment_closest::<R>(h.a0, h.a1, h.b0, h.b1);
            let c = ContactGeom {
                normal12: pose1.rot.rotate(h.axis),
                depth: -h.sep,
                point: pose1.to_world((p + q) * R::HALF),
            };
            return Some((c, flag(c.depth)));
        }
    }
    if sep1 + tol >= sep2 {
        let rot21 = pose1.rot.conjugate().compose(pose2.rot);
        let p = clipped_patch(s1, f1, s2, &v2in1, rot21)
            .unwrap_or_else(|| deepest_point(s1, f1, &v2in1, s2.n_vertices as usize));
        let (n, _) = s1.face(f1)?;
        Some((
            ContactGeom {
                normal12: pose1.rot.rotate(n),
                depth: -sep1,
                point: pose1.to_world(p),
            },
            flag(-sep1),
        ))
    } else {
        let rot12 = pose2.rot.conjugate().compose(pose1.rot);
        let p = clipped_patch(s2, f2, s1, &v1in2, rot12)
            .unwrap_or_else(|| deepest_point(s2, f2, &v1in2, s1.n_vertices as usize));
        let (n, _) = s2.face(f2)?;
        Some((
            ContactGeom {
                normal12: -pose2.rot.rotate(n),
                depth: -sep2,
                point: pose2.to_world(p),
            },
            flag(-sep2),
        ))
    }
}
