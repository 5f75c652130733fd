//! Sparse Jacobians in compressed rows: the linearised residuals r(x + δ) ≈ r + J δ of a
//! least-squares fit, with the matrix-free products J·v and Jᵀ·r and the diagonal of JᵀJ that
//! Gauss-Newton with conjugate gradient needs. Rows come from the renderer's sparse derivatives
//! (one row per pixel channel) and from the linearised prior (one row per detail component).

use rayon::prelude::*;

/// A rows × cols matrix in compressed sparse rows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SparseRows {
    cols: usize,
    offsets: Vec<usize>,
    indices: Vec<u32>,
    values: Vec<f64>,
}

impl SparseRows {
    /// An empty matrix of `cols` columns.
    pub fn new(cols: usize) -> Self {
        SparseRows {
            cols,
            offsets: vec![0],
            indices: Vec::new(),
            values: Vec::new(),
        }
    }

    pub fn rows(&self) -> usize {
        self.offsets.len() - 1
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Stored entries.
    pub fn nonzeros(&self) -> usize {
        self.values.len()
    }

    /// Appends a row from (column, value) entries in any order; entries of the same column are
    /// summed, zeros dropped. Panics on a column out of range (a programming error).
    pub fn push_row(&mut self, entries: impl IntoIterator<Item = (u32, f64)>) {
        let start = self.indices.len();
        let mut row: Vec<(u32, f64)> = entries.into_iter().collect();
        row.sort_unstable_by_key(|e| e.0);
        for (c, v) in row {
            assert!((c as usize) < self.cols, "column {c} of {}", self.cols);
            if self.indices.len() > start && *self.indices.last().expect("entry") == c {
                *self.values.last_mut().expect("entry") += v;
            } else {
                self.indices.push(c);
                self.values.push(v);
            }
        }
        // Drop entries that cancelled or were zero.
        let mut k = start;
        for i in start..self.indices.len() {
            if self.values[i] != 0.0 {
                self.indices[k] = self.indices[i];
                self.values[k] = self.values[i];
                k += 1;
            }
        }
        self.indices.truncate(k);
        self.values.truncate(k);
        self.offsets.push(k);
    }

    /// Appends the rows of `other` (same column count).
    pub fn append(&mut self, other: &SparseRows) {
        assert_eq!(self.cols, other.cols, "column counts differ");
        let base = self.indices.len();
        self.indices.extend_from_slice(&other.indices);
        self.values.extend_from_slice(&other.values);
        self.offsets
            .extend(other.offsets[1..].iter().map(|&o| o + base));
    }

    /// Row `i` as (columns, values).
    pub fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let range = self.offsets[i]..self.offsets[i + 1];
        (&self.indices[range.clone()], &self.values[range])
    }

    /// J·v.
    pub fn mul(&self, v: &[f64]) -> Vec<f64> {
        assert_eq!(v.len(), self.cols, "J·v: vector length");
        (0..self.rows())
            .into_par_iter()
            .map(|i| {
                let (c, x) = self.row(i);
                c.iter().zip(x).map(|(&c, &x)| x * v[c as usize]).sum()
            })
            .collect()
    }

    /// Jᵀ·r, accumulated per chunk of rows and summed (parallel, deterministic order).
    pub fn mul_transpose(&self, r: &[f64]) -> Vec<f64> {
        assert_eq!(r.len(), self.rows(), "Jᵀ·r: vector length");
        const CHUNK: usize = 4096;
        let partial: Vec<Vec<f64>> = (0..self.rows().div_ceil(CHUNK))
            .into_par_iter()
            .map(|chunk| {
                let mut out = vec![0.0; self.cols];
                let first = chunk * CHUNK;
                for (i, &ri) in r.iter().enumerate().skip(first).take(CHUNK) {
                    let (c, x) = self.row(i);
                    for (&c, &x) in c.iter().zip(x) {
                        out[c as usize] += x * ri;
                    }
                }
                out
            })
            .collect();
        let mut out = vec![0.0; self.cols];
        for p in partial {
            for (o, v) in out.iter_mut().zip(p) {
                *o += v;
            }
        }
        out
    }

    /// JᵀJ·v = Jᵀ(J v).
    pub fn normal_mul(&self, v: &[f64]) -> Vec<f64> {
        self.mul_transpose(&self.mul(v))
    }

    /// diag(JᵀJ): the squared norm of every column.
    pub fn column_squares(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.cols];
        for (&c, &x) in self.indices.iter().zip(&self.values) {
            out[c as usize] += x * x;
        }
        out
    }

    /// The dense matrix (tests and small checks only).
    pub fn to_dense(&self) -> Vec<Vec<f64>> {
        (0..self.rows())
            .map(|i| {
                let mut row = vec![0.0; self.cols];
                let (c, x) = self.row(i);
                for (&c, &x) in c.iter().zip(x) {
                    row[c as usize] = x;
                }
                row
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> SparseRows {
        let mut j = SparseRows::new(4);
        j.push_row([(2, 1.0), (0, 2.0), (2, 0.5)]);
        j.push_row([(1, -1.0), (1, 1.0)]);
        j.push_row([(3, 4.0), (0, -3.0)]);
        j
    }

    #[test]
    fn rows_merge_duplicates_and_drop_zeros() {
        let j = example();
        assert_eq!(j.rows(), 3);
        assert_eq!(j.row(0), (&[0u32, 2][..], &[2.0, 1.5][..]));
        assert_eq!(j.row(1).0.len(), 0, "1 − 1 cancels");
        assert_eq!(j.nonzeros(), 4);
    }

    #[test]
    fn products_match_the_dense_matrix() {
        let j = example();
        let d = j.to_dense();
        let v = [1.0, -2.0, 0.5, 3.0];
        let jv = j.mul(&v);
        for (i, row) in d.iter().enumerate() {
            let e: f64 = row.iter().zip(&v).map(|(a, b)| a * b).sum();
            assert!((jv[i] - e).abs() < 1e-12);
        }
        let r = [0.3, -1.0, 2.0];
        let jtr = j.mul_transpose(&r);
        for c in 0..4 {
            let e: f64 = (0..3).map(|i| d[i][c] * r[i]).sum();
            assert!((jtr[c] - e).abs() < 1e-12);
        }
        let squares = j.column_squares();
        assert_eq!(squares, vec![4.0 + 9.0, 0.0, 2.25, 16.0]);
        let mut both = example();
        both.append(&example());
        assert_eq!(both.rows(), 6);
        assert_eq!(both.row(5), j.row(2));
    }
}
