//! Python arguments turned into validated Rust values, for every binding.
//!
//! Two rules hold throughout, so that Ctrl-C is never lost in argument conversion:
//!
//! - Only a conversion error of the value itself (TypeError, ValueError, OverflowError)
//!   becomes the named error raised here. Anything else, above all a KeyboardInterrupt
//!   raised while numpy or the object's own `__float__`, `__index__` or `__array__` ran,
//!   propagates unchanged.
//! - No Python object is formatted with Rust's `Display` (which calls `str()` and reports
//!   its errors, a pending KeyboardInterrupt included, as "Exception ignored" instead of
//!   raising them), and dtypes are told apart by their type numbers, not by conversions
//!   that build and drop error messages.
//!
//! What has no meaning as a real number is refused, following numpy's own distinctions:
//! booleans, complex numbers (numpy drops the imaginary part with a warning), datetimes,
//! strings and objects, and masked arrays (whose mask `numpy.asarray` silently drops).

use numpy::npyffi::NPY_TYPES;
use numpy::{
    PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyOverflowError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyInt, PyType};

/// The name of `ob`'s type, for messages.
fn type_name(ob: &Bound<'_, PyAny>) -> PyResult<String> {
    ob.get_type().name()?.extract()
}

/// Whether `e` is an error converting the value itself (as opposed to an interrupt, a
/// MemoryError or a bug in the object's own methods).
fn is_conversion_error(py: Python<'_>, e: &PyErr) -> bool {
    e.is_instance_of::<PyTypeError>(py)
        || e.is_instance_of::<PyValueError>(py)
        || e.is_instance_of::<PyOverflowError>(py)
}

/// The message of a Python exception, read so that an error while reading it propagates.
fn message(py: Python<'_>, e: &PyErr) -> PyResult<String> {
    e.value(py).str()?.extract()
}

/// Whether `ob`'s type is a boolean (Python's or numpy's): not a number here.
fn is_boolean(ob: &Bound<'_, PyAny>) -> PyResult<bool> {
    Ok(ob.is_instance_of::<PyBool>() || matches!(type_name(ob)?.as_str(), "bool" | "bool_"))
}

/// A boolean argument (Python's or numpy's bool), with a TypeError naming it for anything
/// else: an integer or a float is not taken for a flag.
pub(crate) fn bool_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<bool> {
    if is_boolean(ob)? {
        ob.is_truthy()
    } else {
        Err(PyTypeError::new_err(format!(
            "{name} must be a bool (True or False), got {}",
            type_name(ob)?
        )))
    }
}

/// A real-number argument, with a TypeError naming it for anything that is not one
/// (booleans and complex numbers included: `float()` would take numpy's with a warning).
pub(crate) fn real_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<f64> {
    let py = ob.py();
    let refuse =
        |what: String| PyTypeError::new_err(format!("{name} must be a real number, got {what}"));
    if is_boolean(ob)? || type_name(ob)?.contains("complex") {
        return Err(refuse(type_name(ob)?));
    }
    ob.extract::<f64>().or_else(|e| {
        if is_conversion_error(py, &e) {
            Err(refuse(type_name(ob)?))
        } else {
            Err(e)
        }
    })
}

/// An optional real-number argument (None allowed), read with a TypeError that names it.
pub(crate) fn opt_real_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    if ob.is_none() {
        Ok(None)
    } else {
        real_arg(name, ob).map(Some)
    }
}

/// An integer argument (ranges are checked by the caller), with a TypeError naming it for
/// anything that is not an integer (booleans included) and a ValueError naming it for an
/// integer beyond every accepted range (beyond 128 bits).
pub(crate) fn integer_arg(name: &str, ob: &Bound<'_, PyAny>) -> PyResult<i128> {
    let py = ob.py();
    if is_boolean(ob)? {
        return Err(PyTypeError::new_err(format!(
            "{name} must be an integer, got bool"
        )));
    }
    ob.extract::<i128>().or_else(|e| {
        if e.is_instance_of::<PyOverflowError>(py) {
            let v: String = match ob.cast::<PyInt>() {
                Ok(v) => v.str()?.extract()?,
                Err(_) => String::new(),
            };
            Err(PyValueError::new_err(format!(
                "{name} is far outside its accepted range, got {v}"
            )))
        } else if is_conversion_error(py, &e) {
            Err(PyTypeError::new_err(format!(
                "{name} must be an integer, got {}",
                type_name(ob)?
            )))
        } else {
            Err(e)
        }
    })
}

/// `numpy.ma.MaskedArray`, looked up once.
fn masked_array_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    static MASKED: PyOnceLock<Py<PyType>> = PyOnceLock::new();
    MASKED.import(py, "numpy.ma", "MaskedArray")
}

