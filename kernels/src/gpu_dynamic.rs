//! GPU entry points of the dynamic-parallelism narrow phase (see
//! [`crate::dynamic`]): parents that launch child grids from the device,
//! the children, and the gather. Thin shims over the same pure functions
//! as the flat pass.

use core::arch::nvptx::{_block_dim_x, _block_idx_x, _syncthreads, _thread_idx_x};
use core::ffi::c_void;
use core::sync::atomic::{fence, AtomicU32, Ordering};

use glam::{Quat, Vec3};

use crate::dynamic::{DynArgs, CHILD_BLOCK};
use crate::forces::{
    candidate_contact, evaluates, gather_contacts, particle_contacts_split, CandidateRows,
    ContactSum, PairForce, PairInputs, StateView, MAX_CANDIDATES,
};
use crate::gpu::{index, s};
use crate::params::{ContactParams, ParticleType};
use crate::shape::ConvexShape;

#[repr(C)]
#[derive(Clone, Copy)]
struct Dim3 {
    x: u32,
    y: u32,
    z: u32,
}

extern "C" {
    // The CUDA device runtime (libcudadevrt.a), linked at module load.
    fn cudaGetParameterBufferV2(
        func: *const c_void,
        grid: Dim3,
        block: Dim3,
        shmem: u32,
    ) -> *mut c_void;
    fn cudaLaunchDeviceV2(buffer: *mut c_void, stream: *mut c_void) -> u32;
}

/// `cudaStreamFireAndForget`: the child runs on its own; the parent grid
/// still completes only after it.
const FIRE_AND_FORGET: usize = 4;

/// The state and tables the narrow phase reads, from the argument block.
unsafe fn views(a: &DynArgs) -> (StateView<'_, f32>, PairInputs<'_, f32>) {
    let n = a.n;
    let view = StateView {
        pos: s(a.pos as *const Vec3, n),
        vel: s(a.vel as *const Vec3, n),
        acc: s(a.acc as *const Vec3, n),
        angvel: s(a.angvel as *const Vec3, n),
        ptype: s(a.ptype as *const u32, n),
        quat: s(a.quat as *const Quat, n),
    };
    let inp = PairInputs {
        cell_start: s(a.cell_start as *const u32, a.n_cells),
        cell_end: s(a.cell_end as *const u32, a.n_cells),
        grid: a.grid,
        types: s(a.types as *const ParticleType<f32>, a.n_types),
        pairs: s(a.pairs as *const ContactParams<f32>, a.n_types * a.n_types),
        shapes: s(a.shapes as *const ConvexShape<f32>, a.n_shapes),
        n_types: a.n_types,
        dt: a.dt,
    };
    (view, inp)
}

/// One candidate pair: list entry `t` of a parent block's list.
#[inline(always)]
unsafe fn child_pair<const FRICTION: bool>(a: &DynArgs, list: *const u32, t: u32) {
    let slot = *list.add(t as usize) as usize;
    let (i, j) = (
        slot / MAX_CANDIDATES,
        *(a.cand as *const u32).add(slot) as usize,
    );
    let (view, inp) = views(a);
    *(a.pair_out as *mut PairForce<f32>).add(slot) =
        candidate_contact::<f32, _, FRICTION>(i, j, &view, &inp);
}

macro_rules! child_entry {
    ($name:ident, $friction:literal) => {
        /// A thread per candidate pair of one parent block.
        #[no_mangle]
        pub unsafe extern "ptx-kernel" fn $name(
            args: *const DynArgs,
            list: *const u32,
            total: u32,
        ) {
            let t = index() as u32;
            if t < total {
                child_pair::<$friction>(&*args, list, t);
            }
        }
    };
}
child_entry!(blaze_contacts_dyn_child, false);
child_entry!(blaze_contacts_dyn_child_friction, true);

