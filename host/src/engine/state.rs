//! Structure-of-arrays particle state. Arrays stay in grid-sorted order
//! between sorts; `id` maps a slot back to the particle's scene index.

use blaze_kernels::math::{to_f64x3, v3};
use blaze_kernels::{Rotation, Scalar, Vector3, Q, V3};
use rayon::prelude::*;

use crate::engine::model::Model;

#[derive(Clone, Debug, Default)]
pub struct State<R: Scalar> {
    pub pos: Vec<V3<R>>,
    /// What the rounding of `pos` has dropped (under half an ulp): the
    /// position is `pos + pos_carry`, advanced by
    /// [`blaze_kernels::integrate::drift_compensated`]. Contacts see `pos`.
    pub pos_carry: Vec<V3<R>>,
    pub vel: Vec<V3<R>>,
    /// Acceleration of the last force evaluation (Verlet's `a_(k-1)`).
    pub acc: Vec<V3<R>>,
    pub quat: Vec<Q<R>>,
    pub angvel: Vec<V3<R>>,
    pub ptype: Vec<u32>,
    pub id: Vec<u32>,
}

/// The part of `a` that [`v3`] rounds away, as the carry of a compensated
/// position (zero in f64). A position written as `pos + carry` (rows,
/// `final.csv`) splits back into the same pair: TwoSum's `pos` is the
/// rounded sum of the two.
pub fn carry_of<R: Scalar>(a: [f64; 3]) -> V3<R> {
    let x = v3::<R>(a);
    let x64 = to_f64x3::<R>(x);
    v3::<R>([a[0] - x64[0], a[1] - x64[1], a[2] - x64[2]])
}

/// The position a compensated pair `pos`, `carry` stands for, in f64.
pub fn compensated_position(pos: [f64; 3], carry: [f64; 3]) -> [f64; 3] {
    [pos[0] + carry[0], pos[1] + carry[1], pos[2] + carry[2]]
}

impl<R: Scalar> State<R> {
    pub fn from_model(model: &Model) -> Self {
        let p = &model.particles;
        State {
            pos: p.iter().map(|p| v3::<R>(p.pos)).collect(),
            pos_carry: p.iter().map(|p| carry_of::<R>(p.pos)).collect(),
            vel: p.iter().map(|p| v3::<R>(p.vel)).collect(),
            acc: vec![V3::<R>::ZERO; p.len()],
            quat: p
                .iter()
                .map(|p| {
                    let q = p.orientation;
                    Q::<R>::from_wxyz(R::lit(q[0]), R::lit(q[1]), R::lit(q[2]), R::lit(q[3]))
                })
                .collect(),
            angvel: p.iter().map(|p| v3::<R>(p.angvel)).collect(),
            ptype: p.iter().map(|p| p.ptype).collect(),
            id: (0..p.len() as u32).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.pos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// `self[i] = src[order[i]]` for every array (the paper's
    /// SortParticleDynamics).
    pub fn gather_from(&mut self, src: &State<R>, order: &[u32]) {
        fn g<T: Copy + Send + Sync>(dst: &mut [T], src: &[T], order: &[u32]) {
            dst.par_iter_mut()
                .zip(order.par_iter())
                .for_each(|(d, &o)| {
                    if let Some(s) = src.get(o as usize) {
                        *d = *s;
                    }
                });
        }
        self.resize_like(src);
        g(&mut self.pos, &src.pos, order);
        g(&mut self.pos_carry, &src.pos_carry, order);
        g(&mut self.vel, &src.vel, order);
        g(&mut self.acc, &src.acc, order);
        g(&mut self.quat, &src.quat, order);
        g(&mut self.angvel, &src.angvel, order);
        g(&mut self.ptype, &src.ptype, order);
        g(&mut self.id, &src.id, order);
    }

    fn resize_like(&mut self, src: &State<R>) {
        let n = src.len();
        self.pos.resize(n, V3::<R>::ZERO);
        self.pos_carry.resize(n, V3::<R>::ZERO);
        self.vel.resize(n, V3::<R>::ZERO);
        self.acc.resize(n, V3::<R>::ZERO);
        self.quat.resize(n, Q::<R>::IDENTITY);
        self.angvel.resize(n, V3::<R>::ZERO);
        self.ptype.resize(n, 0);
        self.id.resize(n, 0);
    }
}
