//! One training step's forward pass (IDR's `IDRNetwork.forward` in training, with its loss; the
//! volume renderer's is [`super::volume_step`]):
//! 1. loss points of the sampled rays by gradient-free tracing ([`ray_points`]);
//! 2. f(x; θ) at the surface points S (hit ∩ GT mask);
//! 3. the differentiable surface points x̂ (implicit intersection) on S;
//! 4. f and ∇ₓf ([`crate::field::sdf::SdfNetwork::forward_with_gradient`]) at x̂, at uniform
//!    samples of [−r, r]³ and at the other rays' points — the normals n fed to the appearance
//!    network, the Eikonal points, and f at the mask-loss points; with
//!    `sdf.hashgrid.numerical_eikonal` the Eikonal points leave this pass for central
//!    differences of f ([`crate::field::sdf::SdfNetwork::central_differences`]) and the mask
//!    points get f from step 2's pass;
//! 5. rgb = M(x̂, n, z, −v) and the loss terms of [`super::loss`]; with `loss.curvature_weight`
//!    the curvature term's Δf at the surface points x₀ of S (detached) by the same central
//!    differences (one pass gives both with the numerical Eikonal ∇ₓf).
//!
//! Steps 2–5 and the backward pass run in `train.parallel_parts` data-parallel parts, each on
//! a share of the rays and of the uniform Eikonal points ([`super::parallel`]); every term is
//! normalised by the whole batch's counts ([`LossTotals`]), so the parts add up to the batch.
//!
//! As in IDR, the Eikonal points are constants: the uniform samples and every ray's traced
//! point x₀ detached (for the surface rays a copy of x̂'s value without its θ- and pose-
//! dependence: at x̂ itself the term would also carry (‖∇f‖ − 1)-weighted gradient through
//! x̂(θ, τ), and reach the poses). Deviation from IDR, for one network pass fewer: the mask
//! loss takes f at the other rays' points from the pass of step 4 (the same points; IDR
//! evaluates them twice), except when the rays depend on refined poses — then they get a pass
//! of their own, so that the Eikonal points stay constants.

use burn::tensor::{Device, Tensor};
use glam::DVec3;
use rand::rngs::StdRng;
use rand::Rng;
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::cameras::CameraRefinement;
use super::loss::{curvature_loss, eikonal_loss, mask_loss, rgb_loss, LossTerm};
use super::parallel::{parts_gradients, shares, PartsGradients};
use super::sampling::PixelBatch;
use super::volume_step::volume_step_gradients;
use crate::config::{RendererKind, RunConfig};
use crate::data::Scene;
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
use crate::field::sdf::SdfOutput;
use crate::field::tensor::{point_values, rows_of, tensor_from};
use crate::trace::intersection::differentiable_points;
use crate::trace::occupancy::OccupancyGrid;
use crate::trace::ray_points::{ray_points, RayPoint};

/// Which loss terms and renderer this run uses (the config's switches, with the mask loss off
/// for scenes without masks and for the volume renderer).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossSwitches {
    pub rgb: bool,
    pub mask: bool,
    pub eikonal: bool,
    /// SparseNeuS's sparseness term: `loss.sparseness_weight` > 0, volume rendering, and
    /// uniform points to take it over (`loss.eikonal_uniform_fraction` > 0).
    pub sparseness: bool,
    /// Neuralangelo's curvature term: `loss.curvature_weight` > 0 (a hash grid, validated).
    pub curvature: bool,
    /// `Surface` or `Volume` (never `Auto`: resolved for the scene).
    pub renderer: RendererKind,
}

