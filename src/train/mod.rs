//! Training IDR: pixel sampling, the step's forward pass and losses (surface or volume
//! rendered), one step with its NaN guard, the loop with IDR's schedules, camera refinement,
//! the settings a run takes from its data, and the interface through which the loop hands its
//! model to periodic evaluation.

pub mod cameras;
pub mod decisions;
pub mod evaluation;
pub mod init;
pub mod loss;
pub mod occupancy;
pub mod parallel;
pub mod prefit;
pub mod sampling;
pub mod scene_measures;
pub mod sparse_adam;
pub mod step;
pub mod trainer;
pub mod update;
pub mod volume_step;
