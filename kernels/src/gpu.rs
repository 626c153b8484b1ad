//! GPU entry points: thin shims that compute the thread's index, bounds-check
//! it, build the views of their family's argument block ([`crate::args`]),
//! and call the same pure functions the CPU backend calls. [`entries!`]
//! defines each family once and compiles it per flag combination under the
//! symbols [`crate::registry::Kernel`] names.
//!
//! Every pointer in a block comes from the CUDA backend, which allocates
//! each buffer with the element count that travels beside it.

use core::sync::atomic::{AtomicU32, Ordering};

use glam::Vec3;

use crate::args::{
    ContactArgs, DriftArgs, FrameArgs, GridArgs, KickArgs, ScanArgs, StatsArgs, WorldArgs,
};
use crate::discharge::discharge_particle;
use crate::forces::{particle_contacts, world_contacts, ParticleAos, Unsorted};
use crate::frame::slot_bytes;
use crate::grid::hash_position;
use crate::history::NoMemory;
use crate::integrate::{drift_compensated, kick_particle};
use crate::sort::{chunk_scan, chunk_sum, insertion_sort};
use crate::stats::chunk_partial;

#[cfg(target_arch = "nvptx64")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Unreachable by construction (no panicking indexing); trap if it is not.
    unsafe { core::arch::nvptx::trap() }
}

/// The thread and block registers and the block barrier: the hardware's on
/// the GPU; stand-ins where the entry files are compiled for the host only
/// to be linted (feature `gpu-lint`), never to run.
pub(crate) mod arch {
    #[cfg(target_arch = "nvptx64")]
    pub use core::arch::nvptx::{_block_dim_x, _block_idx_x, _syncthreads, _thread_idx_x};

    #[cfg(not(target_arch = "nvptx64"))]
    mod host {
        pub unsafe fn _block_dim_x() -> i32 {
            1
        }
        pub unsafe fn _block_idx_x() -> i32 {
            0
        }
        pub unsafe fn _thread_idx_x() -> i32 {
            0
        }
        pub unsafe fn _syncthreads() {}
    }
    #[cfg(not(target_arch = "nvptx64"))]
    pub use host::*;
}

/// Defines entry points whose one parameter is their family's argument
/// block, once per subset of the listed flags (in the order of
/// [`crate::registry::Flags::NAMES`]): each symbol gets `_name` for each
/// flag set, and the bodies read each flag as a `const` boolean; `+ "name"`
/// after the list appends a flag set in every variant (the last of
/// `NAMES`). Functions
/// of one invocation share each variant's scope, so a parent can launch its
/// own variant's child by name.
macro_rules! entries {
    ([$($flag:ident $name:literal),*] $(+ $last:literal)? $($f:ident $base:literal ($a:ident: $args:ty) $body:block)+) => {
        $crate::gpu::entries!(@split [] [] [$($flag $name),*] [$($last)?] {$($f $base ($a: $args) $body)+});
    };
    (@split [$($set:ident = $val:literal),*] [$($on:literal)*] [] [$($last:literal)?] $fns:tt) => {
        $crate::gpu::entries!(@emit [$($set = $val),*] [$($on)* $($last)?] $fns);
    };
    (@emit [$($set:ident = $val:literal),*] $suffix:tt {$($f:ident $base:literal ($a:ident: $args:ty) $body:block)+}) => {
        const _: () = {
            $(
                #[allow(dead_code)]
                const $set: bool = $val;
            )*
            $($crate::gpu::entry_fn!($suffix $f $base ($a: $args) $body);)+
        };
    };
    (@split [$($set:ident = $val:literal),*] [$($on:literal)*] [$flag:ident $name:literal $(, $rf:ident $rn:literal)*] $last:tt $fns:tt) => {
        $crate::gpu::entries!(@split [$($set = $val,)* $flag = false] [$($on)*] [$($rf $rn),*] $last $fns);
        $crate::gpu::entries!(@split [$($set = $val,)* $flag = true] [$($on)* $name] [$($rf $rn),*] $last $fns);
    };
}
pub(crate) use entries;

/// One entry point of [`entries!`]: a PTX kernel, or, where the entry files
/// are compiled for the host to be linted, a C function of the same body.
macro_rules! entry_fn {
    ([$($on:literal)*] $f:ident $base:literal ($a:ident: $args:ty) $body:block) => {
        #[cfg(target_arch = "nvptx64")]
        #[export_name = concat!($base $(, "_", $on)*)]
        pub unsafe extern "ptx-kernel" fn $f($a: $args) $body
        #[cfg(not(target_arch = "nvptx64"))]
        #[export_name = concat!($base $(, "_", $on)*)]
        pub unsafe extern "C" fn $f($a: $args) $body
    };
}
pub(crate) use entry_fn;

#[inline(always)]
pub(crate) fn index() -> usize {
    use arch::{_block_dim_x, _block_idx_x, _thread_idx_x};
    unsafe { (_block_idx_x() as usize) * (_block_dim_x() as usize) + _thread_idx_x() as usize }
}

