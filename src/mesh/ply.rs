//! PLY reading (ASCII, binary little- and big-endian; any scalar types; polygons are
//! fan-triangulated; unknown elements and properties skipped) and writing (ASCII or binary
//! little-endian, double positions, float normals, uchar colours).

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use super::TriMesh;
use crate::error::{Error, Result};

/// How a PLY body is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Clone, Debug)]
enum Property {
    Scalar {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// Reads values from a PLY body.
enum Body<'a> {
    Ascii(std::str::SplitAsciiWhitespace<'a>),
    Binary {
        bytes: &'a [u8],
        pos: usize,
        little: bool,
    },
}

impl Body<'_> {
    fn value(&mut self, ty: Scalar) -> Option<f64> {
        match self {
            Body::Ascii(tokens) => tokens.next()?.parse().ok(),
            Body::Binary { bytes, pos, little } => {
                let n = ty.size();
                let raw = bytes.get(*pos..*pos + n)?;
                *pos += n;
                let mut buf = [0u8; 8];
                buf[..n].copy_from_slice(raw);
                if !*little {
                    buf[..n].reverse();
                }
                Some(match ty {
                    Scalar::I8 => buf[0] as i8 as f64,
                    Scalar::U8 => buf[0] as f64,
                    Scalar::I16 => i16::from_le_bytes([buf[0], buf[1]]) as f64,
                    Scalar::U16 => u16::from_le_bytes([buf[0], buf[1]]) as f64,
                    Scalar::I32 => i32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as f64,
                    Scalar::U32 => u32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as f64,
                    Scalar::F32 => f32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as f64,
                    Scalar::F64 => f64::from_le_bytes(buf),
                })
            }
        }
    }
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<(PlyEncoding, Vec<Element>, usize)> {
    let err = |msg: String| Error::data(path, msg);
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| err("not a PLY file: no `end_header`".into()))?;
    let mut body_start = end + 10;
    while body_start < bytes.len() && bytes[body_start] != b'\n' {
        body_start += 1;
    }
    body_start += 1;
    let header =
        std::str::from_utf8(&bytes[..end]).map_err(|_| err("PLY header is not text".into()))?;
    let mut lines = header.lines().map(str::trim);
    if lines.next() != Some("ply") {
        return Err(err("not a PLY file: the first line is not `ply`".into()));
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for (n, line) in lines.enumerate() {
        let line_no = n + 2;
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _] => {
                encoding = Some(match *f {
                    "ascii" => PlyEncoding::Ascii,
                    "binary_little_endian" => PlyEncoding::BinaryLittleEndian,
                    "binary_big_endian" => PlyEncoding::BinaryBigEndian,
                    other => {
                        return Err(err(format!(
                            "header line {line_no}: unknown format `{other}`"
                        )))
                    }
                })
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().map_err(|_| {
                    err(format!(
                        "header line {line_no}: bad element count `{count}`"
                    ))
                })?,
                properties: Vec::new(),
            }),
            ["property", rest @ ..] => {
                let element = elements.last_mut().ok_or_else(|| {
                    err(format!(
                        "header line {line_no}: property before any element"
                    ))
                })?;
                let ty = |name: &str| {
                    Scalar::parse(name)
                        .ok_or_else(|| err(format!("header line {line_no}: unknown type `{name}`")))
                };
                let prop = match rest {
                    ["list", count, item, name] => Property::List {
                        name: name.to_string(),
                        count: ty(count)?,
                        item: ty(item)?,
                    },
                    [t, name] => Property::Scalar {
                        name: name.to_string(),
                        ty: ty(t)?,
                    },
                    _ => {
                        return Err(err(format!(
                            "header line {line_no}: malformed property `{line}`"
                        )))
                    }
                };
                element.properties.push(prop);
            }
            _ => return Err(err(format!("header line {line_no}: unexpected `{line}`"))),
        }
    }
    let encoding = encoding.ok_or_else(|| err("PLY header has no `format` line".into()))?;
    Ok((encoding, elements, body_start.min(bytes.len())))
}

