//! blaze's kernels: every physics formula of the engine, once, as pure
//! functions over `#[repr(C)]` data, generic over the precision.
//!
//! The CPU backend calls these functions over particle indices with rayon;
//! the CUDA backend compiles the same source for `nvptx64-nvidia-cuda`, where
//! thin entry points compute a thread's index and call them. Nothing here
//! allocates, formats or indexes with a panicking `[]`.

#![no_std]
// Lint policy: clippy's defaults are errors in CI (`-D warnings`), over the
// GPU entry files too (feature `gpu-lint`). The kernels never panic, so
// nothing that can is allowed outside tests. Allowed, with their reasons:
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::todo)
)]
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    reason = "`!(a < b)` is how the kernels reject NaN along with the out-of-range case"
)]
#![allow(
    clippy::needless_range_loop,
    reason = "index loops over 3x3 matrices and xyz components read as the formulas do"
)]
#![cfg_attr(
    target_arch = "nvptx64",
    feature(abi_ptx, stdarch_nvptx, core_intrinsics)
)]
#![cfg_attr(target_arch = "nvptx64", allow(internal_features))]

pub mod args;
#[cfg(feature = "std")]
pub mod closed_form;
pub mod contact_model;
pub mod discharge;
pub mod dynamic;
pub mod force_law;
pub mod forces;
pub mod frame;
// The entry points: PTX kernels, or host functions under `gpu-lint`, so
// that clippy reads them.
#[cfg(any(target_arch = "nvptx64", feature = "gpu-lint"))]
mod gpu;
#[cfg(all(
    any(target_arch = "nvptx64", feature = "gpu-lint"),
    feature = "dynamic"
))]
mod gpu_dynamic;
#[cfg(any(target_arch = "nvptx64", feature = "gpu-lint"))]
mod gpu_split;
pub mod grid;
pub mod history;
pub mod integrate;
#[cfg(feature = "std")]
pub mod mass;
pub mod math;
pub mod neighbours;
pub mod params;
pub mod query;
pub mod registry;
pub mod shape;
pub mod sort;
pub mod stats;

pub use math::{CellKey, ParticleId, Real, Rotation, Scalar, TypeId, Vector3, Q, V3};
