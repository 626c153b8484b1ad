//! blaze's kernels: every physics formula of the engine, once, as pure
//! functions over `#[repr(C)]` data, generic over the precision.
//!
//! The CPU backend calls these functions over particle indices with rayon;
//! the CUDA backend compiles the same source for `nvptx64-nvidia-cuda`, where
//! thin entry points compute a thread's index and call them. Nothing here
//! allocates, formats or indexes with a panicking `[]`.

#![no_std]
#![cfg_attr(
    target_arch = "nvptx64",
    feature(abi_ptx, stdarch_nvptx, core_intrinsics)
)]
#![cfg_attr(target_arch = "nvptx64", allow(internal_features))]

#[cfg(feature = "std")]
pub mod closed_form;
pub mod contact_model;
pub mod discharge;
pub mod dynamic;
pub mod force_law;
pub mod forces;
#[cfg(target_arch = "nvptx64")]
mod gpu;
#[cfg(all(target_arch = "nvptx64", feature = "dynamic"))]
mod gpu_dynamic;
#[cfg(target_arch = "nvptx64")]
mod gpu_split;
pub mod grid;
pub mod integrate;
#[cfg(feature = "std")]
pub mod mass;
pub mod math;
pub mod params;
pub mod query;
pub mod registry;
pub mod shape;
pub mod sort;
pub mod stats;

pub use math::{CellKey, ParticleId, Real, Rotation, Scalar, TypeId, Vector3, Q, V3};
