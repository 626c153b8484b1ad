//! GPU entry points of the dynamic-parallelism narrow phase (see
//! [`crate::dynamic`]): parents that launch child grids from the device,
//! and the children. The rows, the pair and the gather are
//! [`crate::gpu_split`]'s, shared with the host-launched split.

use core::arch::nvptx::{_block_idx_x, _syncthreads, _thread_idx_x};
use core::ffi::c_void;
use core::sync::atomic::{fence, AtomicU32, Ordering};

use crate::dynamic::{DynArgs, CHILD_BLOCK};
use crate::gpu::index;
use crate::gpu_split::{block_list, child_pair, parent_rows};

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
            let block = _block_idx_x() as usize;
            let (list, count) = block_list(a, block);
            // Every thread of the block reaches the barrier.
            parent_rows::<$friction>(a);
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
