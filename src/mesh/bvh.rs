//! A bounding-volume hierarchy over the triangles of a mesh, for ray casting (first hit,
//! Möller–Trumbore) and closest-point queries (Ericson's closest point on a triangle), each
//! O(log F) on typical meshes.

use glam::DVec3;

use super::TriMesh;

#[derive(Clone, Copy, Debug)]
struct Aabb {
    min: DVec3,
    max: DVec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };

    fn grow(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    fn union(a: Aabb, b: Aabb) -> Aabb {
        Aabb {
            min: a.min.min(b.min),
            max: a.max.max(b.max),
        }
    }

    /// Squared distance from p to the box (0 inside).
    fn distance_squared(&self, p: DVec3) -> f64 {
        (self.min - p)
            .max(p - self.max)
            .max(DVec3::ZERO)
            .length_squared()
    }

    /// Entry distance of the ray (slab test), if it meets the box before t_max.
    fn ray_entry(&self, origin: DVec3, inv_dir: DVec3, t_max: f64) -> Option<f64> {
        let t0 = (self.min - origin) * inv_dir;
        let t1 = (self.max - origin) * inv_dir;
        let near = t0.min(t1).max_element().max(0.0);
        let far = t0.max(t1).min_element().min(t_max);
        (near <= far).then_some(near)
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Aabb,
    /// Leaf: first triangle in `order` and count; inner: left child index (right = left + 1) and 0.
    start: u32,
    count: u32,
}

/// A ray's first hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    pub face: usize,
    /// Ray parameter: the hit is origin + t · dir.
    pub t: f64,
    /// Barycentric coordinates of the hit on the face's corners.
    pub barycentric: DVec3,
}

/// The closest surface point to a query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    pub face: usize,
    pub point: DVec3,
    pub distance: f64,
}

/// BVH over a mesh's faces (holds a copy of the triangles).
#[derive(Clone, Debug)]
pub struct Bvh {
    triangles: Vec<[DVec3; 3]>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

const LEAF_SIZE: usize = 4;

impl Bvh {
    pub fn new(mesh: &TriMesh) -> Self {
        let triangles: Vec<[DVec3; 3]> = (0..mesh.faces.len()).map(|f| mesh.triangle(f)).collect();
        let centroids: Vec<DVec3> = triangles
            .iter()
            .map(|t| (t[0] + t[1] + t[2]) / 3.0)
            .collect();
        let mut bvh = Bvh {
            order: (0..triangles.len() as u32).collect(),
            triangles,
            nodes: Vec::new(),
        };
        if !bvh.triangles.is_empty() {
            bvh.nodes.push(Node {
                bounds: Aabb::EMPTY,
                start: 0,
                count: 0,
            });
            bvh.build(0, 0, bvh.order.len(), &centroids);
        }
        bvh
    }

