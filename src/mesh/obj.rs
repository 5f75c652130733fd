//! Wavefront OBJ reading: `v` (with optional `r g b` in [0, 1]), `vt`, `f` with `v`, `v/vt`,
//! `v//vn`, `v/vt/vn` corners and negative (relative) indices; polygons are fan-triangulated.
//!
//! A vertex of the result is a distinct (position, texture coordinate) pair, as renderers and
//! trimesh build it, so a textured mesh comes out split along its UV seams (Spot: 3225 vertices).
//! `merge_seams` keys vertices by position instead and then merges bit-identical positions,
//! which closes such meshes (Spot: 2930 vertices, watertight).

use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;

use super::topology::merge_coincident_vertices;
use super::TriMesh;
use crate::error::{Error, Result};

/// Resolves a 1-based (or negative, relative) OBJ index against `count` items.
fn resolve(token: &str, count: usize) -> Option<usize> {
    let i: i64 = token.parse().ok()?;
    let idx = if i > 0 { i - 1 } else { count as i64 + i };
    (0..count as i64).contains(&idx).then_some(idx as usize)
}

/// Reads an OBJ file as a triangle mesh (see the module doc for `merge_seams`).
pub fn read_obj(path: &Path, merge_seams: bool) -> Result<TriMesh> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut positions: Vec<DVec3> = Vec::new();
    let mut colors: Vec<[u8; 3]> = Vec::new();
    let mut texcoords = 0usize;
    let mut corner_vertex: HashMap<(usize, Option<usize>), u32> = HashMap::new();
    let mut mesh = TriMesh::default();
    let mut source_vertex = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line_no = n + 1;
        let bad =
            |what: &str| Error::data(path, format!("line {line_no}: {what}: `{}`", line.trim()));
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let values: Vec<f64> = words
                    .map(|w| w.parse())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| bad("bad number"))?;
                if values.len() < 3 {
                    return Err(bad("vertex needs 3 coordinates"));
                }
                positions.push(DVec3::new(values[0], values[1], values[2]));
                if values.len() >= 6 {
                    colors.push(
                        [3, 4, 5].map(|k| (values[k] * 255.0).round().clamp(0.0, 255.0) as u8),
                    );
                }
            }
            Some("vt") => texcoords += 1,
            Some("f") => {
                let mut polygon = Vec::new();
                for corner in words {
                    let mut parts = corner.split('/');
                    let v = parts
                        .next()
                        .and_then(|t| resolve(t, positions.len()))
                        .ok_or_else(|| bad("face refers to a missing vertex"))?;
                    let vt =
                        match parts.next() {
                            Some("") | None => None,
                            Some(t) => Some(resolve(t, texcoords).ok_or_else(|| {
                                bad("face refers to a missing texture coordinate")
                            })?),
                        };
                    let key = (v, if merge_seams { None } else { vt });
                    let next = corner_vertex.len() as u32;
                    let index = *corner_vertex.entry(key).or_insert_with(|| {
                        mesh.positions.push(positions[v]);
                        source_vertex.push(v);
                        next
                    });
                    polygon.push(index);
                }
                if polygon.len() < 3 {
                    return Err(bad("face with fewer than 3 corners"));
                }
                for j in 1..polygon.len() - 1 {
                    mesh.faces.push([polygon[0], polygon[j], polygon[j + 1]]);
                }
            }
            _ => {}
        }
    }
    if positions.is_empty() {
        return Err(Error::data(
            path,
            "no vertices (`v` lines) in this OBJ file",
        ));
    }
    if mesh.faces.is_empty() {
        // A point cloud: every vertex, in file order.
        mesh.positions = positions.clone();
        source_vertex = (0..positions.len()).collect();
    }
    if colors.len() == positions.len() {
        mesh.colors = Some(source_vertex.iter().map(|&v| colors[v]).collect());
    }
    Ok(if merge_seams {
        merge_coincident_vertices(&mesh, 0.0)
    } else {
        mesh
    })
}
