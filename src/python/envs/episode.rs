//! Bindings of the single environments (`crate::envs::episode`): `LQREnvCore`, the
//! paper's, and `LinearQuadraticEnvCore`, the n-dimensional one.

use std::sync::Arc;

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::super::systems::linear_quadratic::PyLinearQuadratic;
use super::super::{check_finite_scalar, value_error};
use super::{config_getters, episode_rng_state, episode_state_tuple, f64_array};
use crate::envs::{Env, EpisodeConfig};
use crate::systems::{LinearQuadratic, PaperSystem};

type F64s<'py> = Bound<'py, PyArray1<f64>>;

/// The state machine of one environment; `LQREnv` is its gymnasium face.
#[pyclass(name = "LQREnvCore", module = "advantage_updating._core")]
struct PyLqrEnvCore {
    env: Env<PaperSystem>,
    episode_time: Option<f64>,
}

impl PyLqrEnvCore {
    fn with_config<R>(&self, f: impl FnOnce(&EpisodeConfig<PaperSystem>) -> R) -> PyResult<R> {
        Ok(f(&self.env.config))
    }
}

#[pymethods]
impl PyLqrEnvCore {
    #[new]
    #[pyo3(signature = (dt, gamma, reward_noise_std, init_low, init_high, episode_time, x_bound, seed))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        dt: f64,
        gamma: f64,
        reward_noise_std: f64,
        init_low: f64,
        init_high: f64,
        episode_time: Option<f64>,
        x_bound: Option<f64>,
        seed: u64,
    ) -> PyResult<Self> {
        let config = EpisodeConfig::paper(
            dt,
            gamma,
            reward_noise_std,
            init_low,
            init_high,
            episode_time,
            x_bound,
            None,
        )
        .map_err(value_error)?;
        Ok(Self {
            env: Env::new(config, seed),
            episode_time,
        })
    }

    /// Restarts the generator from `seed`.
    fn seed(&mut self, seed: u64) {
        self.env.seed(seed);
    }

    /// Starts an episode; `x0` overrides the drawn initial state.
    #[pyo3(signature = (x0=None))]
    fn reset(&mut self, x0: Option<f64>) -> PyResult<f64> {
        if let Some(x) = x0 {
            check_finite_scalar("x0", x)?;
            if x.abs() > self.env.config.x_bound {
                return Err(PyValueError::new_err(format!(
                    "x0 must be in [-x_bound, x_bound] = [-{b}, {b}], got {x}",
                    b = self.env.config.x_bound
                )));
            }
        }
        Ok(self.env.reset(x0.as_ref().map(std::slice::from_ref))[0])
    }

    /// One step with action `u` (clipped to [-1, 1]): (x, reward, terminated, truncated).
    fn step(&mut self, u: f64) -> PyResult<(f64, f64, bool, bool)> {
        if !u.is_finite() {
            return Err(PyValueError::new_err(format!(
                "action must be finite, got {u}"
            )));
        }
        let s = self.env.step([u]);
        Ok((self.env.x()[0], s.reward, s.terminated, s.truncated))
    }

    #[getter]
    fn x(&self) -> f64 {
        self.env.x()[0]
    }
    #[getter]
    fn steps(&self) -> u64 {
        self.env.steps()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.env.system().dt()
    }
    #[getter]
    fn gamma(&self) -> f64 {
        self.env.system().gamma()
    }
    #[getter]
    fn step_discount(&self) -> f64 {
        self.env.system().step_discount()
    }

    fn __getnewargs__(&self) -> (f64, f64, f64, f64, f64, Option<f64>, f64, u64) {
        let c = &self.env.config;
        (
            c.system.dt(),
            c.system.gamma(),
            c.reward_noise_std,
            c.init_low,
            c.init_high,
            self.episode_time,
            c.x_bound,
            0,
        )
    }

    fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let ([x], steps, rng) = self.env.state();
        episode_state_tuple(py, x, steps, &rng)
    }

    fn __setstate__(&mut self, state: (f64, u64, Vec<u8>)) -> PyResult<()> {
        let (x, steps, rng) = state;
        let rng = episode_rng_state("LQREnvCore", rng)?;
        self.env.set_state(&[x], steps, rng).map_err(value_error)
    }
}

fn finite_vec(name: &str, v: &[f64], len: usize) -> PyResult<()> {
    if v.len() != len {
        return Err(PyValueError::new_err(format!(
            "{name} must have {len} entries, got {}",
            v.len()
        )));
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name} must be finite, got {x}"
        )));
    }
    Ok(())
}

