//! The broad phase's pure functions: hashing a position to its cell, marking
//! cell ranges in the sorted key array, and visiting the 27 cells around a
//! particle.
//!
//! The hash is the linear index `x + nx*(y + ny*z)`. The paper's eq. 1 puts
//! the z coordinate on the x-stride's multiplier and y on the plane stride,
//! which only works when nx = ny = nz; this index is correct for any dims.

use crate::math::{CellKey, Scalar, Vector3, EMPTY_CELL, V3};
use crate::params::GridParams;

/// Integer cell coordinates of a position, clamped into the grid.
#[inline(always)]
pub fn cell_coords<R: Scalar>(p: V3<R>, g: &GridParams<R>) -> [i32; 3] {
    let rel = (p - g.origin) * g.inv_cell_size;
    [
        clamp_axis(rel.x().floor_i32(), g.dims[0]),
        clamp_axis(rel.y().floor_i32(), g.dims[1]),
        clamp_axis(rel.z().floor_i32(), g.dims[2]),
    ]
}

#[inline(always)]
fn clamp_axis(c: i32, dim: u32) -> i32 {
    let hi = dim as i32 - 1;
    if c < 0 {
        0
    } else if c > hi {
        hi
    } else {
        c
    }
}

/// Linear key of in-range cell coordinates.
#[inline(always)]
pub fn cell_key(c: [i32; 3], dims: [u32; 3]) -> CellKey {
    (c[0] as u32) + dims[0] * ((c[1] as u32) + dims[1] * (c[2] as u32))
}

/// Key of the cell holding position `p`.
#[inline(always)]
pub fn hash_position<R: Scalar>(p: V3<R>, g: &GridParams<R>) -> CellKey {
    cell_key(cell_coords(p, g), g.dims)
}

/// What the cell-range pass writes for sorted slot `i`: the cell that starts
/// here, and the cell that ends here (the previous slot's, or this slot's
/// own if it is the last). Each cell is written by exactly one slot, so the
/// pass needs no atomics.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RangeMarks {
    pub starts: Option<CellKey>,
    pub ends_prev: Option<CellKey>,
    pub ends_last: Option<CellKey>,
}

/// Cell-range marks for slot `i` of the sorted key array.
#[inline(always)]
pub fn range_marks(i: usize, sorted_keys: &[CellKey]) -> RangeMarks {
    let mut m = RangeMarks {
        starts: None,
        ends_prev: None,
        ends_last: None,
    };
    let Some(&k) = sorted_keys.get(i) else {
        return m;
    };
    let prev = if i == 0 {
        None
    } else {
        sorted_keys.get(i - 1).copied()
    };
    if prev != Some(k) {
        m.starts = Some(k);
        m.ends_prev = prev;
    }
    if i + 1 == sorted_keys.len() {
        m.ends_last = Some(k);
    }
    m
}

/// Calls `f(j)` for every slot `j` in the 27 cells around the cell of `p`
/// (including slot `i` itself, which callers skip). Cells outside the grid
/// are skipped, never clamped, so no cell is visited twice.
#[inline(always)]
pub fn for_each_neighbour<R: Scalar, F: FnMut(usize)>(
    p: V3<R>,
    g: &GridParams<R>,
    cell_start: &[u32],
    cell_end: &[u32],
    mut f: F,
) {
    let c = cell_coords(p, g);
    let dims = [g.dims[0] as i32, g.dims[1] as i32, g.dims[2] as i32];
    for dz in -1..=1 {
        let z = c[2] + dz;
        if z < 0 || z >= dims[2] {
            continue;
        }
        for dy in -1..=1 {
            let y = c[1] + dy;
            if y < 0 || y >= dims[1] {
                continue;
            }
            for dx in -1..=1 {
                let x = c[0] + dx;
                if x < 0 || x >= dims[0] {
                    continue;
                }
                let key = cell_key([x, y, z], g.dims) as usize;
                let start = match cell_start.get(key) {
                    Some(&s) if s != EMPTY_CELL => s as usize,
                    _ => continue,
                };
                let end = match cell_end.get(key) {
                    Some(&e) => e as usize,
                    None => continue,
                };
                for j in start..end {
                    f(j);
                }
            }
        }
    }
}
