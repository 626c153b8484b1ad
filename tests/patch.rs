//! The polyhedron contact patch (issue 25, docs/physics.md "The contact
//! patch"): a face on a wall and a face on a particle rest at the same
//! depth, a tilted face is pushed back flat at the rocking frequency of
//! the patch's closed form, blocks on blocks stand or topple as their
//! centre of mass lies over the support or not, and a frictionless,
//! perfectly elastic gas of prisms keeps its energy.

mod common;

use blaze_host::backend::Backend;
use blaze_host::engine::model::Model;
use blaze_host::engine::sim::{build_backend, Device, Precision};
use blaze_host::scene::builder::{
    Contact, Particle, ParticleType, Particles, SceneBuilder, Shape, Wall,
};
use blaze_host::scene::{parse_scene, LoadOptions};
use glam::{DQuat, DVec3};

const K: f64 = 1.0e4;
const RHO: f64 = 2500.0;
const G: f64 = 9.81;
/// The small cube's half edge.
const S: f64 = 0.01;

fn mass(h: [f64; 3]) -> f64 {
    RHO * 8.0 * h[0] * h[1] * h[2]
}

/// One body of a test scene: its type's half extents and density, where
/// it is, how it is turned and how it spins.
#[derive(Clone, Copy)]
struct Body {
    half: [f64; 3],
    density: f64,
    pos: [f64; 3],
    q: DQuat,
    w: [f64; 3],
}

impl Body {
    fn block(half: [f64; 3], pos: [f64; 3]) -> Self {
        Body {
            half,
            density: RHO,
            pos,
            q: DQuat::IDENTITY,
            w: [0.0; 3],
        }
    }
}

/// Blocks over a floor at z = 0. Blocks meet each other with stiffness K,
/// restitution `e` and friction `mu`; a block of another density (the
/// large, heavy base) meets the floor with a stiffness that holds it
/// within a micron, and the others meet the floor as they meet each other.
fn scene(bodies: &[Body], e: f64, mu: f64, steps: u64, dt: Option<f64>) -> Model {
    let text = builder(bodies, e, mu, steps, dt, false).to_toml();
    parse_scene(&text, "patch.toml", &LoadOptions::default()).expect("scene parses")
}

/// The tower's scene as [`a_tower_of_five_cubes_stands`] runs it.
fn tower_scene(bodies: &[Body]) -> SceneBuilder {
    builder(bodies, 0.3, 0.5, 0, None, false)
}

/// [`scene`]'s builder; `history` gives the friction a tangential spring.
fn builder(
    bodies: &[Body],
    e: f64,
    mu: f64,
    steps: u64,
    dt: Option<f64>,
    history: bool,
) -> SceneBuilder {
    let law = |k: f64| {
        let c = Contact::linear(k).restitution(e);
        match (mu > 0.0, history) {
            (false, _) => c,
            (true, false) => c.friction(mu),
            (true, true) => c.friction(mu).history(),
        }
    };
    let mut b = SceneBuilder::new()
        .steps(steps.max(1))
        .stats_interval(100_000);
    b = match dt {
        Some(dt) => b.dt(dt),
        None => b.dt_auto(),
    };
    b = b
        .material("block")
        .material("base")
        .material("floor")
        .contact("block", "block", law(K))
        .contact("block", "base", law(K))
        .contact("block", "floor", law(K))
        .contact("base", "base", law(K))
        .contact("base", "floor", law(1e4 * K))
        .wall(Wall::floor("floor"));
    for (i, body) in bodies.iter().enumerate() {
        let material = if body.density == RHO { "block" } else { "base" };
        let name = format!("b{i}");
        let q = body.q;
        b = b
            .particle_type(ParticleType::new(
                &name,
                Shape::Box(body.half),
                body.density,
                material,
            ))
            .particles(
                Particles::list(&name).with(
                    Particle::at(body.pos)
                        .orientation([q.w, q.x, q.y, q.z])
                        .angular_velocity(body.w),
                ),
            );
    }
    b
}

fn tilt_of(q: [f64; 4]) -> f64 {
    // The body's z axis against the world's.
    let q = DQuat::from_xyzw(q[1], q[2], q[3], q[0]);
    (q * DVec3::Z).angle_between(DVec3::Z)
}

fn run(b: &mut Box<dyn Backend>, steps: u64) {
    for _ in 0..steps {
        b.step().expect("step");
    }
}

