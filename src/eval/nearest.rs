//! Nearest-neighbour queries on 3-D point sets (kiddo's immutable k-d tree, f64).
//!
//! The tree holds the points turned by a fixed generic rotation R (and turns each query the
//! same way; distances do not change): kiddo's immutable tree splits on coordinate values, and
//! points that share one — the samples of an axis-aligned face — pile into buckets it then
//! scans linearly (measured: 4 × 10⁵ queries against the samples of a box took 40 s).

use glam::{DMat3, DVec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

/// A k-d tree over points, answering nearest and radius queries by point index. Coordinates
/// must be finite: with a NaN the tree's comparisons fail silently and queries return wrong
/// neighbours with plausible distances (callers check, as [`super::chamfer::chamfer`] does).
pub struct PointIndex {
    tree: ImmutableKdTree<f64, 3>,
}

/// R: rotations by 0.5, 0.7 and 1.1 radians about x, y and z, which map no axis-aligned
/// plane to an axis-aligned plane.
fn turned(p: DVec3) -> [f64; 3] {
    let r = DMat3::from_rotation_z(1.1) * DMat3::from_rotation_y(0.7) * DMat3::from_rotation_x(0.5);
    (r * p).to_array()
}

impl PointIndex {
    /// `None` for an empty point set (nothing to be nearest to).
    pub fn new(points: &[DVec3]) -> Option<Self> {
        if points.is_empty() {
            return None;
        }
        let coords: Vec<[f64; 3]> = points.iter().map(|&p| turned(p)).collect();
        ImmutableKdTree::new_from_slice(&coords)
            .ok()
            .map(|tree| PointIndex { tree })
    }

    /// Index and Euclidean distance of the point nearest to `q`.
    pub fn nearest(&self, q: DVec3) -> (usize, f64) {
        let hit = self
            .tree
            .query(&turned(q))
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        (hit.item as usize, hit.distance.sqrt())
    }

    /// Indices of the points within Euclidean distance `radius` of `q` (inclusive), unordered.
    pub fn within(&self, q: DVec3, radius: f64) -> Vec<usize> {
        self.tree
            .query(&turned(q))
            .within::<SquaredEuclidean<f64>>(radius * radius)
            .unsorted()
            .execute()
            .into_iter()
            .map(|r| r.item as usize)
            .collect()
    }

    /// Distance from each query to its nearest point, in parallel.
    pub fn nearest_distances(&self, queries: &[DVec3]) -> Vec<f64> {
        queries.par_iter().map(|&q| self.nearest(q).1).collect()
    }
}
