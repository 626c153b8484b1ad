//! Checks on what the resolver derives from values that are each in range:
//! masses and inertias, contact coefficients, the step and the step count,
//! the energy scale, the extent of the positions in a run's precision and
//! the grid's cell count. A radius of 1e-300 is a positive number, but its
//! mass is zero; a stiffness of 1e300 is too, but its step underflows f32.
//!
//! The kernels run in f32 on the GPU and by default on the CPU, and the
//! f64 reference runs the same scenes, so every scalar they divide by (the
//! radii, masses and inertias, the step, the cell size) must lie within
//! [`KERNEL_MIN`, `KERNEL_MAX`]: f32's normal range with a margin of about
//! a thousand for the products they form. What they only multiply by (the
//! contact coefficients, drag, gravity) and the energy scale must be
//! finite and at most `KERNEL_MAX`; a tiny one rounds to a harmless zero.
//! Positions are checked against the precision itself: their rounding step
//! must be a small part of a radius.

use blaze_kernels::params::ContactParams;

use super::Resolver;
use crate::engine::model::{Model, TypeDef};
use crate::engine::sim::{Device, Precision};
use crate::error::{Error, Result};

/// Smallest magnitude (other than zero) of a scalar the kernels read.
pub const KERNEL_MIN: f64 = 1e-35;
/// Largest magnitude of a scalar the kernels read.
pub const KERNEL_MAX: f64 = 1e35;
/// Most steps a run may take: time is `step * dt` in f64, and a run of
/// more would take years at the fastest step rate measured.
pub const MAX_STEPS: u64 = 1_000_000_000_000;
/// Largest rounding step of a position, as a fraction of the smallest
/// radius: contacts resolve overlaps of about a percent of a radius.
pub const POSITION_RESOLUTION: f64 = 0.01;
/// Most-fold the grid may widen its cells past the cell size to stay
/// under its cell cap (see `engine::grid`): wider, cells hold many
/// particles each and the neighbour search turns quadratic.
pub const MAX_CELL_GROWTH: f64 = 64.0;

/// Whether `x` is zero or a finite magnitude the kernels take.
fn in_kernel_range(x: f64) -> bool {
    x == 0.0 || (x.is_finite() && (KERNEL_MIN..=KERNEL_MAX).contains(&x.abs()))
}

/// Whether `x` is finite and at most [`KERNEL_MAX`] in magnitude: for
/// what the kernels only multiply by, where a tiny value rounds to a
/// harmless zero.
fn below_kernel_max(x: f64) -> bool {
    x.is_finite() && x.abs() <= KERNEL_MAX
}

/// The range in words, for messages.
fn range_words() -> String {
    format!("outside [{KERNEL_MIN:e}, {KERNEL_MAX:e}], the range the kernels are written for")
}

/// The upper bound in words, for messages.
fn max_words() -> String {
    format!("not finite or above {KERNEL_MAX:e}, the largest the kernels are written for")
}

