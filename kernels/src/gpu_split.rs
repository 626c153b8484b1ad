//! GPU entry points of the split narrow phase (see [`crate::dynamic`]),
//! launched from the host: candidate rows, a thread per pair, the gather;
//! and the pieces the dynamic-parallelism parents and children share with
//! it. In both PTX modules: the split needs no device runtime. Each entry
//! takes the device address of its [`DynArgs`].

use core::sync::atomic::{fence, AtomicU32, Ordering};

use crate::args::DevPtr;
use crate::dynamic::{split_entries, split_pair_start, DynArgs};
use crate::forces::{
    candidate_contact, evaluates, gather_contacts, particle_contacts_split, CandidateRows,
    MAX_CANDIDATES,
};
use crate::gpu::arch::{_block_idx_x, _syncthreads, _thread_idx_x};
use crate::gpu::{entries, item};

/// One candidate pair: entry `t` of a parent block's list.
#[inline(always)]
pub(crate) unsafe fn child_pair<const FRICTION: bool>(a: &DynArgs, list: *const u32, t: u32) {
    let slot = *list.add(t as usize) as usize;
    let (i, j) = (slot / MAX_CANDIDATES, *a.cand.at(slot) as usize);
    let (view, inp) = (a.state.view(), a.tables.inputs());
    *a.pair_out.at(slot) = candidate_contact::<f32, _, FRICTION>(i, j, &view, &inp);
}

/// Block `block`'s pair list and its length.
pub(crate) unsafe fn block_list(a: &DynArgs, block: usize) -> (*mut u32, &AtomicU32) {
    let per_block = crate::dynamic::PARENT_BLOCK as usize * MAX_CANDIDATES;
    (
        a.pair_list.at(block * per_block),
        AtomicU32::from_ptr(a.block_count.at(block)),
    )
}

/// A parent thread's work: particle `i`'s spheres in place, its polyhedron
/// candidates to its row, and the pairs it evaluates to its block's list.
#[inline(always)]
pub(crate) unsafe fn parent_rows<const FRICTION: bool>(a: &DynArgs) {
    let Some(i) = item(a.state.n) else { return };
    let (list, count) = block_list(a, _block_idx_x() as usize);
    let (view, inp) = (a.state.view(), a.tables.inputs());
    let cand = core::slice::from_raw_parts_mut(a.cand.at(i * MAX_CANDIDATES), MAX_CANDIDATES);
    let (sum, n) = particle_contacts_split::<f32, _, FRICTION>(i, &view, &inp, cand);
    *a.sums.at(i) = sum;
    *a.n_cand.at(i) = n;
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

// A thread per particle (blocks of `PARENT_BLOCK`): the block's list is
// cleared, then filled as a parent's.
entries!([FRICTION "friction"] entry "blaze_contacts_split_rows" (args: DevPtr<DynArgs>) {
    let a = &*args.at(0);
    // The pair kernel of the step before has read the count.
    if _thread_idx_x() == 0 {
        block_list(a, _block_idx_x() as usize).1.store(0, Ordering::Relaxed);
    }
    fence(Ordering::SeqCst);
    _syncthreads();
    parent_rows::<FRICTION>(a);
});

// `SPLIT_SPREAD` blocks of `CHILD_BLOCK` threads per parent block, striding
// over its list: a thread per pair, spread over the SMs as a child grid
// would be.
entries!([FRICTION "friction"] entry "blaze_contacts_split_pairs" (args: DevPtr<DynArgs>) {
    let a = &*args.at(0);
    let (b, first) = split_pair_start(_block_idx_x() as u32, _thread_idx_x() as u32);
    let (list, count) = block_list(a, b as usize);
    for t in split_entries(first, count.load(Ordering::Relaxed)) {
        child_pair::<FRICTION>(a, list, t);
    }
});

// A thread per particle: its in-place sum, then its candidates in order,
// from its row or its partners'.
entries!([FRICTION "friction"] entry "blaze_contacts_dyn_gather" (args: DevPtr<DynArgs>) {
    let a = &*args.at(0);
    let Some(i) = item(a.state.n) else { return };
    let (view, inp) = (a.state.view(), a.tables.inputs());
    let slots = a.state.n * MAX_CANDIDATES as u32;
    let rows = CandidateRows {
        cand: a.cand.slice(slots),
        n_cand: a.n_cand.slice(a.state.n),
        pair_out: a.pair_out.slice(slots),
    };
    let sums = a.sums.at(i);
    *sums = gather_contacts::<f32, _, FRICTION>(i, *sums, &rows, &view, &inp);
});
