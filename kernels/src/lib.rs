//! blaze's kernels: every physics formula of the engine, once, as pure
//! functions over `#[repr(C)]` data, generic over the precision.
//!
//! The CPU backend calls these functions over particle indices with rayon;
//! the CUDA backend compiles the same source for `nvptx64-nvidia-cuda`, where
//! thin entry points compute a thread's index and call them. Nothing here
//! allocates, formats or indexes with a panicking `[]`.

#![no_std]
#![cfg_attr(target_arch = "nvptx64", feature(abi_ptx, stdarch_nvptx, core_intrinsics))]
#![cfg_attr(target_arch = "nvptx64", allow(internal_features))]

pub mod math;
pub mod params;
pub mod shape;
pub mod grid;
pub mod force_law;
pub mod query;
pub mod forces;
pub mod integrate;
pub mod stats;
pub mod sort;
pub mod registry;
#[cfg(target_arch = "nvptx64")]
mod gpu;
#[cfg(feature = "std")]
pub mod closed_form;
#[cfg(feature = "std")]
pub mod mass;

pub use math::{CellKey, ParticleId, Real, Rotation, Scalar, TypeId, Vector3, Q, V3};
