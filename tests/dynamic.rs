//! The dynamic narrow phase against the flat one: the same contacts and
//! forces on the same state. On the CPU the split runs with rayon (the
//! decomposition itself); on the GPU with device-side launches.
//!
//! The state is a random, overlapping cloud, so that every kind of pair is
//! in contact from the first force evaluation: prism-prism and
//! pebble-pebble (deferred to child threads), sphere-polyhedron and
//! sphere-sphere (evaluated in place), and a large cube with more
//! polyhedron neighbours than a candidate row holds (the overflow,
//! evaluated in place).

mod common;

use blaze_host::backend::Backend;
use blaze_host::engine::model::{Model, NarrowPhase, ParticleInit};
use blaze_host::engine::sim::Device;
use blaze_host::scene::builder::{Contact, ParticleType, Particles, SceneBuilder, Shape, Wall};
use blaze_host::scene::{parse_scene, LoadOptions, SplitMix64};
use blaze_kernels::forces::{ContactSum, MAX_CANDIDATES};

/// Four types (a prism, a pebble, a bead and a large cube) of one material,
/// over a floor where `floor`, with one placeholder bead that [`cloud`]
/// replaces.
fn scene(floor: bool) -> String {
    let poly = |name: &str, shape: &str, r: f64| {
        ParticleType::new(name, Shape::Builtin(shape.into(), r), 2500.0, "m")
    };
    let b = SceneBuilder::new()
        .dt(1.0e-6)
        .steps(1)
        .domain([-0.01; 3], [0.11; 3])
        .material("m")
        .contact(
            "m",
            "m",
            Contact::linear(1.0e4).restitution(0.5).friction(0.4),
        )
        .particle_type(poly("prism", "hexagonal_prism", 0.005))
        .particle_type(poly("pebble", "pebble32", 0.005))
        .sphere_type("bead", 0.004, 2500.0, "m")
        .particle_type(poly("boulder", "cube", 0.03))
        .particles(Particles::list("bead").at([0.1; 3]));
    match floor {
        true => b.wall(Wall::floor("m").named("floor")).to_toml(),
        false => b.to_toml(),
    }
}

/// A random cloud of 1,500 small particles in a 10 cm box at 60 % of the
/// spacing that would keep their bounding spheres apart, with the boulder
/// in the middle.
fn cloud(floor: bool) -> Model {
    let m = parse_scene(&scene(floor), "<dynamic test>", &LoadOptions::default()).unwrap();
    let mut rng = SplitMix64(5);
    let mut u = || rng.next_f64();
    let mut ps = vec![ParticleInit {
        ptype: 3,
        pos: [0.05, 0.05, 0.05],
        vel: [0.0; 3],
        orientation: [1.0, 0.0, 0.0, 0.0],
        angvel: [0.0, 0.0, 1.0],
    }];
    for k in 0..1500 {
        let q = glam::DQuat::from_xyzw(u() - 0.5, u() - 0.5, u() - 0.5, u() - 0.5).normalize();
        ps.push(ParticleInit {
            ptype: [0, 1, 2][k % 3],
            pos: [0.1 * u(), 0.1 * u(), 0.1 * u()],
            vel: [u() - 0.5, u() - 0.5, u() - 0.5],
            orientation: [q.w, q.x, q.y, q.z],
            angvel: [10.0 * (u() - 0.5), 10.0 * (u() - 0.5), 10.0 * (u() - 0.5)],
        });
    }
    m.with_particles(ps).unwrap()
}

/// The contact sums of the initial state (the backends evaluate the forces
/// when built), in slot order, with the phase set; and the positions of
/// the particles in those slots.
fn sums_at(
    model: &Model,
    phase: NarrowPhase,
    device: Device,
) -> (Vec<ContactSum<f32>>, Vec<glam::DVec3>) {
    let m = model.clone().with_narrow_phase(phase).unwrap();
    let slots = |b: &mut dyn Backend| {
        (0..m.particles.len() as u64)
            .map(|k| glam::DVec3::from_array(b.row_at_slot(k).unwrap().pos))
            .collect::<Vec<_>>()
    };
    match device {
        Device::Gpu => {
            let mut b = blaze_host::backend::cuda::CudaBackend::new(
                &m,
                blaze_host::backend::cuda::Layout::Sorted,
            )
            .unwrap();
            assert_eq!(b.narrow_phase_run(), phase);
            (b.contact_sums().unwrap(), slots(&mut b))
        }
        _ => {
            let mut b = blaze_host::backend::cpu::CpuBackend::<f32>::new(&m).unwrap();
            (b.contact_sums().to_vec(), slots(&mut b))
        }
    }
}

