//! The n-dimensional half of the learner classes (`crate::learners::linear_quadratic`): what
//! `AdvantageUpdating` and `QLearning` do when they learn a `LinearQuadratic` system
//! (`system=`). Each function takes the core, converts and checks the arguments, and
//! returns numpy arrays; `classes` dispatches to them.

use std::sync::Arc;

use numpy::{IntoPyArray, PyArray1, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::common::{
    PyLearnResult, array, learn_loop, matrices, matrices_arg, result, row_of, values,
};
use crate::learners::linear_quadratic::{Algorithm, Config, Learners, Method, Phi};
use crate::learners::{Batched, Reading, Threads};
use crate::python::convert::{real_arg, real_shaped, real_vector};
use crate::python::systems::linear_quadratic::PyLinearQuadratic;
use crate::python::{interruptible, no_panic, value_error};

/// System-updates per call into the kernel at most. The scalar kernel (larger systems)
/// checks for Ctrl-C itself, at most `CHECK_INTERVAL` of work apart, so its calls can be
/// long: ~1e7 updates per second at n = 2, 1e4 at n = m = 32. The column kernel (n <= 4,
/// m <= 2) runs 5e6 to 2e7 updates per second and calls no hook, so its calls are sized by
/// time, to [`COLUMN_CHUNK_SECONDS`]: each call streams every system's weights and
/// generators through its blocks once, which costs about as much as 2 to 3 time steps
/// (measured at 100,000 systems: 30 ms against 12 ms per step), so a shorter chunk would
/// mostly load and store.
const CHUNK_UPDATES: u64 = 1 << 20;
const COLUMN_CHUNK_UPDATES: u64 = 1 << 23;
const COLUMN_CHUNK_SECONDS: f64 = 0.3;

fn usize_arg(name: &str, v: i128, min: usize) -> PyResult<usize> {
    usize::try_from(v)
        .ok()
        .filter(|&v| v >= min)
        .ok_or_else(|| {
            PyValueError::new_err(format!("{name} must be an integer >= {min}, got {v}"))
        })
}

fn seed_arg(v: i128) -> PyResult<u64> {
    u64::try_from(v)
        .map_err(|_| PyValueError::new_err(format!("seed must be in [0, 2**64), got {v}")))
}

pub(super) fn learn(
    py: Python<'_>,
    l: &mut Learners,
    max_steps: i128,
    tol: Option<f64>,
    threads: Threads,
) -> PyResult<PyLearnResult> {
    let max_steps = u64::try_from(max_steps).map_err(|_| {
        PyValueError::new_err(format!(
            "max_steps must be an integer >= 0, got {max_steps}"
        ))
    })?;
    l.check_more_steps(max_steps, "max_steps")
        .map_err(value_error)?;
    let (updates, seconds) = if l.has_column_kernel() {
        (COLUMN_CHUNK_UPDATES, Some(COLUMN_CHUNK_SECONDS))
    } else {
        (CHUNK_UPDATES, None)
    };
    // Unwatched: the kernels check `tol` at every step.
    let n = l.n_systems();
    let (done, learned) = learn_loop(py, updates, n, max_steps, false, seconds, |py, s| {
        interruptible(py, |stop| l.learn_interruptible(s, tol, stop, threads))
    })?;
    Ok(result(done, learned, l.policy_error(), l.diverged()))
}

/// (n_systems, n, m) of a learner.
fn dims(l: &Learners) -> (usize, usize, usize) {
    let s = &l.config().system;
    (l.n_systems(), s.n_states(), s.n_actions())
}

/// States, one row of n per system.
fn states_arg(name: &str, ob: &Bound<'_, PyAny>, l: &Learners) -> PyResult<Vec<f64>> {
    let (ns, n, _) = dims(l);
    real_shaped(name, ob, &[ns, n], "one state of n_states per system")
}

/// Actions, one row of m per system.
fn actions_arg(name: &str, ob: &Bound<'_, PyAny>, l: &Learners) -> PyResult<Vec<f64>> {
    let (ns, _, m) = dims(l);
    real_shaped(name, ob, &[ns, m], "one action of n_actions per system")
}

/// `phi`: None, a real number, or "auto".
#[derive(Debug, Clone, Copy)]
pub(super) enum PhiArg {
    Value(f64),
    Auto,
}

pub(super) fn phi_arg(ob: &Bound<'_, PyAny>) -> PyResult<Option<PhiArg>> {
    if ob.is_none() {
        return Ok(None);
    }
    if let Ok(s) = ob.extract::<String>() {
        return if s == "auto" {
            Ok(Some(PhiArg::Auto))
        } else {
            Err(PyValueError::new_err(format!(
                "phi must be a number in [0, 1] or 'auto', got {s:?}"
            )))
        };
    }
    real_arg("phi", ob).map(|v| Some(PhiArg::Value(v)))
}

/// The methods' names, for the error of an unknown one.
const METHODS: &str = "'direct', 'residual' or 'residual_gradient'";

/// The update's form from the constructors' `method`, `phi`, `mu` and `trace` (Baird
/// 1995): `phi` only with "residual" (default "auto"); `mu` in [0, 1] and `trace` in
/// (0, 1], used with phi = "auto" only.
pub(super) fn method_arg(
    method: &str,
    phi: Option<PhiArg>,
    mu: f64,
    trace: f64,
) -> PyResult<Method> {
    if !(0.0..=1.0).contains(&mu) {
        return Err(PyValueError::new_err(format!(
            "mu must be in [0, 1], got {mu}"
        )));
    }
    if !(trace > 0.0 && trace <= 1.0) {
        return Err(PyValueError::new_err(format!(
            "trace must be in (0, 1], got {trace}"
        )));
    }
    let m = match (method, phi) {
        ("direct", None) => Method::Direct,
        ("residual_gradient", None) => Method::ResidualGradient,
        ("residual", None | Some(PhiArg::Auto)) => Method::Residual(Phi::Auto { mu, trace }),
        ("residual", Some(PhiArg::Value(v))) => Method::Residual(Phi::Fixed(v)),
        ("direct" | "residual_gradient", Some(_)) => {
            return Err(PyValueError::new_err(format!(
                "phi must be None with method={method:?}: phi is the mix of method='residual' \
                 (in [0, 1] or 'auto'; 'residual_gradient' is phi = 1, 'direct' phi = 0)"
            )));
        }
        _ => {
            return Err(PyValueError::new_err(format!(
                "method must be {METHODS}, got {method:?}"
            )));
        }
    };
    m.check().map_err(value_error)?;
    Ok(m)
}

/// `phi` as the attribute reads it: the fixed mix, "auto", 1.0 for the residual gradient,
/// None for the direct method.
pub(super) fn phi_value<'py>(py: Python<'py>, l: &Learners) -> PyResult<Bound<'py, PyAny>> {
    Ok(match l.config().method {
        Method::Direct => py.None().into_bound(py),
        Method::ResidualGradient => 1.0f64.into_pyobject(py)?.into_any(),
        Method::Residual(Phi::Fixed(v)) => v.into_pyobject(py)?.into_any(),
        Method::Residual(Phi::Auto { .. }) => "auto".into_pyobject(py)?.into_any(),
    })
}

