//! A run in pieces (`--until`, then `--resume`) against the same run
//! unbroken: bit for bit where nothing touches (the snapshot round-trips
//! f32 exactly and the acceleration is recomputed from the same state),
//! the same for a run cut by its wall limit, a discharge whose removed
//! particles and flow rate carry over, and the refusals that name what a
//! snapshot cannot carry.

mod common;

use std::path::Path;
use std::process::Command;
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
    // Every bead where the unbroken run has it, the removed ones parked in
    // the same places (the checkpoint keeps the slot order they park by).
    assert_eq!(w, b);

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

/// The refusal `resumed(scene, dir)` gives: (file, field, value, reason).
fn refusal(scene: Scene, dir: &Path) -> (String, String, String, String) {
    match resumed(scene, dir) {
        Err(Error::SceneValue {
            file,
            field,
            value,
            reason,
        }) => (file, field, value, reason),
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[test]
fn resume_names_what_it_cannot_carry() {
    let dir = common::scratch_dir("restart-refusals");
    let first = until(load(&flight(0.2), "flight"), 0.05).expect("inside");
    run(Device::Cpu, &first, &dir.join("a"), None);

    // A checkpoint with removed particles, for a scene that removes none.
    let d = until(load_drop(&dir.join("drop"), &drop_through(0.5, true)), 0.3).expect("inside");
    run(Device::Cpu, &d, &dir.join("d"), None);
    let keeps = || load_drop(&dir.join("keeps"), &drop_through(0.5, false));
    let (file, field, value, reason) = refusal(keeps(), &dir.join("d"));
    assert!(file.ends_with("checkpoint.bin"), "{file}");
    assert_eq!(field, "particle 0 type");
    assert_eq!(value, REMOVED.to_string());
    assert!(reason.contains("removes none"), "{reason}");

    // Another scene's checkpoint: the particle count differs.
    let text = flight(0.2);
    let fewer = flight_with(0.2, &flight_beads()[..1]);
    assert_ne!(fewer, text);
    let (file, field, value, _) = refusal(load(&fewer, "fewer"), &dir.join("a"));
    assert!(file.ends_with("checkpoint.bin"), "{file}");
    assert_eq!((field.as_str(), value.as_str()), ("particles", "4"));

    // Another step: a resumed run keeps the checkpoint's.
    let finer = text.replace("dt = 0.0001", "dt = 0.00005");
    assert_ne!(finer, text);
    let (_, field, value, _) = refusal(load(&finer, "finer"), &dir.join("a"));
    assert_eq!((field.as_str(), value.as_str()), ("dt", "1e-4"));

    // A checkpoint cut short, or a stats.csv from another run beside it.
    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).expect("mkdir");
    let bytes = std::fs::read(dir.join("a/checkpoint.bin")).expect("checkpoint");
    std::fs::write(cut.join("checkpoint.bin"), &bytes[..bytes.len() / 2]).expect("write");
    std::fs::copy(dir.join("a/stats.csv"), cut.join("stats.csv")).expect("copy");
    match resumed(load(&text, "flight"), &cut) {
        Err(Error::SceneSyntax { file, message }) => {
            assert!(file.ends_with("checkpoint.bin"), "{file}");
            assert!(message.contains("checksum"), "{message}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    let later = until(load(&text, "flight"), 0.08).expect("inside");
    run(Device::Cpu, &later, &dir.join("b"), None);
    let mixed = dir.join("mixed");
    std::fs::create_dir_all(&mixed).expect("mkdir");
    std::fs::copy(dir.join("b/checkpoint.bin"), mixed.join("checkpoint.bin")).expect("copy");
    std::fs::copy(dir.join("a/stats.csv"), mixed.join("stats.csv")).expect("copy");
    match resumed(load(&text, "flight"), &mixed) {
        Err(Error::SceneSyntax { file, message }) => {
            assert!(file.ends_with("stats.csv"), "{file}");
            assert!(message.contains("end before step 800"), "{message}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }

    // A time past the end is the end (1e300 s once saturated the count).
    let far = until(load(&text, "flight"), 1e300).expect("a time past the end");
    assert_eq!(far.model.steps, 2000);
    // Stopping before the resumed start, or past nothing.
    let (second, _) = resumed(load(&text, "flight"), &dir.join("a")).expect("resumes");
    assert!(matches!(until(second, 0.01), Err(Error::BadOption { .. })));
    let (_, field, _, reason) = refusal(load(&flight(0.05), "short"), &dir.join("a"));
    assert_eq!(field, "step");
    assert!(reason.contains("nothing left to run"), "{reason}");
    // No checkpoint and no final.csv (a missing run, or one killed before
    // its first checkpoint).
    assert!(matches!(
        resumed(load(&text, "flight"), &dir.join("missing")),
        Err(Error::BadOption { .. })
    ));
}

/// The same refusals for a run without `checkpoint.bin` (its `final.csv`
/// and `stats.csv`, as runs wrote them before checkpoints).
#[test]
fn a_resume_from_final_csv_names_what_it_cannot_carry() {
    let dir = common::scratch_dir("restart-refusals-final");
    let text = flight(0.2);
    let piece = |t: f64, name: &str| {
        run(
            Device::Cpu,
            &until(load(&text, "flight"), t).expect("inside"),
            &dir.join(name),
            None,
        );
        std::fs::remove_file(dir.join(name).join("checkpoint.bin")).expect("rm");
    };
    piece(0.05, "a");
    let d = until(load_drop(&dir.join("drop"), &drop_through(0.5, true)), 0.3).expect("inside");
    run(Device::Cpu, &d, &dir.join("d"), None);
    std::fs::remove_file(dir.join("d/checkpoint.bin")).expect("rm");
    let keeps = load_drop(&dir.join("keeps"), &drop_through(0.5, false));
    let (_, field, value, reason) = refusal(keeps, &dir.join("d"));
    assert_eq!(field, "line 2: type");
    assert_eq!(value, REMOVED.to_string());
    assert!(reason.contains("removes none"), "{reason}");

    let fewer = flight_with(0.2, &flight_beads()[..1]);
    let (file, field, value, _) = refusal(load(&fewer, "fewer"), &dir.join("a"));
    assert!(file.ends_with("final.csv"), "{file}");
    assert_eq!((field.as_str(), value.as_str()), ("rows", "4"));

    // A checkpoint put together from two runs: a later final.csv beside
    // the earlier run's stats.csv, whose last row would name the step.
    piece(0.08, "b");
    let mixed = dir.join("mixed");
    std::fs::create_dir_all(&mixed).expect("mkdir");
    std::fs::copy(dir.join("b/final.csv"), mixed.join("final.csv")).expect("copy");
    std::fs::copy(dir.join("a/stats.csv"), mixed.join("stats.csv")).expect("copy");
    let (file, field, _, reason) = refusal(load(&text, "flight"), &mixed);
    assert!(file.ends_with("stats.csv"), "{file}");
    assert!(field.starts_with("last row (step 500)"), "{field}");
    assert!(reason.contains("not of the same step"), "{reason}");
    // Each run's own pair resumes.
    let (own, _) = resumed(load(&text, "flight"), &dir.join("b")).expect("its own files agree");
    assert_eq!(own.model.start_step, 800);
    let done = load(&flight(0.05), "short");
    assert!(matches!(
        resumed(done, &dir.join("a")),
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

/// 512 beads dropped on a grid into a 10 cm box: by 0.06 s the bottom
/// layers are in contact and the bed is still settling, every contact
/// open. With `history`, the Cundall–Strack spring and a rolling spring,
/// both in the contact store; without, viscous friction.
fn bed(duration: f64, history: bool) -> String {
    bed_builder(duration, history).to_toml()
}

/// [`bed`] as a builder.
fn bed_builder(duration: f64, history: bool) -> SceneBuilder {
    let law = Contact::linear(2.0e3).restitution(0.3).friction(0.5);
    let law = match history {
        true => law.history().rolling_friction(0.1).rolling("epsd2"),
        false => law,
    };
    SceneBuilder::new()
        .dt(2.0e-5)
        .duration(duration)
        .gravity([0.0, 0.0, -9.81])
        .stats_interval(100)
        .trace(&[0, 300])
        .material("m")
        .contact("m", "m", law)
        .sphere_type("bead", 0.005, 2500.0, "m")
        .wall(Wall::boxed([-0.05, -0.05, 0.0], [0.05, 0.05, 0.3], "m"))
        .particles(
            Particles::grid("bead", [-0.04, -0.04, 0.006], 0.0105, [8, 8, 8])
                .jitter(0.3)
                .velocity_jitter(0.05)
                .seed(7),
        )
}

/// The files of a run that a resumed run must equal byte for byte.
const SAME_FILES: [&str; 3] = ["final.csv", "stats.csv", "trace.csv"];

fn same_files(a: &Path, b: &Path, what: &str) {
    for f in SAME_FILES {
        let (x, y) = (std::fs::read(a.join(f)), std::fs::read(b.join(f)));
        assert!(
            x.as_ref().expect("unbroken") == y.as_ref().expect("resumed"),
            "{what}: {f} differs from the unbroken run's"
        );
    }
}

test_device!(a_settling_bed_resumes_bit_for_bit, bed_pieces);
fn bed_pieces(device: Device) {
    let dir = common::scratch_dir(&format!("restart-bed-{device:?}"));
    for history in [false, true] {
        let d = dir.join(format!("history-{history}"));
        let text = bed(0.1, history);
        run(device, &load(&text, "bed"), &d.join("whole"), None);
        // Cut at a statistics row, so the pieces' rows are the whole run's.
        let first = until(load(&text, "bed"), 0.06).expect("inside");
        run(device, &first, &d.join("a"), None);
        let open = columns(&d.join("a"), &["contacts"]);
        let at_cut = open.last().map_or(0.0, |r| r[0]);
        assert!(at_cut > 200.0, "{at_cut} contacts open at the cut");
        let (second, r) = resumed(load(&text, "bed"), &d.join("a")).expect("resumes");
        run(device, &second, &d.join("b"), Some(r));
        same_files(
            &d.join("whole"),
            &d.join("b"),
            &format!("history {history}"),
        );
        if history {
            assert_eq!(
                std::fs::read(d.join("whole/contacts.csv")).expect("whole"),
                std::fs::read(d.join("b/contacts.csv")).expect("pieces"),
                "the contact store ends as the unbroken run's"
            );
        }
    }
}

/// The bed with a neighbour list of skin 0.4 mm (with history), cut at
/// two statistics rows: the rows are rebuilt every few steps, so a cut
/// falls between rebuilds, where the checkpoint's build positions give
/// back the grid and the rows as they were. CPU only: the GPU backend
/// has no neighbour list yet.
#[test]
fn a_listed_bed_resumes_bit_for_bit() {
    let dir = common::scratch_dir("restart-listed-bed");
    let text = bed_builder(0.08, true).skin(4.0e-4).to_toml();
    run(Device::Cpu, &load(&text, "bed"), &dir.join("whole"), None);
    let first = until(load(&text, "bed"), 0.04).expect("inside");
    run(Device::Cpu, &first, &dir.join("a"), None);
    let (second, r) = resumed(load(&text, "bed"), &dir.join("a")).expect("resumes");
    let second = until(second, 0.062).expect("inside");
    run(Device::Cpu, &second, &dir.join("b"), Some(r));
    let (last, r) = resumed(load(&text, "bed"), &dir.join("b")).expect("resumes");
    run(Device::Cpu, &last, &dir.join("end"), Some(r));
    same_files(&dir.join("whole"), &dir.join("end"), "listed bed");
    assert_eq!(
        std::fs::read(dir.join("whole/contacts.csv")).expect("whole"),
        std::fs::read(dir.join("end/contacts.csv")).expect("pieces"),
        "the contact store ends as the unbroken run's"
    );
}

/// A run killed (SIGKILL) at a random moment after its first checkpoint,
/// resumed from what it left, ends byte for byte as the unbroken run: its
/// final state, every statistics and trace row.
fn killed_and_resumed(device: Device) {
    let dir = common::scratch_dir(&format!("restart-kill-{device:?}"));
    let scene = dir.join("bed.toml");
    let text = bed(0.1, true).replace(
        "stats_interval = 100",
        "stats_interval = 100\ncheckpoint_interval = 500",
    );
    assert!(text.contains("checkpoint_interval"), "{text}");
    std::fs::write(&scene, &text).expect("scene");
    let blaze = |args: &[&str]| {
        // BLAZE_BIN: the binary staged beside the tests on the GPU machine.
        let exe = std::env::var_os("BLAZE_BIN").unwrap_or(env!("CARGO_BIN_EXE_blaze").into());
        let mut c = Command::new(exe);
        c.arg("run").arg(&scene).args(["--quiet", "--device"]);
        c.arg(if device == Device::Gpu { "gpu" } else { "cpu" });
        c.args(args);
        c
    };
    let out = |name: &str| dir.join(name).display().to_string();
    let t0 = std::time::Instant::now();
    let whole = blaze(&["--out", &out("whole")]).output().expect("runs");
    assert!(whole.status.success(), "{whole:?}");
    let wall = t0.elapsed();

    // A moment drawn from the clock (printed, to replay a failure), in the
    // first half of the run after the first checkpoint.
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| d.subsec_nanos() as u64);
    let delay = wall.mul_f64((seed % 1000) as f64 / 2000.0);
    eprintln!("killing {delay:?} after the first checkpoint (run takes {wall:?})");
    let mut child = blaze(&["--out", &out("killed")]).spawn().expect("starts");
    let first = dir.join("killed/checkpoint.bin");
    while !first.exists() {
        assert!(
            child.try_wait().expect("waits").is_none(),
            "ended before a checkpoint"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(delay);
    assert!(
        child.try_wait().expect("waits").is_none(),
        "ended before the kill"
    );
    child.kill().expect("SIGKILL");
    let _ = child.wait();
    assert!(
        !dir.join("killed/final.csv").exists(),
        "killed before its end"
    );
    let resumed = blaze(&["--resume", &out("killed"), "--out", &out("resumed")])
        .output()
        .expect("runs");
    assert!(resumed.status.success(), "{resumed:?}");
    let said = String::from_utf8_lossy(&resumed.stderr);
    assert!(said.contains("resuming at step"), "{said}");
    same_files(
        &dir.join("whole"),
        &dir.join("resumed"),
        "killed and resumed",
    );
}
test_device!(a_killed_run_resumes_bit_for_bit, killed_and_resumed);
