//! The CPU backend: the kernels' per-particle functions over particle indices,
//! in parallel with rayon. It contains no physics of its own.
//!
//! Results are bit-identical for any thread count: every particle sums its
//! own forces in a fixed neighbour order, the sort is by (key, slot), and
//! reductions run over fixed chunks in a fixed order.

use std::time::Instant;

use blaze_kernels::discharge::discharge_particle;
use blaze_kernels::forces::{
    candidate_contact, evaluates, gather_contacts, particle_contacts, particle_contacts_split,
    world_contacts, CandidateRows, ContactSum, MeshView, PairForce, PairInputs, StateView,
    WorldInputs, MAX_CANDIDATES,
};
use blaze_kernels::integrate::{acceleration, drift_compensated, kick_particle};
use blaze_kernels::params::{ContactParams, GridParams, ParticleType, Plane, Triangle};
use blaze_kernels::shape::ConvexShape;
use blaze_kernels::stats::{chunk_partial, StatsInputs, StatsPartial};
use blaze_kernels::{Scalar, Vector3, V3};
use rayon::prelude::*;

use super::{
    reduce_partials, step_stats, Backend, ParticleRow, PhaseTimes, StepStats, STATS_CHUNK,
};
use crate::error::{Error, Result};
use crate::engine::grid::Grid;
use crate::scene::mesh::MeshGrid;
use crate::engine::model::{Model, ModelFlags, NarrowPhase};
use crate::engine::state::{compensated_position, State};
use blaze_kernels::math::{to_f64x3, v3};

pub struct CpuBackend<R: Scalar> {
    types: Vec<ParticleType<R>>,
    shapes: Vec<ConvexShape<R>>,
    pairs: Vec<ContactParams<R>>,
    planes: Vec<Plane<R>>,
    wall_params: Vec<ContactParams<R>>,
    n_types: u32,
    gravity: V3<R>,
    drag: R,
    dt: R,
    dt_f64: f64,
    flags: ModelFlags,
    sort_interval: u32,
    state: State<R>,
    scratch: State<R>,
    grid: Grid<R>,
    sums: Vec<ContactSum<R>>,
    /// The dynamic narrow phase's split, run with rayon in place of device
    /// launches (see [`NarrowPhase::Dynamic`]); `None`: the flat pass.
    split: Option<Split<R>>,
    steps: u64,
    times: PhaseTimes,
    mesh: MeshGrid,
    triangles: Vec<Triangle<R>>,
    mesh_grid: GridParams<R>,
    discharge: Plane<R>,
    count_discharge: bool,
    remove: bool,
}

/// Whether the CPU runs the dynamic narrow phase's split for `model`. With
/// `auto`, for any scene with polyhedra: the split tests each pair once,
/// where the flat pass tests it from both sides, and on one core of this
/// machine it ran dense beds of 10^4 prisms and 16- and 32-face pebbles
/// 1.5x, 1.7x and 1.9x faster and loose falls, where few pairs are
/// tested, 5-10 % slower (bench/RESULTS.md).
pub fn splits(model: &Model) -> bool {
    model.flags.polyhedra
        && match model.narrow_phase {
            NarrowPhase::Flat => false,
            NarrowPhase::Dynamic | NarrowPhase::Split | NarrowPhase::Auto => true,
        }
}

/// The candidate rows and their forces, `MAX_CANDIDATES` per particle.
struct Split<R: Scalar> {
    cand: Vec<u32>,
    n_cand: Vec<u32>,
    pair_out: Vec<PairForce<R>>,
}

