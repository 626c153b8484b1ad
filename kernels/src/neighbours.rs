//! The neighbour list with a skin (Verlet's list): the slots each
//! particle's contact pass visits between grid rebuilds.
//!
//! At a rebuild the grid is sorted as always, the positions are kept as
//! the *build positions*, and each particle's row lists, in the order the
//! 27-cell scan meets them, the slots whose bounding spheres come within
//! `skin` of its own. Until the next rebuild the contact pass visits the
//! row instead of the 27 cells. A pair missing from the rows was at least
//! `R1 + R2 + skin` apart at the build; while no particle has moved
//! `REBUILD_FRACTION * skin` from its build position, it is still at least
//! `R1 + R2 + (1 - 2 REBUILD_FRACTION) skin` apart, so not in contact:
//! no contact is missed, and the contacts a row yields come in the scan's
//! order, so the forces are those of the scan bit for bit. The bounding
//! sphere is centred on the particle's position, so a polyhedron's
//! rotation moves no bound.
//!
//! A row holds at most the list's width; a particle with more neighbours
//! is marked [`ROW_OVERFLOW`] and scans the 27 cells around its build
//! position in the grid of the last rebuild, whose cells are at least
//! `2 R_max + skin` wide: every partner it can touch was within that reach
//! of it at the build, so in a neighbouring cell then.

use crate::forces::PairInputs;
use crate::grid::for_each_neighbour;
use crate::math::{Scalar, Vector3, V3};
use crate::params::ParticleType;

/// A particle's rebuild bound, as a fraction of the skin: below one half,
/// so that the two positions' rounding (a few units in the last place of
/// the coordinates) cannot close the gap the skin leaves.
pub const REBUILD_FRACTION: f64 = 0.45;

/// Slots per row. A dense bed of equal spheres with a skin of half a
/// radius has about 10 within reach; a row that overflows costs its
/// particle the 27-cell scan, never a contact.
pub const ROW_WIDTH: u32 = 32;

/// The count of a row whose neighbours did not fit.
pub const ROW_OVERFLOW: u32 = u32::MAX;

/// The rows of every particle, `width` slots each, and the positions they
/// were built at. Empty (the default of a pass without a list): every
/// particle scans the 27 cells around its current position.
#[derive(Clone, Copy)]
pub struct NeighbourView<'a, R: Scalar> {
    pub slots: &'a [u32],
    /// Per particle: how many of its row are in use, or [`ROW_OVERFLOW`].
    pub counts: &'a [u32],
    /// Per particle: its position at the last rebuild.
    pub built: &'a [V3<R>],
    pub width: u32,
}

impl<'a, R: Scalar> NeighbourView<'a, R> {
    /// No list: the 27 cells, every step.
    pub const NONE: Self = NeighbourView {
        slots: &[],
        counts: &[],
        built: &[],
        width: 0,
    };

    /// Particle `i`'s row, or `None` where it has none (no list, or an
    /// overflowing row).
    #[inline(always)]
    fn row(&self, i: usize) -> Option<&'a [u32]> {
        let n = *self.counts.get(i)?;
        if n == ROW_OVERFLOW {
            return None;
        }
        let start = i * self.width as usize;
        self.slots.get(start..start + n as usize)
    }
}

/// Calls `f(slot)` for each candidate partner of particle `i` at `pos`:
/// its row where it has one, otherwise the 27 cells around its build
/// position (or `pos`, without a list). Slot `i` itself may come; callers
/// skip it.
#[inline(always)]
pub fn for_each_candidate<R: Scalar, F: FnMut(usize)>(
    i: usize,
    pos: V3<R>,
    inp: &PairInputs<'_, R>,
    mut f: F,
) {
    let list = &inp.neighbours;
    match list.row(i) {
        Some(row) => row.iter().for_each(|&s| f(s as usize)),
        None => {
            let at = list.built.get(i).copied().unwrap_or(pos);
            for_each_neighbour(at, &inp.grid, inp.cell_start, inp.cell_end, f);
        }
    }
}

/// Writes particle `i`'s row from the grid just built at `built`: the slots
/// `j != i` in the 27 cells whose bounding spheres come within `skin` of
/// `i`'s, in the scan's order. Returns the count, or [`ROW_OVERFLOW`] when
/// they do not fit in `row`. A removed particle (no type) gets an empty
/// row, and none lists it.
#[inline(always)]
pub fn build_row<R: Scalar>(
    i: usize,
    built: &[V3<R>],
    ptype: &[u32],
    inp: &PairInputs<'_, R>,
    skin: R,
    row: &mut [u32],
) -> u32 {
    let radius = |k: usize| -> Option<R> {
        let t: &ParticleType<R> = inp.types.get(*ptype.get(k)? as usize)?;
        Some(t.radius)
    };
    let (Some(&p), Some(r)) = (built.get(i), radius(i)) else {
        return 0;
    };
    let mut n = 0usize;
    let mut overflow = false;
    for_each_neighbour(p, &inp.grid, inp.cell_start, inp.cell_end, |j| {
        if j == i || overflow {
            return;
        }
        let (Some(&q), Some(r2)) = (built.get(j), radius(j)) else {
            return;
        };
        let reach = r + r2 + skin;
        if !((q - p).length_squared() < reach * reach) {
            return;
        }
        match row.get_mut(n) {
            Some(s) => {
                *s = j as u32;
                n += 1;
            }
            None => overflow = true,
        }
    });
    if overflow {
        ROW_OVERFLOW
    } else {
        n as u32
    }
}

/// Whether particle `i` has moved beyond the rebuild bound (given as its
/// square) since the rows were built. A removed particle (no type) is in
/// no row and moves no bound.
#[inline(always)]
pub fn moved_beyond<R: Scalar>(
    i: usize,
    pos: &[V3<R>],
    built: &[V3<R>],
    ptype: &[u32],
    types: &[ParticleType<R>],
    bound2: R,
) -> bool {
    let live = ptype
        .get(i)
        .is_some_and(|&t| types.get(t as usize).is_some());
    match (live, pos.get(i), built.get(i)) {
        // NaN moves beyond any bound; the guards then name the particle.
        (true, Some(&p), Some(&b)) => !((p - b).length_squared() <= bound2),
        _ => false,
    }
}
