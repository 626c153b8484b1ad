//! [`Model`]: a checked scene, in f64 and independent of the backend and of
//! the precision it runs in.

use blaze_kernels::params::{ContactParams, ParticleType, Plane};
use blaze_kernels::{Scalar, Vector3, V3};

use crate::scene::shapes::ConvexHull;

/// A particle type with its mass properties in the principal body frame.
#[derive(Clone, Debug, PartialEq)]
pub struct TypeDef {
    pub name: String,
    /// Sphere radius, or a polyhedron's bounding radius.
    pub radius: f64,
    pub density: f64,
    pub mass: f64,
    pub inertia: [f64; 3],
    pub material: usize,
    /// 0: sphere; k + 1: the polyhedron `Model::shapes[k]`.
    pub shape: u32,
}

impl TypeDef {
    pub fn sphere(name: String, radius: f64, density: f64, material: usize) -> Self {
        let t = ParticleType::<f64>::sphere(radius, density, material as u32);
        TypeDef {
            name,
            radius,
            density,
            mass: t.mass,
            inertia: t.inertia.to_array(),
            material,
            shape: 0,
        }
    }

    /// A polyhedron already in its principal frame, with its principal
    /// moments at unit density; it becomes shape `index` of the model.
    pub fn polyhedron(
        name: String,
        hull: &ConvexHull,
        moments: [f64; 3],
        density: f64,
        material: usize,
        index: usize,
    ) -> Self {
        let volume = hull.mass_properties().volume;
        TypeDef {
            name,
            radius: hull.bounding_radius(),
            density,
            mass: density * volume,
            inertia: moments.map(|i| i * density),
            material,
            shape: index as u32 + 1,
        }
    }

    /// The kernels' table entry in precision `R`.
    pub fn to_kernel<R: Scalar>(&self) -> ParticleType<R> {
        let v = |a: [f64; 3]| V3::<R>::new(R::lit(a[0]), R::lit(a[1]), R::lit(a[2]));
        ParticleType {
            radius: R::lit(self.radius),
            mass: R::lit(self.mass),
            inv_mass: R::lit(1.0 / self.mass),
            inertia: v(self.inertia),
            inv_inertia: v([
                1.0 / self.inertia[0],
                1.0 / self.inertia[1],
                1.0 / self.inertia[2],
            ]),
            shape: self.shape,
            material: self.material as u32,
        }
    }
}

/// One plane of the world; a box contributes six (five if open-topped).
#[derive(Clone, Debug, PartialEq)]
pub struct WallPlane {
    pub name: String,
    pub point: [f64; 3],
    pub normal: [f64; 3],
    pub material: usize,
    /// Index of the `[[wall]]` entry it came from.
    pub wall_index: usize,
}

impl WallPlane {
    pub fn to_kernel<R: Scalar>(&self) -> Plane<R> {
        let v = |a: [f64; 3]| V3::<R>::new(R::lit(a[0]), R::lit(a[1]), R::lit(a[2]));
        Plane {
            point: v(self.point),
            normal: v(self.normal),
        }
    }
}

/// Initial state of one particle; its id is its index in [`Model::particles`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleInit {
    pub ptype: u32,
    pub pos: [f64; 3],
    pub vel: [f64; 3],
    /// (w, x, y, z), unit.
    pub orientation: [f64; 4],
    pub angvel: [f64; 3],
}

/// What physics a scene needs; a backend compiles in no more than this.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelFlags {
    /// Some contact has mu > 0: tangential forces and torques.
    pub friction: bool,
    /// alpha > 0: quadratic air drag.
    pub drag: bool,
    /// Angular velocity and orientation evolve (friction, initial spin, or
    /// polyhedra).
    pub rotation: bool,
    /// Some particle type is a polyhedron.
    pub polyhedra: bool,
}

/// How the polyhedron narrow phase runs (`--narrow-phase`, or the scene's
/// `simulation.narrow_phase`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NarrowPhase {
    /// A thread per particle walks its neighbours and runs every pair.
    Flat,
    /// A thread per particle finds its polyhedron candidates; each block
    /// launches a child grid from the device with a thread per candidate
    /// pair (dynamic parallelism), each pair once for both particles. On
    /// the CPU, the same split runs with rayon.
    Dynamic,
    /// The same three stages as [`NarrowPhase::Dynamic`] over the same
    /// buffers (rows, a thread per pair, the gather), each launched from
    /// the host: a thread per pair without the device runtime. On the CPU,
    /// the dynamic phase's split.
    Split,
    /// Whichever the benchmarks found faster (see bench/RESULTS.md): on
    /// the GPU `backend::cuda::auto_picks_dynamic`, on the CPU
    /// `backend::cpu::splits`.
    Auto,
}

impl NarrowPhase {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "flat" => Some(NarrowPhase::Flat),
            "dynamic" => Some(NarrowPhase::Dynamic),
            "split" => Some(NarrowPhase::Split),
            "auto" => Some(NarrowPhase::Auto),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            NarrowPhase::Flat => "flat",
            NarrowPhase::Dynamic => "dynamic",
            NarrowPhase::Split => "split",
            NarrowPhase::Auto => "auto",
        }
    }
}

/// Particles below `z` count as discharged, and are removed if `remove`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Discharge {
    pub z: f64,
    pub remove: bool,
    /// Window of the flow-rate average (s).
    pub window: f64,
}

