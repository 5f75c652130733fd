//! Wavefront OBJ reading and writing. Read: `v` (with optional `r g b` in [0, 1]), `vt`, `vn`,
//! `f` with `v`, `v/vt`, `v//vn`, `v/vt/vn` corners and negative (relative) indices; polygons
//! are fan-triangulated; a vertex's normal is the `vn` of its first corner that names one, kept
//! when every vertex has one.
//!
//! Written ([`write_obj`]): `mtllib NAME.mtl`, `v x y z [r g b]` (vertex colours as the common
//! `v` extension that MeshLab, Blender and trimesh read), `vn` when the mesh has normals,
//! `usemtl` and `f a//a b//b c//c` (or `f a b c`); NAME.mtl beside it holds one material whose
//! diffuse colour `Kd` is the mean vertex colour (0.8 grey without colours).
//!
//! A vertex of the result is a distinct (position, texture coordinate) pair, as renderers and
//! trimesh build it, so a textured mesh comes out split along its UV seams (Spot: 3225 vertices).
//! `merge_seams` keys vertices by position instead and then merges bit-identical positions,
//! which closes such meshes (Spot: 2930 vertices, watertight).

use std::collections::HashMap;
use std::fmt::Write as _;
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
    let mut file_normals: Vec<DVec3> = Vec::new();
    let mut normal_of: Vec<Option<DVec3>> = Vec::new();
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
            Some("vn") => {
                let values: Vec<f64> = words
                    .map(|w| w.parse())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| bad("bad number"))?;
                if values.len() != 3 {
                    return Err(bad("normal needs 3 coordinates"));
                }
                file_normals.push(DVec3::new(values[0], values[1], values[2]));
            }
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
                    let vn = match parts.next() {
                        Some("") | None => None,
                        Some(t) => Some(
                            resolve(t, file_normals.len())
                                .ok_or_else(|| bad("face refers to a missing normal"))?,
                        ),
                    };
                    let key = (v, if merge_seams { None } else { vt });
                    let next = corner_vertex.len() as u32;
                    let index = *corner_vertex.entry(key).or_insert_with(|| {
                        mesh.positions.push(positions[v]);
                        source_vertex.push(v);
                        normal_of.push(None);
                        next
                    });
                    let normal = &mut normal_of[index as usize];
                    *normal = normal.or(vn.map(|n| file_normals[n]));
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
    if !mesh.faces.is_empty() {
        mesh.normals = normal_of.into_iter().collect();
    }
    Ok(if merge_seams {
        merge_coincident_vertices(&mesh, 0.0)
    } else {
        mesh
    })
}

/// The material name of [`write_obj`]'s files.
const MATERIAL: &str = "idr_surface";

/// Writes `mesh` as `path` (OBJ) and its material as `path` with extension `.mtl` (see the
/// module doc). Numbers are written in Rust's shortest round-trip form: positions read back
/// exactly, colours c/255 to the same byte.
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<()> {
    mesh.validate()
        .map_err(|msg| Error::data(path, format!("refusing to write an invalid mesh: {msg}")))?;
    let mtl_path = path.with_extension("mtl");
    let mtl_name = mtl_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| Error::data(path, "not a file name"))?;
    let kd = match &mesh.colors {
        Some(colors) if !colors.is_empty() => {
            let mut sum = [0.0f64; 3];
            for c in colors {
                for k in 0..3 {
                    sum[k] += c[k] as f64 / 255.0;
                }
            }
            sum.map(|s| s / colors.len() as f64)
        }
        _ => [0.8; 3],
    };
    let mtl = format!(
        "# written by idr\nnewmtl {MATERIAL}\nKa 0 0 0\nKd {:.6} {:.6} {:.6}\nKs 0 0 0\nd 1\nillum 1\n",
        kd[0], kd[1], kd[2]
    );
    std::fs::write(&mtl_path, mtl).map_err(|e| Error::io(&mtl_path, e))?;

    let mut text = format!(
        "# written by idr: {} vertices, {} faces\nmtllib {mtl_name}\no surface\n",
        mesh.positions.len(),
        mesh.faces.len()
    );
    for (i, p) in mesh.positions.iter().enumerate() {
        let _ = write!(text, "v {} {} {}", p.x, p.y, p.z);
        if let Some(c) = &mesh.colors {
            let [r, g, b] = c[i].map(|v| v as f64 / 255.0);
            let _ = write!(text, " {r} {g} {b}");
        }
        text.push('\n');
    }
    if let Some(normals) = &mesh.normals {
        for n in normals {
            let _ = writeln!(text, "vn {} {} {}", n.x, n.y, n.z);
        }
    }
    let _ = writeln!(text, "usemtl {MATERIAL}");
    for face in &mesh.faces {
        let [a, b, c] = face.map(|i| i + 1);
        let _ = if mesh.normals.is_some() {
            writeln!(text, "f {a}//{a} {b}//{b} {c}//{c}")
        } else {
            writeln!(text, "f {a} {b} {c}")
        };
    }
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
