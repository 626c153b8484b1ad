//! The checked model turned into the kernels' read-only tables, once, in
//! the precision a backend runs: the CPU backend reads these vectors, the
//! CUDA backend uploads the f32 ones as they are.

use blaze_kernels::math::v3;
use blaze_kernels::params::{ContactParams, GridParams, ParticleType, Plane, Triangle};
use blaze_kernels::registry::Flags;
use blaze_kernels::shape::ConvexShape;
use blaze_kernels::{Scalar, V3};

use crate::engine::model::{Model, ModelFlags};

/// Everything a step reads besides the particle state.
#[derive(Clone, Debug)]
pub struct Tables<R: Scalar> {
    pub types: Vec<ParticleType<R>>,
    pub shapes: Vec<ConvexShape<R>>,
    /// `n_types²` type-type contact parameters, row-major.
    pub pairs: Vec<ContactParams<R>>,
    pub planes: Vec<Plane<R>>,
    /// `n_walls * n_types`: planes, then mesh walls.
    pub wall_params: Vec<ContactParams<R>>,
    /// Rows of `wall_params` per type (planes, then mesh walls).
    pub n_walls: u32,
    /// Mesh walls' triangles as they start (gates closed).
    pub triangles: Vec<Triangle<R>>,
    pub mesh_grid: GridParams<R>,
    pub gravity: V3<R>,
    pub drag: R,
    pub dt: R,
    /// The step of the near contacts' window: `dt`, or 0 where contacts
    /// begin and end at steps (`simulation.contact_onset = "at_step"`).
    pub window_dt: R,
    /// Particles below it are counted as discharged (`count_discharge`)
    /// and removed (`remove`).
    pub discharge: Plane<R>,
    pub count_discharge: bool,
    pub remove: bool,
    /// The physics the scene compiles in.
    pub flags: Flags,
}

impl<R: Scalar> Tables<R> {
    pub fn new(model: &Model) -> Self {
        let (discharge, count_discharge, remove) = model.discharge_plane::<R>();
        Tables {
            types: model.types.iter().map(|t| t.to_kernel()).collect(),
            shapes: model.shapes.iter().map(|s| s.to_kernel()).collect(),
            pairs: model.pair_params.iter().map(contact_params).collect(),
            planes: model.walls.iter().map(|w| w.to_kernel()).collect(),
            wall_params: model.wall_params.iter().map(contact_params).collect(),
            n_walls: (model.walls.len() + model.meshes.len()) as u32,
            triangles: model.mesh_grid.triangles_as::<R>(),
            mesh_grid: model.mesh_grid.grid_as::<R>(),
            gravity: v3::<R>(model.gravity),
            drag: R::lit(model.drag),
            dt: R::lit(model.dt),
            window_dt: R::lit(if model.flags.at_step { 0.0 } else { model.dt }),
            discharge,
            count_discharge,
            remove,
            flags: kernel_flags(&model.flags),
        }
    }

    pub fn n_types(&self) -> u32 {
        self.types.len() as u32
    }

    /// Whether the world pass has anything to do: with a contact store it
    /// always has, since it closes each particle's row.
    pub fn has_world(&self) -> bool {
        !self.planes.is_empty()
            || !self.triangles.is_empty()
            || self.flags.contains(Flags::DRAG)
            || self.flags.contains(Flags::HISTORY)
    }
}

/// One contact law's parameters in precision `R`.
fn contact_params<R: Scalar>(p: &ContactParams<f64>) -> ContactParams<R> {
    ContactParams {
        kn: R::lit(p.kn),
        eta: R::lit(p.eta),
        mu: R::lit(p.mu),
        gamma: R::lit(p.gamma),
        kt: R::lit(p.kt),
        roll_mu: R::lit(p.roll_mu),
        r_roll: R::lit(p.r_roll),
        y_eff: R::lit(p.y_eff),
        g_eff: R::lit(p.g_eff),
        m_eff: R::lit(p.m_eff),
        zeta: R::lit(p.zeta),
        rolling: p.rolling,
    }
}

/// The kernels' variant flags for a model: the one place a model's physics
/// becomes const generics (CPU) and PTX symbols (GPU).
pub fn kernel_flags(f: &ModelFlags) -> Flags {
    [
        (f.friction, Flags::FRICTION),
        (f.drag, Flags::DRAG),
        (f.polyhedra, Flags::POLY),
        (f.rotation, Flags::ROTATION),
        (f.history, Flags::HISTORY),
        // Passes with polyhedra drop it (`Kernel::of`) and take the
        // onset from `window_dt`.
        (f.at_step, Flags::AT_STEP),
    ]
    .into_iter()
    .filter(|(on, _)| *on)
    .fold(Flags::NONE, |acc, (_, flag)| acc.union(flag))
}
