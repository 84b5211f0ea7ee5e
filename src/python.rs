//! The Python bindings: the only module that knows about pyo3 and numpy.
//!
//! It turns Python objects into validated Rust values (raising ValueError / TypeError that
//! name the argument), hands them to the plain-Rust core, and returns floats for scalar
//! input and new float64 arrays for array input, as numpy's ufuncs do.

use ndarray::{ArrayD, ArrayViewD, IxDyn, Zip};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use crate::env::{EnvConfig, LqrEnv};
use crate::lqr::{self, Lqr, OptimalSolution, ParamError};

/// Above this many elements a kernel runs with the GIL released.
const DETACH_MIN_LEN: usize = 1 << 14;

fn value_error(e: ParamError) -> PyErr {
    PyValueError::new_err(e.message)
}

type FloatArray<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

fn check_finite(name: &str, a: &ArrayViewD<'_, f64>) -> PyResult<()> {
    if a.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be finite, but it contains NaN or inf"
        )))
    }
}

fn check_finite_scalar(name: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be a finite number, got {v}"
        )))
    }
}

/// numpy's broadcasting rule for two shapes.
fn broadcast_shape(a: &[usize], b: &[usize]) -> PyResult<Vec<usize>> {
    let n = a.len().max(b.len());
    let dim = |s: &[usize], i: usize| {
        if i + s.len() >= n {
            s[i + s.len() - n]
        } else {
            1
        }
    };
    (0..n)
        .map(|i| match (dim(a, i), dim(b, i)) {
            (p, q) if p == q || q == 1 => Ok(p),
            (1, q) => Ok(q),
            _ => Err(PyValueError::new_err(format!(
                "x and u cannot be broadcast together: shapes {a:?} and {b:?}"
            ))),
        })
        .collect()
}

/// Runs `f` elementwise over one float array, returning a float for 0-d input.
fn map1<'py>(
    py: Python<'py>,
    x: FloatArray<'py>,
    f: impl Fn(f64) -> f64 + Send + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let xv = x.as_array();
    check_finite("x", &xv)?;
    let run = || xv.mapv(&f);
    let out = if xv.len() >= DETACH_MIN_LEN {
        py.detach(run)
    } else {
        run()
    };
    into_py(py, out)
}

/// Runs `f` elementwise over two float arrays broadcast together.
fn map2<'py>(
    py: Python<'py>,
    x: &FloatArray<'py>,
    u: &FloatArray<'py>,
    f: impl Fn(f64, f64) -> f64 + Send + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let (xv, uv) = (x.as_array(), u.as_array());
    check_finite("x", &xv)?;
    check_finite("u", &uv)?;
    let shape = IxDyn(&broadcast_shape(xv.shape(), uv.shape())?);
    let xb = xv.broadcast(shape.clone()).expect("shape is a broadcast");
    let ub = uv.broadcast(shape).expect("shape is a broadcast");
    let run = || Zip::from(&xb).and(&ub).map_collect(|&a, &b| f(a, b));
    let out = if xb.len() >= DETACH_MIN_LEN {
        py.detach(run)
    } else {
        run()
    };
    into_py(py, out)
}

fn into_py<'py>(py: Python<'py>, a: ArrayD<f64>) -> PyResult<Bound<'py, PyAny>> {
    if a.ndim() == 0 {
        Ok(a.into_iter()
            .next()
            .expect("0-d has one element")
            .into_pyobject(py)?
            .into_any())
    } else {
        Ok(a.into_pyarray(py).into_any())
    }
}

/// I_k = Int_0^dt tau^k gamma^tau dtau for k = 0, 1, 2 (the integrals of eq. 18).
#[pyfunction]
fn discount_integrals(dt: f64, gamma: f64) -> PyResult<(f64, f64, f64)> {
    let [a, b, c] = lqr::discount_integrals(dt, gamma).map_err(value_error)?;
    Ok((a, b, c))
}

/// The exact step: (x + dt u, R_dt(x, u)) (eq. 18), broadcast over x and u.
#[pyfunction]
fn lqr_step<'py>(
    py: Python<'py>,
    x: FloatArray<'py>,
    u: FloatArray<'py>,
    dt: f64,
    gamma: f64,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let model = Lqr::new(dt, gamma).map_err(value_error)?;
    Ok((
        map2(py, &x, &u, |x, u| model.step(x, u).0)?,
        map2(py, &x, &u, |x, u| model.reward(x, u))?,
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
    fn new(dt: f64, gamma: f64) -> PyResult<Self> {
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

    fn policy<'py>(&self, py: Python<'py>, x: FloatArray<'py>) -> PyResult<Bound<'py, PyAny>> {
        let s = self.0;
        map1(py, x, move |x| s.policy(x))
    }

    fn value<'py>(&self, py: Python<'py>, x: FloatArray<'py>) -> PyResult<Bound<'py, PyAny>> {
        let s = self.0;
        map1(py, x, move |x| s.value(x))
    }

    fn advantage<'py>(
        &self,
        py: Python<'py>,
        x: FloatArray<'py>,
        u: FloatArray<'py>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let s = self.0;
        map2(py, &x, &u, move |x, u| s.advantage(x, u))
    }

    fn q_value<'py>(
        &self,
        py: Python<'py>,
        x: FloatArray<'py>,
        u: FloatArray<'py>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let s = self.0;
        map2(py, &x, &u, move |x, u| s.q_value(x, u))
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
        self.env.set_state(x, steps, rng);
        Ok(())
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DT_MAX", lqr::DT_MAX)?;
    m.add_function(wrap_pyfunction!(discount_integrals, m)?)?;
    m.add_function(wrap_pyfunction!(lqr_step, m)?)?;
    m.add_class::<PyLqrSolution>()?;
    m.add_class::<PyLqrEnvCore>()?;
    Ok(())
}
