//! The CUDA backend: the kernels' PTX (built from the same Rust source the
//! CPU backend runs) loaded through cudarc with the driver loaded at run
//! time, so a binary without a driver still runs on the CPU.
//!
//! State lives on the device for the whole run: structure-of-arrays buffers
//! allocated once, the type and contact tables in read-only buffers. A step
//! copies nothing between host and device; statistics are reduced on the
//! device into fixed 256-particle partials (the same chunks as the CPU, so
//! the totals are summed in the same order) and only those come back.
//!
//! The grid is rebuilt with a counting sort: an atomic count per cell, a
//! chunked scan of the counts (cell starts and ends), a scatter, and an
//! insertion sort inside each cell so that the order is the CPU's (key,
//! slot) order whatever order the atomics ran in.

use std::collections::HashMap;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use blaze_kernels::forces::{ContactSum, ParticleAos};
use blaze_kernels::params::{ContactParams, GridParams, ParticleType, Plane};
use blaze_kernels::registry::Kernel;
use blaze_kernels::shape::ConvexShape;
use blaze_kernels::stats::StatsPartial;

use super::cuda_dynamic::{
    find_cudadevrt, link_with_devrt, parse_max_registers, ptr, DynamicPhase, StatePtrs,
    DEFAULT_MAX_REGISTERS, MAX_REGISTERS_VAR,
};
use crate::scene::mesh::MeshGrid;
use crate::engine::model::NarrowPhase;
use blaze_kernels::dynamic::{DynArgs, CHILD_BLOCK, PARENT_BLOCK, SPLIT_SPREAD};
use cudarc::driver::{
    sys, CudaContext, CudaEvent, CudaFunction, CudaGraph, CudaModule, CudaSlice, CudaStream,
    DeviceRepr, LaunchConfig, PushKernelArg,
};
use std::path::PathBuf;

use super::{
    reduce_partials, step_stats, Backend, ParticleRow, PhaseTimes, StepStats, STATS_CHUNK,
};
use crate::error::{Error, Result};
use crate::engine::grid::Grid;
use crate::engine::model::{Model, ModelFlags};
use crate::engine::state::{compensated_position, State};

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
    let cubin = link_with_devrt(ptx, &devrt, max_registers)?;
    let module = ctx
        .load_module(cudarc::nvrtc::Ptx::from_binary(cubin))
        .map_err(|e| format!("loading the linked module: {e}"))?;
    Ok((module, target, devrt))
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

/// A `Pod` value passed to a kernel by value.
#[repr(transparent)]
#[derive(Clone, Copy)]
struct ByValue<T>(T);
// SAFETY: T is Pod (plain bytes); kernels take it as the same repr(C) type.
unsafe impl<T: bytemuck::Pod> DeviceRepr for ByValue<T> {}

const BLOCK: u32 = 256;
/// 4-byte words of one ContactSum<f32>.
const SUM_WORDS: usize = 10;
/// u64 words per statistics partial.
const PARTIAL_WORDS: usize = std::mem::size_of::<StatsPartial>() / 8;
/// Items per thread in the scan's chunks.
const SCAN_CHUNK: usize = 128;

fn grid_for(n: usize) -> LaunchConfig {
    LaunchConfig {
        grid_dim: ((n as u32).div_ceil(BLOCK).max(1), 1, 1),
        block_dim: (BLOCK, 1, 1),
        shared_mem_bytes: 0,
    }
}

