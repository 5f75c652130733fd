//! Stability cases: the exact renderer (`crate::raster`) on degenerate and extreme triangles —
//! zero-area, collinear, coincident-vertex and edge-on triangles, slivers of aspect ratio 10⁶,
//! triangles crossing the camera plane, coplanar overlapping faces — and, on closed meshes
//! (icosphere, asteroid) at several sizes and with the camera close by, per-pixel coverage
//! against the area of the object's projection in each pixel.
//!
//! The references are computed here, apart from the renderer's visibility code: a triangle
//! shows through image point u where the ray d(u) = K⁻¹ (u, v, 1) meets it at positive depth,
//! i.e. where d(u) = Σ λᵢ xᵢ with all λᵢ ≥ 0 (xᵢ its camera-space corners). λᵢ = (xⱼ × xₖ)·d(u)
//! / det[x₀ x₁ x₂] is affine in u, so that region (its "cone") is the intersection of three
//! half-planes of the image — bounded or not, whether or not the triangle crosses the camera
//! plane. Areas of pixels ∩ cones use the polygon clipping of `raster::polygon` (tested on
//! its own); the union of overlapping cones in a pixel is integrated by a vertical sweep.

use glam::{DMat3, DVec2, DVec3};

use super::{Budget, Case, Observed};
use crate::camera::{Camera, Pose};
use crate::error::{Error, Result};
use crate::mesh::fractal::{fractal_surface, FractalShape};
use crate::mesh::prior::FractalPrior;
use crate::mesh::shapes::sphere;
use crate::mesh::TriMesh;
use crate::raster::polygon::{area, clip_convex, clip_halfplane, counter_clockwise, Polygon};
use crate::raster::real::{Dual, V2};
use crate::raster::{
    render, render_with_derivatives, Derivatives, Light, ParamLayout, RenderOptions, Rendered,
};

/// The raster cases.
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "raster_zero_area_triangle",
            extreme: "a triangle whose three vertices coincide, in front of a shadowed sphere; \
                      and one of size 1e-9",
            expected: "no change to image or scene derivatives (≤ 1e-12, ≤ 1e-9); the tiny one \
                       adds at most its own image area to the coverage, its derivatives at \
                       most 10× the scene's; all finite",
            check: |b| degenerate_case(Degeneracy::ZeroArea, b),
        },
        Case {
            name: "raster_collinear_triangle",
            extreme: "three distinct collinear vertices across a shadowed sphere; and the middle \
                      one moved off the line by 1e-9",
            expected: "as for the zero-area triangle",
            check: |b| degenerate_case(Degeneracy::Collinear, b),
        },
        Case {
            name: "raster_coincident_vertex_triangle",
            extreme: "a triangle with two equal vertices across a shadowed sphere; and them \
                      1e-9 apart",
            expected: "as for the zero-area triangle",
            check: |b| degenerate_case(Degeneracy::CoincidentVertex, b),
        },
        Case {
            name: "raster_edge_on_triangle",
            extreme: "a triangle whose plane holds the camera centre and the light direction \
                      (a segment in the image and in light space); and one tilted by 1e-9",
            expected: "as for the zero-area triangle",
            check: |b| degenerate_case(Degeneracy::EdgeOn, b),
        },
        Case {
            name: "raster_sliver_triangles",
            extreme: "a square tiled with slivers of aspect ratio 1e6 (a vertex 1e-6 off the \
                      diagonal; a vertex 1e-6 from a corner), rotated and tilted",
            expected: "coverage = square ∩ pixel to 1e-9; ∂coverage/∂(sliver vertex along \
                       the union) ≤ 1e-9 of the corner's; corner derivative = central \
                       differences",
            check: sliver_case,
        },
        Case {
            name: "raster_camera_plane_crossing",
            extreme: "a wall triangle from 3 units behind the camera to 12 in front, at a \
                      grazing angle, hiding part of a sphere",
            expected: "wall and sphere coverage per pixel = closed form (cones) to 1e-9; with \
                       shadows = the wall cut in front of the camera to 1e-9; derivatives of \
                       the vertex behind the camera = central differences",
            check: camera_plane_case,
        },
        Case {
            name: "raster_coplanar_overlapping_faces",
            extreme: "four overlapping faces in one plane (one a duplicate of another), the \
                      plane tilted up to 85° and 1e3 from the origin",
            expected: "the lowest face index shows wherever faces overlap: every channel and \
                       the coverage per pixel = closed form to 1e-9; derivatives finite",
            check: coplanar_case,
        },
        Case {
            name: "raster_closed_icosphere_coverage",
            extreme: "icosphere of radius 1e-3, 1 and 1e3; camera at 3 r, 0.01 r above a face \
                      (looking at the centre: the sphere overflows the image), and there \
                      looking along the face (the camera plane cuts faces in view)",
            expected: "per pixel, the visible parts' coverage = area of pixel ∩ projected \
                       sphere to 1e-9; derivatives finite",
            check: |b| closed_mesh_case(ClosedMesh::Icosphere, b),
        },
        Case {
            name: "raster_closed_asteroid_coverage",
            extreme: "fractal asteroid (H = 0.8, σ = 0.1: self-occluding), scaled by 1e-3, 1 \
                      and 1e3; camera at 3 sizes, 1% of its size above a face (looking at the \
                      centre), and there looking along the face (the camera plane cuts faces \
                      in view)",
            expected: "per pixel, the visible parts' coverage = area of pixel ∩ union of the \
                       projected front faces to 1e-9; derivatives finite",
            check: |b| closed_mesh_case(ClosedMesh::Asteroid, b),
        },
    ]
}

// ---------------------------------------------------------------------------------------------
// Shared scene pieces.

/// Image size: the test suite's and the bench's.
fn image_size(budget: Budget) -> (u32, u32) {
    budget.pick((32, 24), (160, 120))
}