/// (mu, trace) with phi = "auto", else None.
pub(super) fn auto_params(l: &Learners) -> Option<(f64, f64)> {
    match l.config().method {
        Method::Residual(Phi::Auto { mu, trace }) => Some((mu, trace)),
        _ => None,
    }
}

/// Each system's phi_mix of its last step with phi = "auto", else None.
pub(super) fn phi_auto<'py>(py: Python<'py>, l: &Learners) -> Option<Bound<'py, PyArray1<f64>>> {
    auto_params(l).map(|_| array(py, l.phi_auto().to_vec()))
}

/// The `method` keywords of a learner's constructor (what the others default to).
fn method_kwargs(kw: &Bound<'_, PyDict>, l: &Learners) -> PyResult<()> {
    let m = l.config().method;
    kw.set_item("method", m.name())?;
    match m {
        Method::Residual(Phi::Fixed(v)) => kw.set_item("phi", v)?,
        Method::Residual(Phi::Auto { mu, trace }) => {
            kw.set_item("phi", "auto")?;
            kw.set_item("mu", mu)?;
            kw.set_item("trace", trace)?;
        }
        _ => {}
    }
    Ok(())
}

/// The `method` part of a learner's repr (empty for the direct method, as before it).
pub(super) fn method_repr(l: &Learners) -> String {
    match l.config().method {
        Method::Direct => String::new(),
        Method::ResidualGradient => ", method='residual_gradient'".into(),
        Method::Residual(Phi::Fixed(v)) => format!(", method='residual', phi={v}"),
        Method::Residual(Phi::Auto { mu, trace }) => {
            format!(", method='residual', phi='auto', mu={mu}, trace={trace}")
        }
    }
}

