//! Each method driven past its limit is caught, with its cause, step and
//! particle named, within a stated number of steps: guards run every
//! `GUARD_INTERVAL` (10) steps, so a failure that appears at step k is
//! reported by step k + 10.

mod common;

use blaze_host::engine::guard::GUARD_INTERVAL;
use blaze_host::engine::run::{run_model, RunOptions};
use blaze_host::engine::sim::{Device, Precision};
use blaze_host::error::Error;
use blaze_host::scene::builder::{Contact, Particle, ParticleType, Particles, SceneBuilder, Shape};
use blaze_host::scene::{parse_scene, LoadOptions, Scene};
use blaze_host::tools::bench::{packing_builder, BenchShape, Packing};

/// Runs a scene and returns the failure's step and message. Every stopped
/// run leaves its statistics up to the stop (the last row at or before the
/// step it stopped at) and the state it stopped in, and no `final.csv`.
fn failure(name: &str, text: &str, force_dt: bool) -> (u64, String) {
    let Scene { model, output } = Scene::parse(
        text,
        name,
        &LoadOptions {
            force_dt,
            trace: vec![],
        },
    )
    .expect("scene loads");
    let out = common::scratch_dir(name);
    let opts = RunOptions {
        out_dir: out.join("o"),
        device: Device::Cpu,
        precision: Precision::F32,
        resume: None,
        wall_limit: None,
    };
    let (step, reason) = match run_model(&model, &output, &opts, &mut |_| {}) {
        Err(Error::Simulation { step, reason }) => (step, reason),
        other => panic!("{name}: expected a detected failure, got {other:?}"),
    };
    let dir = out.join("o");
    let stats = std::fs::read_to_string(dir.join("stats.csv")).expect("stats.csv kept");
    let last: u64 = stats
        .lines()
        .last()
        .and_then(|l| l.split(',').next())
        .and_then(|v| v.parse().ok())
        .expect("a statistics row");
    assert!(
        last <= step,
        "{name}: stats to step {last}, stopped at {step}"
    );
    let failed = std::fs::read_to_string(dir.join("failed.csv")).expect("failed.csv written");
    assert_eq!(failed.lines().count(), model.n_particles() + 1, "{name}");
    assert!(!dir.join("final.csv").exists(), "{name}");
    (step, reason)
}

#[test]
fn time_step_beyond_critical_blows_up_and_is_caught() {
    // The benchmark packing (beads colliding from the first step) at 3x
    // the critical step, forced past the load-time refusal.
    let text = packing_builder(500, BenchShape::Sphere, Packing::Loose)
        .dt(1.25e-3)
        .to_toml();
    let model = parse_scene(
        &text,
        "unstable",
        &LoadOptions {
            force_dt: true,
            trace: vec![],
        },
    )
    .unwrap();
    assert!(
        model.dt > 3.0 * model.dt_critical,
        "set-up: dt {} vs critical {}",
        model.dt,
        model.dt_critical
    );
    let (step, msg) = failure("unstable", &text, true);
    assert!(
        msg.contains("energy blow-up") && msg.contains("unstable") && msg.contains("particle"),
        "{msg}"
    );
    assert!(step <= 100, "caught only at step {step}");
}

#[test]
fn tunnelling_is_caught() {
    // Under 500 m/s^2 from 10 cm up at dt = 4e-4 s, the bead passes the
    // limit speed 0.5 r / dt = 6.25 m/s at step 31, before it reaches the
    // floor (step 49).
    let text = common::one_bead(1e4, [0.0, 0.0, 0.1], [0.0; 3], true)
        .dt(4e-4)
        .steps(100)
        .gravity([0.0, 0.0, -500.0])
        .to_toml();
    let (step, msg) = failure("tunnel", &text, false);
    assert!(
        msg.contains("tunnelling") && msg.contains("particle 0"),
        "{msg}"
    );
    assert!(
        (31..=31 + GUARD_INTERVAL).contains(&step),
        "caught at step {step}"
    );
}

#[test]
fn overlap_too_deep_is_caught() {
    // A spring of 1 N/m cannot hold a 1.3 g bead: it sinks past a quarter
    // of its radius into the floor.
    let text = common::one_bead(1.0, [0.0, 0.0, 0.00501], [0.0; 3], true)
        .dt_auto()
        .duration(1.0)
        .to_toml();
    let (step, msg) = failure("deep", &text, false);
    assert!(
        msg.contains("overlap too deep") && msg.contains("particle 0"),
        "{msg}"
    );
    // The bead reaches 0.25 r = 1.25 mm depth after about sqrt(2 * 1.25e-3 / g)
    // = 16 ms of near-free fall; dt here is 7.3e-3 s.
    assert!(step <= 4 + GUARD_INTERVAL, "caught only at step {step}");
}

/// The limit is the scene's: the same sinking bead is caught later under
/// a limit of half its radius, and rests, 2.6 radii deep (m g / K), under
/// a limit of six radii (on the way it overshoots to at most twice that).
#[test]
fn the_overlap_limit_is_a_scene_setting() {
    let bead = |limit: f64| {
        common::one_bead(1.0, [0.0, 0.0, 0.00501], [0.0; 3], true)
            .dt_auto()
            .duration(1.0)
            .overlap_limit(limit)
            .to_toml()
    };
    let (_, msg) = failure("deep-half", &bead(0.5), false);
    assert!(msg.contains("limit 0.5, simulation.overlap_limit"), "{msg}");
    let Scene { model, output } =
        Scene::parse(&bead(6.0), "deep-six", &LoadOptions::default()).expect("scene loads");
    let opts = RunOptions {
        out_dir: common::scratch_dir("deep-six").join("o"),
        device: Device::Cpu,
        precision: Precision::F32,
        resume: None,
        wall_limit: None,
    };
    run_model(&model, &output, &opts, &mut |_| {}).expect("runs under a limit of 6 radii");
}