/// The rest depth's bound: f64 to 1e-4 of the depth; f32 adds the ulp of
/// the rest height (a difference of two positions near `z`, each known to
/// half an ulp) and the frozen-velocity residual of the cube-at-rest case.
fn depth_bound(precision: Precision, z: f64, depth: f64) -> f64 {
    match precision {
        Precision::F64 => 1e-4 * depth,
        Precision::F32 => 1e-3 * depth + 2.0 * z * f64::from(f32::EPSILON),
    }
}

/// A cube face-down on the floor and a cube face-down on a cube 4 times
/// its size (and 100 times denser, held by a stiff floor) rest at the same
/// depth, `m g / K`: one total stiffness for a face, whatever the partner.
fn a_face_rests_at_one_depth_on_a_wall_and_on_a_particle(device: Device) {
    let precision = common::best_precision(device);
    let m = mass([S; 3]);
    let depth = m * G / K;
    let big = 4.0 * S;
    let on_floor = scene(
        &[Body::block([S; 3], [0.0, 0.0, S + 1e-5])],
        0.3,
        0.5,
        0,
        None,
    );
    let base = Body {
        density: 100.0 * RHO,
        ..Body::block([big; 3], [0.0, 0.0, big])
    };
    let on_cube = scene(
        &[base, Body::block([S; 3], [0.0, 0.0, 2.0 * big + S + 1e-5])],
        0.3,
        0.5,
        0,
        None,
    );
    for (name, model, base) in [("floor", on_floor, None), ("cube", on_cube, Some(0))] {
        let mut b = build_backend(&model, device, precision).expect("backend");
        run(&mut b, (0.3 / model.dt) as u64);
        let rows = b.snapshot().expect("snapshot");
        let top = rows.last().expect("a row");
        let support = base.map_or(0.0, |k: usize| rows[k].pos[2] + big);
        let measured = support - (top.pos[2] - S);
        let bound = depth_bound(precision, top.pos[2], depth);
        assert!(
            (measured - depth).abs() < bound,
            "on the {name}: depth {measured:e} m, m g / K = {depth:e} m (bound {bound:e})"
        );
        assert!(
            tilt_of(top.quat) < 1e-6,
            "on the {name}: tilt {}",
            tilt_of(top.quat)
        );
    }
}
test_device!(
    one_depth,
    a_face_rests_at_one_depth_on_a_wall_and_on_a_particle
);

/// A cube released touching face-down, spun at 10 rad/s about the
/// normal, on the floor and on a large cube: the patch's twisting friction
/// slows it at the Coulomb closed form and stops it. The face's four
/// corners share the load at `sqrt(2) A` from the centre, so the moment is
/// `mu m g sqrt(2) A` against `I = 2 m A^2 / 3`: the spin falls linearly
/// (measured from 20 ms on, once the landing's bounce has died out) until
/// the viscous branch, `gamma 2 A^2 omega`, takes over below 0.03 rad/s
/// and ends it within a millisecond. With a tangential spring the twist
/// has its spring too, and the spin stops the same way. Friction at the
/// resultant alone slides nothing in a spin, and the cube spun for ever.
fn a_spun_cube_stops_at_the_coulomb_rate(device: Device) {
    let precision = common::best_precision(device);
    let (w0, mu) = (10.0, 0.05);
    let alpha = mu * G * 2f64.sqrt() * S / (2.0 * S * S / 3.0);
    let big = 4.0 * S;
    let base = Body {
        density: 100.0 * RHO,
        ..Body::block([big; 3], [0.0, 0.0, big])
    };
    let cube = |z: f64| Body {
        w: [0.0, 0.0, w0],
        ..Body::block([S; 3], [0.0, 0.0, z])
    };
    for (name, bodies, history) in [
        ("floor", vec![cube(S + 1e-7)], false),
        ("cube", vec![base, cube(2.0 * big + S + 1e-7)], false),
        ("floor, with history,", vec![cube(S + 1e-7)], true),
        (
            "cube, with history,",
            vec![base, cube(2.0 * big + S + 1e-7)],
            true,
        ),
    ] {
        let text = builder(&bodies, 0.3, mu, 1, None, history).to_toml();
        let model = parse_scene(&text, "spun.toml", &LoadOptions::default()).expect("scene parses");
        let mut b = build_backend(&model, device, precision).expect("backend");
        let mut spin_at = |t: f64, done: &mut u64| {
            let steps = (t / model.dt).round() as u64;
            run(&mut b, steps - *done);
            *done = steps;
            let rows = b.snapshot().expect("snapshot");
            (
                steps as f64 * model.dt,
                rows.last().expect("a row").angvel[2],
            )
        };
        let mut done = 0;
        let (ta, wa) = spin_at(0.02, &mut done);
        let (tb, wb) = spin_at(0.6 * w0 / alpha, &mut done);
        let rate = (wa - wb) / (tb - ta);
        assert!(
            (rate - alpha).abs() < 1e-2 * alpha,
            "on the {name}: the spin fell at {rate} rad/s^2, the Coulomb rate is {alpha}"
        );
        let (_, end) = spin_at(2.0 * w0 / alpha, &mut done);
        assert!(
            end.abs() < 1e-3 * w0,
            "on the {name}: still {end} rad/s at twice the time it should stop by"
        );
    }
}
test_device!(spun, a_spun_cube_stops_at_the_coulomb_rate);

