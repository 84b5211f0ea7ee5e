//! Bindings of the batched learners (`crate::learners`).

use numpy::{IntoPyArray, PyArray1, PyArray3};
use pyo3::exceptions::{PyAttributeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};

use super::general_learners as general;
use super::systems::linear_quadratic::PyLinearQuadratic;
use super::{Guarded, no_panic, value_error};
use crate::learners::checks::check_tol;
use crate::learners::linear_quadratic::{Learners, weights_from_matrices};
use crate::learners::{
    AdvantageConfig, AdvantageUpdating, QLearning, QLearningConfig, Reading, SavedState, Stop,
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

/// `maximizer=None` (the default: "box" for the paper's system, "linear" for a
/// `LinearQuadratic` one) or a reading.
fn opt_maximizer_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<Reading>> {
    if ob.is_none() {
        Ok(None)
    } else {
        maximizer_arg(ob).map(Some)
    }
}

fn opt_dt_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    super::convert::opt_real_arg("dt", ob)
}

fn opt_gamma_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    super::convert::opt_real_arg("gamma", ob)
}

fn divergence_bound_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    super::convert::opt_real_arg("divergence_bound", ob)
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
    tol.map(check_tol).transpose().map_err(value_error)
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

/// The paper's time step and discount (notes section 5): the 1-D learners' defaults.
const PAPER_DT: f64 = 0.03;
const PAPER_GAMMA: f64 = 0.9;

/// What a learner class holds: the paper's 1-D system with its own kernels (the default),
/// or the n-dimensional learners of a `LinearQuadratic` system (`system=`). One class for
/// both, as the paper has one algorithm for both: every method dispatches, and the few
/// attributes that only the 1-D system has (w1..w4, k1) say so on the other.
// One per Python object, so the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Core<P> {
    Paper(P),
    General(Learners),
}

impl<P> Core<P> {
    /// The 1-D core, or the AttributeError of a 1-D-only attribute `what` (with the
    /// n-dimensional attribute to use `instead`).
    fn paper(&self, class: &str, what: &str, instead: &str) -> PyResult<&P> {
        match self {
            Core::Paper(p) => Ok(p),
            Core::General(_) => Err(paper_only(class, what, instead)),
        }
    }

    fn paper_mut(&mut self, class: &str, what: &str, instead: &str) -> PyResult<&mut P> {
        match self {
            Core::Paper(p) => Ok(p),
            Core::General(_) => Err(paper_only(class, what, instead)),
        }
    }
}

fn paper_only(class: &str, what: &str, instead: &str) -> PyErr {
    PyAttributeError::new_err(format!(
        "{class}.{what} belongs to the paper's 1-D system; this learner learns a \
         LinearQuadratic system (system=): use {instead}"
    ))
}

/// The 1-D arguments that `system=` leaves no meaning: a `LinearQuadratic` carries its own
/// dt and gamma, and its learners have the paper's divergence rule only.
fn check_general_args(
    dt: Option<f64>,
    gamma: Option<f64>,
    divergence_bound: Option<f64>,
) -> PyResult<()> {
    for (name, v) in [("dt", dt), ("gamma", gamma)] {
        if v.is_some() {
            return Err(PyValueError::new_err(format!(
                "{name} must be None with system=: the system carries its own {name} \
                 (LinearQuadratic(..., {name}=...))"
            )));
        }
    }
    if divergence_bound.is_some() {
        return Err(PyValueError::new_err(
            "divergence_bound must be None with system=: learners of a LinearQuadratic \
             system diverge only when a weight becomes non-finite (the paper's rule)",
        ));
    }
    Ok(())
}

/// The n-dimensional learners' reading: "linear" unless "box" is asked for.
fn general_maximizer(m: Option<Reading>) -> Reading {
    m.unwrap_or(Reading::Linear)
}

/// The 1-D weights as matrices: V's (n_systems, 1, 1) from [w1], A's or Q's
/// (n_systems, 2, 2) from [w2, w3, w4] (w3 x u is the off-diagonal pair of z'Wz).
fn paper_matrices<'py>(py: Python<'py>, w: &[&[f64]]) -> Bound<'py, PyArray3<f64>> {
    let n = w[0].len();
    let per_system: Vec<f64> = (0..n).flat_map(|i| w.iter().map(move |w| w[i])).collect();
    let k = if w.len() == 1 { 1 } else { 2 };
    general::matrices(py, &per_system, k)
}

