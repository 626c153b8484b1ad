//! The CPU and GPU backends run the same scenes and agree (GPU machine only:
//! run with `--ignored`).
//!
//! Both run the same f32 formulas; they differ only in rounding (the GPU
//! compiler contracts multiply-adds into FMAs, its sqrt and libm differ in
//! the last bit). The yardstick for "the same up to rounding" is the
//! distance between the CPU's f32 and f64 runs of the same scene, which is
//! the effect of f32 rounding itself: GPU-vs-CPU(f32) must stay within a
//! small multiple of it (see `bound`), plus a floor of a few ulps.

mod common;

use blaze_host::backend::{ParticleRow, StepStats};
use blaze_host::engine::model::Model;
use blaze_host::engine::sim::{build_backend, Device, Precision};
use blaze_host::scene::{parse_scene, LoadOptions};
use blaze_host::tools::bench::bench_model;

fn run(
    model: &Model,
    device: Device,
    precision: Precision,
    steps: u64,
    every: u64,
) -> (Vec<ParticleRow>, Vec<StepStats>) {
    let mut b = build_backend(model, device, precision).expect("backend");
    let mut stats = vec![b.stats().expect("stats")];
    for k in 1..=steps {
        b.step().expect("step");
        if k % every == 0 {
            stats.push(b.stats().expect("stats"));
        }
    }
    (b.snapshot().expect("snapshot"), stats)
}

/// Largest per-particle position and velocity difference between two runs.
fn max_diff(a: &[ParticleRow], b: &[ParticleRow]) -> (f64, f64) {
    let mut dp: f64 = 0.0;
    let mut dv: f64 = 0.0;
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.id, y.id);
        for k in 0..3 {
            dp = dp.max((x.pos[k] - y.pos[k]).abs());
            dv = dv.max((x.vel[k] - y.vel[k]).abs());
        }
    }
    (dp, dv)
}

/// GPU-vs-CPU(f32) may be at most 4x the f32-vs-f64 distance: both are one
/// f32 rounding path against another, and the f64 run has none, so the
/// first is of the order of the second; 4 leaves room for the two paths'
/// roundings to add up. The floor covers runs that f32 and f64 compute
/// almost exactly alike.
fn bound(f32_vs_f64: f64, floor: f64) -> f64 {
    4.0 * f32_vs_f64 + floor
}

fn agree_per_particle(model: &Model, steps: u64, pos_floor: f64, vel_floor: f64) {
    common::init_gpu();
    let (cpu32, _) = run(model, Device::Cpu, Precision::F32, steps, steps);
    let (cpu64, _) = run(model, Device::Cpu, Precision::F64, steps, steps);
    let (gpu, _) = run(model, Device::Gpu, Precision::F32, steps, steps);
    let (ref_p, ref_v) = max_diff(&cpu32, &cpu64);
    let (dp, dv) = max_diff(&gpu, &cpu32);
    eprintln!(
        "{}: gpu-cpu32 position {dp:.3e} m, velocity {dv:.3e} m/s; cpu32-cpu64 {ref_p:.3e} m, {ref_v:.3e} m/s",
        model.name
    );
    assert!(
        dp <= bound(ref_p, pos_floor),
        "position differs by {dp:e} (bound {:e})",
        bound(ref_p, pos_floor)
    );
    assert!(
        dv <= bound(ref_v, vel_floor),
        "velocity differs by {dv:e} (bound {:e})",
        bound(ref_v, vel_floor)
    );
}

#[test]
#[ignore = "needs a CUDA GPU"]
fn two_body_impact_agrees() {
    let model = parse_scene(
        include_str!("../scenes/impact.toml"),
        "impact",
        &LoadOptions::default(),
    )
    .unwrap();
    // Positions near 1e-2 m: a few f32 ulps are 1e-8 m; speeds near 0.5 m/s.
    agree_per_particle(&model, model.steps, 1e-8, 1e-6);
}

