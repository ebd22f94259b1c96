//! A minimal row-major `f64` matrix for exchanging feature tables between crates.
//!
//! Deliberately tiny: crates that do linear algebra convert to nalgebra at their
//! boundary (`MatRef::as_slice` is contiguous row-major, so that is a zero-copy view).

use serde::{Deserialize, Serialize};
use thiserror::Error;

#[derive(Debug, Error, PartialEq, Eq)]
#[error("matrix shape mismatch: {len} values cannot be {nrows} x {ncols}")]
pub struct ShapeError {
    pub len: usize,
    pub nrows: usize,
    pub ncols: usize,
}

/// Owned row-major matrix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Mat {
    nrows: usize,
    ncols: usize,
    data: Vec<f64>,
}

impl Mat {
    pub fn from_row_major(nrows: usize, ncols: usize, data: Vec<f64>) -> Result<Self, ShapeError> {
        if data.len() != nrows * ncols {
            return Err(ShapeError {
                len: data.len(),
                nrows,
                ncols,
            });
        }
        Ok(Self { nrows, ncols, data })
    }
    pub fn zeros(nrows: usize, ncols: usize) -> Self {
        Self {
            nrows,
            ncols,
            data: vec![0.0; nrows * ncols],
        }
    }
    /// Builds a matrix from columns of equal length.
    pub fn from_columns(cols: &[&[f64]]) -> Result<Self, ShapeError> {
        let ncols = cols.len();
        let nrows = cols.first().map_or(0, |c| c.len());
        if let Some(bad) = cols.iter().find(|c| c.len() != nrows) {
            return Err(ShapeError {
                len: bad.len(),
                nrows,
                ncols,
            });
        }
        let mut data = Vec::with_capacity(nrows * ncols);
        for i in 0..nrows {
            data.extend(cols.iter().map(|c| c[i]));
        }
        Ok(Self { nrows, ncols, data })
    }
    pub fn as_ref(&self) -> MatRef<'_> {
        MatRef {
            nrows: self.nrows,
            ncols: self.ncols,
            data: &self.data,
        }
    }
    pub fn nrows(&self) -> usize {
        self.nrows
    }
    pub fn ncols(&self) -> usize {
        self.ncols
    }
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.ncols..(i + 1) * self.ncols]
    }
    pub fn row_mut(&mut self, i: usize) -> &mut [f64] {
        &mut self.data[i * self.ncols..(i + 1) * self.ncols]
    }
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.ncols + j]
    }
    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        self.data[i * self.ncols + j] = v;
    }
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }
    pub fn into_vec(self) -> Vec<f64> {
        self.data
    }
    /// Copy of column `j`.
    pub fn column(&self, j: usize) -> Vec<f64> {
        self.as_ref().column(j)
    }
}

/// Borrowed row-major matrix view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatRef<'a> {
    nrows: usize,
    ncols: usize,
    data: &'a [f64],
}

impl<'a> MatRef<'a> {
    pub fn from_row_major(nrows: usize, ncols: usize, data: &'a [f64]) -> Result<Self, ShapeError> {
        if data.len() != nrows * ncols {
            return Err(ShapeError {
                len: data.len(),
                nrows,
                ncols,
            });
        }
        Ok(Self { nrows, ncols, data })
    }
    pub fn nrows(&self) -> usize {
        self.nrows
    }
    pub fn ncols(&self) -> usize {
        self.ncols
    }
    pub fn row(&self, i: usize) -> &'a [f64] {
        &self.data[i * self.ncols..(i + 1) * self.ncols]
    }
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.ncols + j]
    }
    pub fn as_slice(&self) -> &'a [f64] {
        self.data
    }
    pub fn column(&self, j: usize) -> Vec<f64> {
        (0..self.nrows).map(|i| self.get(i, j)).collect()
    }
    /// Copy of the rows listed in `idx`, in that order.
    pub fn select_rows(&self, idx: &[usize]) -> Mat {
        let mut data = Vec::with_capacity(idx.len() * self.ncols);
        for &i in idx {
            data.extend_from_slice(self.row(i));
        }
        Mat {
            nrows: idx.len(),
            ncols: self.ncols,
            data,
        }
    }
    pub fn to_owned(&self) -> Mat {
        Mat {
            nrows: self.nrows,
            ncols: self.ncols,
            data: self.data.to_vec(),
        }
    }
    /// Whether every entry is finite.
    pub fn all_finite(&self) -> bool {
        self.data.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_and_rows() {
        let m = Mat::from_columns(&[&[1.0, 2.0], &[3.0, 4.0], &[5.0, 6.0]]).unwrap();
        assert_eq!(m.nrows(), 2);
        assert_eq!(m.row(1), &[2.0, 4.0, 6.0]);
        assert_eq!(m.column(2), vec![5.0, 6.0]);
        let s = m.as_ref().select_rows(&[1, 1, 0]);
        assert_eq!(s.row(0), &[2.0, 4.0, 6.0]);
        assert_eq!(s.row(2), &[1.0, 3.0, 5.0]);
        assert!(Mat::from_row_major(2, 2, vec![0.0; 3]).is_err());
        assert!(Mat::from_columns(&[&[1.0], &[1.0, 2.0]]).is_err());
    }
}
