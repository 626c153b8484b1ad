//! The dynamic-parallelism and split narrow phases' shared layout: the argument block
//! the host writes once per state buffer and every parent and child thread
//! reads, and the sizes both sides agree on.
//!
//! One step: a parent thread per particle runs
//! [`crate::forces::particle_contacts_split`] (spheres in place, polyhedron
//! candidates to its `cand` row); each parent block then launches one child
//! grid from the device, a thread per candidate pair the block evaluates
//! ([`crate::forces::evaluates`]: each pair once, by its lower index), which
//! runs [`crate::forces::candidate_contact`] into `pair_out`; a gather
//! kernel, which the stream orders after the parents and so after their
//! children, sums each particle's row in order, its partners' pairs read
//! mirrored from their rows ([`crate::forces::gather_contacts`]).
//!
//! The split narrow phase runs the same three stages over the same buffers
//! but launches each from the host: the rows, then [`SPLIT_SPREAD`] pair
//! blocks per parent block, then the gather. It needs no device runtime,
//! so both PTX modules have it; the dynamic phase's parents differ only
//! in launching their block's pairs themselves.

use crate::args::{DevPtr, PairTables, StatePtrs};
use crate::forces::{ContactSum, PairForce};

/// Parent threads per block (the host launches the parents with it).
pub const PARENT_BLOCK: u32 = 256;
/// Child threads per block.
pub const CHILD_BLOCK: u32 = 64;
/// The split phase's pair blocks per parent block: each strides over the
/// parent block's list, 1,024 pairs a pass (four per particle).
pub const SPLIT_SPREAD: u32 = 16;

/// The split phase's pair thread `thread` of pair block `block`: its
/// parent block, and its first entry in that block's list; it then takes
/// every [`split_stride`]-th entry. Over the [`SPLIT_SPREAD`] blocks of a
/// parent block, the threads start at 0 .. stride, once each.
#[inline(always)]
pub fn split_pair_start(block: u32, thread: u32) -> (u32, u32) {
    (
        block / SPLIT_SPREAD,
        (block % SPLIT_SPREAD) * CHILD_BLOCK + thread,
    )
}

/// How far a split pair thread steps through its parent block's list.
#[inline(always)]
pub const fn split_stride() -> u32 {
    SPLIT_SPREAD * CHILD_BLOCK
}

/// The entries of a list of `total` that a split pair thread takes, from
/// `first` ([`split_pair_start`]) on: the kernel's loop, so that the host
/// can check it.
#[inline(always)]
pub fn split_entries(first: u32, total: u32) -> SplitEntries {
    SplitEntries { next: first, total }
}

/// See [`split_entries`].
pub struct SplitEntries {
    next: u32,
    total: u32,
}

impl Iterator for SplitEntries {
    type Item = u32;
    #[inline(always)]
    fn next(&mut self) -> Option<u32> {
        let t = self.next;
        if t < self.total {
            // t < total, a list's length, far below u32::MAX.
            self.next = t.wrapping_add(split_stride());
            Some(t)
        } else {
            None
        }
    }
}

/// The dynamic and split phases' argument block: one per state buffer,
/// kept on the device, since device-side child launches reach it through a
/// pointer.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct DynArgs {
    pub state: StatePtrs,
    pub tables: PairTables,
    /// Per particle: the parents' in-place sums, then the gather's totals.
    pub sums: DevPtr<ContactSum<f32>>,
    /// `MAX_CANDIDATES` per particle: the candidates' indices.
    pub cand: DevPtr<u32>,
    /// Per particle: how many candidates it wrote.
    pub n_cand: DevPtr<u32>,
    /// `PARENT_BLOCK * MAX_CANDIDATES` per parent block: the candidate
    /// slots (`i * MAX_CANDIDATES + k`) the block evaluates, compacted.
    pub pair_list: DevPtr<u32>,
    /// Per parent block: the length of its `pair_list`; its thread 0
    /// clears it after the launch.
    pub block_count: DevPtr<u32>,
    /// Per candidate slot.
    pub pair_out: DevPtr<PairForce<f32>>,
    /// Device-side launches that failed (their pairs were evaluated by the
    /// parent instead).
    pub failures: DevPtr<u32>,
}

/// A child grid's parameters: the block, and the parent block's list of
/// `total` pairs. The device runtime's parameter buffer holds it as is.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ChildArgs {
    pub args: DevPtr<DynArgs>,
    pub list: DevPtr<u32>,
    pub total: u32,
    pub _pad: u32,
}
