//! Shared test helpers. `test_device!` writes a test once over a backend and
//! instantiates it per device (candle's `test_device!`): `name::cpu` always,
//! `name::gpu` ignored unless run with `--ignored` on a CUDA machine
//! (`scripts/gpu-check.sh` does), where it fails if no GPU answers.

#![allow(dead_code)]

use std::path::PathBuf;

use blaze_host::engine::sim::{Device, Precision};
use blaze_host::scene::builder::{Contact, Particle, Particles, SceneBuilder, Wall};
use blaze_host::tools::validate::Check;

#[allow(dead_code)]
mod ptx {
    include!(concat!(env!("OUT_DIR"), "/ptx_table.rs"));
}

#[macro_export]
macro_rules! test_device {
    ($name:ident, $f:ident) => {
        mod $name {
            #[test]
            fn cpu() {
                super::$f(blaze_host::engine::sim::Device::Cpu)
            }
            #[test]
            #[ignore = "needs a CUDA GPU: scripts/gpu-check.sh runs it on the device machine"]
            fn gpu() {
                $crate::common::init_gpu();
                super::$f(blaze_host::engine::sim::Device::Gpu)
            }
        }
    };
}

/// Registers the embedded PTX and insists on a usable GPU.
pub fn init_gpu() {
    blaze_host::backend::cuda::register_ptx(ptx::PTX, ptx::PTX_DYNAMIC);
    assert!(
        blaze_host::engine::sim::gpu_available(),
        "a GPU test ran on a machine without a usable CUDA device"
    );
}

/// The most precise precision a device runs: f64 on the CPU, f32 on the GPU.
pub fn best_precision(d: Device) -> Precision {
    if d == Device::Gpu {
        Precision::F32
    } else {
        Precision::F64
    }
}

/// A fresh, empty scratch directory for one test.
pub fn scratch_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("blaze-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}

/// A scene of one bead (radius 5 mm, 2,500 kg/m^3, contact stiffness
/// `kn`) at `position` with `velocity`, over a floor plane at z = 0 where
/// `wall`; the caller adds the rest of `[simulation]` (at least `dt`).
pub fn one_bead(kn: f64, position: [f64; 3], velocity: [f64; 3], wall: bool) -> SceneBuilder {
    let scene = SceneBuilder::new()
        .stats_interval(1000)
        .material("m")
        .contact("m", "m", Contact::linear(kn).restitution(0.5))
        .sphere_type("bead", 0.005, 2500.0, "m")
        .particles(Particles::list("bead").with(Particle::at(position).velocity(velocity)));
    if wall {
        scene.wall(Wall::floor("m"))
    } else {
        scene
    }
}

/// Every check of `checks` passes; prints them all.
pub fn assert_checks(checks: &[Check]) {
    for c in checks {
        eprintln!("{}: {:e} ({})", c.quantity, c.measured, c.bound_text());
    }
    let failed: Vec<String> = checks
        .iter()
        .filter(|c| !c.pass())
        .map(|c| format!("{}: {:e} ({})", c.quantity, c.measured, c.bound_text()))
        .collect();
    assert!(failed.is_empty(), "{failed:?}");
}
