//! The fractal prior's parameters estimated from a surface (`idr::mesh::prior_estimate`): on
//! surfaces sampled from the prior, the maximum-likelihood H and σ_S are the generating ones,
//! and the adaptive model's per-root-face σ_S recovers a surface whose two halves differ in
//! roughness.

use idr::mesh::fractal::TERRAIN_ROOT_CELLS;
use idr::mesh::prior::FractalPrior;
use idr::mesh::prior_estimate::{
    estimate_prior, normal_details, root_face_regions, EstimateSettings,
};
use idr::mesh::subdivision::{icosahedron, square_grid, SemiRegularMesh};
use rand::SeedableRng;

#[test]
fn hurst_and_sigma_of_a_sampled_asteroid_are_recovered() {
    let root = icosahedron();
    let mesh = SemiRegularMesh::new(12, &root.faces, 5);
    for (hurst, seed) in [(0.7, 1), (0.4, 2), (0.9, 3)] {
        let prior = FractalPrior {
            hurst,
            sigma: 0.05,
            tau: 0.05,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let p = prior.sample(&mesh, &root.positions, &mut rng);
        let details = normal_details(&mesh, &p, 5);
        assert_eq!(details.len(), p.len() - 12);
        let e = estimate_prior(&details, None, 0.5, &EstimateSettings::default()).unwrap();
        assert!(e.hurst_estimated);
        assert!(
            (e.hurst - hurst).abs() < 0.05,
            "H {} for a sample of H = {hurst}",
            e.hurst
        );
        assert!(
            (e.sigma / prior.sigma - 1.0).abs() < 0.15,
            "σ {} for a sample of σ = {}",
            e.sigma,
            prior.sigma
        );
    }
}

#[test]
fn adaptive_roughness_of_a_terrain_with_two_halves_is_recovered() {
    let root = square_grid(TERRAIN_ROOT_CELLS);
    let mesh = SemiRegularMesh::new(root.positions.len(), &root.faces, 5);
    let regions = root_face_regions(&mesh);
    let faces = &mesh.faces[0];
    let left: Vec<bool> = faces
        .iter()
        .map(|f| f.iter().map(|&v| root.positions[v as usize].x).sum::<f64>() / 3.0 < 0.5)
        .collect();
    let (smooth, rough) = (0.02, 0.08);
    let local: Vec<f64> = regions
        .iter()
        .map(|&r| if left[r] { smooth } else { rough })
        .collect();
    let prior = FractalPrior {
        hurst: 0.7,
        sigma: 0.05,
        tau: 0.0,
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let p = prior.sample_local(&mesh, &root.positions, &mut rng, Some(&local));
    let details = normal_details(&mesh, &p, 5);
    let e = estimate_prior(
        &details,
        Some((&regions, faces.len())),
        0.5,
        &EstimateSettings::default(),
    )
    .unwrap();
    let region_sigma = e.region_sigma.as_ref().expect("σ per root face");
    let mean = |want: bool| {
        let s: Vec<f64> = (0..faces.len())
            .filter(|&r| left[r] == want)
            .map(|r| region_sigma[r])
            .collect();
        s.iter().sum::<f64>() / s.len() as f64
    };
    let ratio = mean(false) / mean(true);
    assert!(
        (ratio / (rough / smooth) - 1.0).abs() < 0.15,
        "σ ratio {ratio} (true {})",
        rough / smooth
    );
    assert!((e.hurst - prior.hurst).abs() < 0.05, "H {}", e.hurst);
    // Every root face's own σ is near its half's (each face holds ~1000 details).
    for (r, &s) in region_sigma.iter().enumerate() {
        let truth = if left[r] { smooth } else { rough };
        assert!(
            (s / truth - 1.0).abs() < 0.25,
            "root face {r}: σ {s} vs {truth}"
        );
    }
}
