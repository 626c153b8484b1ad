//! `blaze bench`: the paper's Fig. 16 gravity packing, with spheres, at
//! chosen sizes. Throughput is particle-steps per second over timed steps
//! after a warm-up; phase shares come from the backend's own timers.

use std::time::Instant;

use crate::backend::cuda::{CudaBackend, Layout};
use crate::backend::{Backend, PhaseTimes};
use crate::engine::model::{Model, NarrowPhase};
use crate::engine::sim::{build_backend_unchecked, gpu_available, Device, Precision};
use crate::error::Result;
use crate::scene::builder::{Contact, ParticleType, Particles, SceneBuilder, Shape, Wall};
use crate::scene::SplitMix64;
use crate::scene::{parse_scene, LoadOptions};

/// The benchmark scene: glass beads of 1 cm diameter on a jittered grid
/// with spacing 1.2 d and random velocities up to 0.5 m/s per axis, in a
/// closed box with 3 cm of headroom, falling under gravity. The random
/// velocities make collisions start at once rather than only at the floor.
pub fn packing_scene(n: usize) -> String {
    packing_scene_of(n, BenchShape::Sphere, Packing::Loose)
}

/// The particle shape of a benchmark packing; polyhedra have the spheres'
/// bounding radius.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchShape {
    Sphere,
    /// The paper's 8-face polyhedron (hexagonal prism).
    Polyhedron,
    /// 16 triangular faces (10 vertices, 24 edges).
    Pebble16,
    /// 32 triangular faces (18 vertices, 48 edges).
    Pebble32,
}

impl BenchShape {
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "sphere" => BenchShape::Sphere,
            "polyhedron" | "prism8" => BenchShape::Polyhedron,
            "pebble16" => BenchShape::Pebble16,
            "pebble32" => BenchShape::Pebble32,
            _ => return None,
        })
    }

    /// The scene's shape name.
    fn builtin(self) -> &'static str {
        match self {
            BenchShape::Sphere => "sphere",
            BenchShape::Polyhedron => "hexagonal_prism",
            BenchShape::Pebble16 => "pebble16",
            BenchShape::Pebble32 => "pebble32",
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            BenchShape::Sphere => "spheres",
            BenchShape::Polyhedron => "8-face prisms",
            BenchShape::Pebble16 => "16-face pebbles",
            BenchShape::Pebble32 => "32-face pebbles",
        }
    }
}

/// How the benchmark's particles start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packing {
    /// A jittered grid at 1.2 bounding diameters with random velocities: a
    /// loose, colliding fall.
    Loose,
    /// At rest, turned at random, on a lattice at 0.9 bounding diameters:
    /// a dense bed whose bounding spheres overlap their six nearest
    /// neighbours' and whose shapes press into some of them from the first
    /// step.
    Dense,
}

impl Packing {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "loose" => Some(Packing::Loose),
            "dense" => Some(Packing::Dense),
            _ => None,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Packing::Loose => "loose fall",
            Packing::Dense => "dense bed",
        }
    }
}

/// The benchmark's tangential law.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchLaw {
    /// Eq. 3, no memory (the paper's).
    Viscous,
    /// A tangential spring with history: the contact store.
    History,
    /// History and the `cdt` rolling torque (mu_r = 0.1, spheres).
    Rolling,
}

impl BenchLaw {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "viscous" => Some(BenchLaw::Viscous),
            "history" => Some(BenchLaw::History),
            "rolling" => Some(BenchLaw::Rolling),
            _ => None,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            BenchLaw::Viscous => "viscous",
            BenchLaw::History => "history",
            BenchLaw::Rolling => "history + rolling",
        }
    }

    fn contact(self, mu: f64) -> Contact {
        let law = Contact::linear(1.0e4).restitution(0.5).friction(mu);
        match self {
            BenchLaw::Viscous => law,
            BenchLaw::History => law.history(),
            BenchLaw::Rolling => law.history().rolling_friction(0.1),
        }
    }
}

