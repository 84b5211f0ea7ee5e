//! The learner classes, `AdvantageUpdating` and `QLearning`: one class per algorithm, each
//! holding the paper's 1-D learners (`paper`) or those of a `LinearQuadratic` system
//! (`linear_quadratic`) and dispatching every method to that half.

use numpy::{IntoPyArray, PyArray1, PyArray3};
use pyo3::exceptions::{PyAttributeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use super::common::{PyLearnResult, array, learn_loop, newobj_ex, restore_error, result};
use super::common::{row_of, values};
use super::common::{state_arg, state_tuple};
use super::linear_quadratic as lq;
use super::paper::{
    CHUNK_UPDATES, MATRICES, PAPER_DT, PAPER_GAMMA, array_arg, bound_repr, check_actions,
    divergence_bound_arg, int_arg, opt_dt_arg, opt_gamma_arg, opt_maximizer_arg, paper_matrices,
    paper_weights_of, tol_arg, weights_arg,
};
use crate::learners::linear_quadratic::{Learners, Method};
use crate::learners::{
    AdvantageConfig, AdvantageUpdating, Batched, PaperLearner, QLearning, QLearningConfig, Reading,
    Threads,
};
use crate::python::systems::linear_quadratic::PyLinearQuadratic;
use crate::python::{Guarded, no_panic, value_error};

/// The quantities the learners' value methods return, as their overflow errors name them.
pub(super) const V: &str = "the value V(x)";
pub(super) const A: &str = "the advantage A(x, u)";
pub(super) const A_REF: &str = "the advantage A(x, u*(x)) at the greedy action";
const Q: &str = "the Q value Q(x, u)";
const Q_MAX: &str = "the Q value max_u Q(x, u)";

/// System i's (x, u), for the value methods' errors.
fn x_u(x: &[f64], u: &[f64], i: usize) -> String {
    format!("{}, {}", row_of("x", x, 1, i), row_of("u", u, 1, i))
}

/// What a learner class holds: the paper's 1-D system with its own kernels (the default),
/// or the n-dimensional learners of a `LinearQuadratic` system (`system=`). One class for
/// both, as the paper has one algorithm for both: every method dispatches, and the few
/// attributes that only the 1-D system has (w1..w4, k1) say so on the other.
// One per Python object, so the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Core<P> {
    Paper(P),
    LinearQuadratic(Learners),
}

impl<P> Core<P> {
    /// The 1-D core, or the AttributeError of a 1-D-only attribute `what` (with the
    /// n-dimensional attribute to use `instead`).
    fn paper(&self, class: &str, what: &str, instead: &str) -> PyResult<&P> {
        match self {
            Core::Paper(p) => Ok(p),
            Core::LinearQuadratic(_) => Err(paper_only(class, what, instead)),
        }
    }

