//! Mesh wavelets: subdivision structure, exact transform round trip, plane reproduction,
//! spectra of sampled fractal surfaces, and the prior's gradient against finite differences.

mod common;

use common::Rng;
use glam::DVec3;
use idr::mesh::measure::signed_volume;
use idr::mesh::prior::FractalPrior;
use idr::mesh::spectrum::{fit_power_law, spectrum};
use idr::mesh::subdivision::{icosahedron, octahedron, square_grid, SemiRegularMesh};
use idr::mesh::topology::{euler_characteristic, is_closed};
use idr::mesh::wavelet::{forward, inverse, local_details};
use rand::SeedableRng;

#[test]
fn subdivision_keeps_structure_and_orientation() {
    for (root, v0) in [(icosahedron(), 12usize), (octahedron(), 6)] {
        assert!(signed_volume(&root) > 0.0, "roots are outward");
        let srm = SemiRegularMesh::new(root.positions.len(), &root.faces, 4);
        for j in 0..=4 {
            let f = root.faces.len() * 4usize.pow(j as u32);
            assert_eq!(srm.faces[j].len(), f);
            // Closed triangle meshes: V = F/2 + 2.
            assert_eq!(srm.vertex_count_at(j), f / 2 + 2);
        }
        assert_eq!(srm.root_vertices, v0);
        let p = srm.subdivide_positions(&root.positions);
        let fine = srm.mesh(&p);
        assert!(is_closed(&fine));
        assert_eq!(euler_characteristic(&fine), 2);
        assert!(signed_volume(&fine) > 0.0);
        // Each new vertex sits on its parent edge's neighbourhood: first level of level 1.
        let l = &srm.levels[0];
        assert_eq!(l.first_vertex as usize, v0);
        for i in 0..l.len() {
            let [a, b] = l.edges[i];
            assert!((a as usize) < v0 && (b as usize) < v0);
            let w: f64 = l.weights[l.offsets[i] as usize..l.offsets[i + 1] as usize]
                .iter()
                .sum();
            assert!((w - 1.0).abs() < 1e-12, "stencil weights sum to 1");
        }
    }
    let grid = square_grid(3);
    let srm = SemiRegularMesh::new(grid.positions.len(), &grid.faces, 3);
    assert_eq!(srm.vertex_count(), (3 * 8 + 1) * (3 * 8 + 1));
}

#[test]
fn forward_then_inverse_is_exact() {
    let mut rng = Rng::new(11);
    let root = icosahedron();
    let srm = SemiRegularMesh::new(12, &root.faces, 5);
    let positions: Vec<DVec3> = (0..srm.vertex_count())
        .map(|_| rng.vec3(-1.0, 1.0))
        .collect();
    let details = forward(&srm, &positions);
    let back = inverse(&srm, &details);
    let err = positions
        .iter()
        .zip(&back)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f64::max);
    assert!(err < 1e-12, "round trip error {err}");
    // And on an open grid with boundary stencils.
    let grid = square_grid(4);
    let srm = SemiRegularMesh::new(grid.positions.len(), &grid.faces, 4);
    let positions: Vec<DVec3> = (0..srm.vertex_count())
        .map(|_| rng.vec3(-1.0, 1.0))
        .collect();
    let back = inverse(&srm, &forward(&srm, &positions));
    assert!(positions
        .iter()
        .zip(&back)
        .all(|(a, b)| (*a - *b).length() < 1e-12));
}

#[test]
fn planes_have_zero_details() {
    // A tilted planar grid subdivided by midpoints (every new vertex at its edge's midpoint)
    // is reproduced by the butterfly predictor, boundary and corners included.
    let grid = square_grid(4);
    let srm = SemiRegularMesh::new(grid.positions.len(), &grid.faces, 4);
    let map = |p: DVec3| {
        DVec3::new(
            2.0 * p.x + 0.3 * p.y,
            -p.x + 1.5 * p.y,
            0.7 * p.x - 0.2 * p.y + 5.0,
        )
    };
    let mut positions: Vec<DVec3> = grid.positions.iter().map(|&p| map(p)).collect();
    for level in &srm.levels {
        for &[a, b] in &level.edges {
            positions.push(0.5 * (positions[a as usize] + positions[b as usize]));
        }
    }
    let details = forward(&srm, &positions);
    let worst = details
        .levels
        .iter()
        .flatten()
        .map(|d| d.length())
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "largest detail on a plane: {worst}");
    // A sampled surface does have details, so the check above can fail.
    let prior = FractalPrior {
        hurst: 0.5,
        sigma: 0.01,
        tau: 0.0,
    };
    let rough = prior.sample(
        &srm,
        &positions[..grid.positions.len()],
        &mut rand::rngs::StdRng::seed_from_u64(1),
    );
    assert!(forward(&srm, &rough)
        .levels
        .iter()
        .flatten()
        .any(|d| d.length() > 1e-4));
}

