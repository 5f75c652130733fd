//! Semi-regular remeshing, the BVH it relies on, spectrum comparison, and the `spectrum` and
//! `synth` commands.

mod common;

use common::Rng;
use glam::DVec3;
use idr::mesh::bvh::{closest_point_on_triangle, ray_triangle, Bvh};
use idr::mesh::mesh_spectrum::{mesh_spectrum, SpectrumSource};
use idr::mesh::obj::read_obj;
use idr::mesh::ply::read_ply;
use idr::mesh::remesh::{icosphere_directions, remesh, Projection};
use idr::mesh::spectrum::{detail_loss_level, detail_ratio, fit_power_law, spectrum};
use idr::mesh::subdivision::{icosahedron, SemiRegularMesh};
use idr::mesh::TriMesh;

fn sphere_mesh(levels: usize, radius: f64) -> TriMesh {
    let srm = SemiRegularMesh::new(12, &icosahedron().faces, levels);
    let p = icosphere_directions(&srm)
        .into_iter()
        .map(|d| radius * d)
        .collect::<Vec<_>>();
    srm.mesh(&p)
}

fn spot() -> TriMesh {
    read_obj(
        &common::shared_data().join("meshes/keenan_crane_spot/spot_triangulated.obj"),
        true,
    )
    .unwrap()
}

#[test]
fn bvh_agrees_with_brute_force() {
    let mesh = spot();
    let bvh = Bvh::new(&mesh);
    let mut rng = Rng::new(21);
    for _ in 0..200 {
        let origin = rng.vec3(-2.0, 2.0);
        let dir = rng.vec3(-1.0, 1.0).normalize();
        let brute = (0..mesh.faces.len())
            .filter_map(|f| ray_triangle(origin, dir, &mesh.triangle(f)).map(|(t, _)| t))
            .fold(f64::INFINITY, f64::min);
        match bvh.first_hit(origin, dir, f64::INFINITY) {
            Some(hit) => assert!((hit.t - brute).abs() < 1e-12, "{} vs {brute}", hit.t),
            None => assert!(brute.is_infinite()),
        }
        let q = rng.vec3(-2.0, 2.0);
        let brute = (0..mesh.faces.len())
            .map(|f| (closest_point_on_triangle(q, &mesh.triangle(f)) - q).length())
            .fold(f64::INFINITY, f64::min);
        assert!((bvh.closest_point(q).unwrap().distance - brute).abs() < 1e-12);
    }
}

#[test]
fn closest_point_on_triangle_regions() {
    let tri = [DVec3::ZERO, DVec3::X, DVec3::Y];
    assert!(
        (closest_point_on_triangle(DVec3::new(0.2, 0.2, 5.0), &tri) - DVec3::new(0.2, 0.2, 0.0))
            .length()
            < 1e-15
    );
    assert_eq!(
        closest_point_on_triangle(DVec3::new(-1.0, -1.0, 0.0), &tri),
        DVec3::ZERO
    );
    assert_eq!(
        closest_point_on_triangle(DVec3::new(0.5, -3.0, 1.0), &tri),
        DVec3::new(0.5, 0.0, 0.0)
    );
    assert!(
        (closest_point_on_triangle(DVec3::new(1.0, 1.0, 0.0), &tri) - DVec3::new(0.5, 0.5, 0.0))
            .length()
            < 1e-15
    );
    // A zero-area triangle gives a finite answer.
    let flat = [DVec3::ZERO, DVec3::ZERO, DVec3::ZERO];
    assert_eq!(closest_point_on_triangle(DVec3::ONE, &flat), DVec3::ZERO);
}

