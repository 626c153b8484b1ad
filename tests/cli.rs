//! The command line end to end: outputs of a good run, and for bad input a
//! message naming file, field and value, exit code 2 and no output directory.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use blaze_host::scene::builder::{Contact, Particles, SceneBuilder, Wall};

/// The parts of the good scene that the bad ones change.
struct Parts {
    radius: f64,
    density: f64,
    law: Contact,
    wall_material: &'static str,
    origin: [f64; 3],
    spacing: f64,
}

impl Default for Parts {
    fn default() -> Self {
        Parts {
            radius: 0.005,
            density: 2500.0,
            law: Contact::linear(1.0e4).restitution(0.5).friction(0.3),
            wall_material: "glass",
            origin: [0.01; 3],
            spacing: 0.012,
        }
    }
}

/// 64 glass beads on a grid in a closed 10 cm box, 50 steps.
fn scene(p: Parts) -> SceneBuilder {
    SceneBuilder::new()
        .dt(1.0e-5)
        .steps(50)
        .stats_interval(10)
        .material("glass")
        .contact("glass", "glass", p.law)
        .sphere_type("bead", p.radius, p.density, "glass")
        .wall(Wall::boxed([0.0; 3], [0.1; 3], p.wall_material))
        .particles(Particles::grid("bead", p.origin, p.spacing, [4, 4, 4]))
}

/// The good scene.
fn base() -> String {
    scene(Parts::default()).to_toml()
}

fn blaze(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_blaze"))
        .args(args)
        .output()
        .expect("run blaze");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `blaze run SCENE --out OUT --quiet --device cpu EXTRA...`.
fn run_on_cpu(scene: &Path, out: &Path, extra: &[&str]) -> (i32, String, String) {
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(&["--quiet", "--device", "cpu"]);
    args.extend_from_slice(extra);
    blaze(&args)
}

fn write_scene(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write scene");
    p
}

/// Runs a bad scene and checks the error names each of `needles`, exits 2
/// and leaves no output directory.
fn rejects(test: &str, text: &str, needles: &[&str]) {
    let dir = common::scratch_dir(test);
    let scene = write_scene(&dir, "bad.toml", text);
    let out = dir.join("out");
    let (code, _, err) = blaze(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 2, "{test}: exit code {code}, stderr: {err}");
    assert!(
        err.contains("bad.toml"),
        "{test}: error does not name the file: {err}"
    );
    for n in needles {
        assert!(
            err.contains(n),
            "{test}: error does not mention `{n}`: {err}"
        );
    }
    assert!(
        !out.exists(),
        "{test}: an output directory was created for bad input"
    );
}

#[test]
fn good_run_writes_every_output() {
    let dir = common::scratch_dir("good");
    let text = base();
    let scene = write_scene(&dir, "ok.toml", &text);
    let out = dir.join("out");
    let (code, _, err) = blaze(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--trace",
        "0,5",
        "--quiet",
        "--device",
        "cpu",
    ]);
    assert_eq!(code, 0, "{err}");
    let stats = std::fs::read_to_string(out.join("stats.csv")).unwrap();
    let mut lines = stats.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("step,time_s,ke_trans_J,"), "{header}");
    // Rows at steps 0, 10, ..., 50.
    assert_eq!(lines.count(), 6);
    let fin = std::fs::read_to_string(out.join("final.csv")).unwrap();
    assert_eq!(fin.lines().count(), 1 + 64);
    assert!(fin.lines().next().unwrap().contains("qw,qx,qy,qz"));
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert_eq!(trace.lines().count(), 1 + 6 * 2);
    assert_eq!(
        std::fs::read_to_string(out.join("scene.toml")).unwrap(),
        text
    );
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left behind");
}

#[test]
fn unknown_field_is_rejected_with_its_line() {
    rejects(
        "unknown",
        &scene(Parts {
            law: Parts::default().law.raw("stifness = 3.0"),
            ..Parts::default()
        })
        .to_toml(),
        &["stifness", "line"],
    );
}

#[test]
fn wrong_type_is_rejected() {
    rejects(
        "wrongtype",
        &base().replace("radius = 0.005", "radius = \"small\""),
        &["radius", "line"],
    );
}

#[test]
fn negative_radius_is_rejected() {
    rejects(
        "negradius",
        &scene(Parts {
            radius: -0.005,
            ..Parts::default()
        })
        .to_toml(),
        &["particle_type[0].radius", "-0.005"],
    );
}

#[test]
fn zero_density_is_rejected() {
    rejects(
        "zerodensity",
        &scene(Parts {
            density: 0.0,
            ..Parts::default()
        })
        .to_toml(),
        &["particle_type[0].density", "= 0"],
    );
}

