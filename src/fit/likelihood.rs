//! The likelihood of the photographs given the surface: each pixel channel
//!
//!   y_p ~ N((PSF ∗ I(S, Θ))_p, σ²),
//!
//! I the exact renderer (occlusions, shadows), so −log p(y | S, Θ) = ½ Σ_p r_p² + const with
//! the residual r_p = ((PSF ∗ I)_p − y_p)/σ. Pixels outside the masks are *used*, as background:
//! the observation there is the renderer's background (black), which is what carries the
//! silhouette. A binary mask cannot say how much of a pixel on the silhouette is object, so the
//! one-pixel band just outside each mask is taken as photographed when the photograph's
//! background is black (mean below [`BLACK_BACKGROUND`], as in `idr synth` scenes: there the
//! band holds the exact partial coverage) and left out otherwise (a real background mixes into
//! it); setting it to black instead biased a fit inwards (errors of −3.6 posterior σ on
//! average). Without masks the photographs are taken as they are (their background must then
//! be black). Linearised around the current state, r(x + δ) ≈ r + J δ
//! with J's rows the renderer's exact derivatives (one row per pixel channel, blurred by the
//! PSF like the image: the blur is linear), mapped onto the fit's unknowns.

use glam::DVec3;
use rayon::prelude::*;

use super::sparse::SparseRows;
use super::state::{FitState, Unknowns};
use crate::camera::Camera;
use crate::data::image::dilate;
use crate::data::View;
use crate::mesh::TriMesh;
use crate::raster::formation::blur;
use crate::raster::{render, render_with_derivatives, Light, LightFrame, RenderOptions};

/// Largest mean intensity of a photograph outside its mask (dilated by one pixel) for its
/// background to count as black.
pub const BLACK_BACKGROUND: f64 = 0.02;

/// One photograph as the fit sees it.
#[derive(Clone, Debug)]
pub struct Observation {
    pub name: String,
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    /// The photograph with the background (outside the mask) set to black, linear RGB.
    pub rgb: Vec<[f64; 3]>,
    /// The foreground mask (all true without masks).
    pub mask: Vec<bool>,
    /// Pixels in the likelihood (false: the silhouette band of a photograph whose background is
    /// not black).
    pub used: Vec<bool>,
    /// Whether the photograph's background is black (then its silhouette band is used).
    pub black_background: bool,
    /// The direction towards the light in this view (world) when the scene's light is fixed in
    /// the camera frame ([`fix_light_to_cameras`]); `None`: the state's light.
    pub light_direction: Option<DVec3>,
}

impl Observation {
    /// `view`'s photograph, mask and camera (see the module doc for the silhouette band).
    pub fn new(view: &View) -> Observation {
        let (width, height) = (view.image.width, view.image.height);
        let n = view.image.data.len();
        let photo = |p: usize| view.image.data[p].map(f64::from);
        let Some(mask) = &view.mask else {
            return Observation {
                name: view.name.clone(),
                camera: view.camera,
                width,
                height,
                rgb: (0..n).map(photo).collect(),
                mask: vec![true; n],
                used: vec![true; n],
                black_background: true,
                light_direction: None,
            };
        };
        let band = dilate(mask, 1);
        let outside: Vec<usize> = (0..n).filter(|&p| !band.data[p]).collect();
        let background = outside
            .iter()
            .map(|&p| photo(p).iter().sum::<f64>() / 3.0)
            .sum::<f64>()
            / outside.len().max(1) as f64;
        let black_background = background < BLACK_BACKGROUND;
        let in_band = |p: usize| band.data[p] && !mask.data[p];
        Observation {
            name: view.name.clone(),
            camera: view.camera,
            width,
            height,
            rgb: (0..n)
                .map(|p| {
                    if mask.data[p] || (black_background && in_band(p)) {
                        photo(p)
                    } else {
                        [0.0; 3]
                    }
                })
                .collect(),
            mask: mask.data.clone(),
            used: (0..n).map(|p| black_background || !in_band(p)).collect(),
            black_background,
            light_direction: None,
        }
    }

    /// The light this view is rendered with: the state's, its direction replaced by this
    /// view's own when the light is fixed in the camera frame.
    pub fn light(&self, state_light: &Light) -> Light {
        Light {
            direction: self.light_direction.unwrap_or(state_light.direction),
            ..*state_light
        }
    }
}

/// Fixes `light`'s direction (camera frame) in every observation's camera
/// ([`LightFrame::Camera`]): view i is lit from R_c2w,i d, R of the given camera (a camera
/// calibration does not turn the light).
pub fn fix_light_to_cameras(observations: &mut [Observation], light: &Light) {
    for obs in observations {
        obs.light_direction = Some(light.in_view(LightFrame::Camera, &obs.camera).direction);
    }
}

