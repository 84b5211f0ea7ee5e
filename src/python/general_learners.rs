//! Bindings of the n-dimensional learners (`crate::general_learners`).

use std::sync::Arc;

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyByteArray, PyBytes, PyDict, PyTuple};

use super::convert::{integer_arg, real_shaped, real_vector};
use super::learners::{PyLearnResult, array, learn_loop, restore_error, result, state_tuple};
use super::linear_quadratic::PyLinearQuadratic;
use super::{Guarded, no_panic, value_error};
use crate::general_learners::{
    Algorithm, GeneralConfig, GeneralLearners, Maximizer, matrix_of, n_weights,
};
use crate::learners::SavedState;

/// System-updates per call into the kernel between two checks for Ctrl-C: a chunk should
/// take well under a second. The scalar kernel (larger systems) runs ~1e7 updates per second
/// at n = 2 and slower beyond; the column kernel (n <= 4, m <= 2) 5e7 to 2e8, and each
/// call streams every system's weights and generators through its blocks once, which with
/// 100,000 systems costs about as much as 6 time steps (measured): at that size its chunk
/// runs 83 steps (10 with 2^20).
const CHUNK_UPDATES: u64 = 1 << 20;
const COLUMN_CHUNK_UPDATES: u64 = 1 << 23;

fn usize_arg(name: &str, v: i128, min: usize) -> PyResult<usize> {
    usize::try_from(v)
        .ok()
        .filter(|&v| v >= min)
        .ok_or_else(|| {
            PyValueError::new_err(format!("{name} must be an integer >= {min}, got {v}"))
        })
}

fn maximizer_arg(name: &str) -> PyResult<Maximizer> {
    match name {
        "linear" => Ok(Maximizer::Linear),
        "box" => Ok(Maximizer::Box),
        _ => Err(PyValueError::new_err(format!(
            "maximizer must be 'linear' or 'box', got {name:?}"
        ))),
    }
}

fn seed_arg(v: i128) -> PyResult<u64> {
    u64::try_from(v)
        .map_err(|_| PyValueError::new_err(format!("seed must be in [0, 2**64), got {v}")))
}

fn learn(
    py: Python<'_>,
    l: &mut GeneralLearners,
    max_steps: i128,
    tol: Option<f64>,
) -> PyResult<PyLearnResult> {
    let max_steps = u64::try_from(max_steps).map_err(|_| {
        PyValueError::new_err(format!(
            "max_steps must be an integer >= 0, got {max_steps}"
        ))
    })?;
    l.check_more_steps(max_steps, "max_steps")
        .map_err(value_error)?;
    let updates = if l.has_column_kernel() {
        COLUMN_CHUNK_UPDATES
    } else {
        CHUNK_UPDATES
    };
    // Chunks all of one size (unwatched): the kernel checks `tol` at every step.
    let (done, learned) = learn_loop(py, updates, l.n_systems(), max_steps, false, |py, s| {
        py.detach(|| super::no_panic(|| l.learn(s, tol)))?
            .map_err(value_error)
    })?;
    Ok(result(done, learned, l.policy_error(), l.diverged()))
}

/// The symmetric matrices of each system's weights: (n_systems, k, k).
fn matrices<'py>(py: Python<'py>, w: &[f64], k: usize) -> Bound<'py, PyArray3<f64>> {
    let per = n_weights(k);
    let systems = w.len().checked_div(per).unwrap_or(0);
    let mut out = numpy::ndarray::Array3::zeros((systems, k, k));
    for s in 0..systems {
        let m = matrix_of(&w[s * per..(s + 1) * per], k);
        for i in 0..k {
            for j in 0..k {
                out[[s, i, j]] = m[(i, j)];
            }
        }
    }
    out.into_pyarray(py)
}

/// (n_systems, n, m) of a learner.
fn dims(l: &GeneralLearners) -> (usize, usize, usize) {
    let s = &l.config().system;
    (l.n_systems(), s.n_states(), s.n_actions())
}

/// States, one row of n per system.
fn states_arg(name: &str, ob: &Bound<'_, PyAny>, l: &GeneralLearners) -> PyResult<Vec<f64>> {
    let (ns, n, _) = dims(l);
    real_shaped(name, ob, &[ns, n], "one state of n_states per system")
}

/// Actions, one row of m per system.
fn actions_arg(name: &str, ob: &Bound<'_, PyAny>, l: &GeneralLearners) -> PyResult<Vec<f64>> {
    let (ns, _, m) = dims(l);
    real_shaped(name, ob, &[ns, m], "one action of n_actions per system")
}

