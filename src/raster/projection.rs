//! The triangles as one camera sees them: pinhole projection and, per face, its
//! counter-clockwise image polygon, its inverse-depth plane 1/z = a·u + b·v + c, its normal on
//! the side facing the camera and the triangles its albedo is interpolated over.
//!
//! A face with a corner outside the guard frustum — behind z = [`NEAR`] (camera depth), or
//! projecting more than a guard band of max(W, H) pixels outside the W × H image — is first
//! clipped to that frustum in camera space (Sutherland–Hodgman against its five planes, each a
//! linear function of the camera-space point). So a triangle crossing the camera plane keeps its
//! front part, which shows and occludes, and no image polygon reaches far beyond the image (its
//! coordinates, and their rounding, stay at the image's scale). The clipped polygon is convex
//! (the central projection of a planar convex polygon in front of the camera is convex).

use glam::{DMat3, DVec3};

use super::bins::Bins;
use super::plane::{affine_plane, eval_affine};
use super::polygon::{area_value, bounds, cut_by_values, Lerp, Polygon, MIN_AREA};
use super::real::{Real, V2, V3};
use super::visibility::{Occluder, Occluders};
use crate::camera::Camera;

/// Smallest camera depth a rendered point may have: the near plane of the guard frustum.
pub const NEAR: f64 = 1e-6;

/// A plane of the guard frustum: the inside is p·x_c ≥ d (x_c in camera coordinates).
#[derive(Clone, Copy)]
struct FrustumPlane {
    p: DVec3,
    d: f64,
}

impl FrustumPlane {
    /// p·x_c − d (≥ 0 inside).
    fn value<R: Real>(&self, xc: &V3<R>) -> R {
        xc.x.scaled(self.p.x) + xc.y.scaled(self.p.y) + xc.z.scaled(self.p.z) - R::constant(self.d)
    }
}

/// The five planes of the guard frustum of a W × H image: with K's rows k₀, k₁ and z the
/// camera depth, u ≥ u₀ ⇔ (k₀ − u₀ e_z)·x_c ≥ 0 (as z > 0), likewise u ≤ u₁, v ≥ v₀, v ≤ v₁
/// for the image rectangle [−½, W − ½] × [−½, H − ½] widened by max(W, H) on each side, and
/// z ≥ [`NEAR`]. The four side planes alone already imply z ≥ 0.
fn guard_frustum(k: &DMat3, (width, height): (u32, u32)) -> [FrustumPlane; 5] {
    let guard = width.max(height) as f64;
    let (u0, u1) = (-0.5 - guard, width as f64 - 0.5 + guard);
    let (v0, v1) = (-0.5 - guard, height as f64 - 0.5 + guard);
    let (k0, k1) = (k.row(0), k.row(1));
    let plane = |p: DVec3| FrustumPlane { p, d: 0.0 };
    [
        plane(k0 - u0 * DVec3::Z),
        plane(u1 * DVec3::Z - k0),
        plane(k1 - v0 * DVec3::Z),
        plane(v1 * DVec3::Z - k1),
        FrustumPlane {
            p: DVec3::Z,
            d: NEAR,
        },
    ]
}

/// A pinhole camera and the guard frustum of its W × H image, in the scalar type R.
///
/// The pose may carry variables, for derivatives with respect to it. The camera rendered is
/// then `camera.pose.perturbed(ω, ΔC)`: its camera-to-world rotation exp([ω]×) R₀ᵀ (an
/// increment in the world frame, applied on the left, as camera refinement's (ω, Δc) in
/// `train/cameras.rs`) and its centre C = C₀ + ΔC. With R₀ the world-to-camera rotation,
///   x_c = R₀ exp(−[ω]×) (X − C) = R₀ (y + y × ω) + O(|ω|²),   y = X − C,
/// so at ω = 0 the first derivatives of the first-order form are exact:
/// ∂x_c/∂ω_k = R₀ (y × e_k), ∂x_c/∂C = −R₀. ω is evaluated at 0, where the value is R₀ y
/// exactly (y + y × 0 = y).
pub(super) struct View<R> {
    world_to_camera: DMat3,
    centre: V3<R>,
    /// ω (at value 0) when the rotation is differentiated; `None` for a constant rotation.
    rotation: Option<V3<R>>,
    k: DMat3,
    frustum: [FrustumPlane; 5],
}

impl<R: Real> View<R> {
    /// A constant camera.
    pub(super) fn new(camera: &Camera, size: (u32, u32)) -> Self {
        Self::with_pose(camera, size, V3::<R>::constant(camera.pose.centre), None)
    }

    /// The camera with centre `centre` (of value C) and rotation increment `rotation` (of
    /// value 0; `None`: no increment).
    pub(super) fn with_pose(
        camera: &Camera,
        size: (u32, u32),
        centre: V3<R>,
        rotation: Option<V3<R>>,
    ) -> Self {
        View {
            world_to_camera: camera.pose.world_to_camera(),
            centre,
            rotation,
            k: camera.k,
            frustum: guard_frustum(&camera.k, size),
        }
    }

