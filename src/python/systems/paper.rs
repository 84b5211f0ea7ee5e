//! Bindings of the paper's system in closed form (`crate::systems::paper`).

use pyo3::prelude::*;

use crate::python::{map1, map2, value_error};
use crate::systems::{self, OptimalSolution, PaperSystem};

/// I_k = Int_0^dt tau^k gamma^tau dtau for k = 0, 1, 2 (the integrals of eq. 18).
#[pyfunction]
fn discount_integrals(
    #[pyo3(from_py_with = crate::python::args::dt)] dt: f64,
    #[pyo3(from_py_with = crate::python::args::gamma)] gamma: f64,
) -> PyResult<(f64, f64, f64)> {
    let [a, b, c] = systems::discount_integrals(dt, gamma).map_err(value_error)?;
    Ok((a, b, c))
}

/// The exact step: (x + dt u, R_dt(x, u)) (eq. 18), broadcast over x and u.
#[pyfunction]
fn lqr_step<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::python::args::dt)] dt: f64,
    #[pyo3(from_py_with = crate::python::args::gamma)] gamma: f64,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let model = PaperSystem::new(dt, gamma).map_err(value_error)?;
    Ok((
        map2(py, "the next state x + dt u", x, u, |x, u| {
            model.step(x, u).0
        })?,
        map2(py, "the reward R_dt(x, u)", x, u, |x, u| model.reward(x, u))?,
    ))
}

/// The exact optimal solution for one (dt, gamma) (eq. 20-23).
#[pyclass(name = "LQRSolution", module = "advantage_updating._core", frozen, eq)]
#[derive(PartialEq)]
struct PyLqrSolution(OptimalSolution);

#[pymethods]
impl PyLqrSolution {
    #[new]
    #[pyo3(signature = (dt, gamma))]
    fn new(
        #[pyo3(from_py_with = crate::python::args::dt)] dt: f64,
        #[pyo3(from_py_with = crate::python::args::gamma)] gamma: f64,
    ) -> PyResult<Self> {
        OptimalSolution::new(dt, gamma)
            .map(Self)
            .map_err(value_error)
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.0.dt
    }
    #[getter]
    fn gamma(&self) -> f64 {
        self.0.gamma
    }
    #[getter]
    fn k1(&self) -> f64 {
        self.0.k1
    }
    #[getter]
    fn k2(&self) -> f64 {
        self.0.k2
    }
    #[getter]
    fn k3(&self) -> f64 {
        self.0.k3
    }

    fn policy<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let s = self.0;
        map1(py, "the policy -k1 x", x, move |x| s.policy(x))
    }

    fn value<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let s = self.0;
        map1(py, "the value V*(x)", x, move |x| s.value(x))
    }

    fn advantage<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let s = self.0;
        map2(py, "the advantage A*(x, u)", x, u, move |x, u| {
            s.advantage(x, u)
        })
    }

    fn q_value<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let s = self.0;
        map2(py, "the Q value Q*(x, u)", x, u, move |x, u| {
            s.q_value(x, u)
        })
    }

    fn __getnewargs__(&self) -> (f64, f64) {
        (self.0.dt, self.0.gamma)
    }

    fn __repr__(&self) -> String {
        let s = &self.0;
        format!(
            "LQRSolution(dt={}, gamma={}): k1={}, k2={}, k3={}",
            s.dt, s.gamma, s.k1, s.k2, s.k3
        )
    }
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("DT_MAX", systems::DT_MAX)?;
    m.add_function(wrap_pyfunction!(discount_integrals, m)?)?;
    m.add_function(wrap_pyfunction!(lqr_step, m)?)?;
    m.add_class::<PyLqrSolution>()?;
    Ok(())
}
