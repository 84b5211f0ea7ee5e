//! The named systems of the environments and the experiments.

use nalgebra::DMatrix;

use super::checks::err;
use super::linear_quadratic::{LinearQuadratic, MAX_DIM};
use super::riccati::Interrupt;
use crate::error::ParamError;

/// The named systems of the environment and the experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// The paper's system: dx/dt = u, r = -x^2 - u^2.
    Paper,
    /// dx1/dt = x2, dx2/dt = u, r = -(x1^2 + x2^2 + u^2).
    DoubleIntegrator,
    /// A and B with independent N(0, 1/n) entries from a Xoshiro256++ stream seeded by
    /// `seed` (typically a few unstable modes), Q = I, R = I, N = 0; draws are repeated
    /// (from the same stream) until the system is stabilizable.
    Random {
        n_states: usize,
        n_actions: usize,
        seed: u64,
    },
}

impl Preset {
    pub fn build(self, dt: f64, gamma: f64) -> Result<LinearQuadratic, ParamError> {
        self.build_interruptible(dt, gamma, &|| false)
    }

    /// [`Preset::build`] with the cancellation hook of
    /// [`LinearQuadratic::new_interruptible`].
    pub fn build_interruptible(
        self,
        dt: f64,
        gamma: f64,
        interrupt: Interrupt<'_>,
    ) -> Result<LinearQuadratic, ParamError> {
        let new =
            |a, b, q, r| LinearQuadratic::new_interruptible(a, b, q, r, None, dt, gamma, interrupt);
        let eye = |k: usize| DMatrix::<f64>::identity(k, k);
        match self {
            Preset::Paper => new(DMatrix::zeros(1, 1), eye(1), eye(1), eye(1)),
            Preset::DoubleIntegrator => new(
                DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
                DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
                eye(2),
                eye(1),
            ),
            Preset::Random {
                n_states: n,
                n_actions: m,
                seed,
            } => {
                if n == 0 || n > MAX_DIM {
                    return Err(err(
                        "n_states",
                        format!("n_states must be in [1, {MAX_DIM}], got {n}"),
                    ));
                }
                if m == 0 || m > MAX_DIM {
                    return Err(err(
                        "n_actions",
                        format!("n_actions must be in [1, {MAX_DIM}], got {m}"),
                    ));
                }
                let mut rng = crate::rng::generator(seed);
                let scale = 1.0 / (n as f64).sqrt();
                let mut last = None;
                for _ in 0..100 {
                    let a = DMatrix::from_fn(n, n, |_, _| scale * crate::rng::normal(&mut rng));
                    let b = DMatrix::from_fn(n, m, |_, _| scale * crate::rng::normal(&mut rng));
                    match new(a, b, eye(n), eye(m)) {
                        Ok(s) => return Ok(s),
                        // Only a draw that is not stabilizable is redrawn; a bad dt or
                        // gamma is the caller's error.
                        Err(e) if e.name == "B" => last = Some(e),
                        Err(e) => return Err(e),
                    }
                }
                Err(last.expect("the loop ran"))
            }
        }
    }
}
