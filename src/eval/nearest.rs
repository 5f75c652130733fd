//! Nearest-neighbour queries on 3-D point sets (kiddo's immutable k-d tree, f64).

use glam::DVec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

/// A k-d tree over points, answering nearest and radius queries by point index. Coordinates
/// must be finite: with a NaN the tree's comparisons fail silently and queries return wrong
/// neighbours with plausible distances (callers check, as [`super::chamfer::chamfer`] does).
pub struct PointIndex {
    tree: ImmutableKdTree<f64, 3>,
}

impl PointIndex {
    /// `None` for an empty point set (nothing to be nearest to).
    pub fn new(points: &[DVec3]) -> Option<Self> {
        if points.is_empty() {
            return None;
        }
        let coords: Vec<[f64; 3]> = points.iter().map(|p| p.to_array()).collect();
        ImmutableKdTree::new_from_slice(&coords)
            .ok()
            .map(|tree| PointIndex { tree })
    }

    /// Index and Euclidean distance of the point nearest to `q`.
    pub fn nearest(&self, q: DVec3) -> (usize, f64) {
        let hit = self
            .tree
            .query(&q.to_array())
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        (hit.item as usize, hit.distance.sqrt())
    }

    /// Indices of the points within Euclidean distance `radius` of `q` (inclusive), unordered.
    pub fn within(&self, q: DVec3, radius: f64) -> Vec<usize> {
        self.tree
            .query(&q.to_array())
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
