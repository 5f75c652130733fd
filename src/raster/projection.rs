//! The triangles as one camera sees them: pinhole projection of the vertices and, per face,
//! its counter-clockwise image polygon, its inverse-depth plane 1/z = a·u + b·v + c and its
//! normal on the side facing the camera; triangles with a vertex at or behind [`NEAR`] are
//! dropped.

use glam::{DMat3, DVec3};

use super::bins::Bins;
use super::plane::{affine_plane, eval_affine};
use super::polygon::{area, bounds, counter_clockwise, Polygon, MIN_AREA};
use super::real::{Real, V2, V3};
use super::visibility::{Occluder, Occluders, DEPTH_TOLERANCE};
use crate::camera::Camera;

/// Smallest camera depth a rendered vertex may have.
pub const NEAR: f64 = 1e-6;

/// A pinhole camera in the scalar type R.
pub(super) struct View<R> {
    world_to_camera: DMat3,
    centre: V3<R>,
    k: DMat3,
}

impl<R: Real> View<R> {
    pub(super) fn new(camera: &Camera) -> Self {
        View {
            world_to_camera: camera.pose.world_to_camera(),
            centre: V3::<R>::constant(camera.pose.centre),
            k: camera.k,
        }
    }

    /// Pinhole projection of a world point: pixel and camera depth.
    pub(super) fn project(&self, x: &V3<R>) -> (V2<R>, R) {
        let xc = x.sub(&self.centre).transformed(&self.world_to_camera);
        let h = xc.transformed(&self.k);
        let inv = R::constant(1.0) / h.z.clone();
        (V2::new(h.x * inv.clone(), h.y * inv), xc.z)
    }

    /// A vertex's pixel and depth; `None` unless finite and deeper than [`NEAR`].
    fn project_vertex(&self, x: &V3<R>) -> Option<(V2<R>, R)> {
        let (pixel, depth) = self.project(x);
        let finite = pixel.value().is_finite() && depth.value().is_finite();
        (finite && depth.value() > NEAR).then_some((pixel, depth))
    }
}

/// A triangle prepared for one view.
pub(super) struct Tri<R> {
    /// Image polygon, counter-clockwise.
    pub(super) poly: Polygon<R>,
    /// Image corners in face order, for barycentrics.
    pub(super) corners: [V2<R>; 3],
    /// 1/z = a·u + b·v + c on the image.
    pub(super) inv_depth: [R; 3],
    /// Unit normal on the side facing the camera.
    pub(super) normal: V3<R>,
    bbox: [f64; 4],
}

impl<R> Occluder<R> for Tri<R> {
    fn parts(&self) -> (&Polygon<R>, &[R; 3], &[f64; 4]) {
        (&self.poly, &self.inv_depth, &self.bbox)
    }
}

/// The faces as `view` sees them in a width × height image, binned by image tile, with the
/// rounding margin of their inverse depths. Back faces are dropped when `cull_back_faces`.
pub(super) fn image_triangles<R: Real>(
    positions: &[V3<R>],
    faces: &[[u32; 3]],
    view: &View<R>,
    size: (u32, u32),
    cull_back_faces: bool,
) -> Occluders<Tri<R>> {
    // Per vertex: pixel and depth.
    let projected: Vec<Option<(V2<R>, R)>> =
        positions.iter().map(|x| view.project_vertex(x)).collect();
    let eye = view.centre.value();
    let triangles: Vec<Option<Tri<R>>> = faces
        .iter()
        .map(|f| image_triangle(f, &projected, positions, eye, size, cull_back_faces))
        .collect();
    let margin = image_margin(&triangles);
    let bins = Bins::image_tiles(size, triangles.iter().map(|t| t.as_ref().map(|t| &t.bbox)));
    Occluders {
        triangles,
        bins,
        margin,
    }
}

/// The world corners of face `f`.
pub(super) fn face_corners<'p, R>(positions: &'p [V3<R>], f: &[u32; 3]) -> [&'p V3<R>; 3] {
    f.map(|i| &positions[i as usize])
}

/// Face `f` prepared for the view from `eye`; `None` when a vertex is not in front of the
/// camera, the image is degenerate or off the image, or it is a culled back face.
fn image_triangle<R: Real>(
    f: &[u32; 3],
    projected: &[Option<(V2<R>, R)>],
    positions: &[V3<R>],
    eye: DVec3,
    (width, height): (u32, u32),
    cull_back_faces: bool,
) -> Option<Tri<R>> {
    let p = [
        &projected[f[0] as usize],
        &projected[f[1] as usize],
        &projected[f[2] as usize],
    ];
    let [Some(a), Some(b), Some(c)] = p else {
        return None;
    };
    let corners = [a.0.clone(), b.0.clone(), c.0.clone()];
    let inv_depth = affine_plane(
        &corners,
        [
            R::constant(1.0) / a.1.clone(),
            R::constant(1.0) / b.1.clone(),
            R::constant(1.0) / c.1.clone(),
        ],
    )?;
    let [x0, x1, x2] = face_corners(positions, f);
    let n3 = x1.sub(x0).cross(&x2.sub(x0));
    let front = n3.value().dot(eye - x0.value()) > 0.0;
    if cull_back_faces && !front {
        return None;
    }
    let normal = if front {
        n3
    } else {
        n3.mul(&R::constant(-1.0))
    }
    .normalized();
    let poly = counter_clockwise(corners.to_vec());
    if area(&poly).value() <= MIN_AREA {
        return None;
    }
    let bbox = bounds(&poly);
    let inside = bbox[2] >= -0.5
        && bbox[3] >= -0.5
        && bbox[0] <= width as f64 - 0.5
        && bbox[1] <= height as f64 - 0.5;
    inside.then_some(Tri {
        poly,
        corners,
        inv_depth,
        normal,
        bbox,
    })
}

/// Rounding margin of the image occlusion tests: relative to the largest inverse depth.
fn image_margin<R: Real>(triangles: &[Option<Tri<R>>]) -> f64 {
    DEPTH_TOLERANCE
        * triangles
            .iter()
            .flatten()
            .flat_map(|t| {
                t.corners
                    .iter()
                    .map(|c| eval_affine(&t.inv_depth, c).value().abs())
            })
            .fold(0.0, f64::max)
}