/// The benchmark packing of `n` particles of `shape`.
pub fn packing_scene_of(n: usize, shape: BenchShape, packing: Packing) -> String {
    packing_builder(n, shape, packing).to_toml()
}

/// [`packing_scene_of`] as a builder, for variants of it.
pub fn packing_builder(n: usize, shape: BenchShape, packing: Packing) -> SceneBuilder {
    packing_with_law(n, shape, packing, BenchLaw::Viscous.contact(0.4))
}

/// The benchmark particles' (bounding) radius, m.
pub const BENCH_RADIUS: f64 = 0.005;

/// The benchmark packing with the contact law `law` on every contact.
fn packing_with_law(n: usize, shape: BenchShape, packing: Packing, law: Contact) -> SceneBuilder {
    let nx = ((n as f64 / 2.0).cbrt().ceil() as usize).max(1);
    let nz = n.div_ceil(nx * nx);
    let r = BENCH_RADIUS;
    let (spacing, jitter, velocity, random) = match packing {
        Packing::Loose => ([0.012; 3], 0.5, 0.5, false),
        Packing::Dense => ([1.8 * r; 3], 0.0, 0.0, shape != BenchShape::Sphere),
    };
    let margin = 0.01;
    let w = [0, 1].map(|k| nx as f64 * spacing[k] + 2.0 * margin);
    let h = nz as f64 * spacing[2] + 2.0 * margin + 0.03;
    let (nx, nz) = (nx as u64, nz as u64);
    let bead = ParticleType::new(
        "bead",
        Shape::Builtin(shape.builtin().into(), r),
        2500.0,
        "glass",
    );
    let grid = Particles::grid_xyz(
        "bead",
        spacing.map(|s| margin + s / 2.0),
        spacing,
        [nx, nx, nz],
    )
    .jitter(jitter)
    .seed(7)
    .velocity_jitter(velocity)
    .random_orientation(random)
    .count(n as u64);
    SceneBuilder::new()
        .name(&format!("bench-packing-{n}"))
        .dt_auto()
        .steps(1000000)
        .stats_interval(1000000)
        .material("glass")
        .material("steel")
        .contact("glass", "glass", law.clone())
        .contact("glass", "steel", law)
        .particle_type(bead)
        .wall(Wall::boxed([0.0; 3], [w[0], w[1], h], "steel").named("bin"))
        .particles(grid)
}

#[derive(Clone, Debug)]
pub struct BenchResult {
    pub device: String,
    pub scene: String,
    /// The polyhedron narrow phase that ran: flat or dynamic.
    pub narrow_phase: String,
    pub n: usize,
    pub steps: u64,
    pub wall_s: f64,
    pub steps_per_s: f64,
    pub particle_steps_per_s: f64,
    /// Particle contacts per particle at the end.
    pub coordination: f64,
    pub phases: PhaseTimes,
}

/// Timed steps for size `n` when the caller gives none: about 2e7
/// particle-steps, at least 10 and at most 1000 steps.
pub fn default_steps(n: usize) -> u64 {
    (2.0e7 / n as f64).clamp(10.0, 1000.0) as u64
}

pub fn bench_model(n: usize) -> Result<Model> {
    bench_model_of(n, BenchShape::Sphere, Packing::Loose)
}

pub fn bench_model_of(n: usize, shape: BenchShape, packing: Packing) -> Result<Model> {
    bench_model_with(n, shape, packing, BenchLaw::Viscous)
}

/// The benchmark packing under the tangential law `law` (mu = 0.4).
pub fn bench_model_with(
    n: usize,
    shape: BenchShape,
    packing: Packing,
    law: BenchLaw,
) -> Result<Model> {
    bench_model_skin(n, shape, packing, law, 0.0)
}