/// The 1-D weights of a matrices setter: symmetric matrices as `paper_matrices` gives them,
/// their weights finite and within the learner's divergence bound; `count` vectors
/// ([w1] or [w2, w3, w4]).
fn paper_weights_of(
    name: &'static str,
    v: &Bound<'_, PyAny>,
    n: usize,
    count: usize,
    bound: Option<f64>,
) -> PyResult<Vec<Vec<f64>>> {
    let k = if count == 1 { 1 } else { 2 };
    let m = general::matrices_arg(name, v, n, k)?;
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

/// `n_systems` independent advantage-updating learners (see the stub for the docs).
#[pyclass(
    frozen,
    name = "AdvantageUpdating",
    module = "advantage_updating._core"
)]
struct PyAdvantageUpdating(Guarded<Core<AdvantageUpdating>>);

#[pymethods]
impl PyAdvantageUpdating {
    #[new]
    #[pyo3(signature = (
        n_systems=100, dt=None, gamma=None, alpha=0.3, beta=0.3, omega=0.3,
        reward_noise_std=0.0, explore_prob=0.5, normalizations_per_step=1, seed=0,
        maximizer=None, divergence_bound=None, *, system=None
    ))]
    #[pyo3(
        text_signature = "(n_systems=100, dt=None, gamma=None, alpha=0.3, beta=0.3, \
        omega=0.3, reward_noise_std=0.0, explore_prob=0.5, normalizations_per_step=1, seed=0, \
        maximizer=None, divergence_bound=None, *, system=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = super::args::n_systems)] n_systems: i128,
        #[pyo3(from_py_with = opt_dt_arg)] dt: Option<f64>,
        #[pyo3(from_py_with = opt_gamma_arg)] gamma: Option<f64>,
        #[pyo3(from_py_with = super::args::alpha)] alpha: f64,
        #[pyo3(from_py_with = super::args::beta)] beta: f64,
        #[pyo3(from_py_with = super::args::omega)] omega: f64,
        #[pyo3(from_py_with = super::args::reward_noise_std)] reward_noise_std: f64,
        #[pyo3(from_py_with = super::args::explore_prob)] explore_prob: f64,
        #[pyo3(from_py_with = super::args::normalizations_per_step)] normalizations_per_step: i128,
        #[pyo3(from_py_with = super::args::seed)] seed: i128,
        #[pyo3(from_py_with = opt_maximizer_arg)] maximizer: Option<Reading>,
        #[pyo3(from_py_with = divergence_bound_arg)] divergence_bound: Option<f64>,
        system: Option<PyRef<'_, PyLinearQuadratic>>,
    ) -> PyResult<Self> {
        let core = if let Some(system) = system {
            check_general_args(dt, gamma, divergence_bound)?;
            let args = general::Args {
                n_systems,
                system: &system,
                alpha,
                reward_noise_std,
                explore_prob,
                seed,
                maximizer: general_maximizer(maximizer),
            };
            let advantage = (beta, omega, normalizations_per_step);
            Core::General(general::new(args, Some(advantage))?)
        } else {
            let config = AdvantageConfig {
                n_systems: int_arg("n_systems", n_systems, 1, u32::MAX as u64)? as usize,
                dt: dt.unwrap_or(PAPER_DT),
                gamma: gamma.unwrap_or(PAPER_GAMMA),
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
                maximizer: maximizer.unwrap_or(Reading::Box),
                divergence_bound,
            };
            Core::Paper(AdvantageUpdating::new(config).map_err(value_error)?)
        };
        Ok(Self(Guarded::new("AdvantageUpdating", core)))
    }

    #[pyo3(signature = (x, u, reward, x_next=None))]
    fn update(
        &self,
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        x_next: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let mut guard = self.0.lock()?;
        let l = match &mut *guard {
            Core::Paper(l) => l,
            Core::General(g) => return general::update(g, x, u, reward, x_next),
        };
        let n = l.n_systems();
        l.check_more_steps(1, "update").map_err(value_error)?;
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
        let mut guard = self.0.lock()?;
        let l = match &mut *guard {
            Core::Paper(l) => l,
            Core::General(g) => return general::normalize(g, x, u),
        };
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
        match &*self.0.lock()? {
            Core::Paper(l) => Ok(array(py, l.value(&array_arg("x", x, l.n_systems())?))),
            Core::General(g) => general::value(py, g, x),
        }
    }

    fn advantage<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        match &*self.0.lock()? {
            Core::Paper(l) => {
                let n = l.n_systems();
                let (x, u) = (array_arg("x", x, n)?, array_arg("u", u, n)?);
                Ok(array(py, l.advantage(&x, &u)))
            }
            Core::General(g) => general::advantage(py, g, x, u),
        }
    }

    fn advantage_ref<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        match &*self.0.lock()? {
            Core::Paper(l) => Ok(array(
                py,
                l.advantage_ref(&array_arg("x", x, l.n_systems())?),
            )),
            Core::General(g) => general::advantage_ref(py, g, x),
        }
    }

    #[getter]
    fn w1<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let l = self.0.lock()?;
        let l = l.paper("AdvantageUpdating", "w1", "value_matrices")?;
        Ok(array(py, l.w1().to_vec()))
    }
    #[setter]
    fn set_w1(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut l = self.0.lock()?;
        let l = l.paper_mut("AdvantageUpdating", "w1", "value_matrices")?;
        let w = weights_arg("w1", v, l.n_systems(), l.divergence_bound())?;
        l.w1_mut().copy_from_slice(&w);
        Ok(())
    }

    /// V's weights as matrices, V(x) = x'Wv x: (n_systems, n, n) (n = 1 for the paper's).
    #[getter]
    fn value_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        Ok(match &*self.0.lock()? {
            Core::Paper(l) => paper_matrices(py, &[l.w1()]),
            Core::General(g) => general::value_matrices(py, g),
        })
    }
    #[setter]
    fn set_value_matrices(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        match &mut *self.0.lock()? {
            Core::Paper(l) => {
                let (n, b) = (l.n_systems(), l.divergence_bound());
                let w = paper_weights_of("value_matrices", v, n, 1, b)?;
                l.w1_mut().copy_from_slice(&w[0]);
                Ok(())
            }
            Core::General(g) => general::set_value_matrices(g, v),
        }
    }

    /// A's weights as matrices, A(x, u) = z'Wa z with z = (x, u).
    #[getter]
    fn advantage_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        Ok(match &*self.0.lock()? {
            Core::Paper(l) => paper_matrices(py, &[l.w2(), l.w3(), l.w4()]),
            Core::General(g) => general::advantage_matrices(py, g),
        })
    }
    #[setter]
    fn set_advantage_matrices(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        set_a_or_q_matrices(&mut *self.0.lock()?, "advantage_matrices", v)
    }

    #[getter]
    fn normalizations_per_step(&self) -> PyResult<u64> {
        Ok(match &*self.0.lock()? {
            Core::Paper(l) => l.config().normalizations_per_step.into(),
            Core::General(g) => g.config().normalizations_per_step as u64,
        })
    }

    fn __repr__(&self) -> PyResult<String> {
        Ok(match &*self.0.lock()? {
            Core::Paper(l) => {
                let c = l.config();
                format!(
                    "AdvantageUpdating(n_systems={}, dt={}, gamma={}, alpha={}, beta={}, \
                     omega={}, reward_noise_std={}, explore_prob={}, normalizations_per_step={}, \
                     seed={}, maximizer='{}', divergence_bound={}) after {} steps",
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
                )
            }
            Core::General(g) => {
                let c = g.config();
                format!(
                    "AdvantageUpdating(n_systems={}, alpha={}, beta={}, omega={}, \
                     reward_noise_std={}, explore_prob={}, normalizations_per_step={}, seed={}, \
                     maximizer='{}', system={}) after {} steps",
                    c.n_systems,
                    c.alpha,
                    c.beta,
                    c.omega,
                    c.reward_noise_std,
                    c.explore_prob,
                    c.normalizations_per_step,
                    c.seed,
                    c.maximizer.name(),
                    super::systems::linear_quadratic::repr(&c.system),
                    g.steps()
                )
            }
        })
    }
}

