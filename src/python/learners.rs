//! Bindings of the batched learners (`crate::learners`).

use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use super::{Guarded, value_error};
use crate::learners::{
    self, AdvantageConfig, AdvantageUpdating, QLearning, QLearningConfig, Reading, SavedState, Stop,
};

/// System-updates per chunk of `learn`: between chunks the GIL is re-acquired to check for
/// Ctrl-C, so a chunk should take well under a second (70 to 150 ms here). Each chunk
/// streams every system's generators and weights through the kernel's blocks once, which
/// with 100,000 systems costs about as much as 5 to 10 time steps (measured): at this size
/// a chunk runs 335 of them.
const CHUNK_UPDATES: u64 = 1 << 25;

/// An integer argument in [min, max] (pyo3 raises TypeError naming it for non-integers).
fn int_arg(name: &str, v: i128, min: u64, max: u64) -> PyResult<u64> {
    if (min as i128..=max as i128).contains(&v) {
        Ok(v as u64)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be an integer in [{min}, {max}], got {v}"
        )))
    }
}

/// A float64 copy of a real array argument of shape (n,), checked to be finite.
fn array_arg(name: &str, v: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
    super::convert::real_vector(name, v, n)
}

/// Actions must lie in the action bounds, where the approximators are evaluated.
fn check_actions(name: &str, u: &[f64]) -> PyResult<()> {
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
fn weights_arg(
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
fn maximizer_arg(ob: &Bound<'_, PyAny>) -> PyResult<Reading> {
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

fn divergence_bound_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    super::convert::opt_real_arg("divergence_bound", ob)
}

/// `max_steps` more time steps must not wrap the learner's step count.
fn check_step_count(steps_taken: u64, more: u64, name: &str) -> PyResult<()> {
    if steps_taken.checked_add(more).is_some() {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name}: the learner has taken {steps_taken} steps, and {more} more would overflow \
             its 64-bit step count"
        )))
    }
}

/// A new float64 array of one value per system.
pub(super) fn array<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    v.into_pyarray(py)
}

/// `__getstate__` of every learner: (weights, diverged, generators, steps).
pub(super) fn state_tuple<'py>(py: Python<'py>, s: &SavedState) -> PyResult<Bound<'py, PyTuple>> {
    (
        PyBytes::new(py, &s.weights),
        PyBytes::new(py, &s.diverged),
        PyBytes::new(py, &s.streams),
        s.steps_taken,
    )
        .into_pyobject(py)
}

/// `__setstate__`'s error for a state that a learner of `class` refused.
pub(super) fn restore_error(class: &str, e: String) -> PyErr {
    PyValueError::new_err(format!("{class}: {e}"))
}

