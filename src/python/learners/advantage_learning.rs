//! The class `AdvantageLearning` (Baird 1995; Harmon and Baird 1996): the n-dimensional
//! learners of a `LinearQuadratic` system with one function A(x, u), through the same
//! `linear_quadratic` half as `AdvantageUpdating(system=...)` and `QLearning(system=...)`.
//! It has no 1-D core (the paper has no advantage learning), so every method is that half's.

use numpy::{IntoPyArray, PyArray1, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::common::{PyLearnResult, newobj_ex, restore_error, state_arg, state_tuple};
use super::linear_quadratic as lq;
use super::paper::opt_maximizer_arg;
use crate::learners::Batched;
use crate::learners::Reading;
use crate::learners::Threads;
use crate::learners::linear_quadratic::Learners;
use crate::python::systems::linear_quadratic::PyLinearQuadratic;
use crate::python::{Guarded, no_panic, value_error};

const NAME: &str = "AdvantageLearning";

/// `n_systems` independent advantage learners (see the stub for the docs).
#[pyclass(
    frozen,
    name = "AdvantageLearning",
    module = "advantage_updating._core"
)]
pub(super) struct PyAdvantageLearning(Guarded<Learners>);

#[pymethods]
impl PyAdvantageLearning {
    #[new]
    #[pyo3(signature = (
        n_systems=100, *, system, k=1.0, alpha=1.0, explore_prob=0.5, reward_noise_std=0.0,
        seed=0, maximizer=Some(Reading::Linear), method="direct", phi=None, mu=0.1, trace=0.01
    ))]
    #[pyo3(
        text_signature = "(n_systems=100, *, system, k=1.0, alpha=1.0, explore_prob=0.5, \
        reward_noise_std=0.0, seed=0, maximizer='linear', method='direct', phi=None, mu=0.1, \
        trace=0.01)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = crate::python::args::n_systems)] n_systems: i128,
        system: PyRef<'_, PyLinearQuadratic>,
        #[pyo3(from_py_with = crate::python::args::k)] k: f64,
        #[pyo3(from_py_with = crate::python::args::alpha)] alpha: f64,
        #[pyo3(from_py_with = crate::python::args::explore_prob)] explore_prob: f64,
        #[pyo3(from_py_with = crate::python::args::reward_noise_std)] reward_noise_std: f64,
        #[pyo3(from_py_with = crate::python::args::seed)] seed: i128,
        #[pyo3(from_py_with = opt_maximizer_arg)] maximizer: Option<Reading>,
        method: &str,
        #[pyo3(from_py_with = lq::phi_arg)] phi: Option<lq::PhiArg>,
        #[pyo3(from_py_with = crate::python::args::mu)] mu: f64,
        #[pyo3(from_py_with = crate::python::args::trace)] trace: f64,
    ) -> PyResult<Self> {
        let args = lq::Args {
            n_systems,
            system: &system,
            alpha,
            reward_noise_std,
            explore_prob,
            seed,
            maximizer: maximizer.unwrap_or(Reading::Linear),
            method: lq::method_arg(method, phi, mu, trace)?,
        };
        let l = lq::new(args, lq::Kind::AdvantageLearning(k))?;
        Ok(Self(Guarded::new(NAME, l)))
    }

    #[pyo3(signature = (max_steps, tol=None, threads=Threads::Auto), text_signature = "($self, max_steps, tol=None, threads=None)")]
    fn learn(
        &self,
        py: Python<'_>,
        #[pyo3(from_py_with = crate::python::args::max_steps)] max_steps: i128,
        #[pyo3(from_py_with = crate::python::args::tol)] tol: Option<f64>,
        #[pyo3(from_py_with = crate::python::args::threads)] threads: Threads,
    ) -> PyResult<PyLearnResult> {
        lq::learn(py, &mut *self.0.lock()?, max_steps, tol, threads)
    }

    fn update(
        &self,
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        x_next: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        lq::update(&mut *self.0.lock()?, x, u, reward, Some(x_next))
    }

    #[pyo3(signature = (x, explore=false))]
    fn act<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        #[pyo3(from_py_with = crate::python::args::explore)] explore: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        lq::act(py, &mut *self.0.lock()?, x, explore)
    }

    /// A(x, u) = z'Wa z.
    fn advantage<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        lq::advantage(py, super::classes::A, &*self.0.lock()?, x, u)
    }

    /// V(x) = A_max(x) = A(x, u*(x)), at the learner's greedy action.
    fn value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        lq::advantage_ref(py, "the value V(x) = max_u A(x, u)", &*self.0.lock()?, x)
    }

    #[getter]
    fn advantage_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        lq::advantage_matrices(py, &*self.0.lock()?)
    }
    #[setter]
    fn set_advantage_matrices(&self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        lq::set_advantage_matrices(&mut *self.0.lock()?, "advantage_matrices", v)
    }

    #[getter]
    fn policy_gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        lq::policy_gains(py, &*self.0.lock()?)
    }
    #[getter]
    fn policy_error(&self) -> PyResult<f64> {
        Ok(self.0.lock()?.policy_error())
    }
    #[getter]
    fn steps_taken(&self) -> PyResult<u64> {
        Ok(self.0.lock()?.steps_taken())
    }
    #[getter]
    fn diverged<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<bool>>> {
        Ok(self.0.lock()?.diverged().to_vec().into_pyarray(py))
    }
    #[getter]
    fn n_systems(&self) -> PyResult<usize> {
        Ok(self.0.lock()?.n_systems())
    }
    #[getter]
    fn system(&self) -> PyResult<PyLinearQuadratic> {
        Ok(PyLinearQuadratic((*self.0.lock()?.config().system).clone()))
    }
    #[getter]
    fn dt(&self) -> PyResult<f64> {
        Ok(self.0.lock()?.config().system.dt())
    }
    #[getter]
    fn gamma(&self) -> PyResult<f64> {
        Ok(self.0.lock()?.config().system.gamma())
    }
    #[getter]
    fn k(&self) -> PyResult<f64> {
        Ok(self.0.lock()?.config().k)
    }
    #[getter]
    fn alpha(&self) -> PyResult<f64> {
        Ok(self.0.lock()?.config().alpha)
    }
    #[getter]
    fn explore_prob(&self) -> PyResult<f64> {
        Ok(self.0.lock()?.config().explore_prob)
    }
    #[getter]
    fn reward_noise_std(&self) -> PyResult<f64> {
        Ok(self.0.lock()?.config().reward_noise_std)
    }
    #[getter]
    fn seed(&self) -> PyResult<u64> {
        Ok(self.0.lock()?.config().seed)
    }
    #[getter]
    fn maximizer(&self) -> PyResult<&'static str> {
        Ok(self.0.lock()?.config().maximizer.name())
    }
    #[getter]
    fn method(&self) -> PyResult<&'static str> {
        Ok(self.0.lock()?.config().method.name())
    }
    #[getter]
    fn phi<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        lq::phi_value(py, &*self.0.lock()?)
    }
    #[getter]
    fn mu(&self) -> PyResult<Option<f64>> {
        Ok(lq::auto_params(&*self.0.lock()?).map(|p| p.0))
    }
    #[getter]
    fn trace(&self) -> PyResult<Option<f64>> {
        Ok(lq::auto_params(&*self.0.lock()?).map(|p| p.1))
    }
    #[getter]
    fn phi_auto<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray1<f64>>>> {
        Ok(lq::phi_auto(py, &*self.0.lock()?))
    }

    fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let saved = self.0.lock()?.save().map_err(value_error)?;
        state_tuple(py, &saved)
    }
    fn __setstate__(&self, state: &Bound<'_, PyAny>) -> PyResult<()> {
        let saved = state_arg(NAME, state)?;
        let mut l = self.0.lock()?;
        no_panic(|| l.restore(&saved))?.map_err(|e| restore_error(NAME, e))
    }
    /// Pickling by keyword arguments (`system` is keyword-only) and state.
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let this = slf.get();
        let state = this.__getstate__(py)?;
        let kw = {
            let l = this.0.lock()?;
            let kw = lq::shared_kwargs(py, &l)?;
            kw.set_item("k", l.config().k)?;
            kw
        };
        let args = (slf.get_type(), PyTuple::empty(py), kw).into_pyobject(py)?;
        Ok((newobj_ex(py)?, args, state))
    }

    fn __repr__(&self) -> PyResult<String> {
        let g = self.0.lock()?;
        let c = g.config();
        Ok(format!(
            "AdvantageLearning(n_systems={}, k={}, alpha={}, reward_noise_std={}, \
             explore_prob={}, seed={}, maximizer='{}'{}, system={}) after {} steps",
            c.n_systems,
            c.k,
            c.alpha,
            c.reward_noise_std,
            c.explore_prob,
            c.seed,
            c.maximizer.name(),
            lq::method_repr(&g),
            crate::python::systems::linear_quadratic::repr(&c.system),
            g.steps_taken()
        ))
    }
}
