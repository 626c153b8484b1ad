//! GPU entry points: thin shims that compute the thread's index, bounds-check
//! it, turn raw pointers into slices, and call the same pure functions the
//! CPU backend calls. Every symbol is listed in [`crate::registry::Kernel`].
//!
//! Pointer arguments come from the CUDA backend, which allocates each buffer
//! with the element count passed beside it.

use core::arch::nvptx::{_block_dim_x, _block_idx_x, _thread_idx_x};
use core::sync::atomic::{AtomicU32, Ordering};

use glam::{Quat, Vec3};

use crate::discharge::discharge_particle;
use crate::forces::{
    particle_contacts, world_contacts, ContactSum, MeshView, PairInputs, ParticleAos, StateView,
    Unsorted, WorldInputs,
};
use crate::grid::hash_position;
use crate::integrate::{drift_compensated, kick_particle};
use crate::params::{ContactParams, GridParams, ParticleType, Plane, Triangle};
use crate::shape::ConvexShape;
use crate::sort::{chunk_scan, chunk_sum, insertion_sort};
use crate::stats::{chunk_partial, StatsInputs, StatsPartial};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Unreachable by construction (no panicking indexing); trap if it is not.
    unsafe { core::arch::nvptx::trap() }
}

#[inline(always)]
pub(crate) fn index() -> usize {
    unsafe { (_block_idx_x() as usize) * (_block_dim_x() as usize) + _thread_idx_x() as usize }
}

#[inline(always)]
pub(crate) unsafe fn s<'a, T>(p: *const T, n: u32) -> &'a [T] {
    if p.is_null() {
        &[]
    } else {
        core::slice::from_raw_parts(p, n as usize)
    }
}

#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_drift(
    n: u32,
    pos: *mut Vec3,
    carry: *mut Vec3,
    vel: *const Vec3,
    acc: *const Vec3,
    dt: f32,
) {
    let i = index();
    if i >= n as usize {
        return;
    }
    let (p, c) = (pos.add(i), carry.add(i));
    (*p, *c) = drift_compensated(*p, *c, *vel.add(i), *acc.add(i), dt);
}

/// Removes the particles below the discharge plane.
#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_discharge(
    n: u32,
    pos: *mut Vec3,
    vel: *mut Vec3,
    acc: *mut Vec3,
    angvel: *mut Vec3,
    ptype: *mut u32,
    plane: Plane<f32>,
    grid: GridParams<f32>,
) {
    let i = index();
    if i >= n as usize {
        return;
    }
    discharge_particle(
        i,
        &mut *pos.add(i),
        &mut *vel.add(i),
        &mut *acc.add(i),
        &mut *angvel.add(i),
        &mut *ptype.add(i),
        &plane,
        &grid,
    );
}

/// Cell key of each particle, and its rank among the particles of its cell
/// (from an atomic counter, so in no particular order).
#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_hash_count(
    n: u32,
    pos: *const Vec3,
    grid: GridParams<f32>,
    keys: *mut u32,
    rank: *mut u32,
    counts: *mut u32,
    n_cells: u32,
) {
    let i = index();
    if i >= n as usize {
        return;
    }
    let k = hash_position(*pos.add(i), &grid);
    *keys.add(i) = k;
    if k < n_cells {
        let counter = AtomicU32::from_ptr(counts.add(k as usize));
        *rank.add(i) = counter.fetch_add(1, Ordering::Relaxed);
    }
}

#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_scan_reduce(
    n: u32,
    input: *const u32,
    chunk: u32,
    partial: *mut u32,
    n_chunks: u32,
) {
    let t = index();
    if t >= n_chunks as usize {
        return;
    }
    *partial.add(t) = chunk_sum(t, s(input, n), chunk as usize);
}

/// Exclusive scan of each chunk from its offset; writes `start` and, when
/// `end` is not null, the inclusive sums too (cell end = start + count).
#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_scan_apply(
    n: u32,
    input: *const u32,
    chunk: u32,
    offsets: *const u32,
    n_chunks: u32,
    start: *mut u32,
    end: *mut u32,
) {
    let t = index();
    if t >= n_chunks as usize {
        return;
    }
    chunk_scan(
        t,
        s(input, n),
        chunk as usize,
        *offsets.add(t),
        |k, pre, post| {
            *start.add(k) = pre;
            if !end.is_null() {
                *end.add(k) = post;
            }
        },
    );
}

