//! Seed 000's MAP fit (`idr::fit`): derivatives of the data term against finite differences, the
//! uncertainty against the dense inverse, and fits of small synthetic scenes made by the exact
//! renderer (asteroid from a sphere, light calibration), plus `idr fit`'s errors.

mod common;

use glam::{DMat4, DVec3};
use idr::fit::gauss_newton::{Energy, GaussNewtonSettings, Problem, Stop};
use idr::fit::init::{sphere_positions, sphere_radius_from_masks};
use idr::fit::likelihood::{fix_light_to_cameras, observations, ImageModel, Observation};
use idr::fit::map::{fit_surface, initial_state, FitSettings, PriorModel};
use idr::fit::state::{level_meshes, AlbedoModel, FitRoot, Unknowns};
use idr::fit::uncertainty::{normal_sigma, ProbingSettings};
use idr::mesh::bvh::Bvh;
use idr::mesh::fractal::{fractal_surface, FractalShape};
use idr::mesh::measure::{bounding_sphere, vertex_normals};
use idr::mesh::prior::FractalPrior;
use idr::mesh::subdivision::icosahedron;
use idr::mesh::TriMesh;
use idr::raster::{Light, LightFrame};
use idr::synth::{synthesize, AlbedoPattern, CameraLayout, SynthSettings};

const PRIOR: FractalPrior = FractalPrior {
    hurst: 0.8,
    sigma: 0.05,
    tau: 0.05,
};

fn light() -> Light {
    Light {
        direction: DVec3::new(0.3, -0.5, 0.8).normalize(),
        ambient: 0.3,
        direct: 0.7,
    }
}

/// A fractal asteroid (world = its own coordinates) rendered into `views` views of w × h, and
/// the truth in the scene's normalised space.
fn asteroid_scene(levels: usize, views: usize, size: (u32, u32)) -> (Vec<Observation>, TriMesh) {
    asteroid_scene_of(&PRIOR, levels, views, size, LightFrame::World)
}

/// `idr synth --light-frame camera`'s default light (camera frame: a 35° phase angle).
fn camera_light() -> Light {
    Light {
        direction: idr::fit::light_file::CAMERA_FRAME_DIRECTION,
        ..light()
    }
}

/// [`asteroid_scene`] of an asteroid sampled from `prior`, lit by [`light`] fixed in the world
/// or [`camera_light`] fixed in every camera (then the observations know their light).
fn asteroid_scene_of(
    prior: &FractalPrior,
    levels: usize,
    views: usize,
    (w, h): (u32, u32),
    light_frame: LightFrame,
) -> (Vec<Observation>, TriMesh) {
    let (srm, positions) = fractal_surface(FractalShape::Asteroid, prior, levels, 7);
    let mesh = srm.mesh(&positions);
    let light = match light_frame {
        LightFrame::World => light(),
        LightFrame::Camera => camera_light(),
    };
    let mut settings = common::exact_synth(
        views,
        CameraLayout::Full,
        (w, h),
        AlbedoPattern::Constant,
        light,
    );
    settings.light_frame = light_frame;
    let scene = synthesize(&mesh, &settings).expect("synth");
    let inverse: DMat4 = scene.scale_mat.inverse();
    let truth = TriMesh::new(
        mesh.positions
            .iter()
            .map(|&p| inverse.transform_point3(p))
            .collect(),
        mesh.faces.clone(),
    );
    let mut obs = observations(&scene.views);
    if light_frame == LightFrame::Camera {
        fix_light_to_cameras(&mut obs, &light);
    }
    (obs, truth)
}

/// Two-sided RMS distance between `mesh` and `truth` (each one's vertices to the other's
/// surface), relative to the truth's bounding radius.
fn rms_distance(mesh: &TriMesh, truth: &TriMesh) -> f64 {
    let one_side = |from: &TriMesh, to: &TriMesh| {
        let bvh = Bvh::new(to);
        from.positions
            .iter()
            .map(|&p| bvh.closest_point(p).expect("a face").distance.powi(2))
            .sum::<f64>()
            / from.positions.len() as f64
    };
    (0.5 * (one_side(mesh, truth) + one_side(truth, mesh))).sqrt()
        / bounding_sphere(&truth.positions).radius
}

/// A mesh's positions in the normalised space `idr::synth` gives its scene.
fn normalised(world: &TriMesh) -> Vec<DVec3> {
    let sphere = bounding_sphere(&world.positions);
    world
        .positions
        .iter()
        .map(|&p| (p - sphere.centre) / (sphere.radius * idr::synth::SPHERE_MARGIN))
        .collect()
}

fn settings(levels: (usize, usize)) -> FitSettings {
    FitSettings {
        root: FitRoot::Icosahedron,
        levels,
        albedo: AlbedoModel::Constant,
        calibrate_light: false,
        calibrate_cameras: false,
        calibrate_centres: None,
        albedo_smoothness: None,
        prior: PRIOR,
        prior_model: PriorModel::Given,
        normaliser: true,
        noise: None,
        psf: 0.0,
        shadows: true,
        solver: GaussNewtonSettings::default(),
        time_limit: None,
        probing: None,
    }
}