/// `a` as a float64 array in native byte order, if it is one.
fn as_native_f64<'a, 'py>(
    a: &'a Bound<'py, PyUntypedArray>,
) -> Option<&'a Bound<'py, PyArrayDyn<f64>>> {
    let dtype = a.dtype();
    (dtype.num() == NPY_TYPES::NPY_DOUBLE as i32 && dtype.is_native_byteorder() != Some(false))
        // SAFETY: the element type was just checked to be native float64.
        .then(|| unsafe { a.cast_unchecked::<PyArrayDyn<f64>>() })
}

/// A real array argument (any shape; a number is 0-d) as a float64 array, converted as
/// `numpy.asarray` does, with errors naming it: TypeError for what is not real numbers
/// (see the module documentation), the conversion's own error class otherwise.
pub(crate) fn real_array<'py>(
    name: &str,
    ob: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = ob.py();
    if let Ok(a) = ob.cast_exact::<PyUntypedArray>()
        && let Some(a) = as_native_f64(a)
    {
        return Ok(a.clone());
    }
    if ob.is_instance(masked_array_type(py)?)? {
        return Err(PyTypeError::new_err(format!(
            "{name} must not be a masked array (numpy.asarray would drop its mask): pass \
             {name}.filled(value) or {name}.compressed()"
        )));
    }
    let np = py.import("numpy")?;
    let a = np.call_method1("asarray", (ob,)).or_else(|e| {
        if is_conversion_error(py, &e) {
            let text = format!(
                "{name} must be an array of real numbers: {}",
                message(py, &e)?
            );
            let named = if e.is_instance_of::<PyTypeError>(py) {
                PyTypeError::new_err(text)
            } else {
                PyValueError::new_err(text)
            };
            named.set_cause(py, Some(e));
            Err(named)
        } else {
            Err(e)
        }
    })?;
    let a = a.cast_into::<PyUntypedArray>()?;
    let dtype = a.dtype();
    let refused = match dtype.kind() {
        b'f' | b'i' | b'u' => None,
        b'b' => Some("booleans are not numbers here: convert with .astype(float) to mean 0 and 1"),
        b'c' => Some("the imaginary part would be lost: pass .real if it is 0"),
        _ => Some("only integer and float dtypes are accepted"),
    };
    if let Some(why) = refused {
        return Err(PyTypeError::new_err(format!(
            "{name} must be an array of real numbers, got dtype {} ({why})",
            dtype.str()?.extract::<String>()?
        )));
    }
    if let Some(f) = as_native_f64(&a) {
        return Ok(f.clone());
    }
    let a = a
        .call_method1("astype", (np.getattr("float64")?,))?
        .cast_into::<PyUntypedArray>()?;
    as_native_f64(&a)
        .cloned()
        .ok_or_else(|| PyTypeError::new_err(format!("{name} could not be read as float64")))
}

/// Read access to a converted argument (refused only if some Rust extension holds it
/// writable at the same time).
pub(crate) fn readonly<'py>(
    name: &str,
    a: &Bound<'py, PyArrayDyn<f64>>,
) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    a.try_readonly()
        .map_err(|e| PyValueError::new_err(format!("{name} cannot be read: {e}")))
}

/// The values of an argument already converted to float64, in row-major order, refused
/// unless all are finite.
fn finite_copy(name: &str, a: &Bound<'_, PyArrayDyn<f64>>) -> PyResult<Vec<f64>> {
    let out = readonly(name, a)?
        .as_array()
        .iter()
        .copied()
        .collect::<Vec<f64>>();
    if out.iter().all(|x| x.is_finite()) {
        Ok(out)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be finite, but it contains NaN or inf"
        )))
    }
}

/// A real array argument of shape (n,) (one value per system), finite, copied out.
pub(crate) fn real_vector(name: &str, ob: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
    let a = real_array(name, ob)?;
    if a.shape() != [n] {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape ({n},) (one value per system), got {:?}",
            a.shape()
        )));
    }
    finite_copy(name, &a)
}

/// A shape as Python writes it: `(5,)`, `(5, 2)`.
pub(crate) fn shape_str(shape: &[usize]) -> String {
    match shape {
        [d] => format!("({d},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A real array argument of exactly `shape` (`what` says what its rows are, for the
/// message), finite, copied out in row-major order.
pub(crate) fn real_shaped(
    name: &str,
    ob: &Bound<'_, PyAny>,
    shape: &[usize],
    what: &str,
) -> PyResult<Vec<f64>> {
    let a = real_array(name, ob)?;
    if a.shape() != shape {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape {} ({what}), got {}",
            shape_str(shape),
            shape_str(a.shape())
        )));
    }
    finite_copy(name, &a)
}
