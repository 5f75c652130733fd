//! What a fit estimates and how its unknowns are laid out: the surface (every vertex position of
//! the semi-regular mesh), the albedo (one RGB for the whole surface — the asteroid case — or one
//! per vertex), with light calibration the light direction, and with camera calibration each
//! view's rotation increment ω (the pose parametrisation of [`crate::camera::Pose::perturbed`],
//! derivatives at ω = 0 around the current estimate), and with centre calibration each view's
//! centre shift ΔC (held by a prior about the given centre, which also fixes the similarity
//! gauge; with the centres fixed, they fix it). The unknown vector is
//!
//!   x = (p₀.x, …, p_{N−1}.z | albedo: 3 or 3N | light direction: 3 or none | ω per view: 3V or
//!        none | ΔC per view: 3V or none),
//!
//! and [`Unknowns::raster_columns`] maps the renderer's derivative parameters
//! ([`ParamLayout`]) onto it (a constant albedo sums the derivatives of every vertex's albedo).

use glam::DVec3;

use crate::camera::Camera;
use crate::mesh::fractal::TERRAIN_ROOT_CELLS;
use crate::mesh::subdivision::{icosahedron, square_grid, SemiRegularMesh};
use crate::mesh::TriMesh;
use crate::raster::{Light, ParamLayout};

/// The root mesh the surface is subdivided from: seed 000's two cases.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FitRoot {
    /// The icosahedron: a closed object (the asteroid case).
    Icosahedron,
    /// A flat grid of [`TERRAIN_ROOT_CELLS`]² squares (the root `idr synth --shape terrain`
    /// samples from): an open height field, the terrain case.
    Grid,
}

impl FitRoot {
    /// The root mesh (the grid over [0, 1]² at z = 0, as [`square_grid`] makes it).
    pub fn mesh(self) -> TriMesh {
        match self {
            FitRoot::Icosahedron => icosahedron(),
            FitRoot::Grid => square_grid(TERRAIN_ROOT_CELLS),
        }
    }

    /// The name `--root` gives it.
    pub fn name(self) -> &'static str {
        match self {
            FitRoot::Icosahedron => "icosahedron",
            FitRoot::Grid => "grid",
        }
    }

    /// The semi-regular connectivity of levels 0..=`levels` of this root.
    pub fn level_meshes(self, levels: usize) -> Vec<SemiRegularMesh> {
        let root = self.mesh();
        level_meshes(root.positions.len(), &root.faces, levels)
    }
}

/// How the albedo is modelled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AlbedoModel {
    /// One RGB albedo for the whole surface.
    Constant,
    /// One RGB albedo per vertex, interpolated over the faces.
    Vertex,
}

/// The estimated quantities at one point of the fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitState {
    /// Vertex positions (normalised scene space), nested level numbering.
    pub positions: Vec<DVec3>,
    /// Per-vertex albedo (all equal for [`AlbedoModel::Constant`]).
    pub albedo: Vec<[f64; 3]>,
    /// The light; its direction is kept of unit length.
    pub light: Light,
    /// The current camera of every view.
    pub cameras: Vec<Camera>,
}

impl FitState {
    /// The state on the next subdivision level: new vertices at their butterfly prediction
    /// (zero details), new albedos the mean of their parent edge's ends.
    pub fn subdivided(&self, level: &crate::mesh::subdivision::Level) -> FitState {
        let mut positions = self.positions.clone();
        let mut albedo = self.albedo.clone();
        for i in 0..level.len() {
            let x = level.predict(i, &positions);
            positions.push(x);
            let [a, b] = level.edges[i].map(|v| albedo[v as usize]);
            albedo.push([0, 1, 2].map(|c| 0.5 * (a[c] + b[c])));
        }
        FitState {
            positions,
            albedo,
            light: self.light,
            cameras: self.cameras.clone(),
        }
    }
}

/// The layout of the unknown vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unknowns {
    pub vertices: usize,
    pub albedo: AlbedoModel,
    /// Whether the light direction is estimated.
    pub light: bool,
    /// Views whose rotation is estimated (0: cameras fixed).
    pub cameras: usize,
    /// Views whose optical centre is estimated (0: centres fixed).
    pub centres: usize,
}

impl Unknowns {
    fn albedo_start(&self) -> usize {
        3 * self.vertices
    }

    fn albedo_count(&self) -> usize {
        match self.albedo {
            AlbedoModel::Constant => 3,
            AlbedoModel::Vertex => 3 * self.vertices,
        }
    }

    fn light_start(&self) -> usize {
        self.albedo_start() + self.albedo_count()
    }

    fn cameras_start(&self) -> usize {
        self.light_start() + if self.light { 3 } else { 0 }
    }

    fn centres_start(&self) -> usize {
        self.cameras_start() + 3 * self.cameras
    }

    pub fn count(&self) -> usize {
        self.centres_start() + 3 * self.centres
    }

    /// The unknown of view `view`'s rotation increment component `k`, when cameras are estimated.
    pub fn rotation(&self, view: usize, k: usize) -> Option<u32> {
        (view < self.cameras).then(|| (self.cameras_start() + 3 * view + k) as u32)
    }

    /// The unknown of view `view`'s centre shift component `k`, when centres are estimated.
    pub fn centre(&self, view: usize, k: usize) -> Option<u32> {
        (view < self.centres).then(|| (self.centres_start() + 3 * view + k) as u32)
    }

    /// Whether any part of view `view`'s pose is estimated (its render then needs the pose
    /// derivatives).
    pub fn pose(&self, view: usize) -> bool {
        self.rotation(view, 0).is_some() || self.centre(view, 0).is_some()
    }