/// Symmetric k x k matrices, one per system.
fn matrices_arg(
    name: &str,
    ob: &Bound<'_, PyAny>,
    l: &GeneralLearners,
    k: usize,
) -> PyResult<Vec<f64>> {
    real_shaped(
        name,
        ob,
        &[l.n_systems(), k, k],
        "one symmetric matrix per system",
    )
}

/// `copyreg.__newobj_ex__`, looked up once: `__reduce__` calls the constructor with
/// keyword arguments through it (`system` is keyword-only), for every pickle protocol.
fn newobj_ex(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    static NEWOBJ_EX: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    NEWOBJ_EX
        .get_or_try_init(py, || {
            Ok::<_, PyErr>(py.import("copyreg")?.getattr("__newobj_ex__")?.unbind())
        })
        .map(|f| f.bind(py).clone())
}

/// The keyword arguments of both constructors, from a learner's configuration.
fn shared_kwargs<'py>(py: Python<'py>, l: &GeneralLearners) -> PyResult<Bound<'py, PyDict>> {
    let c = l.config();
    let kw = PyDict::new(py);
    kw.set_item("n_systems", c.n_systems)?;
    kw.set_item("system", PyLinearQuadratic((*c.system).clone()))?;
    kw.set_item("alpha", c.alpha)?;
    kw.set_item("reward_noise_std", c.reward_noise_std)?;
    kw.set_item("explore_prob", c.explore_prob)?;
    kw.set_item("seed", c.seed)?;
    kw.set_item("maximizer", maximizer_name(c.maximizer))?;
    Ok(kw)
}

/// A state from `__getstate__`: (weights, diverged, generators, steps), the first three
/// bytes (or bytearray), the last an integer in [0, 2**64); TypeError or ValueError naming
/// what is wrong otherwise. Its content is checked by `GeneralLearners::restore`.
fn state_arg(class: &str, state: &Bound<'_, PyAny>) -> PyResult<SavedState> {
    let shape = || {
        PyTypeError::new_err(format!(
            "{class}: state must be a tuple (weights: bytes, diverged: bytes, generators: \
             bytes, steps: int), as __getstate__ returns"
        ))
    };
    let t = state.cast::<PyTuple>().map_err(|_| shape())?;
    if t.len() != 4 {
        return Err(shape());
    }
    let bytes = |i: usize| -> PyResult<Vec<u8>> {
        let item = t.get_item(i)?;
        if let Ok(b) = item.cast::<PyBytes>() {
            Ok(b.as_bytes().to_vec())
        } else if let Ok(b) = item.cast::<PyByteArray>() {
            Ok(b.to_vec())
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
    Ok(SavedState {
        weights,
        diverged,
        streams,
        steps_taken,
    })
}

fn maximizer_name(m: Maximizer) -> &'static str {
    match m {
        Maximizer::Linear => "linear",
        Maximizer::Box => "box",
    }
}

/// The arguments both constructors take.
struct Args<'a> {
    n_systems: i128,
    system: &'a PyLinearQuadratic,
    alpha: f64,
    reward_noise_std: f64,
    explore_prob: f64,
    seed: i128,
    maximizer: &'a str,
}

/// The learners of a constructor of `class`: advantage updating with `advantage` = (beta,
/// omega, normalizations_per_step), Q-learning without. The arguments are checked in the
/// constructors' order.
fn learners(
    class: &'static str,
    a: Args<'_>,
    advantage: Option<(f64, f64, i128)>,
) -> PyResult<Guarded<GeneralLearners>> {
    let n_systems = usize_arg("n_systems", a.n_systems, 1)?;
    let (algorithm, beta, omega, normalizations_per_step) = match advantage {
        Some((beta, omega, norms)) => (
            Algorithm::AdvantageUpdating,
            beta,
            omega,
            usize_arg("normalizations_per_step", norms, 0)?,
        ),
        None => (Algorithm::QLearning, 1.0, 1.0, 0),
    };
    let config = GeneralConfig {
        algorithm,
        n_systems,
        system: Arc::new(a.system.0.clone()),
        alpha: a.alpha,
        beta,
        omega,
        reward_noise_std: a.reward_noise_std,
        explore_prob: a.explore_prob,
        normalizations_per_step,
        seed: seed_arg(a.seed)?,
        maximizer: maximizer_arg(a.maximizer)?,
    };
    GeneralLearners::new(config)
        .map(|l| Guarded::new(class, l))
        .map_err(value_error)
}

