//! The argument blocks of the GPU entry points: one `#[repr(C)]`, `Pod`
//! struct per kernel family, the entry's only parameter. The CUDA backend
//! fills each block once per state buffer with typed device pointers; the
//! blocks' methods build the views ([`StateView`], [`PairInputs`],
//! [`WorldInputs`], [`StatsInputs`]) that the CPU backend builds from its
//! vectors, so both backends hand the kernels' functions the same inputs.
//!
//! Blocks travel by value (in the kernel's parameter space), except the
//! dynamic narrow phase's [`crate::dynamic::DynArgs`], which device-side
//! child launches must reach through a pointer.

use glam::{Quat, Vec3};

use crate::contact_model::ContactHistory;
use crate::forces::{ContactSum, MeshView, PairInputs, ParticleAos, StateView, WorldInputs};
use crate::history::Row;
use crate::neighbours::NeighbourView;
use crate::params::{ContactParams, GridParams, ParticleType, Plane, Triangle};
use crate::shape::ConvexShape;
use crate::stats::{StatsInputs, StatsPartial};

/// The device address of an array of `T`; null for none. Loads through it
/// are generic-space loads: rustc passes a kernel's block as an integer
/// array, so the NVPTX backend cannot know the address is global, as it
/// does for a pointer parameter.
#[repr(transparent)]
pub struct DevPtr<T> {
    ptr: *mut T,
}

impl<T> Clone for DevPtr<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for DevPtr<T> {}

impl<T> core::fmt::Debug for DevPtr<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "DevPtr({:p})", self.ptr)
    }
}

impl<T> PartialEq for DevPtr<T> {
    fn eq(&self, other: &Self) -> bool {
        core::ptr::eq(self.ptr, other.ptr)
    }
}

// SAFETY: one pointer under repr(transparent): 8 bytes, no padding, and
// every bit pattern is a valid raw pointer. The host never dereferences
// it: it only names device memory.
unsafe impl<T: 'static> bytemuck::Zeroable for DevPtr<T> {}
unsafe impl<T: 'static> bytemuck::Pod for DevPtr<T> {}
// SAFETY: an address, shared by value; access happens on the device.
unsafe impl<T> Send for DevPtr<T> {}
unsafe impl<T> Sync for DevPtr<T> {}

impl<T> DevPtr<T> {
    pub const NULL: Self = DevPtr {
        ptr: core::ptr::null_mut(),
    };

    pub fn new(addr: u64) -> Self {
        DevPtr {
            ptr: addr as usize as *mut T,
        }
    }

    pub fn is_null(self) -> bool {
        self.ptr.is_null()
    }

    /// The array as a slice of `n`; empty for a null pointer.
    ///
    /// # Safety
    /// A non-null pointer holds `n` initialised `T` that nothing writes
    /// while the slice lives.
    #[inline(always)]
    pub unsafe fn slice<'a>(self, n: u32) -> &'a [T] {
        if self.ptr.is_null() {
            &[]
        } else {
            core::slice::from_raw_parts(self.ptr, n as usize)
        }
    }

    /// Element `i`.
    ///
    /// # Safety
    /// `i` is inside the array.
    #[inline(always)]
    pub unsafe fn at(self, i: usize) -> *mut T {
        self.ptr.add(i)
    }
}

/// One set of the state arrays (the backend keeps two, swapped by the
/// grid's gather), all of `n` particles in the same sorted order.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct StatePtrs {
    pub pos: DevPtr<Vec3>,
    /// The compensated positions' carries.
    pub carry: DevPtr<Vec3>,
    pub vel: DevPtr<Vec3>,
    pub acc: DevPtr<Vec3>,
    pub quat: DevPtr<Quat>,
    pub angvel: DevPtr<Vec3>,
    pub ptype: DevPtr<u32>,
    pub id: DevPtr<u32>,
    pub n: u32,
    pub _pad: u32,
}

impl StatePtrs {
    /// The arrays the force passes read.
    ///
    /// # Safety
    /// Every pointer holds `n` elements that the pass does not write.
    #[inline(always)]
    pub unsafe fn view<'a>(self) -> StateView<'a, f32> {
        StateView {
            pos: self.pos.slice(self.n),
            vel: self.vel.slice(self.n),
            acc: self.acc.slice(self.n),
            angvel: self.angvel.slice(self.n),
            ptype: self.ptype.slice(self.n),
            quat: self.quat.slice(self.n),
            id: self.id.slice(self.n),
        }
    }
}

