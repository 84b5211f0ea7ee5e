//! The benchmark as an episodic, discrete-time environment: the state machine behind
//! `LQREnv` (and, one per sub-environment, behind the vectorized env).
//!
//! All of an environment's randomness (initial states and reward noise) comes from its own
//! generator, seeded by `reset`, so that N of them stepped in one batch reproduce N
//! separate environments number for number.

use crate::error::ParamError;
use crate::rng::{self, Generator};
use crate::systems::PaperSystem;

/// What an environment is: validated once, shared by every copy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvConfig {
    pub dt: f64,
    pub gamma: f64,
    pub reward_noise_std: f64,
    /// Initial states are drawn uniformly from [init_low, init_high].
    pub init_low: f64,
    pub init_high: f64,
    /// Episodes are truncated after this many steps (None: never).
    pub max_episode_steps: Option<u64>,
    /// An episode terminates when |x| exceeds this bound.
    pub x_bound: f64,
}

/// Steps in an episode of physical length `episode_time`: ceil(T / dt), with T / dt rounded
/// to the nearest integer first when it is within 1e-9 of one, so that 1.0 / 0.01 gives 100
/// steps and not 101.
pub fn steps_for_time(episode_time: f64, dt: f64) -> u64 {
    let n = episode_time / dt;
    let r = n.round();
    if (n - r).abs() <= 1e-9 * r.max(1.0) {
        (r as u64).max(1)
    } else {
        (n.ceil() as u64).max(1)
    }
}

impl EnvConfig {
    /// Validates the parameters. `episode_time` (seconds) fixes the number of steps;
    /// `x_bound` defaults to the largest |x| reachable within an episode, so that a
    /// time-limited episode never leaves the observation space, and to 100 for episodes
    /// without a time limit.
    pub fn new(
        dt: f64,
        gamma: f64,
        reward_noise_std: f64,
        init_low: f64,
        init_high: f64,
        episode_time: Option<f64>,
        x_bound: Option<f64>,
    ) -> Result<Self, ParamError> {
        // Validates dt and gamma with the model's own messages.
        PaperSystem::new(dt, gamma)?;
        if dt <= 0.0 {
            return Err(ParamError::new(
                "dt",
                format!(
                    "dt must be > 0 for a discrete-time environment (got {dt}); \
                     dt = 0 is continuous time, which only the learners support"
                ),
            ));
        }
        if !(reward_noise_std.is_finite() && reward_noise_std >= 0.0) {
            return Err(ParamError::new(
                "reward_noise_std",
                format!("reward_noise_std must be finite and >= 0, got {reward_noise_std}"),
            ));
        }
        if !(init_low.is_finite() && init_high.is_finite() && init_low <= init_high) {
            return Err(ParamError::new(
                "init_range",
                format!(
                    "init_range must be two finite numbers low <= high, got ({init_low}, {init_high})"
                ),
            ));
        }
        let max_episode_steps = match episode_time {
            None => None,
            Some(t) if t.is_finite() && t > 0.0 => Some(steps_for_time(t, dt)),
            Some(t) => {
                return Err(ParamError::new(
                    "episode_time",
                    format!("episode_time must be a finite number > 0 or None, got {t}"),
                ));
            }
        };
        let init_max = init_low.abs().max(init_high.abs());
        let x_bound_given = x_bound.is_some();
        let x_bound = match (x_bound, max_episode_steps) {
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
            let name = if x_bound_given {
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
                    if x_bound_given {
                        "given"
                    } else {
                        "implied by init_range and episode_time"
                    }
                ),
            ));
        }
        Ok(Self {
            dt,
            gamma,
            reward_noise_std,
            init_low,
            init_high,
            max_episode_steps,
            x_bound,
        })
    }
}

/// The outcome of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub x: f64,
    pub reward: f64,
    /// The state left [-x_bound, x_bound]; `x` is then the true state, outside the bound.
    pub terminated: bool,
    /// The time limit was reached.
    pub truncated: bool,
}

/// What one environment carries from step to step: its state, clock and generator. The
/// configuration and the model are shared by all copies, so a batch stores them once
/// and steps every copy with this same code.
#[derive(Debug, Clone)]
pub struct EnvState {
    x: f64,
    steps: u64,
    rng: Generator,
}

impl EnvState {
    pub fn new(seed: u64) -> Self {
        Self {
            x: 0.0,
            steps: 0,
            rng: rng::generator(seed),
        }
    }

