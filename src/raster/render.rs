//! The exact object-space renderer: each pixel's value is the exact area integral, over the
//! pixel square, of the radiance of the visible parts of the triangles.
//!
//! For a triangle T (projected by the pinhole camera; triangles with a vertex at or behind
//! [`NEAR`] are dropped):
//! 1. visible(T) = T − ∪_O (O ∩ {u : 1/z_O(u) > 1/z_T(u)}): on a plane, the inverse depth
//!    1/z is an affine function of the image point u, so the part of an occluder O in front of
//!    T is O clipped by one half-plane — a convex polygon — and the subtraction is exact, even
//!    for intersecting triangles. The work is done tile by tile (8×8 pixels): T is clipped to
//!    each tile it touches and only the occluders binned in that tile are subtracted.
//! 2. With shadows, lit(T) is the same subtraction in light space (orthographic along the light
//!    direction ℓ, height h = X·ℓ), mapped back onto T's image through T's plane.
//! 3. Radiance: L = albedo · (ambient + direct · max(0, n·ℓ) · [lit]), n the face normal on
//!    the side facing the camera (two-sided for open meshes; back faces culled for closed ones).
//!    The albedo is interpolated affinely over T's image (so its integral over a convex piece
//!    is area × albedo(centroid), exactly); this is the screen-space approximation of the
//!    perspective-correct interpolation, exact for per-face albedo.
//! 4. Every piece is clipped against each pixel square it touches; the pixel gets area ×
//!    radiance, the coverage gets the area.
//!
//! The code is generic over [`Real`], so running it with [`Dual`] numbers gives exact
//! derivatives of the same integrals with respect to vertex positions, albedo and light.

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use super::polygon::{
    area, bounds, centroid, clip_convex, clip_halfplane, counter_clockwise, subtract_convex,
    Polygon, MIN_AREA,
};
use super::real::{Dual, Real, V2, V3};
use crate::camera::Camera;
use crate::mesh::topology::is_closed;
use crate::mesh::TriMesh;

/// Smallest camera depth a rendered vertex may have.
pub const NEAR: f64 = 1e-6;
/// Relative margin by which an occluder's inverse depth (or light height) must exceed the
/// target's to hide it: rounding noise along shared edges is ignored.
const DEPTH_TOLERANCE: f64 = 1e-11;
/// Image tile size (pixels) for occluder candidates.
const TILE: f64 = 8.0;
/// Light-space grid cells per side for shadow-caster candidates: 2√F, within these bounds.
const LIGHT_GRID_MIN: usize = 16;
const LIGHT_GRID_MAX: usize = 1024;

/// A directional light with ambient term.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Direction towards the light (any non-zero length; normalised inside).
    pub direction: DVec3,
    pub ambient: f64,
    pub direct: f64,
}

/// Rendering switches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    pub shadows: bool,
    /// Colour of uncovered pixel area.
    pub background: [f64; 3],
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            shadows: true,
            background: [0.0; 3],
        }
    }
}

/// A rendered view. Per pixel: RGB, covered area (the soft mask, in [0, 1]), the mean depth
/// of the visible surface (0 where none) and its mean normal (zero where none).
#[derive(Clone, Debug)]
pub struct Rendered {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[f64; 3]>,
    pub coverage: Vec<f64>,
    pub depth: Vec<f64>,
    pub normal: Vec<DVec3>,
}

/// Where each parameter sits in a derivative's sparse index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamLayout {
    pub vertices: usize,
}

impl ParamLayout {
    /// Vertex `v`'s coordinate `axis` (0, 1, 2 = x, y, z).
    pub fn position(&self, v: usize, axis: usize) -> u32 {
        (3 * v + axis) as u32
    }
    /// Component `k` of the light direction vector (before normalisation).
    pub fn light_direction(&self, k: usize) -> u32 {
        (3 * self.vertices + k) as u32
    }
    pub fn ambient(&self) -> u32 {
        (3 * self.vertices + 3) as u32
    }
    pub fn direct(&self) -> u32 {
        (3 * self.vertices + 4) as u32
    }
    /// Vertex `v`'s albedo channel `c`.
    pub fn albedo(&self, v: usize, c: usize) -> u32 {
        (3 * self.vertices + 5 + 3 * v + c) as u32
    }
    pub fn count(&self) -> usize {
        6 * self.vertices + 5
    }
}

