//! Contacts with memory: the tangential spring with history (Cundall-Strack,
//! LAMMPS' cap-and-reset), the contact store that keeps it across steps and
//! re-sorts, and the `cdt` rolling torque, each against a closed form.

mod common;

use blaze_host::backend::Backend;
use blaze_host::engine::model::Model;
use blaze_host::engine::sim::{build_backend, Device, Precision};
use blaze_host::scene::builder::{Contact, Particle, Particles, SceneBuilder, Wall};
use blaze_host::scene::{parse_scene, LoadOptions};
use blaze_host::tools::validate::{run_case, static_incline_with};
use blaze_host::Error;

fn load(text: &str) -> Model {
    parse_scene(text, "history-test", &LoadOptions::default()).expect("scene")
}

fn run_steps(b: &mut Box<dyn Backend>, n: u64) {
    for _ in 0..n {
        b.step().expect("step");
    }
}

/// The mean deceleration of particle 0 along x between times `t1` and `t2`
/// (from now, steps of `dt`).
fn deceleration(b: &mut Box<dyn Backend>, dt: f64, t1: f64, t2: f64) -> f64 {
    run_steps(b, (t1 / dt) as u64);
    let v1 = b.snapshot().expect("snapshot")[0].vel[0];
    run_steps(b, ((t2 - t1) / dt) as u64);
    let v2 = b.snapshot().expect("snapshot")[0].vel[0];
    (v1 - v2) / (t2 - t1)
}

/// The validate case: a cube held on 10, 15 and 20 degree slopes by its
/// corner springs, sliding at 35.
fn cube_holds_below_the_friction_angle(d: Device) {
    common::assert_checks(&run_case("static-incline", d).expect("case runs"));
}
test_device!(static_incline, cube_holds_below_the_friction_angle);

/// The GPU runs f32: the same case in f32 here.
#[test]
fn cube_holds_in_f32() {
    common::assert_checks(&static_incline_with(Device::Cpu, Precision::F32).expect("case runs"));
}

const R: f64 = 0.01;
const RHO: f64 = 2500.0;
const K: f64 = 2.0e4;

fn sphere_mass() -> f64 {
    RHO * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3)
}

/// A sphere on a floor, thrown along x without spin, under the law `law`.
fn rolling_scene(law: Contact, dt: f64, duration: f64, v0: f64, spin: f64) -> String {
    SceneBuilder::new()
        .dt(dt)
        .duration(duration)
        .material("m")
        .contact("m", "m", law)
        .sphere_type("ball", R, RHO, "m")
        .wall(Wall::floor("m"))
        .particles(
            Particles::list("ball").with(
                Particle::at([0.0, 0.0, R])
                    .velocity([v0, 0.0, 0.0])
                    .angular_velocity([0.0, spin, 0.0]),
            ),
        )
        .to_toml()
}

/// A sphere held on a plane by a stiff Coulomb limit, its contact point
/// given a tangential speed: the tangential spring oscillates at
/// `w = sqrt(k_t (1/m + R^2/I))` (undamped), and the centre's speed with
/// it, between v0 and 3/7 v0 about the rolling 5/7 v0. Measured from the
/// times of the speed's maxima over ten periods, once the normal contact
/// has settled.
fn tangential_spring_oscillates_at_its_frequency(d: Device) {
    let (v0, dt) = (0.01, 5e-6);
    let law = Contact::linear(K)
        .restitution(0.5)
        .friction(10.0)
        .history()
        .tangential_stiffness(K)
        .tangential_damping(0.0);
    let m = sphere_mass();
    let omega = (K * (1.0 / m + R * R / (0.4 * m * R * R))).sqrt();
    let period = 2.0 * std::f64::consts::PI / omega;
    let model = load(&rolling_scene(law, dt, 1.0, v0, 0.0));
    let mut b = build_backend(&model, d, common::best_precision(d)).expect("backend");
    run_steps(&mut b, (3.0 * period / dt) as u64);
    let mut v = [0.0f64; 3];
    let mut peaks = Vec::new();
    let mut mean = 0.0;
    let n = (10.5 * period / dt) as u64;
    for k in 0..n {
        b.step().expect("step");
        v = [v[1], v[2], b.snapshot().expect("snapshot")[0].vel[0]];
        mean += v[2] / n as f64;
        if k >= 2 && v[1] > v[0] && v[1] >= v[2] {
            // The parabola through the three samples peaks at this offset.
            let off = 0.5 * (v[0] - v[2]) / (v[0] - 2.0 * v[1] + v[2]);
            peaks.push((k as f64 - 1.0 + off) * dt);
        }
    }
    assert!(peaks.len() >= 9, "{} maxima in ten periods", peaks.len());
    let measured = (peaks[peaks.len() - 1] - peaks[0]) / (peaks.len() - 1) as f64;
    eprintln!("period {measured:.6e} s, closed form {period:.6e} s, mean speed {mean:.6e}");
    assert!(
        (measured / period - 1.0).abs() < 2e-3,
        "period {measured:e} s, closed form {period:e} s"
    );
    assert!(
        (mean / (5.0 / 7.0 * v0) - 1.0).abs() < 2e-2,
        "mean speed {mean:e}, rolling 5/7 v0 = {:e}",
        5.0 / 7.0 * v0
    );
}
test_device!(
    spring_frequency,
    tangential_spring_oscillates_at_its_frequency
);

