//! The analytic renderer against closed forms (coverage, occlusion, intersecting triangles,
//! shadows), against a supersampled ray caster, derivatives against finite differences, and
//! degenerate input.

mod common;

use glam::{DVec2, DVec3};
use idr::camera::{Camera, Pose};
use idr::mesh::bvh::Bvh;
use idr::mesh::measure::triangle_normal;
use idr::mesh::subdivision::{icosahedron, SemiRegularMesh};
use idr::mesh::TriMesh;
use idr::raster::formation::{add_noise, blur, gaussian_kernel};
use idr::raster::{render, render_with_derivatives, Derivatives, Light, RenderOptions};

const W: u32 = 64;
const H: u32 = 48;

/// A camera at (0, 0, d) looking down −z at the plane z = 0, focal f, centred principal point.
fn top_camera(d: f64, f: f64) -> Camera {
    let pose = Pose::look_at(DVec3::new(0.0, 0.0, d), DVec3::ZERO, DVec3::Y).unwrap();
    Camera::from_intrinsics(
        f,
        f,
        (W as f64 - 1.0) / 2.0,
        (H as f64 - 1.0) / 2.0,
        0.0,
        pose,
    )
}

/// The point at camera depth `depth` on the ray through image point `pixel`.
fn at_pixel(cam: &Camera, pixel: DVec2, depth: f64) -> DVec3 {
    let d = cam.ray_direction(pixel);
    cam.pose.centre + d * (depth / d.dot(cam.pose.forward()))
}

fn ambient_only() -> Light {
    Light {
        direction: DVec3::Z,
        ambient: 1.0,
        direct: 0.0,
    }
}

fn no_shadows() -> RenderOptions {
    RenderOptions {
        shadows: false,
        ..RenderOptions::default()
    }
}

/// Exact area of {x ≥ a, y ≥ a, x + y ≤ 2a + s} ∩ [i−½, i+½] × [j−½, j+½], by integrating the
/// piecewise-linear column height over x with every breakpoint included (trapezoids are exact).
fn right_triangle_cell_area(a: f64, s: f64, i: f64, j: f64) -> f64 {
    let (x0, x1) = ((i - 0.5).max(a), (i + 0.5).min(a + s));
    if x1 <= x0 {
        return 0.0;
    }
    let top = 2.0 * a + s;
    let height = |x: f64| ((j + 0.5).min(top - x) - (j - 0.5).max(a)).max(0.0);
    let mut xs = vec![x0, x1];
    for b in [top - (j + 0.5), top - (j - 0.5), top - a] {
        if b > x0 && b < x1 {
            xs.push(b);
        }
    }
    xs.sort_by(|p, q| p.total_cmp(q));
    xs.windows(2)
        .map(|w| 0.5 * (w[1] - w[0]) * (height(w[0]) + height(w[1])))
        .sum()
}

#[test]
fn one_triangle_has_exact_pixel_coverage() {
    let cam = top_camera(5.0, 40.0);
    let (a, s) = (3.3, 37.45);
    let corners = [DVec2::new(a, a), DVec2::new(a + s, a), DVec2::new(a, a + s)];
    // Counter-clockwise seen from the camera (+z side).
    let mut mesh = TriMesh::new(
        corners.iter().map(|&p| at_pixel(&cam, p, 5.0)).collect(),
        vec![[0, 1, 2]],
    );
    if triangle_normal(mesh.positions[0], mesh.positions[1], mesh.positions[2]).z < 0.0 {
        mesh.faces[0] = [0, 2, 1];
    }
    let img = render(
        &mesh,
        &[[1.0; 3]; 3],
        &cam,
        W,
        H,
        &ambient_only(),
        &no_shadows(),
    );
    let mut total = 0.0;
    for j in 0..H {
        for i in 0..W {
            let p = (j * W + i) as usize;
            let exact = right_triangle_cell_area(a, s, i as f64, j as f64);
            assert!(
                (img.coverage[p] - exact).abs() < 1e-9,
                "pixel ({i},{j}): {} vs {exact}",
                img.coverage[p]
            );
            assert!((img.rgb[p][0] - exact).abs() < 1e-9);
            total += img.coverage[p];
        }
    }
    let projected = 0.5 * s * s;
    assert!(
        (total - projected).abs() < 1e-9 * projected,
        "{total} vs {projected}"
    );
}