/// The loss terms a scene supports and the renderer that trains it (`renderer.kind`, `auto`
/// resolved by whether the scene has masks); the volume renderer uses no mask loss.
pub fn loss_switches(config: &RunConfig, scene: &Scene) -> LossSwitches {
    let renderer = renderer_for(config, scene).0;
    LossSwitches {
        rgb: config.loss.rgb,
        mask: config.loss.mask && scene.has_masks() && renderer == RendererKind::Surface,
        eikonal: config.loss.eikonal,
        sparseness: config.loss.sparseness_weight > 0.0
            && config.loss.eikonal_uniform_fraction > 0.0
            && renderer == RendererKind::Volume,
        curvature: config.loss.curvature_weight > 0.0,
        renderer,
    }
}

/// The renderer `scene` is trained with and why ([`RendererKind::resolve`]).
pub fn renderer_for(config: &RunConfig, scene: &Scene) -> (RendererKind, String) {
    config.renderer.kind.resolve(scene.has_masks(), &scene.root)
}

impl LossSwitches {
    /// Rays per step: `train.pixels_per_step` for surface rendering, `volume.rays` for volume
    /// rendering.
    pub fn rays_per_step(&self, config: &RunConfig) -> usize {
        match self.renderer {
            RendererKind::Volume => config.volume.rays,
            _ => config.train.pixels_per_step,
        }
    }

    /// Whether `term` is on.
    pub fn uses(&self, term: LossTerm) -> bool {
        match term {
            LossTerm::Rgb => self.rgb,
            LossTerm::Mask => self.mask,
            LossTerm::Eikonal => self.eikonal,
            LossTerm::Sparseness => self.sparseness,
            LossTerm::Curvature => self.curvature,
        }
    }
}

/// The loss of (a part of) one step: the weighted total (for backward) and each term.
pub struct StepLoss {
    pub total: Tensor<1>,
    /// Each term present, unweighted.
    pub terms: Vec<(LossTerm, Tensor<1>)>,
    /// Rays in S (hit by the network and inside the GT mask).
    pub surface_rays: usize,
}

/// The counts of the whole batch that every part's terms are divided by: N, the sampled pixels
/// (L_rgb, L_mask), the Eikonal points, the uniform points of [−r, r]³ among them (L_sp), and
/// the curvature term's points (the surface points S with surface rendering, the Eikonal
/// points with volume rendering).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LossTotals {
    pub pixels: usize,
    pub eikonal_points: usize,
    pub uniform_points: usize,
    pub curvature_points: usize,
}

impl LossTotals {
    /// The counts of a surface-rendered `batch` with its traced `points` and `uniform` points.
    pub fn of_surface_batch(batch: &PixelBatch, points: &[RayPoint], uniform: usize) -> Self {
        let n = batch.origins.len();
        LossTotals {
            pixels: n,
            eikonal_points: n + uniform,
            uniform_points: uniform,
            curvature_points: (0..n).filter(|&i| in_surface_set(batch, points, i)).count(),
        }
    }
}

/// One step's loss values and gradients, and what its gradient-free tracing did.
pub struct StepGradients {
    pub gradients: PartsGradients,
    /// Wall-clock seconds of the gradient-free tracing (step 1).
    pub trace_seconds: f64,
    /// Points the tracing evaluated f at.
    pub trace_points: usize,
    /// Those where f shows a drift beyond the occupancy grid's margin since its build
    /// ([`OccupancyGrid::drifted`]; 0 without a grid).
    pub drifted_points: usize,
}

/// The refined cameras of a step: the pose corrections and the view the batch was drawn from.
#[derive(Clone, Copy)]
pub struct StepCameras<'a> {
    pub refinement: &'a CameraRefinement,
    pub view: usize,
}

/// The rays of `batch` as tensors: with refined cameras, functions of the pose corrections of
/// the view the batch was drawn with; else constants.
pub fn ray_tensors(
    cameras: Option<(&CameraRefinement, usize)>,
    batch: &PixelBatch,
    device: &Device,
) -> RayTensors {
    match cameras {
        Some((refinement, view)) => refinement.ray_tensors(view, batch, device),
        None => RayTensors::constant(batch, device),
    }
}