/// Reads every row of `element`, calling `on_row(row, values, lists)` with, per property, its
/// scalar value (`values[k]`) or its list (`lists[k]`).
fn read_rows(
    path: &Path,
    body: &mut Body,
    element: &Element,
    mut on_row: impl FnMut(usize, &[f64], &[Vec<f64>]) -> Result<()>,
) -> Result<()> {
    let n = element.properties.len();
    if n == 0 {
        // Rows of nothing (a header's count is not believed for them: nothing bounds it).
        return Ok(());
    }
    let mut values = vec![0.0; n];
    let mut lists = vec![Vec::new(); n];
    for row in 0..element.count {
        let truncated = || {
            Error::data(
                path,
                format!(
                    "file ends early or holds a bad number in element `{}` (row {row} of {})",
                    element.name, element.count
                ),
            )
        };
        for (k, prop) in element.properties.iter().enumerate() {
            match prop {
                Property::Scalar { ty, .. } => values[k] = body.value(*ty).ok_or_else(truncated)?,
                Property::List { count, item, .. } => {
                    let len = body.value(*count).ok_or_else(truncated)?;
                    lists[k].clear();
                    for _ in 0..len as usize {
                        lists[k].push(body.value(*item).ok_or_else(truncated)?);
                    }
                }
            }
        }
        on_row(row, &values, &lists)?;
    }
    Ok(())
}

/// Reads a PLY mesh or point cloud: `x y z` required, `nx ny nz` and `red green blue` (uchar,
/// or float in [0, 1]) optional; faces from the list `vertex_indices` (or `vertex_index`),
/// polygons fan-triangulated.
pub fn read_ply(path: &Path) -> Result<TriMesh> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let (encoding, elements, start) = parse_header(path, &bytes)?;
    let body_bytes = &bytes[start..];
    let mut body = match encoding {
        PlyEncoding::Ascii => Body::Ascii(
            std::str::from_utf8(body_bytes)
                .map_err(|_| Error::data(path, "ASCII PLY body is not text"))?
                .split_ascii_whitespace(),
        ),
        _ => Body::Binary {
            bytes: body_bytes,
            pos: 0,
            little: encoding == PlyEncoding::BinaryLittleEndian,
        },
    };
    let mut mesh = TriMesh::default();
    let mut saw_vertices = false;
    for element in &elements {
        let find = |name: &str| element.properties.iter().position(|p| p.name() == name);
        match element.name.as_str() {
            "vertex" => {
                saw_vertices = true;
                let [Some(ix), Some(iy), Some(iz)] = ["x", "y", "z"].map(find) else {
                    return Err(Error::data(path, "element `vertex` lacks x, y or z"));
                };
                let normal: Option<[usize; 3]> = {
                    let n = ["nx", "ny", "nz"].map(find);
                    n.iter()
                        .all(Option::is_some)
                        .then(|| n.map(|i| i.expect("checked")))
                };
                let color: Option<[usize; 3]> = {
                    let c = [
                        ["red", "r", "diffuse_red"],
                        ["green", "g", "diffuse_green"],
                        ["blue", "b", "diffuse_blue"],
                    ]
                    .map(|names| names.iter().find_map(|n| find(n)));
                    c.iter()
                        .all(Option::is_some)
                        .then(|| c.map(|i| i.expect("checked")))
                };
                let color_scale = color.map(|c| {
                    c.map(|i| match element.properties[i] {
                        Property::Scalar { ty, .. } if ty.is_float() => 255.0,
                        _ => 1.0,
                    })
                });
                let mut normals = Vec::new();
                let mut colors = Vec::new();
                mesh.positions.reserve(element.count.min(body_bytes.len()));
                read_rows(path, &mut body, element, |_, v, _| {
                    mesh.positions.push(DVec3::new(v[ix], v[iy], v[iz]));
                    if let Some(n) = normal {
                        normals.push(DVec3::from_array(n.map(|i| v[i])));
                    }
                    if let (Some(c), Some(scale)) = (color, color_scale) {
                        colors.push(
                            [0, 1, 2].map(|k| (v[c[k]] * scale[k]).round().clamp(0.0, 255.0) as u8),
                        );
                    }
                    Ok(())
                })?;
                mesh.normals = normal.map(|_| normals);
                mesh.colors = color.map(|_| colors);
            }
            "face" => {
                let Some(list) = find("vertex_indices").or_else(|| find("vertex_index")) else {
                    return Err(Error::data(
                        path,
                        "element `face` has no `vertex_indices` list",
                    ));
                };
                mesh.faces.reserve(element.count.min(body_bytes.len()));
                read_rows(path, &mut body, element, |row, _, lists| {
                    let polygon = &lists[list];
                    if polygon.len() < 3 {
                        return Err(Error::data(
                            path,
                            format!("face {row} has {} vertices", polygon.len()),
                        ));
                    }
                    let index = |v: f64| if v >= 0.0 { v as u32 } else { u32::MAX };
                    for j in 1..polygon.len() - 1 {
                        mesh.faces.push([
                            index(polygon[0]),
                            index(polygon[j]),
                            index(polygon[j + 1]),
                        ]);
                    }
                    Ok(())
                })?;
            }
            _ => read_rows(path, &mut body, element, |_, _, _| Ok(()))?,
        }
    }
    if !saw_vertices {
        return Err(Error::data(path, "PLY file has no `vertex` element"));
    }
    mesh.validate().map_err(|msg| Error::data(path, msg))?;
    Ok(mesh)
}