/// Two triangles with the image footprints given, at the given depths per corner.
fn two_triangles(
    cam: &Camera,
    a: [DVec2; 3],
    da: [f64; 3],
    b: [DVec2; 3],
    db: [f64; 3],
) -> TriMesh {
    let mut positions: Vec<DVec3> = (0..3).map(|k| at_pixel(cam, a[k], da[k])).collect();
    positions.extend((0..3).map(|k| at_pixel(cam, b[k], db[k])));
    TriMesh::new(positions, vec![[0, 1, 2], [3, 4, 5]])
}

/// Albedo of [`two_triangles`]: the first red, the second green.
const RED_THEN_GREEN: [[f64; 3]; 6] = [
    [1.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];

fn channel_sums(img: &idr::raster::Rendered) -> [f64; 3] {
    img.rgb
        .iter()
        .fold([0.0; 3], |s, p| [s[0] + p[0], s[1] + p[1], s[2] + p[2]])
}

#[test]
fn occlusion_removes_exactly_the_hidden_part() {
    let cam = top_camera(5.0, 40.0);
    let tri =
        |x: f64, y: f64, s: f64| [DVec2::new(x, y), DVec2::new(x + s, y), DVec2::new(x, y + s)];
    // Back (red) at depth 6, front (green) at depth 4; the overlap is a right triangle of legs
    // 20, area 200; each triangle has area 800 (all in pixels).
    let mesh = two_triangles(
        &cam,
        tri(5.0, 5.0, 40.0),
        [6.0; 3],
        tri(15.0, 15.0, 40.0),
        [4.0; 3],
    );
    let img = render(
        &mesh,
        &RED_THEN_GREEN,
        &cam,
        W,
        H,
        &ambient_only(),
        &no_shadows(),
    );
    let s = channel_sums(&img);
    // The front triangle is partly outside the 64x48 image: its visible in-image area.
    let front_in_image =
        800.0 - 0.5 * (55.0 - 47.5f64).powi(2) - 0.5 * (55.0 - 63.5f64).max(0.0).powi(2);
    assert!((s[0] - 600.0).abs() < 1e-8, "red {}", s[0]);
    assert!(
        (s[1] - front_in_image).abs() < 1e-8,
        "green {} vs {front_in_image}",
        s[1]
    );
}

#[test]
fn intersecting_triangles_split_along_their_crossing() {
    let cam = top_camera(5.0, 40.0);
    let t = [
        DVec2::new(5.0, 5.0),
        DVec2::new(45.0, 5.0),
        DVec2::new(5.0, 45.0),
    ];
    // Same footprint; the second crosses the first's depth 5 where 1/z = 1/5: at 60% of the
    // edge from its depth-4 corner to its depth-6 corner, so it shows on 60% of the area.
    let mesh = two_triangles(&cam, t, [5.0; 3], t, [4.0, 6.0, 5.0]);
    let img = render(
        &mesh,
        &RED_THEN_GREEN,
        &cam,
        W,
        H,
        &ambient_only(),
        &no_shadows(),
    );
    let s = channel_sums(&img);
    // Exact up to the relative depth margin (1e-11) that keeps shared edges from occluding.
    assert!((s[1] - 0.6 * 800.0).abs() < 1e-9 * 800.0, "green {}", s[1]);
    assert!((s[0] - 0.4 * 800.0).abs() < 1e-9 * 800.0, "red {}", s[0]);
    let cov: f64 = img.coverage.iter().sum();
    assert!((cov - 800.0).abs() < 1e-9 * 800.0, "coverage {cov}");
}

/// An open box [−a, a]² × [0, h] (no bottom) on the square [−l, l]² of the plane z = 0.
fn box_on_plane(a: f64, h: f64, l: f64) -> TriMesh {
    let mut p = vec![
        DVec3::new(-l, -l, 0.0),
        DVec3::new(l, -l, 0.0),
        DVec3::new(l, l, 0.0),
        DVec3::new(-l, l, 0.0),
    ];
    let mut faces = vec![[0, 1, 2], [0, 2, 3]];
    let base = p.len() as u32;
    for z in [0.0, h] {
        p.extend([
            DVec3::new(-a, -a, z),
            DVec3::new(a, -a, z),
            DVec3::new(a, a, z),
            DVec3::new(-a, a, z),
        ]);
    }
    let (b, t) = (base, base + 4);
    faces.extend([[t, t + 1, t + 2], [t, t + 2, t + 3]]);
    for k in 0..4u32 {
        let (i, j) = (k, (k + 1) % 4);
        faces.extend([[b + i, b + j, t + j], [b + i, t + j, t + i]]);
    }
    TriMesh::new(p, faces)
}

#[test]
fn box_on_a_plane_casts_the_analytic_shadow() {
    let (a, h, l, d, f) = (0.3, 0.5, 1.2, 10.0, 200.0);
    let cam = Camera::from_intrinsics(
        f,
        f,
        299.5,
        299.5,
        0.0,
        Pose::look_at(DVec3::new(0.0, 0.0, d), DVec3::ZERO, DVec3::Y).unwrap(),
    );
    let (w, hgt) = (600u32, 600u32);
    let mesh = box_on_plane(a, h, l);
    // The plane is white, the box black: the image sums cos θ over the lit visible plane.
    let mut albedo = vec![[1.0; 3]; 4];
    albedo.extend(vec![[0.0; 3]; 8]);
    let theta: f64 = 0.5;
    let light = Light {
        direction: DVec3::new(theta.sin(), 0.0, theta.cos()),
        ambient: 0.0,
        direct: 1.0,
    };
    let img = render(
        &mesh,
        &albedo,
        &cam,
        w,
        hgt,
        &light,
        &RenderOptions::default(),
    );
    let lit_sum = channel_sums(&img)[0];
    // Plane points hidden by the box: the square [−as, as]², s = d/(d − h); shadow on the plane:
    // [−a − h tan θ, a] × [−a, a]; the part of it the camera sees: x ∈ [−a − h tan θ, −as].
    let s = d / (d - h);
    let hidden = (2.0 * a * s).powi(2);
    let visible_shadow = (a + h * theta.tan() - a * s).max(0.0) * 2.0 * a;
    let plane_scale = (f / d).powi(2);
    let expected = theta.cos() * plane_scale * ((2.0 * l).powi(2) - hidden - visible_shadow);
    assert!(visible_shadow > 0.05, "the test must see some shadow");
    assert!(
        (lit_sum - expected).abs() < 1e-8 * expected,
        "{lit_sum} vs {expected}"
    );
    // Without shadows the same sum grows by exactly the visible shadow.
    let unshadowed = channel_sums(&render(&mesh, &albedo, &cam, w, hgt, &light, &no_shadows()))[0];
    assert!(
        (unshadowed - lit_sum - theta.cos() * plane_scale * visible_shadow).abs() < 1e-8 * expected
    );
}

fn icosphere(levels: usize, radius: f64) -> TriMesh {
    let ico = icosahedron();
    let srm = SemiRegularMesh::new(12, &ico.faces, levels);
    let p = srm
        .subdivide_positions(&ico.positions)
        .into_iter()
        .map(|x| radius * x.normalize())
        .collect::<Vec<_>>();
    srm.mesh(&p)
}

/// Sphere over a ground plane, lit from the side: occlusion, self-shadow and cast shadow.
fn sphere_scene(levels: usize) -> (TriMesh, Camera, Light) {
    let mut mesh = icosphere(levels, 0.6);
    let n = mesh.positions.len() as u32;
    mesh.positions.extend([
        DVec3::new(-2.0, -2.0, -0.6),
        DVec3::new(2.0, -2.0, -0.6),
        DVec3::new(2.0, 2.0, -0.6),
        DVec3::new(-2.0, 2.0, -0.6),
    ]);
    mesh.faces.extend([[n, n + 1, n + 2], [n, n + 2, n + 3]]);
    let pose = Pose::look_at(DVec3::new(1.5, -2.5, 2.0), DVec3::ZERO, DVec3::Z).unwrap();
    let cam = Camera::from_intrinsics(45.0, 45.0, 31.5, 23.5, 0.0, pose);
    let light = Light {
        direction: DVec3::new(-0.5, -0.3, 1.0),
        ambient: 0.25,
        direct: 0.75,
    };
    (mesh, cam, light)
}

#[test]
fn agrees_with_a_supersampled_ray_caster() {
    let (mesh, cam, light) = sphere_scene(3);
    let albedo = [0.8, 0.6, 0.4];
    let img = render(
        &mesh,
        &vec![albedo; mesh.positions.len()],
        &cam,
        W,
        H,
        &light,
        &RenderOptions::default(),
    );
    let bvh = Bvh::new(&mesh);
    let l = light.direction.normalize();
    const S: usize = 8;
    let mut total_diff = 0.0;
    let mut worst: f64 = 0.0;
    for j in 0..H {
        for i in 0..W {
            let mut sum = 0.0;
            for sy in 0..S {
                for sx in 0..S {
                    let px = DVec2::new(
                        i as f64 - 0.5 + (sx as f64 + 0.5) / S as f64,
                        j as f64 - 0.5 + (sy as f64 + 0.5) / S as f64,
                    );
                    let d = cam.ray_direction(px);
                    let Some(hit) = bvh.first_hit(cam.pose.centre, d, f64::INFINITY) else {
                        continue;
                    };
                    let [a, b, c] = mesh.triangle(hit.face);
                    let mut n = triangle_normal(a, b, c);
                    if n.dot(d) > 0.0 {
                        n = -n;
                    }
                    let x = cam.pose.centre + hit.t * d;
                    let ndl = n.dot(l);
                    let lit = ndl > 0.0 && bvh.first_hit(x + 1e-9 * l, l, f64::INFINITY).is_none();
                    sum += light.ambient + if lit { light.direct * ndl } else { 0.0 };
                }
            }
            let reference = albedo[0] * sum / (S * S) as f64;
            let diff = (img.rgb[(j * W + i) as usize][0] - reference).abs();
            total_diff += diff;
            if diff > worst {
                eprintln!(
                    "pixel ({i},{j}): render {:?} cov {} reference {reference}",
                    img.rgb[(j * W + i) as usize],
                    img.coverage[(j * W + i) as usize]
                );
            }
            worst = worst.max(diff);
        }
    }
    let mean = total_diff / (W * H) as f64;
    // 8×8 stratified samples estimate a straight edge's covered fraction to within the cells
    // it cuts, about 8 of 64 with ±½ each: ≤ 1/16 of the local contrast (≤ 0.8 here) in a pixel
    // that an edge crosses, and less on average; only silhouette and shadow pixels (a small
    // fraction of the image) carry such edges. Mean error < 2e-3 and worst < 0.8/8 follow.
    assert!(mean < 2e-3, "mean |difference| {mean}");
    assert!(worst < 0.1, "worst |difference| {worst}");
}

#[test]
fn derivatives_match_finite_differences() {
    let (mesh, cam, light) = sphere_scene(2);
    let n = mesh.positions.len();
    let albedo: Vec<[f64; 3]> = (0..n)
        .map(|v| {
            [
                0.3 + 0.5 * ((v * 7) % 11) as f64 / 11.0,
                0.6,
                0.2 + 0.1 * (v % 3) as f64,
            ]
        })
        .collect();
    let options = RenderOptions {
        shadows: true,
        background: [0.1, 0.2, 0.3],
        ..RenderOptions::default()
    };
    let (img, der) = render_with_derivatives(&mesh, &albedo, &cam, W, H, &light, &options);
    let plain = render(&mesh, &albedo, &cam, W, H, &light, &options);
    for (a, b) in img.rgb.iter().zip(&plain.rgb) {
        assert!(
            (a[0] - b[0]).abs() < 1e-12,
            "the dual render has the same values"
        );
    }
    let layout = der.layout;
    // Pixel values carry rounding noise of ~1e-10 (clipping along nearly coincident edges), so
    // h = 1e-5 keeps the finite-difference noise near 1e-5 while kinks (a vertex crossing a
    // pixel edge within ±h) stay rare and cost at most ~h.
    let h = 1e-5;
    // (parameter, perturbation of the inputs) pairs.
    type Perturbation = Box<dyn Fn(f64) -> (TriMesh, Vec<[f64; 3]>, Light)>;
    let mut checks: Vec<(u32, Perturbation)> = Vec::new();
    for (v, axis) in [
        (5usize, 0usize),
        (40, 1),
        (77, 2),
        (130, 0),
        (n - 2, 1),
        (n - 3, 2),
    ] {
        let (m, a, l) = (mesh.clone(), albedo.clone(), light);
        checks.push((
            layout.position(v, axis),
            Box::new(move |e| {
                let mut m = m.clone();
                m.positions[v][axis] += e;
                (m, a.clone(), l)
            }),
        ));
    }
    // The sphere vertex that faces the camera most, and a plane corner.
    let facing = (0..n - 4)
        .max_by(|&a, &b| {
            mesh.positions[a]
                .normalize()
                .dot(cam.pose.centre.normalize())
                .total_cmp(
                    &mesh.positions[b]
                        .normalize()
                        .dot(cam.pose.centre.normalize()),
                )
        })
        .unwrap();
    for (v, c) in [(facing, 0usize), (n - 1, 2)] {
        let (m, a, l) = (mesh.clone(), albedo.clone(), light);
        checks.push((
            layout.albedo(v, c),
            Box::new(move |e| {
                let mut a = a.clone();
                a[v][c] += e;
                (m.clone(), a, l)
            }),
        ));
    }
    for k in 0..3 {
        let (m, a, l) = (mesh.clone(), albedo.clone(), light);
        checks.push((
            layout.light_direction(k),
            Box::new(move |e| {
                let mut l = l;
                l.direction[k] += e;
                (m.clone(), a.clone(), l)
            }),
        ));
    }
    let (m, a, l) = (mesh.clone(), albedo.clone(), light);
    checks.push((
        layout.ambient(),
        Box::new(move |e| {
            (
                m.clone(),
                a.clone(),
                Light {
                    ambient: l.ambient + e,
                    ..l
                },
            )
        }),
    ));
    let (m, a, l) = (mesh.clone(), albedo.clone(), light);
    checks.push((
        layout.direct(),
        Box::new(move |e| {
            (
                m.clone(),
                a.clone(),
                Light {
                    direct: l.direct + e,
                    ..l
                },
            )
        }),
    ));
    for (param, perturb) in &checks {
        let (mp, ap, lp) = perturb(h);
        let (mm, am, lm) = perturb(-h);
        let plus = render(&mp, &ap, &cam, W, H, &lp, &options);
        let minus = render(&mm, &am, &cam, W, H, &lm, &options);
        let mut nonzero = 0;
        for p in 0..(W * H) as usize {
            for c in 0..3 {
                let fd = (plus.rgb[p][c] - minus.rgb[p][c]) / (2.0 * h);
                let exact = der.rgb[p][c].derivative(*param);
                assert!(
                    (fd - exact).abs() <= 2e-4 * (1.0 + exact.abs()),
                    "param {param} pixel {p} channel {c}: fd {fd} vs {exact}"
                );
                if exact.abs() > 1e-6 {
                    nonzero += 1;
                }
            }
        }
        assert!(nonzero > 0, "parameter {param} moves some pixel");
    }
}

/// The largest |a − b| over the derivatives of `a` and `b` with respect to the parameters
/// below `first_pose` (that is, all but the pose), both ways round.
fn non_pose_difference(a: &Derivatives, b: &Derivatives, first_pose: u32) -> f64 {
    let one_way = |x: &Derivatives, y: &Derivatives| {
        x.rgb
            .iter()
            .flatten()
            .zip(y.rgb.iter().flatten())
            .flat_map(|(p, q)| {
                p.eps
                    .iter()
                    .filter(|e| e.0 < first_pose)
                    .map(move |&(i, v)| (v - q.derivative(i)).abs())
            })
            .fold(0.0, f64::max)
    };
    one_way(a, b).max(one_way(b, a))
}

/// Checks the camera-pose derivatives of a 64 × 48 render against central differences of
/// [`render`] with the camera moved by [`Pose::perturbed`] (by ±h about and along each world
/// axis) to `tol` · (1 + |exact|), and that asking for them changes neither the image nor the
/// other derivatives.
fn check_pose_derivatives(
    mesh: &TriMesh,
    albedo: &[[f64; 3]],
    cam: &Camera,
    light: &Light,
    options: RenderOptions,
    (h, tol): (f64, f64),
) {
    let with_pose = RenderOptions {
        pose_derivatives: true,
        ..options
    };
    let (img, der) = render_with_derivatives(mesh, albedo, cam, W, H, light, &with_pose);
    let (plain, plain_der) = render_with_derivatives(mesh, albedo, cam, W, H, light, &options);
    let layout = der.layout;
    assert!(layout.pose && !plain_der.layout.pose);
    assert_eq!(layout.count(), plain_der.layout.count() + 6);
    assert_eq!(plain_der.layout.rotation(0), None);
    assert_eq!(
        img.rgb, plain.rgb,
        "the pose variables leave the image as it was"
    );
    let first_pose = layout.rotation(0).unwrap();
    assert_eq!(first_pose as usize, plain_der.layout.count());
    let unchanged = non_pose_difference(&der, &plain_der, first_pose);
    assert!(unchanged <= 1e-12, "other derivatives moved by {unchanged}");
    for k in 0..6 {
        let axis = DVec3::AXES[k % 3];
        let param = if k < 3 {
            layout.rotation(k)
        } else {
            layout.centre(k - 3)
        }
        .unwrap();
        let moved = |e: f64| {
            let pose = if k < 3 {
                cam.pose.perturbed(e * axis, DVec3::ZERO)
            } else {
                cam.pose.perturbed(DVec3::ZERO, e * axis)
            };
            render(
                mesh,
                albedo,
                &Camera { pose, ..*cam },
                W,
                H,
                light,
                &options,
            )
        };
        let (plus, minus) = (moved(h), moved(-h));
        let mut nonzero = 0;
        for p in 0..(W * H) as usize {
            for c in 0..3 {
                let fd = (plus.rgb[p][c] - minus.rgb[p][c]) / (2.0 * h);
                let exact = der.rgb[p][c].derivative(param);
                assert!(
                    (fd - exact).abs() <= tol * (1.0 + exact.abs()),
                    "pose parameter {k} pixel {p} channel {c}: fd {fd} vs {exact}"
                );
                nonzero += usize::from(exact.abs() > 1e-6);
            }
        }
        assert!(nonzero > 0, "pose parameter {k} moves some pixel");
    }
}

#[test]
fn pose_derivatives_match_finite_differences() {
    // The sphere hides part of the ground and shadows itself and the ground.
    let (mesh, cam, light) = sphere_scene(2);
    let albedo: Vec<[f64; 3]> = (0..mesh.positions.len())
        .map(|v| [0.3 + 0.5 * ((v * 7) % 11) as f64 / 11.0, 0.6, 0.4])
        .collect();
    let options = RenderOptions {
        shadows: true,
        background: [0.1, 0.2, 0.3],
        ..RenderOptions::default()
    };
    check_pose_derivatives(&mesh, &albedo, &cam, &light, options, (1e-5, 2e-4));
    // The ground reaches behind the camera (clipped to the guard frustum, which moves with
    // the pose), the wall hides part of it and shadows it. Some of its pixels change by
    // ~5e3·h·|h| under a rotation by h (their derivative is 0), so h is smaller here.
    let mesh = ground_and_wall(19.0, 60.0, 10.3, 3.0);
    let mut albedo = vec![[0.9, 0.5, 0.2]; 3];
    albedo.extend([[0.2, 0.6, 0.9]; 4]);
    let light = Light {
        direction: DVec3::new(1.0, 0.3, 0.6),
        ambient: 0.3,
        direct: 0.7,
    };
    let options = RenderOptions::default();
    check_pose_derivatives(
        &mesh,
        &albedo,
        &level_camera(),
        &light,
        options,
        (1e-7, 1e-3),
    );
}

#[test]
fn degenerate_input_gives_a_finite_image() {
    let cam = top_camera(5.0, 40.0);
    let mesh = TriMesh::new(
        vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.1, 0.0, 0.0), // zero-area triangle
            DVec3::new(0.0, 0.0, 6.0), // behind the camera
            DVec3::new(0.5, 0.0, 0.0),
            DVec3::new(0.0, 0.5, 0.0),
            DVec3::new(0.0, 0.0, 1.0), // edge-on: contains the viewing direction
            DVec3::new(0.0, 0.0, 2.0),
            DVec3::new(0.3, 0.0, 1.5),
            DVec3::new(f64::NAN, 0.0, 0.0),
        ],
        vec![[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 4, 5], [4, 5, 4]],
    );
    let light = Light {
        direction: DVec3::new(0.2, 0.1, 1.0),
        ambient: 0.5,
        direct: 0.5,
    };
    for shadows in [false, true] {
        let options = RenderOptions {
            shadows,
            ..RenderOptions::default()
        };
        let img = render(&mesh, &[[1.0; 3]; 10], &cam, W, H, &light, &options);
        assert!(img.rgb.iter().flatten().all(|v| v.is_finite()));
        assert!(img
            .coverage
            .iter()
            .all(|v| v.is_finite() && *v >= -1e-12 && *v <= 1.0 + 1e-9));
        let (_, der) =
            render_with_derivatives(&mesh, &[[1.0; 3]; 10], &cam, W, H, &light, &options);
        assert!(der
            .rgb
            .iter()
            .flatten()
            .all(|d| d.re.is_finite() && d.eps.iter().all(|e| e.1.is_finite())));
    }
}