    /// The pose's variables: the centre and, when it is differentiated, the rotation
    /// increment ω.
    pub(super) fn pose(&self) -> (&V3<R>, Option<&V3<R>>) {
        (&self.centre, self.rotation.as_ref())
    }

    /// The same camera with its pose variables in another scalar type S (for
    /// [`Real::apply`]): `rotation` is used only where this view has one.
    pub(super) fn with_pose_in<S: Real>(&self, centre: V3<S>, rotation: V3<S>) -> View<S> {
        View {
            world_to_camera: self.world_to_camera,
            centre,
            rotation: self.rotation.as_ref().map(|_| rotation),
            k: self.k,
            frustum: self.frustum,
        }
    }

    /// The same camera in values (ω kept where this view has one, at its value 0: the same
    /// f64 arithmetic as the values of the pass in R).
    pub(super) fn values(&self) -> View<f64> {
        let rotation = self.rotation.as_ref().map_or(DVec3::ZERO, |w| w.value());
        self.with_pose_in(V3::constant(self.centre.value()), V3::constant(rotation))
    }

    /// x_c = R₀ (y + y × ω), y = X − C (x_c = R₀ y without a rotation increment).
    fn camera_space(&self, x: &V3<R>) -> V3<R> {
        let y = x.sub(&self.centre);
        let y = match &self.rotation {
            Some(omega) => y.add(&y.cross(omega)),
            None => y,
        };
        y.transformed(&self.world_to_camera)
    }

    /// The pixel of a camera-space point: (K x_c)_{x,y} / z.
    fn pixel(&self, xc: &V3<R>) -> V2<R> {
        let h = xc.transformed(&self.k);
        let inv = R::constant(1.0).over(&h.z);
        V2::new(h.x.times(&inv), h.y.times(&inv))
    }

    /// Pinhole projection of a world point: pixel and camera depth.
    pub(super) fn project(&self, x: &V3<R>) -> (V2<R>, R) {
        let xc = self.camera_space(x);
        (self.pixel(&xc), xc.z)
    }

    /// The frustum planes that some of the camera-space points `xc` lie outside of.
    fn planes_cutting(&self, xc: &[V3<R>]) -> Vec<FrustumPlane> {
        self.frustum
            .iter()
            .filter(|plane| xc.iter().any(|x| plane.value(x).value() < 0.0))
            .copied()
            .collect()
    }

    /// The guard frustum's half-planes on the plane of a triangle with world corners `x`,
    /// parametrised affinely by `q` (its corners' coordinates there): the planes its corners
    /// are not all inside of, as g(q) = a·q₁ + b·q₂ + c ≥ 0 (g affine in the world point, which
    /// is affine in q on the triangle's plane). Empty for a triangle inside the frustum;
    /// `None` when `q` is degenerate.
    pub(super) fn frustum_on(&self, q: &[V2<R>; 3], x: [&V3<R>; 3]) -> Option<Vec<[R; 3]>> {
        let xc = x.map(|x| self.camera_space(x));
        self.planes_cutting(&xc)
            .iter()
            .map(|plane| affine_plane(q, xc.clone().map(|x| plane.value(&x))))
            .collect()
    }
}

/// A corner of a face's clipped polygon: its camera-space point and its barycentric weights on
/// the face's three corners (both affine along the edges clipping cuts).
#[derive(Clone)]
struct ClipVertex<R> {
    xc: V3<R>,
    weights: [R; 3],
}

impl<R: Real> Lerp<R> for ClipVertex<R> {
    fn lerp(&self, other: &Self, t: &R) -> Self {
        let mix = |a: &R, b: &R| a.plus(&b.minus(a).times(t));
        ClipVertex {
            xc: self.xc.add(&other.xc.sub(&self.xc).mul(t)),
            weights: [0, 1, 2].map(|i| mix(&self.weights[i], &other.weights[i])),
        }
    }
}

/// A triangle of the image that a face's albedo is interpolated over, affinely: the face itself,
/// or one of the fan over its clipped polygon.
pub(super) struct ShadingTri<R> {
    /// Image corners, counter-clockwise.
    pub(super) corners: [V2<R>; 3],
    /// Each corner's barycentric weights on the face's corners.
    pub(super) weights: [[R; 3]; 3],
}

/// A triangle prepared for one view.
pub(super) struct Tri<R> {
    /// Image polygon (of the part inside the guard frustum), counter-clockwise.
    pub(super) poly: Polygon<R>,
    /// The triangles covering `poly` that the albedo is interpolated over: one (the face) when
    /// nothing was clipped, else the fan from `poly`'s first vertex.
    pub(super) shading: Vec<ShadingTri<R>>,
    /// 1/z = a·u + b·v + c on the image.
    pub(super) inv_depth: [R; 3],
    /// Unit normal on the side facing the camera.
    pub(super) normal: V3<R>,
    /// The largest |1/z| at `poly`'s corners: the scale of the rounding of `inv_depth`.
    pub(super) scale: f64,
    bbox: [f64; 4],
}