/// A camera at `centre` looking at `target` (image up towards `up`), focal `focal` × width,
/// principal point at the image centre.
fn camera(
    centre: DVec3,
    target: DVec3,
    up: DVec3,
    focal: f64,
    (w, h): (u32, u32),
) -> Result<Camera> {
    let pose = Pose::look_at(centre, target, up)
        .ok_or_else(|| Error::Invalid("degenerate stability camera".into()))?;
    let f = focal * w as f64;
    Ok(Camera::from_intrinsics(
        f,
        f,
        (w as f64 - 1.0) / 2.0,
        (h as f64 - 1.0) / 2.0,
        0.0,
        pose,
    ))
}

/// Ambient light 1 only: the image is albedo × covered area.
fn ambient_only() -> Light {
    Light {
        direction: DVec3::Z,
        ambient: 1.0,
        direct: 0.0,
    }
}

/// Render options with or without shadows, black background.
fn options(shadows: bool) -> RenderOptions {
    RenderOptions {
        shadows,
        ..RenderOptions::default()
    }
}

/// Whether every pixel value, coverage and derivative is finite.
fn all_finite(img: &Rendered, der: Option<&Derivatives>) -> bool {
    let dual_finite = |d: &Dual| d.re.is_finite() && d.eps.iter().all(|e| e.1.is_finite());
    img.rgb.iter().flatten().all(|v| v.is_finite())
        && img.coverage.iter().all(|v| v.is_finite())
        && der.is_none_or(|d| {
            d.rgb.iter().flatten().all(dual_finite) && d.coverage.iter().all(dual_finite)
        })
}

/// The largest |∂| over all pixels, channels and parameters.
fn max_derivative(der: &Derivatives) -> f64 {
    der.rgb
        .iter()
        .flatten()
        .flat_map(|d| d.eps.iter().map(|e| e.1.abs()))
        .fold(0.0, f64::max)
}

