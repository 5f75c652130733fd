//! Checkpoints: `RUN/checkpoints/step_NNNNNNN/` holding the networks (`model.bpk`, burn's
//! burnpack record), the Adam state (`optimizer.bpk`) and the schedule position
//! (`state.json`: step, elapsed seconds). A checkpoint is written into a temporary folder and
//! renamed into place, so an interrupted save never leaves a half checkpoint; the oldest are
//! removed beyond the number kept.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::store::ModuleRecord;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::config::RunConfig;
use crate::error::{Error, Result};
use crate::field::model::IdrModel;

/// Where training stands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Steps done.
    pub step: usize,
    /// Wall-clock seconds of training so far (over all sessions of the run).
    pub seconds: f64,
}

const PREFIX: &str = "step_";
const MODEL: &str = "model.bpk";
const OPTIMIZER: &str = "optimizer.bpk";
const STATE: &str = "state.json";

/// RUN/checkpoints.
pub fn checkpoints_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

fn record_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::data(path, format!("checkpoint: {e}"))
}

/// Writes a checkpoint and prunes old ones; returns its folder.
pub fn save_checkpoint(
    run: &Path,
    model: &IdrModel,
    optimizer: &ModuleOptimizer,
    state: &TrainState,
    keep: usize,
) -> Result<PathBuf> {
    let root = checkpoints_dir(run);
    std::fs::create_dir_all(&root).map_err(|e| Error::io(&root, e))?;
    let dir = root.join(format!("{PREFIX}{:07}", state.step));
    let tmp = root.join(format!(".tmp_{PREFIX}{:07}", state.step));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let model_path = tmp.join(MODEL);
    model
        .clone()
        .save_file(&model_path)
        .map_err(|e| record_error(&model_path, e))?;
    let optim_path = tmp.join(OPTIMIZER);
    optimizer
        .save(&optim_path)
        .map_err(|e| record_error(&optim_path, e))?;
    let state_path = tmp.join(STATE);
    let json = serde_json::to_string_pretty(state).expect("state serialises");
    std::fs::write(&state_path, json).map_err(|e| Error::io(&state_path, e))?;
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    }
    std::fs::rename(&tmp, &dir).map_err(|e| Error::io(&dir, e))?;
    let all = list_checkpoints(run)?;
    for old in all.iter().take(all.len().saturating_sub(keep)) {
        std::fs::remove_dir_all(old).map_err(|e| Error::io(old, e))?;
    }
    Ok(dir)
}

/// The checkpoint folders of a run, oldest first.
pub fn list_checkpoints(run: &Path) -> Result<Vec<PathBuf>> {
    let root = checkpoints_dir(run);
    if !root.is_dir() {
        return Ok(Vec::new());
    }
    let mut found: Vec<(usize, PathBuf)> = std::fs::read_dir(&root)
        .map_err(|e| Error::io(&root, e))?
        .filter_map(|entry| {
            let path = entry.ok()?.path();
            let step = path
                .file_name()?
                .to_str()?
                .strip_prefix(PREFIX)?
                .parse()
                .ok()?;
            path.join(STATE).is_file().then_some((step, path))
        })
        .collect();
    found.sort();
    Ok(found.into_iter().map(|(_, p)| p).collect())
}

/// The newest checkpoint of a run, if any.
pub fn latest_checkpoint(run: &Path) -> Result<Option<PathBuf>> {
    Ok(list_checkpoints(run)?.pop())
}

/// The networks of a checkpoint folder, for `config`'s architecture.
pub fn load_model(dir: &Path, config: &RunConfig, device: &Device) -> Result<IdrModel> {
    let path = dir.join(MODEL);
    let record = ModuleRecord::load(&path).map_err(|e| record_error(&path, e))?;
    IdrModel::new(config, device)
        .try_load_record(record)
        .map_err(|e| {
            record_error(
                &path,
                format!("{e} (does RUN/config.toml still describe these networks?)"),
            )
        })
}

/// The schedule position of a checkpoint folder.
pub fn load_state(dir: &Path) -> Result<TrainState> {
    let path = dir.join(STATE);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    serde_json::from_str(&text).map_err(|e| record_error(&path, e))
}

/// The optimiser state of a checkpoint folder, loaded into `optimizer`.
pub fn load_optimizer(dir: &Path, optimizer: ModuleOptimizer) -> Result<ModuleOptimizer> {
    let path = dir.join(OPTIMIZER);
    optimizer.load(&path).map_err(|e| record_error(&path, e))
}
