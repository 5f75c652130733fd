//! The run folder (DESIGN.md "Outputs of a run"): `config.toml` (resolved), `run.json` (which
//! data, how it was read, its normalisation), `log.csv`, `checkpoints/`, `renders/`, and the
//! rules for starting: a fresh run needs an absent or empty folder, `--overwrite` replaces a
//! previous run's files (and only a run's), `--resume` continues from the newest checkpoint.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::atomic::write_atomic;
use crate::config::RunConfig;
use crate::data::{load_scene, Background, Format, LoadOptions, Scene};
use crate::error::{Error, Result};

/// How `idr train` treats an existing RUN folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStart {
    /// RUN must be absent or empty.
    Fresh,
    /// Replace a previous run in RUN.
    Overwrite,
    /// Continue the run in RUN.
    Resume,
}

/// What a run was trained on, so that later jobs can reload it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The scene folder, absolute.
    pub data: PathBuf,
    pub cameras: Option<PathBuf>,
    pub downscale: u32,
    pub background: String,
    /// Normalised → world, column-major (IDR's scale_mat).
    pub scale_mat: [f64; 16],
    /// With camera refinement: the camera file the pose errors are measured against.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_reference: Option<CameraReference>,
    /// How the SDF network started when not from IDR's sphere (`idr train --init`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<InitRecord>,
    /// The settings the run took from its data at the start (`[adapt]` of the config).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub decisions: Vec<DecisionRecord>,
    /// The grid of `idr extract` without `--resolution` (None: its default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extraction_resolution: Option<usize>,
    /// The colour outside the object, in [0, 1] (None: not measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub background_colour: Option<[f64; 3]>,
    /// What RUN/eval.csv's Chamfer column is measured against (`idr train --gt`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_truth: Option<GroundTruthRecord>,
}

/// One setting taken from the data at the start of a run, as printed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DecisionRecord {
    /// What was decided, e.g. `appearance`.
    pub setting: String,
    /// What was chosen, e.g. `no_view_dir`.
    pub choice: String,
    /// Why: the measurement and the rule, or the config key that fixed it.
    pub reason: String,
}

/// The start of a run from a surface (`idr train --init hull|MESH`): the surface and the
/// pre-fit of the SDF network to its signed distance. Distances in normalised units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InitRecord {
    /// `visual hull` or the mesh file.
    pub surface: String,
    /// Grid points inside the visual hull, and per axis of its grid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hull_cells: Option<(usize, usize)>,
    /// Faces of the surface the network was fitted to.
    pub faces: usize,
    /// Seconds to make (or read and check) the surface.
    pub surface_seconds: f64,
    pub prefit_steps: usize,
    pub prefit_seconds: f64,
    /// Mean |f − d| over held-out samples near the surface and uniform in the bounding sphere.
    pub mean_error_near: f64,
    pub mean_error_uniform: f64,
    pub tolerance: f64,
    /// Whether mean_error_near fell below the tolerance (the pre-fit then stopped there).
    pub reached: bool,
}

/// The ground truth of a run's periodic Chamfer (`idr train --gt`) as it started: a resumed
/// run measures against the same, so that RUN/eval.csv's column keeps one meaning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthRecord {
    /// The GT file, absolute, where it was.
    pub path: PathBuf,
    /// Its length in bytes and CRC-32: the same file after a move or a copy.
    pub bytes: u64,
    pub crc32: u32,
    /// Sampling density (world units), as given or derived.
    pub density: f64,
    /// Distance cut-off (world units), as given or derived.
    pub max_dist: f64,
    /// Only the observed parts (`--gt-observed`).
    pub observed: bool,
}

impl GroundTruthRecord {
    /// The record of GT file `path` (streamed through CRC-32: DTU's point clouds are large)
    /// with these settings.
    pub fn of_file(path: &Path, density: f64, max_dist: f64, observed: bool) -> Result<Self> {
        use std::io::Read;
        let io = |e| Error::io(path, e);
        let mut file = std::fs::File::open(path).map_err(io)?;
        let (mut hasher, mut bytes, mut buffer) =
            (crc32fast::Hasher::new(), 0u64, vec![0u8; 1 << 16]);
        loop {
            let n = file.read(&mut buffer).map_err(io)?;
            if n == 0 {
                break;
            }
            hasher.update(&buffer[..n]);
            bytes += n as u64;
        }
        Ok(GroundTruthRecord {
            path: std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf()),
            bytes,
            crc32: hasher.finalize(),
            density,
            max_dist,
            observed,
        })
    }

    /// What `other` changes of these settings, in words (None: nothing; the file may have
    /// moved).
    pub fn changes(&self, other: &GroundTruthRecord) -> Option<String> {
        let mut changes = Vec::new();
        if (self.bytes, self.crc32) != (other.bytes, other.crc32) {
            changes.push(format!(
                "another file ({}, {} bytes, against {}, {} bytes)",
                other.path.display(),
                other.bytes,
                self.path.display(),
                self.bytes
            ));
        }
        for (name, was, is) in [
            ("density", self.density, other.density),
            ("cut-off", self.max_dist, other.max_dist),
        ] {
            // Within JSON's round trip (serde_json's default parse may be 1 ulp off).
            if (was - is).abs() > 1e-12 * was.abs().max(is.abs()) {
                changes.push(format!("{name} {is} instead of {was}"));
            }
        }
        if self.observed != other.observed {
            changes.push(format!(
                "observed parts only: {} instead of {}",
                other.observed, self.observed
            ));
        }
        (!changes.is_empty()).then(|| changes.join(", "))
    }
}