/// Slide to roll with history: the sliding phase is the Coulomb limit, as
/// without history, so the sphere ends rolling at 5/7 of its speed.
fn slides_then_rolls_at_five_sevenths(d: Device) {
    for mu in [0.2, 0.5] {
        let law = Contact::linear(K).restitution(0.2).friction(mu).history();
        let model = load(&rolling_scene(law, 2e-5, 0.6, 1.0, 0.0));
        let mut b = build_backend(&model, d, common::best_precision(d)).expect("backend");
        run_steps(&mut b, model.steps);
        let p = b.snapshot().expect("snapshot")[0];
        let (v, roll) = (p.vel[0], p.angvel[1] * R);
        assert!(
            (v - 5.0 / 7.0).abs() < 5e-3,
            "mu {mu}: v = {v}, expected 5/7"
        );
        assert!((roll - v).abs() < 1e-3, "mu {mu}: w r = {roll}, v = {v}");
    }
}
test_device!(slide_to_roll, slides_then_rolls_at_five_sevenths);

/// The `cdt` rolling torque `mu_r F_n R` against a rolling sphere: rolling
/// without slip, it decelerates at `5/7 mu_r g` and stops at `v0 / a`.
fn rolling_resistance_decelerates_at_its_closed_form(d: Device) {
    let (mu_r, v0, g) = (0.05, 0.1, 9.81);
    let a = 5.0 / 7.0 * mu_r * g;
    let t_stop = v0 / a;
    let law = Contact::linear(K)
        .restitution(0.5)
        .friction(0.5)
        .history()
        .rolling_friction(mu_r);
    let dt = 1e-5;
    let model = load(&rolling_scene(law, dt, 1.5 * t_stop, v0, v0 / R));
    let mut b = build_backend(&model, d, common::best_precision(d)).expect("backend");
    let (t1, t2) = (0.2 * t_stop, 0.7 * t_stop);
    let decel = deceleration(&mut b, dt, t1, t2);
    eprintln!("deceleration {decel:.6e} m/s^2, closed form {a:.6e}");
    assert!(
        (decel / a - 1.0).abs() < 1e-2,
        "deceleration {decel}, expected {a}"
    );
    let left = model.steps - (t2 / dt) as u64;
    run_steps(&mut b, left);
    let v = b.snapshot().expect("snapshot")[0].vel[0];
    assert!(
        v.abs() < 1e-3 * v0,
        "still rolling at {v} m/s after 1.5 t_stop"
    );
}
test_device!(
    rolling_resistance,
    rolling_resistance_decelerates_at_its_closed_form
);

