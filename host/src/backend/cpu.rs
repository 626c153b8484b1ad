//! The CPU backend: the kernels' per-particle functions over particle indices,
//! in parallel with rayon. It contains no physics of its own.
//!
//! Results are bit-identical for any thread count: every particle sums its
//! own forces in a fixed neighbour order, the sort is by (key, slot), and
//! reductions run over fixed chunks in a fixed order.

use std::time::Instant;

use blaze_kernels::contact_model::ContactHistory;
use blaze_kernels::discharge::discharge_particle;
use blaze_kernels::forces::{
    candidate_contact, evaluates, gather_contacts, particle_contacts, particle_contacts_split,
    world_contacts, CandidateRows, ContactSum, MeshView, PairForce, PairInputs, StateView,
    WorldInputs, MAX_CANDIDATES,
};
use blaze_kernels::frame::{slot_bytes, write_bytes, PARTICLE_BYTES};
use blaze_kernels::history::{NoMemory, Row};
use blaze_kernels::integrate::{acceleration, drift_compensated, kick_particle};
use blaze_kernels::neighbours::{build_row, moved_beyond, NeighbourView, ROW_WIDTH};
use blaze_kernels::registry::Flags;
use blaze_kernels::stats::{chunk_partial, StatsInputs, StatsPartial};
use blaze_kernels::{with_flags, Scalar, Vector3, V3};
use rayon::prelude::*;

use super::tables::Tables;
use super::{
    reduce_partials, step_stats, store_records, store_rows, Backend, ParticleRow, PhaseTimes,
    StepStats, STATS_CHUNK,
};
use crate::engine::checkpoint::{Capture, Checkpoint};
use crate::engine::grid::Grid;
use crate::engine::model::ContactRecord;
use crate::engine::model::{Model, NarrowPhase, Rebuild};
use crate::engine::state::{compensated_position, State};
use crate::error::{Error, Result};
use crate::scene::mesh::MeshGrid;
use blaze_kernels::math::to_f64x3;

pub struct CpuBackend<R: Scalar> {
    tables: Tables<R>,
    dt_f64: f64,
    sort_interval: u32,
    state: State<R>,
    scratch: State<R>,
    grid: Grid<R>,
    sums: Vec<ContactSum<R>>,
    /// The dynamic narrow phase's split, run with rayon in place of device
    /// launches (see [`NarrowPhase::Dynamic`]); `None`: the flat pass.
    split: Option<Split<R>>,
    /// The contact store, for scenes with tangential history.
    store: Option<Store<R>>,
    /// The neighbour list, for scenes with a skin.
    lists: Option<Lists<R>>,
    steps: u64,
    times: PhaseTimes,
    /// The mesh walls' gates, which open between steps.
    mesh: MeshGrid,
    /// The live view's frame started and not yet taken.
    frame: Option<(StepStats, Vec<u8>)>,
    /// The buffer the last frame was taken into, which the next is built
    /// in (its pages already mapped).
    frame_spare: Vec<u8>,
}

/// Whether the CPU runs the dynamic narrow phase's split for `model`. With
/// `auto`, for any scene with polyhedra: the split tests each pair once,
/// where the flat pass tests it from both sides, and on one core of this
/// machine it ran dense beds of 10^4 prisms and 16- and 32-face pebbles
/// 1.5x, 1.7x and 1.9x faster and loose falls, where few pairs are
/// tested, 5-10 % slower (bench/RESULTS.md).
pub fn splits(model: &Model) -> bool {
    model.flags.polyhedra
        && !model.flags.history
        && match model.narrow_phase {
            NarrowPhase::Flat => false,
            NarrowPhase::Dynamic | NarrowPhase::Split | NarrowPhase::Auto => true,
        }
}

/// The contact store: `slots` records per particle, last step's rows
/// (`old`) and this step's (`new`), swapped after each force evaluation.
#[derive(Default)]
struct Store<R: Scalar> {
    old: Vec<ContactHistory<R>>,
    new: Vec<ContactHistory<R>>,
    slots: usize,
    /// The grid was re-sorted since `old` was written: particle `i`'s old
    /// row is that of slot `order[i]`.
    remap: bool,
    /// Springs grow in this evaluation (not in the initial one).
    advance: bool,
}

