//! Stability cases: photos and masks at their extremes. 16-bit PNGs (read at full precision),
//! photos saturated white, nearly black or a constant grey, and masks empty in some views, all
//! foreground, a single pixel, or disagreeing between views (an inconsistent visual hull).

use glam::DVec3;

use super::harness::{
    score, scratch, small_config, soundness, torus_scene, train_and_score, train_scratch,
};
use super::{Budget, Case, Observed};
use crate::camera::Pose;
use crate::data::writer::write_idr_scene;
use crate::data::{load_scene, Grid, LoadOptions, Scene, View};
use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// The data cases.
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "sixteen_bit_images",
            extreme: "16-bit RGB photos and 16-bit grey masks",
            expected: "read at 16-bit precision (error ≤ 1e-6, not 8-bit's 2e-3); masks exact",
            check: sixteen_bit_images,
        },
        Case {
            name: "saturated_white_images",
            extreme: "every photo pixel 1.0",
            expected: "sound run; masked PSNR ≥ 20 dB (a constant colour is learnt)",
            check: |b| constant_images(b, 1.0),
        },
        Case {
            name: "nearly_black_images",
            extreme: "every photo pixel 1/255",
            expected: "sound run; masked PSNR ≥ 20 dB",
            check: |b| constant_images(b, 1.0 / 255.0),
        },
        Case {
            name: "constant_grey_images",
            extreme: "every photo pixel 0.5",
            expected: "sound run; masked PSNR ≥ 20 dB",
            check: |b| constant_images(b, 0.5),
        },
        Case {
            name: "masks_empty_in_some_views",
            extreme: "a third of the views look away from the object (empty masks, black photos)",
            expected: "sound run; nothing rendered in those views; IoU ≥ 0.8 in the others",
            check: masks_empty_in_some_views,
        },
        Case {
            name: "masks_all_foreground",
            extreme: "every mask pixel foreground",
            expected: "sound run (the surface may fill the bounding sphere)",
            check: |b| masks_changed(b, |_, m| m.data.fill(true)),
        },
        Case {
            name: "mask_single_pixel",
            extreme: "each mask keeps one pixel of the object",
            expected: "sound run",
            check: |b| {
                masks_changed(b, |_, m| {
                    let keep = m.data.iter().position(|&v| v);
                    m.data.fill(false);
                    if let Some(k) = keep {
                        m.data[k] = true;
                    }
                })
            },
        },
        Case {
            name: "masks_inconsistent",
            extreme: "every other view's mask shifted 3 pixels right (an inconsistent visual hull)",
            expected: "sound run",
            check: |b| {
                masks_changed(b, |i, m| {
                    if i % 2 == 1 {
                        let w = m.width as usize;
                        for row in m.data.chunks_mut(w) {
                            row.rotate_right(3);
                            row[..3].fill(false);
                        }
                    }
                })
            },
        },
    ]
}

/// The small torus scene of the data cases.
fn data_scene(budget: Budget) -> (Scene, TriMesh) {
    budget.pick(torus_scene(8, 32, 24), torus_scene(16, 64, 48))
}

fn steps(budget: Budget) -> usize {
    budget.pick(100, 600)
}

fn sixteen_bit_images(budget: Budget) -> Result<Observed> {
    let (scene, _) = data_scene(budget);
    let dir = scratch()?;
    let path = dir.path().join("scene");
    write_idr_scene(&path, &scene.views, &scene.scale_mat, false)?;
    // Overwrite the 8-bit files with 16-bit ones of the exact values.
    let quantise = |v: f32| (v.clamp(0.0, 1.0) * 65535.0).round() as u16;
    for (i, view) in scene.views.iter().enumerate() {
        let (w, h) = (view.image.width, view.image.height);
        let rgb: Vec<u16> = view
            .image
            .data
            .iter()
            .flat_map(|p| p.map(quantise))
            .collect();
        save_png16::<image::Rgb<u16>>(&path.join("image").join(format!("{i:06}.png")), w, h, rgb)?;
        let mask = view.mask.as_ref().expect("ray-cast scenes have masks");
        let grey: Vec<u16> = mask
            .data
            .iter()
            .map(|&m| if m { 65535 } else { 0 })
            .collect();
        save_png16::<image::Luma<u16>>(&path.join("mask").join(format!("{i:03}.png")), w, h, grey)?;
    }
    let loaded = load_scene(&path, &LoadOptions::default())?;
    let mut error: f64 = 0.0;
    let mut masks_equal = true;
    for (a, b) in loaded.views.iter().zip(&scene.views) {
        for (p, q) in a.image.data.iter().zip(&b.image.data) {
            for c in 0..3 {
                let exact = quantise(q[c]) as f64 / 65535.0;
                error = error.max((p[c] as f64 - exact).abs());
            }
        }
        masks_equal &= a.mask == b.mask;
    }
    Ok(Observed::new(
        error <= 1e-6 && masks_equal && loaded.views.len() == scene.views.len(),
        format!(
            "max |read − value/65535| {error:.1e}; masks {}",
            if masks_equal { "equal" } else { "DIFFER" }
        ),
    ))
}

