//! Semi-regular remeshing of a closed genus-0 surface: an icosahedron subdivided to level J is
//! mapped onto the target so that wavelet spectra can be computed for any mesh.
//!
//! The map goes through a spherical parametrisation of the target, u: surface → S²; each
//! vertex of the subdivided icosahedron (a direction ω) lands at u⁻¹(ω), found by casting a
//! ray from the origin along ω against the target's triangles laid out on the sphere and
//! interpolating the target's positions barycentrically.
//! - Radial projection: u(p) = (p − c)/‖p − c‖ from the surface centroid c. It is a bijection
//!   exactly when the target is star-shaped from c, i.e. when no face turns its back on c.
//! - Spherical embedding, for shapes that are not star-shaped (Spot's legs): starting from the
//!   radial map, Gauss–Seidel relaxation x_i ← normalise(Σ_{j~i} x_j) (Tutte's barycentric
//!   embedding on the sphere), re-centred every few sweeps so it cannot collapse, until no
//!   face is inverted. Closest-point projection from an enclosing sphere, the textbook
//!   alternative, folds wherever the target is concave — it sends whole caps of the sphere to
//!   one ridge — so it is offered only on request.
//! - Closest point: each vertex of the sphere of the target's bounding radius moves to the
//!   closest target point.
//!
//! A remeshed face is *folded* when it is turned over against the surface it samples: its
//! normal opposes the sum of the target's normals (area-weighted vertex normals, interpolated)
//! at the points where its three corners land. The count is reported so callers can warn.

use glam::DVec3;

use super::bvh::Bvh;
use super::measure::{
    bounding_sphere, signed_volume, surface_area, triangle_area, triangle_normal, vertex_normals,
};
use super::subdivision::{icosahedron, SemiRegularMesh};
use super::topology::{
    edge_defects, euler_characteristic, face_components, remove_unreferenced_vertices,
};
use super::TriMesh;

/// How the subdivided sphere is put onto the target.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Projection {
    /// Radial when the target is star-shaped from its centroid, spherical embedding otherwise.
    Auto,
    Radial,
    Spherical,
    ClosestPoint,
}

/// A remeshed surface.
#[derive(Clone, Debug)]
pub struct Remeshed {
    pub mesh: SemiRegularMesh,
    /// Positions of every level's vertices (nested numbering).
    pub positions: Vec<DVec3>,
    /// The projection used (never `Auto`).
    pub projection: Projection,
    /// Finest-level faces whose normal opposes the target's.
    pub folded_faces: usize,
}

/// Sweeps of the spherical relaxation at most, and how often it is re-centred and checked.
const MAX_SWEEPS: usize = 20_000;
/// Largest per-sweep move (on the unit sphere) at which the relaxation counts as settled.
const SETTLED: f64 = 1e-5;
const CHECK_EVERY: usize = 50;

/// Unit directions of the icosahedron subdivided `levels` times (butterfly, then normalised).
pub fn icosphere_directions(mesh: &SemiRegularMesh) -> Vec<DVec3> {
    let ico = icosahedron();
    mesh.subdivide_positions(&ico.positions)
        .into_iter()
        .map(|p| p.normalize())
        .collect()
}

/// Faces whose spherical triangle (x_a, x_b, x_c) is inverted: det[x_a, x_b, x_c] ≤ 0.
fn inverted_faces(x: &[DVec3], faces: &[[u32; 3]]) -> usize {
    faces
        .iter()
        .filter(|f| {
            let [a, b, c] = f.map(|i| x[i as usize]);
            a.dot(b.cross(c)) <= 0.0
        })
        .count()
}