#[test]
fn data_gradient_from_the_sparse_jacobian_matches_finite_differences() {
    let (obs, _) = asteroid_scene(2, 3, (40, 30));
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let mut state = initial_state(sphere_positions(&meshes[1], 0.8), [0.6; 3], light(), &obs);
    // A bumpy start, so that occlusion and shadows are in play, and off the symmetric places
    // where an edge would lie exactly on a pixel boundary (a vertex on the optical axis: there
    // the pose derivative is that of a degenerate configuration).
    let mut rng = common::Rng::new(2);
    for (i, p) in state.positions.iter_mut().enumerate() {
        *p *= 1.0 + 0.08 * ((i * 7 % 5) as f64 - 2.0) / 2.0;
        *p += 0.01
            * DVec3::new(
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
            );
    }
    let image = ImageModel {
        noise: 0.05,
        psf: 0.7,
        shadows: true,
    };
    let unknowns = Unknowns {
        vertices: state.positions.len(),
        albedo: AlbedoModel::Constant,
        light: true,
        cameras: obs.len(),
        centres: obs.len(),
    };
    let faces = &meshes[1].faces[1];
    let (r, j) = image.linearise(faces, &state, &obs, &unknowns);
    let gradient = j.mul_transpose(&r);
    let energy = |delta: &[f64]| {
        let s = unknowns.apply(&state, delta);
        image.data_fit(faces, &s, &obs).energy(image.noise)
    };
    let e0 = image.data_fit(faces, &state, &obs).energy(image.noise);
    assert!((0.5 * r.iter().map(|v| v * v).sum::<f64>() - e0).abs() < 1e-9 * e0);
    let h = 1e-6;
    let mut checked = 0;
    // Positions, the constant albedo, the light direction, the three views' rotations and
    // centres.
    for k in [
        0, 4, 17, 30, 41, 60, 88, 125, 126, 127, 128, 129, 130, 132, 136, 140, 141, 145, 149,
    ] {
        let (mut plus, mut minus) = (vec![0.0; unknowns.count()], vec![0.0; unknowns.count()]);
        plus[k] = h;
        minus[k] = -h;
        let fd = (energy(&plus) - energy(&minus)) / (2.0 * h);
        assert!(
            (fd - gradient[k]).abs() <= 1e-4 * (1.0 + gradient[k].abs()),
            "unknown {k}: finite difference {fd} vs Jᵀr {}",
            gradient[k]
        );
        checked += usize::from(gradient[k] != 0.0);
    }
    assert!(
        checked >= 10,
        "most probed unknowns move the image: {checked}"
    );
}

/// Inverts a small symmetric positive definite matrix (Cholesky).
fn dense_inverse(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = a.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for k in 0..=i {
            let s: f64 = a[i][k] - (0..k).map(|m| l[i][m] * l[k][m]).sum::<f64>();
            l[i][k] = if i == k { s.sqrt() } else { s / l[k][k] };
        }
    }
    (0..n)
        .map(|c| {
            // Solve L Lᵀ x = e_c.
            let mut y = vec![0.0; n];
            for i in 0..n {
                let e = if i == c { 1.0 } else { 0.0 };
                y[i] = (e - (0..i).map(|m| l[i][m] * y[m]).sum::<f64>()) / l[i][i];
            }
            let mut x = vec![0.0; n];
            for i in (0..n).rev() {
                x[i] = (y[i] - (i + 1..n).map(|m| l[m][i] * x[m]).sum::<f64>()) / l[i][i];
            }
            x
        })
        .collect()
}

#[test]
fn probed_uncertainty_matches_the_dense_inverse_on_a_small_mesh() {
    let (obs, truth) = asteroid_scene(2, 6, (40, 30));
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let (problem, state) = sphere_problem(&meshes[1], &obs);
    let (j_data, j_prior, _) = problem.linearise(&state).unwrap();
    let faces = problem.faces();
    let normals = vertex_normals(&TriMesh::new(state.positions.clone(), faces.to_vec()));
    let n = problem.unknowns.count();
    let mut dense = vec![vec![0.0; n]; n];
    for j in [&j_data, &j_prior] {
        for (i, row) in j.to_dense().iter().enumerate() {
            let _ = i;
            for a in 0..n {
                if row[a] == 0.0 {
                    continue;
                }
                for b in 0..n {
                    dense[a][b] += row[a] * row[b];
                }
            }
        }
    }
    let inverse = dense_inverse(&dense);
    let exact: Vec<f64> = (0..state.positions.len())
        .map(|v| {
            let s: f64 = (0..3)
                .flat_map(|a| (0..3).map(move |b| (a, b)))
                .map(|(a, b)| normals[v][a] * inverse[3 * v + a][3 * v + b] * normals[v][b])
                .sum();
            s.sqrt()
        })
        .collect();
    let probed = normal_sigma(
        &[&j_data, &j_prior],
        &problem.unknowns,
        faces,
        &normals,
        &ProbingSettings {
            draws: 8,
            ..ProbingSettings::default()
        },
    );
    let mut worst: f64 = 0.0;
    for (p, e) in probed.iter().zip(&exact) {
        worst = worst.max((p - e).abs() / e);
    }
    assert!(
        worst < 0.1,
        "probed σ within 10% of the dense inverse's: worst {worst}"
    );
    let spread =
        exact.iter().cloned().fold(0.0, f64::max) / exact.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 1.2, "σ varies over the surface: max/min {spread}");
    drop(truth);
}

#[test]
fn coarse_to_fine_fit_recovers_an_asteroid_from_a_sphere() {
    let (obs, truth) = asteroid_scene(3, 6, (40, 30));
    let mut s = settings((1, 2));
    s.solver.max_iterations = 5;
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let r = sphere_radius_from_masks(&obs).unwrap();
    let start = initial_state(sphere_positions(&meshes[1], r), [0.5; 3], light(), &obs);
    let start_error = rms_distance(&meshes[1].mesh(&start.positions), &truth);
    let mut energies = Vec::new();
    let outcome = fit_surface(&obs, start, &s, |row, _, _| {
        energies.push((row.level, row.energy.total))
    })
    .expect("fit");
    let error = rms_distance(&outcome.mesh.mesh(&outcome.state.positions), &truth);
    assert!(
        error < 0.6 * start_error && error < 0.03,
        "RMS distance {error} (sphere: {start_error})"
    );
    for pair in energies.windows(2) {
        if pair[0].0 == pair[1].0 {
            assert!(
                pair[1].1 < pair[0].1,
                "energy falls within a level: {energies:?}"
            );
        }
    }
    assert_eq!(energies.last().unwrap().0, 2, "the fit reached level 2");
    assert!(
        (outcome.state.albedo[0][0] - 0.7).abs() < 0.05,
        "albedo {:?}",
        outcome.state.albedo[0]
    );
}

