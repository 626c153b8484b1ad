//! The two force passes of a step, one particle per call: contacts with other
//! particles through the grid (Algorithm 1's Contact_Detection), then walls
//! and body forces (Check_WorldCollision). Each call sums the forces on its
//! own particle only, so the passes need no atomics; a pair is evaluated
//! once from each side.
//!
//! `FRICTION` and `DRAG` are fixed per scene: a scene without friction or
//! drag compiles to a pass without that work. The contact store is a type
//! parameter ([`ContactMemory`]): with [`NoMemory`] the passes are the
//! history-free ones, with a [`Row`](crate::history::Row) the pairs whose
//! law has a tangential spring (`kt > 0`) read and keep their history.

use crate::contact_model::{
    epsd2_spring, hertz_mindlin, normal_force, patch_twist, rolling_cdt, rolling_spring_torque,
    tangential_force_slip, twisting_torque, ContactCoefficients, ContactHistory, HertzPair,
    Twisting,
};
use crate::force_law::{
    contact_force, drag_force, linear_normal, misses_window, predicted_velocity, rocking_damping,
    window, ContactGeom, Window, NEAR_MARGIN,
};
use crate::grid::cell_key;
use crate::history::{particle_key, wall_key, ContactMemory, NoMemory};
use crate::math::{Rotation, Scalar, TypeId, Vector3, Q, V3};
use crate::neighbours::{for_each_candidate, NeighbourView};
use crate::params::{
    pair_index, wall_index, ContactParams, GridParams, ParticleType, Plane, Triangle, ROLL_EPSD2,
    SHAPE_SPHERE, TRI_ENABLED,
};
use crate::query::{
    contact_polyhedron_plane, contact_polyhedron_polyhedron_flagged, contact_polyhedron_triangle,
    contact_sphere_plane, contact_sphere_polyhedron, contact_sphere_sphere,
    contact_sphere_triangle, Pose,
};
use crate::shape::ConvexShape;

/// What the force passes produce for one particle.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactSum<R: Scalar> {
    pub force: V3<R>,
    pub torque: V3<R>,
    /// Particle-particle contacts of this particle.
    pub contacts: u32,
    /// Wall contacts of this particle.
    pub wall_contacts: u32,
    /// Deepest penetration among this particle's contacts (m).
    pub max_overlap: R,
    /// Ill-conditioned polyhedron contacts of this particle: near-parallel
    /// touching edges (see `contact_polyhedron_polyhedron_flagged`).
    pub near_parallel: u32,
    /// Near contacts of this particle, with particles and walls: touching
    /// for part of the step's window only ([`window`]), with a force and
    /// a record in the contact store, and counted in neither
    /// `contacts` nor `wall_contacts`. A row's records are `contacts +
    /// near` after the particle pass.
    pub near: u32,
}

impl<R: Scalar> ContactSum<R> {
    pub const ZERO: Self = ContactSum {
        force: V3::<R>::ZERO,
        torque: V3::<R>::ZERO,
        contacts: 0,
        wall_contacts: 0,
        max_overlap: R::ZERO,
        near_parallel: 0,
        near: 0,
    };

    /// The records a particle pass kept in the contact store's row: where
    /// the world pass goes on.
    #[inline(always)]
    pub fn records(&self) -> u32 {
        self.contacts + self.near
    }
}

/// One particle's record in array-of-structures layout (the paper's AoS
/// ablation; the engine itself keeps structure-of-arrays).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleAos<R: Scalar> {
    pub pos: V3<R>,
    pub vel: V3<R>,
    pub acc: V3<R>,
    pub angvel: V3<R>,
    pub ptype: TypeId,
}

// SAFETY: repr(C) of 4-byte fields (f32, glam Vec3 = 3 x f32, u32): no padding.
unsafe impl bytemuck::Zeroable for ContactSum<f32> {}
unsafe impl bytemuck::Pod for ContactSum<f32> {}
unsafe impl bytemuck::Zeroable for ParticleAos<f32> {}
unsafe impl bytemuck::Pod for ParticleAos<f32> {}
const _: () = assert!(core::mem::size_of::<ContactSum<f32>>() == 44);
const _: () = assert!(core::mem::size_of::<ParticleAos<f32>>() == 52);

/// The state arrays a force pass reads, all in the same (sorted) order.
#[derive(Clone, Copy)]
pub struct StateView<'a, R: Scalar> {
    pub pos: &'a [V3<R>],
    pub vel: &'a [V3<R>],
    pub acc: &'a [V3<R>],
    pub angvel: &'a [V3<R>],
    pub ptype: &'a [TypeId],
    /// Orientations; read only for polyhedra.
    pub quat: &'a [Q<R>],
    /// Stable scene ids, the contact store's keys; read only with a store.
    pub id: &'a [u32],
}

/// How the particle pass reads particles: the memory layout is the
/// source's business, the physics is not.
pub trait ParticleSource<R: Scalar> {
    /// The source index of the particle in sorted grid slot `j`.
    fn slot(&self, j: usize) -> Option<usize>;
    fn pos_type(&self, k: usize) -> Option<(V3<R>, TypeId)>;
    /// Velocity, last acceleration and angular velocity.
    fn motion(&self, k: usize) -> Option<(V3<R>, V3<R>, V3<R>)>;
    fn rot(&self, k: usize) -> Option<Q<R>>;
    /// The contact store's key of the particle at `k`, from its stable
    /// scene id.
    fn key(&self, k: usize) -> u32;
}

