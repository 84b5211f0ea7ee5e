//! The paper's 1-D batch, hand-tuned: the state machine behind `LQRVectorEnv`.
//!
//! The rules are the batch's (`super::vector`: the autoreset modes, statuses, errors,
//! saved state and its checks, described in `super`), and sub-environment i's numbers are
//! exactly those of an [`Env`](super::episode::Env) of the paper's system with env i's
//! seed; what this adds is the kernel that steps them: the sub-environments stored as
//! columns, stepped block by block in passes that the compiler vectorizes (with the
//! instructions of the best SIMD level the CPU has), and split across threads when the
//! batch is large.

#[cfg(doc)]
use super::episode::Episode;
use super::episode::EpisodeConfig;
use super::vector::{
    AutoresetMode, Status, StepOutput, VectorEnvError, VectorEnvState, check_reset, check_step,
    float32_bound, state_error,
};
use crate::error::ParamError;
use crate::memory;
use crate::rng::lanes;
use crate::rng::ziggurat;
use crate::rng::{self, Generator};
use crate::systems::PaperSystem;

/// A batch of the paper's environments sharing one configuration.
///
/// The sub-environments are stored as columns (states, step counts, statuses and the four
/// Xoshiro256++ words of every generator in separate arrays), so that the batch step runs
/// as loops over contiguous arrays that the compiler vectorizes; env i's numbers are still
/// exactly those of an [`Env`](super::episode::Env) with env i's seed (tested below).
#[derive(Debug, Clone)]
pub struct PaperVectorEnv {
    // One system for the batch: per environment only the state is stored.
    config: EpisodeConfig<PaperSystem>,
    mode: AutoresetMode,
    x: Vec<f64>,
    steps: Vec<u64>,
    status: Vec<Status>,
    /// Word k of env i's generator state in `words[k][i]`.
    words: [Vec<u64>; 4],
    obs_bound: f32,
    num_threads: usize,
}

/// Environments per block of the batch step: a block's scratch arrays stay in L1.
const BLOCK: usize = 256;

/// From this many environments per thread on, a step is split across threads. Starting the
/// scoped threads of one step costs ~50 us (measured), the work of ~12,000 environments at
/// ~4 ns each; on an idle 2-core machine two threads broke even at 65,536 environments and
/// were 1.7x faster at 262,144, and were 4x slower at 4,096.
pub const MIN_ENVS_PER_THREAD: usize = 32_768;

fn words_of(g: &Generator) -> [u64; 4] {
    let st = rng::state(g);
    std::array::from_fn(|k| u64::from_le_bytes(st[8 * k..8 * k + 8].try_into().unwrap()))
}

fn generator_of(w: [u64; 4]) -> Generator {
    let mut st = [0u8; 32];
    for (k, v) in w.iter().enumerate() {
        st[8 * k..8 * k + 8].copy_from_slice(&v.to_le_bytes());
    }
    rng::from_state(st)
}

/// The most sub-environments a batch holds (as many as `n_systems` for the learners): far
/// beyond any memory (49 bytes each), but a bound that keeps every size computation exact.
pub const MAX_ENVS: usize = u32::MAX as usize;

impl PaperVectorEnv {
    /// `num_envs` environments; env i's generator starts from `seed + i` (wrapping), until
    /// it is reseeded.
    pub fn new(
        config: EpisodeConfig<PaperSystem>,
        num_envs: usize,
        mode: AutoresetMode,
        seed: u64,
    ) -> Result<Self, ParamError> {
        if !(1..=MAX_ENVS).contains(&num_envs) {
            return Err(ParamError::new(
                "num_envs",
                format!("num_envs must be an integer in [1, {MAX_ENVS}], got {num_envs}"),
            ));
        }
        let word = || memory::try_filled("num_envs", num_envs, 0u64);
        let words = [word()?, word()?, word()?, word()?];
        let mut v = Self {
            config,
            mode,
            x: memory::try_filled("num_envs", num_envs, 0.0)?,
            steps: memory::try_filled("num_envs", num_envs, 0)?,
            status: memory::try_filled("num_envs", num_envs, Status::NeedsReset)?,
            words,
            obs_bound: float32_bound(config.x_bound),
            num_threads: 1,
        };
        for i in 0..num_envs {
            v.seed(i, seed.wrapping_add(i as u64));
        }
        Ok(v)
    }

    pub fn num_envs(&self) -> usize {
        self.x.len()
    }

    pub fn config(&self) -> &EpisodeConfig<PaperSystem> {
        &self.config
    }

    pub fn mode(&self) -> AutoresetMode {
        self.mode
    }

    pub fn system(&self) -> &PaperSystem {
        &self.config.system
    }

    /// The current state of every environment.
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Steps taken in the current episode of every environment.
    pub fn steps(&self) -> &[u64] {
        &self.steps
    }

    pub fn status(&self) -> &[Status] {
        &self.status
    }

