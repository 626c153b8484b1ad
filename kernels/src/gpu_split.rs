//! GPU entry points of the split narrow phase (see [`crate::dynamic`]),
//! launched from the host: candidate rows, a thread per pair, the gather;
//! and the pieces the dynamic-parallelism parents and children share with
//! it. In both PTX modules: the split needs no device runtime.

use core::arch::nvptx::{_block_idx_x, _syncthreads, _thread_idx_x};
use core::sync::atomic::{fence, AtomicU32, Ordering};

use glam::{Quat, Vec3};

use crate::dynamic::{split_entries, split_pair_start, DynArgs};
use crate::forces::{
    candidate_contact, evaluates, gather_contacts, particle_contacts_split, CandidateRows,
    ContactSum, PairForce, PairInputs, StateView, MAX_CANDIDATES,
};
use crate::gpu::{index, s};
use crate::params::{ContactParams, ParticleType};
use crate::shape::ConvexShape;

/// The state and tables the narrow phase reads, from the argument block.
pub(crate) unsafe fn views(a: &DynArgs) -> (StateView<'_, f32>, PairInputs<'_, f32>) {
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

/// One candidate pair: entry `t` of a parent block's list.
#[inline(always)]
pub(crate) unsafe fn child_pair<const FRICTION: bool>(a: &DynArgs, list: *const u32, t: u32) {
    let slot = *list.add(t as usize) as usize;
    let (i, j) = (
        slot / MAX_CANDIDATES,
        *(a.cand as *const u32).add(slot) as usize,
    );
    let (view, inp) = views(a);
    *(a.pair_out as *mut PairForce<f32>).add(slot) =
        candidate_contact::<f32, _, FRICTION>(i, j, &view, &inp);
}

/// Block `block`'s pair list and its length.
pub(crate) unsafe fn block_list(a: &DynArgs, block: usize) -> (*mut u32, &AtomicU32) {
    let per_block = crate::dynamic::PARENT_BLOCK as usize * MAX_CANDIDATES;
    (
        (a.pair_list as *mut u32).add(block * per_block),
        AtomicU32::from_ptr((a.block_count as *mut u32).add(block)),
    )
}

/// A parent thread's work: particle `i`'s spheres in place, its polyhedron
/// candidates to its row, and the pairs it evaluates to its block's list.
#[inline(always)]
pub(crate) unsafe fn parent_rows<const FRICTION: bool>(a: &DynArgs) {
    let i = index();
    if i >= a.n as usize {
        return;
    }
    let (list, count) = block_list(a, _block_idx_x() as usize);
    let (view, inp) = views(a);
    let cand = core::slice::from_raw_parts_mut(
        (a.cand as *mut u32).add(i * MAX_CANDIDATES),
        MAX_CANDIDATES,
    );
    let (sum, n) = particle_contacts_split::<f32, _, FRICTION>(i, &view, &inp, cand);
    *(a.sums as *mut ContactSum<f32>).add(i) = sum;
    *(a.n_cand as *mut u32).add(i) = n;
    // Only the pairs this particle evaluates go to the pair threads.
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

macro_rules! rows_entry {
    ($name:ident, $friction:literal) => {
        /// A thread per particle (blocks of [`crate::dynamic::PARENT_BLOCK`]):
        /// the block's list is cleared, then filled as a parent's.
        #[no_mangle]
        pub unsafe extern "ptx-kernel" fn $name(args: *const DynArgs) {
            let a = &*args;
            // The pair kernel of the step before has read the count.
            if _thread_idx_x() == 0 {
                block_list(a, _block_idx_x() as usize)
                    .1
                    .store(0, Ordering::Relaxed);
            }
            fence(Ordering::SeqCst);
            _syncthreads();
            parent_rows::<$friction>(a);
        }
    };
}
rows_entry!(blaze_contacts_split_rows, false);
rows_entry!(blaze_contacts_split_rows_friction, true);

macro_rules! pairs_entry {
    ($name:ident, $friction:literal) => {
        /// [`crate::dynamic::SPLIT_SPREAD`] blocks of
        /// [`crate::dynamic::CHILD_BLOCK`] threads per parent
        /// block, striding over its list: a thread per pair, spread over
        /// the SMs as a child grid would be.
        #[no_mangle]
        pub unsafe extern "ptx-kernel" fn $name(args: *const DynArgs) {
            let a = &*args;
            let (b, first) = split_pair_start(_block_idx_x(), _thread_idx_x());
            let (list, count) = block_list(a, b as usize);
            for t in split_entries(first, count.load(Ordering::Relaxed)) {
                child_pair::<$friction>(a, list, t);
            }
        }
    };
}
pairs_entry!(blaze_contacts_split_pairs, false);
pairs_entry!(blaze_contacts_split_pairs_friction, true);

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