/// The rays of a batch as tensors (N × 3 each): constants, or functions of the pose
/// corrections when cameras are refined ([`super::cameras`]).
pub struct RayTensors {
    pub origins: Tensor<2>,
    pub dirs: Tensor<2>,
    /// Whether they are functions of the pose corrections (not constants).
    pub pose_dependent: bool,
}

impl RayTensors {
    /// The batch's rays as constants.
    pub fn constant(batch: &PixelBatch, device: &Device) -> Self {
        RayTensors {
            origins: tensor_from(point_values(&batch.origins), 3, device),
            dirs: tensor_from(point_values(&batch.dirs), 3, device),
            pose_dependent: false,
        }
    }

    /// Rays `rows` with their traced depths.
    fn rows(&self, rows: &[usize], points: &[RayPoint], device: &Device) -> RayRows {
        RayRows {
            c: rows_of(&self.origins, rows, device),
            v: rows_of(&self.dirs, rows, device),
            t: tensor_from(rows.iter().map(|&i| points[i].t).collect(), 1, device),
        }
    }
}

/// Some rays of a batch: origins c, directions v and the traced depths t (constants, as IDR's
/// traced points).
struct RayRows {
    c: Tensor<2>,
    v: Tensor<2>,
    t: Tensor<2>,
}

impl RayRows {
    /// x = c + t v.
    fn points(&self) -> Tensor<2> {
        self.c.clone().add(self.v.clone().mul(self.t.clone()))
    }
}

/// Where a step's loss stands in the schedules: the mask loss's α and NeuS's cos-anneal ratio.
#[derive(Clone, Copy, Debug)]
pub struct StepSchedule {
    pub alpha: f64,
    pub cos_anneal_ratio: f64,
}

/// The forward pass, loss and gradients of one step on `batch` (drawn from view
/// `cameras.view` when cameras are refined), by the renderer `switches` names; the surface
/// renderer traces with the `occupancy` grid if there is one.
#[allow(clippy::too_many_arguments)]
pub fn step_gradients(
    model: &IdrModel,
    batch: &PixelBatch,
    cameras: Option<StepCameras>,
    occupancy: Option<&OccupancyGrid>,
    config: &RunConfig,
    switches: LossSwitches,
    schedule: StepSchedule,
    rng: &mut StdRng,
    device: &Device,
) -> StepGradients {
    match switches.renderer {
        RendererKind::Volume => volume_step_gradients(
            model,
            batch,
            cameras,
            config,
            switches,
            schedule.cos_anneal_ratio,
            rng,
            device,
        ),
        _ => surface_step_gradients(
            model,
            batch,
            cameras,
            occupancy,
            config,
            switches,
            schedule.alpha,
            rng,
            device,
        ),
    }
}

/// Steps 1–5 of the module doc and the backward pass, in `train.parallel_parts` parts.
#[allow(clippy::too_many_arguments)]
fn surface_step_gradients(
    model: &IdrModel,
    batch: &PixelBatch,
    cameras: Option<StepCameras>,
    occupancy: Option<&OccupancyGrid>,
    config: &RunConfig,
    switches: LossSwitches,
    alpha: f64,
    rng: &mut StdRng,
    device: &Device,
) -> StepGradients {
    let n = batch.origins.len();
    let uniform = uniform_points(n, config, switches, rng);
    let shares = shares(n, uniform.len() / 3, config.train.parallel_parts);
    let trace_start = std::time::Instant::now();
    let counted = CountedSdf::new(model, occupancy);
    // Each ray is traced on its own, so the parts' rays are traced side by side (the tracing's
    // bookkeeping between its parallel evaluations would otherwise keep one core busy alone):
    // the same points as one call.
    let points: Vec<RayPoint> = shares
        .par_iter()
        .flat_map_iter(|share| {
            let rays = share.rays.clone();
            ray_points(
                &|p| counted.sdf(p),
                &batch.origins[rays.clone()],
                &batch.dirs[rays.clone()],
                &batch.mask[rays],
                &config.ray_tracer,
                occupancy,
            )
        })
        .collect();
    let trace_seconds = trace_start.elapsed().as_secs_f64();
    let totals = LossTotals::of_surface_batch(batch, &points, uniform.len() / 3);
    let inference = &counted.inference;
    let view = cameras.map(|c| c.view);
    let gradients = parts_gradients(
        model,
        cameras.map(|c| c.refinement),
        shares.len(),
        |k, model, cameras| {
            let share = &shares[k];
            let part = batch.rows(share.rays.clone());
            loss_at_points(
                model,
                inference,
                &part,
                ray_tensors(cameras.zip(view), &part, device),
                &points[share.rays.clone()],
                share.coordinates(&uniform),
                totals,
                config,
                switches,
                alpha,
                device,
            )
        },
    );
    StepGradients {
        gradients,
        trace_seconds,
        trace_points: counted.evaluations(),
        drifted_points: counted.drifted(),
    }
}

