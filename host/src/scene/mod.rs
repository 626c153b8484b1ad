//! Scene files: the TOML schema (`docs/scene-format.md` documents it field by
//! field) and its resolution into a [`Model`], the checked, precision-free
//! description a backend is built from.
//!
//! Every check names the file, the field and the value. Checks that need the
//! grid (initial overlaps) run in [`crate::engine::sim`] once the state exists.

pub mod builder;
pub mod mesh;
pub mod meshio;
pub mod shapes;

use std::collections::HashMap;
use std::path::Path;

use blaze_kernels::closed_form;
use blaze_kernels::params::ContactParams;
use serde::Deserialize;

use crate::error::{Error, Result};
use crate::scene::mesh::{check_mesh, hopper_triangles, HopperSpec, MeshWall};
use crate::engine::model::{Discharge, Model, ModelFlags, ParticleInit, StatKind, TypeDef, WallPlane};
use crate::scene::shapes::{builtin, ConvexHull};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    simulation: SimulationSpec,
    #[serde(default)]
    grid: GridSpec,
    #[serde(default)]
    output: OutputSpec,
    #[serde(default)]
    material: Vec<MaterialSpec>,
    #[serde(default)]
    contact: Vec<ContactSpec>,
    #[serde(default)]
    particle_type: Vec<TypeSpec>,
    #[serde(default)]
    wall: Vec<WallSpec>,
    #[serde(default)]
    particles: Vec<PlacementSpec>,
    #[serde(default)]
    discharge: Option<DischargeSpec>,
    #[serde(default)]
    render: RenderSection,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SimulationSpec {
    #[serde(default)]
    name: Option<String>,
    dt: DtSpec,
    #[serde(default)]
    duration: Option<f64>,
    #[serde(default)]
    steps: Option<u64>,
    #[serde(default = "default_gravity")]
    gravity: [f64; 3],
    #[serde(default)]
    drag: f64,
    #[serde(default = "default_sort_interval")]
    sort_interval: u32,
    #[serde(default = "default_dt_safety")]
    dt_safety: f64,
    #[serde(default)]
    narrow_phase: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum DtSpec {
    Seconds(f64),
    Word(String),
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}
fn default_sort_interval() -> u32 {
    1
}
/// Fraction of the critical step used by `dt = "auto"`: about 16 steps per
/// undamped binary contact (`pi / (0.1 * 2)`), the usual accuracy floor.
pub const DEFAULT_DT_SAFETY: f64 = 0.1;
fn default_dt_safety() -> f64 {
    DEFAULT_DT_SAFETY
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridSpec {
    cell_size: Option<f64>,
    domain_min: Option<[f64; 3]>,
    domain_max: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OutputSpec {
    #[serde(default = "default_stats_interval")]
    stats_interval: u64,
    #[serde(default)]
    stats: Option<Vec<String>>,
    #[serde(default)]
    trace: Vec<u64>,
    /// Steps between rendered frames (frames/frame_STEP.png).
    #[serde(default)]
    frame_interval: Option<u64>,
    /// Steps between VTK snapshots (vtk/snap_STEP.vtu, vtk/series.pvd).
    #[serde(default)]
    vtk_interval: Option<u64>,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            stats_interval: default_stats_interval(),
            stats: None,
            trace: Vec::new(),
            frame_interval: None,
            vtk_interval: None,
        }
    }
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RenderSection {
    eye: Option<[f64; 3]>,
    look_at: Option<[f64; 3]>,
    up: Option<[f64; 3]>,
    fov: Option<f64>,
    width: Option<u32>,
    height: Option<u32>,
    color: Option<String>,
    layers: Option<u32>,
    speed_max: Option<f64>,
}
fn default_stats_interval() -> u64 {
    100
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialSpec {
    name: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ContactSpec {
    materials: [String; 2],
    stiffness: f64,
    restitution: Option<f64>,
    damping_ratio: Option<f64>,
    damping: Option<f64>,
    #[serde(default)]
    friction: f64,
    #[serde(default)]
    tangential_damping: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TypeSpec {
    name: String,
    shape: String,
    radius: Option<f64>,
    half_extents: Option<[f64; 3]>,
    file: Option<String>,
    scale: Option<f64>,
    density: f64,
    material: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WallSpec {
    #[serde(default)]
    name: Option<String>,
    kind: String,
    material: String,
    point: Option<[f64; 3]>,
    normal: Option<[f64; 3]>,
    min: Option<[f64; 3]>,
    max: Option<[f64; 3]>,
    #[serde(default)]
    open_top: bool,
    /// kind = "mesh": an STL or OBJ file, relative to the scene file.
    file: Option<String>,
    #[serde(default = "one")]
    scale: f64,
    #[serde(default)]
    offset: [f64; 3],
    /// kind = "hopper".
    outlet_centre: Option<[f64; 3]>,
    bin: Option<[f64; 2]>,
    outlet: Option<[f64; 2]>,
    height: Option<f64>,
    #[serde(default)]
    converging_height: f64,
    #[serde(default)]
    bottom_angle: f64,
    /// kind = "mesh" or "hopper": a gate over the outlet (hopper) or the
    /// whole mesh disappears at this time (s).
    gate_open: Option<f64>,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DischargeSpec {
    /// Particles below this height count as discharged.
    z: f64,
    #[serde(default)]
    remove: bool,
    /// Window of the flow-rate average (s).
    #[serde(default = "default_window")]
    window: f64,
}

fn default_window() -> f64 {
    0.1
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlacementSpec {
    #[serde(rename = "type")]
    type_name: String,
    grid: Option<GridPlacement>,
    list: Option<Vec<ListEntry>>,
    count: Option<u64>,
    #[serde(default)]
    velocity: [f64; 3],
    #[serde(default)]
    angular_velocity: [f64; 3],
    #[serde(default = "identity_quat")]
    orientation: [f64; 4],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridPlacement {
    origin: [f64; 3],
    spacing: SpacingSpec,
    counts: [u64; 3],
    #[serde(default)]
    jitter: f64,
    #[serde(default = "default_seed")]
    seed: u64,
    #[serde(default)]
    velocity_jitter: f64,
    /// Each particle turned at random (uniformly over rotations), after
    /// the placement's `orientation`.
    #[serde(default)]
    random_orientation: bool,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum SpacingSpec {
    Uniform(f64),
    PerAxis([f64; 3]),
}

fn default_seed() -> u64 {
    1
}
fn identity_quat() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ListEntry {
    position: [f64; 3],
    velocity: Option<[f64; 3]>,
    angular_velocity: Option<[f64; 3]>,
    orientation: Option<[f64; 4]>,
}

/// Largest particle count a scene may hold: indices are 32-bit.
const MAX_PARTICLES: u64 = u32::MAX as u64 / 2;

/// Options that override or relax what a scene file says.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Accept a time step above the critical bound.
    pub force_dt: bool,
    /// Extra tracer particle ids (from `--trace`).
    pub trace: Vec<u64>,
}

/// Reads and resolves a scene file.
pub fn load_scene(path: &Path, opts: &LoadOptions) -> Result<Model> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::ReadScene {
        path: path.to_path_buf(),
        source,
    })?;
    parse_scene(&text, &path.display().to_string(), opts)
}

/// Resolves scene text; `file` names it in errors.
pub fn parse_scene(text: &str, file: &str, opts: &LoadOptions) -> Result<Model> {
    let spec: SceneFile = toml::from_str(text).map_err(|e| Error::SceneSyntax {
        file: file.to_string(),
        message: e.to_string(),
    })?;
    let base_dir = Path::new(file)
        .parent()
        .map(|p| p.to_path_buf())
        .unwrap_or_default();
    let mut model = Resolver { file, base_dir }.resolve(spec, opts)?;
    model.scene_text = text.to_string();
    model.source = file.to_string();
    Ok(model)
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

    fn resolve(&self, s: SceneFile, opts: &LoadOptions) -> Result<Model> {
        // Materials.
        let mut materials: Vec<String> = Vec::new();
        for (i, m) in s.material.iter().enumerate() {
            if m.name.is_empty() {
                return Err(self.bad(format!("material[{i}].name"), "\"\"", "must not be empty"));
            }
            if materials.contains(&m.name) {
                return Err(self.bad(format!("material[{i}].name"), &m.name, "is defined twice"));
            }
            materials.push(m.name.clone());
        }
        let material_id = |field: String, name: &str| -> Result<usize> {
            materials.iter().position(|m| m == name).ok_or_else(|| {
                self.bad(
                    field,
                    format!("\"{name}\""),
                    format!("no [[material]] has this name (known: {materials:?})"),
                )
            })
        };

        // Contact laws by material pair.
        let mut laws: HashMap<(usize, usize), (usize, &ContactSpec)> = HashMap::new();
        for (i, c) in s.contact.iter().enumerate() {
            let a = material_id(format!("contact[{i}].materials[0]"), &c.materials[0])?;
            let b = material_id(format!("contact[{i}].materials[1]"), &c.materials[1])?;
            self.positive(&format!("contact[{i}].stiffness"), c.stiffness)?;
            self.non_negative(&format!("contact[{i}].friction"), c.friction)?;
            if let Some(g) = c.tangential_damping {
                self.non_negative(&format!("contact[{i}].tangential_damping"), g)?;
            }
            let given = [
                c.restitution.is_some(),
                c.damping_ratio.is_some(),
                c.damping.is_some(),
            ]
            .iter()
            .filter(|x| **x)
            .count();
            if given != 1 {
                return Err(self.bad(
                    format!("contact[{i}]"),
                    format!("{:?}", c.materials),
                    "give exactly one of restitution, damping_ratio or damping",
                ));
            }
            if let Some(e) = c.restitution {
                if !(e > 0.0 && e <= 1.0) {
                    return Err(self.bad(
                        format!("contact[{i}].restitution"),
                        e,
                        "must lie in (0, 1]",
                    ));
                }
            }
            if let Some(z) = c.damping_ratio {
                if !(z >= 0.0 && z < 1.0) {
                    return Err(self.bad(
                        format!("contact[{i}].damping_ratio"),
                        z,
                        "must lie in [0, 1): an overdamped contact never rebounds",
                    ));
                }
            }
            if let Some(eta) = c.damping {
                self.non_negative(&format!("contact[{i}].damping"), eta)?;
            }
            let key = (a.min(b), a.max(b));
            if let Some((j, _)) = laws.insert(key, (i, c)) {
                return Err(self.bad(
                    format!("contact[{i}].materials"),
                    format!("{:?}", c.materials),
                    format!("this pair is already given by contact[{j}]"),
                ));
            }
        }

        // Particle types.
        if s.particle_type.is_empty() {
            return Err(self.bad(
                "particle_type",
                "[]",
                "a scene needs at least one [[particle_type]]",
            ));
        }
        let mut types: Vec<TypeDef> = Vec::new();
        let mut shapes: Vec<ConvexHull> = Vec::new();
        // (type index, rotation from the principal frame to the shape's own).
        let mut principal: Vec<(usize, [f64; 4])> = Vec::new();
        for (i, t) in s.particle_type.iter().enumerate() {
            if types.iter().any(|u| u.name == t.name) {
                return Err(self.bad(
                    format!("particle_type[{i}].name"),
                    &t.name,
                    "is defined twice",
                ));
            }
            let density = self.positive(&format!("particle_type[{i}].density"), t.density)?;
            let material = material_id(format!("particle_type[{i}].material"), &t.material)?;
            let field = |f: &str| format!("particle_type[{i}].{f}");
            let radius = || -> Result<f64> {
                let r = t.radius.ok_or_else(|| {
                    self.bad(
                        field("radius"),
                        "missing",
                        format!("shape \"{}\" needs a radius (its bounding radius)", t.shape),
                    )
                })?;
                self.positive(&field("radius"), r)
            };
            let points = match t.shape.as_str() {
                "sphere" => {
                    types.push(TypeDef::sphere(
                        t.name.clone(),
                        radius()?,
                        density,
                        material,
                    ));
                    continue;
                }
                "box" => {
                    let h = t.half_extents.ok_or_else(|| {
                        self.bad(
                            field("half_extents"),
                            "missing",
                            "a box needs half_extents = [a, b, c]",
                        )
                    })?;
                    for (k, v) in h.iter().enumerate() {
                        self.positive(&format!("particle_type[{i}].half_extents[{k}]"), *v)?;
                    }
                    builtin::cuboid(h[0], h[1], h[2])
                }
                "mesh" => {
                    let file = t.file.as_ref().ok_or_else(|| {
                        self.bad(
                            field("file"),
                            "missing",
                            "a mesh shape needs file = \"path.obj|.stl\"",
                        )
                    })?;
                    let path = self.base_dir.join(file);
                    let scale = self.positive(&field("scale"), t.scale.unwrap_or(1.0))?;
                    let pts = crate::scene::meshio::read_points(&path).map_err(|e| {
                        self.bad(field("file"), format!("\"{}\"", path.display()), e)
                    })?;
                    pts.into_iter().map(|p| p.map(|c| c * scale)).collect()
                }
                name => {
                    let pts = builtin::by_name(name).ok_or_else(|| {
                        self.bad(
                            field("shape"),
                            format!("\"{name}\""),
                            format!(
                                "unknown shape (known: \"sphere\", \"box\", \"mesh\", {})",
                                builtin::NAMES.map(|n| format!("\"{n}\"")).join(", ")
                            ),
                        )
                    })?;
                    let r = radius()?;
                    pts.into_iter().map(|p| p.map(|c| c * r)).collect()
                }
            };
            let hull = ConvexHull::from_points(&points).map_err(|e| {
                let value = t
                    .file
                    .clone()
                    .map(|f| format!("\"{f}\""))
                    .unwrap_or_else(|| format!("\"{}\"", t.shape));
                self.bad(
                    field(if t.file.is_some() { "file" } else { "shape" }),
                    value,
                    e.to_string(),
                )
            })?;
            let (body, moments, to_shape) = hull.to_principal_frame_with_rotation();
            principal.push((types.len(), to_shape));
            types.push(TypeDef::polyhedron(
                t.name.clone(),
                &body,
                moments,
                density,
                material,
                shapes.len(),
            ));
            shapes.push(body);
        }
        let n_types = types.len();

        let law_for = |field: String, a: usize, b: usize| -> Result<(usize, &ContactSpec)> {
            laws.get(&(a.min(b), a.max(b))).copied().ok_or_else(|| {
                self.bad(
                    field,
                    format!("[\"{}\", \"{}\"]", materials[a], materials[b]),
                    "no [[contact]] gives the law for this material pair",
                )
            })
        };
        let resolve_params = |ci: usize,
                              c: &ContactSpec,
                              m_eff: f64|
         -> Result<ContactParams<f64>> {
            let zeta = match (c.restitution, c.damping_ratio, c.damping) {
                (Some(e), _, _) => closed_form::damping_ratio_from_restitution(e),
                (_, Some(z), _) => z,
                (_, _, Some(eta)) => closed_form::damping_ratio(eta, c.stiffness, m_eff),
                _ => 0.0,
            };
            if zeta >= 1.0 {
                return Err(self.bad(
                    format!("contact[{ci}].damping"),
                    c.damping.unwrap_or(f64::NAN),
                    format!("gives damping ratio {zeta:.3} >= 1 for effective mass {m_eff:.3e} kg: overdamped"),
                ));
            }
            Ok(ContactParams {
                kn: c.stiffness,
                eta: closed_form::damping_coefficient(zeta, c.stiffness, m_eff),
                mu: c.friction,
                // Default: critical damping of the pair, so the regularised
                // Coulomb law of eq. 3 reaches mu F_N at slip speeds of order
                // mu delta w0, far below those of flow.
                gamma: c
                    .tangential_damping
                    .unwrap_or(2.0 * (c.stiffness * m_eff).sqrt()),
            })
        };

        let mut pair_params = vec![ContactParams::<f64>::default(); n_types * n_types];
        for a in 0..n_types {
            for b in 0..n_types {
                let (ci, c) = law_for(
                    format!("particle_type[{a}] x particle_type[{b}]"),
                    types[a].material,
                    types[b].material,
                )?;
                let m_eff = closed_form::effective_mass(types[a].mass, types[b].mass);
                pair_params[a * n_types + b] = resolve_params(ci, c, m_eff)?;
            }
        }

        // Walls, expanded into planes.
        let mut walls: Vec<WallPlane> = Vec::new();
        let mut meshes: Vec<MeshWall> = Vec::new();
        for (i, w) in s.wall.iter().enumerate() {
            let material = material_id(format!("wall[{i}].material"), &w.material)?;
            let name = w.name.clone().unwrap_or_else(|| format!("wall[{i}]"));
            match w.kind.as_str() {
                "plane" => {
                    let point = self.finite3(
                        &format!("wall[{i}].point"),
                        w.point.ok_or_else(|| {
                            self.bad(
                                format!("wall[{i}].point"),
                                "missing",
                                "a plane needs a point",
                            )
                        })?,
                    )?;
                    let normal = self.finite3(
                        &format!("wall[{i}].normal"),
                        w.normal.ok_or_else(|| {
                            self.bad(
                                format!("wall[{i}].normal"),
                                "missing",
                                "a plane needs a normal",
                            )
                        })?,
                    )?;
                    let len = normal.iter().map(|x| x * x).sum::<f64>().sqrt();
                    if !(len > 0.0) {
                        return Err(self.bad(
                            format!("wall[{i}].normal"),
                            fmt3(normal),
                            "must be non-zero",
                        ));
                    }
                    walls.push(WallPlane {
                        name: name.clone(),
                        point,
                        normal: [normal[0] / len, normal[1] / len, normal[2] / len],
                        material,
                        wall_index: i,
                    });
                }
                "box" => {
                    let (Some(min), Some(max)) = (w.min, w.max) else {
                        return Err(self.bad(
                            format!("wall[{i}]"),
                            &name,
                            "a box needs min and max",
                        ));
                    };
                    let min = self.finite3(&format!("wall[{i}].min"), min)?;
                    let max = self.finite3(&format!("wall[{i}].max"), max)?;
                    if !(0..3).all(|k| min[k] < max[k]) {
                        return Err(self.bad(
                            format!("wall[{i}].max"),
                            fmt3(max),
                            format!("must exceed min = {} on every axis", fmt3(min)),
                        ));
                    }
                    let faces: [(&str, [f64; 3], [f64; 3]); 6] = [
                        ("x-", min, [1.0, 0.0, 0.0]),
                        ("x+", max, [-1.0, 0.0, 0.0]),
                        ("y-", min, [0.0, 1.0, 0.0]),
                        ("y+", max, [0.0, -1.0, 0.0]),
                        ("z-", min, [0.0, 0.0, 1.0]),
                        ("z+", max, [0.0, 0.0, -1.0]),
                    ];
                    for (face, point, normal) in faces {
                        if w.open_top && face == "z+" {
                            continue;
                        }
                        walls.push(WallPlane {
                            name: format!("{name}.{face}"),
                            point,
                            normal,
                            material,
                            wall_index: i,
                        });
                    }
                }
                "mesh" => {
                    let file = w.file.as_ref().ok_or_else(|| {
                        self.bad(
                            format!("wall[{i}].file"),
                            "missing",
                            "a mesh wall needs an STL or OBJ file",
                        )
                    })?;
                    self.positive(&format!("wall[{i}].scale"), w.scale)?;
                    let offset = self.finite3(&format!("wall[{i}].offset"), w.offset)?;
                    let path = self.base_dir.join(file);
                    let tris = crate::scene::meshio::read_triangles(&path).map_err(|e| {
                        self.bad(
                            format!("wall[{i}].file"),
                            format!("\"{}\"", path.display()),
                            e,
                        )
                    })?;
                    let tris: Vec<[[f64; 3]; 3]> = tris
                        .iter()
                        .map(|t| t.map(|v| [0, 1, 2].map(|k| v[k] * w.scale + offset[k])))
                        .collect();
                    let flags = crate::scene::mesh::check_mesh(&tris).map_err(|e| {
                        self.bad(
                            format!("wall[{i}].file"),
                            format!("\"{}\"", path.display()),
                            e,
                        )
                    })?;
                    let opens_at = w
                        .gate_open
                        .map(|t| self.non_negative(&format!("wall[{i}].gate_open"), t))
                        .transpose()?;
                    meshes.push(MeshWall {
                        name: name.clone(),
                        material,
                        wall_index: 0,
                        triangles: tris,
                        flags,
                        opens_at,
                    });
                }
                "hopper" => {
                    let need = |f: &str| {
                        self.bad(
                            format!("wall[{i}].{f}"),
                            "missing",
                            "a hopper needs outlet_centre, bin, outlet and height",
                        )
                    };
                    let centre = self.finite3(
                        &format!("wall[{i}].outlet_centre"),
                        w.outlet_centre.ok_or_else(|| need("outlet_centre"))?,
                    )?;
                    let bin = w.bin.ok_or_else(|| need("bin"))?;
                    let outlet = w.outlet.ok_or_else(|| need("outlet"))?;
                    let height = w.height.ok_or_else(|| need("height"))?;
                    for k in 0..2 {
                        self.positive(&format!("wall[{i}].bin[{k}]"), bin[k])?;
                        self.positive(&format!("wall[{i}].outlet[{k}]"), outlet[k])?;
                        if outlet[k] > bin[k] {
                            return Err(self.bad(
                                format!("wall[{i}].outlet[{k}]"),
                                outlet[k],
                                format!("must not exceed bin[{k}] = {}", bin[k]),
                            ));
                        }
                    }
                    self.positive(&format!("wall[{i}].height"), height)?;
                    self.non_negative(
                        &format!("wall[{i}].converging_height"),
                        w.converging_height,
                    )?;
                    if !(w.bottom_angle.abs() < 45.0) {
                        return Err(self.bad(
                            format!("wall[{i}].bottom_angle"),
                            w.bottom_angle,
                            "must lie within (-45, 45) degrees",
                        ));
                    }
                    if w.converging_height > 0.0 && w.bottom_angle != 0.0 {
                        return Err(self.bad(
                            format!("wall[{i}].bottom_angle"),
                            w.bottom_angle,
                            "a tilted bottom needs converging_height = 0 (a flat bottom)",
                        ));
                    }
                    let spec = HopperSpec {
                        outlet_centre: centre,
                        bin,
                        outlet,
                        height,
                        converging_height: w.converging_height,
                        bottom_angle_deg: w.bottom_angle,
                    };
                    let (walls_t, gate_t) = hopper_triangles(&spec);
                    let flags = check_mesh(&walls_t)
                        .map_err(|e| self.bad(format!("wall[{i}]"), &name, e))?;
                    meshes.push(MeshWall {
                        name: name.clone(),
                        material,
                        wall_index: 0,
                        triangles: walls_t,
                        flags,
                        opens_at: None,
                    });
                    if let Some(t) = w.gate_open {
                        let t = self.non_negative(&format!("wall[{i}].gate_open"), t)?;
                        let flags = check_mesh(&gate_t)
                            .map_err(|e| self.bad(format!("wall[{i}]"), &name, e))?;
                        meshes.push(MeshWall {
                            name: format!("{name}.gate"),
                            material,
                            wall_index: 0,
                            triangles: gate_t,
                            flags,
                            opens_at: Some(t),
                        });
                    }
                }
                other => {
                    return Err(self.bad(
                        format!("wall[{i}].kind"),
                        format!("\"{other}\""),
                        "unknown wall kind (known: \"plane\", \"box\", \"mesh\", \"hopper\")",
                    ))
                }
            }
            if w.kind != "mesh" && w.file.is_some() {
                return Err(self.bad(
                    format!("wall[{i}]"),
                    &name,
                    "file belongs to kind = \"mesh\"",
                ));
            }
            if w.kind != "hopper"
                && (w.outlet_centre.is_some()
                    || w.bin.is_some()
                    || w.outlet.is_some()
                    || w.height.is_some())
            {
                return Err(self.bad(
                    format!("wall[{i}]"),
                    &name,
                    "outlet_centre, bin, outlet and height belong to kind = \"hopper\"",
                ));
            }
            if !matches!(w.kind.as_str(), "mesh" | "hopper") && w.gate_open.is_some() {
                return Err(self.bad(
                    format!("wall[{i}]"),
                    &name,
                    "gate_open belongs to kind = \"mesh\" or \"hopper\"",
                ));
            }
            if w.kind != "plane" && (w.point.is_some() || w.normal.is_some()) {
                return Err(self.bad(
                    format!("wall[{i}]"),
                    &name,
                    "point and normal belong to kind = \"plane\"",
                ));
            }
            if w.kind != "box" && (w.min.is_some() || w.max.is_some() || w.open_top) {
                return Err(self.bad(
                    format!("wall[{i}]"),
                    &name,
                    "min, max and open_top belong to kind = \"box\"",
                ));
            }
        }
        let mut wall_params = Vec::with_capacity((walls.len() + meshes.len()) * n_types);
        let wall_rows: Vec<(String, usize)> = walls
            .iter()
            .map(|w| (format!("wall[{}]", w.wall_index), w.material))
            .chain(
                meshes
                    .iter()
                    .map(|m| (format!("wall `{}`", m.name), m.material)),
            )
            .collect();
        for (what, material) in &wall_rows {
            for (t, ty) in types.iter().enumerate() {
                let (ci, c) = law_for(
                    format!("{what} x particle_type[{t}]"),
                    *material,
                    ty.material,
                )?;
                wall_params.push(resolve_params(ci, c, ty.mass)?);
            }
        }
        // Mesh walls' rows follow the planes'.
        for (k, m) in meshes.iter_mut().enumerate() {
            m.wall_index = walls.len() + k;
        }

        // Particles.
        let mut particles: Vec<ParticleInit> = Vec::new();
        let mut origin_of: Vec<(usize, u64)> = Vec::new();
        for (pi, p) in s.particles.iter().enumerate() {
            let field = |f: &str| format!("particles[{pi}].{f}");
            let ptype = types
                .iter()
                .position(|t| t.name == p.type_name)
                .ok_or_else(|| {
                    self.bad(
                        field("type"),
                        format!("\"{}\"", p.type_name),
                        format!(
                            "no [[particle_type]] has this name (known: {:?})",
                            types.iter().map(|t| &t.name).collect::<Vec<_>>()
                        ),
                    )
                })? as u32;
            let vel = self.finite3(&field("velocity"), p.velocity)?;
            let angvel = self.finite3(&field("angular_velocity"), p.angular_velocity)?;
            let orientation = self.unit_quat(&field("orientation"), p.orientation)?;
            match (&p.grid, &p.list) {
                (Some(g), None) => {
                    let origin = self.finite3(&field("grid.origin"), g.origin)?;
                    let spacing = match g.spacing {
                        SpacingSpec::Uniform(d) => [d; 3],
                        SpacingSpec::PerAxis(d) => d,
                    };
                    for (k, d) in spacing.iter().enumerate() {
                        self.positive(&format!("particles[{pi}].grid.spacing[{k}]"), *d)?;
                    }
                    if !(0.0..=1.0).contains(&g.jitter) {
                        return Err(self.bad(
                            field("grid.jitter"),
                            g.jitter,
                            "must lie in [0, 1] (a fraction of the free gap)",
                        ));
                    }
                    let total = g
                        .counts
                        .iter()
                        .try_fold(1u64, |acc, &c| acc.checked_mul(c))
                        .unwrap_or(u64::MAX);
                    if total == 0 {
                        return Err(self.bad(
                            field("grid.counts"),
                            format!("{:?}", g.counts),
                            "every count must be at least 1",
                        ));
                    }
                    let count = p.count.unwrap_or(total);
                    if count > total || count == 0 {
                        return Err(self.bad(
                            field("count"),
                            count,
                            format!("must lie in 1..={total}, the grid's {:?} points", g.counts),
                        ));
                    }
                    if particles.len() as u64 + count > MAX_PARTICLES {
                        return Err(self.bad(
                            field("count"),
                            count,
                            format!("more than {MAX_PARTICLES} particles in all"),
                        ));
                    }
                    let vj =
                        self.non_negative(&field("grid.velocity_jitter"), g.velocity_jitter)?;
                    let radius = types[ptype as usize].radius;
                    let mut rng = SplitMix64(g.seed);
                    let mut placed = 0u64;
                    'fill: for iz in 0..g.counts[2] {
                        for iy in 0..g.counts[1] {
                            for ix in 0..g.counts[0] {
                                if placed == count {
                                    break 'fill;
                                }
                                let idx = [ix, iy, iz];
                                let mut pos = [0.0; 3];
                                for k in 0..3 {
                                    // Jitter stays inside the free gap, so a grid
                                    // that starts without overlaps keeps none.
                                    let gap = (spacing[k] - 2.0 * radius).max(0.0);
                                    let off = g.jitter * gap * 0.5 * (2.0 * rng.next_f64() - 1.0);
                                    pos[k] = origin[k] + spacing[k] * idx[k] as f64 + off;
                                }
                                let mut v = vel;
                                if vj > 0.0 {
                                    for c in v.iter_mut() {
                                        *c += vj * (2.0 * rng.next_f64() - 1.0);
                                    }
                                }
                                let orientation = if g.random_orientation {
                                    random_rotation(&mut rng, orientation)
                                } else {
                                    orientation
                                };
                                particles.push(ParticleInit {
                                    ptype,
                                    pos,
                                    vel: v,
                                    orientation,
                                    angvel,
                                });
                                origin_of.push((pi, placed));
                                placed += 1;
                            }
                        }
                    }
                }
                (None, Some(list)) => {
                    if p.count.is_some() {
                        return Err(self.bad(
                            field("count"),
                            p.count.unwrap_or(0),
                            "count belongs to grid placement",
                        ));
                    }
                    if list.is_empty() {
                        return Err(self.bad(
                            field("list"),
                            "[]",
                            "must hold at least one particle",
                        ));
                    }
                    for (k, e) in list.iter().enumerate() {
                        let f = |x: &str| format!("particles[{pi}].list[{k}].{x}");
                        particles.push(ParticleInit {
                            ptype,
                            pos: self.finite3(&f("position"), e.position)?,
                            vel: self.finite3(&f("velocity"), e.velocity.unwrap_or(vel))?,
                            orientation: self.unit_quat(
                                &f("orientation"),
                                e.orientation.unwrap_or(orientation),
                            )?,
                            angvel: self.finite3(
                                &f("angular_velocity"),
                                e.angular_velocity.unwrap_or(angvel),
                            )?,
                        });
                        origin_of.push((pi, k as u64));
                    }
                }
                _ => {
                    return Err(self.bad(
                        format!("particles[{pi}]"),
                        format!("type = \"{}\"", p.type_name),
                        "give exactly one of grid or list",
                    ))
                }
            }
        }
        if particles.is_empty() {
            return Err(self.bad(
                "particles",
                "[]",
                "a scene needs at least one [[particles]] block",
            ));
        }

        // `orientation` turns the shape as the scene gives it; the engine
        // carries the principal frame's.
        for p in particles.iter_mut() {
            if let Some((_, r)) = principal.iter().find(|(t, _)| *t == p.ptype as usize) {
                let q = |a: [f64; 4]| glam::DQuat::from_xyzw(a[1], a[2], a[3], a[0]);
                let c = (q(p.orientation) * q(*r)).normalize();
                p.orientation = [c.w, c.x, c.y, c.z];
            }
        }

        // Particles against walls: none may start behind or inside a wall.
        for (idx, p) in particles.iter().enumerate() {
            let ty = &types[p.ptype as usize];
            let r = ty.radius;
            for w in &walls {
                let d: f64 = (0..3).map(|k| (p.pos[k] - w.point[k]) * w.normal[k]).sum();
                // A polyhedron's reach towards the wall is its lowest vertex.
                let reach = if ty.shape == 0 {
                    r
                } else {
                    let q = p.orientation;
                    let rot = glam::DQuat::from_xyzw(q[1], q[2], q[3], q[0]);
                    let n = glam::DVec3::from_array(w.normal);
                    shapes[ty.shape as usize - 1]
                        .vertices
                        .iter()
                        .map(|v| -n.dot(rot * glam::DVec3::from_array(*v)))
                        .fold(f64::NEG_INFINITY, f64::max)
                };
                if d < reach {
                    let (block, k) = origin_of[idx];
                    let what = if d < 0.0 {
                        "lies outside the world, behind"
                    } else {
                        "overlaps"
                    };
                    return Err(self.bad(
                        format!("particles[{block}] (particle {k} of the block, id {idx})"),
                        format!("position {}", fmt3(p.pos)),
                        format!(
                            "{what} wall `{}` (distance {d:.4e} m, radius {r:.4e} m)",
                            w.name
                        ),
                    ));
                }
            }
        }

        // Particles against mesh walls, by the kernels' own contact tests.
        let reach = types.iter().map(|t| t.radius).fold(0.0, f64::max);
        let mesh_grid = crate::scene::mesh::MeshGrid::build(&meshes, reach);
        if !meshes.is_empty() {
            use blaze_kernels::forces::MeshView;
            use blaze_kernels::query::{
                contact_polyhedron_triangle, contact_sphere_triangle, Pose,
            };
            use blaze_kernels::Rotation;
            let mesh = &mesh_grid;
            let view = MeshView {
                triangles: &mesh.triangles,
                grid: mesh.grid,
                cells: &mesh.cells,
                items: &mesh.items,
            };
            let kshapes: Vec<blaze_kernels::shape::ConvexShape<f64>> =
                shapes.iter().map(|h| h.to_kernel()).collect();
            for (idx, p) in particles.iter().enumerate() {
                let ty = &types[p.ptype as usize];
                let pos = glam::DVec3::from_array(p.pos);
                let [w, x, y, z] = p.orientation;
                let pose = Pose {
                    pos,
                    rot: glam::DQuat::from_wxyz(w, x, y, z),
                };
                for &t in view.near(pos) {
                    let tri = &mesh.triangles[t as usize];
                    let mut hit = false;
                    if ty.shape == 0 {
                        hit = contact_sphere_triangle(pos, ty.radius, tri).is_some();
                    } else if let Some(sh) = kshapes.get(ty.shape as usize - 1) {
                        contact_polyhedron_triangle(sh, &pose, tri, |_| hit = true);
                    }
                    if hit {
                        let (block, k) = origin_of[idx];
                        let wall = meshes
                            .iter()
                            .find(|m| m.wall_index == tri.wall as usize)
                            .map(|m| m.name.as_str())
                            .unwrap_or("?");
                        return Err(self.bad(
                            format!("particles[{block}] (particle {k} of the block, id {idx})"),
                            format!("position {}", fmt3(p.pos)),
                            format!("overlaps mesh wall `{wall}` (triangle {t})"),
                        ));
                    }
                }
            }
        }

        // Time.
        let sim = &s.simulation;
        let gravity = self.finite3("simulation.gravity", sim.gravity)?;
        let drag = self.non_negative("simulation.drag", sim.drag)?;
        let narrow_phase = match &sim.narrow_phase {
            None => crate::engine::model::NarrowPhase::Auto,
            Some(v) => crate::engine::model::NarrowPhase::parse(v).ok_or_else(|| {
                self.bad(
                    "simulation.narrow_phase",
                    format!("{v:?}"),
                    "must be \"flat\", \"dynamic\", \"split\" or \"auto\"",
                )
            })?,
        };
        if sim.sort_interval == 0 {
            return Err(self.bad("simulation.sort_interval", 0, "must be at least 1"));
        }
        let dt_safety = sim.dt_safety;
        if !(dt_safety > 0.0 && dt_safety <= 1.0) {
            return Err(self.bad("simulation.dt_safety", dt_safety, "must lie in (0, 1]"));
        }
        let wall_names: Vec<String> = walls
            .iter()
            .map(|w| w.name.clone())
            .chain(meshes.iter().map(|m| m.name.clone()))
            .collect();
        let (dt_crit, crit_pair) = critical_step(&types, &pair_params, &wall_names, &wall_params);
        let dt = match &sim.dt {
            DtSpec::Seconds(dt) => {
                let dt = self.positive("simulation.dt", *dt)?;
                if dt > dt_crit && !opts.force_dt {
                    return Err(self.bad(
                        "simulation.dt",
                        dt,
                        format!(
                            "exceeds the critical time step {dt_crit:.4e} s of {crit_pair}; the explicit scheme would \
                             blow up. Use dt = \"auto\" ({:.4e} s at dt_safety = {dt_safety}) or pass --force-dt",
                            dt_safety * dt_crit
                        ),
                    ));
                }
                dt
            }
            DtSpec::Word(w) if w == "auto" => dt_safety * dt_crit,
            DtSpec::Word(w) => {
                return Err(self.bad(
                    "simulation.dt",
                    format!("\"{w}\""),
                    "must be a number of seconds or \"auto\"",
                ))
            }
        };
        let steps = match (sim.duration, sim.steps) {
            (Some(d), None) => {
                let d = self.positive("simulation.duration", d)?;
                (d / dt).round().max(1.0) as u64
            }
            (None, Some(n)) if n > 0 => n,
            (None, Some(n)) => return Err(self.bad("simulation.steps", n, "must be at least 1")),
            _ => {
                return Err(self.bad(
                    "simulation",
                    "duration/steps",
                    "give exactly one of duration or steps",
                ))
            }
        };

        // Grid.
        let max_radius = types.iter().map(|t| t.radius).fold(0.0, f64::max);
        let cell_size = match s.grid.cell_size {
            Some(c) => {
                let c = self.positive("grid.cell_size", c)?;
                if c < 2.0 * max_radius {
                    return Err(self.bad(
                        "grid.cell_size",
                        c,
                        format!(
                            "must be at least the largest bounding diameter {:.4e} m",
                            2.0 * max_radius
                        ),
                    ));
                }
                c
            }
            None => 2.0 * max_radius,
        };
        let discharge = match &s.discharge {
            None => None,
            Some(d) => {
                if !d.z.is_finite() {
                    return Err(self.bad("discharge.z", d.z, "must be finite"));
                }
                let window = self.positive("discharge.window", d.window)?;
                Some(Discharge {
                    z: d.z,
                    remove: d.remove,
                    window,
                })
            }
        };
        let domain = match (s.grid.domain_min, s.grid.domain_max) {
            (Some(lo), Some(hi)) => {
                let lo = self.finite3("grid.domain_min", lo)?;
                let hi = self.finite3("grid.domain_max", hi)?;
                if !(0..3).all(|k| lo[k] < hi[k]) {
                    return Err(self.bad(
                        "grid.domain_max",
                        fmt3(hi),
                        "must exceed domain_min on every axis",
                    ));
                }
                (lo, hi)
            }
            (None, None) => {
                let extra: Vec<[f64; 3]> = meshes
                    .iter()
                    .flat_map(|m| m.triangles.iter().flatten().copied())
                    .chain(discharge.iter().map(|d| {
                        let p = particles.first().map(|p| p.pos).unwrap_or([0.0; 3]);
                        [p[0], p[1], d.z - cell_size]
                    }))
                    .collect();
                default_domain(&particles, &walls, &s.wall, &extra, cell_size)
            }
            _ => {
                return Err(self.bad(
                    "grid",
                    "domain",
                    "give both domain_min and domain_max, or neither",
                ))
            }
        };

        // Outputs.
        let out = &s.output;
        if out.stats_interval == 0 {
            return Err(self.bad("output.stats_interval", 0, "must be at least 1"));
        }
        let stats = match &out.stats {
            None => StatKind::ALL
                .iter()
                .copied()
                .filter(|k| *k != StatKind::Discharge || discharge.is_some())
                .collect(),
            Some(names) => {
                let mut v = Vec::new();
                for (i, n) in names.iter().enumerate() {
                    let k = StatKind::from_name(n).ok_or_else(|| {
                        self.bad(
                            format!("output.stats[{i}]"),
                            format!("\"{n}\""),
                            format!(
                                "unknown statistic (known: {:?})",
                                StatKind::ALL.iter().map(|k| k.name()).collect::<Vec<_>>()
                            ),
                        )
                    })?;
                    if k == StatKind::Discharge && discharge.is_none() {
                        return Err(self.bad(
                            format!("output.stats[{i}]"),
                            format!("\"{n}\""),
                            "needs a [discharge] section",
                        ));
                    }
                    if !v.contains(&k) {
                        v.push(k);
                    }
                }
                v
            }
        };
        for (f, v) in [
            ("output.frame_interval", out.frame_interval),
            ("output.vtk_interval", out.vtk_interval),
        ] {
            if v == Some(0) {
                return Err(self.bad(f, 0, "must be at least 1"));
            }
        }
        let mut render = crate::io::render::RenderSpec::framing(domain.0, domain.1);
        let r = &s.render;
        if let Some(v) = r.eye {
            render.eye = self.finite3("render.eye", v)?;
        }
        if let Some(v) = r.look_at {
            render.look_at = self.finite3("render.look_at", v)?;
        }
        if let Some(v) = r.up {
            render.up = self.finite3("render.up", v)?;
        }
        if let Some(v) = r.fov {
            if !(v > 0.0 && v < 170.0) {
                return Err(self.bad("render.fov", v, "must lie in (0, 170) degrees"));
            }
            render.fov = v;
        }
        for (f, v, slot) in [
            ("render.width", r.width, &mut render.width),
            ("render.height", r.height, &mut render.height),
        ] {
            if let Some(v) = v {
                if !(1..=16384).contains(&v) {
                    return Err(self.bad(f, v, "must lie in 1..=16384 pixels"));
                }
                *slot = v;
            }
        }
        if let Some(c) = &r.color {
            render.color = c
                .parse()
                .map_err(|e: String| self.bad("render.color", format!("\"{c}\""), e))?;
        }
        if let Some(l) = r.layers {
            if l == 0 {
                return Err(self.bad("render.layers", 0, "must be at least 1"));
            }
            render.layers = l;
        }
        if let Some(v) = r.speed_max {
            render.speed_max = self.non_negative("render.speed_max", v)?;
        }
        let mut trace: Vec<u32> = Vec::new();
        for (i, &id) in out.trace.iter().chain(opts.trace.iter()).enumerate() {
            if id >= particles.len() as u64 {
                let field = if i < out.trace.len() {
                    format!("output.trace[{i}]")
                } else {
                    "--trace".to_string()
                };
                return Err(self.bad(
                    field,
                    id,
                    format!(
                        "no such particle: ids run from 0 to {}",
                        particles.len() - 1
                    ),
                ));
            }
            if !trace.contains(&(id as u32)) {
                trace.push(id as u32);
            }
        }

        let friction = pair_params
            .iter()
            .chain(wall_params.iter())
            .any(|p| p.mu > 0.0 && p.gamma > 0.0);
        let spinning = particles.iter().any(|p| p.angvel.iter().any(|w| *w != 0.0));
        let polyhedra = !shapes.is_empty();
        let flags = ModelFlags {
            friction,
            drag: drag > 0.0,
            rotation: friction || spinning || polyhedra,
            polyhedra,
        };

        Ok(Model {
            name: sim.name.clone().unwrap_or_else(|| "scene".to_string()),
            types,
            shapes,
            materials,
            pair_params,
            walls,
            meshes,
            mesh_grid,
            discharge,
            wall_params,
            gravity,
            drag,
            dt,
            dt_critical: dt_crit,
            steps,
            start_step: 0,
            sort_interval: sim.sort_interval,
            narrow_phase,
            cell_size,
            domain,
            particles,
            stats_interval: out.stats_interval,
            frame_interval: out.frame_interval,
            vtk_interval: out.vtk_interval,
            render,
            stats,
            trace,
            flags,
            scene_text: String::new(),
            source: String::new(),
        })
    }
}

/// Smallest critical step over every type-type and wall-type contact, and a
/// description of the pair that sets it.
pub fn critical_step(
    types: &[TypeDef],
    pairs: &[ContactParams<f64>],
    wall_names: &[String],
    wall_params: &[ContactParams<f64>],
) -> (f64, String) {
    let n = types.len();
    let mut best = (f64::INFINITY, String::from("no contact"));
    // A polyhedron's contacts lie off its centre, up to its bounding radius:
    // a normal spring k there turns it with stiffness up to k R^2 about its
    // weakest axis, a mode of mass I_min / R^2 that can be lighter than m.
    let modal = |t: &TypeDef| {
        if t.shape == 0 {
            t.mass
        } else {
            let i_min = t.inertia.iter().cloned().fold(f64::INFINITY, f64::min);
            t.mass.min(i_min / (t.radius * t.radius))
        }
    };
    for a in 0..n {
        for b in a..n {
            let p = &pairs[a * n + b];
            let m = closed_form::effective_mass(modal(&types[a]), modal(&types[b]));
            let dt = closed_form::critical_time_step(
                p.kn,
                m,
                closed_form::damping_ratio(p.eta, p.kn, m),
            );
            if dt < best.0 {
                best = (dt, format!("contact {} x {}", types[a].name, types[b].name));
            }
        }
    }
    for (w, wall) in wall_names.iter().enumerate() {
        for (t, ty) in types.iter().enumerate() {
            let Some(p) = wall_params.get(w * n + t) else {
                continue;
            };
            let m = modal(ty);
            let dt = closed_form::critical_time_step(
                p.kn,
                m,
                closed_form::damping_ratio(p.eta, p.kn, m),
            );
            if dt < best.0 {
                best = (dt, format!("contact {} x wall {}", ty.name, wall));
            }
        }
    }
    best
}

/// The grid domain when a scene does not give one: the boxes' extents and
/// the initial particles, padded by two cells. Particles that leave it are
/// clamped into border cells, which costs time but loses no contact.
fn default_domain(
    particles: &[ParticleInit],
    walls: &[WallPlane],
    specs: &[WallSpec],
    extra: &[[f64; 3]],
    cell: f64,
) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in extra {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    for p in particles {
        for k in 0..3 {
            lo[k] = lo[k].min(p.pos[k]);
            hi[k] = hi[k].max(p.pos[k]);
        }
    }
    for w in walls {
        if let Some(spec) = specs.get(w.wall_index) {
            if let (Some(min), Some(max)) = (spec.min, spec.max) {
                for k in 0..3 {
                    lo[k] = lo[k].min(min[k]);
                    hi[k] = hi[k].max(max[k]);
                }
            }
        }
    }
    for k in 0..3 {
        lo[k] -= 2.0 * cell;
        hi[k] += 2.0 * cell;
    }
    (lo, hi)
}

/// Deterministic jitter source (SplitMix64), so a seed reproduces a scene
/// on any machine.
pub struct SplitMix64(pub u64);

/// A rotation uniform over SO(3) (Shoemake's method), applied after `then`
/// (both w-x-y-z).
fn random_rotation(rng: &mut SplitMix64, then: [f64; 4]) -> [f64; 4] {
    let (u1, u2, u3) = (rng.next_f64(), rng.next_f64(), rng.next_f64());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let r = glam::DQuat::from_xyzw(
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    );
    let t = glam::DQuat::from_xyzw(then[1], then[2], then[3], then[0]);
    let q = (r * t).normalize();
    [q.w, q.x, q.y, q.z]
}

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}