    /// Everything needed to continue env i exactly where it is: (x, steps, rng), as
    /// [`super::episode::Env::state`].
    pub fn env_state(&self, i: usize) -> (f64, u64, [u8; 32]) {
        (self.x[i], self.steps[i], rng::state(&self.generator(i)))
    }

    /// Threads a large step is split across (1: the calling thread only). The results do
    /// not depend on it: every environment is stepped by the same code whatever the split.
    pub fn num_threads(&self) -> usize {
        self.num_threads
    }

    pub fn set_num_threads(&mut self, num_threads: usize) -> Result<(), ParamError> {
        if num_threads == 0 {
            return Err(ParamError::new(
                "num_threads",
                "num_threads must be an integer >= 1, got 0",
            ));
        }
        self.num_threads = num_threads;
        Ok(())
    }

    /// The float32 observation of state `x`: rounded, then clipped to the observation box.
    #[inline]
    pub fn observation(&self, x: f64) -> f32 {
        (x as f32).clamp(-self.obs_bound, self.obs_bound)
    }

    pub fn obs_bound(&self) -> f32 {
        self.obs_bound
    }

    fn generator(&self, i: usize) -> Generator {
        generator_of(std::array::from_fn(|k| self.words[k][i]))
    }

    fn set_generator(&mut self, i: usize, g: &Generator) {
        for (k, w) in words_of(g).into_iter().enumerate() {
            self.words[k][i] = w;
        }
    }

    /// Restarts env i's generator from `seed`.
    pub fn seed(&mut self, i: usize, seed: u64) {
        self.set_generator(i, &rng::generator(seed));
    }

    /// Resets the environments selected by `mask` (all without one), each from its own
    /// next draw or from `x0[i]`, and writes every environment's current state to `x`.
    pub fn reset(
        &mut self,
        mask: Option<&[bool]>,
        x0: Option<&[f64]>,
        x: &mut [f64],
    ) -> Result<(), VectorEnvError> {
        let n = self.num_envs();
        check_reset(mask, x0, x, (n, 1), self.config.x_bound)?;
        for i in 0..n {
            if mask.is_none_or(|m| m[i]) {
                // The single env's reset, on env i's state.
                let mut g = self.generator(i);
                let drawn = rng::uniform(&mut g, self.config.init_low, self.config.init_high);
                self.set_generator(i, &g);
                self.x[i] = x0.map_or(drawn, |x0| x0[i]);
                self.steps[i] = 0;
                self.status[i] = Status::Running;
            }
            x[i] = self.x[i];
        }
        Ok(())
    }

    /// Applies `actions[i]` (clipped to [-1, 1]) to env i, resetting environments as the
    /// autoreset mode says. Actions are float64 or float32 (what agents usually send),
    /// widened in the loop rather than copied first.
    pub fn step<A: Copy + Into<f64> + Send + Sync>(
        &mut self,
        actions: &[A],
        out: StepOutput<'_>,
    ) -> Result<(), VectorEnvError> {
        let n = self.num_envs();
        check_step(actions, &out, (1, 1), &self.status, self.mode)?;
        let same_step = self.mode == AutoresetMode::SameStep;
        let StepOutput {
            obs,
            x,
            reward,
            terminated,
            truncated,
            final_obs,
            final_x,
        } = out;
        let [w0, w1, w2, w3] = &mut self.words;
        let part = Part {
            actions,
            x: &mut self.x,
            steps: &mut self.steps,
            status: &mut self.status,
            words: [w0, w1, w2, w3],
            out_obs: obs,
            out_x: x,
            reward,
            terminated,
            truncated,
            final_obs: if same_step { final_obs } else { None },
            final_x: if same_step { final_x } else { None },
        };
        let kernel = Kernel {
            config: &self.config,
            model: &self.config.system,
            obs_bound: self.obs_bound,
            level: lanes::level(),
        };
        let threads = self.num_threads.min(n / MIN_ENVS_PER_THREAD).max(1);
        if threads == 1 {
            kernel.run(part);
        } else {
            // Contiguous parts of whole blocks: each env is stepped by the same code on
            // its own columns, so the split cannot change a number.
            let per = n.div_ceil(threads).div_ceil(BLOCK) * BLOCK;
            let mut parts = Vec::with_capacity(threads);
            let mut rest = part;
            while rest.len() > per {
                let (a, b) = rest.split_at(per);
                parts.push(a);
                rest = b;
            }
            let kernel = &kernel;
            std::thread::scope(|s| {
                for p in parts {
                    s.spawn(move || kernel.run(p));
                }
                kernel.run(rest);
            });
        }
        Ok(())
    }
}

/// The shared, read-only side of a batch step.
struct Kernel<'a> {
    config: &'a EpisodeConfig<PaperSystem>,
    model: &'a PaperSystem,
    obs_bound: f32,
    level: lanes::Level,
}

/// A contiguous range of environments and their outputs.
struct Part<'a, A> {
    actions: &'a [A],
    x: &'a mut [f64],
    steps: &'a mut [u64],
    status: &'a mut [Status],
    words: [&'a mut [u64]; 4],
    out_obs: &'a mut [f32],
    out_x: &'a mut [f64],
    reward: &'a mut [f64],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    final_obs: Option<&'a mut [f32]>,
    final_x: Option<&'a mut [f64]>,
}

