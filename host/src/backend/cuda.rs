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
use std::sync::Arc;
use std::time::Duration;

use blaze_kernels::args::{
    ContactArgs, DevPtr, DriftArgs, FrameArgs, GridArgs, HistoryArgs, KickArgs, PairTables,
    ScanArgs, StatePtrs, StatsArgs, WorldArgs,
};
use blaze_kernels::contact_model::ContactHistory;
use blaze_kernels::dynamic::{DynArgs, CHILD_BLOCK, PARENT_BLOCK, SPLIT_SPREAD};
use blaze_kernels::forces::{ContactSum, ParticleAos};
use blaze_kernels::frame::PARTICLE_BYTES;
use blaze_kernels::params::{ContactParams, ParticleType, Plane, Triangle};
use blaze_kernels::registry::{Family, Flags, Kernel, BLOCK};
use blaze_kernels::shape::ConvexShape;
use blaze_kernels::stats::StatsPartial;
use cudarc::driver::{
    sys, CudaContext, CudaEvent, CudaFunction, CudaGraph, CudaModule, CudaStream, DeviceRepr,
    DriverError, LaunchConfig, PinnedHostSlice, PushKernelArg,
};
use glam::{Quat, Vec3};

use super::cuda_dynamic::DynamicPhase;
use super::cuda_module::load_module;
pub use super::cuda_module::{
    auto_picks_dynamic, devices, driver_present, register_ptx, select_ptx, with_launch_bounds,
    DeviceInfo, Layout, PtxTable,
};
use super::device_buf::DeviceBuf;
use super::tables::Tables;
use super::{
    reduce_partials, step_stats, store_records, store_rows, Backend, ParticleRow, PhaseTimes,
    StepStats, STATS_CHUNK,
};
use crate::engine::checkpoint::{Capture, Checkpoint};
use crate::engine::grid::Grid;
use crate::engine::memory;
use crate::engine::model::ContactRecord;
use crate::engine::model::{Model, NarrowPhase};
use crate::engine::sim::{Device, Precision};
use crate::engine::state::{compensated_position, State};
use crate::error::{Error, Result};
use crate::scene::mesh::MeshGrid;
use blaze_kernels::math::to_f64x3;

/// A `Pod` value passed to a kernel by value.
#[repr(transparent)]
#[derive(Clone, Copy)]
struct ByValue<T>(T);
// SAFETY: T is Pod (plain bytes); kernels take it as the same repr(C) type.
unsafe impl<T: bytemuck::Pod> DeviceRepr for ByValue<T> {}

/// Items per thread in the scan's chunks.
const SCAN_CHUNK: usize = 128;

fn grid_for(n: usize) -> LaunchConfig {
    LaunchConfig {
        grid_dim: ((n as u32).div_ceil(BLOCK).max(1), 1, 1),
        block_dim: (BLOCK, 1, 1),
        shared_mem_bytes: 0,
    }
}

/// One thread.
const SERIAL: LaunchConfig = LaunchConfig {
    grid_dim: (1, 1, 1),
    block_dim: (1, 1, 1),
    shared_mem_bytes: 0,
};

/// Device copies of the state arrays; the backend keeps two, and the
/// gather writes the other.
struct DeviceState {
    pos: DeviceBuf<Vec3>,
    /// The compensated positions' carries ([`State::pos_carry`]).
    carry: DeviceBuf<Vec3>,
    vel: DeviceBuf<Vec3>,
    acc: DeviceBuf<Vec3>,
    quat: DeviceBuf<Quat>,
    angvel: DeviceBuf<Vec3>,
    ptype: DeviceBuf<u32>,
    id: DeviceBuf<u32>,
}

impl DeviceState {
    fn upload(st: &Arc<CudaStream>, h: &State<f32>) -> std::result::Result<Self, DriverError> {
        Ok(DeviceState {
            pos: DeviceBuf::upload(st, &h.pos)?,
            carry: DeviceBuf::upload(st, &h.pos_carry)?,
            vel: DeviceBuf::upload(st, &h.vel)?,
            acc: DeviceBuf::upload(st, &h.acc)?,
            quat: DeviceBuf::upload(st, &h.quat)?,
            angvel: DeviceBuf::upload(st, &h.angvel)?,
            ptype: DeviceBuf::upload(st, &h.ptype)?,
            id: DeviceBuf::upload(st, &h.id)?,
        })
    }

    fn ptrs(&self, st: &Arc<CudaStream>) -> StatePtrs {
        StatePtrs {
            pos: self.pos.ptr(st),
            carry: self.carry.ptr(st),
            vel: self.vel.ptr(st),
            acc: self.acc.ptr(st),
            quat: self.quat.ptr(st),
            angvel: self.angvel.ptr(st),
            ptype: self.ptype.ptr(st),
            id: self.id.ptr(st),
            n: self.pos.len() as u32,
            _pad: 0,
        }
    }
}

/// The read-only tables on the device.
struct DeviceTables {
    types: DeviceBuf<ParticleType<f32>>,
    pairs: DeviceBuf<ContactParams<f32>>,
    planes: DeviceBuf<Plane<f32>>,
    wall_params: DeviceBuf<ContactParams<f32>>,
    shapes: DeviceBuf<ConvexShape<f32>>,
    /// Rewritten in place when a gate opens.
    triangles: DeviceBuf<Triangle<f32>>,
    mesh_cells: DeviceBuf<u32>,
    mesh_items: DeviceBuf<u32>,
}

/// The grid's device buffers.
struct DeviceGrid {
    keys: DeviceBuf<u32>,
    rank: DeviceBuf<u32>,
    counts: DeviceBuf<u32>,
    cell_start: DeviceBuf<u32>,
    cell_end: DeviceBuf<u32>,
    order: DeviceBuf<u32>,
    /// Scan hierarchy: partial sums and their offsets per level.
    scan_levels: Vec<(DeviceBuf<u32>, DeviceBuf<u32>)>,
    zero_offset: DeviceBuf<u32>,
}

/// Every argument block of the launches made while state buffer `p` is the
/// current one, built once.
#[derive(Clone, Copy)]
struct Blocks {
    drift: DriftArgs,
    grid: GridArgs,
    contacts: ContactArgs,
    world: WorldArgs,
    kick: KickArgs,
    stats: StatsArgs,
}