fn tol_arg(tol: Option<f64>) -> PyResult<Option<f64>> {
    tol.map(learners::check_tol)
        .transpose()
        .map_err(value_error)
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
pub(super) struct PyLearnResult {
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

/// The shared `learn` loop: chunks with the GIL released, Ctrl-C checked between them.
///
/// A watched run (`tol` given) computes a whole chunk before it looks for the stopping step
/// (and then reruns up to it), so its chunks start small and double: a run that stops after
/// s steps costs at most about 2s + 256 steps, not a full chunk of up to millions.
pub(super) fn learn_loop(
    py: Python<'_>,
    chunk_updates: u64,
    n_systems: usize,
    max_steps: u64,
    watched: bool,
    mut run: impl FnMut(Python<'_>, u64) -> PyResult<(u64, Option<Stop>)>,
) -> PyResult<(u64, bool)> {
    let chunk = (chunk_updates / n_systems as u64).max(1);
    let mut next = if watched {
        FIRST_WATCHED_STEPS.min(chunk)
    } else {
        chunk
    };
    let mut done = 0;
    while done < max_steps {
        let (steps, stop) = run(py, next.min(max_steps - done))?;
        next = (2 * next).min(chunk);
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

pub(super) fn result(
    steps: u64,
    learned: bool,
    policy_error: f64,
    diverged: &[bool],
) -> PyLearnResult {
    let n_diverged = diverged.iter().filter(|&&d| d).count();
    PyLearnResult {
        steps,
        learned,
        policy_error,
        diverged: n_diverged > 0,
        n_diverged,
    }
}

/// `n_systems` independent advantage-updating learners (see the stub for the docs).
#[pyclass(
    frozen,
    name = "AdvantageUpdating",
    module = "advantage_updating._core"
)]
struct PyAdvantageUpdating(Guarded<AdvantageUpdating>);

#[pymethods]
impl PyAdvantageUpdating {
    #[new]
    #[pyo3(signature = (
        n_systems=100, dt=0.03, gamma=0.9, alpha=0.3, beta=0.3, omega=0.3,
        reward_noise_std=0.0, explore_prob=0.5, normalizations_per_step=1, seed=0,
        maximizer=Reading::Box, divergence_bound=None
    ))]
    #[pyo3(
        text_signature = "(n_systems=100, dt=0.03, gamma=0.9, alpha=0.3, beta=0.3, \
        omega=0.3, reward_noise_std=0.0, explore_prob=0.5, normalizations_per_step=1, seed=0, \
        maximizer='box', divergence_bound=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = super::args::n_systems)] n_systems: i128,
        #[pyo3(from_py_with = super::args::dt)] dt: f64,
        #[pyo3(from_py_with = super::args::gamma)] gamma: f64,
        #[pyo3(from_py_with = super::args::alpha)] alpha: f64,
        #[pyo3(from_py_with = super::args::beta)] beta: f64,
        #[pyo3(from_py_with = super::args::omega)] omega: f64,
        #[pyo3(from_py_with = super::args::reward_noise_std)] reward_noise_std: f64,
        #[pyo3(from_py_with = super::args::explore_prob)] explore_prob: f64,
        #[pyo3(from_py_with = super::args::normalizations_per_step)] normalizations_per_step: i128,
        #[pyo3(from_py_with = super::args::seed)] seed: i128,
        #[pyo3(from_py_with = maximizer_arg)] maximizer: Reading,
        #[pyo3(from_py_with = divergence_bound_arg)] divergence_bound: Option<f64>,
    ) -> PyResult<Self> {
        let config = AdvantageConfig {
            n_systems: int_arg("n_systems", n_systems, 1, u32::MAX as u64)? as usize,
            dt,
            gamma,
            alpha,
            beta,
            omega,
            reward_noise_std,
            explore_prob,
            normalizations_per_step: int_arg(
                "normalizations_per_step",
                normalizations_per_step,
                0,
                1000,
            )? as u32,
            seed: int_arg("seed", seed, 0, u64::MAX)?,
            maximizer,
            divergence_bound,
        };
        AdvantageUpdating::new(config)
            .map(|l| Self(Guarded::new("AdvantageUpdating", l)))
            .map_err(value_error)
    }

    #[pyo3(signature = (max_steps, tol=None))]
    fn learn(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        #[pyo3(from_py_with = super::args::max_steps)] max_steps: i128,
        #[pyo3(from_py_with = super::args::tol)] tol: Option<f64>,
    ) -> PyResult<PyLearnResult> {
        let max_steps = int_arg("max_steps", max_steps, 0, u64::MAX)?;
        let tol = tol_arg(tol)?;
        let mut guard = slf.get().0.lock()?;
        let l = &mut *guard;
        check_step_count(l.steps_taken(), max_steps, "max_steps")?;
        let n = l.n_systems();
        let (steps, learned) =
            learn_loop(py, CHUNK_UPDATES, n, max_steps, tol.is_some(), |py, s| {
                py.detach(|| super::no_panic(|| l.learn(s, tol)))
            })?;
        Ok(result(steps, learned, l.policy_error(), l.diverged()))
    }

    #[pyo3(signature = (x, u, reward, x_next=None))]
    fn update(
        &self,
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        x_next: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let mut l = self.0.lock()?;
        let n = l.n_systems();
        check_step_count(l.steps_taken(), 1, "update")?;
        let x = array_arg("x", x, n)?;
        let u = array_arg("u", u, n)?;
        check_actions("u", &u)?;
        let r = array_arg("reward", reward, n)?;
        let continuous = l.config().dt == 0.0;
        let xn = match (x_next, continuous) {
            (Some(v), false) => array_arg("x_next", v, n)?,
            (None, false) => {
                return Err(PyValueError::new_err(
                    "x_next is required when dt > 0 (update 11 uses V(x_next))",
                ));
            }
            (None, true) => x.clone(),
            (Some(_), true) => {
                return Err(PyValueError::new_err(
                    "x_next must be None at dt = 0: update 14 uses dV/dt = V'(x) u, not a \
                     transition, and reward is the rate r(x, u)",
                ));
            }
        };
        l.update(&x, &u, &r, &xn);
        Ok(())
    }

    fn normalize(&self, x: &Bound<'_, PyAny>, u: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut l = self.0.lock()?;
        let n = l.n_systems();
        let x = array_arg("x", x, n)?;
        let u = array_arg("u", u, n)?;
        check_actions("u", &u)?;
        l.normalize(&x, &u);
        Ok(())
    }

    fn value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let l = self.0.lock()?;
        let x = array_arg("x", x, l.n_systems())?;
        Ok(array(py, l.value(&x)))
    }

    fn advantage<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let l = self.0.lock()?;
        let n = l.n_systems();
        let (x, u) = (array_arg("x", x, n)?, array_arg("u", u, n)?);
        Ok(array(py, l.advantage(&x, &u)))
    }

    fn advantage_ref<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let l = self.0.lock()?;
        let x = array_arg("x", x, l.n_systems())?;
        Ok(array(py, l.advantage_ref(&x)))
    }

    #[getter]
    fn w1<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let l = self.0.lock()?;
        Ok(array(py, l.w1().to_vec()))
    }
    #[setter]
    fn set_w1(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut l = self.0.lock()?;
        let w = weights_arg("w1", v, l.n_systems(), l.divergence_bound())?;
        l.w1_mut().copy_from_slice(&w);
        Ok(())
    }

    fn __repr__(&self) -> PyResult<String> {
        let l = self.0.lock()?;
        let c = l.config();
        Ok(format!(
            "AdvantageUpdating(n_systems={}, dt={}, gamma={}, alpha={}, beta={}, omega={}, \
             reward_noise_std={}, explore_prob={}, normalizations_per_step={}, seed={}, \
             maximizer='{}', divergence_bound={}) after {} steps",
            c.n_systems,
            c.dt,
            c.gamma,
            c.alpha,
            c.beta,
            c.omega,
            c.reward_noise_std,
            c.explore_prob,
            c.normalizations_per_step,
            c.seed,
            c.maximizer.name(),
            bound_repr(c.divergence_bound),
            l.steps_taken()
        ))
    }
}