/// A cube released 3 degrees off flat, its lower edge touching, on the
/// floor and on a large cube: the patch turns it back flat (the single
/// point at the patch's centroid had no moment to do it).
fn a_tilted_cube_returns_flat(device: Device) {
    let precision = common::best_precision(device);
    let th = 3f64.to_radians();
    let q = DQuat::from_rotation_y(th);
    // The lowest edge just touching: the centre at S (cos + sin) up.
    let lift = S * (th.cos() + th.sin()) + 1e-6;
    let big = 4.0 * S;
    let base = Body {
        density: 100.0 * RHO,
        ..Body::block([big; 3], [0.0, 0.0, big])
    };
    let cube = |z: f64| Body {
        q,
        ..Body::block([S; 3], [0.0, 0.0, z])
    };
    for (name, bodies) in [
        ("floor", vec![cube(lift)]),
        ("cube", vec![base, cube(2.0 * big + lift)]),
    ] {
        let model = scene(&bodies, 0.3, 0.5, 0, None);
        let mut b = build_backend(&model, device, precision).expect("backend");
        run(&mut b, (0.5 / model.dt) as u64);
        let rows = b.snapshot().expect("snapshot");
        let top = rows.last().expect("a row");
        let tilt = tilt_of(top.quat);
        assert!(
            tilt < 1e-5,
            "on the {name}: still {tilt:e} rad off flat after 0.5 s"
        );
    }
}
test_device!(returns_flat, a_tilted_cube_returns_flat);

/// The patch's rocking frequency on a face of half extents (A, B) under a
/// block of half height C, about the B axis: tilted by u, the face's
/// corners are `c + u A` and `c - u A` deep; their resultant
/// `K (c^2 + u^2 A^2) / c` (the normal load, `K D` with `D = m g / K`) acts
/// `2 u A^2 / c` from the face's centre, which lies `u C` from under the
/// centre of mass. The moment about the centre of mass is `-u (2 K A^2 -
/// m g C)`; frictionless, the centre of mass stays put and the block turns
/// about it: `omega^2 = (2 K A^2 - m g C) / I`, `I = m (A^2 + C^2) / 3`.
fn rocking_omega(a: f64, c: f64, m: f64) -> f64 {
    ((2.0 * K * a * a - m * G * c) / (m * (a * a + c * c) / 3.0)).sqrt()
}

/// A block set at its rest depth with a small spin about y rocks on its
/// face; the period from the zero crossings of w_y over 8 periods.
fn measured_rocking_period(device: Device, half: [f64; 3], q: DQuat, a: f64, c: f64) -> (f64, f64) {
    let m = mass(half);
    let omega = rocking_omega(a, c, m);
    let period = std::f64::consts::TAU / omega;
    let dt = period / 400.0;
    let depth = m * G / K;
    // Released touching, it bounces between depths 0 and 2 D, and rocks
    // with tilts up to 1e-2 of D over the half width: the face stays
    // wholly in contact but for the top of the bounce, and the mean
    // stiffness is that at D.
    let u0 = 1e-2 * depth / a;
    let body = Body {
        q,
        w: [0.0, u0 * omega, 0.0],
        ..Body::block(half, [0.0, 0.0, c + 1e-12])
    };
    let model = scene(&[body], 1.0, 0.0, 0, Some(dt));
    let mut b = build_backend(&model, device, common::best_precision(device)).expect("backend");
    let mut crossings = Vec::new();
    let mut last = (0.0, u0 * omega);
    let mut t = 0.0;
    while crossings.len() < 17 && t < 20.0 * period {
        b.step().expect("step");
        t += dt;
        let w = b.snapshot().expect("snapshot")[0].angvel[1];
        if (w < 0.0) != (last.1 < 0.0) {
            crossings.push(last.0 + (t - last.0) * last.1 / (last.1 - w));
        }
        last = (t, w);
    }
    assert!(
        crossings.len() == 17,
        "rocked through only {} zero crossings",
        crossings.len()
    );
    ((crossings[16] - crossings[0]) / 8.0, period)
}