/// The uniform points of a batch of `n` rays, 3 coordinates each:
/// `loss.eikonal_uniform_fraction` · n samples of [−r, r]³ (none without the Eikonal term, the
/// sparseness term and the volume renderer's curvature term: the surface renderer's takes S).
pub fn uniform_points(
    n: usize,
    config: &RunConfig,
    switches: LossSwitches,
    rng: &mut StdRng,
) -> Vec<f32> {
    let volume_curvature = switches.curvature && switches.renderer == RendererKind::Volume;
    let count = if switches.eikonal || switches.sparseness || volume_curvature {
        ((n as f64) * config.loss.eikonal_uniform_fraction).round() as usize
    } else {
        0
    };
    let r = config.ray_tracer.bounding_sphere as f32;
    (0..3 * count).map(|_| rng.random_range(-r..r)).collect()
}

/// The f32 copy of a model's SDF network (gradient-free tracing and sampling) with a count of
/// the points it was evaluated at and, against an occupancy grid, of those where f has moved
/// beyond the grid's margin since its build.
pub(super) struct CountedSdf<'a> {
    pub inference: SdfInference,
    count: AtomicUsize,
    drifted: AtomicUsize,
    occupancy: Option<&'a OccupancyGrid>,
}

impl<'a> CountedSdf<'a> {
    pub fn new(model: &IdrModel, occupancy: Option<&'a OccupancyGrid>) -> Self {
        CountedSdf {
            inference: SdfInference::from_network(&model.sdf),
            count: AtomicUsize::new(0),
            drifted: AtomicUsize::new(0),
            occupancy,
        }
    }

    /// The points f was evaluated at so far.
    pub fn evaluations(&self) -> usize {
        self.count.load(Ordering::Relaxed)
    }

    /// Those of them where f has moved beyond the occupancy grid's margin.
    pub fn drifted(&self) -> usize {
        self.drifted.load(Ordering::Relaxed)
    }

    /// f at `points`, counted.
    pub fn sdf(&self, points: &[DVec3]) -> Vec<f64> {
        self.count.fetch_add(points.len(), Ordering::Relaxed);
        let f = self.inference.sdf(points);
        if let Some(grid) = self.occupancy {
            let drifted = points
                .iter()
                .zip(&f)
                .filter(|(x, v)| grid.drifted(**x, **v));
            self.drifted.fetch_add(drifted.count(), Ordering::Relaxed);
        }
        f
    }
}

/// Whether ray i of `batch` is in S: its traced point hits the surface and its pixel is in the
/// mask (IDR's network_object_mask ∧ object_mask).
fn in_surface_set(batch: &PixelBatch, points: &[RayPoint], i: usize) -> bool {
    points[i].hit && batch.mask[i]
}

