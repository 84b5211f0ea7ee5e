//! A batch of environments stepped in one call, written once for every system: the
//! autoreset modes, where each sub-environment is in its episode ([`Status`]), why a call is
//! refused ([`VectorEnvError`]) and the checks that refuse it, where a step writes
//! ([`StepOutput`]), the saved state ([`VectorEnvState`]) and the checks a restore makes;
//! and [`VectorEnv`], the batch that steps its [`Episode`]s one after the other with the
//! single environment's code (the n-dimensional one: an n x n step dominates its loop).
//! The paper's 1-D batch has its own hand-tuned kernel on the same rules
//! (`super::paper_vector`).

use std::fmt;

use super::episode::{Episode, EpisodeConfig, EpisodeSystem};
use crate::error::ParamError;
use crate::memory;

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
#[repr(u8)]
pub enum Status {
    /// Never reset: it cannot be stepped.
    NeedsReset,
    Running,
    /// Its last step ended the episode (NextStep and Disabled modes).
    Done,
}

impl Status {
    fn from_byte(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::NeedsReset),
            1 => Some(Self::Running),
            2 => Some(Self::Done),
            _ => None,
        }
    }
}

/// Why a batch call was refused. Nothing has changed when one is returned.
#[derive(Debug, Clone, PartialEq)]
pub enum VectorEnvError {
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

impl fmt::Display for VectorEnvError {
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

impl std::error::Error for VectorEnvError {}

/// Where a batch step writes its results: states and observations row by row
/// (num_envs x n), the rest one entry per sub-environment.
pub struct StepOutput<'a> {
    /// The float32 observation of `x` (see [`observation`]).
    pub obs: &'a mut [f32],
    /// The state observed after the step (after the reset, for a reset environment).
    pub x: &'a mut [f64],
    pub reward: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    /// SameStep mode only: the state an episode ended in, where one ended (elsewhere the
    /// same as `x`). Ignored (may be `None`) in the other modes.
    pub final_x: Option<&'a mut [f64]>,
    /// SameStep mode only: the observation of `final_x`.
    pub final_obs: Option<&'a mut [f32]>,
}

impl StepOutput<'_> {
    /// The lengths a step of `num` sub-environments with `n` coordinates needs.
    #[inline]
    pub(crate) fn check(
        &self,
        num: usize,
        n: usize,
        mode: AutoresetMode,
    ) -> Result<(), VectorEnvError> {
        for (name, expected, len) in [
            ("obs", num * n, self.obs.len()),
            ("x", num * n, self.x.len()),
            ("reward", num, self.reward.len()),
            ("terminated", num, self.terminated.len()),
            ("truncated", num, self.truncated.len()),
        ] {
            check_len(name, expected, len)?;
        }
        if mode == AutoresetMode::SameStep {
            for (name, len) in [
                ("final_obs", self.final_obs.as_ref().map(|f| f.len())),
                ("final_x", self.final_x.as_ref().map(|f| f.len())),
            ] {
                check_len(name, num * n, len.unwrap_or(0))?;
            }
        }
        Ok(())
    }
}