/// A cube, and a 2:1:1 brick on each of its three faces, rock at the
/// patch's closed-form frequency (within 1 %; the step's own error is
/// `(omega dt)^2 / 24`, 1e-4 here) and rest at `m g / K`, one depth for
/// every face.
fn blocks_rock_at_the_patch_frequency(device: Device) {
    let brick = [2.0 * S, S, S];
    let turn_z = DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
    let turn_y = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
    // (half extents, orientation, rocking half width A, half height C):
    // the brick's long face rocking across its length and across its
    // width, and its square end.
    let cases = [
        ("cube", [S; 3], DQuat::IDENTITY, S, S),
        (
            "brick flat, across its length",
            brick,
            DQuat::IDENTITY,
            2.0 * S,
            S,
        ),
        ("brick flat, across its width", brick, turn_z, S, S),
        ("brick on its end", brick, turn_y, S, 2.0 * S),
    ];
    for (name, half, q, a, c) in cases {
        let (measured, expected) = measured_rocking_period(device, half, q, a, c);
        assert!(
            (measured / expected - 1.0).abs() < 1e-2,
            "{name}: period {measured:e} s, closed form {expected:e} s"
        );
        let precision = common::best_precision(device);
        let depth = mass(half) * G / K;
        let body = Body {
            q,
            ..Body::block(half, [0.0, 0.0, c + 1e-5])
        };
        let model = scene(&[body], 0.3, 0.5, 0, None);
        let mut b = build_backend(&model, device, precision).expect("backend");
        run(&mut b, (0.3 / model.dt) as u64);
        let z = b.snapshot().expect("snapshot")[0].pos[2];
        let bound = depth_bound(precision, z, depth);
        assert!(
            (c - z - depth).abs() < bound,
            "{name}: rests {:e} m deep, m g / K = {depth:e} m",
            c - z
        );
    }
}
test_device!(rocking, blocks_rock_at_the_patch_frequency);

/// A cube on a cube, offset by 0.4 of the edge, has its centre of mass
/// over the support and stays; offset by 0.6 it topples. (The single
/// point at the patch's centroid toppled both.)
fn an_offset_cube_stays_or_topples_by_its_centre_of_mass(device: Device) {
    for (offset, stays) in [(0.4, true), (0.6, false)] {
        let bottom = Body::block([S; 3], [0.0, 0.0, S]);
        let top = Body::block([S; 3], [offset * 2.0 * S, 0.0, 3.0 * S + 1e-6]);
        let model = scene(&[bottom, top], 0.3, 0.5, 0, None);
        let mut b = build_backend(&model, device, common::best_precision(device)).expect("backend");
        run(&mut b, (1.0 / model.dt) as u64);
        let rows = b.snapshot().expect("snapshot");
        let tilt = tilt_of(rows[1].quat).to_degrees();
        if stays {
            assert!(tilt < 0.5, "offset {offset}: tilted {tilt} degrees");
        } else {
            assert!(
                tilt > 20.0,
                "offset {offset}: only {tilt} degrees: it should topple"
            );
        }
    }
}
test_device!(
    offset,
    an_offset_cube_stays_or_topples_by_its_centre_of_mass
);

/// The tower's five cubes: each set off by up to 0.05 degrees and 0.5 %
/// of the edge.
fn tower() -> Vec<Body> {
    let mut rng = 12345u64;
    let mut next = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    (0..5)
        .map(|k| {
            let q = DQuat::from_rotation_x(next() * 0.05f64.to_radians())
                * DQuat::from_rotation_y(next() * 0.05f64.to_radians());
            let pos = [
                next() * 0.01 * S,
                next() * 0.01 * S,
                (S + 2e-5) * (1.0 + 2.0 * k as f64),
            ];
            Body {
                q,
                ..Body::block([S; 3], pos)
            }
        })
        .collect()
}

/// Five cubes stacked, each set off by up to 0.05 degrees and 0.5 % of
/// the edge: the tower stands for 2 s, every cube within 0.1 degrees and
/// at the height its faces' loads give.
fn a_tower_of_five_cubes_stands(device: Device) {
    let bodies = tower();
    let model = parse_scene(
        &tower_scene(&bodies).to_toml(),
        "tower.toml",
        &LoadOptions::default(),
    )
    .expect("scene parses");
    let mut b = build_backend(&model, device, common::best_precision(device)).expect("backend");
    run(&mut b, (2.0 / model.dt) as u64);
    let rows = b.snapshot().expect("snapshot");
    for (k, r) in rows.iter().enumerate() {
        let tilt = tilt_of(r.quat).to_degrees();
        assert!(tilt < 0.1, "cube {k} tilted {tilt} degrees after 2 s");
        // Each face carries the cubes above it: contact j (the floor's
        // is 0) is (5 - j) m g / K deep.
        let w = mass([S; 3]) * G / K;
        let sunk: f64 = (0..=k).map(|j| (5 - j) as f64 * w).sum();
        let expected_z = S * (1.0 + 2.0 * k as f64) - sunk;
        assert!(
            (r.pos[2] - expected_z).abs() < 1e-2 * w,
            "cube {k} at z = {}, the stack's closed form {expected_z}",
            r.pos[2]
        );
    }
}
test_device!(tower, a_tower_of_five_cubes_stands);