/// The sampled rays split by their traced points: S (hit by the network and inside the GT mask)
/// and the rest (the mask loss's rays), with x₀ = c + t₀ v of each.
struct RaySplit {
    surface: Vec<usize>,
    rest: Vec<usize>,
    x_surface: Vec<DVec3>,
    x_rest: Vec<DVec3>,
}

impl RaySplit {
    fn new(batch: &PixelBatch, points: &[RayPoint]) -> Self {
        let (surface, rest): (Vec<usize>, Vec<usize>) =
            (0..batch.origins.len()).partition(|&i| in_surface_set(batch, points, i));
        let point = |i: &usize| batch.origins[*i] + points[*i].t * batch.dirs[*i];
        RaySplit {
            x_surface: surface.iter().map(point).collect(),
            x_rest: rest.iter().map(point).collect(),
            surface,
            rest,
        }
    }
}

/// Steps 2–5 of the module doc for traced `points` (one per ray of `batch`) and the uniform
/// Eikonal points `uniform` (3 coordinates each), the terms divided by `totals` (the whole
/// batch's counts when `batch` is a part of it); `inference` is the f32 copy of `model.sdf`
/// that gives ∇ₓf at the traced surface points.
#[allow(clippy::too_many_arguments)]
pub fn loss_at_points(
    model: &IdrModel,
    inference: &SdfInference,
    batch: &PixelBatch,
    rays: RayTensors,
    points: &[RayPoint],
    uniform: &[f32],
    totals: LossTotals,
    config: &RunConfig,
    switches: LossSwitches,
    alpha: f64,
    device: &Device,
) -> StepLoss {
    let n = totals.pixels;
    let split = RaySplit::new(batch, points);
    let (m, k) = (split.surface.len(), split.rest.len());
    // f(x; θ) at S, and at the mask-loss points unless the ∇ₓf pass below gives it: it
    // evaluates the same points when the Eikonal term takes its analytic ∇ₓf there, and they
    // are constants unless the rays depend on the poses (IDR's Eikonal points carry no pose
    // gradient).
    let use_mask = switches.mask && k > 0;
    // The Eikonal rows join the ∇ₓf pass unless ∇ₓf is numerical for them.
    let differences = central_differences_use(model, config, switches);
    let eikonal_rows = switches.eikonal && !differences.is_some_and(|d| d.eikonal);
    let mask_from_gradient_pass = eikonal_rows && !rays.pose_dependent;
    // x̂ (and its normals in the ∇ₓf pass) only for the rgb term.
    let with_normals = switches.rgb && m > 0;
    let surface_rays = with_normals.then(|| rays.rows(&split.surface, points, device));
    let mut sdf_points: Vec<Tensor<2>> = surface_rays.iter().map(RayRows::points).collect();
    if use_mask && !mask_from_gradient_pass {
        sdf_points.push(rays.rows(&split.rest, points, device).points());
    }
    let sdf_all =
        (!sdf_points.is_empty()).then(|| model.sdf.forward(Tensor::cat(sdf_points, 0)).sdf);
    let x_hat = surface_rays.as_ref().map(|surface_rays| {
        surface_points(
            inference,
            &split,
            surface_rays,
            sdf_all.clone().expect("points").narrow(0, 0, m),
            config,
            device,
        )
    });
    let normal_rows = if with_normals { m } else { 0 };
    let out = gradient_pass(model, x_hat.clone(), uniform, &split, eikonal_rows, device);
    let mut terms = Vec::new();
    if let Some(differences) = differences {
        // All the Eikonal points for its numerical ∇ₓf, or only S for the curvature term; S
        // comes first either way.
        let points = if differences.eikonal {
            eikonal_points(uniform, &split, device)
        } else {
            (m > 0)
                .then(|| tensor_from(point_values(&split.x_surface), 3, device))
                .into_iter()
                .collect()
        };
        if !points.is_empty() {
            terms.extend(differences.terms(model, Tensor::cat(points, 0), m, totals));
        }
    }
    if use_mask {
        // The other rays' points are the last k rows of either pass.
        let f = if mask_from_gradient_pass {
            out.as_ref().expect("rest points").sdf.clone()
        } else {
            sdf_all.expect("points")
        };
        let rows = f.dims()[0];
        let f_rest = f.narrow(0, rows - k, k);
        let gt: Vec<f32> = split
            .rest
            .iter()
            .map(|&i| f32::from(u8::from(batch.mask[i])))
            .collect();
        let weights = batch_weights(batch, &split.rest, device);
        terms.push((
            LossTerm::Mask,
            mask_loss(f_rest, tensor_from(gt, 1, device), weights, alpha, n),
        ));
    }
    if let Some(out) = out {
        let gradient = out.gradient.expect("∇f");
        if eikonal_rows {
            let rows = gradient.dims()[0];
            let at_constants = gradient.clone().narrow(0, normal_rows, rows - normal_rows);
            terms.push((
                LossTerm::Eikonal,
                eikonal_loss(at_constants, totals.eikonal_points),
            ));
        }
        if let (Some(x_hat), Some(surface_rays)) = (x_hat, surface_rays) {
            // rgb = M(x̂, n, z, −v) on S: the first m rows of the ∇ₓf pass.
            let normals = gradient.narrow(0, 0, m);
            let feature = out.feature.narrow(0, 0, m);
            let view = surface_rays.v.neg();
            let rgb = model.appearance.forward(x_hat, normals, feature, view);
            let gt: Vec<f32> = split.surface.iter().flat_map(|&i| batch.rgb[i]).collect();
            let gt = tensor_from(gt, 3, device);
            let weights = batch_weights(batch, &split.surface, device);
            terms.push((LossTerm::Rgb, rgb_loss(rgb, gt, weights, n)));
        }
    }
    StepLoss {
        total: weighted_total(&terms, config, device),
        terms,
        surface_rays: m,
    }
}

