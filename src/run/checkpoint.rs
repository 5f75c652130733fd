//! Checkpoints: `RUN/checkpoints/step_NNNNNNN/` holding the networks (`model.bpk`, burn's
//! burnpack record), the Adam state (`optimizer.bpk`) and the schedule position
//! (`state.json`: step, elapsed seconds); with camera refinement also the pose corrections
//! (`cameras.bpk`), their Adam state (`camera_optimizer.bpk`) and the poses in plain JSON
//! (`poses.json`: initial and refined, normalised space); with `train.weight_average` the
//! moving average of the networks' weights (`average.bpk`, what later jobs load). A checkpoint
//! is written into a temporary folder, its files flushed to disk (fsync), their sizes and
//! CRC-32s listed last in `manifest.json`, and the folder renamed into place: an interrupted
//! save (a kill, a power cut) never leaves a half checkpoint marked newest (its temporary
//! folder is removed by the next save), and one damaged later (a truncated copy, a bad disk)
//! is found on load and the previous one used. The oldest are removed beyond the number kept.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::store::ModuleRecord;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use super::atomic::{sync_path, write_atomic};
use crate::camera::Pose;
use crate::config::{RunConfig, SdfEncoding};
use crate::error::{Error, Result};
use crate::field::model::IdrModel;

/// Where training stands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Steps done.
    pub step: usize,
    /// Wall-clock seconds of training so far (over all sessions of the run).
    pub seconds: f64,
    /// `sdf.hashgrid.sparse_adam` of the run that wrote the Adam state: the hash table's state
    /// is the sparse Adam's or burn's (`None`: no hash grid, or a checkpoint from before the
    /// field was written).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sparse_adam: Option<bool>,
}

impl TrainState {
    /// The state after `step` steps and `seconds` of training with `config`.
    pub fn of(step: usize, seconds: f64, config: &RunConfig) -> Self {
        TrainState {
            step,
            seconds,
            sparse_adam: (config.sdf.encoding == SdfEncoding::Hashgrid)
                .then_some(config.sdf.hashgrid.sparse_adam),
        }
    }

    /// The line that says a resume with `config` starts the hash table's Adam state again:
    /// `sdf.hashgrid.sparse_adam` was changed (in RUN/config.toml) since the checkpoint, and the
    /// other Adam does not read the state this one wrote; `None` when nothing changed.
    pub fn table_adam_change(&self, config: &RunConfig) -> Option<String> {
        let now = config.sdf.hashgrid.sparse_adam;
        let saved = self.sparse_adam?;
        (config.sdf.encoding == SdfEncoding::Hashgrid && saved != now).then(|| {
            format!(
                "note: sdf.hashgrid.sparse_adam is {now}, the checkpoint's Adam state was written with {saved}: the hash table's Adam state starts again from zero (the networks' is kept)"
            )
        })
    }
}

const PREFIX: &str = "step_";
/// The name of a checkpoint folder being written starts with this.
const TMP_PREFIX: &str = ".tmp_";
const MODEL: &str = "model.bpk";
const AVERAGE: &str = "average.bpk";
const OPTIMIZER: &str = "optimizer.bpk";
const STATE: &str = "state.json";
const CAMERAS: &str = "cameras.bpk";
const CAMERA_OPTIMIZER: &str = "camera_optimizer.bpk";
const POSES: &str = "poses.json";
const MANIFEST: &str = "manifest.json";

/// One file of a checkpoint as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct FileRecord {
    name: String,
    bytes: u64,
    crc32: u32,
}

/// manifest.json: every other file of the checkpoint.
#[derive(Debug, Serialize, Deserialize)]
struct Manifest {
    files: Vec<FileRecord>,
}

/// The size and CRC-32 of the file `name` in `dir`.
fn file_record(dir: &Path, name: &str) -> Result<FileRecord> {
    let path = dir.join(name);
    let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    Ok(FileRecord {
        name: name.to_string(),
        bytes: bytes.len() as u64,
        crc32: crc32fast::hash(&bytes),
    })
}

