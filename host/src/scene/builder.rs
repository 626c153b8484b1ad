//! A scene builder that writes scene TOML text: tests, validation cases and
//! benchmarks describe scenes with typed, chainable calls and still go
//! through the real parser ([`super::parse_scene`]), so what they check is
//! what a scene file gives.
//!
//! It owns the spelling of scenes in Rust, not their meaning: nothing here
//! checks a value (a failure-mode test may build a zero density on
//! purpose), and [`SceneBuilder::raw`] and the sections' own `raw` append
//! text verbatim for input the typed calls cannot spell, such as an unknown
//! field. Numbers are written in Rust's shortest round-trip form, so the
//! parsed `f64` is the one given.
//!
//! ```
//! use blaze_host::scene::builder::{Contact, Particles, SceneBuilder, Wall};
//! let text = SceneBuilder::new()
//!     .dt(1.0e-5)
//!     .steps(50)
//!     .material("glass")
//!     .contact("glass", "glass", Contact::linear(1.0e4).restitution(0.5))
//!     .sphere_type("bead", 0.005, 2500.0, "glass")
//!     .wall(Wall::floor("glass"))
//!     .particles(Particles::list("bead").at([0.0, 0.0, 0.01]))
//!     .to_toml();
//! assert!(text.contains("stiffness = 10000.0"));
//! ```

use std::fmt::Write;

/// A TOML value as the builder writes it.
#[derive(Clone, Debug, PartialEq)]
enum Value {
    Float(f64),
    Int(u64),
    Bool(bool),
    Str(String),
    Array(Vec<Value>),
}

impl From<f64> for Value {
    fn from(x: f64) -> Self {
        Value::Float(x)
    }
}
impl From<u64> for Value {
    fn from(x: u64) -> Self {
        Value::Int(x)
    }
}
impl From<bool> for Value {
    fn from(x: bool) -> Self {
        Value::Bool(x)
    }
}
impl From<&str> for Value {
    fn from(x: &str) -> Self {
        Value::Str(x.to_string())
    }
}
impl<T: Into<Value>, const N: usize> From<[T; N]> for Value {
    fn from(xs: [T; N]) -> Self {
        Value::Array(xs.into_iter().map(Into::into).collect())
    }
}

/// A number TOML reads back as the same `f64`: Rust's `{:?}` is the
/// shortest text that round-trips, and TOML spells the non-finite values
/// in lower case.
fn number(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:?}")
    }
}

