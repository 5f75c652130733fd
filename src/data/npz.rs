//! IDR / NeuS camera files: `np.savez` archives with per-view `world_mat_i` (P = K[R|t] as a
//! 4×4 with last row (0,0,0,1), world → pixel) and `scale_mat_i` (normalised unit-sphere
//! space → world), read and written in float64.

use std::fs::File;
use std::path::Path;

use glam::DMat4;
use ndarray::Array2;
use ndarray_npy::{NpzReader, NpzWriter, ReadNpzError};

use crate::error::{Error, Result};

/// The per-view matrices of a camera file.
#[derive(Clone, Debug)]
pub struct CameraMatrices {
    pub world_mats: Vec<DMat4>,
    /// `None` where the file has no `scale_mat_i` (then the world is taken as normalised).
    pub scale_mats: Vec<Option<DMat4>>,
    /// How many `world_mat_i` the file holds beyond the views asked for.
    pub extra_views: usize,
}

fn open(path: &Path) -> Result<NpzReader<File>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    NpzReader::new(file).map_err(|e| Error::data(path, format!("not a readable .npz archive: {e}")))
}

/// Reads one matrix by key as f64 (f32 arrays are widened); 3×4 matrices get the row (0,0,0,1).
/// `None` when the archive has no such key.
fn read_matrix(
    npz: &mut NpzReader<File>,
    names: &[String],
    path: &Path,
    key: &str,
) -> Result<Option<DMat4>> {
    if !names
        .iter()
        .any(|n| n == key || n.strip_suffix(".npy") == Some(key))
    {
        return Ok(None);
    }
    let array: Array2<f64> = match npz.by_name::<ndarray::OwnedRepr<f64>, ndarray::Ix2>(key) {
        Ok(a) => a,
        Err(ReadNpzError::Zip(e)) => {
            return Err(Error::data(path, format!("cannot read `{key}`: {e}")))
        }
        Err(ReadNpzError::Npy(_)) => npz
            .by_name::<ndarray::OwnedRepr<f32>, ndarray::Ix2>(key)
            .map_err(|e| Error::data(path, format!("`{key}` is not a 2-D float array: {e}")))?
            .mapv(f64::from),
    };
    let shape = array.shape();
    if shape[1] != 4 || !(shape[0] == 3 || shape[0] == 4) {
        return Err(Error::data(
            path,
            format!("`{key}` has shape {shape:?}, expected 4x4 (or 3x4)"),
        ));
    }
    let mut rows = [[0.0, 0.0, 0.0, 1.0]; 4];
    for (r, row) in rows.iter_mut().enumerate().take(shape[0]) {
        for (c, v) in row.iter_mut().enumerate() {
            *v = array[[r, c]];
        }
    }
    Ok(Some(DMat4::from_cols_array_2d(&rows).transpose()))
}

/// Reads `world_mat_0 .. world_mat_{n−1}` (required) and the matching `scale_mat_i` (optional).
pub fn read_camera_matrices(path: &Path, n_views: usize) -> Result<CameraMatrices> {
    if !path.is_file() {
        return Err(Error::data(path, "camera file not found"));
    }
    let mut npz = open(path)?;
    let names = npz
        .names()
        .map_err(|e| Error::data(path, format!("cannot list the archive: {e}")))?;
    let count = names
        .iter()
        .filter(|n| n.starts_with("world_mat_") && !n.starts_with("world_mat_inv"))
        .count();
    let mut world_mats = Vec::with_capacity(n_views);
    let mut scale_mats = Vec::with_capacity(n_views);
    for i in 0..n_views {
        let key = format!("world_mat_{i}");
        let world = read_matrix(&mut npz, &names, path, &key)?.ok_or_else(|| {
            Error::data(
                path,
                format!("view {i} has no `{key}` (the file has {count} world matrices for {n_views} images)"),
            )
        })?;
        world_mats.push(world);
        scale_mats.push(read_matrix(
            &mut npz,
            &names,
            path,
            &format!("scale_mat_{i}"),
        )?);
    }
    Ok(CameraMatrices {
        world_mats,
        scale_mats,
        extra_views: count.saturating_sub(n_views),
    })
}

/// Writes `world_mat_i`, `scale_mat_i` and their inverses (`world_mat_inv_i`,
/// `scale_mat_inv_i`, as IDR's files have) as float64 4×4 arrays.
pub fn write_camera_matrices(
    path: &Path,
    world_mats: &[DMat4],
    scale_mats: &[DMat4],
) -> Result<()> {
    let file = File::create(path).map_err(|e| Error::io(path, e))?;
    let mut npz = NpzWriter::new(file);
    let to_array = |m: &DMat4| {
        let rows = m.transpose().to_cols_array_2d();
        Array2::from_shape_fn((4, 4), |(r, c)| rows[r][c])
    };
    let write_err = |e: ndarray_npy::WriteNpzError| Error::data(path, format!("cannot write: {e}"));
    for (i, (w, s)) in world_mats.iter().zip(scale_mats).enumerate() {
        npz.add_array(format!("world_mat_{i}"), &to_array(w))
            .map_err(write_err)?;
        npz.add_array(format!("world_mat_inv_{i}"), &to_array(&w.inverse()))
            .map_err(write_err)?;
        npz.add_array(format!("scale_mat_{i}"), &to_array(s))
            .map_err(write_err)?;
        npz.add_array(format!("scale_mat_inv_{i}"), &to_array(&s.inverse()))
            .map_err(write_err)?;
    }
    npz.finish().map_err(write_err)?;
    Ok(())
}
