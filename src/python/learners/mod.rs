//! Bindings of the learners (`crate::learners`), mirroring it: `common` below everything
//! (what both classes and both halves share), `paper` (the 1-D learners' arguments) and
//! `linear_quadratic` (the n-dimensional half), and `classes` on top, the two Python
//! classes that dispatch to either half.

mod advantage_learning;
mod classes;
mod common;
mod linear_quadratic;
mod paper;

use pyo3::prelude::*;

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<common::PyLearnResult>()?;
    classes::register(m)
}
