//! Typed run configurations: every constant of the model, the ray tracer, the losses and the
//! training schedule, read from TOML (`configs/*.toml`) with unknown keys refused and values
//! validated, so a typo or an impossible setting stops the run before it starts.
//!
//! The defaults are IDR's released settings (`dtu_fixed_cameras.conf`): SDF network 8 × 512
//! with a skip at layer 4, softplus β = 100, 6 encoding octaves, geometric initialisation to a
//! sphere of radius 0.6; rendering network 4 × 512, mode `idr`, 4 view octaves; 256-d feature;
//! 2048 pixels per step; Adam 1e-4 halved at 50% and 75% of training; α = 50 doubled five times
//! (→ 1600) at 1/8 … 5/8 of training; loss = rgb + 100 mask + 0.1 eikonal. The `[init]`
//! section (IDR has none: it always starts from the sphere) sets the visual hull and the
//! pre-fit of `idr train --init`.

use std::path::Path;

use burn::optim::AdamConfig;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// What the appearance network sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AppearanceMode {
    /// x, view direction, normal, feature (IDR's surface light field).
    Idr,
    /// x, normal, feature.
    NoViewDir,
    /// x, view direction, feature.
    NoNormal,
}

/// Output non-linearity of the appearance network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ColorOutput {
    /// tanh, mapped to [0, 1] as (tanh + 1)/2 (IDR works in [−1, 1]).
    Tanh,
    Sigmoid,
}

/// What the SDF network's first layer sees of x.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SdfEncoding {
    /// IDR's Fourier features γ(x) (`multires` octaves).
    Fourier,
    /// [x, multiresolution hash-grid features] (Instant-NGP; `[sdf.hashgrid]`).
    Hashgrid,
}

/// Adam's β₁ and β₂ (IDR's, PyTorch's defaults) for every parameter.
pub const ADAM_BETA_1: f64 = 0.9;
pub const ADAM_BETA_2: f64 = 0.999;

/// The multiresolution hash grid (Müller et al. 2022): L levels of resolution
/// N_l = ⌊N_min · b^l⌋, b = exp((ln N_max − ln N_min)/(L − 1)), each a table of
/// min(T, (N_l + 1)³) entries × F features over [−r, r]³,
/// with the levels switched on coarse to fine during training (Neuralangelo).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HashGridConfig {
    /// L.
    pub levels: usize,
    /// F, features per entry.
    pub features: usize,
    /// log₂ T: entries per level table at most (coarse levels that fit are indexed densely).
    pub log2_table_size: u32,
    /// N_min, cells per axis of the coarsest level.
    pub base_resolution: usize,
    /// N_max, cells per axis of the finest level (lowered, with one line saying so, to what
    /// the images resolve: a finest cell no smaller than a pixel's footprint).
    pub max_resolution: usize,
    /// Levels active at step 0; one more every `level_steps` steps (0: all from the start).
    pub start_levels: usize,
    pub level_steps: usize,
    /// The table's learning rate as a multiple of `train.learning_rate` (instant-ngp trains
    /// the table with 1e-2, 10–100× an MLP's usual rate).
    pub learning_rate_factor: f64,
    /// Adam's ε for the table (instant-ngp: 1e-15; most entries see a gradient rarely, and a
    /// large ε would shrink their steps).
    pub adam_epsilon: f64,
    /// Adam for the table leaves the entries no sample touched this step as they are, moments
    /// included, each entry debiased by its own step count (tiny-cuda-nn's Adam for encoding
    /// parameters, [`crate::train::sparse_adam`]); false: burn's dense Adam, which keeps
    /// moving an entry for tens of steps after one touch.
    pub sparse_adam: bool,
    /// Initial entries ~ U(−a, a) (instant-ngp: 1e-4).
    pub init_range: f64,
    /// The Eikonal term's ∇ₓf by central differences with a step ε of the finest active
    /// level's cell, 2r/N_{a−1} (Neuralangelo, Li et al. 2023, eq. 8), so that its gradient
    /// reaches the entries of the neighbouring cells; false: the analytic trilinear ∇ₓf, which
    /// reaches only the 8 corners of the sample's own cell per level. The normals of the
    /// appearance network and of x̂ stay analytic.
    pub numerical_eikonal: bool,
    /// The tables with Adam's state (`memory_bytes`) must fit in this.
    pub memory_limit_mb: f64,
    /// r: the grid spans [−r, r]³ (at least `ray_tracer.bounding_sphere`, so that every
    /// traced point is inside).
    pub radius: f64,
}

impl Default for HashGridConfig {
    fn default() -> Self {
        HashGridConfig {
            levels: 12,
            features: 2,
            log2_table_size: 15,
            base_resolution: 16,
            max_resolution: 256,
            start_levels: 4,
            level_steps: 100,
            learning_rate_factor: 10.0,
            adam_epsilon: 1e-15,
            sparse_adam: false,
            init_range: 1e-4,
            numerical_eikonal: false,
            memory_limit_mb: 1024.0,
            radius: 1.0,
        }
    }
}

impl HashGridConfig {
    /// b = exp((ln N_max − ln N_min)/(L − 1)), 1 for a single level.
    pub fn growth(&self) -> f64 {
        if self.levels < 2 {
            return 1.0;
        }
        (((self.max_resolution as f64).ln() - (self.base_resolution as f64).ln())
            / (self.levels - 1) as f64)
            .exp()
    }

    /// N_l = ⌊N_min · b^l⌋ of each level (floored after adding 1e-9, so that a product that is
    /// an integer up to rounding, such as the finest level's N_max, is not floored below it).
    pub fn resolutions(&self) -> Vec<usize> {
        let b = self.growth();
        (0..self.levels)
            .map(|l| {
                let n = self.base_resolution as f64 * b.powi(l as i32);
                (n + 1e-9).floor() as usize
            })
            .collect()
    }

    /// T_l = min(T, (N_l + 1)³): entries of each level's table.
    pub fn table_sizes(&self) -> Vec<usize> {
        let t = 1usize << self.log2_table_size;
        self.resolutions()
            .iter()
            .map(|&n| (n + 1).checked_pow(3).map_or(t, |dense| dense.min(t)))
            .collect()
    }

    /// Bytes of the tables with Adam's two moments (and the sparse Adam's two powers), in
    /// f32: (3 or 5) · Σ_l T_l · F · 4.
    pub fn memory_bytes(&self) -> f64 {
        let rows: f64 = self.table_sizes().iter().map(|&t| t as f64).sum();
        let copies = if self.sparse_adam { 5.0 } else { 3.0 };
        copies * 4.0 * self.features as f64 * rows
    }

