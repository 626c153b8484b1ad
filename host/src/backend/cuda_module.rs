//! Loading the CUDA driver's side of the CUDA backend: the embedded PTX
//! and which target a device runs, the devices the driver reports, and the
//! module a model needs (the plain one, or the dynamic-parallelism one
//! linked with the device runtime).

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use cudarc::driver::{sys, CudaContext, CudaModule, DriverError};

use super::cuda_dynamic::{
    find_cudadevrt, link_with_devrt, parse_max_registers, DEFAULT_MAX_REGISTERS, MAX_REGISTERS_VAR,
};
use crate::engine::model::{Model, NarrowPhase};
use crate::error::{Error, Result};
use blaze_kernels::registry::{Kernel, BLOCK};

/// Embedded PTX, oldest target first, as (compute capability x 10, text).
pub type PtxTable = &'static [(u32, &'static str)];

/// The plain module and the dynamic-parallelism one.
static PTX: OnceLock<(PtxTable, PtxTable)> = OnceLock::new();

/// Registers the PTX the binary embeds (the root crate's build script makes
/// it): the plain module, and the one with the dynamic narrow phase; call
/// once at start-up.
pub fn register_ptx(plain: PtxTable, dynamic: PtxTable) {
    let _ = PTX.set((plain, dynamic));
}

/// Whether `--narrow-phase auto` runs the dynamic phase for `model`, from
/// the sweep in bench/RESULTS.md (H100, 8-, 16- and 32-face shapes, 10^4
/// to 10^6). In dense beds it was the fastest of the three phases at every
/// size and shape: 2.4-13x the flat phase, 4-53 % faster than the split.
/// Where few pairs touch (loose falls) it lost, by up to 2x. Polyhedron
/// scenes spend their time in beds, so any scene with polyhedra takes it.
pub fn auto_picks_dynamic(model: &Model) -> bool {
    model.flags.polyhedra
}

/// Links and loads the dynamic module for compute capability `cc`.
fn load_dynamic(
    ctx: &Arc<CudaContext>,
    table: PtxTable,
    cc: u32,
    max_registers: Option<u32>,
) -> std::result::Result<(Arc<CudaModule>, u32, PathBuf), String> {
    let (target, ptx) =
        select_ptx(table, cc).ok_or_else(|| format!("the device (sm_{cc}) is older than sm_35"))?;
    let devrt = find_cudadevrt().ok_or_else(|| {
        "libcudadevrt.a not found (looked under CUDA_PATH, CUDA_HOME, /usr/local/cuda*, /opt/cuda)"
            .to_string()
    })?;
    ctx.bind_to_thread()
        .map_err(|e| format!("binding the context: {e}"))?;
    let cubin = link_with_devrt(&with_launch_bounds(ptx, true)?, &devrt, max_registers)?;
    let module = ctx
        .load_module(cudarc::nvrtc::Ptx::from_binary(cubin))
        .map_err(|e| format!("loading the linked module: {e}"))?;
    Ok((module, target, devrt))
}

/// `ptx` with each of its kernels' launch bounds ([`Kernel::min_blocks`])
/// on the line after the entry's parameter list, where ptxas reads them.
/// They are written here, at load, rather than by rustc, which has no way
/// to say them; the committed PTX is the compiler's.
pub fn with_launch_bounds(ptx: &str, dynamic: bool) -> std::result::Result<String, String> {
    let mut out = ptx.to_string();
    for k in Kernel::all(dynamic) {
        let Some(blocks) = k.min_blocks() else {
            continue;
        };
        let entry = format!(".entry {k}(");
        let start = out
            .find(&entry)
            .ok_or_else(|| format!("the PTX has no entry {k}"))?;
        // The parameter list ends on a line of its own that opens with
        // `)` (a comment may follow it).
        let body = out[start..]
            .find("\n)")
            .and_then(|close| {
                out[start + close + 2..]
                    .find('\n')
                    .map(|e| start + close + 3 + e)
            })
            .ok_or_else(|| format!("{k}'s parameter list does not end in the PTX"))?;
        out.insert_str(
            body,
            &format!(".maxntid {BLOCK}, 1, 1\n.minnctapersm {blocks}\n"),
        );
    }
    Ok(out)
}

/// The newest embedded PTX whose target does not exceed `cc` (x 10).
pub fn select_ptx(table: PtxTable, cc: u32) -> Option<(u32, &'static str)> {
    table
        .iter()
        .filter(|(t, _)| *t <= cc)
        .max_by_key(|(t, _)| *t)
        .copied()
}

/// Whether the CUDA driver library can be loaded at all. cudarc panics on
/// first use when it cannot, so this is asked before anything else.
pub fn driver_present() -> bool {
    // SAFETY: only tries to dlopen libcuda.
    unsafe { sys::is_culib_present() }
}

/// One CUDA device, for `blaze info`.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    pub ordinal: usize,
    pub name: String,
    pub compute_capability: (i32, i32),
    pub total_mem: usize,
}

