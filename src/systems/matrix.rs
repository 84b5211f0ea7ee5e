//! The small matrix helpers the solvers and checks share.

use nalgebra::{Complex, DMatrix, Schur};

pub(super) fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

pub(super) fn symmetric(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

pub(super) fn finite(m: &DMatrix<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// The eigenvalues of a real square matrix, from its real Schur form. QR iterations at a
/// tolerance of one ulp can fail to deflate a matrix with clustered eigenvalues (a multiple of
/// the identity plus a low-rank term: A = -I with one input, say); a slightly looser tolerance
/// then still gives the eigenvalues to rounding.
pub(super) fn eigenvalues(m: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    if m.nrows() == 0 {
        return Some(Vec::new());
    }
    [f64::EPSILON, 16.0 * f64::EPSILON, 1e-12]
        .iter()
        .find_map(|&eps| {
            Schur::try_new(m.clone(), eps, 10_000)
                .map(|s| s.complex_eigenvalues().iter().copied().collect())
        })
}

/// The smallest singular value of a complex matrix with at least as many columns as rows
/// (or rows as columns), the distance to rank deficiency in the PBH tests.
pub(super) fn min_singular_value(m: DMatrix<Complex<f64>>) -> Option<f64> {
    let svd = nalgebra::SVD::try_new(m, false, false, f64::EPSILON, 10_000)?;
    svd.singular_values.iter().copied().reduce(f64::min)
}

pub(super) fn min_symmetric_eigenvalue(m: &DMatrix<f64>) -> f64 {
    if m.nrows() == 0 {
        return f64::INFINITY;
    }
    m.clone()
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
}

pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

pub(super) fn quadratic_form(m: &[f64], y: &[f64]) -> f64 {
    let k = y.len();
    (0..k).map(|i| y[i] * dot(&m[i * k..(i + 1) * k], y)).sum()
}
