//! Run-time guards: the failures an explicit DEM step can run into, each
//! detected from the statistics and reported with its cause, the step and
//! the particle, instead of passing silently.
//!
//! - Energy blow-up (a time step above the stable one, forced past the
//!   load-time check): no source in a scene adds energy (walls are fixed,
//!   gravity is conservative, damping, friction and drag dissipate), so the
//!   kinetic energy can never exceed the initial kinetic energy plus the
//!   potential energy released. An unstable scheme breaks that bound.
//! - Tunnelling: a particle moving more than half the smallest radius in
//!   one step can pass through a wall or another particle between steps.
//! - Overlaps so deep that the binary-contact model breaks.
//! - NaN or Inf in the state (reported by the backend's statistics).
//! - Ill-conditioned polyhedron contacts (near-parallel touching edges):
//!   a warning, once, since the run stays stable but the contact normal of
//!   that pair is ambiguous.

use crate::backend::{Backend, StepStats};
use crate::engine::checkpoint::GuardBalance;
use crate::engine::model::Model;
use crate::error::{Error, Result};

/// Steps between guard checks (besides the initial state and every stats
/// row): a lasting failure is reported at most this many steps after it
/// appears. The checks sample the state, so a burst of speed shorter than
/// this (a particle flung and stopped within 10 steps) can pass between
/// them.
pub const GUARD_INTERVAL: u64 = 10;
/// Slack on the energy bound: velocity Verlet's energy oscillates by about
/// (w dt)^2 / 4 inside contacts, 1 % at the default step.
pub const ENERGY_SLACK: f64 = 0.1;
/// Absolute slack, relative to the scene's energy scale (initial kinetic
/// plus |potential|): the potential energy is summed from f32 positions,
/// so early in a large scene the energy released (a few ulps of height per
/// particle, summed over a million) is below its rounding. Measured: the
/// million-polyhedra packing read 8e-4 J more kinetic energy than released
/// after 10 steps of free fall, on a scale of 1.3e4 J (6e-8 of it).
pub const ROUNDING_SLACK: f64 = 1e-6;
/// Largest step-wise travel, as a fraction of the smallest radius.
pub const TRAVEL_LIMIT: f64 = 0.5;
/// Deepest overlap, as a fraction of the radius, before the contact model
/// is no longer a binary contact of two slightly deformed bodies: the
/// default of `simulation.overlap_limit` (soft benchmark scenes, MFIX's
/// DEM01/02, run near a radius on purpose).
pub const OVERLAP_LIMIT: f64 = 0.25;

pub struct Guard {
    ke0: f64,
    pe0: f64,
    scale: f64,
    dt: f64,
    min_radius: f64,
    overlap_limit: f64,
    /// Warnings so far (each cause once).
    pub warnings: Vec<String>,
    warned_parallel: bool,
    warned_overflow: bool,
    warned_launches: bool,
}

impl Guard {
    pub fn new(model: &Model, initial: &StepStats) -> Self {
        let ke0 = initial.ke_trans + initial.ke_rot;
        Guard {
            ke0,
            pe0: initial.pe_grav,
            scale: ke0 + initial.pe_grav.abs(),
            dt: model.dt,
            min_radius: model
                .types
                .iter()
                .map(|t| t.radius)
                .fold(f64::INFINITY, f64::min),
            overlap_limit: model.overlap_limit,
            warnings: Vec::new(),
            warned_parallel: false,
            warned_overflow: false,
            warned_launches: false,
        }
    }

    /// The energy balance so far, for a checkpoint.
    pub fn balance(&self) -> GuardBalance {
        GuardBalance {
            ke0: self.ke0,
            pe0: self.pe0,
            scale: self.scale,
        }
    }

    /// Goes on with a checkpoint's energy balance (a resumed run's guard
    /// bounds the energy as the unbroken run's did).
    pub fn continue_from(&mut self, b: GuardBalance) {
        (self.ke0, self.pe0, self.scale) = (b.ke0, b.pe0, b.scale);
    }

    /// Takes `s` as the new start of the energy balance: steering (tilted
    /// gravity, an opened gate) changes what the scene can release.
    pub fn rebase(&mut self, s: &StepStats) {
        self.ke0 = s.ke_trans + s.ke_rot;
        self.pe0 = s.pe_grav;
        self.scale = self.ke0 + s.pe_grav.abs();
    }

    /// Checks the statistics of the current step.
    pub fn check(&mut self, s: &StepStats, b: &mut dyn Backend) -> Result<()> {
        let ke = s.ke_trans + s.ke_rot;
        let available = self.ke0 + (self.pe0 - s.pe_grav);
        if ke > (1.0 + ENERGY_SLACK) * available + ROUNDING_SLACK * self.scale {
            let r = b.row_at_slot(s.fastest_slot)?;
            return Err(Error::Simulation {
                step: s.step,
                reason: format!(
                    "energy blow-up: kinetic energy {ke:.4e} J exceeds the {available:.4e} J the scene can have \
                     released; the time step {:.3e} s is unstable (fastest: particle {} at {:.3e} m/s, position {:?})",
                    self.dt, r.id, s.max_speed, r.pos
                ),
            });
        }
        let travel = s.max_speed * self.dt;
        if travel > TRAVEL_LIMIT * self.min_radius {
            let r = b.row_at_slot(s.fastest_slot)?;
            return Err(Error::Simulation {
                step: s.step,
                reason: format!(
                    "tunnelling: particle {} moves {travel:.3e} m per step ({:.3e} m/s), more than {TRAVEL_LIMIT} of the \
                     smallest radius {:.3e} m; it can pass through walls and particles. Reduce dt",
                    r.id, s.max_speed, self.min_radius
                ),
            });
        }
        if s.max_overlap_ratio > self.overlap_limit {
            let r = b.row_at_slot(s.deepest_slot)?;
            return Err(Error::Simulation {
                step: s.step,
                reason: format!(
                    "overlap too deep: particle {} overlaps by {:.3} of its radius (limit {}, simulation.overlap_limit); the \
                     binary-contact model no longer holds. Stiffen the contacts or reduce the load",
                    r.id, s.max_overlap_ratio, self.overlap_limit
                ),
            });
        }
        if s.launch_failures > 0 && !self.warned_launches {
            self.warned_launches = true;
            self.warnings.push(format!(
                "step {}: {} device-side launch(es) of the dynamic narrow phase failed; their pairs ran in \
                 the parent threads instead (correct, slower)",
                s.step, s.launch_failures
            ));
        }
        if s.history_overflow > 0 && !self.warned_overflow {
            self.warned_overflow = true;
            let r = b.row_at_slot(s.history_overflow_slot)?;
            self.warnings.push(format!(
                "step {}: {} contact(s) found no slot in the contact store (particle {} has more contacts than \
                 simulation.contact_slots); they ran without tangential history this step. Raise contact_slots",
                s.step, s.history_overflow, r.id
            ));
        }
        if s.near_parallel > 0 && !self.warned_parallel {
            self.warned_parallel = true;
            let r = b.row_at_slot(s.near_parallel_slot)?;
            self.warnings.push(format!(
                "step {}: {} polyhedron contact(s) between near-parallel edges (within {:.1} degrees), particle {} in \
                 one; their normal is ambiguous and taken from the faces' axis of least penetration",
                s.step,
                s.near_parallel,
                blaze_kernels::query::NEAR_PARALLEL_SIN.asin().to_degrees(),
                r.id
            ));
        }
        Ok(())
    }
}
