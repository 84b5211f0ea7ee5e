//! Bindings of the environments (`crate::envs`), mirroring it: the single environments'
//! cores ([`episode`]), the n-dimensional batch's ([`vector`]) and the paper's 1-D batch's
//! ([`paper_vector`]); what they share is here, written once: the conversion of a batch's
//! errors, the pickled state tuples, the step with the GIL released, and the getters and
//! methods every core (every batch core) has.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use crate::envs::{VectorEnvError, VectorEnvState};

mod episode;
mod paper_vector;
mod vector;

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    vector::register(m)?;
    episode::register(m)?;
    paper_vector::register(m)?;
    Ok(())
}

/// A refused batch call as Python sees it: gymnasium's `ResetNeeded` for stepping a
/// sub-environment that needs a reset, ValueError otherwise.
fn vector_env_error(py: Python<'_>, e: VectorEnvError) -> PyErr {
    let message = e.to_string();
    if let VectorEnvError::NeedsReset { .. } = e {
        // The exception gymnasium raises for stepping an environment that needs a reset.
        match py
            .import("gymnasium.error")
            .and_then(|m| m.getattr("ResetNeeded"))
            .and_then(|cls| cls.call1((message.clone(),)))
        {
            Ok(exc) => PyErr::from_value(exc),
            // Without gymnasium's class, a RuntimeError; anything else (Ctrl-C while
            // importing, say) propagates.
            Err(err)
                if err.is_instance_of::<pyo3::exceptions::PyImportError>(py)
                    || err.is_instance_of::<pyo3::exceptions::PyAttributeError>(py) =>
            {
                pyo3::exceptions::PyRuntimeError::new_err(message)
            }
            Err(err) => err,
        }
    } else {
        PyValueError::new_err(message)
    }
}

/// `__getstate__` of a single environment's core: (x, steps, generator bytes).
fn episode_state_tuple<'py>(
    py: Python<'py>,
    x: impl IntoPyObject<'py>,
    steps: u64,
    rng: &[u8; 32],
) -> PyResult<Bound<'py, PyTuple>> {
    (x, steps, PyBytes::new(py, rng)).into_pyobject(py)
}

/// The generator bytes of a single environment core's `__setstate__`.
fn episode_rng_state(class: &str, rng: Vec<u8>) -> PyResult<[u8; 32]> {
    rng.try_into()
        .map_err(|_| PyTypeError::new_err(format!("{class} state: rng state must be 32 bytes")))
}

/// `__getstate__` of both batch cores: (x, steps, status, generators, threads).
fn state_tuple<'py>(py: Python<'py>, s: &VectorEnvState) -> PyResult<Bound<'py, PyTuple>> {
    (
        PyBytes::new(py, &s.x),
        PyBytes::new(py, &s.steps),
        PyBytes::new(py, &s.status),
        PyBytes::new(py, &s.rng),
        s.num_threads,
    )
        .into_pyobject(py)
}

/// What `__setstate__` of both batch cores takes: a `state_tuple`.
type StateTuple = (Vec<u8>, Vec<u8>, Vec<u8>, Vec<u8>, usize);

fn state_of(state: StateTuple) -> VectorEnvState {
    let (x, steps, status, rng, num_threads) = state;
    VectorEnvState {
        x,
        steps,
        status,
        rng,
        num_threads,
    }
}

/// Restarts the generator of each sub-environment i with `mask[i]` from `seeds[i]`.
fn seed_masked(
    num_envs: usize,
    seeds: PyReadonlyArray1<u64>,
    mask: PyReadonlyArray1<bool>,
    mut seed: impl FnMut(usize, u64),
) -> PyResult<()> {
    let (seeds, mask) = (seeds.as_array(), mask.as_array());
    if seeds.len() != num_envs || mask.len() != num_envs {
        return Err(PyValueError::new_err(format!(
            "seeds and mask must have one entry per sub-environment ({num_envs}), got {} and {}",
            seeds.len(),
            mask.len()
        )));
    }
    for i in 0..num_envs {
        if mask[i] {
            seed(i, seeds[i]);
        }
    }
    Ok(())
}

