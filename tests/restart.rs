//! A run in pieces (`--until`, then `--resume`) against the same run
//! unbroken: bit for bit where nothing touches (the snapshot round-trips
//! f32 exactly and the acceleration is recomputed from the same state),
//! the same for a run cut by its wall limit, a discharge whose removed
//! particles and flow rate carry over, and the refusals that name what a
//! snapshot cannot carry.

mod common;

use std::path::Path;
use std::time::Duration;

use blaze_host::engine::restart::{resume, stop_at, Resume};
use blaze_host::engine::run::{run_model, RunOptions, RunSummary};
use blaze_host::engine::sim::{Device, Precision};
use blaze_host::error::Error;
use blaze_host::io::output::{read_particles, StatsTable};
use blaze_host::scene::builder::{
    Contact, Discharge, Particle, ParticleType, Particles, SceneBuilder, Shape, Wall,
};
use blaze_host::scene::{LoadOptions, Scene};
use blaze_kernels::discharge::REMOVED;

/// What [`flight`] and [`drop_through`] share: `duration` seconds under
/// gravity, a bead type, and stats every 50 steps.
fn falling_beads(duration: f64) -> SceneBuilder {
    SceneBuilder::new()
        .dt(1.0e-4)
        .duration(duration)
        .gravity([0.0, 0.0, -9.81])
        .stats_interval(50)
        .material("m")
        .contact(
            "m",
            "m",
            Contact::linear(1.0e3).restitution(0.5).friction(0.3),
        )
        .sphere_type("bead", 0.005, 2500.0, "m")
}

/// Beads and spinning prisms thrown apart, far from each other and from
/// any wall: only gravity acts, for `duration` seconds.
fn flight(duration: f64) -> String {
    flight_with(duration, &flight_beads())
}

/// The beads of [`flight`].
fn flight_beads() -> [Particle; 2] {
    [
        Particle::at([0.0, 0.0, 1.0]).velocity([0.3, -0.2, 1.5]),
        Particle::at([0.5, 0.0, 1.0]).velocity([-0.1, 0.4, 0.0]),
    ]
}

/// [`flight`] with these beads.
fn flight_with(duration: f64, beads: &[Particle]) -> String {
    let beads = beads
        .iter()
        .cloned()
        .fold(Particles::list("bead"), Particles::with);
    let prisms = Particles::list("prism")
        .with(
            Particle::at([0.0, 0.5, 1.0])
                .velocity([0.2, 0.0, 2.0])
                .angular_velocity([3.0, -7.0, 11.0]),
        )
        .with(
            Particle::at([0.5, 0.5, 1.0])
                .velocity([0.0; 3])
                .angular_velocity([0.0, 20.0, 1.0]),
        );
    falling_beads(duration)
        .particle_type(ParticleType::new(
            "prism",
            Shape::Builtin("hexagonal_prism".into(), 0.01),
            2500.0,
            "m",
        ))
        .particles(beads)
        .particles(prisms)
        .to_toml()
}

/// Beads dropped from rest at heights apart through a discharge plane at
/// z = 0.2 that removes them (or only counts them, unless `remove`),
/// beside one thrown up that stays above; a mesh gate at z = 0.46 under
/// them opens at 0.05 s, before any reaches it. At 0.3 s the bead from
/// 0.9 m has just passed it: resumed with the gate closed, it would be cut
/// by the gate.
fn drop_through(duration: f64, remove: bool) -> String {
    let beads = [0.3, 0.5, 0.7, 0.9]
        .iter()
        .enumerate()
        .fold(Particles::list("bead"), |p, (k, &z)| {
            p.at([0.1 * k as f64, 0.0, z])
        })
        .with(Particle::at([0.5, 0.0, 1.4]).velocity([0.0, 0.0, 2.0]));
    falling_beads(duration)
        .domain([-0.5, -0.5, -0.2], [1.0, 0.5, 2.5])
        .discharge(Discharge::below(0.2).remove(remove).window(0.05))
        .wall(Wall::mesh("gate.obj", "m").gate_open(0.05))
        .particles(beads)
        .to_toml()
}

/// The columns of `stats.csv` in `dir` named `names`, row by row.
fn columns(dir: &Path, names: &[&str]) -> Vec<Vec<f64>> {
    let table = StatsTable::read(&dir.join("stats.csv")).expect("stats");
    let cols: Vec<Vec<f64>> = names
        .iter()
        .map(|n| table.column(n).expect("column"))
        .collect();
    (0..table.rows.len())
        .map(|r| cols.iter().map(|c| c[r]).collect())
        .collect()
}

fn load(text: &str, name: &str) -> Scene {
    Scene::parse(
        text,
        name,
        &LoadOptions {
            force_dt: false,
            trace: vec![],
        },
    )
    .expect("scene loads")
}