/// The scene in the scalar type R.
struct Inputs<'a, R> {
    positions: Vec<V3<R>>,
    albedo: Vec<[R; 3]>,
    faces: &'a [[u32; 3]],
    light_direction: V3<R>,
    ambient: R,
    direct: R,
}

/// A triangle prepared for one view.
struct Tri<R> {
    /// Image polygon, counter-clockwise.
    poly: Polygon<R>,
    /// Image corners in face order, for barycentrics.
    corners: [V2<R>; 3],
    /// 1/z = a·u + b·v + c on the image.
    inv_depth: [R; 3],
    /// Unit normal on the side facing the camera.
    normal: V3<R>,
    bbox: [f64; 4],
}

/// A triangle in light space.
struct LightTri<R> {
    poly: Polygon<R>,
    /// h = a·q₁ + b·q₂ + c over the light plane (h grows towards the light).
    height: [R; 3],
    bbox: [f64; 4],
}

/// One piece's share of one pixel.
struct Fragment<R> {
    pixel: u32,
    coverage: Option<R>,
    rgb: [R; 3],
    depth_area: f64,
    normal_area: DVec3,
}

/// Solves [x_i y_i 1]·(a, b, c) = f_i (Cramer); `None` for collinear points.
fn affine_plane<R: Real>(p: &[V2<R>; 3], f: [R; 3]) -> Option<[R; 3]> {
    let e1 = p[1].sub(&p[0]);
    let e2 = p[2].sub(&p[0]);
    let det = e1.cross(&e2);
    if det.value().abs() < 1e-300 {
        return None;
    }
    let (d1, d2) = (f[1].clone() - f[0].clone(), f[2].clone() - f[0].clone());
    // a·e1 + b·e1y... : [e1x e1y; e2x e2y] (a, b) = (d1, d2).
    let a = (d1.clone() * e2.y.clone() - d2.clone() * e1.y.clone()) / det.clone();
    let b = (d2 * e1.x.clone() - d1 * e2.x.clone()) / det;
    let c = f[0].clone() - a.clone() * p[0].x.clone() - b.clone() * p[0].y.clone();
    Some([a, b, c])
}

fn eval_affine<R: Real>(plane: &[R; 3], p: &V2<R>) -> R {
    plane[0].clone() * p.x.clone() + plane[1].clone() * p.y.clone() + plane[2].clone()
}

/// Barycentric coordinates of p in the triangle q (affine in p).
fn barycentric<R: Real>(p: &V2<R>, q: &[V2<R>; 3]) -> [R; 3] {
    let (e1, e2) = (q[1].sub(&q[0]), q[2].sub(&q[0]));
    let s = e1.cross(&e2);
    let rel = p.sub(&q[0]);
    let b1 = rel.cross(&e2) / s.clone();
    let b2 = e1.cross(&rel) / s;
    let b0 = R::constant(1.0) - b1.clone() - b2.clone();
    [b0, b1, b2]
}

/// Pinhole projection of a world point: pixel and camera depth.
fn project<R: Real>(
    x: &V3<R>,
    centre: &V3<R>,
    world_to_camera: &glam::DMat3,
    k: &glam::DMat3,
) -> (V2<R>, R) {
    let xc = x.sub(centre).transformed(world_to_camera);
    let h = xc.transformed(k);
    let inv = R::constant(1.0) / h.z.clone();
    (V2::new(h.x * inv.clone(), h.y * inv), xc.z)
}

fn overlaps(a: &[f64; 4], b: &[f64; 4]) -> bool {
    a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3]
}

/// The triangle whose uncovered parts are sought: index, polygon, affine plane (inverse depth
/// or light height) and the rounding margin of that plane.
struct Occludee<'t, R> {
    index: usize,
    poly: &'t [V2<R>],
    plane: &'t [R; 3],
    margin: f64,
}

