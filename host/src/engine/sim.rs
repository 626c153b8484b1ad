//! Choosing and building a backend for a model, and the checks that need the
//! grid before the first step.

use std::str::FromStr;

use blaze_kernels::forces::narrow_phase;
use blaze_kernels::grid::for_each_neighbour;
use blaze_kernels::math::{Rotation, Q};
use blaze_kernels::params::ParticleType;
use blaze_kernels::shape::ConvexShape;

use crate::backend::cpu::CpuBackend;
use crate::backend::cuda::{CudaBackend, Layout};
use crate::backend::{Backend, ParticleRow};
use crate::engine::grid::Grid;
use crate::engine::model::Model;
use crate::error::{Error, Result};
use blaze_kernels::math::v3;

/// Floating-point precision of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    F32,
    F64,
}

impl FromStr for Precision {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            _ => Err(Error::BadOption {
                option: "--precision".into(),
                value: s.into(),
                reason: "must be f32 or f64".into(),
            }),
        }
    }
}

/// Where a run executes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    Cpu,
    /// The GPU when one is usable, else the CPU.
    Auto,
    Gpu,
}

impl FromStr for Device {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(Device::Cpu),
            "auto" => Ok(Device::Auto),
            "gpu" => Ok(Device::Gpu),
            _ => Err(Error::BadOption {
                option: "--device".into(),
                value: s.into(),
                reason: "must be cpu, gpu or auto".into(),
            }),
        }
    }
}

/// Builds the backend a run asks for, after checking the initial state.
pub fn build_backend(
    model: &Model,
    device: Device,
    precision: Precision,
) -> Result<Box<dyn Backend>> {
    // Before the overlap search allocates its grid.
    crate::scene::derived::check_run(model, device, precision)?;
    // A resumed run starts from a state in contact, not a placement.
    if model.start_step == 0 {
        check_initial_overlaps(model)?;
    }
    build_backend_unchecked(model, device, precision)
}

/// [`build_backend`] without the initial-overlap check (benchmarks and
/// tests that start overlapping on purpose).
pub fn build_backend_unchecked(
    model: &Model,
    device: Device,
    precision: Precision,
) -> Result<Box<dyn Backend>> {
    crate::scene::derived::check_run(model, device, precision)?;
    let cpu = || -> Result<Box<dyn Backend>> {
        Ok(match precision {
            Precision::F32 => Box::new(CpuBackend::<f32>::new(model)?),
            Precision::F64 => Box::new(CpuBackend::<f64>::new(model)?),
        })
    };
    match device {
        Device::Cpu => cpu(),
        Device::Gpu => {
            if precision == Precision::F64 {
                return Err(Error::BadOption {
                    option: "--precision".into(),
                    value: "f64".into(),
                    reason: "the CUDA backend runs f32; the f64 reference runs on --device cpu"
                        .into(),
                });
            }
            Ok(Box::new(CudaBackend::new(model, Layout::Sorted)?))
        }
        // The GPU when a driver and a device answer and the run is f32.
        Device::Auto => {
            if precision == Precision::F32 && gpu_available() {
                match CudaBackend::new(model, Layout::Sorted) {
                    Ok(b) => return Ok(Box::new(b)),
                    Err(e) => eprintln!(
                        "note: --device auto: the GPU is not usable ({e}); running on the CPU"
                    ),
                }
            }
            cpu()
        }
    }
}

/// Whether a CUDA driver and at least one device are present.
pub fn gpu_available() -> bool {
    crate::backend::cuda::devices().is_ok_and(|(_, d)| !d.is_empty())
}

/// Visits each overlapping pair (ids, depth) of particles given as (position,
/// type, orientation w-x-y-z), through the engine's own narrow phase (so
/// polyhedra overlap by their real shape), until `visit` returns false.
fn for_each_overlap(
    model: &Model,
    bodies: &[([f64; 3], u32, [f64; 4])],
    mut visit: impl FnMut(u32, u32, f64) -> bool,
) {
    let pos: Vec<_> = bodies.iter().map(|b| v3::<f64>(b.0)).collect();
    let mut grid = Grid::<f64>::new(model.domain, model.cell_size, pos.len());
    grid.sort(&pos);
    grid.build_ranges();
    let types: Vec<ParticleType<f64>> = model.types.iter().map(|t| t.to_kernel()).collect();
    let shapes: Vec<ConvexShape<f64>> = model.shapes.iter().map(|s| s.to_kernel()).collect();
    let body = |slot: usize| {
        let (_, t, [w, x, y, z]) = bodies[grid.order[slot] as usize];
        (
            pos[grid.order[slot] as usize],
            types.get(t as usize),
            Q::<f64>::from_wxyz(w, x, y, z),
        )
    };
    let mut go = true;
    for i in 0..pos.len() {
        let (pi, ti, qi) = body(i);
        let Some(ti) = ti else { continue };
        for_each_neighbour(pi, &grid.params, &grid.cell_start, &grid.cell_end, |j| {
            if j <= i || !go {
                return;
            }
            let (pj, tj, qj) = body(j);
            let Some(tj) = tj else { return };
            if let Some((c, _)) =
                narrow_phase::<f64, true>(pi, ti, qi, pj, tj, qj, &shapes, true, 0.0)
            {
                let (a, b) = (grid.order[i], grid.order[j]);
                go = visit(a.min(b), a.max(b), c.overlap);
            }
        });
        if !go {
            return;
        }
    }
}

/// The first overlapping pair of the initial state: ids and depth.
pub fn find_initial_overlap(model: &Model) -> Option<(u32, u32, f64)> {
    let bodies: Vec<_> = model
        .particles
        .iter()
        .map(|p| (p.pos, p.ptype, p.orientation))
        .collect();
    let mut found = None;
    for_each_overlap(model, &bodies, |a, b, d| {
        found = Some((a, b, d));
        false
    });
    found
}

/// The number of overlapping pairs in a snapshot, found afresh: the count a
/// stale grid (sort interval above 1) may fall short of.
pub fn count_overlaps(model: &Model, rows: &[ParticleRow]) -> u64 {
    let bodies: Vec<_> = rows.iter().map(|r| (r.pos, r.ptype, r.quat)).collect();
    let mut n = 0;
    for_each_overlap(model, &bodies, |_, _, _| {
        n += 1;
        true
    });
    n
}

/// Fails, naming both particles and their positions, when the initial
/// state has an overlapping pair.
pub fn check_initial_overlaps(model: &Model) -> Result<()> {
    if let Some((a, b, depth)) = find_initial_overlap(model) {
        let p = |id: u32| model.particles[id as usize].pos;
        return Err(Error::SceneValue {
            file: model.source.clone(),
            field: "particles".into(),
            value: format!("particles {a} at {:?} and {b} at {:?}", p(a), p(b)),
            reason: format!("overlap by {depth:.4e} m at the start; space the placement wider"),
        });
    }
    Ok(())
}