/// [`drop_through`] written into `dir` beside its gate's mesh, and loaded.
fn load_drop(dir: &Path, text: &str) -> Scene {
    std::fs::create_dir_all(dir).expect("dir");
    std::fs::write(
        dir.join("gate.obj"),
        "v -0.1 -0.1 0.46\nv 0.45 -0.1 0.46\nv 0.45 0.1 0.46\nv -0.1 0.1 0.46\nf 1 2 3\nf 1 3 4\n",
    )
    .expect("mesh");
    let path = dir.join("drop.toml");
    std::fs::write(&path, text).expect("scene");
    Scene::load(&path, &LoadOptions::default()).expect("scene loads")
}

fn run(device: Device, scene: &Scene, out: &Path, resume: Option<Resume>) {
    run_limited(device, scene, out, resume, None);
}

fn run_limited(
    device: Device,
    scene: &Scene,
    out: &Path,
    resume: Option<Resume>,
    wall_limit: Option<Duration>,
) -> RunSummary {
    let opts = RunOptions {
        out_dir: out.to_path_buf(),
        device,
        precision: Precision::F32,
        resume,
        wall_limit,
    };
    run_model(&scene.model, &scene.output, &opts, &mut |_| {}).expect("run completes")
}

/// `scene` stopped at `t` (`--until`).
fn until(scene: Scene, t: f64) -> Result<Scene, Error> {
    let model = stop_at(scene.model, t)?;
    Ok(Scene { model, ..scene })
}

/// `scene` resumed from the run in `dir` (`--resume`).
fn resumed(scene: Scene, dir: &Path) -> Result<(Scene, Resume), Error> {
    let (model, r) = resume(scene.model, &scene.output, dir)?;
    Ok((Scene { model, ..scene }, r))
}

test_device!(pieces_equal_the_unbroken_flight, pieces_flight);
fn pieces_flight(device: Device) {
    let dir = common::scratch_dir(&format!("restart-flight-{device:?}"));
    let text = flight(0.2);
    let whole = load(&text, "flight");
    run(device, &whole, &dir.join("whole"), None);

    let first = until(load(&text, "flight"), 0.0737).expect("a time inside the run");
    assert_eq!(first.model.steps, 737);
    run(device, &first, &dir.join("a"), None);
    let (second, r) = resumed(load(&text, "flight"), &dir.join("a")).expect("resumes");
    assert_eq!(second.model.start_step, 737);
    run(device, &second, &dir.join("b"), Some(r));

    let a = read_particles(&dir.join("whole/final.csv")).expect("whole");
    let b = read_particles(&dir.join("b/final.csv")).expect("pieces");
    assert_eq!(
        a, b,
        "the run in two pieces ends where the unbroken one does"
    );
    // And both where the closed form puts a bead, x0 + v0 t + g t^2 / 2
    // (velocity Verlet is exact under constant acceleration), up to the
    // rounding of 2,000 f32 additions: half an ulp each, 2^-24 near 1 m.
    let t = 0.2;
    let rounding = 2000.0 * (f32::EPSILON as f64) / 2.0;
    let z = 1.0 + 1.5 * t - 0.5 * 9.81 * t * t;
    assert!((b[0].pos[2] - z).abs() < rounding, "{} vs {z}", b[0].pos[2]);
    assert!((b[0].pos[0] - 0.3 * t).abs() < rounding / 8.0);

    // The resumed statistics start with the first piece's rows and go on
    // in time to the end of the scene.
    let stats = std::fs::read_to_string(dir.join("b/stats.csv")).expect("stats");
    let steps: Vec<u64> = stats
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .next()
                .and_then(|s| s.parse().ok())
                .expect("step")
        })
        .collect();
    assert_eq!(steps.first(), Some(&0));
    assert_eq!(steps.last(), Some(&2000));
    assert!(steps.contains(&700) && steps.contains(&737) && steps.contains(&750));
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "{steps:?}");
}

test_device!(a_wall_limit_cuts_at_a_checkpoint, wall_limit_cut);
fn wall_limit_cut(device: Device) {
    let dir = common::scratch_dir(&format!("restart-wall-{device:?}"));
    let text = flight(0.2);
    let whole = load(&text, "flight");
    run(device, &whole, &dir.join("whole"), None);

    // A limit of zero has passed after the first step, between the
    // statistics rows (every 50): the cut writes a row there, since a
    // resumed run starts from the last.
    let first = load(&text, "flight");
    let cut = run_limited(device, &first, &dir.join("a"), None, Some(Duration::ZERO));
    assert_eq!((cut.last_step, cut.steps), (1, 1));
    let (second, r) =
        resumed(load(&text, "flight"), &dir.join("a")).expect("a cut run is a checkpoint");
    assert_eq!(second.model.start_step, 1);
    let rest = run_limited(device, &second, &dir.join("b"), Some(r), None);
    assert_eq!((rest.last_step, rest.steps), (2000, 1999));
    assert_eq!(
        read_particles(&dir.join("whole/final.csv")).expect("whole"),
        read_particles(&dir.join("b/final.csv")).expect("pieces"),
        "cut by the wall limit and resumed, it ends where the unbroken run does"
    );
}

