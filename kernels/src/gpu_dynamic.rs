//! GPU entry points of the dynamic-parallelism narrow phase (see
//! [`crate::dynamic`]): parents that launch child grids from the device,
//! and the children. The rows, the pair and the gather are
//! [`crate::gpu_split`]'s, shared with the host-launched split.

use core::ffi::c_void;
use core::sync::atomic::{fence, AtomicU32, Ordering};

use crate::args::DevPtr;
use crate::dynamic::{ChildArgs, DynArgs, CHILD_BLOCK};
use crate::gpu::arch::{_block_idx_x, _syncthreads, _thread_idx_x};
use crate::gpu::{entries, index};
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

/// Launches `child` over the `total` pairs of `list` from the device;
/// false if the runtime refused.
unsafe fn launch_child(child: *const c_void, c: ChildArgs) -> bool {
    let dim = |x| Dim3 { x, y: 1, z: 1 };
    let grid = dim(c.total.div_ceil(CHILD_BLOCK));
    let buf = cudaGetParameterBufferV2(child, grid, dim(CHILD_BLOCK), 0);
    !buf.is_null() && {
        // The buffer holds the child's one parameter, aligned for it.
        *(buf as *mut ChildArgs) = c;
        cudaLaunchDeviceV2(buf, FIRE_AND_FORGET as *mut c_void) == 0
    }
}

entries!([FRICTION "friction"]
    // A thread per candidate pair of one parent block.
    child "blaze_contacts_dyn_child" (c: ChildArgs) {
        let t = index() as u32;
        if t < c.total {
            child_pair::<FRICTION>(&*c.args.at(0), c.list.at(0), t);
        }
    }
    // A thread per particle: spheres in place, polyhedron candidates to the
    // block's list; thread 0 launches the block's child grid.
    parent "blaze_contacts_dyn_parent" (args: DevPtr<DynArgs>) {
        let a = &*args.at(0);
        let (list, count) = block_list(a, _block_idx_x() as usize);
        // Every thread of the block reaches the barrier.
        parent_rows::<FRICTION>(a);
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
        let c = ChildArgs { args, list: DevPtr::new(list as u64), total, _pad: 0 };
        if !launch_child(child as *const c_void, c) {
            // Counted for the host; the block's pairs are done here.
            AtomicU32::from_ptr(a.failures.at(0)).fetch_add(1, Ordering::Relaxed);
            for t in 0..total {
                child_pair::<FRICTION>(a, list, t);
            }
        }
    }
);
