//! A run's newest checkpoint, loaded for the jobs after training (extraction, evaluation,
//! rendering, swapping): its config, run.json, networks, schedule position and, when the run
//! refined its cameras, the refined poses.

use std::path::{Path, PathBuf};

use burn::tensor::Device;

use super::checkpoint::{
    latest_checkpoint, load_refined_poses, load_returned, load_state, TrainState,
};
use super::folder::{read_run_config, RunInfo};
use crate::camera::Pose;
use crate::config::RunConfig;
use crate::data::Scene;
use crate::error::{Error, Result};
use crate::field::model::IdrModel;

/// A run's newest checkpoint, ready to evaluate.
pub struct LoadedRun {
    pub config: RunConfig,
    pub info: RunInfo,
    /// The networks the run returns: the moving average of the weights when the run kept one
    /// (`train.weight_average`), else the last step's.
    pub model: IdrModel,
    pub state: TrainState,
    pub checkpoint: PathBuf,
    /// The checkpoint's refined poses when the run trained its cameras.
    pub poses: Option<Vec<Pose>>,
}

impl LoadedRun {
    /// The run's scene (at `downscale` if given, else the run's), with the refined poses when
    /// the run trained its cameras.
    pub fn scene(&self, downscale: Option<u32>) -> Result<Scene> {
        let mut scene = self.info.load_scene(downscale)?;
        if let Some(poses) = &self.poses {
            if poses.len() != scene.views.len() {
                return Err(Error::data(
                    &self.checkpoint,
                    format!(
                        "poses.json has {} views, the run's scene {}",
                        poses.len(),
                        scene.views.len()
                    ),
                ));
            }
            for (view, pose) in scene.views.iter_mut().zip(poses) {
                view.camera.pose = *pose;
            }
        }
        Ok(scene)
    }
}

/// Loads RUN's config, run.json and newest checkpoint.
pub fn load_run(run: &Path, device: &Device) -> Result<LoadedRun> {
    let info = RunInfo::read(run)?;
    let config = read_run_config(run)?;
    let checkpoint =
        latest_checkpoint(run)?.ok_or_else(|| Error::data(run, "the run has no checkpoint yet"))?;
    let model = load_returned(&checkpoint, &config, device)?;
    Ok(LoadedRun {
        model,
        state: load_state(&checkpoint)?,
        poses: load_refined_poses(&checkpoint)?,
        config,
        info,
        checkpoint,
    })
}
