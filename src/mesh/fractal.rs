//! Fractal test surfaces sampled from the prior ([`super::prior`]): asteroids (an icosahedron
//! with normal details) and terrains (a square grid with height details).

use rand::SeedableRng;

use super::prior::FractalPrior;
use super::subdivision::{icosahedron, square_grid, SemiRegularMesh};
use super::TriMesh;

/// The root of a fractal surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FractalShape {
    /// Closed: the unit icosahedron.
    Asteroid,
    /// Open: a 4 × 4 grid over [0, 1]² (z = 0), details mostly along z.
    Terrain,
}

/// Cells per side of the terrain root grid.
pub const TERRAIN_ROOT_CELLS: u32 = 4;

/// Samples a fractal surface with `levels` subdivisions from `prior`, seeded.
pub fn fractal_surface(
    shape: FractalShape,
    prior: &FractalPrior,
    levels: usize,
    seed: u64,
) -> (SemiRegularMesh, Vec<glam::DVec3>) {
    let root: TriMesh = match shape {
        FractalShape::Asteroid => icosahedron(),
        FractalShape::Terrain => square_grid(TERRAIN_ROOT_CELLS),
    };
    let mesh = SemiRegularMesh::new(root.positions.len(), &root.faces, levels);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let positions = prior.sample(&mesh, &root.positions, &mut rng);
    (mesh, positions)
}