    /// Levels active after `step` steps: min(L, start + ⌊step / k⌋), all with k = 0.
    pub fn active_levels(&self, step: usize) -> usize {
        match self.level_steps {
            0 => self.levels,
            k => (self.start_levels + step / k).min(self.levels),
        }
    }
}

/// The SDF network f(x; θ) → (sdf, feature).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SdfNetworkConfig {
    /// What the first layer sees of x (IDR: Fourier).
    pub encoding: SdfEncoding,
    /// The hash grid of `encoding = "hashgrid"`.
    pub hashgrid: HashGridConfig,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Hidden layers whose input is concatenated with the encoded point (scaled by 1/√2).
    pub skip_in: Vec<usize>,
    /// Fourier encoding octaves of x (0 = raw x only).
    pub multires: usize,
    /// Softplus sharpness β.
    pub beta: f64,
    /// IDR's geometric initialisation to a sphere.
    pub geometric_init: bool,
    /// Radius of that sphere.
    pub init_radius: f64,
    pub weight_norm: bool,
}

impl Default for SdfNetworkConfig {
    fn default() -> Self {
        SdfNetworkConfig {
            encoding: SdfEncoding::Fourier,
            hashgrid: HashGridConfig::default(),
            hidden: vec![512; 8],
            skip_in: vec![4],
            multires: 6,
            beta: 100.0,
            geometric_init: true,
            init_radius: 0.6,
            weight_norm: true,
        }
    }
}

impl SdfNetworkConfig {
    /// Width of the first layer's input: 3 + 6 · `multires` (γ(x)), or 3 + L · F ([x, grid
    /// features]).
    pub fn encoding_width(&self) -> usize {
        match self.encoding {
            SdfEncoding::Fourier => 3 + 6 * self.multires,
            SdfEncoding::Hashgrid => 3 + self.hashgrid.levels * self.hashgrid.features,
        }
    }
}

/// The appearance (surface light field) network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AppearanceNetworkConfig {
    pub mode: AppearanceMode,
    pub hidden: Vec<usize>,
    /// Fourier encoding octaves of the view direction.
    pub multires_view: usize,
    pub output: ColorOutput,
    pub weight_norm: bool,
}

impl Default for AppearanceNetworkConfig {
    fn default() -> Self {
        AppearanceNetworkConfig {
            mode: AppearanceMode::Idr,
            hidden: vec![512; 4],
            multires_view: 4,
            output: ColorOutput::Tanh,
            weight_norm: true,
        }
    }
}

/// Sphere tracing and its fallbacks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RayTracerConfig {
    /// Radius of the bounding sphere rays are traced in (normalised units).
    pub bounding_sphere: f64,
    /// |f| below which a ray has converged.
    pub sdf_threshold: f64,
    pub sphere_tracing_iters: usize,
    /// Resolution of the search for rays that did not converge: steps of at least 1/(n_steps − 1)
    /// of what is left of the chord (IDR: that many even samples).
    pub n_steps: usize,
    pub n_secant_steps: usize,
    /// Floor on |∇f · v| in the differentiable intersection's denominator (grazing rays).
    pub grazing_guard: f64,
    /// Empty-space skipping with an occupancy grid (`trace::occupancy`) in training, renders
    /// and extraction (IDR: none, false).
    pub occupancy: bool,
    /// Cells per axis of the grid over [−r, r]³.
    pub occupancy_resolution: usize,
    /// Training steps between two refreshes of the grid from the network.
    pub occupancy_refresh_steps: usize,
    /// L ≥ 1: the Lipschitz bound in the occupancy test |f(centre)| ≤ (√3/2) h L + margin.
    pub occupancy_lipschitz: f64,
    /// The test's margin m (normalised units): room for |∇f| > L and for the surface moving
    /// between refreshes.
    pub occupancy_margin: f64,
}

impl Default for RayTracerConfig {
    fn default() -> Self {
        RayTracerConfig {
            bounding_sphere: 1.0,
            sdf_threshold: 5e-5,
            sphere_tracing_iters: 10,
            n_steps: 100,
            n_secant_steps: 8,
            grazing_guard: 1e-3,
            occupancy: false,
            occupancy_resolution: 32,
            occupancy_refresh_steps: 50,
            occupancy_lipschitz: 1.5,
            occupancy_margin: 0.1,
        }
    }
}

/// Loss terms and the mask-loss α schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossConfig {
    pub rgb: bool,
    pub rgb_weight: f64,
    /// Turned off automatically for scenes without masks.
    pub mask: bool,
    pub mask_weight: f64,
    pub eikonal: bool,
    pub eikonal_weight: f64,
    /// Uniform Eikonal samples in [−r, r]³ per step, as a fraction of the sampled pixels (IDR:
    /// half); the rays' own points are added to them.
    pub eikonal_uniform_fraction: f64,
    /// w_sp of SparseNeuS's sparseness term (1/|Q|) Σ_q exp(−|f(q)| / (σ r)) over the uniform
    /// points Q of [−r, r]³ ([`crate::train::loss::sparseness_loss`]); volume rendering only
    /// (with masks, the mask loss carves free space). 0 = off.
    pub sparseness_weight: f64,
    /// σ of the sparseness term, as a fraction of the bounding radius r (SparseNeuS: τ = 100 in
    /// its unit cube, σ = 0.01).
    pub sparseness_scale: f64,
    /// w_curv of Neuralangelo's curvature term (ε/ε₀) · (1/|P|) Σ_p |Δf(p)| over the surface
    /// points (volume rendering: the Eikonal points), Δf by central differences at the finest
    /// active level's cell ε, ε₀ the coarsest level's ([`crate::train::loss`]); needs
    /// `sdf.encoding = "hashgrid"`. 0 = off.
    pub curvature_weight: f64,
    /// Initial α of the mask loss's sigmoid σ(−α · min f).
    pub alpha: f64,
    pub alpha_factor: f64,
    /// Fractions of training at which α is multiplied by `alpha_factor`.
    pub alpha_milestones: Vec<f64>,
}

impl Default for LossConfig {
    fn default() -> Self {
        LossConfig {
            rgb: true,
            rgb_weight: 1.0,
            mask: true,
            mask_weight: 100.0,
            eikonal: true,
            eikonal_weight: 0.1,
            eikonal_uniform_fraction: 0.5,
            sparseness_weight: 0.0,
            sparseness_scale: 0.01,
            curvature_weight: 0.0,
            alpha: 50.0,
            alpha_factor: 2.0,
            alpha_milestones: vec![0.125, 0.25, 0.375, 0.5, 0.625],
        }
    }
}

