//! Bindings of the n-dimensional batch (`crate::envs::vector`): `LinearQuadraticVectorEnvCore`.

use std::sync::Arc;

use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::super::systems::linear_quadratic::PyLinearQuadratic;
use super::super::value_error;
use super::{ActionArray, Actions, batch_methods, config_getters, step_batch, vector_env_error};
use crate::envs::vector::observation;
use crate::envs::{AutoresetMode, EpisodeConfig, StepOutput, VectorEnv};
use crate::systems::LinearQuadratic;

/// From this many sub-environments on, a step runs with the GIL released.
const DETACH_MIN_ENVS: usize = 1 << 10;

type F64s<'py> = Bound<'py, PyArray1<f64>>;

/// A buffer of `len` copies of `v` for every sub-environment, or a MemoryError naming
/// num_envs: a batch that fits may still not have room for its results.
fn zeros<T: Clone>(len: usize, v: T) -> PyResult<Vec<T>> {
    crate::memory::try_filled("num_envs", len, v).map_err(value_error)
}

/// The items in a new vector, or a MemoryError naming num_envs.
fn collect<T>(items: impl ExactSizeIterator<Item = T>) -> PyResult<Vec<T>> {
    let n = items.len();
    crate::memory::try_collect("num_envs", n, items).map_err(value_error)
}

/// The state machine of `num_envs` n-dimensional environments; `LinearQuadraticVectorEnv`
/// is its gymnasium face.
#[pyclass(
    frozen,
    name = "LinearQuadraticVectorEnvCore",
    module = "advantage_updating._core"
)]
struct PyLinearQuadraticVectorEnvCore {
    env: super::super::Guarded<VectorEnv<Arc<LinearQuadratic>>>,
    episode_time: Option<f64>,
}

impl PyLinearQuadraticVectorEnvCore {
    fn with_config<R>(
        &self,
        f: impl FnOnce(&EpisodeConfig<Arc<LinearQuadratic>>) -> R,
    ) -> PyResult<R> {
        Ok(f(self.env.lock()?.config()))
    }
}

#[pymethods]
impl PyLinearQuadraticVectorEnvCore {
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
        let config = EpisodeConfig::new(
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
            env: super::super::Guarded::new(
                "LinearQuadraticVectorEnv",
                VectorEnv::new(config, num_envs, mode, seed).map_err(value_error)?,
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
        let mask_v = mask
            .map(|m| collect(m.as_array().iter().copied()))
            .transpose()?;
        let x0_v = x0
            .map(|a| collect(a.as_array().iter().copied()))
            .transpose()?;
        let mut x = zeros(num * n, 0.0)?;
        env.reset(mask_v.as_deref(), x0_v.as_deref(), &mut x)
            .map_err(|e| vector_env_error(py, e))?;
        let b = env.obs_bound();
        let obs = collect(x.iter().map(|&v| observation(b, v)))?;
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
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray2<f64>>,
        F64s<'py>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Option<Bound<'py, PyArray2<f32>>>,
        Option<Bound<'py, PyArray2<f64>>>,
    )> {
        let actions = ActionArray::<numpy::Ix2>::read(actions)?;
        let mut env = self.env.lock()?;
        let (num, n) = (env.num_envs(), env.config().n_states());
        let mut obs = zeros(num * n, 0f32)?;
        let mut x = zeros(num * n, 0.0)?;
        let mut reward = zeros(num, 0.0)?;
        let mut terminated = zeros(num, false)?;
        let mut truncated = zeros(num, false)?;
        let same_step = env.mode() == AutoresetMode::SameStep;
        let mut final_obs = zeros(if same_step { num * n } else { 0 }, 0f32)?;
        let mut final_x = zeros(if same_step { num * n } else { 0 }, 0.0)?;
        let out = StepOutput {
            obs: &mut obs,
            x: &mut x,
            reward: &mut reward,
            terminated: &mut terminated,
            truncated: &mut truncated,
            final_x: same_step.then_some(&mut final_x[..]),
            final_obs: same_step.then_some(&mut final_obs[..]),
        };
        let actions = match &actions {
            ActionArray::F32(a) => Actions::F32(a.as_slice()?),
            ActionArray::F64(a) => Actions::F64(a.as_slice()?),
        };
        step_batch!(py, &mut *env, actions, out, num >= DETACH_MIN_ENVS)?;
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

    /// The current state of every sub-environment, (num_envs, n).
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let env = self.env.lock()?;
        let (num, n) = (env.num_envs(), env.config().n_states());
        Ok(
            numpy::ndarray::Array2::from_shape_vec((num, n), env.x().map_err(value_error)?)
                .expect("shape")
                .into_pyarray(py),
        )
    }
    #[getter]
    fn system(&self) -> PyResult<PyLinearQuadratic> {
        let env = self.env.lock()?;
        Ok(PyLinearQuadratic((*env.config().system).clone()))
    }
}

config_getters!(PyLinearQuadraticVectorEnvCore);
batch_methods!(PyLinearQuadraticVectorEnvCore);

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLinearQuadraticVectorEnvCore>()?;
    Ok(())
}

super::super::pickle_by_newargs!(PyLinearQuadraticVectorEnvCore);