/// A basic TOML string: quotes, backslashes and control characters escaped.
fn quoted(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

impl Value {
    fn text(&self) -> String {
        match self {
            Value::Float(x) => number(*x),
            Value::Int(n) => n.to_string(),
            Value::Bool(b) => b.to_string(),
            Value::Str(s) => quoted(s),
            Value::Array(xs) => {
                let items: Vec<String> = xs.iter().map(Value::text).collect();
                format!("[{}]", items.join(", "))
            }
        }
    }
}

/// Keys and values in the order first set; setting a key again replaces
/// its value in place. Raw lines follow the keys verbatim.
#[derive(Clone, Debug, Default, PartialEq)]
struct Table {
    entries: Vec<(String, Value)>,
    raw: Vec<String>,
}

impl Table {
    fn set(&mut self, key: &str, value: impl Into<Value>) {
        let value = value.into();
        match self.entries.iter_mut().find(|(k, _)| k == key) {
            Some(entry) => entry.1 = value,
            None => self.entries.push((key.to_string(), value)),
        }
    }

    fn is_empty(&self) -> bool {
        self.entries.is_empty() && self.raw.is_empty()
    }

    /// `{ key = value, ... }`, for inline tables (one line, no raw lines).
    fn inline(&self) -> String {
        let items: Vec<String> = self
            .entries
            .iter()
            .map(|(k, v)| format!("{k} = {}", v.text()))
            .collect();
        format!("{{ {} }}", items.join(", "))
    }

    /// The body of a `[header]` or `[[header]]` section.
    fn write_body(&self, out: &mut String) {
        for (k, v) in &self.entries {
            let _ = writeln!(out, "{k} = {}", v.text());
        }
        for line in &self.raw {
            out.push_str(line);
            out.push('\n');
        }
    }

    fn write_section(&self, header: &str, out: &mut String) {
        let _ = writeln!(out, "[{header}]");
        self.write_body(out);
    }

    fn write_array_entry(&self, header: &str, out: &mut String) {
        let _ = writeln!(out, "[[{header}]]");
        self.write_body(out);
    }
}

/// A `[[contact]]` law, without its pair of materials (given to
/// [`SceneBuilder::contact`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Contact(Table);

impl Contact {
    /// The linear spring-dashpot of normal stiffness `stiffness` (N/m).
    pub fn linear(stiffness: f64) -> Self {
        let mut t = Table::default();
        t.set("stiffness", stiffness);
        Contact(t)
    }
    /// Hertz-Mindlin (`normal = "hertz"`, with history), from the
    /// materials' moduli.
    pub fn hertz() -> Self {
        let mut t = Table::default();
        t.set("normal", "hertz");
        t.set("tangential", "history");
        Contact(t)
    }
    pub fn restitution(mut self, e: f64) -> Self {
        self.0.set("restitution", e);
        self
    }
    pub fn damping_ratio(mut self, zeta: f64) -> Self {
        self.0.set("damping_ratio", zeta);
        self
    }
    pub fn damping(mut self, eta: f64) -> Self {
        self.0.set("damping", eta);
        self
    }
    pub fn friction(mut self, mu: f64) -> Self {
        self.0.set("friction", mu);
        self
    }
    pub fn tangential_damping(mut self, gamma: f64) -> Self {
        self.0.set("tangential_damping", gamma);
        self
    }
    /// A tangential spring with history (`tangential = "history"`).
    pub fn history(mut self) -> Self {
        self.0.set("tangential", "history");
        self
    }
    pub fn tangential_stiffness(mut self, kt: f64) -> Self {
        self.0.set("tangential_stiffness", kt);
        self
    }
    pub fn rolling_friction(mut self, mu_r: f64) -> Self {
        self.0.set("rolling_friction", mu_r);
        self
    }
    /// The rolling model: `"cdt"` or `"epsd2"`.
    pub fn rolling(mut self, model: &str) -> Self {
        self.0.set("rolling", model);
        self
    }
    /// A line written verbatim into the section (a deliberately bad field).
    pub fn raw(mut self, line: &str) -> Self {
        self.0.raw.push(line.to_string());
        self
    }
}

/// The geometry of a `[[particle_type]]`.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// A sphere of this radius.
    Sphere(f64),
    /// A built-in polyhedron (`"cube"`, `"hexagonal_prism"`, `"pebble32"`,
    /// ...) of this circumradius.
    Builtin(String, f64),
    /// A box of these half extents along x, y, z.
    Box([f64; 3]),
    /// The convex hull of a mesh file's vertices.
    Mesh(String),
}

/// A `[[particle_type]]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleType(Table);

impl ParticleType {
    pub fn new(name: &str, shape: Shape, density: f64, material: &str) -> Self {
        let mut t = Table::default();
        t.set("name", name);
        match shape {
            Shape::Sphere(r) => {
                t.set("shape", "sphere");
                t.set("radius", r);
            }
            Shape::Builtin(s, r) => {
                t.set("shape", s.as_str());
                t.set("radius", r);
            }
            Shape::Box(h) => {
                t.set("shape", "box");
                t.set("half_extents", h);
            }
            Shape::Mesh(file) => {
                t.set("shape", "mesh");
                t.set("file", file.as_str());
            }
        }
        t.set("density", density);
        t.set("material", material);
        ParticleType(t)
    }
    /// `"mesh"` shapes: the factor on the file's coordinates.
    pub fn scale(mut self, s: f64) -> Self {
        self.0.set("scale", s);
        self
    }
}