/// The keyword arguments of the constructors, from a learner's configuration.
pub(super) fn shared_kwargs<'py>(py: Python<'py>, l: &Learners) -> PyResult<Bound<'py, PyDict>> {
    let c = l.config();
    let kw = PyDict::new(py);
    method_kwargs(&kw, l)?;
    kw.set_item("n_systems", c.n_systems)?;
    kw.set_item("system", PyLinearQuadratic((*c.system).clone()))?;
    kw.set_item("alpha", c.alpha)?;
    kw.set_item("reward_noise_std", c.reward_noise_std)?;
    kw.set_item("explore_prob", c.explore_prob)?;
    kw.set_item("seed", c.seed)?;
    kw.set_item("maximizer", c.maximizer.name())?;
    Ok(kw)
}

/// The arguments both constructors take, in their order.
pub(super) struct Args<'a> {
    pub n_systems: i128,
    pub system: &'a PyLinearQuadratic,
    pub alpha: f64,
    pub reward_noise_std: f64,
    pub explore_prob: f64,
    pub seed: i128,
    pub maximizer: Reading,
    pub method: Method,
}

/// Which learners a constructor makes, with the arguments only they have.
pub(super) enum Kind {
    /// (beta, omega, normalizations_per_step)
    AdvantageUpdating(f64, f64, i128),
    QLearning,
    /// k
    AdvantageLearning(f64),
}

/// The learners of a constructor. The arguments are checked in the constructors' order.
pub(super) fn new(a: Args<'_>, kind: Kind) -> PyResult<Learners> {
    let n_systems = usize_arg("n_systems", a.n_systems, 1)?;
    let (algorithm, beta, omega, normalizations_per_step, k) = match kind {
        Kind::AdvantageUpdating(beta, omega, norms) => (
            Algorithm::AdvantageUpdating,
            beta,
            omega,
            usize_arg("normalizations_per_step", norms, 0)?,
            1.0,
        ),
        Kind::QLearning => (Algorithm::QLearning, 1.0, 1.0, 0, 1.0),
        Kind::AdvantageLearning(k) => (Algorithm::AdvantageLearning, 1.0, 1.0, 0, k),
    };
    let config = Config {
        algorithm,
        n_systems,
        system: Arc::new(a.system.0.clone()),
        alpha: a.alpha,
        beta,
        omega,
        reward_noise_std: a.reward_noise_std,
        explore_prob: a.explore_prob,
        normalizations_per_step,
        seed: seed_arg(a.seed)?,
        maximizer: a.maximizer,
        method: a.method,
        k,
    };
    Learners::new(config).map_err(value_error)
}

/// `update` of both classes (Q-learning always passes `x_next`).
pub(super) fn update(
    l: &mut Learners,
    x: &Bound<'_, PyAny>,
    u: &Bound<'_, PyAny>,
    reward: &Bound<'_, PyAny>,
    x_next: Option<&Bound<'_, PyAny>>,
) -> PyResult<()> {
    let x = states_arg("x", x, l)?;
    let u = actions_arg("u", u, l)?;
    let r = real_vector("reward", reward, l.n_systems())?;
    let xn = x_next.map(|v| states_arg("x_next", v, l)).transpose()?;
    no_panic(|| l.update(&x, &u, &r, xn.as_deref()))?.map_err(value_error)
}