/// Optimiser and schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub steps: usize,
    pub pixels_per_step: usize,
    /// Share b of each step's pixels drawn from the band within `boundary_band_px` of the
    /// mask's boundary, the loss importance-weighted to stay unbiased
    /// ([`crate::train::sampling`]); 0 = IDR's uniform sampler.
    pub boundary_fraction: f64,
    pub boundary_band_px: u32,
    /// The step's rays are shared out among this many data-parallel parts, each with its own
    /// autodiff graph on its own thread, their gradients summed ([`crate::train::parallel`]):
    /// burn's element-wise kernels are serial, so one graph keeps one core busy in its
    /// element-wise work. 1 = one graph (a step as before). The parts change rounding only;
    /// a fixed number (not the machine's core count) keeps runs reproducible across machines.
    pub parallel_parts: usize,
    pub learning_rate: f64,
    /// Fractions of training at which the learning rate is multiplied by `lr_factor`.
    pub lr_milestones: Vec<f64>,
    pub lr_factor: f64,
    /// Fraction a of training at its end over which the learning rate falls to 0 along a half
    /// cosine, lr · ½(1 + cos(π (p − (1 − a)) / a)) for progress p > 1 − a (0 = none, IDR's
    /// step schedule only): the weights settle instead of wandering to the last step.
    pub lr_anneal: f64,
    /// With a time limit (`idr train --time-limit T`), the schedules (learning rate, its
    /// anneal, α) follow p = max(step / steps, t / T), t the run's training seconds and T those
    /// before this session plus its limit ([`crate::config::schedule_progress`]): a run stopped
    /// by time still ends annealed instead of at full learning rate (false = by steps only, as
    /// IDR, which has no time limit).
    pub time_schedule: bool,
    /// ε of Adam's update m̂/(√v̂ + ε), for the networks and the poses (IDR, i.e. PyTorch: 1e-8;
    /// burn's default is 1e-5).
    pub adam_epsilon: f64,
    /// Decay d of the exponential moving average of the weights that evaluation, extraction,
    /// renders and every later job use (θ̄ ← d θ̄ + (1 − d) θ after each step; 0 = none, the
    /// last step's weights, as IDR). The steps themselves always use θ.
    pub weight_average: f64,
    /// Per-view pose refinement and its learning rate.
    pub train_cameras: bool,
    pub camera_learning_rate: f64,
    pub seed: u64,
    /// A line of RUN/log.csv every this many steps.
    pub log_every: usize,
    /// A checkpoint every this many steps and at least every `checkpoint_seconds`.
    pub checkpoint_every: usize,
    pub checkpoint_seconds: f64,
    /// Checkpoints kept (the oldest are removed).
    pub checkpoints_kept: usize,
    /// Renders (rgb, normals, mask) of view `render_view` every this many steps (0 = only at
    /// the end), downscaled by `render_downscale`.
    pub render_every: usize,
    pub render_view: usize,
    pub render_downscale: u32,
    /// A live snapshot of the surface every this many steps (0 = none): RUN/meshes/step_N.ply,
    /// world coordinates, extracted on a coarse `mesh_resolution`³ grid.
    pub mesh_every: usize,
    pub mesh_resolution: usize,
    /// Training stops after this many steps in a row with a NaN/Inf loss or gradient.
    pub max_bad_steps: usize,
    /// Error against run time (RUN/eval.csv, by `eval::periodic::PeriodicEval::for_training`,
    /// which `idr train` and `idr demo` hand to the trainer): an evaluation at least every
    /// `eval_seconds` (0 = none) on `eval_views` views downscaled by `eval_downscale`, with a
    /// Chamfer distance of a `eval_resolution`³ extraction when ground truth is given.
    pub eval_seconds: f64,
    pub eval_views: usize,
    pub eval_downscale: u32,
    pub eval_resolution: usize,
}

impl TrainConfig {
    /// Adam with IDR's settings (β₁ 0.9, β₂ 0.999, ε = `adam_epsilon`), for the networks and
    /// the poses.
    pub fn adam(&self) -> AdamConfig {
        AdamConfig::new()
            .with_beta_1(ADAM_BETA_1 as f32)
            .with_beta_2(ADAM_BETA_2 as f32)
            .with_epsilon(self.adam_epsilon as f32)
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            steps: 100_000,
            pixels_per_step: 2048,
            learning_rate: 1e-4,
            lr_milestones: vec![0.5, 0.75],
            lr_factor: 0.5,
            lr_anneal: 0.0,
            time_schedule: true,
            boundary_fraction: 0.0,
            boundary_band_px: 4,
            parallel_parts: 2,
            adam_epsilon: 1e-8,
            weight_average: 0.0,
            train_cameras: false,
            camera_learning_rate: 1e-4,
            seed: 0,
            log_every: 10,
            checkpoint_every: 5000,
            checkpoint_seconds: 600.0,
            checkpoints_kept: 3,
            render_every: 5000,
            render_view: 0,
            render_downscale: 4,
            mesh_every: 0,
            mesh_resolution: 64,
            max_bad_steps: 20,
            eval_seconds: 60.0,
            eval_views: 4,
            eval_downscale: 2,
            eval_resolution: 64,
        }
    }
}

/// The start of the SDF network for `idr train --init hull|MESH` (IDR's sphere needs none of
/// it): the visual hull's grid and the pre-fit of f to the signed distance d of the surface —
/// `prefit_points` samples per step, a fraction `surface_fraction` of them surface points
/// displaced by N(0, σ²) with σ cycling through `surface_sigmas`, the rest uniform in the
/// bounding sphere; loss mean |f − d| + `eikonal_weight` · mean (‖∇f‖ − 1)², Adam at
/// `learning_rate`; at most `prefit_steps` steps and `prefit_seconds` seconds, ending early once
/// the mean |f − d| over `validation_points` held-out near-surface samples, checked every
/// `check_every` steps, is below `tolerance` (normalised units, bounding sphere radius 1).
/// Training after a pre-fit warms its learning rate up over `lr_warmup_steps`: a fresh Adam's
/// first step moves every weight by about the learning rate (m̂/√v̂ = ±1), which at 1e-3 undid a
/// pre-fit in one step (a torus: Chamfer 0.007 → 0.106, mask IoU 0.98 → 0.49). Before it,
/// the first `appearance_steps` steps after a pre-fit keep the geometry as it is (the SDF
/// network's weights are restored after each update) while the appearance network, which
/// starts from random weights, learns the colours: until then its rgb-loss gradients move the
/// pre-fitted surface at random.
/// The mask loss's α is at least `alpha` in a run from a surface (0: IDR's schedule alone).
/// On a pixel outside the mask the loss's gradient is |dL/df| = (w/N) σ(−α f): rays that pass
/// within ~1/α of the surface push it away, so IDR's first α = 50 — a band of 0.02, made to
/// pull a sphere towards silhouettes from afar — erodes a surface that already has them (the
/// visual hull's own error is half a cell, 0.01 at 96³). 400 puts the band at 0.0025, below the
/// pre-fit's tolerance; the schedule's later milestones raise α above it as usual.
/// `--init fit` first fits a mesh by MAP ([`crate::fit::map`]) from the visual hull: levels
/// `fit_levels` of the subdivided icosahedron, on the views downscaled by the smallest integer
/// factor that brings their width to at most `fit_width` pixels, at most `fit_iterations`
/// Gauss-Newton iterations per level and `fit_seconds` in all, a per-vertex albedo when
/// `fit_vertex_albedo` (else one constant), the light direction estimated when
/// `fit_calibrate_light`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitConfig {
    /// Grid points per axis of the visual hull over the bounding sphere's cube.
    pub hull_resolution: usize,
    pub prefit_steps: usize,
    pub prefit_seconds: f64,
    pub prefit_points: usize,
    /// Samples drawn (with their signed distances) once, before the steps draw from them.
    pub sample_pool: usize,
    pub surface_fraction: f64,
    pub surface_sigmas: Vec<f64>,
    pub learning_rate: f64,
    pub eikonal_weight: f64,
    pub tolerance: f64,
    pub validation_points: usize,
    pub check_every: usize,
    pub lr_warmup_steps: usize,
    pub appearance_steps: usize,
    pub alpha: f64,
    pub fit_levels: [usize; 2],
    pub fit_width: u32,
    pub fit_iterations: usize,
    pub fit_seconds: f64,
    pub fit_vertex_albedo: bool,
    pub fit_calibrate_light: bool,
}

