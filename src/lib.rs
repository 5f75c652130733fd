//! `idr`: multiview neural surface reconstruction (IDR, Yariv et al., NeurIPS 2020) and the
//! NASA Ames Bayesian surface tools (Jalobeanu et al.), in Rust.
//!
//! - [`camera`]: pinhole cameras, projection-matrix decomposition, rays.
//! - [`data`]: the [`data::Scene`] type and the IDR/DTU, NeuS and NeRF-synthetic loaders.
//! - [`mesh`]: triangle meshes, PLY/OBJ I/O, measures and topology, subdivision wavelets,
//!   the fractal prior, spectra and semi-regular remeshing.
//! - [`error`]: the one error type.
//! - [`bench`]: timed runs behind `idr bench`.

pub mod bench;
pub mod camera;
pub mod camera_path;
pub mod config;
pub mod data;
pub mod error;
pub mod eval;
pub mod field;
pub mod mesh;
pub mod plot;
pub mod raster;
pub mod render;
pub mod synth;
pub mod synth_sdf;
pub mod trace;
pub mod train;

pub use error::{Error, Result};