/// The square [i − ½, i + ½] × [j − ½, j + ½] of pixel (i, j), counter-clockwise.
fn pixel_square(i: u32, j: u32) -> Polygon<f64> {
    let (x, y) = (i as f64, j as f64);
    [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
        .iter()
        .map(|&(dx, dy)| V2::new(x + dx, y + dy))
        .collect()
}

/// The projection of world points that are all in front of the camera, counter-clockwise.
fn projected(cam: &Camera, points: &[DVec3]) -> Polygon<f64> {
    counter_clockwise(
        points
            .iter()
            .map(|&x| {
                let p = cam.project(x).0;
                V2::new(p.x, p.y)
            })
            .collect(),
    )
}

/// The image region where a ray meets the triangle with world corners `x` at positive depth:
/// the three half-planes λᵢ(u) ≥ 0 (module doc) as (a, b, c) with a·u + b·v + c ≥ 0; `None`
/// when the triangle's plane holds the camera centre (the region has no area).
fn cone(cam: &Camera, x: [DVec3; 3]) -> Option<[[f64; 3]; 3]> {
    let xc = x.map(|x| cam.to_camera(x));
    let det = xc[0].dot(xc[1].cross(xc[2]));
    let scale = xc[0].length() * xc[1].length() * xc[2].length();
    if det.abs() <= 1e-14 * scale {
        return None;
    }
    let k_inv: DMat3 = cam.k.inverse();
    Some([0, 1, 2].map(|i| {
        let c = xc[(i + 1) % 3].cross(xc[(i + 2) % 3]) / det;
        [
            c.dot(k_inv.x_axis),
            c.dot(k_inv.y_axis),
            c.dot(k_inv.z_axis),
        ]
    }))
}

/// `poly` cut by the half-planes a·u + b·v + c ≥ 0 of one or more cones.
fn cut(poly: &[V2<f64>], halfplanes: &[[f64; 3]]) -> Polygon<f64> {
    halfplanes.iter().fold(poly.to_vec(), |p, [a, b, c]| {
        if p.is_empty() {
            p
        } else {
            clip_halfplane(&p, a, b, c)
        }
    })
}

/// Pixels of a width × height image, row by row.
fn pixels((w, h): (u32, u32)) -> impl Iterator<Item = (u32, u32)> {
    (0..h).flat_map(move |j| (0..w).map(move |i| (i, j)))
}

// ---------------------------------------------------------------------------------------------
// Degenerate triangles in front of a shadowed sphere.

/// Which degeneracy a case adds.
#[derive(Clone, Copy)]
enum Degeneracy {
    ZeroArea,
    Collinear,
    CoincidentVertex,
    EdgeOn,
}

/// The image size of the degenerate-triangle cases, whose derivative renders with shadows
/// are the costliest.
fn degenerate_image_size(budget: Budget) -> (u32, u32) {
    budget.pick((32, 24), (64, 48))
}

/// A sphere of radius 0.6 (80 faces quick, 320 full) on a ground square, seen from above and
/// aside, lit from the side: self-shadow and cast shadow.
fn sphere_on_ground(budget: Budget) -> Result<(TriMesh, Camera, Light)> {
    let mut mesh = sphere(0.6, budget.pick(1, 2));
    let n = mesh.positions.len() as u32;
    mesh.positions.extend([
        DVec3::new(-2.0, -2.0, -0.6),
        DVec3::new(2.0, -2.0, -0.6),
        DVec3::new(2.0, 2.0, -0.6),
        DVec3::new(-2.0, 2.0, -0.6),
    ]);
    mesh.faces.extend([[n, n + 1, n + 2], [n, n + 2, n + 3]]);
    let cam = camera(
        DVec3::new(1.5, -2.5, 2.0),
        DVec3::ZERO,
        DVec3::Z,
        0.7,
        degenerate_image_size(budget),
    )?;
    let light = Light {
        direction: DVec3::new(-0.5, -0.3, 1.0),
        ambient: 0.25,
        direct: 0.75,
    };
    Ok((mesh, cam, light))
}

/// The degenerate triangle and its perturbation by `eps` (world units; the scene is of unit
/// size), placed 55% of the way from the camera to the sphere, across the sphere's image.
fn degenerate_corners(kind: Degeneracy, cam: &Camera, light: &Light, eps: f64) -> [DVec3; 3] {
    let c = cam.pose.centre;
    let view = (-c).normalize();
    let x0 = c + 0.55 * (-c);
    let side = view.cross(DVec3::Z).normalize();
    let up = side.cross(view);
    let along = (side + 0.3 * up).normalize();
    match kind {
        Degeneracy::ZeroArea => [x0, x0 + eps * side, x0 + eps * up],
        Degeneracy::Collinear => [
            x0 - 0.3 * along,
            x0 + 0.05 * along + eps * up,
            x0 + 0.3 * along,
        ],
        Degeneracy::CoincidentVertex => [x0, x0 + eps * up, x0 + 0.4 * along],
        Degeneracy::EdgeOn => {
            // The plane through x0 spanned by the viewing direction and the light direction
            // holds the camera centre (x0 − C ∥ view) and is parallel to the light.
            let l = light.direction.normalize();
            let l_side = (l - l.dot(view) * view).normalize();
            let normal = view.cross(l_side);
            [
                x0,
                x0 + 0.4 * l_side,
                x0 + 0.3 * view - 0.2 * l_side + eps * normal,
            ]
        }
    }
}

/// The parameter of layout `with` (the scene with vertices appended) that is parameter `i`
/// of layout `base`.
fn to_appended(base: &ParamLayout, with: &ParamLayout, i: u32) -> u32 {
    let (nb, nw) = (3 * base.vertices as u32, 3 * with.vertices as u32);
    if i < nb {
        i
    } else if i < nb + 5 {
        i - nb + nw
    } else {
        let k = (i - nb - 5) as usize;
        with.albedo(k / 3, k % 3)
    }
}

/// The parameter of layout `base` that is parameter `j` of layout `with`; `None` for the
/// appended vertices' positions and albedo.
fn to_base(base: &ParamLayout, with: &ParamLayout, j: u32) -> Option<u32> {
    let (nb, nw) = (3 * base.vertices as u32, 3 * with.vertices as u32);
    if j < nb {
        Some(j)
    } else if j < nw {
        None
    } else if j < nw + 5 {
        Some(j - nw + nb)
    } else {
        let k = (j - nw - 5) as usize;
        (k / 3 < base.vertices).then(|| base.albedo(k / 3, k % 3))
    }
}

/// The largest difference between the derivatives of `base` and of `with` (the same scene
/// with one face appended) with respect to the parameters of `base`.
fn scene_derivative_difference(base: &Derivatives, with: &Derivatives) -> f64 {
    let (lb, lw) = (&base.layout, &with.layout);
    let mut worst: f64 = 0.0;
    for (a, b) in base.rgb.iter().flatten().zip(with.rgb.iter().flatten()) {
        for &(i, v) in &a.eps {
            worst = worst.max((v - b.derivative(to_appended(lb, lw, i))).abs());
        }
        for &(j, v) in &b.eps {
            if let Some(i) = to_base(lb, lw, j) {
                worst = worst.max((v - a.derivative(i)).abs());
            }
        }
    }
    worst
}

/// The scene with the triangle `corners` (white) appended.
fn with_triangle(
    mesh: &TriMesh,
    albedo: &[[f64; 3]],
    corners: [DVec3; 3],
) -> (TriMesh, Vec<[f64; 3]>) {
    let mut m = mesh.clone();
    let n = m.positions.len() as u32;
    m.positions.extend(corners);
    m.faces.push([n, n + 1, n + 2]);
    let mut a = albedo.to_vec();
    a.extend([[1.0; 3]; 3]);
    (m, a)
}

/// Adds the exact degenerate triangle (no effect expected) and its 1e-9 perturbation (at
/// most its own image area of extra coverage) to a shadowed scene; everything must stay
/// finite.
fn degenerate_case(kind: Degeneracy, budget: Budget) -> Result<Observed> {
    let (mesh, cam, light) = sphere_on_ground(budget)?;
    let (w, h) = degenerate_image_size(budget);
    let albedo = vec![[0.8, 0.6, 0.4]; mesh.positions.len()];
    let opts = options(true);
    let (base, base_der) = render_with_derivatives(&mesh, &albedo, &cam, w, h, &light, &opts);
    let eps = 1e-9;

    let (m0, a0) = with_triangle(&mesh, &albedo, degenerate_corners(kind, &cam, &light, 0.0));
    let (exact, exact_der) = render_with_derivatives(&m0, &a0, &cam, w, h, &light, &opts);
    let max_diff = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let flat = |img: &Rendered| img.rgb.iter().flatten().copied().collect::<Vec<f64>>();
    let d_rgb = max_diff(&flat(&exact), &flat(&base));
    let d_cov = max_diff(&exact.coverage, &base.coverage);
    let d_der = scene_derivative_difference(&base_der, &exact_der);

    let tiny_corners = degenerate_corners(kind, &cam, &light, eps);
    let (m1, a1) = with_triangle(&mesh, &albedo, tiny_corners);
    let (tiny, tiny_der) = render_with_derivatives(&m1, &a1, &cam, w, h, &light, &opts);
    let tiny_area = area(&projected(&cam, &tiny_corners));
    let extra_cov: f64 = tiny
        .coverage
        .iter()
        .zip(&base.coverage)
        .map(|(a, b)| (a - b).abs())
        .sum();
    // Near-degenerate, the scene's derivatives may change by O(1): e.g. a triangle 1e-9 from
    // edge-on to the light casts a shadow whose width grows at a rate ~ its size as the light
    // turns. What must not happen is a blow-up (a 1/area or 1/det would give ~1e9).
    let (base_max, tiny_max) = (max_derivative(&base_der), max_derivative(&tiny_der));

    let finite = all_finite(&exact, Some(&exact_der)) && all_finite(&tiny, Some(&tiny_der));
    let pixels = (w * h) as f64;
    let pass = finite
        && d_rgb <= 1e-12
        && d_cov <= 1e-12
        && d_der <= 1e-9
        && extra_cov <= tiny_area + 1e-12 * pixels
        && tiny_max <= 10.0 * base_max;
    Ok(Observed::new(
        pass,
        format!(
            "exact: max |Δrgb| {d_rgb:.1e}, max |Δcoverage| {d_cov:.1e}, max |Δ∂| (scene \
             parameters) {d_der:.1e}; 1e-9 version: Σ|Δcoverage| {extra_cov:.1e} (its image \
             area {tiny_area:.1e} px²), max |∂| {tiny_max:.1e} (scene alone {base_max:.1e}); {}",
            if finite {
                "all finite"
            } else {
                "NON-FINITE output"
            }
        ),
    ))
}

// ---------------------------------------------------------------------------------------------
// Slivers.

/// The square's corners A, B, C, D (counter-clockwise seen from +z) of side 2.4 about the
/// origin, turned by `turn` about z, then tilted by `tilt` about x.
fn square_corners(turn: f64, tilt: f64) -> [DVec3; 4] {
    let rot = DMat3::from_rotation_x(tilt) * DMat3::from_rotation_z(turn);
    [(-1.2, -1.2), (1.2, -1.2), (1.2, 1.2), (-1.2, 1.2)].map(|(x, y)| rot * DVec3::new(x, y, 0.0))
}

/// How a square is tiled with slivers.
#[derive(Clone, Copy, Debug)]
enum Tiling {
    /// M = midpoint of AC moved 1e-6·|AC| towards D: ABC, ACM (height 1e-6 |AC|), AMD, MCD.
    Cap,
    /// E on AB at 1e-6·|AB| from B: AED, EBD (a needle of width ~1e-6), BCD.
    Needle,
}

/// The tiled square as a mesh (vertices A, B, C, D, then the sliver vertex) and the
/// direction along which moving the sliver vertex keeps the union the square (`None`: any
/// direction, as M stays inside the square's image).
fn tiled_square(corners: [DVec3; 4], tiling: Tiling) -> (TriMesh, Option<DVec3>) {
    let [a, b, c, d] = corners;
    match tiling {
        Tiling::Cap => {
            let towards_d = d - 0.5 * (a + c);
            let m = 0.5 * (a + c) + 1e-6 * (c - a).length() * towards_d.normalize();
            (
                TriMesh::new(
                    vec![a, b, c, d, m],
                    vec![[0, 1, 2], [0, 2, 4], [0, 4, 3], [4, 2, 3]],
                ),
                None,
            )
        }
        Tiling::Needle => {
            let e = b + 1e-6 * (a - b);
            (
                TriMesh::new(vec![a, b, c, d, e], vec![[0, 4, 3], [4, 1, 3], [1, 2, 3]]),
                Some((a - b).normalize()),
            )
        }
    }
}

/// Sliver tilings of a square: coverage against square ∩ pixel, the derivative with respect
/// to the sliver vertex (zero along the union: the square does not change), and the corner's
/// derivative against central differences.
fn sliver_case(budget: Budget) -> Result<Observed> {
    let size = image_size(budget);
    let (w, h) = size;
    let cam = camera(DVec3::new(0.0, 0.0, 4.0), DVec3::ZERO, DVec3::Y, 0.9, size)?;
    let poses: &[(f64, f64)] = budget.pick(
        &[(0.3, 0.0), (1.1, 0.6)],
        &[
            (0.0, 0.0),
            (0.3, 0.0),
            (1.1, 0.6),
            (2.0, -0.4),
            (0.7, 1.2),
            (2.9, 0.9),
        ],
    );
    let (mut cov_err, mut rgb_err, mut sliver_ratio, mut fd_err): (f64, f64, f64, f64) =
        (0.0, 0.0, 0.0, 0.0);
    let mut finite = true;
    let fd_h = 1e-6;
    for &(turn, tilt) in poses {
        let corners = square_corners(turn, tilt);
        let square = projected(&cam, &corners);
        for tiling in [Tiling::Cap, Tiling::Needle] {
            let (mesh, along) = tiled_square(corners, tiling);
            let albedo = vec![[1.0; 3]; mesh.positions.len()];
            let (img, der) = render_with_derivatives(
                &mesh,
                &albedo,
                &cam,
                w,
                h,
                &ambient_only(),
                &options(false),
            );
            finite &= all_finite(&img, Some(&der));
            let layout = der.layout;
            let moved_a = |axis: usize, e: f64| {
                let mut m = mesh.clone();
                m.positions[0][axis] += e;
                render(&m, &albedo, &cam, w, h, &ambient_only(), &options(false))
            };
            let fd: Vec<[Rendered; 2]> = (0..2)
                .map(|axis| [moved_a(axis, fd_h), moved_a(axis, -fd_h)])
                .collect();
            let (mut sliver, mut corner): (f64, f64) = (0.0, 0.0);
            for (p, (i, j)) in pixels(size).enumerate() {
                let exact = area(&clip_convex(&pixel_square(i, j), &square));
                cov_err = cov_err.max((img.coverage[p] - exact).abs());
                rgb_err = rgb_err.max((img.rgb[p][0] - exact).abs());
                let d = &der.coverage[p];
                let g = DVec3::from_array([0, 1, 2].map(|k| d.derivative(layout.position(4, k))));
                sliver = sliver.max(match along {
                    Some(t) => g.dot(t).abs(),
                    None => g.abs().max_element(),
                });
                for (axis, [plus, minus]) in fd.iter().enumerate() {
                    let exact = d.derivative(layout.position(0, axis));
                    let diff = (plus.coverage[p] - minus.coverage[p]) / (2.0 * fd_h);
                    corner = corner.max(exact.abs());
                    fd_err = fd_err.max((diff - exact).abs() / (1.0 + exact.abs()));
                }
            }
            sliver_ratio = sliver_ratio.max(sliver / corner.max(f64::MIN_POSITIVE));
        }
    }
    let pass =
        finite && cov_err <= 1e-9 && rgb_err <= 1e-9 && sliver_ratio <= 1e-9 && fd_err <= 1e-5;
    Ok(Observed::new(
        pass,
        format!(
            "{} poses × 2 tilings: max |coverage − exact| {cov_err:.1e}, |rgb − exact| \
             {rgb_err:.1e}; max |∂coverage/∂sliver vertex| / max |∂coverage/∂corner| \
             {sliver_ratio:.1e}; corner vs central differences {fd_err:.1e} (relative); {}",
            poses.len(),
            if finite {
                "all finite"
            } else {
                "NON-FINITE output"
            }
        ),
    ))
}

// ---------------------------------------------------------------------------------------------
// A triangle crossing the camera plane.

/// A camera, a wall triangle crossing its camera plane (vertex 0 three units behind it) on
/// the plane x_c + 0.3 z_c = 0.5 of camera space, and a sphere (radius 0.8 at camera-space
/// (1.5, 0, 6)) entirely beyond that plane, so that the wall is in front of it wherever both
/// show. Vertices: the wall's 0, 1, 2, then the sphere's.
fn wall_and_sphere(budget: Budget) -> Result<(TriMesh, Camera)> {
    let cam = camera(
        DVec3::new(0.3, -4.0, 0.7),
        DVec3::new(0.0, 0.0, 0.2),
        DVec3::Z,
        0.8,
        image_size(budget),
    )?;
    let world = |x: DVec3| cam.pose.centre + cam.pose.rotation * x;
    let on_wall = |y: f64, z: f64| world(DVec3::new(0.5 - 0.3 * z, y, z));
    let mut mesh = TriMesh::new(
        vec![on_wall(2.0, -3.0), on_wall(2.0, 12.0), on_wall(-5.7, 12.0)],
        vec![[0, 1, 2]],
    );
    let ball = sphere(0.8, budget.pick(2, 3));
    let centre = world(DVec3::new(1.5, 0.0, 6.0));
    mesh.positions
        .extend(ball.positions.iter().map(|&p| centre + p));
    mesh.faces
        .extend(ball.faces.iter().map(|f| f.map(|v| v + 3)));
    Ok((mesh, cam))
}

/// The wall cut at camera depth 0.01 (its part nearer than that projects ≥ 40 image widths
/// off the image): vertex 0 replaced by the quad's two cut points, as two triangles.
fn wall_cut_in_front(mesh: &TriMesh, cam: &Camera) -> Result<TriMesh> {
    let depth = |x: DVec3| cam.to_camera(x).z;
    let p = &mesh.positions;
    if !(depth(p[0]) < 0.01 && depth(p[1]) > 0.01 && depth(p[2]) > 0.01) {
        return Err(Error::Invalid(
            "the wall does not cross the camera plane".into(),
        ));
    }
    let cut = |a: DVec3, b: DVec3| a + (b - a) * ((0.01 - depth(a)) / (depth(b) - depth(a)));
    let mut front = TriMesh::new(
        vec![cut(p[0], p[1]), p[1], p[2], cut(p[0], p[2])],
        vec![[0, 1, 2], [0, 2, 3]],
    );
    front.positions.extend(&p[3..]);
    front
        .faces
        .extend(mesh.faces[1..].iter().map(|f| f.map(|v| v + 1)));
    Ok(front)
}

/// The wall crossing the camera plane: the colours against the cone closed form, the shadowed
/// render against the wall cut in front of the camera, and derivatives against central
/// differences.
fn camera_plane_case(budget: Budget) -> Result<Observed> {
    let size = image_size(budget);
    let (w, h) = size;
    let (mesh, cam) = wall_and_sphere(budget)?;
    let n = mesh.positions.len();
    // Wall red, sphere green, ambient light only.
    let mut albedo = vec![[1.0, 0.0, 0.0]; 3];
    albedo.extend(vec![[0.0, 1.0, 0.0]; n - 3]);
    let img = render(&mesh, &albedo, &cam, w, h, &ambient_only(), &options(false));
    let wall = cone(&cam, mesh.triangle(0)).ok_or_else(|| Error::Invalid("edge-on wall".into()))?;
    let sphere_cones: Vec<[[f64; 3]; 3]> = (1..mesh.faces.len())
        .filter(|&f| front_facing(&mesh, f, cam.pose.centre))
        .filter_map(|f| cone(&cam, mesh.triangle(f)))
        .collect();
    let (mut colour_err, mut hidden, mut sphere_total): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for (p, (i, j)) in pixels(size).enumerate() {
        let px = pixel_square(i, j);
        let red = area(&cut(&px, &wall));
        let (mut green, mut behind) = (0.0, 0.0);
        for c in &sphere_cones {
            let part = cut(&px, c);
            if part.is_empty() {
                continue;
            }
            let a = area(&part);
            let covered = area(&cut(&part, &wall));
            green += a - covered;
            behind += covered;
        }
        hidden += behind;
        sphere_total += green + behind;
        colour_err = colour_err
            .max((img.rgb[p][0] - red).abs())
            .max((img.rgb[p][1] - green).abs())
            .max((img.coverage[p] - red - green).abs());
    }
    let hidden_fraction = hidden / sphere_total.max(f64::MIN_POSITIVE);

    // Shadows and direct light: the crossing wall against the wall cut in front. The light
    // comes from the left of the wall (camera-space −x, up, behind): the wall's visible side
    // is lit and it shadows the sphere.
    let light = Light {
        direction: cam.pose.rotation * DVec3::new(-1.0, -0.4, -0.2),
        ambient: 0.3,
        direct: 0.7,
    };
    let colours = |n_wall: usize| {
        let mut a = vec![[0.9, 0.5, 0.2]; n_wall];
        a.extend(vec![[0.3, 0.6, 0.9]; n - 3]);
        a
    };
    let front = wall_cut_in_front(&mesh, &cam)?;
    let opts = options(true);
    let (lit, der) = render_with_derivatives(&mesh, &colours(3), &cam, w, h, &light, &opts);
    let reference = render(&front, &colours(4), &cam, w, h, &light, &opts);
    let cut_err = lit
        .rgb
        .iter()
        .flatten()
        .zip(reference.rgb.iter().flatten())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let shadowed: f64 = {
        let plain = render(&mesh, &colours(3), &cam, w, h, &light, &options(false));
        (0..lit.rgb.len())
            .map(|p| plain.rgb[p][2] - lit.rgb[p][2])
            .sum()
    };

    // Vertex 0 (behind the camera) and vertex 2 against central differences.
    let fd_h = 1e-6;
    let mut fd_err: f64 = 0.0;
    let mut moving = 0;
    for (v, axis) in [(0usize, 0usize), (0, 1), (0, 2), (2, 2)] {
        let moved = |e: f64| {
            let mut m = mesh.clone();
            m.positions[v][axis] += e;
            render(&m, &colours(3), &cam, w, h, &light, &opts)
        };
        let (plus, minus) = (moved(fd_h), moved(-fd_h));
        let param = der.layout.position(v, axis);
        for p in 0..lit.rgb.len() {
            for c in 0..3 {
                let fd = (plus.rgb[p][c] - minus.rgb[p][c]) / (2.0 * fd_h);
                let exact = der.rgb[p][c].derivative(param);
                fd_err = fd_err.max((fd - exact).abs() / (1.0 + exact.abs()));
                moving += usize::from(exact.abs() > 1e-6);
            }
        }
    }
    let finite = all_finite(&img, None) && all_finite(&lit, Some(&der));
    let pass = finite
        && colour_err <= 1e-9
        && cut_err <= 1e-9
        && fd_err <= 1e-4
        && (0.1..0.9).contains(&hidden_fraction)
        && shadowed > 0.1
        && moving > 0;
    Ok(Observed::new(
        pass,
        format!(
            "wall hides {:.0}% of the sphere: max |colour − closed form| {colour_err:.1e}; with \
             shadows (Σ shadow {shadowed:.1}) max |rgb − wall cut in front| {cut_err:.1e}; \
             derivatives vs central differences {fd_err:.1e} (relative, {moving} non-zero); {}",
            100.0 * hidden_fraction,
            if finite {
                "all finite"
            } else {
                "NON-FINITE output"
            }
        ),
    ))
}

/// Whether face `f` faces the point `eye` (n·(eye − x₀) > 0, n = (x₁ − x₀) × (x₂ − x₀)).
fn front_facing(mesh: &TriMesh, f: usize, eye: DVec3) -> bool {
    let [a, b, c] = mesh.triangle(f);
    (b - a).cross(c - a).dot(eye - a) > 0.0
}

// ---------------------------------------------------------------------------------------------
// Coplanar overlapping faces.

/// Four faces in one plane through `origin`, tilted by `tilt` from facing the camera at
/// `origin` + (0, 0, 3): F0 (red), F1 (green) overlapping it, F2 a duplicate of F0 with its
/// own vertices in another order (blue), F3 (half blue) holding both. In plane coordinates
/// (s, t) ↦ origin + s e₁ + t e₂.
fn coplanar_faces(origin: DVec3, tilt: f64) -> (TriMesh, Vec<[f64; 3]>) {
    let normal = DVec3::new(0.0, tilt.sin(), tilt.cos());
    let e1 = DVec3::X;
    let e2 = normal.cross(e1);
    let at = |(s, t): (f64, f64)| origin + s * e1 + t * e2;
    let f0 = [(-1.0, -0.6), (0.8, -0.5), (-0.2, 0.9)];
    let f1 = [(-0.5, -0.9), (1.0, 0.3), (-0.9, 0.5)];
    let f2 = [f0[1], f0[2], f0[0]];
    let f3 = [(-2.5, -2.0), (2.5, -2.0), (0.0, 2.0)];
    let colours = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, 0.5],
    ];
    let mut positions = Vec::new();
    let mut albedo = Vec::new();
    for (face, colour) in [f0, f1, f2, f3].iter().zip(colours) {
        positions.extend(face.iter().map(|&st| at(st)));
        albedo.extend([colour; 3]);
    }
    let faces = (0..4u32).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect();
    (TriMesh::new(positions, faces), albedo)
}

