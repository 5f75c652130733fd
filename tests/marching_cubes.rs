//! Marching cubes on analytic SDFs: vertices on the surface, watertight, outward, and the
//! largest-component filter.

use glam::DVec3;
use idr::mesh::marching_cubes::{marching_cubes, ScalarGrid};
use idr::mesh::measure::signed_volume;
use idr::mesh::topology::{euler_characteristic, face_components, is_closed, largest_component};

fn sample(n: usize, sdf: impl Fn(DVec3) -> f64) -> (Vec<f64>, DVec3, DVec3) {
    let origin = DVec3::splat(-1.0);
    let spacing = DVec3::splat(2.0 / (n - 1) as f64);
    let mut values = Vec::with_capacity(n * n * n);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                values.push(sdf(
                    origin + spacing * DVec3::new(x as f64, y as f64, z as f64)
                ));
            }
        }
    }
    (values, origin, spacing)
}

#[test]
fn sphere_sdf_gives_a_watertight_outward_sphere() {
    let (r, n) = (0.7, 41);
    let centre = DVec3::new(0.05, -0.03, 0.02);
    let (values, origin, spacing) = sample(n, |p| (p - centre).length() - r);
    let grid = ScalarGrid {
        values: &values,
        dims: [n; 3],
        origin,
        spacing,
    };
    let mesh = marching_cubes(&grid, 0.0);
    assert!(mesh.faces.len() > 1000);
    let h = spacing.x;
    let worst = mesh
        .positions
        .iter()
        .map(|p| ((*p - centre).length() - r).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 0.5 * h,
        "vertex off the sphere by {worst} (cell {h})"
    );
    assert!(is_closed(&mesh), "watertight");
    assert_eq!(euler_characteristic(&mesh), 2);
    let v = signed_volume(&mesh);
    let exact = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    assert!(v > 0.0, "outward orientation");
    assert!((v - exact).abs() < 0.02 * exact, "volume {v} vs {exact}");
}

#[test]
fn largest_component_drops_a_stray_blob() {
    let n = 41;
    let (values, origin, spacing) = sample(n, |p| {
        let big = p.length() - 0.6;
        let stray = (p - DVec3::new(0.8, 0.8, 0.8)).length() - 0.1;
        big.min(stray)
    });
    let grid = ScalarGrid {
        values: &values,
        dims: [n; 3],
        origin,
        spacing,
    };
    let mesh = marching_cubes(&grid, 0.0);
    assert_eq!(face_components(&mesh).1, 2);
    let kept = largest_component(&mesh);
    assert_eq!(face_components(&kept).1, 1);
    assert!(kept
        .positions
        .iter()
        .all(|p| (p.length() - 0.6).abs() < 0.05));
    assert!(is_closed(&kept));
}

#[test]
fn empty_and_nan_grids_are_handled() {
    let n = 8;
    let (values, origin, spacing) = sample(n, |_| 1.0);
    let grid = ScalarGrid {
        values: &values,
        dims: [n; 3],
        origin,
        spacing,
    };
    assert!(marching_cubes(&grid, 0.0).faces.is_empty());
    let (mut values, origin, spacing) = sample(n, |p| p.length() - 0.5);
    values[3] = f64::NAN;
    let grid = ScalarGrid {
        values: &values,
        dims: [n; 3],
        origin,
        spacing,
    };
    let mesh = marching_cubes(&grid, 0.0);
    assert!(mesh.positions.iter().all(|p| p.is_finite()));
}

#[test]
fn extraction_samples_in_chunks_and_maps_to_world() {
    use idr::mesh::extract::{extract_isosurface, ExtractOptions};
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let sdf = |pts: &[DVec3]| {
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        pts.iter()
            .map(|p| {
                let big = p.length() - 0.6;
                let stray = (*p - DVec3::splat(0.8)).length() - 0.1;
                big.min(stray)
            })
            .collect()
    };
    let options = ExtractOptions {
        resolution: 48,
        min: DVec3::splat(-1.0),
        max: DVec3::splat(1.0),
        iso: 0.0,
        largest_component: true,
        lipschitz: None,
    };
    let to_world = glam::DMat4::from_translation(DVec3::new(10.0, 0.0, 0.0))
        * glam::DMat4::from_scale(DVec3::splat(5.0));
    let mesh = extract_isosurface(sdf, &options, &to_world);
    assert!(
        calls.load(std::sync::atomic::Ordering::Relaxed) > 1,
        "evaluated in chunks"
    );
    assert!(is_closed(&mesh) && face_components(&mesh).1 == 1);
    let h = 5.0 * 2.0 / 47.0;
    assert!(mesh
        .positions
        .iter()
        .all(|p| ((*p - DVec3::new(10.0, 0.0, 0.0)).length() - 3.0).abs() < 0.5 * h));
    let all = extract_isosurface(
        sdf,
        &ExtractOptions {
            largest_component: false,
            ..options
        },
        &to_world,
    );
    assert_eq!(face_components(&all).1, 2);
}