pub(crate) fn check_len(
    name: &'static str,
    expected: usize,
    got: usize,
) -> Result<(), VectorEnvError> {
    if got == expected {
        Ok(())
    } else {
        Err(VectorEnvError::Length {
            name,
            expected,
            got,
        })
    }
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

/// The float32 observation of a state coordinate: rounded, then clipped to the float32 box
/// [-obs_bound, obs_bound].
#[inline]
pub fn observation(obs_bound: f32, x: f64) -> f32 {
    (x as f32).clamp(-obs_bound, obs_bound)
}

/// The checks of a reset of `num` sub-environments of `n` coordinates: `mask`, `x0` and
/// `x` of the batch's lengths, and `x0` (`n` coordinates a row) on the rows `mask` selects
/// finite and inside the bound.
pub(crate) fn check_reset(
    mask: Option<&[bool]>,
    x0: Option<&[f64]>,
    x: &[f64],
    (num, n): (usize, usize),
    bound: f64,
) -> Result<(), VectorEnvError> {
    if let Some(m) = mask {
        check_len("reset_mask", num, m.len())?;
    }
    if let Some(x0) = x0 {
        check_len("x0", num * n, x0.len())?;
    }
    check_len("x", num * n, x.len())?;
    let Some(x0) = x0 else {
        return Ok(());
    };
    for (k, &v) in x0.iter().enumerate() {
        let i = k / n;
        if mask.is_some_and(|m| !m[i]) {
            continue;
        }
        if !v.is_finite() {
            return Err(VectorEnvError::NotFinite {
                name: "x0",
                index: i,
                value: v,
            });
        }
        if v.abs() > bound {
            return Err(VectorEnvError::OutOfBound {
                name: "x0",
                index: i,
                value: v,
                bound,
            });
        }
    }
    Ok(())
}

/// The checks of a step of sub-environments with `status`, `n` coordinates and `m`
/// actions a row: `actions` and `out` of the batch's lengths, every action finite, and no
/// sub-environment that must be reset first (never reset, or done with autoreset disabled;
/// the error names those of the first one's kind).
#[inline]
pub(crate) fn check_step<A: Copy + Into<f64>>(
    actions: &[A],
    out: &StepOutput<'_>,
    (n, m): (usize, usize),
    status: &[Status],
    mode: AutoresetMode,
) -> Result<(), VectorEnvError> {
    check_len("actions", status.len() * m, actions.len())?;
    out.check(status.len(), n, mode)?;
    // Folds rather than `position`: they vectorize, and the search runs only on error.
    let finite = actions
        .iter()
        .fold(true, |ok, &u| ok & u.into().is_finite());
    if let Some(k) = (!finite)
        .then(|| actions.iter().position(|&u| !u.into().is_finite()))
        .flatten()
    {
        return Err(VectorEnvError::NotFinite {
            name: "actions",
            index: k / m,
            value: actions[k].into(),
        });
    }
    let blocked = |s: Status| match s {
        Status::NeedsReset => true,
        Status::Done => mode == AutoresetMode::Disabled,
        Status::Running => false,
    };
    let disabled = mode == AutoresetMode::Disabled;
    let any_blocked = status.iter().fold(false, |b, &s| {
        b | (s == Status::NeedsReset) | ((s == Status::Done) & disabled)
    });
    if any_blocked {
        let indices: Vec<usize> = (0..status.len()).filter(|&i| blocked(status[i])).collect();
        let done = status[indices[0]] == Status::Done;
        let indices = indices
            .into_iter()
            .filter(|&i| (status[i] == Status::Done) == done)
            .collect();
        return Err(VectorEnvError::NeedsReset { indices, done });
    }
    Ok(())
}

/// A batch's mutable state as bytes, for pickling: per sub-environment its n coordinates
/// (little-endian f64), its step count in the episode (little-endian u64), its [`Status`]
/// (one byte: 0 never reset, 1 running, 2 done) and its generator (32 bytes,
/// [`crate::rng::state`]), one sub-environment after another; and the thread count. The
/// configuration and the autoreset mode are the constructor's arguments, not state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VectorEnvState {
    pub x: Vec<u8>,
    pub steps: Vec<u8>,
    pub status: Vec<u8>,
    pub rng: Vec<u8>,
    pub num_threads: usize,
}

/// One sub-environment of a [`VectorEnvState`] that passed [`VectorEnvState::check`].
pub(crate) struct SavedEnv {
    pub status: Status,
    pub steps: u64,
    pub rng: [u8; 32],
}

/// What a restore is checked against: the batch's bound, step limit and autoreset mode.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SavedLimits {
    pub x_bound: f64,
    /// [`EpisodeSystem::one_step_reach`] of `x_bound`: where a finished episode can be.
    pub reach: f64,
    pub max_steps: Option<u64>,
    pub mode: AutoresetMode,
}

impl<S: EpisodeSystem> From<(&EpisodeConfig<S>, AutoresetMode)> for SavedLimits {
    fn from((config, mode): (&EpisodeConfig<S>, AutoresetMode)) -> Self {
        Self {
            x_bound: config.x_bound,
            reach: config.system.one_step_reach(config.x_bound),
            max_steps: config.max_episode_steps,
            mode,
        }
    }
}

pub(crate) fn state_error(message: String) -> ParamError {
    ParamError::new("state", message)
}

fn le_words<const N: usize>(bytes: &[u8]) -> impl Iterator<Item = [u8; N]> + '_ {
    bytes.chunks_exact(N).map(|c| {
        let mut b = [0u8; N];
        b.copy_from_slice(c);
        b
    })
}