/// Device copies of the state arrays; two sets, swapped by the gather.
struct DeviceState {
    pos: CudaSlice<f32>,
    /// The compensated positions' carries ([`State::pos_carry`]).
    carry: CudaSlice<f32>,
    vel: CudaSlice<f32>,
    acc: CudaSlice<f32>,
    quat: CudaSlice<f32>,
    angvel: CudaSlice<f32>,
    ptype: CudaSlice<u32>,
    id: CudaSlice<u32>,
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

pub struct CudaBackend {
    _ctx: Arc<CudaContext>,
    stream: Arc<CudaStream>,
    _module: Arc<CudaModule>,
    funcs: HashMap<Kernel, CudaFunction>,
    device: String,
    ptx_target: u32,
    n: usize,
    n_cells: usize,
    grid: GridParams<f32>,
    types: CudaSlice<u8>,
    pairs: CudaSlice<u8>,
    planes: CudaSlice<u8>,
    wall_params: CudaSlice<u8>,
    shapes: CudaSlice<u8>,
    n_types: u32,
    n_planes: u32,
    n_shapes: u32,
    /// Rows of the wall table (planes, then mesh walls).
    n_walls: u32,
    mesh: MeshGrid,
    triangles: CudaSlice<u8>,
    mesh_cells: CudaSlice<u32>,
    mesh_items: CudaSlice<u32>,
    mesh_grid: GridParams<f32>,
    discharge: Plane<f32>,
    count_discharge: u32,
    remove: bool,
    gravity: [f32; 3],
    drag: f32,
    dt: f32,
    dt_f64: f64,
    flags: ModelFlags,
    sort_interval: u32,
    layout: Layout,
    state: DeviceState,
    scratch: DeviceState,
    keys: CudaSlice<u32>,
    rank: CudaSlice<u32>,
    counts: CudaSlice<u32>,
    cell_start: CudaSlice<u32>,
    cell_end: CudaSlice<u32>,
    order: CudaSlice<u32>,
    /// Scan hierarchy: partial sums and their offsets per level.
    scan_levels: Vec<(CudaSlice<u32>, CudaSlice<u32>)>,
    zero_offset: CudaSlice<u32>,
    sums: CudaSlice<f32>,
    partials: CudaSlice<u64>,
    steps: u64,
    timing: bool,
    times: PhaseTimes,
    events: Vec<CudaEvent>,
    graphs: Option<[CudaGraph; 2]>,
    /// Which of the two graphs replays next.
    graph_next: usize,
    use_graphs: bool,
    /// The dynamic or the split narrow phase's buffers, when one runs.
    dynamic: Option<DynamicPhase>,
    /// The split phase runs: the pair threads launched from the host.
    split: bool,
}

fn f32s<R: blaze_kernels::Scalar>(v: &[R::Vec3]) -> Vec<f32> {
    v.iter()
        .flat_map(|x| blaze_kernels::math::to_f64x3::<R>(*x).map(|c| c as f32))
        .collect()
}

impl CudaBackend {
    /// Opens device 0 and uploads the model. Fails with a clear message when
    /// no driver or device is present, or the device lacks the memory.
    pub fn new(model: &Model, layout: Layout) -> Result<Self> {
        if !driver_present() {
            return Err(Error::Backend(
                "--device gpu: no CUDA driver found (libcuda.so cannot be loaded)".into(),
            ));
        }
        let (table, dynamic_table) = PTX
            .get()
            .copied()
            .ok_or_else(|| Error::Backend("no PTX is registered in this binary".into()))?;
        let ctx = CudaContext::new(0)
            .map_err(|e| Error::Backend(format!("--device gpu: cannot open CUDA device 0: {e}")))?;
        let be = |what: &str| {
            let what = what.to_string();
            move |e: cudarc::driver::DriverError| {
                Error::Backend(format!("CUDA error while {what}: {e}"))
            }
        };
        let (major, minor) = ctx
            .compute_capability()
            .map_err(be("reading the compute capability"))?;
        let cc = (major * 10 + minor) as u32;
        let (ptx_target, ptx) = select_ptx(table, cc).ok_or_else(|| {
            Error::Backend(format!("the GPU's compute capability {major}.{minor} is older than every embedded PTX target"))
        })?;
        let card = ctx.name().unwrap_or_else(|_| "CUDA device".into());
        // One stream, so the driver need not track events per buffer.
        // SAFETY: every launch and copy below goes through `stream`.
        unsafe { ctx.disable_event_tracking() };
        let stream = ctx.new_stream().map_err(be("creating a stream"))?;
        let want_dynamic = model.flags.polyhedra
            && layout == Layout::Sorted
            && match model.narrow_phase {
                NarrowPhase::Flat | NarrowPhase::Split => false,
                NarrowPhase::Dynamic => true,
                NarrowPhase::Auto => auto_picks_dynamic(model),
            };
        let want_split = model.flags.polyhedra
            && layout == Layout::Sorted
            && model.narrow_phase == NarrowPhase::Split;
        let mut dynamic_module = None;
        // A bad value is an error, not a quiet fall back to the flat phase.
        let max_registers = match std::env::var(MAX_REGISTERS_VAR) {
            Ok(v) if want_dynamic => parse_max_registers(&v).map_err(Error::Backend)?,
            _ => Some(DEFAULT_MAX_REGISTERS),
        };
        if want_dynamic {
            match load_dynamic(&ctx, dynamic_table, cc, max_registers) {
                Ok(m) => dynamic_module = Some(m),
                Err(why) => eprintln!(
                    "note: dynamic narrow phase unavailable ({why}); running the flat one"
                ),
            }
        }
        let dynamic_on = dynamic_module.is_some();
        let (module, ptx_target, device) = match dynamic_module {
            Some((m, target, devrt)) => (
                m,
                target,
                format!(
                    "{card} (sm_{cc}, PTX sm_{target}, dynamic narrow phase, {}, {})",
                    devrt.display(),
                    max_registers
                        .map(|n| format!("at most {n} registers a thread"))
                        .unwrap_or_else(|| "registers uncapped".to_string())
                ),
            ),
            None => (
                ctx.load_module(cudarc::nvrtc::Ptx::from_src(ptx))
                    .map_err(be("loading the PTX"))?,
                ptx_target,
                if want_split {
                    format!("{card} (sm_{cc}, PTX sm_{ptx_target}, split narrow phase)")
                } else {
                    format!("{card} (sm_{cc}, PTX sm_{ptx_target})")
                },
            ),
        };
        let mut funcs = HashMap::new();
        let dynamic_kernels: &[Kernel] = if dynamic_on { &Kernel::DYNAMIC } else { &[] };
        for &k in Kernel::ALL.iter().chain(dynamic_kernels) {
            let f = module
                .load_function(k.symbol())
                .map_err(|e| Error::Backend(format!("the PTX lacks kernel {}: {e}", k.symbol())))?;
            funcs.insert(k, f);
        }
        if model.flags.polyhedra {
            // The polyhedron narrow phase keeps two vertex sets and two
            // clipping buffers per thread (about 2.3 KB) in calls that are not
            // all inlined: give each thread a stack that holds them.
            ctx.set_limit(sys::CUlimit::CU_LIMIT_STACK_SIZE, 8192)
                .map_err(be("raising the stack size"))?;
        }
        if layout == Layout::Unsorted && (model.flags.friction || model.flags.polyhedra) {
            return Err(Error::Backend(
                "the unsorted layout is only built for frictionless scenes".into(),
            ));
        }

        let n = model.n_particles();
        let host = State::<f32>::from_model(model);
        let grid_host = Grid::<f32>::new(model.domain, model.cell_size, n);
        let n_cells = grid_host.n_cells();
        let oom = |what: &'static str| {
            move |e: cudarc::driver::DriverError| {
                Error::Backend(format!(
                    "out of GPU memory or failed allocation for {what} ({n} particles): {e}"
                ))
            }
        };
        let up_f = |v: &[f32], what: &'static str| stream.clone_htod(v).map_err(oom(what));
        let up_u = |v: &[u32], what: &'static str| {
            if v.is_empty() {
                stream.alloc_zeros::<u32>(1).map_err(oom(what))
            } else {
                stream.clone_htod(v).map_err(oom(what))
            }
        };
        let up_b = |v: &[u8], what: &'static str| {
            if v.is_empty() {
                stream.alloc_zeros::<u8>(4).map_err(oom(what))
            } else {
                stream.clone_htod(v).map_err(oom(what))
            }
        };
        let quat: Vec<f32> = host
            .quat
            .iter()
            .flat_map(|q| [q.x, q.y, q.z, q.w])
            .collect();
        let make_state = |what: &'static str| -> Result<DeviceState> {
            Ok(DeviceState {
                pos: up_f(&f32s::<f32>(&host.pos), what)?,
                carry: up_f(&f32s::<f32>(&host.pos_carry), what)?,
                vel: up_f(&f32s::<f32>(&host.vel), what)?,
                acc: up_f(&f32s::<f32>(&host.acc), what)?,
                quat: up_f(&quat, what)?,
                angvel: up_f(&f32s::<f32>(&host.angvel), what)?,
                ptype: up_u(&host.ptype, what)?,
                id: up_u(&host.id, what)?,
            })
        };
        let types: Vec<ParticleType<f32>> = model.types.iter().map(|t| t.to_kernel()).collect();
        let conv = |p: &ContactParams<f64>| ContactParams::<f32> {
            kn: p.kn as f32,
            eta: p.eta as f32,
            mu: p.mu as f32,
            gamma: p.gamma as f32,
        };
        let pairs: Vec<ContactParams<f32>> = model.pair_params.iter().map(conv).collect();
        let wall_params: Vec<ContactParams<f32>> = model.wall_params.iter().map(conv).collect();
        let planes: Vec<Plane<f32>> = model.walls.iter().map(|w| w.to_kernel()).collect();
        let shapes: Vec<ConvexShape<f32>> = model.shapes.iter().map(|h| h.to_kernel()).collect();
        let mesh = model.mesh_grid.clone();
        let triangles = mesh.triangles_as::<f32>();
        let (discharge, count_discharge, remove) = model.discharge_plane::<f32>();

        let mut sizes = vec![n_cells];
        while *sizes.last().unwrap_or(&0) > SCAN_CHUNK {
            let last = *sizes.last().unwrap_or(&0);
            sizes.push(last.div_ceil(SCAN_CHUNK));
        }
        let mut scan_levels = Vec::new();
        for &s in sizes.iter().skip(1) {
            scan_levels.push((
                stream.alloc_zeros::<u32>(s).map_err(oom("the scan"))?,
                stream.alloc_zeros::<u32>(s).map_err(oom("the scan"))?,
            ));
        }
        let u32s = |len: usize, what: &'static str| {
            stream.alloc_zeros::<u32>(len.max(1)).map_err(oom(what))
        };
        let mut b = CudaBackend {
            device,
            ptx_target,
            n,
            n_cells,
            grid: grid_host.params,
            types: up_b(bytemuck::cast_slice(&types), "the type table")?,
            pairs: up_b(bytemuck::cast_slice(&pairs), "the contact table")?,
            planes: up_b(bytemuck::cast_slice(&planes), "the walls")?,
            wall_params: up_b(bytemuck::cast_slice(&wall_params), "the wall table")?,
            shapes: up_b(bytemuck::cast_slice(&shapes), "the shape table")?,
            n_types: types.len() as u32,
            n_planes: planes.len() as u32,
            n_shapes: shapes.len() as u32,
            n_walls: (model.walls.len() + model.meshes.len()) as u32,
            triangles: up_b(bytemuck::cast_slice(&triangles), "the mesh walls")?,
            mesh_cells: up_u(&mesh.cells, "the mesh walls' grid")?,
            mesh_items: up_u(&mesh.items, "the mesh walls' grid")?,
            mesh_grid: mesh.grid_as::<f32>(),
            mesh,
            discharge,
            count_discharge: count_discharge as u32,
            remove,
            gravity: model.gravity.map(|g| g as f32),
            drag: model.drag as f32,
            dt: model.dt as f32,
            dt_f64: model.dt,
            flags: model.flags,
            sort_interval: model.sort_interval,
            layout,
            state: make_state("the particle state")?,
            scratch: make_state("the particle state")?,
            keys: u32s(n, "the grid")?,
            rank: u32s(n, "the grid")?,
            counts: u32s(n_cells, "the grid")?,
            cell_start: u32s(n_cells, "the grid")?,
            cell_end: u32s(n_cells, "the grid")?,
            order: u32s(n, "the grid")?,
            scan_levels,
            zero_offset: u32s(1, "the scan")?,
            sums: stream
                .alloc_zeros::<f32>(SUM_WORDS * n.max(1))
                .map_err(oom("the force sums"))?,
            partials: stream
                .alloc_zeros::<u64>(PARTIAL_WORDS * n.div_ceil(STATS_CHUNK).max(1))
                .map_err(oom("the statistics"))?,
            steps: model.start_step,
            timing: false,
            times: PhaseTimes::default(),
            events: Vec::new(),
            graphs: None,
            graph_next: 0,
            use_graphs: true,
            dynamic: None,
            split: want_split,
            _module: module,
            funcs,
            stream,
            _ctx: ctx,
        };
        const _: () = assert!(std::mem::size_of::<ContactSum<f32>>() == 4 * SUM_WORDS);
        const _: () = assert!(BLOCK == PARENT_BLOCK);
        if dynamic_on || want_split {
            b.start_dynamic()?;
        }
        // Initial grid and forces, so the first step has a_0.
        b.rebuild_grid()
            .map_err(|e| b.launch_error("the initial grid", e))?;
        b.forces()
            .map_err(|e| b.launch_error("the initial forces", e))?;
        b.init_acceleration()
            .map_err(|e| b.launch_error("the initial forces", e))?;
        b.stream
            .synchronize()
            .map_err(|e| b.launch_error("set-up", e))?;
        Ok(b)
    }

    pub fn ptx_target(&self) -> u32 {
        self.ptx_target
    }

    /// Per-slot contact sums of the last force evaluation (for tests).
    pub fn contact_sums(&self) -> Result<Vec<ContactSum<f32>>> {
        let raw = self
            .stream
            .clone_dtoh(&self.sums)
            .map_err(|e| self.launch_error("reading the contact sums", e))?;
        let sums: &[ContactSum<f32>] = bytemuck::cast_slice(&raw[..SUM_WORDS * self.n]);
        Ok(sums.to_vec())
    }

    /// The polyhedron narrow phase that runs: flat, dynamic or split.
    pub fn narrow_phase_run(&self) -> NarrowPhase {
        match (&self.dynamic, self.split) {
            (None, _) => NarrowPhase::Flat,
            (Some(_), false) => NarrowPhase::Dynamic,
            (Some(_), true) => NarrowPhase::Split,
        }
    }

    /// Allocates the dynamic or split phase's buffers and argument blocks,
    /// and for the dynamic one lets the device runtime hold a step's child
    /// launches (one per parent block; beyond the limit it would drop them).
    fn start_dynamic(&mut self) -> Result<()> {
        let st = &self.stream;
        let ptrs = |d: &DeviceState| StatePtrs {
            pos: ptr(&d.pos, st),
            vel: ptr(&d.vel, st),
            acc: ptr(&d.acc, st),
            angvel: ptr(&d.angvel, st),
            ptype: ptr(&d.ptype, st),
            quat: ptr(&d.quat, st),
        };
        // The state's and the phase's own pointers are DynamicPhase's to fill.
        let base = DynArgs {
            cell_start: ptr(&self.cell_start, st),
            cell_end: ptr(&self.cell_end, st),
            types: ptr(&self.types, st),
            pairs: ptr(&self.pairs, st),
            shapes: ptr(&self.shapes, st),
            sums: ptr(&self.sums, st),
            n: self.n as u32,
            n_cells: self.n_cells as u32,
            n_types: self.n_types,
            n_shapes: self.n_shapes,
            dt: self.dt,
            grid: self.grid,
            ..bytemuck::Zeroable::zeroed()
        };
        let d = DynamicPhase::new(st, self.n, base, [ptrs(&self.state), ptrs(&self.scratch)])
            .map_err(|e| {
                Error::Backend(format!(
                    "out of GPU memory for the dynamic narrow phase ({} particles): {e}",
                    self.n
                ))
            })?;
        if self.split {
            self.dynamic = Some(d);
            return Ok(());
        }
        let pending = (2 * d.parent_blocks).max(2048);
        self._ctx
            .set_limit(
                sys::CUlimit::CU_LIMIT_DEV_RUNTIME_PENDING_LAUNCH_COUNT,
                pending,
            )
            .map_err(|e| {
                Error::Backend(format!(
                    "raising the pending-launch limit to {pending}: {e}"
                ))
            })?;
        self.dynamic = Some(d);
        Ok(())
    }

    /// Device-side launches that failed so far (their pairs ran in the
    /// parent instead).
    fn dynamic_failures(&self) -> Result<u64> {
        match &self.dynamic {
            None => Ok(0),
            Some(d) => {
                let v = self
                    .stream
                    .clone_dtoh(&d.failures)
                    .map_err(|e| self.launch_error("reading the launch failures", e))?;
                Ok(v.first().copied().unwrap_or(0) as u64)
            }
        }
    }

    /// Turns per-phase timing on (a sync per phase; for benchmarks).
    pub fn set_phase_timing(&mut self, on: bool) {
        self.timing = on;
    }

    /// Launches one step at a time instead of replaying a CUDA graph.
    pub fn set_graphs(&mut self, on: bool) {
        self.use_graphs = on;
        if !on {
            self.graphs = None;
        }
    }

    fn launch_error(&self, what: &str, e: cudarc::driver::DriverError) -> Error {
        Error::Backend(format!("CUDA error in {what} at step {}: {e}", self.steps))
    }

    fn f(&self, k: Kernel) -> std::result::Result<&CudaFunction, cudarc::driver::DriverError> {
        self.funcs.get(&k).ok_or(cudarc::driver::DriverError(
            sys::CUresult::CUDA_ERROR_NOT_FOUND,
        ))
    }

    fn drift(&mut self) -> std::result::Result<(), cudarc::driver::DriverError> {
        let n = self.n as u32;
        let f = self.f(Kernel::Drift)?.clone();
        let s = &mut self.state;
        let mut l = self.stream.launch_builder(&f);
        l.arg(&n)
            .arg(&mut s.pos)
            .arg(&mut s.carry)
            .arg(&s.vel)
            .arg(&s.acc)
            .arg(&self.dt);
        unsafe { l.launch(grid_for(self.n)) }.map(|_| ())
    }

    fn discharge_launch(&mut self) -> std::result::Result<(), cudarc::driver::DriverError> {
        let n = self.n as u32;
        let f = self.f(Kernel::Discharge)?.clone();
        let plane = ByValue(self.discharge);
        let park = ByValue(self.grid);
        let s = &mut self.state;
        let mut l = self.stream.launch_builder(&f);
        l.arg(&n)
            .arg(&mut s.pos)
            .arg(&mut s.vel)
            .arg(&mut s.acc)
            .arg(&mut s.angvel)
            .arg(&mut s.ptype)
            .arg(&plane)
            .arg(&park);
        unsafe { l.launch(grid_for(self.n)) }.map(|_| ())
    }

    fn scan(&mut self) -> std::result::Result<(), cudarc::driver::DriverError> {
        let chunk = SCAN_CHUNK as u32;
        let levels = self.scan_levels.len();
        // Reduce upward: counts -> level 0 partials -> level 1 ...
        for k in 0..levels {
            let f = self.f(Kernel::ScanReduce)?.clone();
            let (input_len, input): (usize, &CudaSlice<u32>) = if k == 0 {
                (self.n_cells, &self.counts)
            } else {
                (self.scan_levels[k - 1].0.len(), &self.scan_levels[k - 1].0)
            };
            let n_chunks = self.scan_levels[k].0.len();
            let (il, nc) = (input_len as u32, n_chunks as u32);
            let mut l = self.stream.launch_builder(&f);
            l.arg(&il)
                .arg(input)
                .arg(&chunk)
                .arg(&self.scan_levels[k].0)
                .arg(&nc);
            unsafe { l.launch(grid_for(n_chunks)) }?;
        }
        // The top fits one chunk: one thread scans it.
        let f = self.f(Kernel::ScanSerial)?.clone();
        if let Some((top_partial, top_offsets)) = self.scan_levels.last() {
            let len = top_partial.len() as u32;
            let mut l = self.stream.launch_builder(&f);
            l.arg(&len).arg(top_partial).arg(top_offsets);
            unsafe {
                l.launch(LaunchConfig {
                    grid_dim: (1, 1, 1),
                    block_dim: (1, 1, 1),
                    shared_mem_bytes: 0,
                })
            }?;
        }
        // Apply downward: each level's offsets start its chunks.
        let f = self.f(Kernel::ScanApply)?.clone();
        for k in (0..levels).rev() {
            let n_chunks = self.scan_levels[k].0.len() as u32;
            if k == 0 {
                let il = self.n_cells as u32;
                let mut l = self.stream.launch_builder(&f);
                l.arg(&il)
                    .arg(&self.counts)
                    .arg(&chunk)
                    .arg(&self.scan_levels[0].1)
                    .arg(&n_chunks)
                    .arg(&self.cell_start)
                    .arg(&self.cell_end);
                unsafe { l.launch(grid_for(n_chunks as usize)) }?;
            } else {
                let (lower, upper) = self.scan_levels.split_at(k);
                let il = lower[k - 1].0.len() as u32;
                let null = 0u64;
                let mut l = self.stream.launch_builder(&f);
                l.arg(&il)
                    .arg(&lower[k - 1].0)
                    .arg(&chunk)
                    .arg(&upper[0].1)
                    .arg(&n_chunks)
                    .arg(&lower[k - 1].1)
                    .arg(&null);
                unsafe { l.launch(grid_for(n_chunks as usize)) }?;
            }
        }
        if levels == 0 {
            // Few cells: one chunk covers them all.
            let (il, one) = (self.n_cells as u32, 1u32);
            let c = self.n_cells.max(1) as u32;
            let mut l = self.stream.launch_builder(&f);
            l.arg(&il)
                .arg(&self.counts)
                .arg(&c)
                .arg(&self.zero_offset)
                .arg(&one)
                .arg(&self.cell_start)
                .arg(&self.cell_end);
            unsafe { l.launch(grid_for(1)) }?;
        }
        Ok(())
    }

    fn rebuild_grid(&mut self) -> std::result::Result<(), cudarc::driver::DriverError> {
        let n = self.n as u32;
        let nc = self.n_cells as u32;
        self.stream.memset_zeros(&mut self.counts)?;
        let f = self.f(Kernel::HashCount)?.clone();
        let g = ByValue(self.grid);
        let mut l = self.stream.launch_builder(&f);
        l.arg(&n)
            .arg(&self.state.pos)
            .arg(&g)
            .arg(&self.keys)
            .arg(&self.rank)
            .arg(&self.counts)
            .arg(&nc);
        unsafe { l.launch(grid_for(self.n)) }?;
        self.scan()?;
        let f = self.f(Kernel::Scatter)?.clone();
        let mut l = self.stream.launch_builder(&f);
        l.arg(&n)
            .arg(&self.keys)
            .arg(&self.rank)
            .arg(&self.cell_start)
            .arg(&nc)
            .arg(&self.order);
        unsafe { l.launch(grid_for(self.n)) }?;
        let f = self.f(Kernel::SortCells)?.clone();
        let mut l = self.stream.launch_builder(&f);
        l.arg(&nc)
            .arg(&self.cell_start)
            .arg(&self.cell_end)
            .arg(&self.order)
            .arg(&n);
        unsafe { l.launch(grid_for(self.n_cells)) }?;
        if self.layout == Layout::Sorted {
            let f = self.f(Kernel::Gather)?.clone();
            let (s, d) = (&self.state, &self.scratch);
            let mut l = self.stream.launch_builder(&f);
            l.arg(&n)
                .arg(&self.order)
                .arg(&s.pos)
                .arg(&s.carry)
                .arg(&s.vel)
                .arg(&s.acc)
                .arg(&s.quat)
                .arg(&s.angvel)
                .arg(&s.ptype)
                .arg(&s.id)
                .arg(&d.pos)
                .arg(&d.carry)
                .arg(&d.vel)
                .arg(&d.acc)
                .arg(&d.quat)
                .arg(&d.angvel)
                .arg(&d.ptype)
                .arg(&d.id);
            unsafe { l.launch(grid_for(self.n)) }?;
            std::mem::swap(&mut self.state, &mut self.scratch);
        }
        Ok(())
    }

    fn contacts(&mut self) -> std::result::Result<(), cudarc::driver::DriverError> {
        let n = self.n as u32;
        let nc = self.n_cells as u32;
        let g = ByValue(self.grid);
        let s = &self.state;
        if let Some(d) = &self.dynamic {
            let pos = ptr(&s.pos, &self.stream);
            let args = d.args_for(pos).ok_or(cudarc::driver::DriverError(
                sys::CUresult::CUDA_ERROR_INVALID_VALUE,
            ))?;
            let pick = |plain, friction| if self.flags.friction { friction } else { plain };
            let launch = |k: Kernel, cfg: LaunchConfig| {
                let f = self.f(k)?.clone();
                let mut l = self.stream.launch_builder(&f);
                l.arg(args);
                unsafe { l.launch(cfg) }.map(|_| ())
            };
            // The split launches the pair blocks from here, between the rows
            // and the gather; the dynamic parents launch theirs themselves.
            if self.split {
                launch(
                    pick(Kernel::ContactsSplitRows, Kernel::ContactsSplitRowsFriction),
                    grid_for(self.n),
                )?;
                let pair_blocks = LaunchConfig {
                    grid_dim: (d.parent_blocks as u32 * SPLIT_SPREAD, 1, 1),
                    block_dim: (CHILD_BLOCK, 1, 1),
                    shared_mem_bytes: 0,
                };
                launch(
                    pick(
                        Kernel::ContactsSplitPairs,
                        Kernel::ContactsSplitPairsFriction,
                    ),
                    pair_blocks,
                )?;
            } else {
                launch(
                    pick(Kernel::ContactsDynParent, Kernel::ContactsDynParentFriction),
                    grid_for(self.n),
                )?;
            }
            launch(
                pick(Kernel::ContactsDynGather, Kernel::ContactsDynGatherFriction),
                grid_for(self.n),
            )?;
            return Ok(());
        }
        match self.layout {
            Layout::Sorted if self.flags.polyhedra => {
                let k = if self.flags.friction {
                    Kernel::ContactsPolyFriction
                } else {
                    Kernel::ContactsPoly
                };
                let f = self.f(k)?.clone();
                let mut l = self.stream.launch_builder(&f);
                l.arg(&n)
                    .arg(&s.pos)
                    .arg(&s.vel)
                    .arg(&s.acc)
                    .arg(&s.angvel)
                    .arg(&s.ptype)
                    .arg(&s.quat)
                    .arg(&self.cell_start)
                    .arg(&self.cell_end)
                    .arg(&nc)
                    .arg(&g)
                    .arg(&self.types)
                    .arg(&self.n_types)
                    .arg(&self.pairs)
                    .arg(&self.shapes)
                    .arg(&self.n_shapes)
                    .arg(&self.dt)
                    .arg(&self.sums);
                unsafe { l.launch(grid_for(self.n)) }?;
            }
            Layout::Sorted => {
                let k = if self.flags.friction {
                    Kernel::ContactsSoaFriction
                } else {
                    Kernel::ContactsSoa
                };
                let f = self.f(k)?.clone();
                let mut l = self.stream.launch_builder(&f);
                l.arg(&n)
                    .arg(&s.pos)
                    .arg(&s.vel)
                    .arg(&s.acc)
                    .arg(&s.angvel)
                    .arg(&s.ptype)
                    .arg(&self.cell_start)
                    .arg(&self.cell_end)
                    .arg(&nc)
                    .arg(&g)
                    .arg(&self.types)
                    .arg(&self.n_types)
                    .arg(&self.pairs)
                    .arg(&self.dt)
                    .arg(&self.sums);
                unsafe { l.launch(grid_for(self.n)) }?;
            }
            Layout::Unsorted => {
                let f = self.f(Kernel::ContactsUnsorted)?.clone();
                let mut l = self.stream.launch_builder(&f);
                l.arg(&n)
                    .arg(&s.pos)
                    .arg(&s.vel)
                    .arg(&s.acc)
                    .arg(&s.angvel)
                    .arg(&s.ptype)
                    .arg(&self.order)
                    .arg(&self.cell_start)
                    .arg(&self.cell_end)
                    .arg(&nc)
                    .arg(&g)
                    .arg(&self.types)
                    .arg(&self.n_types)
                    .arg(&self.pairs)
                    .arg(&self.dt)
                    .arg(&self.sums);
                unsafe { l.launch(grid_for(self.n)) }?;
            }
        }
        Ok(())
    }

    fn world(&mut self) -> std::result::Result<(), cudarc::driver::DriverError> {
        if self.n_planes == 0 && self.mesh.triangles.is_empty() && !self.flags.drag {
            return Ok(());
        }
        let k = match (self.flags.friction, self.flags.drag, self.flags.polyhedra) {
            (false, false, false) => Kernel::World,
            (true, false, false) => Kernel::WorldFriction,
            (false, true, false) => Kernel::WorldDrag,
            (true, true, false) => Kernel::WorldFrictionDrag,
            (false, false, true) => Kernel::WorldPoly,
            (true, false, true) => Kernel::WorldPolyFriction,
            (false, true, true) => Kernel::WorldPolyDrag,
            (true, true, true) => Kernel::WorldPolyFrictionDrag,
        };
        let f = self.f(k)?.clone();
        let n = self.n as u32;
        let n_triangles = self.mesh.triangles.len() as u32;
        let mesh_grid = ByValue(self.mesh_grid);
        let n_mesh_cells = self.mesh.cells.len() as u32;
        let n_mesh_items = self.mesh.items.len() as u32;
        let s = &self.state;
        let mut l = self.stream.launch_builder(&f);
        l.arg(&n)
            .arg(&s.pos)
            .arg(&s.vel)
            .arg(&s.acc)
            .arg(&s.angvel)
            .arg(&s.ptype)
            .arg(&s.quat)
            .arg(&self.types)
            .arg(&self.n_types)
            .arg(&self.planes)
            .arg(&self.n_planes)
            .arg(&self.wall_params)
            .arg(&self.n_walls)
            .arg(&self.shapes)
            .arg(&self.n_shapes)
            .arg(&self.triangles)
            .arg(&n_triangles)
            .arg(&mesh_grid)
            .arg(&self.mesh_cells)
            .arg(&n_mesh_cells)
            .arg(&self.mesh_items)
            .arg(&n_mesh_items)
            .arg(&self.drag)
            .arg(&self.dt)
            .arg(&self.sums);
        unsafe { l.launch(grid_for(self.n)) }.map(|_| ())
    }

    fn forces(&mut self) -> std::result::Result<(), cudarc::driver::DriverError> {
        self.contacts()?;
        self.world()
    }

    fn kick_with_dt(
        &mut self,
        dt: f32,
        rotation: bool,
    ) -> std::result::Result<(), cudarc::driver::DriverError> {
        let k = match (rotation, self.flags.polyhedra) {
            (false, _) => Kernel::Kick,
            (true, false) => Kernel::KickRotation,
            (true, true) => Kernel::KickGeneral,
        };
        let f = self.f(k)?.clone();
        let n = self.n as u32;
        let gravity = ByValue(self.gravity);
        let s = &mut self.state;
        let mut l = self.stream.launch_builder(&f);
        l.arg(&n)
            .arg(&mut s.vel)
            .arg(&mut s.acc)
            .arg(&mut s.angvel)
            .arg(&mut s.quat)
            .arg(&s.ptype)
            .arg(&self.types)
            .arg(&self.n_types)
            .arg(&self.sums)
            .arg(&gravity)
            .arg(&dt);
        unsafe { l.launch(grid_for(self.n)) }.map(|_| ())
    }

    /// `a_0` from the initial forces: a kick with dt = 0 sets `acc` and
    /// leaves velocity, spin and orientation as they are.
    fn init_acceleration(&mut self) -> std::result::Result<(), cudarc::driver::DriverError> {
        self.kick_with_dt(0.0, false)
    }

    fn record(&mut self) -> std::result::Result<(), cudarc::driver::DriverError> {
        if self.timing {
            let e = self
                .stream
                .record_event(Some(sys::CUevent_flags::CU_EVENT_DEFAULT))?;
            self.events.push(e);
        }
        Ok(())
    }

    /// One step's launches; an error names the phase whose launch failed.
    fn step_launches(
        &mut self,
        rebuild: bool,
    ) -> std::result::Result<(), (&'static str, cudarc::driver::DriverError)> {
        let ev = |e| ("event", e);
        self.record().map_err(ev)?;
        self.drift().map_err(|e| ("blaze_drift", e))?;
        if self.remove {
            self.discharge_launch()
                .map_err(|e| ("blaze_discharge", e))?;
        }
        self.record().map_err(ev)?;
        if rebuild {
            self.rebuild_grid()
                .map_err(|e| ("the grid rebuild (hash, scan, scatter, sort, gather)", e))?;
        }
        self.record().map_err(ev)?;
        self.contacts().map_err(|e| ("the contact kernel", e))?;
        self.record().map_err(ev)?;
        self.world().map_err(|e| ("the world kernel", e))?;
        self.record().map_err(ev)?;
        let rot = self.flags.rotation;
        let dt = self.dt;
        self.kick_with_dt(dt, rot)
            .map_err(|e| ("the kick kernel", e))?;
        self.record().map_err(ev)
    }

    fn step_inner(
        &mut self,
    ) -> std::result::Result<(), (&'static str, cudarc::driver::DriverError)> {
        let rebuild = self.steps % self.sort_interval as u64 == 0;
        // A CUDA graph replays one whole step; the gather swaps the two state
        // buffers, so there is one graph per parity. Graphs need a rebuild
        // every step (sort_interval = 1) to keep the parity fixed.
        let graphable = self.use_graphs
            && (self.dynamic.is_none() || self.split)
            && !self.timing
            && self.sort_interval == 1
            && self.layout == Layout::Sorted;
        if graphable {
            if self.graphs.is_none() {
                let mut captured = Vec::new();
                let cap = |e| ("the CUDA graph capture", e);
                for _ in 0..2 {
                    self.stream
                        .begin_capture(
                            sys::CUstreamCaptureMode::CU_STREAM_CAPTURE_MODE_THREAD_LOCAL,
                        )
                        .map_err(cap)?;
                    let launched = self.step_launches(true);
                    let graph = self
                        .stream
                        .end_capture(sys::CUgraphInstantiate_flags(0))
                        .map_err(cap)?;
                    launched?;
                    captured.push(graph.ok_or(cap(cudarc::driver::DriverError(
                        sys::CUresult::CUDA_ERROR_STREAM_CAPTURE_INVALIDATED,
                    )))?);
                }
                // Capture swapped the buffers twice: back where it started.
                let b = captured.pop();
                let a = captured.pop();
                if let (Some(a), Some(b)) = (a, b) {
                    self.graphs = Some([a, b]);
                    self.graph_next = 0;
                }
            }
            if let Some(g) = &self.graphs {
                g[self.graph_next]
                    .launch()
                    .map_err(|e| ("the CUDA graph of one step", e))?;
                self.graph_next ^= 1;
                std::mem::swap(&mut self.state, &mut self.scratch);
                return Ok(());
            }
        }
        self.step_launches(rebuild)?;
        if self.timing {
            self.stream
                .synchronize()
                .map_err(|e| ("a step (at its end)", e))?;
            let ev = std::mem::take(&mut self.events);
            let ms = |a: usize, b: usize| -> Duration {
                ev[a]
                    .elapsed_ms(&ev[b])
                    .map(|x| Duration::from_secs_f64(x as f64 / 1e3))
                    .unwrap_or_default()
            };
            if ev.len() == 6 {
                self.times.integrate += ms(0, 1) + ms(4, 5);
                self.times.sort += ms(1, 2);
                self.times.contact += ms(2, 3);
                self.times.world += ms(3, 4);
            }
        }
        Ok(())
    }

    /// Runs `k` steps and returns their device time, from events recorded
    /// before and after on the stream.
    pub fn time_steps(&mut self, k: u64) -> Result<Duration> {
        let ev = |b: &Self| {
            b.stream
                .record_event(Some(sys::CUevent_flags::CU_EVENT_DEFAULT))
                .map_err(|e| b.launch_error("recording an event", e))
        };
        let start = ev(self)?;
        for _ in 0..k {
            self.step()?;
        }
        let end = ev(self)?;
        end.synchronize()
            .map_err(|e| self.launch_error("a step", e))?;
        let ms = start
            .elapsed_ms(&end)
            .map_err(|e| self.launch_error("reading an event", e))?;
        Ok(Duration::from_secs_f64(ms as f64 / 1e3))
    }

    /// Waits for the device (for benchmark timing).
    pub fn synchronize(&self) -> Result<()> {
        self.stream
            .synchronize()
            .map_err(|e| self.launch_error("a step", e))
    }

    /// Runs the sorted-layout contact kernel and the array-of-structures one
    /// `reps` times each on the current state and returns their device times
    /// (the paper's AoS ablation, frictionless sphere kernels).
    pub fn time_contact_layouts(&mut self, reps: usize) -> Result<(Duration, Duration)> {
        if self.flags.friction || self.flags.polyhedra || self.layout != Layout::Sorted {
            return Err(Error::Backend(
                "the layout ablation runs frictionless spheres in the sorted layout".into(),
            ));
        }
        let inner = |b: &mut Self| -> std::result::Result<(Duration, Duration), cudarc::driver::DriverError> {
            let n = b.n as u32;
            let nc = b.n_cells as u32;
            let g = ByValue(b.grid);
            let mut aos = b.stream.alloc_zeros::<u8>(std::mem::size_of::<ParticleAos<f32>>() * b.n.max(1))?;
            let f = b.f(Kernel::PackAos)?.clone();
            let s = &b.state;
            let mut l = b.stream.launch_builder(&f);
            l.arg(&n).arg(&s.pos).arg(&s.vel).arg(&s.acc).arg(&s.angvel).arg(&s.ptype).arg(&mut aos);
            unsafe { l.launch(grid_for(b.n)) }?;
            let ev = |st: &Arc<CudaStream>| st.record_event(Some(sys::CUevent_flags::CU_EVENT_DEFAULT));
            let fa = b.f(Kernel::ContactsAos)?.clone();
            let e0 = ev(&b.stream)?;
            for _ in 0..reps {
                // The ablation scene is frictionless spheres: the engine's
                // own SoA contact launch.
                b.contacts()?;
            }
            let e1 = ev(&b.stream)?;
            for _ in 0..reps {
                let mut l = b.stream.launch_builder(&fa);
                l.arg(&n)
                    .arg(&aos)
                    .arg(&b.cell_start)
                    .arg(&b.cell_end)
                    .arg(&nc)
                    .arg(&g)
                    .arg(&b.types)
                    .arg(&b.n_types)
                    .arg(&b.pairs)
                    .arg(&b.dt)
                    .arg(&b.sums);
                unsafe { l.launch(grid_for(b.n)) }?;
            }
            let e2 = ev(&b.stream)?;
            e2.synchronize()?;
            let d = |a: &CudaEvent, c: &CudaEvent| Duration::from_secs_f64(a.elapsed_ms(c).unwrap_or(0.0) as f64 / 1e3);
            Ok((d(&e0, &e1), d(&e1, &e2)))
        };
        let r = inner(self).map_err(|e| self.launch_error("the layout ablation", e))?;
        // The ablation overwrote the force sums: recompute them.
        self.forces()
            .map_err(|e| self.launch_error("contacts", e))?;
        Ok(r)
    }

    fn download_rows(&self) -> Result<Vec<ParticleRow>> {
        let e = |err| self.launch_error("reading back the state", err);
        let s = &self.state;
        let pos = self.stream.clone_dtoh(&s.pos).map_err(e)?;
        let carry = self.stream.clone_dtoh(&s.carry).map_err(e)?;
        let vel = self.stream.clone_dtoh(&s.vel).map_err(e)?;
        let quat = self.stream.clone_dtoh(&s.quat).map_err(e)?;
        let angvel = self.stream.clone_dtoh(&s.angvel).map_err(e)?;
        let ptype = self.stream.clone_dtoh(&s.ptype).map_err(e)?;
        let id = self.stream.clone_dtoh(&s.id).map_err(e)?;
        let v3 = |a: &[f32], i: usize| [a[3 * i] as f64, a[3 * i + 1] as f64, a[3 * i + 2] as f64];
        Ok((0..self.n)
            .map(|i| ParticleRow {
                id: id[i],
                ptype: ptype[i],
                pos: compensated_position(v3(&pos, i), v3(&carry, i)),
                vel: v3(&vel, i),
                // Stored as glam's (x, y, z, w).
                quat: [
                    quat[4 * i + 3] as f64,
                    quat[4 * i] as f64,
                    quat[4 * i + 1] as f64,
                    quat[4 * i + 2] as f64,
                ],
                angvel: v3(&angvel, i),
            })
            .collect())
    }
}