    pub fn x(&self) -> f64 {
        self.x
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Restarts the generator's stream from `seed`.
    pub fn seed(&mut self, seed: u64) {
        self.rng = rng::generator(seed);
    }

    /// Starts an episode from a uniform draw in the initial range, or from `x0` (which
    /// still consumes the draw, so that the stream does not depend on the option).
    #[inline]
    pub fn reset(&mut self, config: &EnvConfig, x0: Option<f64>) -> f64 {
        let drawn = rng::uniform(&mut self.rng, config.init_low, config.init_high);
        self.x = x0.unwrap_or(drawn);
        self.steps = 0;
        self.x
    }

    /// Applies `u` (clipped to [-1, 1], as in the paper) for one step of `model`, the
    /// model of `config`. The noise draw is made whatever its std, so that noisy and
    /// noise-free runs with one seed share their initial states.
    // Always inlined: the compiler otherwise left it as a call per sub-environment in the
    // batch step, which then spent about as long in calls as in arithmetic.
    #[inline(always)]
    pub fn step(&mut self, config: &EnvConfig, model: &PaperSystem, u: f64) -> Step {
        let u = u.clamp(-1.0, 1.0);
        let (x, reward) = model.step(self.x, u);
        let noise = rng::normal(&mut self.rng);
        self.x = x;
        self.steps += 1;
        Step {
            x,
            reward: reward + config.reward_noise_std * noise,
            terminated: x.abs() > config.x_bound,
            truncated: config.max_episode_steps.is_some_and(|n| self.steps >= n),
        }
    }

    /// Everything needed to continue exactly where this environment is: (x, steps, rng).
    pub fn state(&self) -> (f64, u64, [u8; 32]) {
        (self.x, self.steps, rng::state(&self.rng))
    }

    pub fn set_state(&mut self, x: f64, steps: u64, rng_state: [u8; 32]) {
        self.x = x;
        self.steps = steps;
        self.rng = rng::from_state(rng_state);
    }
}

/// One environment: its configuration, model and [`EnvState`].
#[derive(Debug, Clone)]
pub struct LqrEnv {
    pub config: EnvConfig,
    model: PaperSystem,
    state: EnvState,
}

impl LqrEnv {
    pub fn new(config: EnvConfig, seed: u64) -> Self {
        Self {
            model: PaperSystem::new(config.dt, config.gamma).expect("config is validated"),
            config,
            state: EnvState::new(seed),
        }
    }

    pub fn model(&self) -> &PaperSystem {
        &self.model
    }

    pub fn x(&self) -> f64 {
        self.state.x
    }

    pub fn steps(&self) -> u64 {
        self.state.steps
    }

    /// Restarts the generator's stream from `seed`.
    pub fn seed(&mut self, seed: u64) {
        self.state.seed(seed);
    }

    /// Starts an episode (see [`EnvState::reset`]).
    pub fn reset(&mut self, x0: Option<f64>) -> f64 {
        self.state.reset(&self.config, x0)
    }

    /// One step with action `u` (see [`EnvState::step`]).
    pub fn step(&mut self, u: f64) -> Step {
        self.state.step(&self.config, &self.model, u)
    }

    /// Everything needed to continue exactly where this environment is: (x, steps, rng).
    pub fn state(&self) -> (f64, u64, [u8; 32]) {
        self.state.state()
    }

