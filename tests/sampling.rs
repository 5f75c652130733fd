//! Pixel sampling (`idr::train::sampling`): the boundary band against a closed form, IDR's
//! uniform sampler unchanged when the boundary share is 0, and the stratified sampler's
//! importance-weighted loss unbiased (its mean over many batches against the image's mean).

use glam::DVec3;
use idr::camera::{Camera, Pose};
use idr::config::RunConfig;
use idr::data::{Grid, View};
use idr::train::sampling::{boundary_band, sample_batch, PixelSampler};
use rand::rngs::StdRng;
use rand::SeedableRng;

/// A 40×32 view whose mask is the square [10, 22) × [8, 20) (12 × 12 pixels).
fn square_view() -> View {
    let (w, h) = (40u32, 32u32);
    let mut mask = Grid::filled(w, h, false);
    for r in 8..20 {
        for c in 10..22 {
            mask.data[(r * w + c) as usize] = true;
        }
    }
    let image = Grid {
        width: w,
        height: h,
        data: (0..w * h).map(|i| [(i % 7) as f32 / 7.0; 3]).collect(),
    };
    let pose = Pose::look_at(DVec3::new(0.0, 0.0, -3.0), DVec3::ZERO, DVec3::Y).unwrap();
    View {
        name: "square".into(),
        image,
        mask: Some(mask),
        camera: Camera::from_intrinsics(40.0, 40.0, 19.5, 15.5, 0.0, pose),
    }
}

#[test]
fn the_band_of_a_square_has_the_closed_form_count() {
    // Pixels whose (2r+1)² window holds object and background: the square grown by r minus the
    // square shrunk by r, (k + 2r)² − (k − 2r)² = 8kr for k = 12, r = 2.
    let view = square_view();
    let band = boundary_band(view.mask.as_ref().unwrap(), 2);
    assert_eq!(band.len(), 8 * 12 * 2);
    assert!(band.windows(2).all(|w| w[0] < w[1]), "sorted, distinct");
}

#[test]
fn a_zero_boundary_share_is_idrs_sampler() {
    let views = vec![square_view()];
    let sampler = PixelSampler::new(&views, 0.0, 4);
    let a = sampler.sample(
        &views,
        0,
        &views[0].camera,
        64,
        &mut StdRng::seed_from_u64(3),
    );
    let b = sample_batch(
        &views[0],
        &views[0].camera,
        64,
        &mut StdRng::seed_from_u64(3),
    );
    assert_eq!(a.dirs, b.dirs);
    assert!(a.weights.iter().all(|&w| w == 1.0));
}

#[test]
fn the_weighted_loss_is_unbiased_and_the_band_is_drawn_more() {
    let views = vec![square_view()];
    let camera = views[0].camera;
    let (w, h) = (40usize, 32usize);
    // A per-pixel "loss" that is large on the band (as the mask loss is) and varies elsewhere.
    let band = boundary_band(views[0].mask.as_ref().unwrap(), 2);
    let loss: Vec<f64> = (0..w * h)
        .map(|i| {
            let on_band = band.binary_search(&(i as u32)).is_ok();
            if on_band {
                5.0 + (i % 3) as f64
            } else {
                (i % 5) as f64 * 0.1
            }
        })
        .collect();
    let truth = loss.iter().sum::<f64>() / loss.len() as f64;
    let pixel_of = |dir: DVec3| {
        let (p, _) = camera.project(camera.pose.centre + dir);
        (p.y.round() as usize) * w + p.x.round() as usize
    };
    let sampler = PixelSampler::new(&views, 0.5, 2);
    let n = 32;
    let mut rng = StdRng::seed_from_u64(11);
    let (mut sum, mut sum_sq, mut band_draws) = (0.0, 0.0, 0usize);
    let batches = 20_000;
    for _ in 0..batches {
        let batch = sampler.sample(&views, 0, &camera, n, &mut rng);
        let estimate: f64 = batch
            .dirs
            .iter()
            .zip(&batch.weights)
            .map(|(&d, &wt)| {
                let p = pixel_of(d);
                band_draws += usize::from(band.binary_search(&(p as u32)).is_ok());
                wt as f64 * loss[p]
            })
            .sum::<f64>()
            / n as f64;
        sum += estimate;
        sum_sq += estimate * estimate;
    }
    let mean = sum / batches as f64;
    let std_error = ((sum_sq / batches as f64 - mean * mean) / batches as f64).sqrt();
    assert!(
        (mean - truth).abs() < 4.0 * std_error,
        "mean {mean} vs {truth} (standard error {std_error})"
    );
    // Half the batch from a band of 192 of 1280 pixels (15%): over half the draws land on it.
    let share = band_draws as f64 / (batches * n) as f64;
    assert!(share > 0.5, "{share}");
}

#[test]
fn a_boundary_share_of_one_is_refused() {
    let mut c = RunConfig::default();
    c.train.boundary_fraction = 1.0;
    let e = c.validate().unwrap_err();
    assert!(e.contains("train.boundary_fraction"), "{e}");
}