fn split<T>(s: &mut [T], at: usize) -> (&mut [T], &mut [T]) {
    s.split_at_mut(at.min(s.len()))
}

impl<'a, A> Part<'a, A> {
    fn len(&self) -> usize {
        self.x.len()
    }

    fn split_at(self, at: usize) -> (Self, Self) {
        let at = at.min(self.len());
        let (a0, a1) = self.actions.split_at(at);
        let (x0, x1) = split(self.x, at);
        let (s0, s1) = split(self.steps, at);
        let (st0, st1) = split(self.status, at);
        let [w0, w1, w2, w3] = self.words;
        let (w00, w01) = split(w0, at);
        let (w10, w11) = split(w1, at);
        let (w20, w21) = split(w2, at);
        let (w30, w31) = split(w3, at);
        let (o0, o1) = split(self.out_obs, at);
        let (ox0, ox1) = split(self.out_x, at);
        let (r0, r1) = split(self.reward, at);
        let (te0, te1) = split(self.terminated, at);
        let (tr0, tr1) = split(self.truncated, at);
        let (fo0, fo1) = match self.final_obs {
            Some(f) => {
                let (a, b) = split(f, at);
                (Some(a), Some(b))
            }
            None => (None, None),
        };
        let (fx0, fx1) = match self.final_x {
            Some(f) => {
                let (a, b) = split(f, at);
                (Some(a), Some(b))
            }
            None => (None, None),
        };
        (
            Part {
                actions: a0,
                x: x0,
                steps: s0,
                status: st0,
                words: [w00, w10, w20, w30],
                out_obs: o0,
                out_x: ox0,
                reward: r0,
                terminated: te0,
                truncated: tr0,
                final_obs: fo0,
                final_x: fx0,
            },
            Part {
                actions: a1,
                x: x1,
                steps: s1,
                status: st1,
                words: [w01, w11, w21, w31],
                out_obs: o1,
                out_x: ox1,
                reward: r1,
                terminated: te1,
                truncated: tr1,
                final_obs: fo1,
                final_x: fx1,
            },
        )
    }
}