impl PyAdvantageUpdating {
    /// The constructor's arguments, for `__reduce__`.
    fn constructor_args<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let l = self.0.lock()?;
        let c = l.config();
        (
            c.n_systems,
            c.dt,
            c.gamma,
            c.alpha,
            c.beta,
            c.omega,
            c.reward_noise_std,
            c.explore_prob,
            c.normalizations_per_step,
            c.seed,
            c.maximizer.name(),
            c.divergence_bound,
        )
            .into_pyobject(py)
    }
}

/// `n_systems` independent Q-learners (see the stub for the docs).
#[pyclass(frozen, name = "QLearning", module = "advantage_updating._core")]
struct PyQLearning(Guarded<QLearning>);

#[pymethods]
impl PyQLearning {
    #[new]
    #[pyo3(signature = (
        n_systems=100, dt=0.03, gamma=0.9, alpha=1.0, reward_noise_std=0.0,
        explore_prob=0.5, seed=0, maximizer=Reading::Box, divergence_bound=None
    ))]
    #[pyo3(text_signature = "(n_systems=100, dt=0.03, gamma=0.9, alpha=1.0, \
        reward_noise_std=0.0, explore_prob=0.5, seed=0, maximizer='box', divergence_bound=None)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = super::args::n_systems)] n_systems: i128,
        #[pyo3(from_py_with = super::args::dt)] dt: f64,
        #[pyo3(from_py_with = super::args::gamma)] gamma: f64,
        #[pyo3(from_py_with = super::args::alpha)] alpha: f64,
        #[pyo3(from_py_with = super::args::reward_noise_std)] reward_noise_std: f64,
        #[pyo3(from_py_with = super::args::explore_prob)] explore_prob: f64,
        #[pyo3(from_py_with = super::args::seed)] seed: i128,
        #[pyo3(from_py_with = maximizer_arg)] maximizer: Reading,
        #[pyo3(from_py_with = divergence_bound_arg)] divergence_bound: Option<f64>,
    ) -> PyResult<Self> {
        let config = QLearningConfig {
            n_systems: int_arg("n_systems", n_systems, 1, u32::MAX as u64)? as usize,
            dt,
            gamma,
            alpha,
            reward_noise_std,
            explore_prob,
            seed: int_arg("seed", seed, 0, u64::MAX)?,
            maximizer,
            divergence_bound,
        };
        QLearning::new(config)
            .map(|l| Self(Guarded::new("QLearning", l)))
            .map_err(value_error)
    }

    #[pyo3(signature = (max_steps, tol=None))]
    fn learn(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        #[pyo3(from_py_with = super::args::max_steps)] max_steps: i128,
        #[pyo3(from_py_with = super::args::tol)] tol: Option<f64>,
    ) -> PyResult<PyLearnResult> {
        let max_steps = int_arg("max_steps", max_steps, 0, u64::MAX)?;
        let tol = tol_arg(tol)?;
        let mut guard = slf.get().0.lock()?;
        let l = &mut *guard;
        check_step_count(l.steps_taken(), max_steps, "max_steps")?;
        let n = l.n_systems();
        let (steps, learned) =
            learn_loop(py, CHUNK_UPDATES, n, max_steps, tol.is_some(), |py, s| {
                py.detach(|| super::no_panic(|| l.learn(s, tol)))
            })?;
        Ok(result(steps, learned, l.policy_error(), l.diverged()))
    }

    fn update(
        &self,
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        x_next: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let mut l = self.0.lock()?;
        let n = l.n_systems();
        check_step_count(l.steps_taken(), 1, "update")?;
        let x = array_arg("x", x, n)?;
        let u = array_arg("u", u, n)?;
        check_actions("u", &u)?;
        let r = array_arg("reward", reward, n)?;
        let xn = array_arg("x_next", x_next, n)?;
        l.update(&x, &u, &r, &xn);
        Ok(())
    }

    fn q_value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let l = self.0.lock()?;
        let n = l.n_systems();
        let (x, u) = (array_arg("x", x, n)?, array_arg("u", u, n)?);
        Ok(array(py, l.q_value(&x, &u)))
    }

    fn max_q_value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let l = self.0.lock()?;
        let x = array_arg("x", x, l.n_systems())?;
        Ok(array(py, l.max_q_value(&x)))
    }

    fn __repr__(&self) -> PyResult<String> {
        let l = self.0.lock()?;
        let c = l.config();
        Ok(format!(
            "QLearning(n_systems={}, dt={}, gamma={}, alpha={}, reward_noise_std={}, \
             explore_prob={}, seed={}, maximizer='{}', divergence_bound={}) after {} steps",
            c.n_systems,
            c.dt,
            c.gamma,
            c.alpha,
            c.reward_noise_std,
            c.explore_prob,
            c.seed,
            c.maximizer.name(),
            bound_repr(c.divergence_bound),
            l.steps_taken()
        ))
    }
}

