//! The paper's 1-D half of the learner classes (`crate::learners::paper`): the arguments
//! of its learners, checked and converted, and its weights as matrices.

use numpy::PyArray3;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use super::common::{matrices, matrices_arg};
use crate::learners::Reading;
use crate::learners::checks::check_tol;
use crate::learners::linear_quadratic::weights_from_matrices;
use crate::python::{no_panic, value_error};

/// System-updates per chunk of `learn`: between chunks the GIL is re-acquired to check for
/// Ctrl-C, so a chunk should take well under a second (70 to 150 ms here). Each chunk
/// streams every system's generators and weights through the kernel's blocks once, which
/// with 100,000 systems costs about as much as 5 to 10 time steps (measured): at this size
/// a chunk runs 335 of them.
pub(super) const CHUNK_UPDATES: u64 = 1 << 25;

/// An integer argument in [min, max] (pyo3 raises TypeError naming it for non-integers).
pub(super) fn int_arg(name: &str, v: i128, min: u64, max: u64) -> PyResult<u64> {
    if (min as i128..=max as i128).contains(&v) {
        Ok(v as u64)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be an integer in [{min}, {max}], got {v}"
        )))
    }
}

/// A float64 copy of a real array argument of shape (n,), checked to be finite.
pub(super) fn array_arg(name: &str, v: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
    crate::python::convert::real_vector(name, v, n)
}

/// Actions must lie in the action bounds, where the approximators are evaluated.
pub(super) fn check_actions(name: &str, u: &[f64]) -> PyResult<()> {
    if u.iter().all(|u| (-1.0..=1.0).contains(u)) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be in the action bounds [-1, 1] (clip it as the environment does)"
        )))
    }
}

/// New weights for a setter: finite (`array_arg`) and within the learner's explicit
/// divergence bound, if it has one.
pub(super) fn weights_arg(
    name: &str,
    v: &Bound<'_, PyAny>,
    n: usize,
    bound: Option<f64>,
) -> PyResult<Vec<f64>> {
    let w = array_arg(name, v, n)?;
    match bound {
        Some(b) if !w.iter().all(|w| w.abs() <= b) => Err(PyValueError::new_err(format!(
            "{name} must be within divergence_bound: |w| <= {b:e}"
        ))),
        _ => Ok(w),
    }
}

/// The `maximizer` argument: "box" or "linear" (the paper's two readings of its maximum).
pub(super) fn maximizer_arg(ob: &Bound<'_, PyAny>) -> PyResult<Reading> {
    let name: String = ob.extract().map_err(|_| {
        PyTypeError::new_err(format!(
            "maximizer must be 'box' or 'linear', got an object of type {}",
            ob.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "?".into())
        ))
    })?;
    Reading::parse(&name).map_err(value_error)
}

/// `maximizer=None` (the default: "box" for the paper's system, "linear" for a
/// `LinearQuadratic` one) or a reading.
pub(super) fn opt_maximizer_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<Reading>> {
    if ob.is_none() {
        Ok(None)
    } else {
        maximizer_arg(ob).map(Some)
    }
}

pub(super) fn opt_dt_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    crate::python::convert::opt_real_arg("dt", ob)
}

pub(super) fn opt_gamma_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    crate::python::convert::opt_real_arg("gamma", ob)
}

pub(super) fn divergence_bound_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    crate::python::convert::opt_real_arg("divergence_bound", ob)
}

pub(super) fn tol_arg(tol: Option<f64>) -> PyResult<Option<f64>> {
    tol.map(check_tol).transpose().map_err(value_error)
}

/// The paper's time step and discount (notes section 5): the 1-D learners' defaults.
pub(super) const PAPER_DT: f64 = 0.03;
pub(super) const PAPER_GAMMA: f64 = 0.9;

/// The 1-D weights as matrices: V's (n_systems, 1, 1) from [w1], A's or Q's
/// (n_systems, 2, 2) from [w2, w3, w4] (w3 x u is the off-diagonal pair of z'Wz).
pub(super) fn paper_matrices<'py>(
    py: Python<'py>,
    w: &[&[f64]],
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let n = w[0].len();
    let items = (0..n * w.len()).map(|j| w[j % w.len()][j / w.len()]);
    let per_system =
        crate::memory::try_collect("n_systems", n, items).map_err(crate::python::value_error)?;
    let k = if w.len() == 1 { 1 } else { 2 };
    matrices(py, &per_system, k)
}

/// The 1-D weights of a matrices setter: symmetric matrices as `paper_matrices` gives them,
/// their weights finite and within the learner's divergence bound; `count` vectors
/// ([w1] or [w2, w3, w4]).
pub(super) fn paper_weights_of(
    name: &'static str,
    v: &Bound<'_, PyAny>,
    n: usize,
    count: usize,
    bound: Option<f64>,
) -> PyResult<Vec<Vec<f64>>> {
    let k = if count == 1 { 1 } else { 2 };
    let m = matrices_arg(name, v, n, k)?;
    let w = no_panic(|| weights_from_matrices(name, &m, n, k))?.map_err(value_error)?;
    if let Some(b) = bound.filter(|&b| !w.iter().all(|w| w.abs() <= b)) {
        return Err(PyValueError::new_err(format!(
            "{name} must be within divergence_bound: every weight |w| <= {b:e}"
        )));
    }
    Ok((0..count)
        .map(|j| w.iter().skip(j).step_by(count).copied().collect())
        .collect())
}

pub(super) fn bound_repr(b: Option<f64>) -> String {
    b.map_or_else(|| "None".into(), |b| b.to_string())
}

/// Where an n-dimensional learner keeps what w2..w4 are on the paper's system.
pub(super) const MATRICES: &str = "advantage_matrices (q_matrices for Q-learning)";
