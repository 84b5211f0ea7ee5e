//! Bindings of the n-dimensional learners (`crate::general_learners`).

use std::sync::Arc;

use numpy::{IntoPyArray, PyArray1, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use super::linear_quadratic::PyLinearQuadratic;
use super::{Guarded, value_error};
use crate::general_learners::{
    Algorithm, GeneralConfig, GeneralLearners, Maximizer, matrix_of, n_weights,
};
use crate::learners::Stop;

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
) -> PyResult<Py<PyAny>> {
    let max_steps = u64::try_from(max_steps).map_err(|_| {
        PyValueError::new_err(format!(
            "max_steps must be an integer >= 0, got {max_steps}"
        ))
    })?;
    let updates = if l.has_column_kernel() {
        COLUMN_CHUNK_UPDATES
    } else {
        CHUNK_UPDATES
    };
    let chunk = (updates / l.n_systems() as u64).max(1);
    let mut done = 0;
    let mut learned = false;
    while done < max_steps {
        let (steps, stop) = py
            .detach(|| super::no_panic(|| l.learn(chunk.min(max_steps - done), tol)))?
            .map_err(value_error)?;
        done += steps;
        match stop {
            Some(Stop::Learned) => {
                learned = true;
                break;
            }
            Some(Stop::Diverged) => break,
            None => {}
        }
        py.check_signals()?;
    }
    let n_diverged = l.diverged().iter().filter(|&&d| d).count();
    let cls = py
        .import("advantage_updating._core")?
        .getattr("LearnResult")?;
    Ok(cls
        .call1((done, learned, l.policy_error(), n_diverged > 0, n_diverged))?
        .unbind())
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

macro_rules! shared_methods {
    ($t:ident) => {
        #[pymethods]
        impl $t {
            /// Runs the protocol for up to `max_steps` time steps; with `tol`, stops at the
            /// first step at which mean ||K_hat - K||_F < tol or a system diverged.
            #[pyo3(signature = (max_steps, tol=None))]
            fn learn(
                &self,
                py: Python<'_>,
                #[pyo3(from_py_with = super::args::max_steps)] max_steps: i128,
                #[pyo3(from_py_with = super::args::tol)] tol: Option<f64>,
            ) -> PyResult<Py<PyAny>> {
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
            #[getter]
            fn seed(&self) -> PyResult<u64> {
                let l = self.0.lock()?;
                Ok(l.config().seed)
            }
            #[getter]
            fn alpha(&self) -> PyResult<f64> {
                let l = self.0.lock()?;
                Ok(l.config().alpha)
            }
            #[getter]
            fn reward_noise_std(&self) -> PyResult<f64> {
                let l = self.0.lock()?;
                Ok(l.config().reward_noise_std)
            }
            #[getter]
            fn explore_prob(&self) -> PyResult<f64> {
                let l = self.0.lock()?;
                Ok(l.config().explore_prob)
            }
            /// "linear" or "box": the reading of the maximum over actions.
            #[getter]
            fn maximizer(&self) -> PyResult<&'static str> {
                let l = self.0.lock()?;
                Ok(match l.config().maximizer {
                    Maximizer::Linear => "linear",
                    Maximizer::Box => "box",
                })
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
        let config = GeneralConfig {
            algorithm: Algorithm::AdvantageUpdating,
            n_systems: usize_arg("n_systems", n_systems, 1)?,
            system: Arc::new(system.0.clone()),
            alpha,
            beta,
            omega,
            reward_noise_std,
            explore_prob,
            normalizations_per_step: usize_arg(
                "normalizations_per_step",
                normalizations_per_step,
                0,
            )?,
            seed: seed_arg(seed)?,
            maximizer: maximizer_arg(maximizer)?,
        };
        GeneralLearners::new(config)
            .map(|l| Self(Guarded::new("LQAdvantageUpdating", l)))
            .map_err(value_error)
    }

    /// The value weights as matrices: V(x) = x'Wv x, (n_systems, n, n).
    #[getter]
    fn value_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let l = self.0.lock()?;
        Ok(matrices(py, l.wv(), l.config().system.n_states()))
    }
    /// The advantage weights as matrices: A(x, u) = z'Wa z, (n_systems, n + m, n + m).
    #[getter]
    fn advantage_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let l = self.0.lock()?;
        let s = &l.config().system;
        Ok(matrices(py, l.wa(), s.n_states() + s.n_actions()))
    }
    #[getter]
    fn beta(&self) -> PyResult<f64> {
        let l = self.0.lock()?;
        Ok(l.config().beta)
    }
    #[getter]
    fn omega(&self) -> PyResult<f64> {
        let l = self.0.lock()?;
        Ok(l.config().omega)
    }
    #[getter]
    fn normalizations_per_step(&self) -> PyResult<usize> {
        let l = self.0.lock()?;
        Ok(l.config().normalizations_per_step)
    }
    fn __repr__(&self) -> PyResult<String> {
        let l = self.0.lock()?;
        Ok(format!(
            "LQAdvantageUpdating(n_systems={}, system={}, steps={})",
            l.n_systems(),
            repr_system(&l),
            l.steps()
        ))
    }
}
shared_methods!(PyLqAdvantageUpdating);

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
        let config = GeneralConfig {
            algorithm: Algorithm::QLearning,
            n_systems: usize_arg("n_systems", n_systems, 1)?,
            system: Arc::new(system.0.clone()),
            alpha,
            beta: 1.0,
            omega: 1.0,
            reward_noise_std,
            explore_prob,
            normalizations_per_step: 0,
            seed: seed_arg(seed)?,
            maximizer: maximizer_arg(maximizer)?,
        };
        GeneralLearners::new(config)
            .map(|l| Self(Guarded::new("LQQLearning", l)))
            .map_err(value_error)
    }

    /// The Q weights as matrices: Q(x, u) = z'Wq z, (n_systems, n + m, n + m).
    #[getter]
    fn q_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let l = self.0.lock()?;
        let s = &l.config().system;
        Ok(matrices(py, l.wa(), s.n_states() + s.n_actions()))
    }
    fn __repr__(&self) -> PyResult<String> {
        let l = self.0.lock()?;
        Ok(format!(
            "LQQLearning(n_systems={}, system={}, steps={})",
            l.n_systems(),
            repr_system(&l),
            l.steps()
        ))
    }
}
shared_methods!(PyLqQLearning);

fn repr_system(l: &GeneralLearners) -> String {
    let s = &l.config().system;
    format!(
        "LinearQuadratic(n_states={}, n_actions={}, dt={}, gamma={})",
        s.n_states(),
        s.n_actions(),
        s.dt(),
        s.gamma()
    )
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLqAdvantageUpdating>()?;
    m.add_class::<PyLqQLearning>()?;
    Ok(())
}
