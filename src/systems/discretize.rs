//! The exact one-step model of a linear quadratic system (zero-order hold): the map
//! x' = Ad x + Bd u and the discounted reward of one step R_dt(x, u) = -z'Wz, z = (x, u)
//! (eq. 18 in n dimensions), both from block matrix exponentials (Van Loan, 1978), in the
//! scaled form of [`super::riccati`]: a = (Ad - I)/dt, b = Bd/dt and w = W/dt stay O(1) as
//! dt -> 0 and are A, B and the cost matrix M at dt = 0.

use nalgebra::DMatrix;

use super::checks::err;
use super::matrix::{finite, symmetric};
use crate::error::ParamError;

/// Above this 1-norm of the exponentials' arguments (dt times A, B and the discount rate),
/// e^x would overflow or lose every digit; such a dt is rejected.
const MAX_EXP_NORM: f64 = 600.0;

/// The one-step model in scaled form.
pub(super) struct Discretized {
    pub ad: DMatrix<f64>,
    /// (Ad - I)/dt, A at dt = 0.
    pub a: DMatrix<f64>,
    /// Bd/dt, B at dt = 0.
    pub b: DMatrix<f64>,
    /// W/dt, the cost matrix M at dt = 0.
    pub w: DMatrix<f64>,
}

/// Ad, (Ad - I)/dt, Bd/dt and W/dt for dt >= 0 and the discount rate ln(1/gamma).
#[allow(clippy::too_many_arguments)]
pub(super) fn discretize(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    nn: &DMatrix<f64>,
    dt: f64,
    rate: f64,
) -> Result<Discretized, ParamError> {
    let n = a.nrows();
    let m = b.ncols();
    // The one-step map: exp(dt [[A, I, B], [0, 0, 0], [0, 0, 0]]) holds Ad, phi1(A dt)
    // = Int_0^1 e^{A dt s} ds and phi1(A dt) B = Bd/dt.
    let p_dim = n + m;
    let (ad, a_scaled, b_scaled, w) = if dt == 0.0 {
        let mut w = DMatrix::zeros(p_dim, p_dim);
        w.view_mut((0, 0), (n, n)).copy_from(q);
        w.view_mut((0, n), (n, m)).copy_from(nn);
        w.view_mut((n, 0), (m, n)).copy_from(&nn.transpose());
        w.view_mut((n, n), (m, m)).copy_from(r);
        (DMatrix::identity(n, n), a.clone(), b.clone(), w)
    } else {
        let mut f = DMatrix::zeros(2 * n + m, 2 * n + m);
        f.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
        f.view_mut((0, n), (n, n)).fill_with_identity();
        f.view_mut((0, 2 * n), (n, m)).copy_from(b);
        // Scaling the I and B blocks by 1 instead of dt gives phi1 and Bd/dt directly.
        let e = expm(&f)?;
        let ad = e.view((0, 0), (n, n)).into_owned();
        let phi1 = e.view((0, n), (n, n)).into_owned();
        let b_scaled = e.view((0, 2 * n), (n, m)).into_owned();
        let a_scaled = a * phi1;
        // The reward: with G = F - (rate/2) I, F = [[A, B], [0, 0]] the dynamics of
        // z = (x, u), W = Int_0^dt e^{G'tau} M e^{G tau} dtau. Van Loan: the top right
        // block of exp([[-G'dt, M], [0, G dt]]) is W/dt once multiplied by e^{G dt}'
        // (M unscaled again gives W/dt rather than W).
        let mut g = DMatrix::zeros(p_dim, p_dim);
        g.view_mut((0, 0), (n, n)).copy_from(a);
        g.view_mut((0, n), (n, m)).copy_from(b);
        for i in 0..p_dim {
            g[(i, i)] -= 0.5 * rate;
        }
        let g = g * dt;
        let mut c = DMatrix::zeros(2 * p_dim, 2 * p_dim);
        c.view_mut((0, 0), (p_dim, p_dim))
            .copy_from(&(-g.transpose()));
        c.view_mut((0, p_dim), (n, n)).copy_from(q);
        c.view_mut((0, p_dim + n), (n, m)).copy_from(nn);
        c.view_mut((n, p_dim), (m, n)).copy_from(&nn.transpose());
        c.view_mut((n, p_dim + n), (m, m)).copy_from(r);
        c.view_mut((p_dim, p_dim), (p_dim, p_dim)).copy_from(&g);
        let e = expm(&c)?;
        let w =
            e.view((p_dim, p_dim), (p_dim, p_dim)).transpose() * e.view((0, p_dim), (p_dim, p_dim));
        (ad, a_scaled, b_scaled, symmetric(&w))
    };
    if !(finite(&ad) && finite(&a_scaled) && finite(&b_scaled) && finite(&w)) {
        return Err(err("dt", "dt is too long for this system: exp overflows"));
    }
    Ok(Discretized {
        ad,
        a: a_scaled,
        b: b_scaled,
        w,
    })
}

/// exp(m) after checking that its argument is in the range where it is accurate.
fn expm(m: &DMatrix<f64>) -> Result<DMatrix<f64>, ParamError> {
    let norm = m
        .column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    if norm.is_nan() || norm > MAX_EXP_NORM {
        return Err(err(
            "dt",
            format!(
                "dt is too long for this system: the one-step map needs exp of a matrix of \
                 1-norm {norm:e} (dt times A, B and ln(1/gamma)), above the {MAX_EXP_NORM} at \
                 which it would overflow; take a shorter dt"
            ),
        ));
    }
    let e = m.exp();
    if finite(&e) {
        Ok(e)
    } else {
        Err(err("dt", "dt is too long for this system: exp overflows"))
    }
}
