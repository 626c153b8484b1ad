//! The contact patch of a face pressed into a plane: where its resultant
//! acts. Shared by the polyhedron–polyhedron face contacts (the incident
//! face clipped to the reference face) and the polyhedron–plane contact
//! (the incident face against the wall), so that a face on a wall and a
//! face on a particle carry the same law.
//!
//! The law (docs/physics.md, "The contact patch"): the patch is the part
//! of the incident polygon below the reference plane, pressed by a
//! pressure proportional to the local depth, which is linear over a planar
//! face (an elastic foundation). The force is `K delta` along the normal,
//! with `delta` the contact's penetration depth, and it acts at the
//! patch's centre of pressure, `int depth x dA / int depth dA`. A tilted
//! face's centre of pressure moves towards its deeper side, which is the
//! restoring moment; the total stiffness stays `K` whatever the patch.

use crate::math::{Scalar, Vector3, V3};

/// A patch's resultant: where it acts (lifted half its depth towards the
/// reference plane, midway between the two surfaces), the depth that
/// gives its total force, and its second moment per tangent axis about
/// that point ([`ContactGeom::spread2`](crate::force_law::ContactGeom)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Patch<R: Scalar> {
    pub point: V3<R>,
    pub depth: R,
    /// The deepest point's depth: the penetration.
    pub deepest: R,
    pub spread2: R,
}

/// The patch of the points `pts` pressed below the plane `n . x = d`,
/// where a point's depth is `d - n . x`: each point below the plane
/// carries `K delta_i^2 / S1` (`S1` the sum of their depths), so that the
/// points share the contact's stiffness, the total is `K S2 / S1` (`K
/// delta` for one point and for points at one depth), and a point that has
/// just touched carries nothing. `None` when no point lies below.
#[inline(always)]
pub fn pressure_centre<R: Scalar>(pts: &[V3<R>], n: V3<R>, d: R) -> Option<Patch<R>> {
    let (mut s1, mut s2, mut m, mut r2) = (R::ZERO, R::ZERO, V3::<R>::ZERO, R::ZERO);
    let mut deepest = R::ZERO;
    let mut k = 0;
    while let Some(&p) = pts.get(k) {
        let dp = d - n.dot(p);
        if dp > R::ZERO {
            let w = dp * dp;
            s1 += dp;
            s2 += w;
            deepest = deepest.max(dp);
            m += p * w;
            // |p|^2 in the tangent plane, for the second moment.
            let h = n.dot(p);
            r2 += (p.length_squared() - h * h) * w;
        }
        k += 1;
    }
    if !(s2 > R::ZERO) {
        return None;
    }
    let centre = m / s2;
    let h = n.dot(centre);
    // Parallel axes: about the centre, per tangent axis (half the polar).
    let spread2 = (r2 / s2 - (centre.length_squared() - h * h)).max(R::ZERO) * R::HALF;
    let depth = d - h;
    Some(Patch {
        point: centre + n * (R::HALF * depth),
        depth: s2 / s1,
        deepest,
        spread2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    type P = glam::DVec3;

    fn v(x: f64, y: f64, z: f64) -> P {
        P::new(x, y, z)
    }

    fn square(z: impl Fn(f64) -> f64) -> [P; 4] {
        [
            v(-0.5, -0.5, z(-0.5)),
            v(0.5, -0.5, z(0.5)),
            v(0.5, 0.5, z(0.5)),
            v(-0.5, 0.5, z(-0.5)),
        ]
    }

    /// A unit square pressed evenly: the whole stiffness at its centre,
    /// with the corners' second moment, 1/4 per axis.
    #[test]
    fn an_even_square_presses_at_its_centre() {
        let p = pressure_centre::<f64>(&square(|_| -0.1), v(0.0, 0.0, 1.0), 0.0).unwrap();
        assert!((p.point - v(0.0, 0.0, -0.05)).length() < 1e-15, "{p:?}");
        assert!(
            (p.depth - 0.1).abs() < 1e-15 && (p.spread2 - 0.25).abs() < 1e-15,
            "{p:?}"
        );
    }

    /// Tilted about y, depths c + e on one side and c - e on the other:
    /// S2 / S1 = (c^2 + e^2) / c, at x = c e / (c^2 + e^2) (edge 1).
    #[test]
    fn a_tilted_square_presses_towards_its_deeper_side() {
        let (c, e) = (0.1, 0.02);
        let p =
            pressure_centre::<f64>(&square(|x| -(c + 2.0 * e * x)), v(0.0, 0.0, 1.0), 0.0).unwrap();
        let xc = c * e / (c * c + e * e);
        assert!(
            (p.point.x - xc).abs() < 1e-15 && p.point.y.abs() < 1e-15,
            "{p:?}"
        );
        assert!((p.depth - (c * c + e * e) / c).abs() < 1e-15, "{p:?}");
    }

    /// One point below: a point contact of its depth, no spread.
    #[test]
    fn one_point_below_is_a_point_contact() {
        let tri = [v(0.0, 0.0, -0.3), v(1.0, 0.0, 0.1), v(0.0, 1.0, 0.2)];
        let p = pressure_centre::<f64>(&tri, v(0.0, 0.0, 1.0), 0.0).unwrap();
        assert!(
            (p.point - v(0.0, 0.0, -0.15)).length() < 1e-15 && p.spread2 == 0.0,
            "{p:?}"
        );
        assert!((p.depth - 0.3).abs() < 1e-15);
    }

    #[test]
    fn points_above_the_plane_make_no_patch() {
        let tri = [v(0.0, 0.0, 0.1), v(1.0, 0.0, 0.1), v(0.0, 1.0, 0.2)];
        assert!(pressure_centre::<f64>(&tri, v(0.0, 0.0, 1.0), 0.0).is_none());
    }
}
