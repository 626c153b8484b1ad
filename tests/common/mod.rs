//! Shared test helpers. `test_device!` writes a test once over a backend and
//! instantiates it per device (candle's `test_device!`): `name::cpu` always,
//! `name::gpu` ignored unless run with `--ignored` on a CUDA machine
//! (`scripts/gpu-check.sh` does), where it fails if no GPU answers.

#![allow(dead_code)]

use std::path::PathBuf;

use blaze_host::engine::sim::{Device, Precision};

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
/// `wall`; `extra_sim` is the rest of the `[simulation]` table.
pub fn one_bead(
    extra_sim: &str,
    kn: f64,
    position: [f64; 3],
    velocity: [f64; 3],
    wall: bool,
) -> String {
    let wall = if wall {
        "[[wall]]\nkind = \"plane\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\nmaterial = \"m\"\n"
    } else {
        ""
    };
    let [x, y, z] = position;
    let [vx, vy, vz] = velocity;
    format!(
        r#"
[simulation]
{extra_sim}
[output]
stats_interval = 1000
[[material]]
name = "m"
[[contact]]
materials = ["m", "m"]
stiffness = {kn:e}
restitution = 0.5
[[particle_type]]
name = "bead"
shape = "sphere"
radius = 0.005
density = 2500.0
material = "m"
{wall}
[[particles]]
type = "bead"
list = [{{ position = [{x:e}, {y:e}, {z:e}], velocity = [{vx:e}, {vy:e}, {vz:e}] }}]
"#
    )
}
