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
    /// Penetration depth delta (> 0).
    pub depth: R,
    /// Contact point (world frame).
    pub point: V3<R>,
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
