//! Discharge: particles that fall below a plane (a hopper's outlet) are
//! counted, and where the scene says so removed. A removed particle keeps
//! its slot but gets the [`REMOVED`] bit in its type id: every pass that
//! looks its type up skips it, and the statistics count it with its mass.
//! It is parked at rest in the domain's lowest layer of cells, two cells
//! below the discharge plane, which no active particle searches, spread
//! over that layer by slot so that no cell crowds (a crowded cell costs the
//! GPU's per-cell sort quadratic time). Its potential energy is kept at the
//! park, lower than where it left: the energy guard's bound stays valid,
//! only looser.

use crate::math::{Scalar, TypeId, Vector3, V3};
use crate::params::{GridParams, Plane};

/// Set in a removed particle's type id.
pub const REMOVED: TypeId = 1 << 31;

/// Is `p` below the discharge plane (behind its normal)?
#[inline(always)]
pub fn below<R: Scalar>(p: V3<R>, plane: &Plane<R>) -> bool {
    (p - plane.point).dot(plane.normal) < R::ZERO
}

/// Where the particle in `slot` is parked: the centre of a cell of the
/// grid's lowest layer.
#[inline(always)]
pub fn park_position<R: Scalar>(slot: usize, grid: &GridParams<R>) -> V3<R> {
    let nx = grid.dims[0].max(1) as usize;
    let ny = grid.dims[1].max(1) as usize;
    let ix = slot % nx;
    let iy = (slot / nx) % ny;
    let c = |i: usize| R::lit(i as f64 + 0.5) * grid.cell_size;
    grid.origin + V3::<R>::new(c(ix), c(iy), R::HALF * grid.cell_size)
}

/// Removes the particle in `slot` to its park if it is below the plane.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "one particle's state arrays, each passed by itself as the GPU entry reads them"
)]
pub fn discharge_particle<R: Scalar>(
    slot: usize,
    pos: &mut V3<R>,
    vel: &mut V3<R>,
    acc: &mut V3<R>,
    angvel: &mut V3<R>,
    ptype: &mut TypeId,
    plane: &Plane<R>,
    grid: &GridParams<R>,
) {
    if *ptype & REMOVED == 0 && below(*pos, plane) {
        *ptype |= REMOVED;
        *pos = park_position(slot, grid);
        *vel = V3::<R>::ZERO;
        *acc = V3::<R>::ZERO;
        *angvel = V3::<R>::ZERO;
    }
}