/// Tutte relaxation on the sphere (see the module doc): Gauss–Seidel sweeps of
/// x_i ← normalise(Σ_{j~i} x_j), re-centred every CHECK_EVERY sweeps, until no face is inverted
/// and no vertex moved more than SETTLED in the last sweep (or MAX_SWEEPS). Returns the
/// embedding and the number of faces still inverted.
fn spherical_embedding(mut x: Vec<DVec3>, faces: &[[u32; 3]]) -> (Vec<DVec3>, usize) {
    let mut neighbours = vec![Vec::new(); x.len()];
    for &[a, b, c] in faces {
        for (u, v) in [(a, b), (b, c), (c, a)] {
            neighbours[u as usize].push(v);
            neighbours[v as usize].push(u);
        }
    }
    for n in &mut neighbours {
        n.sort_unstable();
        n.dedup();
    }
    let mut inverted = inverted_faces(&x, faces);
    for sweep in 1..=MAX_SWEEPS {
        let mut largest_move = 0.0f64;
        for i in 0..x.len() {
            let s: DVec3 = neighbours[i].iter().map(|&j| x[j as usize]).sum();
            if let Some(v) = s.try_normalize() {
                largest_move = largest_move.max((v - x[i]).length());
                x[i] = v;
            }
        }
        if sweep % CHECK_EVERY == 0 {
            let c = x.iter().sum::<DVec3>() / x.len() as f64;
            for v in &mut x {
                *v = (*v - c).try_normalize().unwrap_or(*v);
            }
            inverted = inverted_faces(&x, faces);
            if inverted == 0 && largest_move < SETTLED {
                break;
            }
        }
    }
    (x, inverted)
}

/// Barycentric coordinates of q (assumed in the triangle's plane) in `tri`.
fn barycentric(q: DVec3, tri: &[DVec3; 3]) -> DVec3 {
    let (e1, e2, r) = (tri[1] - tri[0], tri[2] - tri[0], q - tri[0]);
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (d1, d2) = (r.dot(e1), r.dot(e2));
    let det = d11 * d22 - d12 * d12;
    if det.abs() <= 1e-300 {
        return DVec3::new(1.0, 0.0, 0.0);
    }
    let v = (d22 * d1 - d12 * d2) / det;
    let w = (d11 * d2 - d12 * d1) / det;
    DVec3::new(1.0 - v - w, v, w)
}

/// Remeshes `target` (closed, one component, genus 0) with an icosahedron subdivided `levels`
/// times. The message says why a target is refused.
pub fn remesh(target: &TriMesh, levels: usize, projection: Projection) -> Result<Remeshed, String> {
    let target = checked_target(target)?;
    let centre = surface_centroid(&target);
    let mesh = SemiRegularMesh::new(12, &icosahedron().faces, levels);
    let directions = icosphere_directions(&mesh);

    let radial: Vec<DVec3> = target
        .positions
        .iter()
        .map(|&p| (p - centre).normalize_or_zero())
        .collect();
    let star_shaped =
        radial.iter().all(|d| *d != DVec3::ZERO) && inverted_faces(&radial, &target.faces) == 0;
    let chosen = match projection {
        Projection::Auto if star_shaped => Projection::Radial,
        Projection::Auto => Projection::Spherical,
        p => p,
    };
    let landings = match chosen {
        Projection::ClosestPoint => closest_point_landings(&target, centre, &directions),
        Projection::Radial => parametrised_landings(radial, &target.faces, &directions),
        _ => {
            let (x, inverted) = spherical_embedding(radial, &target.faces);
            if inverted > 0 {
                return Err(format!(
                    "the spherical embedding left {inverted} faces inverted"
                ));
            }
            parametrised_landings(x, &target.faces, &directions)
        }
    };
    let positions: Vec<DVec3> = landings
        .iter()
        .map(|&l| interpolate(&target.faces, &target.positions, l))
        .collect();
    let folded_faces = folded_faces(&mesh, &target, &positions, &landings);
    Ok(Remeshed {
        mesh,
        positions,
        projection: chosen,
        folded_faces,
    })
}