/// This thread's item of `n`, or none past the end.
#[inline(always)]
pub(crate) fn item(n: u32) -> Option<usize> {
    let i = index();
    (i < n as usize).then_some(i)
}

entries!([] entry "blaze_drift" (a: DriftArgs) {
    let s = a.state;
    let Some(i) = item(s.n) else { return };
    let (p, c) = (s.pos.at(i), s.carry.at(i));
    (*p, *c) = drift_compensated(*p, *c, *s.vel.at(i), *s.acc.at(i), a.dt);
});

// Removes the particles below the discharge plane.
entries!([] entry "blaze_discharge" (a: DriftArgs) {
    let s = a.state;
    let Some(i) = item(s.n) else { return };
    let (plane, grid) = (a.discharge, a.grid);
    discharge_particle(
        i,
        &mut *s.pos.at(i),
        &mut *s.vel.at(i),
        &mut *s.acc.at(i),
        &mut *s.angvel.at(i),
        &mut *s.ptype.at(i),
        &plane,
        &grid,
    );
});

// Each particle's quantized frame entry, written at its id.
entries!([] entry "blaze_frame" (a: FrameArgs) {
    let s = a.state;
    let Some(i) = item(s.n) else { return };
    let bounds = (Vec3::from_array(a.lo), Vec3::from_array(a.hi));
    let Some(bytes) = slot_bytes(i, &s.view(), s.carry.slice(s.n), bounds, a.max_speed) else {
        return;
    };
    for (k, b) in bytes {
        *a.out.at(k) = b;
    }
});

// Cell key of each particle, and its rank among the particles of its cell
// (from an atomic counter, so in no particular order).
entries!([] entry "blaze_hash_count" (a: GridArgs) {
    let Some(i) = item(a.src.n) else { return };
    let grid = a.grid;
    let k = hash_position(*a.src.pos.at(i), &grid);
    *a.keys.at(i) = k;
    if k < a.n_cells {
        let counter = AtomicU32::from_ptr(a.counts.at(k as usize));
        *a.rank.at(i) = counter.fetch_add(1, Ordering::Relaxed);
    }
});

entries!([] entry "blaze_scan_reduce" (a: ScanArgs) {
    let Some(t) = item(a.n_chunks) else { return };
    *a.partial.at(t) = chunk_sum(t, a.input.slice(a.n), a.chunk as usize);
});

// Exclusive scan of each chunk from its offset; writes `start` and, when
// `end` is not null, the inclusive sums too (cell end = start + count).
entries!([] entry "blaze_scan_apply" (a: ScanArgs) {
    let Some(t) = item(a.n_chunks) else { return };
    chunk_scan(t, a.input.slice(a.n), a.chunk as usize, *a.offsets.at(t), |k, pre, post| {
        *a.start.at(k) = pre;
        if !a.end.is_null() {
            *a.end.at(k) = post;
        }
    });
});

// One thread scans a short array (the top of the scan hierarchy).
entries!([] entry "blaze_scan_serial" (a: ScanArgs) {
    if index() != 0 {
        return;
    }
    chunk_scan(0, a.input.slice(a.n), a.n as usize, 0, |k, pre, _| *a.start.at(k) = pre);
});

entries!([] entry "blaze_scatter" (a: GridArgs) {
    let n = a.src.n;
    let Some(i) = item(n) else { return };
    let k = *a.keys.at(i);
    if k >= a.n_cells {
        return;
    }
    let slot = *a.cell_start.at(k as usize) + *a.rank.at(i);
    if slot < n {
        *a.order.at(slot as usize) = i as u32;
    }
});

entries!([] entry "blaze_sort_cells" (a: GridArgs) {
    let Some(c) = item(a.n_cells) else { return };
    let (start, end) = (*a.cell_start.at(c), *a.cell_end.at(c));
    if end > start + 1 && end <= a.src.n {
        insertion_sort(core::slice::from_raw_parts_mut(
            a.order.at(start as usize),
            (end - start) as usize,
        ));
    }
});

entries!([] entry "blaze_gather" (a: GridArgs) {
    let (s, d) = (a.src, a.dst);
    let Some(i) = item(s.n) else { return };
    let o = *a.order.at(i) as usize;
    if o >= s.n as usize {
        return;
    }
    *d.pos.at(i) = *s.pos.at(o);
    *d.carry.at(i) = *s.carry.at(o);
    *d.vel.at(i) = *s.vel.at(o);
    *d.acc.at(i) = *s.acc.at(o);
    *d.quat.at(i) = *s.quat.at(o);
    *d.angvel.at(i) = *s.angvel.at(o);
    *d.ptype.at(i) = *s.ptype.at(o);
    *d.id.at(i) = *s.id.at(o);
});

/// The flat contact pass of thread `i`; `WINDOW`: near contacts of
/// spheres compiled in.
#[inline(always)]
unsafe fn contacts<
    const FRICTION: bool,
    const POLY: bool,
    const HISTORY: bool,
    const WINDOW: bool,