impl<R: Scalar> ParticleSource<R> for StateView<'_, R> {
    #[inline(always)]
    fn slot(&self, j: usize) -> Option<usize> {
        Some(j)
    }
    #[inline(always)]
    fn pos_type(&self, k: usize) -> Option<(V3<R>, TypeId)> {
        Some((*self.pos.get(k)?, *self.ptype.get(k)?))
    }
    #[inline(always)]
    fn motion(&self, k: usize) -> Option<(V3<R>, V3<R>, V3<R>)> {
        Some((*self.vel.get(k)?, *self.acc.get(k)?, *self.angvel.get(k)?))
    }
    #[inline(always)]
    fn rot(&self, k: usize) -> Option<Q<R>> {
        self.quat.get(k).copied()
    }
    #[inline(always)]
    fn key(&self, k: usize) -> u32 {
        particle_key(self.id.get(k).copied().unwrap_or(k as u32))
    }
}

/// State left in scene order, reached through the grid's sort permutation
/// (the paper's unsorted ablation).
#[derive(Clone, Copy)]
pub struct Unsorted<'a, R: Scalar> {
    pub state: StateView<'a, R>,
    pub order: &'a [u32],
}

impl<R: Scalar> ParticleSource<R> for Unsorted<'_, R> {
    #[inline(always)]
    fn slot(&self, j: usize) -> Option<usize> {
        self.order.get(j).map(|&o| o as usize)
    }
    #[inline(always)]
    fn pos_type(&self, k: usize) -> Option<(V3<R>, TypeId)> {
        self.state.pos_type(k)
    }
    #[inline(always)]
    fn motion(&self, k: usize) -> Option<(V3<R>, V3<R>, V3<R>)> {
        self.state.motion(k)
    }
    #[inline(always)]
    fn rot(&self, k: usize) -> Option<Q<R>> {
        self.state.rot(k)
    }
    #[inline(always)]
    fn key(&self, k: usize) -> u32 {
        self.state.key(k)
    }
}

impl<R: Scalar> ParticleSource<R> for &[ParticleAos<R>] {
    #[inline(always)]
    fn slot(&self, j: usize) -> Option<usize> {
        Some(j)
    }
    #[inline(always)]
    fn pos_type(&self, k: usize) -> Option<(V3<R>, TypeId)> {
        self.get(k).map(|p| (p.pos, p.ptype))
    }
    #[inline(always)]
    fn motion(&self, k: usize) -> Option<(V3<R>, V3<R>, V3<R>)> {
        self.get(k).map(|p| (p.vel, p.acc, p.angvel))
    }
    /// The AoS ablation is built for spheres, whose orientation no contact reads.
    #[inline(always)]
    fn rot(&self, _k: usize) -> Option<Q<R>> {
        Some(Q::<R>::IDENTITY)
    }
    /// The ablation runs without a contact store.
    #[inline(always)]
    fn key(&self, k: usize) -> u32 {
        particle_key(k as u32)
    }
}

/// Read-only inputs of the particle-particle pass, besides the particles.
#[derive(Clone, Copy)]
pub struct PairInputs<'a, R: Scalar> {
    pub cell_start: &'a [u32],
    pub cell_end: &'a [u32],
    pub grid: GridParams<R>,
    pub types: &'a [ParticleType<R>],
    pub pairs: &'a [ContactParams<R>],
    /// Polyhedra; type `t` with `shape = k + 1` is `shapes[k]`.
    pub shapes: &'a [ConvexShape<R>],
    pub n_types: u32,
    pub dt: R,
    /// The step over which contacts of spheres that begin or end inside
    /// it take the law's mean ([`window`](crate::force_law::window)): `dt`,
    /// or 0 for a scene whose contacts begin and end at steps
    /// (`contact_onset = "at_step"`, the paper's law).
    pub window_dt: R,
    /// The neighbour list, or [`NeighbourView::NONE`]: the 27 cells.
    pub neighbours: NeighbourView<'a, R>,
}

/// Read-only inputs of the world pass.
#[derive(Clone, Copy)]
pub struct WorldInputs<'a, R: Scalar> {
    pub state: StateView<'a, R>,
    pub types: &'a [ParticleType<R>],
    pub planes: &'a [Plane<R>],
    pub wall_params: &'a [ContactParams<R>],
    pub shapes: &'a [ConvexShape<R>],
    pub mesh: MeshView<'a, R>,
    pub n_types: u32,
    pub drag: R,
    pub dt: R,
    /// As [`PairInputs::window_dt`], for spheres on planes and mesh
    /// triangles.
    pub window_dt: R,
}

/// Mesh walls: the triangles and their own grid. Cell `k` lists
/// `items[cells[k]..cells[k + 1]]`, every triangle whose box, grown by the
/// largest bounding radius, meets the cell; so a particle reads only its
/// own cell, and sees each triangle once.
#[derive(Clone, Copy)]
pub struct MeshView<'a, R: Scalar> {
    pub triangles: &'a [Triangle<R>],
    pub grid: GridParams<R>,
    pub cells: &'a [u32],
    pub items: &'a [u32],
}

