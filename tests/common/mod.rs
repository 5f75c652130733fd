//! Helpers shared by the integration tests: the shared data folder, a small seeded RNG,
//! temporary folders and parameter edits.
#![allow(dead_code)]

pub mod training;

// Each test binary uses a part of `common`.
#[allow(unused_imports)]
pub use idr::stability::scratch::{tempdir, TempDir};

use std::path::PathBuf;

use glam::{DMat3, DQuat, DVec2, DVec3};
use idr::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};

/// Runs the `idr` binary: (success, stdout, stderr).
pub fn idr(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_idr"))
        .args(args)
        .output()
        .expect("idr runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The tests' data folder: `$IDR_DATA`, or `../shared/data` seen from the repository root. A
/// missing folder fails the test in one line naming the variable.
pub fn shared_data() -> PathBuf {
    data_folder(std::env::var_os("IDR_DATA")).unwrap_or_else(|msg| panic!("{msg}"))
}

/// The data folder `idr_data` (the value of IDR_DATA) names, or the default; an error when it
/// is not a folder.
pub fn data_folder(idr_data: Option<std::ffi::OsString>) -> Result<PathBuf, String> {
    let (dir, from) = match idr_data {
        Some(dir) => (PathBuf::from(dir), "IDR_DATA"),
        None => (
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"),
            "the default (IDR_DATA unset)",
        ),
    };
    if dir.is_dir() {
        Ok(dir)
    } else {
        Err(format!(
            "test data folder {} ({from}) not found: set IDR_DATA to the folder holding \
             dtu_scan65, nerf_synthetic_lego and meshes/",
            dir.display()
        ))
    }
}

pub fn dtu() -> PathBuf {
    shared_data().join("dtu_scan65")
}

pub fn lego() -> PathBuf {
    shared_data().join("nerf_synthetic_lego")
}

/// SplitMix64: deterministic, seedable, good enough for test inputs.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn vec3(&mut self, lo: f64, hi: f64) -> DVec3 {
        DVec3::new(
            self.uniform(lo, hi),
            self.uniform(lo, hi),
            self.uniform(lo, hi),
        )
    }

    /// A random rotation (normalised random quaternion).
    pub fn rotation(&mut self) -> DMat3 {
        let q = DQuat::from_xyzw(
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
        );
        DMat3::from_quat(q.normalize())
    }
}

use idr::camera::{Camera, Pose};
use idr::data::{Grid, View};

/// `n` small views of the unit sphere's region from cameras on a circle of radius 3 at
/// height 1, looking at the origin; the image is a colour ramp and the mask a centred disc.
pub fn ring_views(n: usize, width: u32, height: u32) -> Vec<View> {
    (0..n)
        .map(|i| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            let centre = DVec3::new(3.0 * a.cos(), 3.0 * a.sin(), 1.0);
            let pose = Pose::look_at(centre, DVec3::ZERO, DVec3::Z).expect("valid pose");
            let f = width as f64;
            let camera = Camera::from_intrinsics(
                f,
                f,
                (width as f64 - 1.0) / 2.0,
                (height as f64 - 1.0) / 2.0,
                0.0,
                pose,
            );
            let mut image = Grid::filled(width, height, [0.0f32; 3]);
            let mut mask = Grid::filled(width, height, false);
            for row in 0..height {
                for col in 0..width {
                    let k = (row * width + col) as usize;
                    image.data[k] = [
                        col as f32 / width as f32,
                        row as f32 / height as f32,
                        (i as f32 / n as f32),
                    ];
                    let (dx, dy) = (
                        col as f64 - width as f64 / 2.0,
                        row as f64 - height as f64 / 2.0,
                    );
                    mask.data[k] = dx * dx + dy * dy < (height as f64 / 3.0).powi(2);
                }
            }
            View {
                name: format!("{i:06}"),
                image,
                mask: Some(mask),
                camera,
            }
        })
        .collect()
}

