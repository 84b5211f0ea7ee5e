//! Bindings of the system family (`crate::systems`): the paper's closed form (`LQRSolution`,
//! `lqr_step`, `discount_integrals`) and any linear quadratic system (`LinearQuadratic`).

pub(super) mod linear_quadratic;
mod paper;

use pyo3::prelude::*;

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    paper::register(m)?;
    linear_quadratic::register(m)
}