#[test]
fn particle_outside_the_world_is_rejected() {
    rejects(
        "outside",
        &scene(Parts {
            origin: [0.01, 0.01, 0.2],
            ..Parts::default()
        })
        .to_toml(),
        &["particles[0]", "outside the world", "z+"],
    );
}

#[test]
fn overlapping_grid_is_rejected() {
    rejects(
        "overlap",
        &scene(Parts {
            spacing: 0.009,
            ..Parts::default()
        })
        .to_toml(),
        &["particles", "overlap"],
    );
}

#[test]
fn time_step_above_critical_is_refused_unless_forced() {
    let text = scene(Parts::default()).dt(1.0e-3).to_toml();
    rejects("bigdt", &text, &["simulation.dt", "0.001", "critical"]);
    let dir = common::scratch_dir("bigdt-forced");
    let scene = write_scene(&dir, "forced.toml", &text);
    let (code, out, err) = blaze(&["check", scene.to_str().unwrap(), "--force-dt"]);
    assert_eq!(code, 0, "{out}{err}");
}

#[test]
fn missing_contact_law_is_rejected() {
    let text = scene(Parts {
        wall_material: "steel",
        ..Parts::default()
    })
    .material("steel")
    .to_toml();
    rejects("nolaw", &text, &["wall[0]", "steel", "no [[contact]]"]);
}

#[test]
fn bad_flag_exits_2() {
    let dir = common::scratch_dir("badflag");
    let scene = write_scene(&dir, "ok.toml", &base());
    let (code, _, err) = blaze(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        "/nonexistent/x",
        "--device",
        "tpu",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--device") && err.contains("tpu"), "{err}");
}

#[test]
fn bad_wall_limit_is_refused_before_any_output() {
    let dir = common::scratch_dir("wall-limit");
    let scene = write_scene(&dir, "ok.toml", &base());
    let out = dir.join("out");
    for bad in ["-5", "0", "inf"] {
        let (code, _, err) = blaze(&[
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--wall-limit",
            bad,
        ]);
        assert_ne!(code, 0, "{bad}: {err}");
        assert!(err.contains("--wall-limit") && err.contains(bad), "{err}");
        assert!(!out.exists(), "{bad}");
    }
}

#[test]
fn missing_scene_file_exits_2() {
    let (code, _, err) = blaze(&["check", "/nonexistent/scene.toml"]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent/scene.toml"), "{err}");
}

#[test]
fn gpu_request_without_backend_fails_clearly() {
    let dir = common::scratch_dir("gpu");
    let scene = write_scene(&dir, "ok.toml", &base());
    let out = dir.join("out");
    let (code, _, err) = blaze(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--device",
        "gpu",
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("gpu"), "{err}");
    assert!(!out.exists());
}

#[test]
fn size_ratio_beyond_two_is_reported() {
    let dir = common::scratch_dir("ratio");
    let text = scene(Parts::default())
        .sphere_type("boulder", 0.02, 2500.0, "glass")
        .to_toml();
    let scene = write_scene(&dir, "ratio.toml", &text);
    let (code, out, err) = blaze(&["check", scene.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("differ by 4.0x"), "{out}");
}

/// Every scene shipped in scenes/ loads (the README names them; one once
/// did not parse).
#[test]
fn every_shipped_scene_loads() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let m = blaze_host::scene::load_scene(&p, &blaze_host::scene::LoadOptions::default());
            assert!(
                m.is_ok(),
                "{}: {}",
                p.display(),
                m.err().map(|e| e.to_string()).unwrap_or_default()
            );
            n += 1;
        }
    }
    assert!(n >= 10, "only {n} scenes found in {}", dir.display());
}

