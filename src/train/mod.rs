//! Training IDR: pixel sampling, the step's forward pass and losses, the loop with Adam and
//! IDR's schedules, camera refinement, checkpoints and the run folder.

pub mod cameras;
pub mod checkpoint;
pub mod loss;
pub mod run;
pub mod sampling;
pub mod step;
pub mod trainer;
