//! Backends advance a [`crate::engine::model::Model`]'s state. The CPU backend runs
//! the kernels' pure functions over particle indices with rayon; a GPU
//! backend runs the same functions compiled to PTX.

pub mod cpu;
pub mod cuda;
mod cuda_dynamic;
mod cuda_module;
mod device_buf;
pub mod tables;

use std::time::Duration;

use blaze_kernels::contact_model::ContactHistory;
use blaze_kernels::history::NO_PARTNER;
use blaze_kernels::math::{to_f64x3, v3};
use blaze_kernels::stats::{merge_partial, StatsPartial};
use blaze_kernels::Scalar;

use crate::engine::checkpoint::Checkpoint;
use crate::engine::model::ContactRecord;
use crate::error::{Error, Result};

/// One particle's state in f64, in scene order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleRow {
    pub id: u32,
    pub ptype: u32,
    pub pos: [f64; 3],
    pub vel: [f64; 3],
    /// (w, x, y, z)
    pub quat: [f64; 4],
    pub angvel: [f64; 3],
}

/// System statistics after a step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    pub step: u64,
    pub time: f64,
    pub ke_trans: f64,
    pub ke_rot: f64,
    pub pe_grav: f64,
    /// Particle-particle contacts (pairs).
    pub contacts: u64,
    pub wall_contacts: u64,
    /// Mean particle-particle contacts per particle.
    pub coordination: f64,
    pub max_overlap: f64,
    /// Deepest overlap over the radius of the particle that has it.
    pub max_overlap_ratio: f64,
    pub max_speed: f64,
    pub com: [f64; 3],
    /// Slots (not ids) of the fastest and the most deeply overlapped
    /// particle; [`Backend::row_at_slot`] names them.
    pub fastest_slot: u64,
    pub deepest_slot: u64,
    /// Ill-conditioned polyhedron contacts (near-parallel touching edges),
    /// pairs, and the slot of one particle in one.
    pub near_parallel: u64,
    pub near_parallel_slot: u64,
    /// Particles below the discharge plane or removed there, and their mass.
    pub discharged: u64,
    pub discharged_mass: f64,
    /// Discharge rate over the scene's window (kg/s); filled in by the run
    /// loop, which keeps the history.
    pub flow_rate: f64,
    /// Device-side launches of the dynamic narrow phase that failed since
    /// the start (their pairs were evaluated by the parent instead).
    pub launch_failures: u64,
    /// Contacts (counted from each particle's side) that found no slot in
    /// the contact store, and the slot of one particle with one.
    pub history_overflow: u64,
    pub history_overflow_slot: u64,
}

/// Wall time spent in each phase of the step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// Hash, sort, gather, cell ranges.
    pub sort: Duration,
    /// Particle-particle contacts.
    pub contact: Duration,
    /// Walls and body forces.
    pub world: Duration,
    /// Drift and kick.
    pub integrate: Duration,
    /// Grid rebuilds (sorts) in the time measured.
    pub rebuilds: u64,
}

impl PhaseTimes {
    pub fn total(&self) -> Duration {
        self.sort + self.contact + self.world + self.integrate
    }
}

/// Particles per statistics partial sum; fixed so that totals do not
/// depend on the thread count or the device.
pub const STATS_CHUNK: usize = 256;

/// Sums partials in order.
pub fn reduce_partials(partials: &[StatsPartial]) -> StatsPartial {
    let mut t = StatsPartial::default();
    for p in partials {
        merge_partial(&mut t, p);
    }
    t
}

/// The reported statistics from the reduced partial sums.
pub fn step_stats(t: &StatsPartial, n: usize, step: u64, dt: f64) -> StepStats {
    StepStats {
        step,
        time: step as f64 * dt,
        ke_trans: t.ke_trans,
        ke_rot: t.ke_rot,
        pe_grav: t.pe_grav,
        contacts: t.contacts / 2,
        wall_contacts: t.wall_contacts,
        coordination: if n > 0 {
            t.contacts as f64 / n as f64
        } else {
            0.0
        },
        max_overlap: t.max_overlap,
        max_overlap_ratio: t.max_overlap_ratio,
        max_speed: t.max_speed,
        com: if t.mass > 0.0 {
            t.moment.map(|x| x / t.mass)
        } else {
            [0.0; 3]
        },
        fastest_slot: t.fastest_slot,
        deepest_slot: t.deepest_slot,
        near_parallel: t.near_parallel.div_ceil(2),
        near_parallel_slot: t.near_parallel_slot,
        discharged: t.discharged,
        discharged_mass: t.discharged_mass,
        flow_rate: 0.0,
        launch_failures: 0,
        history_overflow: t.history_overflow,
        history_overflow_slot: t.history_overflow_slot,
    }
}