/// The f32 copy of `net` ([`idr::field::inference::SdfInference`]) against its burn forward
/// at `points`: f and z to 2e-5 of 1 + |value|, ∇ₓf to 1e-4 of its largest component, and the
/// f-only path of tracing the same f.
pub fn assert_inference_matches(
    net: &idr::field::sdf::SdfNetwork,
    points: &[DVec3],
    device: &burn::tensor::Device,
) {
    use burn::tensor::{Tensor, TensorData};
    let values =
        |t: Tensor<2>| -> Vec<f64> { t.into_data().convert::<f64>().try_to_vec().unwrap() };
    let inference = idr::field::inference::SdfInference::from_network(net);
    let flat: Vec<f64> = points.iter().flat_map(|p| p.to_array()).collect();
    let x = Tensor::<2>::from_data(TensorData::new(flat, [points.len(), 3]), device);
    let out = net.forward_with_gradient(x);
    let (f, z, g) = (
        values(out.sdf),
        values(out.feature),
        values(out.gradient.unwrap()),
    );
    let e = inference.evaluate(points, true, true);
    let width = inference.feature_size();
    let g_scale = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in 0..points.len() {
        assert!(
            (f64::from(e.sdf[i]) - f[i]).abs() < 2e-5 * (1.0 + f[i].abs()),
            "f at {i}: {} vs {}",
            e.sdf[i],
            f[i]
        );
        for j in 0..3 {
            let exact = g[3 * i + j];
            assert!(
                (f64::from(e.gradient[i][j]) - exact).abs() < 1e-4 * g_scale,
                "∇f at {i}: {:?} vs {exact}",
                e.gradient[i]
            );
        }
        for k in 0..width {
            let exact = z[width * i + k];
            assert!(
                (f64::from(e.feature[width * i + k]) - exact).abs() < 2e-5 * (1.0 + exact.abs())
            );
        }
    }
    let only = inference.sdf(points);
    assert!(only
        .iter()
        .zip(&e.sdf)
        .all(|(a, b)| (a - f64::from(*b)).abs() < 1e-6));
}

/// `idr synth`'s settings for an exact scene (shadows, no PSF, no noise) of `views` views of
/// w × h.
pub fn exact_synth(
    views: usize,
    layout: idr::synth::CameraLayout,
    (width, height): (u32, u32),
    albedo: idr::synth::AlbedoPattern,
    light: idr::raster::Light,
) -> idr::synth::SynthSettings {
    idr::synth::SynthSettings {
        views,
        layout,
        width,
        height,
        albedo,
        light,
        light_frame: idr::raster::LightFrame::World,
        shadows: true,
        psf: 0.0,
        noise: 0.0,
        seed: 0,
    }
}

/// A tiny network config for gradient checks: 4-d feature, SDF 4 × 32 with a skip at layer 2
/// and 2 octaves, appearance 1 × 16; validated.
pub fn tiny_config() -> idr::config::RunConfig {
    let mut config = idr::config::RunConfig {
        feature_size: 4,
        ..idr::config::RunConfig::default()
    };
    config.sdf.hidden = vec![32; 4];
    config.sdf.skip_in = vec![2];
    config.sdf.multires = 2;
    config.appearance.hidden = vec![16];
    config.validate().unwrap();
    config
}

pub fn sky_torus_scene() -> idr::data::Scene {
    raycast_scene(
        AnalyticShape::Torus {
            major: 0.5,
            minor: 0.2,
        },
        &RaycastSettings {
            views: 16,
            width: 32,
            height: 24,
            ..RaycastSettings::default()
        },
    )
}

/// A sky: a colour that varies with the direction of the ray.
pub fn sky(dir: DVec3) -> [f32; 3] {
    let c = DVec3::splat(0.5) + 0.4 * dir;
    [c.x as f32, c.y as f32, c.z as f32]
}

/// The scene with the sky behind the object (outside its masks), then its masks removed.
pub fn torus_under_a_sky() -> idr::data::Scene {
    let mut scene = sky_torus_scene();
    for view in &mut scene.views {
        let mask = view.mask.take().expect("ray-cast scenes have masks");
        let w = view.image.width;
        for (p, rgb) in view.image.data.iter_mut().enumerate() {
            let (col, row) = (p as u32 % w, p as u32 / w);
            if !mask.get(col, row) {
                let dir = view
                    .camera
                    .ray_direction(DVec2::new(col as f64, row as f64));
                *rgb = sky(dir);
            }
        }
    }
    scene
}

/// A tensor's values as f64.
pub fn values<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_to_vec().unwrap()
}

/// A rows × `cols` f64 tensor from its values, row-major.
pub fn t2(v: Vec<f64>, cols: usize, d: &burn::tensor::Device) -> burn::tensor::Tensor<2> {
    let n = v.len() / cols;
    burn::tensor::Tensor::<2>::from_data(burn::tensor::TensorData::new(v, [n, cols]), d)
}

/// A small grid with hashed fine levels (T = 2⁸ < (N_l + 1)³ from N_l = 7 on) and large
/// random entries, so that the grid, not the MLP's x input, shapes f.
pub fn grid_network_config(geometric_init: bool) -> idr::config::SdfNetworkConfig {
    use idr::config::{HashGridConfig, SdfEncoding, SdfNetworkConfig};
    SdfNetworkConfig {
        encoding: SdfEncoding::Hashgrid,
        hashgrid: HashGridConfig {
            levels: 4,
            features: 2,
            log2_table_size: 8,
            base_resolution: 4,
            max_resolution: 32,
            start_levels: 4,
            init_range: if geometric_init { 1e-4 } else { 0.5 },
            ..HashGridConfig::default()
        },
        hidden: vec![32, 32],
        skip_in: vec![],
        beta: 10.0,
        geometric_init,
        weight_norm: true,
        ..SdfNetworkConfig::default()
    }
}
