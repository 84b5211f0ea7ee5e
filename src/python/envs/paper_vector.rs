//! Bindings of the paper's 1-D batch (`crate::envs::paper_vector`): `LQRVectorEnvCore`,
//! numpy arrays in, fresh numpy arrays out, one Rust loop per call.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::super::value_error;
use super::{ActionArray, Actions, batch_methods, config_getters, step_batch, vector_env_error};
use crate::envs::{AutoresetMode, EpisodeConfig, PaperVectorEnv, StepOutput};
use crate::systems::PaperSystem;

/// From this many sub-environments on, a step runs with the GIL released. A step costs
/// ~5 ns per sub-environment, so below this the release would cost more than it frees.
const DETACH_MIN_ENVS: usize = 1 << 11;

type Obs<'py> = Bound<'py, PyArray2<f32>>;
type F64s<'py> = Bound<'py, PyArray1<f64>>;
type Bools<'py> = Bound<'py, PyArray1<bool>>;

/// The state machine of `num_envs` environments; `LQRVectorEnv` is its gymnasium face.
#[pyclass(frozen, name = "LQRVectorEnvCore", module = "advantage_updating._core")]
struct PyLqrVectorEnvCore {
    env: super::super::Guarded<PaperVectorEnv>,
    episode_time: Option<f64>,
}

impl PyLqrVectorEnvCore {
    fn with_config<R>(&self, f: impl FnOnce(&EpisodeConfig<PaperSystem>) -> R) -> PyResult<R> {
        Ok(f(self.env.lock()?.config()))
    }

    /// The float32 observations, shape (n, 1), of the states in `x`.
    fn observations<'py>(
        env: &PaperVectorEnv,
        py: Python<'py>,
        x: &Bound<'py, PyArray1<f64>>,
    ) -> PyResult<Obs<'py>> {
        let x = x.readonly();
        let x = x.as_slice()?;
        let obs = PyArray2::<f32>::zeros(py, (x.len(), 1), false);
        // SAFETY: the array was just created here and nothing else refers to it.
        let out = unsafe { obs.as_slice_mut()? };
        for (o, &x) in out.iter_mut().zip(x) {
            *o = env.observation(x);
        }
        Ok(obs)
    }
}

