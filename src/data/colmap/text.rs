//! The text form of a COLMAP model. Lines starting with `#` are comments.
//! - cameras.txt: `CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]`;
//! - images.txt: two lines per image, `IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME`, then its
//!   2-D points `X Y POINT3D_ID …` (possibly empty; skipped here);
//! - points3D.txt: `POINT3D_ID X Y Z R G B ERROR TRACK[]` (the track is skipped).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use glam::DVec3;

use super::{CameraModel, ColmapCamera, ColmapImage, ColmapModel, ColmapPoint};
use crate::error::{Error, Result};

/// Reads the three files (cameras, images, points3D).
pub fn read(files: &[PathBuf; 3]) -> Result<ColmapModel> {
    Ok(ColmapModel {
        cameras: read_cameras(&files[0])?,
        images: read_images(&files[1])?,
        points: read_points(&files[2])?,
    })
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}

/// The whitespace-separated fields of one line, parsed one at a time with errors that name the
/// file, the line and the field.
struct Fields<'a> {
    path: &'a Path,
    line: usize,
    parts: std::str::SplitWhitespace<'a>,
}

impl<'a> Fields<'a> {
    fn new(path: &'a Path, line: usize, text: &'a str) -> Self {
        Fields {
            path,
            line,
            parts: text.split_whitespace(),
        }
    }

    fn error(&self, msg: impl std::fmt::Display) -> Error {
        Error::data(self.path, format!("line {}: {msg}", self.line))
    }

    fn next<T: FromStr>(&mut self, what: &str) -> Result<T> {
        let field = self
            .parts
            .next()
            .ok_or_else(|| self.error(format!("missing {what}")))?;
        field
            .parse()
            .map_err(|_| self.error(format!("{what} `{field}` is not a valid number")))
    }

    fn word(&mut self, what: &str) -> Result<&'a str> {
        self.parts
            .next()
            .ok_or_else(|| self.error(format!("missing {what}")))
    }
}

/// The non-comment, non-empty lines with their 1-based numbers.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

fn read_cameras(path: &Path) -> Result<Vec<ColmapCamera>> {
    let text = read_text(path)?;
    data_lines(&text)
        .map(|(n, line)| {
            let mut f = Fields::new(path, n, line);
            let id = f.next("CAMERA_ID")?;
            let model = CameraModel::from_name(f.word("MODEL")?).map_err(|m| f.error(m))?;
            let size = [f.next("WIDTH")?, f.next("HEIGHT")?];
            ColmapCamera::with_params(id, model, size, |i| f.next(&format!("parameter {}", i + 1)))
        })
        .collect()
}

fn read_images(path: &Path) -> Result<Vec<ColmapImage>> {
    let text = read_text(path)?;
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.starts_with('#'));
    let mut images = Vec::new();
    while let Some((n, line)) = lines.next() {
        if line.is_empty() {
            continue;
        }
        let mut f = Fields::new(path, n, line);
        let id = f.next("IMAGE_ID")?;
        let qvec = [f.next("QW")?, f.next("QX")?, f.next("QY")?, f.next("QZ")?];
        let tvec = [f.next("TX")?, f.next("TY")?, f.next("TZ")?];
        let camera_id = f.next("CAMERA_ID")?;
        // The name is the rest of the line (it may hold spaces).
        let name = line
            .splitn(10, char::is_whitespace)
            .nth(9)
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .ok_or_else(|| f.error("missing NAME"))?;
        images.push(ColmapImage {
            id,
            qvec,
            tvec,
            camera_id,
            name: name.to_string(),
        });
        // The 2-D points line (may be empty or absent at the end of the file).
        lines.next();
    }
    Ok(images)
}

fn read_points(path: &Path) -> Result<Vec<ColmapPoint>> {
    let text = read_text(path)?;
    data_lines(&text)
        .map(|(n, line)| {
            let mut f = Fields::new(path, n, line);
            Ok(ColmapPoint {
                id: f.next("POINT3D_ID")?,
                xyz: DVec3::new(f.next("X")?, f.next("Y")?, f.next("Z")?),
                rgb: [f.next("R")?, f.next("G")?, f.next("B")?],
                error: f.next("ERROR")?,
            })
        })
        .collect()
}

/// Writes the three files (cameras, images, points3D), with empty 2-D point lines and tracks.
/// Numbers use Rust's shortest round-trip form, so they read back exactly.
pub fn write(files: &[PathBuf; 3], model: &ColmapModel) -> Result<()> {
    let mut cameras = String::from("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    for c in &model.cameras {
        let _ = write!(
            cameras,
            "{} {} {} {}",
            c.id,
            c.model.name(),
            c.width,
            c.height
        );
        for p in &c.params {
            let _ = write!(cameras, " {p:?}");
        }
        cameras.push('\n');
    }
    let mut images = String::from("# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
    for i in &model.images {
        let [qw, qx, qy, qz] = i.qvec;
        let [tx, ty, tz] = i.tvec;
        let _ = writeln!(
            images,
            "{} {qw:?} {qx:?} {qy:?} {qz:?} {tx:?} {ty:?} {tz:?} {} {}\n",
            i.id, i.camera_id, i.name
        );
    }
    let mut points = String::from("# 3D point list with one line of data per point:\n#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n");
    for p in &model.points {
        let [r, g, b] = p.rgb;
        let _ = writeln!(
            points,
            "{} {:?} {:?} {:?} {r} {g} {b} {:?}",
            p.id, p.xyz.x, p.xyz.y, p.xyz.z, p.error
        );
    }
    for (path, text) in files.iter().zip([cameras, images, points]) {
        std::fs::write(path, text).map_err(|e| Error::io(path, e))?;
    }
    Ok(())
}