#[test]
fn remeshed_sphere_has_vanishing_fine_details() {
    let target = sphere_mesh(6, 2.0);
    let r = remesh(&target, 5, Projection::Auto).unwrap();
    assert_eq!(r.projection, Projection::Radial, "a sphere is star-shaped");
    assert_eq!(r.folded_faces, 0);
    assert!(
        r.positions.iter().all(|p| (p.length() - 2.0).abs() < 2e-3),
        "vertices on the target"
    );
    let s = spectrum(&r.mesh, &r.positions);
    let relative: Vec<f64> = s.iter().map(|l| l.mean_abs_normal / l.mean_scale).collect();
    assert!(
        relative[4] < 1e-3,
        "finest relative normal detail {:?}",
        relative
    );
    assert!(
        relative.windows(2).all(|w| w[1] < w[0]),
        "decreasing with level: {relative:?}"
    );
}

#[test]
fn spot_remeshes_without_folds() {
    let spot = spot();
    for levels in [4, 5, 6] {
        let r = remesh(&spot, levels, Projection::Auto).unwrap();
        assert_eq!(
            r.projection,
            Projection::Spherical,
            "Spot is not star-shaped"
        );
        assert_eq!(r.folded_faces, 0, "level {levels}");
        let bvh = Bvh::new(&spot);
        let off = r
            .positions
            .iter()
            .map(|&p| bvh.closest_point(p).unwrap().distance)
            .fold(0.0, f64::max);
        assert!(off < 1e-9, "vertices lie on Spot (max distance {off})");
        // Orientation is kept: the remesh encloses positive volume.
        assert!(idr::mesh::measure::signed_volume(&r.mesh.mesh(&r.positions)) > 0.0);
    }
    // Closest-point projection from a sphere does fold on Spot: the check can fail.
    let cp = remesh(&spot, 4, Projection::ClosestPoint).unwrap();
    assert!(cp.folded_faces > 100, "{}", cp.folded_faces);
    // Radial projection of a non-star-shaped mesh folds too.
    let radial = remesh(&spot, 4, Projection::Radial).unwrap();
    assert!(radial.folded_faces > 0);
}

#[test]
fn remesh_refuses_open_and_split_meshes() {
    let bunny = read_ply(&common::shared_data().join("meshes/stanford_bunny/bunny.ply")).unwrap();
    let err = remesh(&bunny, 3, Projection::Auto).unwrap_err();
    assert!(
        err.contains("not closed") && err.contains("boundary"),
        "{err}"
    );
    let split = read_obj(
        &common::shared_data().join("meshes/keenan_crane_spot/spot_triangulated.obj"),
        false,
    )
    .unwrap();
    assert!(remesh(&split, 3, Projection::Auto)
        .unwrap_err()
        .contains("merge the seams"));
    let mut two = sphere_mesh(1, 1.0);
    let more = sphere_mesh(1, 0.1);
    let n = two.positions.len() as u32;
    two.positions
        .extend(more.positions.iter().map(|p| *p + DVec3::splat(5.0)));
    two.faces
        .extend(more.faces.iter().map(|f| f.map(|i| i + n)));
    assert!(remesh(&two, 3, Projection::Auto)
        .unwrap_err()
        .contains("2 connected components"));
}

#[test]
fn detail_ratio_finds_the_loss_scale() {
    let sphere = sphere_mesh(5, 1.0);
    let r = remesh(&sphere, 4, Projection::Auto).unwrap();
    let a = spectrum(&r.mesh, &r.positions);
    let mut b = a.clone();
    for l in b.iter_mut().skip(2) {
        l.mean_abs_normal *= 0.1;
    }
    let ratio = detail_ratio(&b, &a);
    assert!((ratio[0] - 1.0).abs() < 1e-12 && (ratio[3] - 0.1).abs() < 1e-12);
    assert_eq!(detail_loss_level(&ratio, 0.5), Some(3));
    assert_eq!(detail_loss_level(&detail_ratio(&a, &a), 0.5), None);
}