#[pymethods]
impl PyLqrVectorEnvCore {
    #[new]
    #[pyo3(signature = (num_envs, dt, gamma, reward_noise_std, init_low, init_high, episode_time, x_bound, max_episode_steps, autoreset_mode, seed))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        dt: f64,
        gamma: f64,
        reward_noise_std: f64,
        init_low: f64,
        init_high: f64,
        episode_time: Option<f64>,
        x_bound: Option<f64>,
        max_episode_steps: Option<u64>,
        autoreset_mode: &str,
        seed: u64,
    ) -> PyResult<Self> {
        // A step limit on top of the physical one, as gymnasium's TimeLimit adds; the
        // observation box stays the one episode_time implies. Zero is refused here, after
        // the configuration's own checks, with this core's message.
        let config = EpisodeConfig::paper(
            dt,
            gamma,
            reward_noise_std,
            init_low,
            init_high,
            episode_time,
            x_bound,
            max_episode_steps.filter(|&n| n != 0),
        )
        .map_err(value_error)?;
        if max_episode_steps == Some(0) {
            return Err(PyValueError::new_err(
                "max_episode_steps must be an integer >= 1 or None, got 0",
            ));
        }
        let mode = AutoresetMode::from_name(autoreset_mode).map_err(value_error)?;
        Ok(Self {
            env: super::super::Guarded::new(
                "LQRVectorEnv",
                PaperVectorEnv::new(config, num_envs, mode, seed).map_err(value_error)?,
            ),
            episode_time,
        })
    }

    /// Resets the sub-environments in `mask` (all without one), from `x0[i]` where given:
    /// (observations of every sub-environment, their float64 states).
    #[pyo3(signature = (mask=None, x0=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
        x0: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<(Obs<'py>, F64s<'py>)> {
        let mask = mask.as_ref().map(|m| m.as_slice()).transpose()?;
        let x0 = x0.as_ref().map(|a| a.as_slice()).transpose()?;
        let mut env = self.env.lock()?;
        let x = PyArray1::<f64>::zeros(py, env.num_envs(), false);
        // SAFETY: the array was just created here and nothing else refers to it.
        env.reset(mask, x0, unsafe { x.as_slice_mut()? })
            .map_err(|e| vector_env_error(py, e))?;
        Ok((Self::observations(&env, py, &x)?, x))
    }

    /// One step of every sub-environment with `actions[i]` (clipped to [-1, 1]):
    /// (observations, states, rewards, terminated, truncated, all-true mask of the states
    /// (gymnasium's info["_x"]), final observations, final states); the last two are None
    /// except in SameStep mode.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Obs<'py>,
        F64s<'py>,
        F64s<'py>,
        Bools<'py>,
        Bools<'py>,
        Bools<'py>,
        Option<Obs<'py>>,
        Option<F64s<'py>>,
    )> {
        let actions = ActionArray::<numpy::Ix1>::read(actions)?;
        let mut env = slf.get().env.lock()?;
        let n = env.num_envs();
        let same_step = env.mode() == AutoresetMode::SameStep;
        // The results are written straight into new numpy arrays: no copy, no owner object.
        // Uninitialised: the step writes every entry, and zeroing cost a tenth of it.
        // SAFETY (for the `new` calls and slices below): the arrays were just created here,
        // nothing else refers to them, and every element is written before they are read.
        let (obs, x, reward, terminated, truncated) = unsafe {
            (
                PyArray2::<f32>::new(py, (n, 1), false),
                PyArray1::<f64>::new(py, n, false),
                PyArray1::<f64>::new(py, n, false),
                PyArray1::<bool>::new(py, n, false),
                PyArray1::<bool>::new(py, n, false),
            )
        };
        let finals = same_step.then(|| unsafe {
            (
                PyArray2::<f32>::new(py, (n, 1), false),
                PyArray1::<f64>::new(py, n, false),
            )
        });
        {
            let (os, xs, rs, tes, trs) = unsafe {
                (
                    obs.as_slice_mut()?,
                    x.as_slice_mut()?,
                    reward.as_slice_mut()?,
                    terminated.as_slice_mut()?,
                    truncated.as_slice_mut()?,
                )
            };
            let (final_obs, final_x) = match &finals {
                Some((fo, fx)) => unsafe { (Some(fo.as_slice_mut()?), Some(fx.as_slice_mut()?)) },
                None => (None, None),
            };
            let out = StepOutput {
                obs: os,
                x: xs,
                reward: rs,
                terminated: tes,
                truncated: trs,
                final_x,
                final_obs,
            };
            let actions = match &actions {
                ActionArray::F32(a) => Actions::F32(a.as_slice()?),
                ActionArray::F64(a) => Actions::F64(a.as_slice()?),
            };
            step_batch!(py, &mut *env, actions, out, n >= DETACH_MIN_ENVS)?;
        }
        let (final_obs, final_x) = match finals {
            Some((fo, fx)) => (Some(fo), Some(fx)),
            None => (None, None),
        };
        // Made here: numpy's own np.ones costs more in call overhead than the fill.
        // SAFETY: just created here, nothing else refers to it, filled before it is read.
        let mask = unsafe { PyArray1::<bool>::new(py, n, false) };
        unsafe { mask.as_slice_mut()? }.fill(true);
        Ok((
            obs, x, reward, terminated, truncated, mask, final_obs, final_x,
        ))
    }

    /// Threads a step of at least 2 * 32,768 sub-environments is split across (see
    /// `crate::envs::PaperVectorEnv::set_num_threads`); the numbers do not depend on it.
    #[getter]
    fn num_threads(&self) -> PyResult<usize> {
        let env = self.env.lock()?;
        Ok(env.num_threads())
    }
    #[setter]
    fn set_num_threads(&self, num_threads: usize) -> PyResult<()> {
        self.env
            .lock()?
            .set_num_threads(num_threads)
            .map_err(value_error)
    }
    /// The current state of every sub-environment.
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> PyResult<F64s<'py>> {
        let env = self.env.lock()?;
        Ok(env.x().to_vec().into_pyarray(py))
    }
    #[getter]
    fn dt(&self) -> PyResult<f64> {
        let env = self.env.lock()?;
        Ok(env.system().dt())
    }
    #[getter]
    fn gamma(&self) -> PyResult<f64> {
        let env = self.env.lock()?;
        Ok(env.system().gamma())
    }
    #[getter]
    fn step_discount(&self) -> PyResult<f64> {
        let env = self.env.lock()?;
        Ok(env.system().step_discount())
    }
}

/// Pickling and copying: the constructor's arguments, then the state the core checks as it
/// checks constructed state (`crate::envs::PaperVectorEnv::restore`, all or nothing).
#[pymethods]
impl PyLqrVectorEnvCore {
    #[allow(clippy::type_complexity)]
    fn __getnewargs__(
        &self,
    ) -> PyResult<(
        usize,
        f64,
        f64,
        f64,
        f64,
        f64,
        Option<f64>,
        f64,
        Option<u64>,
        &'static str,
        u64,
    )> {
        let env = self.env.lock()?;
        let c = env.config();
        Ok((
            env.num_envs(),
            c.system.dt(),
            c.system.gamma(),
            c.reward_noise_std,
            c.init_low,
            c.init_high,
            self.episode_time,
            c.x_bound,
            c.max_episode_steps,
            env.mode().name(),
            0,
        ))
    }
}

config_getters!(PyLqrVectorEnvCore);
batch_methods!(PyLqrVectorEnvCore);

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLqrVectorEnvCore>()?;
    Ok(())
}

super::super::pickle_by_newargs!(PyLqrVectorEnvCore);