impl Resolver<'_> {
    /// A type's radius, mass and inertia, and their reciprocals.
    pub(super) fn check_type(&self, i: usize, t: &TypeDef) -> Result<()> {
        let quantities = [
            ("bounding radius", "m", t.radius),
            ("mass", "kg", t.mass),
            ("inverse mass", "1/kg", 1.0 / t.mass),
            ("moment of inertia", "kg m^2", min3(t.inertia)),
            ("moment of inertia", "kg m^2", max3(t.inertia)),
            ("inverse inertia", "1/(kg m^2)", 1.0 / min3(t.inertia)),
        ];
        for (what, unit, x) in quantities {
            if !(x > 0.0 && in_kernel_range(x)) {
                return Err(self.bad(
                    format!("particle_type[{i}]"),
                    format!("radius = {:?}, density = {:?}", t.radius, t.density),
                    format!("gives {what} {x:e} {unit}, {}", range_words()),
                ));
            }
        }
        Ok(())
    }

    /// A resolved law's coefficients, named by the fields they come from
    /// in `[[contact]]` entry `ci`; `what` names the pair.
    pub(super) fn check_law(&self, ci: usize, what: &str, p: &ContactParams<f64>) -> Result<()> {
        let quantities = [
            ("stiffness", "normal stiffness K_N", p.kn),
            ("damping", "normal damping", p.eta),
            ("tangential_damping", "tangential damping", p.gamma),
            ("tangential_stiffness", "tangential stiffness", p.kt),
            ("materials", "effective Young's modulus", p.y_eff),
            ("materials", "effective shear modulus", p.g_eff),
            ("materials", "effective mass", p.m_eff),
            ("friction", "friction coefficient", p.mu),
            (
                "rolling_friction",
                "rolling friction coefficient",
                p.roll_mu,
            ),
            ("materials", "rolling radius", p.r_roll),
        ];
        for (field, name, x) in quantities {
            if !below_kernel_max(x) {
                return Err(self.bad(
                    format!("contact[{ci}].{field}"),
                    format!("{name} {x:e}"),
                    format!("for {what}: {}", max_words()),
                ));
            }
        }
        Ok(())
    }

    /// The step count a duration gives at `dt`, at most [`MAX_STEPS`].
    pub(super) fn steps_from(&self, field: &str, given: f64, steps: f64, dt: f64) -> Result<u64> {
        if !(steps <= MAX_STEPS as f64) {
            return Err(self.bad(
                field,
                format!("{given:?}"),
                format!(
                    "gives {steps:e} steps of dt {dt:e} s, more than {MAX_STEPS} ({MAX_STEPS:e})"
                ),
            ));
        }
        Ok(steps.max(1.0) as u64)
    }

    /// What the whole model derives: the step, the energy scale, the
    /// positions' extent in f64 (a run's own precision is checked again
    /// when its backend is built) and the grid's cell count.
    pub(super) fn check_model(&self, m: &Model) -> Result<()> {
        if !(m.dt > 0.0 && in_kernel_range(m.dt)) {
            return Err(self.bad(
                "simulation.dt",
                format!("{:e} s", m.dt),
                format!(
                    "the step (critical step {:e} s) is {}: check the stiffness, density and radius",
                    m.dt_critical,
                    range_words()
                ),
            ));
        }
        if !in_kernel_range(m.cell_size) {
            return Err(self.bad(
                "grid.cell_size",
                format!("{:e}", m.cell_size),
                range_words(),
            ));
        }
        let g = m.gravity.iter().map(|x| x * x).sum::<f64>().sqrt();
        for (field, x) in [("simulation.drag", m.drag), ("simulation.gravity", g)] {
            if !below_kernel_max(x) {
                return Err(self.bad(field, format!("{x:e}"), max_words()));
            }
        }
        if m.steps > MAX_STEPS {
            return Err(self.bad(
                "simulation.steps",
                m.steps,
                format!("more than {MAX_STEPS}"),
            ));
        }
        check_extent(m, Precision::F64)?;
        let (e, id) = energy_scale(m);
        if !below_kernel_max(e) {
            let (vel, angvel) = m
                .particles
                .get(id)
                .map(|p| (p.vel, p.angvel))
                .unwrap_or_default();
            return Err(self.bad(
                format!("particles (id {id})"),
                format!("velocity {vel:?}, angular velocity {angvel:?}"),
                format!(
                    "the energy scale (kinetic, spin and height in gravity; this particle's is the \
                     largest) {e:e} J is {}",
                    max_words()
                ),
            ));
        }
        self.check_cells(m)
    }

    /// The grid's cells at the cell size over the domain, against the cap
    /// the grid widens its cells to stay under.
    fn check_cells(&self, m: &Model) -> Result<()> {
        let (lo, hi) = m.domain;
        let cells: f64 = (0..3)
            .map(|k| ((hi[k] - lo[k]) / m.cell_size).ceil().max(1.0))
            .product();
        let cap = crate::engine::grid::cell_cap(m.n_particles()) as f64;
        let growth = (cells / cap).cbrt();
        if !(growth <= MAX_CELL_GROWTH) {
            return Err(self.bad(
                "grid",
                format!("domain {:?} to {:?}, cell size {:e} m", lo, hi, m.cell_size),
                format!(
                    "is {cells:e} cells; the grid holds {cap} for {} particles, so its cells would \
                     widen {growth:.3e}-fold (at most {MAX_CELL_GROWTH}) and the neighbour search turn \
                     quadratic: bring the walls or the domain closer to the particles",
                    m.n_particles()
                ),
            ));
        }
        Ok(())
    }
}