impl<R: Scalar> MeshView<'_, R> {
    /// The triangles near `p` (none outside the mesh grid).
    #[inline(always)]
    pub fn near(&self, p: V3<R>) -> &[u32] {
        let rel = (p - self.grid.origin) * self.grid.inv_cell_size;
        let c = [
            rel.x().floor_i32(),
            rel.y().floor_i32(),
            rel.z().floor_i32(),
        ];
        let d = self.grid.dims;
        if self.triangles.is_empty() || (0..3).any(|k| c[k] < 0 || c[k] >= d[k] as i32) {
            return &[];
        }
        let k = cell_key(c, d) as usize;
        match (self.cells.get(k), self.cells.get(k + 1)) {
            (Some(&a), Some(&b)) => self.items.get(a as usize..b as usize).unwrap_or(&[]),
            _ => &[],
        }
    }
}

/// Velocity of a body's material point at `point`, end-of-step predicted.
/// `SPIN`: the contact can feel rotation (friction, or a polyhedron, whose
/// contact points lie off the line of centres).
#[inline(always)]
fn point_velocity<R: Scalar, const SPIN: bool>(
    v: V3<R>,
    w: V3<R>,
    centre: V3<R>,
    point: V3<R>,
) -> V3<R> {
    if SPIN {
        v + w.cross(point - centre)
    } else {
        v
    }
}

/// One contact as its law reads it.
#[derive(Clone, Copy)]
struct Touch<R: Scalar> {
    geom: ContactGeom<R>,
    /// Body 1's material point at the contact relative to body 2's.
    vel12: V3<R>,
    /// The same at the velocities the last drift moved the bodies by: the
    /// rate a tangential spring grows at (with a store only).
    slip12: V3<R>,
    /// Body 1's angular velocity relative to body 2's.
    omega12: V3<R>,
    /// The contact store's key of body 2.
    partner: u32,
    /// The step over whose [`window`](crate::force_law::window) the normal
    /// force is taken: the step for contacts of spheres with spheres,
    /// planes and mesh triangles, whose near contacts the kernels find; 0
    /// (the contact as it is at the step) for the rest, whose near
    /// contacts they do not.
    window: R,
}

/// The force on body 1 of one contact, and the torque on it besides the
/// force's moment (rolling resistance). With a store and a pair law with a
/// tangential spring (`kt > 0`): the normal force of eq. 2 (or Hertz's,
/// [`coefficients`]), the spring of [`tangential_force`] with the pair's
/// `gamma` as its damping, and, with `roll_mu > 0`, the `cdt` rolling
/// torque or the `epsd2` rolling spring; the new record is kept. Else
/// the history-free law of eqs. 2-3 (a store still keeps the contact's key,
/// so that every contact has its slot).
#[inline(always)]
fn contact_law<R: Scalar, const FRICTION: bool, const PATCH: bool, M: ContactMemory<R>>(
    t: &Touch<R>,
    p: &ContactParams<R>,
    mem: &mut M,
    dt: R,
) -> (V3<R>, V3<R>) {
    let rock = |eta: R| {
        if PATCH {
            rocking_damping(&t.geom, t.omega12, eta)
        } else {
            V3::<R>::ZERO
        }
    };
    // The patch's friction against twisting, with no spring: the
    // history-free law's.
    let twist = |fn_mag: R| {
        if PATCH && FRICTION {
            let s = patch_twist(R::ZERO, p.gamma, p.mu, t.geom.spread2, fn_mag);
            twisting_torque(R::ZERO, t.omega12, t.geom.normal12, R::ZERO, &s).torque
        } else {
            V3::<R>::ZERO
        }
    };
    if !M::ON || !(FRICTION && p.kt > R::ZERO || p.y_eff > R::ZERO) {
        if M::ON {
            mem.keep(ContactHistory {
                partner: t.partner,
                ..ContactHistory::ZERO
            });
        }
        let spring = p.kn * t.geom.depth.max(R::ZERO);
        return (
            contact_force::<R, FRICTION>(&t.geom, t.vel12, p, t.window),
            rock(p.eta) + twist(spring),
        );
    }
    let old = mem.recall(t.partner);
    let n = t.geom.normal12;
    let k = coefficients(p, t.geom.depth);
    let fn_mag = normal_in_step(p, &k, t.geom.depth, t.vel12.dot(n), t.window);
    let step = if mem.advances() { dt } else { R::ZERO };
    // The dashpot reads the velocity the last drift moved the contact by,
    // as velocity Verlet's half-step velocity (LIGGGHTS' nve/sphere): at the
    // end-of-step prediction, a grain's spin damped by a dozen contacts
    // at 5 steps per contact overshoots its explicit bound and a bed never
    // settles.
    let tang = tangential_force_slip(old.shear, n, t.slip12, t.slip12 * step, &k, p.mu, fn_mag);
    let (roll, spring) = match (p.roll_mu > R::ZERO, p.rolling) {
        (false, _) => (V3::<R>::ZERO, old.roll),
        (true, ROLL_EPSD2) => {
            let s = epsd2_spring(k.kt, p.roll_mu, p.r_roll, fn_mag);
            let r = rolling_spring_torque(old.roll, t.omega12, n, step, &s);
            (r.torque, r.spring)
        }
        (true, _) => (
            rolling_cdt(
                t.omega12,
                n,
                k.kn * t.geom.depth.max(R::ZERO),
                p.roll_mu,
                p.r_roll,
            ),
            old.roll,
        ),
    };
    // A patch's twist has the tangential spring's share too.
    let twist = if PATCH && FRICTION {
        let s = patch_twist(k.kt, k.gamma_t, p.mu, t.geom.spread2, fn_mag);
        twisting_torque(old.twist, t.omega12, n, step, &s)
    } else {
        Twisting {
            torque: V3::<R>::ZERO,
            twist: old.twist,
        }
    };
    mem.keep(ContactHistory {
        shear: tang.shear,
        roll: spring,
        twist: twist.twist,
        ..old
    });
    (
        n * (-fn_mag) + tang.force,
        roll + rock(k.gamma_n) + twist.torque,
    )
}

