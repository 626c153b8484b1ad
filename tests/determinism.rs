//! The CPU backend is bit-identical on 1 thread and on 2.

mod common;

use blaze_host::engine::sim::{build_backend, Device, Precision};
use blaze_host::scene::{parse_scene, LoadOptions};

fn run_on(
    threads: usize,
    precision: Precision,
) -> (
    Vec<blaze_host::backend::ParticleRow>,
    blaze_host::backend::StepStats,
) {
    let text = include_str!("../scenes/packing.toml");
    let model = parse_scene(text, "packing", &LoadOptions::default()).expect("scene");
    let first = model.particles[..1000].to_vec();
    let model = model.with_particles(first).expect("particles");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        let mut b = build_backend(&model, Device::Cpu, precision).expect("backend");
        // Long enough for the beads to reach the floor and pile up.
        for _ in 0..2500 {
            b.step().expect("step");
        }
        (b.snapshot().expect("snapshot"), b.stats().expect("stats"))
    })
}

#[test]
fn one_and_two_threads_agree_bit_for_bit() {
    for precision in [Precision::F32, Precision::F64] {
        let (a, sa) = run_on(1, precision);
        let (b, sb) = run_on(2, precision);
        assert!(
            sa.contacts > 100,
            "the scene must have contacts to test anything: {}",
            sa.contacts
        );
        assert_eq!(sa.ke_trans.to_bits(), sb.ke_trans.to_bits());
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            for k in 0..3 {
                assert_eq!(
                    x.pos[k].to_bits(),
                    y.pos[k].to_bits(),
                    "particle {} position",
                    x.id
                );
                assert_eq!(
                    x.vel[k].to_bits(),
                    y.vel[k].to_bits(),
                    "particle {} velocity",
                    x.id
                );
                assert_eq!(
                    x.angvel[k].to_bits(),
                    y.angvel[k].to_bits(),
                    "particle {} spin",
                    x.id
                );
            }
        }
    }
}