/// The GPU's tower stays where the CPU's stands in f32, with either narrow
/// phase, every 100 steps for 2 s: the first step and cube where a height
/// leaves the other backend's by the tower's own bound are named.
#[test]
#[ignore = "needs a CUDA GPU"]
fn the_gpu_tower_follows_the_cpus() {
    common::init_gpu();
    let w = mass([S; 3]) * G / K;
    for phase in ["flat", "dynamic"] {
        let model = parse_scene(
            &tower_scene(&tower()).narrow_phase(phase).to_toml(),
            "tower.toml",
            &LoadOptions::default(),
        )
        .expect("scene parses");
        let mut cpu = build_backend(&model, Device::Cpu, Precision::F32).expect("cpu");
        let mut gpu = build_backend(&model, Device::Gpu, Precision::F32).expect("gpu");
        for step in 1..=(2.0 / model.dt) as u64 {
            cpu.step().expect("step");
            gpu.step().expect("step");
            if step % 100 != 0 {
                continue;
            }
            let (a, b) = (cpu.snapshot().expect("cpu"), gpu.snapshot().expect("gpu"));
            for (k, (x, y)) in a.iter().zip(&b).enumerate() {
                assert!(
                    (x.pos[2] - y.pos[2]).abs() < 1e-2 * w,
                    "{phase}: step {step}, cube {k}: CPU z {}, GPU z {}",
                    x.pos[2],
                    y.pos[2]
                );
            }
        }
    }
}

/// A frictionless, perfectly elastic gas of 216 hexagonal prisms in a
/// closed box with no gravity, over 2e4 steps at the default step (about
/// 2,300 collisions): the kinetic energy at the next step with no contact
/// open is the initial one within 2 %. The patch law is not derived from a
/// potential, so this is a bound, not conservation: the single point at the
/// patch's centroid and the vertex-spring wall law gained 4.6 % here, the
/// patch 1.3 % (bench/RESULTS.md, "The contact patch").
fn an_elastic_prism_gas_keeps_its_energy(device: Device) {
    let text = SceneBuilder::new()
        .dt_auto()
        .steps(20_000)
        .gravity([0.0; 3])
        .material("m")
        .contact("m", "m", Contact::linear(K).restitution(1.0))
        .particle_type(ParticleType::new(
            "prism",
            Shape::Builtin("hexagonal_prism".into(), 0.005),
            RHO,
            "m",
        ))
        .wall(Wall::boxed([0.0; 3], [0.1, 0.1, 0.1], "m"))
        .particles(
            Particles::grid("prism", [0.01, 0.01, 0.01], 0.0135, [6, 6, 6])
                .random_orientation(true)
                .velocity_jitter(0.5)
                .seed(7),
        )
        .to_toml();
    let model = parse_scene(&text, "gas.toml", &LoadOptions::default()).expect("scene");
    let mut b = build_backend(&model, device, common::best_precision(device)).expect("backend");
    let e0 = b.stats().expect("stats");
    let mut contacts = 0u64;
    for _ in 0..model.steps {
        b.step().expect("step");
        contacts += b.stats().expect("stats").contacts;
    }
    // Energy held in the springs is not in the statistics: compare at a
    // step with no contact open.
    let mut e1 = b.stats().expect("stats");
    let mut extra = 0;
    while e1.contacts + e1.wall_contacts > 0 && extra < 20_000 {
        b.step().expect("step");
        e1 = b.stats().expect("stats");
        extra += 1;
    }
    assert!(
        e1.contacts + e1.wall_contacts == 0,
        "no step without a contact"
    );
    let (k0, k1) = (e0.ke_trans + e0.ke_rot, e1.ke_trans + e1.ke_rot);
    assert!(
        contacts > 1000,
        "only {contacts} contact-steps: not a gas that collides"
    );
    assert!(
        (k1 / k0 - 1.0).abs() < 2e-2,
        "energy {k0:e} J became {k1:e} J"
    );
}
test_device!(gas, an_elastic_prism_gas_keeps_its_energy);