/// A `[[wall]]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Wall(Table);

impl Wall {
    fn kind(kind: &str, material: &str) -> Table {
        let mut t = Table::default();
        t.set("kind", kind);
        t.set("material", material);
        t
    }
    /// A plane through `point`, particles on the side `normal` points to.
    pub fn plane(point: [f64; 3], normal: [f64; 3], material: &str) -> Self {
        let mut t = Self::kind("plane", material);
        t.set("point", point);
        t.set("normal", normal);
        Wall(t)
    }
    /// The plane z = 0, particles above it.
    pub fn floor(material: &str) -> Self {
        Self::plane([0.0; 3], [0.0, 0.0, 1.0], material)
    }
    /// A closed box whose inside is `min`..`max`.
    pub fn boxed(min: [f64; 3], max: [f64; 3], material: &str) -> Self {
        let mut t = Self::kind("box", material);
        t.set("min", min);
        t.set("max", max);
        Wall(t)
    }
    /// A triangle mesh from `file`, relative to the scene file.
    pub fn mesh(file: &str, material: &str) -> Self {
        let mut t = Self::kind("mesh", material);
        t.set("file", file);
        Wall(t)
    }
    /// A hopper of inner width `bin` and walls `height` high, its outlet of
    /// size `outlet` centred on `outlet_centre`.
    pub fn hopper(
        outlet_centre: [f64; 3],
        bin: [f64; 2],
        outlet: [f64; 2],
        height: f64,
        material: &str,
    ) -> Self {
        let mut t = Self::kind("hopper", material);
        t.set("outlet_centre", outlet_centre);
        t.set("bin", bin);
        t.set("outlet", outlet);
        t.set("height", height);
        Wall(t)
    }
    /// The name messages give the wall.
    pub fn named(mut self, name: &str) -> Self {
        self.0.set("name", name);
        self
    }
    /// Box: leave out the z+ face.
    pub fn open_top(mut self) -> Self {
        self.0.set("open_top", true);
        self
    }
    /// Mesh: the factor on the file's coordinates.
    pub fn scale(mut self, s: f64) -> Self {
        self.0.set("scale", s);
        self
    }
    /// Mesh: added to the scaled coordinates.
    pub fn offset(mut self, o: [f64; 3]) -> Self {
        self.0.set("offset", o);
        self
    }
    /// Hopper: height of the converging section.
    pub fn converging_height(mut self, h: f64) -> Self {
        self.0.set("converging_height", h);
        self
    }
    /// Hopper with a flat bottom: its tilt about y (degrees).
    pub fn bottom_angle(mut self, deg: f64) -> Self {
        self.0.set("bottom_angle", deg);
        self
    }
    /// Hopper: the gate opens; mesh: the mesh disappears, at time `t`.
    pub fn gate_open(mut self, t: f64) -> Self {
        self.0.set("gate_open", t);
        self
    }
}

/// One entry of a `list` placement.
#[derive(Clone, Debug, PartialEq)]
pub struct Particle(Table);

impl Particle {
    pub fn at(position: [f64; 3]) -> Self {
        let mut t = Table::default();
        t.set("position", position);
        Particle(t)
    }
    pub fn velocity(mut self, v: [f64; 3]) -> Self {
        self.0.set("velocity", v);
        self
    }
    /// A quaternion (w, x, y, z), normalised on load.
    pub fn orientation(mut self, q: [f64; 4]) -> Self {
        self.0.set("orientation", q);
        self
    }
    pub fn angular_velocity(mut self, w: [f64; 3]) -> Self {
        self.0.set("angular_velocity", w);
        self
    }
}

/// A `[[particles]]` block: an explicit list or a regular grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Particles {
    block: Table,
    list: Vec<Particle>,
    grid: Option<Table>,
}

