//! Bindings of the n-dimensional linear quadratic problem (`crate::systems::linear_quadratic`).

use nalgebra::DMatrix;
use ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArray2, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::python::{check_finite, into_py, value_error};

type FloatArray<'py> = numpy::PyArrayLikeDyn<'py, f64, numpy::AllowTypeChange>;
use crate::systems::{self as lq, LinearQuadratic, Preset};

/// Above this many states a batch evaluation runs with the GIL released.
const DETACH_MIN_ROWS: usize = 1 << 12;

fn type_name(ob: &Bound<'_, PyAny>) -> String {
    ob.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// A matrix argument: a real 2-D array-like (a number is read as a 1 x 1 matrix), with
/// errors that name the argument.
pub(crate) fn matrix_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<DMatrix<f64>> {
    let a: FloatArray<'_> = ob.extract().map_err(|_| {
        PyTypeError::new_err(format!(
            "{name} must be a real matrix (a 2-D array-like of numbers), got {}",
            type_name(ob)
        ))
    })?;
    let v = a.as_array();
    check_finite(name, &v)?;
    match v.shape() {
        [] => Ok(DMatrix::from_element(
            1,
            1,
            v.iter().copied().next().unwrap_or(0.0),
        )),
        &[r, c] => Ok(DMatrix::from_fn(r, c, |i, j| v[[i, j]])),
        s => Err(PyValueError::new_err(format!(
            "{name} must be a 2-D array (a matrix), got an array of shape {s:?}"
        ))),
    }
}

fn opt_matrix_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<Option<DMatrix<f64>>> {
    if ob.is_none() {
        Ok(None)
    } else {
        matrix_arg(name, ob).map(Some)
    }
}

pub(crate) fn to_numpy<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    let a = ndarray::Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]);
    let out = a.into_pyarray(py);
    out.readwrite().make_nonwriteable();
    out
}

/// States (and actions) as rows: the broadcast leading shape and the contiguous rows.
struct Rows {
    lead: Vec<usize>,
    x: Vec<f64>,
    u: Vec<f64>,
}

fn lead_shape(name: &str, shape: &[usize], width: usize, what: &str) -> PyResult<Vec<usize>> {
    match shape.split_last() {
        Some((&w, lead)) if w == width => Ok(lead.to_vec()),
        _ => Err(PyValueError::new_err(format!(
            "{name} must have shape (..., {width}) (the last axis the {what}), got {shape:?}"
        ))),
    }
}

fn broadcast(a: &[usize], b: &[usize]) -> PyResult<Vec<usize>> {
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
                "the leading axes of x and u cannot be broadcast together: {a:?} and {b:?}"
            ))),
        })
        .collect()
}

fn flatten(a: &ndarray::ArrayViewD<'_, f64>, lead: &[usize], width: usize) -> Vec<f64> {
    let mut shape = lead.to_vec();
    shape.push(width);
    a.broadcast(IxDyn(&shape))
        .expect("the shape is a broadcast")
        .iter()
        .copied()
        .collect()
}

fn rows(sys: &LinearQuadratic, x: &FloatArray<'_>, u: Option<&FloatArray<'_>>) -> PyResult<Rows> {
    let n = sys.n_states();
    let xv = x.as_array();
    check_finite("x", &xv)?;
    let xl = lead_shape("x", xv.shape(), n, "state")?;
    match u {
        None => Ok(Rows {
            x: flatten(&xv, &xl, n),
            lead: xl,
            u: Vec::new(),
        }),
        Some(u) => {
            let m = sys.n_actions();
            let uv = u.as_array();
            check_finite("u", &uv)?;
            let ul = lead_shape("u", uv.shape(), m, "action")?;
            let lead = broadcast(&xl, &ul)?;
            Ok(Rows {
                x: flatten(&xv, &lead, n),
                u: flatten(&uv, &lead, m),
                lead,
            })
        }
    }
}

fn run<T: Send>(py: Python<'_>, len: usize, f: impl FnOnce() -> T + Send) -> T {
    if len >= DETACH_MIN_ROWS {
        py.detach(f)
    } else {
        f()
    }
}

fn shaped(lead: &[usize], width: Option<usize>, v: Vec<f64>) -> ArrayD<f64> {
    let mut shape = lead.to_vec();
    shape.extend(width);
    ArrayD::from_shape_vec(IxDyn(&shape), v).expect("the length matches the shape")
}