macro_rules! parent_entry {
    ($name:ident, $child:ident, $friction:literal) => {
        /// A thread per particle: spheres in place, polyhedron candidates to
        /// the block's list; thread 0 launches the block's child grid.
        #[no_mangle]
        pub unsafe extern "ptx-kernel" fn $name(args: *const DynArgs) {
            let a = &*args;
            let i = index();
            let block = _block_idx_x() as usize;
            let per_block = _block_dim_x() as usize * MAX_CANDIDATES;
            let list = (a.pair_list as *mut u32).add(block * per_block);
            let count = AtomicU32::from_ptr((a.block_count as *mut u32).add(block));
            // No early return: every thread of the block reaches the barrier.
            if i < a.n as usize {
                let (view, inp) = views(a);
                let cand = core::slice::from_raw_parts_mut(
                    (a.cand as *mut u32).add(i * MAX_CANDIDATES),
                    MAX_CANDIDATES,
                );
                let (sum, n) = particle_contacts_split::<f32, _, $friction>(i, &view, &inp, cand);
                *(a.sums as *mut ContactSum<f32>).add(i) = sum;
                *(a.n_cand as *mut u32).add(i) = n;
                // Only the pairs this particle evaluates go to the children.
                let row = cand.get(..n as usize).unwrap_or(cand);
                let own = row.iter().filter(|&&j| evaluates(i, j)).count() as u32;
                if own > 0 {
                    let mut at = count.fetch_add(own, Ordering::Relaxed) as usize;
                    for (k, &j) in row.iter().enumerate() {
                        if evaluates(i, j) {
                            *list.add(at) = (i * MAX_CANDIDATES + k) as u32;
                            at += 1;
                        }
                    }
                }
            }
            fence(Ordering::SeqCst);
            _syncthreads();
            if _thread_idx_x() != 0 {
                return;
            }
            let total = count.load(Ordering::Relaxed);
            count.store(0, Ordering::Relaxed);
            if total == 0 {
                return;
            }
            let child: unsafe extern "ptx-kernel" fn(*const DynArgs, *const u32, u32) = $child;
            let grid = Dim3 {
                x: total.div_ceil(CHILD_BLOCK),
                y: 1,
                z: 1,
            };
            let blk = Dim3 {
                x: CHILD_BLOCK,
                y: 1,
                z: 1,
            };
            let buf = cudaGetParameterBufferV2(child as *const c_void, grid, blk, 0);
            let launched = !buf.is_null() && {
                // The child's parameters at their aligned offsets: 0, 8, 16.
                *(buf as *mut u64) = args as u64;
                *(buf as *mut u64).add(1) = list as u64;
                *(buf as *mut u32).add(4) = total;
                cudaLaunchDeviceV2(buf, FIRE_AND_FORGET as *mut c_void) == 0
            };
            if !launched {
                // Counted for the host; the block's pairs are done here.
                AtomicU32::from_ptr(a.failures as *mut u32).fetch_add(1, Ordering::Relaxed);
                let mut t = 0;
                while t < total {
                    child_pair::<$friction>(a, list, t);
                    t += 1;
                }
            }
        }
    };
}
parent_entry!(blaze_contacts_dyn_parent, blaze_contacts_dyn_child, false);
parent_entry!(
    blaze_contacts_dyn_parent_friction,
    blaze_contacts_dyn_child_friction,
    true
);

macro_rules! gather_entry {
    ($name:ident, $friction:literal) => {
        /// A thread per particle: its in-place sum, then its candidates in
        /// order, from its row or its partners'.
        #[no_mangle]
        pub unsafe extern "ptx-kernel" fn $name(args: *const DynArgs) {
            let a = &*args;
            let i = index();
            if i >= a.n as usize {
                return;
            }
            let (view, inp) = views(a);
            let slots = a.n as usize * MAX_CANDIDATES;
            let rows = CandidateRows {
                cand: s(a.cand as *const u32, slots as u32),
                n_cand: s(a.n_cand as *const u32, a.n),
                pair_out: s(a.pair_out as *const PairForce<f32>, slots as u32),
            };
            let sums = (a.sums as *mut ContactSum<f32>).add(i);
            *sums = gather_contacts::<f32, _, $friction>(i, *sums, &rows, &view, &inp);
        }
    };
}
gather_entry!(blaze_contacts_dyn_gather, false);
gather_entry!(blaze_contacts_dyn_gather_friction, true);
