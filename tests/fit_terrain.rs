//! Seed 000's second case, the terrain (`idr fit --root grid`): a fractal height field with a
//! painted albedo, fitted from the flat square, recovers its heights and its albedo; `idr fit`
//! with the grid root writes its outputs and refuses a closed start (`--init hull`).

mod common;

use glam::DVec3;
use idr::fit::gauss_newton::GaussNewtonSettings;
use idr::fit::init::{flat_half_width_from_masks, flat_positions};
use idr::fit::likelihood::{observations, Observation};
use idr::fit::map::{fit_surface, initial_state, FitSettings, PriorModel};
use idr::fit::state::{AlbedoModel, FitRoot};
use idr::mesh::bvh::Bvh;
use idr::mesh::fractal::{fractal_surface, FractalShape};
use idr::mesh::prior::FractalPrior;
use idr::mesh::TriMesh;
use idr::raster::Light;
use idr::synth::{synthesize, AlbedoPattern, CameraLayout};

/// The terrain's prior: rough enough that its relief spans a few pixels of the test images.
const TERRAIN: FractalPrior = FractalPrior {
    hurst: 0.8,
    sigma: 0.15,
    tau: 0.0,
};

const PATTERN: AlbedoPattern = AlbedoPattern::Waves;

fn light() -> Light {
    Light {
        direction: DVec3::new(0.3, -0.5, 0.8).normalize(),
        ambient: 0.3,
        direct: 0.7,
    }
}

/// A fractal terrain (levels of detail `levels`) with the painted albedo, seen by `views` DTU-like
/// cameras of w × h from above; the truth in the scene's normalised space.
fn terrain_scene(levels: usize, views: usize, (w, h): (u32, u32)) -> (Vec<Observation>, TriMesh) {
    let (srm, positions) = fractal_surface(FractalShape::Terrain, &TERRAIN, levels, 5);
    let mesh = srm.mesh(&positions);
    let settings = common::exact_synth(views, CameraLayout::Dtu, (w, h), PATTERN, light());
    let scene = synthesize(&mesh, &settings).expect("synth");
    let truth = mesh.transformed(&scene.scale_mat.inverse());
    (observations(&scene.views), truth)
}

/// RMS over `positions` of the height error (z minus the truth's height straight below or
/// above), and RMS of the albedo error against the painted albedo at that truth point, over the
/// interior vertices: |x|, |y| < 80% of the flat start's half-width `w` (the outer ring is seen
/// only at the silhouettes, where its albedo is poorly determined).
fn height_and_albedo_errors(
    positions: &[DVec3],
    albedo: &[[f64; 3]],
    truth: &TriMesh,
    w: f64,
) -> (f64, f64, usize) {
    let bvh = Bvh::new(truth);
    let (mut height, mut colour, mut n) = (0.0, 0.0, 0);
    for (p, a) in positions.iter().zip(albedo) {
        if p.x.abs().max(p.y.abs()) >= 0.8 * w {
            continue;
        }
        let top = DVec3::new(p.x, p.y, 10.0);
        let Some(hit) = bvh.first_hit(top, -DVec3::Z, 20.0) else {
            continue;
        };
        let q = top - hit.t * DVec3::Z;
        height += (p.z - q.z).powi(2);
        let painted = PATTERN.albedo(q);
        colour += (0..3).map(|c| (a[c] - painted[c]).powi(2)).sum::<f64>() / 3.0;
        n += 1;
    }
    (
        (height / n.max(1) as f64).sqrt(),
        (colour / n.max(1) as f64).sqrt(),
        n,
    )
}

