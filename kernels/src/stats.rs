//! Per-particle terms of the recorded statistics. The host (or a GPU
//! reduction) sums them in a fixed order.

use crate::discharge::{below, REMOVED};
use crate::forces::ContactSum;
use crate::history::overflow;
use crate::math::{Rotation, Scalar, TypeId, Vector3, Q, V3};
use crate::params::{ParticleType, Plane};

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

/// Sums of one chunk of particles, in f64 whatever the state's precision.
/// Backends reduce fixed chunks in a fixed order, so totals do not depend on
/// the thread count.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StatsPartial {
    pub ke_trans: f64,
    pub ke_rot: f64,
    pub pe_grav: f64,
    pub max_overlap: f64,
    pub max_overlap_ratio: f64,
    pub max_speed: f64,
    pub mass: f64,
    pub moment: [f64; 3],
    pub contacts: u64,
    pub wall_contacts: u64,
    /// Particles with a non-finite position or velocity.
    pub non_finite: u64,
    /// Slot of the fastest particle, and of the one with the deepest
    /// overlap for its radius (for messages naming them).
    pub fastest_slot: u64,
    pub deepest_slot: u64,
    /// Ill-conditioned (near-parallel edge) contacts, counted from both
    /// sides, and the slot of one particle in one.
    pub near_parallel: u64,
    pub near_parallel_slot: u64,
    /// Particles below the discharge plane or removed there, and their mass.
    pub discharged: u64,
    pub discharged_mass: f64,
    /// Contacts that found no slot in the contact store (evaluated from a
    /// fresh record, not kept), and the slot of one particle with one.
    pub history_overflow: u64,
    pub history_overflow_slot: u64,
}

// SAFETY: repr(C) of 8-byte fields only: no padding.
unsafe impl bytemuck::Zeroable for StatsPartial {}
unsafe impl bytemuck::Pod for StatsPartial {}

/// The arrays the statistics read.
#[derive(Clone, Copy)]
pub struct StatsInputs<'a, R: Scalar> {
    pub pos: &'a [V3<R>],
    pub vel: &'a [V3<R>],
    pub quat: &'a [Q<R>],
    pub angvel: &'a [V3<R>],
    pub ptype: &'a [TypeId],
    pub sums: &'a [ContactSum<R>],
    pub types: &'a [ParticleType<R>],
    pub gravity: V3<R>,
    /// Particles below it count as discharged (when `count_discharge`).
    pub discharge: Plane<R>,
    pub count_discharge: bool,
    /// Contact-store slots per particle; 0 without a store.
    pub history_slots: u32,
}

/// Partial sums over particles `start..end`.
#[inline(always)]
pub fn chunk_partial<R: Scalar>(
    start: usize,
    end: usize,
    inp: &StatsInputs<'_, R>,
) -> StatsPartial {
    let mut p = StatsPartial::default();
    let mut i = start;
    while i < end {
        let k = i;
        i += 1;
        let (Some(&pos), Some(&vel), Some(&q), Some(&w), Some(&t), Some(sum)) = (
            inp.pos.get(k),
            inp.vel.get(k),
            inp.quat.get(k),
            inp.angvel.get(k),
            inp.ptype.get(k),
            inp.sums.get(k),
        ) else {
            continue;
        };
        if t & REMOVED != 0 {
            // Removed: counted, and its potential energy kept, so that the
            // energy guard's bound stays valid (see crate::discharge).
            if let Some(ty) = inp.types.get((t & !REMOVED) as usize) {
                p.discharged += 1;
                p.discharged_mass += ty.mass.to_f64();
                p.pe_grav += (-(ty.mass * inp.gravity.dot(pos))).to_f64();
            }
            continue;
        }
        let Some(ty) = inp.types.get(t as usize) else {
            continue;
        };
        if inp.count_discharge && below(pos, &inp.discharge) {
            p.discharged += 1;
            p.discharged_mass += ty.mass.to_f64();
        }
        if !(pos.is_finite() && vel.is_finite() && w.is_finite()) {
            p.non_finite += 1;
            continue;
        }
        let e = particle_energy(pos, vel, q, w, ty, inp.gravity);
        p.ke_trans += e.ke_trans.to_f64();
        p.ke_rot += e.ke_rot.to_f64();
        p.pe_grav += e.pe_grav.to_f64();
        let speed = e.speed.to_f64();
        if speed > p.max_speed {
            p.max_speed = speed;
            p.fastest_slot = k as u64;
        }
        let d = sum.max_overlap.to_f64();
        if d > p.max_overlap {
            p.max_overlap = d;
        }
        let ratio = d / ty.radius.to_f64();
        if ratio > p.max_overlap_ratio {
            p.max_overlap_ratio = ratio;
            p.deepest_slot = k as u64;
        }
        p.contacts += sum.contacts as u64;
        p.wall_contacts += sum.wall_contacts as u64;
        if sum.near_parallel > 0 && p.near_parallel == 0 {
            p.near_parallel_slot = k as u64;
        }
        p.near_parallel += sum.near_parallel as u64;
        if inp.history_slots > 0 {
            let lost = overflow(sum.records(), sum.wall_contacts, inp.history_slots);
            if lost > 0 && p.history_overflow == 0 {
                p.history_overflow_slot = k as u64;
            }
            p.history_overflow += lost as u64;
        }
        let m = ty.mass.to_f64();
        p.mass += m;
        p.moment[0] += m * pos.x().to_f64();
        p.moment[1] += m * pos.y().to_f64();
        p.moment[2] += m * pos.z().to_f64();
    }
    p
}

/// Adds `b` into `a`.
#[inline(always)]
pub fn merge_partial(a: &mut StatsPartial, b: &StatsPartial) {
    a.ke_trans += b.ke_trans;
    a.ke_rot += b.ke_rot;
    a.pe_grav += b.pe_grav;
    a.max_overlap = if b.max_overlap > a.max_overlap {
        b.max_overlap
    } else {
        a.max_overlap
    };
    if b.max_overlap_ratio > a.max_overlap_ratio {
        a.max_overlap_ratio = b.max_overlap_ratio;
        a.deepest_slot = b.deepest_slot;
    }
    if b.max_speed > a.max_speed {
        a.max_speed = b.max_speed;
        a.fastest_slot = b.fastest_slot;
    }
    a.mass += b.mass;
    a.moment[0] += b.moment[0];
    a.moment[1] += b.moment[1];
    a.moment[2] += b.moment[2];
    a.contacts += b.contacts;
    a.wall_contacts += b.wall_contacts;
    a.non_finite += b.non_finite;
    if b.near_parallel > 0 && a.near_parallel == 0 {
        a.near_parallel_slot = b.near_parallel_slot;
    }
    a.near_parallel += b.near_parallel;
    a.discharged += b.discharged;
    a.discharged_mass += b.discharged_mass;
    if b.history_overflow > 0 && a.history_overflow == 0 {
        a.history_overflow_slot = b.history_overflow_slot;
    }
    a.history_overflow += b.history_overflow;
}