/// The normal force magnitude of [`coefficients`] `k` at `depth`, closing
/// at `vn`, as the mean over the [`window`] of a step `dt`, as
/// [`linear_normal`] for the linear law. Hertz's spring `kn(d) d` grows as
/// `d^(3/2)` and its dashpot as `d^(1/4)`, so over part of a step their
/// integrals up to `reach` are 2/5 and 4/5 of the linear forms taken with
/// the coefficients at `reach`.
#[inline(always)]
fn normal_in_step<R: Scalar>(
    p: &ContactParams<R>,
    k: &ContactCoefficients<R>,
    depth: R,
    vn: R,
    dt: R,
) -> R {
    if !(p.y_eff > R::ZERO) {
        let (spring, dashpot) = linear_normal(k.kn, k.gamma_n, depth, vn, dt);
        return spring + dashpot;
    }
    match window(depth, vn, dt) {
        Window::Whole => normal_force(k, depth, vn),
        Window::Part { reach, sweep } => {
            let kr = coefficients(p, reach);
            (R::lit(0.4) * kr.kn * reach * reach + R::lit(0.8) * kr.gamma_n * vn * reach) / sweep
        }
        Window::Apart => R::ZERO,
    }
}

/// A law with a tangential spring at overlap `depth`: Hertz-Mindlin's
/// (`y_eff > 0`) or the linear law's constants.
#[inline(always)]
fn coefficients<R: Scalar>(p: &ContactParams<R>, depth: R) -> ContactCoefficients<R> {
    if p.y_eff > R::ZERO {
        let pair = HertzPair {
            y_eff: p.y_eff,
            g_eff: p.g_eff,
            r_eff: p.r_roll,
            m_eff: p.m_eff,
            zeta: p.zeta,
        };
        return hertz_mindlin(&pair, depth);
    }
    ContactCoefficients {
        kn: p.kn,
        kt: p.kt,
        gamma_n: p.eta,
        gamma_t: p.gamma,
    }
}

/// Adds one contact's force and torque on body 1 (centre `centre`) to
/// `sum`; returns the force and the torque besides its moment (rolling
/// resistance, and with `PATCH` a polyhedron patch's rocking damping).
#[inline(always)]
fn accumulate<
    R: Scalar,
    const FRICTION: bool,
    const SPIN: bool,
    const PATCH: bool,
    M: ContactMemory<R>,
>(
    sum: &mut ContactSum<R>,
    t: &Touch<R>,
    centre: V3<R>,
    params: &ContactParams<R>,
    mem: &mut M,
    dt: R,
) -> (V3<R>, V3<R>) {
    let (f, roll) = contact_law::<R, FRICTION, PATCH, M>(t, params, mem, dt);
    sum.force += f;
    if SPIN {
        // eq. 4; a normal force through the centre of a sphere has no moment.
        sum.torque += (t.geom.point - centre).cross(f) + roll;
    }
    sum.max_overlap = sum.max_overlap.max(t.geom.overlap);
    (f, roll)
}

/// Body 1 of a wall contact, as every wall of its pass reads it.
struct WallBody<R: Scalar> {
    pos: V3<R>,
    /// End-of-step predicted velocity.
    vel: V3<R>,
    /// The velocity the last drift moved it by.
    drift: V3<R>,
    w: V3<R>,
    dt: R,
}

/// One wall contact of a particle: its force (and, with `SPIN`, torque) and
/// count (a near contact, one not yet touching, has no count).
/// `SPIN`: the contact feels rotation (friction, or a polyhedron).
/// `window_dt`: [`Touch::window`].
#[inline(always)]
fn wall_hit<
    R: Scalar,
    const FRICTION: bool,
    const SPIN: bool,
    const PATCH: bool,
    M: ContactMemory<R>,
>(
    sum: &mut ContactSum<R>,
    geom: ContactGeom<R>,
    partner: u32,
    b: &WallBody<R>,
    params: &ContactParams<R>,
    mem: &mut M,
    window_dt: R,
) {
    let t = Touch {
        geom,
        vel12: point_velocity::<R, SPIN>(b.vel, b.w, b.pos, geom.point),
        slip12: if M::ON {
            point_velocity::<R, SPIN>(b.drift, b.w, b.pos, geom.point)
        } else {
            V3::<R>::ZERO
        },
        omega12: b.w,
        partner,
        window: window_dt,
    };
    if misses_window(geom.depth, t.vel12.dot(geom.normal12), window_dt) {
        return;
    }
    accumulate::<R, FRICTION, SPIN, PATCH, M>(sum, &t, b.pos, params, mem, b.dt);
    if geom.overlap > R::ZERO {
        sum.wall_contacts += 1;
    } else {
        sum.near += 1;
    }
}