impl Kernel<'_> {
    /// Steps `part` block by block, with the instructions of the best available level.
    fn run<A: Copy + Into<f64>>(&self, mut part: Part<'_, A>) {
        // Boxed and reused by every block: zeroing it per block cost a tenth of the step.
        // SAFETY: all-zero bits are a valid value of every field (integers, floats, bytes,
        // bools). Zeroed on the heap, not built on the stack and copied there.
        let mut scratch: Box<Scratch> = unsafe {
            let layout = std::alloc::Layout::new::<Scratch>();
            let p = std::alloc::alloc_zeroed(layout).cast::<Scratch>();
            if p.is_null() {
                std::alloc::handle_alloc_error(layout);
            }
            Box::from_raw(p)
        };
        while part.len() > 0 {
            let (head, rest) = part.split_at(BLOCK);
            self.block_dispatch(head, &mut scratch);
            part = rest;
        }
    }

    fn block_dispatch<A: Copy + Into<f64>>(&self, part: Part<'_, A>, scratch: &mut Scratch) {
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2,avx512f,avx512dq,avx512vl")]
            fn avx512<A: Copy + Into<f64>>(k: &Kernel<'_>, p: Part<'_, A>, s: &mut Scratch) {
                k.block(p, s)
            }
            #[target_feature(enable = "avx2")]
            fn avx2<A: Copy + Into<f64>>(k: &Kernel<'_>, p: Part<'_, A>, s: &mut Scratch) {
                k.block(p, s)
            }
            match self.level {
                // SAFETY: `lanes::level()` returns these levels only when the CPU has them.
                lanes::Level::Avx512 => return unsafe { avx512(self, part, scratch) },
                lanes::Level::Avx2 => return unsafe { avx2(self, part, scratch) },
                lanes::Level::Baseline => {}
            }
        }
        self.block(part, scratch)
    }

    /// One block (at most BLOCK environments) of the step, as [`Episode`]'s step and
    /// reset would do it env by env, in passes over the block's columns:
    ///
    /// 1. (vectorized) every env's next output; the first stage of the normal draw
    ///    ([`ziggurat::first_stage`]); the clipped action, transition, reward, flags; for
    ///    an env that finished its episode in the previous step (NextStep), the reset
    ///    from the same output (a reset's uniform draw is that output).
    /// 2. the rare normal draws (~1%) that need rand_distr's later stages: the generator
    ///    is restarted from its state before the output and `rng::normal` draws.
    /// 3. SameStep: the resets of the envs whose episodes just ended, from their next
    ///    output.
    /// 4. (vectorized) the float32 observations.
    ///
    /// Every float operation is the single env's, in its order (Rust never fuses a
    /// multiply-add), so every instruction-set level gives the same bits.
    #[inline(always)]
    fn block<A: Copy + Into<f64>>(&self, p: Part<'_, A>, scratch: &mut Scratch) {
        let n = p.len();
        let Part {
            actions,
            x,
            steps,
            status,
            words: [w0, w1, w2, w3],
            out_obs,
            out_x,
            reward,
            terminated,
            truncated,
            final_obs,
            final_x,
        } = p;
        // Equal lengths, stated up front, so that the loops below have no bounds checks.
        let (actions, x, steps, status) = (
            &actions[..n],
            &mut x[..n],
            &mut steps[..n],
            &mut status[..n],
        );
        let (w0, w1, w2, w3) = (&mut w0[..n], &mut w1[..n], &mut w2[..n], &mut w3[..n]);
        let (out_obs, out_x, reward) = (&mut out_obs[..n], &mut out_x[..n], &mut reward[..n]);
        let (terminated, truncated) = (&mut terminated[..n], &mut truncated[..n]);
        let (config, model) = (self.config, self.model);
        let (low, high) = (config.init_low, config.init_high);
        let (std, bound) = (config.reward_noise_std, config.x_bound);
        let limit = config.max_episode_steps.unwrap_or(u64::MAX);
        // The block's generator states before this step's output, the rewards before
        // noise, and the draws whose first stage was rejected.
        let before = &mut scratch.before;
        let (base, slow) = (&mut scratch.base[..n], &mut scratch.slow[..n]);
        {
            let [b0, b1, b2, b3] = before;
            let consts = Consts {
                model: *model,
                low,
                high,
                std,
                bound,
                limit,
            };
            first_pass(
                &consts,
                actions,
                x,
                steps,
                status,
                [w0, w1, w2, w3],
                [&mut b0[..n], &mut b1[..n], &mut b2[..n], &mut b3[..n]],
                out_x,
                base,
                reward,
                terminated,
                truncated,
                slow,
                &mut scratch.pass,
            );
        }
        for (c, chunk) in slow.chunks(8).enumerate() {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            if u64::from_ne_bytes(word) == 0 {
                continue;
            }
            for j in (8 * c..).take(chunk.len()) {
                if slow[j] != 0 {
                    let mut g =
                        generator_of([before[0][j], before[1][j], before[2][j], before[3][j]]);
                    let noise = rng::normal(&mut g);
                    [w0[j], w1[j], w2[j], w3[j]] = words_of(&g);
                    reward[j] = base[j] + std * noise;
                }
            }
        }
        if let (Some(final_obs), Some(final_x)) = (final_obs, final_x) {
            let (final_obs, final_x) = (&mut final_obs[..n], &mut final_x[..n]);
            final_x.copy_from_slice(x);
            for j in 0..n {
                if status[j] == Status::Done {
                    let mut s = [w0[j], w1[j], w2[j], w3[j]];
                    let bits = lanes::next(&mut s);
                    (w0[j], w1[j], w2[j], w3[j]) = (s[0], s[1], s[2], s[3]);
                    x[j] = low + (high - low) * lanes::unit(bits);
                    out_x[j] = x[j];
                    steps[j] = 0;
                    status[j] = Status::Running;
                }
            }
            let b = self.obs_bound;
            for (o, &v) in final_obs.iter_mut().zip(final_x.iter()) {
                *o = (v as f32).clamp(-b, b);
            }
        }
        let b = self.obs_bound;
        for (o, &v) in out_obs.iter_mut().zip(out_x.iter()) {
            *o = (v as f32).clamp(-b, b);
        }
    }
}

/// A block's working arrays: the generator states before this step's output, the rewards
/// before noise, the draws whose first stage was rejected, and pass 1's own.
struct Scratch {
    before: [[u64; BLOCK]; 4],
    base: [f64; BLOCK],
    /// 1 where the first stage was rejected (bytes, so that 8 are tested at once).
    slow: [u8; BLOCK],
    pass: PassScratch,
}

struct PassScratch {
    bits: [u64; BLOCK],
    noise: [f64; BLOCK],
    accepted: [bool; BLOCK],
}

/// The step's constants, copied out of the batch so that the compiler sees they cannot
/// change inside the loop.
struct Consts {
    model: PaperSystem,
    low: f64,
    high: f64,
    std: f64,
    bound: f64,
    limit: u64,
}

