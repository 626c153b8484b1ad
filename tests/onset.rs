//! `simulation.contact_onset`: contacts of spheres that begin and end inside
//! a step (the window, the default) or at steps (`"at_step"`, the paper's
//! eq. 2). The sphere passes compile the window out for `"at_step"`; the
//! passes with polyhedra read it at run time as a window of zero steps.
//! The two must give the same forces, which is checked here by running
//! binary collisions once alone (the compiled-out pass) and once beside an
//! idle cube (the polyhedron pass).

mod common;

use blaze_host::backend::ParticleRow;
use blaze_host::engine::model::Model;
use blaze_host::engine::sim::{build_backend, Device};
use blaze_host::scene::builder::{
    Contact, Particle, ParticleType, Particles, SceneBuilder, Shape, Wall,
};
use blaze_host::scene::{parse_scene, LoadOptions};
use blaze_kernels::closed_form;

const R: f64 = 0.005;
const RHO: f64 = 2500.0;
const K: f64 = 2.0e4;
const E: f64 = 0.3;
const HALF: f64 = 0.04;
const DT: f64 = 1.0e-5;
const STEPS: u64 = 600;

/// Binary collisions without gravity in a closed box: a head-on and an
/// oblique pair of spheres, and two spheres hitting walls, one square on
/// and one at a slant, each over within the steps; with `cube`, a cube
/// parked at rest in a corner, clear of them all.
fn collisions(at_step: bool, cube: bool) -> SceneBuilder {
    let v = 0.5;
    let w = HALF - R - 0.001;
    let balls = Particles::list("ball")
        .with(Particle::at([-0.006, 0.0, 0.0]).velocity([v, 0.0, 0.0]))
        .with(Particle::at([0.006, 0.0, 0.0]).velocity([-v, 0.0, 0.0]))
        .with(Particle::at([-0.006, 0.02, 0.0]).velocity([v, 0.0, 0.0]))
        .with(Particle::at([0.006, 0.024, 0.0]).velocity([-v, 0.0, 0.0]))
        .with(Particle::at([w, -0.02, 0.0]).velocity([v, 0.0, 0.0]))
        .with(Particle::at([0.0, -0.02, -w]).velocity([0.3, 0.0, -v]));
    let mut s = SceneBuilder::new()
        .dt(DT)
        .steps(STEPS)
        .gravity([0.0; 3])
        .narrow_phase("flat")
        .material("m")
        .contact("m", "m", Contact::linear(K).restitution(E))
        .sphere_type("ball", R, RHO, "m")
        .wall(Wall::boxed([-HALF; 3], [HALF; 3], "m"))
        .particles(balls);
    if at_step {
        s = s.contacts_at_step();
    }
    if cube {
        let c = 0.8 * HALF;
        s = s
            .particle_type(ParticleType::new(
                "cube",
                Shape::Builtin("cube".into(), R),
                RHO,
                "m",
            ))
            .particles(Particles::list("cube").with(Particle::at([c; 3])));
    }
    s
}

fn load(b: SceneBuilder) -> Model {
    parse_scene(&b.to_toml(), "onset-test", &LoadOptions::default()).expect("scene")
}

/// The spheres' rows after the scene's steps.
fn spheres_after(model: &Model, d: Device) -> Vec<ParticleRow> {
    let mut b = build_backend(model, d, common::best_precision(d)).expect("backend");
    for _ in 0..model.steps {
        b.step().expect("step");
    }
    let mut rows = b.snapshot().expect("snapshot");
    rows.retain(|r| r.id < 6);
    rows
}

/// The largest difference of a sphere's velocity between two runs, over
/// the speed `v`.
fn velocity_gap(a: &[ParticleRow], b: &[ParticleRow]) -> f64 {
    assert_eq!(a.len(), 6);
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| (0..3).map(move |k| (x.vel[k] - y.vel[k]).abs()))
        .fold(0.0, f64::max)
        / 0.5
}

/// At steps, the sphere pass compiled without the window and the
/// polyhedron pass with a window of zero steps rebound every sphere alike,
/// to rounding (the polyhedron pass gives spheres the rounding of a
/// contact torque, so not bit for bit); with the window (the default)
/// the same rebounds differ by the onset's share of a step.
fn at_step_passes_agree(d: Device) {
    let compiled_out = spheres_after(&load(collisions(true, false)), d);
    let at_run_time = spheres_after(&load(collisions(true, true)), d);
    let windowed = spheres_after(&load(collisions(false, false)), d);
    let rounding = if d == Device::Gpu { 1e-5 } else { 1e-11 };
    let same = velocity_gap(&compiled_out, &at_run_time);
    let other = velocity_gap(&compiled_out, &windowed);
    assert!(
        same < rounding,
        "at steps, the two passes differ by {same:e} of v"
    );
    assert!(
        other > 1e-3,
        "the window changed the rebounds by only {other:e} of v"
    );
    for r in &compiled_out {
        let speed = r.vel.iter().map(|c| c * c).sum::<f64>().sqrt();
        assert!(
            speed < 0.5 * 0.9,
            "sphere {} never collided: {speed} m/s",
            r.id
        );
    }
}
test_device!(at_step_agrees, at_step_passes_agree);

/// At steps the dashpot is eq. 2's closed form `2 zeta sqrt(K m_eff)`;
/// inside steps the resolver corrects it for the integrator's collision
/// at the scene's step (`closed_form::stepped_damping_ratio`).
#[test]
fn at_step_keeps_the_closed_form_dashpot() {
    let m = RHO * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let m_eff = closed_form::effective_mass(m, m);
    let zeta = closed_form::damping_ratio_from_restitution(E);
    let eta = closed_form::damping_coefficient(zeta, K, m_eff);
    let at_step = load(collisions(true, false));
    let in_step = load(collisions(false, false));
    let rel = |x: f64| (x - eta).abs() / eta;
    assert!(
        rel(at_step.pair_params[0].eta) < 1e-12,
        "{}",
        at_step.pair_params[0].eta
    );
    assert!(
        rel(in_step.pair_params[0].eta) > 1e-4,
        "{}",
        in_step.pair_params[0].eta
    );
}

/// An unknown onset is refused, naming the field and the value.
#[test]
fn an_unknown_onset_is_refused() {
    let text = collisions(false, false).to_toml().replace(
        "[simulation]",
        "[simulation]\ncontact_onset = \"sometimes\"",
    );
    let err = parse_scene(&text, "onset-test", &LoadOptions::default())
        .expect_err("an unknown onset must be refused")
        .to_string();
    assert!(
        err.contains("simulation.contact_onset") && err.contains("sometimes"),
        "{err}"
    );
}