/// The reference cameras of a run that refines its cameras.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraReference {
    /// The camera file (`None`: the layout's default).
    pub cameras: Option<PathBuf>,
}

/// RUN/run.json: the run's data, camera file, decisions and start ([`RunInfo`]).
pub const RUN_INFO: &str = "run.json";

/// Files and folders a run writes (what `--overwrite` removes).
const RUN_ENTRIES: &[&str] = &[
    "config.toml",
    RUN_INFO,
    "log.csv",
    "eval.csv",
    "eval.png",
    "pose_errors.json",
    "checkpoints",
    "renders",
];

impl RunInfo {
    pub fn new(scene: &Scene, options: &LoadOptions) -> Self {
        let data = std::fs::canonicalize(&scene.root).unwrap_or_else(|_| scene.root.clone());
        RunInfo {
            data,
            cameras: options.cameras.clone(),
            downscale: options.downscale,
            background: match options.background {
                Background::Black => "black".into(),
                Background::White => "white".into(),
            },
            scale_mat: scene.scale_mat.to_cols_array(),
            camera_reference: None,
            init: None,
            decisions: Vec::new(),
            extraction_resolution: None,
            background_colour: None,
            ground_truth: None,
        }
    }

    /// The run's scene read with camera file `cameras` instead (`None`: the layout's default).
    pub fn load_scene_with_cameras(&self, cameras: Option<PathBuf>) -> Result<Scene> {
        let options = LoadOptions {
            cameras,
            ..self.load_options()
        };
        load_scene(&self.data, &options)
    }

    /// The run's scene read with its reference cameras instead (None without a reference).
    pub fn load_reference_scene(&self) -> Result<Option<Scene>> {
        self.camera_reference
            .as_ref()
            .map(|r| self.load_scene_with_cameras(r.cameras.clone()))
            .transpose()
    }

    /// The options to read the scene as the run did.
    pub fn load_options(&self) -> LoadOptions {
        LoadOptions {
            format: None::<Format>,
            cameras: self.cameras.clone(),
            downscale: self.downscale,
            background: if self.background == "white" {
                Background::White
            } else {
                Background::Black
            },
        }
    }

    /// Reads the run's scene again (at `downscale` if given, else the run's).
    pub fn load_scene(&self, downscale: Option<u32>) -> Result<Scene> {
        let mut options = self.load_options();
        if let Some(d) = downscale {
            options.downscale = d;
        }
        load_scene(&self.data, &options)
    }

    pub fn read(run: &Path) -> Result<Self> {
        Self::read_if_present(run)?
            .ok_or_else(|| Error::data(run, "not a run folder of `idr train` (no run.json)"))
    }

    /// RUN/run.json if there is one (`None`: a run folder of an older version, or a run killed
    /// between its first two writes); one that cannot be read or parsed is an error naming it,
    /// never taken for absent (a resume would then forget how the run started).
    pub fn read_if_present(run: &Path) -> Result<Option<Self>> {
        let path = run.join(RUN_INFO);
        match std::fs::read_to_string(&path) {
            Ok(text) => serde_json::from_str(&text)
                .map(Some)
                .map_err(|e| Error::data(&path, e.to_string())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(Error::io(&path, e)),
        }
    }

    pub fn write(&self, run: &Path) -> Result<()> {
        let path = run.join(RUN_INFO);
        let json = serde_json::to_string_pretty(self).expect("run info serialises");
        write_atomic(&path, json.as_bytes())
    }
}

/// The resolved config of a run.
pub fn read_run_config(run: &Path) -> Result<RunConfig> {
    RunConfig::load(&run.join("config.toml"))
}

/// Prepares RUN for `start`: checks the rules of the module doc and creates the folder.
pub fn prepare_run_dir(run: &Path, start: RunStart) -> Result<()> {
    let entries: Vec<PathBuf> = if run.exists() {
        std::fs::read_dir(run)
            .map_err(|e| Error::io(run, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect()
    } else {
        Vec::new()
    };
    match start {
        RunStart::Fresh if !entries.is_empty() => Err(Error::data(
            run,
            "run folder is not empty; pass --resume to continue it or --overwrite to replace it",
        )),
        RunStart::Overwrite if !entries.is_empty() => {
            if !run.join("config.toml").is_file() {
                return Err(Error::data(
                    run,
                    "not a run folder (no config.toml): --overwrite only replaces a previous run",
                ));
            }
            for name in RUN_ENTRIES {
                let p = run.join(name);
                if p.is_dir() {
                    std::fs::remove_dir_all(&p).map_err(|e| Error::io(&p, e))?;
                } else if p.exists() {
                    std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
                }
            }
            Ok(())
        }
        RunStart::Resume if !run.join("config.toml").is_file() => Err(Error::data(
            run,
            "nothing to resume: no config.toml (start the run without --resume)",
        )),
        _ => create_writable_dir(run),
    }
}

/// Creates `dir` (and its parents) and checks that files can be written in it, so that a run
/// folder on a read-only disk or in a folder of someone else's fails at once, naming it.
fn create_writable_dir(dir: &Path) -> Result<()> {
    let refused = |e: std::io::Error| Error::data(dir, format!("cannot write the run folder: {e}"));
    std::fs::create_dir_all(dir).map_err(refused)?;
    let probe = dir.join(".idr_write_check");
    std::fs::write(&probe, b"").map_err(refused)?;
    std::fs::remove_file(&probe).map_err(refused)
}

/// Writes the run's resolved config, RUN/config.toml, atomically.
pub fn write_run_config(run: &Path, config: &RunConfig) -> Result<()> {
    write_atomic(&run.join("config.toml"), config.to_toml().as_bytes())
}
