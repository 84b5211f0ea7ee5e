//! The checks of the learners' parameters (each an error naming the argument), and the
//! divergence check of their weights.
//!
//! # Divergence
//! The paper has no divergence rule, and by default neither do the learners: a system
//! diverges only when an update leaves one of its weights non-finite, which can never come
//! back. Large excursions that return are left alone. An explicit `divergence_bound` (the
//! paper's 1-D learners only) adds a rule: a weight larger in magnitude than the bound also
//! marks divergence. Either way, the update that diverged is undone, the system is marked in
//! `diverged` and frozen (never updated again), and the criterion can no longer be met.

use crate::error::ParamError;

/// The weight bound of a learner's divergence check: the explicit `divergence_bound`, or
/// f64::MAX when there is none, so that [`within`] then rejects non-finite weights only.
pub(crate) fn weight_bound(divergence_bound: Option<f64>) -> f64 {
    divergence_bound.unwrap_or(f64::MAX)
}

/// Checks an explicit divergence bound: finite and > 0 (None: the paper's, no bound).
pub fn check_divergence_bound(v: Option<f64>) -> Result<Option<f64>, ParamError> {
    match v {
        Some(b) if !(b.is_finite() && b > 0.0) => Err(ParamError::new(
            "divergence_bound",
            format!("divergence_bound must be None or a finite number > 0, got {b}"),
        )),
        _ => Ok(v),
    }
}

/// Checks a learning rate: finite and > 0.
pub fn check_rate(name: &'static str, v: f64) -> Result<f64, ParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ParamError::new(
            name,
            format!("{name} must be a finite number > 0, got {v}"),
        ))
    }
}

pub fn check_noise(v: f64) -> Result<f64, ParamError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(ParamError::new(
            "reward_noise_std",
            format!("reward_noise_std must be a finite number >= 0, got {v}"),
        ))
    }
}

pub fn check_explore_prob(v: f64) -> Result<f64, ParamError> {
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(ParamError::new(
            "explore_prob",
            format!("explore_prob must be in [0, 1], got {v}"),
        ))
    }
}

pub fn check_n_systems(n: usize) -> Result<usize, ParamError> {
    if n >= 1 {
        Ok(n)
    } else {
        Err(ParamError::new(
            "n_systems",
            format!("n_systems must be >= 1, got {n}"),
        ))
    }
}

pub fn check_tol(v: f64) -> Result<f64, ParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ParamError::new(
            "tol",
            format!("tol must be a finite number > 0 (or None), got {v}"),
        ))
    }
}

/// Whether every weight is within the divergence bound (a finite bound >= 0).
///
/// Compared as integers: for |v| the bit patterns order like the values, and NaN and
/// infinity lie above every finite number, so this is `|v| <= bound` for each weight (false
/// for non-finite ones) in one maximum and one comparison per weight, vectorized.
#[inline(always)]
pub(crate) fn within(bound: f64, w: &[f64]) -> bool {
    let magnitude = |v: &f64| v.to_bits() & !(1u64 << 63);
    w.iter().map(magnitude).fold(0, u64::max) <= bound.to_bits()
}