/// A scene's views as observations (normalised space, the scene's cameras).
pub fn observations(views: &[View]) -> Vec<Observation> {
    views.iter().map(Observation::new).collect()
}

/// How images are formed from the surface: noise σ, PSF σ (pixels, 0 = none), shadows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageModel {
    pub noise: f64,
    pub psf: f64,
    pub shadows: bool,
}

/// Squared residuals of a state over all observations.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DataFit {
    /// Σ (I − y)² over every pixel channel.
    pub sum_squares: f64,
    /// Σ (I − y)² and the channel count over the pixels that the mask or the render covers
    /// (what the noise estimate and the PSNR use).
    pub object_sum_squares: f64,
    pub object_channels: usize,
}

impl DataFit {
    /// The data term ½ Σ r² at noise σ.
    pub fn energy(&self, noise: f64) -> f64 {
        0.5 * self.sum_squares / (noise * noise)
    }

    /// RMS residual over the object's pixels (the noise estimate); 0 when nothing is covered.
    pub fn object_rms(&self) -> f64 {
        if self.object_channels == 0 {
            0.0
        } else {
            (self.object_sum_squares / self.object_channels as f64).sqrt()
        }
    }
}

impl ImageModel {
    fn options(&self, pose_derivatives: bool) -> RenderOptions {
        RenderOptions {
            shadows: self.shadows,
            background: [0.0; 3],
            pose_derivatives,
        }
    }

    /// PSF ∗ I for observation `view` (seen by the state's camera of that view), and the
    /// render's coverage.
    pub fn predict(
        &self,
        mesh: &TriMesh,
        state: &FitState,
        view: usize,
        obs: &Observation,
    ) -> (Vec<[f64; 3]>, Vec<f64>) {
        let r = render(
            mesh,
            &state.albedo,
            &state.cameras[view],
            obs.width,
            obs.height,
            &obs.light(&state.light),
            &self.options(false),
        );
        (blur(r.rgb, r.width, r.height, self.psf), r.coverage)
    }

    /// The squared residuals of `state` (mesh faces `faces`) over all observations.
    pub fn data_fit(
        &self,
        faces: &[[u32; 3]],
        state: &FitState,
        observations: &[Observation],
    ) -> DataFit {
        let mesh = TriMesh::new(state.positions.clone(), faces.to_vec());
        let mut fit = DataFit::default();
        for (view, obs) in observations.iter().enumerate() {
            let (rgb, coverage) = self.predict(&mesh, state, view, obs);
            for p in (0..rgb.len()).filter(|&p| obs.used[p]) {
                let sq: f64 = (0..3).map(|c| (rgb[p][c] - obs.rgb[p][c]).powi(2)).sum();
                fit.sum_squares += sq;
                if obs.mask[p] || coverage[p] > 0.0 {
                    fit.object_sum_squares += sq;
                    fit.object_channels += 3;
                }
            }
        }
        fit
    }

    /// The residuals r and their Jacobian J (columns: `unknowns`) over all observations. Rows
    /// with a zero residual and no derivative (background seen as background) are left out: they
    /// add nothing to ‖r‖², Jᵀr or JᵀJ.
    pub fn linearise(
        &self,
        faces: &[[u32; 3]],
        state: &FitState,
        observations: &[Observation],
        unknowns: &Unknowns,
    ) -> (Vec<f64>, SparseRows) {
        let mesh = TriMesh::new(state.positions.clone(), faces.to_vec());
        let inv_noise = 1.0 / self.noise;
        let mut residuals = Vec::new();
        let mut jacobian = SparseRows::new(unknowns.count());
        for (view, obs) in observations.iter().enumerate() {
            let (_, derivatives) = render_with_derivatives(
                &mesh,
                &state.albedo,
                &state.cameras[view],
                obs.width,
                obs.height,
                &obs.light(&state.light),
                &self.options(unknowns.pose(view)),
            );
            let columns = &unknowns.raster_columns(&derivatives.layout, view);
            let rgb = blur(derivatives.rgb, obs.width, obs.height, self.psf);
            let rows: Vec<(f64, Vec<(u32, f64)>)> = rgb
                .par_iter()
                .zip(&obs.rgb)
                .zip(&obs.used)
                .filter(|(_, &used)| used)
                .flat_map_iter(|((pixel, y), _)| {
                    (0..3).map(move |c| {
                        let entries = pixel[c]
                            .eps
                            .iter()
                            .filter_map(|&(k, d)| columns[k as usize].map(|u| (u, d * inv_noise)))
                            .collect();
                        ((pixel[c].re - y[c]) * inv_noise, entries)
                    })
                })
                .filter(|(r, entries): &(f64, Vec<(u32, f64)>)| *r != 0.0 || !entries.is_empty())
                .collect();
            for (r, entries) in rows {
                residuals.push(r);
                jacobian.push_row(entries);
            }
        }
        (residuals, jacobian)
    }
}