/// Pass 1 of [`Kernel::block`]. Every column is its own argument, so that the compiler
/// knows they do not overlap and vectorizes the loop (with gathers for the ziggurat table).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn first_pass<A: Copy + Into<f64>>(
    c: &Consts,
    actions: &[A],
    x: &mut [f64],
    steps: &mut [u64],
    status: &mut [Status],
    words: [&mut [u64]; 4],
    before: [&mut [u64]; 4],
    out_x: &mut [f64],
    base: &mut [f64],
    reward: &mut [f64],
    terminated: &mut [bool],
    truncated: &mut [bool],
    slow: &mut [u8],
    scratch: &mut PassScratch,
) {
    let n = x.len();
    let [w0, w1, w2, w3] = words;
    let [b0, b1, b2, b3] = before;
    let (w0, w1, w2, w3) = (&mut w0[..n], &mut w1[..n], &mut w2[..n], &mut w3[..n]);
    let (b0, b1, b2, b3) = (&mut b0[..n], &mut b1[..n], &mut b2[..n], &mut b3[..n]);
    let (actions, steps, status) = (&actions[..n], &mut steps[..n], &mut status[..n]);
    let (out_x, base, reward) = (&mut out_x[..n], &mut base[..n], &mut reward[..n]);
    let (terminated, truncated, slow) = (&mut terminated[..n], &mut truncated[..n], &mut slow[..n]);
    let Consts {
        model,
        low,
        high,
        std,
        bound,
        limit,
    } = *c;
    // Three loops rather than one: the compiler vectorizes each, but not their fusion
    // (it cannot bound the table lookups against the stores of the others).
    let bits = &mut scratch.bits[..n];
    for j in 0..n {
        let mut s = [w0[j], w1[j], w2[j], w3[j]];
        (b0[j], b1[j], b2[j], b3[j]) = (s[0], s[1], s[2], s[3]);
        bits[j] = lanes::next(&mut s);
        (w0[j], w1[j], w2[j], w3[j]) = (s[0], s[1], s[2], s[3]);
    }
    let (noise, accepted) = (&mut scratch.noise[..n], &mut scratch.accepted[..n]);
    for j in 0..n {
        (noise[j], accepted[j]) = ziggurat::first_stage(bits[j]);
    }
    for j in 0..n {
        let (bits, noise, accepted) = (bits[j], noise[j], accepted[j]);
        let u = actions[j].into().clamp(-1.0, 1.0);
        let (x_next, r) = model.step(x[j], u);
        base[j] = r;
        let r = r + std * noise;
        let count = steps[j] + 1;
        let ended_term = x_next.abs() > bound;
        let ended_trunc = count >= limit;
        // Only NextStep leaves an env Done between steps (Disabled refused it): such an
        // env is reset instead, from the same output (rng::uniform of it).
        let reset = status[j] == Status::Done;
        let x_reset = low + (high - low) * lanes::unit(bits);
        let x_new = if reset { x_reset } else { x_next };
        x[j] = x_new;
        out_x[j] = x_new;
        steps[j] = if reset { 0 } else { count };
        reward[j] = if reset { 0.0 } else { r };
        terminated[j] = !reset & ended_term;
        truncated[j] = !reset & ended_trunc;
        status[j] = if !reset & (ended_term | ended_trunc) {
            Status::Done
        } else {
            Status::Running
        };
        slow[j] = (!reset & !accepted) as u8;
    }
}

impl PaperVectorEnv {
    /// Everything that changes as the batch runs, for pickling ([`VectorEnvState`]).
    pub fn save(&self) -> Result<VectorEnvState, ParamError> {
        VectorEnvState::new(
            1,
            self.x.iter().copied(),
            self.steps.iter().copied(),
            &self.status,
            (0..self.num_envs()).map(|i| rng::state(&self.generator(i))),
            self.num_threads,
        )
    }