    fn build(&mut self, node: usize, start: usize, end: usize, centroids: &[DVec3]) {
        let mut bounds = Aabb::EMPTY;
        let mut cbounds = Aabb::EMPTY;
        for &f in &self.order[start..end] {
            for p in self.triangles[f as usize] {
                bounds.grow(p);
            }
            cbounds.grow(centroids[f as usize]);
        }
        self.nodes[node].bounds = bounds;
        if end - start <= LEAF_SIZE {
            self.nodes[node].start = start as u32;
            self.nodes[node].count = (end - start) as u32;
            return;
        }
        let extent = cbounds.max - cbounds.min;
        let axis = if extent.x >= extent.y && extent.x >= extent.z {
            0
        } else if extent.y >= extent.z {
            1
        } else {
            2
        };
        let mid = (start + end) / 2;
        self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
        });
        let left = self.nodes.len();
        let empty = Node {
            bounds: Aabb::EMPTY,
            start: 0,
            count: 0,
        };
        self.nodes.extend([empty, empty]);
        self.nodes[node].start = left as u32;
        self.nodes[node].count = 0;
        self.build(left, start, mid, centroids);
        self.build(left + 1, mid, end, centroids);
        self.nodes[node].bounds = Aabb::union(self.nodes[left].bounds, self.nodes[left + 1].bounds);
    }

    /// The nearest intersection of the ray origin + t·dir, 0 ≤ t ≤ t_max, with the surface
    /// (both sides of each triangle).
    pub fn first_hit(&self, origin: DVec3, dir: DVec3, t_max: f64) -> Option<RayHit> {
        let mut best: Option<RayHit> = None;
        self.visit_ray_hits(origin, dir, t_max, |hit| {
            best = Some(hit);
            hit.t
        });
        best
    }

    /// The number of triangles the ray origin + t·dir, t ≥ 0, crosses (either side; a hit
    /// on an edge or a vertex counts once for each triangle there).
    pub fn crossings(&self, origin: DVec3, dir: DVec3) -> usize {
        let mut count = 0;
        self.visit_ray_hits(origin, dir, f64::INFINITY, |_| {
            count += 1;
            f64::INFINITY
        });
        count
    }

    /// Calls `on_hit` with each hit of the ray at 0 ≤ t ≤ limit, in no particular order; it
    /// returns the new limit (the hit's t to keep only nearer ones, ∞ to see them all).
    fn visit_ray_hits(
        &self,
        origin: DVec3,
        dir: DVec3,
        t_max: f64,
        mut on_hit: impl FnMut(RayHit) -> f64,
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let inv_dir = dir.recip();
        let mut limit = t_max;
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let node = self.nodes[n];
            if node.bounds.ray_entry(origin, inv_dir, limit).is_none() {
                continue;
            }
            if node.count > 0 {
                for &f in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    if let Some((t, bary)) = ray_triangle(origin, dir, &self.triangles[f as usize])
                    {
                        if t <= limit {
                            limit = on_hit(RayHit {
                                face: f as usize,
                                t,
                                barycentric: bary,
                            });
                        }
                    }
                }
            } else {
                stack.push(node.start as usize);
                stack.push(node.start as usize + 1);
            }
        }
    }

    /// The closest point of the surface to `p` (`None` for a mesh without faces).
    pub fn closest_point(&self, p: DVec3) -> Option<ClosestPoint> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best: Option<ClosestPoint> = None;
        let mut best_d2 = f64::INFINITY;
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let node = self.nodes[n];
            if node.bounds.distance_squared(p) >= best_d2 {
                continue;
            }
            if node.count > 0 {
                for &f in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    let q = closest_point_on_triangle(p, &self.triangles[f as usize]);
                    let d2 = (q - p).length_squared();
                    if d2 < best_d2 {
                        best_d2 = d2;
                        best = Some(ClosestPoint {
                            face: f as usize,
                            point: q,
                            distance: d2.sqrt(),
                        });
                    }
                }
            } else {
                // Visit the nearer child first.
                let (l, r) = (node.start as usize, node.start as usize + 1);
                let (dl, dr) = (
                    self.nodes[l].bounds.distance_squared(p),
                    self.nodes[r].bounds.distance_squared(p),
                );
                if dl < dr {
                    stack.extend([r, l]);
                } else {
                    stack.extend([l, r]);
                }
            }
        }
        best
    }
}

/// Möller–Trumbore: (t, barycentric) of the ray's hit with the triangle, t ≥ 0, either side.
pub fn ray_triangle(origin: DVec3, dir: DVec3, tri: &[DVec3; 3]) -> Option<(f64, DVec3)> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let pvec = dir.cross(e2);
    let det = e1.dot(pvec);
    let scale = e1.length() * e2.length() * dir.length();
    if det.abs() <= 1e-14 * scale {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - tri[0];
    let u = s.dot(pvec) * inv;
    if !(-1e-12..=1.0 + 1e-12).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    if v < -1e-12 || u + v > 1.0 + 1e-12 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t >= 0.0).then_some((t, DVec3::new(1.0 - u - v, u, v)))
}

/// The point of triangle `tri` closest to `p` (Ericson, Real-Time Collision Detection §5.1.5).
pub fn closest_point_on_triangle(p: DVec3, tri: &[DVec3; 3]) -> DVec3 {
    let [a, b, c] = *tri;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if denom.abs() <= 1e-300 {
        // Degenerate (zero-area) triangle: nearest of the three edges' endpoints.
        return [a, b, c]
            .into_iter()
            .min_by(|x, y| {
                (*x - p)
                    .length_squared()
                    .total_cmp(&(*y - p).length_squared())
            })
            .expect("3 corners");
    }
    let v = vb / denom;
    let w = vc / denom;
    a + ab * v + ac * w
}