/// Coplanar faces: per pixel, red = |F0|, green = |F1 ∖ F0|, blue = ½ |F3 ∖ (F0 ∪ F1)| (F2 is
/// hidden by F0) and coverage = |F3| (all ∩ pixel), by inclusion–exclusion of convex clips.
fn coplanar_case(budget: Budget) -> Result<Observed> {
    let size = image_size(budget);
    let (w, h) = size;
    let far = DVec3::new(1e3, -2e3, 5e2);
    let (steep, grazing) = (70f64.to_radians(), 85f64.to_radians());
    let configs = budget.pick(
        vec![(DVec3::ZERO, 0.0), (far, steep)],
        vec![
            (DVec3::ZERO, 0.0),
            (DVec3::ZERO, grazing),
            (far, steep),
            (far, grazing),
        ],
    );
    let (mut worst, mut finite): (f64, bool) = (0.0, true);
    for &(origin, tilt) in &configs {
        let (mesh, albedo) = coplanar_faces(origin, tilt);
        let cam = camera(origin + 3.0 * DVec3::Z, origin, DVec3::Y, 0.8, size)?;
        let (img, der) =
            render_with_derivatives(&mesh, &albedo, &cam, w, h, &ambient_only(), &options(false));
        finite &= all_finite(&img, Some(&der));
        let polys: Vec<Polygon<f64>> = (0..4).map(|f| projected(&cam, &mesh.triangle(f))).collect();
        let [p0, p1, _, p3] = [&polys[0], &polys[1], &polys[2], &polys[3]];
        for (p, (i, j)) in pixels(size).enumerate() {
            let px = pixel_square(i, j);
            let a = |q: &[&Polygon<f64>]| {
                area(
                    &q.iter()
                        .fold(px.clone(), |acc, poly| clip_convex(&acc, poly)),
                )
            };
            let (a0, a1, a3) = (a(&[p0]), a(&[p1]), a(&[p3]));
            let (a01, a03, a13, a013) =
                (a(&[p0, p1]), a(&[p3, p0]), a(&[p3, p1]), a(&[p3, p0, p1]));
            let expected = [a0, a1 - a01, 0.5 * (a3 - a03 - a13 + a013)];
            for (value, expected) in img.rgb[p].iter().zip(expected) {
                worst = worst.max((value - expected).abs());
            }
            worst = worst.max((img.coverage[p] - a3).abs());
        }
    }
    Ok(Observed::new(
        finite && worst <= 1e-9,
        format!(
            "{} planes: max |channel or coverage − closed form| {worst:.1e}; {}",
            configs.len(),
            if finite {
                "all finite"
            } else {
                "NON-FINITE output"
            }
        ),
    ))
}