/// The narrow phase for a pair of particle types: spheres, polyhedra, or
/// one of each, after a bounding-sphere cull; with the contact, whether it
/// is ill-conditioned. `margin`: how far apart two spheres are still a
/// near contact ([`contact_sphere_sphere`]).
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "both bodies of a pair, each a position, a type and an orientation"
)]
pub fn narrow_phase<R: Scalar, const POLY: bool>(
    pos1: V3<R>,
    type1: &ParticleType<R>,
    rot1: Q<R>,
    pos2: V3<R>,
    type2: &ParticleType<R>,
    rot2: Q<R>,
    shapes: &[ConvexShape<R>],
    first: bool,
    margin: R,
) -> Option<(ContactGeom<R>, bool)> {
    if !POLY || (type1.shape == SHAPE_SPHERE && type2.shape == SHAPE_SPHERE) {
        return contact_sphere_sphere(pos1, type1.radius, pos2, type2.radius, first, margin)
            .map(|c| (c, false));
    }
    let reach = type1.radius + type2.radius;
    if !((pos2 - pos1).length_squared() < reach * reach) {
        return None;
    }
    let shape = |t: &ParticleType<R>| shapes.get((t.shape as usize).wrapping_sub(1));
    let pose1 = Pose {
        pos: pos1,
        rot: rot1,
    };
    let pose2 = Pose {
        pos: pos2,
        rot: rot2,
    };
    match (type1.shape == SHAPE_SPHERE, type2.shape == SHAPE_SPHERE) {
        (true, _) => {
            contact_sphere_polyhedron(pos1, type1.radius, shape(type2)?, &pose2).map(|c| (c, false))
        }
        (false, true) => {
            contact_sphere_polyhedron(pos2, type2.radius, shape(type1)?, &pose1).map(|c| {
                (
                    ContactGeom {
                        normal12: -c.normal12,
                        ..c
                    },
                    false,
                )
            })
        }
        (false, false) => {
            contact_polyhedron_polyhedron_flagged(shape(type1)?, &pose1, shape(type2)?, &pose2)
        }
    }
}

/// Particle 1 of a pair, as every pair of its reads it.
#[derive(Clone, Copy)]
struct Body<'a, R: Scalar> {
    i: usize,
    pos: V3<R>,
    t: TypeId,
    ty: &'a ParticleType<R>,
    rot: Q<R>,
    /// End-of-step predicted velocity.
    vel: V3<R>,
    /// The velocity the last drift moved it by, `v + a dt/2`.
    drift: V3<R>,
    w: V3<R>,
}

/// The velocity a drift moves a body by, `v + a dt/2`: what grows a
/// tangential spring (`tangential_force_slip`).
#[inline(always)]
fn drift_velocity<R: Scalar>(v: V3<R>, a: V3<R>, dt: R) -> V3<R> {
    v + a * (dt * R::HALF)
}

impl<'a, R: Scalar> Body<'a, R> {
    #[inline(always)]
    fn read<S: ParticleSource<R>, const POLY: bool>(
        i: usize,
        src: &S,
        inp: &PairInputs<'a, R>,
    ) -> Option<Self> {
        let (pos, t) = src.pos_type(i)?;
        let (v, a, w) = src.motion(i)?;
        let ty = inp.types.get(t as usize)?;
        let rot = if POLY {
            src.rot(i).unwrap_or(Q::<R>::IDENTITY)
        } else {
            Q::<R>::IDENTITY
        };
        Some(Body {
            i,
            pos,
            t,
            ty,
            rot,
            vel: predicted_velocity(v, a, inp.dt),
            drift: drift_velocity(v, a, inp.dt),
            w,
        })
    }
}

/// One pair's force and torque on its particle 1, and the torque of the
/// opposite force on particle 2: what a child thread of the dynamic narrow
/// phase hands back to the gathers of both particles.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairForce<R: Scalar> {
    pub force: V3<R>,
    pub torque: V3<R>,
    /// Torque of `-force` about particle 2's centre.
    pub torque2: V3<R>,
    pub depth: R,
    /// Bit 0: a contact; bit 1: an ill-conditioned one (near-parallel
    /// edges); bit 2: a near contact, with a force and no count.
    pub flags: u32,
}

// SAFETY: repr(C) of 4-byte fields: no padding.
unsafe impl bytemuck::Zeroable for PairForce<f32> {}
unsafe impl bytemuck::Pod for PairForce<f32> {}
const _: () = assert!(core::mem::size_of::<PairForce<f32>>() == 44);

impl<R: Scalar> PairForce<R> {
    pub const NONE: Self = PairForce {
        force: V3::<R>::ZERO,
        torque: V3::<R>::ZERO,
        torque2: V3::<R>::ZERO,
        depth: R::ZERO,
        flags: 0,
    };

    /// The same contact seen from particle 2: Newton's third law, exactly.
    #[inline(always)]
    pub fn mirrored(&self) -> Self {
        PairForce {
            force: -self.force,
            torque: self.torque2,
            torque2: self.torque,
            ..*self
        }
    }
}