/// Subtracts from `pieces` (parts of `target`, within `piece_bbox`) the parts of the
/// occluders that lie in front of the target's plane (larger by more than its margin); planes
/// within the margin of each other at the target's corners count as coincident, and the lower
/// face index is in front.
fn subtract_nearer<'a, R: Real + 'a>(
    mut pieces: Vec<Polygon<R>>,
    target: &Occludee<R>,
    piece_bbox: &[f64; 4],
    candidates: &[u32],
    occluder: impl Fn(usize) -> Option<(&'a Polygon<R>, &'a [R; 3], &'a [f64; 4])>,
) -> Vec<Polygon<R>> {
    let (target_poly, target_plane, margin) = (target.poly, target.plane, target.margin);
    for &o in candidates {
        let o = o as usize;
        if o == target.index {
            continue;
        }
        let Some((poly, plane, bbox)) = occluder(o) else {
            continue;
        };
        if !overlaps(bbox, piece_bbox) {
            continue;
        }
        let diff = [
            plane[0].clone() - target_plane[0].clone(),
            plane[1].clone() - target_plane[1].clone(),
            plane[2].clone() - target_plane[2].clone(),
        ];
        let at_corners: Vec<f64> = target_poly
            .iter()
            .map(|p| eval_affine(&diff, p).value())
            .collect();
        let coplanar = at_corners.iter().all(|v| v.abs() <= margin);
        let region = if coplanar {
            // Coincident planes: the lower index is in front, so exactly one of the two shows.
            if o > target.index {
                continue;
            }
            poly.clone()
        } else {
            if at_corners.iter().all(|&v| v <= 0.0) {
                continue;
            }
            // Only where O is in front by more than rounding: a shared edge of two faces gives
            // an empty region, not a sliver of noise.
            clip_halfplane(
                poly,
                &diff[0],
                &diff[1],
                &(diff[2].clone() - R::constant(margin)),
            )
        };
        if region.is_empty() || area(&region).value() <= MIN_AREA {
            continue;
        }
        pieces = subtract_convex(pieces, &region);
        if pieces.is_empty() {
            break;
        }
    }
    pieces
}

/// Spatial bins of polygon bounding boxes over a regular grid.
struct Bins {
    origin: DVec2,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl Bins {
    fn new(origin: DVec2, cell: f64, nx: usize, ny: usize) -> Self {
        Bins {
            origin,
            cell,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
        }
    }

    fn range(&self, bbox: &[f64; 4]) -> Option<(usize, usize, usize, usize)> {
        let to =
            |v: f64, o: f64, n: usize| (((v - o) / self.cell).floor().max(0.0) as usize).min(n - 1);
        if bbox[2] < self.origin.x || bbox[3] < self.origin.y {
            return None;
        }
        let (x0, y0) = (
            to(bbox[0], self.origin.x, self.nx),
            to(bbox[1], self.origin.y, self.ny),
        );
        let (x1, y1) = (
            to(bbox[2], self.origin.x, self.nx),
            to(bbox[3], self.origin.y, self.ny),
        );
        let outside = bbox[0] > self.origin.x + self.cell * self.nx as f64
            || bbox[1] > self.origin.y + self.cell * self.ny as f64;
        (!outside).then_some((x0, y0, x1, y1))
    }

    fn insert(&mut self, id: u32, bbox: &[f64; 4]) {
        if let Some((x0, y0, x1, y1)) = self.range(bbox) {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    self.cells[y * self.nx + x].push(id);
                }
            }
        }
    }

    /// The cells the box touches, as (cell square, ids binned there).
    fn cells_of<R: Real>(&self, bbox: &[f64; 4]) -> Vec<(Polygon<R>, &[u32])> {
        let Some((x0, y0, x1, y1)) = self.range(bbox) else {
            return Vec::new();
        };
        let mut out = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (ax, ay) = (
                    self.origin.x + x as f64 * self.cell,
                    self.origin.y + y as f64 * self.cell,
                );
                let (bx, by) = (ax + self.cell, ay + self.cell);
                let c = |x: f64, y: f64| V2::new(R::constant(x), R::constant(y));
                out.push((
                    vec![c(ax, ay), c(bx, ay), c(bx, by), c(ax, by)],
                    self.cells[y * self.nx + x].as_slice(),
                ));
            }
        }
        out
    }
}

