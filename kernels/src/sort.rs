//! The counting sort of the GPU broad phase, as per-thread pure functions:
//! a chunked exclusive scan of the cell counts, and an insertion sort of each
//! cell's slots so the order inside a cell is the previous order, as on the
//! CPU (the atomic ranks of the count pass come in any order).

/// Sum of chunk `t` (`chunk` items) of `input`.
#[inline(always)]
pub fn chunk_sum(t: usize, input: &[u32], chunk: usize) -> u32 {
    let start = t * chunk;
    let end = (start + chunk).min(input.len());
    let mut s = 0u32;
    let mut k = start;
    while k < end {
        if let Some(&v) = input.get(k) {
            s = s.wrapping_add(v);
        }
        k += 1;
    }
    s
}

/// Exclusive prefix sums of chunk `t` of `input`, starting at `offset`;
/// calls `write(index, prefix, prefix + input[index])` for each item.
#[inline(always)]
pub fn chunk_scan<F: FnMut(usize, u32, u32)>(
    t: usize,
    input: &[u32],
    chunk: usize,
    offset: u32,
    mut write: F,
) {
    let start = t * chunk;
    let end = (start + chunk).min(input.len());
    let mut run = offset;
    let mut k = start;
    while k < end {
        let v = input.get(k).copied().unwrap_or(0);
        write(k, run, run.wrapping_add(v));
        run = run.wrapping_add(v);
        k += 1;
    }
}

/// Sorts `slots` ascending in place (cells hold a handful of particles).
#[inline(always)]
pub fn insertion_sort(slots: &mut [u32]) {
    let mut i = 1;
    while i < slots.len() {
        let mut j = i;
        while j > 0 {
            let (Some(&a), Some(&b)) = (slots.get(j - 1), slots.get(j)) else {
                break;
            };
            if a <= b {
                break;
            }
            slots.swap(j - 1, j);
            j -= 1;
        }
        i += 1;
    }
}
