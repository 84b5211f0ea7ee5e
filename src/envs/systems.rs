//! What each system brings to an episode ([`EpisodeSystem`]): its step, and its default
//! bound, exact in closed form for the paper's 1 x 1 system and computed step by step for
//! a general [`LinearQuadratic`].

use std::sync::Arc;

use super::episode::{EpisodeConfig, EpisodeSystem, REACH_MARGIN};
use crate::error::ParamError;
use crate::systems::{LinearQuadratic, PaperSystem};

impl EpisodeSystem for PaperSystem {
    type State = [f64; 1];
    type Action = [f64; 1];

    const CONTINUOUS_TIME_NOTE: &'static str = ", which only the learners support";

    fn dt(&self) -> f64 {
        PaperSystem::dt(self)
    }

    fn zero_state(&self) -> [f64; 1] {
        [0.0]
    }

    fn zero_action(&self) -> [f64; 1] {
        [0.0]
    }

    #[inline]
    fn transition(&self, x: &[f64; 1], u: &[f64; 1], next: &mut [f64; 1]) -> f64 {
        let (x, reward) = self.step(x[0], u[0]);
        next[0] = x;
        reward
    }

    /// x' = x + dt u (eq. 16 discretized).
    fn one_step_reach(&self, x_bound: f64) -> f64 {
        (x_bound + PaperSystem::dt(self)) * (1.0 + REACH_MARGIN)
    }

    /// Defaults to the largest |x| reachable within an episode, so that a time-limited
    /// episode never leaves the observation space, and to 100 for episodes without a time
    /// limit; at most the largest float32 (observations are float32).
    fn x_bound(
        &self,
        given: Option<f64>,
        init_max: f64,
        time_steps: Option<u64>,
    ) -> Result<f64, ParamError> {
        let dt = PaperSystem::dt(self);
        let x_bound = match (given, time_steps) {
            (Some(b), _) => {
                if !(b.is_finite() && b > init_max) {
                    return Err(ParamError::new(
                        "x_bound",
                        format!(
                            "x_bound must be finite and larger than every initial |x| ({init_max}), got {b}"
                        ),
                    ));
                }
                b
            }
            // |u| <= 1 moves x by at most dt per step; the relative margin covers the
            // rounding of the repeated additions.
            (None, Some(n)) => (init_max + n as f64 * dt) * (1.0 + 1e-9),
            (None, None) => 100.0_f64.max(2.0 * init_max),
        };
        // Observations are float32: a bound beyond float32's range would make the
        // observation box infinite.
        if x_bound > f32::MAX as f64 {
            let name = if given.is_some() {
                "x_bound"
            } else {
                "init_range"
            };
            return Err(ParamError::new(
                name,
                format!(
                    "the observation bound x_bound must be at most {:e} (the largest float32), \
                     got {x_bound:e} ({})",
                    f32::MAX,
                    if given.is_some() {
                        "given"
                    } else {
                        "implied by init_range and episode_time"
                    }
                ),
            ));
        }
        Ok(x_bound)
    }
}

impl EpisodeConfig<PaperSystem> {
    /// The paper's environment: its system from `dt` and `gamma` (validated with the
    /// model's own messages), then [`EpisodeConfig::new`].
    #[allow(clippy::too_many_arguments)]
    pub fn paper(
        dt: f64,
        gamma: f64,
        reward_noise_std: f64,
        init_low: f64,
        init_high: f64,
        episode_time: Option<f64>,
        x_bound: Option<f64>,
        max_episode_steps: Option<u64>,
    ) -> Result<Self, ParamError> {
        let system = PaperSystem::new(dt, gamma)?;
        Self::new(
            system,
            reward_noise_std,
            init_low,
            init_high,
            episode_time,
            x_bound,
            max_episode_steps,
        )
    }
}

/// The largest default bound: beyond it float32 observations would lose the box.
const MAX_DEFAULT_BOUND: f64 = 1e30;
/// The longest episode whose default x_bound is computed (step by step, about 0.1 us a
/// step): beyond it the caller gives x_bound, rather than wait minutes in a constructor
/// that Ctrl-C cannot interrupt.
const MAX_BOUND_STEPS: u64 = 100_000_000;

