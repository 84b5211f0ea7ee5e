//! Bindings of the n-dimensional linear quadratic problem (`crate::systems::linear_quadratic`).

use nalgebra::DMatrix;
use ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArrayDyn};
use pyo3::exceptions::{PyMemoryError, PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::python::convert::{self, integer_arg, shape_str};
use crate::python::{check_finite, interruptible, into_py};
use crate::systems::{self as lq, LinearQuadratic, Preset};

/// Above this many states a batch evaluation runs with the GIL released.
const DETACH_MIN_ROWS: usize = 1 << 12;

/// A matrix argument: a real 2-D array-like (a number is read as a 1 x 1 matrix), with
/// errors that name the argument. What is not real numbers is refused as every array
/// argument refuses it (`convert::real_array`: booleans, complex numbers, strings, bytes,
/// datetimes, objects and masked arrays).
pub(crate) fn matrix_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<DMatrix<f64>> {
    let py = ob.py();
    let a = convert::real_array(name, ob).map_err(|e| {
        if e.is_instance_of::<PyTypeError>(py) {
            let why = e
                .value(py)
                .str()
                .and_then(|s| s.extract::<String>())
                .unwrap_or_default();
            let named = PyTypeError::new_err(format!(
                "{name} must be a real matrix (a 2-D array-like of real numbers): {why}"
            ));
            named.set_cause(py, Some(e));
            named
        } else {
            e
        }
    })?;
    let a = convert::readonly(name, &a)?;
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

/// A batch argument (states or actions): a real array, refused as `convert::real_array`
/// refuses what is not real numbers.
fn batch_arg<'py>(name: &str, ob: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    let a = convert::real_array(name, ob)?;
    convert::readonly(name, &a)
}

pub(crate) fn to_numpy<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    let a = ndarray::Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]);
    let out = a.into_pyarray(py);
    out.readwrite().make_nonwriteable();
    out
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

/// `lead` with `width` appended.
fn full_shape(lead: &[usize], width: Option<usize>) -> Vec<usize> {
    let mut shape = lead.to_vec();
    shape.extend(width);
    shape
}

/// Room for a float64 result of `shape`, or the MemoryError numpy raises for an array that
/// does not fit: the size is computed with checked arithmetic and allocated fallibly, since
/// a broadcast result can be far larger than its inputs.
fn buffer(shape: &[usize]) -> PyResult<Vec<f64>> {
    let fail = |bytes: Option<usize>| {
        let size = match bytes {
            Some(b) => format!("{:.3} GiB", b as f64 / (1u64 << 30) as f64),
            None => "more than the address space".to_string(),
        };
        PyMemoryError::new_err(format!(
            "the result, a float64 array of shape {}, needs more memory than can be \
             allocated ({size})",
            shape_str(shape)
        ))
    };
    let len = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
    let Some(len) = len else {
        return Err(fail(None));
    };
    crate::memory::try_with_capacity::<f64>("result", len)
        .map_err(|_| fail(len.checked_mul(size_of::<f64>())))
}

