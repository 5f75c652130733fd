//! Light-space shadows: lit(T) is the occluder subtraction of [`super::visibility`] done in
//! light space — orthographic along the light direction ℓ, a point X at q = (X·e₁, X·e₂) with
//! height h = X·ℓ (h grows towards the light) — mapped back onto T's image through T's plane
//! (after cutting it to the part of T inside the view's guard frustum, where that map is
//! defined and convex polygons stay convex).

use std::borrow::Cow;

use glam::DVec3;

use super::bins::Bins;
use super::plane::{affine_plane, barycentric};
use super::polygon::{
    area_value, bounds, clip_convex, clip_halfplane, counter_clockwise, Polygon, MIN_AREA,
};
use super::projection::{face_corners, View};
use super::real::{LocalFn, Real, V2, V3};
use super::visibility::{Cover, Occluder, Occluders};

/// A triangle in light space.
pub(super) struct LightTri<R> {
    poly: Polygon<R>,
    /// h = a·q₁ + b·q₂ + c over the light plane (h grows towards the light).
    height: [R; 3],
    /// The largest coordinate of its world corners: the scale of the rounding of h = X·ℓ.
    scale: f64,
    bbox: [f64; 4],
}

impl<R> Occluder<R> for LightTri<R> {
    fn parts(&self) -> (&Polygon<R>, &[R; 3], &[f64; 4]) {
        (&self.poly, &self.height, &self.bbox)
    }
    fn rounding_scale(&self) -> f64 {
        self.scale
    }
}

/// The largest coordinate of the world corners `x`.
fn coordinate_scale<R: Real>(x: [&V3<R>; 3]) -> f64 {
    x.iter()
        .map(|p| p.value().abs().max_element())
        .fold(0.0, f64::max)
}

/// Light-space frame (e₁, e₂, ℓ) for a unit light direction ℓ.
fn light_frame<R: Real>(l: &V3<R>) -> (V3<R>, V3<R>) {
    let lv = l.value().abs();
    let axis = if lv.x <= lv.y && lv.x <= lv.z {
        DVec3::X
    } else if lv.y <= lv.z {
        DVec3::Y
    } else {
        DVec3::Z
    };
    let e1 = V3::<R>::constant(axis).cross(l).normalized();
    let e2 = l.cross(&e1);
    (e1, e2)
}

/// The light plane: the frame (e₁, e₂, ℓ) of a unit light direction ℓ.
struct LightPlane<R> {
    l: V3<R>,
    e1: V3<R>,
    e2: V3<R>,
}

/// A triangle on the light plane.
struct LightFace<R> {
    /// Corners in face order, q = (X·e₁, X·e₂).
    q: [V2<R>; 3],
    /// The height h = X·ℓ as an affine function of q.
    height: [R; 3],
    /// The corners, counter-clockwise.
    poly: Polygon<R>,
}

impl<R: Real> LightPlane<R> {
    /// A triangle (world corners `x`) on the light plane; `None` when degenerate there.
    fn project(&self, x: [&V3<R>; 3]) -> Option<LightFace<R>> {
        let q = x.map(|x| V2::new(x.dot(&self.e1), x.dot(&self.e2)));
        let height = affine_plane(&q, x.map(|x| x.dot(&self.l)))?;
        let poly = counter_clockwise(q.to_vec());
        Some(LightFace { q, height, poly })
    }

    /// A face as a shadow caster; `None` when not finite, degenerate, or (with
    /// `cull_back_faces`) facing away from the light.
    fn caster(&self, x: [&V3<R>; 3], cull_back_faces: bool) -> Option<LightTri<R>> {
        let [x0, x1, x2] = x;
        if !(x0.value().is_finite() && x1.value().is_finite() && x2.value().is_finite()) {
            return None;
        }
        if cull_back_faces && x1.sub(x0).cross(&x2.sub(x0)).value().dot(self.l.value()) <= 0.0 {
            return None;
        }
        let LightFace { height, poly, .. } = self.project(x)?;
        if area_value(&poly) <= MIN_AREA {
            return None;
        }
        let bbox = bounds(&poly);
        Some(LightTri {
            poly,
            height,
            scale: coordinate_scale(x),
            bbox,
        })
    }
}

/// The scene seen from the light: the light plane and every face as a binned shadow caster.
pub(super) struct LightSpace<R> {
    plane: LightPlane<R>,
    casters: Occluders<LightTri<R>>,
}

impl<R: Real> LightSpace<R> {
    /// The casters of the mesh (`positions`, `faces`) under the unit light direction `l`.
    pub(super) fn new(
        positions: &[V3<R>],
        faces: &[[u32; 3]],
        l: &V3<R>,
        cull_back_faces: bool,
    ) -> Self {
        let (e1, e2) = light_frame(l);
        let plane = LightPlane {
            l: l.clone(),
            e1,
            e2,
        };
        let triangles: Vec<Option<LightTri<R>>> = faces
            .iter()
            .map(|f| plane.caster(face_corners(positions, f), cull_back_faces))
            .collect();
        let bins = Bins::light_grid(
            faces.len(),
            triangles.iter().map(|t| t.as_ref().map(|t| &t.bbox)),
        );
        let casters = Occluders { triangles, bins };
        LightSpace { plane, casters }
    }