impl InitConfig {
    /// The factor on training's learning rate at `step` after a pre-fit: 1 for the first
    /// A = `appearance_steps` steps (the geometry frozen, [`Self::geometry_frozen`]), then
    /// (step − A + 1)/W for W = `lr_warmup_steps` steps, then 1.
    pub fn warmup_factor(&self, step: usize) -> f64 {
        match step.checked_sub(self.appearance_steps) {
            Some(k) if k < self.lr_warmup_steps => (k + 1) as f64 / self.lr_warmup_steps as f64,
            _ => 1.0,
        }
    }

    /// Whether the SDF network is kept fixed at `step` after a pre-fit.
    pub fn geometry_frozen(&self, step: usize) -> bool {
        step < self.appearance_steps
    }

    /// The mask loss's α after a pre-fit, from the schedule's `scheduled`: max(α, `alpha`).
    pub fn alpha_floor(&self, scheduled: f64) -> f64 {
        scheduled.max(self.alpha)
    }
}

impl Default for InitConfig {
    fn default() -> Self {
        InitConfig {
            hull_resolution: 96,
            prefit_steps: 2000,
            prefit_seconds: 60.0,
            prefit_points: 1024,
            sample_pool: 131_072,
            surface_fraction: 0.75,
            surface_sigmas: vec![0.005, 0.05],
            learning_rate: 1e-3,
            eikonal_weight: 0.1,
            tolerance: 0.005,
            validation_points: 8192,
            check_every: 50,
            lr_warmup_steps: 100,
            appearance_steps: 0,
            alpha: 400.0,
            fit_levels: [2, 4],
            fit_width: 96,
            fit_iterations: 6,
            fit_seconds: 60.0,
            fit_vertex_albedo: true,
            fit_calibrate_light: true,
        }
    }
}

/// Settings a run takes from its data at the start ([`crate::train::decisions`]), each
/// printed with its reason and recorded in RUN/run.json; a switch off keeps the config's value.
/// - `cameras`: the masks' visual hull reprojected onto each view's mask (without a grid: the
///   object pixels whose ray holds a point inside every other view's mask dilated by
///   `camera_tolerance_px`); the cameras count as consistent when every view keeps at least
///   `camera_coverage` of its object pixels; inconsistent cameras get refinement suggested, or
///   turned on with `auto_cameras` (`idr train --auto-cameras`).
/// - `appearance`: with the views agreeing on the colour of the points of the visual hull
///   (`hull_resolution`³) — median RMS spread ≤ `colour_spread`: a Lambertian scene — IDR's
///   `idr` mode becomes `no_view_dir`.
/// - `sampling`: at least `min_object_rays` object pixels per step on average (pixels per step
///   raised, up to `max_pixels_per_step`, for objects that fill little of the images).
/// - `extraction`: the grid of `idr extract` (without `--resolution`) made fine enough that a
///   cell is no larger than a pixel at the object, within [`min_extraction`, `max_extraction`].
/// - `background`: black, white or another colour, from the pixels outside the masks (without
///   masks, the image border), recorded in run.json (nothing reads it yet: the volume renderer
///   starts its background colour from the image borders itself).
/// - `background_spread`: a background (outside the masks, else the image border) whose RMS
///   colour spread is at most this counts as one colour (`background`'s uniform/black/white,
///   and the volume renderer's `auto` background model: the constant colour, else NeRF++'s
///   field).
/// - `camera_file`: a new run of a scene in IDR's layout with no mask folder, read without
///   `--cameras`, takes NeuS's `cameras_sphere.npz` when the folder has one: its normalisation
///   bounds the object alone by the unit sphere, where IDR's `cameras.npz` puts the table and
///   the backdrop inside it too, which the volume renderer must then explain inside the sphere
///   (see [`crate::train::decisions::camera_file_for`]).
/// - `sparseness`: a volume-rendered run with NeRF++'s background field (a background that is
///   not one colour: the sphere holds more than the object — a table, a backdrop) and
///   `loss.sparseness_weight` at its default 0 gets SparseNeuS's sparseness term at
///   `sparseness_weight`; with one background colour (nothing but the object in the sphere) it
///   stays off (README, "Free space without masks").
///
/// At most `check_pixels` object pixels per view (strided) go into the camera check and
/// `colour_points` hull points into the colour comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptConfig {
    pub cameras: bool,
    pub auto_cameras: bool,
    pub camera_coverage: f64,
    pub camera_tolerance_px: u32,
    pub appearance: bool,
    pub colour_spread: f64,
    pub sampling: bool,
    pub min_object_rays: usize,
    pub max_pixels_per_step: usize,
    pub extraction: bool,
    pub min_extraction: usize,
    pub max_extraction: usize,
    pub background: bool,
    pub background_spread: f64,
    pub camera_file: bool,
    pub sparseness: bool,
    pub sparseness_weight: f64,
    pub hull_resolution: usize,
    pub check_pixels: usize,
    pub colour_points: usize,
}

impl AdaptConfig {
    /// Every decision off: the config's values as they are (`idr train --no-adapt`).
    pub fn none() -> Self {
        AdaptConfig {
            cameras: false,
            auto_cameras: false,
            appearance: false,
            sampling: false,
            extraction: false,
            background: false,
            camera_file: false,
            sparseness: false,
            ..AdaptConfig::default()
        }
    }
}

