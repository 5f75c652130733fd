//! Evaluation: Chamfer distance in the DTU protocol, image metrics (PSNR, mask IoU), pose errors
//! of refined cameras, and the nearest-neighbour index they use.

pub mod chamfer;
pub mod metrics;
pub mod nearest;
pub mod pose;
pub mod run_eval;