>(
    a: &ContactArgs,
) {
    let Some(i) = item(a.state.n) else { return };
    let (view, inp) = (a.state.view(), a.tables.inputs());
    *a.sums.at(i) = if HISTORY {
        let mut row = a.history.row(i, 0);
        particle_contacts::<f32, _, FRICTION, POLY, WINDOW, _>(i, &view, &inp, &mut row)
    } else {
        particle_contacts::<f32, _, FRICTION, POLY, WINDOW, _>(i, &view, &inp, &mut NoMemory)
    };
}

entries!([FRICTION "friction", POLY "poly", HISTORY "history"] entry "blaze_contacts" (a: ContactArgs) {
    contacts::<FRICTION, POLY, HISTORY, true>(&a);
});

// Spheres whose contacts begin and end at steps (`Flags::AT_STEP`).
entries!([FRICTION "friction", HISTORY "history"] + "at_step" entry "blaze_contacts" (a: ContactArgs) {
    contacts::<FRICTION, false, HISTORY, false>(&a);
});

// Frictionless contacts with the state left in scene order: thread `i` is
// particle `i`, neighbours are reached through the sort permutation.
entries!([AT_STEP "at_step"] entry "blaze_contacts_unsorted" (a: ContactArgs) {
    let Some(i) = item(a.state.n) else { return };
    let src = Unsorted {
        state: a.state.view(),
        order: a.order.slice(a.state.n),
    };
    let inp = a.tables.inputs();
    *a.sums.at(i) =
        particle_contacts::<f32, _, false, false, { !AT_STEP }, _>(i, &src, &inp, &mut NoMemory);
});

// Frictionless contacts reading an array-of-structures copy of the state.
entries!([AT_STEP "at_step"] entry "blaze_contacts_aos" (a: ContactArgs) {
    let Some(i) = item(a.state.n) else { return };
    let src: &[ParticleAos<f32>] = a.aos.slice(a.state.n);
    let inp = a.tables.inputs();
    *a.sums.at(i) =
        particle_contacts::<f32, _, false, false, { !AT_STEP }, _>(i, &src, &inp, &mut NoMemory);
});

entries!([] entry "blaze_pack_aos" (a: ContactArgs) {
    let s = a.state;
    let Some(i) = item(s.n) else { return };
    *a.aos.at(i) = ParticleAos {
        pos: *s.pos.at(i),
        vel: *s.vel.at(i),
        acc: *s.acc.at(i),
        angvel: *s.angvel.at(i),
        ptype: *s.ptype.at(i),
    };
});

/// The world pass of thread `i`. With a contact store, the last pass over
/// a particle's contacts: it continues the row where the particle contacts
/// left it, and frees the rest. `WINDOW`: near contacts of spheres
/// compiled in.
#[inline(always)]
unsafe fn world<
    const FRICTION: bool,
    const DRAG: bool,
    const POLY: bool,
    const HISTORY: bool,
    const WINDOW: bool,
>(
    a: &WorldArgs,
) {
    let Some(i) = item(a.state.n) else { return };
    let inp = a.inputs();
    let out = a.sums.at(i);
    *out = if HISTORY {
        let mut row = a.history.row(i, (*out).records());
        let sum = world_contacts::<f32, FRICTION, DRAG, POLY, WINDOW, _>(i, *out, &inp, &mut row);
        row.close();
        sum
    } else {
        world_contacts::<f32, FRICTION, DRAG, POLY, WINDOW, _>(i, *out, &inp, &mut NoMemory)
    };
}

entries!([FRICTION "friction", DRAG "drag", POLY "poly", HISTORY "history"] entry "blaze_world" (a: WorldArgs) {
    world::<FRICTION, DRAG, POLY, HISTORY, true>(&a);
});

entries!([FRICTION "friction", DRAG "drag", HISTORY "history"] + "at_step" entry "blaze_world" (a: WorldArgs) {
    world::<FRICTION, DRAG, false, HISTORY, false>(&a);
});

// Without polyhedra, inertia is isotropic and needs no body frame.
entries!([POLY "poly", ROTATION "rotation"] entry "blaze_kick" (a: KickArgs) {
    let s = a.state;
    let Some(i) = item(s.n) else { return };
    let Some(ty) = a.types.slice(a.n_types).get(*s.ptype.at(i) as usize) else {
        return;
    };
    let sum = *a.sums.at(i);
    kick_particle::<f32, ROTATION, { !POLY }>(
        &mut *s.vel.at(i),
        &mut *s.acc.at(i),
        &mut *s.angvel.at(i),
        &mut *s.quat.at(i),
        ty,
        sum.force,
        sum.torque,
        a.gravity,
        a.dt,
    );
});

entries!([] entry "blaze_stats_partials" (a: StatsArgs) {
    let Some(t) = item(a.n_chunks) else { return };
    let inp = a.inputs();
    let start = t * a.chunk as usize;
    let end = (start + a.chunk as usize).min(a.state.n as usize);
    *a.out.at(t) = chunk_partial(start, end, &inp);
});