/// The parts of `target` that no occluder covers, computed cell by cell: the polygon is clipped to each grid cell it touches and only
/// the occluders binned in that cell are subtracted, which keeps the work local.
fn uncovered_by_cells<'a, R: Real + 'a>(
    bins: &Bins,
    target: &Occludee<R>,
    occluder: impl Fn(usize) -> Option<(&'a Polygon<R>, &'a [R; 3], &'a [f64; 4])> + Copy,
) -> Vec<Polygon<R>> {
    let poly = target.poly;
    let mut pieces = Vec::new();
    for (cell, ids) in bins.cells_of::<R>(&bounds(poly)) {
        let piece = clip_convex(poly, &cell);
        if piece.is_empty() || area(&piece).value() <= MIN_AREA {
            continue;
        }
        let piece_box = bounds(&piece);
        pieces.extend(subtract_nearer(
            vec![piece],
            target,
            &piece_box,
            ids,
            occluder,
        ));
    }
    pieces
}

/// How a piece's area turns into a pixel's value: radiance per unit area at an image point,
/// and, for the visible (not only lit) pieces, the coverage, depth and normal it adds.
struct PieceShading<'s, R> {
    radiance: &'s dyn Fn(&V2<R>) -> [R; 3],
    depth_at: &'s dyn Fn(DVec2) -> f64,
    normal: DVec3,
    with_coverage: bool,
}

