//! `idr`: multiview neural surface reconstruction (IDR, Yariv et al., NeurIPS 2020) and the
//! NASA Ames Bayesian surface tools (Jalobeanu et al.), in Rust.
//!
//! Layers, bottom to top (a module imports only from its own layer or below; DESIGN.md):
//! - [`error`], [`camera`] (pinhole cameras, rays, pose alignment), [`config`];
//! - [`data`] (scenes and their loaders), [`mesh`] (meshes, wavelets, the fractal prior),
//!   [`field`] (the SDF and appearance networks), [`plot`], [`camera_path`];
//! - [`trace`] (sphere tracing, the differentiable intersection), [`raster`] (the exact
//!   renderer);
//! - [`render`] (rendering and extracting a trained model), [`fit`] (seed 000 inference: the
//!   visual hull), [`run`] (the run folder, checkpoints, loading runs), [`synth`] and
//!   [`synth_sdf`] (synthetic scenes);
//! - [`train`] (the IDR trainer), [`eval`] (Chamfer, PSNR, periodic evaluation);
//! - [`bench`] (timed runs behind `idr bench`), [`stability`] (the stiff and extreme cases of
//!   `idr bench stability`); the command line sits on top (`src/cli/`).

pub mod bench;
pub mod camera;
pub mod camera_path;
pub mod config;
pub mod data;
pub mod error;
pub mod eval;
pub mod field;
pub mod fit;
pub mod mesh;
pub mod plot;
pub mod raster;
pub mod render;
pub mod run;
pub mod stability;
pub mod synth;
pub mod synth_sdf;
pub mod trace;
pub mod train;

pub use error::{Error, Result};