test_device!(a_discharge_carries_over, discharge_pieces);
fn discharge_pieces(device: Device) {
    let dir = common::scratch_dir(&format!("restart-discharge-{device:?}"));
    let text = drop_through(0.5, true);
    let whole = load_drop(&dir, &text);
    run(device, &whole, &dir.join("whole"), None);

    // At 0.3 s two beads are through (they cross at 0.143 and 0.247 s).
    let first = until(load_drop(&dir, &text), 0.3).expect("inside");
    run(device, &first, &dir.join("a"), None);
    let removed = |rows: &[blaze_host::backend::ParticleRow]| -> Vec<bool> {
        rows.iter().map(|r| r.ptype & REMOVED != 0).collect()
    };
    let a = read_particles(&dir.join("a/final.csv")).expect("a");
    assert_eq!(removed(&a), [true, true, false, false, false]);

    let (second, r) = resumed(load_drop(&dir, &text), &dir.join("a")).expect("a discharge resumes");
    run(device, &second, &dir.join("b"), Some(r));
    let w = read_particles(&dir.join("whole/final.csv")).expect("whole");
    let b = read_particles(&dir.join("b/final.csv")).expect("b");
    assert_eq!(removed(&b), [true, true, true, true, false]);
    assert_eq!(removed(&w), removed(&b));
    // The bead still in flight is where the unbroken run has it; the
    // removed ones are parked, by slot, which is bookkeeping, not physics.
    assert_eq!(w[4], b[4]);

    // Counts and mass at every row, from the whole run and the pieces; the
    // flow rate's window spans the cut (0.05 s): the same up to the
    // rounding of the masses the resumed meter is seeded from ({:.9e}: half
    // of 1e-9 of the mass), over the window.
    let names = [
        "step",
        "discharged",
        "discharged_mass_kg",
        "flow_rate_kg_per_s",
    ];
    let cw = columns(&dir.join("whole"), &names);
    let cb = columns(&dir.join("b"), &names);
    assert_eq!(cw.len(), cb.len());
    for (x, y) in cw.iter().zip(&cb) {
        assert_eq!(x[..3], y[..3], "{x:?} vs {y:?}");
        let rounding = 1e-9 * x[2] / 0.05;
        assert!((x[3] - y[3]).abs() <= rounding, "{x:?} vs {y:?}");
    }
    assert_eq!(cb.last().map(|r| r[1]), Some(4.0));
    assert!(cb
        .iter()
        .any(|r| r[0] > 3000.0 && r[0] < 3500.0 && r[3] > 0.0));
}

