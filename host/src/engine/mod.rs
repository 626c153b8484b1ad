//! The engine between a scene and a backend: the checked [`model::Model`]
//! and the [`plan::OutputPlan`] beside it,
//! the structure-of-arrays state, the host's sorted grid, choosing a
//! backend, the run loop with its guards, and runs in pieces.

pub mod checkpoint;
pub mod grid;
pub mod guard;
pub mod memory;
pub mod model;
pub mod plan;
pub mod restart;
pub mod run;
pub mod sim;
pub mod state;
