//! The history-free contact force law of the paper's section 3.1, shared by
//! particle-particle and particle-wall contacts.
//!
//! Normal force (eq. 2): `F_N = -(K_N delta + eta v_n) n`, with the damping
//! on the *normal* relative velocity only. Eq. 2 as printed damps the full
//! relative velocity; that adds a tangential viscous force outside the
//! Coulomb limit of eq. 3 (so a sliding contact could resist more than
//! `mu F_N`) and breaks the closed-form restitution coefficient. The normal
//! force is not clamped at zero, as in eq. 2: the dashpot may pull briefly
//! as a contact opens, which is what makes `e = exp(-pi zeta / sqrt(1 - zeta^2))`
//! exact.
//!
//! Tangential force (eq. 3): `F_T = -min(mu K_N delta, gamma |v_T|) v_T/|v_T|`,
//! zero when `|v_T| = 0`.

use crate::math::{Scalar, Vector3, V3};
use crate::params::ContactParams;

/// Geometry of one contact between body 1 and body 2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactGeom<R: Scalar> {
    /// Unit normal from body 1 towards body 2.
    pub normal12: V3<R>,
    /// The depth delta (> 0) the contact law loads by: the penetration
    /// depth, or for a polyhedron patch the depth its points' shared
    /// stiffness adds up to ([`pressure_centre`](crate::query::pressure_centre)).
    pub depth: R,
    /// The penetration depth (the bodies' overlap along the normal), as
    /// the statistics report it.
    pub overlap: R,
    /// Contact point (world frame).
    pub point: V3<R>,
    /// A patch's second moment about `point` per tangent axis (m^2), its
    /// points weighted by their share of the stiffness: the lever of the
    /// patch's damping against rocking ([`rocking_damping`]). 0 for a
    /// point contact.
    pub spread2: R,
}

/// The damping moment on body 1 of a patch rocking at `omega12` (body 1's
/// angular velocity relative to body 2's) on normal `n`: each point of the
/// patch damps its own normal velocity with its share of `eta`, which
/// about the resultant's point is `-eta spread2 omega12` in the tangent
/// plane. A resultant at one point damps only its own normal velocity, and
/// a face rocking about it would not be damped at all.
#[inline(always)]
pub fn rocking_damping<R: Scalar>(c: &ContactGeom<R>, omega12: V3<R>, eta: R) -> V3<R> {
    let n = c.normal12;
    let rock = omega12 - n * omega12.dot(n);
    rock * (-eta * c.spread2)
}

/// Force on body 1, given the velocity of body 1's material point at the
/// contact relative to body 2's (`vel12 = v1 - v2`, each with omega x r).
#[inline(always)]
pub fn contact_force<R: Scalar, const FRICTION: bool>(
    c: &ContactGeom<R>,
    vel12: V3<R>,
    p: &ContactParams<R>,
) -> V3<R> {
    let vn = vel12.dot(c.normal12);
    let spring = p.kn * c.depth;
    let mut f = c.normal12 * (-(spring + p.eta * vn));
    if FRICTION {
        let vt = vel12 - c.normal12 * vn;
        let vt_len = vt.length();
        if vt_len > R::ZERO {
            let mag = (p.mu * spring).min(p.gamma * vt_len);
            f -= vt * (mag / vt_len);
        }
    }
    f
}

/// Velocity predicted at the end of the step, `v + a dt`, used wherever a
/// force depends on velocity. Velocity Verlet needs `a_k` before `v_k` is
/// known; evaluating velocity-dependent forces at this explicit predictor
/// keeps the scheme second order (at the half-step velocity it drops to
/// first order, which is the paper's Fig. 13 behaviour).
#[inline(always)]
pub fn predicted_velocity<R: Scalar>(v: V3<R>, a: V3<R>, dt: R) -> V3<R> {
    v + a * dt
}

/// Quadratic air drag `F = -alpha |v| v`.
#[inline(always)]
pub fn drag_force<R: Scalar>(v: V3<R>, alpha: R) -> V3<R> {
    v * (-alpha * v.length())
}