/// The drift family (`blaze_drift`, `blaze_discharge`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct DriftArgs {
    pub state: StatePtrs,
    pub dt: f32,
    /// Particles below it are removed (the discharge) ...
    pub discharge: Plane<f32>,
    /// ... and parked in this grid's corner cells.
    pub grid: GridParams<f32>,
}

/// The live view's frame (`blaze_frame`): each particle of `state`
/// quantized ([`crate::frame`]) into `out`, `PARTICLE_BYTES * state.n`
/// bytes, at its id.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FrameArgs {
    pub state: StatePtrs,
    pub out: DevPtr<u8>,
    /// The domain box positions are quantized over.
    pub lo: [f32; 3],
    pub hi: [f32; 3],
    /// The speed the largest quantized speed stands for.
    pub max_speed: f32,
    pub _pad: u32,
}

/// The grid family: hash and count, scatter, sort inside cells, and the
/// gather from `src` into `dst`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GridArgs {
    pub src: StatePtrs,
    pub dst: StatePtrs,
    pub keys: DevPtr<u32>,
    pub rank: DevPtr<u32>,
    pub counts: DevPtr<u32>,
    pub cell_start: DevPtr<u32>,
    pub cell_end: DevPtr<u32>,
    pub order: DevPtr<u32>,
    pub n_cells: u32,
    pub grid: GridParams<f32>,
}

/// One pass of the chunked scan: `blaze_scan_reduce` sums `chunk`-sized
/// chunks of `input` into `partial`; `blaze_scan_apply` scans each chunk
/// from its offset in `offsets` into `start` (and `end`, when not null);
/// `blaze_scan_serial` scans `input` whole into `start`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ScanArgs {
    pub input: DevPtr<u32>,
    pub partial: DevPtr<u32>,
    pub offsets: DevPtr<u32>,
    pub start: DevPtr<u32>,
    pub end: DevPtr<u32>,
    pub n: u32,
    pub chunk: u32,
    pub n_chunks: u32,
    pub _pad: u32,
}

/// The read-only tables of the particle-particle pass.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct PairTables {
    pub cell_start: DevPtr<u32>,
    pub cell_end: DevPtr<u32>,
    pub types: DevPtr<ParticleType<f32>>,
    pub pairs: DevPtr<ContactParams<f32>>,
    pub shapes: DevPtr<ConvexShape<f32>>,
    pub n_cells: u32,
    pub n_types: u32,
    pub n_shapes: u32,
    pub dt: f32,
    pub grid: GridParams<f32>,
    /// [`PairInputs::window_dt`].
    pub window_dt: f32,
}

impl PairTables {
    /// # Safety
    /// Every pointer holds the count beside it (`n_types²` contact pairs).
    #[inline(always)]
    pub unsafe fn inputs<'a>(self) -> PairInputs<'a, f32> {
        PairInputs {
            cell_start: self.cell_start.slice(self.n_cells),
            cell_end: self.cell_end.slice(self.n_cells),
            grid: self.grid,
            types: self.types.slice(self.n_types),
            pairs: self.pairs.slice(self.n_types * self.n_types),
            shapes: self.shapes.slice(self.n_shapes),
            n_types: self.n_types,
            dt: self.dt,
            window_dt: self.window_dt,
            neighbours: NeighbourView::NONE,
        }
    }
}

/// The contact store (`crate::history`): `slots` records per particle,
/// read from `old` and written to `new`, which the backend swaps every
/// step. After a re-sort (`remap`) a particle's old row is that of its
/// slot before the sort, `order[i]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct HistoryArgs {
    pub old: DevPtr<ContactHistory<f32>>,
    pub new: DevPtr<ContactHistory<f32>>,
    pub order: DevPtr<u32>,
    pub n: u32,
    pub slots: u32,
    /// Bit 0: springs grow this pass; bit 1: read old rows through `order`.
    pub mode: u32,
    pub _pad: u32,
}

impl HistoryArgs {
    pub const ADVANCE: u32 = 1;
    pub const REMAP: u32 = 2;

    /// Particle `i`'s rows, its new one holding the `n` contacts already
    /// met this step.
    ///
    /// # Safety
    /// `old` and `new` hold `n * slots` records and `order` `n` slots; only
    /// this thread writes row `i` of `new`, and nothing writes `old`.
    #[inline(always)]
    pub unsafe fn row<'a>(self, i: usize, n: u32) -> Row<'a, f32> {
        let s = self.slots as usize;
        let from = if self.mode & Self::REMAP != 0 {
            *self.order.at(i) as usize
        } else {
            i
        };
        let old = if from < self.n as usize {
            core::slice::from_raw_parts(self.old.at(from * s), s)
        } else {
            &[]
        };
        Row {
            old,
            new: core::slice::from_raw_parts_mut(self.new.at(i * s), s),
            n,
            advance: self.mode & Self::ADVANCE != 0,
        }
    }
}