impl<R: Scalar> Store<R> {
    /// The store of `model`'s first state (its `initial_contacts`), rows
    /// in scene order: the state's order before the first sort.
    fn new(model: &Model, n: usize, slots: usize) -> Self {
        Store {
            old: store_rows(&model.initial_contacts, n, slots),
            new: vec![ContactHistory::ZERO; n * slots],
            slots,
            remap: false,
            advance: false,
        }
    }

    /// Calls `f(i, sum, row)` for each particle `i` in parallel, with its
    /// sum and its row: the old one (read at the slot it came from, after
    /// a re-sort) and the new one. The `world` pass goes on after the
    /// particle contacts' records already in the row
    /// ([`ContactSum::records`]), and closes it.
    fn each_row(
        &mut self,
        order: &[u32],
        sums: &mut [ContactSum<R>],
        world: bool,
        f: impl Fn(usize, &mut ContactSum<R>, &mut Row<'_, R>) + Sync,
    ) {
        let (old, remap, advance, slots) = (&self.old, self.remap, self.advance, self.slots);
        (sums.par_iter_mut(), self.new.par_chunks_mut(slots))
            .into_par_iter()
            .enumerate()
            .for_each(|(i, (out, new))| {
                let from = if remap { order[i] as usize } else { i };
                let mut row = Row {
                    old: old.get(from * slots..(from + 1) * slots).unwrap_or(&[]),
                    new,
                    n: if world { out.records() } else { 0 },
                    advance,
                };
                f(i, out, &mut row);
                if world {
                    row.close();
                }
            });
    }
}

/// The neighbour list ([`blaze_kernels::neighbours`]): `ROW_WIDTH` slots
/// per particle, their counts, and the positions they were built at.
struct Lists<R: Scalar> {
    slots: Vec<u32>,
    counts: Vec<u32>,
    built: Vec<V3<R>>,
    skin: R,
    /// The square of the displacement that calls for a rebuild.
    bound2: R,
    rule: Rebuild,
}

impl<R: Scalar> Lists<R> {
    fn new(model: &Model, n: usize) -> Self {
        Lists {
            slots: vec![0; n * ROW_WIDTH as usize],
            counts: vec![0; n],
            built: Vec::with_capacity(n),
            skin: R::lit(model.neighbours.skin),
            bound2: R::lit(model.neighbours.rebuild_bound2()),
            rule: model.neighbours.rebuild,
        }
    }

    fn view(&self) -> NeighbourView<'_, R> {
        NeighbourView {
            slots: &self.slots,
            counts: &self.counts,
            built: &self.built,
            width: ROW_WIDTH,
        }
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
    /// that the first step has `a_0`; or, for a model resumed from a
    /// checkpoint, loads that as it is (see [`Self::restore`]).
    pub fn new(model: &Model) -> Result<Self> {
        let n = model.n_particles();
        let b = CpuBackend {
            tables: Tables::new(model),
            dt_f64: model.dt,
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
            store: model
                .flags
                .history
                .then(|| Store::new(model, n, model.contact_slots as usize)),
            lists: model.lists().then(|| Lists::new(model, n)),
            steps: model.start_step,
            times: PhaseTimes::default(),
            frame: None,
            frame_spare: Vec::new(),
            mesh: model.mesh_grid.clone(),
        };
        match &model.checkpoint {
            Some(ck) => b.restore(ck),
            None => Ok(b.start()),
        }
    }

    /// The initial grid and forces, and `a_0` from them.
    fn start(mut self) -> Self {
        let b = &mut self;
        b.rebuild_grid();
        b.forces(false);
        let (types, gravity) = (&b.tables.types, b.tables.gravity);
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
        self
    }