impl<R: Scalar> ContactSum<R> {
    #[inline(always)]
    pub fn add(&mut self, p: &PairForce<R>) {
        if p.flags & 1 == 0 {
            return;
        }
        self.force += p.force;
        self.torque += p.torque;
        if p.flags & 4 != 0 {
            self.near += 1;
            return;
        }
        self.max_overlap = self.max_overlap.max(p.depth);
        self.contacts += 1;
        self.near_parallel += (p.flags >> 1) & 1;
    }
}

/// The step of the near contacts' window in a pass compiled with it: a
/// pass with polyhedra reads the scene's onset (`window_dt`, 0 at steps);
/// a sphere pass runs with the window only for scenes that keep it, so
/// its window is the step itself, one value fewer to hold.
#[inline(always)]
fn onset_step<R: Scalar>(window_dt: R, dt: R, poly: bool) -> R {
    if poly {
        window_dt
    } else {
        dt
    }
}

/// The contact of particle `j` on `b`: narrow phase, then the force law.
/// `WINDOW`: near contacts of spheres are compiled in, over the inputs'
/// [`window_dt`](PairInputs::window_dt); without it the pass is the
/// paper's, contacts beginning and ending at steps.
#[inline(always)]
fn pair_on<
    R: Scalar,
    S: ParticleSource<R>,
    const FRICTION: bool,
    const POLY: bool,
    const WINDOW: bool,
    M: ContactMemory<R>,
>(
    b: &Body<'_, R>,
    j: usize,
    src: &S,
    inp: &PairInputs<'_, R>,
    mem: &mut M,
) -> Option<PairForce<R>> {
    let (pos2, t2) = src.pos_type(j)?;
    let type2 = inp.types.get(t2 as usize)?;
    let rot2 = if POLY {
        src.rot(j).unwrap_or(Q::<R>::IDENTITY)
    } else {
        Q::<R>::IDENTITY
    };
    // Spheres close at most at their centres' relative speed: within half
    // of what that sweeps in a step they are a near contact. The margin's
    // cap spares a pair further apart the read of particle 2's motion.
    let spheres = WINDOW && b.ty.shape == SHAPE_SPHERE && type2.shape == SHAPE_SPHERE;
    let window_dt = if spheres {
        onset_step(inp.window_dt, inp.dt, POLY)
    } else {
        R::ZERO
    };
    let reach = b.ty.radius + type2.radius;
    let far = reach * R::lit(1.0 + NEAR_MARGIN);
    if spheres && !((pos2 - b.pos).length_squared() < far * far) {
        return None;
    }
    let geom = |margin: R| {
        narrow_phase::<R, POLY>(
            b.pos,
            b.ty,
            b.rot,
            pos2,
            type2,
            rot2,
            inp.shapes,
            b.i < j,
            margin,
        )
    };
    // Without the window the motion is read for touching pairs only.
    let ((c, ill), (v2, a2, w2)) = if WINDOW {
        let (v2, a2, w2) = src.motion(j)?;
        let vel2 = predicted_velocity(v2, a2, inp.dt);
        let cap = reach * R::lit(NEAR_MARGIN);
        (
            (geom(((b.vel - vel2).length() * window_dt * R::HALF).min(cap))?),
            (v2, a2, w2),
        )
    } else {
        (geom(R::ZERO)?, src.motion(j)?)
    };
    let vel2 = predicted_velocity(v2, a2, inp.dt);
    let params = inp.pairs.get(pair_index(b.t, t2, inp.n_types))?;
    let vel12 = if FRICTION || POLY {
        point_velocity::<R, true>(b.vel, b.w, b.pos, c.point)
            - point_velocity::<R, true>(vel2, w2, pos2, c.point)
    } else {
        b.vel - vel2
    };
    if misses_window(c.depth, vel12.dot(c.normal12), window_dt) {
        return None;
    }
    let slip12 = if M::ON {
        point_velocity::<R, true>(b.drift, b.w, b.pos, c.point)
            - point_velocity::<R, true>(drift_velocity(v2, a2, inp.dt), w2, pos2, c.point)
    } else {
        V3::<R>::ZERO
    };
    let t = Touch {
        geom: c,
        vel12,
        slip12,
        omega12: b.w - w2,
        partner: if M::ON { src.key(j) } else { 0 },
        window: window_dt,
    };
    let mut one = ContactSum::ZERO;
    let torque2 = if FRICTION || POLY {
        let (f, roll) =
            accumulate::<R, FRICTION, true, POLY, M>(&mut one, &t, b.pos, params, mem, inp.dt);
        (c.point - pos2).cross(-f) - roll
    } else {
        accumulate::<R, FRICTION, false, false, M>(&mut one, &t, b.pos, params, mem, inp.dt);
        V3::<R>::ZERO
    };
    Some(PairForce {
        force: one.force,
        torque: one.torque,
        torque2,
        depth: c.overlap,
        flags: 1 | ((ill as u32) << 1) | (((c.overlap <= R::ZERO) as u32) << 2),
    })
}

/// Sum of the contact forces of every other particle on particle `i` (an
/// index of `src`). `POLY`: the scene has polyhedra. `WINDOW`: near
/// contacts of spheres are compiled in ([`PairInputs::window_dt`]).
/// `mem`: particle `i`'s contact store, or [`NoMemory`].
#[inline(always)]
pub fn particle_contacts<
    R: Scalar,
    S: ParticleSource<R>,
    const FRICTION: bool,
    const POLY: bool,
    const WINDOW: bool,
    M: ContactMemory<R>,