/// The flat contact family: sorted, unsorted (through `order`) and
/// array-of-structures (`aos`, which `blaze_pack_aos` fills) layouts.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ContactArgs {
    pub state: StatePtrs,
    pub tables: PairTables,
    pub order: DevPtr<u32>,
    pub aos: DevPtr<ParticleAos<f32>>,
    pub sums: DevPtr<ContactSum<f32>>,
    pub history: HistoryArgs,
}

/// The world family: walls, mesh walls and drag.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct WorldArgs {
    pub state: StatePtrs,
    pub types: DevPtr<ParticleType<f32>>,
    pub planes: DevPtr<Plane<f32>>,
    /// `n_walls * n_types`: planes, then mesh walls.
    pub wall_params: DevPtr<ContactParams<f32>>,
    pub shapes: DevPtr<ConvexShape<f32>>,
    pub triangles: DevPtr<Triangle<f32>>,
    pub mesh_cells: DevPtr<u32>,
    pub mesh_items: DevPtr<u32>,
    pub sums: DevPtr<ContactSum<f32>>,
    pub history: HistoryArgs,
    pub n_types: u32,
    pub n_planes: u32,
    pub n_walls: u32,
    pub n_shapes: u32,
    pub n_triangles: u32,
    pub n_mesh_cells: u32,
    pub n_mesh_items: u32,
    pub drag: f32,
    pub dt: f32,
    /// [`WorldInputs::window_dt`].
    pub window_dt: f32,
    pub mesh_grid: GridParams<f32>,
    pub _pad: u32,
}

impl WorldArgs {
    /// # Safety
    /// Every pointer holds the count beside it.
    #[inline(always)]
    pub unsafe fn inputs<'a>(self) -> WorldInputs<'a, f32> {
        WorldInputs {
            state: self.state.view(),
            types: self.types.slice(self.n_types),
            planes: self.planes.slice(self.n_planes),
            wall_params: self.wall_params.slice(self.n_walls * self.n_types),
            shapes: self.shapes.slice(self.n_shapes),
            mesh: MeshView {
                triangles: self.triangles.slice(self.n_triangles),
                grid: self.mesh_grid,
                cells: self.mesh_cells.slice(self.n_mesh_cells),
                items: self.mesh_items.slice(self.n_mesh_items),
            },
            n_types: self.n_types,
            drag: self.drag,
            dt: self.dt,
            window_dt: self.window_dt,
        }
    }
}

/// The kick family: the end of a step, from the force sums.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct KickArgs {
    pub state: StatePtrs,
    pub types: DevPtr<ParticleType<f32>>,
    pub sums: DevPtr<ContactSum<f32>>,
    pub n_types: u32,
    pub dt: f32,
    pub gravity: Vec3,
    pub _pad: u32,
}

/// The statistics family: one partial sum per `chunk` particles.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct StatsArgs {
    pub state: StatePtrs,
    pub sums: DevPtr<ContactSum<f32>>,
    pub types: DevPtr<ParticleType<f32>>,
    pub out: DevPtr<StatsPartial>,
    pub n_types: u32,
    pub chunk: u32,
    pub n_chunks: u32,
    pub count_discharge: u32,
    pub gravity: Vec3,
    pub discharge: Plane<f32>,
    /// Contact-store slots per particle; 0 without a store.
    pub history_slots: u32,
}

impl StatsArgs {
    /// # Safety
    /// Every pointer holds the count beside it.
    #[inline(always)]
    pub unsafe fn inputs<'a>(self) -> StatsInputs<'a, f32> {
        let s = self.state;
        StatsInputs {
            pos: s.pos.slice(s.n),
            vel: s.vel.slice(s.n),
            quat: s.quat.slice(s.n),
            angvel: s.angvel.slice(s.n),
            ptype: s.ptype.slice(s.n),
            sums: self.sums.slice(s.n),
            types: self.types.slice(self.n_types),
            gravity: self.gravity,
            discharge: self.discharge,
            count_discharge: self.count_discharge != 0,
            history_slots: self.history_slots,
        }
    }
}