impl Default for AdaptConfig {
    fn default() -> Self {
        AdaptConfig {
            cameras: true,
            auto_cameras: false,
            camera_coverage: 0.95,
            camera_tolerance_px: 2,
            appearance: true,
            colour_spread: 0.08,
            sampling: true,
            min_object_rays: 128,
            max_pixels_per_step: 8192,
            extraction: true,
            min_extraction: 256,
            max_extraction: 1024,
            background: true,
            background_spread: 0.05,
            camera_file: true,
            sparseness: true,
            sparseness_weight: 0.3,
            hull_resolution: 64,
            check_pixels: 500,
            colour_points: 8000,
        }
    }
}

/// Which renderer trains the networks (`[renderer] kind`, `idr train --renderer`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RendererKind {
    /// Volume rendering when the scene has no masks, surface rendering otherwise.
    Auto,
    /// IDR: sphere tracing and the implicit differentiable intersection (needs masks to carve
    /// the background).
    Surface,
    /// NeuS: volume rendering of the SDF through its logistic density (no masks needed).
    Volume,
}

impl RendererKind {
    /// Parses `auto`, `surface` or `volume` (the `--renderer` flag).
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        match text {
            "auto" => Ok(RendererKind::Auto),
            "surface" => Ok(RendererKind::Surface),
            "volume" => Ok(RendererKind::Volume),
            _ => Err(format!("expected auto, surface or volume, got `{text}`")),
        }
    }

    /// The renderer a run uses (`Auto` resolved by whether the scene has masks), with the
    /// reason, e.g. `volume (no masks in DIR)`.
    pub fn resolve(self, has_masks: bool, scene: &Path) -> (RendererKind, String) {
        let dir = scene.display();
        match (self, has_masks) {
            (RendererKind::Auto, false) => (RendererKind::Volume, format!("no masks in {dir}")),
            (RendererKind::Auto, true) => (RendererKind::Surface, format!("masks in {dir}")),
            (kind, _) => (kind, "set by the config or --renderer".into()),
        }
    }

    /// The name in the config and the flag.
    pub fn name(self) -> &'static str {
        match self {
            RendererKind::Auto => "auto",
            RendererKind::Surface => "surface",
            RendererKind::Volume => "volume",
        }
    }
}

/// The renderer choice.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RendererConfig {
    pub kind: RendererKind,
}

impl Default for RendererConfig {
    fn default() -> Self {
        RendererConfig {
            kind: RendererKind::Auto,
        }
    }
}

/// What lies outside the bounding sphere in volume rendering (`[volume] background_model`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackgroundModel {
    /// `field` when the views' background (outside the masks, else the image border) is not
    /// one colour, `constant` otherwise; resolved when a run starts (RUN/config.toml records
    /// the choice).
    Auto,
    /// One learned colour (`volume.background`, `learn_background`).
    Constant,
    /// NeRF++'s inverted-sphere field ([`crate::field::background`], `[volume.background_field]`).
    Field,
}

impl BackgroundModel {
    /// The name in the config.
    pub fn name(self) -> &'static str {
        match self {
            BackgroundModel::Auto => "auto",
            BackgroundModel::Constant => "constant",
            BackgroundModel::Field => "field",
        }
    }
}

/// NeRF++'s background field: `hidden` ReLU layers over the Fourier encoding (`multires`
/// octaves) of the inverted-sphere coordinates, the view direction encoded with
/// `multires_view` octaves, `samples` samples per ray outside the sphere. NeuS's DTU setting
/// without masks: 8 × 256 (with a skip), 10 and 4 octaves, 32 samples; the defaults here are
/// half its width and half its depth for a CPU. 4 × 128 rather than 4 × 64: on DTU 65 ÷2
/// without masks (fast.toml, 900 s, the same 4103 against 4119 steps) mask IoU 0.855 against
/// 0.826, higher in each of the 7 views, PSNR 22.16 against 22.38 dB.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BackgroundFieldConfig {
    pub hidden: Vec<usize>,
    pub multires: usize,
    pub multires_view: usize,
    pub samples: usize,
}

impl Default for BackgroundFieldConfig {
    fn default() -> Self {
        BackgroundFieldConfig {
            hidden: vec![128; 4],
            multires: 10,
            multires_view: 4,
            samples: 32,
        }
    }
}

/// The most levels `sdf.hashgrid.levels` may have.
pub const MAX_GRID_LEVELS: usize = 32;

/// NeuS's volume rendering (Wang et al. 2021; its `NeuSRenderer`): `rays` rays per step, each
/// with `n_samples` stratified samples of its bounding-sphere chord and `n_importance` more
/// placed in `up_sample_steps` rounds of inverse-CDF sampling with the fixed sharpness
/// s = `up_sample_s` · 2^k of round k; the learnable sharpness s = exp(`variance_scale` · v),
/// v starting at `init_variance`; NeuS's cos-anneal ratio rising from 0 to 1 over the first
/// `cos_anneal` fraction of training; for what the weights leave uncovered a learned constant
/// background colour or NeRF++'s background field (`background_model`). The defaults are
/// NeuS's (512 rays, 64 + 64 samples, 4 rounds, s₀ = 64, v₀ = 0.3, ×10, anneal over 50k of
/// 300k steps).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VolumeConfig {
    pub rays: usize,
    pub n_samples: usize,
    pub n_importance: usize,
    pub up_sample_steps: usize,
    pub up_sample_s: f64,
    pub init_variance: f64,
    pub variance_scale: f64,
    pub cos_anneal: f64,
    /// Jitter the coarse samples within their strata (NeuS's `perturb`).
    pub perturb: bool,
    pub background: [f64; 3],
    /// Start the background colour at the mean colour of the views' border pixels (one pixel
    /// wide) instead of `background`: a constant background is what the borders show, and a
    /// learned colour that starts wrong is slow to move (Adam: ~ the learning rate per step),
    /// while the SDF fills the sphere with the background's colour meanwhile.
    pub background_from_borders: bool,
    /// Learn the background colour (else it stays at its start).
    pub learn_background: bool,
    /// The learning rate rises linearly from 0 over the first `lr_warmup_steps` steps (NeuS:
    /// 5000): without it the first steps' random colours make the density vanish (a small
    /// network at 1e-3 emptied the sphere within 40 steps, and an empty sphere has almost no
    /// gradient back).
    pub lr_warmup_steps: usize,
    pub background_model: BackgroundModel,
    pub background_field: BackgroundFieldConfig,
}