/// The importance weights of the batch's pixels `rows` (K × 1), None when they are all 1.
pub(super) fn batch_weights(
    batch: &PixelBatch,
    rows: &[usize],
    device: &Device,
) -> Option<Tensor<2>> {
    let w: Vec<f32> = rows.iter().map(|&i| batch.weights[i]).collect();
    w.iter()
        .any(|&v| v != 1.0)
        .then(|| tensor_from(w, 1, device))
}

/// The differentiable surface points x̂ on S (step 3) of the rays `surface_rays`, from f(x₀; θ)
/// at S (`sdf_surface`) and ∇f(x₀) of the f32 copy.
fn surface_points(
    inference: &SdfInference,
    split: &RaySplit,
    surface_rays: &RayRows,
    sdf_surface: Tensor<2>,
    config: &RunConfig,
    device: &Device,
) -> Tensor<2> {
    let grad0 = inference.evaluate(&split.x_surface, false, true).gradient;
    differentiable_points(
        sdf_surface,
        tensor_from(grad0.into_iter().flatten().collect(), 3, device),
        surface_rays.c.clone(),
        surface_rays.v.clone(),
        surface_rays.t.clone(),
        config.ray_tracer.grazing_guard,
    )
}

/// The terms a step takes from central differences of f
/// ([`crate::field::sdf::SdfNetwork::central_differences`]) at the hash grid's finest active
/// cell ε: at its Eikonal points, or for the surface renderer's curvature term alone at S.
#[derive(Clone, Copy, Debug)]
pub(super) struct CentralDifferencesUse {
    eps: f64,
    /// The Eikonal term's ∇ₓf (`sdf.hashgrid.numerical_eikonal`; else it is analytic).
    pub eikonal: bool,
    /// The curvature term's ε/ε₀ (`loss.curvature_weight` > 0).
    curvature_scale: Option<f64>,
}

