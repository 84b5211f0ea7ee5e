//! A [`LinearQuadratic`] system as an episodic, discrete-time environment, single and
//! batched: the state machines behind `LinearQuadraticEnv` and `LinearQuadraticVectorEnv`.
//!
//! The conventions are `LQREnv`'s (`crate::env`, `crate::vector_env`): actions clipped to
//! the box [-1, 1]^m, the exact step and the exact discounted reward plus Gaussian noise,
//! episodes of a fixed physical time, and every environment's randomness from its own
//! Xoshiro256++ stream seeded by `reset`, so that a batch reproduces separate environments
//! number for number. The batch steps its environments one after the other with the single
//! environment's code: an n-dimensional step costs O(n^2 + nm), which dominates the loop.

use std::sync::Arc;

use crate::env::steps_for_time;
use crate::error::ParamError;
use crate::rng::{self, Generator};
use crate::systems::LinearQuadratic;
use crate::vector_env::{
    AutoresetMode, SavedLimits, Status, VecEnvError, VecEnvState, check_saved_env, float32_bound,
    state_error,
};

/// What an environment is: validated once, shared by every copy.
#[derive(Debug, Clone)]
pub struct LqEnvConfig {
    pub system: Arc<LinearQuadratic>,
    pub reward_noise_std: f64,
    /// Each coordinate of an initial state is drawn uniformly from [init_low, init_high].
    pub init_low: f64,
    pub init_high: f64,
    /// Episodes are truncated after this many steps (None: never).
    pub max_episode_steps: Option<u64>,
    /// An episode terminates when a coordinate's |x_i| exceeds this bound.
    pub x_bound: f64,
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

impl LqEnvConfig {
    /// Validates the parameters, as `EnvConfig::new` does for the paper's system;
    /// `max_episode_steps` (a step-count limit, as gymnasium's `TimeLimit` sets) applies
    /// with `episode_time`'s, whichever is shorter.
    pub fn new(
        system: Arc<LinearQuadratic>,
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
                     continuous time"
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
        let x_bound = match (x_bound, by_time) {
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
            (None, Some(n)) => {
                let steps = n;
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
                let b = reachable_bound(&system, init_max, steps).ok_or_else(|| {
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
        };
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
        self.system.n_states()
    }

    pub fn n_actions(&self) -> usize {
        self.system.n_actions()
    }

    /// The float32 observation of a state coordinate: clipped to the float32 box.
    #[inline]
    pub fn observation(&self, obs_bound: f32, x: f64) -> f32 {
        let b = obs_bound as f64;
        x.clamp(-b, b) as f32
    }
}

/// The outcome of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqStep {
    pub reward: f64,
    /// A coordinate left [-x_bound, x_bound]; the state is then the true one, outside.
    pub terminated: bool,
    /// The time limit was reached.
    pub truncated: bool,
}

/// What one environment carries from step to step.
#[derive(Debug, Clone)]
pub struct LqEnvState {
    x: Vec<f64>,
    steps: u64,
    rng: Generator,
    // Scratch for the clipped action and the next state, kept to avoid an allocation a step.
    u: Vec<f64>,
    next: Vec<f64>,
}

impl LqEnvState {
    pub fn new(config: &LqEnvConfig, seed: u64) -> Self {
        Self {
            x: vec![0.0; config.n_states()],
            steps: 0,
            rng: rng::generator(seed),
            u: vec![0.0; config.n_actions()],
            next: vec![0.0; config.n_states()],
        }
    }

    pub fn x(&self) -> &[f64] {
        &self.x
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    pub fn seed(&mut self, seed: u64) {
        self.rng = rng::generator(seed);
    }

    /// Everything needed to continue exactly where this environment is: (x, steps, rng).
    pub fn state(&self) -> (Vec<f64>, u64, [u8; 32]) {
        (self.x.clone(), self.steps, rng::state(&self.rng))
    }

    /// Restores [`Self::state`]; `x` must have the environment's n finite entries, `steps`
    /// fit `max_episode_steps` and the generator state be one Xoshiro256++ can be in.
    pub fn set_state(
        &mut self,
        x: &[f64],
        steps: u64,
        max_episode_steps: Option<u64>,
        rng_state: [u8; 32],
    ) -> Result<(), ParamError> {
        if x.len() != self.x.len() {
            return Err(ParamError::new(
                "state",
                format!(
                    "the saved state has {} coordinates, the system {}",
                    x.len(),
                    self.x.len()
                ),
            ));
        }
        crate::env::check_saved_state(x, steps, max_episode_steps, &rng_state)?;
        self.x.copy_from_slice(x);
        self.steps = steps;
        self.rng = rng::from_state(rng_state);
        Ok(())
    }

    /// Starts an episode from n uniform draws in the initial range (coordinate 0 first), or
    /// from `x0` (which still consumes the draws, so that the stream does not depend on it).
    pub fn reset(&mut self, config: &LqEnvConfig, x0: Option<&[f64]>) {
        for i in 0..self.x.len() {
            let drawn = rng::uniform(&mut self.rng, config.init_low, config.init_high);
            self.x[i] = x0.map_or(drawn, |x0| x0[i]);
        }
        self.steps = 0;
    }

    /// Applies `u` (each coordinate clipped to [-1, 1]) for one step. One normal draw per
    /// step whatever the noise's std, as in `LQREnv`.
    pub fn step(&mut self, config: &LqEnvConfig, u: impl Iterator<Item = f64>) -> LqStep {
        for (c, v) in self.u.iter_mut().zip(u) {
            *c = v.clamp(-1.0, 1.0);
        }
        let system = &config.system;
        let reward = system.reward(&self.x, &self.u);
        system.next_state(&self.x, &self.u, &mut self.next);
        std::mem::swap(&mut self.x, &mut self.next);
        let noise = rng::normal(&mut self.rng);
        self.steps += 1;
        LqStep {
            reward: reward + config.reward_noise_std * noise,
            terminated: self.x.iter().any(|v| v.abs() > config.x_bound),
            truncated: config.max_episode_steps.is_some_and(|n| self.steps >= n),
        }
    }
}

/// `num_envs` environments of one configuration, with gymnasium's autoreset rules.
#[derive(Debug, Clone)]
pub struct VecLqEnv {
    config: LqEnvConfig,
    envs: Vec<LqEnvState>,
    status: Vec<Status>,
    mode: AutoresetMode,
    obs_bound: f32,
}

/// Where [`VecLqEnv::step`] writes its results: states and observations row by row
/// (num_envs x n), the rest one entry per environment.
pub struct LqStepOutput<'a> {
    pub obs: &'a mut [f32],
    pub x: &'a mut [f64],
    pub reward: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    /// SameStep only: the states episodes ended in (elsewhere the same as `x`).
    pub final_x: Option<&'a mut [f64]>,
    pub final_obs: Option<&'a mut [f32]>,
}

fn check_len(name: &'static str, expected: usize, got: usize) -> Result<(), VecEnvError> {
    if expected == got {
        Ok(())
    } else {
        Err(VecEnvError::Length {
            name,
            expected,
            got,
        })
    }
}

impl VecLqEnv {
    /// Environment i is seeded with `seed + i` (wrapping), as gymnasium seeds a batch.
    pub fn new(
        config: LqEnvConfig,
        num_envs: usize,
        mode: AutoresetMode,
        seed: u64,
    ) -> Result<Self, ParamError> {
        if num_envs == 0 {
            return Err(ParamError::new(
                "num_envs",
                "num_envs must be an integer >= 1, got 0",
            ));
        }
        // num_envs is the caller's: a size that cannot be allocated is a MemoryError, not
        // an abort (the environments' own state vectors are small once these fit).
        let mut envs = crate::memory::try_with_capacity("num_envs", num_envs)?;
        let status = crate::memory::try_filled("num_envs", num_envs, Status::NeedsReset)?;
        envs.extend((0..num_envs).map(|i| LqEnvState::new(&config, seed.wrapping_add(i as u64))));
        Ok(Self {
            obs_bound: float32_bound(config.x_bound),
            config,
            envs,
            status,
            mode,
        })
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }
    pub fn config(&self) -> &LqEnvConfig {
        &self.config
    }
    pub fn mode(&self) -> AutoresetMode {
        self.mode
    }
    pub fn obs_bound(&self) -> f32 {
        self.obs_bound
    }
    pub fn env(&self, i: usize) -> &LqEnvState {
        &self.envs[i]
    }

    /// Every environment's current state, row by row.
    pub fn x(&self) -> Vec<f64> {
        self.envs.iter().flat_map(|e| e.x.iter().copied()).collect()
    }

    pub fn seed(&mut self, i: usize, seed: u64) {
        self.envs[i].seed(seed);
    }

    /// Everything needed to continue exactly where the batch is, in the 1-D vector env's
    /// format ([`VecEnvState`]): each environment's n coordinates, step count, status and
    /// generator, one environment after another (`num_threads` is 1: it steps on one).
    pub fn save(&self) -> VecEnvState {
        VecEnvState {
            x: self
                .envs
                .iter()
                .flat_map(|e| e.x.iter().flat_map(|v| v.to_le_bytes()))
                .collect(),
            steps: self
                .envs
                .iter()
                .flat_map(|e| e.steps.to_le_bytes())
                .collect(),
            status: self.status.iter().map(|&s| s as u8).collect(),
            rng: self.envs.iter().flat_map(|e| rng::state(&e.rng)).collect(),
            num_threads: 1,
        }
    }

    /// Restores what [`Self::save`] gave, all or nothing, with the 1-D vector env's checks
    /// (`vector_env::check_saved_env`): lengths that fit, finite states inside the bound
    /// while an episode runs, step counts and statuses the batch could have reached, no
    /// all-zero generator state.
    pub fn restore(&mut self, saved: &VecEnvState) -> Result<(), ParamError> {
        let (num, n) = (self.num_envs(), self.config.n_states());
        for (name, len, per) in [
            ("x", saved.x.len(), 8 * n),
            ("steps", saved.steps.len(), 8),
            ("status", saved.status.len(), 1),
            ("rng", saved.rng.len(), 32),
        ] {
            if Some(len) != num.checked_mul(per) {
                return Err(state_error(format!(
                    "saved state does not fit num_envs = {num}: {name} has {len} bytes, \
                     expected {per} per sub-environment"
                )));
            }
        }
        if saved.num_threads != 1 {
            return Err(state_error(format!(
                "saved state: num_threads must be 1, got {}",
                saved.num_threads
            )));
        }
        let word = |b: &[u8]| -> [u8; 8] { b.try_into().expect("8 bytes") };
        let x: Vec<f64> = saved
            .x
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(word(b)))
            .collect();
        let limits = SavedLimits {
            x_bound: self.config.x_bound,
            max_steps: self.config.max_episode_steps.unwrap_or(u64::MAX),
            mode: self.mode,
        };
        let mut checked = Vec::with_capacity(num);
        for i in 0..num {
            let steps = u64::from_le_bytes(word(&saved.steps[8 * i..8 * (i + 1)]));
            let st: [u8; 32] = saved.rng[32 * i..32 * (i + 1)]
                .try_into()
                .expect("32 bytes");
            let xi = &x[i * n..(i + 1) * n];
            let status = check_saved_env(i, saved.status[i], xi, steps, &st, limits)?;
            checked.push((status, steps, st));
        }
        for (i, (status, steps, st)) in checked.into_iter().enumerate() {
            let e = &mut self.envs[i];
            e.x.copy_from_slice(&x[i * n..(i + 1) * n]);
            e.steps = steps;
            e.rng = rng::from_state(st);
            self.status[i] = status;
        }
        Ok(())
    }

    /// Resets the environments selected by `mask` (all without one), from their own draws
    /// or from `x0`'s rows, and writes every environment's current state to `x`.
    pub fn reset(
        &mut self,
        mask: Option<&[bool]>,
        x0: Option<&[f64]>,
        x: &mut [f64],
    ) -> Result<(), VecEnvError> {
        let (num, n) = (self.num_envs(), self.config.n_states());
        if let Some(m) = mask {
            check_len("reset_mask", num, m.len())?;
        }
        if let Some(x0) = x0 {
            check_len("x0", num * n, x0.len())?;
        }
        check_len("x", num * n, x.len())?;
        if let Some(x0) = x0 {
            let bound = self.config.x_bound;
            for (k, &v) in x0.iter().enumerate() {
                let i = k / n;
                if mask.is_some_and(|m| !m[i]) {
                    continue;
                }
                if !v.is_finite() {
                    return Err(VecEnvError::NotFinite {
                        name: "x0",
                        index: i,
                        value: v,
                    });
                }
                if v.abs() > bound {
                    return Err(VecEnvError::OutOfBound {
                        name: "x0",
                        index: i,
                        value: v,
                        bound,
                    });
                }
            }
        }
        for i in 0..num {
            if mask.is_none_or(|m| m[i]) {
                self.envs[i].reset(&self.config, x0.map(|x0| &x0[i * n..(i + 1) * n]));
                self.status[i] = Status::Running;
            }
            x[i * n..(i + 1) * n].copy_from_slice(&self.envs[i].x);
        }
        Ok(())
    }

    /// Applies `actions`' rows (clipped to [-1, 1]^m) to the environments, resetting them
    /// as the autoreset mode says, exactly as gymnasium's `SyncVectorEnv` steps separate
    /// environments: NextStep resets an environment whose episode ended at the previous
    /// step (reward 0, both flags false), SameStep resets it in the step that ends it and
    /// reports the final state in `final_x`, Disabled refuses to step it.
    pub fn step<A: Copy + Into<f64>>(
        &mut self,
        actions: &[A],
        out: LqStepOutput<'_>,
    ) -> Result<(), VecEnvError> {
        let (num, n, m) = (
            self.num_envs(),
            self.config.n_states(),
            self.config.n_actions(),
        );
        check_len("actions", num * m, actions.len())?;
        check_len("obs", num * n, out.obs.len())?;
        check_len("x", num * n, out.x.len())?;
        check_len("reward", num, out.reward.len())?;
        check_len("terminated", num, out.terminated.len())?;
        check_len("truncated", num, out.truncated.len())?;
        let same_step = self.mode == AutoresetMode::SameStep;
        if same_step {
            check_len(
                "final_x",
                num * n,
                out.final_x.as_ref().map_or(0, |f| f.len()),
            )?;
            check_len(
                "final_obs",
                num * n,
                out.final_obs.as_ref().map_or(0, |f| f.len()),
            )?;
        }
        if let Some(k) = actions.iter().position(|&u| !u.into().is_finite()) {
            return Err(VecEnvError::NotFinite {
                name: "actions",
                index: k / m,
                value: actions[k].into(),
            });
        }
        let blocked = |s: Status| match s {
            Status::NeedsReset => true,
            Status::Done => self.mode == AutoresetMode::Disabled,
            Status::Running => false,
        };
        if let Some(first) = self.status.iter().position(|&s| blocked(s)) {
            let done = self.status[first] == Status::Done;
            let indices = (0..num)
                .filter(|&i| blocked(self.status[i]) && (self.status[i] == Status::Done) == done)
                .collect();
            return Err(VecEnvError::NeedsReset { indices, done });
        }
        let LqStepOutput {
            obs,
            x,
            reward,
            terminated,
            truncated,
            mut final_x,
            mut final_obs,
        } = out;
        let config = &self.config;
        for (i, env) in self.envs.iter_mut().enumerate() {
            let rows = i * n..(i + 1) * n;
            if self.status[i] == Status::Done {
                // NextStep: this step is the reset.
                env.reset(config, None);
                self.status[i] = Status::Running;
                reward[i] = 0.0;
                terminated[i] = false;
                truncated[i] = false;
            } else {
                let s = env.step(
                    config,
                    actions[i * m..(i + 1) * m].iter().map(|&u| u.into()),
                );
                reward[i] = s.reward;
                terminated[i] = s.terminated;
                truncated[i] = s.truncated;
                let done = s.terminated || s.truncated;
                if same_step {
                    let fx = &mut final_x.as_deref_mut().expect("checked")[rows.clone()];
                    fx.copy_from_slice(&env.x);
                    let fo = &mut final_obs.as_deref_mut().expect("checked")[rows.clone()];
                    for (o, &v) in fo.iter_mut().zip(&env.x) {
                        *o = config.observation(self.obs_bound, v);
                    }
                    if done {
                        env.reset(config, None);
                    }
                } else if done {
                    self.status[i] = Status::Done;
                }
            }
            x[rows.clone()].copy_from_slice(&env.x);
            for (o, &v) in obs[rows].iter_mut().zip(&env.x) {
                *o = config.observation(self.obs_bound, v);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{EnvConfig, LqrEnv};
    use crate::systems::Preset;

    fn config(preset: Preset, noise: f64) -> LqEnvConfig {
        let system = Arc::new(preset.build(0.03, 0.9).unwrap());
        LqEnvConfig::new(system, noise, -1.0, 1.0, Some(10.0), None, None).unwrap()
    }

    #[test]
    fn an_episode_too_long_to_bound_asks_for_x_bound() {
        let system = Arc::new(Preset::DoubleIntegrator.build(1e-9, 0.9).unwrap());
        let e =
            LqEnvConfig::new(system.clone(), 0.0, -1.0, 1.0, Some(10.0), None, None).unwrap_err();
        assert!(
            e.name == "x_bound" && e.message.contains("give x_bound"),
            "{e:?}"
        );
        // With x_bound it is fine.
        assert!(LqEnvConfig::new(system, 0.0, -1.0, 1.0, Some(10.0), Some(50.0), None).is_ok());
    }

    #[test]
    fn a_batch_that_cannot_be_allocated_is_an_error_not_an_abort() {
        for n in [usize::MAX, 1 << 40] {
            let made = VecLqEnv::new(
                config(Preset::DoubleIntegrator, 0.0),
                n,
                AutoresetMode::NextStep,
                0,
            );
            let Err(e) = made else {
                panic!("num_envs = {n} was accepted");
            };
            assert!(e.out_of_memory && e.name == "num_envs", "{e:?}");
        }
    }

    #[test]
    fn the_papers_system_is_lqr_env() {
        let c = config(Preset::Paper, 0.1);
        let one = EnvConfig::new(0.03, 0.9, 0.1, -1.0, 1.0, Some(10.0), None).unwrap();
        assert_eq!(c.max_episode_steps, one.max_episode_steps);
        assert!((c.x_bound - one.x_bound).abs() <= 1e-12 * one.x_bound);
        let mut a = LqEnvState::new(&c, 7);
        let mut b = LqrEnv::new(one, 7);
        a.reset(&c, None);
        assert_eq!(a.x()[0], b.reset(None));
        for k in 0..400 {
            let u = ((k as f64) * 0.37).sin() * 1.5;
            let s = a.step(&c, std::iter::once(u));
            let t = b.step(u);
            assert_eq!(a.x()[0], t.x);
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
        let mut e = LqEnvState::new(&c, 0);
        e.reset(&c, Some(&[1.0, 1.0]));
        loop {
            let s = e.step(&c, [1.0].into_iter());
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
        let err = LqEnvConfig::new(system.clone(), 0.0, -1.0, 1.0, Some(1e3), None, None);
        assert_eq!(err.unwrap_err().name, "x_bound");
        let ok = LqEnvConfig::new(system.clone(), 0.0, -1.0, 1.0, Some(1.0), None, None).unwrap();
        // The bound is exact here: (e^1 - 1) (1 + 1) + 1 for x0 = 1, u = 1 over one second,
        // up to the sampled sum.
        assert!(
            (ok.x_bound - (2.0 * 1f64.exp() - 1.0)).abs() < 1e-6,
            "{}",
            ok.x_bound
        );
        assert!(LqEnvConfig::new(system, 0.0, -1.0, 1.0, Some(1e3), Some(10.0), None).is_ok());
    }
}