#[test]
#[ignore = "needs a CUDA GPU"]
fn free_fall_agrees() {
    let model = parse_scene(
        include_str!("../scenes/free-fall-drag.toml"),
        "ff",
        &LoadOptions::default(),
    )
    .unwrap();
    agree_per_particle(&model, model.steps, 1e-5, 1e-6);
}

#[test]
#[ignore = "needs a CUDA GPU"]
fn thousand_spheres_settling_agree() {
    // Beads with random velocities in a box collide from the first step.
    let mut model = bench_model(1000).unwrap();
    model.name = "1000 spheres".into();
    agree_per_particle(&model, 300, 1e-7, 1e-5);
}

/// A long chaotic run: trajectories diverge, statistics must not. The
/// kinetic energy curve and final centre of mass and coordination of the
/// GPU must lie as close to the CPU f32 run as the CPU f64 run does, times
/// 4, plus 1 % of the quantity (chaotic runs of the same physics differ by
/// a few percent at most once the bed has settled).
#[test]
#[ignore = "needs a CUDA GPU"]
fn long_chaotic_statistics_agree() {
    common::init_gpu();
    let model = bench_model(5000).unwrap();
    let steps = 4000;
    let every = 400;
    let (_, s32) = run(&model, Device::Cpu, Precision::F32, steps, every);
    let (_, s64) = run(&model, Device::Cpu, Precision::F64, steps, every);
    let (_, sg) = run(&model, Device::Gpu, Precision::F32, steps, every);
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-30);
    for ((a, b), c) in sg.iter().zip(&s32).zip(&s64) {
        let ke = |s: &StepStats| s.ke_trans + s.ke_rot;
        let (d, r) = (rel(ke(a), ke(b)), rel(ke(c), ke(b)));
        eprintln!(
            "step {}: KE gpu {:.4e} cpu32 {:.4e} cpu64 {:.4e}",
            a.step,
            ke(a),
            ke(b),
            ke(c)
        );
        assert!(
            d <= 4.0 * r + 0.01 + 1e-3 * s32[0].ke_trans / ke(b).max(1e-30),
            "step {}: KE differs by {d:e}",
            a.step
        );
    }
    let (a, b, c) = (sg.last().unwrap(), s32.last().unwrap(), s64.last().unwrap());
    let dz = rel(a.com[2], b.com[2]);
    let rz = rel(c.com[2], b.com[2]);
    assert!(
        dz <= 4.0 * rz + 0.01,
        "final centre of mass height differs by {dz:e}"
    );
    let dc = rel(a.coordination, b.coordination);
    let rc = rel(c.coordination, b.coordination);
    assert!(
        dc <= 4.0 * rc + 0.01,
        "final coordination differs by {dc:e}"
    );
}

/// The GPU's order inside each cell is restored after the atomic count, so
/// two GPU runs of a chaotic scene are bit-identical.
#[test]
#[ignore = "needs a CUDA GPU"]
fn gpu_runs_are_bit_identical() {
    common::init_gpu();
    let model = bench_model(2000).unwrap();
    let (a, _) = run(&model, Device::Gpu, Precision::F32, 500, 500);
    let (b, _) = run(&model, Device::Gpu, Precision::F32, 500, 500);
    for (x, y) in a.iter().zip(&b) {
        for k in 0..3 {
            assert_eq!(x.pos[k].to_bits(), y.pos[k].to_bits(), "particle {}", x.id);
            assert_eq!(x.vel[k].to_bits(), y.vel[k].to_bits(), "particle {}", x.id);
        }
    }
}

/// Polyhedra too: the mixed packing (beads and 8-face prisms) for 300 steps,
/// per particle, against the same yardstick.
#[test]
#[ignore = "needs a CUDA GPU"]
fn mixed_polyhedra_agree() {
    let model = parse_scene(
        include_str!("../scenes/mixed-packing.toml"),
        "mixed",
        &LoadOptions::default(),
    )
    .unwrap();
    agree_per_particle(&model, 300, 1e-7, 1e-6);
}
