//! Bindings of the n-dimensional environments (`crate::lq_env`).

use std::sync::Arc;

use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use super::systems::linear_quadratic::PyLinearQuadratic;
use super::value_error;
use super::vector_env::{StateTuple, state_of, state_tuple, vec_env_error};
use crate::lq_env::{LqEnvConfig, LqEnvState, LqStepOutput, VecLqEnv};
use crate::vector_env::AutoresetMode;

/// From this many sub-environments on, a step runs with the GIL released.
const DETACH_MIN_ENVS: usize = 1 << 10;

type F64s<'py> = Bound<'py, PyArray1<f64>>;

/// Actions as agents send them: float32 or float64, one row per sub-environment.
#[derive(FromPyObject)]
enum Actions<'py> {
    F32(PyReadonlyArray2<'py, f32>),
    F64(PyReadonlyArray2<'py, f64>),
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
struct PyLqEnvCore {
    config: LqEnvConfig,
    env: LqEnvState,
    episode_time: Option<f64>,
}

#[pymethods]
impl PyLqEnvCore {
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
        let config = LqEnvConfig::new(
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
            env: LqEnvState::new(&config, seed),
            config,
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
            finite_vec("options['x0']", x, self.config.n_states())?;
            let b = self.config.x_bound;
            if let Some(v) = x.iter().find(|v| v.abs() > b) {
                return Err(PyValueError::new_err(format!(
                    "options['x0'] must be in [-x_bound, x_bound] = [-{b}, {b}] in every \
                     coordinate, got {v}"
                )));
            }
        }
        self.env.reset(&self.config, x0.as_deref());
        Ok(self.env.x().to_vec().into_pyarray(py))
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
        finite_vec("action", &u, self.config.n_actions())?;
        let s = self.env.step(&self.config, u.into_iter());
        Ok((
            self.env.x().to_vec().into_pyarray(py),
            s.reward,
            s.terminated,
            s.truncated,
        ))
    }

    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> F64s<'py> {
        self.env.x().to_vec().into_pyarray(py)
    }
    #[getter]
    fn steps(&self) -> u64 {
        self.env.steps()
    }
    #[getter]
    fn system(&self) -> PyLinearQuadratic {
        PyLinearQuadratic((*self.config.system).clone())
    }
    #[getter]
    fn reward_noise_std(&self) -> f64 {
        self.config.reward_noise_std
    }
    #[getter]
    fn init_range(&self) -> (f64, f64) {
        (self.config.init_low, self.config.init_high)
    }
    #[getter]
    fn episode_time(&self) -> Option<f64> {
        self.episode_time
    }
    #[getter]
    fn max_episode_steps(&self) -> Option<u64> {
        self.config.max_episode_steps
    }
    #[getter]
    fn x_bound(&self) -> f64 {
        self.config.x_bound
    }

    #[allow(clippy::type_complexity)]
    fn __getnewargs__(&self) -> (PyLinearQuadratic, f64, f64, f64, Option<f64>, f64, u64) {
        let c = &self.config;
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
        (x, steps, PyBytes::new(py, &rng)).into_pyobject(py)
    }

    fn __setstate__(&mut self, state: (Vec<f64>, u64, Vec<u8>)) -> PyResult<()> {
        let (x, steps, rng) = state;
        let rng: [u8; 32] = rng.try_into().map_err(|_| {
            PyTypeError::new_err("LinearQuadraticEnvCore state: rng state must be 32 bytes")
        })?;
        self.env
            .set_state(&x, steps, self.config.max_episode_steps, rng)
            .map_err(value_error)
    }
}

/// The state machine of `num_envs` n-dimensional environments; `LinearQuadraticVectorEnv`
/// is its gymnasium face.
#[pyclass(
    frozen,
    name = "LinearQuadraticVectorEnvCore",
    module = "advantage_updating._core"
)]
struct PyVecLqEnvCore {
    env: super::Guarded<VecLqEnv>,
    episode_time: Option<f64>,
}