impl Particles {
    fn of(type_name: &str) -> Self {
        let mut block = Table::default();
        block.set("type", type_name);
        Particles {
            block,
            list: Vec::new(),
            grid: None,
        }
    }
    /// An explicit list, filled by [`Particles::at`] and [`Particles::with`].
    pub fn list(type_name: &str) -> Self {
        Self::of(type_name)
    }
    fn grid_of(type_name: &str, origin: [f64; 3], spacing: Value, counts: [u64; 3]) -> Self {
        let mut g = Table::default();
        g.set("origin", origin);
        g.set("spacing", spacing);
        g.set("counts", counts);
        Particles {
            grid: Some(g),
            ..Self::of(type_name)
        }
    }
    /// A grid from the centre `origin`, `spacing` apart, `counts` per axis.
    pub fn grid(type_name: &str, origin: [f64; 3], spacing: f64, counts: [u64; 3]) -> Self {
        Self::grid_of(type_name, origin, spacing.into(), counts)
    }
    /// A grid with a spacing per axis.
    pub fn grid_xyz(
        type_name: &str,
        origin: [f64; 3],
        spacing: [f64; 3],
        counts: [u64; 3],
    ) -> Self {
        Self::grid_of(type_name, origin, spacing.into(), counts)
    }
    /// A particle at rest at `position`, added to the list.
    pub fn at(self, position: [f64; 3]) -> Self {
        self.with(Particle::at(position))
    }
    /// A particle added to the list.
    pub fn with(mut self, p: Particle) -> Self {
        self.list.push(p);
        self
    }
    fn set_grid(mut self, key: &str, value: impl Into<Value>) -> Self {
        self.grid.get_or_insert_with(Table::default).set(key, value);
        self
    }
    /// Grid: random offsets, as a fraction of half the free gap.
    pub fn jitter(self, j: f64) -> Self {
        self.set_grid("jitter", j)
    }
    /// Grid: random velocities up to this much per axis.
    pub fn velocity_jitter(self, v: f64) -> Self {
        self.set_grid("velocity_jitter", v)
    }
    /// Grid: each particle turned at random.
    pub fn random_orientation(self, on: bool) -> Self {
        self.set_grid("random_orientation", on)
    }
    /// Grid: the seed of the jitters and orientations.
    pub fn seed(self, s: u64) -> Self {
        self.set_grid("seed", s)
    }
    /// Grid: only the first `n` points.
    pub fn count(mut self, n: u64) -> Self {
        self.block.set("count", n);
        self
    }
    /// Every particle's velocity (a list entry's own overrides it).
    pub fn velocity(mut self, v: [f64; 3]) -> Self {
        self.block.set("velocity", v);
        self
    }
    pub fn angular_velocity(mut self, w: [f64; 3]) -> Self {
        self.block.set("angular_velocity", w);
        self
    }
    pub fn orientation(mut self, q: [f64; 4]) -> Self {
        self.block.set("orientation", q);
        self
    }

    fn write(&self, out: &mut String) {
        let _ = writeln!(out, "[[particles]]");
        self.block.write_body(out);
        if let Some(g) = &self.grid {
            let _ = writeln!(out, "grid = {}", g.inline());
        }
        match self.list.as_slice() {
            [] => {}
            [one] => {
                let _ = writeln!(out, "list = [{}]", one.0.inline());
            }
            many => {
                out.push_str("list = [\n");
                for p in many {
                    let _ = writeln!(out, "  {},", p.0.inline());
                }
                out.push_str("]\n");
            }
        }
    }
}

/// The `[discharge]` plane.
#[derive(Clone, Debug, PartialEq)]
pub struct Discharge(Table);

impl Discharge {
    /// Particles whose centre falls below `z` count as discharged.
    pub fn below(z: f64) -> Self {
        let mut t = Table::default();
        t.set("z", z);
        Discharge(t)
    }
    /// Discharged particles leave the simulation.
    pub fn remove(mut self, on: bool) -> Self {
        self.0.set("remove", on);
        self
    }
    /// The flow-rate window (s).
    pub fn window(mut self, w: f64) -> Self {
        self.0.set("window", w);
        self
    }
}

