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

use crate::params::GridParams;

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

/// Device pointers (as `u64`) and sizes of one step's buffers.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DynArgs {
    pub pos: u64,
    pub vel: u64,
    pub acc: u64,
    pub angvel: u64,
    pub ptype: u64,
    pub quat: u64,
    pub cell_start: u64,
    pub cell_end: u64,
    pub types: u64,
    pub pairs: u64,
    pub shapes: u64,
    /// `ContactSum` per particle: the parents' in-place sums, then the
    /// gather's totals.
    pub sums: u64,
    /// `MAX_CANDIDATES` u32 per particle: the candidates' indices.
    pub cand: u64,
    /// u32 per particle: how many candidates it wrote.
    pub n_cand: u64,
    /// `PARENT_BLOCK * MAX_CANDIDATES` u32 per parent block: the candidate
    /// slots (`i * MAX_CANDIDATES + k`) the block evaluates, compacted.
    pub pair_list: u64,
    /// u32 per parent block: the length of its `pair_list`; its thread 0
    /// clears it after the launch.
    pub block_count: u64,
    /// `PairForce` per candidate slot.
    pub pair_out: u64,
    /// u32: device-side launches that failed (their pairs were evaluated
    /// by the parent instead).
    pub failures: u64,
    pub n: u32,
    pub n_cells: u32,
    pub n_types: u32,
    pub n_shapes: u32,
    pub dt: f32,
    pub grid: GridParams<f32>,
}

// SAFETY: repr(C): 18 u64, then five 4-byte fields, then GridParams<f32>
// (nine 4-byte fields): 144 + 20 + 36 = 200 bytes, a multiple of 8: no
// padding.
unsafe impl bytemuck::Zeroable for DynArgs {}
unsafe impl bytemuck::Pod for DynArgs {}
const _: () = assert!(core::mem::size_of::<DynArgs>() == 200);
