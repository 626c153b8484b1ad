//! Per-particle terms of the recorded statistics. The host (or a GPU
//! reduction) sums them in a fixed order.

use crate::math::{Rotation, Scalar, Vector3, Q, V3};
use crate::params::ParticleType;

/// Energy and speed of one particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnergyTerms<R: Scalar> {
    /// `m |v|^2 / 2` (J).
    pub ke_trans: R,
    /// `w . I_w w / 2` (J).
    pub ke_rot: R,
    /// `-m g . x` (J), zero at the origin.
    pub pe_grav: R,
    pub speed: R,
}

#[inline(always)]
pub fn particle_energy<R: Scalar>(
    pos: V3<R>,
    vel: V3<R>,
    q: Q<R>,
    w: V3<R>,
    ty: &ParticleType<R>,
    gravity: V3<R>,
) -> EnergyTerms<R> {
    let w_body = q.inverse_rotate(w);
    EnergyTerms {
        ke_trans: R::HALF * ty.mass * vel.length_squared(),
        ke_rot: R::HALF * w_body.dot(ty.inertia * w_body),
        pe_grav: -ty.mass * gravity.dot(pos),
        speed: vel.length(),
    }
}