impl VectorEnvState {
    /// The state of sub-environments given one after another, `n` coordinates each, or an
    /// error naming num_envs when its bytes cannot be allocated.
    pub(crate) fn new(
        n: usize,
        x: impl Iterator<Item = f64>,
        steps: impl Iterator<Item = u64>,
        status: &[Status],
        rng: impl Iterator<Item = [u8; 32]>,
        num_threads: usize,
    ) -> Result<Self, ParamError> {
        let num = status.len();
        let bytes = |per: usize| memory::try_buffer("num_envs", num, num.saturating_mul(per));
        let (mut xs, mut ss, mut rs) = (bytes(8 * n)?, bytes(8)?, bytes(32)?);
        xs.extend(x.flat_map(f64::to_le_bytes));
        ss.extend(steps.flat_map(u64::to_le_bytes));
        rs.extend(rng.flatten());
        Ok(Self {
            x: xs,
            steps: ss,
            status: memory::try_collect("num_envs", num, status.iter().map(|&s| s as u8))?,
            rng: rs,
            num_threads,
        })
    }

    /// The first check of a restore into `num` sub-environments of `n` coordinates: every
    /// part has its bytes per sub-environment. The 1-D batch's message also states the
    /// total (`with_total`), the n-dimensional one's not, as each has always said.
    pub(crate) fn check_lengths(
        &self,
        num: usize,
        n: usize,
        with_total: bool,
    ) -> Result<(), ParamError> {
        for (name, len, per) in [
            ("x", self.x.len(), 8 * n),
            ("steps", self.steps.len(), 8),
            ("status", self.status.len(), 1),
            ("rng", self.rng.len(), 32),
        ] {
            let expected = num.checked_mul(per);
            if Some(len) != expected {
                let expected = match expected {
                    Some(total) if with_total => format!("{total} ({per} per sub-environment)"),
                    _ => format!("{per} per sub-environment"),
                };
                return Err(state_error(format!(
                    "saved state does not fit num_envs = {num}: {name} has {len} bytes, \
                     expected {expected}"
                )));
            }
        }
        Ok(())
    }

    /// The rest of a restore's checks, after [`Self::check_lengths`] (and the caller's of
    /// `num_threads`), all or nothing: the states (row by row, `n` coordinates each) and
    /// every sub-environment's checked status, step count and generator
    /// ([`check_saved_env`]).
    pub(crate) fn check(
        &self,
        n: usize,
        limits: SavedLimits,
    ) -> Result<(Vec<f64>, Vec<SavedEnv>), ParamError> {
        let x: Vec<f64> = le_words::<8>(&self.x).map(f64::from_le_bytes).collect();
        let steps = le_words::<8>(&self.steps).map(u64::from_le_bytes);
        let rng = le_words::<32>(&self.rng);
        let mut envs = Vec::with_capacity(self.status.len());
        for (i, ((&status, steps), rng)) in self.status.iter().zip(steps).zip(rng).enumerate() {
            let status = check_saved_env(i, status, &x[i * n..(i + 1) * n], steps, &rng, limits)?;
            envs.push(SavedEnv { status, steps, rng });
        }
        Ok((x, envs))
    }
}