/// A linear system with a quadratic reward, its exact one-step model and exact optimal
/// solution for one (dt, gamma).
#[pyclass(
    name = "LinearQuadratic",
    module = "advantage_updating._core",
    frozen,
    eq
)]
#[derive(PartialEq)]
pub(crate) struct PyLinearQuadratic(pub(crate) LinearQuadratic);

impl PyLinearQuadratic {
    fn per_row<'py>(
        &self,
        py: Python<'py>,
        x: &FloatArray<'py>,
        u: Option<&FloatArray<'py>>,
        width: Option<usize>,
        f: impl Fn(&LinearQuadratic, &[f64], &[f64], &mut [f64]) + Send + Sync,
    ) -> PyResult<Bound<'py, PyAny>> {
        let s = &self.0;
        let r = rows(s, x, u)?;
        let (n, m) = (s.n_states(), s.n_actions());
        let len = r.x.len() / n;
        let w = width.unwrap_or(1);
        let out = run(py, len, || {
            let mut out = vec![0.0; len * w];
            for i in 0..len {
                let ui = if r.u.is_empty() {
                    &[][..]
                } else {
                    &r.u[i * m..(i + 1) * m]
                };
                f(
                    s,
                    &r.x[i * n..(i + 1) * n],
                    ui,
                    &mut out[i * w..(i + 1) * w],
                );
            }
            out
        });
        into_py(py, shaped(&r.lead, width, out))
    }
}

#[pymethods]
impl PyLinearQuadratic {
    #[new]
    #[pyo3(signature = (A, B, Q, R, N=None, dt=0.03, gamma=0.9))]
    #[allow(non_snake_case)]
    fn new(
        A: &Bound<'_, PyAny>,
        B: &Bound<'_, PyAny>,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        N: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = crate::python::args::dt)] dt: f64,
        #[pyo3(from_py_with = crate::python::args::gamma)] gamma: f64,
    ) -> PyResult<Self> {
        let n = N.map(|n| opt_matrix_arg("N", n)).transpose()?.flatten();
        LinearQuadratic::new(
            matrix_arg("A", A)?,
            matrix_arg("B", B)?,
            matrix_arg("Q", Q)?,
            matrix_arg("R", R)?,
            n,
            dt,
            gamma,
        )
        .map(Self)
        .map_err(value_error)
    }

    /// A named system: "paper" (the paper's 1-D system), "double_integrator" (n = 2,
    /// m = 1), or "random" (a seeded random stabilizable system of n_states x n_actions).
    #[staticmethod]
    #[pyo3(signature = (name, *, dt=0.03, gamma=0.9, n_states=None, n_actions=None, seed=0))]
    fn preset(
        name: &str,
        #[pyo3(from_py_with = crate::python::args::dt)] dt: f64,
        #[pyo3(from_py_with = crate::python::args::gamma)] gamma: f64,
        n_states: Option<usize>,
        n_actions: Option<usize>,
        seed: u64,
    ) -> PyResult<Self> {
        let preset = match (name, n_states, n_actions) {
            ("paper", None, None) => Preset::Paper,
            ("double_integrator", None, None) => Preset::DoubleIntegrator,
            ("random", Some(n), Some(m)) => Preset::Random {
                n_states: n,
                n_actions: m,
                seed,
            },
            ("random", _, _) => {
                return Err(PyValueError::new_err(
                    "the 'random' preset needs n_states and n_actions",
                ));
            }
            ("paper" | "double_integrator", _, _) => {
                return Err(PyValueError::new_err(format!(
                    "the {name:?} preset has fixed dimensions: give n_states and n_actions \
                     only with 'random'"
                )));
            }
            _ => {
                return Err(PyValueError::new_err(format!(
                    "unknown preset {name:?}; the presets are 'paper', 'double_integrator' \
                     and 'random'"
                )));
            }
        };
        preset.build(dt, gamma).map(Self).map_err(value_error)
    }