    /// Vertex `v`'s coordinate `axis`.
    pub fn position(&self, v: usize, axis: usize) -> u32 {
        (3 * v + axis) as u32
    }

    /// The unknown of vertex `v`'s albedo channel `c`.
    pub fn albedo(&self, v: usize, c: usize) -> u32 {
        let k = match self.albedo {
            AlbedoModel::Constant => c,
            AlbedoModel::Vertex => 3 * v + c,
        };
        (self.albedo_start() + k) as u32
    }

    /// The unknown of light-direction component `k`, when it is estimated.
    pub fn light_direction(&self, k: usize) -> Option<u32> {
        self.light.then(|| (self.light_start() + k) as u32)
    }

    /// For every parameter of the renderer's derivative `layout` of view `view`, the unknown it
    /// moves (`None`: held fixed — ambient and direct intensity, which only scale the albedo, and
    /// the pose parts not estimated).
    pub fn raster_columns(&self, layout: &ParamLayout, view: usize) -> Vec<Option<u32>> {
        assert_eq!(layout.vertices, self.vertices, "layout of another mesh");
        let mut map = vec![None; layout.count()];
        for v in 0..self.vertices {
            for k in 0..3 {
                map[layout.position(v, k) as usize] = Some(self.position(v, k));
                map[layout.albedo(v, k) as usize] = Some(self.albedo(v, k));
            }
        }
        for k in 0..3 {
            map[layout.light_direction(k) as usize] = self.light_direction(k);
            if let Some(column) = layout.rotation(k) {
                map[column as usize] = self.rotation(view, k);
            }
            if let Some(column) = layout.centre(k) {
                map[column as usize] = self.centre(view, k);
            }
        }
        map
    }

    /// The state moved by δ (the light direction renormalised).
    pub fn apply(&self, state: &FitState, delta: &[f64]) -> FitState {
        assert_eq!(delta.len(), self.count(), "step length");
        let positions = (0..self.vertices)
            .map(|v| {
                let d = DVec3::from_array([0, 1, 2].map(|k| delta[self.position(v, k) as usize]));
                state.positions[v] + d
            })
            .collect();
        let albedo = (0..self.vertices)
            .map(|v| [0, 1, 2].map(|c| state.albedo[v][c] + delta[self.albedo(v, c) as usize]))
            .collect();
        let mut light = state.light;
        if self.light {
            let d = DVec3::from_array([0, 1, 2].map(|k| delta[self.light_start() + k]));
            let direction = light.direction.normalize() + d;
            light.direction = direction.try_normalize().unwrap_or(light.direction);
        }
        let cameras = state
            .cameras
            .iter()
            .enumerate()
            .map(|(view, camera)| {
                if !self.pose(view) {
                    return *camera;
                }
                let part = |start: Option<u32>| {
                    start.map_or(DVec3::ZERO, |s| {
                        let s = s as usize;
                        DVec3::new(delta[s], delta[s + 1], delta[s + 2])
                    })
                };
                Camera {
                    pose: camera
                        .pose
                        .perturbed(part(self.rotation(view, 0)), part(self.centre(view, 0))),
                    ..*camera
                }
            })
            .collect();
        FitState {
            positions,
            albedo,
            light,
            cameras,
        }
    }
}

/// The semi-regular connectivity of each level 0..=levels of one root (each a prefix of the
/// next: the numbering is nested).
pub fn level_meshes(
    root_vertices: usize,
    root_faces: &[[u32; 3]],
    levels: usize,
) -> Vec<SemiRegularMesh> {
    (0..=levels)
        .map(|j| SemiRegularMesh::new(root_vertices, root_faces, j))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_albedo_maps_every_vertex_to_three_unknowns() {
        let u = Unknowns {
            vertices: 4,
            albedo: AlbedoModel::Constant,
            light: true,
            cameras: 0,
            centres: 0,
        };
        assert_eq!(u.count(), 12 + 3 + 3);
        let layout = ParamLayout {
            vertices: 4,
            pose: false,
        };
        let map = u.raster_columns(&layout, 0);
        assert_eq!(map[layout.albedo(3, 1) as usize], Some(13));
        assert_eq!(map[layout.albedo(0, 1) as usize], Some(13));
        assert_eq!(map[layout.light_direction(2) as usize], Some(17));
        assert_eq!(map[layout.ambient() as usize], None);
        assert_eq!(map[layout.position(2, 1) as usize], Some(7));
    }

    #[test]
    fn a_step_moves_positions_albedo_and_renormalises_the_light() {
        let u = Unknowns {
            vertices: 1,
            albedo: AlbedoModel::Vertex,
            light: true,
            cameras: 0,
            centres: 0,
        };
        let state = FitState {
            positions: vec![DVec3::ONE],
            albedo: vec![[0.5; 3]],
            light: Light {
                direction: DVec3::Z * 2.0,
                ambient: 0.3,
                direct: 0.7,
            },
            cameras: Vec::new(),
        };
        let next = u.apply(&state, &[1.0, 0.0, 0.0, 0.1, 0.2, 0.3, 1.0, 0.0, 0.0]);
        assert_eq!(next.positions[0], DVec3::new(2.0, 1.0, 1.0));
        assert_eq!(next.albedo[0], [0.6, 0.7, 0.8]);
        let d = next.light.direction;
        assert!((d.length() - 1.0).abs() < 1e-15);
        assert!((d - DVec3::new(1.0, 0.0, 1.0).normalize()).length() < 1e-15);
    }
}