// ---------------------------------------------------------------------------------------------
// Closed meshes: coverage = area of the projected object in each pixel.

/// Which closed mesh a case renders.
#[derive(Clone, Copy)]
enum ClosedMesh {
    Icosphere,
    Asteroid,
}

/// The mesh at unit size (radius 1 for the sphere; the asteroid as sampled, about 1).
fn closed_mesh(kind: ClosedMesh, budget: Budget) -> TriMesh {
    match kind {
        ClosedMesh::Icosphere => sphere(1.0, budget.pick(3, 4)),
        ClosedMesh::Asteroid => {
            let prior = FractalPrior {
                hurst: 0.8,
                sigma: 0.1,
                tau: 0.0,
            };
            let (srm, positions) =
                fractal_surface(FractalShape::Asteroid, &prior, budget.pick(3, 5), 1);
            srm.mesh(&positions)
        }
    }
}

/// The union area of convex polygons, by a vertical sweep: between consecutive x of vertices
/// and of edge crossings, each polygon's cross-section is an interval with linearly moving
/// ends that keep their order, so the length of the intervals' union is linear in x and the
/// midpoint rule is exact on each slab.
fn union_area(polys: &[Polygon<f64>]) -> f64 {
    let points: Vec<Vec<DVec2>> = polys
        .iter()
        .map(|p| p.iter().map(|v| v.value()).collect())
        .collect();
    let edges: Vec<(usize, DVec2, DVec2)> = points
        .iter()
        .enumerate()
        .flat_map(|(k, p)| (0..p.len()).map(move |i| (k, p[i], p[(i + 1) % p.len()])))
        .collect();
    let mut xs: Vec<f64> = points.iter().flatten().map(|p| p.x).collect();
    for (i, &(ki, p, q)) in edges.iter().enumerate() {
        for &(kj, r, s) in &edges[i + 1..] {
            let (d, e) = (q - p, s - r);
            let denom = d.perp_dot(e);
            if ki == kj || denom == 0.0 {
                continue;
            }
            let (t, u) = ((r - p).perp_dot(e) / denom, (r - p).perp_dot(d) / denom);
            if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
                xs.push(p.x + t * d.x);
            }
        }
    }
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let mut total = 0.0;
    for slab in xs.windows(2) {
        let (x0, x1) = (slab[0], slab[1]);
        let xm = 0.5 * (x0 + x1);
        let mut spans: Vec<(f64, f64)> =
            points.iter().filter_map(|p| cross_section(p, xm)).collect();
        spans.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut length = 0.0;
        let mut current: Option<(f64, f64)> = None;
        for (lo, hi) in spans {
            current = match current {
                Some((a, b)) if lo <= b => Some((a, b.max(hi))),
                Some((a, b)) => {
                    length += b - a;
                    Some((lo, hi))
                }
                None => Some((lo, hi)),
            };
        }
        length += current.map_or(0.0, |(a, b)| b - a);
        total += length * (x1 - x0);
    }
    total
}