/// One normalizing update (13) for every system at the given states and actions.
pub(super) fn normalize(
    l: &mut Learners,
    x: &Bound<'_, PyAny>,
    u: &Bound<'_, PyAny>,
) -> PyResult<()> {
    let x = states_arg("x", x, l)?;
    let u = actions_arg("u", u, l)?;
    no_panic(|| l.normalize(&x, &u))?.map_err(value_error)
}

/// Each system's greedy (or exploring) action, (n_systems, m).
pub(super) fn act<'py>(
    py: Python<'py>,
    l: &mut Learners,
    x: &Bound<'py, PyAny>,
    explore: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (ns, _, m) = dims(l);
    let x = states_arg("x", x, l)?;
    let u = no_panic(|| l.act(&x, explore))?.map_err(value_error)?;
    Ok(numpy::ndarray::Array2::from_shape_vec((ns, m), u)
        .map_err(|e| PyValueError::new_err(e.to_string()))?
        .into_pyarray(py)
        .into_any())
}

/// V(x) = x'Wv x for every system, (n_systems,).
pub(super) fn value<'py>(
    py: Python<'py>,
    l: &Learners,
    x: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = states_arg("x", x, l)?;
    let v = no_panic(|| l.value(&x))?.map_err(value_error)?;
    let n = dims(l).1;
    values(py, "the value V(x)", v, |i| row_of("x", &x, n, i))
}

/// A(x, u) (or Q(x, u)) for every system, (n_systems,): `what` names it.
pub(super) fn advantage<'py>(
    py: Python<'py>,
    what: &str,
    l: &Learners,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (x, u) = (states_arg("x", x, l)?, actions_arg("u", u, l)?);
    let v = no_panic(|| l.advantage(&x, &u))?.map_err(value_error)?;
    let (_, n, m) = dims(l);
    values(py, what, v, |i| {
        format!("{}, {}", row_of("x", &x, n, i), row_of("u", &u, m, i))
    })
}

/// A (or Q) at the greedy action for every system, (n_systems,): `what` names it.
pub(super) fn advantage_ref<'py>(
    py: Python<'py>,
    what: &str,
    l: &Learners,
    x: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = states_arg("x", x, l)?;
    let v = no_panic(|| l.advantage_ref(&x))?.map_err(value_error)?;
    let n = dims(l).1;
    values(py, what, v, |i| row_of("x", &x, n, i))
}

/// K_hat = Wa_uu^-1 Wa_ux of every system, (n_systems, m, n).
pub(super) fn policy_gains<'py>(py: Python<'py>, l: &Learners) -> PyResult<Bound<'py, PyAny>> {
    let (ns, n, m) = dims(l);
    let gains = l.policy_gains().map_err(value_error)?;
    Ok(numpy::ndarray::Array3::from_shape_vec((ns, m, n), gains)
        .expect("policy_gains has n_systems * m * n entries")
        .into_pyarray(py)
        .into_any())
}

/// The value weights as matrices, (n_systems, n, n).
pub(super) fn value_matrices<'py>(
    py: Python<'py>,
    l: &Learners,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    matrices(py, l.wv(), dims(l).1)
}

/// Sets the value weights from matrices (`value_matrices`' setter).
pub(super) fn set_value_matrices(l: &mut Learners, v: &Bound<'_, PyAny>) -> PyResult<()> {
    let w = matrices_arg("value_matrices", v, l.n_systems(), dims(l).1)?;
    no_panic(|| l.set_value_matrices(&w))?.map_err(value_error)
}

/// The advantage (or Q) weights as matrices, (n_systems, n + m, n + m).
pub(super) fn advantage_matrices<'py>(
    py: Python<'py>,
    l: &Learners,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let (_, n, m) = dims(l);
    matrices(py, l.wa(), n + m)
}

/// Sets the advantage (or Q) weights from matrices: the setter of the property `name`.
pub(super) fn set_advantage_matrices(
    l: &mut Learners,
    name: &'static str,
    v: &Bound<'_, PyAny>,
) -> PyResult<()> {
    let (ns, n, m) = dims(l);
    let w = matrices_arg(name, v, ns, n + m)?;
    no_panic(|| l.set_advantage_matrices(name, &w))?.map_err(value_error)
}