/// `epsd2`, the elastic-plastic rolling spring: while the sphere rolls the
/// spring sits at its cap `mu_r R F_n`, so the deceleration is cdt's
/// `5/7 mu_r g`; once stopped the spring holds it, without cdt's chatter
/// (a torque that flips with the spin, of speed about `a dt`): what is
/// left is the spring's own small oscillation, which only the tangential
/// dashpot damps (epsd2 has none of its own).
fn rolling_spring_stops_the_sphere(d: Device) {
    let (mu_r, v0, g) = (0.05, 0.1, 9.81);
    let a = 5.0 / 7.0 * mu_r * g;
    let t_stop = v0 / a;
    let law = Contact::linear(K)
        .restitution(0.5)
        .friction(0.5)
        .history()
        .rolling_friction(mu_r)
        .rolling("epsd2");
    let dt = 1e-5;
    let model = load(&rolling_scene(law, dt, 2.0 * t_stop, v0, v0 / R));
    let mut b = build_backend(&model, d, common::best_precision(d)).expect("backend");
    let (t1, t2) = (0.2 * t_stop, 0.7 * t_stop);
    let decel = deceleration(&mut b, dt, t1, t2);
    eprintln!("epsd2 deceleration {decel:.6e} m/s^2, closed form {a:.6e}");
    assert!(
        (decel / a - 1.0).abs() < 1e-2,
        "deceleration {decel}, expected {a}"
    );
    run_steps(&mut b, model.steps - (t2 / dt) as u64);
    let p = b.snapshot().expect("snapshot")[0];
    eprintln!("at rest: v {:e} m/s, w {:e} rad/s", p.vel[0], p.angvel[1]);
    let chatter = a * dt;
    assert!(
        p.vel[0].abs() < 0.25 * chatter,
        "still moving at {} m/s",
        p.vel[0]
    );
}
test_device!(rolling_spring, rolling_spring_stops_the_sphere);

/// A frictional gas with history and no walls or gravity: every contact
/// force is applied to both particles with opposite signs (each side keeps
/// its own spring, updated from negated inputs), so the total momentum
/// stays what it was, to rounding.
fn momentum_is_conserved(d: Device) {
    let text = SceneBuilder::new()
        .dt(2e-5)
        .steps(3000)
        .gravity([0.0; 3])
        .material("m")
        .contact(
            "m",
            "m",
            Contact::linear(K).restitution(0.6).friction(0.5).history(),
        )
        .sphere_type("ball", R, RHO, "m")
        .domain([-0.2; 3], [0.2; 3])
        .particles(
            Particles::grid("ball", [0.0; 3], 2.05 * R, [8, 8, 8])
                .velocity_jitter(0.5)
                .seed(3),
        )
        .to_toml();
    let model = load(&text);
    let mut b = build_backend(&model, d, common::best_precision(d)).expect("backend");
    let momentum = |b: &mut Box<dyn Backend>| {
        let rows = b.snapshot().expect("snapshot");
        let m = sphere_mass();
        let mut p = [0.0f64; 3];
        let mut scale = 0.0;
        for r in &rows {
            for (pk, vk) in p.iter_mut().zip(r.vel) {
                *pk += m * vk;
                scale += m * vk.abs();
            }
        }
        (p, scale)
    };
    let (p0, scale) = momentum(&mut b);
    let mut contacts = 0;
    for _ in 0..model.steps {
        b.step().expect("step");
        contacts = contacts.max(b.stats().expect("stats").contacts);
    }
    let (p1, _) = momentum(&mut b);
    let tol = if d == Device::Gpu { 1e-5 } else { 1e-12 };
    assert!(
        contacts > 50,
        "only {contacts} contacts at once: not a dense gas"
    );
    for k in 0..3 {
        assert!(
            (p1[k] - p0[k]).abs() <= tol * scale,
            "momentum {k}: {} -> {} (scale {scale:e})",
            p0[k],
            p1[k]
        );
    }
}
test_device!(momentum, momentum_is_conserved);

/// Three beads in a row on a floor, the outer two thrown at the middle one,
/// which then has three contacts. With one slot per particle the extra
/// ones find none, and the statistics count them.
fn overflow_is_counted(d: Device) {
    let text = SceneBuilder::new()
        .dt(2e-5)
        .steps(200)
        .contact_slots(1)
        .material("m")
        .contact(
            "m",
            "m",
            Contact::linear(K).restitution(0.5).friction(0.5).history(),
        )
        .sphere_type("ball", R, RHO, "m")
        .wall(Wall::floor("m"))
        .particles(
            Particles::list("ball")
                .with(Particle::at([-2.0 * R, 0.0, R]).velocity([0.01, 0.0, 0.0]))
                .at([0.0, 0.0, R])
                .with(Particle::at([2.0 * R, 0.0, R]).velocity([-0.01, 0.0, 0.0])),
        )
        .to_toml();
    let model = load(&text);
    assert_eq!(model.contact_slots, 1);
    let mut b = build_backend(&model, d, common::best_precision(d)).expect("backend");
    let mut most = 0;
    for _ in 0..model.steps {
        b.step().expect("step");
        let s = b.stats().expect("stats");
        most = most.max(s.history_overflow);
        assert!(s.history_overflow <= 4, "{s:?}");
    }
    // Middle: 2 beads + floor in 1 slot (2 lost); ends: 1 bead + floor (1 each).
    assert_eq!(most, 4);
}
test_device!(overflow, overflow_is_counted);