/// [`bench_model_with`] with a neighbour list whose skin is `skin_radii`
/// bounding radii (none at 0).
pub fn bench_model_skin(
    n: usize,
    shape: BenchShape,
    packing: Packing,
    law: BenchLaw,
    skin_radii: f64,
) -> Result<Model> {
    bench_model_onset(n, shape, packing, law, skin_radii, false)
}

/// [`bench_model_skin`] with contacts that begin and end at steps
/// (`simulation.contact_onset = "at_step"`) where `at_step`.
pub fn bench_model_onset(
    n: usize,
    shape: BenchShape,
    packing: Packing,
    law: BenchLaw,
    skin_radii: f64,
    at_step: bool,
) -> Result<Model> {
    let mut scene = packing_with_law(n, shape, packing, law.contact(0.4));
    if skin_radii > 0.0 {
        scene = scene.skin(skin_radii * BENCH_RADIUS);
    }
    if at_step {
        scene = scene.contacts_at_step();
    }
    parse_scene(
        &scene.to_toml(),
        &format!("<bench:packing-{n}>"),
        &LoadOptions::default(),
    )
}

/// What one benchmark runs.
#[derive(Clone, Copy, Debug)]
pub struct BenchSpec {
    pub n: usize,
    pub steps: u64,
    pub warmup: u64,
    pub device: Device,
    pub precision: Precision,
    pub shape: BenchShape,
    pub packing: Packing,
    pub narrow_phase: NarrowPhase,
    pub law: BenchLaw,
    /// The neighbour list's skin in bounding radii (0: no list).
    pub skin_radii: f64,
    /// Contacts begin and end at steps (`simulation.contact_onset`).
    pub at_step: bool,
}

/// Runs `warmup` untimed steps, then `steps` timed ones. On the GPU the
/// timed steps are measured with device events (and replay CUDA graphs,
/// except with the dynamic narrow phase); the phase shares come from
/// further steps launched one by one with an event between phases.
pub fn run_bench(spec: &BenchSpec) -> Result<BenchResult> {
    let BenchSpec {
        n,
        steps,
        warmup,
        device,
        precision,
        shape,
        packing,
        narrow_phase,
        law,
        skin_radii,
        at_step,
    } = *spec;
    let model = bench_model_onset(n, shape, packing, law, skin_radii, at_step)?
        .with_narrow_phase(narrow_phase)?;
    let mut scene = format!("gravity packing, {}, {}", shape.label(), packing.label());
    if law != BenchLaw::Viscous {
        scene.push_str(&format!(", {}", law.label()));
    }
    if skin_radii > 0.0 {
        scene.push_str(&format!(", skin {skin_radii} r"));
    }
    if at_step {
        scene.push_str(", at steps");
    }
    let on_gpu = device == Device::Gpu
        || (device == Device::Auto && precision == Precision::F32 && gpu_available());
    if on_gpu {
        if precision != Precision::F32 {
            return Err(crate::Error::BadOption {
                option: "--precision".into(),
                value: "f64".into(),
                reason: "the CUDA backend runs f32".into(),
            });
        }
        let mut b = CudaBackend::new(&model, Layout::Sorted)?;
        for _ in 0..warmup {
            b.step()?;
        }
        let wall = b.time_steps(steps)?.as_secs_f64();
        b.set_phase_timing(true);
        for _ in 0..steps.min(50) {
            b.step()?;
        }
        let st = b.stats()?;
        let narrow = if model.flags.polyhedra {
            b.narrow_phase_run().name()
        } else {
            "-"
        };
        return Ok(BenchResult {
            device: b.describe(),
            scene,
            narrow_phase: narrow.into(),
            n,
            steps,
            wall_s: wall,
            steps_per_s: steps as f64 / wall,
            particle_steps_per_s: n as f64 * steps as f64 / wall,
            coordination: st.coordination,
            phases: b.phase_times(),
        });
    }
    // The dense bed starts overlapping on purpose: no initial-overlap check.
    let mut b = build_backend_unchecked(&model, device, precision)?;
    for _ in 0..warmup {
        b.step()?;
    }
    b.reset_phase_times();
    let t = Instant::now();
    for _ in 0..steps {
        b.step()?;
    }
    let wall = t.elapsed().as_secs_f64();
    // A benchmark that blew up measures nothing: check the state is finite.
    let st = b.stats()?;
    // On the CPU the dynamic and split phases are the same split.
    let narrow = match (model.flags.polyhedra, crate::backend::cpu::splits(&model)) {
        (false, _) => "-",
        (true, true) if model.narrow_phase == NarrowPhase::Split => "split",
        (true, true) => "dynamic",
        (true, false) => "flat",
    };
    Ok(BenchResult {
        device: b.describe(),
        scene,
        narrow_phase: narrow.into(),
        n,
        steps,
        wall_s: wall,
        steps_per_s: steps as f64 / wall,
        particle_steps_per_s: n as f64 * steps as f64 / wall,
        coordination: st.coordination,
        phases: b.phase_times(),
    })
}