    /// The backend as the checkpoint left it: its state in its slot order,
    /// its sums and its store. No forces are evaluated and no grid is
    /// built: the checkpoint's step is one after which the grid is rebuilt,
    /// so the first step sorts, as the unbroken run's did.
    fn restore(mut self, ck: &Checkpoint) -> Result<Self> {
        let width = std::mem::size_of::<R>() as u32;
        let slots = self.store.as_ref().map_or(0, |st| st.slots as u32);
        if ck.width != width || ck.particles.len() != self.state.len() || ck.slots != slots {
            return Err(Error::Backend(format!(
                "the checkpoint holds {} particles in f{} with {} store slots; this run has {} in {} with {slots}",
                ck.particles.len(),
                ck.width * 8,
                ck.slots,
                self.state.len(),
                R::NAME
            )));
        }
        self.state = ck.state();
        self.sums = ck.sums();
        self.tables.gravity = blaze_kernels::math::v3::<R>(ck.gravity);
        if let Some(st) = &mut self.store {
            st.old = ck.store_rows();
            st.remap = false;
        }
        if let Some(l) = &mut self.lists {
            l.built = ck.built_positions::<R>();
            self.grid
                .restore_cells(&l.built, self.state.len())
                .map_err(Error::Backend)?;
            self.build_rows();
        }
        Ok(self)
    }

    /// The grid the last force pass used (for tests of the broad phase).
    pub fn grid(&self) -> &Grid<R> {
        &self.grid
    }

    /// The state in its current (sorted) order.
    pub fn state(&self) -> &State<R> {
        &self.state
    }

    /// Per slot, how many of its neighbour row are in use, or
    /// `ROW_OVERFLOW` (empty without a list).
    pub fn neighbour_counts(&self) -> &[u32] {
        self.lists.as_ref().map_or(&[], |l| &l.counts)
    }

    /// Per-slot contact sums of the last force evaluation.
    pub fn contact_sums(&self) -> &[ContactSum<R>] {
        &self.sums
    }

    fn rebuild_grid(&mut self) {
        let t = Instant::now();
        if let Some(st) = &mut self.store {
            st.remap = true;
        }
        self.grid.sort(&self.state.pos);
        self.scratch.gather_from(&self.state, &self.grid.order);
        std::mem::swap(&mut self.state, &mut self.scratch);
        self.grid.build_ranges();
        if let Some(l) = &mut self.lists {
            l.built.clone_from(&self.state.pos);
        }
        self.build_rows();
        self.times.sort += t.elapsed();
        self.times.rebuilds += 1;
    }

    /// Each particle's row, from the grid just built at the build
    /// positions.
    fn build_rows(&mut self) {
        let Some(mut l) = self.lists.take() else {
            return;
        };
        let inp = self.pair_inputs();
        let (built, ptype, skin) = (&l.built, &self.state.ptype, l.skin);
        (
            l.slots.par_chunks_mut(ROW_WIDTH as usize),
            l.counts.par_iter_mut(),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(i, (row, n))| *n = build_row(i, built, ptype, &inp, skin, row));
        self.lists = Some(l);
    }

    /// Whether this step rebuilds the grid (and the rows): every
    /// `sort_interval` steps, or with a neighbour list under its
    /// displacement rule, once a particle has moved beyond the bound.
    fn rebuild_due(&mut self) -> bool {
        let every = self.steps % self.sort_interval as u64 == 0;
        let Some(l) = &self.lists else {
            return every;
        };
        if l.rule == Rebuild::Interval {
            return every;
        }
        let t = Instant::now();
        let (s, types) = (&self.state, &self.tables.types);
        let due = (0..s.len())
            .into_par_iter()
            .any(|i| moved_beyond(i, &s.pos, &l.built, &s.ptype, types, l.bound2));
        self.times.sort += t.elapsed();
        due
    }

    /// One force evaluation; `advance`: springs grow (every step's, not
    /// the initial one, as LAMMPS' setup).
    fn forces(&mut self, advance: bool) {
        if let Some(st) = &mut self.store {
            st.advance = advance;
        }
        // As `Kernel::of` on the GPU: a pass with polyhedra keeps the
        // window and reads the onset from `window_dt`.
        let window = !self.tables.flags.contains(Flags::AT_STEP);
        with_flags!(self.tables.flags; FRICTION, DRAG, POLY => if POLY || window {
            self.forces_with::<FRICTION, DRAG, POLY, true>()
        } else {
            self.forces_with::<FRICTION, DRAG, false, false>()
        });
        if let Some(st) = &mut self.store {
            std::mem::swap(&mut st.old, &mut st.new);
            st.remap = false;
        }
    }