#[test]
fn psf_blur_and_noise() {
    let k = gaussian_kernel(1.5);
    assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert_eq!(k.len(), 11);
    // A point source spreads into the kernel's outer product and keeps its total.
    let (w, h) = (21u32, 21u32);
    let mut img = vec![[0.0; 3]; (w * h) as usize];
    img[(10 * w + 10) as usize] = [1.0, 2.0, 3.0];
    let b = blur(img, w, h, 1.5);
    let total: f64 = b.iter().map(|p| p[1]).sum();
    assert!((total - 2.0).abs() < 1e-12);
    assert!((b[(10 * w + 13) as usize][0] - k[5] * k[8]).abs() < 1e-15);
    let mut noisy = vec![[0.5; 3]; 10_000];
    add_noise(&mut noisy, 0.1, 7);
    let var = noisy.iter().map(|p| (p[0] - 0.5).powi(2)).sum::<f64>() / 10_000.0;
    assert!((var.sqrt() - 0.1).abs() < 0.005);
    let mut again = vec![[0.5; 3]; 10_000];
    add_noise(&mut again, 0.1, 7);
    assert_eq!(noisy, again, "seeded");
}

/// A camera at height 1 over the ground z = 0 looking along +y (image x = world x, image
/// down = world −z), focal 40 in the 64 × 48 image.
fn level_camera() -> Camera {
    let pose = Pose::look_at(
        DVec3::new(0.0, 0.0, 1.0),
        DVec3::new(0.0, 10.0, 1.0),
        DVec3::Z,
    )
    .unwrap();
    Camera::from_intrinsics(40.0, 40.0, 31.5, 23.5, 0.0, pose)
}

