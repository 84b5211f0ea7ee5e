//! What both learner classes and both of their cores share, below them all: `learn`'s
//! chunked loop and its result, the saved state's Python form, and weight matrices as
//! arrays.

use numpy::{IntoPyArray, PyArray1, PyArray3};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyByteArray, PyBytes, PyString, PyTuple};

use crate::learners::linear_quadratic::{matrix_of, n_weights};
use crate::learners::{SavedState, Stop};
use crate::python::convert::{integer_arg, real_shaped};
use crate::python::value_error;

/// A new float64 array of one value per system.
pub(crate) fn array<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    v.into_pyarray(py)
}

/// A learner's value of every system (`what` names it), refused as `LQRSolution` refuses
/// when one overflows float64: the weights are finite, so a non-finite value comes from an
/// input too large in magnitude; `at(i)` describes system i's input.
pub(crate) fn values<'py>(
    py: Python<'py>,
    what: &str,
    v: Vec<f64>,
    at: impl Fn(usize) -> String,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    crate::python::check_result(what, &v, |i| format!("system {i}, {}", at(i)))?;
    Ok(array(py, v))
}

/// System i's row of `per` values of `v`, for [`values`]' errors: `name = [..]` (a number
/// when `per` is 1).
pub(crate) fn row_of(name: &str, v: &[f64], per: usize, i: usize) -> String {
    match &v[i * per..(i + 1) * per] {
        [a] => format!("{name} = {a:e}"),
        row => {
            let entries: Vec<String> = row.iter().map(|a| format!("{a:e}")).collect();
            format!("{name} = [{}]", entries.join(", "))
        }
    }
}

/// `__getstate__` of every learner: (weights, diverged, generators, steps, layout).
pub(crate) fn state_tuple<'py>(py: Python<'py>, s: &SavedState) -> PyResult<Bound<'py, PyTuple>> {
    // `new_with` reports a failed allocation as MemoryError (`new` would panic).
    let bytes = |b: &[u8]| {
        PyBytes::new_with(py, b.len(), |out| {
            out.copy_from_slice(b);
            Ok(())
        })
    };
    (
        bytes(&s.weights)?,
        bytes(&s.diverged)?,
        bytes(&s.streams)?,
        s.steps_taken,
        &s.layout,
    )
        .into_pyobject(py)
}

/// `__setstate__`'s error for a state that a learner of `class` refused.
pub(crate) fn restore_error(class: &str, e: String) -> PyErr {
    PyValueError::new_err(format!("{class}: {e}"))
}

/// What one call of `learn` did.
#[pyclass(
    name = "LearnResult",
    module = "advantage_updating._core",
    frozen,
    get_all,
    eq
)]
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PyLearnResult {
    /// Time steps run in this call (when the criterion was met, the step at which it was).
    steps: u64,
    /// Whether the criterion (mean |k_hat - k1| over all systems < tol) was met.
    learned: bool,
    /// Mean |k_hat - k1| over all systems at the end (+inf if one has diverged).
    policy_error: f64,
    /// Whether any system has diverged.
    diverged: bool,
    /// How many systems have diverged.
    n_diverged: usize,
}

#[pymethods]
impl PyLearnResult {
    #[new]
    fn new(
        steps: u64,
        learned: bool,
        policy_error: f64,
        diverged: bool,
        n_diverged: usize,
    ) -> Self {
        Self {
            steps,
            learned,
            policy_error,
            diverged,
            n_diverged,
        }
    }

    fn __getnewargs__(&self) -> (u64, bool, f64, bool, usize) {
        (
            self.steps,
            self.learned,
            self.policy_error,
            self.diverged,
            self.n_diverged,
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "LearnResult(steps={}, learned={}, policy_error={}, diverged={}, n_diverged={})",
            self.steps,
            if self.learned { "True" } else { "False" },
            self.policy_error,
            if self.diverged { "True" } else { "False" },
            self.n_diverged
        )
    }
}

/// Time steps of the first chunk when a stopping criterion is watched.
const FIRST_WATCHED_STEPS: u64 = 256;

/// System-updates of the first chunk of a timed loop: little enough for any size (about
/// 70 ms at n = m = 32), so that its time can size the next.
const FIRST_TIMED_UPDATES: u64 = 1 << 10;