>(
    i: usize,
    src: &S,
    inp: &PairInputs<'_, R>,
    mem: &mut M,
) -> ContactSum<R> {
    let mut sum = ContactSum::ZERO;
    let Some(b) = Body::read::<S, POLY>(i, src, inp) else {
        return sum;
    };
    for_each_candidate(i, b.pos, inp, |slot| {
        let Some(j) = src.slot(slot) else { return };
        if j == i {
            return;
        }
        if let Some(p) = pair_on::<R, S, FRICTION, POLY, WINDOW, M>(&b, j, src, inp, mem) {
            sum.add(&p);
        }
    });
    sum
}

/// Candidate slots per particle in the dynamic narrow phase: polyhedron
/// pairs whose bounding spheres overlap, handed to child threads. A dense
/// bed of flat corn kernels has about 17 within two bounding radii;
/// candidates beyond this are evaluated in place, so none is lost.
pub const MAX_CANDIDATES: usize = 32;

/// The first half of the dynamic narrow phase for particle `i`: every pair
/// with a sphere in it is evaluated here; each polyhedron pair whose
/// bounding spheres overlap is written to `cand` (in the order the flat
/// pass meets them), for a child thread of `i` or of the partner (see
/// [`evaluates`]), or evaluated here once `cand` is full. Returns the sum so
/// far and the number of candidates written.
#[inline(always)]
pub fn particle_contacts_split<R: Scalar, S: ParticleSource<R>, const FRICTION: bool>(
    i: usize,
    src: &S,
    inp: &PairInputs<'_, R>,
    cand: &mut [u32],
) -> (ContactSum<R>, u32) {
    let mut sum = ContactSum::ZERO;
    let mut n = 0usize;
    let Some(b) = Body::read::<S, true>(i, src, inp) else {
        return (sum, 0);
    };
    for_each_candidate(i, b.pos, inp, |slot| {
        let Some(j) = src.slot(slot) else { return };
        if j == i {
            return;
        }
        let Some((pos2, t2)) = src.pos_type(j) else {
            return;
        };
        let Some(type2) = inp.types.get(t2 as usize) else {
            return;
        };
        if b.ty.shape != SHAPE_SPHERE && type2.shape != SHAPE_SPHERE {
            let reach = b.ty.radius + type2.radius;
            if !((pos2 - b.pos).length_squared() < reach * reach) {
                return;
            }
            if let Some(c) = cand.get_mut(n) {
                *c = j as u32;
                n += 1;
                return;
            }
        }
        if let Some(p) = pair_on::<R, S, FRICTION, true, true, _>(&b, j, src, inp, &mut NoMemory) {
            sum.add(&p);
        }
    });
    (sum, n as u32)
}

/// Whether particle `i` evaluates its candidate `j` (a child thread or task
/// runs it), or reads it from `j`'s row: each polyhedron pair is evaluated
/// once, by its lower index. Candidacy is symmetric (the same bounding
/// sphere test from either side), so `j`'s row holds `i` unless it
/// overflowed.
#[inline(always)]
pub fn evaluates(i: usize, j: u32) -> bool {
    (i as u32) < j
}

/// The second half, one pair: the contact of candidate `j` on `i`.
#[inline(always)]
pub fn candidate_contact<R: Scalar, S: ParticleSource<R>, const FRICTION: bool>(
    i: usize,
    j: usize,
    src: &S,
    inp: &PairInputs<'_, R>,
) -> PairForce<R> {
    Body::read::<S, true>(i, src, inp)
        .and_then(|b| pair_on::<R, S, FRICTION, true, true, _>(&b, j, src, inp, &mut NoMemory))
        .unwrap_or(PairForce::NONE)
}

/// The candidate rows of every particle, as the parents left them and the
/// children filled them in.
#[derive(Clone, Copy)]
pub struct CandidateRows<'a, R: Scalar> {
    /// `MAX_CANDIDATES` per particle: candidate indices.
    pub cand: &'a [u32],
    /// Per particle: how many of its row are in use.
    pub n_cand: &'a [u32],
    /// `MAX_CANDIDATES` per particle: the forces of the pairs it evaluates.
    pub pair_out: &'a [PairForce<R>],
}

impl<R: Scalar> CandidateRows<'_, R> {
    /// The row of particle `i` in use.
    #[inline(always)]
    fn row(&self, i: usize) -> (&[u32], &[PairForce<R>]) {
        let n = self
            .n_cand
            .get(i)
            .map_or(0, |&n| (n as usize).min(MAX_CANDIDATES));
        let start = i * MAX_CANDIDATES;
        (
            self.cand.get(start..start + n).unwrap_or(&[]),
            self.pair_out.get(start..start + n).unwrap_or(&[]),
        )
    }
}