impl<R: Scalar> CpuBackend<R> {
    /// Loads the model and evaluates the forces of the initial state, so
    /// that the first step has `a_0`.
    pub fn new(model: &Model) -> Result<Self> {
        let n = model.n_particles();
        let conv = |p: &ContactParams<f64>| ContactParams {
            kn: R::lit(p.kn),
            eta: R::lit(p.eta),
            mu: R::lit(p.mu),
            gamma: R::lit(p.gamma),
        };
        let mesh = &model.mesh_grid;
        let (discharge, count_discharge, remove) = model.discharge_plane::<R>();
        let mut b = CpuBackend {
            types: model.types.iter().map(|t| t.to_kernel()).collect(),
            shapes: model.shapes.iter().map(|s| s.to_kernel()).collect(),
            pairs: model.pair_params.iter().map(conv).collect(),
            planes: model.walls.iter().map(|w| w.to_kernel()).collect(),
            wall_params: model.wall_params.iter().map(conv).collect(),
            n_types: model.types.len() as u32,
            gravity: v3::<R>(model.gravity),
            drag: R::lit(model.drag),
            dt: R::lit(model.dt),
            dt_f64: model.dt,
            flags: model.flags,
            sort_interval: model.sort_interval,
            state: State::from_model(model),
            scratch: State::default(),
            grid: Grid::new(model.domain, model.cell_size, n),
            sums: vec![ContactSum::ZERO; n],
            split: splits(model).then(|| Split {
                cand: vec![0; n * MAX_CANDIDATES],
                n_cand: vec![0; n],
                pair_out: vec![PairForce::NONE; n * MAX_CANDIDATES],
            }),
            steps: model.start_step,
            times: PhaseTimes::default(),
            mesh: mesh.clone(),
            triangles: mesh.triangles_as::<R>(),
            mesh_grid: mesh.grid_as::<R>(),
            discharge,
            count_discharge,
            remove,
        };
        b.rebuild_grid();
        b.forces();
        let (types, gravity) = (&b.types, b.gravity);
        (
            b.state.acc.par_iter_mut(),
            b.state.ptype.par_iter(),
            b.sums.par_iter(),
        )
            .into_par_iter()
            .for_each(|(a, &t, s)| {
                if let Some(ty) = types.get(t as usize) {
                    *a = acceleration(s.force, ty.inv_mass, gravity);
                }
            });
        b.times = PhaseTimes::default();
        Ok(b)
    }

    /// The grid the last force pass used (for tests of the broad phase).
    pub fn grid(&self) -> &Grid<R> {
        &self.grid
    }

    /// The state in its current (sorted) order.
    pub fn state(&self) -> &State<R> {
        &self.state
    }

    /// Per-slot contact sums of the last force evaluation.
    pub fn contact_sums(&self) -> &[ContactSum<R>] {
        &self.sums
    }

    fn rebuild_grid(&mut self) {
        let t = Instant::now();
        self.grid.sort(&self.state.pos);
        self.scratch.gather_from(&self.state, &self.grid.order);
        std::mem::swap(&mut self.state, &mut self.scratch);
        self.grid.build_ranges();
        self.times.sort += t.elapsed();
    }

    fn forces(&mut self) {
        match (self.flags.friction, self.flags.drag, self.flags.polyhedra) {
            (false, false, false) => self.forces_with::<false, false, false>(),
            (false, true, false) => self.forces_with::<false, true, false>(),
            (true, false, false) => self.forces_with::<true, false, false>(),
            (true, true, false) => self.forces_with::<true, true, false>(),
            (false, false, true) => self.forces_with::<false, false, true>(),
            (false, true, true) => self.forces_with::<false, true, true>(),
            (true, false, true) => self.forces_with::<true, false, true>(),
            (true, true, true) => self.forces_with::<true, true, true>(),
        }
    }

