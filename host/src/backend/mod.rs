//! Backends advance a [`crate::model::Model`]'s state. The CPU backend runs
//! the kernels' pure functions over particle indices with rayon; a GPU
//! backend runs the same functions compiled to PTX.

pub mod cpu;

use std::time::Duration;

use crate::error::Result;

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
}

impl PhaseTimes {
    pub fn total(&self) -> Duration {
        self.sort + self.contact + self.world + self.integrate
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
    fn phase_times(&self) -> PhaseTimes;
    fn reset_phase_times(&mut self);
}
