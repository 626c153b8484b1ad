//! A run in pieces (`--until`, then `--resume`) against the same run
//! unbroken: bit for bit where nothing touches (the snapshot round-trips
//! f32 exactly and the acceleration is recomputed from the same state),
//! the same for a run cut by its wall limit, and the refusals that name what a snapshot cannot carry.

mod common;

use std::path::Path;
use std::time::Duration;

use blaze_host::error::Error;
use blaze_host::model::Model;
use blaze_host::output::read_particles;
use blaze_host::restart::{resume, stop_at, Resume};
use blaze_host::run::{run_model, RunOptions, RunSummary};
use blaze_host::scene::{parse_scene, LoadOptions};
use blaze_host::sim::{Device, Precision};

/// Beads and spinning prisms thrown apart, far from each other and from
/// any wall: only gravity acts, for `duration` seconds.
fn flight(duration: f64, discharge: bool) -> String {
    let discharge = if discharge {
        "[discharge]\nz = -5.0\n"
    } else {
        ""
    };
    format!(
        r#"
[simulation]
dt = 1.0e-4
duration = {duration}
gravity = [0.0, 0.0, -9.81]
{discharge}
[output]
stats_interval = 50
[[material]]
name = "m"
[[contact]]
materials = ["m", "m"]
stiffness = 1.0e3
restitution = 0.5
friction = 0.3
[[particle_type]]
name = "bead"
shape = "sphere"
radius = 0.005
density = 2500.0
material = "m"
[[particle_type]]
name = "prism"
shape = "hexagonal_prism"
radius = 0.01
density = 2500.0
material = "m"
[[particles]]
type = "bead"
list = [
  {{ position = [0.0, 0.0, 1.0], velocity = [0.3, -0.2, 1.5] }},
  {{ position = [0.5, 0.0, 1.0], velocity = [-0.1, 0.4, 0.0] }},
]
[[particles]]
type = "prism"
list = [
  {{ position = [0.0, 0.5, 1.0], velocity = [0.2, 0.0, 2.0], angular_velocity = [3.0, -7.0, 11.0] }},
  {{ position = [0.5, 0.5, 1.0], velocity = [0.0, 0.0, 0.0], angular_velocity = [0.0, 20.0, 1.0] }},
]
"#
    )
}

fn load(text: &str, name: &str) -> Model {
    parse_scene(
        text,
        name,
        &LoadOptions {
            force_dt: false,
            trace: vec![],
        },
    )
    .expect("scene loads")
}

fn run(device: Device, model: &Model, out: &Path, resume: Option<Resume>) {
    run_limited(device, model, out, resume, None);
}

fn run_limited(
    device: Device,
    model: &Model,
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
    run_model(model, &opts, &mut |_| {}).expect("run completes")
}

test_device!(pieces_equal_the_unbroken_flight, pieces_flight);
fn pieces_flight(device: Device) {
    let dir = common::scratch_dir(&format!("restart-flight-{device:?}"));
    let text = flight(0.2, false);
    let whole = load(&text, "flight");
    run(device, &whole, &dir.join("whole"), None);

    let mut first = load(&text, "flight");
    stop_at(&mut first, 0.0737).expect("a time inside the run");
    assert_eq!(first.steps, 737);
    run(device, &first, &dir.join("a"), None);
    let mut second = load(&text, "flight");
    let r = resume(&mut second, &dir.join("a")).expect("resumes");
    assert_eq!(second.start_step, 737);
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
    let text = flight(0.2, false);
    let whole = load(&text, "flight");
    run(device, &whole, &dir.join("whole"), None);

    // A limit of zero has passed at the first statistics row (step 50):
    // the cut must land on a row, since a resumed run starts from the last.
    let first = load(&text, "flight");
    let cut = run_limited(device, &first, &dir.join("a"), None, Some(Duration::ZERO));
    assert_eq!((cut.last_step, cut.steps), (50, 50));
    let mut second = load(&text, "flight");
    let r = resume(&mut second, &dir.join("a")).expect("a cut run is a checkpoint");
    assert_eq!(second.start_step, 50);
    let rest = run_limited(device, &second, &dir.join("b"), Some(r), None);
    assert_eq!((rest.last_step, rest.steps), (2000, 1950));
    assert_eq!(
        read_particles(&dir.join("whole/final.csv")).expect("whole"),
        read_particles(&dir.join("b/final.csv")).expect("pieces"),
        "cut by the wall limit and resumed, it ends where the unbroken run does"
    );
}

#[test]
fn resume_names_what_it_cannot_carry() {
    let dir = common::scratch_dir("restart-refusals");
    let mut first = load(&flight(0.2, false), "flight");
    stop_at(&mut first, 0.05).expect("inside");
    run(Device::Cpu, &first, &dir.join("a"), None);

    // A discharge's counters are not in a snapshot.
    let mut with_discharge = load(&flight(0.2, true), "flight-discharge");
    match resume(&mut with_discharge, &dir.join("a")) {
        Err(Error::BadOption { option, reason, .. }) => {
            assert_eq!(option, "--resume");
            assert!(reason.contains("[discharge]"), "{reason}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }

    // Another scene's snapshot: the particle count differs.
    let text = flight(0.2, false);
    let fewer = text.replacen(
        "  { position = [0.5, 0.0, 1.0], velocity = [-0.1, 0.4, 0.0] },\n",
        "",
        1,
    );
    assert_ne!(fewer, text);
    let mut other = load(&fewer, "fewer");
    match resume(&mut other, &dir.join("a")) {
        Err(Error::SceneValue {
            file, field, value, ..
        }) => {
            assert!(file.ends_with("final.csv"), "{file}");
            assert_eq!(field, "rows");
            assert_eq!(value, "4");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }

    // Stopping before the resumed start, or past nothing.
    let mut second = load(&flight(0.2, false), "flight");
    resume(&mut second, &dir.join("a")).expect("resumes");
    assert!(matches!(
        stop_at(&mut second, 0.01),
        Err(Error::BadOption { .. })
    ));
    let mut done = load(&flight(0.05, false), "short");
    assert!(matches!(
        resume(&mut done, &dir.join("a")),
        Err(Error::BadOption { .. })
    ));
    // No final.csv (a missing or stopped run).
    let mut none = load(&flight(0.2, false), "flight");
    assert!(matches!(
        resume(&mut none, &dir.join("missing")),
        Err(Error::BadOption { .. })
    ));
}
