//! Plain data ↔ burn tensors: N × cols tensors from f32/f64 rows, points as rows, row
//! selection. Shared by training, camera refinement and rendering.

use burn::tensor::{Device, Element, Int, Tensor, TensorData};
use glam::DVec3;

/// An N × cols tensor from f32 or f64 values (stored in the device's float type).
pub fn tensor_from<E: Element>(values: Vec<E>, cols: usize, device: &Device) -> Tensor<2> {
    let n = values.len() / cols.max(1);
    Tensor::<2>::from_data(TensorData::new(values, [n, cols]), device)
}

/// Points as rows (f64: an f64 device keeps them exact; f32 devices round once).
pub fn point_values(points: &[DVec3]) -> Vec<f64> {
    points.iter().flat_map(|p| p.to_array()).collect()
}

/// Rows `rows` of `t`.
pub fn rows_of(t: &Tensor<2>, rows: &[usize], device: &Device) -> Tensor<2> {
    let index: Vec<i64> = rows.iter().map(|&i| i as i64).collect();
    let n = index.len();
    t.clone().select(
        0,
        Tensor::<1, Int>::from_data(TensorData::new(index, [n]), device),
    )
}