#[test]
fn an_asteroid_lit_from_every_side_is_recovered_to_one_percent_of_its_radius() {
    // Seed 000's first case with the light turning with the views (a rotating asteroid seen at
    // one phase angle): every side is lit in some view, so photometry constrains all of it.
    let (obs, truth) = asteroid_scene_of(&PRIOR, 3, 8, (64, 48), LightFrame::Camera);
    let mut s = settings((1, 3));
    s.solver.max_iterations = 6;
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let r = sphere_radius_from_masks(&obs).unwrap();
    let start = initial_state(sphere_positions(&meshes[1], r), [0.5; 3], light(), &obs);
    let start_error = rms_distance(&meshes[1].mesh(&start.positions), &truth);
    let outcome = fit_surface(&obs, start, &s, |_, _, _| {}).expect("fit");
    let error = rms_distance(&outcome.mesh.mesh(&outcome.state.positions), &truth);
    assert!(
        error < 0.01,
        "RMS distance {error} of the radius (sphere: {start_error})"
    );
}

#[test]
fn estimate_prior_gives_the_generating_hurst_exponent_of_an_asteroid() {
    let generating = FractalPrior {
        hurst: 0.7,
        ..PRIOR
    };
    let (obs, truth) = asteroid_scene_of(&generating, 3, 6, (40, 30), LightFrame::World);
    let mut s = settings((1, 2));
    s.prior_model = PriorModel::Estimated;
    s.solver.max_iterations = 5;
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let r = sphere_radius_from_masks(&obs).unwrap();
    let start = initial_state(sphere_positions(&meshes[1], r), [0.5; 3], light(), &obs);
    let mut rows = Vec::new();
    let outcome = fit_surface(&obs, start, &s, |row, _, _| {
        rows.push((row.level, row.hurst, row.sigma))
    })
    .expect("fit");
    // The truth's own estimate (its three levels), what a perfect fit would give.
    let (srm, p) = fractal_surface(FractalShape::Asteroid, &generating, 3, 7);
    let own = idr::mesh::prior_estimate::estimate_prior(
        &idr::mesh::prior_estimate::normal_details(&srm, &p, 3),
        None,
        0.5,
        &Default::default(),
    )
    .unwrap();
    drop(truth);
    // Level 2 is solved with the σ of level 1's details (H kept: one level spans one scale).
    let (level, at_two) = &outcome.estimates[0];
    assert_eq!(*level, 2);
    assert!(!at_two.hurst_estimated && at_two.hurst == PRIOR.hurst);
    assert!(rows
        .iter()
        .any(|&(l, h, sg)| l == 2 && h == PRIOR.hurst && sg == at_two.sigma));
    let (_, fitted) = outcome.estimates.last().unwrap();
    assert!(fitted.hurst_estimated, "{fitted:?}");
    // The estimator given the truth's three levels is within the issue's 0.1; the fit's two
    // levels at 40×30 pixels are not (measured: H = 0.44, the level-2 details are partly
    // fitting error), so this scene bounds the error at 0.35.
    assert!((own.hurst - generating.hurst).abs() < 0.1, "{own:?}");
    assert!(
        (fitted.hurst - generating.hurst).abs() < 0.35,
        "fitted H {} (generating {}, the truth's own {})",
        fitted.hurst,
        generating.hurst,
        own.hurst
    );
}

#[test]
fn light_direction_started_ten_degrees_off_is_recovered() {
    let (srm, truth) = fractal_surface(FractalShape::Asteroid, &PRIOR, 2, 7);
    let (obs, _) = asteroid_scene(2, 6, (40, 30));
    // The scene's normalised positions of the same surface.
    let positions = normalised(&srm.mesh(&truth));
    let true_light = light();
    let axis = true_light.direction.any_orthonormal_vector();
    let off = glam::DQuat::from_axis_angle(axis, 10f64.to_radians()) * true_light.direction;
    let mut s = settings((2, 2));
    s.calibrate_light = true;
    s.noise = Some(0.01);
    s.solver.max_iterations = 4;
    let start = initial_state(
        positions,
        [0.7; 3],
        Light {
            direction: off,
            ..true_light
        },
        &obs,
    );
    let outcome = fit_surface(&obs, start, &s, |_, _, _| {}).expect("fit");
    let angle = outcome
        .state
        .light
        .direction
        .angle_between(true_light.direction)
        .to_degrees();
    assert!(angle < 1.0, "light recovered to {angle}° (started 10° off)");
}