impl Backend for CudaBackend {
    fn describe(&self) -> String {
        format!("gpu {} (f32)", self.device)
    }

    fn n_particles(&self) -> usize {
        self.n
    }

    fn steps_done(&self) -> u64 {
        self.steps
    }

    fn step(&mut self) -> Result<()> {
        // Gates open between steps: the triangles are rewritten in place, so
        // captured graphs stay valid.
        if self.mesh.open_gates((self.steps + 1) as f64 * self.dt_f64) {
            let tris = self.mesh.triangles_as::<f32>();
            self.stream
                .memcpy_htod(bytemuck::cast_slice::<_, u8>(&tris), &mut self.triangles)
                .map_err(|e| self.launch_error("opening a gate", e))?;
        }
        self.step_inner().map_err(|(what, e)| {
            Error::Backend(format!(
                "CUDA error in {what} at step {} (a fault inside a kernel surfaces at the next launch or sync): {e}",
                self.steps + 1
            ))
        })?;
        self.steps += 1;
        Ok(())
    }

    fn stats(&mut self) -> Result<StepStats> {
        let n = self.n as u32;
        let chunk = STATS_CHUNK as u32;
        let n_chunks = self.n.div_ceil(STATS_CHUNK);
        let nch = n_chunks as u32;
        let gravity = ByValue(self.gravity);
        let discharge = ByValue(self.discharge);
        let f = self
            .f(Kernel::StatsPartials)
            .map_err(|e| self.launch_error("statistics", e))?
            .clone();
        let s = &self.state;
        let mut l = self.stream.launch_builder(&f);
        l.arg(&n)
            .arg(&chunk)
            .arg(&s.pos)
            .arg(&s.vel)
            .arg(&s.quat)
            .arg(&s.angvel)
            .arg(&s.ptype)
            .arg(&self.sums)
            .arg(&self.types)
            .arg(&self.n_types)
            .arg(&gravity)
            .arg(&discharge)
            .arg(&self.count_discharge)
            .arg(&self.partials)
            .arg(&nch);
        unsafe { l.launch(grid_for(n_chunks)) }
            .map_err(|e| self.launch_error("kernel blaze_stats_partials", e))?;
        let raw = self
            .stream
            .clone_dtoh(&self.partials)
            .map_err(|e| self.launch_error("the steps before these statistics", e))?;
        let parts: &[StatsPartial] = bytemuck::cast_slice(&raw[..PARTIAL_WORDS * n_chunks]);
        let total = reduce_partials(parts);
        if total.non_finite > 0 {
            let rows = self.download_rows()?;
            let bad = rows.iter().find(|r| {
                !(r.pos
                    .iter()
                    .chain(&r.vel)
                    .chain(&r.angvel)
                    .all(|x| x.is_finite()))
            });
            let reason = match bad {
                Some(r) => format!(
                    "particle {} has a non-finite state (position {:?}, velocity {:?})",
                    r.id, r.pos, r.vel
                ),
                None => "a particle has a non-finite state".into(),
            };
            return Err(Error::Simulation {
                step: self.steps,
                reason,
            });
        }
        let mut st = step_stats(&total, self.n, self.steps, self.dt_f64);
        st.launch_failures = self.dynamic_failures()?;
        Ok(st)
    }

    fn snapshot(&mut self) -> Result<Vec<ParticleRow>> {
        let mut rows = self.download_rows()?;
        rows.sort_unstable_by_key(|r| r.id);
        Ok(rows)
    }

    fn trace(&mut self, ids: &[u32]) -> Result<Vec<ParticleRow>> {
        let rows = self.snapshot()?;
        ids.iter()
            .map(|&id| {
                rows.get(id as usize)
                    .copied()
                    .ok_or_else(|| Error::Simulation {
                        step: self.steps,
                        reason: format!("traced particle {id} does not exist"),
                    })
            })
            .collect()
    }

    fn row_at_slot(&mut self, slot: u64) -> Result<ParticleRow> {
        let steps = self.steps;
        self.download_rows()?
            .get(slot as usize)
            .copied()
            .ok_or_else(|| Error::Simulation {
                step: steps,
                reason: format!("no particle in slot {slot}"),
            })
    }

    fn phase_times(&self) -> PhaseTimes {
        self.times
    }

    fn reset_phase_times(&mut self) {
        self.times = PhaseTimes::default();
    }
}