#[test]
fn terrain_with_painted_albedo_is_recovered_from_the_flat_square() {
    let (obs, truth) = terrain_scene(2, 8, (48, 36));
    let relief = truth.positions.iter().map(|p| p.z).fold(f64::MIN, f64::max)
        - truth.positions.iter().map(|p| p.z).fold(f64::MAX, f64::min);
    let meshes = FitRoot::Grid.level_meshes(1);
    let w = flat_half_width_from_masks(&obs).unwrap();
    let start = initial_state(flat_positions(&meshes[1], w), [0.5; 3], light(), &obs);
    let (start_height, start_albedo, seen) =
        height_and_albedo_errors(&start.positions, &start.albedo, &truth, w);
    assert!(
        seen > 40,
        "the flat start's interior lies over the terrain: {seen} of 81"
    );
    let settings = FitSettings {
        root: FitRoot::Grid,
        levels: (1, 2),
        albedo: AlbedoModel::Vertex,
        calibrate_light: false,
        calibrate_cameras: false,
        calibrate_centres: None,
        albedo_smoothness: None,
        prior: FractalPrior {
            tau: 0.05,
            ..TERRAIN
        },
        prior_model: PriorModel::Given,
        normaliser: true,
        noise: None,
        psf: 0.0,
        shadows: true,
        solver: GaussNewtonSettings {
            max_iterations: 8,
            ..GaussNewtonSettings::default()
        },
        time_limit: None,
        probing: None,
    };
    let outcome = fit_surface(&obs, start.clone(), &settings, |_, _, _| {}).expect("fit");
    let (height, albedo, seen) =
        height_and_albedo_errors(&outcome.state.positions, &outcome.state.albedo, &truth, w);
    eprintln!(
        "relief {relief:.4}, half-width {w:.4}: RMS height {start_height:.4} -> {height:.4}, \
         RMS albedo {start_albedo:.4} -> {albedo:.4} over {seen} vertices; notes {:?}",
        outcome.notes
    );
    assert_eq!(
        outcome.state.positions.len(),
        289,
        "the fit reached level 2"
    );
    assert!(
        height < 0.8 * start_height,
        "RMS height error {height} (flat start {start_height}, relief {relief})"
    );
    // The per-vertex albedo at 48×36 pixels, without an albedo prior, is the fit's least
    // determined part: changes of the renderer at the rounding level (how pieces are split)
    // moved it between 0.137 and 0.176 (height 0.031–0.039) in four variants measured.
    assert!(
        albedo < 0.9 * start_albedo && albedo < 0.19,
        "RMS albedo error {albedo} (start {start_albedo})"
    );
    // With the albedo smoothness prior at the pattern's own variation across an edge
    // (0.35 · 3 · ~0.1): measured 0.147 -> 0.049, heights 0.031 -> 0.033.
    let smooth = FitSettings {
        albedo_smoothness: Some(0.1),
        ..settings
    };
    let outcome = fit_surface(&obs, start, &smooth, |_, _, _| {}).expect("fit");
    let (smooth_height, smooth_albedo, _) =
        height_and_albedo_errors(&outcome.state.positions, &outcome.state.albedo, &truth, w);
    assert!(
        smooth_albedo < 0.6 * albedo && smooth_albedo < 0.1,
        "RMS albedo error {smooth_albedo} with the smoothness prior, {albedo} without"
    );
    assert!(
        smooth_height < 0.8 * start_height,
        "RMS height error {smooth_height} with the smoothness prior"
    );
}

#[test]
fn fit_command_on_the_grid_root_with_adaptive_prior_writes_an_open_mesh_and_refuses_a_closed_start()
{
    let dir = common::tempdir().expect("temporary folder");
    let scene = dir.path().join("scene");
    let s = scene.to_str().unwrap();
    let run = common::idr;
    let (ok, _, err) = run(&[
        "synth", "--shape", "terrain", "--levels", "2", "--views", "3", "--res", "32x24",
        "--sigma", "0.15", "--out", s,
    ]);
    assert!(ok, "{err}");
    let refused = dir.path().join("refused");
    let (ok, _, err) = run(&[
        "fit",
        "--data",
        s,
        "--root",
        "grid",
        "--init",
        "hull",
        "--out",
        refused.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("--init hull") && err.contains("--root grid") && err.contains("flat"),
        "{err}"
    );
    let (ok, _, err) = run(&[
        "fit",
        "--data",
        s,
        "--init",
        "flat",
        "--out",
        refused.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("--init flat") && err.contains("--root icosahedron"),
        "{err}"
    );
    let fit = dir.path().join("fit");
    let (ok, stdout, err) = run(&[
        "fit",
        "--data",
        s,
        "--root",
        "grid",
        "--albedo",
        "vertex",
        "--levels",
        "1..2",
        "--iterations",
        "1",
        "--prior",
        "adaptive",
        "--out",
        fit.to_str().unwrap(),
    ]);
    assert!(ok, "{stdout}\n{err}");
    assert!(stdout.contains("init: flat square"), "{stdout}");
    assert!(stdout.contains("uncertainty: posterior σ"), "{stdout}");
    // The adaptive prior: estimated for level 2 (from level 1's details) and from the result.
    assert!(
        stdout.contains("prior estimated for level 2") && stdout.contains("per root face"),
        "{stdout}"
    );
    assert!(
        stdout.contains("prior estimated from the result"),
        "{stdout}"
    );
    let mesh = idr::mesh::ply::read_ply(&fit.join("mesh.ply")).unwrap();
    assert_eq!(mesh.positions.len(), 289, "the level-2 grid");
    assert!(
        !idr::mesh::topology::is_closed(&mesh),
        "the terrain stays open"
    );
    let calibration: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fit.join("calibration.json")).unwrap())
            .unwrap();
    assert_eq!(calibration["root"], "grid");
    assert_eq!(calibration["prior"]["model"], "adaptive");
    let estimates = calibration["prior"]["estimates"].as_array().unwrap();
    assert_eq!(estimates.len(), 2, "{estimates:?}");
    assert_eq!(estimates[0]["region_sigma"].as_array().unwrap().len(), 32);
    let log = std::fs::read_to_string(fit.join("log.csv")).unwrap();
    assert!(
        log.lines().next().unwrap().contains(",hurst,sigma_s,"),
        "{log}"
    );
}
