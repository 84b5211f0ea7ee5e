//! A batch of environments stepped in one call: the state machine behind `LQRVectorEnv`.
//!
//! Sub-environment i is an [`EnvState`] with its own generator, stepped by the same code
//! as a single [`crate::env::LqrEnv`], so a batch seeded with s, s + 1, ... reproduces
//! separate environments seeded the same way number for number. What the batch adds is the autoreset logic of gymnasium's vector API, for the
//! three modes of `gymnasium.vector.AutoresetMode`, exactly as `SyncVectorEnv` applies
//! them:
//!
//! - `NextStep`: a step that ends an episode returns its last state; the next step resets
//!   that environment instead of stepping it (its action is ignored, its reward is 0 and
//!   its flags are false).
//! - `SameStep`: a step that ends an episode resets the environment at once, returns the
//!   initial state of the new episode and keeps the last state as the "final" one.
//! - `Disabled`: the caller resets finished environments itself (a masked reset); stepping
//!   a finished environment is an error.

use std::fmt;

use crate::env::{EnvConfig, EnvState};
use crate::lqr::{Lqr, ParamError};

/// gymnasium's `AutoresetMode`, named by its values ("NextStep", "SameStep", "Disabled").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AutoresetMode {
    NextStep,
    SameStep,
    Disabled,
}

impl AutoresetMode {
    pub const NAMES: [&'static str; 3] = ["NextStep", "SameStep", "Disabled"];

    pub fn from_name(name: &str) -> Result<Self, ParamError> {
        match name {
            "NextStep" => Ok(Self::NextStep),
            "SameStep" => Ok(Self::SameStep),
            "Disabled" => Ok(Self::Disabled),
            _ => Err(ParamError::new(
                "autoreset_mode",
                format!(
                    "autoreset_mode must be one of {:?} (gymnasium.vector.AutoresetMode), got {name:?}",
                    Self::NAMES
                ),
            )),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::NextStep => "NextStep",
            Self::SameStep => "SameStep",
            Self::Disabled => "Disabled",
        }
    }
}

/// Where a sub-environment is in its episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Never reset: it cannot be stepped.
    NeedsReset,
    Running,
    /// Its last step ended the episode (NextStep and Disabled modes).
    Done,
}

/// Why a batch call was refused. Nothing has changed when one is returned.
#[derive(Debug, Clone, PartialEq)]
pub enum VecEnvError {
    Length {
        name: &'static str,
        expected: usize,
        got: usize,
    },
    NotFinite {
        name: &'static str,
        index: usize,
        value: f64,
    },
    OutOfBound {
        name: &'static str,
        index: usize,
        value: f64,
        bound: f64,
    },
    /// These sub-environments must be reset before they can be stepped.
    NeedsReset { indices: Vec<usize>, done: bool },
}

impl fmt::Display for VecEnvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Length {
                name,
                expected,
                got,
            } => write!(
                f,
                "{name} must have one entry per sub-environment ({expected}), got {got}"
            ),
            Self::NotFinite { name, index, value } => {
                write!(f, "{name} must be finite, got {value} at index {index}")
            }
            Self::OutOfBound {
                name,
                index,
                value,
                bound,
            } => write!(
                f,
                "{name} must be in [-x_bound, x_bound] = [-{bound}, {bound}], got {value} at index {index}"
            ),
            Self::NeedsReset { indices, done } => {
                let shown: Vec<usize> = indices.iter().copied().take(10).collect();
                let more = if indices.len() > 10 { ", ..." } else { "" };
                if *done {
                    write!(
                        f,
                        "sub-environments {shown:?}{more} have finished their episodes and \
                         autoreset is disabled: reset them with \
                         reset(options={{'reset_mask': mask}}) before stepping"
                    )
                } else {
                    write!(
                        f,
                        "sub-environments {shown:?}{more} have never been reset: call reset() \
                         before step()"
                    )
                }
            }
        }
    }
}

impl std::error::Error for VecEnvError {}

