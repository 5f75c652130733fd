//! Camera refinement (IDR's "trained cameras"): every view's pose gets a learnable correction
//! p = (ω, Δc) ∈ ℝ⁶ relative to its initial pose (R₀, c₀), in normalised coordinates:
//!   R(ω) = Q(ω) R₀,   c = c₀ + Δc,
//! with Q(ω) the rotation of the quaternion (1, ω/2)/‖·‖ ([`rotation_increment`]: an so(3)
//! increment in the world frame, exp([ω]×) to second order, smooth at ω = 0). Intrinsics stay
//! fixed. A training ray through camera-frame direction d is then
//!   origin c,   direction v = R(ω) d,
//! as tensors of p, so the loss reaches the pose through the origin, the direction and the
//! differentiable intersection. Each view's p is its own parameter: a step's backward only
//! reaches the sampled view, and Adam leaves the others untouched (IDR's SparseAdam).
//!
//! Also here: where refinement starts (poses perturbed for experiments, the reference poses
//! that pose errors are measured against) and loading the refinement from a checkpoint.

use std::path::{Path, PathBuf};

use burn::module::{Module, Param};
use burn::optim::ModuleOptimizer;
use burn::tensor::{Device, Tensor, TensorData};
use glam::{DMat3, DVec3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::sampling::PixelBatch;
use super::step::RayTensors;
use crate::camera::{rotation_increment, Pose};
use crate::data::{load_scene, matching_poses, LoadOptions, Scene};
use crate::error::{Error, Result};
use crate::field::tensor::tensor_from;
use crate::run::checkpoint;

/// The pose corrections of all views, and the poses they correct.
#[derive(Module, Debug)]
pub struct CameraRefinement {
    /// One (ω, Δc) per view.
    corrections: Vec<Param<Tensor<1>>>,
    #[module(skip)]
    initial: Vec<Pose>,
}

/// Q(ω) of [`rotation_increment`] as a 3 × 3 tensor (row i = row i of the matrix).
fn rotation_tensor(omega: Tensor<1>) -> Tensor<2> {
    let half = omega.mul_scalar(0.5);
    let part = |k: usize| half.clone().narrow(0, k, 1);
    let (x, y, z) = (part(0), part(1), part(2));
    let sq = |a: &Tensor<1>| a.clone().mul(a.clone());
    let prod = |a: &Tensor<1>, b: &Tensor<1>| a.clone().mul(b.clone());
    let (xx, yy, zz) = (sq(&x), sq(&y), sq(&z));
    let (xy, xz, yz) = (prod(&x, &y), prod(&x, &z), prod(&y, &z));
    let n2 = xx.clone().add(yy.clone()).add(zz.clone()).add_scalar(1.0);
    let diagonal = |plus: &Tensor<1>, minus1: &Tensor<1>, minus2: &Tensor<1>| {
        plus.clone()
            .sub(minus1.clone())
            .sub(minus2.clone())
            .add_scalar(1.0)
    };
    let twice = |a: Tensor<1>| a.mul_scalar(2.0);
    let entries = vec![
        diagonal(&xx, &yy, &zz),
        twice(xy.clone().sub(z.clone())),
        twice(xz.clone().add(y.clone())),
        twice(xy.add(z)),
        diagonal(&yy, &xx, &zz),
        twice(yz.clone().sub(x.clone())),
        twice(xz.sub(y)),
        twice(yz.add(x)),
        diagonal(&zz, &xx, &yy),
    ];
    Tensor::cat(entries, 0).div(n2).reshape([3, 3])
}

/// A 3 × 3 matrix as a row-major tensor.
fn matrix_tensor(m: &DMat3, device: &Device) -> Tensor<2> {
    tensor_from(m.transpose().to_cols_array().to_vec(), 3, device)
}

impl CameraRefinement {
    /// Zero corrections: the refined poses start at `initial`.
    pub fn new(initial: Vec<Pose>, device: &Device) -> Self {
        let zeros = vec![[0.0; 6]; initial.len()];
        Self::with_corrections(initial, &zeros, device)
    }

    /// Given corrections (ω, Δc) per view.
    pub fn with_corrections(initial: Vec<Pose>, corrections: &[[f64; 6]], device: &Device) -> Self {
        assert_eq!(initial.len(), corrections.len());
        CameraRefinement {
            corrections: corrections
                .iter()
                .map(|p| {
                    Param::from_tensor(Tensor::<1>::from_data(
                        TensorData::new(p.to_vec(), [6]),
                        device,
                    ))
                })
                .collect(),
            initial,
        }
    }

    /// Number of views.
    pub fn len(&self) -> usize {
        self.initial.len()
    }

    pub fn is_empty(&self) -> bool {
        self.initial.is_empty()
    }

    /// The poses the corrections start from.
    pub fn initial(&self) -> &[Pose] {
        &self.initial
    }

    /// The correction (ω, Δc) of view `view`.
    pub fn correction(&self, view: usize) -> [f64; 6] {
        let v: Vec<f64> = self.corrections[view]
            .val()
            .into_data()
            .convert::<f64>()
            .try_to_vec::<f64>()
            .expect("f64 values");
        std::array::from_fn(|k| v[k])
    }

    /// The gradient of view `view`'s correction in `grads` (None if the loss did not reach it).
    pub fn gradient(&self, view: usize, grads: &burn::tensor::Gradients) -> Option<[f64; 6]> {
        let g = self.corrections[view].val().grad(grads)?;
        let v: Vec<f64> = g.into_data().convert::<f64>().try_to_vec::<f64>().ok()?;
        Some(std::array::from_fn(|k| v[k]))
    }

    /// `camera of view N` if view `view`'s correction holds a NaN or Inf.
    pub fn non_finite_view(&self, view: usize) -> Option<String> {
        (!self.correction(view).iter().all(|x| x.is_finite()))
            .then(|| format!("camera of view {view}"))
    }

    /// The refined pose of every view.
    pub fn poses(&self) -> Vec<Pose> {
        (0..self.len()).map(|v| self.pose(v)).collect()
    }

    /// The refined pose of `view`.
    pub fn pose(&self, view: usize) -> Pose {
        corrected_pose(&self.initial[view], &self.correction(view))
    }

    /// The rays of `batch` — sampled with view `view`'s refined pose — as tensors of its
    /// correction: origins c₀ + Δc, directions Q(ω) R₀ d with d = Rᵀv the camera-frame
    /// directions (R the refined rotation the batch was sampled with).
    pub fn ray_tensors(&self, view: usize, batch: &PixelBatch, device: &Device) -> RayTensors {
        let n = batch.dirs.len();
        let rotation = self.pose(view).rotation;
        let local: Vec<f64> = batch
            .dirs
            .iter()
            .flat_map(|&v| (rotation.transpose() * v).to_array())
            .collect();
        let p = self.corrections[view].val();
        let omega = p.clone().narrow(0, 0, 3);
        let shift = p.narrow(0, 3, 3);
        let initial = &self.initial[view];
        let r = rotation_tensor(omega).matmul(matrix_tensor(&initial.rotation, device));
        let centre = Tensor::<1>::from_data(
            TensorData::new(initial.centre.to_array().to_vec(), [3]),
            device,
        )
        .add(shift);
        RayTensors {
            origins: centre.unsqueeze_dim::<2>(0).repeat_dim(0, n),
            dirs: tensor_from(local, 3, device).matmul(r.transpose()),
            pose_dependent: true,
        }
    }
}

/// R = Q(ω) R₀, c = c₀ + Δc for p = (ω, Δc).
pub fn corrected_pose(initial: &Pose, p: &[f64; 6]) -> Pose {
    Pose {
        rotation: rotation_increment(DVec3::new(p[0], p[1], p[2])) * initial.rotation,
        centre: initial.centre + DVec3::new(p[3], p[4], p[5]),
    }
}

/// `poses`, each rotated by exactly `rotation_deg` degrees about a random axis (through its
/// centre) and its centre moved by exactly `shift` (normalised units) in a random direction;
/// seeded. For camera-refinement experiments (`--camera-noise`).
pub fn perturbed_poses(poses: &[Pose], rotation_deg: f64, shift: f64, seed: u64) -> Vec<Pose> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut unit = || loop {
        let v = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let l = v.length();
        if l > 1e-3 && l <= 1.0 {
            return v / l;
        }
    };
    poses
        .iter()
        .map(|pose| pose.perturbed(unit() * rotation_deg.to_radians(), unit() * shift))
        .collect()
}