/// A column of `stats.csv`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StatKind {
    KeTrans,
    KeRot,
    PeGrav,
    Contacts,
    WallContacts,
    Coordination,
    MaxOverlap,
    MaxOverlapRatio,
    MaxSpeed,
    CentreOfMass,
    /// Needs a `[discharge]` section.
    Discharge,
}

impl StatKind {
    pub const ALL: [StatKind; 11] = [
        StatKind::KeTrans,
        StatKind::KeRot,
        StatKind::PeGrav,
        StatKind::Contacts,
        StatKind::WallContacts,
        StatKind::Coordination,
        StatKind::MaxOverlap,
        StatKind::MaxOverlapRatio,
        StatKind::MaxSpeed,
        StatKind::CentreOfMass,
        StatKind::Discharge,
    ];

    pub fn name(self) -> &'static str {
        match self {
            StatKind::KeTrans => "ke_trans",
            StatKind::KeRot => "ke_rot",
            StatKind::PeGrav => "pe_grav",
            StatKind::Contacts => "contacts",
            StatKind::WallContacts => "wall_contacts",
            StatKind::Coordination => "coordination",
            StatKind::MaxOverlap => "max_overlap",
            StatKind::MaxOverlapRatio => "max_overlap_ratio",
            StatKind::MaxSpeed => "max_speed",
            StatKind::CentreOfMass => "centre_of_mass",
            StatKind::Discharge => "discharge",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        StatKind::ALL.iter().copied().find(|k| k.name() == name)
    }

    /// Header columns, with units.
    pub fn columns(self) -> &'static [&'static str] {
        match self {
            StatKind::KeTrans => &["ke_trans_J"],
            StatKind::KeRot => &["ke_rot_J"],
            StatKind::PeGrav => &["pe_grav_J"],
            StatKind::Contacts => &["contacts"],
            StatKind::WallContacts => &["wall_contacts"],
            StatKind::Coordination => &["coordination"],
            StatKind::MaxOverlap => &["max_overlap_m"],
            StatKind::MaxOverlapRatio => &["max_overlap_per_radius"],
            StatKind::MaxSpeed => &["max_speed_m_per_s"],
            StatKind::CentreOfMass => &["com_x_m", "com_y_m", "com_z_m"],
            StatKind::Discharge => &["discharged", "discharged_mass_kg", "flow_rate_kg_per_s"],
        }
    }
}

/// A checked scene.
#[derive(Clone, Debug)]
pub struct Model {
    pub name: String,
    pub types: Vec<TypeDef>,
    /// Polyhedral shapes in their principal body frames.
    pub shapes: Vec<ConvexHull>,
    pub materials: Vec<String>,
    /// Type-type contact parameters, `n_types^2`, row-major.
    pub pair_params: Vec<ContactParams<f64>>,
    pub walls: Vec<WallPlane>,
    /// Triangle-mesh walls (hoppers, gates, STL/OBJ files); their rows of
    /// `wall_params` follow the planes'.
    pub meshes: Vec<crate::scene::mesh::MeshWall>,
    /// Their triangles and grid, built once at load (reach: the largest
    /// bounding radius).
    pub mesh_grid: crate::scene::mesh::MeshGrid,
    pub discharge: Option<Discharge>,
    /// Wall-type contact parameters, `(walls.len() + meshes.len()) * n_types`.
    pub wall_params: Vec<ContactParams<f64>>,
    pub gravity: [f64; 3],
    pub drag: f64,
    pub dt: f64,
    /// The critical step of the stiffest contact on the lightest pair.
    pub dt_critical: f64,
    /// The step the run ends at (the scene's duration over dt, or `--until`).
    pub steps: u64,
    /// Steps already done when the run starts: 0 from a scene, more for a
    /// run resumed from a checkpoint (`--resume`, [`crate::engine::restart`]).
    pub start_step: u64,
    pub sort_interval: u32,
    pub narrow_phase: NarrowPhase,
    pub cell_size: f64,
    pub domain: ([f64; 3], [f64; 3]),
    pub particles: Vec<ParticleInit>,
    pub stats_interval: u64,
    /// Steps between rendered frames and between VTK snapshots.
    pub frame_interval: Option<u64>,
    pub vtk_interval: Option<u64>,
    pub render: crate::io::render::RenderSpec,
    pub stats: Vec<StatKind>,
    pub trace: Vec<u32>,
    pub flags: ModelFlags,
    /// The scene file's text, copied into the output directory.
    pub scene_text: String,
    /// The scene file's name, for messages.
    pub source: String,
}

impl Model {
    pub fn n_particles(&self) -> usize {
        self.particles.len()
    }
}

impl Model {
    /// The discharge plane (horizontal, facing up), and whether particles
    /// below it are counted and removed.
    pub fn discharge_plane<R: Scalar>(&self) -> (Plane<R>, bool, bool) {
        let v = |a: [f64; 3]| V3::<R>::new(R::lit(a[0]), R::lit(a[1]), R::lit(a[2]));
        match self.discharge {
            Some(d) => (
                Plane {
                    point: v([0.0, 0.0, d.z]),
                    normal: v([0.0, 0.0, 1.0]),
                },
                true,
                d.remove,
            ),
            None => (
                Plane {
                    point: V3::<R>::ZERO,
                    normal: v([0.0, 0.0, 1.0]),
                },
                false,
                false,
            ),
        }
    }
}
