//! Triangle meshes: the [`TriMesh`] type, PLY and OBJ I/O, measures (area, volume, bounding
//! sphere) and topology (connected components, vertex merging). Plain data in, plain data out,
//! in the manner of libigl.

pub mod butterfly;
pub mod bvh;
pub mod extract;
pub mod fractal;
pub mod marching_cubes;
pub mod measure;
pub mod mesh_spectrum;
pub mod obj;
pub mod ply;
pub mod prior;
pub mod prior_estimate;
pub mod remesh;
pub mod sampling;
pub mod shapes;
pub mod signed_distance;
pub mod spectrum;
pub mod spectrum_report;
pub mod subdivision;
pub mod topology;
pub mod wavelet;

use std::path::Path;

use glam::DVec3;

use crate::error::{Error, Result};

/// The mesh file formats, told by extension.
pub enum MeshFormat {
    Ply,
    Obj,
}

/// The format of `path` by its extension (`.ply`, `.obj`, any case), or an error naming it.
pub fn mesh_format(path: &Path) -> Result<MeshFormat> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("ply") => Ok(MeshFormat::Ply),
        Some("obj") => Ok(MeshFormat::Obj),
        _ => Err(Error::data(
            path,
            "unknown mesh format: expected a .ply or .obj file",
        )),
    }
}

/// Reads a `.ply` or `.obj` mesh (by extension); `merge_seams` applies to OBJ (see
/// [`obj::read_obj`]).
pub fn read_mesh(path: &Path, merge_seams: bool) -> Result<TriMesh> {
    match mesh_format(path)? {
        MeshFormat::Ply => ply::read_ply(path),
        MeshFormat::Obj => obj::read_obj(path, merge_seams),
    }
}

/// Writes a mesh by extension: `.ply` as binary little-endian PLY (double positions, float
/// normals, uchar colours), `.obj` as OBJ with its `.mtl` ([`obj::write_obj`]).
pub fn write_mesh(path: &Path, mesh: &TriMesh) -> Result<()> {
    match mesh_format(path)? {
        MeshFormat::Ply => ply::write_ply(path, mesh, ply::PlyEncoding::BinaryLittleEndian),
        MeshFormat::Obj => obj::write_obj(path, mesh),
    }
}

/// An indexed triangle mesh (or, with no faces, a point cloud). Faces are counter-clockwise
/// seen from outside for outward orientation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    pub positions: Vec<DVec3>,
    pub faces: Vec<[u32; 3]>,
    /// Per-vertex normals, when known.
    pub normals: Option<Vec<DVec3>>,
    /// Per-vertex 8-bit sRGB colours, when known.
    pub colors: Option<Vec<[u8; 3]>>,
}

impl TriMesh {
    /// The mesh with every position mapped by the affine `transform` (e.g. a scene's
    /// `scale_mat` or its inverse); normals and colours are kept as they are, which is right for
    /// the scale-and-shift similarities of `scale_mat`.
    pub fn transformed(&self, transform: &glam::DMat4) -> TriMesh {
        TriMesh {
            positions: self
                .positions
                .iter()
                .map(|&p| transform.transform_point3(p))
                .collect(),
            ..self.clone()
        }
    }

    /// A mesh without normals or colours.
    pub fn new(positions: Vec<DVec3>, faces: Vec<[u32; 3]>) -> Self {
        TriMesh {
            positions,
            faces,
            normals: None,
            colors: None,
        }
    }

    /// The corner positions of face `f`.
    pub fn triangle(&self, f: usize) -> [DVec3; 3] {
        self.faces[f].map(|i| self.positions[i as usize])
    }

    /// Checks that every face index addresses a vertex and that the per-vertex attributes have
    /// one entry per vertex; the message says what is wrong.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let n = self.positions.len();
        if let Some((f, face)) = self
            .faces
            .iter()
            .enumerate()
            .find(|(_, face)| face.iter().any(|&i| i as usize >= n))
        {
            return Err(format!(
                "face {f} {face:?} refers to a vertex beyond the {n} vertices"
            ));
        }
        if self.normals.as_ref().is_some_and(|v| v.len() != n) {
            return Err(format!("normal count differs from the {n} vertices"));
        }
        if self.colors.as_ref().is_some_and(|v| v.len() != n) {
            return Err(format!("colour count differs from the {n} vertices"));
        }
        Ok(())
    }

    /// The mesh with every face's orientation reversed (inward ↔ outward normals).
    pub fn flipped(&self) -> TriMesh {
        TriMesh {
            faces: self.faces.iter().map(|&[a, b, c]| [a, c, b]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|n| n.iter().map(|v| -*v).collect()),
            ..self.clone()
        }
    }
}
