//! [`Model`]: a checked scene's physics, in f64 and independent of the
//! backend and of the precision it runs in. What a run writes is apart, in
//! [`crate::engine::plan::OutputPlan`].
//!
//! A model is read-only once the scene resolver has returned it: its fields
//! are public for reading (the backends read them directly), and nothing
//! assigns to them. A model that differs (another step, a later start, a
//! narrow phase from the command line) is built anew by a constructor that
//! checks what it changes: the `with_*` methods here, and
//! [`crate::engine::restart`]'s `stop_at` and `resume`.

use blaze_kernels::contact_model::ContactHistory;
use blaze_kernels::params::{ContactParams, ParticleType, Plane};
use blaze_kernels::{Scalar, Vector3, V3};

use crate::error::{Error, Result};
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

/// One contact-store record of particle `id` (`contacts.csv` of a
/// checkpoint).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactRecord {
    pub id: u32,
    pub history: ContactHistory<f64>,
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
    /// Some contact law has a tangential spring: the contact store.
    pub history: bool,
    /// Contacts begin and end at steps (`simulation.contact_onset =
    /// "at_step"`, the paper's law): no near contacts, no window.
    pub at_step: bool,
}

/// The neighbour list (`grid.skin`, `grid.rebuild`,
/// [`blaze_kernels::neighbours`]): each particle's contact pass visits a
/// row of the slots within `skin` of it, kept until the grid is rebuilt.
/// Off at skin 0: the 27 cells every step, the grid rebuilt every
/// `sort_interval` steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeighbourList {
    /// Metres beyond the bounding spheres' touch that a row reaches.
    pub skin: f64,
    pub rebuild: Rebuild,
}

impl NeighbourList {
    /// The square of the displacement from its build position that calls
    /// for a rebuild: `REBUILD_FRACTION` of the skin.
    pub fn rebuild_bound2(&self) -> f64 {
        let bound = blaze_kernels::neighbours::REBUILD_FRACTION * self.skin;
        bound * bound
    }
}

/// The smallest cell a grid of `types` with a neighbour list of `skin`
/// takes: the 27 cells must hold the largest bounding diameter and the
/// skin.
pub fn least_cell_size(types: &[TypeDef], skin: f64) -> f64 {
    2.0 * types.iter().map(|t| t.radius).fold(0.0, f64::max) + skin
}

/// When a scene with a neighbour list rebuilds its grid and rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rebuild {
    /// Once a particle has moved `REBUILD_FRACTION` of the skin since the
    /// last rebuild: no contact is missed.
    Displacement,
    /// Every `simulation.sort_interval` steps, however far particles moved
    /// (a study's comparison: contacts can be missed).
    Interval,
}

impl Rebuild {
    pub fn name(self) -> &'static str {
        match self {
            Rebuild::Displacement => "displacement",
            Rebuild::Interval => "interval",
        }
    }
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

/// A checked scene's physics; read-only by convention (see the module).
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
    pub neighbours: NeighbourList,
    pub narrow_phase: NarrowPhase,
    /// Contact-store slots per particle (`simulation.contact_slots`); 0
    /// when no law has history.
    pub contact_slots: u32,
    /// The overlap guard's limit, a fraction of the radius
    /// (`simulation.overlap_limit`).
    pub overlap_limit: f64,
    /// The contact store the run starts from (a resumed run's; empty from
    /// a scene), by particle id.
    pub initial_contacts: Vec<ContactRecord>,
    /// The exact state a resumed run starts from (`checkpoint.bin`), which
    /// the backend loads as it is instead of evaluating initial forces;
    /// `particles` then hold the same state, readable.
    pub checkpoint: Option<std::sync::Arc<crate::engine::checkpoint::Checkpoint>>,
    pub cell_size: f64,
    pub domain: ([f64; 3], [f64; 3]),
    pub particles: Vec<ParticleInit>,
    pub flags: ModelFlags,
    /// The scene file's name, for messages.
    pub source: String,
}

impl Model {
    pub fn n_particles(&self) -> usize {
        self.particles.len()
    }

