//! Scene files: the TOML schema (`docs/scene-format.md` documents it field by
//! field) and its resolution into a [`Scene`]: the [`Model`], the checked,
//! precision-free physics a backend is built from, and the
//! [`OutputPlan`] of what a run writes.
//!
//! This module holds the file's top level and the order sections are
//! resolved in (a section may be checked against those before it: contacts
//! against materials, walls against types, outputs against particles);
//! each section's schema and checks live in a file of its own.
//!
//! Every check names the file, the field and the value. Checks that need the
//! grid (initial overlaps) run in [`crate::engine::sim`] once the state exists.

pub mod builder;
mod clearance;
mod contacts;
pub mod derived;
mod discharge;
mod grid;
pub mod mesh;
pub mod meshio;
mod output;
mod particles;
pub mod shapes;
mod simulation;
mod types;
mod walls;

use std::path::Path;

use serde::Deserialize;

use crate::engine::model::{Model, ModelFlags};
use crate::engine::plan::OutputPlan;
use crate::error::{Error, Result};

pub use particles::SplitMix64;
pub use simulation::{critical_step, DEFAULT_DT_SAFETY};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    simulation: simulation::SimulationSpec,
    #[serde(default)]
    grid: grid::GridSpec,
    #[serde(default)]
    output: output::OutputSpec,
    #[serde(default)]
    material: Vec<contacts::MaterialSpec>,
    #[serde(default)]
    contact: Vec<contacts::ContactSpec>,
    #[serde(default)]
    particle_type: Vec<types::TypeSpec>,
    #[serde(default)]
    wall: Vec<walls::WallSpec>,
    #[serde(default)]
    particles: Vec<particles::PlacementSpec>,
    #[serde(default)]
    discharge: Option<discharge::DischargeSpec>,
    #[serde(default)]
    render: output::RenderSection,
}

/// Options that override or relax what a scene file says.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Accept a time step above the critical bound.
    pub force_dt: bool,
    /// Extra tracer particle ids (from `--trace`).
    pub trace: Vec<u64>,
}

/// A resolved scene: the physics a backend runs and what a run of it
/// writes.
#[derive(Clone, Debug)]
pub struct Scene {
    pub model: Model,
    pub output: OutputPlan,
}

impl Scene {
    /// Reads and resolves a scene file.
    pub fn load(path: &Path, opts: &LoadOptions) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::ReadScene {
            path: path.to_path_buf(),
            source,
        })?;
        Scene::parse(&text, &path.display().to_string(), opts)
    }

    /// Resolves scene text; `file` names it in errors.
    pub fn parse(text: &str, file: &str, opts: &LoadOptions) -> Result<Scene> {
        let spec: SceneFile = toml::from_str(text).map_err(|e| Error::SceneSyntax {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        let base_dir = Path::new(file)
            .parent()
            .map(|p| p.to_path_buf())
            .unwrap_or_default();
        let (model, output) = Resolver { file, base_dir }.resolve(spec, opts)?;
        Ok(Scene {
            model,
            output: OutputPlan {
                scene_text: text.to_string(),
                ..output
            },
        })
    }
}

/// Reads and resolves a scene file, for its physics alone (every section
/// is checked all the same).
pub fn load_scene(path: &Path, opts: &LoadOptions) -> Result<Model> {
    Scene::load(path, opts).map(|s| s.model)
}

/// Resolves scene text for its physics alone; `file` names it in errors.
pub fn parse_scene(text: &str, file: &str, opts: &LoadOptions) -> Result<Model> {
    Scene::parse(text, file, opts).map(|s| s.model)
}

struct Resolver<'a> {
    file: &'a str,
    /// Directory that relative paths in the scene (mesh files) start from.
    base_dir: std::path::PathBuf,
}

fn fmt3(v: [f64; 3]) -> String {
    format!("[{}, {}, {}]", v[0], v[1], v[2])
}

