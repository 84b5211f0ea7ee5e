//! The paper's two readings of its greedy action (notes section 5), shared by every learner.
//!
//! The paper says both that "when calculating the maximum A or Q value in a given state,
//! only actions in this range were considered" and that "at any given time, the policy of
//! each system was a linear function". [`Reading::Box`] takes the first literally: the true
//! maximum over u in [-1, 1], which for a convex A (or Q) sits on an end point.
//! [`Reading::Linear`] takes the second: the greedy action is always the linear policy's,
//! the vertex of the quadratic in u clipped to the box, and the "maximum" (update 7's max,
//! A_ref in 10-13) is the quadratic there. Both are exact implementations of a reading; the
//! paper does not say which its code used, so the project measures both. The paper's 1-D
//! learners default to the box reading, the learners of a `LinearQuadratic` system to the
//! linear one (the box reading needs a single action there).

use crate::error::ParamError;

/// Which reading of the paper's greedy action a learner uses (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Reading {
    /// The true maximum of the quadratic over u in [-1, 1] (bang-bang for w4 >= 0).
    #[default]
    Box,
    /// The linear policy's action u = clip(-w3 x / (2 w4), -1, 1) for every sign of w4.
    Linear,
}

impl Reading {
    pub fn name(self) -> &'static str {
        match self {
            Reading::Box => "box",
            Reading::Linear => "linear",
        }
    }

    pub fn parse(name: &str) -> Result<Self, ParamError> {
        match name {
            "box" => Ok(Reading::Box),
            "linear" => Ok(Reading::Linear),
            _ => Err(ParamError::new(
                "maximizer",
                format!("maximizer must be 'box' or 'linear', got {name:?}"),
            )),
        }
    }
}