/// Flushes every file in `dir` to disk and writes `dir`/manifest.json listing them (itself
/// flushed), so that the manifest is only ever on disk after what it describes.
fn write_manifest(dir: &Path) -> Result<()> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let files = names
        .iter()
        .map(|n| {
            sync_path(&dir.join(n))?;
            file_record(dir, n)
        })
        .collect::<Result<Vec<_>>>()?;
    let json = serde_json::to_string_pretty(&Manifest { files }).expect("plain data");
    write_atomic(&dir.join(MANIFEST), json.as_bytes())
}

/// Checks a checkpoint folder against its manifest.json: every file present with its size and
/// CRC-32. A checkpoint without a manifest (written before there were any) passes unchecked.
pub fn verify_checkpoint(dir: &Path) -> Result<()> {
    let path = dir.join(MANIFEST);
    if !path.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let manifest: Manifest = serde_json::from_str(&text)
        .map_err(|e| Error::data(&path, format!("unreadable manifest: {e}")))?;
    for expected in &manifest.files {
        let file = dir.join(&expected.name);
        if !file.is_file() {
            return Err(Error::data(&file, "missing from the checkpoint"));
        }
        let found = file_record(dir, &expected.name)?;
        if found.bytes != expected.bytes {
            return Err(Error::data(
                &file,
                format!(
                    "{} bytes, the checkpoint wrote {}",
                    found.bytes, expected.bytes
                ),
            ));
        }
        if found.crc32 != expected.crc32 {
            return Err(Error::data(
                &file,
                "contents changed since the checkpoint was written (CRC-32 differs)",
            ));
        }
    }
    Ok(())
}

/// A pose in poses.json: camera-to-world rotation (rows) and centre.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct PoseRecord {
    rotation: [[f64; 3]; 3],
    centre: [f64; 3],
}

impl From<&Pose> for PoseRecord {
    fn from(p: &Pose) -> Self {
        let rows = p.rotation.transpose();
        PoseRecord {
            rotation: [
                rows.x_axis.to_array(),
                rows.y_axis.to_array(),
                rows.z_axis.to_array(),
            ],
            centre: p.centre.to_array(),
        }
    }
}

impl From<&PoseRecord> for Pose {
    fn from(p: &PoseRecord) -> Self {
        Pose {
            rotation: glam::DMat3::from_cols_array_2d(&p.rotation).transpose(),
            centre: glam::DVec3::from_array(p.centre),
        }
    }
}

/// poses.json.
#[derive(Debug, Serialize, Deserialize)]
struct PosesFile {
    initial: Vec<PoseRecord>,
    refined: Vec<PoseRecord>,
}

/// The refined cameras of a run: the module of pose corrections (any burn module; training's
/// `CameraRefinement`), its optimiser, and the initial and refined poses for poses.json.
pub struct CameraCheckpoint<'a, M> {
    pub corrections: &'a M,
    pub optimizer: &'a ModuleOptimizer,
    pub initial: &'a [Pose],
    pub refined: Vec<Pose>,
}

/// RUN/checkpoints.
pub fn checkpoints_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

fn record_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::data(path, format!("checkpoint: {e}"))
}

/// Runs one of burn's record readers on the file `path`, its error (or a panic: burn asserts
/// on some malformed records, e.g. an optimiser tensor without a parameter id) as an error
/// naming the file.
fn burn_read<T, E: std::fmt::Display>(
    path: &Path,
    read: impl FnOnce() -> std::result::Result<T, E>,
) -> Result<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(read)) {
        Ok(result) => result.map_err(|e| record_error(path, e)),
        Err(_) => Err(record_error(
            path,
            "malformed record (burn's reader gave up)",
        )),
    }
}

/// The burn module `module` with the record in the file `path` loaded into it; `hint` follows
/// the error of a record that does not fit the module.
fn load_module<M: Module>(path: &Path, module: M, hint: &str) -> Result<M> {
    let record = burn_read(path, || ModuleRecord::load(path))?;
    apply_record(path, module, record, hint)
}

/// [`load_module`] for a record already read from `path`.
fn apply_record<M: Module>(path: &Path, module: M, record: ModuleRecord, hint: &str) -> Result<M> {
    burn_read(path, || {
        module
            .try_load_record(record)
            .map_err(|e| format!("{e}{hint}"))
    })
}

