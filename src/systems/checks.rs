//! The checks of a system's arguments: shapes, finiteness, symmetry, and the PBH tests of
//! stabilizability and detectability for the modes the discount does not make summable.

use nalgebra::{Complex, DMatrix};

use super::matrix::{eigenvalues, finite, min_singular_value, symmetric};
use crate::error::ParamError;

pub(super) fn err(name: &'static str, message: impl Into<String>) -> ParamError {
    ParamError::new(name, message)
}

/// A complex number for messages, its parts in shortest round-trip form (`1e300`, not the
/// 301 digits of `Display`).
fn complex_str(l: &Complex<f64>) -> String {
    let sign = if l.im.is_sign_negative() { '-' } else { '+' };
    format!("{:?}{sign}{:?}i", l.re, l.im.abs())
}

/// Checks a matrix argument: the given shape and finite entries.
pub(super) fn check_matrix(
    name: &'static str,
    m: &DMatrix<f64>,
    rows: usize,
    cols: usize,
    shape: &str,
) -> Result<(), ParamError> {
    if m.shape() != (rows, cols) {
        return Err(err(
            name,
            format!(
                "{name} must have shape {shape} = ({rows}, {cols}), got ({}, {})",
                m.nrows(),
                m.ncols()
            ),
        ));
    }
    if !finite(m) {
        return Err(err(
            name,
            format!("{name} must be finite, but it contains NaN or inf"),
        ));
    }
    Ok(())
}

/// Checks that a square matrix is symmetric to rounding and returns its symmetric part.
pub(super) fn check_symmetric(
    name: &'static str,
    m: &DMatrix<f64>,
) -> Result<DMatrix<f64>, ParamError> {
    let asym = (m - m.transpose()).amax();
    if asym > 1e-10 * m.amax() {
        return Err(err(
            name,
            format!("{name} must be symmetric, but {name} - {name}' has an entry of {asym:e}"),
        ));
    }
    Ok(symmetric(m))
}

/// The PBH tests for the modes the discount does not make summable (2 Re(lambda) >=
/// ln(1/gamma)): each must be reachable by the input and seen by the cost.
pub(super) fn check_modes(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q_tilde: &DMatrix<f64>,
    nn: &DMatrix<f64>,
    chol: &nalgebra::Cholesky<f64, nalgebra::Dyn>,
    rate: f64,
) -> Result<(), ParamError> {
    let n = a.nrows();
    let m = b.ncols();
    let complex = |m: &DMatrix<f64>| m.map(|v| Complex::new(v, 0.0));
    let boundary_tol = 1e-9 * (1.0 + a.amax());
    let rank_tol = |scale: f64| 1e-9 * (1.0 + scale);
    let undamped = |l: &Complex<f64>| 2.0 * l.re >= rate - boundary_tol;
    let failed = || err("A", "the eigenvalues of A could not be computed");

    let ev = eigenvalues(a).ok_or_else(failed)?;
    for l in ev.iter().filter(|l| undamped(l)) {
        let mut pbh = DMatrix::zeros(n, n + m);
        pbh.view_mut((0, 0), (n, n))
            .copy_from(&(complex(a) - DMatrix::identity(n, n) * *l));
        pbh.view_mut((0, n), (n, m)).copy_from(&complex(b));
        let sigma = min_singular_value(pbh).ok_or_else(failed)?;
        if sigma <= rank_tol(a.amax() + b.amax()) {
            return Err(err(
                "B",
                format!(
                    "the problem is not stabilizable: A has the eigenvalue {l} (Re >= \
                     ln(1/gamma)/2 = {h:?}, so discounting does not bound its cost) in a \
                     direction B cannot reach",
                    l = complex_str(l),
                    h = 0.5 * rate
                ),
            ));
        }
    }
    // Detectability of (Q~, A~), A~ = A - B R^-1 N': the closed loop the cost sees.
    let at = a - b * chol.solve(&nn.transpose());
    let ev = eigenvalues(&at).ok_or_else(failed)?;
    for l in ev.iter().filter(|l| undamped(l)) {
        let mut pbh = DMatrix::zeros(2 * n, n);
        pbh.view_mut((0, 0), (n, n))
            .copy_from(&(complex(&at) - DMatrix::identity(n, n) * *l));
        pbh.view_mut((n, 0), (n, n)).copy_from(&complex(q_tilde));
        let sigma = min_singular_value(pbh).ok_or_else(failed)?;
        if sigma <= rank_tol(at.amax() + q_tilde.amax()) {
            return Err(err(
                "Q",
                format!(
                    "the cost does not see a mode that discounting leaves unbounded (Q - N \
                     R^-1 N' vanishes on an eigenvector of A - B R^-1 N' with eigenvalue {l}, \
                     Re >= ln(1/gamma)/2 = {h:?}): the optimum would leave that mode alone \
                     instead of stabilizing it, and the Riccati equation has no stabilizing \
                     solution that is optimal; make Q positive on it",
                    l = complex_str(l),
                    h = 0.5 * rate
                ),
            ));
        }
    }
    Ok(())
}
