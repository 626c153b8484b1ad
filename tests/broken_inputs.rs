//! Broken inputs through the real binary, one table row per case: values
//! each in range whose derived quantities are not (masses, coefficients,
//! the step, the step count, the energy scale, the positions' extent, the
//! grid), sizes past the cap or the memory, and what the fuzzer found
//! (tests/corpus). Each must make `blaze check` and `blaze run` exit 2
//! with a message naming the file, the field and the value, and `run` must
//! write nothing.

mod common;

use std::path::Path;
use std::process::Command;

use blaze_host::scene::builder::{
    Contact, Particle, ParticleType, Particles, SceneBuilder, Shape, Wall,
};

/// The memory the binary may count as available in these tests
/// (`BLAZE_MEMORY_LIMIT`), so the size cases are refused on any machine.
const MEMORY_LIMIT: &str = "1000000000";

/// A scene under test: its text, and where it must be refused.
struct Case {
    name: &'static str,
    text: String,
    /// The field the message must name.
    field: &'static str,
    /// The value (or the derived quantity) the message must give.
    value: &'static str,
    /// Extra arguments to both commands (`--precision f64`).
    args: &'static [&'static str],
}

/// The good contact law.
fn law() -> Contact {
    Contact::linear(1.0e4).restitution(0.5)
}

/// Glass beads of `radius` and `density` with contact law `law`, walls
/// and particles still to add, and no step count.
fn glass(radius: f64, density: f64, law: Contact) -> SceneBuilder {
    SceneBuilder::new()
        .dt_auto()
        .material("glass")
        .contact("glass", "glass", law)
        .sphere_type("bead", radius, density, "glass")
}

/// 8 glass beads of `radius` and `density` in a closed 10 cm box, 20 steps.
fn beads(radius: f64, density: f64) -> SceneBuilder {
    in_box(glass(radius, density, law()).steps(20), [0.1; 3])
}

/// 8 beads in a closed box up to `top`.
fn in_box(b: SceneBuilder, top: [f64; 3]) -> SceneBuilder {
    b.wall(Wall::boxed([0.0; 3], top, "glass"))
        .particles(Particles::grid("bead", [0.02; 3], 0.03, [2, 2, 2]))
}

/// One bead at `pos` with velocity `vel`, no walls.
fn lone_bead(pos: [f64; 3], vel: [f64; 3]) -> SceneBuilder {
    glass(0.005, 2500.0, law())
        .steps(20)
        .particles(Particles::list("bead").with(Particle::at(pos).velocity(vel)))
}

fn corpus(file: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/corpus")
        .join(file);
    std::fs::read_to_string(&path).expect("read a corpus file")
}