    /// Restores [`Self::state`] after the checks construction and stepping guarantee: a
    /// finite x, a step count within the episode limit and a generator state Xoshiro256++
    /// can be in (not all zeros). Nothing changes when a check fails.
    pub fn set_state(&mut self, x: f64, steps: u64, rng_state: [u8; 32]) -> Result<(), ParamError> {
        check_saved_state(&[x], steps, self.config.max_episode_steps, &rng_state)?;
        self.state.set_state(x, steps, rng_state);
        Ok(())
    }
}

/// The checks a saved single-environment state must pass before it is restored.
pub(crate) fn check_saved_state(
    x: &[f64],
    steps: u64,
    max_episode_steps: Option<u64>,
    rng_state: &[u8; 32],
) -> Result<(), ParamError> {
    let bad = |m: String| Err(ParamError::new("state", m));
    if let Some(v) = x.iter().find(|v| !v.is_finite()) {
        return bad(format!("saved state: x must be finite, got {v}"));
    }
    if let Some(limit) = max_episode_steps.filter(|&n| steps > n) {
        return bad(format!(
            "saved state: steps must be <= max_episode_steps = {limit}, got {steps}"
        ));
    }
    if rng_state.iter().all(|&b| b == 0) {
        return bad(
            "saved state: the generator state is all zeros, which Xoshiro256++ cannot leave"
                .to_string(),
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(noise: f64) -> EnvConfig {
        EnvConfig::new(0.03, 0.9, noise, -1.0, 1.0, Some(10.0), None).unwrap()
    }

    #[test]
    fn episode_length_is_physical_time() {
        assert_eq!(steps_for_time(10.0, 0.03), 334);
        assert_eq!(steps_for_time(1.0, 0.01), 100);
        assert_eq!(steps_for_time(3.0, 0.1), 30);
        assert_eq!(steps_for_time(0.001, 0.1), 1);
        assert_eq!(config(0.0).max_episode_steps, Some(334));
    }

    #[test]
    fn a_time_limited_episode_cannot_leave_the_bound() {
        let mut env = LqrEnv::new(config(0.0), 0);
        env.reset(Some(1.0));
        loop {
            let s = env.step(1.0);
            assert!(!s.terminated, "{s:?}");
            if s.truncated {
                break;
            }
        }
        assert!((env.x() - (1.0 + 334.0 * 0.03)).abs() < 1e-9);
    }

    #[test]
    fn leaving_a_given_bound_terminates() {
        let c = EnvConfig::new(0.5, 0.9, 0.0, -1.0, 1.0, None, Some(1.8)).unwrap();
        let mut env = LqrEnv::new(c, 0);
        env.reset(Some(1.0));
        assert!(!env.step(1.0).terminated);
        let s = env.step(5.0); // clipped to 1
        assert!(s.terminated && !s.truncated && s.x == 2.0);
    }

    #[test]
    fn same_seed_same_episode_and_noise_does_not_shift_the_stream() {
        let run = |noise: f64| {
            let mut env = LqrEnv::new(config(noise), 42);
            let mut out = vec![env.reset(None)];
            for _ in 0..5 {
                out.push(env.step(-0.5).reward);
            }
            out.push(env.reset(None));
            out
        };
        assert_eq!(run(0.1), run(0.1));
        let (a, b) = (run(0.0), run(0.1));
        assert_eq!(a[0], b[0]);
        assert_eq!(a[6], b[6]);
        assert_ne!(a[1], b[1]);
    }

    #[test]
    fn state_round_trips() {
        let mut a = LqrEnv::new(config(0.2), 3);
        a.reset(None);
        a.step(0.1);
        let mut b = LqrEnv::new(config(0.2), 99);
        let (x, n, s) = a.state();
        b.set_state(x, n, s).unwrap();
        for _ in 0..3 {
            assert_eq!(a.step(0.3), b.step(0.3));
        }
    }

    #[test]
    fn a_state_stepping_cannot_reach_is_refused_and_changes_nothing() {
        let mut a = LqrEnv::new(config(0.2), 3);
        a.reset(None);
        let before = a.state();
        let (x, n, s) = before;
        let limit = a.config.max_episode_steps.unwrap();
        for (x, n, s) in [(f64::NAN, n, s), (x, limit + 1, s), (x, n, [0; 32])] {
            assert_eq!(a.set_state(x, n, s).unwrap_err().name, "state");
            assert_eq!(a.state(), before);
        }
        a.set_state(-3.0, limit, s).unwrap();
        assert_eq!(a.state(), (-3.0, limit, s));
    }

    #[test]
    fn bad_config() {
        let e = |r: Result<EnvConfig, ParamError>| r.unwrap_err().name;
        assert_eq!(
            e(EnvConfig::new(0.0, 0.9, 0.0, -1.0, 1.0, None, None)),
            "dt"
        );
        assert_eq!(
            e(EnvConfig::new(0.1, 0.9, -1.0, -1.0, 1.0, None, None)),
            "reward_noise_std"
        );
        assert_eq!(
            e(EnvConfig::new(0.1, 0.9, 0.0, 1.0, -1.0, None, None)),
            "init_range"
        );
        assert_eq!(
            e(EnvConfig::new(0.1, 0.9, 0.0, -1.0, 1.0, Some(0.0), None)),
            "episode_time"
        );
        assert_eq!(
            e(EnvConfig::new(0.1, 0.9, 0.0, -1.0, 1.0, None, Some(0.5))),
            "x_bound"
        );
    }
}
