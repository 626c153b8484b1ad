use crate::force_law::ContactGeom;
use crate::math::{Scalar, Vector3, V3};

/// Contact of sphere 1 (centre `pos1`, radius `r1`) with sphere 2. The
/// contact point is the middle of the overlap. Coincident centres get the
/// +z normal for the lower index, -z for the other (`first` says which this
/// is), so that the pair still obeys Newton's third law. Spheres apart by
/// less than `margin` are a near contact, of negative depth
/// ([`window`](crate::force_law::window)); 0 for touching ones only.
#[inline(always)]
pub fn contact_sphere_sphere<R: Scalar>(
    pos1: V3<R>,
    r1: R,
    pos2: V3<R>,
    r2: R,
    first: bool,
    margin: R,
) -> Option<ContactGeom<R>> {
    let pos12 = pos2 - pos1;
    let reach = r1 + r2;
    let dist2 = pos12.length_squared();
    let near = reach + margin;
    if !(dist2 < near * near) {
        return None;
    }
    let dist = dist2.sqrt();
    let normal12 = if dist > R::ZERO {
        pos12 / dist
    } else if first {
        V3::<R>::new(R::ZERO, R::ZERO, R::ONE)
    } else {
        V3::<R>::new(R::ZERO, R::ZERO, -R::ONE)
    };
    let depth = reach - dist;
    Some(ContactGeom {
        normal12,
        depth,
        overlap: depth,
        point: pos1 + normal12 * (r1 - depth * R::HALF),
        spread2: R::ZERO,
    })
}