fn cases() -> Vec<Case> {
    let case = |name, b: SceneBuilder, field, value| Case {
        name,
        text: b.to_toml(),
        field,
        value,
        args: &[],
    };
    let hexagon = |r| {
        beads(0.005, 2500.0).particle_type(ParticleType::new(
            "prism",
            Shape::Builtin("hexagonal_prism".into(), r),
            2500.0,
            "glass",
        ))
    };
    let second_block = |counts| {
        beads(0.005, 2500.0).particles(Particles::grid("bead", [0.02, 0.02, 0.08], 0.03, counts))
    };
    vec![
        // Derived quantities.
        case(
            "radius-1e-300",
            beads(1e-300, 2500.0),
            "particle_type[0]",
            "1e-300",
        ),
        case(
            "density-1e-300",
            beads(0.005, 1e-300),
            "particle_type[0]",
            "1e-300",
        ),
        case(
            "polyhedron-radius-1e308",
            hexagon(1e308),
            "particle_type[1].radius",
            "1e308",
        ),
        case(
            "stiffness-1e300",
            in_box(
                glass(0.005, 2500.0, Contact::linear(1e300).restitution(0.5)).steps(20),
                [0.1; 3],
            ),
            "contact[0].stiffness",
            "1e300",
        ),
        case(
            "dt-1e-40",
            beads(0.005, 2500.0).dt(1e-40),
            "simulation.dt",
            "1e-40",
        ),
        case(
            "duration-1e20",
            in_box(glass(0.005, 2500.0, law()).duration(1e20), [0.1; 3]),
            "simulation.duration",
            "1e20",
        ),
        case(
            "position-1e39",
            lone_bead([1e39, 0.0, 0.0], [0.0; 3]),
            "particles, walls",
            "1e39",
        ),
        case(
            "position-minus-1e300",
            lone_bead([0.0, -1e300, 0.0], [0.0; 3]),
            "particles, walls",
            "1e300",
        ),
        case(
            "box-top-1e308",
            in_box(glass(0.005, 2500.0, law()).steps(20), [0.1, 0.1, 1e308]),
            "particles, walls",
            "1e308",
        ),
        case(
            "velocity-1e30",
            lone_bead([0.0; 3], [1e30, 0.0, 0.0]),
            "particles (id 0)",
            "1e30",
        ),
        Case {
            args: &["--precision", "f64"],
            ..case(
                "tall-box-1e7",
                in_box(glass(0.005, 2500.0, law()).steps(20), [0.1, 0.1, 1e7]),
                "grid",
                "cells would widen",
            )
        },
        case(
            "f32-far-from-origin",
            lone_bead([1000.0, 0.0, 0.0], [0.0; 3]),
            "particles, walls",
            "f32",
        ),
        // Sizes.
        case(
            "counts-past-2^64",
            second_block([1 << 32, 1 << 32, 2]),
            "particles[1].grid.counts",
            "4294967296",
        ),
        case(
            "counts-past-the-cap",
            second_block([1 << 20, 1 << 20, 1]),
            "particles[1].count",
            "1099511627776",
        ),
        case(
            "2e8-particles",
            second_block([1000, 1000, 200]),
            "particles",
            "200000008 particles",
        ),
        case(
            "contact-store-too-big",
            glass(0.005, 2500.0, law().friction(0.3).history())
                .steps(20)
                .contact_slots(256)
                .wall(Wall::boxed([0.0; 3], [1.2, 1.2, 0.6], "glass"))
                .particles(Particles::grid("bead", [0.02; 3], 0.011, [100, 100, 50])),
            "particles",
            "500000 particles",
        ),
        // Found by the fuzzer.
        Case {
            name: "corpus/polyhedron-radius-1e308",
            text: corpus("polyhedron-radius-1e308.toml"),
            field: "particle_type[0].radius",
            value: "1e308",
            args: &[],
        },
    ]
}

fn blaze(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_blaze"))
        .args(args)
        .env("BLAZE_MEMORY_LIMIT", MEMORY_LIMIT)
        .output()
        .expect("run blaze");
    let code = out.status.code().unwrap_or(-1);
    (code, String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Why `c` was not refused as it should be, by one command.
fn refusal(c: &Case, scene: &Path, out: &Path, command: &str) -> Option<String> {
    let mut args = vec![command, scene.to_str()?];
    if command == "run" {
        args.extend_from_slice(&["--out", out.to_str()?, "--quiet", "--device", "cpu"]);
    }
    args.extend_from_slice(c.args);
    let (code, err) = blaze(&args);
    let file = scene.file_name()?.to_str()?;
    let missing: Vec<&str> = [file, c.field, c.value]
        .into_iter()
        .filter(|n| !err.contains(n))
        .collect();
    if code != 2 || !missing.is_empty() {
        return Some(format!(
            "{}: blaze {command}: exit {code}, missing {missing:?} in: {err}",
            c.name
        ));
    }
    if out.exists() {
        return Some(format!(
            "{}: blaze {command} wrote {}",
            c.name,
            out.display()
        ));
    }
    None
}

#[test]
fn each_broken_input_is_refused_by_check_and_run_with_nothing_written() {
    let dir = common::scratch_dir("broken-inputs");
    let mut failures = Vec::new();
    for (k, c) in cases().iter().enumerate() {
        let scene = dir.join(format!("case-{k}.toml"));
        std::fs::write(&scene, &c.text).expect("write the scene");
        let out = dir.join(format!("out-{k}"));
        for command in ["check", "run"] {
            failures.extend(refusal(c, &scene, &out, command));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The far-from-origin case is refused for f32 alone: in f64 its positions
/// are resolved finely enough, and the same scene checks.
#[test]
fn a_scene_too_far_for_f32_checks_in_f64() {
    let dir = common::scratch_dir("far-f64");
    let scene = dir.join("far.toml");
    std::fs::write(&scene, lone_bead([1000.0, 0.0, 0.0], [0.0; 3]).to_toml()).expect("write");
    let (code, err) = blaze(&["check", scene.to_str().expect("path"), "--precision", "f64"]);
    assert_eq!(code, 0, "{err}");
}