#[test]
fn banded_extraction_of_a_distance_gives_the_dense_mesh() {
    use idr::mesh::extract::{extract_isosurface, ExtractOptions};
    let evaluated = std::sync::atomic::AtomicUsize::new(0);
    let sdf = |pts: &[DVec3]| {
        evaluated.fetch_add(pts.len(), std::sync::atomic::Ordering::Relaxed);
        pts.iter()
            .map(|p| {
                glam::DVec2::new(glam::DVec2::new(p.x, p.y).length() - 0.5, p.z).length() - 0.2
            })
            .collect::<Vec<f64>>()
    };
    let options = ExtractOptions {
        resolution: 97,
        min: DVec3::splat(-1.0),
        max: DVec3::splat(1.0),
        iso: 0.0,
        largest_component: false,
        lipschitz: None,
    };
    let identity = glam::DMat4::IDENTITY;
    let dense = extract_isosurface(sdf, &options, &identity);
    let dense_count = evaluated.swap(0, std::sync::atomic::Ordering::Relaxed);
    let banded = extract_isosurface(
        sdf,
        &ExtractOptions {
            lipschitz: Some(1.0),
            ..options
        },
        &identity,
    );
    let banded_count = evaluated.load(std::sync::atomic::Ordering::Relaxed);
    assert_eq!(dense_count, 97 * 97 * 97);
    assert!(
        banded_count < dense_count / 2,
        "{banded_count} of {dense_count} evaluated"
    );
    assert_eq!(dense.faces, banded.faces, "same triangles");
    assert_eq!(dense.positions, banded.positions, "same vertices");
}

#[test]
fn a_level_set_that_leaves_the_sphere_is_closed_by_it() {
    use idr::mesh::extract::{closed_by_sphere, extract_isosurface, ExtractOptions};
    use idr::mesh::measure::surface_area;
    // A half-space z < 0.3 reaches the cube's faces: its level set alone is an open sheet.
    let plane = |pts: &[DVec3]| pts.iter().map(|p| p.z - 0.3).collect::<Vec<f64>>();
    let options = ExtractOptions {
        resolution: 64,
        min: DVec3::splat(-1.0),
        max: DVec3::splat(1.0),
        iso: 0.0,
        largest_component: true,
        lipschitz: Some(1.0),
    };
    let identity = glam::DMat4::IDENTITY;
    let open = extract_isosurface(plane, &options, &identity);
    assert!(!is_closed(&open), "the plane's sheet ends on the cube");
    // Closed by the unit sphere: the disc z = 0.3 and the sphere below it, one closed genus-0
    // surface, every vertex on the plane or on the sphere.
    let closed = extract_isosurface(closed_by_sphere(plane, 1.0), &options, &identity);
    assert!(is_closed(&closed) && face_components(&closed).1 == 1);
    assert_eq!(euler_characteristic(&closed), 2);
    let h = 2.0 / 63.0;
    assert!(closed
        .positions
        .iter()
        .all(|p| (p.z - 0.3).abs() < h || (p.length() - 1.0).abs() < h));
    // Area: the disc π(1 − 0.3²) plus the cap below it, 2π(1 + 0.3), within a few percent.
    let exact = std::f64::consts::PI * (1.0 - 0.09) + 2.0 * std::f64::consts::PI * 1.3;
    let area = surface_area(&closed);
    assert!((area - exact).abs() < 0.03 * exact, "{area} vs {exact}");
    // Inside the sphere where f ≥ 0 the function is f itself.
    let p = [DVec3::new(0.1, 0.2, 0.5), DVec3::new(0.0, 0.0, 2.0)];
    let values = closed_by_sphere(plane, 1.0)(&p);
    assert!((values[0] - 0.2).abs() < 1e-15 && (values[1] - 1.7).abs() < 1e-15);
    let below = closed_by_sphere(plane, 1.0)(&[DVec3::new(0.0, 0.0, -1.5)]);
    assert!(
        (below[0] - 0.5).abs() < 1e-15,
        "outside the sphere: its distance"
    );
}
