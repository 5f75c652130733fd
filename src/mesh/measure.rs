//! Measures of a triangle mesh: face areas and normals, total area, enclosed volume, and the
//! minimal bounding sphere of a point set.

use glam::DVec3;

use super::TriMesh;

/// Area of triangle (a, b, c): ½ ‖(b − a) × (c − a)‖.
pub fn triangle_area(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    0.5 * (b - a).cross(c - a).length()
}

/// Unit normal of the counter-clockwise triangle (a, b, c), or zero for a degenerate one.
pub fn triangle_normal(a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    (b - a).cross(c - a).normalize_or_zero()
}

/// Total surface area.
pub fn surface_area(mesh: &TriMesh) -> f64 {
    (0..mesh.faces.len())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            triangle_area(a, b, c)
        })
        .sum()
}

/// Signed enclosed volume by the divergence theorem, V = Σ_f (a · (b × c)) / 6: positive for a
/// closed mesh with outward faces, negative for inward ones (exact for closed meshes, and
/// independent of the origin only then).
pub fn signed_volume(mesh: &TriMesh) -> f64 {
    (0..mesh.faces.len())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            a.dot(b.cross(c))
        })
        .sum::<f64>()
        / 6.0
}

/// Area-weighted vertex normals (unit, zero at isolated vertices).
pub fn vertex_normals(mesh: &TriMesh) -> Vec<DVec3> {
    let mut normals = vec![DVec3::ZERO; mesh.positions.len()];
    for (f, face) in mesh.faces.iter().enumerate() {
        let [a, b, c] = mesh.triangle(f);
        let weighted = (b - a).cross(c - a);
        for &i in face {
            normals[i as usize] += weighted;
        }
    }
    normals.into_iter().map(|n| n.normalize_or_zero()).collect()
}

/// A ball.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub centre: DVec3,
    pub radius: f64,
}

impl Sphere {
    fn contains(&self, p: DVec3) -> bool {
        (p - self.centre).length() <= self.radius * (1.0 + 1e-12) + 1e-300
    }

    fn through2(a: DVec3, b: DVec3) -> Sphere {
        Sphere {
            centre: 0.5 * (a + b),
            radius: 0.5 * (a - b).length(),
        }
    }

    /// Smallest sphere with a, b, c on its surface: the triangle's circumcircle,
    /// centre a + (|u|² (v × (u × v)) + |v|² ((u × v) × u)) / (2 |u × v|²), u = b − a, v = c − a.
    /// Collinear points fall back to the sphere on the farthest pair.
    fn through3(a: DVec3, b: DVec3, c: DVec3) -> Sphere {
        let (u, v) = (b - a, c - a);
        let w = u.cross(v);
        let denom = 2.0 * w.length_squared();
        if denom <= 1e-24 * u.length_squared() * v.length_squared() {
            return [
                Sphere::through2(a, b),
                Sphere::through2(a, c),
                Sphere::through2(b, c),
            ]
            .into_iter()
            .max_by(|x, y| x.radius.total_cmp(&y.radius))
            .expect("three candidates");
        }
        let offset = (u.length_squared() * v.cross(w) + v.length_squared() * w.cross(u)) / denom;
        Sphere {
            centre: a + offset,
            radius: offset.length(),
        }
    }

    /// Sphere through four points; coplanar points fall back to the smallest three-point
    /// sphere holding all four.
    fn through4(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> Sphere {
        let m = glam::DMat3::from_cols(b - a, c - a, d - a).transpose();
        let det = m.determinant();
        let scale = (b - a).length() * (c - a).length() * (d - a).length();
        if det.abs() > 1e-12 * scale {
            // 2 (p − a) · x = |p − a|² for p = b, c, d, with x = centre − a.
            let rhs = 0.5
                * DVec3::new(
                    (b - a).length_squared(),
                    (c - a).length_squared(),
                    (d - a).length_squared(),
                );
            let x = m.inverse() * rhs;
            return Sphere {
                centre: a + x,
                radius: x.length(),
            };
        }
        let pts = [a, b, c, d];
        [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]
            .iter()
            .map(|t| Sphere::through3(pts[t[0]], pts[t[1]], pts[t[2]]))
            .filter(|s| pts.iter().all(|&p| s.contains(p)))
            .min_by(|x, y| x.radius.total_cmp(&y.radius))
            .unwrap_or_else(|| Sphere::through3(a, b, c))
    }
}

/// The minimal enclosing sphere of `points` (Welzl's algorithm, in its iterative form
/// with nested loops over a fixed pseudo-random order; expected linear time).
/// Empty input gives radius 0 at the origin.
pub fn bounding_sphere(points: &[DVec3]) -> Sphere {
    let mut p: Vec<DVec3> = points.to_vec();
    // Deterministic shuffle (xorshift) so that the expected-linear bound holds on sorted input.
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    for i in (1..p.len()).rev() {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        p.swap(i, (state % (i as u64 + 1)) as usize);
    }
    let Some(&first) = p.first() else {
        return Sphere {
            centre: DVec3::ZERO,
            radius: 0.0,
        };
    };
    let mut s = Sphere {
        centre: first,
        radius: 0.0,
    };
    for i in 1..p.len() {
        if s.contains(p[i]) {
            continue;
        }
        s = Sphere {
            centre: p[i],
            radius: 0.0,
        };
        for j in 0..i {
            if s.contains(p[j]) {
                continue;
            }
            s = Sphere::through2(p[i], p[j]);
            for k in 0..j {
                if s.contains(p[k]) {
                    continue;
                }
                s = Sphere::through3(p[i], p[j], p[k]);
                for l in 0..k {
                    if !s.contains(p[l]) {
                        s = Sphere::through4(p[i], p[j], p[k], p[l]);
                    }
                }
            }
        }
    }
    s
}