impl Resolver<'_> {
    fn bad(
        &self,
        field: impl Into<String>,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Error {
        Error::SceneValue {
            file: self.file.to_string(),
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    fn positive(&self, field: &str, v: f64) -> Result<f64> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.bad(field, v, "must be a finite number greater than zero"))
        }
    }

    fn non_negative(&self, field: &str, v: f64) -> Result<f64> {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(self.bad(field, v, "must be a finite number, zero or more"))
        }
    }

    fn finite3(&self, field: &str, v: [f64; 3]) -> Result<[f64; 3]> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(v)
        } else {
            Err(self.bad(field, fmt3(v), "every component must be finite"))
        }
    }

    fn unit_quat(&self, field: &str, q: [f64; 4]) -> Result<[f64; 4]> {
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(n.is_finite() && n > 0.0) {
            return Err(self.bad(
                field,
                format!("{q:?}"),
                "must be a non-zero quaternion (w, x, y, z)",
            ));
        }
        Ok([q[0] / n, q[1] / n, q[2] / n, q[3] / n])
    }

    /// The sections in the order they are checked, so that a scene with
    /// several faults is refused for the same one every time.
    fn resolve(&self, s: SceneFile, opts: &LoadOptions) -> Result<(Model, OutputPlan)> {
        let materials = self.materials(&s.material)?;
        let elastic = self.elastic(&s.material)?;
        let laws = self.laws(materials, elastic, &s.contact)?;
        let types = self.particle_types(&s.particle_type, &laws.materials)?;
        let mut pair_params = self.pair_params(&laws, &types.types)?;
        let mut world = self.walls(&s.wall, &laws.materials)?;
        let mut wall_params = self.wall_params(&laws, &types.types, &world.walls, &world.meshes)?;
        world.number_meshes();

        let mut placed = self.particles(&s.particles, &types.types)?;
        particles::to_principal_frames(&mut placed.particles, &types.principal);
        self.clear_of_planes(&placed, &types.types, &types.shapes, &world.walls)?;
        let reach = types.types.iter().map(|t| t.radius).fold(0.0, f64::max);
        let mesh_grid = mesh::MeshGrid::build(&world.meshes, reach);
        self.clear_of_meshes(
            &placed,
            &types.types,
            &types.shapes,
            &world.meshes,
            &mesh_grid,
        )?;

        let contacts = simulation::Contacts {
            types: &types.types,
            pair_params: &pair_params,
            wall_names: world
                .walls
                .iter()
                .map(|w| w.name.clone())
                .chain(world.meshes.iter().map(|m| m.name.clone()))
                .collect(),
            wall_params: &wall_params,
            rayleigh: laws.rayleigh(&types.types, &pair_params, &wall_params),
        };
        let time = self.time(&s.simulation, &contacts, opts)?;
        // The paper's law at steps keeps eq. 2's closed-form dashpot: its
        // rebound depends on where the onset falls, which no single
        // correction can undo.
        if !time.at_step {
            contacts::step_dashpots(&mut pair_params, &mut wall_params, &types.types, time.dt);
        }
        let neighbours = self.neighbours(&s.grid)?;
        let cell_size = self.cell_size(&s.grid, &types.types, neighbours.skin)?;
        let discharge = self.discharge(s.discharge.as_ref())?;
        let extent = grid::Extent {
            particles: &placed.particles,
            walls: &world.walls,
            wall_specs: &s.wall,
            meshes: &world.meshes,
            discharge,
        };
        let domain = self.domain(&s.grid, &extent, cell_size)?;
        let cx = output::Context {
            opts,
            discharge,
            domain,
            n_particles: placed.particles.len(),
            history: contacts::has_history(&pair_params, &wall_params),
        };
        let output = self.output_plan(&s.output, &s.render, &cx)?;

        let flags = flags(&pair_params, &wall_params, &placed, &types, &time);
        let model = Model {
            name: s
                .simulation
                .name
                .clone()
                .unwrap_or_else(|| "scene".to_string()),
            types: types.types,
            shapes: types.shapes,
            materials: laws.materials,
            pair_params,
            walls: world.walls,
            meshes: world.meshes,
            mesh_grid,
            discharge,
            wall_params,
            gravity: time.gravity,
            drag: time.drag,
            dt: time.dt,
            dt_critical: time.dt_critical,
            steps: time.steps,
            start_step: 0,
            sort_interval: s.simulation.sort_interval,
            neighbours,
            narrow_phase: time.narrow_phase,
            contact_slots: time.contact_slots,
            initial_contacts: Vec::new(),
            checkpoint: None,
            overlap_limit: time.overlap_limit,
            cell_size,
            domain,
            particles: placed.particles,
            flags,
            source: self.file.to_string(),
        };
        self.check_model(&model)?;
        Ok((model, output))
    }
}

/// What physics the scene needs, so a backend compiles in no more.
fn flags(
    pair_params: &[blaze_kernels::params::ContactParams<f64>],
    wall_params: &[blaze_kernels::params::ContactParams<f64>],
    placed: &particles::Placed,
    types: &types::Types,
    time: &simulation::Time,
) -> ModelFlags {
    let friction = pair_params
        .iter()
        .chain(wall_params.iter())
        .any(|p| p.mu > 0.0 && (p.gamma > 0.0 || p.kt > 0.0));
    let history = contacts::has_history(pair_params, wall_params);
    let spinning = placed
        .particles
        .iter()
        .any(|p| p.angvel.iter().any(|w| *w != 0.0));
    let polyhedra = !types.shapes.is_empty();
    ModelFlags {
        friction,
        drag: time.drag > 0.0,
        rotation: friction || spinning || polyhedra,
        polyhedra,
        history,
        at_step: time.at_step,
    }
}