/// Ground triangle (faces 0) from (0, −5, 0) behind the camera to the far edge y = `far`,
/// |x| ≤ `half_width`, and a wall square (faces 1, 2) at y = `wall`, |x| ≤ `half_wall`,
/// z ∈ [−1, 0.8], reaching below the ground.
fn ground_and_wall(far: f64, half_width: f64, wall: f64, half_wall: f64) -> TriMesh {
    TriMesh::new(
        vec![
            DVec3::new(0.0, -5.0, 0.0),
            DVec3::new(half_width, far, 0.0),
            DVec3::new(-half_width, far, 0.0),
            DVec3::new(-half_wall, wall, -1.0),
            DVec3::new(half_wall, wall, -1.0),
            DVec3::new(half_wall, wall, 0.8),
            DVec3::new(-half_wall, wall, 0.8),
        ],
        vec![[0, 1, 2], [3, 4, 5], [3, 5, 6]],
    )
}

/// Length of [a, b] ∩ [c, d].
fn overlap(a: f64, b: f64, c: f64, d: f64) -> f64 {
    (b.min(d) - a.max(c)).max(0.0)
}

#[test]
fn a_triangle_crossing_the_camera_plane_shows_and_occludes_its_front_part() {
    let cam = level_camera();
    let (far, wall, half_wall) = (19.0, 10.3, 3.0);
    // The ground's side edges stay outside the image (|u − cx| ≥ f·60/19 > 32.5 at every
    // depth up to the far edge), so the ground shows as every row below the far edge,
    // v ≥ cy + f·1/far; the wall covers the columns |u − cx| ≤ f·3/10.3 from its top
    // v = cy + f·0.2/10.3 down to where the ground in front of it starts, v = cy + f·1/10.3.
    let mesh = ground_and_wall(far, 60.0, wall, half_wall);
    let mut albedo = vec![[1.0, 0.0, 0.0]; 3];
    albedo.extend([[0.0, 1.0, 0.0]; 4]);
    let img = render(&mesh, &albedo, &cam, W, H, &ambient_only(), &no_shadows());
    let (cx, cy, f) = (31.5, 23.5, 40.0);
    let v_far = cy + f / far;
    let (u0, u1) = (cx - f * half_wall / wall, cx + f * half_wall / wall);
    let (v_top, v_ground) = (cy + f * 0.2 / wall, cy + f / wall);
    let mut worst: f64 = 0.0;
    for j in 0..H {
        for i in 0..W {
            let (x0, x1, y0, y1) = (
                i as f64 - 0.5,
                i as f64 + 0.5,
                j as f64 - 0.5,
                j as f64 + 0.5,
            );
            let wall_part = overlap(x0, x1, u0, u1) * overlap(y0, y1, v_top, v_ground);
            let ground = overlap(y0, y1, v_far, f64::INFINITY)
                - overlap(x0, x1, u0, u1) * overlap(y0, y1, v_far, v_ground);
            let p = img.rgb[(j * W + i) as usize];
            worst = worst
                .max((p[0] - ground).abs())
                .max((p[1] - wall_part).abs());
        }
    }
    assert!(worst < 1e-9, "worst pixel error {worst}");
}