impl Default for VolumeConfig {
    fn default() -> Self {
        VolumeConfig {
            rays: 512,
            n_samples: 64,
            n_importance: 64,
            up_sample_steps: 4,
            up_sample_s: 64.0,
            init_variance: 0.3,
            variance_scale: 10.0,
            cos_anneal: 50_000.0 / 300_000.0,
            perturb: true,
            background: [0.5; 3],
            background_from_borders: true,
            learn_background: true,
            lr_warmup_steps: 5000,
            background_model: BackgroundModel::Auto,
            background_field: BackgroundFieldConfig::default(),
        }
    }
}

impl VolumeConfig {
    /// NeuS's cos-anneal ratio r after `progress` (fraction of training): min(1, p / cos_anneal),
    /// 1 from the start when `cos_anneal` = 0.
    pub fn cos_anneal_ratio(&self, progress: f64) -> f64 {
        if self.cos_anneal > 0.0 {
            (progress / self.cos_anneal).min(1.0)
        } else {
            1.0
        }
    }

    /// The learning-rate factor at `step`: (step + 1)/`lr_warmup_steps` during the warm-up.
    pub fn warmup_factor(&self, step: usize) -> f64 {
        if step < self.lr_warmup_steps {
            (step + 1) as f64 / self.lr_warmup_steps as f64
        } else {
            1.0
        }
    }

    /// Samples per ray after up-sampling.
    pub fn samples_per_ray(&self) -> usize {
        self.n_samples + self.n_importance
    }

    fn validate(&self) -> std::result::Result<(), String> {
        if self.rays == 0 || self.n_samples < 2 {
            return Err(format!(
                "volume.rays must be >= 1 and volume.n_samples >= 2 (got {} and {})",
                self.rays, self.n_samples
            ));
        }
        if self.n_importance > 0
            && (self.up_sample_steps == 0
                || !self.n_importance.is_multiple_of(self.up_sample_steps))
        {
            return Err(format!(
                "volume.n_importance ({}) must be a multiple of volume.up_sample_steps ({}, >= 1)",
                self.n_importance, self.up_sample_steps
            ));
        }
        for (name, v) in [
            ("volume.up_sample_s", self.up_sample_s),
            ("volume.variance_scale", self.variance_scale),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{name} must be > 0 (got {v})"));
            }
        }
        if !self.init_variance.is_finite() || !(0.0..=1.0).contains(&self.cos_anneal) {
            return Err(format!(
                "volume.init_variance must be finite and volume.cos_anneal in [0, 1] (got {} and {})",
                self.init_variance, self.cos_anneal
            ));
        }
        let field = &self.background_field;
        if field.samples == 0 || field.hidden.is_empty() || field.hidden.contains(&0) {
            return Err(format!(
                "volume.background_field needs samples >= 1 and at least one hidden layer, none of width 0 (got {} samples, hidden {:?})",
                field.samples, field.hidden
            ));
        }
        if !self.background.iter().all(|c| (0.0..=1.0).contains(c)) {
            return Err(format!(
                "volume.background must be a colour in [0, 1] (got {:?})",
                self.background
            ));
        }
        Ok(())
    }
}

/// The finest subdivision level `init.fit_levels` may name (level 6: 40 962 vertices).
pub const MAX_FIT_LEVEL: usize = 6;

/// A whole run configuration; `Default` is IDR's released settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Size of the feature vector z passed from geometry to appearance (0 allowed).
    pub feature_size: usize,
    pub sdf: SdfNetworkConfig,
    pub appearance: AppearanceNetworkConfig,
    pub ray_tracer: RayTracerConfig,
    pub loss: LossConfig,
    pub train: TrainConfig,
    pub init: InitConfig,
    pub adapt: AdaptConfig,
    pub renderer: RendererConfig,
    pub volume: VolumeConfig,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            feature_size: 256,
            sdf: SdfNetworkConfig::default(),
            appearance: AppearanceNetworkConfig::default(),
            ray_tracer: RayTracerConfig::default(),
            loss: LossConfig::default(),
            train: TrainConfig::default(),
            init: InitConfig::default(),
            adapt: AdaptConfig::default(),
            renderer: RendererConfig::default(),
            volume: VolumeConfig::default(),
        }
    }
}

impl RunConfig {
    /// Parses TOML text (keys left out keep IDR's values) and validates it.
    pub fn from_toml(text: &str) -> std::result::Result<Self, String> {
        let config: RunConfig = toml::from_str(text).map_err(|e| e.to_string())?;
        config.validate()?;
        Ok(config)
    }