#[test]
fn resume_names_what_it_cannot_carry() {
    let dir = common::scratch_dir("restart-refusals");
    let first = until(load(&flight(0.2), "flight"), 0.05).expect("inside");
    run(Device::Cpu, &first, &dir.join("a"), None);

    // A snapshot with removed particles, for a scene that removes none.
    let d = until(load_drop(&dir.join("drop"), &drop_through(0.5, true)), 0.3).expect("inside");
    run(Device::Cpu, &d, &dir.join("d"), None);
    let keeps = load_drop(&dir.join("keeps"), &drop_through(0.5, false));
    match resumed(keeps, &dir.join("d")) {
        Err(Error::SceneValue {
            field,
            value,
            reason,
            ..
        }) => {
            assert_eq!(field, "line 2: type");
            assert_eq!(value, (REMOVED).to_string());
            assert!(reason.contains("removes none"), "{reason}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }

    // Another scene's snapshot: the particle count differs.
    let text = flight(0.2);
    let fewer = flight_with(0.2, &flight_beads()[..1]);
    assert_ne!(fewer, text);
    let other = load(&fewer, "fewer");
    match resumed(other, &dir.join("a")) {
        Err(Error::SceneValue {
            file, field, value, ..
        }) => {
            assert!(file.ends_with("final.csv"), "{file}");
            assert_eq!(field, "rows");
            assert_eq!(value, "4");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }

    // A checkpoint put together from two runs: a later final.csv beside
    // the earlier run's stats.csv, whose last row would name the step.
    let later = until(load(&flight(0.2), "flight"), 0.08).expect("inside");
    run(Device::Cpu, &later, &dir.join("b"), None);
    let mixed = dir.join("mixed");
    std::fs::create_dir_all(&mixed).expect("mkdir");
    std::fs::copy(dir.join("b/final.csv"), mixed.join("final.csv")).expect("copy");
    std::fs::copy(dir.join("a/stats.csv"), mixed.join("stats.csv")).expect("copy");
    let mixed_model = load(&flight(0.2), "flight");
    match resumed(mixed_model, &mixed) {
        Err(Error::SceneValue {
            file,
            field,
            reason,
            ..
        }) => {
            assert!(file.ends_with("stats.csv"), "{file}");
            assert!(field.starts_with("last row (step 500)"), "{field}");
            assert!(reason.contains("not of the same step"), "{reason}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    // Each run's own pair resumes.
    let (own, _) =
        resumed(load(&flight(0.2), "flight"), &dir.join("b")).expect("its own files agree");
    assert_eq!(own.model.start_step, 800);

    // Stopping before the resumed start, or past nothing.
    let (second, _) = resumed(load(&flight(0.2), "flight"), &dir.join("a")).expect("resumes");
    assert!(matches!(until(second, 0.01), Err(Error::BadOption { .. })));
    let done = load(&flight(0.05), "short");
    assert!(matches!(
        resumed(done, &dir.join("a")),
        Err(Error::BadOption { .. })
    ));
    // No final.csv (a missing or stopped run).
    let none = load(&flight(0.2), "flight");
    assert!(matches!(
        resumed(none, &dir.join("missing")),
        Err(Error::BadOption { .. })
    ));
}

/// `scripts/checkpoint-pack.py`, which carries a million-particle
/// checkpoint to and from the device machine (packed f32 columns): an f32
/// run's final.csv comes back byte for byte, removed marks included, and
/// resumes; an f64 run's is refused with the file, line and column named,
/// not rounded.
#[test]
fn a_packed_checkpoint_unpacks_byte_for_byte() {
    let dir = common::scratch_dir("restart-pack");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/checkpoint-pack.py");
    let tool = |args: &[&Path]| {
        std::process::Command::new("python3")
            .arg(&script)
            .args(args)
            .output()
            .expect("python3 runs")
    };
    let d = until(load_drop(&dir.join("drop"), &drop_through(0.5, true)), 0.3).expect("inside");
    run(Device::Cpu, &d, &dir.join("a"), None);
    let (a, p, u) = (dir.join("a"), dir.join("packed"), dir.join("u"));
    let packed = tool(&[Path::new("pack"), &a, &p]);
    assert!(packed.status.success(), "{packed:?}");
    let unpacked = tool(&[Path::new("unpack"), &p, &u]);
    assert!(unpacked.status.success(), "{unpacked:?}");
    for f in ["final.csv", "stats.csv"] {
        let (x, y) = (std::fs::read(a.join(f)), std::fs::read(u.join(f)));
        assert_eq!(x.expect("original"), y.expect("unpacked"), "{f}");
    }
    let rows = read_particles(&u.join("final.csv")).expect("unpacked rows");
    assert_eq!(rows.iter().filter(|r| r.ptype & REMOVED != 0).count(), 2);
    let (second, _) = resumed(load_drop(&dir.join("drop"), &drop_through(0.5, true)), &u)
        .expect("the unpacked checkpoint resumes");
    assert_eq!(second.model.start_step, 3000);

    let opts = RunOptions {
        out_dir: dir.join("f64"),
        device: Device::Cpu,
        precision: Precision::F64,
        resume: None,
        wall_limit: None,
    };
    run_model(&d.model, &d.output, &opts, &mut |_| {}).expect("f64 run");
    let q = dir.join("refused");
    let refused = tool(&[Path::new("pack"), &dir.join("f64"), &q]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    // The first value that is not an f32 as blaze prints one (`{:.9e}`),
    // positions aside (f64 there in either precision: a compensated f32
    // position is an f64 sum).
    let text = std::fs::read_to_string(dir.join("f64/final.csv")).expect("f64 final.csv");
    let header: Vec<&str> = text.lines().next().expect("header").split(',').collect();
    let (line, column) = text
        .lines()
        .enumerate()
        .skip(1)
        .find_map(|(i, l)| {
            l.split(',').enumerate().skip(5).find_map(|(k, v)| {
                let x: f64 = v.parse().expect("a number");
                (format!("{:.9e}", x as f32 as f64) != v).then(|| (i + 1, header[k]))
            })
        })
        .expect("an f64 run has values f32 cannot hold");
    assert!(
        err.contains(&format!("f64/final.csv: line {line}, column {column}"))
            && err.contains("not an f32 value"),
        "{err}"
    );
    assert!(!q.exists(), "nothing written for a refused checkpoint");
}