#[test]
fn fit_command_writes_its_outputs_and_refuses_bad_input() {
    let dir = common::tempdir().expect("temporary folder");
    let scene = dir.path().join("scene");
    let run = common::idr;
    let s = scene.to_str().unwrap();
    let (ok, _, err) = run(&[
        "synth", "--shape", "asteroid", "--levels", "2", "--views", "3", "--layout", "full",
        "--res", "32x24", "--albedo", "constant", "--out", s,
    ]);
    assert!(ok, "{err}");
    let fit = dir.path().join("fit");
    let f = fit.to_str().unwrap();
    let gt = scene.join("gt_mesh.ply");
    let (ok, stdout, err) = run(&[
        "fit",
        "--data",
        s,
        "--levels",
        "1..1",
        "--iterations",
        "2",
        "--calibrate",
        "cameras,centres",
        "--gt",
        gt.to_str().unwrap(),
        "--out",
        f,
    ]);
    assert!(ok, "{stdout}\n{err}");
    // The cameras' rotation corrections, one per view: small on a scene of exact cameras.
    let calibration: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fit.join("calibration.json")).unwrap())
            .unwrap();
    let corrections = calibration["camera_corrections"]
        .as_array()
        .expect("corrections");
    assert_eq!(corrections.len(), 3);
    for c in corrections {
        let angle = c["rotation_deg"].as_f64().unwrap();
        assert!(angle.is_finite() && angle < 2.0, "{c}");
        assert_eq!(c["camera_to_world"].as_array().unwrap().len(), 3);
        let shift = c["centre_shift"].as_array().expect("centre shift");
        let norm: f64 = shift.iter().map(|v| v.as_f64().unwrap().powi(2)).sum();
        assert!(norm.is_finite() && norm.sqrt() < 0.5, "{c}");
    }
    assert!(stdout.contains("init: sphere of radius"), "{stdout}");
    assert!(stdout.contains("uncertainty: posterior σ"), "{stdout}");
    for file in [
        "mesh.ply",
        "calibration.json",
        "log.csv",
        "eval.png",
        "uncertainty.png",
    ] {
        assert!(fit.join(file).is_file(), "{file} written");
    }
    let log = std::fs::read_to_string(fit.join("log.csv")).unwrap();
    let rows: Vec<&str> = log.lines().collect();
    assert!(rows[0].starts_with("iteration,seconds,level,energy"));
    assert!(rows.len() >= 2 && rows[1].split(',').count() == 14, "{log}");
    let header = std::fs::read(fit.join("mesh.ply")).unwrap();
    let header = String::from_utf8_lossy(&header[..300]);
    assert!(header.contains("property float sigma"), "{header}");
    let mesh = idr::mesh::ply::read_ply(&fit.join("mesh.ply")).unwrap();
    assert_eq!(mesh.positions.len(), 42);
    // The fitted mesh (albedo as colour) through `idr eval --exact`, which needs the photographs.
    let mesh_path = fit.join("mesh.ply");
    let m = mesh_path.to_str().unwrap();
    let (ok, _, err) = run(&["eval", m, "--exact"]);
    assert!(!ok && err.contains("--data"), "{err}");
    let json = dir.path().join("exact.json");
    let (ok, stdout, err) = run(&[
        "eval",
        m,
        "--exact",
        "--data",
        s,
        "--out",
        json.to_str().unwrap(),
    ]);
    assert!(
        ok && stdout.contains("exact render of the mesh"),
        "{stdout}\n{err}"
    );
    // The fit's folder is a starting surface for `idr train --init`; another folder is refused.
    use idr::train::init::SurfaceInit;
    assert!(matches!(SurfaceInit::parse(f), Ok(SurfaceInit::Mesh(p)) if p == fit.join("mesh.ply")));
    let refused = SurfaceInit::parse(s).err().unwrap_or_default();
    assert!(refused.contains("without mesh.ply"), "{refused}");
    // The visual hull as the start.
    let hull = dir.path().join("fit_hull");
    let (ok, stdout, err) = run(&[
        "fit",
        "--data",
        s,
        "--init",
        "hull",
        "--levels",
        "1..1",
        "--iterations",
        "1",
        "--no-uncertainty",
        "--out",
        hull.to_str().unwrap(),
    ]);
    assert!(
        ok && stdout.contains("init: visual hull"),
        "{stdout}\n{err}"
    );
    // An existing result is not overwritten unasked.
    let (ok, _, err) = run(&["fit", "--data", s, "--levels", "1..1", "--out", f]);
    assert!(!ok && err.contains("--overwrite"), "{err}");
    // A starting mesh that is not closed is refused, naming it.
    let open = dir.path().join("open.ply");
    let mut grid = idr::mesh::subdivision::square_grid(2);
    grid.colors = None;
    idr::mesh::ply::write_ply(&open, &grid, idr::mesh::ply::PlyEncoding::Ascii).unwrap();
    let other = dir.path().join("fit_open");
    // `idr fit --data s FLAGS --out other` fails, its error containing every one of `expected`.
    let refused = |flags: &[&str], expected: &[&str]| {
        let mut args = vec!["fit", "--data", s];
        args.extend_from_slice(flags);
        args.extend_from_slice(&["--out", other.to_str().unwrap()]);
        let (ok, _, err) = run(&args);
        assert!(
            !ok && expected.iter().all(|e| err.contains(e)),
            "{flags:?}: {err}"
        );
    };
    refused(
        &["--init", open.to_str().unwrap()],
        &["open.ply", "not closed"],
    );
    refused(&["--levels", "3..2"], &["FIRST <= LAST"]);
    refused(
        &["--calibrate", "centres", "--centre-sigma", "0"],
        &["--centre-sigma"],
    );
    refused(&["--albedo-smoothness", "0.1"], &["--albedo vertex"]);
}