impl<R> Occluder<R> for Tri<R> {
    fn parts(&self) -> (&Polygon<R>, &[R; 3], &[f64; 4]) {
        (&self.poly, &self.inv_depth, &self.bbox)
    }
    fn rounding_scale(&self) -> f64 {
        self.scale
    }
}

/// The faces as `view` sees them in a width × height image, binned by image tile. Back faces
/// are dropped when `cull_back_faces`.
pub(super) fn image_triangles<R: Real>(
    positions: &[V3<R>],
    faces: &[[u32; 3]],
    view: &View<R>,
    size: (u32, u32),
    cull_back_faces: bool,
) -> Occluders<Tri<R>> {
    let camera_space: Vec<V3<R>> = positions.iter().map(|x| view.camera_space(x)).collect();
    let triangles: Vec<Option<Tri<R>>> = faces
        .iter()
        .map(|f| image_triangle(f, &camera_space, positions, view, size, cull_back_faces))
        .collect();
    let bins = Bins::image_tiles(size, triangles.iter().map(|t| t.as_ref().map(|t| &t.bbox)));
    Occluders { triangles, bins }
}

/// The world corners of face `f`.
pub(super) fn face_corners<'p, R>(positions: &'p [V3<R>], f: &[u32; 3]) -> [&'p V3<R>; 3] {
    f.map(|i| &positions[i as usize])
}

/// Face `f` (camera-space vertices `camera_space`, world ones `positions`) prepared for
/// `view`: clipped to the guard frustum, projected, its albedo triangles and 1/z plane; `None`
/// when a vertex is not finite, nothing is left in the frustum, the image is degenerate or off
/// the image, or it is a culled back face.
fn image_triangle<R: Real>(
    f: &[u32; 3],
    camera_space: &[V3<R>],
    positions: &[V3<R>],
    view: &View<R>,
    (width, height): (u32, u32),
    cull_back_faces: bool,
) -> Option<Tri<R>> {
    let xc = f.map(|i| camera_space[i as usize].clone());
    if !xc.iter().all(|x| x.value().is_finite()) {
        return None;
    }
    let [x0, x1, x2] = face_corners(positions, f);
    let n3 = x1.sub(x0).cross(&x2.sub(x0));
    let front = n3.value().dot(view.centre.value() - x0.value()) > 0.0;
    if cull_back_faces && !front {
        return None;
    }
    let normal = if front {
        n3
    } else {
        n3.mul(&R::constant(-1.0))
    }
    .normalized();

    let unit = |i: usize| [0, 1, 2].map(|j| R::constant(if i == j { 1.0 } else { 0.0 }));
    let mut clipped: Vec<ClipVertex<R>> = (0..3)
        .map(|i| ClipVertex {
            xc: xc[i].clone(),
            weights: unit(i),
        })
        .collect();
    for plane in view.planes_cutting(&xc) {
        let values: Vec<R> = clipped.iter().map(|v| plane.value(&v.xc)).collect();
        let sides: Vec<f64> = values.iter().map(R::value).collect();
        let cut = |p: &ClipVertex<R>, q: &ClipVertex<R>, i: usize, j: usize| {
            let t = values[i].over(&values[i].minus(&values[j]));
            p.lerp(q, &t)
        };
        clipped = cut_by_values(clipped, &sides, cut, false).0;
        if clipped.is_empty() {
            return None;
        }
    }
    let mut poly: Polygon<R> = clipped.iter().map(|v| view.pixel(&v.xc)).collect();
    if !poly.iter().all(|p| p.value().is_finite()) {
        return None;
    }
    if area_value(&poly) < 0.0 {
        poly.reverse();
        clipped.reverse();
    }
    if area_value(&poly) <= MIN_AREA {
        return None;
    }
    let bbox = bounds(&poly);
    let inside = bbox[2] >= -0.5
        && bbox[3] >= -0.5
        && bbox[0] <= width as f64 - 0.5
        && bbox[1] <= height as f64 - 0.5;
    if !inside {
        return None;
    }
    // The fan from vertex 0 (slivers of collinear clip vertices left out); 1/z through the
    // corners of its largest triangle, the best conditioned fit of the plane.
    let fan: Vec<[usize; 3]> = (1..poly.len() - 1)
        .map(|k| [0, k, k + 1])
        .filter(|t| area_value(&t.map(|i| poly[i].clone())) > MIN_AREA)
        .collect();
    let widest = fan.iter().max_by(|a, b| {
        let size = |t: &[usize; 3]| area_value(&t.map(|i| poly[i].clone()));
        size(a).total_cmp(&size(b))
    })?;
    let inv_depth = affine_plane(
        &widest.map(|i| poly[i].clone()),
        widest.map(|i| R::constant(1.0).over(&clipped[i].xc.z)),
    )?;
    let shading = fan
        .iter()
        .map(|t| ShadingTri {
            corners: t.map(|i| poly[i].clone()),
            weights: t.map(|i| clipped[i].weights.clone()),
        })
        .collect();
    let scale = poly
        .iter()
        .map(|c| eval_affine(&inv_depth, c).value().abs())
        .fold(0.0, f64::max);
    Some(Tri {
        poly,
        shading,
        inv_depth,
        normal,
        scale,
        bbox,
    })
}