/// A whole scene, written out by [`SceneBuilder::to_toml`] section by
/// section in the order of docs/scene-format.md.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneBuilder {
    simulation: Table,
    grid: Table,
    output: Table,
    discharge: Option<Discharge>,
    /// Names, with Young's modulus and Poisson's ratio where given.
    materials: Vec<(String, Option<(f64, f64)>)>,
    contacts: Vec<Table>,
    types: Vec<ParticleType>,
    walls: Vec<Wall>,
    particles: Vec<Particles>,
    raw: Vec<String>,
}

/// `[simulation]`, `[grid]` and `[output]` fields.
impl SceneBuilder {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn name(mut self, name: &str) -> Self {
        self.simulation.set("name", name);
        self
    }
    /// A fixed time step (s).
    pub fn dt(mut self, dt: f64) -> Self {
        self.simulation.set("dt", dt);
        self
    }
    /// `dt = "auto"`: a fraction of the critical step.
    pub fn dt_auto(mut self) -> Self {
        self.simulation.set("dt", "auto");
        self
    }
    pub fn dt_safety(mut self, f: f64) -> Self {
        self.simulation.set("dt_safety", f);
        self
    }
    pub fn duration(mut self, t: f64) -> Self {
        self.simulation.set("duration", t);
        self
    }
    pub fn steps(mut self, n: u64) -> Self {
        self.simulation.set("steps", n);
        self
    }
    pub fn gravity(mut self, g: [f64; 3]) -> Self {
        self.simulation.set("gravity", g);
        self
    }
    /// Quadratic air drag alpha (kg/m).
    pub fn drag(mut self, alpha: f64) -> Self {
        self.simulation.set("drag", alpha);
        self
    }
    pub fn sort_interval(mut self, n: u64) -> Self {
        self.simulation.set("sort_interval", n);
        self
    }
    /// `"flat"`, `"dynamic"`, `"split"` or `"auto"`.
    /// The largest impact speed expected (m/s), which bounds Hertz's step.
    pub fn impact_velocity(mut self, v: f64) -> Self {
        self.simulation.set("impact_velocity", v);
        self
    }

    /// The overlap guard's limit, a fraction of the radius.
    pub fn overlap_limit(mut self, f: f64) -> Self {
        self.simulation.set("overlap_limit", f);
        self
    }

    /// Contacts begin and end at steps (`simulation.contact_onset =
    /// "at_step"`, the paper's law), instead of inside them.
    pub fn contacts_at_step(mut self) -> Self {
        self.simulation.set("contact_onset", "at_step");
        self
    }

    pub fn contact_slots(mut self, n: u64) -> Self {
        self.simulation.set("contact_slots", n);
        self
    }

    pub fn narrow_phase(mut self, how: &str) -> Self {
        self.simulation.set("narrow_phase", how);
        self
    }
    /// The region the broad-phase grid covers.
    pub fn domain(mut self, min: [f64; 3], max: [f64; 3]) -> Self {
        self.grid.set("domain_min", min);
        self.grid.set("domain_max", max);
        self
    }
    pub fn cell_size(mut self, s: f64) -> Self {
        self.grid.set("cell_size", s);
        self
    }
    /// The neighbour list's skin (m).
    pub fn skin(mut self, s: f64) -> Self {
        self.grid.set("skin", s);
        self
    }
    /// The neighbour list's rebuild rule: `displacement` or `interval`.
    pub fn rebuild(mut self, rule: &str) -> Self {
        self.grid.set("rebuild", rule);
        self
    }
    pub fn stats_interval(mut self, n: u64) -> Self {
        self.output.set("stats_interval", n);
        self
    }
    pub fn frame_interval(mut self, n: u64) -> Self {
        self.output.set("frame_interval", n);
        self
    }
    pub fn vtk_interval(mut self, n: u64) -> Self {
        self.output.set("vtk_interval", n);
        self
    }
    /// Steps between checkpoints on the way.
    pub fn checkpoint_steps(mut self, n: u64) -> Self {
        self.output.set("checkpoint_interval", n);
        self
    }
    /// Wall time between checkpoints ("10 min", "300 s"), or "never".
    pub fn checkpoint_every(mut self, when: &str) -> Self {
        self.output.set("checkpoint_interval", when);
        self
    }
    /// Particle ids written to `trace.csv`.
    pub fn trace(mut self, ids: &[u64]) -> Self {
        let ids = ids.iter().map(|&i| Value::Int(i)).collect();
        self.output.set("trace", Value::Array(ids));
        self
    }
}