/// The interval a convex polygon covers on the vertical line at x (`None`: it misses it).
fn cross_section(poly: &[DVec2], x: f64) -> Option<(f64, f64)> {
    let mut span: Option<(f64, f64)> = None;
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        if (p.x < x) != (q.x < x) {
            let y = p.y + (x - p.x) * (q.y - p.y) / (q.x - p.x);
            span = Some(span.map_or((y, y), |(lo, hi)| (lo.min(y), hi.max(y))));
        }
    }
    span
}

/// Per pixel, the area of the union of the front faces' cones (the projection of the closed
/// mesh seen from outside: a ray meets the object first through a face turned towards it);
/// and how many of the faces in view cross the camera plane.
fn projected_object(mesh: &TriMesh, cam: &Camera, size: (u32, u32)) -> (Vec<f64>, usize) {
    let (w, h) = size;
    let mut per_pixel: Vec<Vec<Polygon<f64>>> = vec![Vec::new(); (w * h) as usize];
    let image: Polygon<f64> = [
        (-0.5, -0.5),
        (w as f64 - 0.5, -0.5),
        (w as f64 - 0.5, h as f64 - 0.5),
        (-0.5, h as f64 - 0.5),
    ]
    .iter()
    .map(|&(x, y)| V2::new(x, y))
    .collect();
    let mut crossing = 0;
    for f in 0..mesh.faces.len() {
        if !front_facing(mesh, f, cam.pose.centre) {
            continue;
        }
        let Some(c) = cone(cam, mesh.triangle(f)) else {
            continue;
        };
        let in_image = cut(&image, &c);
        if in_image.is_empty() || area(&in_image) <= 0.0 {
            continue;
        }
        crossing += usize::from(mesh.triangle(f).iter().any(|&x| cam.to_camera(x).z <= 0.0));
        let b = crate::raster::polygon::bounds(&in_image);
        let range = |lo: f64, hi: f64, n: u32| {
            let first = (lo + 0.5).floor().max(0.0) as u32;
            let last = ((hi + 0.5).floor().max(0.0) as u32).min(n - 1);
            first..=last
        };
        for j in range(b[1], b[3], h) {
            for i in range(b[0], b[2], w) {
                let part = cut(&pixel_square(i, j), &c);
                if !part.is_empty() && area(&part) > 0.0 {
                    per_pixel[(j * w + i) as usize].push(part);
                }
            }
        }
    }
    let areas = per_pixel.iter().map(|polys| union_area(polys)).collect();
    (areas, crossing)
}