impl PyAdvantageUpdating {
    /// The constructor's arguments, for `__reduce__`: positional for the paper's system (as
    /// earlier versions pickled them), keywords with `system` (it is keyword-only).
    fn constructor_args<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Option<Bound<'py, PyDict>>)> {
        match &*self.0.lock()? {
            Core::Paper(l) => {
                let c = l.config();
                let args = (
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
                );
                Ok((args.into_pyobject(py)?, None))
            }
            Core::General(g) => {
                let kw = general::shared_kwargs(py, g)?;
                let c = g.config();
                kw.set_item("beta", c.beta)?;
                kw.set_item("omega", c.omega)?;
                kw.set_item("normalizations_per_step", c.normalizations_per_step)?;
                Ok((PyTuple::empty(py), Some(kw)))
            }
        }
    }
}

/// Sets A's (or Q's) weights from matrices: the setter of the property `name`.
fn set_a_or_q_matrices<P: PaperQuadratic>(
    core: &mut Core<P>,
    name: &'static str,
    v: &Bound<'_, PyAny>,
) -> PyResult<()> {
    match core {
        Core::Paper(l) => {
            let (n, b) = (l.n_systems(), l.divergence_bound());
            let w = paper_weights_of(name, v, n, 3, b)?;
            for (j, src) in w.iter().enumerate() {
                l.quadratic_weights_mut(j).copy_from_slice(src);
            }
            Ok(())
        }
        Core::General(g) => general::set_advantage_matrices(g, name, v),
    }
}