    /// The parts of the `visible` image pieces of face `index` (world corners `x`) that the
    /// light reaches: the face's light-space polygon less the casters above it, cut to the
    /// view's guard frustum (for a face reaching outside it, e.g. behind the camera), mapped
    /// onto the image and intersected with the visible pieces — unless they are the whole face
    /// (`whole`), which holds those parts already — or the visible pieces themselves when no
    /// caster is above any part of the face; `None` when the face is degenerate in light space.
    /// `casters`, when given, are the only casters considered: a first pass's
    /// [`Cover::Partly`] of [`LightSpace::shadowing`].
    pub(super) fn lit_pieces<'v>(
        &self,
        index: usize,
        x: [&V3<R>; 3],
        view: &View<R>,
        (visible, whole): (&'v [Polygon<R>], bool),
        casters: Option<&[u32]>,
    ) -> Option<Cow<'v, [Polygon<R>]>> {
        let face = self.plane.project(x)?;
        let lit = self.casters.uncovered_among(
            index,
            &face.poly,
            &face.height,
            coordinate_scale(x),
            casters,
            None,
        );
        if lit.whole {
            return Some(Cow::Borrowed(visible));
        }
        let frustum = view.frustum_on(&face.q, x)?;
        let lit_image: Vec<Polygon<R>> = lit
            .pieces
            .into_iter()
            .filter_map(|p| {
                let p = frustum.iter().try_fold(p, |p, [a, b, c]| {
                    let p = clip_halfplane(&p, a, b, c);
                    (!p.is_empty()).then_some(p)
                })?;
                Some(counter_clockwise(
                    p.iter().map(|p| to_image(p, &face.q, x, view)).collect(),
                ))
            })
            .collect();
        Some(Cow::Owned(if whole {
            lit_image
                .into_iter()
                .filter(|p| area_value(p) > MIN_AREA)
                .collect()
        } else {
            intersections(visible, &lit_image)
        }))
    }
}

impl LightSpace<f64> {
    /// Whether face `index` (world corners `x`) is lit wholly, partly or not at all (`None`
    /// when it is degenerate in light space): the light-space subtraction of
    /// [`Self::lit_pieces`] alone, in values ([`Occluders::cover`]).
    pub(super) fn shadowing(&self, index: usize, x: [&V3<f64>; 3]) -> Option<Cover> {
        let face = self.plane.project(x)?;
        Some(
            self.casters
                .cover(index, &face.poly, &face.height, coordinate_scale(x)),
        )
    }
}

/// Light plane → T (barycentrics in light space, T's light-plane corners `q` and world
/// corners `x`) → image; preaccumulated ([`LightToImage`]).
fn to_image<R: Real>(p: &V2<R>, q: &[V2<R>; 3], x: [&V3<R>; 3], view: &View<R>) -> V2<R> {
    let zero = R::constant(0.0);
    let (centre, rotation) = view.pose();
    let omega = rotation.map_or([&zero, &zero, &zero], |w| [&w.x, &w.y, &w.z]);
    let ([q0, q1, q2], [x0, x1, x2]) = (q, x);
    let inputs = [
        &p.x, &p.y, &q0.x, &q0.y, &q1.x, &q1.y, &q2.x, &q2.y, &x0.x, &x0.y, &x0.z, &x1.x, &x1.y,
        &x1.z, &x2.x, &x2.y, &x2.z, &centre.x, &centre.y, &centre.z, omega[0], omega[1], omega[2],
    ];
    let [u, v] = R::apply(&LightToImage { view }, inputs);
    V2::new(u, v)
}

/// [`to_image`]'s arithmetic: X = Σ bₖ(p) Xₖ with the barycentrics bₖ of p in the triangle q,
/// then the pixel of X; inputs (p, q₀, q₁, q₂, X₀, X₁, X₂, C, ω) component by component.
struct LightToImage<'v, R> {
    view: &'v View<R>,
}

impl<R: Real> LocalFn<23, 2> for LightToImage<'_, R> {
    fn eval<S: Real>(&self, i: [S; 23]) -> [S; 2] {
        let v2 = |k: usize| V2::new(i[k].clone(), i[k + 1].clone());
        let v3 = |k: usize| V3::new(i[k].clone(), i[k + 1].clone(), i[k + 2].clone());
        let [b0, b1, b2] = barycentric(&v2(0), &[v2(2), v2(4), v2(6)]);
        let x = v3(8).mul(&b0).add(&v3(11).mul(&b1)).add(&v3(14).mul(&b2));
        let view = self.view.with_pose_in(v3(17), v3(20));
        let V2 { x: u, y: v } = view.project(&x).0;
        [u, v]
    }
}

/// The pairwise intersections of two sets of convex pieces, slivers dropped.
fn intersections<R: Real>(a: &[Polygon<R>], b: &[Polygon<R>]) -> Vec<Polygon<R>> {
    let mut both = Vec::new();
    for v in a {
        for lp in b {
            let c = clip_convex(v, lp);
            if !c.is_empty() && area_value(&c) > MIN_AREA {
                both.push(c);
            }
        }
    }
    both
}