#[test]
fn a_triangle_crossing_the_camera_plane_matches_its_front_part_and_finite_differences() {
    let cam = level_camera();
    // No edge on a pixel boundary, so central differences see no kinks.
    let mesh = ground_and_wall(19.0, 60.0, 10.3, 3.0);
    // The ground's front part, cut at depth y = 0.01 (which projects 4000 rows below the
    // image): the quad (P, B, C, Q) as two triangles.
    let cut = |a: DVec3, b: DVec3| a + (b - a) * ((0.01 - a.y) / (b.y - a.y));
    let p = &mesh.positions;
    let mut front = TriMesh::new(
        vec![cut(p[0], p[1]), p[1], p[2], cut(p[0], p[2])],
        vec![[0, 1, 2], [0, 2, 3]],
    );
    front.positions.extend(&p[3..]);
    front.faces.extend([[4, 5, 6], [4, 6, 7]]);
    let light = Light {
        direction: DVec3::new(1.0, 0.3, 0.6),
        ambient: 0.3,
        direct: 0.7,
    };
    let options = RenderOptions::default();
    let colours = |n: usize| {
        let mut a = vec![[0.9, 0.5, 0.2]; n];
        a.extend([[0.2, 0.6, 0.9]; 4]);
        a
    };
    let img = render(&mesh, &colours(3), &cam, W, H, &light, &options);
    let reference = render(&front, &colours(4), &cam, W, H, &light, &options);
    let worst = img
        .rgb
        .iter()
        .zip(&reference.rgb)
        .flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).abs()))
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-9,
        "worst difference from the pre-cut ground {worst}"
    );
    // The wall's shadow falls on the ground to its left.
    let unshadowed = render(&mesh, &colours(3), &cam, W, H, &light, &no_shadows());
    let shadow: f64 = (0..img.rgb.len())
        .map(|p| unshadowed.rgb[p][0] - img.rgb[p][0])
        .sum();
    assert!(shadow > 1.0, "shadow sum {shadow}");

    // Derivatives w.r.t. the vertex behind the camera (its height tilts the ground; moving it
    // within the ground plane changes nothing in view), the far corners and a wall corner,
    // against central differences.
    let (_, der) = render_with_derivatives(&mesh, &colours(3), &cam, W, H, &light, &options);
    let h = 1e-6;
    for (v, axis) in [(0usize, 2usize), (1, 1), (2, 2), (5, 0)] {
        let moved = |e: f64| {
            let mut m = mesh.clone();
            m.positions[v][axis] += e;
            render(&m, &colours(3), &cam, W, H, &light, &options)
        };
        let (plus, minus) = (moved(h), moved(-h));
        let mut nonzero = 0;
        for p in 0..(W * H) as usize {
            for c in 0..3 {
                let fd = (plus.rgb[p][c] - minus.rgb[p][c]) / (2.0 * h);
                let exact = der.rgb[p][c].derivative(der.layout.position(v, axis));
                assert!(
                    (fd - exact).abs() <= 1e-4 * (1.0 + exact.abs()),
                    "vertex {v} axis {axis} pixel {p} channel {c}: fd {fd} vs {exact}"
                );
                nonzero += usize::from(exact.abs() > 1e-6);
            }
        }
        assert!(nonzero > 0, "vertex {v} axis {axis} moves some pixel");
    }
}
