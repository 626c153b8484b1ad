//! `blaze bench`: the paper's Fig. 16 gravity packing, with spheres, at
//! chosen sizes. Throughput is particle-steps per second over timed steps
//! after a warm-up; phase shares come from the backend's own timers.

use std::time::Instant;

use crate::backend::cuda::{CudaBackend, Layout};
use crate::backend::{Backend, PhaseTimes};
use crate::error::Result;
use crate::model::Model;
use crate::scene::SplitMix64;
use crate::scene::{parse_scene, LoadOptions};
use crate::sim::{build_backend, gpu_available, Device, Precision};

/// The benchmark scene: glass beads of 1 cm diameter on a jittered grid
/// with spacing 1.2 d and random velocities up to 0.5 m/s per axis, in a
/// closed box with 3 cm of headroom, falling under gravity. The random
/// velocities make collisions start at once rather than only at the floor.
pub fn packing_scene(n: usize) -> String {
    packing_scene_of(n, BenchShape::Sphere)
}

/// The particle shape of a benchmark packing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchShape {
    Sphere,
    /// The paper's 8-face polyhedron (hexagonal prism), bounding radius 5 mm.
    Polyhedron,
}

/// The benchmark packing with spheres or with 8-face polyhedra of the same
/// bounding radius.
pub fn packing_scene_of(n: usize, shape: BenchShape) -> String {
    let nx = ((n as f64 / 2.0).cbrt().ceil() as usize).max(1);
    let nz = n.div_ceil(nx * nx);
    let (r, s) = (0.005, 0.012);
    let margin = 0.01;
    let w = nx as f64 * s + 2.0 * margin;
    let h = nz as f64 * s + 2.0 * margin + 0.03;
    format!(
        r#"[simulation]
name = "bench-packing-{n}"
dt = "auto"
steps = 1000000
[output]
stats_interval = 1000000
[[material]]
name = "glass"
[[material]]
name = "steel"
[[contact]]
materials = ["glass", "glass"]
stiffness = 1.0e4
restitution = 0.5
friction = 0.4
[[contact]]
materials = ["glass", "steel"]
stiffness = 1.0e4
restitution = 0.5
friction = 0.4
[[particle_type]]
name = "bead"
shape = "{shape_name}"
radius = {r}
density = 2500.0
material = "glass"
[[wall]]
name = "bin"
kind = "box"
min = [0.0, 0.0, 0.0]
max = [{w}, {w}, {h}]
material = "steel"
[[particles]]
type = "bead"
count = {n}
grid = {{ origin = [{o}, {o}, {o}], spacing = {s}, counts = [{nx}, {nx}, {nz}], jitter = 0.5, seed = 7, velocity_jitter = 0.5 }}
"#,
        o = margin + s / 2.0,
        shape_name = match shape {
            BenchShape::Sphere => "sphere",
            BenchShape::Polyhedron => "hexagonal_prism",
        }
    )
}

#[derive(Clone, Debug)]
pub struct BenchResult {
    pub device: String,
    pub scene: String,
    pub n: usize,
    pub steps: u64,
    pub wall_s: f64,
    pub steps_per_s: f64,
    pub particle_steps_per_s: f64,
    pub phases: PhaseTimes,
}

/// Timed steps for size `n` when the caller gives none: about 2e7
/// particle-steps, at least 10 and at most 1000 steps.
pub fn default_steps(n: usize) -> u64 {
    (2.0e7 / n as f64).clamp(10.0, 1000.0) as u64
}

pub fn bench_model(n: usize) -> Result<Model> {
    bench_model_of(n, BenchShape::Sphere)
}

pub fn bench_model_of(n: usize, shape: BenchShape) -> Result<Model> {
    parse_scene(
        &packing_scene_of(n, shape),
        &format!("<bench:packing-{n}>"),
        &LoadOptions::default(),
    )
}

/// Runs `warmup` untimed steps, then `steps` timed ones. On the GPU the
/// timed steps are measured with device events and replay CUDA graphs; the
/// phase shares come from further steps launched one by one with an event
/// between phases.
pub fn run_bench(
    n: usize,
    steps: u64,
    warmup: u64,
    device: Device,
    precision: Precision,
    shape: BenchShape,
) -> Result<BenchResult> {
    let model = bench_model_of(n, shape)?;
    let scene_name = match shape {
        BenchShape::Sphere => "gravity packing, spheres",
        BenchShape::Polyhedron => "gravity packing, 8-face polyhedra",
    };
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
        b.stats()?;
        return Ok(BenchResult {
            device: b.describe(),
            scene: scene_name.into(),
            n,
            steps,
            wall_s: wall,
            steps_per_s: steps as f64 / wall,
            particle_steps_per_s: n as f64 * steps as f64 / wall,
            phases: b.phase_times(),
        });
    }
    let mut b = build_backend(&model, device, precision)?;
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
    b.stats()?;
    Ok(BenchResult {
        device: b.describe(),
        scene: "gravity packing, spheres".into(),
        n,
        steps,
        wall_s: wall,
        steps_per_s: steps as f64 / wall,
        particle_steps_per_s: n as f64 * steps as f64 / wall,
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
/// order shuffled so that scene order carries no spatial locality.
pub fn ablation_model(n: usize) -> Result<Model> {
    let text = packing_scene(n).replace("friction = 0.4", "friction = 0.0");
    let mut m = parse_scene(
        &text,
        &format!("<bench:ablation-{n}>"),
        &LoadOptions::default(),
    )?;
    let mut rng = SplitMix64(99);
    for i in (1..m.particles.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        m.particles.swap(i, j);
    }
    Ok(m)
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