fn scene_error(text: &str) -> (String, String) {
    match parse_scene(text, "bad.toml", &LoadOptions::default()) {
        Err(Error::SceneValue { field, reason, .. }) => (field, reason),
        other => panic!("expected a scene value error, got {other:?}"),
    }
}

fn one_bead(law: Contact) -> SceneBuilder {
    SceneBuilder::new()
        .dt(1e-5)
        .steps(10)
        .material("m")
        .contact("m", "m", law)
        .sphere_type("ball", R, RHO, "m")
        .particles(Particles::list("ball").at([0.0; 3]))
}

#[test]
fn bad_history_fields_are_named() {
    let law = Contact::linear(K).restitution(0.5).friction(0.5);
    let (field, reason) =
        scene_error(&one_bead(law.clone().raw("tangential = \"sticky\"")).to_toml());
    assert_eq!(field, "contact[0].tangential");
    assert!(reason.contains("history"), "{reason}");
    let (field, reason) = scene_error(&one_bead(law.clone().tangential_stiffness(1e3)).to_toml());
    assert_eq!(field, "contact[0].tangential_stiffness");
    assert!(reason.contains("history"), "{reason}");
    let (field, _) =
        scene_error(&one_bead(law.clone().history().tangential_stiffness(-1.0)).to_toml());
    assert_eq!(field, "contact[0].tangential_stiffness");
    let (field, _) = scene_error(&one_bead(law.clone().history()).contact_slots(0).to_toml());
    assert_eq!(field, "simulation.contact_slots");
    let (field, reason) = scene_error(&one_bead(law.history()).narrow_phase("dynamic").to_toml());
    assert_eq!(field, "simulation.narrow_phase");
    assert!(reason.contains("flat"), "{reason}");
}

/// A scene that asks for no history compiles none in, and one that does
/// gets the store and its statistics column.
#[test]
fn history_follows_the_scene() {
    let law = Contact::linear(K).restitution(0.5).friction(0.5);
    let m = load(&one_bead(law.clone()).to_toml());
    assert!(!m.flags.history && m.contact_slots == 0);
    let m = load(&one_bead(law.clone().history()).to_toml());
    assert!(m.flags.history && m.contact_slots == 16);
    // Without friction a spring has nothing to hold.
    let m = load(&one_bead(Contact::linear(K).restitution(0.5).history()).to_toml());
    assert!(!m.flags.history);
}