/// Removes the temporary folders of saves that were interrupted.
fn remove_unfinished(root: &Path) -> Result<()> {
    for entry in std::fs::read_dir(root).map_err(|e| Error::io(root, e))? {
        let path = entry.map_err(|e| Error::io(root, e))?.path();
        let unfinished = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with(TMP_PREFIX));
        if unfinished && path.is_dir() {
            std::fs::remove_dir_all(&path).map_err(|e| Error::io(&path, e))?;
        }
    }
    Ok(())
}

/// Writes a checkpoint and prunes old ones; returns its folder.
pub fn save_checkpoint<M: Module>(
    run: &Path,
    model: &IdrModel,
    optimizer: &ModuleOptimizer,
    average: Option<&IdrModel>,
    cameras: Option<CameraCheckpoint<M>>,
    state: &TrainState,
    keep: usize,
) -> Result<PathBuf> {
    let root = checkpoints_dir(run);
    std::fs::create_dir_all(&root).map_err(|e| Error::io(&root, e))?;
    let dir = root.join(format!("{PREFIX}{:07}", state.step));
    remove_unfinished(&root)?;
    let tmp = root.join(format!("{TMP_PREFIX}{PREFIX}{:07}", state.step));
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let model_path = tmp.join(MODEL);
    model
        .clone()
        .save_file(&model_path)
        .map_err(|e| record_error(&model_path, e))?;
    if let Some(average) = average {
        let path = tmp.join(AVERAGE);
        average
            .clone()
            .save_file(&path)
            .map_err(|e| record_error(&path, e))?;
    }
    let optim_path = tmp.join(OPTIMIZER);
    optimizer
        .save(&optim_path)
        .map_err(|e| record_error(&optim_path, e))?;
    if let Some(cameras) = cameras {
        let path = tmp.join(CAMERAS);
        cameras
            .corrections
            .clone()
            .save_file(&path)
            .map_err(|e| record_error(&path, e))?;
        let path = tmp.join(CAMERA_OPTIMIZER);
        cameras
            .optimizer
            .save(&path)
            .map_err(|e| record_error(&path, e))?;
        let poses = PosesFile {
            initial: cameras.initial.iter().map(Into::into).collect(),
            refined: cameras.refined.iter().map(Into::into).collect(),
        };
        let path = tmp.join(POSES);
        let json = serde_json::to_string_pretty(&poses).expect("poses serialise");
        std::fs::write(&path, json).map_err(|e| Error::io(&path, e))?;
    }
    let state_path = tmp.join(STATE);
    let json = serde_json::to_string_pretty(state).expect("state serialises");
    std::fs::write(&state_path, json).map_err(|e| Error::io(&state_path, e))?;
    write_manifest(&tmp)?;
    if dir.exists() {
        discard(&dir)?;
    }
    std::fs::rename(&tmp, &dir).map_err(|e| Error::io(&dir, e))?;
    sync_path(&root)?;
    let all = list_checkpoints(run)?;
    for old in all.iter().take(all.len().saturating_sub(keep)) {
        discard(old)?;
    }
    Ok(dir)
}