#[test]
fn posterior_sigma_is_honest_and_larger_where_fewer_views_see() {
    // The truth at the fit's own level (no unresolved detail), noisy images, cameras above.
    let noise = 0.02;
    let (srm, truth_positions) = fractal_surface(FractalShape::Asteroid, &PRIOR, 2, 11);
    let world = srm.mesh(&truth_positions);
    let scene = synthesize(
        &world,
        &SynthSettings {
            views: 8,
            layout: CameraLayout::Dtu,
            width: 48,
            height: 36,
            albedo: AlbedoPattern::Constant,
            light: light(),
            light_frame: idr::raster::LightFrame::World,
            shadows: true,
            psf: 0.0,
            noise,
            seed: 3,
        },
    )
    .unwrap();
    let inverse = scene.scale_mat.inverse();
    let truth = TriMesh::new(
        world
            .positions
            .iter()
            .map(|&p| inverse.transform_point3(p))
            .collect(),
        world.faces.clone(),
    );
    let obs = observations(&scene.views);
    let mut s = settings((2, 2));
    s.noise = Some(noise);
    s.solver.max_iterations = 4;
    s.probing = Some(ProbingSettings::default());
    let start = initial_state(truth.positions.clone(), [0.7; 3], light(), &obs);
    let outcome = fit_surface(&obs, start, &s, |_, _, _| {}).expect("fit");
    let sigma = outcome.sigma.expect("σ computed");
    let fitted = outcome.mesh.mesh(&outcome.state.positions);
    let normals = vertex_normals(&fitted);
    let bvh = Bvh::new(&truth);
    // Signed normal error of each vertex seen by at least one view (the others are held by the
    // prior alone, and their σ is the prior's).
    let z: Vec<f64> = fitted
        .positions
        .iter()
        .zip(&normals)
        .zip(&sigma)
        .filter(|((p, _), _)| p.z > -0.2)
        .map(|((&p, n), &sv)| {
            let c = bvh.closest_point(p).unwrap();
            (p - c.point).dot(*n) / sv
        })
        .collect();
    let mean = z.iter().sum::<f64>() / z.len() as f64;
    let std = (z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / z.len() as f64).sqrt();
    assert!(
        (0.5..=2.0).contains(&std),
        "std of error/σ: {std} over {} vertices",
        z.len()
    );
    let mean_sigma = |keep: &dyn Fn(f64) -> bool| {
        let v: Vec<f64> = fitted
            .positions
            .iter()
            .zip(&sigma)
            .filter(|(p, _)| keep(p.z))
            .map(|(_, &s)| s)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (top, bottom) = (mean_sigma(&|z| z > 0.4), mean_sigma(&|z| z < -0.6));
    assert!(
        bottom > 1.5 * top,
        "σ below (seen by no camera) {bottom} vs above {top}"
    );
}

/// The level-2 asteroid's 6 views of `size`, its true positions (normalised) and the true
/// cameras, for calibration tests that perturb the observations' cameras.
fn asteroid_and_cameras(
    size: (u32, u32),
) -> (Vec<Observation>, Vec<DVec3>, Vec<idr::camera::Camera>) {
    let (srm, truth) = fractal_surface(FractalShape::Asteroid, &PRIOR, 2, 7);
    let (obs, _) = asteroid_scene(2, 6, size);
    let positions = normalised(&srm.mesh(&truth));
    let cameras = obs.iter().map(|o| o.camera).collect();
    (obs, positions, cameras)
}

#[test]
fn camera_rotations_perturbed_by_one_degree_are_recovered() {
    let (mut obs, positions, true_cameras) = asteroid_and_cameras((40, 30));
    let mut rng = common::Rng::new(4);
    for o in &mut obs {
        let axis = DVec3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        )
        .normalize();
        o.camera.pose = o
            .camera
            .pose
            .perturbed(1f64.to_radians() * axis, DVec3::ZERO);
    }
    let mut s = settings((2, 2));
    s.calibrate_cameras = true;
    s.noise = Some(0.01);
    s.solver.max_iterations = 4;
    let start = initial_state(positions, [0.7; 3], light(), &obs);
    let outcome = fit_surface(&obs, start, &s, |_, _, _| {}).expect("fit");
    for (view, (fitted, truth)) in outcome.state.cameras.iter().zip(&true_cameras).enumerate() {
        let before = idr::camera::rotation_angle_between(
            &obs[view].camera.pose.rotation,
            &truth.pose.rotation,
        )
        .to_degrees();
        let after =
            idr::camera::rotation_angle_between(&fitted.pose.rotation, &truth.pose.rotation)
                .to_degrees();
        assert!((before - 1.0).abs() < 1e-6, "perturbed by {before}°");
        assert!(
            after < 0.2,
            "view {view}: rotation error {after}° after calibration"
        );
        assert_eq!(
            fitted.pose.centre, obs[view].camera.pose.centre,
            "centres stay fixed"
        );
    }
}

#[test]
fn albedo_smoothness_gradient_matches_finite_differences() {
    let (obs, _) = asteroid_scene(2, 3, (32, 24));
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let (sphere, mut state) = sphere_problem(&meshes[1], &obs);
    let problem = Problem {
        unknowns: Unknowns {
            albedo: AlbedoModel::Vertex,
            ..sphere.unknowns
        },
        albedo_sigma: Some(0.1),
        ..sphere
    };
    let mut rng = common::Rng::new(9);
    for a in &mut state.albedo {
        *a = [0, 1, 2].map(|_| rng.uniform(0.3, 0.9));
    }
    let (_, j_prior, gradient) = problem.linearise(&state).unwrap();
    let energy = |k: usize, h: f64| {
        let mut delta = vec![0.0; problem.unknowns.count()];
        delta[k] = h;
        problem
            .energy(&problem.unknowns.apply(&state, &delta))
            .unwrap()
            .total
    };
    let without = Problem {
        albedo_sigma: None,
        ..problem
    };
    let (_, j_plain, _) = without.linearise(&state).unwrap();
    // 120 edges × 3 channels more prior rows.
    assert_eq!(j_prior.rows(), j_plain.rows() + 360);
    for v in [0, 7, 20, 41] {
        for c in 0..3 {
            let u = problem.unknowns.albedo(v, c) as usize;
            let h = 1e-6;
            let fd = (energy(u, h) - energy(u, -h)) / (2.0 * h);
            assert!(
                (fd - gradient[u]).abs() <= 1e-4 * (1.0 + gradient[u].abs()),
                "albedo {v}.{c}: finite difference {fd} vs ∇E {}",
                gradient[u]
            );
        }
    }
}

