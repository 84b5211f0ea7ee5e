//! The episode state machine, written once for every system: what an environment is
//! ([`EpisodeConfig`]: bounds, truncation, reward noise, initial range), what one carries
//! from step to step ([`Episode`]: state, clock, generator), one environment ([`Env`]), and
//! the checks a saved episode must pass before it is restored.
//!
//! A system enters through [`EpisodeSystem`]: its step and the few rules that are its own
//! (its default bound, its note on dt = 0); `super::systems` implements it for the paper's
//! closed form and for a general [`crate::systems::LinearQuadratic`].

use std::fmt;

use crate::error::ParamError;
use crate::rng::{self, Generator};

/// What an episode needs of a system.
pub trait EpisodeSystem: Clone + fmt::Debug {
    /// A state (n coordinates) and an action (m coordinates): arrays stored inline for the
    /// 1 x 1 system, vectors for n x m.
    type State: Clone + fmt::Debug + PartialEq + AsRef<[f64]> + AsMut<[f64]>;
    type Action: Clone + fmt::Debug + AsRef<[f64]> + AsMut<[f64]>;

    /// What `dt > 0` adds about dt = 0, after "dt = 0 is continuous time".
    const CONTINUOUS_TIME_NOTE: &'static str;

    fn dt(&self) -> f64;
    fn zero_state(&self) -> Self::State;
    fn zero_action(&self) -> Self::Action;

    /// [`Self::zero_state`] and [`Self::zero_action`], or None when they cannot be
    /// allocated (a batch of many environments allocates them fallibly).
    fn try_zeros(&self) -> Option<(Self::State, Self::Action, Self::State)> {
        Some((self.zero_state(), self.zero_action(), self.zero_state()))
    }

    /// One step from `x` with the (clipped) action `u`: writes the next state to `next`
    /// and returns the exact discounted reward of the step.
    fn transition(&self, x: &Self::State, u: &Self::Action, next: &mut Self::State) -> f64;

    /// The bound an episode terminates beyond: `given` checked, or the default for
    /// initial states with every |x_i| <= `init_max` and `time_steps` steps an episode
    /// (None: no time limit).
    fn x_bound(
        &self,
        given: Option<f64>,
        init_max: f64,
        time_steps: Option<u64>,
    ) -> Result<f64, ParamError>;

    /// The largest |x_i| one step can reach from a state in [-x_bound, x_bound]^n under
    /// actions in [-1, 1]^m (an upper bound, widened for rounding): where a terminated
    /// episode can be, and so the bound of a state a restore accepts.
    fn one_step_reach(&self, x_bound: f64) -> f64;
}

/// A relative widening of a bound computed in floating point, for the rounding of the
/// step it bounds (as `x_bound`'s default is widened).
pub(crate) const REACH_MARGIN: f64 = 1e-9;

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

/// What an environment is: validated once, shared by every copy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeConfig<S> {
    pub system: S,
    pub reward_noise_std: f64,
    /// Each coordinate of an initial state is drawn uniformly from [init_low, init_high].
    pub init_low: f64,
    pub init_high: f64,
    /// Episodes are truncated after this many steps (None: never).
    pub max_episode_steps: Option<u64>,
    /// An episode terminates when a coordinate's |x_i| exceeds this bound.
    pub x_bound: f64,
}