/// The 1-D learners' A (or Q) weights w2, w3, w4, which both cores name alike.
trait PaperQuadratic {
    fn n_systems(&self) -> usize;
    fn divergence_bound(&self) -> Option<f64>;
    /// w2, w3 or w4 (j = 0, 1, 2).
    fn quadratic_weights_mut(&mut self, j: usize) -> &mut [f64];
}

impl PaperQuadratic for AdvantageUpdating {
    fn n_systems(&self) -> usize {
        AdvantageUpdating::n_systems(self)
    }
    fn divergence_bound(&self) -> Option<f64> {
        AdvantageUpdating::divergence_bound(self)
    }
    fn quadratic_weights_mut(&mut self, j: usize) -> &mut [f64] {
        match j {
            0 => self.w2_mut(),
            1 => self.w3_mut(),
            _ => self.w4_mut(),
        }
    }
}

impl PaperQuadratic for QLearning {
    fn n_systems(&self) -> usize {
        QLearning::n_systems(self)
    }
    fn divergence_bound(&self) -> Option<f64> {
        QLearning::divergence_bound(self)
    }
    fn quadratic_weights_mut(&mut self, j: usize) -> &mut [f64] {
        match j {
            0 => self.w2_mut(),
            1 => self.w3_mut(),
            _ => self.w4_mut(),
        }
    }
}

/// `n_systems` independent Q-learners (see the stub for the docs).
#[pyclass(frozen, name = "QLearning", module = "advantage_updating._core")]
struct PyQLearning(Guarded<Core<QLearning>>);