#[test]
fn camera_centres_shifted_by_three_percent_are_recovered() {
    let (mut obs, positions, true_cameras) = asteroid_and_cameras((48, 36));
    // Shifts of 0.1 normalised units (~3% of the camera distance), with no common part (a
    // common shift of every camera is the surface's own translation: the prior holds it).
    let mut rng = common::Rng::new(5);
    let mut shifts: Vec<DVec3> = (0..obs.len())
        .map(|_| rng.vec3(-1.0, 1.0).normalize() * 0.1)
        .collect();
    let mean = shifts.iter().sum::<DVec3>() / shifts.len() as f64;
    // The gradient of E with the centres' prior (and their data term) against central
    // differences of E, at centres away from the given ones.
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let (sphere, mut state) = sphere_problem(&meshes[1], &obs);
    let problem = Problem {
        unknowns: Unknowns {
            centres: obs.len(),
            ..sphere.unknowns
        },
        centre_sigma: Some(0.1),
        albedo_sigma: None,
        ..sphere
    };
    for (camera, s) in state.cameras.iter_mut().zip(&shifts) {
        camera.pose.centre += 0.5 * *s;
    }
    let (_, _, gradient) = problem.linearise(&state).unwrap();
    let energy = |k: usize, h: f64| {
        let mut delta = vec![0.0; problem.unknowns.count()];
        delta[k] = h;
        problem
            .energy(&problem.unknowns.apply(&state, &delta))
            .unwrap()
            .total
    };
    for view in 0..obs.len() {
        for k in 0..3 {
            let u = problem.unknowns.centre(view, k).unwrap() as usize;
            let h = 1e-6;
            let fd = (energy(u, h) - energy(u, -h)) / (2.0 * h);
            assert!(
                (fd - gradient[u]).abs() <= 1e-4 * (1.0 + gradient[u].abs()),
                "centre {view}.{k}: finite difference {fd} vs ∇E {}",
                gradient[u]
            );
        }
    }
    for (o, s) in obs.iter_mut().zip(&mut shifts) {
        *s -= mean;
        o.camera.pose = o.camera.pose.perturbed(DVec3::ZERO, *s);
    }
    // Centres alone: with the rotations estimated too, a sideways shift of a camera and a
    // turn of it move the image of a distant object almost alike (measured: 0.093 -> 0.055
    // with both, 0.093 -> 0.024 with the centres alone).
    let mut s = settings((2, 2));
    s.calibrate_centres = Some(0.2);
    s.noise = Some(0.01);
    s.solver.max_iterations = 6;
    let start = initial_state(positions, [0.7; 3], light(), &obs);
    let outcome = fit_surface(&obs, start, &s, |_, _, _| {}).expect("fit");
    let rms = |cams: &mut dyn Iterator<Item = DVec3>| {
        let d: Vec<f64> = cams.map(|c| c.length_squared()).collect();
        (d.iter().sum::<f64>() / d.len() as f64).sqrt()
    };
    let before = rms(&mut obs
        .iter()
        .zip(&true_cameras)
        .map(|(o, t)| o.camera.pose.centre - t.pose.centre));
    let after = rms(&mut outcome
        .state
        .cameras
        .iter()
        .zip(&true_cameras)
        .map(|(f, t)| f.pose.centre - t.pose.centre));
    assert!(
        after < 0.4 * before,
        "RMS centre error {after} after calibration, {before} before"
    );
}

#[test]
fn a_fit_out_of_time_stops_before_its_first_iteration_and_says_so() {
    let (obs, _) = asteroid_scene(2, 3, (32, 24));
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let start = initial_state(sphere_positions(&meshes[1], 0.8), [0.6; 3], light(), &obs);
    let mut rows = Vec::new();
    let outcome = fit_surface(
        &obs,
        start.clone(),
        &FitSettings {
            time_limit: Some(0.0),
            ..settings((1, 2))
        },
        |row, _, _| rows.push(row.iteration),
    )
    .unwrap();
    assert_eq!(rows, [0], "only the starting energy is logged");
    assert_eq!(outcome.state.positions, start.positions);
    assert!(
        outcome
            .notes
            .iter()
            .any(|n| n.contains("time limit 0 s: stopped at level 1")),
        "{:?}",
        outcome.notes
    );
}

/// The problem of `mesh` (an icosphere level) on `obs` (noise 0.02, constant albedo, fixed
/// light and cameras), and the centred sphere sized to the masks as its state.
fn sphere_problem<'a>(
    mesh: &'a idr::mesh::subdivision::SemiRegularMesh,
    obs: &'a [Observation],
) -> (Problem<'a>, idr::fit::state::FitState) {
    let r = sphere_radius_from_masks(obs).unwrap();
    let state = initial_state(sphere_positions(mesh, r), [0.7; 3], light(), obs);
    let problem = Problem {
        mesh,
        observations: obs,
        image: ImageModel {
            noise: 0.02,
            psf: 0.0,
            shadows: true,
        },
        prior: PRIOR,
        local_sigma: None,
        normaliser: true,
        unknowns: Unknowns {
            vertices: state.positions.len(),
            albedo: AlbedoModel::Constant,
            light: false,
            cameras: 0,
            centres: 0,
        },
        centre_sigma: None,
        albedo_sigma: None,
    };
    (problem, state)
}