    fn forces_with<const FRICTION: bool, const DRAG: bool, const POLY: bool>(&mut self) {
        let s = &self.state;
        let view = StateView {
            pos: &s.pos,
            vel: &s.vel,
            acc: &s.acc,
            angvel: &s.angvel,
            ptype: &s.ptype,
            quat: &s.quat,
        };
        let t = Instant::now();
        let inp = PairInputs {
            cell_start: &self.grid.cell_start,
            cell_end: &self.grid.cell_end,
            grid: self.grid.params,
            types: &self.types,
            pairs: &self.pairs,
            shapes: &self.shapes,
            n_types: self.n_types,
            dt: self.dt,
        };
        match (&mut self.split, POLY) {
            (Some(sp), true) => {
                // Parents: spheres in place, polyhedron candidates to rows.
                (
                    self.sums.par_iter_mut(),
                    sp.cand.par_chunks_mut(MAX_CANDIDATES),
                    sp.n_cand.par_iter_mut(),
                )
                    .into_par_iter()
                    .enumerate()
                    .for_each(|(i, (out, cand, n))| {
                        (*out, *n) =
                            particle_contacts_split::<R, _, FRICTION>(i, &view, &inp, cand);
                    });
                // Children: the candidate pairs each particle evaluates.
                (
                    sp.pair_out.par_chunks_mut(MAX_CANDIDATES),
                    sp.cand.par_chunks(MAX_CANDIDATES),
                    sp.n_cand.par_iter(),
                )
                    .into_par_iter()
                    .enumerate()
                    .for_each(|(i, (out, cand, &n))| {
                        for (p, &j) in out.iter_mut().zip(cand).take(n as usize) {
                            if evaluates(i, j) {
                                *p =
                                    candidate_contact::<R, _, FRICTION>(i, j as usize, &view, &inp);
                            }
                        }
                    });
                // Gather, in the flat pass's order.
                let rows = CandidateRows {
                    cand: &sp.cand,
                    n_cand: &sp.n_cand,
                    pair_out: &sp.pair_out,
                };
                self.sums.par_iter_mut().enumerate().for_each(|(i, out)| {
                    *out = gather_contacts::<R, _, FRICTION>(i, *out, &rows, &view, &inp);
                });
            }
            _ => self.sums.par_iter_mut().enumerate().for_each(|(i, out)| {
                *out = particle_contacts::<R, _, FRICTION, POLY>(i, &view, &inp)
            }),
        }
        let t2 = Instant::now();
        self.times.contact += t2 - t;
        let winp = WorldInputs {
            state: view,
            types: &self.types,
            planes: &self.planes,
            wall_params: &self.wall_params,
            shapes: &self.shapes,
            mesh: MeshView {
                triangles: &self.triangles,
                grid: self.mesh_grid,
                cells: &self.mesh.cells,
                items: &self.mesh.items,
            },
            n_types: self.n_types,
            drag: self.drag,
            dt: self.dt,
        };
        if !self.planes.is_empty() || !self.triangles.is_empty() || DRAG {
            self.sums.par_iter_mut().enumerate().for_each(|(i, out)| {
                *out = world_contacts::<R, FRICTION, DRAG, POLY>(i, *out, &winp)
            });
        }
        self.times.world += t2.elapsed();
    }

    fn drift_all(&mut self) {
        let t = Instant::now();
        let dt = self.dt;
        let s = &mut self.state;
        (
            s.pos.par_iter_mut(),
            s.pos_carry.par_iter_mut(),
            s.vel.par_iter(),
            s.acc.par_iter(),
        )
            .into_par_iter()
            .for_each(|(x, c, &v, &a)| (*x, *c) = drift_compensated(*x, *c, v, a, dt));
        self.times.integrate += t.elapsed();
    }

    fn kick_all(&mut self) {
        let t = Instant::now();
        match (self.flags.rotation, self.flags.polyhedra) {
            (false, _) => self.kick_with::<false, true>(),
            (true, false) => self.kick_with::<true, true>(),
            (true, true) => self.kick_with::<true, false>(),
        }
        self.times.integrate += t.elapsed();
    }

    /// `ISOTROPIC`: spheres only, whose inertia needs no frame.
    fn kick_with<const ROTATION: bool, const ISOTROPIC: bool>(&mut self) {
        let (dt, gravity, types) = (self.dt, self.gravity, &self.types);
        let s = &mut self.state;
        (
            s.vel.par_iter_mut(),
            s.acc.par_iter_mut(),
            s.angvel.par_iter_mut(),
            s.quat.par_iter_mut(),
            s.ptype.par_iter(),
            self.sums.par_iter(),
        )
            .into_par_iter()
            .for_each(|(v, a, w, q, &t, sum)| {
                if let Some(ty) = types.get(t as usize) {
                    kick_particle::<R, ROTATION, ISOTROPIC>(
                        v, a, w, q, ty, sum.force, sum.torque, gravity, dt,
                    );
                }
            });
    }

    fn row(&self, slot: usize) -> ParticleRow {
        let s = &self.state;
        let q = blaze_kernels::Rotation::wxyz(s.quat[slot]);
        ParticleRow {
            id: s.id[slot],
            ptype: s.ptype[slot],
            pos: compensated_position(to_f64x3::<R>(s.pos[slot]), to_f64x3::<R>(s.pos_carry[slot])),
            vel: to_f64x3::<R>(s.vel[slot]),
            quat: [q[0].to_f64(), q[1].to_f64(), q[2].to_f64(), q[3].to_f64()],
            angvel: to_f64x3::<R>(s.angvel[slot]),
        }
    }