/// Materials, contact laws, types, walls, placements.
impl SceneBuilder {
    pub fn material(mut self, name: &str) -> Self {
        self.materials.push((name.to_string(), None));
        self
    }
    /// A material with Young's modulus (Pa) and Poisson's ratio (Hertz).
    pub fn elastic_material(mut self, name: &str, youngs: f64, poisson: f64) -> Self {
        self.materials
            .push((name.to_string(), Some((youngs, poisson))));
        self
    }
    /// The force law between materials `a` and `b`.
    pub fn contact(mut self, a: &str, b: &str, law: Contact) -> Self {
        let mut t = Table::default();
        t.set("materials", [a, b]);
        t.entries.extend(law.0.entries);
        t.raw = law.0.raw;
        self.contacts.push(t);
        self
    }
    pub fn particle_type(mut self, t: ParticleType) -> Self {
        self.types.push(t);
        self
    }
    /// A sphere type of `radius` (m) and `density` (kg/m^3).
    pub fn sphere_type(self, name: &str, radius: f64, density: f64, material: &str) -> Self {
        self.particle_type(ParticleType::new(
            name,
            Shape::Sphere(radius),
            density,
            material,
        ))
    }
    pub fn wall(mut self, w: Wall) -> Self {
        self.walls.push(w);
        self
    }
    pub fn particles(mut self, p: Particles) -> Self {
        self.particles.push(p);
        self
    }
    pub fn discharge(mut self, d: Discharge) -> Self {
        self.discharge = Some(d);
        self
    }
    /// Section text appended verbatim after everything else: input the
    /// typed calls cannot spell.
    pub fn raw(mut self, section: &str) -> Self {
        self.raw.push(section.to_string());
        self
    }
}

impl SceneBuilder {
    /// The scene as TOML text.
    pub fn to_toml(&self) -> String {
        let mut out = String::new();
        self.simulation.write_section("simulation", &mut out);
        self.write_settings(&mut out);
        for (name, elastic) in &self.materials {
            let _ = writeln!(out, "[[material]]\nname = {}", quoted(name));
            if let Some((y, nu)) = elastic {
                let _ = writeln!(out, "youngs_modulus = {y:?}\npoisson_ratio = {nu:?}");
            }
        }
        for c in &self.contacts {
            c.write_array_entry("contact", &mut out);
        }
        for t in &self.types {
            t.0.write_array_entry("particle_type", &mut out);
        }
        for w in &self.walls {
            w.0.write_array_entry("wall", &mut out);
        }
        for p in &self.particles {
            p.write(&mut out);
        }
        for r in &self.raw {
            out.push_str(r);
            if !r.ends_with('\n') {
                out.push('\n');
            }
        }
        out
    }