/// A second run into the same `--out` is refused with exit 2 and leaves the
/// first run's files as they were, unless `--overwrite` is given; an
/// `--out` that is a file is refused before anything is written.
#[test]
fn an_earlier_run_is_not_overwritten_unasked() {
    let dir = common::scratch_dir("overwrite");
    let scene = write_scene(&dir, "ok.toml", &base());
    let out = dir.join("out");
    let run = |extra: &[&str]| run_on_cpu(&scene, &out, extra);
    assert_eq!(run(&[]).0, 0);
    let marker = out.join("stats.csv");
    std::fs::write(&marker, "the user's file").unwrap();
    let (code, _, err) = run(&[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--out") && err.contains("--overwrite"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&marker).unwrap(), "the user's file");
    let (code, _, err) = run(&["--overwrite"]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read_to_string(&marker)
        .unwrap()
        .starts_with("step,"));

    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let (code, _, err) = blaze(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        file.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not a directory"), "{err}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");

    // Below a file: refused before the scene loads, the cause said once.
    let below = file.join("run");
    let (code, _, err) = blaze(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        below.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.matches("is not a directory").count(), 1, "{err}");
    assert!(err.contains("--out"), "{err}");
}

/// A panic (a bug) ends the binary with one line and exit code 3, not a
/// backtrace and 101.
#[test]
fn a_panic_exits_3_with_one_line() {
    let out = Command::new(env!("CARGO_BIN_EXE_blaze"))
        .arg("info")
        .env("BLAZE_TEST_PANIC", "1")
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: internal error"), "{err}");
}

#[test]
fn zero_threads_are_refused() {
    let (code, _, err) = blaze(&["--threads", "0", "info"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--threads 0"), "{err}");
}

/// `check` counts a hopper's mesh walls, not only its planes.
#[test]
fn check_counts_mesh_walls() {
    let (code, out, err) = blaze(&["check", "scenes/marble-hopper.toml"]);
    assert_eq!(code, 0, "{err}");
    let meshes = out
        .split(" mesh walls")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse::<usize>().ok());
    assert!(meshes.is_some_and(|n| n > 0), "{out}");
}

/// A run that a guard stops at its first state (here a bead too fast for
/// the step) keeps its statistics row and the state it stopped in.
#[test]
fn a_run_stopped_at_step_0_keeps_its_outputs() {
    let dir = common::scratch_dir("stop0");
    let text = common::one_bead(1.0e4, [0.0, 0.0, 0.5], [0.0, 0.0, -1.0e3], true)
        .dt(1.0e-4)
        .duration(0.01)
        .to_toml();
    let scene = write_scene(&dir, "fast.toml", &text);
    let out = dir.join("out");
    let (code, _, err) = run_on_cpu(&scene, &out, &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("tunnelling") && err.contains("step 0"),
        "{err}"
    );
    let stats = std::fs::read_to_string(out.join("stats.csv")).expect("stats.csv");
    assert_eq!(stats.lines().count(), 2, "{stats}");
    assert!(stats.lines().nth(1).unwrap().starts_with("0,"), "{stats}");
    assert!(out.join("failed.csv").is_file());
}

/// `blaze check` names a neighbour list's skin, rule and cell.
#[test]
fn check_prints_the_neighbour_list() {
    let dir = common::scratch_dir("check-list");
    let text = scene(Parts::default()).skin(5.0e-4).to_toml();
    let path = write_scene(&dir, "list.toml", &text);
    let (code, out, err) = blaze(&["check", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("neighbour list: skin 5.000e-4 m") && out.contains("rebuilt by displacement"),
        "{out}"
    );
    let (_, out, _) = blaze(&[
        "check",
        write_scene(&dir, "base.toml", &base()).to_str().unwrap(),
    ]);
    assert!(!out.contains("neighbour list"), "{out}");
}

/// `blaze check` names each pair's law, and the contact store with its
/// size; a bad tangential law exits 2 naming the field.
#[test]
fn check_prints_each_contact_law() {
    let dir = common::scratch_dir("check-laws");
    let law = Contact::linear(1.0e4)
        .restitution(0.5)
        .friction(0.5)
        .history()
        .rolling_friction(0.1);
    let text = scene(Parts {
        law,
        ..Parts::default()
    })
    .to_toml();
    let path = write_scene(&dir, "laws.toml", &text);
    let (code, out, err) = blaze(&["check", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("bead x bead: linear K_N 1.000e4 N/m, mu 0.5, tangential history"),
        "{out}"
    );
    assert!(out.contains("rolling cdt (mu_r 0.1"), "{out}");
    assert!(
        out.contains("contact store: 16 slots per particle"),
        "{out}"
    );
    let (code, out, _) = blaze(&[
        "check",
        write_scene(&dir, "base.toml", &base()).to_str().unwrap(),
    ]);
    assert_eq!(code, 0);
    assert!(
        out.contains("viscous tangential") && !out.contains("contact store"),
        "{out}"
    );
    let bad = scene(Parts {
        law: Contact::linear(1.0e4)
            .restitution(0.5)
            .raw("tangential = \"spring\""),
        ..Parts::default()
    })
    .to_toml();
    rejects(
        "bad-tangential",
        &bad,
        &["contact[0].tangential", "\"spring\""],
    );
}

/// A reader that closes the pipe early (`blaze check X | head -1`) ends
/// the binary quietly, as SIGPIPE ends a C tool, not as a bug.
#[test]
fn a_closed_pipe_is_not_a_bug() {
    use std::io::Read;
    let mut child = Command::new(env!("CARGO_BIN_EXE_blaze"))
        .args(["check", "scenes/marble-hopper.toml"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    drop(child.stdout.take());
    let mut err = String::new();
    child
        .stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut err)
        .expect("reads");
    let status = child.wait().expect("waits");
    assert_eq!(status.code(), Some(141), "{err}");
    assert!(!err.contains("internal error"), "{err}");
}
