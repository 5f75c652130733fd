//! Evaluation: Chamfer distance in the DTU protocol, image metrics (PSNR, mask IoU) of a
//! model's views, the error-against-run-time record of training (RUN/eval.csv, written by the
//! trainer's periodic [`crate::train::evaluation::Evaluation`]) and its curves, and the nearest-neighbour
//! index they use. Pose errors of refined cameras are [`crate::camera::alignment`].

pub mod chamfer;
pub mod curves;
pub mod eval_csv;
pub mod ground_truth;
pub mod mask_culling;
pub mod metrics;
pub mod nearest;
pub mod observed;
pub mod periodic;
pub mod resolved_scale;
pub mod view_metrics;