/// `target` without unreferenced vertices and with outward faces (positive signed volume);
/// the message says why a target that is not closed, connected and genus 0 is refused.
fn checked_target(target: &TriMesh) -> Result<TriMesh, String> {
    let target = remove_unreferenced_vertices(target);
    if target.faces.is_empty() {
        return Err("the mesh has no faces".into());
    }
    let (boundary, non_manifold) = edge_defects(&target);
    if boundary > 0 || non_manifold > 0 {
        return Err(format!(
            "the mesh is not closed ({boundary} boundary and {non_manifold} non-manifold edges); for OBJ files with UV seams, merge the seams"
        ));
    }
    let components = face_components(&target).1;
    if components != 1 {
        return Err(format!(
            "the mesh has {components} connected components; keep the largest first"
        ));
    }
    let chi = euler_characteristic(&target);
    if chi != 2 {
        return Err(format!(
            "the mesh is not genus 0 (Euler characteristic {chi}, genus {})",
            (2 - chi) / 2
        ));
    }
    Ok(if signed_volume(&target) < 0.0 {
        target.flipped()
    } else {
        target
    })
}

/// The surface centroid c = Σ_f A_f (a + b + c)/3 / Σ_f A_f (A_f the area of face f).
fn surface_centroid(target: &TriMesh) -> DVec3 {
    (0..target.faces.len())
        .map(|f| {
            let [a, b, c] = target.triangle(f);
            triangle_area(a, b, c) * (a + b + c) / 3.0
        })
        .sum::<DVec3>()
        / surface_area(target).max(1e-300)
}

/// Where each direction lands on the target (a face and barycentric coordinates) by the
/// closest-point projection from the sphere about `centre` of 1.05 × the bounding radius.
fn closest_point_landings(
    target: &TriMesh,
    centre: DVec3,
    directions: &[DVec3],
) -> Vec<(usize, DVec3)> {
    let radius = bounding_sphere(&target.positions).radius * 1.05;
    let bvh = Bvh::new(target);
    directions
        .iter()
        .map(|&d| {
            let c = bvh
                .closest_point(centre + radius * d)
                .expect("target has faces");
            (c.face, barycentric(c.point, &target.triangle(c.face)))
        })
        .collect()
}

/// Where each direction lands on the target's `faces` laid out on the unit sphere at `param`
/// (a face and barycentric coordinates): the face its ray from the origin hits, or else the
/// closest one on the sphere.
fn parametrised_landings(
    param: Vec<DVec3>,
    faces: &[[u32; 3]],
    directions: &[DVec3],
) -> Vec<(usize, DVec3)> {
    let sphere = TriMesh::new(param, faces.to_vec());
    let bvh = Bvh::new(&sphere);
    directions
        .iter()
        .map(|&d| match bvh.first_hit(DVec3::ZERO, d, 2.0) {
            Some(hit) => (hit.face, hit.barycentric),
            None => {
                let c = bvh.closest_point(d).expect("target has faces");
                (c.face, barycentric(c.point, &sphere.triangle(c.face)))
            }
        })
        .collect()
}

/// The per-vertex `values` interpolated barycentrically at a landing (face f, coordinates b).
fn interpolate(faces: &[[u32; 3]], values: &[DVec3], (f, b): (usize, DVec3)) -> DVec3 {
    let [i, j, k] = faces[f].map(|v| values[v as usize]);
    b.x * i + b.y * j + b.z * k
}

/// Finest-level faces folded against the target (see the module doc): the face normal at the
/// remeshed `positions` opposes the sum of the target's vertex normals interpolated at the
/// corners' `landings`.
fn folded_faces(
    mesh: &SemiRegularMesh,
    target: &TriMesh,
    positions: &[DVec3],
    landings: &[(usize, DVec3)],
) -> usize {
    let target_normals = vertex_normals(target);
    let landing_normals: Vec<DVec3> = landings
        .iter()
        .map(|&l| interpolate(&target.faces, &target_normals, l))
        .collect();
    mesh.faces[mesh.depth()]
        .iter()
        .filter(|f| {
            let [a, b, c] = f.map(|i| positions[i as usize]);
            let local: DVec3 = f.iter().map(|&i| landing_normals[i as usize]).sum();
            triangle_normal(a, b, c).dot(local) <= 0.0
        })
        .count()
}