/// One thread scans a short array (the top of the scan hierarchy).
#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_scan_serial(n: u32, input: *const u32, out: *mut u32) {
    if index() != 0 {
        return;
    }
    chunk_scan(0, s(input, n), n as usize, 0, |k, pre, _| *out.add(k) = pre);
}

#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_scatter(
    n: u32,
    keys: *const u32,
    rank: *const u32,
    cell_start: *const u32,
    n_cells: u32,
    order: *mut u32,
) {
    let i = index();
    if i >= n as usize {
        return;
    }
    let k = *keys.add(i);
    if k >= n_cells {
        return;
    }
    let slot = *cell_start.add(k as usize) + *rank.add(i);
    if slot < n {
        *order.add(slot as usize) = i as u32;
    }
}

#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_sort_cells(
    n_cells: u32,
    cell_start: *const u32,
    cell_end: *const u32,
    order: *mut u32,
    n: u32,
) {
    let c = index();
    if c >= n_cells as usize {
        return;
    }
    let (a, b) = (*cell_start.add(c), *cell_end.add(c));
    if b > a + 1 && b <= n {
        insertion_sort(core::slice::from_raw_parts_mut(
            order.add(a as usize),
            (b - a) as usize,
        ));
    }
}

#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_gather(
    n: u32,
    order: *const u32,
    pos: *const Vec3,
    carry: *const Vec3,
    vel: *const Vec3,
    acc: *const Vec3,
    quat: *const Quat,
    angvel: *const Vec3,
    ptype: *const u32,
    id: *const u32,
    pos_out: *mut Vec3,
    carry_out: *mut Vec3,
    vel_out: *mut Vec3,
    acc_out: *mut Vec3,
    quat_out: *mut Quat,
    angvel_out: *mut Vec3,
    ptype_out: *mut u32,
    id_out: *mut u32,
) {
    let i = index();
    if i >= n as usize {
        return;
    }
    let o = *order.add(i) as usize;
    if o >= n as usize {
        return;
    }
    *pos_out.add(i) = *pos.add(o);
    *carry_out.add(i) = *carry.add(o);
    *vel_out.add(i) = *vel.add(o);
    *acc_out.add(i) = *acc.add(o);
    *quat_out.add(i) = *quat.add(o);
    *angvel_out.add(i) = *angvel.add(o);
    *ptype_out.add(i) = *ptype.add(o);
    *id_out.add(i) = *id.add(o);
}

/// Tables shared by the particle passes, passed as one argument list.
macro_rules! pair_inputs {
    ($cell_start:ident, $cell_end:ident, $n_cells:ident, $grid:ident, $types:ident, $n_types:ident, $pairs:ident, $dt:ident) => {
        PairInputs {
            cell_start: s($cell_start, $n_cells),
            cell_end: s($cell_end, $n_cells),
            grid: $grid,
            types: s($types, $n_types),
            pairs: s($pairs, $n_types * $n_types),
            shapes: &[],
            n_types: $n_types,
            dt: $dt,
        }
    };
}

macro_rules! contacts_entry {
    ($name:ident, $friction:literal) => {
        #[no_mangle]
        pub unsafe extern "ptx-kernel" fn $name(
            n: u32,
            pos: *const Vec3,
            vel: *const Vec3,
            acc: *const Vec3,
            angvel: *const Vec3,
            ptype: *const u32,
            cell_start: *const u32,
            cell_end: *const u32,
            n_cells: u32,
            grid: GridParams<f32>,
            types: *const ParticleType<f32>,
            n_types: u32,
            pairs: *const ContactParams<f32>,
            dt: f32,
            out: *mut ContactSum<f32>,
        ) {
            let i = index();
            if i >= n as usize {
                return;
            }
            let view = StateView {
                pos: s(pos, n),
                vel: s(vel, n),
                acc: s(acc, n),
                angvel: s(angvel, n),
                ptype: s(ptype, n),
                quat: &[],
            };
            let inp = pair_inputs!(cell_start, cell_end, n_cells, grid, types, n_types, pairs, dt);
            *out.add(i) = particle_contacts::<f32, _, $friction, false>(i, &view, &inp);
        }
    };
}
contacts_entry!(blaze_contacts, false);
contacts_entry!(blaze_contacts_friction, true);

