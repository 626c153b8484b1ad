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
//!
//! A contact that begins or ends inside a step takes the impulse the law
//! gives over the part of the step it touches ([`window`]), instead of the
//! force at the step's depth for the whole step: the dashpot's force jumps
//! where a contact begins and ends, and at the automatic step a strongly
//! damped contact lasts some 30 steps, so where in a step those fell
//! decided the rebound by several per cent (docs/physics.md, "Contacts
//! that begin and end inside a step").

use crate::math::{Scalar, Vector3, V3};
use crate::params::ContactParams;

/// Geometry of one contact between body 1 and body 2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactGeom<R: Scalar> {
    /// Unit normal from body 1 towards body 2.
    pub normal12: V3<R>,
    /// The depth delta the contact law loads by: the penetration depth,
    /// or for a polyhedron patch the depth its points' shared stiffness
    /// adds up to ([`pressure_centre`](crate::query::pressure_centre)).
    /// Negative (a gap) for a near contact of spheres, one within the
    /// margin that lets the law see a step it touches for part of
    /// ([`window`]).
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

/// The part of a step a contact touches for. The force at step `k` stands
/// for the impulse over `[t_k - dt/2, t_k + dt/2]` (velocity Verlet is the
/// central difference `x_(k+1) - 2 x_k + x_(k-1) = a_k dt^2`). With the
/// depth linear in time at closing speed `vn` over that window, a contact
/// whose depth lies within half the window's sweep `|vn| dt` of zero
/// touches for part of it: from the crossing to the window's deeper edge,
/// where the depth is `reach`. A contact that is not yet, or no longer,
/// touching at the step (depth down to minus half the sweep) thereby gets
/// its share too, so the kernels hand the law such near contacts of
/// spheres ([`contact_sphere_sphere`](crate::query::contact_sphere_sphere)'s
/// margin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Window<R: Scalar> {
    /// Touching for the whole step.
    Whole,
    /// Touching from the crossing to the edge where the depth is `reach`,
    /// for `reach / |vn|`; `sweep = |vn| dt`.
    Part { reach: R, sweep: R },
    /// Not touching within the step.
    Apart,
}

/// The largest margin of a near contact of two spheres, as a fraction of
/// their reach (the sum of the radii), so that a pair further apart is no
/// contact without a read of the partner's motion. It cuts a near contact
/// short only where the spheres close by more than a tenth of their reach
/// in a step: at the automatic step, in an impact whose overlap would
/// pass half the reach (four times what the overlap guard allows), and
/// at the critical step, one past a twentieth. Such a contact begins at
/// the next step, as before near contacts.
pub const NEAR_MARGIN: f64 = 0.05;

/// The [`Window`] of a contact at `depth` (negative: a gap) closing at
/// `vn` (either sign) over a step `dt`; `dt = 0` takes a contact as it
/// is at the step (touching for the whole step when `depth > 0`).
#[inline(always)]
pub fn window<R: Scalar>(depth: R, vn: R, dt: R) -> Window<R> {
    // No sweep at dt = 0 (so a pass compiled without the window folds
    // the rest away).
    let half = if dt > R::ZERO {
        vn.abs() * dt * R::HALF
    } else {
        R::ZERO
    };
    if depth > R::ZERO && depth >= half {
        Window::Whole
    } else if depth > -half {
        Window::Part {
            reach: depth + half,
            sweep: half + half,
        }
    } else {
        Window::Apart
    }
}

/// Whether a near contact at `depth` closing at `vn` lies outside the
/// [`window`] of a step `dt`, so that it has no force and keeps no record
/// (a record would carry a damping-made spring into the touch that
/// follows); never with `dt = 0`, a contact as it is at the step.
#[inline(always)]
pub fn misses_window<R: Scalar>(depth: R, vn: R, dt: R) -> bool {
    dt > R::ZERO && window(depth, vn, dt) == Window::Apart
}

/// The linear law's normal force `K delta + eta vn`, as the step's mean
/// over its [`window`]: for part of a step, `(K reach^2 / 2 + eta vn
/// reach) / sweep`, the spring's and the dashpot's integrals over a depth
/// growing linearly from 0 to `reach`. Returns the spring's part and the
/// dashpot's.
#[inline(always)]
pub fn linear_normal<R: Scalar>(kn: R, eta: R, depth: R, vn: R, dt: R) -> (R, R) {
    match window(depth, vn, dt) {
        Window::Whole => (kn * depth, eta * vn),
        Window::Part { reach, sweep } => (
            kn * reach * reach * R::HALF / sweep,
            eta * vn * reach / sweep,
        ),
        Window::Apart => (R::ZERO, R::ZERO),
    }
}

/// Force on body 1, given the velocity of body 1's material point at the
/// contact relative to body 2's (`vel12 = v1 - v2`, each with omega x r),
/// over the [`window`] of a step `dt` (0: the contact as it is).
#[inline(always)]
pub fn contact_force<R: Scalar, const FRICTION: bool>(
    c: &ContactGeom<R>,
    vel12: V3<R>,
    p: &ContactParams<R>,
    dt: R,
) -> V3<R> {
    let vn = vel12.dot(c.normal12);
    let (spring, dashpot) = linear_normal(p.kn, p.eta, c.depth, vn, dt);
    let mut f = c.normal12 * (-(spring + dashpot));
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