/// The checks of a restore on sub-environment `i`'s saved status byte, state `x` (its
/// coordinates), step count and generator state; returns its status. A state the batch
/// could have reached: finite, and inside [-x_bound, x_bound] while the episode runs; a
/// step count of 0 before the first reset, below the step limit while the episode runs,
/// and between 1 and the limit once it is done (by the time limit, or with the state
/// outside the bound); no finished episode in SameStep mode (it resets in the step that
/// ends it); a generator state that is not all zeros (Xoshiro256++ would then only return
/// zeros).
pub(crate) fn check_saved_env(
    i: usize,
    status: u8,
    x: &[f64],
    steps: u64,
    rng_state: &[u8; 32],
    limits: SavedLimits,
) -> Result<Status, ParamError> {
    let SavedLimits {
        x_bound: bound,
        reach,
        max_steps,
        mode,
    } = limits;
    let limit = max_steps.unwrap_or(u64::MAX);
    let bad = |what: String| state_error(format!("saved state of sub-environment {i}: {what}"));
    let s = Status::from_byte(status).ok_or_else(|| {
        bad(format!(
            "status must be 0 (never reset), 1 (running) or 2 (done), got {status}"
        ))
    })?;
    if let Some(v) = x.iter().find(|v| !v.is_finite()) {
        return Err(bad(format!("x must be finite, got {v}")));
    }
    let outside = x.iter().find(|v| v.abs() > bound);
    // Never reset: the zeros of construction, inside the bound.
    if let (Status::NeedsReset, Some(v)) = (s, outside) {
        return Err(bad(format!(
            "never reset, so |x| <= x_bound = {bound:e}, got x = {v:e}"
        )));
    }
    match s {
        Status::NeedsReset if steps != 0 => {
            return Err(bad(format!("never reset, so steps must be 0, got {steps}")));
        }
        Status::Running if outside.is_some() => {
            return Err(bad(format!(
                "a running episode has |x| <= x_bound = {bound}, got x = {}",
                outside.copied().unwrap_or_default()
            )));
        }
        Status::Running if steps >= limit => {
            return Err(bad(format!(
                "a running episode has steps < max_episode_steps = {limit}, got {steps}"
            )));
        }
        Status::Done if mode == AutoresetMode::SameStep => {
            return Err(bad(
                "in SameStep mode an episode is reset in the step that ends it, so no \
                 sub-environment can be done"
                    .to_string(),
            ));
        }
        Status::Done if !(1..=limit).contains(&steps) => {
            return Err(bad(format!(
                "a finished episode has 1 <= steps <= max_episode_steps = {limit}, got {steps}"
            )));
        }
        Status::Done if outside.is_none() && steps < limit => {
            return Err(bad(format!(
                "a finished episode ended at the time limit ({limit} steps) or left \
                 [-x_bound, x_bound]; got x = {} after {steps} steps",
                match x {
                    [v] => v.to_string(),
                    _ => format!("{x:?}"),
                }
            )));
        }
        _ => {}
    }
    // A finished episode is one step beyond the bound at most.
    if let Some(v) = x.iter().find(|v| v.abs() > reach) {
        return Err(bad(format!(
            "a finished episode has |x| <= {reach:e}, the farthest one step reaches from \
             [-x_bound, x_bound] (x_bound = {bound:e}), got x = {v:e}"
        )));
    }
    if rng_state.iter().all(|&b| b == 0) {
        return Err(bad(
            "the generator state is all zeros, which Xoshiro256++ cannot leave".to_string(),
        ));
    }
    Ok(s)
}

/// `num_envs` environments of one configuration stepped one after the other, with
/// gymnasium's autoreset rules.
#[derive(Debug, Clone)]
pub struct VectorEnv<S: EpisodeSystem> {
    config: EpisodeConfig<S>,
    envs: Vec<Episode<S>>,
    status: Vec<Status>,
    mode: AutoresetMode,
    obs_bound: f32,
}