/// What central differences give this step; `None` when no term takes them (the analytic
/// Eikonal ∇ₓf and no curvature term, or no hash grid).
pub(super) fn central_differences_use(
    model: &IdrModel,
    config: &RunConfig,
    switches: LossSwitches,
) -> Option<CentralDifferencesUse> {
    let grid = model.sdf.hashgrid()?;
    let eps = grid.finest_active_cell();
    let coarsest = grid.coarsest_cell();
    let eikonal = switches.eikonal && config.sdf.hashgrid.numerical_eikonal;
    let curvature_scale = switches.curvature.then_some(eps / coarsest);
    (eikonal || curvature_scale.is_some()).then_some(CentralDifferencesUse {
        eps,
        eikonal,
        curvature_scale,
    })
}

impl CentralDifferencesUse {
    /// The numerical Eikonal term at `points` (P × 3: the part's Eikonal points when it is
    /// on) and the curvature term at their first `curvature_rows`, divided by the batch's
    /// `totals`.
    pub(super) fn terms(
        &self,
        model: &IdrModel,
        points: Tensor<2>,
        curvature_rows: usize,
        totals: LossTotals,
    ) -> Vec<(LossTerm, Tensor<1>)> {
        let rows = if self.curvature_scale.is_some() {
            curvature_rows
        } else {
            0
        };
        let d = model.sdf.central_differences(points, self.eps, rows);
        let mut terms = Vec::new();
        if self.eikonal {
            terms.push((
                LossTerm::Eikonal,
                eikonal_loss(d.gradient, totals.eikonal_points),
            ));
        }
        if let (Some(scale), Some(laplacian)) = (self.curvature_scale, d.laplacian) {
            terms.push((
                LossTerm::Curvature,
                curvature_loss(laplacian, scale, totals.curvature_points),
            ));
        }
        terms
    }
}

/// The Eikonal term's constant points: the surface rays' x₀ (x̂'s value, detached), the
/// `uniform` samples of [−r, r]³, the other rays' points (the non-empty parts, in that order).
fn eikonal_points(uniform: &[f32], split: &RaySplit, device: &Device) -> Vec<Tensor<2>> {
    let mut parts = Vec::new();
    if !split.surface.is_empty() {
        parts.push(tensor_from(point_values(&split.x_surface), 3, device));
    }
    if !uniform.is_empty() {
        parts.push(tensor_from(uniform.to_vec(), 3, device));
    }
    if !split.rest.is_empty() {
        parts.push(tensor_from(point_values(&split.x_rest), 3, device));
    }
    parts
}

/// f and ∇ₓf (step 4) at [x̂, and with `eikonal_rows` the Eikonal term's constant points
/// ([`eikonal_points`])]; `None` when there is no point.
fn gradient_pass(
    model: &IdrModel,
    x_hat: Option<Tensor<2>>,
    uniform: &[f32],
    split: &RaySplit,
    eikonal_rows: bool,
    device: &Device,
) -> Option<SdfOutput> {
    // x̂ is tracked (through θ), the Eikonal points are constants: two parts, so that only
    // x̂'s rows carry the encoding's derivatives by x.
    let mut parts: Vec<Tensor<2>> = x_hat.into_iter().collect();
    let constants = if eikonal_rows {
        eikonal_points(uniform, split, device)
    } else {
        Vec::new()
    };
    if !constants.is_empty() {
        parts.push(Tensor::cat(constants, 0));
    }
    let rows: usize = parts.iter().map(|p| p.dims()[0]).sum();
    (rows > 0).then(|| model.sdf.forward_with_gradient_of_parts(parts))
}

/// L = Σ w_term · L_term over the terms present (zero without any).
pub(super) fn weighted_total(
    terms: &[(LossTerm, Tensor<1>)],
    config: &RunConfig,
    device: &Device,
) -> Tensor<1> {
    terms
        .iter()
        .map(|(term, t)| t.clone().mul_scalar(term.weight(&config.loss)))
        .reduce(|a, b| a.add(b))
        .unwrap_or_else(|| Tensor::<1>::zeros([1], device))
}