    /// The optional single sections, where given.
    fn write_settings(&self, out: &mut String) {
        if !self.grid.is_empty() {
            self.grid.write_section("grid", out);
        }
        if !self.output.is_empty() {
            self.output.write_section("output", out);
        }
        if let Some(d) = &self.discharge {
            d.0.write_section("discharge", out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{parse_scene, LoadOptions, Scene};

    fn bead_on_floor() -> SceneBuilder {
        SceneBuilder::new()
            .dt(1.0e-5)
            .steps(50)
            .gravity([0.0, 0.0, -9.81])
            .stats_interval(10)
            .material("glass")
            .contact(
                "glass",
                "glass",
                Contact::linear(1.0e4).restitution(0.5).friction(0.3),
            )
            .sphere_type("bead", 0.005, 2500.0, "glass")
            .wall(Wall::floor("glass"))
            .particles(
                Particles::list("bead").with(Particle::at([0.1, -0.2, 0.3]).velocity([
                    1.0 / 3.0,
                    0.0,
                    -2.5e-7,
                ])),
            )
    }

    #[test]
    fn a_built_scene_parses_with_its_values() {
        let text = bead_on_floor().to_toml();
        let scene = Scene::parse(&text, "builder", &LoadOptions::default()).expect("parses");
        let (m, output) = (scene.model, scene.output);
        assert_eq!((m.dt, m.steps, output.stats_interval), (1.0e-5, 50, 10));
        assert_eq!(m.gravity, [0.0, 0.0, -9.81]);
        assert_eq!((m.types[0].radius, m.types.len()), (0.005, 1));
        assert_eq!(m.walls.len(), 1);
        let p = &m.particles[0];
        assert_eq!(p.pos, [0.1, -0.2, 0.3]);
        assert_eq!(p.vel, [1.0 / 3.0, 0.0, -2.5e-7]);
    }

    #[test]
    fn numbers_round_trip_exactly() {
        for x in [1.0 / 3.0, 1e-300, 2.5e22, -0.0, 0.1 + 0.2, f64::MAX] {
            let parsed: f64 = toml::from_str::<toml::Table>(&format!("x = {}", number(x)))
                .expect("valid TOML")["x"]
                .as_float()
                .expect("a float");
            assert_eq!(parsed.to_bits(), x.to_bits(), "{x:?}");
        }
        assert_eq!(number(f64::INFINITY), "inf");
    }

    #[test]
    fn setting_a_field_again_replaces_it() {
        let text = bead_on_floor().dt(2.0e-5).to_toml();
        assert_eq!(text.matches("dt = ").count(), 1, "{text}");
        let m = parse_scene(&text, "builder", &LoadOptions::default()).expect("parses");
        assert_eq!(m.dt, 2.0e-5);
    }

    #[test]
    fn grids_lists_hoppers_and_discharge_parse() {
        let text = SceneBuilder::new()
            .dt_auto()
            .duration(0.1)
            .discharge(Discharge::below(-0.03).remove(true).window(0.05))
            .material("m")
            .contact("m", "m", Contact::linear(1.0e4).damping_ratio(0.2))
            .particle_type(ParticleType::new(
                "cube",
                Shape::Box([0.004; 3]),
                2500.0,
                "m",
            ))
            .wall(Wall::hopper([0.0; 3], [0.08, 0.08], [0.04, 0.04], 0.1, "m").gate_open(0.3))
            .particles(
                Particles::grid("cube", [-0.03, -0.03, 0.04], 0.012, [6, 6, 3])
                    .jitter(0.3)
                    .seed(3)
                    .count(100),
            )
            .particles(
                Particles::list("cube")
                    .at([0.0, 0.0, 0.2])
                    .at([0.0, 0.0, 0.25]),
            )
            .to_toml();
        let m = parse_scene(&text, "builder", &LoadOptions::default()).expect("parses");
        assert_eq!(m.particles.len(), 102);
        assert_eq!(m.particles[101].pos, [0.0, 0.0, 0.25]);
        assert!(m.discharge.is_some());
    }

    #[test]
    fn raw_lines_reach_the_parser() {
        let text = bead_on_floor()
            .contact(
                "glass",
                "glass",
                Contact::linear(1.0).restitution(0.5).raw("stifness = 3.0"),
            )
            .to_toml();
        let e = parse_scene(&text, "bad.toml", &LoadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("stifness"), "{e}");
    }

    #[test]
    fn strings_are_escaped() {
        assert_eq!(quoted("a\"b\\c"), r#""a\"b\\c""#);
    }
}