fn sums(model: &Model, phase: NarrowPhase, device: Device) -> Vec<ContactSum<f32>> {
    sums_at(model, phase, device).0
}

fn dynamic_matches_flat(device: Device) {
    let model = cloud(true);
    // The boulder overflows its candidate row.
    let reach = |a: &ParticleInit, b: &ParticleInit| {
        let r = |p: &ParticleInit| model.types[p.ptype as usize].radius;
        let d: f64 = (0..3)
            .map(|k| (a.pos[k] - b.pos[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        d < r(a) + r(b)
    };
    let boulder = &model.particles[0];
    let poly_neighbours = model.particles[1..]
        .iter()
        .filter(|p| p.ptype != 2 && reach(boulder, p))
        .count();
    assert!(poly_neighbours > MAX_CANDIDATES, "{poly_neighbours}");

    let flat = sums(&model, NarrowPhase::Flat, device);
    for phase in [NarrowPhase::Dynamic, NarrowPhase::Split] {
        split_phase_matches_flat(&flat, &sums(&model, phase, device), phase);
    }
}

fn split_phase_matches_flat(
    flat: &[ContactSum<f32>],
    dynamic: &[ContactSum<f32>],
    phase: NarrowPhase,
) {
    assert_eq!(flat.len(), dynamic.len());
    let contacts: u32 = flat.iter().map(|s| s.contacts).sum();
    assert!(contacts > 3000, "only {contacts} contacts");
    let scale = flat
        .iter()
        .map(|s| s.force.length().max(s.torque.length() / 0.005))
        .fold(0.0f32, f32::max);
    let mut worst = 0.0f32;
    for (k, (a, b)) in flat.iter().zip(dynamic).enumerate() {
        assert_eq!(a.contacts, b.contacts, "{phase:?}: slot {k}");
        assert_eq!(a.wall_contacts, b.wall_contacts, "{phase:?}: slot {k}");
        assert_eq!(a.near_parallel, b.near_parallel, "{phase:?}: slot {k}");
        // The dynamic phase evaluates a polyhedron pair once, in the frame
        // of its lower index, and mirrors it for the other: the partner's
        // depth is the same overlap measured from the other body's faces,
        // equal up to f32 rounding (3e-6 relative was seen).
        assert!(
            (a.max_overlap - b.max_overlap).abs() <= 2e-5 * a.max_overlap,
            "{phase:?}: slot {k}: overlap {} against {}",
            a.max_overlap,
            b.max_overlap
        );
        worst = worst
            .max((a.force - b.force).length())
            .max((a.torque - b.torque).length() / 0.005);
    }
    // The two sum the same terms up to that mirroring, spheres' first in
    // the dynamic phase: the difference is rounding.
    assert!(
        worst <= 1e-5 * scale,
        "{phase:?}: worst {worst:e} of {scale:e}"
    );
}
test_device!(dynamic_narrow_phase_matches_flat, dynamic_matches_flat);

/// Newton's third law over the cloud without its floor: the contact forces
/// sum to zero, and so do their moments about the origin with the contact
/// torques (sum of x_i x F_i + tau_i), up to f32 rounding, in either phase.
/// The dynamic phase hands each polyhedron pair's force and its partner's
/// torque from one evaluation to both gathers: a wrong sign or lever arm
/// there breaks one of the two sums by the size of a contact force.
fn contact_forces_conserve_momentum(device: Device) {
    let model = cloud(false);
    for phase in [NarrowPhase::Flat, NarrowPhase::Dynamic, NarrowPhase::Split] {
        let (sums, pos) = sums_at(&model, phase, device);
        assert_eq!(sums.iter().map(|s| s.wall_contacts).sum::<u32>(), 0);
        let (mut force, mut moment, mut scale) = (glam::DVec3::ZERO, glam::DVec3::ZERO, 0.0);
        for (s, x) in sums.iter().zip(&pos) {
            let f = s.force.as_dvec3();
            force += f;
            moment += x.cross(f) + s.torque.as_dvec3();
            scale += f.length();
        }
        assert!(scale > 0.0);
        // f32 rounding: 1e-7 of the sum of the forces' sizes, with the
        // box's 0.1 m as the lever for the moments (seen on the CPU: 7e-9
        // and 5e-9 of those).
        assert!(
            force.length() <= 1e-7 * scale,
            "{phase:?}: sum of forces {force} of {scale:e}"
        );
        assert!(
            moment.length() <= 1e-7 * scale * 0.1,
            "{phase:?}: sum of moments {moment} (N m) of {scale:e} N"
        );
    }
}
test_device!(
    contact_forces_conserve_momentum_in_both_phases,
    contact_forces_conserve_momentum
);

/// On the GPU the split phase runs the dynamic phase's stages, launched
/// from the host (and replayed from CUDA graphs): the same arithmetic on
/// the same buffers, so over 30 steps of the cloud falling on its floor
/// the two states agree bit for bit. A list left uncleared between steps,
/// or a pair thread striding past or short of its block's list, breaks it
/// from the second step.
#[test]
#[ignore = "needs a CUDA GPU: scripts/gpu-check.sh runs it on the device machine"]
fn split_phase_matches_dynamic_bit_for_bit_on_the_gpu() {
    common::init_gpu();
    let run = |phase: NarrowPhase| {
        let m = cloud(true)
            .with_narrow_phase(phase)
            .unwrap()
            .with_stepping(2e-6, 1)
            .unwrap();
        let mut b = blaze_host::backend::cuda::CudaBackend::new(
            &m,
            blaze_host::backend::cuda::Layout::Sorted,
        )
        .unwrap();
        assert_eq!(b.narrow_phase_run(), phase);
        for _ in 0..30 {
            b.step().unwrap();
        }
        (b.contact_sums().unwrap(), b.snapshot().unwrap())
    };
    let (sums_d, rows_d) = run(NarrowPhase::Dynamic);
    let (sums_s, rows_s) = run(NarrowPhase::Split);
    assert!(sums_d.iter().map(|s| s.contacts).sum::<u32>() > 3000);
    for (k, (a, b)) in sums_d.iter().zip(&sums_s).enumerate() {
        // Debug prints each f32 exactly (shortest round trip).
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "sums of slot {k}");
    }
    assert_eq!(rows_d.len(), rows_s.len());
    for (a, b) in rows_d.iter().zip(&rows_s) {
        assert_eq!(
            (a.id, a.pos, a.vel, a.quat, a.angvel),
            (b.id, b.pos, b.vel, b.quat, b.angvel)
        );
    }
}

/// The split phase's pair threads (`SPLIT_SPREAD` blocks of `CHILD_BLOCK`
/// per parent block, each striding through its parent block's list) visit
/// every entry of every list once, and nothing past a list's end, for
/// lists shorter than, equal to and longer than one pass, up to a full
/// block of candidates. Run over every (block, thread) of the launch the
/// host makes.
#[test]
fn split_pair_threads_visit_each_list_entry_once() {
    use blaze_kernels::dynamic::{
        split_entries, split_pair_start, CHILD_BLOCK, PARENT_BLOCK, SPLIT_SPREAD,
    };
    let full = PARENT_BLOCK as usize * MAX_CANDIDATES;
    let totals = [0, 1, 63, 64, 65, 1023, 1024, 1025, 4097, full];
    let mut seen: Vec<Vec<u32>> = totals.iter().map(|&n| vec![0; n]).collect();
    for block in 0..totals.len() as u32 * SPLIT_SPREAD {
        for thread in 0..CHILD_BLOCK {
            let (b, first) = split_pair_start(block, thread);
            let list = &mut seen[b as usize];
            for t in split_entries(first, list.len() as u32) {
                list[t as usize] += 1;
            }
        }
    }
    for (n, list) in totals.iter().zip(&seen) {
        assert!(
            list.iter().all(|&c| c == 1),
            "a list of {n}: {:?}",
            list.iter().position(|&c| c != 1)
        );
    }
}
