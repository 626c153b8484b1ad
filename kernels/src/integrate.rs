//! Time integration (section 3.2): velocity Verlet for translation (eqs. 5-6),
//! forward Euler for angular velocity (eq. 7) and the quaternion update
//! (eq. 8), one particle per call.

use crate::math::{Rotation, Scalar, Vector3, Q, V3};
use crate::params::ParticleType;

/// Eq. 5: `x_k = x + v dt + a dt^2 / 2`.
#[inline(always)]
pub fn drift<R: Scalar>(x: V3<R>, v: V3<R>, a: V3<R>, dt: R) -> V3<R> {
    x + v * dt + a * (R::HALF * dt * dt)
}

/// Eq. 5 with compensated summation: `x + carry` is the position, `x` its
/// nearest value in `R` and `carry` the rest, under half an ulp of `x`.
/// Returns the new pair.
///
/// Plain [`drift`] in f32 drops any advance below half an ulp of the
/// position: 3e-8 m near 0.75 m, so a bead there at dt = 2e-6 s did not
/// move until it fell at 15 mm/s, and slow creep at small steps is lost
/// the same way. Here what rounding drops is kept and added to the next
/// advance. The error is Knuth's TwoSum, exact in any rounding-to-nearest
/// arithmetic; it has no product, so no FMA contraction can alter it.
#[inline(always)]
pub fn drift_compensated<R: Scalar>(
    x: V3<R>,
    carry: V3<R>,
    v: V3<R>,
    a: V3<R>,
    dt: R,
) -> (V3<R>, V3<R>) {
    let dx = v * dt + a * (R::HALF * dt * dt) + carry;
    let x_new = x + dx;
    let dx_kept = x_new - x;
    let x_kept = x_new - dx_kept;
    (x_new, (x - x_kept) + (dx - dx_kept))
}

/// Eq. 6: `v_k = v + (a_old + a_new) dt / 2`.
#[inline(always)]
pub fn kick<R: Scalar>(v: V3<R>, a_old: V3<R>, a_new: V3<R>, dt: R) -> V3<R> {
    v + (a_old + a_new) * (R::HALF * dt)
}

/// Linear acceleration from the net contact force and gravity.
#[inline(always)]
pub fn acceleration<R: Scalar>(force: V3<R>, inv_mass: R, gravity: V3<R>) -> V3<R> {
    force * inv_mass + gravity
}

/// Angular acceleration `I_w^-1 (torque - w x I_w w)` with the world-frame
/// inertia `I_w = R I_body R^T` taken from the orientation, as the paper
/// does, rather than stored. `ISOTROPIC` (spheres) skips the rotations and the
/// gyroscopic term, which vanishes for an isotropic body.
#[inline(always)]
pub fn angular_acceleration<R: Scalar, const ISOTROPIC: bool>(
    q: Q<R>,
    w: V3<R>,
    torque: V3<R>,
    ty: &ParticleType<R>,
) -> V3<R> {
    if ISOTROPIC {
        return torque * ty.inv_inertia.x();
    }
    let w_body = q.inverse_rotate(w);
    let torque_body = q.inverse_rotate(torque);
    let gyro = w_body.cross(ty.inertia * w_body);
    q.rotate(ty.inv_inertia * (torque_body - gyro))
}

/// Eq. 7: `w_k = w + alpha dt`.
#[inline(always)]
pub fn spin<R: Scalar>(w: V3<R>, alpha: V3<R>, dt: R) -> V3<R> {
    w + alpha * dt
}

/// Eq. 8 with the time step and half angle that the paper's `dq` leaves out:
/// `dq = (cos(|w| dt/2), sin(|w| dt/2) w/|w|)`. `w` is in the world frame,
/// so `dq` multiplies from the left: `q_k = dq q_(k-1)`, renormalised.
#[inline(always)]
pub fn rotate_orientation<R: Scalar>(q: Q<R>, w: V3<R>, dt: R) -> Q<R> {
    let w_len = w.length();
    if !(w_len > R::ZERO) {
        return q;
    }
    let half = R::HALF * w_len * dt;
    let axis = w * (half.sin() / w_len);
    let dq = Q::<R>::from_wxyz(half.cos(), axis.x(), axis.y(), axis.z());
    normalize_quat::<R>(dq.compose(q))
}

/// Unit quaternion in the direction of `q`; the identity for a zero one.
#[inline(always)]
pub fn normalize_quat<R: Scalar>(q: Q<R>) -> Q<R> {
    let [w, x, y, z] = q.wxyz();
    let len = (w * w + x * x + y * y + z * z).sqrt();
    if !(len > R::ZERO) {
        return Q::<R>::IDENTITY;
    }
    let inv = R::ONE / len;
    Q::<R>::from_wxyz(w * inv, x * inv, y * inv, z * inv)
}

/// The end of a step for one particle: eq. 6 with the new acceleration from
/// `force`, then (with `ROTATION`) eqs. 7-8. `acc` becomes `a_k`.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "one particle's state arrays, each passed by itself as the GPU entry reads them"
)]
pub fn kick_particle<R: Scalar, const ROTATION: bool, const ISOTROPIC: bool>(
    vel: &mut V3<R>,
    acc: &mut V3<R>,
    angvel: &mut V3<R>,
    quat: &mut Q<R>,
    ty: &ParticleType<R>,
    force: V3<R>,
    torque: V3<R>,
    gravity: V3<R>,
    dt: R,
) {
    let a_new = acceleration(force, ty.inv_mass, gravity);
    *vel = kick(*vel, *acc, a_new, dt);
    *acc = a_new;
    if ROTATION {
        let alpha = angular_acceleration::<R, ISOTROPIC>(*quat, *angvel, torque, ty);
        *angvel = spin(*angvel, alpha, dt);
        *quat = rotate_orientation::<R>(*quat, *angvel, dt);
    }
}