#[test]
fn non_finite_state_is_caught() {
    // Drag of 100 kg/m on a 1.3 g bead at dt = 1e-4 overshoots by a factor
    // of 8 a step and overflows f32 within six steps.
    let text = common::one_bead(1e4, [0.0, 0.0, 0.02], [1.0, 0.0, 0.0], false)
        .dt(1e-4)
        .steps(1000)
        .drag(100.0)
        .gravity([0.0; 3])
        .to_toml();
    let (step, msg) = failure("nan", &text, false);
    assert!(
        msg.contains("non-finite") && msg.contains("particle 0"),
        "{msg}"
    );
    assert!(step <= GUARD_INTERVAL, "caught only at step {step}");
}

/// Two cubes (half-edge 1 cm) standing on edge, rotated 45 degrees about x,
/// one above the other, their edges 0.1 mm apart, closing at 5 cm/s and
/// crossing at `angle_deg` about z. No gravity. Returns the warnings and
/// the step at which the edges touch, after checking that they did: the
/// lower cube ends up moving down.
fn edge_on_edge(angle_deg: f64) -> (Vec<String>, u64) {
    use glam::DQuat;
    let tilt = DQuat::from_rotation_x(std::f64::consts::FRAC_PI_4);
    let upper = DQuat::from_rotation_z(angle_deg.to_radians()) * tilt;
    let (gap, speed) = (1e-4, 0.05);
    let z = 2.0 * 0.01 * std::f64::consts::SQRT_2 + gap;
    let q = |q: DQuat| [q.w, q.x, q.y, q.z];
    let text = SceneBuilder::new()
        .dt_auto()
        .duration(0.004)
        .gravity([0.0; 3])
        .material("m")
        .contact("m", "m", Contact::linear(1.0e4).restitution(0.5))
        .particle_type(ParticleType::new(
            "cube",
            Shape::Box([0.01; 3]),
            2500.0,
            "m",
        ))
        .particles(
            Particles::list("cube")
                .with(Particle::at([0.0; 3]).orientation(q(tilt)))
                .with(
                    Particle::at([0.0, 0.0, z])
                        .velocity([0.0, 0.0, -speed])
                        .orientation(q(upper)),
                ),
        )
        .to_toml();
    let name = format!("edges-{angle_deg}");
    let Scene { model, output } =
        Scene::parse(&text, &name, &LoadOptions::default()).expect("scene loads");
    let opts = RunOptions {
        out_dir: common::scratch_dir(&name).join("o"),
        device: Device::Cpu,
        precision: Precision::F32,
        resume: None,
        wall_limit: None,
    };
    let touch = (gap / speed / model.dt).ceil() as u64;
    let warnings = run_model(&model, &output, &opts, &mut |_| {})
        .expect("runs")
        .warnings;
    let fin = std::fs::read_to_string(opts.out_dir.join("final.csv")).unwrap();
    let vz0: f64 = fin
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(7)
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        vz0 < -1e-3,
        "{angle_deg} degrees: the cubes never met (lower cube v_z {vz0})"
    );
    (warnings, touch)
}

#[test]
fn near_parallel_edge_contact_is_reported() {
    // Parallel and 2 degrees apart: within the 2.9-degree cone, reported
    // within a guard interval of the touch, naming a particle of the pair.
    for angle in [0.0, 2.0] {
        let (w, touch) = edge_on_edge(angle);
        assert_eq!(w.len(), 1, "{angle} degrees: {w:?}");
        let step: u64 = w[0]
            .strip_prefix("step ")
            .and_then(|r| r.split(':').next())
            .and_then(|s| s.parse().ok())
            .unwrap();
        assert!(
            (touch..=touch + GUARD_INTERVAL).contains(&step),
            "touch at {touch}, reported at {step}"
        );
        assert!(
            w[0].contains("near-parallel")
                && (w[0].contains("particle 0") || w[0].contains("particle 1")),
            "{}",
            w[0]
        );
    }
    // 10 and 90 degrees: a well-defined edge-edge contact, no warning.
    for angle in [10.0, 90.0] {
        let (w, _) = edge_on_edge(angle);
        assert!(w.is_empty(), "{angle} degrees: {w:?}");
    }
}

/// A scene larger than the GPU's free memory (capped here with
/// BLAZE_GPU_MEMORY_LIMIT) is refused before anything is allocated or
/// written: exit 2, the estimate, what the device has and how many
/// particles would fit.
#[test]
#[ignore = "needs a CUDA GPU: scripts/gpu-check.sh runs it on the device machine"]
fn a_scene_beyond_the_gpu_memory_is_refused() {
    let dir = common::scratch_dir("gpu-memory");
    let scene = dir.join("bed.toml");
    std::fs::write(
        &scene,
        packing_builder(20_000, BenchShape::Sphere, Packing::Loose).to_toml(),
    )
    .expect("scene");
    let out = dir.join("out");
    let exe = std::env::var_os("BLAZE_BIN").unwrap_or(env!("CARGO_BIN_EXE_blaze").into());
    let run = std::process::Command::new(exe)
        .arg("run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .args(["--device", "gpu", "--quiet"])
        .env("BLAZE_GPU_MEMORY_LIMIT", "1000000")
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{err}");
    assert!(
        err.contains("of GPU memory") && err.contains("would fit"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
}