    /// The same model stepped `steps` times by `dt` (a study's point).
    /// Checked as a scene's step and count are, except against the
    /// critical step: a sweep may cross it on purpose, and the guards
    /// report what follows.
    pub fn with_stepping(self, dt: f64, steps: u64) -> Result<Model> {
        use crate::scene::derived::{KERNEL_MAX, KERNEL_MIN, MAX_STEPS};
        if !(dt.is_finite() && (KERNEL_MIN..=KERNEL_MAX).contains(&dt)) {
            return Err(self.bad(
                "simulation.dt",
                format!("{dt:e}"),
                format!(
                    "must lie in [{KERNEL_MIN:e}, {KERNEL_MAX:e}] s, the range the kernels take"
                ),
            ));
        }
        if steps == 0 {
            return Err(self.bad("simulation.steps", 0, "must be at least 1"));
        }
        if steps > MAX_STEPS {
            return Err(self.bad("simulation.steps", steps, format!("more than {MAX_STEPS}")));
        }
        if steps <= self.start_step {
            return Err(self.bad(
                "simulation.steps",
                steps,
                format!("must exceed the start step {}", self.start_step),
            ));
        }
        Ok(Model { dt, steps, ..self })
    }

    /// Whether the run keeps a neighbour list.
    pub fn lists(&self) -> bool {
        self.neighbours.skin > 0.0
    }

    /// The steps a checkpoint can be taken after are the multiples of
    /// this. With a neighbour list, every step: the checkpoint keeps the
    /// build positions, from which the grid and the rows are rebuilt as
    /// they were. Otherwise the steps after which the grid is rebuilt
    /// (multiples of `sort_interval`), so that the resumed backend's first
    /// step sorts, as the unbroken run's did.
    pub fn checkpoint_period(&self) -> u64 {
        if self.lists() {
            1
        } else {
            u64::from(self.sort_interval.max(1))
        }
    }

    /// The same model with the neighbour list `list` (a study's point):
    /// the cells widen to hold the skin where they must.
    pub fn with_neighbours(self, list: NeighbourList) -> Result<Model> {
        if !(list.skin.is_finite() && list.skin >= 0.0) {
            return Err(self.bad("grid.skin", list.skin, "must be a finite length, 0 or more"));
        }
        Ok(Model {
            cell_size: self.cell_size.max(least_cell_size(&self.types, list.skin)),
            neighbours: list,
            ..self
        })
    }

    /// The same model with the grid rebuilt every `k` steps.
    pub fn with_sort_interval(self, k: u32) -> Result<Model> {
        if k == 0 {
            return Err(self.bad("simulation.sort_interval", 0, "must be at least 1"));
        }
        Ok(Model {
            sort_interval: k,
            ..self
        })
    }

    /// The same scene with its particles placed as `particles` instead (a
    /// reordering, say): each must name a type the model has, and stand at
    /// a finite position.
    pub fn with_particles(self, particles: Vec<ParticleInit>) -> Result<Model> {
        let n_types = self.types.len();
        for (i, p) in particles.iter().enumerate() {
            if p.ptype as usize >= n_types {
                return Err(self.bad(&format!("particles[{i}].type"), p.ptype, "no such type"));
            }
            if !p.pos.iter().all(|x| x.is_finite()) {
                return Err(self.bad(
                    &format!("particles[{i}].position"),
                    format!("{:?}", p.pos),
                    "must be finite",
                ));
            }
        }
        Ok(Model { particles, ..self })
    }

    /// The same model with another narrow phase (`--narrow-phase`). With
    /// tangential history only the flat phase runs (`auto` is flat).
    pub fn with_narrow_phase(self, narrow_phase: NarrowPhase) -> Result<Model> {
        let narrow_phase = match (self.flags.history, narrow_phase) {
            (false, np) => np,
            (true, NarrowPhase::Auto | NarrowPhase::Flat) => NarrowPhase::Flat,
            (true, np) => {
                return Err(Error::BadOption {
                    option: "--narrow-phase".into(),
                    value: np.name().into(),
                    reason: format!(
                        "{} has tangential history, which runs the flat narrow phase only",
                        self.source
                    ),
                })
            }
        };
        Ok(Model {
            narrow_phase,
            ..self
        })
    }

