//! The blaze engine: scene files and the checked model, structure-of-arrays
//! state, the sorted hash grid, backends, outputs, verification cases and
//! benchmarks. The physics lives in `blaze-kernels`.
//!
//! The folders follow one step's data flow (ARCHITECTURE.md): `scene`
//! reads and checks what the user wrote, `engine` holds the checked model,
//! the state and the run loop, `backend` advances the state on the CPU or
//! the GPU, `io` writes what a run produces, and `tools` are the commands
//! built on runs (validate, study, bench, the stability map).

// Lint policy: clippy's defaults are errors in CI (`-D warnings`); library
// code returns errors instead of unwrapping. Allowed, with its reason:
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used))]
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    reason = "`!(a < b)` is how scene checks and guards reject NaN with the out-of-range case"
)]

pub mod backend;
pub mod engine;
pub mod error;
#[doc(hidden)]
pub mod fuzzing;
pub mod io;
pub mod scene;
pub mod tools;
pub mod view;

pub use error::{Error, Result};
