//! The project's one random number generator, so that every stream is named and stable.
//!
//! Xoshiro256++ seeded through SplitMix64 (`seed_from_u64`): the algorithm is fixed by its
//! name, unlike `StdRng`, and its 32-byte state round-trips through [`state`] and
//! [`from_state`] for pickling.

pub(crate) mod lanes;
pub mod ziggurat;

use rand::{Rng, SeedableRng};
pub use rand_xoshiro::Xoshiro256PlusPlus as Generator;

/// The generator for `seed`.
pub fn generator(seed: u64) -> Generator {
    Generator::seed_from_u64(seed)
}

/// The generator's full state, for saving.
pub fn state(rng: &Generator) -> [u8; 32] {
    rng.state()
}

/// A generator restored from [`state`].
pub fn from_state(state: [u8; 32]) -> Generator {
    Generator::from_seed(state)
}

/// The next raw 64-bit output.
#[inline]
pub fn next(rng: &mut Generator) -> u64 {
    rng.next_u64()
}

/// A uniform draw in [0, 1) from the top 53 bits of one output.
///
/// Written out rather than taken from a distribution type, so that the mapping from the
/// generator's outputs to the numbers our users see cannot change with a dependency.
#[inline]
pub fn unit(rng: &mut Generator) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform draw in [low, high) (exactly `low` when the two are equal).
#[inline]
pub fn uniform(rng: &mut Generator, low: f64, high: f64) -> f64 {
    low + (high - low) * unit(rng)
}

/// Two uniform draws in [-1, 1) from one output: -1 + k 2^-31 for k its high and its low
/// 32 bits. The learners' protocol draws its states and actions this way: two numbers per
/// output halve the generator's work, which is most of the kernels' arithmetic, and 2^32
/// levels (finer than a float32 uniform's 2^24) are far below anything the protocol can
/// resolve. Each half becomes the top of the mantissa of a number in [2, 4), from which 3
/// is subtracted exactly: no integer conversion, which runs on a single port.
#[inline(always)]
pub fn symmetric_pair(r: u64) -> (f64, f64) {
    const MANTISSA_TOP: u64 = 0x000f_ffff_fff0_0000; // mantissa bits 51..20
    let hi = f64::from_bits(((r >> 12) & MANTISSA_TOP) | 0x4000_0000_0000_0000) - 3.0;
    let lo = f64::from_bits(((r << 20) & MANTISSA_TOP) | 0x4000_0000_0000_0000) - 3.0;
    (hi, lo)
}

/// [`symmetric_pair`] of the next output.
#[inline]
pub fn pair(rng: &mut Generator) -> (f64, f64) {
    symmetric_pair(rng.next_u64())
}

/// A standard normal draw (ziggurat, from rand_distr).
// Always inlined, and through `Distribution::sample` (what `Rng::sample` calls) rather than
// `Rng::sample`, which the compiler left as a call per sub-environment in the batch step.
// Same draws either way.
#[inline(always)]
pub fn normal(rng: &mut Generator) -> f64 {
    use rand_distr::Distribution;
    rand_distr::StandardNormal.sample(rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trips() {
        let mut a = generator(7);
        unit(&mut a);
        let mut b = from_state(state(&a));
        for _ in 0..10 {
            assert_eq!(unit(&mut a), unit(&mut b));
            assert_eq!(normal(&mut a), normal(&mut b));
        }
    }

    #[test]
    fn uniform_and_normal_have_the_right_moments() {
        let mut rng = generator(1);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let u = uniform(&mut rng, -1.0, 1.0);
            assert!((-1.0..1.0).contains(&u));
            s += u;
            s2 += u * u;
        }
        assert!((s / n as f64).abs() < 0.01 && (s2 / n as f64 - 1.0 / 3.0).abs() < 0.01);
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let z = normal(&mut rng);
            s += z;
            s2 += z * z;
        }
        assert!((s / n as f64).abs() < 0.01 && (s2 / n as f64 - 1.0).abs() < 0.01);
    }

    #[test]
    fn pairs_are_the_halves_of_one_output() {
        let mut rng = generator(2);
        let n = 200_000;
        let (mut s, mut s2, mut cross) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let r = rng.next_u64();
            let (a, b) = symmetric_pair(r);
            assert_eq!(a, -1.0 + (r >> 32) as f64 / 2f64.powi(31));
            assert_eq!(b, -1.0 + (r & 0xffff_ffff) as f64 / 2f64.powi(31));
            assert!((-1.0..1.0).contains(&a) && (-1.0..1.0).contains(&b));
            s += a + b;
            s2 += a * a + b * b;
            cross += a * b;
        }
        let m = 2.0 * n as f64;
        assert!((s / m).abs() < 0.01 && (s2 / m - 1.0 / 3.0).abs() < 0.01);
        assert!((cross / n as f64).abs() < 0.01, "the halves are correlated");
        assert_eq!(symmetric_pair(0), (-1.0, -1.0));
        assert_eq!(
            symmetric_pair(u64::MAX),
            (1.0 - 2f64.powi(-31), 1.0 - 2f64.powi(-31))
        );
    }

    #[test]
    fn the_stream_is_pinned() {
        // The first output of Xoshiro256++ after SplitMix64 seeding with 0; if this changes,
        // every published seed changes meaning.
        let mut rng = generator(0);
        assert_eq!(rng.next_u64(), 5_987_356_902_031_041_503);
    }
}