/// The rows of a broadcast view in row-major order: slices of it when it is contiguous
/// (an array as given), else its lanes (a broadcast, e.g. `np.broadcast_to`'s zero strides).
enum RowIter<'a> {
    Slices(std::slice::ChunksExact<'a, f64>),
    Lanes(ndarray::iter::LanesIter<'a, f64, IxDyn>),
}

impl<'a> RowIter<'a> {
    fn new(a: &'a ndarray::ArrayViewD<'a, f64>, width: usize) -> Self {
        match a.as_slice() {
            Some(s) => RowIter::Slices(s.chunks_exact(width)),
            None => RowIter::Lanes(a.rows().into_iter()),
        }
    }

    /// Copies the next row into `dst` (the caller reads exactly as many rows as there are).
    fn next_into(&mut self, dst: &mut [f64]) {
        match self {
            RowIter::Slices(rows) => dst.copy_from_slice(rows.next().expect("a row per row")),
            RowIter::Lanes(rows) => {
                let row = rows.next().expect("a row per row");
                dst.iter_mut().zip(row).for_each(|(d, &v)| *d = v);
            }
        }
    }
}

/// Rows of a batch method per chunk: about 2^20 multiply-adds (a millisecond or so) at
/// any n and m, so that a long batch, however cheap its input views, stops on Ctrl-C.
fn chunk_rows(n: usize, m: usize) -> usize {
    ((1usize << 20) / (n * (n + m)).max(1)).max(1)
}

fn run<T: Send>(py: Python<'_>, len: usize, f: impl FnOnce() -> T + Send) -> T {
    if len >= DETACH_MIN_ROWS {
        py.detach(f)
    } else {
        f()
    }
}

fn shaped(lead: &[usize], width: Option<usize>, v: Vec<f64>) -> ArrayD<f64> {
    ArrayD::from_shape_vec(IxDyn(&full_shape(lead, width)), v)
        .expect("the length matches the shape")
}

/// An optional dimension of the random preset, in [1, MAX_DIM].
fn dimension_arg(name: &'static str, ob: Option<&Bound<'_, PyAny>>) -> PyResult<Option<usize>> {
    let Some(ob) = ob.filter(|ob| !ob.is_none()) else {
        return Ok(None);
    };
    let v = integer_arg(name, ob)?;
    if (1..=lq::MAX_DIM as i128).contains(&v) {
        Ok(Some(v as usize))
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be in [1, {}], got {v}",
            lq::MAX_DIM
        )))
    }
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
        x: &Bound<'py, PyAny>,
        u: Option<&Bound<'py, PyAny>>,
        width: Option<usize>,
        f: impl Fn(&LinearQuadratic, &[f64], &[f64], &mut [f64]) + Send + Sync,
    ) -> PyResult<Bound<'py, PyAny>> {
        let s = &self.0;
        let (n, m) = (s.n_states(), s.n_actions());
        let x = batch_arg("x", x)?;
        let xv = x.as_array();
        let xl = lead_shape("x", xv.shape(), n, "state")?;
        let u = u.map(|u| batch_arg("u", u)).transpose()?;
        let uv = u.as_ref().map(|u| u.as_array());
        let lead = match &uv {
            None => xl,
            Some(uv) => {
                let ul = lead_shape("u", uv.shape(), m, "action")?;
                broadcast(&xl, &ul)?
            }
        };
        // The result is the one buffer (allocated before anything is read, so that a
        // batch too large is refused at once): the rows are read from the broadcast views
        // one at a time, as the 1-D classes read their elements, never copied whole.
        let mut out = buffer(&full_shape(&lead, width))?;
        let xb = xv
            .broadcast(IxDyn(&full_shape(&lead, Some(n))))
            .expect("the shape is a broadcast");
        let ub = uv.as_ref().map(|uv| {
            uv.broadcast(IxDyn(&full_shape(&lead, Some(m))))
                .expect("the shape is a broadcast")
        });
        let mut x_rows = RowIter::new(&xb, n);
        let mut u_rows = ub.as_ref().map(|ub| RowIter::new(ub, m));
        let len: usize = lead.iter().product();
        let w = width.unwrap_or(1);
        let (mut xi, mut ui, mut oi) = (vec![0.0; n], vec![0.0; m], vec![0.0; w]);
        let chunk = chunk_rows(n, m);
        let mut done = 0;
        while done < len {
            let k = chunk.min(len - done);
            // Each row is checked as it is read (a pass of its own over a broadcast view
            // cost seconds that Ctrl-C could not stop).
            let non_finite = run(py, len, || {
                for _ in 0..k {
                    x_rows.next_into(&mut xi);
                    if !xi.iter().all(|v| v.is_finite()) {
                        return Some("x");
                    }
                    let ur = match u_rows.as_mut() {
                        Some(rows) => {
                            rows.next_into(&mut ui);
                            if !ui.iter().all(|v| v.is_finite()) {
                                return Some("u");
                            }
                            &ui[..]
                        }
                        None => &[][..],
                    };
                    f(s, &xi, ur, &mut oi);
                    out.extend_from_slice(&oi);
                }
                None
            });
            if let Some(name) = non_finite {
                return Err(PyValueError::new_err(format!(
                    "{name} must be finite, but it contains NaN or inf"
                )));
            }
            done += k;
            if done < len {
                py.check_signals()?;
            }
        }
        into_py(py, shaped(&lead, width, out))
    }
}