impl PyQLearning {
    /// The constructor's arguments, for `__reduce__`.
    fn constructor_args<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let l = self.0.lock()?;
        let c = l.config();
        (
            c.n_systems,
            c.dt,
            c.gamma,
            c.alpha,
            c.reward_noise_std,
            c.explore_prob,
            c.seed,
            c.maximizer.name(),
            c.divergence_bound,
        )
            .into_pyobject(py)
    }
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLearnResult>()?;
    m.add_class::<PyAdvantageUpdating>()?;
    m.add_class::<PyQLearning>()?;
    Ok(())
}

fn bound_repr(b: Option<f64>) -> String {
    b.map_or_else(|| "None".into(), |b| b.to_string())
}

/// The methods both learner classes share, read from fields and methods of the same names
/// on their cores (`AdvantageUpdating`, `QLearning`); each class adds its own in its main
/// `#[pymethods]` block.
macro_rules! shared_learner_methods {
    ($class:ty, $name:literal) => {
        #[pymethods]
        impl $class {
            fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
                state_tuple(py, &self.0.lock()?.save())
            }
            /// Pickling by constructor arguments and state, for every pickle protocol.
            fn __reduce__<'py>(
                slf: &Bound<'py, Self>,
            ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>, Bound<'py, PyTuple>)> {
                let py = slf.py();
                let this = slf.get();
                Ok((
                    slf.get_type().into_any(),
                    this.constructor_args(py)?,
                    this.__getstate__(py)?,
                ))
            }
            fn __setstate__(&self, state: (Vec<u8>, Vec<u8>, Vec<u8>, u64)) -> PyResult<()> {
                let mut l = self.0.lock()?;
                let (weights, diverged, streams, steps_taken) = state;
                let saved = SavedState {
                    weights,
                    diverged,
                    streams,
                    steps_taken,
                };
                l.restore(&saved).map_err(|e| restore_error($name, e))
            }
            #[pyo3(signature = (x, explore=false))]
            fn act<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                explore: bool,
            ) -> PyResult<Bound<'py, PyArray1<f64>>> {
                let mut l = self.0.lock()?;
                let x = array_arg("x", x, l.n_systems())?;
                Ok(array(py, l.act(&x, explore)))
            }
            #[getter]
            fn policy_gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
                let l = self.0.lock()?;
                Ok(array(py, l.policy_gains()))
            }
            #[getter]
            fn policy_error(&self) -> PyResult<f64> {
                let l = self.0.lock()?;
                Ok(l.policy_error())
            }
            #[getter]
            fn steps_taken(&self) -> PyResult<u64> {
                let l = self.0.lock()?;
                Ok(l.steps_taken())
            }
            #[getter]
            fn diverged<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<bool>>> {
                let l = self.0.lock()?;
                Ok(l.diverged().to_vec().into_pyarray(py))
            }
            #[getter]
            fn divergence_bound(&self) -> PyResult<Option<f64>> {
                let l = self.0.lock()?;
                Ok(l.divergence_bound())
            }
            #[getter]
            fn maximizer(&self) -> PyResult<&'static str> {
                let l = self.0.lock()?;
                Ok(l.config().maximizer.name())
            }
            #[getter]
            fn k1(&self) -> PyResult<f64> {
                let l = self.0.lock()?;
                Ok(l.solution().k1)
            }
            #[getter]
            fn n_systems(&self) -> PyResult<usize> {
                let l = self.0.lock()?;
                Ok(l.n_systems())
            }
            #[getter]
            fn w2<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
                let l = self.0.lock()?;
                Ok(array(py, l.w2().to_vec()))
            }
            #[setter]
            fn set_w2(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
                let mut l = self.0.lock()?;
                let w = weights_arg("w2", v, l.n_systems(), l.divergence_bound())?;
                l.w2_mut().copy_from_slice(&w);
                Ok(())
            }
            #[getter]
            fn w3<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
                let l = self.0.lock()?;
                Ok(array(py, l.w3().to_vec()))
            }
            #[setter]
            fn set_w3(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
                let mut l = self.0.lock()?;
                let w = weights_arg("w3", v, l.n_systems(), l.divergence_bound())?;
                l.w3_mut().copy_from_slice(&w);
                Ok(())
            }
            #[getter]
            fn w4<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
                let l = self.0.lock()?;
                Ok(array(py, l.w4().to_vec()))
            }
            #[setter]
            fn set_w4(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
                let mut l = self.0.lock()?;
                let w = weights_arg("w4", v, l.n_systems(), l.divergence_bound())?;
                l.w4_mut().copy_from_slice(&w);
                Ok(())
            }
        }
    };
}

shared_learner_methods!(PyAdvantageUpdating, "AdvantageUpdating");
shared_learner_methods!(PyQLearning, "QLearning");
super::config_getters!(PyAdvantageUpdating: dt: f64, gamma: f64, alpha: f64, reward_noise_std: f64,
    explore_prob: f64, seed: u64, beta: f64, omega: f64, normalizations_per_step: u32);
super::config_getters!(PyQLearning: dt: f64, gamma: f64, alpha: f64, reward_noise_std: f64,
    explore_prob: f64, seed: u64);
