//! The blaze engine: scene files, the checked model, structure-of-arrays
//! state, the sorted hash grid, backends, outputs, verification cases and
//! benchmarks. The physics lives in `blaze-kernels`.

pub mod backend;
pub mod bench;
pub mod error;
pub mod grid;
pub mod guard;
pub mod mesh;
pub mod meshio;
pub mod model;
pub mod output;
pub mod plot;
pub mod render;
pub mod restart;
pub mod run;
pub mod scene;
pub mod shapes;
pub mod sim;
pub mod stability;
pub mod state;
pub mod study;
pub mod validate;
pub mod vtk;

pub use error::{Error, Result};