    fn view(&self) -> StateView<'_, R> {
        let s = &self.state;
        StateView {
            pos: &s.pos,
            vel: &s.vel,
            acc: &s.acc,
            angvel: &s.angvel,
            ptype: &s.ptype,
            quat: &s.quat,
            id: &s.id,
        }
    }

    fn pair_inputs(&self) -> PairInputs<'_, R> {
        let t = &self.tables;
        PairInputs {
            cell_start: &self.grid.cell_start,
            cell_end: &self.grid.cell_end,
            grid: self.grid.params,
            types: &t.types,
            pairs: &t.pairs,
            shapes: &t.shapes,
            n_types: t.n_types(),
            dt: t.dt,
            window_dt: t.window_dt,
            neighbours: self.lists.as_ref().map_or(NeighbourView::NONE, Lists::view),
        }
    }

    fn world_inputs(&self) -> WorldInputs<'_, R> {
        let t = &self.tables;
        WorldInputs {
            state: self.view(),
            types: &t.types,
            planes: &t.planes,
            wall_params: &t.wall_params,
            shapes: &t.shapes,
            mesh: MeshView {
                triangles: &t.triangles,
                grid: t.mesh_grid,
                cells: &self.mesh.cells,
                items: &self.mesh.items,
            },
            n_types: t.n_types(),
            drag: t.drag,
            dt: t.dt,
            window_dt: t.window_dt,
        }
    }

    fn forces_with<const FRICTION: bool, const DRAG: bool, const POLY: bool, const WINDOW: bool>(
        &mut self,
    ) {
        let t = Instant::now();
        let mut sums = std::mem::take(&mut self.sums);
        let mut split = self.split.take();
        let mut store = self.store.take();
        match (&mut split, &mut store, POLY) {
            (_, Some(st), _) => self.stored_contacts::<FRICTION, POLY, WINDOW>(&mut sums, st),
            (Some(sp), None, true) => self.split_contacts::<FRICTION>(&mut sums, sp),
            _ => {
                let (view, inp) = (self.view(), self.pair_inputs());
                sums.par_iter_mut().enumerate().for_each(|(i, out)| {
                    *out = particle_contacts::<R, _, FRICTION, POLY, WINDOW, _>(
                        i,
                        &view,
                        &inp,
                        &mut NoMemory,
                    )
                });
            }
        }
        let t2 = Instant::now();
        self.times.contact += t2 - t;
        match &mut store {
            Some(st) => self.stored_world::<FRICTION, DRAG, POLY, WINDOW>(&mut sums, st),
            None if self.tables.has_world() => {
                let winp = self.world_inputs();
                sums.par_iter_mut().enumerate().for_each(|(i, out)| {
                    *out = world_contacts::<R, FRICTION, DRAG, POLY, WINDOW, _>(
                        i,
                        *out,
                        &winp,
                        &mut NoMemory,
                    )
                });
            }
            None => {}
        }
        (self.sums, self.split, self.store) = (sums, split, store);
        self.times.world += t2.elapsed();
    }

    /// The flat contact pass with the contact store.
    fn stored_contacts<const FRICTION: bool, const POLY: bool, const WINDOW: bool>(
        &self,
        sums: &mut [ContactSum<R>],
        st: &mut Store<R>,
    ) {
        let (view, inp) = (self.view(), self.pair_inputs());
        st.each_row(&self.grid.order, sums, false, |i, out, row| {
            *out = particle_contacts::<R, _, FRICTION, POLY, WINDOW, _>(i, &view, &inp, row);
        });
    }

    /// The world pass with the contact store: each particle's row goes on
    /// from its particle contacts, and is closed.
    fn stored_world<
        const FRICTION: bool,
        const DRAG: bool,
        const POLY: bool,
        const WINDOW: bool,
    >(
        &self,
        sums: &mut [ContactSum<R>],
        st: &mut Store<R>,
    ) {
        let winp = self.world_inputs();
        st.each_row(&self.grid.order, sums, true, |i, out, row| {
            *out = world_contacts::<R, FRICTION, DRAG, POLY, WINDOW, _>(i, *out, &winp, row);
        });
    }

    /// The dynamic narrow phase's three stages with rayon.
    fn split_contacts<const FRICTION: bool>(&self, sums: &mut [ContactSum<R>], sp: &mut Split<R>) {
        let (view, inp) = (self.view(), self.pair_inputs());
        // Parents: spheres in place, polyhedron candidates to rows.
        (
            sums.par_iter_mut(),
            sp.cand.par_chunks_mut(MAX_CANDIDATES),
            sp.n_cand.par_iter_mut(),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(i, (out, cand, n))| {
                (*out, *n) = particle_contacts_split::<R, _, FRICTION>(i, &view, &inp, cand);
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
                        *p = candidate_contact::<R, _, FRICTION>(i, j as usize, &view, &inp);
                    }
                }
            });
        // Gather, in the flat pass's order.
        let rows = CandidateRows {
            cand: &sp.cand,
            n_cand: &sp.n_cand,
            pair_out: &sp.pair_out,
        };
        sums.par_iter_mut().enumerate().for_each(|(i, out)| {
            *out = gather_contacts::<R, _, FRICTION>(i, *out, &rows, &view, &inp);
        });
    }

    fn drift_all(&mut self) {
        let t = Instant::now();
        let dt = self.tables.dt;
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
        // Without polyhedra, inertia is isotropic and needs no body frame.
        with_flags!(self.tables.flags; ROTATION, POLY => self.kick_with::<ROTATION, { !POLY }>());
        self.times.integrate += t.elapsed();
    }

    /// `ISOTROPIC`: spheres only, whose inertia needs no frame.
    fn kick_with<const ROTATION: bool, const ISOTROPIC: bool>(&mut self) {
        let t = &self.tables;
        let (dt, gravity, types) = (t.dt, t.gravity, &t.types);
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
        if self.tables.remove {
            let (plane, grid) = (self.tables.discharge, self.grid.params);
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
            self.tables.triangles = self.mesh.triangles_as::<R>();
        }
        if self.rebuild_due() {
            self.rebuild_grid();
        }
        self.forces(true);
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
            types: &self.tables.types,
            gravity: self.tables.gravity,
            discharge: self.tables.discharge,
            count_discharge: self.tables.count_discharge,
            history_slots: self.store.as_ref().map_or(0, |st| st.slots as u32),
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

    fn frame_start(&mut self, domain: ([f64; 3], [f64; 3]), max_speed: f32) -> Result<()> {
        let stats = self.stats()?;
        let n = self.state.len();
        let mut out = std::mem::take(&mut self.frame_spare);
        out.clear();
        out.resize(PARTICLE_BYTES * n, 0);
        let v3 = blaze_kernels::math::v3::<R>;
        let bounds = (v3(domain.0), v3(domain.1));
        let max_speed = R::lit(f64::from(max_speed));
        let view = self.view();
        for bytes in
            (0..n).filter_map(|i| slot_bytes(i, &view, &self.state.pos_carry, bounds, max_speed))
        {
            write_bytes(&mut out, bytes);
        }
        self.frame = Some((stats, out));
        Ok(())
    }

    fn frame_take(&mut self, _wait: bool, bytes: &mut Vec<u8>) -> Result<Option<StepStats>> {
        Ok(self.frame.take().map(|(stats, mut out)| {
            std::mem::swap(bytes, &mut out);
            self.frame_spare = out;
            stats
        }))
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

    fn open_gates_now(&mut self) -> Result<()> {
        if self.mesh.open_gates(f64::INFINITY) {
            self.tables.triangles = self.mesh.triangles_as::<R>();
        }
        Ok(())
    }

    fn contact_store(&mut self) -> Result<Vec<ContactRecord>> {
        Ok(match &self.store {
            Some(st) => store_records(&st.old, st.slots, &self.state.id),
            None => Vec::new(),
        })
    }

    fn set_gravity(&mut self, g: [f64; 3]) -> Result<()> {
        self.tables.gravity = blaze_kernels::math::v3::<R>(g);
        Ok(())
    }

    fn checkpoint(&mut self) -> Result<Checkpoint> {
        Ok(Checkpoint::capture(Capture {
            step: self.steps,
            dt: self.dt_f64,
            gravity: to_f64x3::<R>(self.tables.gravity),
            state: &self.state,
            sums: &self.sums,
            store: self.store.as_ref().map(|st| (&st.old[..], st.slots as u32)),
            built: self.lists.as_ref().map(|l| &l.built[..]),
        }))
    }
}