/// Clips convex pieces against the pixel squares of a width × height image and emits one
/// fragment per (piece, pixel).
fn rasterize<R: Real>(
    pieces: &[Polygon<R>],
    (width, height): (u32, u32),
    shading: &PieceShading<R>,
    out: &mut Vec<Fragment<R>>,
) {
    let with_coverage = shading.with_coverage;
    let half = R::constant(0.5);
    for piece in pieces {
        let b = bounds(piece);
        let (c0, c1) = (
            (b[0] + 0.5).floor().max(0.0) as i64,
            ((b[2] + 0.5).floor() as i64).min(width as i64 - 1),
        );
        let (r0, r1) = (
            (b[1] + 0.5).floor().max(0.0) as i64,
            ((b[3] + 0.5).floor() as i64).min(height as i64 - 1),
        );
        for col in c0..=c1 {
            let x = R::constant(col as f64);
            // x ≥ col − ½ and x ≤ col + ½.
            let strip = clip_halfplane(
                piece,
                &R::constant(1.0),
                &R::constant(0.0),
                &(half.clone() - x.clone()),
            );
            let strip = clip_halfplane(
                &strip,
                &R::constant(-1.0),
                &R::constant(0.0),
                &(x + half.clone()),
            );
            if strip.is_empty() {
                continue;
            }
            for row in r0..=r1 {
                let y = R::constant(row as f64);
                let cell = clip_halfplane(
                    &strip,
                    &R::constant(0.0),
                    &R::constant(1.0),
                    &(half.clone() - y.clone()),
                );
                let cell = clip_halfplane(
                    &cell,
                    &R::constant(0.0),
                    &R::constant(-1.0),
                    &(y + half.clone()),
                );
                if cell.is_empty() {
                    continue;
                }
                let a = area(&cell);
                if a.value() <= MIN_AREA {
                    continue;
                }
                let c = centroid(&cell);
                let rad = (shading.radiance)(&c);
                let av = a.value();
                out.push(Fragment {
                    pixel: (row as u32) * width + col as u32,
                    coverage: with_coverage.then(|| a.clone()),
                    rgb: rad.map(|r| r * a.clone()),
                    depth_area: if with_coverage {
                        av * (shading.depth_at)(c.value())
                    } else {
                        0.0
                    },
                    normal_area: if with_coverage {
                        av * shading.normal
                    } else {
                        DVec3::ZERO
                    },
                });
            }
        }
    }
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

fn render_fragments<R: Real + Send + Sync>(
    input: &Inputs<R>,
    camera: &Camera,
    width: u32,
    height: u32,
    options: &RenderOptions,
    cull_back_faces: bool,
) -> Vec<Fragment<R>> {
    let world_to_camera = camera.pose.world_to_camera();
    let centre = V3::<R>::constant(camera.pose.centre);
    let k = camera.k;
    // Per vertex: pixel and depth.
    let projected: Vec<Option<(V2<R>, R)>> = input
        .positions
        .iter()
        .map(|x| {
            let (pixel, depth) = project(x, &centre, &world_to_camera, &k);
            let finite = pixel.value().is_finite() && depth.value().is_finite();
            (finite && depth.value() > NEAR).then_some((pixel, depth))
        })
        .collect();
    let cam_centre = camera.pose.centre;
    let tris: Vec<Option<Tri<R>>> = input
        .faces
        .iter()
        .map(|f| {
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
            let [x0, x1, x2] = f.map(|i| &input.positions[i as usize]);
            let n3 = x1.sub(x0).cross(&x2.sub(x0));
            let front = n3.value().dot(cam_centre - x0.value()) > 0.0;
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
        })
        .collect();
    // Rounding margins: relative to the largest inverse depth, and to the scene's size for
    // light heights.
    let image_margin = DEPTH_TOLERANCE
        * tris
            .iter()
            .flatten()
            .flat_map(|t| {
                t.corners
                    .iter()
                    .map(|c| eval_affine(&t.inv_depth, c).value().abs())
            })
            .fold(0.0, f64::max);
    let light_margin = DEPTH_TOLERANCE
        * input
            .positions
            .iter()
            .map(|p| p.value().abs().max_element())
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
    let nx = (width as f64 / TILE).ceil().max(1.0) as usize;
    let ny = (height as f64 / TILE).ceil().max(1.0) as usize;
    let mut bins = Bins::new(DVec2::splat(-0.5), TILE, nx, ny);
    for (i, t) in tris.iter().enumerate() {
        if let Some(t) = t {
            bins.insert(i as u32, &t.bbox);
        }
    }

    let l = input.light_direction.normalized();
    let use_shadows = options.shadows && input.direct.value() != 0.0;
    let (light_tris, light_bins, e1, e2) = if use_shadows {
        let (e1, e2) = light_frame(&l);
        let lt: Vec<Option<LightTri<R>>> = input
            .faces
            .iter()
            .map(|f| {
                let [x0, x1, x2] = f.map(|i| &input.positions[i as usize]);
                if !(x0.value().is_finite() && x1.value().is_finite() && x2.value().is_finite()) {
                    return None;
                }
                if cull_back_faces && x1.sub(x0).cross(&x2.sub(x0)).value().dot(l.value()) <= 0.0 {
                    return None;
                }
                let q = [x0, x1, x2].map(|x| V2::new(x.dot(&e1), x.dot(&e2)));
                let height = affine_plane(&q, [x0.dot(&l), x1.dot(&l), x2.dot(&l)])?;
                let poly = counter_clockwise(q.to_vec());
                if area(&poly).value() <= MIN_AREA {
                    return None;
                }
                let bbox = bounds(&poly);
                Some(LightTri { poly, height, bbox })
            })
            .collect();
        let ext = lt.iter().flatten().fold(
            [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ],
            |b, t| {
                [
                    b[0].min(t.bbox[0]),
                    b[1].min(t.bbox[1]),
                    b[2].max(t.bbox[2]),
                    b[3].max(t.bbox[3]),
                ]
            },
        );
        let size = (ext[2] - ext[0]).max(ext[3] - ext[1]).max(1e-12);
        let cells = ((2.0 * (input.faces.len() as f64).sqrt()) as usize)
            .clamp(LIGHT_GRID_MIN, LIGHT_GRID_MAX);
        let mut lb = Bins::new(
            DVec2::new(ext[0], ext[1]),
            size / cells as f64 * (1.0 + 1e-9),
            cells,
            cells,
        );
        for (i, t) in lt.iter().enumerate() {
            if let Some(t) = t {
                lb.insert(i as u32, &t.bbox);
            }
        }
        (lt, Some(lb), Some(e1), Some(e2))
    } else {
        (Vec::new(), None, None, None)
    };

    (0..tris.len())
        .into_par_iter()
        .flat_map_iter(|ti| {
            let mut out = Vec::new();
            let Some(t) = &tris[ti] else {
                return out.into_iter();
            };
            let me = Occludee {
                index: ti,
                poly: &t.poly,
                plane: &t.inv_depth,
                margin: image_margin,
            };
            let visible = uncovered_by_cells(&bins, &me, |o| {
                tris[o].as_ref().map(|x| (&x.poly, &x.inv_depth, &x.bbox))
            });
            if visible.is_empty() {
                return out.into_iter();
            }
            let face = input.faces[ti];
            let albedo: [&[R; 3]; 3] = face.map(|v| &input.albedo[v as usize]);
            let albedo_at = |c: &V2<R>| -> [R; 3] {
                let [b0, b1, b2] = barycentric(c, &t.corners);
                [0, 1, 2].map(|ch| {
                    b0.clone() * albedo[0][ch].clone()
                        + b1.clone() * albedo[1][ch].clone()
                        + b2.clone() * albedo[2][ch].clone()
                })
            };
            let depth_at = |u: DVec2| {
                let w = t.inv_depth[0].value() * u.x
                    + t.inv_depth[1].value() * u.y
                    + t.inv_depth[2].value();
                if w > 0.0 {
                    1.0 / w
                } else {
                    0.0
                }
            };
            let normal = t.normal.value();
            // Pieces lit with radiance albedo · weight (coverage recorded by the ambient pass).
            let shade = |pieces: &[Polygon<R>], weight: R, with_coverage: bool, out: &mut _| {
                let shading = PieceShading {
                    radiance: &|c| albedo_at(c).map(|a| a * weight.clone()),
                    depth_at: &depth_at,
                    normal,
                    with_coverage,
                };
                rasterize(pieces, (width, height), &shading, out);
            };
            shade(&visible, input.ambient.clone(), true, &mut out);

            let n_dot_l = t.normal.dot(&l);
            if input.direct.value() != 0.0 && n_dot_l.value() > 0.0 {
                let lit = match (&light_bins, &e1, &e2) {
                    (Some(lb), Some(e1), Some(e2)) => {
                        let [x0, x1, x2] = face.map(|i| &input.positions[i as usize]);
                        let q: [V2<R>; 3] = [x0, x1, x2].map(|x| V2::new(x.dot(e1), x.dot(e2)));
                        let Some(h) = affine_plane(&q, [x0.dot(&l), x1.dot(&l), x2.dot(&l)]) else {
                            return out.into_iter();
                        };
                        let lpoly = counter_clockwise(q.to_vec());
                        let me = Occludee {
                            index: ti,
                            poly: &lpoly,
                            plane: &h,
                            margin: light_margin,
                        };
                        let lit_light = uncovered_by_cells(lb, &me, |o| {
                            light_tris[o]
                                .as_ref()
                                .map(|x| (&x.poly, &x.height, &x.bbox))
                        });
                        // Light plane → T (barycentrics in light space) → image.
                        let to_image = |p: &V2<R>| -> V2<R> {
                            let [b0, b1, b2] = barycentric(p, &q);
                            let x = x0.mul(&b0).add(&x1.mul(&b1)).add(&x2.mul(&b2));
                            project(&x, &centre, &world_to_camera, &k).0
                        };
                        let lit_image: Vec<Polygon<R>> = lit_light
                            .iter()
                            .map(|p| counter_clockwise(p.iter().map(to_image).collect()))
                            .collect();
                        let mut both = Vec::new();
                        for v in &visible {
                            for lp in &lit_image {
                                let c = clip_convex(v, lp);
                                if !c.is_empty() && area(&c).value() > MIN_AREA {
                                    both.push(c);
                                }
                            }
                        }
                        both
                    }
                    _ => visible.clone(),
                };
                shade(&lit, input.direct.clone() * n_dot_l, false, &mut out);
            }
            out.into_iter()
        })
        .collect()
}

/// The layout of a mesh's derivative parameters and its inputs as [`Dual`] numbers.
fn dual_inputs<'a>(
    mesh: &'a TriMesh,
    albedo: &[[f64; 3]],
    light: &Light,
) -> (ParamLayout, Inputs<'a, Dual>) {
    let layout = ParamLayout {
        vertices: mesh.positions.len(),
    };
    let positions = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(v, p)| {
            V3::new(
                Dual::variable(p.x, layout.position(v, 0)),
                Dual::variable(p.y, layout.position(v, 1)),
                Dual::variable(p.z, layout.position(v, 2)),
            )
        })
        .collect();
    let albedo = albedo
        .iter()
        .enumerate()
        .map(|(v, a)| [0, 1, 2].map(|c| Dual::variable(a[c], layout.albedo(v, c))))
        .collect();
    let d = light.direction;
    let inputs = Inputs {
        positions,
        albedo,
        faces: &mesh.faces,
        light_direction: V3::new(
            Dual::variable(d.x, layout.light_direction(0)),
            Dual::variable(d.y, layout.light_direction(1)),
            Dual::variable(d.z, layout.light_direction(2)),
        ),
        ambient: Dual::variable(light.ambient, layout.ambient()),
        direct: Dual::variable(light.direct, layout.direct()),
    };
    (layout, inputs)
}