/// A closed mesh at three sizes, each from three cameras (far; close; close looking past it,
/// so that the camera plane cuts it): per-pixel coverage against the projected object.
fn closed_mesh_case(kind: ClosedMesh, budget: Budget) -> Result<Observed> {
    let size = image_size(budget);
    let (w, h) = size;
    let unit = closed_mesh(kind, budget);
    let dir = DVec3::new(0.6, -0.7, 0.4).normalize();
    // The close cameras hover 1% of the size above a face F at the vertex farthest along
    // `dir` (a peak: nothing overhangs it), over the point of F 0.3 of the way from its
    // centroid c away from that vertex; the second looks at the mesh's centre, the third along
    // F towards the vertex, 10° down (image up = F's normal): the camera plane cuts F, whose
    // front part shows at the bottom of the image.
    let extent = unit
        .positions
        .iter()
        .map(|p| p.length())
        .fold(0.0, f64::max);
    let top = (0..unit.positions.len())
        .max_by(|&a, &b| {
            unit.positions[a]
                .dot(dir)
                .total_cmp(&unit.positions[b].dot(dir))
        })
        .ok_or_else(|| Error::Invalid("empty mesh".into()))?;
    let face = (0..unit.faces.len())
        .find(|&f| unit.faces[f].contains(&(top as u32)))
        .ok_or_else(|| Error::Invalid("a vertex without faces".into()))?;
    let [a, b, c] = unit.triangle(face);
    let normal = (b - a).cross(c - a).normalize();
    let centroid = (a + b + c) / 3.0;
    let towards = unit.positions[top] - centroid;
    let eye = centroid - 0.3 * towards + 0.01 * extent * normal;
    let (down, along) = (10f64.to_radians(), towards.normalize());
    let sideways = down.cos() * along - down.sin() * normal;
    let light = Light {
        direction: DVec3::new(-0.4, -0.8, 0.6),
        ambient: 0.2,
        direct: 0.8,
    };
    // The fewest faces crossing the camera plane in view, over the sideways views.
    let (mut worst, mut finite, mut renders, mut crossing) = (0.0f64, true, 0, usize::MAX);
    let mut covered = 0.0;
    for scale in [1e-3, 1.0, 1e3] {
        let mut mesh = unit.clone();
        for p in &mut mesh.positions {
            *p *= scale;
        }
        let albedo = vec![[0.7, 0.6, 0.5]; mesh.positions.len()];
        let r = extent * scale;
        let views = [
            (3.0 * r * dir, DVec3::ZERO, DVec3::Z),
            (scale * eye, DVec3::ZERO, DVec3::Z),
            (scale * eye, scale * (eye + sideways), normal),
        ];
        for (k, (centre, target, up)) in views.into_iter().enumerate() {
            let cam = camera(centre, target, up, 0.6, size)?;
            // Derivatives once (unit size, the close view); images for the rest.
            let img = if k == 1 && scale == 1.0 {
                let (img, der) =
                    render_with_derivatives(&mesh, &albedo, &cam, w, h, &light, &options(true));
                finite &= all_finite(&img, Some(&der));
                img
            } else {
                render(&mesh, &albedo, &cam, w, h, &light, &options(true))
            };
            finite &= all_finite(&img, None);
            let (reference, crossing_in_view) = projected_object(&mesh, &cam, size);
            if k == 2 {
                crossing = crossing.min(crossing_in_view);
            }
            for (a, b) in img.coverage.iter().zip(&reference) {
                worst = worst.max((a - b).abs());
            }
            covered += reference.iter().sum::<f64>() / (w * h) as f64;
            renders += 1;
        }
    }
    let pass = finite && worst <= 1e-9 && crossing > 0;
    Ok(Observed::new(
        pass,
        format!(
            "{} faces, {renders} views (mean {:.0}% of the image covered; the camera plane cuts \
             at least {crossing} face(s) in view in each sideways view): max |coverage − \
             projected \
             object ∩ pixel| {worst:.1e}; {}",
            unit.faces.len(),
            100.0 * covered / renders as f64,
            if finite {
                "all finite"
            } else {
                "NON-FINITE output"
            }
        ),
    ))
}
