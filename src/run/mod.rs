//! The run folder of `idr train` (DESIGN.md "Outputs of a run"), below both training and
//! evaluation: what a run was trained on (`run.json`, `config.toml`), how a run starts (fresh,
//! overwrite, resume), its CSV logs, its checkpoints, its progress bar, and loading a run's
//! newest checkpoint for extraction, evaluation and rendering.

pub mod atomic;
pub mod checkpoint;
pub mod csv_log;
pub mod folder;
pub mod loaded;
pub mod progress;