/// A cube held on a 15 degree slope (gravity tilted from the start), run
/// whole and in two pieces: the checkpoint carries the contact store
/// (`contacts.csv`), so the resumed cube keeps the springs that hold it and
/// ends where the unbroken run does. Restarting its springs from zero would
/// let it slip again by about their static deflection (6e-6 m).
fn a_resumed_bed_keeps_its_springs(d: Device) {
    use blaze_host::engine::restart::{resume, stop_at};
    use blaze_host::engine::run::{run_model, RunOptions};
    use blaze_host::io::output::{read_contacts, read_particles};
    use blaze_host::scene::builder::{ParticleType, Shape};
    use blaze_host::scene::Scene;
    let th = 15f64.to_radians();
    let text = SceneBuilder::new()
        .dt(1e-5)
        .duration(0.3)
        .stats_interval(1000)
        .gravity([9.81 * th.sin(), 0.0, -9.81 * th.cos()])
        .material("m")
        .contact(
            "m",
            "m",
            Contact::linear(1e4)
                .restitution(0.3)
                .friction(0.5)
                .history(),
        )
        .particle_type(ParticleType::new(
            "cube",
            Shape::Box([0.01; 3]),
            2500.0,
            "m",
        ))
        .wall(Wall::floor("m"))
        .particles(Particles::list("cube").at([0.0, 0.0, 0.01 + 1e-7]))
        .to_toml();
    let scene = || Scene::parse(&text, "cube", &LoadOptions::default()).expect("scene");
    let dir = common::scratch_dir(&format!("history-resume-{d:?}"));
    let opts = |out: &str, resume| RunOptions {
        out_dir: dir.join(out),
        device: d,
        precision: Precision::F32,
        resume,
        wall_limit: None,
    };
    let whole = scene();
    run_model(
        &whole.model,
        &whole.output,
        &opts("whole", None),
        &mut |_| {},
    )
    .expect("run");
    let first = scene();
    let model = stop_at(first.model, 0.15).expect("until");
    run_model(&model, &first.output, &opts("a", None), &mut |_| {}).expect("run");
    let store = read_contacts(&dir.join("a/contacts.csv")).expect("contacts.csv");
    assert_eq!(store.len(), 1, "a cube resting flat has one patch contact");
    let whole_final = read_particles(&dir.join("whole/final.csv")).expect("whole");
    // From checkpoint.bin: the same to the bit.
    let second = scene();
    let (model, r) = resume(second.model, &second.output, &dir.join("a")).expect("resume");
    run_model(&model, &second.output, &opts("b", Some(r)), &mut |_| {}).expect("run");
    let b = read_particles(&dir.join("b/final.csv")).expect("pieces");
    assert_eq!(
        whole_final, b,
        "resumed from its checkpoint, the cube ends where the unbroken one does"
    );
    // From final.csv and contacts.csv alone (a run without a checkpoint):
    // the springs carry over, to the rounding of the files.
    std::fs::remove_file(dir.join("a/checkpoint.bin")).expect("rm");
    let second = scene();
    let (model, r) = resume(second.model, &second.output, &dir.join("a")).expect("resume");
    assert_eq!(model.initial_contacts, store);
    run_model(&model, &second.output, &opts("c", Some(r)), &mut |_| {}).expect("run");
    let c = read_particles(&dir.join("c/final.csv")).expect("pieces")[0];
    let slip = (c.pos[0] - whole_final[0].pos[0]).abs();
    assert!(
        slip < 1e-8,
        "the resumed cube ends {slip:e} m from the unbroken one"
    );
    // Without its checkpointed store the resume is refused.
    std::fs::remove_file(dir.join("a/contacts.csv")).expect("rm");
    let third = scene();
    match resume(third.model, &third.output, &dir.join("a")) {
        Err(Error::BadOption { reason, .. }) => {
            assert!(reason.contains("contacts.csv"), "{reason}")
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
}
test_device!(resume, a_resumed_bed_keeps_its_springs);

/// The validate case: Hertz impacts against Hertz theory (largest overlap
/// and duration at three speeds) and the restitution the damping was set
/// for.
fn hertz_impacts_follow_hertz_theory(d: Device) {
    common::assert_checks(&run_case("hertz-impact", d).expect("case runs"));
}
test_device!(hertz_impact, hertz_impacts_follow_hertz_theory);

#[test]
fn bad_hertz_fields_are_named() {
    let bead = |law: Contact, elastic: bool| {
        let b = SceneBuilder::new().dt(1e-7).steps(10);
        let b = if elastic {
            b.elastic_material("m", 1e9, 0.3)
        } else {
            b.material("m")
        };
        b.contact("m", "m", law)
            .sphere_type("ball", R, RHO, "m")
            .particles(Particles::list("ball").at([0.0; 3]))
            .to_toml()
    };
    let hertz = Contact::hertz().restitution(0.5).friction(0.5);
    let (field, reason) = scene_error(&bead(hertz.clone(), false));
    assert_eq!(field, "contact[0].materials[0]");
    assert!(reason.contains("youngs_modulus"), "{reason}");
    let (field, _) = scene_error(&bead(hertz.clone().raw("stiffness = 1000.0"), true));
    assert_eq!(field, "contact[0].stiffness");
    // Hertz with the history-free tangential law.
    let viscous = bead(hertz.clone().raw("tangential = \"viscous\""), true)
        .replace("tangential = \"history\"\n", "");
    let (field, reason) = scene_error(&viscous);
    assert_eq!(field, "contact[0].tangential", "{reason}");
    let (field, _) = scene_error(&bead(
        Contact::linear(K).restitution(0.5).raw("normal = \"dmt\""),
        true,
    ));
    assert_eq!(field, "contact[0].normal");
    let (field, _) = scene_error(
        &bead(Contact::linear(K).restitution(0.5), true)
            .replace("poisson_ratio = 0.3", "poisson_ratio = 0.7"),
    );
    assert_eq!(field, "material[0].poisson_ratio");
    // A valid Hertz scene compiles the store's variants in, even without friction.
    let m = load(&bead(Contact::hertz().restitution(0.5), true));
    assert!(m.flags.history && !m.flags.friction);
    assert!(m.pair_params[0].y_eff > 0.0 && m.pair_params[0].kn == 0.0);
}