#[test]
fn sampled_fractals_recover_their_hurst_exponent() {
    let ico = icosahedron();
    let srm = SemiRegularMesh::new(12, &ico.faces, 6);
    let grid = square_grid(4);
    let srm_grid = SemiRegularMesh::new(grid.positions.len(), &grid.faces, 6);
    for (k, &hurst) in [0.3, 0.5, 0.8].iter().enumerate() {
        for seed in 0..3u64 {
            let prior = FractalPrior {
                hurst,
                sigma: 0.05,
                tau: 0.0,
            };
            let mut rng = rand::rngs::StdRng::seed_from_u64(100 * k as u64 + seed);
            for (mesh, root) in [(&srm, &ico.positions), (&srm_grid, &grid.positions)] {
                let p = prior.sample(mesh, root, &mut rng);
                let s = spectrum(mesh, &p);
                assert_eq!(s.len(), 6);
                let fit = fit_power_law(&s).expect("six levels");
                assert!(
                    (fit.hurst - hurst).abs() <= 0.1,
                    "H = {hurst}, seed {seed}: fitted {}",
                    fit.hurst
                );
                assert!(
                    (fit.sigma / 0.05 - 1.0).abs() < 0.5,
                    "sigma fitted {}",
                    fit.sigma
                );
            }
        }
    }
}

#[test]
fn prior_gradient_matches_finite_differences() {
    let ico = icosahedron();
    let srm = SemiRegularMesh::new(12, &ico.faces, 3);
    let prior = FractalPrior {
        hurst: 0.6,
        sigma: 0.1,
        tau: 0.2,
    };
    let p = prior.sample(
        &srm,
        &ico.positions,
        &mut rand::rngs::StdRng::seed_from_u64(5),
    );
    let (e, grad) = prior
        .energy_and_gradient(&srm, &p)
        .expect("a regular surface");
    assert!(e > 0.0);
    let mut rng = Rng::new(12);
    let h = 1e-6;
    for _ in 0..40 {
        let v = (rng.next_u64() % p.len() as u64) as usize;
        for axis in 0..3 {
            let mut plus = p.clone();
            let mut minus = p.clone();
            plus[v][axis] += h;
            minus[v][axis] -= h;
            let energy = |p: &[DVec3]| prior.energy_and_gradient(&srm, p).expect("regular").0;
            let fd = (energy(&plus) - energy(&minus)) / (2.0 * h);
            let g = grad[v][axis];
            assert!(
                (fd - g).abs() <= 1e-5 * (1.0 + g.abs()),
                "vertex {v} axis {axis}: fd {fd} vs {g}"
            );
        }
    }
    // Consistency of the energy with the local details it is made of.
    let details = local_details(&srm, &p, &forward(&srm, &p));
    let direct: f64 = details
        .iter()
        .flatten()
        .map(|d| {
            d.normal.powi(2) / (2.0 * 0.01 * d.scale.powf(1.2))
                + d.parallel.length_squared() / (2.0 * 0.04 * d.scale.powi(2))
        })
        .sum();
    assert!((direct - e).abs() < 1e-9 * e);
}

#[test]
fn prior_normaliser_is_the_log_of_the_local_scales_and_its_gradient_matches_finite_differences() {
    let ico = icosahedron();
    let srm = SemiRegularMesh::new(12, &ico.faces, 2);
    let prior = FractalPrior {
        hurst: 0.7,
        sigma: 0.1,
        tau: 0.2,
    };
    let p = prior.sample(
        &srm,
        &ico.positions,
        &mut rand::rngs::StdRng::seed_from_u64(9),
    );
    let (e, grad) = prior.log_normaliser(&srm, &p).expect("regular");
    let direct: f64 = srm
        .levels
        .iter()
        .flat_map(|l| &l.edges)
        .map(|&[a, b]| 2.7 * (p[b as usize] - p[a as usize]).length().ln())
        .sum();
    assert!((e - direct).abs() < 1e-12 * direct.abs());
    // Scaling the surface by s adds (H + 2) · (vertices above the root) · log s.
    let scaled: Vec<DVec3> = p.iter().map(|&x| 3.0 * x).collect();
    let (e3, _) = prior.log_normaliser(&srm, &scaled).unwrap();
    let added = (srm.vertex_count() - 12) as f64 * 2.7 * 3f64.ln();
    assert!((e3 - e - added).abs() < 1e-9 * added);
    let h = 1e-6;
    for v in [0, 5, 13, 40, 100, 161] {
        for axis in 0..3 {
            let (mut plus, mut minus) = (p.clone(), p.clone());
            plus[v][axis] += h;
            minus[v][axis] -= h;
            let energy = |q: &[DVec3]| prior.log_normaliser(&srm, q).unwrap().0;
            let fd = (energy(&plus) - energy(&minus)) / (2.0 * h);
            assert!(
                (fd - grad[v][axis]).abs() <= 1e-6 * (1.0 + fd.abs()),
                "vertex {v} axis {axis}: fd {fd} vs {}",
                grad[v][axis]
            );
        }
    }
    let mut degenerate = p.clone();
    let [a, b] = srm.levels[0].edges[0];
    degenerate[b as usize] = degenerate[a as usize];
    let message = prior
        .log_normaliser(&srm, &degenerate)
        .unwrap_err()
        .to_string();
    assert!(message.contains("zero local scale"), "{message}");
}
