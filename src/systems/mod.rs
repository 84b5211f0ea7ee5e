//! The system family: a linear system with a quadratic reward, dx/dt = A x + B u,
//! r(x, u) = -(x'Qx + 2 x'Nu + u'Ru), the action held for `dt` seconds and rewards discounted
//! by gamma per unit of time (the paper's eq. 1 and 17).
//!
//! - [`LinearQuadratic`] is any such system (n states, m actions) with its exact one-step
//!   model ([`discretize`]) and its exact optimal solution ([`riccati`]);
//! - [`paper`] is the paper's system, the 1 x 1 case dx/dt = u, r = -x^2 - u^2 (eq. 16), in
//!   closed form (eq. 18-23): the same numbers as `LinearQuadratic` to rounding (tested), with
//!   no matrix code, so that the hand-tuned 1-D kernels and environments can run on it;
//! - [`Preset`] names the systems of the environments and the experiments.

mod checks;
mod discretize;
pub mod linear_quadratic;
mod matrix;
pub mod paper;
mod presets;
mod riccati;

pub use linear_quadratic::{INTERRUPTED, LinearQuadratic, MAX_DIM};
pub use paper::{DiscountIntegrals, OptimalSolution, PaperSystem, discount_integrals};
pub use presets::Preset;
pub use riccati::Interrupt;

use crate::error::ParamError;

/// The largest time step accepted: beyond it dt^4 (in the Riccati coefficients) would
/// approach the floating-point range, and no experiment needs steps that long.
pub const DT_MAX: f64 = 1e6;

/// Checks a time step: finite and in [0, DT_MAX].
pub fn check_dt(dt: f64) -> Result<f64, ParamError> {
    if dt.is_finite() && (0.0..=DT_MAX).contains(&dt) {
        Ok(dt)
    } else {
        Err(ParamError::new(
            "dt",
            format!("dt must be a finite number in [0, {DT_MAX:e}], got {dt:?}"),
        ))
    }
}

/// Checks a discount factor: in (0, 1].
pub fn check_gamma(gamma: f64) -> Result<f64, ParamError> {
    if gamma > 0.0 && gamma <= 1.0 {
        Ok(gamma)
    } else {
        Err(ParamError::new(
            "gamma",
            format!("gamma must be in (0, 1], got {gamma:?}"),
        ))
    }
}