/// Back faces can be culled when the mesh is closed and outward (then they are never seen).
fn cullable(mesh: &TriMesh) -> bool {
    is_closed(mesh) && crate::mesh::measure::signed_volume(mesh) > 0.0
}

/// Sums fragments per pixel: (rgb, coverage, depth, normal) images in R.
fn accumulate<R: Real>(
    fragments: Vec<Fragment<R>>,
    width: u32,
    height: u32,
    background: [f64; 3],
) -> (Vec<[R; 3]>, Vec<R>, Rendered) {
    let n = (width * height) as usize;
    let zero = || R::constant(0.0);
    let mut rgb: Vec<[R; 3]> = (0..n).map(|_| [zero(), zero(), zero()]).collect();
    let mut coverage: Vec<R> = (0..n).map(|_| zero()).collect();
    let mut depth = vec![0.0; n];
    let mut normal = vec![DVec3::ZERO; n];
    for f in fragments {
        let p = f.pixel as usize;
        let [r, g, b] = f.rgb;
        let old = std::mem::replace(&mut rgb[p], [zero(), zero(), zero()]);
        rgb[p] = [old[0].clone() + r, old[1].clone() + g, old[2].clone() + b];
        if let Some(c) = f.coverage {
            let old = std::mem::replace(&mut coverage[p], zero());
            coverage[p] = old + c;
            depth[p] += f.depth_area;
            normal[p] += f.normal_area;
        }
    }
    // Uncovered area shows the background.
    for p in 0..n {
        let uncovered = R::constant(1.0) - coverage[p].clone();
        let old = std::mem::replace(&mut rgb[p], [zero(), zero(), zero()]);
        rgb[p] = [0, 1, 2].map(|c| old[c].clone() + uncovered.scaled(background[c]));
    }
    let cov: Vec<f64> = coverage.iter().map(|c| c.value()).collect();
    for p in 0..n {
        if cov[p] > 0.0 {
            depth[p] /= cov[p];
            normal[p] = normal[p].normalize_or_zero();
        }
    }
    let rendered = Rendered {
        width,
        height,
        rgb: rgb.iter().map(|c| c.clone().map(|v| v.value())).collect(),
        coverage: cov,
        depth,
        normal,
    };
    (rgb, coverage, rendered)
}

