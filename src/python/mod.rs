//! The Python bindings: the only module that knows about pyo3 and numpy.
//!
//! It turns Python objects into validated Rust values (raising ValueError / TypeError that
//! name the argument), hands them to the plain-Rust core, and returns floats for scalar
//! input and new float64 arrays for array input, as numpy's ufuncs do.

use ndarray::{ArrayD, ArrayViewD, IxDyn, Zip};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::lqr::ParamError;

/// Above this many elements a kernel runs with the GIL released.
const DETACH_MIN_LEN: usize = 1 << 14;

pub(crate) fn value_error(e: ParamError) -> PyErr {
    PyValueError::new_err(e.message)
}

pub(crate) type FloatArray<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

pub(crate) fn check_finite(name: &str, a: &ArrayViewD<'_, f64>) -> PyResult<()> {
    if a.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be finite, but it contains NaN or inf"
        )))
    }
}

pub(crate) fn check_finite_scalar(name: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be a finite number, got {v}"
        )))
    }
}

/// numpy's broadcasting rule for two shapes.
fn broadcast_shape(a: &[usize], b: &[usize]) -> PyResult<Vec<usize>> {
    let n = a.len().max(b.len());
    let dim = |s: &[usize], i: usize| {
        if i + s.len() >= n {
            s[i + s.len() - n]
        } else {
            1
        }
    };
    (0..n)
        .map(|i| match (dim(a, i), dim(b, i)) {
            (p, q) if p == q || q == 1 => Ok(p),
            (1, q) => Ok(q),
            _ => Err(PyValueError::new_err(format!(
                "x and u cannot be broadcast together: shapes {a:?} and {b:?}"
            ))),
        })
        .collect()
}

/// Runs `f` elementwise over one float array, returning a float for 0-d input.
pub(crate) fn map1<'py>(
    py: Python<'py>,
    x: FloatArray<'py>,
    f: impl Fn(f64) -> f64 + Send + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let xv = x.as_array();
    check_finite("x", &xv)?;
    let run = || xv.mapv(&f);
    let out = if xv.len() >= DETACH_MIN_LEN {
        py.detach(run)
    } else {
        run()
    };
    into_py(py, out)
}

/// Runs `f` elementwise over two float arrays broadcast together.
pub(crate) fn map2<'py>(
    py: Python<'py>,
    x: &FloatArray<'py>,
    u: &FloatArray<'py>,
    f: impl Fn(f64, f64) -> f64 + Send + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let (xv, uv) = (x.as_array(), u.as_array());
    check_finite("x", &xv)?;
    check_finite("u", &uv)?;
    let shape = IxDyn(&broadcast_shape(xv.shape(), uv.shape())?);
    let xb = xv.broadcast(shape.clone()).expect("shape is a broadcast");
    let ub = uv.broadcast(shape).expect("shape is a broadcast");
    let run = || Zip::from(&xb).and(&ub).map_collect(|&a, &b| f(a, b));
    let out = if xb.len() >= DETACH_MIN_LEN {
        py.detach(run)
    } else {
        run()
    };
    into_py(py, out)
}

pub(crate) fn into_py<'py>(py: Python<'py>, a: ArrayD<f64>) -> PyResult<Bound<'py, PyAny>> {
    if a.ndim() == 0 {
        Ok(a.into_iter()
            .next()
            .expect("0-d has one element")
            .into_pyobject(py)?
            .into_any())
    } else {
        Ok(a.into_pyarray(py).into_any())
    }
}

mod env;
mod general_learners;
mod learners;
mod linear_quadratic;
mod lq_env;
mod lqr;
mod vector_env;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    lqr::register(m)?;
    linear_quadratic::register(m)?;
    lq_env::register(m)?;
    general_learners::register(m)?;
    env::register(m)?;
    learners::register(m)?;
    vector_env::register(m)?;
    Ok(())
}

/// A real-number argument, read with a TypeError that names it: pyo3 names an argument only
/// in an exception note, which Python 3.10 cannot attach.
pub(crate) fn real_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<f64> {
    ob.extract::<f64>().map_err(|_| {
        pyo3::exceptions::PyTypeError::new_err(format!(
            "{name} must be a real number, got {}",
            ob.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "?".into())
        ))
    })
}

/// An optional real-number argument (None allowed), read with a TypeError that names it.
pub(crate) fn opt_real_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    if ob.is_none() {
        Ok(None)
    } else {
        real_arg(name, ob).map(Some)
    }
}

/// An integer argument (any size; ranges are checked by the caller), read with a TypeError
/// that names it.
pub(crate) fn integer_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<i128> {
    ob.extract::<i128>().map_err(|_| {
        pyo3::exceptions::PyTypeError::new_err(format!(
            "{name} must be an integer, got {}",
            ob.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "?".into())
        ))
    })
}

/// One extractor function per argument name, for `#[pyo3(from_py_with = ...)]`.
macro_rules! named_args {
    ($($f:ident: $kind:ident($name:literal) -> $t:ty;)*) => {
        $(
            pub(crate) fn $f(ob: &Bound<'_, PyAny>) -> PyResult<$t> {
                $kind($name, ob)
            }
        )*
    };
}

/// Extractors for the scalar arguments of the public constructors and functions.
pub(crate) mod args {
    use super::{integer_arg, opt_real_arg, real_arg};
    use pyo3::prelude::*;

    named_args! {
        dt: real_arg("dt") -> f64;
        gamma: real_arg("gamma") -> f64;
        alpha: real_arg("alpha") -> f64;
        beta: real_arg("beta") -> f64;
        omega: real_arg("omega") -> f64;
        reward_noise_std: real_arg("reward_noise_std") -> f64;
        explore_prob: real_arg("explore_prob") -> f64;
        tol: opt_real_arg("tol") -> Option<f64>;
        n_systems: integer_arg("n_systems") -> i128;
        normalizations_per_step: integer_arg("normalizations_per_step") -> i128;
        seed: integer_arg("seed") -> i128;
        max_steps: integer_arg("max_steps") -> i128;
    }
}