#[pymethods]
impl PyLinearQuadratic {
    #[new]
    #[pyo3(signature = (A, B, Q, R, N=None, dt=0.03, gamma=0.9))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        A: &Bound<'_, PyAny>,
        B: &Bound<'_, PyAny>,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        N: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = crate::python::args::dt)] dt: f64,
        #[pyo3(from_py_with = crate::python::args::gamma)] gamma: f64,
    ) -> PyResult<Self> {
        let (a, b, q, r) = (
            matrix_arg("A", A)?,
            matrix_arg("B", B)?,
            matrix_arg("Q", Q)?,
            matrix_arg("R", R)?,
        );
        let n = N.map(|n| opt_matrix_arg("N", n)).transpose()?.flatten();
        interruptible(py, move |stop| {
            LinearQuadratic::new_interruptible(a, b, q, r, n, dt, gamma, stop)
        })
        .map(Self)
    }

    /// A named system: "paper" (the paper's 1-D system), "double_integrator" (n = 2,
    /// m = 1), or "random" (a seeded random stabilizable system of n_states x n_actions).
    #[staticmethod]
    #[pyo3(signature = (name, *, dt=0.03, gamma=0.9, n_states=None, n_actions=None, seed=0))]
    fn preset(
        py: Python<'_>,
        name: &str,
        #[pyo3(from_py_with = crate::python::args::dt)] dt: f64,
        #[pyo3(from_py_with = crate::python::args::gamma)] gamma: f64,
        n_states: Option<&Bound<'_, PyAny>>,
        n_actions: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = crate::python::args::seed)] seed: i128,
    ) -> PyResult<Self> {
        let n_states = dimension_arg("n_states", n_states)?;
        let n_actions = dimension_arg("n_actions", n_actions)?;
        let seed = u64::try_from(seed).map_err(|_| {
            PyValueError::new_err(format!("seed must be in [0, 2**64), got {seed}"))
        })?;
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
        interruptible(py, move |stop| preset.build_interruptible(dt, gamma, stop)).map(Self)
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
        x: Bound<'py, PyAny>,
        u: Bound<'py, PyAny>,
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
        x: Bound<'py, PyAny>,
        u: Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.per_row(py, &x, Some(&u), None, |s, x, u, o| o[0] = s.reward(x, u))
    }

    /// pi*(x) = -Kx (unconstrained), shape (..., m).
    fn policy<'py>(&self, py: Python<'py>, x: Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.0.n_actions();
        self.per_row(py, &x, None, Some(m), |s, x, _, o| s.policy(x, o))
    }

    /// V*(x) = -x'Px.
    fn value<'py>(&self, py: Python<'py>, x: Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.per_row(py, &x, None, None, |s, x, _, o| o[0] = s.value(x))
    }

    /// A*(x, u) = -(u + Kx)'S(u + Kx).
    fn advantage<'py>(
        &self,
        py: Python<'py>,
        x: Bound<'py, PyAny>,
        u: Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.per_row(py, &x, Some(&u), None, |s, x, u, o| {
            o[0] = s.advantage(x, u)
        })
    }

    /// Q*(x, u) = V*(x) + dt A*(x, u).
    fn q_value<'py>(
        &self,
        py: Python<'py>,
        x: Bound<'py, PyAny>,
        u: Bound<'py, PyAny>,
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
