//! Commands built on runs: verification cases against closed forms
//! (`validate`), sweeps of cost against accuracy (`study`), benchmarks
//! (`bench`) and the stability map of the time step.

pub mod bench;
pub mod stability;
pub mod study;
pub mod validate;