/// Every view of `scene` perturbed as by [`perturbed_poses`] (`--camera-noise`).
pub fn perturb_views(scene: &mut Scene, rotation_deg: f64, shift: f64, seed: u64) {
    let poses: Vec<Pose> = scene.views.iter().map(|v| v.camera.pose).collect();
    let noisy = perturbed_poses(&poses, rotation_deg, shift, seed);
    for (view, pose) in scene.views.iter_mut().zip(noisy) {
        view.camera.pose = pose;
    }
}

/// The poses of camera file `reference` (`None`: the layout's default) for the views of `scene`
/// (read with `load` from another camera file, e.g. `--init-cameras cameras_linear_init.npz`),
/// matched by name: what refined cameras are measured against.
pub fn reference_poses(
    scene: &Scene,
    load: &LoadOptions,
    reference: Option<PathBuf>,
) -> Result<Vec<Pose>> {
    let options = LoadOptions {
        cameras: reference,
        ..load.clone()
    };
    matching_poses(scene, &load_scene(&scene.root, &options)?)
}

/// The camera refinement of a checkpoint folder and its optimiser (`None` for fixed cameras),
/// the optimiser state loaded into `optimizer`; non-finite pose corrections are refused.
pub fn load_cameras(
    dir: &Path,
    optimizer: ModuleOptimizer,
    device: &Device,
) -> Result<Option<(CameraRefinement, ModuleOptimizer)>> {
    let loaded = checkpoint::load_cameras(
        dir,
        |initial| CameraRefinement::new(initial, device),
        optimizer,
    )?;
    // Training never writes a non-finite pose: one in the file means the file is corrupted.
    if let Some(view) = loaded
        .as_ref()
        .and_then(|(r, _)| (0..r.len()).find_map(|v| r.non_finite_view(v)))
    {
        return Err(Error::data(
            dir.join("cameras.bpk"),
            format!("the {view} is NaN or infinite (the file is corrupted)"),
        ));
    }
    Ok(loaded)
}