/// The gather for particle `i`: the in-place sum, then its candidates'
/// forces in the order the flat pass met them. A pair `i` evaluated is read
/// from its own row; one its partner `j` evaluated is read from `j`'s row,
/// mirrored; one missing there (`j`'s row overflowed before reaching `i`)
/// is evaluated here.
#[inline(always)]
pub fn gather_contacts<R: Scalar, S: ParticleSource<R>, const FRICTION: bool>(
    i: usize,
    mut sum: ContactSum<R>,
    rows: &CandidateRows<'_, R>,
    src: &S,
    inp: &PairInputs<'_, R>,
) -> ContactSum<R> {
    let (cand, pairs) = rows.row(i);
    for (&j, p) in cand.iter().zip(pairs) {
        if evaluates(i, j) {
            sum.add(p);
            continue;
        }
        let (cand2, pairs2) = rows.row(j as usize);
        match cand2.iter().position(|&k| k as usize == i) {
            Some(m) => {
                if let Some(q) = pairs2.get(m) {
                    sum.add(&q.mirrored());
                }
            }
            None => sum.add(&candidate_contact::<R, S, FRICTION>(
                i, j as usize, src, inp,
            )),
        }
    }
    sum
}

/// Adds wall contacts and drag on particle `i` to `sum`. A polyhedron
/// meets a plane in one patch contact and a mesh triangle at each vertex
/// that goes through it. `mem`: particle `i`'s contact store, after its
/// particle contacts, or [`NoMemory`]. Wall contacts are keyed by plane
/// (or the plane count plus the mesh triangle) and feature: 0 for a plane
/// and a sphere, the polyhedron's vertex on a triangle, or a triangle edge
/// after the vertices. `WINDOW`: near contacts of spheres are compiled in
/// ([`WorldInputs::window_dt`]).
#[inline(always)]
pub fn world_contacts<
    R: Scalar,
    const FRICTION: bool,
    const DRAG: bool,
    const POLY: bool,
    const WINDOW: bool,
    M: ContactMemory<R>,
>(
    i: usize,
    mut sum: ContactSum<R>,
    inp: &WorldInputs<'_, R>,
    mem: &mut M,
) -> ContactSum<R> {
    let s = &inp.state;
    let (Some(&pos1), Some(&v1), Some(&a1), Some(&w1), Some(&t1)) = (
        s.pos.get(i),
        s.vel.get(i),
        s.acc.get(i),
        s.angvel.get(i),
        s.ptype.get(i),
    ) else {
        return sum;
    };
    let Some(type1) = inp.types.get(t1 as usize) else {
        return sum;
    };
    let b = WallBody {
        pos: pos1,
        vel: predicted_velocity(v1, a1, inp.dt),
        drift: drift_velocity(v1, a1, inp.dt),
        w: w1,
        dt: inp.dt,
    };
    let poly = if POLY && type1.shape != SHAPE_SPHERE {
        inp.shapes.get(type1.shape as usize - 1)
    } else {
        None
    };
    let pose1 = Pose {
        pos: pos1,
        rot: s.quat.get(i).copied().unwrap_or(Q::<R>::IDENTITY),
    };
    // Planes and mesh triangles the sphere meets stand still (a moving
    // mesh moves between steps): a sphere closes on one at most at its
    // speed.
    let window_dt = if WINDOW {
        onset_step(inp.window_dt, inp.dt, POLY)
    } else {
        R::ZERO
    };
    let margin = if WINDOW {
        b.vel.length() * window_dt * R::HALF
    } else {
        R::ZERO
    };
    for (w, plane) in inp.planes.iter().enumerate() {
        let Some(params) = inp.wall_params.get(wall_index(w, t1, inp.n_types)) else {
            continue;
        };
        match poly {
            Some(shape) => {
                // Cull by the bounding sphere before visiting vertices.
                if (pos1 - plane.point).dot(plane.normal) >= type1.radius {
                    continue;
                }
                if let Some(c) = contact_polyhedron_plane(shape, &pose1, plane) {
                    let key = wall_key(w as u32, 0);
                    wall_hit::<R, FRICTION, true, true, M>(
                        &mut sum,
                        c,
                        key,
                        &b,
                        params,
                        mem,
                        R::ZERO,
                    );
                }
            }
            None => {
                let Some(c) = contact_sphere_plane(pos1, type1.radius, plane, margin) else {
                    continue;
                };
                let key = wall_key(w as u32, 0);
                wall_hit::<R, FRICTION, FRICTION, false, M>(
                    &mut sum, c, key, &b, params, mem, window_dt,
                );
            }
        }
    }
    for &t in inp.mesh.near(pos1) {
        let Some(tri) = inp.mesh.triangles.get(t as usize) else {
            continue;
        };
        if tri.flags & TRI_ENABLED == 0 {
            continue;
        }
        let Some(params) = inp
            .wall_params
            .get(wall_index(tri.wall as usize, t1, inp.n_types))
        else {
            continue;
        };
        let item = inp.planes.len() as u32 + t;
        match poly {
            Some(shape) => contact_polyhedron_triangle(shape, &pose1, tri, |k, c| {
                let key = wall_key(item, k);
                wall_hit::<R, FRICTION, true, false, M>(&mut sum, c, key, &b, params, mem, R::ZERO)
            }),
            None => {
                let Some(c) = contact_sphere_triangle(pos1, type1.radius, tri, margin) else {
                    continue;
                };
                let key = wall_key(item, 0);
                wall_hit::<R, FRICTION, FRICTION, false, M>(
                    &mut sum, c, key, &b, params, mem, window_dt,
                );
            }
        }
    }
    if DRAG {
        sum.force += drag_force(b.vel, inp.drag);
    }
    sum
}