#[test]
fn a_nan_residual_is_a_named_stop_and_at_the_start_one_clear_error() {
    let (obs, _) = asteroid_scene(2, 3, (32, 24));
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let (clean, state) = sphere_problem(&meshes[1], &obs);
    let energy = clean.energy(&state).unwrap();
    // A NaN where the render and the photograph meet (what a NaN render would give too).
    let mut bad = obs.clone();
    let p = bad[0].mask.iter().position(|&m| m).unwrap();
    bad[0].rgb[p][1] = f64::NAN;
    let broken = Problem {
        observations: &bad,
        ..sphere_problem(&meshes[1], &obs).0
    };
    let mut damping = 1e-2;
    let step = broken
        .iterate(
            &state,
            &energy,
            &mut damping,
            &GaussNewtonSettings::default(),
        )
        .unwrap();
    assert!(
        matches!(step.stop, Some(Stop::NonFinite { what }) if what.contains("gradient")),
        "{:?}",
        step.stop
    );
    assert_eq!(step.state, state, "the last good state is kept");
    let err = fit_surface(&bad, state, &settings((1, 1)), |_, _, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("starting surface") && err.contains("not finite"),
        "{err}"
    );
}

#[test]
fn a_surface_collapsing_at_the_next_level_ends_the_fit_with_the_last_good_mesh() {
    let (obs, _) = asteroid_scene(2, 3, (32, 24));
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let (_, mut start) = sphere_problem(&meshes[1], &obs);
    // Vertex 12 onto an end of its parent edge: level 1 is still defined, but level 2's edge
    // from that end to vertex 12 has zero length.
    let [a, _] = meshes[1].levels[0].edges[0];
    start.positions[12] = start.positions[a as usize];
    let mut s = settings((1, 2));
    s.solver.max_iterations = 0;
    let outcome = fit_surface(&obs, start.clone(), &s, |_, _, _| {}).expect("a named stop");
    assert_eq!(outcome.mesh.depth(), 1, "the fit ends with level 1");
    assert_eq!(outcome.state.positions, start.positions);
    assert!(
        matches!(&outcome.stops[..], [(2, Stop::Degenerate { why })] if why.contains("zero local scale")),
        "{:?}",
        outcome.stops
    );
    assert!(
        outcome.notes[0].contains("degenerate surface"),
        "{:?}",
        outcome.notes
    );
    // Collapsed from the start: one clear error naming the edge.
    start.positions[1] = start.positions[0];
    let err = fit_surface(&obs, start, &settings((1, 1)), |_, _, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("starting surface") && err.contains("zero local scale"),
        "{err}"
    );
}

#[test]
fn energy_rising_at_every_step_is_a_named_divergence_stop_at_the_damping_cap() {
    let (obs, _) = asteroid_scene(2, 3, (32, 24));
    let meshes = level_meshes(12, &icosahedron().faces, 1);
    let (problem, state) = sphere_problem(&meshes[1], &obs);
    let energy = problem.energy(&state).unwrap();
    // Every candidate is a rise against an energy far below the true one.
    let lowered = Energy {
        total: energy.total - 1e30,
        ..energy
    };
    let capped = GaussNewtonSettings {
        max_damping: 1.0,
        ..GaussNewtonSettings::default()
    };
    let mut damping = 1e-2;
    let step = problem
        .iterate(&state, &lowered, &mut damping, &capped)
        .unwrap();
    // λ = 0.01, 0.04, 0.16, 0.64 tried; 2.56 passes the cap.
    assert!(
        matches!(step.stop, Some(Stop::DampingCap { damping }) if (damping - 2.56).abs() < 1e-12),
        "{:?}",
        step.stop
    );
    assert_eq!(step.state, state);
    assert!(step
        .to_owned()
        .stop
        .unwrap()
        .to_string()
        .contains("diverging"));
    // Below the cap every retry fails: no decrease.
    let mut damping = 1e-2;
    let step = problem
        .iterate(
            &state,
            &lowered,
            &mut damping,
            &GaussNewtonSettings::default(),
        )
        .unwrap();
    assert_eq!(step.stop, Some(Stop::NoDecrease));
    assert!(damping > 1e-2 * 4f64.powi(6), "λ grew: {damping}");
}

#[test]
fn a_light_fixed_in_the_camera_frame_turns_with_each_view() {
    let (srm, positions) = fractal_surface(FractalShape::Asteroid, &PRIOR, 2, 7);
    let mesh = srm.mesh(&positions);
    let camera_light = camera_light();
    let mut settings = common::exact_synth(
        4,
        CameraLayout::Full,
        (40, 30),
        AlbedoPattern::Constant,
        camera_light,
    );
    settings.light_frame = idr::raster::LightFrame::Camera;
    let scene = synthesize(&mesh, &settings).expect("synth");
    let inverse = scene.scale_mat.inverse();
    let truth: Vec<DVec3> = positions
        .iter()
        .map(|&p| inverse.transform_point3(p))
        .collect();
    let mut obs = observations(&scene.views);
    let model = ImageModel {
        noise: 1.0,
        psf: 0.0,
        shadows: true,
    };
    let state = initial_state(truth, [0.7; 3], camera_light, &obs);
    // The same direction taken as a world light renders other images.
    let as_world = model.data_fit(&mesh.faces, &state, &obs).object_rms();
    idr::fit::likelihood::fix_light_to_cameras(&mut obs, &camera_light);
    for o in &obs {
        let d = o.light_direction.expect("a light per view");
        let seen = o.camera.pose.world_to_camera() * d;
        assert!((seen - camera_light.direction).length() < 1e-12, "{seen}");
    }
    // Per view, the truth reproduces the photographs (up to their 8-bit storage).
    let per_view = model.data_fit(&mesh.faces, &state, &obs).object_rms();
    assert!(per_view < 3e-3, "rms residual of the truth {per_view}");
    assert!(as_world > 20.0 * per_view, "{as_world} vs {per_view}");
    // One world light cannot be calibrated for per-view lights.
    let mut s = crate::settings((2, 2));
    s.calibrate_light = true;
    let err = fit_surface(&obs, state, &s, |_, _, _| {})
        .map(|_| ())
        .expect_err("refused")
        .to_string();
    assert!(err.contains("camera frame"), "{err}");
}