/// The largest |x_i| reachable within `steps` steps from an initial state with every
/// |x_i| <= `init_max` under actions in [-1, 1]^m: max over k <= steps of
/// ||Ad^k||_inf init_max + Sum_{j<k} ||Ad^j Bd||_inf (exact for the paper's system, an
/// upper bound in general). None once it passes `MAX_DEFAULT_BOUND`.
fn reachable_bound(system: &LinearQuadratic, init_max: f64, steps: u64) -> Option<f64> {
    let ad = system.ad();
    let bd = system.bd();
    let inf_norm = |m: &nalgebra::DMatrix<f64>| {
        m.row_iter()
            .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    let mut power = nalgebra::DMatrix::<f64>::identity(ad.nrows(), ad.ncols());
    // Products into buffers made once (the same gemm that `*` calls, so the same bits):
    // an allocation a step was most of the cost of a long episode.
    let mut next = power.clone();
    let mut power_bd = nalgebra::DMatrix::<f64>::zeros(bd.nrows(), bd.ncols());
    let mut input_sum = 0.0;
    let mut best = init_max;
    for _ in 0..steps {
        power_bd.gemm(1.0, &power, bd, 0.0);
        input_sum += inf_norm(&power_bd);
        next.gemm(1.0, ad, &power, 0.0);
        std::mem::swap(&mut power, &mut next);
        let bound = inf_norm(&power) * init_max + input_sum;
        best = best.max(bound);
        if best.is_nan() || best > MAX_DEFAULT_BOUND {
            return None;
        }
        // Once Ad^k is negligible and the input sum has stopped growing, it only grows by
        // rounding: the rest adds nothing.
        if inf_norm(&power) < 1e-300 {
            break;
        }
    }
    Some(best)
}

impl EpisodeSystem for Arc<LinearQuadratic> {
    type State = Vec<f64>;
    type Action = Vec<f64>;

    const CONTINUOUS_TIME_NOTE: &'static str = "";

    fn dt(&self) -> f64 {
        LinearQuadratic::dt(self)
    }

    fn zero_state(&self) -> Vec<f64> {
        vec![0.0; self.n_states()]
    }

    fn zero_action(&self) -> Vec<f64> {
        vec![0.0; self.n_actions()]
    }

    fn try_zeros(&self) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        // No error message here: the allocator has just refused, and the caller frees
        // memory before it writes one.
        let zeros = |k: usize| {
            let mut v = Vec::new();
            v.try_reserve_exact(k).ok()?;
            v.resize(k, 0.0);
            Some(v)
        };
        let n = self.n_states();
        Some((zeros(n)?, zeros(self.n_actions())?, zeros(n)?))
    }

    /// O(n^2 + nm): it dominates a step.
    #[inline]
    fn transition(&self, x: &Vec<f64>, u: &Vec<f64>, next: &mut Vec<f64>) -> f64 {
        let reward = self.reward(x, u);
        self.next_state(x, u, next);
        reward
    }

    /// x' = Ad x + Bd u: ||Ad||_inf x_bound + ||Bd||_inf.
    fn one_step_reach(&self, x_bound: f64) -> f64 {
        let inf_norm = |m: &nalgebra::DMatrix<f64>| {
            m.row_iter()
                .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
                .fold(0.0, f64::max)
        };
        (inf_norm(self.ad()) * x_bound + inf_norm(self.bd())) * (1.0 + REACH_MARGIN)
    }

    /// Defaults to the largest state reachable within an episode ([`reachable_bound`]),
    /// and to 100 for episodes without a time limit.
    fn x_bound(
        &self,
        given: Option<f64>,
        init_max: f64,
        time_steps: Option<u64>,
    ) -> Result<f64, ParamError> {
        Ok(match (given, time_steps) {
            (Some(b), _) => {
                if !(b.is_finite() && b > init_max && b <= f32::MAX as f64) {
                    return Err(ParamError::new(
                        "x_bound",
                        format!(
                            "x_bound must be finite (a float32) and larger than every initial \
                             |x_i| ({init_max}), got {b}"
                        ),
                    ));
                }
                b
            }
            (None, Some(steps)) => {
                if steps > MAX_BOUND_STEPS {
                    return Err(ParamError::new(
                        "x_bound",
                        format!(
                            "the default x_bound, the largest state reachable in an episode, \
                             is computed step by step, and an episode here is {steps} steps \
                             (more than {MAX_BOUND_STEPS}): give x_bound, or a shorter \
                             episode_time or a longer dt"
                        ),
                    ));
                }
                let b = reachable_bound(self, init_max, steps).ok_or_else(|| {
                    ParamError::new(
                        "x_bound",
                        format!(
                            "the default x_bound, the largest state reachable in an episode \
                             of {steps} steps, passes {MAX_DEFAULT_BOUND:e} for this system \
                             (its open loop is unstable): give x_bound (leaving it then \
                             terminates the episode) or a shorter episode_time"
                        ),
                    )
                })?;
                // The relative margin covers the rounding of the repeated steps.
                (b * (1.0 + 1e-9)).max(init_max * (1.0 + 1e-9))
            }
            (None, None) => 100.0_f64.max(2.0 * init_max),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::episode::{Env, Episode};
    use crate::systems::Preset;

    type LqConfig = EpisodeConfig<Arc<LinearQuadratic>>;

    fn config(preset: Preset, noise: f64) -> LqConfig {
        let system = Arc::new(preset.build(0.03, 0.9).unwrap());
        EpisodeConfig::new(system, noise, -1.0, 1.0, Some(10.0), None, None).unwrap()
    }

    #[test]
    fn bad_paper_config() {
        let e = |r: Result<EpisodeConfig<PaperSystem>, ParamError>| r.unwrap_err().name;
        let paper = EpisodeConfig::paper;
        assert_eq!(e(paper(0.0, 0.9, 0.0, -1.0, 1.0, None, None, None)), "dt");
        assert_eq!(
            e(paper(0.1, 0.9, -1.0, -1.0, 1.0, None, None, None)),
            "reward_noise_std"
        );
        assert_eq!(
            e(paper(0.1, 0.9, 0.0, 1.0, -1.0, None, None, None)),
            "init_range"
        );
        assert_eq!(
            e(paper(0.1, 0.9, 0.0, -1.0, 1.0, Some(0.0), None, None)),
            "episode_time"
        );
        assert_eq!(
            e(paper(0.1, 0.9, 0.0, -1.0, 1.0, None, Some(0.5), None)),
            "x_bound"
        );
    }

    #[test]
    fn an_episode_too_long_to_bound_asks_for_x_bound() {
        let system = Arc::new(Preset::DoubleIntegrator.build(1e-9, 0.9).unwrap());
        let e = LqConfig::new(system.clone(), 0.0, -1.0, 1.0, Some(10.0), None, None).unwrap_err();
        assert!(
            e.name == "x_bound" && e.message.contains("give x_bound"),
            "{e:?}"
        );
        // With x_bound it is fine.
        assert!(LqConfig::new(system, 0.0, -1.0, 1.0, Some(10.0), Some(50.0), None).is_ok());
    }

    #[test]
    fn the_papers_system_in_general_form_is_the_papers_env() {
        let c = config(Preset::Paper, 0.1);
        let one = EpisodeConfig::paper(0.03, 0.9, 0.1, -1.0, 1.0, Some(10.0), None, None).unwrap();
        assert_eq!(c.max_episode_steps, one.max_episode_steps);
        assert!((c.x_bound - one.x_bound).abs() <= 1e-12 * one.x_bound);
        let mut a = Episode::new(&c, 7);
        let mut b = Env::new(one, 7);
        a.reset(&c, None);
        assert_eq!(a.x(), b.reset(None));
        for k in 0..400 {
            let u = ((k as f64) * 0.37).sin() * 1.5;
            let s = a.step(&c, [u]);
            let t = b.step([u]);
            assert_eq!(a.x(), b.x());
            assert!((s.reward - t.reward).abs() <= 1e-15);
            assert_eq!((s.terminated, s.truncated), (t.terminated, t.truncated));
            if s.truncated {
                break;
            }
        }
    }

    #[test]
    fn a_time_limited_episode_cannot_leave_the_default_bound() {
        let c = config(Preset::DoubleIntegrator, 0.0);
        let mut e = Episode::new(&c, 0);
        e.reset(&c, Some(&[1.0, 1.0]));
        loop {
            let s = e.step(&c, [1.0]);
            assert!(!s.terminated);
            if s.truncated {
                break;
            }
        }
    }

    #[test]
    fn an_unstable_system_needs_an_explicit_bound() {
        let one = nalgebra::DMatrix::from_element(1, 1, 1.0);
        let system =
            LinearQuadratic::new(one.clone(), one.clone(), one.clone(), one, None, 0.1, 0.9);
        let system = Arc::new(system.unwrap());
        // dx/dt = x + u: e^1000 after 1000 seconds.
        let err = LqConfig::new(system.clone(), 0.0, -1.0, 1.0, Some(1e3), None, None);
        assert_eq!(err.unwrap_err().name, "x_bound");
        let ok = LqConfig::new(system.clone(), 0.0, -1.0, 1.0, Some(1.0), None, None).unwrap();
        // The bound is exact here: (e^1 - 1) (1 + 1) + 1 for x0 = 1, u = 1 over one second,
        // up to the sampled sum.
        assert!(
            (ok.x_bound - (2.0 * 1f64.exp() - 1.0)).abs() < 1e-6,
            "{}",
            ok.x_bound
        );
        assert!(LqConfig::new(system, 0.0, -1.0, 1.0, Some(1e3), Some(10.0), None).is_ok());
    }
}