/// The live view's frame on the device, the page-locked host memory it and
/// its statistics' partials are read back through, and for a frame not
/// yet taken, its step and the event of its copies.
struct FrameBuffers {
    device: DeviceBuf<u8>,
    host: PinnedHostSlice<u8>,
    partials: PinnedHostSlice<u8>,
    /// The step of the frame on its way, and the events before its kernel
    /// and after its copies.
    copied: Option<(u64, CudaEvent, CudaEvent)>,
    /// How long the last frame taken held the stream.
    device_time: Duration,
}

pub struct CudaBackend {
    ctx: Arc<CudaContext>,
    stream: Arc<CudaStream>,
    _module: Arc<CudaModule>,
    funcs: HashMap<Kernel, CudaFunction>,
    device: String,
    ptx_target: u32,
    n: usize,
    n_cells: usize,
    tables: Tables<f32>,
    dev_tables: DeviceTables,
    mesh: MeshGrid,
    dt_f64: f64,
    sort_interval: u32,
    layout: Layout,
    /// The two state buffers; `cur` is the current one.
    states: [DeviceState; 2],
    cur: usize,
    grid: DeviceGrid,
    sums: DeviceBuf<ContactSum<f32>>,
    partials: DeviceBuf<StatsPartial>,
    /// By parity of `cur`.
    blocks: [Blocks; 2],
    /// The scan's launches in order: reduce up, the top, apply down.
    scan: Vec<(Family, ScanArgs, LaunchConfig)>,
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
    /// The contact store, for scenes with tangential history.
    store: Option<DeviceStore>,
    /// The live view's frame, allocated with its first.
    frame_out: Option<FrameBuffers>,
}

/// The contact store on the device: two sets of rows, `slots` records per
/// particle; a force evaluation reads `rows[old]` and writes the other,
/// then `old` flips. With a rebuild every step it flips with the state
/// parity, so each captured graph holds the right pair.
struct DeviceStore {
    rows: [DeviceBuf<ContactHistory<f32>>; 2],
    old: usize,
    slots: u32,
    /// The grid was re-sorted since `rows[old]` was written.
    remap: bool,
    /// Springs grow in this evaluation (not in the initial one).
    advance: bool,
}

/// The device's memory against what a model needs (the estimate of
/// [`crate::engine::memory`]), read before anything is allocated.
#[derive(Clone, Copy)]
struct Budget {
    n: usize,
    need: u64,
    free: u64,
    total: u64,
}

impl Budget {
    fn of(ctx: &CudaContext, model: &Model) -> Result<Self> {
        let (free, total) = ctx.mem_get_info().map_err(|e| {
            Error::Backend(format!("CUDA error while reading the device's memory: {e}"))
        })?;
        let need = memory::estimate(model, Device::Gpu, Precision::F32).device;
        // BLAZE_GPU_MEMORY_LIMIT (bytes) caps what counts as free, as
        // BLAZE_MEMORY_LIMIT does for the host: a test of the refusal.
        let cap = std::env::var("BLAZE_GPU_MEMORY_LIMIT")
            .ok()
            .and_then(|v| v.trim().parse::<u64>().ok());
        Ok(Budget {
            n: model.n_particles(),
            need,
            free: cap.map_or(free as u64, |c| c.min(free as u64)),
            total: total as u64,
        })
    }

    /// About how many particles of this scene the free memory holds.
    fn fits(&self) -> u64 {
        (self.n as f64 * self.free as f64 / self.need.max(1) as f64) as u64
    }

    fn words(&self) -> String {
        format!(
            "about {} for {} particles, and device 0 has {} free of {}; about {} particles of this scene would fit",
            memory::words(self.need),
            self.n,
            memory::words(self.free),
            memory::words(self.total),
            self.fits()
        )
    }

    /// A scene that does not fit is the user's input: refused, exit 2.
    fn check(&self, model: &Model) -> Result<()> {
        if self.need <= self.free {
            return Ok(());
        }
        Err(Error::SceneValue {
            file: model.source.clone(),
            field: "particles".into(),
            value: format!("{} particles", self.n),
            reason: format!(
                "the run needs {} of GPU memory: {}",
                memory::words(self.need),
                self.words()
            ),
        })
    }

    /// What a failed allocation of `what` (`bytes`) means for the user.
    fn oom(self, what: &'static str, bytes: u64) -> impl Fn(DriverError) -> Error {
        move |e| {
            Error::Backend(format!(
                "out of GPU memory allocating {what} ({}): the run needs {}: {e}",
                memory::words(bytes),
                self.words()
            ))
        }
    }
}