/// `idr synth ARGS --out DIR/name` in a new temporary folder (asserted to succeed): the
/// folder, and the scene's path.
fn synth_scene(name: &str, args: &[&str]) -> (common::TempDir, std::path::PathBuf) {
    let dir = common::tempdir().expect("temporary folder");
    let scene = dir.path().join(name);
    let mut all = vec!["synth"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--out", scene.to_str().unwrap()]);
    let (ok, _, err) = common::idr(&all);
    assert!(ok, "{err}");
    (dir, scene)
}

#[test]
fn idr_synth_light_frame_camera_is_written_read_and_not_calibrated() {
    let (dir, scene) = synth_scene(
        "scene",
        &[
            "--shape",
            "asteroid",
            "--levels",
            "1",
            "--views",
            "2",
            "--layout",
            "full",
            "--res",
            "24x18",
            "--albedo",
            "constant",
            "--light-frame",
            "camera",
        ],
    );
    let s = scene.to_str().unwrap();
    let run = common::idr;
    let light = idr::fit::light_file::read_light_file(&scene)
        .unwrap()
        .expect("light.json");
    assert_eq!(light.frame, idr::raster::LightFrame::Camera);
    assert_eq!(
        light.light.direction,
        idr::fit::light_file::CAMERA_FRAME_DIRECTION
    );
    let fit = dir.path().join("fit");
    let f = fit.to_str().unwrap();
    let (ok, _, err) = run(&[
        "fit",
        "--data",
        s,
        "--levels",
        "1..1",
        "--calibrate",
        "light",
        "--out",
        f,
    ]);
    assert!(!ok && err.contains("camera frame"), "{err}");
    let (ok, stdout, err) = run(&[
        "fit",
        "--data",
        s,
        "--levels",
        "1..1",
        "--iterations",
        "1",
        "--no-uncertainty",
        "--out",
        f,
    ]);
    assert!(
        ok && stdout.contains("in the camera frame"),
        "{stdout}\n{err}"
    );
    let calibration: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fit.join("calibration.json")).unwrap())
            .unwrap();
    assert_eq!(calibration["light"]["frame"], "camera");
    // A malformed frame names the file.
    std::fs::write(
        scene.join("light.json"),
        r#"{"direction": [0, 0, 1], "ambient": 0.3, "direct": 0.7, "frame": "sun"}"#,
    )
    .unwrap();
    let bad = idr::fit::light_file::read_light_file(&scene)
        .unwrap_err()
        .to_string();
    assert!(bad.contains("light.json") && bad.contains("frame"), "{bad}");
}

#[test]
fn idr_fit_init_hull_tries_coarser_hulls_and_names_each_refused() {
    // A torus's hull has a tunnel at every resolution: each one tried is refused by name.
    let (dir, scene) = synth_scene(
        "torus",
        &[
            "--shape", "torus", "--views", "6", "--layout", "full", "--res", "48x36",
        ],
    );
    let s = scene.to_str().unwrap();
    let run = common::idr;
    let fit = dir.path().join("fit");
    let (ok, _, err) = run(&[
        "fit",
        "--data",
        s,
        "--init",
        "hull",
        "--hull-resolution",
        "32",
        "--levels",
        "1..1",
        "--out",
        fit.to_str().unwrap(),
    ]);
    assert!(!ok, "a torus cannot start a genus-0 fit");
    assert!(
        err.contains("no visual hull from 32³ down to 16³")
            && err.contains("32³ (")
            && err.contains("16³ (")
            && err.contains("genus 1"),
        "{err}"
    );
}

#[test]
fn idr_fit_estimate_prior_recovers_the_generating_hurst_exponent_within_a_tenth() {
    // The issue's check through the command line: an asteroid sampled at H = 0.7 (level 4,
    // no parallel detail), 12 views of 80×60, fitted at levels 1..3 with --estimate-prior.
    let (dir, scene) = synth_scene(
        "h7",
        &[
            "--shape", "asteroid", "--levels", "4", "--hurst", "0.7", "--seed", "7", "--views",
            "12", "--layout", "full", "--res", "80x60", "--albedo", "constant",
        ],
    );
    let s = scene.to_str().unwrap();
    let run = common::idr;
    let fit = dir.path().join("fit");
    let (ok, stdout, err) = run(&[
        "fit",
        "--data",
        s,
        "--levels",
        "1..3",
        "--iterations",
        "8",
        "--estimate-prior",
        "--no-uncertainty",
        "--out",
        fit.to_str().unwrap(),
    ]);
    assert!(ok, "{stdout}\n{err}");
    let calibration: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fit.join("calibration.json")).unwrap())
            .unwrap();
    let last = calibration["prior"]["estimates"]
        .as_array()
        .and_then(|e| e.last().cloned())
        .expect("estimates");
    assert_eq!(last["details"], 630, "{last}");
    let h = last["hurst"].as_f64().unwrap();
    assert!((h - 0.7).abs() < 0.1, "fitted H {h} (generating 0.7)");
}