/// `update` of both classes (Q-learning always passes `x_next`).
fn update(
    l: &mut GeneralLearners,
    x: &Bound<'_, PyAny>,
    u: &Bound<'_, PyAny>,
    reward: &Bound<'_, PyAny>,
    x_next: Option<&Bound<'_, PyAny>>,
) -> PyResult<()> {
    let x = states_arg("x", x, l)?;
    let u = actions_arg("u", u, l)?;
    let r = real_vector("reward", reward, l.n_systems())?;
    let xn = x_next.map(|v| states_arg("x_next", v, l)).transpose()?;
    no_panic(|| l.update(&x, &u, &r, xn.as_deref()))?.map_err(value_error)
}

/// A(x, u) (or Q(x, u)) for every system, (n_systems,).
fn advantage<'py>(
    py: Python<'py>,
    l: &GeneralLearners,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (x, u) = (states_arg("x", x, l)?, actions_arg("u", u, l)?);
    let v = no_panic(|| l.advantage(&x, &u))?.map_err(value_error)?;
    Ok(array(py, v))
}

/// A (or Q) at the greedy action for every system, (n_systems,).
fn advantage_ref<'py>(
    py: Python<'py>,
    l: &GeneralLearners,
    x: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = states_arg("x", x, l)?;
    let v = no_panic(|| l.advantage_ref(&x))?.map_err(value_error)?;
    Ok(array(py, v))
}

/// The advantage (or Q) weights as matrices, (n_systems, n + m, n + m).
fn advantage_matrices<'py>(py: Python<'py>, l: &GeneralLearners) -> Bound<'py, PyArray3<f64>> {
    let (_, n, m) = dims(l);
    matrices(py, l.wa(), n + m)
}

/// Sets the advantage (or Q) weights from matrices: the setter of the property `name`.
fn set_advantage_matrices(
    l: &mut GeneralLearners,
    name: &'static str,
    v: &Bound<'_, PyAny>,
) -> PyResult<()> {
    let (_, n, m) = dims(l);
    let w = matrices_arg(name, v, l, n + m)?;
    no_panic(|| l.set_advantage_matrices(name, &w))?.map_err(value_error)
}

fn repr(class: &str, l: &GeneralLearners) -> String {
    format!(
        "{class}(n_systems={}, system={}, steps={})",
        l.n_systems(),
        super::linear_quadratic::repr(&l.config().system),
        l.steps()
    )
}

macro_rules! shared_methods {
    ($t:ident, $name:literal) => {
        #[pymethods]
        impl $t {
            /// Each system's greedy action at its state, (n_systems, m); with `explore`,
            /// uniform in [-1, 1]^m with probability `explore_prob` (from the `act` stream).
            #[pyo3(signature = (x, explore=false))]
            fn act<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                explore: bool,
            ) -> PyResult<Bound<'py, PyArray2<f64>>> {
                let mut l = self.0.lock()?;
                let (ns, _, m) = dims(&l);
                let x = states_arg("x", x, &l)?;
                let u = no_panic(|| l.act(&x, explore))?.map_err(value_error)?;
                Ok(numpy::ndarray::Array2::from_shape_vec((ns, m), u)
                    .map_err(|e| PyValueError::new_err(e.to_string()))?
                    .into_pyarray(py))
            }

            fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
                state_tuple(py, &self.0.lock()?.save())
            }

            /// Pickling by constructor arguments (keyword: `system` is keyword-only) and
            /// state, for every pickle protocol.
            #[allow(clippy::type_complexity)]
            fn __reduce__<'py>(
                slf: &Bound<'py, Self>,
            ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>, Bound<'py, PyTuple>)> {
                let py = slf.py();
                let this = slf.get();
                let kwargs = this.constructor_kwargs(py)?;
                let args = (slf.get_type(), PyTuple::empty(py), kwargs).into_pyobject(py)?;
                Ok((newobj_ex(py)?, args, this.__getstate__(py)?))
            }

            fn __setstate__(&self, state: &Bound<'_, PyAny>) -> PyResult<()> {
                let mut l = self.0.lock()?;
                let saved = state_arg($name, state)?;
                no_panic(|| l.restore(&saved))?.map_err(|e| restore_error($name, e))
            }

            /// Runs the protocol for up to `max_steps` time steps; with `tol`, stops at the
            /// first step at which mean ||K_hat - K||_F < tol or a system diverged.
            #[pyo3(signature = (max_steps, tol=None))]
            fn learn(
                &self,
                py: Python<'_>,
                #[pyo3(from_py_with = super::args::max_steps)] max_steps: i128,
                #[pyo3(from_py_with = super::args::tol)] tol: Option<f64>,
            ) -> PyResult<PyLearnResult> {
                let mut guard = self.0.lock()?;
                learn(py, &mut guard, max_steps, tol)
            }

            /// K_hat = Wa_uu^-1 Wa_ux of every system: (n_systems, m, n).
            #[getter]
            fn policy_gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
                let l = self.0.lock()?;
                let s = &l.config().system;
                let (n, m) = (s.n_states(), s.n_actions());
                Ok(
                    numpy::ndarray::Array3::from_shape_vec((l.n_systems(), m, n), l.policy_gains())
                        .expect("shape")
                        .into_pyarray(py),
                )
            }
            /// Mean ||K_hat - K||_F over the systems that have not diverged (never NaN).
            #[getter]
            fn policy_error(&self) -> PyResult<f64> {
                let l = self.0.lock()?;
                Ok(l.policy_error())
            }
            #[getter]
            fn diverged<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<bool>>> {
                let l = self.0.lock()?;
                Ok(l.diverged().to_vec().into_pyarray(py))
            }
            #[getter]
            fn steps(&self) -> PyResult<u64> {
                let l = self.0.lock()?;
                Ok(l.steps())
            }
            #[getter]
            fn n_systems(&self) -> PyResult<usize> {
                let l = self.0.lock()?;
                Ok(l.n_systems())
            }
            #[getter]
            fn system(&self) -> PyResult<PyLinearQuadratic> {
                let l = self.0.lock()?;
                Ok(PyLinearQuadratic((*l.config().system).clone()))
            }
            /// "linear" or "box": the reading of the maximum over actions.
            #[getter]
            fn maximizer(&self) -> PyResult<&'static str> {
                let l = self.0.lock()?;
                Ok(maximizer_name(l.config().maximizer))
            }
        }
    };
}

