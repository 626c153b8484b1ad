//! What a run writes: statistics and snapshots (written atomically), VTK
//! series, plots of the statistics and rendered frames.

pub mod output;
pub mod plot;
pub mod render;
pub mod vtk;
