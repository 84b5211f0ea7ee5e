//! The Python bindings: the only module that knows about pyo3 and numpy.
//!
//! It turns Python objects into validated Rust values (raising ValueError / TypeError that
//! name the argument), hands them to the plain-Rust core, and returns floats for scalar
//! input and new float64 arrays for array input, as numpy's ufuncs do.

use ndarray::{ArrayD, ArrayViewD, IxDyn};
use numpy::IntoPyArray;
use pyo3::exceptions::{PyMemoryError, PyValueError};
use pyo3::prelude::*;

use crate::error::ParamError;

/// Above this many elements a kernel runs with the GIL released.
const DETACH_MIN_LEN: usize = 1 << 14;

/// A refused argument: `MemoryError` when its value is valid but asks for more memory than
/// can be allocated, `ValueError` otherwise.
pub(crate) fn value_error(e: ParamError) -> PyErr {
    if e.out_of_memory {
        PyMemoryError::new_err(e.message)
    } else {
        PyValueError::new_err(e.message)
    }
}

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

/// Runs `f`, turning a panic (a bug: inputs are validated before the core sees them) into
/// an ordinary RuntimeError, which `except Exception` catches, instead of pyo3's
/// PanicException, which derives from BaseException.
/// Runs `f` (a construction or a learning run, given a cancellation hook) without the GIL,
/// checking for Ctrl-C in the hook: a KeyboardInterrupt (or whatever a signal handler
/// raised) is raised as is, whatever `f` returned after it stopped; a refused argument as
/// `value_error` makes it.
pub(crate) fn interruptible<T: Send>(
    py: Python<'_>,
    f: impl FnOnce(crate::systems::Interrupt<'_>) -> Result<T, ParamError> + Send,
) -> PyResult<T> {
    let pending: std::sync::Mutex<Option<PyErr>> = std::sync::Mutex::new(None);
    let out = py.detach(|| {
        let check = || {
            Python::attach(|py| match py.check_signals() {
                Ok(()) => false,
                Err(e) => {
                    *pending.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                    true
                }
            })
        };
        no_panic(|| f(&check))
    });
    if let Some(e) = pending.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    out?.map_err(value_error)
}

pub(crate) fn no_panic<T>(f: impl FnOnce() -> T) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|payload| {
        let what = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        pyo3::exceptions::PyRuntimeError::new_err(format!(
            "internal error in advantage_updating (a bug, please report it): {what}"
        ))
    })
}

/// `__reduce__` for pyclasses that have `__getnewargs__` and `__getstate__` (the
/// environment cores): (the type, those arguments, that state), which every pickle
/// protocol can use (0 and 1 do not call `__getnewargs__` themselves).
macro_rules! pickle_by_newargs {
    ($($class:ty),+) => {
        $(
            #[pymethods]
            impl $class {
                #[allow(clippy::type_complexity)]
                fn __reduce__<'py>(
                    slf: &Bound<'py, Self>,
                ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
                    Ok((
                        slf.get_type().into_any(),
                        slf.call_method0("__getnewargs__")?,
                        slf.call_method0("__getstate__")?,
                    ))
                }
            }
        )+
    };
}
pub(crate) use pickle_by_newargs;

/// The error for calling `class` while another thread is inside one of its methods that
/// run without the GIL (a learner's `learn`, a large vector env step): see [`Guarded`].
pub(crate) fn busy(class: &str) -> PyErr {
    pyo3::exceptions::PyRuntimeError::new_err(format!(
        "this {class} is in use by another thread (a call that runs without the GIL, such \
         as learn() or a large step(), has not returned yet): use one object from one thread \
         at a time, or give each thread its own"
    ))
}

/// The core of a pyclass whose long methods run without the GIL (a learner's `learn`, a
/// large vector env step). The class is `frozen` and every method takes this lock with
/// `try_lock`, so a call from a second thread while one of those runs gets [`busy`] (never
/// a wait that could deadlock with the GIL, and never pyo3's bare "Already mutably
/// borrowed"), whichever method it calls.
pub(crate) struct Guarded<T> {
    core: std::sync::Mutex<T>,
    class: &'static str,
}

impl<T> Guarded<T> {
    pub(crate) fn new(class: &'static str, core: T) -> Self {
        Self {
            core: std::sync::Mutex::new(core),
            class,
        }
    }