fn min3(v: [f64; 3]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}
fn max3(v: [f64; 3]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// Kinetic and spin energy plus each particle's weight over the domain's
/// height, summed (the scale the guards' energy balance is summed on),
/// and the id of the particle with the most.
fn energy_scale(m: &Model) -> (f64, usize) {
    let (lo, hi) = m.domain;
    let height = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let g = m.gravity.iter().map(|x| x * x).sum::<f64>().sqrt();
    let each = m.particles.iter().map(|p| {
        let Some(t) = m.types.get(p.ptype as usize) else {
            return f64::NAN;
        };
        let v2: f64 = p.vel.iter().map(|x| x * x).sum();
        let w2: f64 = p.angvel.iter().map(|x| x * x).sum();
        0.5 * t.mass * v2 + 0.5 * max3(t.inertia) * w2 + t.mass * g * height
    });
    let (mut sum, mut most) = (0.0, (f64::NEG_INFINITY, 0));
    for (id, e) in each.enumerate() {
        sum += e;
        // NaN counts as the most, so the particle that makes it is named.
        if !(e <= most.0) {
            most = (e, id);
        }
    }
    (sum, most.1)
}

/// The largest coordinate anything in the model stands at: particles, the
/// domain's corners, the walls' points and the meshes' vertices.
fn largest_coordinate(m: &Model) -> f64 {
    let corners = [m.domain.0, m.domain.1];
    let points = m
        .particles
        .iter()
        .map(|p| p.pos)
        .chain(corners)
        .chain(m.walls.iter().map(|w| w.point))
        .chain(
            m.meshes
                .iter()
                .flat_map(|w| w.triangles.iter().flatten().copied()),
        );
    points
        .flat_map(|p| p.into_iter())
        .map(f64::abs)
        .fold(0.0, f64::max)
}

/// Refuses a model whose positions, rounded to `precision`, move by more
/// than [`POSITION_RESOLUTION`] of the smallest radius.
pub fn check_extent(m: &Model, precision: Precision) -> Result<()> {
    let (eps, name) = match precision {
        Precision::F32 => (f32::EPSILON as f64, "f32"),
        Precision::F64 => (f64::EPSILON, "f64"),
    };
    let x = largest_coordinate(m);
    let r = m
        .types
        .iter()
        .map(|t| t.radius)
        .fold(f64::INFINITY, f64::min);
    let step = x * eps;
    let advice = match precision {
        Precision::F32 => "run with --precision f64, or bring the scene closer to the origin",
        Precision::F64 => "bring the scene closer to the origin",
    };
    if !(x <= f32::MAX as f64 && step <= POSITION_RESOLUTION * r) {
        return Err(Error::SceneValue {
            file: m.source.clone(),
            field: "particles, walls and grid.domain".into(),
            value: format!("a coordinate of {x:e} m"),
            reason: format!(
                "in {name} a position there is rounded to steps of {step:e} m, more than \
                 {POSITION_RESOLUTION} of the smallest radius {r:e} m ({advice})"
            ),
        });
    }
    check_skin(m, step, name)
}

/// A rounding step of the positions the skin must exceed many times over:
/// the list's margin, `(1 - 2 REBUILD_FRACTION)` of the skin, must hold the
/// rounding of the distances it compares.
const SKIN_ROUNDINGS: f64 = 64.0;

/// The skin against the rounding of positions in the run's precision.
fn check_skin(m: &Model, step: f64, name: &str) -> Result<()> {
    let skin = m.neighbours.skin;
    if skin > 0.0 && !(skin >= SKIN_ROUNDINGS * step) {
        return Err(Error::SceneValue {
            file: m.source.clone(),
            field: "grid.skin".into(),
            value: format!("{skin:e} m"),
            reason: format!(
                "in {name} the positions are rounded to steps of {step:e} m here; the skin must be \
                 at least {SKIN_ROUNDINGS} of them ({:e} m) so that rounding cannot hide a contact",
                SKIN_ROUNDINGS * step
            ),
        });
    }
    Ok(())
}

/// What a run's own precision and device decide: the positions' extent in
/// that precision and the memory the run needs. Called before a backend
/// allocates anything.
pub fn check_run(m: &Model, device: Device, precision: Precision) -> Result<()> {
    check_extent(m, precision)?;
    crate::engine::memory::check_fits(m, device, precision)
}