/// Actions as agents send them: float32 (SB3, gymnasium's Box samples) or float64, a
/// `D`-dimensional array (1-d for `LQRVectorEnv`, one row per sub-environment for
/// `LinearQuadraticVectorEnv`).
enum ActionArray<'py, D: numpy::ndarray::Dimension> {
    F32(numpy::PyReadonlyArray<'py, f32, D>),
    F64(numpy::PyReadonlyArray<'py, f64, D>),
}

impl<'py, D: numpy::ndarray::Dimension> ActionArray<'py, D> {
    /// The actions a vector env hands over (a float32 or float64 array of `D`'s
    /// dimensionality in native byte order), told apart by dtype number: trying one typed
    /// extraction after another would format a dtype in the failed attempt's message,
    /// which runs Python code and would swallow a pending Ctrl-C.
    fn read(ob: &Bound<'py, PyAny>) -> PyResult<Self> {
        use numpy::npyffi::NPY_TYPES;
        use numpy::{
            PyArray, PyArrayDescrMethods, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods,
        };
        let ndim = D::NDIM.unwrap_or(0);
        let refuse = || {
            PyTypeError::new_err(format!(
                "actions must be a {ndim}-d float32 or float64 array in native byte order"
            ))
        };
        let a = ob.cast::<PyUntypedArray>().map_err(|_| refuse())?;
        let dtype = a.dtype();
        if a.ndim() != ndim || dtype.is_native_byteorder() == Some(false) {
            return Err(refuse());
        }
        // SAFETY: the element type and dimensionality were just checked.
        unsafe {
            if dtype.num() == NPY_TYPES::NPY_FLOAT as i32 {
                Ok(Self::F32(
                    a.cast_unchecked::<PyArray<f32, D>>().try_readonly()?,
                ))
            } else if dtype.num() == NPY_TYPES::NPY_DOUBLE as i32 {
                Ok(Self::F64(
                    a.cast_unchecked::<PyArray<f64, D>>().try_readonly()?,
                ))
            } else {
                Err(refuse())
            }
        }
    }
}

/// A step's actions as agents send them: float32 (SB3, gymnasium's Box samples) or
/// float64, row by row.
enum Actions<'a> {
    F32(&'a [f32]),
    F64(&'a [f64]),
}

/// One batch step of `$env` (either batch: their `step`s are alike), with the GIL
/// released when `$detach` (a large batch), a panic turned into a RuntimeError and a
/// refusal into [`vector_env_error`]'s.
macro_rules! step_batch {
    ($py:expr, $env:expr, $actions:expr, $out:expr, $detach:expr) => {{
        let (py, env, out, detach) = ($py, $env, $out, $detach);
        match $actions {
            super::Actions::F32(a) => super::run_step(py, detach, || env.step(a, out)),
            super::Actions::F64(a) => super::run_step(py, detach, || env.step(a, out)),
        }
    }};
}
use step_batch;

/// Runs a batch step, detached from the GIL or not (see [`step_batch`]).
fn run_step(
    py: Python<'_>,
    detach: bool,
    step: impl FnOnce() -> Result<(), VectorEnvError> + Send,
) -> PyResult<()> {
    if detach {
        py.detach(|| super::no_panic(step))
    } else {
        super::no_panic(step)
    }?
    .map_err(|e| vector_env_error(py, e))
}

/// The getters of every environment core's configuration, for cores with
/// `with_config(|config| ...) -> PyResult<_>` and an `episode_time` field.
macro_rules! config_getters {
    ($($core:ty),+) => {
        $(
            #[pymethods]
            impl $core {
                #[getter]
                fn reward_noise_std(&self) -> PyResult<f64> {
                    self.with_config(|c| c.reward_noise_std)
                }
                #[getter]
                fn init_range(&self) -> PyResult<(f64, f64)> {
                    self.with_config(|c| (c.init_low, c.init_high))
                }
                #[getter]
                fn episode_time(&self) -> Option<f64> {
                    self.episode_time
                }
                #[getter]
                fn max_episode_steps(&self) -> PyResult<Option<u64>> {
                    self.with_config(|c| c.max_episode_steps)
                }
                #[getter]
                fn x_bound(&self) -> PyResult<f64> {
                    self.with_config(|c| c.x_bound)
                }
            }
        )+
    };
}
use config_getters;

/// The methods every batch core has, for cores whose `env` is a `Guarded` batch.
macro_rules! batch_methods {
    ($($core:ty),+) => {
        $(
            #[pymethods]
            impl $core {
                /// Restarts the generator of each sub-environment i with `mask[i]` from
                /// `seeds[i]`.
                fn seed(
                    &self,
                    seeds: numpy::PyReadonlyArray1<u64>,
                    mask: numpy::PyReadonlyArray1<bool>,
                ) -> PyResult<()> {
                    let mut env = self.env.lock()?;
                    let n = env.num_envs();
                    super::seed_masked(n, seeds, mask, |i, s| env.seed(i, s))
                }
                #[getter]
                fn num_envs(&self) -> PyResult<usize> {
                    Ok(self.env.lock()?.num_envs())
                }
                #[getter]
                fn autoreset_mode(&self) -> PyResult<&'static str> {
                    Ok(self.env.lock()?.mode().name())
                }
                /// Steps taken in the current episode of every sub-environment.
                #[getter]
                fn steps<'py>(
                    &self,
                    py: Python<'py>,
                ) -> PyResult<Bound<'py, numpy::PyArray1<u64>>> {
                    Ok(numpy::IntoPyArray::into_pyarray(self.env.lock()?.steps().to_vec(), py))
                }
                /// The bound of the float32 observation box (the smallest float32 >= x_bound).
                #[getter]
                fn obs_bound(&self) -> PyResult<f32> {
                    Ok(self.env.lock()?.obs_bound())
                }
                /// (x, steps, status, generators, threads), x with n coordinates per
                /// sub-environment.
                fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
                    super::state_tuple(py, &self.env.lock()?.save().map_err(super::super::value_error)?)
                }
                /// Restores a `__getstate__`, all or nothing, with the checks of constructed
                /// state.
                fn __setstate__(&self, state: super::StateTuple) -> PyResult<()> {
                    self.env
                        .lock()?
                        .restore(&super::state_of(state))
                        .map_err(super::super::value_error)
                }
            }
        )+
    };
}
use batch_methods;

/// `x` as a fresh float64 array.
fn f64_array<'py>(py: Python<'py>, x: &[f64]) -> Bound<'py, PyArray1<f64>> {
    x.to_vec().into_pyarray(py)
}
