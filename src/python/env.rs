//! Bindings of the environment's state machine (`crate::env`).

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use super::{check_finite_scalar, value_error};
use crate::env::{EnvConfig, LqrEnv};

/// The state machine of one environment; `LQREnv` is its gymnasium face.
#[pyclass(name = "LQREnvCore", module = "advantage_updating._core")]
struct PyLqrEnvCore {
    env: LqrEnv,
    episode_time: Option<f64>,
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
        let config = EnvConfig::new(
            dt,
            gamma,
            reward_noise_std,
            init_low,
            init_high,
            episode_time,
            x_bound,
        )
        .map_err(value_error)?;
        Ok(Self {
            env: LqrEnv::new(config, seed),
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
        Ok(self.env.reset(x0))
    }

    /// One step with action `u` (clipped to [-1, 1]): (x, reward, terminated, truncated).
    fn step(&mut self, u: f64) -> PyResult<(f64, f64, bool, bool)> {
        if !u.is_finite() {
            return Err(PyValueError::new_err(format!(
                "action must be finite, got {u}"
            )));
        }
        let s = self.env.step(u);
        Ok((s.x, s.reward, s.terminated, s.truncated))
    }

    #[getter]
    fn x(&self) -> f64 {
        self.env.x()
    }
    #[getter]
    fn steps(&self) -> u64 {
        self.env.steps()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.env.config.dt
    }
    #[getter]
    fn gamma(&self) -> f64 {
        self.env.config.gamma
    }
    #[getter]
    fn reward_noise_std(&self) -> f64 {
        self.env.config.reward_noise_std
    }
    #[getter]
    fn init_range(&self) -> (f64, f64) {
        (self.env.config.init_low, self.env.config.init_high)
    }
    #[getter]
    fn episode_time(&self) -> Option<f64> {
        self.episode_time
    }
    #[getter]
    fn max_episode_steps(&self) -> Option<u64> {
        self.env.config.max_episode_steps
    }
    #[getter]
    fn x_bound(&self) -> f64 {
        self.env.config.x_bound
    }
    #[getter]
    fn step_discount(&self) -> f64 {
        self.env.model().step_discount()
    }

    fn __getnewargs__(&self) -> (f64, f64, f64, f64, f64, Option<f64>, f64, u64) {
        let c = &self.env.config;
        (
            c.dt,
            c.gamma,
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
        (x, steps, PyBytes::new(py, &rng)).into_pyobject(py)
    }

    fn __setstate__(&mut self, state: (f64, u64, Vec<u8>)) -> PyResult<()> {
        let (x, steps, rng) = state;
        let rng: [u8; 32] = rng
            .try_into()
            .map_err(|_| PyTypeError::new_err("LQREnvCore state: rng state must be 32 bytes"))?;
        self.env.set_state(x, steps, rng).map_err(value_error)
    }
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLqrEnvCore>()?;
    Ok(())
}

super::pickle_by_newargs!(PyLqrEnvCore);