    /// Restores what [`Self::save`] gave, all or nothing: an error, with nothing changed,
    /// unless the state fits this batch, is one the batch could have reached
    /// ([`VectorEnvState::check`]) and asks for at least one thread.
    pub fn restore(&mut self, saved: &VectorEnvState) -> Result<(), ParamError> {
        let n = self.num_envs();
        saved.check_lengths(n, 1, true)?;
        if saved.num_threads == 0 {
            return Err(state_error(
                "saved state: num_threads must be >= 1, got 0".to_string(),
            ));
        }
        let (x, checked) = saved.check(1, (&self.config, self.mode).into())?;
        let mut words: [Vec<u64>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
        let (mut steps, mut status) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for s in checked {
            for (k, w) in words_of(&rng::from_state(s.rng)).into_iter().enumerate() {
                words[k].push(w);
            }
            steps.push(s.steps);
            status.push(s.status);
        }
        self.x = x;
        self.steps = steps;
        self.status = status;
        self.words = words;
        self.num_threads = saved.num_threads;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::episode::Env;
    use crate::envs::vector::VectorEnv;

    fn config() -> EpisodeConfig<PaperSystem> {
        // Short episodes and a tight bound, so that both truncation and termination occur.
        EpisodeConfig::paper(0.25, 0.9, 0.3, -1.0, 1.0, Some(2.0), Some(1.6), None).unwrap()
    }

    /// One sub-environment's step as the oracle sees it.
    #[derive(Debug, Clone, Copy)]
    struct Step {
        x: f64,
        reward: f64,
        terminated: bool,
        truncated: bool,
    }

    /// The paper's single env, stepped.
    fn env_step(e: &mut Env<PaperSystem>, u: f64) -> Step {
        let s = e.step([u]);
        Step {
            x: e.x()[0],
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
        }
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

    fn try_step(v: &mut PaperVectorEnv, a: &[f64]) -> Result<(), VectorEnvError> {
        let n = v.num_envs();
        v.step(
            a,
            StepOutput {
                obs: &mut vec![0.0; n],
                x: &mut vec![0.0; n],
                reward: &mut vec![0.0; n],
                terminated: &mut vec![false; n],
                truncated: &mut vec![false; n],
                final_x: None,
                final_obs: None,
            },
        )
    }

    fn step(v: &mut PaperVectorEnv, a: &[f64]) -> Out {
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
                obs: &mut vec![0.0; n],
                x: &mut o.x,
                reward: &mut o.reward,
                terminated: &mut o.terminated,
                truncated: &mut o.truncated,
                final_x: Some(&mut o.final_x),
                final_obs: Some(&mut vec![0.0; n]),
            },
        )
        .unwrap();
        o
    }

    /// The oracle: separate environments driven one at a time, with the autoreset rule
    /// written out per environment.
    fn reference(mode: AutoresetMode, n: usize, seed: u64, steps: usize) -> Vec<Vec<Step>> {
        let mut out = vec![];
        let mut envs: Vec<Env<PaperSystem>> = (0..n)
            .map(|i| Env::new(config(), seed + i as u64))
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
                        x: e.reset(None)[0],
                        reward: 0.0,
                        terminated: false,
                        truncated: false,
                    }
                } else {
                    let s = env_step(e, a[i]);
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
            let mut v = PaperVectorEnv::new(config(), n, mode, seed).unwrap();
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
    fn many_blocks_and_any_thread_count_match_separate_envs() {
        // More envs than one block (and not a multiple of it), over enough steps for
        // hundreds of normal draws to need rand_distr's later stages (~1% of them).
        for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
            let (n, seed, steps) = (2 * BLOCK + 37, 3, 24);
            let want = reference(mode, n, seed, steps);
            for threads in [1, 2, 3] {
                let mut v = PaperVectorEnv::new(config(), n, mode, seed).unwrap();
                v.set_num_threads(threads).unwrap();
                let mut x = vec![0.0; n];
                v.reset(None, None, &mut x).unwrap();
                for (t, row) in want.iter().enumerate() {
                    let o = step(&mut v, &actions(t, n));
                    for (i, s) in row.iter().enumerate() {
                        let ctx = format!("{mode:?} threads={threads} t={t} i={i}");
                        assert_eq!(o.reward[i].to_bits(), s.reward.to_bits(), "{ctx}");
                        assert_eq!(
                            (o.terminated[i], o.truncated[i]),
                            (s.terminated, s.truncated)
                        );
                        let x = if mode == AutoresetMode::SameStep {
                            o.final_x[i]
                        } else {
                            o.x[i]
                        };
                        assert_eq!(x.to_bits(), s.x.to_bits(), "{ctx}");
                    }
                }
            }
        }
    }

    #[test]
    fn splitting_across_threads_changes_no_number() {
        // Large enough for the split to happen (MIN_ENVS_PER_THREAD per thread).
        let n = 2 * MIN_ENVS_PER_THREAD + 100;
        let run = |threads: usize| {
            let mut v = PaperVectorEnv::new(config(), n, AutoresetMode::NextStep, 9).unwrap();
            v.set_num_threads(threads).unwrap();
            let mut x = vec![0.0; n];
            v.reset(None, None, &mut x).unwrap();
            let mut all = vec![];
            for t in 0..12 {
                let o = step(&mut v, &actions(t, n));
                all.extend(o.x.iter().chain(&o.reward).map(|v| v.to_bits()));
            }
            (all, (0..n).map(|i| v.env_state(i)).collect::<Vec<_>>())
        };
        let one = run(1);
        assert_eq!(run(2), one);
        assert_eq!(run(3), one);
        assert!(
            PaperVectorEnv::new(config(), 1, AutoresetMode::NextStep, 0)
                .unwrap()
                .set_num_threads(0)
                .is_err()
        );
    }

    #[test]
    fn same_step_returns_the_next_episodes_start() {
        let mut v = PaperVectorEnv::new(config(), 1, AutoresetMode::SameStep, 3).unwrap();
        let mut e = Env::new(config(), 3);
        let mut x = [0.0];
        v.reset(None, None, &mut x).unwrap();
        assert_eq!(x[0], e.reset(None)[0]);
        for _ in 0..8 {
            let o = step(&mut v, &[0.0]);
            let s = env_step(&mut e, 0.0);
            assert_eq!(o.final_x[0], s.x);
            if s.truncated {
                assert_eq!(o.x[0], e.reset(None)[0]);
                return;
            }
        }
        panic!("an 8-step episode must have been truncated");
    }

