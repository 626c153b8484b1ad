//! Physics beyond the validate cases: friction and rotation (slide to roll),
//! energy decay of a packing, and the choice of physics per scene.

mod common;

use blaze_host::engine::sim::{build_backend, Device, Precision};
use blaze_host::scene::builder::{Contact, Particle, Particles, SceneBuilder, Wall};
use blaze_host::scene::{parse_scene, LoadOptions};

fn slide_scene(friction: f64) -> String {
    SceneBuilder::new()
        .dt(2.0e-5)
        .duration(0.6)
        .material("rubber")
        .contact(
            "rubber",
            "rubber",
            Contact::linear(2.0e4).restitution(0.2).friction(friction),
        )
        .sphere_type("ball", 0.02, 1000.0, "rubber")
        .wall(Wall::floor("rubber"))
        .particles(
            Particles::list("ball")
                .with(Particle::at([0.0, 0.0, 0.0201]).velocity([1.0, 0.0, 0.0])),
        )
        .to_toml()
}

/// A solid sphere thrown without spin along a floor slides, then rolls at
/// 5/7 of its initial speed: angular momentum about the contact point is
/// conserved, whatever mu. Rolling means v = w r.
fn slide_to_roll(device: Device) {
    for mu in [0.2, 0.5] {
        let model = parse_scene(&slide_scene(mu), "slide", &LoadOptions::default()).expect("scene");
        assert!(model.flags.friction && model.flags.rotation);
        let mut b = build_backend(&model, device, common::best_precision(device)).expect("backend");
        for _ in 0..model.steps {
            b.step().expect("step");
        }
        let p = b.snapshot().expect("snapshot")[0];
        let v = p.vel[0];
        let roll = p.angvel[1] * 0.02; // v + w x (-r z) = 0 gives w_y = v/r
        assert!(
            (v - 5.0 / 7.0).abs() < 5e-3,
            "mu {mu}: v = {v}, expected 5/7"
        );
        assert!(
            (roll - v).abs() < 1e-3,
            "mu {mu}: w r = {roll} but v = {v}: not rolling"
        );
    }
}
test_device!(rolling, slide_to_roll);

/// Sliding time: with Coulomb friction the sphere decelerates at mu g until
/// v = w r, which takes t = 2 v0 / (7 mu g). Halfway through, the speed is
/// v0 - mu g t/2.
fn sliding_deceleration(device: Device) {
    let mu = 0.2;
    let g = 9.81;
    let t_slide = 2.0 / (7.0 * mu * g);
    let model = parse_scene(&slide_scene(mu), "slide", &LoadOptions::default()).expect("scene");
    let steps = (0.5 * t_slide / model.dt).round() as u64;
    let dt = model.dt;
    let model = model.with_stepping(dt, steps).expect("steps");
    let mut b = build_backend(&model, device, common::best_precision(device)).expect("backend");
    for _ in 0..model.steps {
        b.step().expect("step");
    }
    let t = model.steps as f64 * model.dt;
    let v = b.snapshot().expect("snapshot")[0].vel[0];
    let expected = 1.0 - mu * g * t;
    // The sphere settles onto the floor over the first ~10 ms, during which
    // the normal force (and so friction) is not yet m g.
    assert!((v - expected).abs() < 0.01, "v = {v}, expected {expected}");
}
test_device!(sliding, sliding_deceleration);

/// Frictionless spheres compile to a pass without tangential work or
/// rotation; drag only where alpha > 0.
#[test]
fn physics_follows_the_scene() {
    let m = parse_scene(&slide_scene(0.0), "slide", &LoadOptions::default()).expect("scene");
    assert!(!m.flags.friction && !m.flags.rotation && !m.flags.drag);
    let text = include_str!("../scenes/free-fall-drag.toml");
    let m = parse_scene(text, "free-fall-drag", &LoadOptions::default()).expect("scene");
    assert!(m.flags.drag && !m.flags.friction);
}

/// A settling packing loses energy: kinetic energy at the end is a small
/// fraction of the potential energy released, and the bed is at rest.
fn packing_settles(device: Device) {
    let text = include_str!("../scenes/packing.toml");
    let model = parse_scene(text, "packing", &LoadOptions::default()).expect("scene");
    // 2,000 of the 8,000 beads, for test time.
    let first = model.particles[..2000].to_vec();
    let model = model.with_particles(first).expect("particles");
    let mut b = build_backend(&model, device, Precision::F32).expect("backend");
    let s0 = b.stats().expect("stats");
    let mut last = s0;
    for _ in 0..model.steps {
        b.step().expect("step");
    }
    last = b.stats().unwrap_or(last);
    let released = s0.pe_grav - last.pe_grav;
    assert!(released > 0.0);
    let ke = last.ke_trans + last.ke_rot;
    assert!(
        ke < 1e-3 * released,
        "ke {ke} J after releasing {released} J"
    );
    // Overlaps stay small against the radius (stiffness suits the load).
    assert!(
        last.max_overlap_ratio < 0.05,
        "overlap/radius {}",
        last.max_overlap_ratio
    );
}
test_device!(packing, packing_settles);

/// A bead falling from rest at 0.75 m with dt = 2e-6 s, in f32. Each step
/// advances it by less than half an ulp of its height (3e-8 m) for the
/// first 760 steps: a plain f32 position stays at 0.75 m, and the energy
/// guard then read its kinetic energy as a blow-up, none of the potential
/// energy having been released. With compensated positions it falls as
/// z0 - g t^2 / 2, up to the velocity's own rounding: 1,000 f32 additions
/// of half an ulp of |v| at most, integrated over t.
fn slow_fall_in_f32(device: Device) {
    let text = common::one_bead(1.0e4, [0.25, -0.5, 0.75], [0.0; 3], false)
        .dt(2.0e-6)
        .duration(2.0e-3)
        .gravity([0.0, 0.0, -9.81])
        .to_toml();
    let blaze_host::scene::Scene { model, output } =
        blaze_host::scene::Scene::parse(&text, "slow-fall", &LoadOptions::default())
            .expect("scene");
    let dir = common::scratch_dir(&format!("slow-fall-{device:?}"));
    let opts = blaze_host::engine::run::RunOptions {
        out_dir: dir.join("o"),
        device,
        precision: Precision::F32,
        resume: None,
        wall_limit: None,
    };
    blaze_host::engine::run::run_model(&model, &output, &opts, &mut |_| {})
        .expect("a slow fall is no blow-up");
    let p = blaze_host::io::output::read_particles(&dir.join("o/final.csv")).expect("final.csv")[0];
    let t = model.steps as f64 * model.dt;
    let (g, v) = (9.81, 9.81 * t);
    let rounding = model.steps as f64 * (f32::EPSILON as f64 / 2.0) * v * t;
    let z = 0.75 - 0.5 * g * t * t;
    assert!(
        (p.pos[2] - z).abs() < rounding,
        "z = {} after {t} s, closed form {z} (fallen {:.3e} m, bound {rounding:.1e} m)",
        p.pos[2],
        0.75 - p.pos[2]
    );
    assert_eq!((p.pos[0], p.pos[1]), (0.25, -0.5), "no horizontal motion");
}
test_device!(slow_fall, slow_fall_in_f32);