/// The state machine of one n-dimensional environment; `LinearQuadraticEnv` is its
/// gymnasium face.
#[pyclass(name = "LinearQuadraticEnvCore", module = "advantage_updating._core")]
struct PyLinearQuadraticEnvCore {
    env: Env<Arc<LinearQuadratic>>,
    episode_time: Option<f64>,
}

impl PyLinearQuadraticEnvCore {
    fn with_config<R>(
        &self,
        f: impl FnOnce(&EpisodeConfig<Arc<LinearQuadratic>>) -> R,
    ) -> PyResult<R> {
        Ok(f(&self.env.config))
    }
}

#[pymethods]
impl PyLinearQuadraticEnvCore {
    #[new]
    #[pyo3(signature = (system, reward_noise_std, init_low, init_high, episode_time, x_bound, seed))]
    fn new(
        system: PyRef<'_, PyLinearQuadratic>,
        reward_noise_std: f64,
        init_low: f64,
        init_high: f64,
        episode_time: Option<f64>,
        x_bound: Option<f64>,
        seed: u64,
    ) -> PyResult<Self> {
        let config = EpisodeConfig::new(
            Arc::new(system.0.clone()),
            reward_noise_std,
            init_low,
            init_high,
            episode_time,
            x_bound,
            None,
        )
        .map_err(value_error)?;
        Ok(Self {
            env: Env::new(config, seed),
            episode_time,
        })
    }

    fn seed(&mut self, seed: u64) {
        self.env.seed(seed);
    }

    /// Starts an episode; `x0` (n numbers) overrides the drawn initial state.
    #[pyo3(signature = (x0=None))]
    fn reset<'py>(&mut self, py: Python<'py>, x0: Option<Vec<f64>>) -> PyResult<F64s<'py>> {
        if let Some(x) = &x0 {
            finite_vec("options['x0']", x, self.env.config.n_states())?;
            let b = self.env.config.x_bound;
            if let Some(v) = x.iter().find(|v| v.abs() > b) {
                return Err(PyValueError::new_err(format!(
                    "options['x0'] must be in [-x_bound, x_bound] = [-{b}, {b}] in every \
                     coordinate, got {v}"
                )));
            }
        }
        Ok(f64_array(py, self.env.reset(x0.as_deref())))
    }

    /// One step with action `u` (m numbers, clipped to [-1, 1]):
    /// (x, reward, terminated, truncated).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        u: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(F64s<'py>, f64, bool, bool)> {
        let u = u.as_array();
        let u: Vec<f64> = u.iter().copied().collect();
        finite_vec("action", &u, self.env.config.n_actions())?;
        let s = self.env.step(u);
        Ok((
            f64_array(py, self.env.x()),
            s.reward,
            s.terminated,
            s.truncated,
        ))
    }

    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> F64s<'py> {
        f64_array(py, self.env.x())
    }
    #[getter]
    fn steps(&self) -> u64 {
        self.env.steps()
    }
    #[getter]
    fn system(&self) -> PyLinearQuadratic {
        PyLinearQuadratic((**self.env.system()).clone())
    }

    #[allow(clippy::type_complexity)]
    fn __getnewargs__(&self) -> (PyLinearQuadratic, f64, f64, f64, Option<f64>, f64, u64) {
        let c = &self.env.config;
        (
            PyLinearQuadratic((*c.system).clone()),
            c.reward_noise_std,
            c.init_low,
            c.init_high,
            self.episode_time,
            c.x_bound,
            0,
        )
    }

    fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let (x, steps, rng) = self.env.state();
        episode_state_tuple(py, x, steps, &rng)
    }

    fn __setstate__(&mut self, state: (Vec<f64>, u64, Vec<u8>)) -> PyResult<()> {
        let (x, steps, rng) = state;
        let rng = episode_rng_state("LinearQuadraticEnvCore", rng)?;
        self.env.set_state(&x, steps, rng).map_err(value_error)
    }
}

config_getters!(PyLqrEnvCore, PyLinearQuadraticEnvCore);

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLqrEnvCore>()?;
    m.add_class::<PyLinearQuadraticEnvCore>()?;
    Ok(())
}

super::super::pickle_by_newargs!(PyLqrEnvCore, PyLinearQuadraticEnvCore);