fn idr(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_idr"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn synth_and_spectrum_commands() {
    let dir = common::tempdir().unwrap();
    let out = dir.path().join("ast");
    let out_s = out.to_str().unwrap();
    let (ok, stdout, err) = idr(&[
        "synth",
        "--shape",
        "asteroid",
        "--hurst",
        "0.5",
        "--levels",
        "5",
        "--seed",
        "3",
        "--mesh-only",
        "--out",
        out_s,
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("Hurst exponent H = 0."), "{stdout}");
    let mesh = read_ply(&out.join("gt_mesh.ply")).unwrap();
    assert_eq!(mesh.positions.len(), 10242);
    // A second run into the same folder is refused.
    let (ok, _, err) = idr(&["synth", "--shape", "asteroid", "--out", out_s]);
    assert!(!ok && err.contains("--overwrite"), "{err}");

    let plot = dir.path().join("s.png");
    let spot = common::shared_data().join("meshes/keenan_crane_spot/spot_triangulated.obj");
    let (ok, stdout, err) = idr(&[
        "spectrum",
        spot.to_str().unwrap(),
        "--against",
        out.join("gt_mesh.ply").to_str().unwrap(),
        "--levels",
        "4",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("ratio") && stdout.contains("reference fit"),
        "{stdout}"
    );
    assert!(image::open(&plot).unwrap().width() == 800);
    let (ok, _, err) = idr(&[
        "spectrum",
        spot.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("exists"), "{err}");
    let bunny = common::shared_data().join("meshes/stanford_bunny/bunny.ply");
    let (ok, _, err) = idr(&[
        "spectrum",
        bunny.to_str().unwrap(),
        "--plot",
        dir.path().join("b.png").to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("bunny.ply") && err.contains("not closed"),
        "{err}"
    );
}

/// The fit line of `idr spectrum`'s table: H.
fn fitted_hurst(stdout: &str) -> f64 {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("fit: Hurst exponent H = "))
        .unwrap_or_else(|| panic!("{stdout}"));
    line["fit: Hurst exponent H = ".len()..]
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn spectrum_of_a_synthesised_asteroid_recovers_its_hurst_exponent() {
    let dir = common::tempdir().unwrap();
    let out = dir.path().join("ast");
    let (ok, _, err) = idr(&[
        "synth",
        "--shape",
        "asteroid",
        "--hurst",
        "0.7",
        "--levels",
        "6",
        "--mesh-only",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let mesh_path = out.join("gt_mesh.ply");
    let plot = dir.path().join("s.png");
    let (ok, stdout, err) = idr(&[
        "spectrum",
        mesh_path.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("subdivision connectivity of its own"),
        "{stdout}"
    );
    let h = fitted_hurst(&stdout);
    assert!((h - 0.7).abs() < 0.05, "H = {h}");

    // The same surface with its vertices renumbered has no subdivision connectivity: it is
    // remeshed, and the levels finer than its sampling are flagged and left out of the fit.
    let mesh = read_ply(&mesh_path).unwrap();
    let n = mesh.positions.len();
    let order: Vec<usize> = (0..n).map(|i| (i * 7919) % n).collect();
    let mut new_index = vec![0u32; n];
    for (k, &i) in order.iter().enumerate() {
        new_index[i] = k as u32;
    }
    let renumbered = TriMesh::new(
        order.iter().map(|&i| mesh.positions[i]).collect(),
        mesh.faces
            .iter()
            .map(|f| f.map(|v| new_index[v as usize]))
            .collect(),
    );
    let s = mesh_spectrum(&renumbered, 6, Projection::Auto).unwrap();
    assert!(matches!(s.source, SpectrumSource::Remeshed { .. }));
    // Measured: levels 1-4 trusted (mean scale >= 4 input edges); the remeshed levels 3-6 keep
    // 97%, 93%, 85% and 72% of the native detail at 14, 7.3, 3.7 and 1.9 input edges.
    assert_eq!(s.trusted, 4, "{}", s.describe());
    assert!(s.describe().contains("levels above 4"), "{}", s.describe());
    let h = fit_power_law(s.trusted_levels()).unwrap().hurst;
    assert!(
        (h - 0.7).abs() < 0.05,
        "remeshed: H = {h}; {}",
        s.describe()
    );
}