/// `n_systems` advantage-updating learners of one `LinearQuadratic` system.
#[pyclass(
    frozen,
    name = "LQAdvantageUpdating",
    module = "advantage_updating._core"
)]
struct PyLqAdvantageUpdating(Guarded<GeneralLearners>);

#[pymethods]
impl PyLqAdvantageUpdating {
    #[new]
    #[pyo3(signature = (n_systems=100, *, system, alpha=0.3, beta=0.3, omega=0.3, reward_noise_std=0.0, explore_prob=0.5, normalizations_per_step=1, seed=0, maximizer="linear"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = super::args::n_systems)] n_systems: i128,
        system: PyRef<'_, PyLinearQuadratic>,
        #[pyo3(from_py_with = super::args::alpha)] alpha: f64,
        #[pyo3(from_py_with = super::args::beta)] beta: f64,
        #[pyo3(from_py_with = super::args::omega)] omega: f64,
        #[pyo3(from_py_with = super::args::reward_noise_std)] reward_noise_std: f64,
        #[pyo3(from_py_with = super::args::explore_prob)] explore_prob: f64,
        #[pyo3(from_py_with = super::args::normalizations_per_step)] normalizations_per_step: i128,
        #[pyo3(from_py_with = super::args::seed)] seed: i128,
        maximizer: &str,
    ) -> PyResult<Self> {
        let args = Args {
            n_systems,
            system: &system,
            alpha,
            reward_noise_std,
            explore_prob,
            seed,
            maximizer,
        };
        let advantage = (beta, omega, normalizations_per_step);
        learners("LQAdvantageUpdating", args, Some(advantage)).map(Self)
    }

    /// Updates 11 and 12 (14 and 12 at dt = 0), then `normalizations_per_step` updates 13,
    /// for every system from the caller's transitions.
    #[pyo3(signature = (x, u, reward, x_next=None))]
    fn update(
        &self,
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        x_next: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        update(&mut *self.0.lock()?, x, u, reward, x_next)
    }
    /// One normalizing update (13) for every system at the given states and actions.
    fn normalize(&self, x: &Bound<'_, PyAny>, u: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut l = self.0.lock()?;
        let x = states_arg("x", x, &l)?;
        let u = actions_arg("u", u, &l)?;
        no_panic(|| l.normalize(&x, &u))?.map_err(value_error)
    }
    /// V(x) = x'Wv x for every system, (n_systems,).
    fn value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let l = self.0.lock()?;
        let x = states_arg("x", x, &l)?;
        let v = no_panic(|| l.value(&x))?.map_err(value_error)?;
        Ok(array(py, v))
    }
    /// A(x, u) = z'Wa z for every system, (n_systems,).
    fn advantage<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        advantage(py, &*self.0.lock()?, x, u)
    }
    /// A_ref(x) (eq. 10): A at the greedy action, for every system, (n_systems,).
    fn advantage_ref<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        advantage_ref(py, &*self.0.lock()?, x)
    }

    /// The value weights as matrices: V(x) = x'Wv x, (n_systems, n, n).
    #[getter]
    fn value_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let l = self.0.lock()?;
        Ok(matrices(py, l.wv(), l.config().system.n_states()))
    }
    #[setter]
    fn set_value_matrices(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut l = self.0.lock()?;
        let n = l.config().system.n_states();
        let w = matrices_arg("value_matrices", v, &l, n)?;
        no_panic(|| l.set_value_matrices(&w))?.map_err(value_error)
    }
    /// The advantage weights as matrices: A(x, u) = z'Wa z, (n_systems, n + m, n + m).
    #[getter]
    fn advantage_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        Ok(advantage_matrices(py, &*self.0.lock()?))
    }
    #[setter]
    fn set_advantage_matrices(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        set_advantage_matrices(&mut *self.0.lock()?, "advantage_matrices", v)
    }
    fn __repr__(&self) -> PyResult<String> {
        Ok(repr("LQAdvantageUpdating", &*self.0.lock()?))
    }
}
shared_methods!(PyLqAdvantageUpdating, "LQAdvantageUpdating");
super::config_getters!(PyLqAdvantageUpdating: alpha: f64, reward_noise_std: f64, explore_prob: f64,
    seed: u64, beta: f64, omega: f64, normalizations_per_step: usize);