/// The shared `learn` loop: chunks with the GIL released, Ctrl-C checked between them.
///
/// A chunk has at most `chunk_updates` system-updates (at least one time step). A watched
/// run (`tol` given) computes a whole chunk before it looks for the stopping step (and
/// then reruns up to it), so its chunks start small and double: a run that stops after s
/// steps costs at most about 2s + 256 steps, not a full chunk of up to millions. A timed
/// loop (`seconds` given), for kernels whose cost per update varies with the system's
/// size, starts with a small chunk and sizes each next one from the time the last took,
/// to about `seconds` (growing at most fourfold). None of this changes the results: a
/// kernel's time steps are whole, and a run cut into chunks gives the numbers of one call.
pub(crate) fn learn_loop(
    py: Python<'_>,
    chunk_updates: u64,
    n_systems: usize,
    max_steps: u64,
    watched: bool,
    seconds: Option<f64>,
    mut run: impl FnMut(Python<'_>, u64) -> PyResult<(u64, Option<Stop>)>,
) -> PyResult<(u64, bool)> {
    let per_system = |updates: u64| (updates / n_systems as u64).max(1);
    let chunk = per_system(chunk_updates);
    let mut next = match (watched, seconds.is_some()) {
        (_, true) => per_system(FIRST_TIMED_UPDATES).min(chunk),
        (true, false) => FIRST_WATCHED_STEPS.min(chunk),
        (false, false) => chunk,
    };
    let mut done = 0;
    while done < max_steps {
        let started = std::time::Instant::now();
        let (steps, stop) = run(py, next.min(max_steps - done))?;
        let elapsed = started.elapsed().as_secs_f64();
        next = if let Some(target) = seconds {
            let fits = target * steps.max(1) as f64 / elapsed.max(1e-9);
            (fits.min(4.0 * next as f64) as u64).clamp(1, chunk)
        } else {
            (2 * next).min(chunk)
        };
        done += steps;
        match stop {
            Some(Stop::Learned) => return Ok((done, true)),
            Some(Stop::Diverged) => return Ok((done, false)),
            None => {}
        }
        py.check_signals()?;
    }
    Ok((done, false))
}

pub(crate) fn result(
    steps: u64,
    learned: bool,
    policy_error: f64,
    diverged: &[bool],
) -> PyLearnResult {
    let n_diverged = diverged.iter().filter(|&&d| d).count();
    PyLearnResult {
        steps,
        learned,
        // The mean over all systems, a diverged one counting as +inf: the n-dimensional
        // learners' `policy_error` leaves diverged systems out of its mean.
        policy_error: if n_diverged > 0 {
            f64::INFINITY
        } else {
            policy_error
        },
        diverged: n_diverged > 0,
        n_diverged,
    }
}

/// The symmetric matrices of each system's weights: (n_systems, k, k), or a MemoryError
/// naming n_systems when they cannot be allocated.
pub(crate) fn matrices<'py>(
    py: Python<'py>,
    w: &[f64],
    k: usize,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let per = n_weights(k);
    let systems = w.len().checked_div(per).unwrap_or(0);
    let len = systems.saturating_mul(k * k);
    let mut out = crate::memory::try_buffer("n_systems", systems, len).map_err(value_error)?;
    out.resize(len, 0.0);
    for s in 0..systems {
        let m = matrix_of(&w[s * per..(s + 1) * per], k);
        for i in 0..k {
            for j in 0..k {
                out[(s * k + i) * k + j] = m[(i, j)];
            }
        }
    }
    Ok(numpy::ndarray::Array3::from_shape_vec((systems, k, k), out)
        .expect("the length matches the shape")
        .into_pyarray(py))
}

/// Symmetric k x k matrices, one per system.
pub(crate) fn matrices_arg(
    name: &str,
    ob: &Bound<'_, PyAny>,
    n_systems: usize,
    k: usize,
) -> PyResult<Vec<f64>> {
    real_shaped(
        name,
        ob,
        &[n_systems, k, k],
        "one symmetric matrix per system",
    )
}

/// `copyreg.__newobj_ex__`, looked up once: `__reduce__` calls the constructor with
/// keyword arguments through it (`system` is keyword-only), for every pickle protocol.
pub(crate) fn newobj_ex(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    static NEWOBJ_EX: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    NEWOBJ_EX
        .get_or_try_init(py, || {
            Ok::<_, PyErr>(py.import("copyreg")?.getattr("__newobj_ex__")?.unbind())
        })
        .map(|f| f.bind(py).clone())
}

/// A state from `__getstate__`: (weights, diverged, generators, steps, layout), the first
/// three bytes (or bytearray), the fourth an integer in [0, 2**64), the last a str; TypeError
/// or ValueError naming what is wrong otherwise. Its content (the layout first) is checked by
/// the learner's `restore`.
pub(crate) fn state_arg(class: &str, state: &Bound<'_, PyAny>) -> PyResult<SavedState> {
    let shape = || {
        PyTypeError::new_err(format!(
            "{class}: state must be a tuple (weights: bytes, diverged: bytes, generators: \
             bytes, steps: int, layout: str), as __getstate__ returns"
        ))
    };
    let t = state.cast::<PyTuple>().map_err(|_| shape())?;
    if t.len() != 5 {
        return Err(shape());
    }
    // Copies of caller-sized bytes: a MemoryError when they do not fit, not an abort.
    let bytes = |i: usize| -> PyResult<Vec<u8>> {
        let item = t.get_item(i)?;
        let copy = |b: &[u8]| {
            let mut v =
                crate::memory::try_buffer("state", b.len(), b.len()).map_err(value_error)?;
            v.extend_from_slice(b);
            Ok(v)
        };
        if let Ok(b) = item.cast::<PyBytes>() {
            copy(b.as_bytes())
        } else if let Ok(b) = item.cast::<PyByteArray>() {
            // SAFETY: nothing runs Python code (which could resize it) while it is copied.
            copy(unsafe { b.as_bytes() })
        } else {
            Err(shape())
        }
    };
    let (weights, diverged, streams) = (bytes(0)?, bytes(1)?, bytes(2)?);
    // Only a non-integer becomes the error about the state's form: anything else (an
    // integer beyond 128 bits, a KeyboardInterrupt) propagates as it is.
    let steps = integer_arg("steps", &t.get_item(3)?).map_err(|e| {
        if e.is_instance_of::<PyTypeError>(state.py()) {
            shape()
        } else {
            e
        }
    })?;
    let steps_taken = u64::try_from(steps).map_err(|_| {
        PyValueError::new_err(format!(
            "{class}: the state's step count must be in [0, 2**64), got {steps}"
        ))
    })?;
    let layout = t.get_item(4)?;
    let layout = layout
        .cast::<PyString>()
        .map_err(|_| shape())?
        .to_str()?
        .to_owned();
    Ok(SavedState {
        weights,
        diverged,
        streams,
        steps_taken,
        layout,
    })
}