impl<S: EpisodeSystem> VectorEnv<S> {
    /// Environment i is seeded with `seed + i` (wrapping), as gymnasium seeds a batch.
    pub fn new(
        config: EpisodeConfig<S>,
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
        for i in 0..num_envs {
            let Some(env) = Episode::try_new(&config, seed.wrapping_add(i as u64)) else {
                // Freed before the message is written: nothing else may be left to allocate.
                drop((envs, status));
                let bytes = num_envs.checked_mul(size_of::<Episode<S>>());
                return Err(crate::memory::out_of_memory("num_envs", num_envs, bytes));
            };
            envs.push(env);
        }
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
    pub fn config(&self) -> &EpisodeConfig<S> {
        &self.config
    }
    pub fn mode(&self) -> AutoresetMode {
        self.mode
    }
    pub fn obs_bound(&self) -> f32 {
        self.obs_bound
    }
    pub fn env(&self, i: usize) -> &Episode<S> {
        &self.envs[i]
    }
    pub fn status(&self) -> &[Status] {
        &self.status
    }

    /// Every environment's current state, row by row (an error naming num_envs when it
    /// cannot be allocated).
    pub fn x(&self) -> Result<Vec<f64>, ParamError> {
        let n = self.config.n_states();
        let mut x = crate::memory::try_with_capacity("num_envs", self.num_envs() * n)?;
        x.extend(self.envs.iter().flat_map(|e| e.x().iter().copied()));
        Ok(x)
    }

    /// Steps taken in the current episode of every environment.
    pub fn steps(&self) -> Vec<u64> {
        self.envs.iter().map(Episode::steps).collect()
    }

    pub fn seed(&mut self, i: usize, seed: u64) {
        self.envs[i].seed(seed);
    }

    /// Everything needed to continue exactly where the batch is ([`VectorEnvState`];
    /// `num_threads` is 1: it steps on one).
    pub fn save(&self) -> Result<VectorEnvState, ParamError> {
        VectorEnvState::new(
            self.config.system.zero_state().as_ref().len(),
            self.envs.iter().flat_map(|e| e.x().iter().copied()),
            self.envs.iter().map(Episode::steps),
            &self.status,
            self.envs.iter().map(Episode::rng_state),
            1,
        )
    }

    /// Restores what [`Self::save`] gave, all or nothing, with the checks of
    /// [`VectorEnvState::check`].
    pub fn restore(&mut self, saved: &VectorEnvState) -> Result<(), ParamError> {
        let (num, n) = (self.num_envs(), self.config.n_states());
        saved.check_lengths(num, n, false)?;
        if saved.num_threads != 1 {
            return Err(state_error(format!(
                "saved state: num_threads must be 1, got {}",
                saved.num_threads
            )));
        }
        let (x, checked) = saved.check(n, (&self.config, self.mode).into())?;
        for (i, s) in checked.into_iter().enumerate() {
            self.envs[i].restore_unchecked(&x[i * n..(i + 1) * n], s.steps, s.rng);
            self.status[i] = s.status;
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
    ) -> Result<(), VectorEnvError> {
        let (num, n) = (self.num_envs(), self.config.n_states());
        check_reset(mask, x0, x, (num, n), self.config.x_bound)?;
        for i in 0..num {
            if mask.is_none_or(|m| m[i]) {
                self.envs[i].reset(&self.config, x0.map(|x0| &x0[i * n..(i + 1) * n]));
                self.status[i] = Status::Running;
            }
            x[i * n..(i + 1) * n].copy_from_slice(self.envs[i].x());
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
        out: StepOutput<'_>,
    ) -> Result<(), VectorEnvError> {
        let (n, m) = (self.config.n_states(), self.config.n_actions());
        check_step(actions, &out, (n, m), &self.status, self.mode)?;
        let same_step = self.mode == AutoresetMode::SameStep;
        let mut out = out;
        let config = &self.config;
        let b = self.obs_bound;
        for (i, env) in self.envs.iter_mut().enumerate() {
            let rows = i * n..(i + 1) * n;
            (out.reward[i], out.terminated[i], out.truncated[i]) = if self.status[i] == Status::Done
            {
                // NextStep: this step is the reset.
                env.reset(config, None);
                self.status[i] = Status::Running;
                (0.0, false, false)
            } else {
                let u = actions[i * m..(i + 1) * m].iter().map(|&u| u.into());
                let s = env.step(config, u);
                let done = s.terminated || s.truncated;
                if let (true, Some(fx), Some(fo)) = (
                    same_step,
                    out.final_x.as_deref_mut(),
                    out.final_obs.as_deref_mut(),
                ) {
                    fx[rows.clone()].copy_from_slice(env.x());
                    for (o, &v) in fo[rows.clone()].iter_mut().zip(env.x()) {
                        *o = observation(b, v);
                    }
                    if done {
                        env.reset(config, None);
                    }
                } else if done {
                    self.status[i] = Status::Done;
                }
                (s.reward, s.terminated, s.truncated)
            };
            out.x[rows.clone()].copy_from_slice(env.x());
            for (o, &v) in out.obs[rows].iter_mut().zip(env.x()) {
                *o = observation(b, v);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::systems::{LinearQuadratic, Preset};

    fn config(preset: Preset, noise: f64) -> EpisodeConfig<Arc<LinearQuadratic>> {
        let system = Arc::new(preset.build(0.03, 0.9).unwrap());
        EpisodeConfig::new(system, noise, -1.0, 1.0, Some(10.0), None, None).unwrap()
    }

    #[test]
    fn a_batch_that_cannot_be_allocated_is_an_error_not_an_abort() {
        for n in [usize::MAX, 1 << 40] {
            let made = VectorEnv::new(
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
    fn observations_are_clipped_float32() {
        assert_eq!(float32_bound(1.0), 1.0);
        let b = float32_bound(0.1);
        assert!(b as f64 >= 0.1 && (f32::from_bits(b.to_bits() - 1) as f64) < 0.1);
        assert_eq!(observation(b, 5.0), b);
        assert_eq!(observation(b, -0.05), -0.05f32);
        assert_eq!(observation(b, 0.1), b);
    }

    #[test]
    fn autoreset_modes_by_name() {
        assert_eq!(
            AutoresetMode::from_name("next").unwrap_err().name,
            "autoreset_mode"
        );
        for name in AutoresetMode::NAMES {
            assert_eq!(AutoresetMode::from_name(name).unwrap().name(), name);
        }
    }
}