impl<S: EpisodeSystem> EpisodeConfig<S> {
    /// Validates the parameters. `episode_time` (seconds) fixes the number of steps, and
    /// `max_episode_steps` (a step-count limit, as gymnasium's `TimeLimit` sets) applies
    /// with it, whichever is shorter; the default `x_bound` is the system's
    /// ([`EpisodeSystem::x_bound`]), from `episode_time`'s limit alone.
    pub fn new(
        system: S,
        reward_noise_std: f64,
        init_low: f64,
        init_high: f64,
        episode_time: Option<f64>,
        x_bound: Option<f64>,
        max_episode_steps: Option<u64>,
    ) -> Result<Self, ParamError> {
        let dt = system.dt();
        if dt <= 0.0 {
            return Err(ParamError::new(
                "dt",
                format!(
                    "dt must be > 0 for a discrete-time environment (got {dt}); dt = 0 is \
                     continuous time{}",
                    S::CONTINUOUS_TIME_NOTE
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
        if max_episode_steps == Some(0) {
            return Err(ParamError::new(
                "max_episode_steps",
                "max_episode_steps must be >= 1 or None",
            ));
        }
        let by_time = match episode_time {
            None => None,
            Some(t) if t.is_finite() && t > 0.0 => Some(steps_for_time(t, dt)),
            Some(t) => {
                return Err(ParamError::new(
                    "episode_time",
                    format!("episode_time must be a finite number > 0 or None, got {t}"),
                ));
            }
        };
        let limit = match (by_time, max_episode_steps) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let init_max = init_low.abs().max(init_high.abs());
        let x_bound = system.x_bound(x_bound, init_max, by_time)?;
        Ok(Self {
            system,
            reward_noise_std,
            init_low,
            init_high,
            max_episode_steps: limit,
            x_bound,
        })
    }

    pub fn n_states(&self) -> usize {
        self.system.zero_state().as_ref().len()
    }

    pub fn n_actions(&self) -> usize {
        self.system.zero_action().as_ref().len()
    }
}

/// The outcome of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub reward: f64,
    /// A coordinate left [-x_bound, x_bound]; the state is then the true one, outside.
    pub terminated: bool,
    /// The time limit was reached.
    pub truncated: bool,
}

/// What one environment carries from step to step: its state, clock and generator. The
/// configuration is shared by all copies, so a batch stores it once and steps every copy
/// with this same code.
#[derive(Debug, Clone)]
pub struct Episode<S: EpisodeSystem> {
    x: S::State,
    steps: u64,
    rng: Generator,
    // Scratch for the clipped action and the next state, kept to avoid an allocation a step.
    u: S::Action,
    next: S::State,
}

impl<S: EpisodeSystem> Episode<S> {
    pub fn new(config: &EpisodeConfig<S>, seed: u64) -> Self {
        Self {
            x: config.system.zero_state(),
            steps: 0,
            rng: rng::generator(seed),
            u: config.system.zero_action(),
            next: config.system.zero_state(),
        }
    }

    /// [`Self::new`], or None when its state vectors cannot be allocated.
    pub fn try_new(config: &EpisodeConfig<S>, seed: u64) -> Option<Self> {
        let (x, u, next) = config.system.try_zeros()?;
        Some(Self {
            x,
            steps: 0,
            rng: rng::generator(seed),
            u,
            next,
        })
    }

    pub fn x(&self) -> &[f64] {
        self.x.as_ref()
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Restarts the generator's stream from `seed`.
    pub fn seed(&mut self, seed: u64) {
        self.rng = rng::generator(seed);
    }

    /// The generator's state ([`rng::state`]).
    pub fn rng_state(&self) -> [u8; 32] {
        rng::state(&self.rng)
    }

    /// Everything needed to continue exactly where this environment is: (x, steps, rng).
    pub fn state(&self) -> (S::State, u64, [u8; 32]) {
        (self.x.clone(), self.steps, self.rng_state())
    }

    /// Restores [`Self::state`] after the checks construction and stepping guarantee
    /// ([`check_saved_state`]), with the system's number of coordinates. Nothing changes
    /// when a check fails.
    pub fn set_state(
        &mut self,
        config: &EpisodeConfig<S>,
        x: &[f64],
        steps: u64,
        rng_state: [u8; 32],
    ) -> Result<(), ParamError> {
        let n = self.x.as_ref().len();
        if x.len() != n {
            return Err(ParamError::new(
                "state",
                format!(
                    "the saved state has {} coordinates, the system {n}",
                    x.len()
                ),
            ));
        }
        let reach = config.system.one_step_reach(config.x_bound);
        check_saved_state(
            x,
            steps,
            config.x_bound,
            reach,
            config.max_episode_steps,
            &rng_state,
        )?;
        self.restore_unchecked(x, steps, rng_state);
        Ok(())
    }

    /// [`Self::set_state`] after its checks have passed (a batch checks all first).
    pub(crate) fn restore_unchecked(&mut self, x: &[f64], steps: u64, rng_state: [u8; 32]) {
        self.x.as_mut().copy_from_slice(x);
        self.steps = steps;
        self.rng = rng::from_state(rng_state);
    }

    /// Starts an episode from n uniform draws in the initial range (coordinate 0 first), or
    /// from `x0` (which still consumes the draws, so that the stream does not depend on it).
    #[inline]
    pub fn reset(&mut self, config: &EpisodeConfig<S>, x0: Option<&[f64]>) {
        for (i, x) in self.x.as_mut().iter_mut().enumerate() {
            let drawn = rng::uniform(&mut self.rng, config.init_low, config.init_high);
            *x = x0.map_or(drawn, |x0| x0[i]);
        }
        self.steps = 0;
    }

    /// Applies `u` (each coordinate clipped to [-1, 1], as in the paper) for one step. The
    /// noise draw is made whatever its std, so that noisy and noise-free runs with one seed
    /// share their initial states.
    #[inline]
    pub fn step(&mut self, config: &EpisodeConfig<S>, u: impl IntoIterator<Item = f64>) -> Step {
        for (c, v) in self.u.as_mut().iter_mut().zip(u) {
            *c = v.clamp(-1.0, 1.0);
        }
        let reward = config.system.transition(&self.x, &self.u, &mut self.next);
        std::mem::swap(&mut self.x, &mut self.next);
        let noise = rng::normal(&mut self.rng);
        self.steps += 1;
        Step {
            reward: reward + config.reward_noise_std * noise,
            terminated: self.x.as_ref().iter().any(|v| v.abs() > config.x_bound),
            truncated: config.max_episode_steps.is_some_and(|n| self.steps >= n),
        }
    }
}

/// One environment: its configuration and [`Episode`].
#[derive(Debug, Clone)]
pub struct Env<S: EpisodeSystem> {
    pub config: EpisodeConfig<S>,
    episode: Episode<S>,
}

impl<S: EpisodeSystem> Env<S> {
    pub fn new(config: EpisodeConfig<S>, seed: u64) -> Self {
        Self {
            episode: Episode::new(&config, seed),
            config,
        }
    }

    pub fn system(&self) -> &S {
        &self.config.system
    }

    pub fn x(&self) -> &[f64] {
        self.episode.x()
    }

    pub fn steps(&self) -> u64 {
        self.episode.steps()
    }

    /// Restarts the generator's stream from `seed`.
    pub fn seed(&mut self, seed: u64) {
        self.episode.seed(seed);
    }

    /// Starts an episode (see [`Episode::reset`]) and returns its initial state.
    pub fn reset(&mut self, x0: Option<&[f64]>) -> &[f64] {
        self.episode.reset(&self.config, x0);
        self.episode.x()
    }

    /// One step with action `u` (see [`Episode::step`]).
    pub fn step(&mut self, u: impl IntoIterator<Item = f64>) -> Step {
        self.episode.step(&self.config, u)
    }

    /// Everything needed to continue exactly where this environment is: (x, steps, rng).
    pub fn state(&self) -> (S::State, u64, [u8; 32]) {
        self.episode.state()
    }

    /// Restores [`Self::state`] (see [`Episode::set_state`]).
    pub fn set_state(
        &mut self,
        x: &[f64],
        steps: u64,
        rng_state: [u8; 32],
    ) -> Result<(), ParamError> {
        self.episode.set_state(&self.config, x, steps, rng_state)
    }
}

/// The checks a saved single-environment state must pass before it is restored: a finite
/// x, a step count within the episode limit and a generator state Xoshiro256++ can be in
/// (not all zeros).
pub(crate) fn check_saved_state(
    x: &[f64],
    steps: u64,
    x_bound: f64,
    reach: f64,
    max_episode_steps: Option<u64>,
    rng_state: &[u8; 32],
) -> Result<(), ParamError> {
    let bad = |m: String| Err(ParamError::new("state", m));
    if let Some(v) = x.iter().find(|v| !v.is_finite()) {
        return bad(format!("saved state: x must be finite, got {v}"));
    }
    // Inside the bound, or one step beyond it (an episode that has just terminated): a
    // state farther out is none that construction, reset and step can reach.
    if let Some(v) = x.iter().find(|v| v.abs() > reach) {
        return bad(format!(
            "saved state: |x| must be <= {reach:e}, the farthest one step reaches from \
             [-x_bound, x_bound] (x_bound = {x_bound:e}), got x = {v:e}"
        ));
    }
    if let Some(v) = x.iter().find(|v| v.abs() > x_bound).filter(|_| steps == 0) {
        return bad(format!(
            "saved state: before any step |x| <= x_bound = {x_bound:e}, got x = {v:e}"
        ));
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
    use crate::systems::PaperSystem;

    fn config(noise: f64) -> EpisodeConfig<PaperSystem> {
        EpisodeConfig::paper(0.03, 0.9, noise, -1.0, 1.0, Some(10.0), None, None).unwrap()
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
        let mut env = Env::new(config(0.0), 0);
        env.reset(Some(&[1.0]));
        loop {
            let s = env.step([1.0]);
            assert!(!s.terminated, "{s:?}");
            if s.truncated {
                break;
            }
        }
        assert!((env.x()[0] - (1.0 + 334.0 * 0.03)).abs() < 1e-9);
    }

    #[test]
    fn leaving_a_given_bound_terminates() {
        let c = EpisodeConfig::paper(0.5, 0.9, 0.0, -1.0, 1.0, None, Some(1.8), None).unwrap();
        let mut env = Env::new(c, 0);
        env.reset(Some(&[1.0]));
        assert!(!env.step([1.0]).terminated);
        let s = env.step([5.0]); // clipped to 1
        assert!(s.terminated && !s.truncated && env.x() == [2.0]);
    }

    #[test]
    fn same_seed_same_episode_and_noise_does_not_shift_the_stream() {
        let run = |noise: f64| {
            let mut env = Env::new(config(noise), 42);
            let mut out = vec![env.reset(None)[0]];
            for _ in 0..5 {
                out.push(env.step([-0.5]).reward);
            }
            out.push(env.reset(None)[0]);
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
        let mut a = Env::new(config(0.2), 3);
        a.reset(None);
        a.step([0.1]);
        let mut b = Env::new(config(0.2), 99);
        let (x, n, s) = a.state();
        b.set_state(&x, n, s).unwrap();
        for _ in 0..3 {
            assert_eq!(a.step([0.3]), b.step([0.3]));
            assert_eq!(a.x(), b.x());
        }
    }

    #[test]
    fn a_state_stepping_cannot_reach_is_refused_and_changes_nothing() {
        let mut a = Env::new(config(0.2), 3);
        a.reset(None);
        let before = a.state();
        let (x, n, s) = before;
        let limit = a.config.max_episode_steps.unwrap();
        for (x, n, s) in [(f64::NAN, n, s), (x[0], limit + 1, s), (x[0], n, [0; 32])] {
            assert_eq!(a.set_state(&[x], n, s).unwrap_err().name, "state");
            assert_eq!(a.state(), before);
        }
        assert_eq!(a.set_state(&[1.0, 2.0], n, s).unwrap_err().name, "state");
        a.set_state(&[-3.0], limit, s).unwrap();
        assert_eq!(a.state(), ([-3.0], limit, s));
    }
}
