//! Choosing and building a backend for a model, and the checks that need the
//! grid before the first step.

use std::str::FromStr;

use blaze_kernels::grid::for_each_neighbour;
use blaze_kernels::query::contact_sphere_sphere;

use crate::backend::cpu::CpuBackend;
use crate::backend::cuda::{CudaBackend, Layout};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::grid::Grid;
use crate::model::Model;
use crate::state::v3;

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
pub fn build_backend(model: &Model, device: Device, precision: Precision) -> Result<Box<dyn Backend>> {
    check_initial_overlaps(model)?;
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
                    reason: "the CUDA backend runs f32; the f64 reference runs on --device cpu".into(),
                });
            }
            Ok(Box::new(CudaBackend::new(model, Layout::Sorted)?))
        }
        // The GPU when a driver and a device answer and the run is f32.
        Device::Auto => {
            if precision == Precision::F32 && gpu_available() {
                match CudaBackend::new(model, Layout::Sorted) {
                    Ok(b) => return Ok(Box::new(b)),
                    Err(e) => eprintln!("note: --device auto: the GPU is not usable ({e}); running on the CPU"),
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

/// The first overlapping pair of the initial state, as (id, id, depth).
pub fn find_initial_overlap(model: &Model) -> Option<(u32, u32, f64)> {
    let pos: Vec<_> = model.particles.iter().map(|p| v3::<f64>(p.pos)).collect();
    let mut grid = Grid::<f64>::new(model.domain, model.cell_size, pos.len());
    grid.sort(&pos);
    grid.build_ranges();
    let radius = |slot: usize| {
        let id = grid.order[slot] as usize;
        model.types[model.particles[id].ptype as usize].radius
    };
    for i in 0..pos.len() {
        let pi = pos[grid.order[i] as usize];
        let mut found = None;
        for_each_neighbour(pi, &grid.params, &grid.cell_start, &grid.cell_end, |j| {
            if j <= i || found.is_some() {
                return;
            }
            let pj = pos[grid.order[j] as usize];
            if let Some(c) = contact_sphere_sphere(pi, radius(i), pj, radius(j), true) {
                found = Some((grid.order[i].min(grid.order[j]), grid.order[i].max(grid.order[j]), c.depth));
            }
        });
        if found.is_some() {
            return found;
        }
    }
    None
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