/// The devices the driver reports; an error when there is no driver.
pub fn devices() -> Result<(i32, Vec<DeviceInfo>)> {
    if !driver_present() {
        return Err(Error::Backend(
            "no CUDA driver found (libcuda.so cannot be loaded)".into(),
        ));
    }
    let version = {
        let mut v = 0i32;
        // SAFETY: the driver library is present; cuDriverGetVersion writes one int.
        let r = unsafe { sys::cuDriverGetVersion(&mut v) };
        if r != sys::CUresult::CUDA_SUCCESS {
            return Err(cuda_err("cuDriverGetVersion", r));
        }
        v
    };
    let n = CudaContext::device_count()
        .map_err(|e| Error::Backend(format!("cannot count CUDA devices: {e}")))?;
    let mut out = Vec::new();
    for ordinal in 0..n.max(0) as usize {
        let ctx = CudaContext::new(ordinal)
            .map_err(|e| Error::Backend(format!("cannot open CUDA device {ordinal}: {e}")))?;
        out.push(DeviceInfo {
            ordinal,
            name: ctx.name().unwrap_or_else(|_| "?".into()),
            compute_capability: ctx.compute_capability().unwrap_or((0, 0)),
            total_mem: ctx.total_mem().unwrap_or(0),
        });
    }
    Ok((version, out))
}

fn cuda_err(what: &str, r: sys::CUresult) -> Error {
    Error::Backend(format!("CUDA error in {what}: {r:?}"))
}

/// How the state is laid out during contacts (the paper's ablations).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// Sorted structure-of-arrays: the engine's layout.
    Sorted,
    /// Structure-of-arrays left in scene order; neighbours through the
    /// sort permutation. Frictionless scenes only.
    Unsorted,
}

/// The module a model runs: the dynamic one (linked with the device
/// runtime) where its narrow phase asks for it and can have it, else the
/// plain one; with the device line for reports.
pub(super) struct Loaded {
    pub module: Arc<CudaModule>,
    pub ptx_target: u32,
    pub device: String,
    pub dynamic: bool,
    pub split: bool,
}

pub(super) fn load_module(ctx: &Arc<CudaContext>, model: &Model, layout: Layout) -> Result<Loaded> {
    let (table, dynamic_table) = PTX
        .get()
        .copied()
        .ok_or_else(|| Error::Backend("no PTX is registered in this binary".into()))?;
    let be = |what: &'static str| {
        move |e: DriverError| Error::Backend(format!("CUDA error while {what}: {e}"))
    };
    let (major, minor) = ctx
        .compute_capability()
        .map_err(be("reading the compute capability"))?;
    let cc = (major * 10 + minor) as u32;
    let (ptx_target, ptx) = select_ptx(table, cc).ok_or_else(|| {
        Error::Backend(format!(
            "the GPU's compute capability {major}.{minor} is older than every embedded PTX target"
        ))
    })?;
    let card = ctx.name().unwrap_or_else(|_| "CUDA device".into());
    let poly_sorted = model.flags.polyhedra && layout == Layout::Sorted;
    let want_dynamic = poly_sorted
        && match model.narrow_phase {
            NarrowPhase::Flat | NarrowPhase::Split => false,
            NarrowPhase::Dynamic => true,
            NarrowPhase::Auto => auto_picks_dynamic(model),
        };
    let split = poly_sorted && model.narrow_phase == NarrowPhase::Split;
    // A bad value is an error, not a quiet fall back to the flat phase.
    let max_registers = match std::env::var(MAX_REGISTERS_VAR) {
        Ok(v) if want_dynamic => parse_max_registers(&v).map_err(Error::Backend)?,
        _ => Some(DEFAULT_MAX_REGISTERS),
    };
    if want_dynamic {
        match load_dynamic(ctx, dynamic_table, cc, max_registers) {
            Ok((module, target, devrt)) => {
                let cap = max_registers
                    .map(|n| format!("at most {n} registers a thread"))
                    .unwrap_or_else(|| "registers uncapped".to_string());
                return Ok(Loaded {
                    module,
                    ptx_target: target,
                    device: format!(
                        "{card} (sm_{cc}, PTX sm_{target}, dynamic narrow phase, {}, {cap})",
                        devrt.display()
                    ),
                    dynamic: true,
                    split,
                });
            }
            Err(why) => {
                eprintln!("note: dynamic narrow phase unavailable ({why}); running the flat one")
            }
        }
    }
    let ptx = with_launch_bounds(ptx, false).map_err(Error::Backend)?;
    let module = ctx
        .load_module(cudarc::nvrtc::Ptx::from_src(ptx))
        .map_err(be("loading the PTX"))?;
    let phase = if split { ", split narrow phase" } else { "" };
    Ok(Loaded {
        module,
        ptx_target,
        device: format!("{card} (sm_{cc}, PTX sm_{ptx_target}{phase})"),
        dynamic: false,
        split,
    })
}
