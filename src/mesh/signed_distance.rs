//! Signed distance to a closed triangle mesh: d(p) = ±‖p − q(p)‖ with q(p) the closest surface
//! point (the BVH's closest-point query), negative inside. Inside is decided by ray parity — a
//! ray from p crosses a closed surface an odd number of times exactly when p is inside — taken
//! as the majority of three rays in fixed generic directions, so one ray that grazes an edge or
//! a vertex (counted once per triangle there) cannot flip the sign. The orientation of the faces
//! does not matter; the mesh must be closed (see `topology::is_closed`).

use glam::DVec3;
use rayon::prelude::*;

use super::bvh::Bvh;
use super::TriMesh;

/// Directions of the parity rays: (near-)unit vectors with no simple relation to the axes, to each
/// other or to grids, so that no ray runs along a grid-aligned edge or face of a mesh.
const PARITY_DIRECTIONS: [[f64; 3]; 3] = [
    [0.539_495_362_8, 0.611_375_491_2, 0.578_993_011_4],
    [-0.710_214_998_3, 0.316_492_743_1, 0.628_813_074_9],
    [0.243_776_512_6, -0.905_233_876_5, 0.348_094_177_7],
];

/// The signed distance function of one closed mesh.
pub struct SignedDistance {
    bvh: Bvh,
}

impl SignedDistance {
    pub fn new(mesh: &TriMesh) -> Self {
        SignedDistance {
            bvh: Bvh::new(mesh),
        }
    }

    /// Whether `p` is inside: at least two of the three parity rays cross the surface an odd
    /// number of times.
    pub fn inside(&self, p: DVec3) -> bool {
        let odd = PARITY_DIRECTIONS
            .iter()
            .filter(|d| self.bvh.crossings(p, DVec3::from_array(**d)) % 2 == 1)
            .count();
        odd >= 2
    }

    /// d(p): the distance to the surface, negative inside (+∞ for a mesh without faces).
    pub fn distance(&self, p: DVec3) -> f64 {
        let Some(closest) = self.bvh.closest_point(p) else {
            return f64::INFINITY;
        };
        if self.inside(p) {
            -closest.distance
        } else {
            closest.distance
        }
    }

    /// d at each point, in parallel.
    pub fn distances(&self, points: &[DVec3]) -> Vec<f64> {
        points.par_iter().map(|&p| self.distance(p)).collect()
    }
}