#[pymethods]
impl PyQLearning {
    #[new]
    #[pyo3(signature = (
        n_systems=100, dt=None, gamma=None, alpha=1.0, reward_noise_std=0.0,
        explore_prob=0.5, seed=0, maximizer=None, divergence_bound=None, *, system=None
    ))]
    #[pyo3(text_signature = "(n_systems=100, dt=None, gamma=None, alpha=1.0, \
        reward_noise_std=0.0, explore_prob=0.5, seed=0, maximizer=None, divergence_bound=None, \
        *, system=None)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = super::args::n_systems)] n_systems: i128,
        #[pyo3(from_py_with = opt_dt_arg)] dt: Option<f64>,
        #[pyo3(from_py_with = opt_gamma_arg)] gamma: Option<f64>,
        #[pyo3(from_py_with = super::args::alpha)] alpha: f64,
        #[pyo3(from_py_with = super::args::reward_noise_std)] reward_noise_std: f64,
        #[pyo3(from_py_with = super::args::explore_prob)] explore_prob: f64,
        #[pyo3(from_py_with = super::args::seed)] seed: i128,
        #[pyo3(from_py_with = opt_maximizer_arg)] maximizer: Option<Reading>,
        #[pyo3(from_py_with = divergence_bound_arg)] divergence_bound: Option<f64>,
        system: Option<PyRef<'_, PyLinearQuadratic>>,
    ) -> PyResult<Self> {
        let core = if let Some(system) = system {
            check_general_args(dt, gamma, divergence_bound)?;
            let args = general::Args {
                n_systems,
                system: &system,
                alpha,
                reward_noise_std,
                explore_prob,
                seed,
                maximizer: general_maximizer(maximizer),
            };
            Core::General(general::new(args, None)?)
        } else {
            let config = QLearningConfig {
                n_systems: int_arg("n_systems", n_systems, 1, u32::MAX as u64)? as usize,
                dt: dt.unwrap_or(PAPER_DT),
                gamma: gamma.unwrap_or(PAPER_GAMMA),
                alpha,
                reward_noise_std,
                explore_prob,
                seed: int_arg("seed", seed, 0, u64::MAX)?,
                maximizer: maximizer.unwrap_or(Reading::Box),
                divergence_bound,
            };
            Core::Paper(QLearning::new(config).map_err(value_error)?)
        };
        Ok(Self(Guarded::new("QLearning", core)))
    }

    fn update(
        &self,
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        x_next: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let mut guard = self.0.lock()?;
        let l = match &mut *guard {
            Core::Paper(l) => l,
            Core::General(g) => return general::update(g, x, u, reward, Some(x_next)),
        };
        let n = l.n_systems();
        l.check_more_steps(1, "update").map_err(value_error)?;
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
        match &*self.0.lock()? {
            Core::Paper(l) => {
                let n = l.n_systems();
                let (x, u) = (array_arg("x", x, n)?, array_arg("u", u, n)?);
                Ok(array(py, l.q_value(&x, &u)))
            }
            Core::General(g) => general::advantage(py, g, x, u),
        }
    }

    fn max_q_value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        match &*self.0.lock()? {
            Core::Paper(l) => Ok(array(py, l.max_q_value(&array_arg("x", x, l.n_systems())?))),
            Core::General(g) => general::advantage_ref(py, g, x),
        }
    }

    /// Q's weights as matrices, Q(x, u) = z'Wq z with z = (x, u).
    #[getter]
    fn q_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        Ok(match &*self.0.lock()? {
            Core::Paper(l) => paper_matrices(py, &[l.w2(), l.w3(), l.w4()]),
            Core::General(g) => general::advantage_matrices(py, g),
        })
    }
    #[setter]
    fn set_q_matrices(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        set_a_or_q_matrices(&mut *self.0.lock()?, "q_matrices", v)
    }

    fn __repr__(&self) -> PyResult<String> {
        Ok(match &*self.0.lock()? {
            Core::Paper(l) => {
                let c = l.config();
                format!(
                    "QLearning(n_systems={}, dt={}, gamma={}, alpha={}, reward_noise_std={}, \
                     explore_prob={}, seed={}, maximizer='{}', divergence_bound={}) after {} \
                     steps",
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
                )
            }
            Core::General(g) => {
                let c = g.config();
                format!(
                    "QLearning(n_systems={}, alpha={}, reward_noise_std={}, explore_prob={}, \
                     seed={}, maximizer='{}', system={}) after {} steps",
                    c.n_systems,
                    c.alpha,
                    c.reward_noise_std,
                    c.explore_prob,
                    c.seed,
                    c.maximizer.name(),
                    super::systems::linear_quadratic::repr(&c.system),
                    g.steps()
                )
            }
        })
    }
}