/// One of the paper's two ablations, measured on the GPU.
#[derive(Clone, Debug)]
pub struct Ablation {
    pub name: &'static str,
    pub n: usize,
    pub baseline: &'static str,
    pub baseline_s: f64,
    pub variant: &'static str,
    pub variant_s: f64,
}

impl Ablation {
    /// How many times slower the variant is.
    pub fn ratio(&self) -> f64 {
        self.variant_s / self.baseline_s
    }
}

/// The ablation scene: the benchmark packing without friction (the
/// unsorted and AoS kernels are built frictionless), with the particle
/// order shuffled so that scene order carries no spatial locality (the
/// grid placement shuffled before the scene is resolved, so the model is
/// built with that order and never rewritten).
pub fn ablation_model(n: usize) -> Result<Model> {
    let frictionless = Contact::linear(1.0e4).restitution(0.5);
    let text = packing_with_law(n, BenchShape::Sphere, Packing::Loose, frictionless).to_toml();
    let name = format!("<bench:ablation-{n}>");
    let placed = parse_scene(&text, &name, &LoadOptions::default())?;
    let mut list = placed.particles.clone();
    let mut rng = SplitMix64(99);
    for i in (1..list.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        list.swap(i, j);
    }
    placed.with_particles(list)
}

/// Sorted against unsorted state (whole steps), and structure-of-arrays
/// against array-of-structures (the contact kernel, the same sorted state).
pub fn run_ablations(n: usize, steps: u64, warmup: u64) -> Result<Vec<Ablation>> {
    let model = ablation_model(n)?;
    // Both variants launch kernel by kernel: graphs exist for the sorted
    // layout only and would flatter it.
    let mut sorted = CudaBackend::new(&model, Layout::Sorted)?;
    sorted.set_graphs(false);
    for _ in 0..warmup {
        sorted.step()?;
    }
    let t_sorted = sorted.time_steps(steps)?.as_secs_f64();
    let (t_soa, t_aos) = sorted.time_contact_layouts(steps as usize)?;
    drop(sorted);
    let mut unsorted = CudaBackend::new(&model, Layout::Unsorted)?;
    unsorted.set_graphs(false);
    for _ in 0..warmup {
        unsorted.step()?;
    }
    let t_unsorted = unsorted.time_steps(steps)?.as_secs_f64();
    let per = |t: f64| t / steps as f64;
    Ok(vec![
        Ablation {
            name: "sorting (whole step)",
            n,
            baseline: "sorted SoA",
            baseline_s: per(t_sorted),
            variant: "unsorted SoA",
            variant_s: per(t_unsorted),
        },
        Ablation {
            name: "layout (contact kernel)",
            n,
            baseline: "SoA",
            baseline_s: per(t_soa.as_secs_f64()),
            variant: "AoS",
            variant_s: per(t_aos.as_secs_f64()),
        },
    ])
}
