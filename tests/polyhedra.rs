//! Polyhedra in motion: the validate cases (rest, incline), a corner drop,
//! mixed scenes, and shape errors in scene files.

mod common;

use blaze_host::engine::sim::{build_backend, Device, Precision};
use blaze_host::scene::builder::{
    Contact, Particle, ParticleType, Particles, SceneBuilder, Shape, Wall,
};
use blaze_host::scene::{parse_scene, LoadOptions};
use blaze_host::tools::validate::{run_case, Check};

fn assert_case(name: &str, device: Device) {
    let checks: Vec<Check> = run_case(name, device).expect("case runs");
    let failed: Vec<String> = checks
        .iter()
        .filter(|c| !c.pass())
        .map(|c| format!("{}: {:e}", c.quantity, c.measured))
        .collect();
    assert!(failed.is_empty(), "{name}: {failed:?}");
}

fn cube_comes_to_rest_flat(d: Device) {
    assert_case("cube-at-rest", d);
}
test_device!(rest, cube_comes_to_rest_flat);

fn cube_slides_only_above_the_friction_angle(d: Device) {
    assert_case("cube-on-incline", d);
}
test_device!(incline, cube_slides_only_above_the_friction_angle);

/// The GPU runs f32: the same cases in f32 on the CPU check the f32 bounds
/// here too (the GPU's rounding differs: it fuses multiply-adds).
#[test]
fn cube_on_incline_in_f32() {
    common::assert_checks(
        &blaze_host::tools::validate::cube_on_incline_with(Device::Cpu, Precision::F32).unwrap(),
    );
}

#[test]
fn cube_at_rest_in_f32() {
    common::assert_checks(
        &blaze_host::tools::validate::cube_at_rest_with(Device::Cpu, Precision::F32).unwrap(),
    );
}

/// A cube dropped onto one corner, its centre of mass a little to +x of
/// that corner, topples towards +x: gravity's moment about the corner,
/// (+x) x (-z m g), points along +y, so w_y grows positive.
fn cube_dropped_on_its_corner_rotates_the_right_way(device: Device) {
    let q = glam::DQuat::from_rotation_y(0.15)
        * glam::DQuat::from_rotation_arc(glam::DVec3::ONE.normalize(), -glam::DVec3::Z);
    let text = SceneBuilder::new()
        .dt_auto()
        .duration(0.03)
        .material("m")
        .contact(
            "m",
            "m",
            Contact::linear(1.0e4).restitution(0.3).friction(0.6),
        )
        .particle_type(ParticleType::new(
            "cube",
            Shape::Box([0.01; 3]),
            2500.0,
            "m",
        ))
        .wall(Wall::floor("m"))
        .particles(
            Particles::list("cube")
                .with(Particle::at([0.0, 0.0, 0.0175]).orientation([q.w, q.x, q.y, q.z])),
        )
        .to_toml();
    let model = parse_scene(&text, "corner", &LoadOptions::default()).unwrap();
    // The lowest corner lies to -x of the centre.
    let lowest = model.shapes[0]
        .vertices
        .iter()
        .map(|v| q * glam::DVec3::from_array(*v))
        .min_by(|a, b| a.z.partial_cmp(&b.z).unwrap())
        .unwrap();
    assert!(
        lowest.x < -1e-3,
        "set-up: the corner must lie to -x of the centre ({lowest:?})"
    );
    let mut b = build_backend(&model, device, common::best_precision(device)).unwrap();
    let mut touched = false;
    for _ in 0..model.steps {
        b.step().unwrap();
        touched |= b.stats().unwrap().wall_contacts > 0;
    }
    let r = b.snapshot().unwrap()[0];
    assert!(touched, "the cube never reached the floor");
    assert!(
        r.angvel[1] > 1.0,
        "w_y = {} rad/s: it should topple towards +x",
        r.angvel[1]
    );
}
test_device!(corner, cube_dropped_on_its_corner_rotates_the_right_way);

/// Mixed spheres and polyhedra settle in a box, the scene file's packing.
fn mixed_packing_settles(device: Device) {
    let model = parse_scene(
        include_str!("../scenes/mixed-packing.toml"),
        "mixed",
        &LoadOptions::default(),
    )
    .unwrap();
    assert!(model.flags.polyhedra && model.types.len() == 2);
    let mut b = build_backend(&model, device, Precision::F32).unwrap();
    let s0 = b.stats().unwrap();
    for _ in 0..model.steps {
        b.step().unwrap();
    }
    let s = b.stats().unwrap();
    let released = s0.pe_grav - s.pe_grav;
    assert!(
        released > 0.0 && s.ke_trans + s.ke_rot < 0.02 * released,
        "ke {} of {released} J",
        s.ke_trans + s.ke_rot
    );
    assert!(
        s.max_overlap_ratio < 0.1,
        "overlap/radius {}",
        s.max_overlap_ratio
    );
}
test_device!(mixed, mixed_packing_settles);

fn err_of(text: &str) -> String {
    parse_scene(text, "bad.toml", &LoadOptions::default())
        .unwrap_err()
        .to_string()
}

#[test]
fn shape_errors_name_the_field() {
    let base = include_str!("../scenes/mixed-packing.toml");
    let e = err_of(&base.replace("shape = \"hexagonal_prism\"", "shape = \"blob\""));
    assert!(
        e.contains("particle_type[1].shape") && e.contains("blob"),
        "{e}"
    );
    let dir = common::scratch_dir("mesh");
    let flat = dir.join("flat.obj");
    std::fs::write(&flat, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\n").unwrap();
    let text = base.replace(
        "shape = \"hexagonal_prism\"\nradius = 0.006",
        &format!("shape = \"mesh\"\nfile = \"{}\"", flat.display()),
    );
    let e = err_of(&text);
    assert!(
        e.contains("particle_type[1].file") && e.contains("flat.obj") && e.contains("coplanar"),
        "{e}"
    );
    let bad = dir.join("bad.obj");
    std::fs::write(&bad, "v 0 0 0\nv 1 x 0\n").unwrap();
    let e = err_of(&base.replace(
        "shape = \"hexagonal_prism\"\nradius = 0.006",
        &format!("shape = \"mesh\"\nfile = \"{}\"", bad.display()),
    ));
    assert!(e.contains("line 2") && e.contains("`x`"), "{e}");
}

#[test]
fn a_mesh_file_becomes_its_hull() {
    let dir = common::scratch_dir("mesh-ok");
    let obj = dir.join("tet.obj");
    // A tetrahedron plus an interior point, which the hull drops.
    std::fs::write(
        &obj,
        "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nv 0.001 0.001 0.001\n",
    )
    .unwrap();
    let base = include_str!("../scenes/mixed-packing.toml");
    let text = base.replace(
        "shape = \"hexagonal_prism\"\nradius = 0.006",
        &format!("shape = \"mesh\"\nfile = \"{}\"", obj.display()),
    );
    let m = parse_scene(&text, "mesh", &LoadOptions::default()).unwrap();
    let hull = &m.shapes[0];
    assert_eq!((hull.vertices.len(), hull.faces.len()), (4, 4));
    let t = &m.types[1];
    assert!(
        (t.mass - 2500.0 * 1e-6 / 6.0).abs() < 1e-12,
        "mass {}",
        t.mass
    );
}