/// Bytes of `count` values of `T`.
fn bytes_of<T>(count: usize) -> u64 {
    (count as u64).saturating_mul(std::mem::size_of::<T>() as u64)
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
        if model.lists() {
            return Err(Error::Backend(format!(
                "{}: grid.skin = {:e} m: the neighbour list runs on the CPU backend so far (issue \
                 27); run with --device cpu, or without grid.skin",
                model.source, model.neighbours.skin
            )));
        }
        if layout == Layout::Unsorted && (model.flags.friction || model.flags.polyhedra) {
            return Err(Error::Backend(
                "the unsorted layout is only built for frictionless scenes".into(),
            ));
        }
        let ctx = CudaContext::new(0)
            .map_err(|e| Error::Backend(format!("--device gpu: cannot open CUDA device 0: {e}")))?;
        // One stream, so the driver need not track events per buffer.
        // SAFETY: every launch and copy below goes through `stream`.
        unsafe { ctx.disable_event_tracking() };
        let stream = ctx
            .new_stream()
            .map_err(|e| Error::Backend(format!("CUDA error while creating a stream: {e}")))?;
        let loaded = load_module(&ctx, model, layout)?;
        let mut funcs = HashMap::new();
        for k in Kernel::all(loaded.dynamic) {
            let f = loaded
                .module
                .load_function(&k.to_string())
                .map_err(|e| Error::Backend(format!("the PTX lacks kernel {k}: {e}")))?;
            funcs.insert(k, f);
        }
        if model.flags.polyhedra {
            // The polyhedron narrow phase keeps two vertex sets and two
            // clipping buffers per thread (about 2.3 KB) in calls that are not
            // all inlined: give each thread a stack that holds them.
            ctx.set_limit(sys::CUlimit::CU_LIMIT_STACK_SIZE, 8192)
                .map_err(|e| {
                    Error::Backend(format!("CUDA error while raising the stack size: {e}"))
                })?;
        }
        let n = model.n_particles();
        let budget = Budget::of(&ctx, model)?;
        budget.check(model)?;
        let oom = |what, bytes| budget.oom(what, bytes);
        let state_bytes = bytes_of::<f32>(n * 19) + bytes_of::<u32>(2 * n);
        let tables = Tables::<f32>::new(model);
        let mesh = model.mesh_grid.clone();
        let host_grid = Grid::<f32>::new(model.domain, model.cell_size, n);
        let n_cells = host_grid.n_cells();
        // A resumed run's exact state, in its slot order, or the scene's.
        let ck = model.checkpoint.as_deref();
        if let Some(c) = ck.filter(|c| c.width != 4 || c.particles.len() != n) {
            return Err(Error::Backend(format!(
                "the checkpoint holds {} particles in f{}; this run has {n} in f32",
                c.particles.len(),
                c.width * 8
            )));
        }
        let host = ck.map_or_else(|| State::<f32>::from_model(model), |c| c.state());
        let states = [
            DeviceState::upload(&stream, &host).map_err(oom("the particle state", state_bytes))?,
            DeviceState::upload(&stream, &host).map_err(oom("the particle state", state_bytes))?,
        ];
        let dev_tables = upload_tables(&stream, &tables, &mesh).map_err(oom(
            "the tables",
            bytes_of::<Triangle<f32>>(mesh.triangles.len())
                + bytes_of::<u32>(mesh.cells.len() + mesh.items.len()),
        ))?;
        let grid = device_grid(&stream, n, n_cells)
            .map_err(oom("the grid", bytes_of::<u32>(4 * n + 3 * n_cells)))?;
        let sums = match ck {
            Some(c) => DeviceBuf::upload(&stream, &c.sums::<f32>()),
            None => DeviceBuf::zeros(&stream, n),
        }
        .map_err(oom("the force sums", bytes_of::<ContactSum<f32>>(n)))?;
        let partials = DeviceBuf::zeros(&stream, n.div_ceil(STATS_CHUNK)).map_err(oom(
            "the statistics",
            bytes_of::<StatsPartial>(n.div_ceil(STATS_CHUNK)),
        ))?;
        let store = match model.flags.history {
            false => None,
            true => {
                let slots = model.contact_slots as usize;
                let first = match ck {
                    Some(c) => c.store_rows::<f32>(),
                    None => store_rows::<f32>(&model.initial_contacts, n, slots),
                };
                if first.len() != n * slots {
                    return Err(Error::Backend(format!(
                        "the checkpoint's contact store has {} slots per particle; this run has {slots}",
                        ck.map_or(0, |c| c.slots)
                    )));
                }
                let err = oom(
                    "the contact store",
                    bytes_of::<ContactHistory<f32>>(2 * n * slots),
                );
                Some(DeviceStore {
                    rows: [
                        DeviceBuf::upload(&stream, &first).map_err(&err)?,
                        DeviceBuf::zeros(&stream, n * slots).map_err(&err)?,
                    ],
                    old: 0,
                    slots: model.contact_slots,
                    remap: false,
                    advance: false,
                })
            }
        };
        let mut b = CudaBackend {
            device: loaded.device,
            ptx_target: loaded.ptx_target,
            n,
            n_cells,
            tables,
            dev_tables,
            mesh,
            dt_f64: model.dt,
            sort_interval: model.sort_interval,
            layout,
            states,
            cur: 0,
            grid,
            sums,
            partials,
            blocks: [zeroed_blocks(); 2],
            scan: Vec::new(),
            steps: model.start_step,
            timing: false,
            times: PhaseTimes::default(),
            events: Vec::new(),
            graphs: None,
            graph_next: 0,
            use_graphs: true,
            dynamic: None,
            split: loaded.split,
            store,
            frame_out: None,
            _module: loaded.module,
            funcs,
            stream,
            ctx,
        };
        b.blocks = [
            b.build_blocks(0, host_grid.params),
            b.build_blocks(1, host_grid.params),
        ];
        b.scan = b.scan_launches();
        const _: () = assert!(BLOCK == PARENT_BLOCK);
        if loaded.dynamic || b.split {
            b.start_dynamic()?;
        }
        match ck {
            // As the checkpoint left it: no forces, no grid until the first
            // step sorts (see `CpuBackend::restore`).
            Some(c) => b.set_gravity(c.gravity)?,
            None => b.start()?,
        }
        if let Some(s) = &mut b.store {
            s.advance = true;
        }
        b.stream
            .synchronize()
            .map_err(|e| b.launch_error("set-up", e))?;
        Ok(b)
    }

    /// Initial grid and forces, so the first step has a_0 (the store's
    /// springs do not grow in them).
    fn start(&mut self) -> Result<()> {
        self.rebuild_grid()
            .map_err(|e| self.launch_error("the initial grid", e))?;
        self.forces()
            .map_err(|e| self.launch_error("the initial forces", e))?;
        self.init_acceleration()
            .map_err(|e| self.launch_error("the initial forces", e))
    }

    pub fn ptx_target(&self) -> u32 {
        self.ptx_target
    }

    /// Per-slot contact sums of the last force evaluation (for tests).
    pub fn contact_sums(&self) -> Result<Vec<ContactSum<f32>>> {
        self.sums
            .download(&self.stream)
            .map_err(|e| self.launch_error("reading the contact sums", e))
    }

    /// The variant of `family` this scene runs, with its registers a
    /// thread and the blocks of [`BLOCK`] threads that fit on one
    /// multiprocessor at once, as the loaded module has them.
    pub fn occupancy(&self, family: Family) -> Result<(Kernel, u32, u32)> {
        let k = self.kernel(family);
        let f = self
            .funcs
            .get(&k)
            .ok_or_else(|| Error::Backend(format!("kernel {k} is not loaded")))?;
        let e = |err| self.launch_error("reading a kernel's occupancy", err);
        let regs = f.num_regs().map_err(e)?;
        let blocks = f
            .occupancy_max_active_blocks_per_multiprocessor(BLOCK, 0, None)
            .map_err(e)?;
        Ok((k, regs.max(0) as u32, blocks))
    }

    /// The polyhedron narrow phase that runs: flat, dynamic or split.
    pub fn narrow_phase_run(&self) -> NarrowPhase {
        match (&self.dynamic, self.split) {
            (None, _) => NarrowPhase::Flat,
            (Some(_), false) => NarrowPhase::Dynamic,
            (Some(_), true) => NarrowPhase::Split,
        }
    }

    /// The argument blocks of the launches while `states[p]` is current:
    /// every pointer they hold stays valid for the backend's life.
    fn build_blocks(&self, p: usize, grid: blaze_kernels::params::GridParams<f32>) -> Blocks {
        let st = &self.stream;
        let (t, d, g) = (&self.tables, &self.dev_tables, &self.grid);
        let (state, other) = (self.states[p].ptrs(st), self.states[1 - p].ptrs(st));
        let n_types = t.n_types();
        let sums = self.sums.ptr(st);
        let types = d.types.ptr(st);
        Blocks {
            drift: DriftArgs {
                state,
                dt: t.dt,
                discharge: t.discharge,
                grid,
            },
            grid: GridArgs {
                src: state,
                dst: other,
                keys: g.keys.ptr(st),
                rank: g.rank.ptr(st),
                counts: g.counts.ptr(st),
                cell_start: g.cell_start.ptr(st),
                cell_end: g.cell_end.ptr(st),
                order: g.order.ptr(st),
                n_cells: self.n_cells as u32,
                grid,
            },
            contacts: ContactArgs {
                state,
                tables: self.pair_tables(grid),
                order: g.order.ptr(st),
                aos: DevPtr::NULL,
                sums,
                // Filled in at each launch (`history_args`).
                history: bytemuck::Zeroable::zeroed(),
            },
            world: WorldArgs {
                state,
                types,
                planes: d.planes.ptr(st),
                wall_params: d.wall_params.ptr(st),
                shapes: d.shapes.ptr(st),
                triangles: d.triangles.ptr(st),
                mesh_cells: d.mesh_cells.ptr(st),
                mesh_items: d.mesh_items.ptr(st),
                sums,
                history: bytemuck::Zeroable::zeroed(),
                n_types,
                n_planes: t.planes.len() as u32,
                n_walls: t.n_walls,
                n_shapes: t.shapes.len() as u32,
                n_triangles: t.triangles.len() as u32,
                n_mesh_cells: self.mesh.cells.len() as u32,
                n_mesh_items: self.mesh.items.len() as u32,
                drag: t.drag,
                dt: t.dt,
                window_dt: t.window_dt,
                mesh_grid: t.mesh_grid,
                _pad: 0,
            },
            kick: KickArgs {
                state,
                types,
                sums,
                n_types,
                dt: t.dt,
                gravity: t.gravity,
                _pad: 0,
            },
            stats: StatsArgs {
                state,
                sums,
                types,
                out: self.partials.ptr(st),
                n_types,
                chunk: STATS_CHUNK as u32,
                n_chunks: self.n.div_ceil(STATS_CHUNK) as u32,
                count_discharge: t.count_discharge as u32,
                gravity: t.gravity,
                discharge: t.discharge,
                history_slots: self.store.as_ref().map_or(0, |s| s.slots),
            },
        }
    }

    /// The contact store's block for the next force evaluation (a null
    /// one without a store).
    fn history_args(&self) -> HistoryArgs {
        use bytemuck::Zeroable;
        let Some(s) = &self.store else {
            return HistoryArgs::zeroed();
        };
        let st = &self.stream;
        let mode =
            (s.advance as u32) * HistoryArgs::ADVANCE + (s.remap as u32) * HistoryArgs::REMAP;
        HistoryArgs {
            old: s.rows[s.old].ptr(st),
            new: s.rows[1 - s.old].ptr(st),
            order: self.grid.order.ptr(st),
            n: self.n as u32,
            slots: s.slots,
            mode,
            _pad: 0,
        }
    }

    /// Launches the statistics' partials of the current state into
    /// `partials`, one per chunk of `STATS_CHUNK` slots.
    fn stats_partials(&self) -> std::result::Result<(), DriverError> {
        let n_chunks = self.n.div_ceil(STATS_CHUNK);
        // SAFETY: blaze_stats_partials takes StatsArgs of the current state;
        // `partials` holds a partial per chunk.
        unsafe {
            self.launch(
                self.kernel(Family::StatsPartials),
                grid_for(n_chunks),
                self.blocks().stats,
            )
        }
    }

    fn pair_tables(&self, grid: blaze_kernels::params::GridParams<f32>) -> PairTables {
        let st = &self.stream;
        PairTables {
            cell_start: self.grid.cell_start.ptr(st),
            cell_end: self.grid.cell_end.ptr(st),
            types: self.dev_tables.types.ptr(st),
            pairs: self.dev_tables.pairs.ptr(st),
            shapes: self.dev_tables.shapes.ptr(st),
            n_cells: self.n_cells as u32,
            n_types: self.tables.n_types(),
            n_shapes: self.tables.shapes.len() as u32,
            dt: self.tables.dt,
            grid,
            window_dt: self.tables.window_dt,
        }
    }

    /// The scan of the cell counts into cell starts and ends: reduce each
    /// level's chunks upward, one thread scans the top, and each level's
    /// offsets start its chunks downward.
    fn scan_launches(&self) -> Vec<(Family, ScanArgs, LaunchConfig)> {
        let st = &self.stream;
        let g = &self.grid;
        let levels = &g.scan_levels;
        let chunk = SCAN_CHUNK as u32;
        let scan = |input: &DeviceBuf<u32>, n: usize, n_chunks: usize| ScanArgs {
            input: input.ptr(st),
            partial: DevPtr::NULL,
            offsets: DevPtr::NULL,
            start: DevPtr::NULL,
            end: DevPtr::NULL,
            n: n as u32,
            chunk,
            n_chunks: n_chunks as u32,
            _pad: 0,
        };
        // Level k's input: the counts, or the level below's partials.
        let input = |k: usize| match k {
            0 => (&g.counts, self.n_cells),
            _ => (&levels[k - 1].0, levels[k - 1].0.len()),
        };
        let mut out = Vec::new();
        for (k, (partial, _)) in levels.iter().enumerate() {
            let (buf, n) = input(k);
            let a = ScanArgs {
                partial: partial.ptr(st),
                ..scan(buf, n, partial.len())
            };
            out.push((Family::ScanReduce, a, grid_for(partial.len())));
        }
        if let Some((top, top_offsets)) = levels.last() {
            let a = ScanArgs {
                start: top_offsets.ptr(st),
                ..scan(top, top.len(), 1)
            };
            out.push((Family::ScanSerial, a, SERIAL));
        }
        for (k, (partial, offsets)) in levels.iter().enumerate().rev() {
            let (buf, n) = input(k);
            let (start, end) = match k {
                0 => (g.cell_start.ptr(st), g.cell_end.ptr(st)),
                _ => (levels[k - 1].1.ptr(st), DevPtr::NULL),
            };
            let a = ScanArgs {
                offsets: offsets.ptr(st),
                start,
                end,
                ..scan(buf, n, partial.len())
            };
            out.push((Family::ScanApply, a, grid_for(partial.len())));
        }
        if levels.is_empty() {
            // Few cells: one chunk covers them all.
            let a = ScanArgs {
                offsets: g.zero_offset.ptr(st),
                start: g.cell_start.ptr(st),
                end: g.cell_end.ptr(st),
                chunk: self.n_cells.max(1) as u32,
                ..scan(&g.counts, self.n_cells, 1)
            };
            out.push((Family::ScanApply, a, grid_for(1)));
        }
        out
    }

    /// Allocates the dynamic or split phase's buffers and argument blocks,
    /// and for the dynamic one lets the device runtime hold a step's child
    /// launches (one per parent block; beyond the limit it would drop them).
    fn start_dynamic(&mut self) -> Result<()> {
        let st = &self.stream;
        let base = DynArgs {
            state: self.states[0].ptrs(st),
            tables: self.blocks[0].contacts.tables,
            sums: self.sums.ptr(st),
            ..bytemuck::Zeroable::zeroed()
        };
        let states = [self.states[0].ptrs(st), self.states[1].ptrs(st)];
        let d = DynamicPhase::new(st, self.n, base, states).map_err(|e| {
            Error::Backend(format!(
                "out of GPU memory for the dynamic narrow phase ({} particles): {e}",
                self.n
            ))
        })?;
        if !self.split {
            let pending = (2 * d.parent_blocks).max(2048);
            self.ctx
                .set_limit(
                    sys::CUlimit::CU_LIMIT_DEV_RUNTIME_PENDING_LAUNCH_COUNT,
                    pending,
                )
                .map_err(|e| {
                    Error::Backend(format!(
                        "raising the pending-launch limit to {pending}: {e}"
                    ))
                })?;
        }
        self.dynamic = Some(d);
        Ok(())
    }

    /// Device-side launches that failed so far (their pairs ran in the
    /// parent instead).
    fn dynamic_failures(&self) -> Result<u64> {
        let Some(d) = &self.dynamic else {
            return Ok(0);
        };
        let v = d
            .failures
            .download(&self.stream)
            .map_err(|e| self.launch_error("reading the launch failures", e))?;
        Ok(v.first().copied().unwrap_or(0) as u64)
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

    fn launch_error(&self, what: &str, e: DriverError) -> Error {
        Error::Backend(format!("CUDA error in {what} at step {}: {e}", self.steps))
    }

    /// The variant of `family` this scene runs.
    fn kernel(&self, family: Family) -> Kernel {
        Kernel::of(family, self.tables.flags)
    }

    /// Launches `k` over `cfg` with its one argument `args`.
    ///
    /// # Safety
    /// `args` is the block `k`'s entry takes, and every pointer in it is a
    /// live buffer of this backend holding the count beside it.
    unsafe fn launch<A: bytemuck::Pod>(
        &self,
        k: Kernel,
        cfg: LaunchConfig,
        args: A,
    ) -> std::result::Result<(), DriverError> {
        let f = self
            .funcs
            .get(&k)
            .ok_or(DriverError(sys::CUresult::CUDA_ERROR_NOT_FOUND))?;
        let a = ByValue(args);
        let mut l = self.stream.launch_builder(f);
        l.arg(&a);
        l.launch(cfg).map(|_| ())
    }

    fn blocks(&self) -> &Blocks {
        &self.blocks[self.cur]
    }

    fn drift(&mut self) -> std::result::Result<(), DriverError> {
        let a = self.blocks().drift;
        // SAFETY: blaze_drift takes DriftArgs; its state is the current one.
        unsafe { self.launch(self.kernel(Family::Drift), grid_for(self.n), a) }
    }

    fn discharge(&mut self) -> std::result::Result<(), DriverError> {
        let a = self.blocks().drift;
        // SAFETY: blaze_discharge takes DriftArgs; its state is the current one.
        unsafe { self.launch(self.kernel(Family::Discharge), grid_for(self.n), a) }
    }

    fn rebuild_grid(&mut self) -> std::result::Result<(), DriverError> {
        self.grid.counts.zero(&self.stream)?;
        let (a, n) = (self.blocks().grid, self.n);
        // SAFETY: blaze_hash_count takes GridArgs, built for the current state.
        unsafe { self.launch(self.kernel(Family::HashCount), grid_for(n), a) }?;
        for &(family, s, cfg) in &self.scan {
            // SAFETY: the scan entries take ScanArgs over the grid's counts
            // and scan levels, as scan_launches built them.
            unsafe { self.launch(self.kernel(family), cfg, s) }?;
        }
        // SAFETY: blaze_scatter takes GridArgs, as above.
        unsafe { self.launch(self.kernel(Family::Scatter), grid_for(n), a) }?;
        let cells = grid_for(self.n_cells);
        // SAFETY: blaze_sort_cells takes GridArgs, a thread per cell.
        unsafe { self.launch(self.kernel(Family::SortCells), cells, a) }?;
        if self.layout == Layout::Sorted {
            // SAFETY: blaze_gather takes GridArgs; it writes the other state
            // buffer, which becomes the current one.
            unsafe { self.launch(self.kernel(Family::Gather), grid_for(n), a) }?;
            self.cur ^= 1;
        }
        if let Some(s) = &mut self.store {
            s.remap = true;
        }
        Ok(())
    }

    fn contacts(&mut self) -> std::result::Result<(), DriverError> {
        if let Some(d) = &self.dynamic {
            return self.contacts_dynamic(d);
        }
        let family = match self.layout {
            Layout::Sorted => Family::Contacts,
            Layout::Unsorted => Family::ContactsUnsorted,
        };
        let a = ContactArgs {
            history: self.history_args(),
            ..self.blocks().contacts
        };
        // SAFETY: blaze_contacts* and blaze_contacts_unsorted take
        // ContactArgs of the current state; the store's rows hold n * slots
        // records and the order n slots.
        unsafe { self.launch(self.kernel(family), grid_for(self.n), a) }
    }

    /// The dynamic or split phase's stages over the current state's block.
    /// The split launches the pair blocks from here, between the rows and
    /// the gather; the dynamic parents launch theirs themselves.
    fn contacts_dynamic(&self, d: &DynamicPhase) -> std::result::Result<(), DriverError> {
        let args = d.args(self.cur, &self.stream);
        let particles = grid_for(self.n);
        let pair_blocks = LaunchConfig {
            grid_dim: (d.parent_blocks as u32 * SPLIT_SPREAD, 1, 1),
            block_dim: (CHILD_BLOCK, 1, 1),
            shared_mem_bytes: 0,
        };
        let stages: &[(Family, LaunchConfig)] = if self.split {
            &[
                (Family::SplitRows, particles),
                (Family::SplitPairs, pair_blocks),
                (Family::DynGather, particles),
            ]
        } else {
            &[
                (Family::DynParent, particles),
                (Family::DynGather, particles),
            ]
        };
        for &(family, cfg) in stages {
            // SAFETY: the dynamic and split entries take the device address
            // of the DynArgs of the current state, which DynamicPhase keeps.
            unsafe { self.launch(self.kernel(family), cfg, args) }?;
        }
        Ok(())
    }

    fn world(&mut self) -> std::result::Result<(), DriverError> {
        if !self.tables.has_world() {
            return Ok(());
        }
        let a = WorldArgs {
            history: self.history_args(),
            ..self.blocks().world
        };
        // SAFETY: blaze_world* take WorldArgs of the current state; the
        // store's block as for the contacts.
        unsafe { self.launch(self.kernel(Family::World), grid_for(self.n), a) }?;
        // The world pass is the last to write the store this evaluation.
        if let Some(s) = &mut self.store {
            s.old ^= 1;
            s.remap = false;
        }
        Ok(())
    }

    fn forces(&mut self) -> std::result::Result<(), DriverError> {
        self.contacts()?;
        self.world()
    }

    fn kick(&mut self) -> std::result::Result<(), DriverError> {
        let a = self.blocks().kick;
        // SAFETY: blaze_kick* take KickArgs of the current state.
        unsafe { self.launch(self.kernel(Family::Kick), grid_for(self.n), a) }
    }

    /// `a_0` from the initial forces: a kick with dt = 0 and no rotation
    /// sets `acc` and leaves velocity, spin and orientation as they are.
    fn init_acceleration(&mut self) -> std::result::Result<(), DriverError> {
        let a = KickArgs {
            dt: 0.0,
            ..self.blocks().kick
        };
        let k = Kernel::of(Family::Kick, self.tables.flags.without(Flags::ROTATION));
        // SAFETY: blaze_kick* take KickArgs of the current state.
        unsafe { self.launch(k, grid_for(self.n), a) }
    }

    fn record(&mut self) -> std::result::Result<(), DriverError> {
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
    ) -> std::result::Result<(), (&'static str, DriverError)> {
        let ev = |e| ("event", e);
        self.record().map_err(ev)?;
        self.drift().map_err(|e| ("blaze_drift", e))?;
        if self.tables.remove {
            self.discharge().map_err(|e| ("blaze_discharge", e))?;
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
        self.kick().map_err(|e| ("the kick kernel", e))?;
        self.record().map_err(ev)
    }

    /// Captures one step per state parity as CUDA graphs.
    fn capture_graphs(&mut self) -> std::result::Result<(), (&'static str, DriverError)> {
        let cap = |e| ("the CUDA graph capture", e);
        let mut captured = Vec::new();
        for _ in 0..2 {
            self.stream
                .begin_capture(sys::CUstreamCaptureMode::CU_STREAM_CAPTURE_MODE_THREAD_LOCAL)
                .map_err(cap)?;
            let launched = self.step_launches(true);
            let graph = self
                .stream
                .end_capture(sys::CUgraphInstantiate_flags(0))
                .map_err(cap)?;
            launched?;
            captured.push(graph.ok_or(cap(DriverError(
                sys::CUresult::CUDA_ERROR_STREAM_CAPTURE_INVALIDATED,
            )))?);
        }
        // Capture flipped the parity twice: back where it started.
        if let (Some(b), Some(a)) = (captured.pop(), captured.pop()) {
            self.graphs = Some([a, b]);
            self.graph_next = 0;
        }
        Ok(())
    }

    fn step_inner(&mut self) -> std::result::Result<(), (&'static str, DriverError)> {
        let rebuild = self.steps % self.sort_interval as u64 == 0;
        self.times.rebuilds += u64::from(rebuild);
        // A CUDA graph replays one whole step; the gather flips the state
        // parity, so there is one graph per parity. Graphs need a rebuild
        // every step (sort_interval = 1) to keep the parity fixed.
        let graphable = self.use_graphs
            && (self.dynamic.is_none() || self.split)
            && !self.timing
            && self.sort_interval == 1
            && self.layout == Layout::Sorted;
        if graphable && self.graphs.is_none() {
            self.capture_graphs()?;
        }
        if let (true, Some(g)) = (graphable, &self.graphs) {
            g[self.graph_next]
                .launch()
                .map_err(|e| ("the CUDA graph of one step", e))?;
            self.graph_next ^= 1;
            self.cur ^= 1;
            if let Some(s) = &mut self.store {
                s.old ^= 1;
            }
            return Ok(());
        }
        self.step_launches(rebuild)?;
        if self.timing {
            self.stream
                .synchronize()
                .map_err(|e| ("a step (at its end)", e))?;
            self.add_phase_times();
        }
        Ok(())
    }

    /// Adds the last step's event intervals to the phase times.
    fn add_phase_times(&mut self) {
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
        let f = self.tables.flags;
        if f.contains(Flags::FRICTION) || f.contains(Flags::POLY) || self.layout != Layout::Sorted {
            return Err(Error::Backend(
                "the layout ablation runs frictionless spheres in the sorted layout".into(),
            ));
        }
        let r = self
            .contact_layouts(reps)
            .map_err(|e| self.launch_error("the layout ablation", e))?;
        // The ablation overwrote the force sums: recompute them.
        self.forces()
            .map_err(|e| self.launch_error("contacts", e))?;
        Ok(r)
    }

    fn contact_layouts(
        &mut self,
        reps: usize,
    ) -> std::result::Result<(Duration, Duration), DriverError> {
        let aos = DeviceBuf::<ParticleAos<f32>>::zeros(&self.stream, self.n)?;
        let a = ContactArgs {
            aos: aos.ptr(&self.stream),
            ..self.blocks().contacts
        };
        let (cfg, pack) = (grid_for(self.n), self.kernel(Family::PackAos));
        // SAFETY: blaze_pack_aos takes ContactArgs; `aos` holds n records.
        unsafe { self.launch(pack, cfg, a) }?;
        let ev = |st: &Arc<CudaStream>| st.record_event(Some(sys::CUevent_flags::CU_EVENT_DEFAULT));
        let e0 = ev(&self.stream)?;
        for _ in 0..reps {
            // The ablation scene is frictionless spheres: the engine's
            // own SoA contact launch.
            self.contacts()?;
        }
        let e1 = ev(&self.stream)?;
        let k = self.kernel(Family::ContactsAos);
        for _ in 0..reps {
            // SAFETY: blaze_contacts_aos takes ContactArgs; `aos` was packed
            // from the current state above.
            unsafe { self.launch(k, cfg, a) }?;
        }
        let e2 = ev(&self.stream)?;
        e2.synchronize()?;
        let d = |a: &CudaEvent, c: &CudaEvent| {
            Duration::from_secs_f64(a.elapsed_ms(c).unwrap_or(0.0) as f64 / 1e3)
        };
        Ok((d(&e0, &e1), d(&e1, &e2)))
    }

    fn download_rows(&self) -> Result<Vec<ParticleRow>> {
        let e = |err| self.launch_error("reading back the state", err);
        let (s, st) = (&self.states[self.cur], &self.stream);
        let pos = s.pos.download(st).map_err(e)?;
        let carry = s.carry.download(st).map_err(e)?;
        let vel = s.vel.download(st).map_err(e)?;
        let quat = s.quat.download(st).map_err(e)?;
        let angvel = s.angvel.download(st).map_err(e)?;
        let ptype = s.ptype.download(st).map_err(e)?;
        let id = s.id.download(st).map_err(e)?;
        let v3 = |v: Vec3| [v.x as f64, v.y as f64, v.z as f64];
        Ok((0..self.n)
            .map(|i| ParticleRow {
                id: id[i],
                ptype: ptype[i],
                pos: compensated_position(v3(pos[i]), v3(carry[i])),
                vel: v3(vel[i]),
                quat: [
                    quat[i].w as f64,
                    quat[i].x as f64,
                    quat[i].y as f64,
                    quat[i].z as f64,
                ],
                angvel: v3(angvel[i]),
            })
            .collect())
    }
}

/// The model's tables on the device.
fn upload_tables(
    st: &Arc<CudaStream>,
    t: &Tables<f32>,
    mesh: &MeshGrid,
) -> std::result::Result<DeviceTables, DriverError> {
    Ok(DeviceTables {
        types: DeviceBuf::upload(st, &t.types)?,
        pairs: DeviceBuf::upload(st, &t.pairs)?,
        planes: DeviceBuf::upload(st, &t.planes)?,
        wall_params: DeviceBuf::upload(st, &t.wall_params)?,
        shapes: DeviceBuf::upload(st, &t.shapes)?,
        triangles: DeviceBuf::upload(st, &t.triangles)?,
        mesh_cells: DeviceBuf::upload(st, &mesh.cells)?,
        mesh_items: DeviceBuf::upload(st, &mesh.items)?,
    })
}

/// The grid's buffers, with a scan level per factor of [`SCAN_CHUNK`].
fn device_grid(
    st: &Arc<CudaStream>,
    n: usize,
    n_cells: usize,
) -> std::result::Result<DeviceGrid, DriverError> {
    let mut sizes = vec![n_cells];
    while let Some(&last) = sizes.last().filter(|&&s| s > SCAN_CHUNK) {
        sizes.push(last.div_ceil(SCAN_CHUNK));
    }
    let scan_levels = sizes
        .iter()
        .skip(1)
        .map(|&s| Ok((DeviceBuf::zeros(st, s)?, DeviceBuf::zeros(st, s)?)))
        .collect::<std::result::Result<_, DriverError>>()?;
    Ok(DeviceGrid {
        keys: DeviceBuf::zeros(st, n)?,
        rank: DeviceBuf::zeros(st, n)?,
        counts: DeviceBuf::zeros(st, n_cells)?,
        cell_start: DeviceBuf::zeros(st, n_cells)?,
        cell_end: DeviceBuf::zeros(st, n_cells)?,
        order: DeviceBuf::zeros(st, n)?,
        scan_levels,
        zero_offset: DeviceBuf::zeros(st, 1)?,
    })
}

/// Placeholder blocks, replaced before any launch.
fn zeroed_blocks() -> Blocks {
    use bytemuck::Zeroable;
    Blocks {
        drift: DriftArgs::zeroed(),
        grid: GridArgs::zeroed(),
        contacts: ContactArgs::zeroed(),
        world: WorldArgs::zeroed(),
        kick: KickArgs::zeroed(),
        stats: StatsArgs::zeroed(),
    }
}

/// Copies a frame's arrays out of pinned memory into `bytes`, in 1 MiB
/// pieces over the rayon pool: into the caller's buffer, since a fresh one
/// would fault in every page again (a recycled one of the frame's size is
/// written over, not zeroed first), and in pieces, since one core takes
/// milliseconds over the 14 MB of 10^6 particles (bench/RESULTS.md,
/// 2026-12-25), all of it the run's time.
fn copy_frame(bytes: &mut Vec<u8>, src: &[u8]) {
    use rayon::prelude::*;
    if bytes.len() != src.len() {
        bytes.clear();
        bytes.resize(src.len(), 0);
    }
    bytes
        .par_chunks_mut(1 << 20)
        .zip(src.par_chunks(1 << 20))
        .for_each(|(d, s)| d.copy_from_slice(s));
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
            self.write_triangles()?;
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
        self.stats_partials()
            .map_err(|e| self.launch_error("kernel blaze_stats_partials", e))?;
        let parts = self
            .partials
            .download(&self.stream)
            .map_err(|e| self.launch_error("the steps before these statistics", e))?;
        let total = reduce_partials(&parts);
        if total.non_finite > 0 {
            return Err(self.non_finite()?);
        }
        let mut st = step_stats(&total, self.n, self.steps, self.dt_f64);
        st.launch_failures = self.dynamic_failures()?;
        Ok(st)
    }

    fn frame_start(&mut self, domain: ([f64; 3], [f64; 3]), max_speed: f32) -> Result<()> {
        let taken = self.frame_out.take();
        let e = |err| self.launch_error("the live view's frame", err);
        let mut f = match taken {
            Some(f) => f,
            None => {
                let device = DeviceBuf::zeros(&self.stream, PARTICLE_BYTES * self.n).map_err(e)?;
                let host = device.pinned_host(&self.stream).map_err(e)?;
                let partials = self.partials.pinned_host(&self.stream).map_err(e)?;
                FrameBuffers {
                    device,
                    host,
                    partials,
                    copied: None,
                    device_time: Duration::ZERO,
                }
            }
        };
        // Timed (cudarc makes events without timing unless asked): the
        // spacing of frames counts the stream's time too.
        let start = self
            .stream
            .record_event(Some(sys::CUevent_flags::CU_EVENT_DEFAULT))
            .map_err(e)?;
        let f32x3 = |v: [f64; 3]| v.map(|c| c as f32);
        let a = FrameArgs {
            state: self.blocks().drift.state,
            out: f.device.ptr(&self.stream),
            lo: f32x3(domain.0),
            hi: f32x3(domain.1),
            max_speed,
            _pad: 0,
        };
        // SAFETY: blaze_frame takes FrameArgs of the current state; `out`
        // holds PARTICLE_BYTES for each of its particles.
        unsafe { self.launch(self.kernel(Family::Frame), grid_for(self.n), a) }.map_err(e)?;
        self.stats_partials().map_err(e)?;
        f.device
            .copy_to_pinned(&self.stream, &mut f.host)
            .map_err(e)?;
        self.partials
            .copy_to_pinned(&self.stream, &mut f.partials)
            .map_err(e)?;
        let done = self
            .stream
            .record_event(Some(sys::CUevent_flags::CU_EVENT_DEFAULT))
            .map_err(e)?;
        f.copied = Some((self.steps, start, done));
        self.frame_out = Some(f);
        Ok(())
    }

    fn frame_take(&mut self, wait: bool, bytes: &mut Vec<u8>) -> Result<Option<StepStats>> {
        let Some(f) = self.frame_out.as_mut() else {
            return Ok(None);
        };
        if !f
            .copied
            .as_ref()
            .is_some_and(|(_, _, done)| wait || done.is_complete())
        {
            return Ok(None);
        }
        let Some((steps, start, done)) = f.copied.take() else {
            return Ok(None);
        };
        // The pinned slices' own events are not recorded (event tracking
        // is off): this event is what orders the reads after the copies.
        let read = done.synchronize().and_then(|()| {
            copy_frame(bytes, f.host.as_slice()?);
            let ms = start.elapsed_ms(&done)?;
            Ok((self.partials.read_pinned(&f.partials)?, ms))
        });
        if let Ok((_, ms)) = &read {
            f.device_time = Duration::from_secs_f32(ms.max(0.0) * 1e-3);
        }
        let (parts, _) = read.map_err(|err| self.launch_error("the live view's frame", err))?;
        let st = step_stats(&reduce_partials(&parts), self.n, steps, self.dt_f64);
        Ok(Some(st))
    }

    fn frame_device_time(&self) -> Duration {
        self.frame_out
            .as_ref()
            .map_or(Duration::ZERO, |f| f.device_time)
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

    fn open_gates_now(&mut self) -> Result<()> {
        if self.mesh.open_gates(f64::INFINITY) {
            self.write_triangles()?;
        }
        Ok(())
    }

    /// The kick and statistics blocks carry gravity by value, and captured
    /// graphs hold the blocks they were captured with: both are rebuilt.
    fn contact_store(&mut self) -> Result<Vec<ContactRecord>> {
        let Some(s) = &self.store else {
            return Ok(Vec::new());
        };
        let e = |err| self.launch_error("reading back the contact store", err);
        let rows = s.rows[s.old].download(&self.stream).map_err(e)?;
        let id = self.states[self.cur].id.download(&self.stream).map_err(e)?;
        Ok(store_records(&rows, s.slots as usize, &id))
    }

    fn checkpoint(&mut self) -> Result<Checkpoint> {
        let e = |err| self.launch_error("reading back the state for a checkpoint", err);
        let (s, st) = (&self.states[self.cur], &self.stream);
        let state = State::<f32> {
            pos: s.pos.download(st).map_err(e)?,
            pos_carry: s.carry.download(st).map_err(e)?,
            vel: s.vel.download(st).map_err(e)?,
            acc: s.acc.download(st).map_err(e)?,
            quat: s.quat.download(st).map_err(e)?,
            angvel: s.angvel.download(st).map_err(e)?,
            ptype: s.ptype.download(st).map_err(e)?,
            id: s.id.download(st).map_err(e)?,
        };
        let sums = self.sums.download(st).map_err(e)?;
        let rows = match &self.store {
            Some(d) => Some((d.rows[d.old].download(st).map_err(e)?, d.slots)),
            None => None,
        };
        Ok(Checkpoint::capture(Capture {
            step: self.steps,
            dt: self.dt_f64,
            gravity: to_f64x3::<f32>(self.tables.gravity),
            state: &state,
            sums: &sums,
            store: rows.as_ref().map(|(r, k)| (&r[..], *k)),
            built: None,
        }))
    }

    fn set_gravity(&mut self, g: [f64; 3]) -> Result<()> {
        let gravity = blaze_kernels::math::v3::<f32>(g);
        self.tables.gravity = gravity;
        for b in &mut self.blocks {
            b.kick.gravity = gravity;
            b.stats.gravity = gravity;
        }
        self.graphs = None;
        Ok(())
    }
}

impl CudaBackend {
    /// The mesh walls' triangles rewritten in place after a gate opened, so
    /// captured graphs stay valid.
    fn write_triangles(&mut self) -> Result<()> {
        let tris = self.mesh.triangles_as::<f32>();
        self.dev_tables
            .triangles
            .write(&self.stream, &tris)
            .map_err(|e| self.launch_error("opening a gate", e))
    }

    /// The error for a state that went non-finite, naming a particle.
    fn non_finite(&self) -> Result<Error> {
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
        Ok(Error::Simulation {
            step: self.steps,
            reason,
        })
    }
}
