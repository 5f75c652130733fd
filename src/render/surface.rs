//! A trained model's surface as a mesh: the zero level set of its SDF on a grid over the
//! bounding sphere's cube, closed by the sphere (marching cubes with shared vertices, the
//! largest component), mapped to world coordinates by the scene's `scale_mat`, and vertex
//! colours from its appearance network.

use burn::module::Module;
use glam::{DMat4, DVec3};

use super::{shade, CHUNK};
use crate::config::RunConfig;
use crate::field::appearance::AppearanceNetwork;
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
use crate::mesh::extract::{closed_by_sphere, extract_isosurface, ExtractOptions};
use crate::mesh::TriMesh;
use crate::trace::occupancy::occupancy_grid;

/// The zero level set of `model`'s SDF on a `resolution`³ grid over [−r, r]³ (r: the ray
/// tracer's bounding sphere), closed by the sphere ([`closed_by_sphere`]), in world
/// coordinates. With `ray_tracer.occupancy` the network is
/// evaluated only at the grid points in occupied cells of an occupancy grid built first
/// ([`crate::trace::occupancy::OccupancyGrid::sdf_where_occupied`]).
pub fn extract_surface(
    model: &IdrModel,
    config: &RunConfig,
    scale_mat: &DMat4,
    resolution: usize,
    largest_component: bool,
) -> TriMesh {
    let sdf = SdfInference::from_network(&model.sdf);
    let r = config.ray_tracer.bounding_sphere;
    let occupancy = occupancy_grid(&|p| sdf.sdf(p), &config.ray_tracer, None);
    // What the SDF puts inside the sphere, closed by the sphere where it reaches it (a scene
    // without masks can leave its surface open on the sphere: part of the backdrop).
    let inside = |p: &[DVec3]| match &occupancy {
        Some(grid) => grid.sdf_where_occupied(&|q| sdf.sdf(q), p),
        None => sdf.sdf(p),
    };
    extract_isosurface(
        closed_by_sphere(inside, r),
        &ExtractOptions {
            resolution,
            min: DVec3::splat(-r),
            max: DVec3::splat(r),
            iso: 0.0,
            largest_component,
            // The Eikonal term keeps |∇f| near 1; 2 leaves room (and the band doubles it).
            lipschitz: Some(2.0),
        },
        scale_mat,
    )
}

/// Vertex colours of a surface (points in normalised space): the view input is the normal,
/// i.e. each point seen head-on along −n (what NeuS users do for coloured meshes).
pub fn surface_colours(
    sdf: &SdfInference,
    appearance: &AppearanceNetwork,
    points: &[DVec3],
) -> Vec<[u8; 3]> {
    let appearance = appearance.valid();
    points
        .chunks(CHUNK)
        .flat_map(|chunk| {
            let eval = sdf.evaluate(chunk, true, true);
            let normals: Vec<DVec3> = eval
                .gradient
                .iter()
                .map(|g| DVec3::from_array(g.map(f64::from)).normalize_or_zero())
                .collect();
            let rgb = shade(&appearance, chunk, &eval, &normals);
            rgb.chunks(3)
                .map(|c| std::array::from_fn(|i| (c[i].clamp(0.0, 1.0) * 255.0).round() as u8))
                .collect::<Vec<[u8; 3]>>()
        })
        .collect()
}

/// Vertex colours of a world-space mesh (`scale_mat`: normalised → world) from `model`'s
/// appearance network, as [`surface_colours`].
pub fn mesh_colours(model: &IdrModel, mesh: &TriMesh, scale_mat: &DMat4) -> Vec<[u8; 3]> {
    let to_normalised = scale_mat.inverse();
    let points: Vec<DVec3> = mesh
        .positions
        .iter()
        .map(|&p| to_normalised.transform_point3(p))
        .collect();
    surface_colours(
        &SdfInference::from_network(&model.sdf),
        &model.appearance,
        &points,
    )
}