    fn paper_mut(&mut self, class: &str, what: &str, instead: &str) -> PyResult<&mut P> {
        match self {
            Core::Paper(p) => Ok(p),
            Core::LinearQuadratic(_) => Err(paper_only(class, what, instead)),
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
fn check_system_args(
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

/// The paper's 1-D learners have the direct updates only.
fn paper_method(method: Method) -> PyResult<()> {
    if method == Method::Direct {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "method={:?} needs system=: the paper's 1-D learners have the direct updates only; \
             pass system=LinearQuadratic.preset(\"paper\") for the same system through the \
             n-dimensional learners",
            method.name()
        )))
    }
}

/// The n-dimensional learners' reading: "linear" unless "box" is asked for.
fn system_maximizer(m: Option<Reading>) -> Reading {
    m.unwrap_or(Reading::Linear)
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
        maximizer=None, divergence_bound=None, *, system=None, method="direct", phi=None,
        mu=0.1, trace=0.01
    ))]
    #[pyo3(
        text_signature = "(n_systems=100, dt=None, gamma=None, alpha=0.3, beta=0.3, \
        omega=0.3, reward_noise_std=0.0, explore_prob=0.5, normalizations_per_step=1, seed=0, \
        maximizer=None, divergence_bound=None, *, system=None, method='direct', phi=None, \
        mu=0.1, trace=0.01)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = crate::python::args::n_systems)] n_systems: i128,
        #[pyo3(from_py_with = opt_dt_arg)] dt: Option<f64>,
        #[pyo3(from_py_with = opt_gamma_arg)] gamma: Option<f64>,
        #[pyo3(from_py_with = crate::python::args::alpha)] alpha: f64,
        #[pyo3(from_py_with = crate::python::args::beta)] beta: f64,
        #[pyo3(from_py_with = crate::python::args::omega)] omega: f64,
        #[pyo3(from_py_with = crate::python::args::reward_noise_std)] reward_noise_std: f64,
        #[pyo3(from_py_with = crate::python::args::explore_prob)] explore_prob: f64,
        #[pyo3(from_py_with = crate::python::args::normalizations_per_step)]
        normalizations_per_step: i128,
        #[pyo3(from_py_with = crate::python::args::seed)] seed: i128,
        #[pyo3(from_py_with = opt_maximizer_arg)] maximizer: Option<Reading>,
        #[pyo3(from_py_with = divergence_bound_arg)] divergence_bound: Option<f64>,
        system: Option<PyRef<'_, PyLinearQuadratic>>,
        method: &str,
        #[pyo3(from_py_with = lq::phi_arg)] phi: Option<lq::PhiArg>,
        #[pyo3(from_py_with = crate::python::args::mu)] mu: f64,
        #[pyo3(from_py_with = crate::python::args::trace)] trace: f64,
    ) -> PyResult<Self> {
        let method = lq::method_arg(method, phi, mu, trace)?;
        let core = if let Some(system) = system {
            check_system_args(dt, gamma, divergence_bound)?;
            let args = lq::Args {
                n_systems,
                system: &system,
                alpha,
                reward_noise_std,
                explore_prob,
                seed,
                maximizer: system_maximizer(maximizer),
                method,
            };
            let advantage = lq::Kind::AdvantageUpdating(beta, omega, normalizations_per_step);
            Core::LinearQuadratic(lq::new(args, advantage)?)
        } else {
            paper_method(method)?;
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
            Core::LinearQuadratic(g) => return lq::update(g, x, u, reward, x_next),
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
            Core::LinearQuadratic(g) => return lq::normalize(g, x, u),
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
            Core::Paper(l) => {
                let x = array_arg("x", x, l.n_systems())?;
                values(py, V, l.value(&x), |i| row_of("x", &x, 1, i))
            }
            Core::LinearQuadratic(g) => lq::value(py, g, x),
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
                values(py, A, l.advantage(&x, &u), |i| x_u(&x, &u, i))
            }
            Core::LinearQuadratic(g) => lq::advantage(py, A, g, x, u),
        }
    }

    fn advantage_ref<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        match &*self.0.lock()? {
            Core::Paper(l) => {
                let x = array_arg("x", x, l.n_systems())?;
                values(py, A_REF, l.advantage_ref(&x), |i| row_of("x", &x, 1, i))
            }
            Core::LinearQuadratic(g) => lq::advantage_ref(py, A_REF, g, x),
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
            Core::Paper(l) => paper_matrices(py, &[l.w1()])?,
            Core::LinearQuadratic(g) => lq::value_matrices(py, g)?,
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
            Core::LinearQuadratic(g) => lq::set_value_matrices(g, v),
        }
    }

    /// A's weights as matrices, A(x, u) = z'Wa z with z = (x, u).
    #[getter]
    fn advantage_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        Ok(match &*self.0.lock()? {
            Core::Paper(l) => paper_matrices(py, &[l.w2(), l.w3(), l.w4()])?,
            Core::LinearQuadratic(g) => lq::advantage_matrices(py, g)?,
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
            Core::LinearQuadratic(g) => g.config().normalizations_per_step as u64,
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
            Core::LinearQuadratic(g) => {
                let c = g.config();
                format!(
                    "AdvantageUpdating(n_systems={}, alpha={}, beta={}, omega={}, \
                     reward_noise_std={}, explore_prob={}, normalizations_per_step={}, seed={}, \
                     maximizer='{}'{}, system={}) after {} steps",
                    c.n_systems,
                    c.alpha,
                    c.beta,
                    c.omega,
                    c.reward_noise_std,
                    c.explore_prob,
                    c.normalizations_per_step,
                    c.seed,
                    c.maximizer.name(),
                    lq::method_repr(g),
                    crate::python::systems::linear_quadratic::repr(&c.system),
                    g.steps_taken()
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
            Core::LinearQuadratic(g) => {
                let kw = lq::shared_kwargs(py, g)?;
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
fn set_a_or_q_matrices<const K: usize, P: PaperLearner<K>>(
    core: &mut Core<P>,
    name: &'static str,
    v: &Bound<'_, PyAny>,
) -> PyResult<()> {
    match core {
        Core::Paper(l) => {
            let (n, b) = (l.n_systems(), l.divergence_bound());
            let w = paper_weights_of(name, v, n, 3, b)?;
            for (j, src) in w.iter().enumerate() {
                l.batch_mut().weights_mut(P::W2 + j).copy_from_slice(src);
            }
            Ok(())
        }
        Core::LinearQuadratic(g) => lq::set_advantage_matrices(g, name, v),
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
        explore_prob=0.5, seed=0, maximizer=None, divergence_bound=None, *, system=None,
        method="direct", phi=None, mu=0.1, trace=0.01
    ))]
    #[pyo3(text_signature = "(n_systems=100, dt=None, gamma=None, alpha=1.0, \
        reward_noise_std=0.0, explore_prob=0.5, seed=0, maximizer=None, divergence_bound=None, \
        *, system=None, method='direct', phi=None, mu=0.1, trace=0.01)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = crate::python::args::n_systems)] n_systems: i128,
        #[pyo3(from_py_with = opt_dt_arg)] dt: Option<f64>,
        #[pyo3(from_py_with = opt_gamma_arg)] gamma: Option<f64>,
        #[pyo3(from_py_with = crate::python::args::alpha)] alpha: f64,
        #[pyo3(from_py_with = crate::python::args::reward_noise_std)] reward_noise_std: f64,
        #[pyo3(from_py_with = crate::python::args::explore_prob)] explore_prob: f64,
        #[pyo3(from_py_with = crate::python::args::seed)] seed: i128,
        #[pyo3(from_py_with = opt_maximizer_arg)] maximizer: Option<Reading>,
        #[pyo3(from_py_with = divergence_bound_arg)] divergence_bound: Option<f64>,
        system: Option<PyRef<'_, PyLinearQuadratic>>,
        method: &str,
        #[pyo3(from_py_with = lq::phi_arg)] phi: Option<lq::PhiArg>,
        #[pyo3(from_py_with = crate::python::args::mu)] mu: f64,
        #[pyo3(from_py_with = crate::python::args::trace)] trace: f64,
    ) -> PyResult<Self> {
        let method = lq::method_arg(method, phi, mu, trace)?;
        let core = if let Some(system) = system {
            check_system_args(dt, gamma, divergence_bound)?;
            let args = lq::Args {
                n_systems,
                system: &system,
                alpha,
                reward_noise_std,
                explore_prob,
                seed,
                maximizer: system_maximizer(maximizer),
                method,
            };
            Core::LinearQuadratic(lq::new(args, lq::Kind::QLearning)?)
        } else {
            paper_method(method)?;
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
            Core::LinearQuadratic(g) => return lq::update(g, x, u, reward, Some(x_next)),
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
                values(py, Q, l.q_value(&x, &u), |i| x_u(&x, &u, i))
            }
            Core::LinearQuadratic(g) => lq::advantage(py, Q, g, x, u),
        }
    }

    fn max_q_value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        match &*self.0.lock()? {
            Core::Paper(l) => {
                let x = array_arg("x", x, l.n_systems())?;
                values(py, Q_MAX, l.max_q_value(&x), |i| row_of("x", &x, 1, i))
            }
            Core::LinearQuadratic(g) => lq::advantage_ref(py, Q_MAX, g, x),
        }
    }

    /// Q's weights as matrices, Q(x, u) = z'Wq z with z = (x, u).
    #[getter]
    fn q_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        Ok(match &*self.0.lock()? {
            Core::Paper(l) => paper_matrices(py, &[l.w2(), l.w3(), l.w4()])?,
            Core::LinearQuadratic(g) => lq::advantage_matrices(py, g)?,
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
            Core::LinearQuadratic(g) => {
                let c = g.config();
                format!(
                    "QLearning(n_systems={}, alpha={}, reward_noise_std={}, explore_prob={}, \
                     seed={}, maximizer='{}'{}, system={}) after {} steps",
                    c.n_systems,
                    c.alpha,
                    c.reward_noise_std,
                    c.explore_prob,
                    c.seed,
                    c.maximizer.name(),
                    lq::method_repr(g),
                    crate::python::systems::linear_quadratic::repr(&c.system),
                    g.steps_taken()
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
            Core::LinearQuadratic(g) => Ok((PyTuple::empty(py), Some(lq::shared_kwargs(py, g)?))),
        }
    }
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
                    Core::LinearQuadratic(g) => g.save(),
                }
                .map_err(value_error)?;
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
                        (newobj_ex(py)?, args, state)
                    }
                })
            }
            fn __setstate__(&self, state: &Bound<'_, PyAny>) -> PyResult<()> {
                let saved = state_arg($name, state)?;
                let restored = match &mut *self.0.lock()? {
                    Core::Paper(l) => no_panic(|| l.restore(&saved))?,
                    Core::LinearQuadratic(g) => no_panic(|| g.restore(&saved))?,
                };
                restored.map_err(|e| restore_error($name, e))
            }
            #[pyo3(signature = (max_steps, tol=None, threads=Threads::Auto), text_signature = "($self, max_steps, tol=None, threads=None)")]
            fn learn(
                &self,
                py: Python<'_>,
                #[pyo3(from_py_with = crate::python::args::max_steps)] max_steps: i128,
                #[pyo3(from_py_with = crate::python::args::tol)] tol: Option<f64>,
                #[pyo3(from_py_with = crate::python::args::threads)] threads: Threads,
            ) -> PyResult<PyLearnResult> {
                let mut guard = self.0.lock()?;
                let l = match &mut *guard {
                    Core::Paper(l) => l,
                    Core::LinearQuadratic(g) => return lq::learn(py, g, max_steps, tol, threads),
                };
                let max_steps = int_arg("max_steps", max_steps, 0, u64::MAX)?;
                let tol = tol_arg(tol)?;
                l.check_more_steps(max_steps, "max_steps")
                    .map_err(value_error)?;
                let n = l.n_systems();
                let (steps, learned) = learn_loop(
                    py,
                    CHUNK_UPDATES,
                    n,
                    max_steps,
                    tol.is_some(),
                    None,
                    |py, s| py.detach(|| no_panic(|| l.learn_on(s, tol, threads))),
                )?;
                Ok(result(steps, learned, l.policy_error(), l.diverged()))
            }
            #[pyo3(signature = (x, explore=false))]
            fn act<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                #[pyo3(from_py_with = crate::python::args::explore)] explore: bool,
            ) -> PyResult<Bound<'py, PyAny>> {
                match &mut *self.0.lock()? {
                    Core::Paper(l) => {
                        let x = array_arg("x", x, l.n_systems())?;
                        Ok(array(py, l.act(&x, explore)).into_any())
                    }
                    Core::LinearQuadratic(g) => lq::act(py, g, x, explore),
                }
            }
            #[getter]
            fn policy_gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => array(py, l.policy_gains()).into_any(),
                    Core::LinearQuadratic(g) => lq::policy_gains(py, g)?,
                })
            }
            #[getter]
            fn policy_error(&self) -> PyResult<f64> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.policy_error(),
                    Core::LinearQuadratic(g) => g.policy_error(),
                })
            }
            #[getter]
            fn steps_taken(&self) -> PyResult<u64> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.steps_taken(),
                    Core::LinearQuadratic(g) => g.steps_taken(),
                })
            }
            #[getter]
            fn diverged<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<bool>>> {
                let flags = match &*self.0.lock()? {
                    Core::Paper(l) => l.diverged().to_vec(),
                    Core::LinearQuadratic(g) => g.diverged().to_vec(),
                };
                Ok(flags.into_pyarray(py))
            }
            #[getter]
            fn divergence_bound(&self) -> PyResult<Option<f64>> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.divergence_bound(),
                    Core::LinearQuadratic(_) => None,
                })
            }
            #[getter]
            fn maximizer(&self) -> PyResult<&'static str> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.config().maximizer.name(),
                    Core::LinearQuadratic(g) => g.config().maximizer.name(),
                })
            }
            #[getter]
            fn method(&self) -> PyResult<&'static str> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(_) => "direct",
                    Core::LinearQuadratic(g) => g.config().method.name(),
                })
            }
            #[getter]
            fn phi<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                match &*self.0.lock()? {
                    Core::Paper(_) => Ok(py.None().into_bound(py)),
                    Core::LinearQuadratic(g) => lq::phi_value(py, g),
                }
            }
            #[getter]
            fn mu(&self) -> PyResult<Option<f64>> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(_) => None,
                    Core::LinearQuadratic(g) => lq::auto_params(g).map(|p| p.0),
                })
            }
            #[getter]
            fn trace(&self) -> PyResult<Option<f64>> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(_) => None,
                    Core::LinearQuadratic(g) => lq::auto_params(g).map(|p| p.1),
                })
            }
            #[getter]
            fn phi_auto<'py>(
                &self,
                py: Python<'py>,
            ) -> PyResult<Option<Bound<'py, PyArray1<f64>>>> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(_) => None,
                    Core::LinearQuadratic(g) => lq::phi_auto(py, g),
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
                    Core::LinearQuadratic(g) => {
                        Some(PyLinearQuadratic((*g.config().system).clone()))
                    }
                })
            }
            #[getter]
            fn n_systems(&self) -> PyResult<usize> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.n_systems(),
                    Core::LinearQuadratic(g) => g.n_systems(),
                })
            }
            #[getter]
            fn dt(&self) -> PyResult<f64> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.config().dt,
                    Core::LinearQuadratic(g) => g.config().system.dt(),
                })
            }
            #[getter]
            fn gamma(&self) -> PyResult<f64> {
                Ok(match &*self.0.lock()? {
                    Core::Paper(l) => l.config().gamma,
                    Core::LinearQuadratic(g) => g.config().system.gamma(),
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
                        Core::LinearQuadratic(g) => g.config().$field,
                    })
                }
            )*
        }
    };
}

config_getters!(PyAdvantageUpdating: alpha: f64, reward_noise_std: f64, explore_prob: f64,
    seed: u64, beta: f64, omega: f64);
config_getters!(PyQLearning: alpha: f64, reward_noise_std: f64, explore_prob: f64, seed: u64);

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyAdvantageUpdating>()?;
    m.add_class::<PyQLearning>()?;
    m.add_class::<super::advantage_learning::PyAdvantageLearning>()?;
    Ok(())
}