    /// Slot of the first particle with a non-finite position or velocity.
    fn first_non_finite(&self) -> Option<usize> {
        let s = &self.state;
        (0..s.len())
            .find(|&i| !(s.pos[i].is_finite() && s.vel[i].is_finite() && s.angvel[i].is_finite()))
    }
}

impl<R: Scalar> Backend for CpuBackend<R> {
    fn describe(&self) -> String {
        format!(
            "cpu ({} threads, {}{})",
            rayon::current_num_threads(),
            R::NAME,
            if self.split.is_some() {
                ", dynamic narrow phase's split"
            } else {
                ""
            }
        )
    }

    fn n_particles(&self) -> usize {
        self.state.len()
    }

    fn steps_done(&self) -> u64 {
        self.steps
    }

    fn step(&mut self) -> Result<()> {
        self.drift_all();
        if self.remove {
            let (plane, grid) = (self.discharge, self.grid.params);
            let s = &mut self.state;
            (
                s.pos.par_iter_mut(),
                s.vel.par_iter_mut(),
                s.acc.par_iter_mut(),
                s.angvel.par_iter_mut(),
                s.ptype.par_iter_mut(),
            )
                .into_par_iter()
                .enumerate()
                .for_each(|(i, (x, v, a, w, t))| {
                    discharge_particle(i, x, v, a, w, t, &plane, &grid)
                });
        }
        if self.mesh.open_gates((self.steps + 1) as f64 * self.dt_f64) {
            self.triangles = self.mesh.triangles_as::<R>();
        }
        if self.steps % self.sort_interval as u64 == 0 {
            self.rebuild_grid();
        }
        self.forces();
        self.kick_all();
        self.steps += 1;
        Ok(())
    }

    fn stats(&mut self) -> Result<StepStats> {
        let s = &self.state;
        let n = s.len();
        let inp = StatsInputs {
            pos: &s.pos,
            vel: &s.vel,
            quat: &s.quat,
            angvel: &s.angvel,
            ptype: &s.ptype,
            sums: &self.sums,
            types: &self.types,
            gravity: self.gravity,
            discharge: self.discharge,
            count_discharge: self.count_discharge,
        };
        let partials: Vec<StatsPartial> = (0..n.div_ceil(STATS_CHUNK))
            .into_par_iter()
            .map(|c| chunk_partial(c * STATS_CHUNK, ((c + 1) * STATS_CHUNK).min(n), &inp))
            .collect();
        let total = reduce_partials(&partials);
        if total.non_finite > 0 {
            let reason = match self.first_non_finite() {
                Some(slot) => format!(
                    "particle {} has a non-finite state (position {:?}, velocity {:?})",
                    self.state.id[slot],
                    to_f64x3::<R>(self.state.pos[slot]),
                    to_f64x3::<R>(self.state.vel[slot])
                ),
                None => "a particle has a non-finite state".to_string(),
            };
            return Err(Error::Simulation {
                step: self.steps,
                reason,
            });
        }
        Ok(step_stats(&total, n, self.steps, self.dt_f64))
    }

    fn snapshot(&mut self) -> Result<Vec<ParticleRow>> {
        let mut rows: Vec<ParticleRow> = (0..self.state.len()).map(|i| self.row(i)).collect();
        rows.sort_unstable_by_key(|r| r.id);
        Ok(rows)
    }

    fn trace(&mut self, ids: &[u32]) -> Result<Vec<ParticleRow>> {
        let mut slots = vec![usize::MAX; ids.len()];
        for (slot, id) in self.state.id.iter().enumerate() {
            if let Some(k) = ids.iter().position(|x| x == id) {
                slots[k] = slot;
            }
        }
        slots
            .iter()
            .zip(ids)
            .map(|(&s, &id)| {
                if s == usize::MAX {
                    Err(Error::Simulation {
                        step: self.steps,
                        reason: format!("traced particle {id} does not exist"),
                    })
                } else {
                    Ok(self.row(s))
                }
            })
            .collect()
    }

    fn row_at_slot(&mut self, slot: u64) -> Result<ParticleRow> {
        if (slot as usize) < self.state.len() {
            Ok(self.row(slot as usize))
        } else {
            Err(Error::Simulation {
                step: self.steps,
                reason: format!("no particle in slot {slot}"),
            })
        }
    }

    fn phase_times(&self) -> PhaseTimes {
        self.times
    }

    fn reset_phase_times(&mut self) {
        self.times = PhaseTimes::default();
    }
}