pub trait Backend {
    /// Device and precision, for reports.
    fn describe(&self) -> String;
    fn n_particles(&self) -> usize;
    /// Steps taken so far.
    fn steps_done(&self) -> u64;
    /// Advances one step.
    fn step(&mut self) -> Result<()>;
    /// Statistics of the current state (after the last force evaluation).
    fn stats(&mut self) -> Result<StepStats>;
    /// Every particle, in scene order.
    fn snapshot(&mut self) -> Result<Vec<ParticleRow>>;
    /// The given particles, in the order given.
    fn trace(&mut self, ids: &[u32]) -> Result<Vec<ParticleRow>>;
    /// The particle in a state slot (as [`StepStats`] reports them).
    fn row_at_slot(&mut self, slot: u64) -> Result<ParticleRow>;
    /// Starts the live view's frame of the current state: its statistics
    /// and its particle arrays, quantized where the state lives
    /// ([`blaze_kernels::frame`]): `PARTICLE_BYTES` a particle in the
    /// frame's layout and id order, positions over `domain`, speeds over
    /// `[0, max_speed]`. Cheaper than a snapshot: no f64 rows, no sort, and
    /// on the GPU one copy of 14 bytes a particle, which runs behind the
    /// steps launched after it until [`Self::frame_take`] collects it.
    fn frame_start(&mut self, domain: ([f64; 3], [f64; 3]), max_speed: f32) -> Result<()>;
    /// The frame last started, once it is back: at once with `wait`, else
    /// only if its copies have finished (`None` until then, or when none
    /// was started, and `bytes` untouched). Its arrays replace `bytes`'
    /// contents, in its capacity where that suffices (the live view hands
    /// in a recycled buffer). Its statistics are [`Self::stats`]' of the
    /// state it was started on, with no launch-failure count; a
    /// non-finite state is left to the run's own statistics to report.
    fn frame_take(&mut self, wait: bool, bytes: &mut Vec<u8>) -> Result<Option<StepStats>>;
    /// How long the last frame taken held the device's stream (its kernel
    /// and copies), which the steps queued after it waited behind. Zero
    /// where a frame is built on the run's own thread, whose time the
    /// caller measures.
    fn frame_device_time(&self) -> std::time::Duration {
        std::time::Duration::ZERO
    }
    /// [`Self::frame_start`]'s arrays, waited for.
    fn frame_arrays(&mut self, domain: ([f64; 3], [f64; 3]), max_speed: f32) -> Result<Vec<u8>> {
        self.frame_start(domain, max_speed)?;
        let mut bytes = Vec::new();
        self.frame_take(true, &mut bytes)?
            .ok_or_else(|| Error::Backend("a frame started was not handed back".into()))?;
        Ok(bytes)
    }
    fn phase_times(&self) -> PhaseTimes;
    fn reset_phase_times(&mut self);
    /// Steering: opens every mesh gate now, whatever time the scene gave
    /// it (applied before the next step).
    fn open_gates_now(&mut self) -> Result<()>;
    /// Steering: gravity from the next step on (m/s²).
    fn set_gravity(&mut self, g: [f64; 3]) -> Result<()>;
    /// The contact store's records, by particle id (none without one).
    fn contact_store(&mut self) -> Result<Vec<ContactRecord>>;
    /// Everything the next step depends on, as it is now (see
    /// [`crate::engine::checkpoint`]); taken after a step.
    fn checkpoint(&mut self) -> Result<Checkpoint>;
}

/// The records of a contact store's rows (`slots` per state slot, `id`
/// giving each slot's particle), sorted by particle id, in f64.
pub fn store_records<R: Scalar>(
    rows: &[ContactHistory<R>],
    slots: usize,
    id: &[u32],
) -> Vec<ContactRecord> {
    let mut out: Vec<ContactRecord> = rows
        .chunks(slots.max(1))
        .zip(id)
        .flat_map(|(row, &id)| {
            row.iter()
                .filter(|h| h.partner != NO_PARTNER)
                .map(move |h| ContactRecord {
                    id,
                    history: ContactHistory {
                        shear: v3::<f64>(to_f64x3::<R>(h.shear)),
                        roll: v3::<f64>(to_f64x3::<R>(h.roll)),
                        twist: h.twist.to_f64(),
                        partner: h.partner,
                    },
                })
        })
        .collect();
    out.sort_by_key(|r| r.id);
    out
}

/// Rows of `slots` records per particle in scene order, holding `records`
/// (a particle's beyond `slots` are dropped, as a full row drops them).
pub fn store_rows<R: Scalar>(
    records: &[ContactRecord],
    n: usize,
    slots: usize,
) -> Vec<ContactHistory<R>> {
    let mut rows = vec![ContactHistory::<R>::ZERO; n * slots];
    let mut used = vec![0usize; n];
    for r in records {
        let k = r.id as usize;
        let Some(u) = used.get_mut(k) else { continue };
        if *u < slots {
            let h = &r.history;
            rows[k * slots + *u] = ContactHistory {
                shear: v3::<R>(to_f64x3::<f64>(h.shear)),
                roll: v3::<R>(to_f64x3::<f64>(h.roll)),
                twist: R::lit(h.twist),
                partner: h.partner,
            };
            *u += 1;
        }
    }
    rows
}
