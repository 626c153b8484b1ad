//! The sorted hash grid on the host: cell keys, the sort permutation, and the
//! cell start/end tables (Algorithm 1, steps 1-3). The per-particle work is
//! the kernels' [`blaze_kernels::grid`] functions.

use blaze_kernels::grid::{hash_position, range_marks};
use blaze_kernels::math::EMPTY_CELL;
use blaze_kernels::params::GridParams;
use blaze_kernels::{CellKey, Scalar, V3};
use rayon::prelude::*;

use blaze_kernels::math::v3;

/// Cap on the number of cells: tables cost 8-12 bytes a cell and the GPU
/// scans them every rebuild, and a domain much
/// larger than the particle cloud would otherwise allocate far more cells
/// than particles. Past the cap the cell size grows, which keeps every
/// contact (cells only get larger) and costs time.
pub(crate) fn cell_cap(n: usize) -> u64 {
    ((8 * n) as u64).max(1 << 16).min(u32::MAX as u64 - 1)
}

#[derive(Clone, Debug)]
pub struct Grid<R: Scalar> {
    pub params: GridParams<R>,
    /// Cell key of each slot, in sorted order after [`Grid::sort`].
    pub keys: Vec<CellKey>,
    /// Sort permutation: sorted slot `i` held unsorted slot `order[i]`.
    pub order: Vec<u32>,
    pub cell_start: Vec<u32>,
    pub cell_end: Vec<u32>,
    pairs: Vec<(CellKey, u32)>,
}

impl<R: Scalar> Grid<R> {
    /// A grid over `domain` with cells at least `cell_size` wide.
    pub fn new(domain: ([f64; 3], [f64; 3]), cell_size: f64, n: usize) -> Self {
        let (lo, hi) = domain;
        let mut cell = cell_size;
        let dims_for = |c: f64| -> [u64; 3] {
            [0, 1, 2].map(|k| (((hi[k] - lo[k]) / c).ceil() as u64).max(1))
        };
        // Saturating: a product past u64 must read as too many cells, not
        // wrap to few.
        let cells = |d: &[u64; 3]| d.iter().fold(1u64, |a, &b| a.saturating_mul(b));
        let mut dims = dims_for(cell);
        let cap = cell_cap(n);
        while cells(&dims) > cap {
            let ratio = (cells(&dims) as f64 / cap as f64).cbrt();
            cell *= ratio.max(1.01);
            dims = dims_for(cell);
        }
        let ncells = cells(&dims) as usize;
        Grid {
            params: GridParams {
                origin: v3::<R>(lo),
                cell_size: R::lit(cell),
                inv_cell_size: R::lit(1.0 / cell),
                dims: dims.map(|d| d as u32),
                _pad: 0,
            },
            keys: Vec::with_capacity(n),
            order: Vec::with_capacity(n),
            cell_start: vec![EMPTY_CELL; ncells],
            cell_end: vec![0; ncells],
            pairs: Vec::with_capacity(n),
        }
    }

    pub fn n_cells(&self) -> usize {
        self.cell_start.len()
    }

    /// Hashes `pos` and sorts by (key, slot), which is deterministic however
    /// many threads sort. Afterwards `order` is the permutation and `keys`
    /// the sorted keys; the caller gathers the state.
    pub fn sort(&mut self, pos: &[V3<R>]) {
        self.hash(pos);
        self.pairs.par_sort_unstable();
        self.order.clear();
        self.order
            .par_extend(self.pairs.par_iter().map(|&(_, i)| i));
    }

    /// The (key, slot) pair of each position, in slot order.
    fn hash(&mut self, pos: &[V3<R>]) {
        let g = self.params;
        self.pairs.clear();
        self.pairs.par_extend(
            pos.par_iter()
                .enumerate()
                .map(|(i, &p)| (hash_position(p, &g), i as u32)),
        );
    }

    /// Takes `pos` as already in the grid's order (a checkpoint's build
    /// positions, as the last sort left them): the keys without a sort,
    /// and the identity for `order`. False if they are not in order.
    fn index_sorted(&mut self, pos: &[V3<R>]) -> bool {
        self.hash(pos);
        self.order.clear();
        self.order.extend(0..pos.len() as u32);
        self.pairs.windows(2).all(|w| w[0].0 <= w[1].0)
    }

    /// The cell tables as they were at a checkpoint's build positions, one
    /// per slot of a run of `n` (no sort: the slots are in their order);
    /// the error says what does not fit.
    pub fn restore_cells(&mut self, built: &[V3<R>], n: usize) -> Result<(), String> {
        if built.len() != n {
            return Err(format!(
                "the checkpoint holds build positions for {} particles; this run keeps a \
                 neighbour list for {n}",
                built.len()
            ));
        }
        if !self.index_sorted(built) {
            return Err("the checkpoint's build positions are not in the grid's order".into());
        }
        self.build_ranges();
        Ok(())
    }

    /// Rebuilds the cell tables from the sorted keys. Only the cells the last
    /// build touched are cleared, so the cost is O(N), not O(cells).
    pub fn build_ranges(&mut self) {
        for &k in &self.keys {
            if let Some(s) = self.cell_start.get_mut(k as usize) {
                *s = EMPTY_CELL;
            }
        }
        self.keys.clear();
        self.keys.extend(self.pairs.iter().map(|&(k, _)| k));
        for i in 0..self.keys.len() {
            let m = range_marks(i, &self.keys);
            if let Some(k) = m.starts {
                if let Some(s) = self.cell_start.get_mut(k as usize) {
                    *s = i as u32;
                }
            }
            if let Some(k) = m.ends_prev {
                if let Some(e) = self.cell_end.get_mut(k as usize) {
                    *e = i as u32;
                }
            }
            if let Some(k) = m.ends_last {
                if let Some(e) = self.cell_end.get_mut(k as usize) {
                    *e = self.keys.len() as u32;
                }
            }
        }
    }
}