/// Removes the checkpoint folder `dir`: renamed out of the list first, so that a removal cut
/// short never leaves a partial checkpoint under a checkpoint's name.
fn discard(dir: &Path) -> Result<()> {
    let name = dir.file_name().unwrap_or_default().to_string_lossy();
    let doomed = dir.with_file_name(format!("{TMP_PREFIX}old_{name}"));
    std::fs::rename(dir, &doomed).map_err(|e| Error::io(dir, e))?;
    std::fs::remove_dir_all(&doomed).map_err(|e| Error::io(&doomed, e))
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

/// The newest intact checkpoint of a run, if any: a damaged one ([`verify_checkpoint`]) is
/// passed over for the one before, said in one line on stderr; an error if every checkpoint
/// is damaged.
pub fn latest_checkpoint(run: &Path) -> Result<Option<PathBuf>> {
    let all = list_checkpoints(run)?;
    let mut first_problem = None;
    for dir in all.iter().rev() {
        match verify_checkpoint(dir) {
            Ok(()) => return Ok(Some(dir.clone())),
            Err(e) => {
                eprintln!("idr: {e}; passing over that checkpoint for the one before");
                first_problem.get_or_insert(e);
            }
        }
    }
    match first_problem {
        Some(e) => Err(Error::data(
            checkpoints_dir(run),
            format!("every checkpoint is damaged (newest: {e})"),
        )),
        None => Ok(None),
    }
}

/// The networks of a checkpoint folder, for `config`'s architecture; a checkpoint with a
/// non-finite weight (training never writes one) is refused, naming the layer.
pub fn load_model(dir: &Path, config: &RunConfig, device: &Device) -> Result<IdrModel> {
    load_networks(&dir.join(MODEL), config, device)
}

/// The moving average of the networks' weights of a checkpoint folder (`None` for a run
/// without `train.weight_average`).
pub fn load_average(dir: &Path, config: &RunConfig, device: &Device) -> Result<Option<IdrModel>> {
    let path = dir.join(AVERAGE);
    path.is_file()
        .then(|| load_networks(&path, config, device))
        .transpose()
}

/// The networks a checkpoint returns: its weight average when it has one, else its weights.
pub fn load_returned(dir: &Path, config: &RunConfig, device: &Device) -> Result<IdrModel> {
    match load_average(dir, config, device)? {
        Some(average) => Ok(average),
        None => load_model(dir, config, device),
    }
}

/// The networks of the record file `path`, checked as [`load_model`] says.
/// A record written before the volume renderer lacks exactly the tensors of
/// [`crate::field::volume_params::VolumeParams`]: it loads with them at the config's start values
/// (every tensor it has must still land on a parameter).
fn load_networks(path: &Path, config: &RunConfig, device: &Device) -> Result<IdrModel> {
    let fresh = IdrModel::new(config, device);
    let record = burn_read(path, || ModuleRecord::load(path))?;
    let volume_tensors = fresh.volume.clone().into_record().len();
    let before_volume = record.len() + volume_tensors == fresh.clone().into_record().len();
    let model = apply_record(
        path,
        fresh,
        record.allow_partial(before_volume),
        " (does RUN/config.toml still describe these networks?)",
    )?;
    match model.non_finite_weight() {
        Some(layer) => Err(record_error(
            path,
            format!("{layer} has a NaN or infinite weight (the file is corrupted)"),
        )),
        None => Ok(model),
    }
}

/// The schedule position of a checkpoint folder.
pub fn load_state(dir: &Path) -> Result<TrainState> {
    let path = dir.join(STATE);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    serde_json::from_str(&text).map_err(|e| record_error(&path, e))
}

/// The optimiser state of a checkpoint folder, loaded into `optimizer`.
pub fn load_optimizer(dir: &Path, optimizer: ModuleOptimizer) -> Result<ModuleOptimizer> {
    load_optimizer_file(&dir.join(OPTIMIZER), optimizer)
}

fn load_optimizer_file(path: &Path, optimizer: ModuleOptimizer) -> Result<ModuleOptimizer> {
    burn_read(path, || optimizer.load(path))
}

fn read_poses(dir: &Path) -> Result<Option<PosesFile>> {
    let path = dir.join(POSES);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let poses: PosesFile = serde_json::from_str(&text).map_err(|e| record_error(&path, e))?;
    if poses.initial.len() != poses.refined.len() {
        return Err(record_error(
            &path,
            "`initial` and `refined` list different numbers of views",
        ));
    }
    Ok(Some(poses))
}

/// The refined poses of a checkpoint (`None` for a run with fixed cameras).
pub fn load_refined_poses(dir: &Path) -> Result<Option<Vec<Pose>>> {
    Ok(read_poses(dir)?.map(|p| p.refined.iter().map(Into::into).collect()))
}

/// The pose corrections of a checkpoint and their optimiser (`None` for fixed cameras):
/// `corrections` builds the module for the initial poses, the record is loaded into it, and the
/// optimiser state into `optimizer`.
pub fn load_cameras<M: Module>(
    dir: &Path,
    corrections: impl FnOnce(Vec<Pose>) -> M,
    optimizer: ModuleOptimizer,
) -> Result<Option<(M, ModuleOptimizer)>> {
    let Some(poses) = read_poses(dir)? else {
        return Ok(None);
    };
    let initial = poses.initial.iter().map(Into::into).collect();
    let path = dir.join(CAMERAS);
    let module = load_module(&path, corrections(initial), "")?;
    let optimizer = load_optimizer_file(&dir.join(CAMERA_OPTIMIZER), optimizer)?;
    Ok(Some((module, optimizer)))
}