/// Contacts in a scene with polyhedra: orientations and the shape table too.
macro_rules! contacts_poly_entry {
    ($name:ident, $friction:literal) => {
        #[no_mangle]
        pub unsafe extern "ptx-kernel" fn $name(
            n: u32,
            pos: *const Vec3,
            vel: *const Vec3,
            acc: *const Vec3,
            angvel: *const Vec3,
            ptype: *const u32,
            quat: *const Quat,
            cell_start: *const u32,
            cell_end: *const u32,
            n_cells: u32,
            grid: GridParams<f32>,
            types: *const ParticleType<f32>,
            n_types: u32,
            pairs: *const ContactParams<f32>,
            shapes: *const ConvexShape<f32>,
            n_shapes: u32,
            dt: f32,
            out: *mut ContactSum<f32>,
        ) {
            let i = index();
            if i >= n as usize {
                return;
            }
            let view = StateView {
                pos: s(pos, n),
                vel: s(vel, n),
                acc: s(acc, n),
                angvel: s(angvel, n),
                ptype: s(ptype, n),
                quat: s(quat, n),
            };
            let mut inp =
                pair_inputs!(cell_start, cell_end, n_cells, grid, types, n_types, pairs, dt);
            inp.shapes = s(shapes, n_shapes);
            *out.add(i) = particle_contacts::<f32, _, $friction, true>(i, &view, &inp);
        }
    };
}
contacts_poly_entry!(blaze_contacts_poly, false);
contacts_poly_entry!(blaze_contacts_poly_friction, true);

/// Frictionless contacts with the state left in scene order: thread `i`
/// is particle `i`, neighbours are reached through the sort permutation.
#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_contacts_unsorted(
    n: u32,
    pos: *const Vec3,
    vel: *const Vec3,
    acc: *const Vec3,
    angvel: *const Vec3,
    ptype: *const u32,
    order: *const u32,
    cell_start: *const u32,
    cell_end: *const u32,
    n_cells: u32,
    grid: GridParams<f32>,
    types: *const ParticleType<f32>,
    n_types: u32,
    pairs: *const ContactParams<f32>,
    dt: f32,
    out: *mut ContactSum<f32>,
) {
    let i = index();
    if i >= n as usize {
        return;
    }
    let state = StateView {
        pos: s(pos, n),
        vel: s(vel, n),
        acc: s(acc, n),
        angvel: s(angvel, n),
        ptype: s(ptype, n),
        quat: &[],
    };
    let src = Unsorted {
        state,
        order: s(order, n),
    };
    let inp = pair_inputs!(cell_start, cell_end, n_cells, grid, types, n_types, pairs, dt);
    *out.add(i) = particle_contacts::<f32, _, false, false>(i, &src, &inp);
}

/// Frictionless contacts reading an array-of-structures copy of the state.
#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_contacts_aos(
    n: u32,
    aos: *const ParticleAos<f32>,
    cell_start: *const u32,
    cell_end: *const u32,
    n_cells: u32,
    grid: GridParams<f32>,
    types: *const ParticleType<f32>,
    n_types: u32,
    pairs: *const ContactParams<f32>,
    dt: f32,
    out: *mut ContactSum<f32>,
) {
    let i = index();
    if i >= n as usize {
        return;
    }
    let src: &[ParticleAos<f32>] = s(aos, n);
    let inp = pair_inputs!(cell_start, cell_end, n_cells, grid, types, n_types, pairs, dt);
    *out.add(i) = particle_contacts::<f32, _, false, false>(i, &src, &inp);
}

#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_pack_aos(
    n: u32,
    pos: *const Vec3,
    vel: *const Vec3,
    acc: *const Vec3,
    angvel: *const Vec3,
    ptype: *const u32,
    out: *mut ParticleAos<f32>,
) {
    let i = index();
    if i >= n as usize {
        return;
    }
    *out.add(i) = ParticleAos {
        pos: *pos.add(i),
        vel: *vel.add(i),
        acc: *acc.add(i),
        angvel: *angvel.add(i),
        ptype: *ptype.add(i),
    };
}