impl PyLqAdvantageUpdating {
    /// The constructor's keyword arguments, for `__reduce__`.
    fn constructor_kwargs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let l = self.0.lock()?;
        let kw = shared_kwargs(py, &l)?;
        let c = l.config();
        kw.set_item("beta", c.beta)?;
        kw.set_item("omega", c.omega)?;
        kw.set_item("normalizations_per_step", c.normalizations_per_step)?;
        Ok(kw)
    }
}

/// `n_systems` Q-learners of one `LinearQuadratic` system.
#[pyclass(frozen, name = "LQQLearning", module = "advantage_updating._core")]
struct PyLqQLearning(Guarded<GeneralLearners>);

#[pymethods]
impl PyLqQLearning {
    #[new]
    #[pyo3(signature = (n_systems=100, *, system, alpha=1.0, reward_noise_std=0.0, explore_prob=0.5, seed=0, maximizer="linear"))]
    fn new(
        #[pyo3(from_py_with = super::args::n_systems)] n_systems: i128,
        system: PyRef<'_, PyLinearQuadratic>,
        #[pyo3(from_py_with = super::args::alpha)] alpha: f64,
        #[pyo3(from_py_with = super::args::reward_noise_std)] reward_noise_std: f64,
        #[pyo3(from_py_with = super::args::explore_prob)] explore_prob: f64,
        #[pyo3(from_py_with = super::args::seed)] seed: i128,
        maximizer: &str,
    ) -> PyResult<Self> {
        let args = Args {
            n_systems,
            system: &system,
            alpha,
            reward_noise_std,
            explore_prob,
            seed,
            maximizer,
        };
        learners("LQQLearning", args, None).map(Self)
    }

    /// Eq. 7 for every system from the caller's transitions (the max at the greedy u').
    fn update(
        &self,
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        x_next: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        update(&mut *self.0.lock()?, x, u, reward, Some(x_next))
    }
    /// Q(x, u) = z'Wq z for every system, (n_systems,).
    fn q_value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        advantage(py, &*self.0.lock()?, x, u)
    }
    /// Q at the greedy action for every system (the max of eq. 7), (n_systems,).
    fn max_q_value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        advantage_ref(py, &*self.0.lock()?, x)
    }

    /// The Q weights as matrices: Q(x, u) = z'Wq z, (n_systems, n + m, n + m).
    #[getter]
    fn q_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        Ok(advantage_matrices(py, &*self.0.lock()?))
    }
    #[setter]
    fn set_q_matrices(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        set_advantage_matrices(&mut *self.0.lock()?, "q_matrices", v)
    }
    fn __repr__(&self) -> PyResult<String> {
        Ok(repr("LQQLearning", &*self.0.lock()?))
    }
}
shared_methods!(PyLqQLearning, "LQQLearning");
super::config_getters!(PyLqQLearning: alpha: f64, reward_noise_std: f64, explore_prob: f64,
    seed: u64);

impl PyLqQLearning {
    /// The constructor's keyword arguments, for `__reduce__`.
    fn constructor_kwargs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let l = self.0.lock()?;
        shared_kwargs(py, &l)
    }
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLqAdvantageUpdating>()?;
    m.add_class::<PyLqQLearning>()?;
    Ok(())
}
