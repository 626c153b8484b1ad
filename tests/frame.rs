//! The live view's frame as a backend quantizes it where its state lives
//! (`Backend::frame_arrays`, on the GPU the `blaze_frame` kernel) decodes
//! to what the encoding of the same state's snapshot decodes to, within
//! one step of each quantized field: the two differ only in rounding
//! (an f32 sum of the compensated position, the speed's f32 root).

mod common;

use blaze_host::engine::sim::{build_backend, Device, Precision};
use blaze_host::tools::bench::{bench_model_of, BenchShape, Packing};
use blaze_host::view::frame::{decode, Frame, FrameParticle, PackedParticles};

fn frame(
    particles: Vec<FrameParticle>,
    packed: Option<PackedParticles>,
    domain: ([f64; 3], [f64; 3]),
) -> Frame {
    Frame {
        step: 0,
        time: 0.0,
        rate: 0.0,
        kinetic_energy: 0.0,
        discharge: None,
        gravity: [0.0; 3],
        paused: false,
        domain,
        particles,
        packed,
    }
}

/// Tumbling prisms falling into a bed (orientations, speeds and positions
/// all vary), after 300 steps.
fn the_backends_frame_is_its_snapshots(device: Device) {
    let model = bench_model_of(2000, BenchShape::Polyhedron, Packing::Loose).expect("bench scene");
    let mut b = build_backend(&model, device, Precision::F32).expect("backend");
    for _ in 0..300 {
        b.step().expect("step");
    }
    let max_speed = b.stats().expect("stats").max_speed as f32;
    let bytes = b
        .frame_arrays(model.domain, max_speed)
        .expect("frame arrays");
    let n = model.n_particles();
    let packed = decode(
        &frame(
            Vec::new(),
            Some(PackedParticles {
                n,
                max_speed,
                bytes: bytes.into(),
            }),
            model.domain,
        )
        .encode(),
    )
    .expect("packed frame decodes");
    let rows = b.snapshot().expect("snapshot");
    let mut particles: Vec<FrameParticle> = rows.iter().map(FrameParticle::from_row).collect();
    // The snapshot's encoding scales speeds by its own largest; the
    // packed one by the statistics' (the same speed, in f64).
    let top = particles.iter().map(|p| p.speed).fold(0.0, f32::max);
    assert!(
        (top - max_speed).abs() <= 1e-6 * max_speed,
        "largest speed {top} against {max_speed}"
    );
    particles
        .iter_mut()
        .for_each(|p| p.speed = p.speed.min(max_speed));
    let encoded =
        decode(&frame(particles, None, model.domain).encode()).expect("encoded frame decodes");
    assert_eq!(packed.positions.len(), n);
    assert_eq!(packed.types, encoded.types);
    let (lo, hi) = model.domain;
    let step = |a: usize| (hi[a] - lo[a]) as f32 / 65535.0;
    for i in 0..n {
        let (p, e) = (packed.positions[i], encoded.positions[i]);
        for a in 0..3 {
            assert!(
                (p[a] - e[a]).abs() <= 1.01 * step(a),
                "particle {i}, axis {a}: {} against {}",
                p[a],
                e[a]
            );
        }
        let (q, r) = (packed.quats[i], encoded.quats[i]);
        let dq = (0..4).map(|c| (q[c] - r[c]).abs()).fold(0.0, f32::max);
        assert!(
            dq <= 1.5 / 127.0,
            "particle {i}: orientation {q:?} against {r:?}"
        );
        let ds = (packed.speeds[i] - encoded.speeds[i]).abs();
        assert!(
            ds <= 1.01 * max_speed / 65535.0,
            "particle {i}: speed {} against {}",
            packed.speeds[i],
            encoded.speeds[i]
        );
    }
}
test_device!(frame_arrays, the_backends_frame_is_its_snapshots);

/// A frame started and taken after more steps carries the statistics of
/// the state it was started on, as `stats()` gave them then (the same
/// partials, so exactly), and its arrays are that state's too.
fn a_frames_statistics_are_its_states(device: Device) {
    let model = bench_model_of(2000, BenchShape::Sphere, Packing::Loose).expect("bench scene");
    let mut b = build_backend(&model, device, Precision::F32).expect("backend");
    for _ in 0..200 {
        b.step().expect("step");
    }
    let then = b.stats().expect("stats");
    let arrays = b
        .frame_arrays(model.domain, then.max_speed as f32)
        .expect("frame arrays");
    b.frame_start(model.domain, then.max_speed as f32)
        .expect("frame start");
    for _ in 0..50 {
        b.step().expect("step");
    }
    // A recycled buffer, longer than the frame and not zeroed, as the
    // live view hands in: the frame replaces its contents.
    let mut bytes = vec![0xa5; arrays.len() + 17];
    let st = b
        .frame_take(true, &mut bytes)
        .expect("frame take")
        .expect("a frame was started");
    assert_eq!(st.step, then.step);
    assert_eq!(st.time, then.time);
    assert_eq!(st.ke_trans, then.ke_trans);
    assert_eq!(st.ke_rot, then.ke_rot);
    assert_eq!(st.max_speed, then.max_speed);
    assert_eq!(st.contacts, then.contacts);
    assert!(
        bytes == arrays,
        "the arrays taken are not those of the frame's state"
    );
    let now = b.stats().expect("stats");
    assert!(now.step == then.step + 50 && now.ke_trans != then.ke_trans);
    assert!(b
        .frame_take(false, &mut bytes)
        .expect("frame take")
        .is_none());
}
test_device!(frame_statistics, a_frames_statistics_are_its_states);