    pub(crate) fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, T>> {
        use std::sync::TryLockError;
        match self.core.try_lock() {
            Ok(guard) => Ok(guard),
            // Kernels run under `no_panic`, which catches a panic before it unwinds through
            // the guard, so a poisoned lock holds a state the core left consistent.
            Err(TryLockError::Poisoned(p)) => Ok(p.into_inner()),
            Err(TryLockError::WouldBlock) => Err(busy(self.class)),
        }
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

/// Room for a float64 result of `shape`, or the MemoryError numpy raises for an array that
/// does not fit (a broadcast result can be far larger than its inputs).
fn output(shape: &[usize]) -> PyResult<Vec<f64>> {
    let len = shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .filter(|&n| n <= isize::MAX as usize / size_of::<f64>());
    let mut v = Vec::new();
    match len {
        Some(n) if v.try_reserve_exact(n).is_ok() => Ok(v),
        _ => Err(PyMemoryError::new_err(format!(
            "the result, a float64 array of shape {shape:?}, needs more memory than can be \
             allocated"
        ))),
    }
}

/// A result that overflowed float64 from finite input is refused rather than returned as
/// inf: `what` names the quantity, `at` describes the first input that overflows.
pub(crate) fn check_result(what: &str, out: &[f64], at: impl Fn(usize) -> String) -> PyResult<()> {
    match out.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(PyValueError::new_err(format!(
            "{what} overflows float64 at {}: the input is too large in magnitude",
            at(i)
        ))),
    }
}

/// Runs `f` elementwise over the real array `x` (named "x"), returning a float for 0-d
/// input; `what` names the result in errors.
pub(crate) fn map1<'py>(
    py: Python<'py>,
    what: &str,
    x: &Bound<'py, PyAny>,
    f: impl Fn(f64) -> f64 + Send + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let x = convert::real_array("x", x)?;
    let x = convert::readonly("x", &x)?;
    let xv = x.as_array();
    let mut out = output(xv.shape())?;
    check_finite("x", &xv)?;
    let xr = &xv;
    let run = move || {
        match xr.as_slice() {
            Some(s) => out.extend(s.iter().map(|&a| f(a))),
            None => out.extend(xr.iter().map(|&a| f(a))),
        }
        out
    };
    let out = if xv.len() >= DETACH_MIN_LEN {
        py.detach(|| no_panic(run))
    } else {
        no_panic(run)
    }?;
    check_result(what, &out, |i| {
        format!("x = {:?}", xv.iter().nth(i).unwrap_or(&0.0))
    })?;
    into_py(
        py,
        ArrayD::from_shape_vec(xv.raw_dim(), out).expect("one value per element"),
    )
}

/// Runs `f` elementwise over the real arrays `x` and `u` broadcast together; `what` names
/// the result in errors.
pub(crate) fn map2<'py>(
    py: Python<'py>,
    what: &str,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    f: impl Fn(f64, f64) -> f64 + Send + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let (x, u) = (convert::real_array("x", x)?, convert::real_array("u", u)?);
    let (x, u) = (convert::readonly("x", &x)?, convert::readonly("u", &u)?);
    let (xv, uv) = (x.as_array(), u.as_array());
    // The result's size first: a broadcast result can be far larger than its inputs.
    let broadcast = broadcast_shape(xv.shape(), uv.shape())?;
    let mut out = output(&broadcast)?;
    check_finite("x", &xv)?;
    check_finite("u", &uv)?;
    let shape = IxDyn(&broadcast);
    let xb = xv.broadcast(shape.clone()).expect("shape is a broadcast");
    let ub = uv.broadcast(shape.clone()).expect("shape is a broadcast");
    let (xr, ur) = (&xb, &ub);
    // Row-major order, the order of `out`; slices when neither side is broadcast.
    let run = move || {
        match (xr.as_slice(), ur.as_slice()) {
            (Some(a), Some(b)) => out.extend(a.iter().zip(b).map(|(&a, &b)| f(a, b))),
            _ => out.extend(xr.iter().zip(ur.iter()).map(|(&a, &b)| f(a, b))),
        }
        out
    };
    let out = if xb.len() >= DETACH_MIN_LEN {
        py.detach(|| no_panic(run))
    } else {
        no_panic(run)
    }?;
    check_result(what, &out, |i| {
        let (a, b) = (xb.iter().nth(i), ub.iter().nth(i));
        format!("x = {:?}, u = {:?}", a.unwrap_or(&0.0), b.unwrap_or(&0.0))
    })?;
    into_py(
        py,
        ArrayD::from_shape_vec(shape, out).expect("one value per element"),
    )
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

mod convert;
mod envs;
mod learners;
mod systems;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    systems::register(m)?;
    envs::register(m)?;
    learners::register(m)?;
    Ok(())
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
    use super::convert::{bool_arg, integer_arg, opt_real_arg, real_arg};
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
        mu: real_arg("mu") -> f64;
        trace: real_arg("trace") -> f64;
        k: real_arg("k") -> f64;
        explore: bool_arg("explore") -> bool;
    }

    /// `threads` of `learn`: None (every core when the work gains) or 1 to MAX_THREADS.
    pub(crate) fn threads(ob: &Bound<'_, PyAny>) -> PyResult<crate::learners::Threads> {
        let t = if ob.is_none() {
            None
        } else {
            Some(integer_arg("threads", ob)?)
        };
        crate::learners::Threads::from_arg(t).map_err(pyo3::exceptions::PyValueError::new_err)
    }
}