    fn bad(&self, field: &str, value: impl ToString, reason: impl Into<String>) -> Error {
        Error::SceneValue {
            file: self.source.clone(),
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// A law's rolling resistance in words, if it has one.
fn rolling_words(p: &ContactParams<f64>, s: &mut String) {
    if p.roll_mu > 0.0 {
        let model = if p.rolling == blaze_kernels::params::ROLL_EPSD2 {
            "epsd2"
        } else {
            "cdt"
        };
        s.push_str(&format!(
            ", rolling {model} (mu_r {}, R_r {:.3e} m)",
            p.roll_mu, p.r_roll
        ));
    }
}

/// One contact law in words, for `blaze check`.
fn law_words(p: &ContactParams<f64>) -> String {
    let mut s = if p.y_eff > 0.0 {
        format!(
            "hertz Y* {:.3e} Pa, G* {:.3e} Pa, R* {:.3e} m, zeta {:.3}",
            p.y_eff, p.g_eff, p.r_roll, p.zeta
        )
    } else {
        format!("linear K_N {:.3e} N/m", p.kn)
    };
    if p.mu == 0.0 {
        s.push_str(", frictionless");
    } else if p.y_eff > 0.0 {
        s.push_str(&format!(", mu {}, tangential history (Mindlin)", p.mu));
        rolling_words(p, &mut s);
    } else if p.kt > 0.0 {
        s.push_str(&format!(
            ", mu {}, tangential history (k_t {:.3e} N/m, gamma_t {:.3e} N s/m)",
            p.mu, p.kt, p.gamma
        ));
        rolling_words(p, &mut s);
    } else {
        s.push_str(&format!(
            ", mu {}, viscous tangential (gamma {:.3e} N s/m)",
            p.mu, p.gamma
        ));
    }
    s
}

impl Model {
    /// The law of every type pair and wall-type pair, in words.
    pub fn describe_laws(&self) -> Vec<String> {
        let n = self.types.len();
        let mut out = Vec::new();
        for a in 0..n {
            for b in a..n {
                if let Some(p) = self.pair_params.get(a * n + b) {
                    let (x, y) = (&self.types[a].name, &self.types[b].name);
                    out.push(format!("{x} x {y}: {}", law_words(p)));
                }
            }
        }
        let walls = self.walls.iter().map(|w| w.name.clone());
        let meshes = self.meshes.iter().map(|m| m.name.clone());
        for (w, wall) in walls.chain(meshes).enumerate() {
            for (t, ty) in self.types.iter().enumerate() {
                if let Some(p) = self.wall_params.get(w * n + t) {
                    out.push(format!("{} x wall {wall}: {}", ty.name, law_words(p)));
                }
            }
        }
        out
    }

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

#[cfg(test)]
mod tests {
    use crate::scene::builder::{Contact, Particles, SceneBuilder};
    use crate::scene::{parse_scene, LoadOptions};

    fn bead() -> super::Model {
        let text = SceneBuilder::new()
            .dt_auto()
            .steps(10)
            .material("glass")
            .contact("glass", "glass", Contact::linear(1e4).restitution(0.5))
            .sphere_type("bead", 0.005, 2500.0, "glass")
            .particles(Particles::list("bead").at([0.0; 3]))
            .to_toml();
        parse_scene(&text, "bead.toml", &LoadOptions::default()).expect("the scene loads")
    }

    /// A study's sweep is held to the scene's limits on the step and the
    /// step count: `--vary dt=1e-300` asked for a step count that
    /// saturates at u64::MAX.
    #[test]
    fn a_stepping_past_the_kernels_range_is_refused() {
        assert!(bead().with_stepping(1e-5, 100).is_ok());
        for (dt, steps) in [(1e-300, 10), (1e-5, u64::MAX), (f64::NAN, 10)] {
            let e = bead().with_stepping(dt, steps).expect_err("refused");
            assert!(
                e.is_input_error() && e.to_string().contains("simulation."),
                "{e}"
            );
        }
    }
}