macro_rules! world_entry {
    ($name:ident, $friction:literal, $drag:literal, $poly:literal) => {
        #[no_mangle]
        pub unsafe extern "ptx-kernel" fn $name(
            n: u32,
            pos: *const Vec3,
            vel: *const Vec3,
            acc: *const Vec3,
            angvel: *const Vec3,
            ptype: *const u32,
            quat: *const Quat,
            types: *const ParticleType<f32>,
            n_types: u32,
            planes: *const Plane<f32>,
            n_planes: u32,
            wall_params: *const ContactParams<f32>,
            n_walls: u32,
            shapes: *const ConvexShape<f32>,
            n_shapes: u32,
            triangles: *const Triangle<f32>,
            n_triangles: u32,
            mesh_grid: GridParams<f32>,
            mesh_cells: *const u32,
            n_mesh_cells: u32,
            mesh_items: *const u32,
            n_mesh_items: u32,
            drag: f32,
            dt: f32,
            sums: *mut ContactSum<f32>,
        ) {
            let i = index();
            if i >= n as usize {
                return;
            }
            let inp = WorldInputs {
                state: StateView {
                    pos: s(pos, n),
                    vel: s(vel, n),
                    acc: s(acc, n),
                    angvel: s(angvel, n),
                    ptype: s(ptype, n),
                    quat: s(quat, n),
                },
                types: s(types, n_types),
                planes: s(planes, n_planes),
                wall_params: s(wall_params, n_walls * n_types),
                shapes: s(shapes, n_shapes),
                mesh: MeshView {
                    triangles: s(triangles, n_triangles),
                    grid: mesh_grid,
                    cells: s(mesh_cells, n_mesh_cells),
                    items: s(mesh_items, n_mesh_items),
                },
                n_types,
                drag,
                dt,
            };
            let out = sums.add(i);
            *out = world_contacts::<f32, $friction, $drag, $poly>(i, *out, &inp);
        }
    };
}
world_entry!(blaze_world, false, false, false);
world_entry!(blaze_world_friction, true, false, false);
world_entry!(blaze_world_drag, false, true, false);
world_entry!(blaze_world_friction_drag, true, true, false);
world_entry!(blaze_world_poly, false, false, true);
world_entry!(blaze_world_poly_friction, true, false, true);
world_entry!(blaze_world_poly_drag, false, true, true);
world_entry!(blaze_world_poly_friction_drag, true, true, true);

macro_rules! kick_entry {
    ($name:ident, $rotation:literal, $isotropic:literal) => {
        #[no_mangle]
        pub unsafe extern "ptx-kernel" fn $name(
            n: u32,
            vel: *mut Vec3,
            acc: *mut Vec3,
            angvel: *mut Vec3,
            quat: *mut Quat,
            ptype: *const u32,
            types: *const ParticleType<f32>,
            n_types: u32,
            sums: *const ContactSum<f32>,
            gravity: Vec3,
            dt: f32,
        ) {
            let i = index();
            if i >= n as usize {
                return;
            }
            let Some(ty) = s(types, n_types).get(*ptype.add(i) as usize) else {
                return;
            };
            let sum = *sums.add(i);
            kick_particle::<f32, $rotation, $isotropic>(
                &mut *vel.add(i),
                &mut *acc.add(i),
                &mut *angvel.add(i),
                &mut *quat.add(i),
                ty,
                sum.force,
                sum.torque,
                gravity,
                dt,
            );
        }
    };
}
kick_entry!(blaze_kick, false, true);
kick_entry!(blaze_kick_rotation, true, true);
kick_entry!(blaze_kick_general, true, false);

#[no_mangle]
pub unsafe extern "ptx-kernel" fn blaze_stats_partials(
    n: u32,
    chunk: u32,
    pos: *const Vec3,
    vel: *const Vec3,
    quat: *const Quat,
    angvel: *const Vec3,
    ptype: *const u32,
    sums: *const ContactSum<f32>,
    types: *const ParticleType<f32>,
    n_types: u32,
    gravity: Vec3,
    discharge: Plane<f32>,
    count_discharge: u32,
    out: *mut StatsPartial,
    n_chunks: u32,
) {
    let t = index();
    if t >= n_chunks as usize {
        return;
    }
    let inp = StatsInputs {
        pos: s(pos, n),
        vel: s(vel, n),
        quat: s(quat, n),
        angvel: s(angvel, n),
        ptype: s(ptype, n),
        sums: s(sums, n),
        types: s(types, n_types),
        gravity,
        discharge,
        count_discharge: count_discharge != 0,
    };
    let start = t * chunk as usize;
    let end = (start + chunk as usize).min(n as usize);
    *out.add(t) = chunk_partial(start, end, &inp);
}