/// Where [`VecLqrEnv::step`] writes its results, one entry per sub-environment.
pub struct StepOutput<'a> {
    /// The state observed after the step (after the reset, for a reset environment).
    pub x: &'a mut [f64],
    pub reward: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    /// SameStep mode only: the state an episode ended in, where one ended (elsewhere the
    /// same as `x`). Ignored (may be `None`) in the other modes.
    pub final_x: Option<&'a mut [f64]>,
}

/// The largest float32 observation: the smallest float32 >= x_bound, so that the float32
/// box contains every state inside the bound (the single env's `_float32_bound`).
pub fn float32_bound(x_bound: f64) -> f32 {
    let b = x_bound as f32;
    if (b as f64) < x_bound {
        f32::from_bits(b.to_bits() + 1)
    } else {
        b
    }
}

/// A batch of environments sharing one configuration.
#[derive(Debug, Clone)]
pub struct VecLqrEnv {
    config: EnvConfig,
    // One model for the batch: per environment only the state is stored, which halves the
    // cost of a step against a Vec<LqrEnv>.
    model: Lqr,
    mode: AutoresetMode,
    envs: Vec<EnvState>,
    status: Vec<Status>,
    obs_bound: f32,
}

impl VecLqrEnv {
    /// `num_envs` environments; env i's generator starts from `seed + i` (wrapping), until
    /// it is reseeded.
    pub fn new(
        config: EnvConfig,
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
        Ok(Self {
            config,
            model: Lqr::new(config.dt, config.gamma)?,
            mode,
            envs: (0..num_envs)
                .map(|i| EnvState::new(seed.wrapping_add(i as u64)))
                .collect(),
            status: vec![Status::NeedsReset; num_envs],
            obs_bound: float32_bound(config.x_bound),
        })
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    pub fn mode(&self) -> AutoresetMode {
        self.mode
    }

    pub fn model(&self) -> &Lqr {
        &self.model
    }

    pub fn envs(&self) -> &[EnvState] {
        &self.envs
    }

    pub fn status(&self) -> &[Status] {
        &self.status
    }

    /// The float32 observation of state `x`: rounded, then clipped to the observation box.
    #[inline]
    pub fn observation(&self, x: f64) -> f32 {
        (x as f32).clamp(-self.obs_bound, self.obs_bound)
    }

    pub fn obs_bound(&self) -> f32 {
        self.obs_bound
    }

    /// Restarts env i's generator from `seed`.
    pub fn seed(&mut self, i: usize, seed: u64) {
        self.envs[i].seed(seed);
    }

    /// Resets the environments selected by `mask` (all without one), each from its own
    /// next draw or from `x0[i]`, and writes every environment's current state to `x`.
    pub fn reset(
        &mut self,
        mask: Option<&[bool]>,
        x0: Option<&[f64]>,
        x: &mut [f64],
    ) -> Result<(), VecEnvError> {
        let n = self.num_envs();
        check_len("reset_mask", n, mask.map(<[bool]>::len))?;
        check_len("x0", n, x0.map(<[f64]>::len))?;
        check_len("x", n, Some(x.len()))?;
        if let Some(x0) = x0 {
            let bound = self.config.x_bound;
            for (i, &v) in x0.iter().enumerate() {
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
        for (i, env) in self.envs.iter_mut().enumerate() {
            if mask.is_none_or(|m| m[i]) {
                env.reset(&self.config, x0.map(|x0| x0[i]));
                self.status[i] = Status::Running;
            }
            x[i] = env.x();
        }
        Ok(())
    }

    /// Applies `actions[i]` (clipped to [-1, 1]) to env i, resetting environments as the
    /// autoreset mode says. Actions are float64 or float32 (what agents usually send),
    /// widened in the loop rather than copied first.
    pub fn step<A: Copy + Into<f64>>(
        &mut self,
        actions: &[A],
        out: StepOutput<'_>,
    ) -> Result<(), VecEnvError> {
        let n = self.num_envs();
        check_len("actions", n, Some(actions.len()))?;
        for (name, len) in [
            ("x", out.x.len()),
            ("reward", out.reward.len()),
            ("terminated", out.terminated.len()),
            ("truncated", out.truncated.len()),
        ] {
            check_len(name, n, Some(len))?;
        }
        if let Some(i) = actions.iter().position(|&u| !u.into().is_finite()) {
            return Err(VecEnvError::NotFinite {
                name: "actions",
                index: i,
                value: actions[i].into(),
            });
        }
        let blocked = |s: Status| match s {
            Status::NeedsReset => true,
            Status::Done => self.mode == AutoresetMode::Disabled,
            Status::Running => false,
        };
        if self.status.iter().any(|&s| blocked(s)) {
            let indices: Vec<usize> = (0..n).filter(|&i| blocked(self.status[i])).collect();
            let done = self.status[indices[0]] == Status::Done;
            let indices = indices
                .into_iter()
                .filter(|&i| (self.status[i] == Status::Done) == done)
                .collect();
            return Err(VecEnvError::NeedsReset { indices, done });
        }
        let StepOutput {
            x,
            reward,
            terminated,
            truncated,
            final_x,
        } = out;
        // Zipped iterators rather than indexing: no bounds checks in the hot loop.
        let flags = terminated.iter_mut().zip(truncated.iter_mut());
        let outs = x.iter_mut().zip(reward.iter_mut()).zip(flags);
        let (config, model) = (&self.config, &self.model);
        match self.mode {
            AutoresetMode::NextStep | AutoresetMode::Disabled => {
                let envs = self.envs.iter_mut().zip(self.status.iter_mut());
                for (((env, status), u), ((x, reward), (terminated, truncated))) in
                    envs.zip(actions).zip(outs)
                {
                    if *status == Status::Done {
                        // Only reachable in NextStep mode (Disabled was refused above).
                        *x = env.reset(config, None);
                        *reward = 0.0;
                        *terminated = false;
                        *truncated = false;
                        *status = Status::Running;
                    } else {
                        let s = env.step(config, model, (*u).into());
                        *x = s.x;
                        *reward = s.reward;
                        *terminated = s.terminated;
                        *truncated = s.truncated;
                        if s.terminated || s.truncated {
                            *status = Status::Done;
                        }
                    }
                }
            }
            AutoresetMode::SameStep => {
                let final_x = final_x.ok_or(VecEnvError::Length {
                    name: "final_x",
                    expected: n,
                    got: 0,
                })?;
                check_len("final_x", n, Some(final_x.len()))?;
                let envs = self.envs.iter_mut().zip(actions);
                for (((env, u), ((x, reward), (terminated, truncated))), final_x) in
                    envs.zip(outs).zip(final_x.iter_mut())
                {
                    let s = env.step(config, model, (*u).into());
                    *final_x = s.x;
                    *x = if s.terminated || s.truncated {
                        env.reset(config, None)
                    } else {
                        s.x
                    };
                    *reward = s.reward;
                    *terminated = s.terminated;
                    *truncated = s.truncated;
                }
            }
        }
        Ok(())
    }
}

fn check_len(name: &'static str, expected: usize, got: Option<usize>) -> Result<(), VecEnvError> {
    match got {
        Some(got) if got != expected => Err(VecEnvError::Length {
            name,
            expected,
            got,
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{LqrEnv, Step};

    fn config() -> EnvConfig {
        // Short episodes and a tight bound, so that both truncation and termination occur.
        EnvConfig::new(0.25, 0.9, 0.3, -1.0, 1.0, Some(2.0), Some(1.6)).unwrap()
    }

    fn actions(t: usize, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| (((t * 7 + i * 3) % 11) as f64 - 2.0) / 3.0)
            .collect()
    }

    struct Out {
        x: Vec<f64>,
        reward: Vec<f64>,
        terminated: Vec<bool>,
        truncated: Vec<bool>,
        final_x: Vec<f64>,
    }

    fn try_step(v: &mut VecLqrEnv, a: &[f64]) -> Result<(), VecEnvError> {
        let n = v.num_envs();
        v.step(
            a,
            StepOutput {
                x: &mut vec![0.0; n],
                reward: &mut vec![0.0; n],
                terminated: &mut vec![false; n],
                truncated: &mut vec![false; n],
                final_x: None,
            },
        )
    }

    fn step(v: &mut VecLqrEnv, a: &[f64]) -> Out {
        let n = v.num_envs();
        let mut o = Out {
            x: vec![0.0; n],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            final_x: vec![0.0; n],
        };
        v.step(
            a,
            StepOutput {
                x: &mut o.x,
                reward: &mut o.reward,
                terminated: &mut o.terminated,
                truncated: &mut o.truncated,
                final_x: Some(&mut o.final_x),
            },
        )
        .unwrap();
        o
    }

    /// The oracle: separate environments driven one at a time, with the autoreset rule
    /// written out per environment.
    fn reference(mode: AutoresetMode, n: usize, seed: u64, steps: usize) -> Vec<Vec<Step>> {
        let mut out = vec![];
        let mut envs: Vec<LqrEnv> = (0..n)
            .map(|i| LqrEnv::new(config(), seed + i as u64))
            .collect();
        let mut done = vec![false; n];
        for e in &mut envs {
            e.reset(None);
        }
        for t in 0..steps {
            let a = actions(t, n);
            let mut row = vec![];
            for i in 0..n {
                let e = &mut envs[i];
                let s = if mode == AutoresetMode::NextStep && done[i] {
                    done[i] = false;
                    Step {
                        x: e.reset(None),
                        reward: 0.0,
                        terminated: false,
                        truncated: false,
                    }
                } else {
                    let s = e.step(a[i]);
                    done[i] = s.terminated || s.truncated;
                    if mode == AutoresetMode::SameStep && done[i] {
                        done[i] = false;
                        e.reset(None);
                    }
                    s
                };
                row.push(s);
            }
            out.push(row);
        }
        out
    }

    #[test]
    fn next_and_same_step_match_separate_envs() {
        for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
            let (n, seed, steps) = (5, 11, 40);
            let want = reference(mode, n, seed, steps);
            let mut v = VecLqrEnv::new(config(), n, mode, seed).unwrap();
            let mut x = vec![0.0; n];
            v.reset(None, None, &mut x).unwrap();
            let (mut saw_term, mut saw_trunc) = (false, false);
            for (t, row) in want.iter().enumerate() {
                let o = step(&mut v, &actions(t, n));
                for (i, s) in row.iter().enumerate() {
                    saw_term |= s.terminated;
                    saw_trunc |= s.truncated;
                    assert_eq!(o.reward[i], s.reward, "{mode:?} t={t} i={i}");
                    assert_eq!(o.terminated[i], s.terminated);
                    assert_eq!(o.truncated[i], s.truncated);
                    if mode == AutoresetMode::SameStep {
                        assert_eq!(o.final_x[i], s.x);
                        if !(s.terminated || s.truncated) {
                            assert_eq!(o.x[i], s.x);
                        }
                    } else {
                        assert_eq!(o.x[i], s.x);
                    }
                }
            }
            assert!(saw_term && saw_trunc, "the run must exercise both endings");
        }
    }

    #[test]
    fn same_step_returns_the_next_episodes_start() {
        let mut v = VecLqrEnv::new(config(), 1, AutoresetMode::SameStep, 3).unwrap();
        let mut e = LqrEnv::new(config(), 3);
        let mut x = [0.0];
        v.reset(None, None, &mut x).unwrap();
        assert_eq!(x[0], e.reset(None));
        for _ in 0..8 {
            let o = step(&mut v, &[0.0]);
            let s = e.step(0.0);
            assert_eq!(o.final_x[0], s.x);
            if s.truncated {
                assert_eq!(o.x[0], e.reset(None));
                return;
            }
        }
        panic!("an 8-step episode must have been truncated");
    }

    #[test]
    fn disabled_refuses_finished_envs_until_a_masked_reset() {
        let mut v = VecLqrEnv::new(config(), 2, AutoresetMode::Disabled, 0).unwrap();
        let mut x = [0.0; 2];
        v.reset(None, Some(&[0.0, 1.5]), &mut x).unwrap();
        assert_eq!(x, [0.0, 1.5]);
        let o = step(&mut v, &[0.0, 1.0]);
        assert_eq!((o.terminated[0], o.terminated[1]), (false, true));
        let before = v.clone();
        let err = try_step(&mut v, &[0.0, 0.0]);
        assert_eq!(
            err,
            Err(VecEnvError::NeedsReset {
                indices: vec![1],
                done: true
            })
        );
        // A refused call changes nothing.
        assert_eq!(v.envs()[0].state(), before.envs()[0].state());
        assert_eq!(v.envs()[1].state(), before.envs()[1].state());
        v.reset(Some(&[false, true]), None, &mut x).unwrap();
        assert_eq!(x[0], 0.0);
        assert!(x[1].abs() <= 1.0);
        step(&mut v, &[0.0, 0.0]);
    }

    #[test]
    fn bad_input_is_refused() {
        let mut v = VecLqrEnv::new(config(), 3, AutoresetMode::NextStep, 0).unwrap();
        assert!(matches!(
            try_step(&mut v, &[0.0; 3]),
            Err(VecEnvError::NeedsReset { done: false, .. })
        ));
        let mut x = [0.0; 3];
        v.reset(None, None, &mut x).unwrap();
        assert!(matches!(
            try_step(&mut v, &[0.0; 2]),
            Err(VecEnvError::Length {
                name: "actions",
                ..
            })
        ));
        assert_eq!(
            try_step(&mut v, &[0.0, f64::NAN, 0.0])
                .unwrap_err()
                .to_string(),
            "actions must be finite, got NaN at index 1"
        );
        assert!(matches!(
            v.reset(None, Some(&[0.0, 2.0, 0.0]), &mut x),
            Err(VecEnvError::OutOfBound { index: 1, .. })
        ));
        assert!(VecLqrEnv::new(config(), 0, AutoresetMode::NextStep, 0).is_err());
        assert_eq!(
            AutoresetMode::from_name("next").unwrap_err().name,
            "autoreset_mode"
        );
        for name in AutoresetMode::NAMES {
            assert_eq!(AutoresetMode::from_name(name).unwrap().name(), name);
        }
    }

    #[test]
    fn float32_actions_are_their_float64_values() {
        let a32: Vec<f32> = vec![0.1, -0.7, 1.5];
        let a64: Vec<f64> = a32.iter().map(|&u| u as f64).collect();
        let run = |f32_actions: bool| {
            let mut v = VecLqrEnv::new(config(), 3, AutoresetMode::NextStep, 5).unwrap();
            let mut x = vec![0.0; 3];
            v.reset(None, None, &mut x).unwrap();
            let (mut r, mut te, mut tr) = (vec![0.0; 3], vec![false; 3], vec![false; 3]);
            let out = StepOutput {
                x: &mut x,
                reward: &mut r,
                terminated: &mut te,
                truncated: &mut tr,
                final_x: None,
            };
            if f32_actions {
                v.step(&a32, out).unwrap();
            } else {
                v.step(&a64, out).unwrap();
            }
            (x, r)
        };
        assert_eq!(run(true), run(false));
    }

    #[test]
    fn observations_are_clipped_float32() {
        assert_eq!(float32_bound(1.0), 1.0);
        let b = float32_bound(0.1);
        assert!(b as f64 >= 0.1 && (f32::from_bits(b.to_bits() - 1) as f64) < 0.1);
        let v = VecLqrEnv::new(config(), 1, AutoresetMode::NextStep, 0).unwrap();
        assert_eq!(v.observation(5.0), v.obs_bound());
        assert_eq!(v.observation(-0.3), -0.3f32);
    }
}