/// Writes `mesh` as PLY; big-endian output is not offered (little-endian is what every tool
/// reads).
pub fn write_ply(path: &Path, mesh: &TriMesh, encoding: PlyEncoding) -> Result<()> {
    write_ply_with_scalars(path, mesh, encoding, &[])
}

/// [`write_ply`] with extra per-vertex `float` properties (name, one value per vertex) after
/// the position, normal and colour, e.g. a fit's posterior σ.
pub fn write_ply_with_scalars(
    path: &Path,
    mesh: &TriMesh,
    encoding: PlyEncoding,
    scalars: &[(&str, &[f64])],
) -> Result<()> {
    if let Some((name, _)) = scalars
        .iter()
        .find(|(_, v)| v.len() != mesh.positions.len())
    {
        return Err(Error::data(
            path,
            format!("vertex property `{name}` does not have one value per vertex"),
        ));
    }
    mesh.validate()
        .map_err(|msg| Error::data(path, format!("refusing to write an invalid mesh: {msg}")))?;
    let io = |e| Error::io(path, e);
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    let binary = match encoding {
        PlyEncoding::Ascii => false,
        PlyEncoding::BinaryLittleEndian => true,
        PlyEncoding::BinaryBigEndian => {
            return Err(Error::Invalid(
                "writing big-endian PLY is not supported".into(),
            ))
        }
    };
    let mut header = format!(
        "ply\nformat {} 1.0\ncomment written by idr\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\n",
        if binary { "binary_little_endian" } else { "ascii" },
        mesh.positions.len()
    );
    if mesh.normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if mesh.colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    for (name, _) in scalars {
        header.push_str(&format!("property float {name}\n"));
    }
    header.push_str(&format!(
        "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.faces.len()
    ));
    w.write_all(header.as_bytes()).map_err(io)?;
    for (i, p) in mesh.positions.iter().enumerate() {
        let normal = mesh.normals.as_ref().map(|n| n[i].as_vec3());
        let color = mesh.colors.as_ref().map(|c| c[i]);
        if binary {
            for v in p.to_array() {
                w.write_all(&v.to_le_bytes()).map_err(io)?;
            }
            if let Some(n) = normal {
                for v in n.to_array() {
                    w.write_all(&v.to_le_bytes()).map_err(io)?;
                }
            }
            if let Some(c) = color {
                w.write_all(&c).map_err(io)?;
            }
            for (_, values) in scalars {
                w.write_all(&(values[i] as f32).to_le_bytes()).map_err(io)?;
            }
        } else {
            write!(w, "{:?} {:?} {:?}", p.x, p.y, p.z).map_err(io)?;
            if let Some(n) = normal {
                write!(w, " {:?} {:?} {:?}", n.x, n.y, n.z).map_err(io)?;
            }
            if let Some(c) = color {
                write!(w, " {} {} {}", c[0], c[1], c[2]).map_err(io)?;
            }
            for (_, values) in scalars {
                write!(w, " {:?}", values[i] as f32).map_err(io)?;
            }
            writeln!(w).map_err(io)?;
        }
    }
    for f in &mesh.faces {
        if binary {
            w.write_all(&[3u8]).map_err(io)?;
            for i in f {
                w.write_all(&(*i as i32).to_le_bytes()).map_err(io)?;
            }
        } else {
            writeln!(w, "3 {} {} {}", f[0], f[1], f[2]).map_err(io)?;
        }
    }
    w.flush().map_err(io)
}