    #[getter]
    fn n_states(&self) -> usize {
        self.0.n_states()
    }
    #[getter]
    fn n_actions(&self) -> usize {
        self.0.n_actions()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.0.dt()
    }
    #[getter]
    fn gamma(&self) -> f64 {
        self.0.gamma()
    }
    /// gamma**dt, the discount of one step (eq. 19).
    #[getter]
    fn step_discount(&self) -> f64 {
        self.0.step_discount()
    }
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.a())
    }
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.b())
    }
    #[getter(Q)]
    fn q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.q())
    }
    #[getter(R)]
    fn r<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.r())
    }
    #[getter(N)]
    fn n<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.n())
    }
    /// e^{A dt}: x' = Ad x + Bd u.
    #[getter(Ad)]
    fn ad<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.ad())
    }
    /// Int_0^dt e^{A s} ds B.
    #[getter(Bd)]
    fn bd<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.bd())
    }
    /// W with R_dt(x, u) = -z'Wz, z = (x, u) (eq. 18).
    #[getter]
    fn reward_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, &self.0.reward_matrix())
    }
    /// W / dt; the cost matrix [[Q, N], [N', R]] at dt = 0.
    #[getter]
    fn reward_rate_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.reward_rate_matrix())
    }
    /// The optimal gain: pi*(x) = -K x.
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.k())
    }
    /// The value matrix: V*(x) = -x'Px.
    #[getter(P)]
    fn p<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.p())
    }
    /// The advantage curvature: A*(x, u) = -(u + Kx)'S(u + Kx).
    #[getter(S)]
    fn s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.0.s())
    }
    #[getter]
    fn advantage_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, &self.0.advantage_matrix())
    }
    #[getter]
    fn q_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, &self.0.q_matrix())
    }

    /// The exact step: (Ad x + Bd u, R_dt(x, u)), over a batch (x: (..., n), u: (..., m)).
    fn step<'py>(
        &self,
        py: Python<'py>,
        x: FloatArray<'py>,
        u: FloatArray<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let n = self.0.n_states();
        let next = self.per_row(py, &x, Some(&u), Some(n), |s, x, u, o| {
            s.next_state(x, u, o)
        })?;
        let reward = self.per_row(py, &x, Some(&u), None, |s, x, u, o| o[0] = s.reward(x, u))?;
        Ok((next, reward))
    }

    /// R_dt(x, u), the exact discounted reward of one step.
    fn reward<'py>(
        &self,
        py: Python<'py>,
        x: FloatArray<'py>,
        u: FloatArray<'py>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.per_row(py, &x, Some(&u), None, |s, x, u, o| o[0] = s.reward(x, u))
    }

    /// pi*(x) = -Kx (unconstrained), shape (..., m).
    fn policy<'py>(&self, py: Python<'py>, x: FloatArray<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.0.n_actions();
        self.per_row(py, &x, None, Some(m), |s, x, _, o| s.policy(x, o))
    }

    /// V*(x) = -x'Px.
    fn value<'py>(&self, py: Python<'py>, x: FloatArray<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.per_row(py, &x, None, None, |s, x, _, o| o[0] = s.value(x))
    }

    /// A*(x, u) = -(u + Kx)'S(u + Kx).
    fn advantage<'py>(
        &self,
        py: Python<'py>,
        x: FloatArray<'py>,
        u: FloatArray<'py>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.per_row(py, &x, Some(&u), None, |s, x, u, o| {
            o[0] = s.advantage(x, u)
        })
    }

    /// Q*(x, u) = V*(x) + dt A*(x, u).
    fn q_value<'py>(
        &self,
        py: Python<'py>,
        x: FloatArray<'py>,
        u: FloatArray<'py>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.per_row(py, &x, Some(&u), None, |s, x, u, o| o[0] = s.q_value(x, u))
    }

    fn __getnewargs__<'py>(&self, py: Python<'py>) -> NewArgs<'py> {
        let s = &self.0;
        (
            to_numpy(py, s.a()),
            to_numpy(py, s.b()),
            to_numpy(py, s.q()),
            to_numpy(py, s.r()),
            to_numpy(py, s.n()),
            s.dt(),
            s.gamma(),
        )
    }

    /// Pickling by constructor arguments for every protocol (protocols 0 and 1 do not use
    /// `__getnewargs__`), so that the learners and environments holding a system pickle
    /// with every protocol too.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> (Bound<'py, pyo3::types::PyType>, NewArgs<'py>) {
        (slf.get_type(), slf.get().__getnewargs__(slf.py()))
    }

    fn __repr__(&self) -> String {
        repr(&self.0)
    }
}

/// The constructor's arguments (a, b, q, r, n, dt, gamma), for `__getnewargs__` and
/// `__reduce__`.
type NewArgs<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    f64,
    f64,
);

/// `repr` of a system, also in the learners' reprs.
pub(crate) fn repr(s: &LinearQuadratic) -> String {
    format!(
        "LinearQuadratic(n_states={}, n_actions={}, dt={}, gamma={})",
        s.n_states(),
        s.n_actions(),
        s.dt(),
        s.gamma()
    )
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("LQ_MAX_DIM", lq::MAX_DIM)?;
    m.add_class::<PyLinearQuadratic>()?;
    Ok(())
}