#[pymethods]
impl PyVecLqEnvCore {
    #[new]
    #[pyo3(signature = (num_envs, system, reward_noise_std, init_low, init_high, episode_time, x_bound, max_episode_steps, autoreset_mode, seed))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        system: PyRef<'_, PyLinearQuadratic>,
        reward_noise_std: f64,
        init_low: f64,
        init_high: f64,
        episode_time: Option<f64>,
        x_bound: Option<f64>,
        max_episode_steps: Option<u64>,
        autoreset_mode: &str,
        seed: u64,
    ) -> PyResult<Self> {
        let config = LqEnvConfig::new(
            Arc::new(system.0.clone()),
            reward_noise_std,
            init_low,
            init_high,
            episode_time,
            x_bound,
            max_episode_steps,
        )
        .map_err(value_error)?;
        let mode = AutoresetMode::from_name(autoreset_mode).map_err(value_error)?;
        Ok(Self {
            env: super::Guarded::new(
                "LinearQuadraticVectorEnv",
                VecLqEnv::new(config, num_envs, mode, seed).map_err(value_error)?,
            ),
            episode_time,
        })
    }

    /// The constructor's arguments, for pickling (the state then restores the generators).
    #[allow(clippy::type_complexity)]
    fn __getnewargs__(
        &self,
    ) -> PyResult<(
        usize,
        PyLinearQuadratic,
        f64,
        f64,
        f64,
        Option<f64>,
        Option<f64>,
        Option<u64>,
        &'static str,
        u64,
    )> {
        let env = self.env.lock()?;
        let c = env.config();
        Ok((
            env.num_envs(),
            PyLinearQuadratic((*c.system).clone()),
            c.reward_noise_std,
            c.init_low,
            c.init_high,
            self.episode_time,
            Some(c.x_bound),
            c.max_episode_steps,
            env.mode().name(),
            0,
        ))
    }

    /// (x, steps, status, generators, threads) as `LQRVectorEnvCore`'s, x with n
    /// coordinates per sub-environment.
    fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        state_tuple(py, &self.env.lock()?.save())
    }

    /// Restores a `__getstate__`, all or nothing, with the checks of constructed state.
    fn __setstate__(&self, state: StateTuple) -> PyResult<()> {
        self.env
            .lock()?
            .restore(&state_of(state))
            .map_err(value_error)
    }

    /// Restarts the generator of each sub-environment i with `mask[i]` from `seeds[i]`.
    fn seed(&self, seeds: PyReadonlyArray1<u64>, mask: PyReadonlyArray1<bool>) -> PyResult<()> {
        let mut env = self.env.lock()?;
        let (seeds, mask) = (seeds.as_array(), mask.as_array());
        let n = env.num_envs();
        if seeds.len() != n || mask.len() != n {
            return Err(PyValueError::new_err(format!(
                "seeds and mask must have one entry per sub-environment ({n}), got {} and {}",
                seeds.len(),
                mask.len()
            )));
        }
        for i in 0..n {
            if mask[i] {
                env.seed(i, seeds[i]);
            }
        }
        Ok(())
    }

    /// Resets the sub-environments in `mask` (all without one), from the rows of `x0`
    /// where given: (observations, float64 states), both (num_envs, n).
    #[pyo3(signature = (mask=None, x0=None))]
    #[allow(clippy::type_complexity)]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
        x0: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f64>>)> {
        let mut env = self.env.lock()?;
        let (num, n) = (env.num_envs(), env.config().n_states());
        let mask_v: Option<Vec<bool>> = mask.map(|m| m.as_array().to_vec());
        let x0_v: Option<Vec<f64>> = x0.map(|a| a.as_array().iter().copied().collect());
        let mut x = vec![0.0; num * n];
        env.reset(mask_v.as_deref(), x0_v.as_deref(), &mut x)
            .map_err(|e| vec_env_error(py, e))?;
        let b = env.obs_bound();
        let config = env.config();
        let obs: Vec<f32> = x.iter().map(|&v| config.observation(b, v)).collect();
        let obs = numpy::ndarray::Array2::from_shape_vec((num, n), obs).expect("shape");
        let x = numpy::ndarray::Array2::from_shape_vec((num, n), x).expect("shape");
        Ok((obs.into_pyarray(py), x.into_pyarray(py)))
    }

    /// One step of every sub-environment with the rows of `actions` (num_envs, m):
    /// (obs, x, reward, terminated, truncated, final_obs, final_x), the finals in SameStep
    /// mode only (None otherwise).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: Actions<'py>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray2<f64>>,
        F64s<'py>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Option<Bound<'py, PyArray2<f32>>>,
        Option<Bound<'py, PyArray2<f64>>>,
    )> {
        let mut env = self.env.lock()?;
        let (num, n) = (env.num_envs(), env.config().n_states());
        let mut obs = vec![0f32; num * n];
        let mut x = vec![0.0; num * n];
        let mut reward = vec![0.0; num];
        let mut terminated = vec![false; num];
        let mut truncated = vec![false; num];
        let same_step = env.mode() == AutoresetMode::SameStep;
        let mut final_obs = vec![0f32; if same_step { num * n } else { 0 }];
        let mut final_x = vec![0.0; if same_step { num * n } else { 0 }];
        {
            let out = LqStepOutput {
                obs: &mut obs,
                x: &mut x,
                reward: &mut reward,
                terminated: &mut terminated,
                truncated: &mut truncated,
                final_x: same_step.then_some(&mut final_x[..]),
                final_obs: same_step.then_some(&mut final_obs[..]),
            };
            let env = &mut *env;
            let detach = num >= DETACH_MIN_ENVS;
            match &actions {
                Actions::F32(a) => {
                    let a = a.as_slice()?;
                    if detach {
                        py.detach(|| super::no_panic(|| env.step(a, out)))
                    } else {
                        super::no_panic(|| env.step(a, out))
                    }?
                }
                Actions::F64(a) => {
                    let a = a.as_slice()?;
                    if detach {
                        py.detach(|| super::no_panic(|| env.step(a, out)))
                    } else {
                        super::no_panic(|| env.step(a, out))
                    }?
                }
            }
            .map_err(|e| vec_env_error(py, e))?;
        }
        let rows = |v: Vec<f64>| {
            numpy::ndarray::Array2::from_shape_vec((num, n), v)
                .expect("shape")
                .into_pyarray(py)
        };
        let rows32 = |v: Vec<f32>| {
            numpy::ndarray::Array2::from_shape_vec((num, n), v)
                .expect("shape")
                .into_pyarray(py)
        };
        Ok((
            rows32(obs),
            rows(x),
            reward.into_pyarray(py),
            terminated.into_pyarray(py),
            truncated.into_pyarray(py),
            same_step.then(|| rows32(final_obs)),
            same_step.then(|| rows(final_x)),
        ))
    }

    #[getter]
    fn num_envs(&self) -> PyResult<usize> {
        let env = self.env.lock()?;
        Ok(env.num_envs())
    }
    #[getter]
    fn autoreset_mode(&self) -> PyResult<&'static str> {
        let env = self.env.lock()?;
        Ok(env.mode().name())
    }
    /// The current state of every sub-environment, (num_envs, n).
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let env = self.env.lock()?;
        let (num, n) = (env.num_envs(), env.config().n_states());
        Ok(numpy::ndarray::Array2::from_shape_vec((num, n), env.x())
            .expect("shape")
            .into_pyarray(py))
    }
    #[getter]
    fn steps<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u64>>> {
        let env = self.env.lock()?;
        Ok((0..env.num_envs())
            .map(|i| env.env(i).steps())
            .collect::<Vec<u64>>()
            .into_pyarray(py))
    }
    #[getter]
    fn system(&self) -> PyResult<PyLinearQuadratic> {
        let env = self.env.lock()?;
        Ok(PyLinearQuadratic((*env.config().system).clone()))
    }
    #[getter]
    fn reward_noise_std(&self) -> PyResult<f64> {
        let env = self.env.lock()?;
        Ok(env.config().reward_noise_std)
    }
    #[getter]
    fn init_range(&self) -> PyResult<(f64, f64)> {
        let env = self.env.lock()?;
        Ok((env.config().init_low, env.config().init_high))
    }
    #[getter]
    fn episode_time(&self) -> Option<f64> {
        self.episode_time
    }
    #[getter]
    fn max_episode_steps(&self) -> PyResult<Option<u64>> {
        let env = self.env.lock()?;
        Ok(env.config().max_episode_steps)
    }
    #[getter]
    fn x_bound(&self) -> PyResult<f64> {
        let env = self.env.lock()?;
        Ok(env.config().x_bound)
    }
    /// The bound of the float32 observation box (the smallest float32 >= x_bound).
    #[getter]
    fn obs_bound(&self) -> PyResult<f32> {
        let env = self.env.lock()?;
        Ok(env.obs_bound())
    }
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLqEnvCore>()?;
    m.add_class::<PyVecLqEnvCore>()?;
    Ok(())
}

super::pickle_by_newargs!(PyLqEnvCore, PyVecLqEnvCore);