    #[test]
    fn disabled_refuses_finished_envs_until_a_masked_reset() {
        let mut v = PaperVectorEnv::new(config(), 2, AutoresetMode::Disabled, 0).unwrap();
        let mut x = [0.0; 2];
        v.reset(None, Some(&[0.0, 1.5]), &mut x).unwrap();
        assert_eq!(x, [0.0, 1.5]);
        let o = step(&mut v, &[0.0, 1.0]);
        assert_eq!((o.terminated[0], o.terminated[1]), (false, true));
        let before = v.clone();
        let err = try_step(&mut v, &[0.0, 0.0]);
        assert_eq!(
            err,
            Err(VectorEnvError::NeedsReset {
                indices: vec![1],
                done: true
            })
        );
        // A refused call changes nothing.
        assert_eq!(v.env_state(0), before.env_state(0));
        assert_eq!(v.env_state(1), before.env_state(1));
        v.reset(Some(&[false, true]), None, &mut x).unwrap();
        assert_eq!(x[0], 0.0);
        assert!(x[1].abs() <= 1.0);
        step(&mut v, &[0.0, 0.0]);
    }

    #[test]
    fn bad_input_is_refused() {
        let mut v = PaperVectorEnv::new(config(), 3, AutoresetMode::NextStep, 0).unwrap();
        assert!(matches!(
            try_step(&mut v, &[0.0; 3]),
            Err(VectorEnvError::NeedsReset { done: false, .. })
        ));
        let mut x = [0.0; 3];
        v.reset(None, None, &mut x).unwrap();
        assert!(matches!(
            try_step(&mut v, &[0.0; 2]),
            Err(VectorEnvError::Length {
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
            Err(VectorEnvError::OutOfBound { index: 1, .. })
        ));
        assert!(PaperVectorEnv::new(config(), 0, AutoresetMode::NextStep, 0).is_err());
    }

    #[test]
    fn float32_actions_are_their_float64_values() {
        let a32: Vec<f32> = vec![0.1, -0.7, 1.5];
        let a64: Vec<f64> = a32.iter().map(|&u| u as f64).collect();
        let run = |f32_actions: bool| {
            let mut v = PaperVectorEnv::new(config(), 3, AutoresetMode::NextStep, 5).unwrap();
            let mut x = vec![0.0; 3];
            v.reset(None, None, &mut x).unwrap();
            let (mut r, mut te, mut tr) = (vec![0.0; 3], vec![false; 3], vec![false; 3]);
            let out = StepOutput {
                obs: &mut [0.0; 3],
                x: &mut x,
                reward: &mut r,
                terminated: &mut te,
                truncated: &mut tr,
                final_x: None,
                final_obs: None,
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
        let v = PaperVectorEnv::new(config(), 1, AutoresetMode::NextStep, 0).unwrap();
        assert_eq!(v.observation(5.0), v.obs_bound());
        assert_eq!(v.observation(-0.3), -0.3f32);
    }

    #[test]
    fn a_restored_batch_continues_bit_for_bit() {
        for mode in [
            AutoresetMode::NextStep,
            AutoresetMode::SameStep,
            AutoresetMode::Disabled,
        ] {
            let n = 7;
            let mut a = PaperVectorEnv::new(config(), n, mode, 21).unwrap();
            let mut x = vec![0.0; n];
            a.reset(None, None, &mut x).unwrap();
            for t in 0..5 {
                step(&mut a, &actions(t, n));
            }
            let saved = a.save().unwrap();
            let mut b = PaperVectorEnv::new(config(), n, mode, 999).unwrap();
            b.restore(&saved).unwrap();
            assert_eq!(b.save().unwrap(), saved);
            for t in 5..30 {
                if mode == AutoresetMode::Disabled {
                    let done: Vec<bool> = a.status().iter().map(|&s| s == Status::Done).collect();
                    if done.iter().any(|&d| d) {
                        let (mut xa, mut xb) = (vec![0.0; n], vec![0.0; n]);
                        a.reset(Some(&done), None, &mut xa).unwrap();
                        b.reset(Some(&done), None, &mut xb).unwrap();
                        assert_eq!(xa, xb);
                    }
                }
                let (oa, ob) = (step(&mut a, &actions(t, n)), step(&mut b, &actions(t, n)));
                let bits = |o: &Out| {
                    let mut v: Vec<u64> =
                        o.x.iter().chain(&o.reward).map(|v| v.to_bits()).collect();
                    v.extend(o.terminated.iter().chain(&o.truncated).map(|&f| f as u64));
                    v
                };
                assert_eq!(bits(&oa), bits(&ob), "{mode:?} t={t}");
            }
        }
    }

    #[test]
    fn restoring_a_state_the_batch_cannot_reach_is_refused_and_changes_nothing() {
        let n = 3;
        let mut v = PaperVectorEnv::new(config(), n, AutoresetMode::NextStep, 4).unwrap();
        let mut x = vec![0.0; n];
        v.reset(None, None, &mut x).unwrap();
        step(&mut v, &[0.1, 0.2, 0.3]);
        let good = v.save().unwrap();
        let bytes_x = |xs: [f64; 3]| xs.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>();
        let bytes_steps = |s: [u64; 3]| s.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>();
        let mut cases: Vec<(VectorEnvState, &str)> = vec![];
        let mut c = good.clone();
        c.x.pop();
        cases.push((c, "x has 23 bytes"));
        let mut c = good.clone();
        c.rng.extend([1u8; 32]);
        cases.push((c, "rng has 128 bytes"));
        let mut c = good.clone();
        c.status = vec![1, 1];
        cases.push((c, "status has 2 bytes"));
        let mut c = good.clone();
        c.x = bytes_x([0.0, f64::NAN, 0.0]);
        cases.push((c, "sub-environment 1: x must be finite"));
        let mut c = good.clone();
        c.x = bytes_x([0.0, 0.0, f64::INFINITY]);
        cases.push((c, "sub-environment 2: x must be finite"));
        let mut c = good.clone();
        c.x = bytes_x([0.0, 0.0, 1.7]);
        cases.push((c, "|x| <= x_bound"));
        let mut c = good.clone();
        c.rng[64..96].fill(0);
        cases.push((c, "sub-environment 2: the generator state is all zeros"));
        let mut c = good.clone();
        c.status[0] = 3;
        cases.push((c, "status must be 0"));
        let mut c = good.clone();
        c.status[1] = 0;
        cases.push((c, "never reset, so steps must be 0"));
        let mut c = good.clone();
        c.steps = bytes_steps([1, 8, 1]);
        cases.push((c, "steps < max_episode_steps = 8"));
        let mut c = good.clone();
        c.status[2] = 2;
        cases.push((c, "ended at the time limit"));
        let mut c = good.clone();
        c.status[2] = 2;
        c.steps = bytes_steps([1, 1, 9]);
        cases.push((c, "1 <= steps <= max_episode_steps = 8"));
        let mut c = good.clone();
        c.num_threads = 0;
        cases.push((c, "num_threads must be >= 1"));
        for (bad, want) in cases {
            let mut w = PaperVectorEnv::new(config(), n, AutoresetMode::NextStep, 77).unwrap();
            let before = w.save().unwrap();
            let err = w.restore(&bad).unwrap_err();
            assert!(
                err.message.contains(want),
                "{:?} lacks {want:?}",
                err.message
            );
            assert_eq!(err.name, "state");
            assert_eq!(
                w.save().unwrap(),
                before,
                "a refused restore must change nothing"
            );
        }
        // A finished episode cannot be restored in SameStep mode, where none persists.
        let mut done = good.clone();
        done.x = bytes_x([0.0, 0.0, 1.7]);
        done.status[2] = 2;
        PaperVectorEnv::new(config(), n, AutoresetMode::NextStep, 0)
            .unwrap()
            .restore(&done)
            .unwrap();
        let err = PaperVectorEnv::new(config(), n, AutoresetMode::SameStep, 0)
            .unwrap()
            .restore(&done)
            .unwrap_err();
        assert!(err.message.contains("SameStep"), "{}", err.message);
    }

    #[test]
    fn the_general_batch_of_the_papers_system_is_this_kernel() {
        for mode in [
            AutoresetMode::NextStep,
            AutoresetMode::SameStep,
            AutoresetMode::Disabled,
        ] {
            let n = BLOCK + 11;
            let mut a = PaperVectorEnv::new(config(), n, mode, 5).unwrap();
            let mut b = VectorEnv::new(config(), n, mode, 5).unwrap();
            let (mut xa, mut xb) = (vec![0.0; n], vec![0.0; n]);
            a.reset(None, None, &mut xa).unwrap();
            b.reset(None, None, &mut xb).unwrap();
            assert_eq!(xa, xb);
            let run = |v: &mut dyn FnMut(&[f64], StepOutput<'_>), t: usize| {
                let mut o = (vec![0f32; n], vec![0.0; n], vec![0.0; n]);
                let (mut te, mut tr) = (vec![false; n], vec![false; n]);
                let (mut fo, mut fx) = (vec![0f32; n], vec![0.0; n]);
                v(
                    &actions(t, n),
                    StepOutput {
                        obs: &mut o.0,
                        x: &mut o.1,
                        reward: &mut o.2,
                        terminated: &mut te,
                        truncated: &mut tr,
                        final_x: Some(&mut fx),
                        final_obs: Some(&mut fo),
                    },
                );
                let bits: Vec<u64> = o.1.iter().chain(&o.2).map(|v| v.to_bits()).collect();
                (bits, o.0, te, tr, mode == AutoresetMode::SameStep, fx, fo)
            };
            for t in 0..40 {
                if mode == AutoresetMode::Disabled {
                    let done: Vec<bool> = a.status().iter().map(|&s| s == Status::Done).collect();
                    a.reset(Some(&done), None, &mut xa).unwrap();
                    b.reset(Some(&done), None, &mut xb).unwrap();
                    assert_eq!(xa, xb);
                }
                let ra = run(&mut |u, o| a.step(u, o).unwrap(), t);
                let rb = run(&mut |u, o| b.step(u, o).unwrap(), t);
                assert_eq!(ra, rb, "{mode:?} t={t}");
            }
            assert_eq!(a.save().unwrap().x, b.save().unwrap().x);
            assert_eq!(a.save().unwrap().rng, b.save().unwrap().rng);
            assert_eq!(a.save().unwrap().status, b.save().unwrap().status);
        }
    }
}