/// Writes 16-bit samples (`P`: RGB or grey) as a PNG.
fn save_png16<P: image::Pixel<Subpixel = u16> + image::PixelWithColorType>(
    file: &std::path::Path,
    width: u32,
    height: u32,
    samples: Vec<u16>,
) -> Result<()> {
    image::ImageBuffer::<P, _>::from_raw(width, height, samples)
        .expect("one sample per channel and pixel")
        .save(file)
        .map_err(|source| Error::Image {
            path: file.to_path_buf(),
            source,
        })
}

fn constant_images(budget: Budget, value: f32) -> Result<Observed> {
    let (mut scene, truth) = data_scene(budget);
    for view in &mut scene.views {
        view.image.data.fill([value; 3]);
    }
    let (sound, text, scores) = train_and_score(&scene, &truth, steps(budget), 48)?;
    Ok(Observed::new(
        sound && scores.psnr.is_some_and(|p| p >= 20.0),
        text,
    ))
}

/// Trains on the data scene with each view's mask changed by `change(view index, mask)`.
fn masks_changed(budget: Budget, change: fn(usize, &mut crate::data::Mask)) -> Result<Observed> {
    let (mut scene, truth) = data_scene(budget);
    for (i, view) in scene.views.iter_mut().enumerate() {
        change(i, view.mask.as_mut().expect("ray-cast scenes have masks"));
    }
    let (sound, text, _) = train_and_score(&scene, &truth, steps(budget), 48)?;
    Ok(Observed::new(sound, text))
}

fn masks_empty_in_some_views(budget: Budget) -> Result<Observed> {
    let (mut scene, truth) = data_scene(budget);
    let n = scene.views.len();
    // Every third camera turned around: it sees nothing of the bounding sphere.
    for (i, view) in scene
        .views
        .iter_mut()
        .enumerate()
        .filter(|(i, _)| i % 3 == 0)
    {
        let centre = view.camera.pose.centre;
        view.camera.pose = Pose::look_at(centre, 2.0 * centre, DVec3::Z)
            .or_else(|| Pose::look_at(centre, 2.0 * centre, DVec3::Y))
            .expect("camera off the centre");
        let (w, h) = (view.image.width, view.image.height);
        *view = View {
            name: format!("away{i:03}"),
            image: Grid::filled(w, h, [0.0; 3]),
            mask: Some(Grid::filled(w, h, false)),
            camera: view.camera,
        };
    }
    let steps = steps(budget);
    let config = small_config(steps);
    let trained = train_scratch(&scene, &config)?;
    let (sound, text) = soundness(&trained, steps);
    let facing: Vec<usize> = (0..n).filter(|i| i % 3 != 0).collect();
    let away: Vec<usize> = (0..n).filter(|i| i % 3 == 0).collect();
    let mut facing_scene = scene.clone();
    facing_scene.views = facing.iter().map(|&i| scene.views[i].clone()).collect();
    let scores = score(&trained.run.model, &config, &facing_scene, &truth, 48);
    let sdf = crate::field::inference::SdfInference::from_network(&trained.run.model.sdf);
    let rendered_away: usize = away
        .iter()
        .map(|&i| {
            let v = &scene.views[i];
            crate::render::render_view(
                &sdf,
                &trained.run.model.appearance,
                &v.camera,
                v.image.width,
                v.image.height,
                &config.ray_tracer,
            )
            .mask
            .data
            .iter()
            .filter(|&&m| m)
            .count()
        })
        .sum();
    Ok(Observed::new(
        sound && rendered_away == 0 && scores.mask_iou.is_some_and(|i| i >= 0.8),
        format!(
            "{text}; {rendered_away} pixels rendered in the {} views looking away; facing views: {scores}",
            away.len()
        ),
    ))
}