/// Renders `mesh` (per-vertex `albedo`, linear RGB) seen by `camera` in a width × height image.
pub fn render(
    mesh: &TriMesh,
    albedo: &[[f64; 3]],
    camera: &Camera,
    width: u32,
    height: u32,
    light: &Light,
    options: &RenderOptions,
) -> Rendered {
    assert_eq!(albedo.len(), mesh.positions.len(), "one albedo per vertex");
    let inputs = Inputs {
        positions: mesh.positions.iter().map(|&p| V3::constant(p)).collect(),
        albedo: albedo.to_vec(),
        faces: &mesh.faces,
        light_direction: V3::constant(light.direction),
        ambient: light.ambient,
        direct: light.direct,
    };
    let fragments = render_fragments(&inputs, camera, width, height, options, cullable(mesh));
    accumulate(fragments, width, height, options.background).2
}

/// Exact derivatives of a render: per pixel, the RGB values as [`Dual`] numbers whose sparse
/// gradients index the parameters of [`ParamLayout`].
#[derive(Clone, Debug)]
pub struct Derivatives {
    pub layout: ParamLayout,
    pub rgb: Vec<[Dual; 3]>,
    pub coverage: Vec<Dual>,
}

/// [`render`] with the derivatives of every pixel with respect to vertex positions, vertex
/// albedo and the light (direction vector, ambient, direct intensity).
pub fn render_with_derivatives(
    mesh: &TriMesh,
    albedo: &[[f64; 3]],
    camera: &Camera,
    width: u32,
    height: u32,
    light: &Light,
    options: &RenderOptions,
) -> (Rendered, Derivatives) {
    assert_eq!(albedo.len(), mesh.positions.len(), "one albedo per vertex");
    let (layout, inputs) = dual_inputs(mesh, albedo, light);
    let fragments = render_fragments(&inputs, camera, width, height, options, cullable(mesh));
    let (rgb, coverage, rendered) = accumulate(fragments, width, height, options.background);
    (
        rendered,
        Derivatives {
            layout,
            rgb,
            coverage,
        },
    )
}
