//! The project's generator laid out for SIMD: the Xoshiro256++ states of a block of systems
//! as four arrays of words, so that one loop over the block advances every system's stream
//! at once. It produces exactly the numbers of `crate::rng` (tested below): only the
//! memory layout differs.

use crate::rng::{self, Generator};

/// Systems per block: the block's weights and generators stay in L1 while it runs.
pub(crate) const BLOCK: usize = 64;

/// The kernels run a block's systems in groups of this many (eight f64 lanes of an AVX-512
/// register): a partial block is padded with frozen systems to a multiple of LANES so that
/// no system takes a scalar remainder loop.
pub(crate) const LANES: usize = 8;

/// One value per system of a block, aligned to a cache line: a vector of LANES values then
/// never straddles two lines (which made every vector load and store of a misaligned stack
/// array a split access).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct Col<T: Copy>(pub [T; BLOCK]);

impl<T: Copy> Col<T> {
    pub const fn splat(v: T) -> Self {
        Self([v; BLOCK])
    }
}

impl<T: Copy> std::ops::Deref for Col<T> {
    type Target = [T; BLOCK];
    #[inline(always)]
    fn deref(&self) -> &[T; BLOCK] {
        &self.0
    }
}

impl<T: Copy> std::ops::DerefMut for Col<T> {
    #[inline(always)]
    fn deref_mut(&mut self) -> &mut [T; BLOCK] {
        &mut self.0
    }
}

/// A system's frozen flag as the kernels keep it: all ones or zero (a vector comparison's
/// own mask, stored in one instruction), tested with `!= 0`.
#[inline(always)]
pub(crate) fn frozen_mask(frozen: bool) -> u64 {
    (frozen as u64).wrapping_neg()
}

/// The states of one stream of up to BLOCK systems, word k of system j in `s[k][j]`.
#[derive(Clone, Copy)]
pub(crate) struct Words {
    pub s: [Col<u64>; 4],
}

impl Words {
    /// Stream `k` of each system of `streams` (any number `S` of streams per system).
    pub fn load<const S: usize>(streams: &[[Generator; S]], k: usize) -> Self {
        let mut s = [Col::splat(0u64); 4];
        for (j, g) in streams.iter().enumerate() {
            let st = rng::state(&g[k]);
            for (w, words) in s.iter_mut().enumerate() {
                let mut b = [0u8; 8];
                b.copy_from_slice(&st[8 * w..8 * w + 8]);
                words[j] = u64::from_le_bytes(b);
            }
        }
        Self { s }
    }

    /// Fills systems len..lanes with copies of system len - 1 (padding, never stored).
    pub fn pad(&mut self, len: usize, lanes: usize) {
        for words in self.s.iter_mut() {
            let last = words[len - 1];
            words[len..lanes].fill(last);
        }
    }

    /// The state of system `j`, to advance in registers.
    #[inline(always)]
    pub fn get(&self, j: usize) -> [u64; 4] {
        [self.s[0][j], self.s[1][j], self.s[2][j], self.s[3][j]]
    }

    /// Stores the advanced state `st` of system `j`, unless it is frozen.
    #[inline(always)]
    pub fn set_unless(&mut self, j: usize, frozen: bool, st: [u64; 4]) {
        for (k, v) in st.into_iter().enumerate() {
            self.s[k][j] = if frozen { self.s[k][j] } else { v };
        }
    }

    pub fn store<const S: usize>(&self, streams: &mut [[Generator; S]], k: usize) {
        for (j, g) in streams.iter_mut().enumerate() {
            let mut st = [0u8; 32];
            for w in 0..4 {
                st[8 * w..8 * w + 8].copy_from_slice(&self.s[w][j].to_le_bytes());
            }
            g[k] = rng::from_state(st);
        }
    }
}

/// One Xoshiro256++ step on a state held in registers.
#[inline(always)]
pub(crate) fn next(s: &mut [u64; 4]) -> u64 {
    let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
    let t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = s[3].rotate_left(45);
    result
}

/// `rng::unit` of one output: the top 53 bits scaled to [0, 1). The value is below 2^53,
/// so the conversion through i64 is exact (and vectorizes where u64 -> f64 would not).
#[inline(always)]
pub(crate) fn unit(r: u64) -> f64 {
    ((r >> 11) as i64) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Which instruction set the kernels were compiled for at run time.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum Level {
    Baseline,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

/// The best level this CPU supports. Every level gives the same bits: the kernels use only
/// correctly rounded IEEE operations, Rust never contracts a * b + c on its own, and the
/// fused multiply-adds the code asks for (`mul_add`) are exact-then-rounded everywhere: one
/// instruction at these levels, and at the baseline a call to the C library's `fma`, which
/// uses the instruction where the CPU has it and a (slow, still correctly rounded) software
/// fallback on x86-64 CPUs older than FMA (before 2013). So only speed differs.
pub(crate) fn level() -> Level {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static LEVEL: OnceLock<Level> = OnceLock::new();
        *LEVEL.get_or_init(|| {
            let fma = std::arch::is_x86_feature_detected!("fma");
            if fma
                && std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("avx512vl")
            {
                Level::Avx512
            } else if fma && std::arch::is_x86_feature_detected!("avx2") {
                Level::Avx2
            } else {
                Level::Baseline
            }
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    Level::Baseline
}

/// Defines `$name::<consts>(level, args)` that runs the `#[inline(always)]` function `$body`
/// (generic over the same const parameters) compiled for the given instruction-set level.
macro_rules! multiversion {
    ($name:ident, $body:ident, [$(const $g:ident: $gt:ty),* $(,)?], ($($arg:ident: $ty:ty),* $(,)?)) => {
        #[allow(clippy::too_many_arguments)]
        pub(crate) fn $name<$(const $g: $gt),*>(
            level: $crate::rng::lanes::Level,
            $($arg: $ty),*
        ) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn avx2<$(const $g: $gt),*>($($arg: $ty),*) {
                    $body::<$($g),*>($($arg),*)
                }
                #[target_feature(enable = "avx2,fma,avx512f,avx512dq,avx512vl")]
                #[allow(clippy::too_many_arguments)]
                fn avx512<$(const $g: $gt),*>($($arg: $ty),*) {
                    $body::<$($g),*>($($arg),*)
                }
                use $crate::rng::lanes::Level;
                match level {
                    // SAFETY: `level()` returns these levels only when the CPU has them.
                    Level::Avx512 => return unsafe { avx512::<$($g),*>($($arg),*) },
                    Level::Avx2 => return unsafe { avx2::<$($g),*>($($arg),*) },
                    Level::Baseline => {}
                }
            }
            let _ = level;
            $body::<$($g),*>($($arg),*)
        }
    };
}
pub(crate) use multiversion;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_reproduce_the_projects_generator() {
        let mut streams = crate::learners::system_streams(5, 10).unwrap();
        let mut words = Words::load(&streams, 2);
        for _ in 0..100 {
            for (j, sys) in streams.iter_mut().enumerate() {
                let mut s = [words.s[0][j], words.s[1][j], words.s[2][j], words.s[3][j]];
                let r = next(&mut s);
                for (k, &v) in s.iter().enumerate() {
                    words.s[k][j] = v;
                }
                let g = &mut sys[2];
                let mut copy = g.clone();
                assert_eq!(unit(r), rng::unit(&mut copy));
                assert_eq!(rng::symmetric_pair(r), rng::pair(g));
            }
        }
        let mut again = streams.clone();
        words.store(&mut again, 2);
        for (a, b) in again.iter().zip(&streams) {
            assert_eq!(rng::state(&a[2]), rng::state(&b[2]));
        }
    }
}