impl PyQLearning {
    /// The constructor's arguments, for `__reduce__` (as `PyAdvantageUpdating`'s).
    fn constructor_args<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Option<Bound<'py, PyDict>>)> {
        match &*self.0.lock()? {
            Core::Paper(l) => {
                let c = l.config();
                let args = (
                    c.n_systems,
                    c.dt,
                    c.gamma,
                    c.alpha,
                    c.reward_noise_std,
                    c.explore_prob,
                    c.seed,
                    c.maximizer.name(),
                    c.divergence_bound,
                );
                Ok((args.into_pyobject(py)?, None))
            }
            Core::General(g) => Ok((PyTuple::empty(py), Some(general::shared_kwargs(py, g)?))),
        }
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

/// The methods both learner classes share. Their 1-D cores (`AdvantageUpdating`,
/// `QLearning`) name their fields and methods alike, and the n-dimensional core is the same
/// type for both; each class adds its own methods in its main `#[pymethods]` block.
macro_rules! shared_learner_methods {
    ($class:ty, $name:literal) => {
        #[pymethods]
        impl $class {
            fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
                let saved = match &*self.0.lock()? {
                    Core::Paper(l) => l.save(),
                    Core::General(g) => g.save(),
                };
                state_tuple(py, &saved)
            }
            /// Pickling by constructor arguments and state, for every pickle protocol.
            #[allow(clippy::type_complexity)]
            fn __reduce__<'py>(
                slf: &Bound<'py, Self>,
            ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>, Bound<'py, PyTuple>)> {
                let py = slf.py();
                let this = slf.get();
                let state = this.__getstate__(py)?;
                Ok(match this.constructor_args(py)? {
                    (args, None) => (slf.get_type().into_any(), args, state),
                    (_, Some(kwargs)) => {
                        let args =
                            (slf.get_type(), PyTuple::empty(py), kwargs).into_pyobject(py)?;
                        (general::newobj_ex(py)?, args, state)
                    }
                })
            }
            fn __setstate__(&self, state: &Bound<'_, PyAny>) -> PyResult<()> {
                let saved = general::state_arg($name, state)?;
                let restored = match &mut *self.0.lock()? {
                    Core::Paper(l) => no_panic(|| l.restore(&saved))?,
                    Core::General(g) => no_panic(|| g.restore(&saved))?,
                };
                restored.map_err(|e| restore_error($name, e))
            }
            #[pyo3(signature = (max_steps, tol=None))]
            fn learn(
                &self,
                py: Python<'_>,
                #[pyo3(from_py_with = super::args::max_steps)] max_steps: i128,
                #[pyo3(from_py_with = super::args::tol)] tol: Option<f64>,
            ) -> PyResult<PyLearnResult> {
                let mut guard = self.0.lock()?;
                let l = match &mut *guard {
                    Core::Paper(l) => l,
                    Core::General(g) => return general::learn(py, g, max_steps, tol),
                };
                let max_steps = int_arg("max_steps", max_steps, 0, u64::MAX)?;
                let tol = tol_arg(tol)?;
                l.check_more_steps(max_steps, "max_steps")
                    .map_err(value_error)?;
                let n = l.n_systems();
                let (steps, learned) =
                    learn_loop(py, CHUNK_UPDATES, n, max_steps, tol.is_some(), |py, s| {
                        py.detach(|| super::no_panic(|| l.learn(s, tol)))
                    })?;
                Ok(result(steps, learned, l.policy_error(), l.diverged()))
            }
            #[pyo3(signature = (x, explore=false))]
            fn act<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                explore: bool,
            ) -> PyResult<Bound<'py, PyAny>> {
                match &mut *self.0.lock()? {
                    Core::Paper(l) => {
                        let x = array_arg("x", x, l.n_systems())?;
                        Ok(array(py, l.act(&x, explore)).into_any())
                    }
                    Core::General(g) => general::act(py, g, x, explore),
                }
            }
            #[getter]
            fn policy_gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => array(py, l.policy_gains()).into_any(),
                    Core::General(g) => general::policy_gains(py, g),
                })
            }
            #[getter]
            fn policy_error(&self) -> PyResult<f64> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.policy_error(),
                    Core::General(g) => g.policy_error(),
                })
            }
            #[getter]
            fn steps_taken(&self) -> PyResult<u64> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.steps_taken(),
                    Core::General(g) => g.steps(),
                })
            }
            #[getter]
            fn diverged<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<bool>>> {
                let flags = match &*self.0.lock()? {
                    Core::Paper(l) => l.diverged().to_vec(),
                    Core::General(g) => g.diverged().to_vec(),
                };
                Ok(flags.into_pyarray(py))
            }
            #[getter]
            fn divergence_bound(&self) -> PyResult<Option<f64>> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.divergence_bound(),
                    Core::General(_) => None,
                })
            }
            #[getter]
            fn maximizer(&self) -> PyResult<&'static str> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.config().maximizer.name(),
                    Core::General(g) => g.config().maximizer.name(),
                })
            }
            #[getter]
            fn k1(&self) -> PyResult<f64> {
                let l = self.0.lock()?;
                Ok(l.paper($name, "k1", "system.K")?.solution().k1)
            }
            #[getter]
            fn system(&self) -> PyResult<Option<PyLinearQuadratic>> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(_) => None,
                    Core::General(g) => Some(PyLinearQuadratic((*g.config().system).clone())),
                })
            }
            #[getter]
            fn n_systems(&self) -> PyResult<usize> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.n_systems(),
                    Core::General(g) => g.n_systems(),
                })
            }
            #[getter]
            fn dt(&self) -> PyResult<f64> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.config().dt,
                    Core::General(g) => g.config().system.dt(),
                })
            }
            #[getter]
            fn gamma(&self) -> PyResult<f64> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.config().gamma,
                    Core::General(g) => g.config().system.gamma(),
                })
            }
            #[getter]
            fn w2<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
                let l = self.0.lock()?;
                Ok(array(py, l.paper($name, "w2", MATRICES)?.w2().to_vec()))
            }
            #[setter]
            fn set_w2(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
                let mut l = self.0.lock()?;
                let l = l.paper_mut($name, "w2", MATRICES)?;
                let w = weights_arg("w2", v, l.n_systems(), l.divergence_bound())?;
                l.w2_mut().copy_from_slice(&w);
                Ok(())
            }
            #[getter]
            fn w3<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
                let l = self.0.lock()?;
                Ok(array(py, l.paper($name, "w3", MATRICES)?.w3().to_vec()))
            }
            #[setter]
            fn set_w3(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
                let mut l = self.0.lock()?;
                let l = l.paper_mut($name, "w3", MATRICES)?;
                let w = weights_arg("w3", v, l.n_systems(), l.divergence_bound())?;
                l.w3_mut().copy_from_slice(&w);
                Ok(())
            }
            #[getter]
            fn w4<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
                let l = self.0.lock()?;
                Ok(array(py, l.paper($name, "w4", MATRICES)?.w4().to_vec()))
            }
            #[setter]
            fn set_w4(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
                let mut l = self.0.lock()?;
                let l = l.paper_mut($name, "w4", MATRICES)?;
                let w = weights_arg("w4", v, l.n_systems(), l.divergence_bound())?;
                l.w4_mut().copy_from_slice(&w);
                Ok(())
            }
        }
    };
}

/// Where an n-dimensional learner keeps what w2..w4 are on the paper's system.
const MATRICES: &str = "advantage_matrices (q_matrices for Q-learning)";

shared_learner_methods!(PyAdvantageUpdating, "AdvantageUpdating");
shared_learner_methods!(PyQLearning, "QLearning");

/// Getters of the settings both cores' configurations name alike, with one type.
macro_rules! config_getters {
    ($class:ty: $($field:ident: $t:ty),* $(,)?) => {
        #[pymethods]
        impl $class {
            $(
                #[getter]
                fn $field(&self) -> PyResult<$t> {
                    Ok(match &*self.0.lock()? {
                        Core::Paper(l) => l.config().$field,
                        Core::General(g) => g.config().$field,
                    })
                }
            )*
        }
    };
}

config_getters!(PyAdvantageUpdating: alpha: f64, reward_noise_std: f64, explore_prob: f64,
    seed: u64, beta: f64, omega: f64);
config_getters!(PyQLearning: alpha: f64, reward_noise_std: f64, explore_prob: f64, seed: u64);