    /// Reads and validates a config file; the error names the file and the problem.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        RunConfig::from_toml(&text)
            .map_err(|msg| Error::data(path, format!("invalid config: {msg}")))
    }

    /// The resolved configuration as TOML (written to RUN/config.toml).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config always serialises")
    }

    /// Checks every value that could make a run impossible or meaningless.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be > 0 (got {v})"))
            }
        };
        let non_negative = |name: &str, v: f64| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be >= 0 (got {v})"))
            }
        };
        let fractions = |name: &str, v: &[f64]| {
            if v.iter().all(|f| (0.0..=1.0).contains(f)) && v.windows(2).all(|w| w[0] <= w[1]) {
                Ok(())
            } else {
                Err(format!(
                    "{name} must be increasing fractions of training in [0, 1] (got {v:?})"
                ))
            }
        };
        let widths = |name: &str, v: &[usize]| {
            if !v.is_empty() && v.iter().all(|&w| w > 0) {
                Ok(())
            } else {
                Err(format!(
                    "{name} needs at least one layer, every width > 0 (got {v:?})"
                ))
            }
        };
        widths("sdf.hidden", &self.sdf.hidden)?;
        widths("appearance.hidden", &self.appearance.hidden)?;
        if let Some(&k) = self
            .sdf
            .skip_in
            .iter()
            .find(|&&k| k == 0 || k >= self.sdf.hidden.len())
        {
            return Err(format!(
                "sdf.skip_in has layer {k}; it must be between 1 and {}",
                self.sdf.hidden.len() - 1
            ));
        }
        let encoding = self.sdf.encoding_width();
        for &k in &self.sdf.skip_in {
            if self.sdf.hidden[k - 1] <= encoding {
                return Err(format!(
                    "sdf.hidden[{}] = {} must exceed the encoding width {encoding} (3 + 6 · sdf.multires, or 3 + L · F of the hash grid): layer {} concatenates the encoded input",
                    k - 1,
                    self.sdf.hidden[k - 1],
                    k
                ));
            }
        }
        if self.sdf.encoding == SdfEncoding::Hashgrid {
            self.validate_hashgrid()?;
        }
        positive("sdf.beta", self.sdf.beta)?;
        positive("sdf.init_radius", self.sdf.init_radius)?;
        let rt = &self.ray_tracer;
        positive("ray_tracer.bounding_sphere", rt.bounding_sphere)?;
        positive("ray_tracer.sdf_threshold", rt.sdf_threshold)?;
        if rt.sphere_tracing_iters == 0 || rt.n_steps < 2 {
            return Err(
                "ray_tracer.sphere_tracing_iters must be >= 1 and ray_tracer.n_steps >= 2".into(),
            );
        }
        if !(4..=512).contains(&rt.occupancy_resolution) || rt.occupancy_refresh_steps == 0 {
            return Err(format!(
                "ray_tracer.occupancy_resolution must be in [4, 512] (got {}) and ray_tracer.occupancy_refresh_steps >= 1 (got {})",
                rt.occupancy_resolution, rt.occupancy_refresh_steps
            ));
        }
        if !(rt.occupancy_lipschitz >= 1.0 && rt.occupancy_lipschitz.is_finite()) {
            return Err(format!(
                "ray_tracer.occupancy_lipschitz must be >= 1 (an SDF's gradient has norm 1; a smaller bound marks surface cells empty), got {}",
                rt.occupancy_lipschitz
            ));
        }
        non_negative("ray_tracer.occupancy_margin", rt.occupancy_margin)?;
        let l = &self.loss;
        for (name, w) in [
            ("loss.rgb_weight", l.rgb_weight),
            ("loss.mask_weight", l.mask_weight),
            ("loss.eikonal_weight", l.eikonal_weight),
        ] {
            non_negative(name, w)?;
        }
        if !(l.rgb || l.mask || l.eikonal) {
            return Err("every loss term is switched off: nothing to train".into());
        }
        positive("loss.alpha", l.alpha)?;
        positive("loss.alpha_factor", l.alpha_factor)?;
        fractions("loss.alpha_milestones", &l.alpha_milestones)?;
        let t = &self.train;
        if t.steps == 0 || t.pixels_per_step == 0 || t.parallel_parts == 0 {
            return Err(
                "train.steps, train.pixels_per_step and train.parallel_parts must be >= 1".into(),
            );
        }
        positive("train.learning_rate", t.learning_rate)?;
        positive("train.camera_learning_rate", t.camera_learning_rate)?;
        positive("train.lr_factor", t.lr_factor)?;
        positive("train.adam_epsilon", t.adam_epsilon)?;
        if !(0.0..1.0).contains(&t.boundary_fraction) || t.boundary_band_px == 0 {
            return Err(format!(
                "train.boundary_fraction must be in [0, 1) (a uniform share keeps the loss unbiased) and train.boundary_band_px >= 1, got {} and {}",
                t.boundary_fraction, t.boundary_band_px
            ));
        }
        if !(0.0..1.0).contains(&t.lr_anneal) {
            return Err(format!(
                "train.lr_anneal must be in [0, 1), got {}",
                t.lr_anneal
            ));
        }
        if !(0.0..1.0).contains(&t.weight_average) {
            return Err(format!(
                "train.weight_average must be in [0, 1), got {}",
                t.weight_average
            ));
        }
        positive("train.checkpoint_seconds", t.checkpoint_seconds)?;
        if t.log_every == 0 || t.checkpoint_every == 0 || t.checkpoints_kept == 0 {
            return Err(
                "train.log_every, train.checkpoint_every and train.checkpoints_kept must be >= 1"
                    .into(),
            );
        }
        if t.mesh_resolution < 8 {
            return Err(format!(
                "train.mesh_resolution must be >= 8, got {}",
                t.mesh_resolution
            ));
        }
        if t.render_downscale == 0 || t.max_bad_steps == 0 {
            return Err("train.render_downscale and train.max_bad_steps must be >= 1".into());
        }
        positive("ray_tracer.grazing_guard", rt.grazing_guard)?;
        non_negative("train.eval_seconds", t.eval_seconds)?;
        if t.eval_views == 0 || t.eval_downscale == 0 || t.eval_resolution < 8 {
            return Err(
                "train.eval_views and train.eval_downscale must be >= 1, train.eval_resolution >= 8"
                    .into(),
            );
        }
        non_negative("loss.eikonal_uniform_fraction", l.eikonal_uniform_fraction)?;
        non_negative("loss.sparseness_weight", l.sparseness_weight)?;
        positive("loss.sparseness_scale", l.sparseness_scale)?;
        non_negative("loss.curvature_weight", l.curvature_weight)?;
        if l.curvature_weight > 0.0 && self.sdf.encoding != SdfEncoding::Hashgrid {
            return Err(format!(
                "loss.curvature_weight = {} needs sdf.encoding = \"hashgrid\": the curvature term's step is the finest active level's cell",
                l.curvature_weight
            ));
        }
        fractions("train.lr_milestones", &t.lr_milestones)?;
        let i = &self.init;
        let a = &self.adapt;
        if !(0.0..=1.0).contains(&a.camera_coverage)
            || a.colour_spread.is_nan()
            || a.colour_spread < 0.0
        {
            return Err(format!(
                "adapt.camera_coverage must be in [0, 1] and adapt.colour_spread >= 0 (got {} and {})",
                a.camera_coverage, a.colour_spread
            ));
        }
        non_negative("adapt.background_spread", a.background_spread)?;
        non_negative("adapt.sparseness_weight", a.sparseness_weight)?;
        if a.hull_resolution < 8
            || a.check_pixels == 0
            || a.colour_points == 0
            || a.min_extraction < 8
            || a.min_extraction > a.max_extraction
            || a.max_pixels_per_step == 0
        {
            return Err("adapt.hull_resolution and adapt.min_extraction must be >= 8, adapt.min_extraction <= adapt.max_extraction, adapt.check_pixels, adapt.colour_points and adapt.max_pixels_per_step >= 1".into());
        }
        if i.hull_resolution < 8
            || [i.prefit_steps, i.prefit_points, i.sample_pool].contains(&0)
            || i.validation_points == 0
            || i.check_every == 0
        {
            return Err("init.hull_resolution must be >= 8; init.prefit_steps, init.prefit_points, init.sample_pool, init.validation_points and init.check_every >= 1".into());
        }
        positive("init.prefit_seconds", i.prefit_seconds)?;
        positive("init.learning_rate", i.learning_rate)?;
        positive("init.tolerance", i.tolerance)?;
        non_negative("init.eikonal_weight", i.eikonal_weight)?;
        non_negative("init.alpha", i.alpha)?;
        if !(0.0..=1.0).contains(&i.surface_fraction) {
            return Err(format!(
                "init.surface_fraction must be in [0, 1], got {}",
                i.surface_fraction
            ));
        }
        if i.surface_sigmas.is_empty() {
            return Err("init.surface_sigmas needs at least one value".into());
        }
        for &sigma in &i.surface_sigmas {
            positive("init.surface_sigmas", sigma)?;
        }
        if !(i.fit_levels[0] <= i.fit_levels[1] && i.fit_levels[1] <= MAX_FIT_LEVEL) {
            return Err(format!(
                "init.fit_levels must be [FIRST, LAST] with FIRST <= LAST <= {MAX_FIT_LEVEL}, got {:?}",
                i.fit_levels
            ));
        }
        if i.fit_width < 16 || i.fit_iterations == 0 {
            return Err("init.fit_width must be >= 16 and init.fit_iterations >= 1".into());
        }
        positive("init.fit_seconds", i.fit_seconds)?;
        self.volume.validate()
    }

    /// The hash grid's settings: sizes ≥ 1, N_min ≤ N_max, T ≤ 2³⁰, and tables that fit in
    /// `memory_limit_mb`.
    fn validate_hashgrid(&self) -> std::result::Result<(), String> {
        let h = &self.sdf.hashgrid;
        if h.levels == 0 || h.features == 0 || h.base_resolution == 0 {
            return Err(
                "sdf.hashgrid.levels, sdf.hashgrid.features and sdf.hashgrid.base_resolution must be >= 1"
                    .into(),
            );
        }
        if h.levels > MAX_GRID_LEVELS {
            return Err(format!(
                "sdf.hashgrid.levels must be at most {MAX_GRID_LEVELS} (instant-ngp: 16), got {}",
                h.levels
            ));
        }
        if h.max_resolution < h.base_resolution {
            return Err(format!(
                "sdf.hashgrid.max_resolution ({}) must be >= sdf.hashgrid.base_resolution ({})",
                h.max_resolution, h.base_resolution
            ));
        }
        if !(1..=30).contains(&h.log2_table_size) {
            return Err(format!(
                "sdf.hashgrid.log2_table_size must be in 1..=30, got {}",
                h.log2_table_size
            ));
        }
        if !(1..=h.levels).contains(&h.start_levels) {
            return Err(format!(
                "sdf.hashgrid.start_levels must be in 1..={} (the levels), got {}",
                h.levels, h.start_levels
            ));
        }
        let positive = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be > 0 (got {v})"))
            }
        };
        positive("sdf.hashgrid.learning_rate_factor", h.learning_rate_factor)?;
        positive("sdf.hashgrid.adam_epsilon", h.adam_epsilon)?;
        positive("sdf.hashgrid.init_range", h.init_range)?;
        positive("sdf.hashgrid.memory_limit_mb", h.memory_limit_mb)?;
        if !(h.radius >= self.ray_tracer.bounding_sphere && h.radius.is_finite()) {
            return Err(format!(
                "sdf.hashgrid.radius ({}) must be >= ray_tracer.bounding_sphere ({}): the grid must hold every traced point",
                h.radius, self.ray_tracer.bounding_sphere
            ));
        }
        let mib = h.memory_bytes() / (1024.0 * 1024.0);
        if mib > h.memory_limit_mb {
            return Err(format!(
                "sdf.hashgrid: the tables need {mib:.0} MiB ({} levels × up to 2^{} entries × {} features × 4 bytes, with Adam's state), over sdf.hashgrid.memory_limit_mb = {}; lower log2_table_size, levels or features",
                h.levels, h.log2_table_size, h.features, h.memory_limit_mb
            ));
        }
        Ok(())
    }

    /// Lowers `sdf.hashgrid.max_resolution` so that the finest cell, 2r / N_max over
    /// [−r, r]³, is no smaller than `footprint`, the smallest size of a pixel at the object's
    /// distance over the views: finer levels than that see no image detail, only noise to fit.
    /// Returns the line saying what was changed (`None` when nothing was, for Fourier, and for
    /// a footprint that is not a positive finite size, e.g. that of a scene without views).
    pub fn limit_hashgrid_resolution(&mut self, footprint: f64) -> Option<String> {
        if self.sdf.encoding != SdfEncoding::Hashgrid || !footprint.is_finite() || footprint <= 0.0
        {
            return None;
        }
        let h = &mut self.sdf.hashgrid;
        let extent = 2.0 * h.radius;
        let resolvable = ((extent / footprint).floor() as usize).max(h.base_resolution);
        (h.max_resolution > resolvable).then(|| {
            let line = format!(
                "sdf.hashgrid.max_resolution lowered from {} to {resolvable}: a pixel covers {footprint:.4} at the object's distance, a cell of the finest level would be {:.4}",
                h.max_resolution,
                extent / h.max_resolution as f64
            );
            h.max_resolution = resolvable;
            line
        })
    }

    /// α of the mask loss after `progress` (fraction of training done): α₀ · factor^(milestones passed).
    pub fn alpha_at(&self, progress: f64) -> f64 {
        let passed = self
            .loss
            .alpha_milestones
            .iter()
            .filter(|&&m| progress >= m)
            .count();
        self.loss.alpha * self.loss.alpha_factor.powi(passed as i32)
    }

    /// The schedules' progress p after `step` of `train.steps`, at `seconds` of training out of
    /// a time budget (see [`TrainConfig::time_schedule`]).
    pub fn progress_at(&self, step: usize, seconds: f64, time_budget: Option<f64>) -> f64 {
        let by_time = time_budget.filter(|_| self.train.time_schedule);
        schedule_progress(step, self.train.steps, seconds, by_time)
    }

    /// Learning rate after `progress`: lr₀ · factor^(milestones passed), times the end's half
    /// cosine ½(1 + cos(π (p − (1 − a)) / a)) past 1 − a (a = `lr_anneal` > 0).
    pub fn learning_rate_at(&self, progress: f64) -> f64 {
        let t = &self.train;
        let passed = t.lr_milestones.iter().filter(|&&m| progress >= m).count();
        let anneal = if t.lr_anneal > 0.0 && progress > 1.0 - t.lr_anneal {
            let x = ((progress - (1.0 - t.lr_anneal)) / t.lr_anneal).min(1.0);
            0.5 * (1.0 + (std::f64::consts::PI * x).cos())
        } else {
            1.0
        };
        t.learning_rate * t.lr_factor.powi(passed as i32) * anneal
    }
}

/// Training progress p ∈ [0, 1] for the schedules: step / steps, or with a time budget T the
/// further along of that and t / T. A budget T ≤ 0 (a run with nothing left to do) counts as
/// finished, so the division is guarded; `steps` = 0 likewise.
pub fn schedule_progress(step: usize, steps: usize, seconds: f64, time_budget: Option<f64>) -> f64 {
    let by_steps = if steps == 0 {
        1.0
    } else {
        step as f64 / steps as f64
    };
    let by_time = match time_budget {
        Some(budget) if budget > 0.0 => seconds / budget,
        Some(_) => 1.0,
        None => 0.0,
    };
    by_steps.max(by_time).clamp(0.0, 1.0)
}
