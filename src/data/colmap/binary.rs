//! The binary form of a COLMAP model (little-endian, as COLMAP's `WriteBinaryLittleEndian`):
//! - cameras.bin: u64 count; per camera u32 id, i32 model_id, u64 width, u64 height,
//!   f64 params[model's count];
//! - images.bin: u64 count; per image u32 id, f64 qvec[4] (w, x, y, z), f64 tvec[3], u32
//!   camera_id, the name as NUL-terminated bytes, u64 points2D count, then (f64 x, f64 y, u64
//!   point3D_id) each (skipped here);
//! - points3D.bin: u64 count; per point u64 id, f64 xyz[3], u8 rgb[3], f64 error, u64 track
//!   length, then (u32 image_id, u32 point2D_idx) each (skipped here).

use std::path::{Path, PathBuf};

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

/// A cursor over a file's bytes whose errors name the file and the offset.
struct Reader<'a> {
    path: &'a Path,
    bytes: Vec<u8>,
    at: usize,
}

impl<'a> Reader<'a> {
    fn open(path: &'a Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Ok(Reader { path, bytes, at: 0 })
    }

    fn take<const N: usize>(&mut self, what: &str) -> Result<[u8; N]> {
        let end = self.at + N;
        let slice = self.bytes.get(self.at..end).ok_or_else(|| {
            Error::data(
                self.path,
                format!(
                    "truncated: {what} needs bytes {}..{end}, the file has {}",
                    self.at,
                    self.bytes.len()
                ),
            )
        })?;
        self.at = end;
        Ok(slice.try_into().expect("slice of length N"))
    }

    fn u32(&mut self, what: &str) -> Result<u32> {
        self.take(what).map(u32::from_le_bytes)
    }
    fn i32(&mut self, what: &str) -> Result<i32> {
        self.take(what).map(i32::from_le_bytes)
    }
    fn u64(&mut self, what: &str) -> Result<u64> {
        self.take(what).map(u64::from_le_bytes)
    }
    fn f64(&mut self, what: &str) -> Result<f64> {
        self.take(what).map(f64::from_le_bytes)
    }

    /// Skips `count` records of `size` bytes.
    fn skip(&mut self, count: u64, size: usize, what: &str) -> Result<()> {
        let len = usize::try_from(count)
            .ok()
            .and_then(|c| c.checked_mul(size))
            .filter(|&len| self.at + len <= self.bytes.len())
            .ok_or_else(|| {
                Error::data(
                    self.path,
                    format!(
                        "truncated: {count} {what} at byte {} do not fit in the file's {} bytes",
                        self.at,
                        self.bytes.len()
                    ),
                )
            })?;
        self.at += len;
        Ok(())
    }

    /// A record count, refused when even `min_size` bytes per record cannot fit.
    fn count(&mut self, what: &str, min_size: usize) -> Result<usize> {
        let n = self.u64(&format!("the number of {what}"))?;
        let left = (self.bytes.len() - self.at) as u64;
        if n.saturating_mul(min_size as u64) > left {
            return Err(Error::data(
                self.path,
                format!("truncated: {n} {what} cannot fit in the {left} bytes left"),
            ));
        }
        Ok(n as usize)
    }

    fn error(&self, msg: impl Into<String>) -> Error {
        Error::data(self.path, msg)
    }
}

fn read_cameras(path: &Path) -> Result<Vec<ColmapCamera>> {
    let mut r = Reader::open(path)?;
    let n = r.count("cameras", 24)?;
    (0..n)
        .map(|i| {
            let id = r.u32(&format!("camera {i}'s id"))?;
            let model_id = r.i32(&format!("camera {id}'s model"))?;
            let model =
                CameraModel::from_id(model_id).map_err(|m| r.error(format!("camera {id}: {m}")))?;
            let width = r.u64(&format!("camera {id}'s width"))?;
            let height = r.u64(&format!("camera {id}'s height"))?;
            ColmapCamera::with_params(id, model, [width, height], |_| {
                r.f64(&format!("camera {id}'s parameters"))
            })
        })
        .collect()
}

fn read_images(path: &Path) -> Result<Vec<ColmapImage>> {
    let mut r = Reader::open(path)?;
    let n = r.count("images", 73)?;
    (0..n)
        .map(|i| {
            let id = r.u32(&format!("image {i}'s id"))?;
            let what = format!("image {id}'s pose");
            let qvec = [r.f64(&what)?, r.f64(&what)?, r.f64(&what)?, r.f64(&what)?];
            let tvec = [r.f64(&what)?, r.f64(&what)?, r.f64(&what)?];
            let camera_id = r.u32(&format!("image {id}'s camera id"))?;
            let rest = &r.bytes[r.at..];
            let len = rest.iter().position(|&b| b == 0).ok_or_else(|| {
                r.error(format!(
                    "truncated: image {id}'s name has no terminating NUL"
                ))
            })?;
            let name = String::from_utf8_lossy(&rest[..len]).into_owned();
            r.at += len + 1;
            let points = r.u64(&format!("image {id}'s number of 2-D points"))?;
            r.skip(points, 24, &format!("2-D points of image {id}"))?;
            Ok(ColmapImage {
                id,
                qvec,
                tvec,
                camera_id,
                name,
            })
        })
        .collect()
}

fn read_points(path: &Path) -> Result<Vec<ColmapPoint>> {
    let mut r = Reader::open(path)?;
    let n = r.count("points", 51)?;
    (0..n)
        .map(|i| {
            let what = format!("point {i}");
            let id = r.u64(&what)?;
            let xyz = DVec3::new(r.f64(&what)?, r.f64(&what)?, r.f64(&what)?);
            let rgb = r.take::<3>(&what)?;
            let error = r.f64(&what)?;
            let track = r.u64(&what)?;
            r.skip(track, 8, &format!("track entries of point {id}"))?;
            Ok(ColmapPoint {
                id,
                xyz,
                rgb,
                error,
            })
        })
        .collect()
}

/// Writes the three files (cameras, images, points3D) with no 2-D points and empty tracks.
pub fn write(files: &[PathBuf; 3], model: &ColmapModel) -> Result<()> {
    let mut cameras = (model.cameras.len() as u64).to_le_bytes().to_vec();
    for c in &model.cameras {
        cameras.extend(c.id.to_le_bytes());
        cameras.extend(c.model.id().to_le_bytes());
        cameras.extend(c.width.to_le_bytes());
        cameras.extend(c.height.to_le_bytes());
        c.params
            .iter()
            .for_each(|p| cameras.extend(p.to_le_bytes()));
    }
    let mut images = (model.images.len() as u64).to_le_bytes().to_vec();
    for i in &model.images {
        images.extend(i.id.to_le_bytes());
        i.qvec
            .iter()
            .chain(&i.tvec)
            .for_each(|v| images.extend(v.to_le_bytes()));
        images.extend(i.camera_id.to_le_bytes());
        images.extend(i.name.as_bytes());
        images.push(0);
        images.extend(0u64.to_le_bytes());
    }
    let mut points = (model.points.len() as u64).to_le_bytes().to_vec();
    for p in &model.points {
        points.extend(p.id.to_le_bytes());
        p.xyz
            .to_array()
            .iter()
            .for_each(|v| points.extend(v.to_le_bytes()));
        points.extend(p.rgb);
        points.extend(p.error.to_le_bytes());
        points.extend(0u64.to_le_bytes());
    }
    for (path, bytes) in files.iter().zip([cameras, images, points]) {
        std::fs::write(path, bytes).map_err(|e| Error::io(path, e))?;
    }
    Ok(())
}
