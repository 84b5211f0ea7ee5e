//! The project's one random number generator, so that every stream is named and stable.
//!
//! Xoshiro256++ seeded through SplitMix64 (`seed_from_u64`): the algorithm is fixed by its
//! name, unlike `StdRng`, and its 32-byte state round-trips through [`state`] and
//! [`from_state`] for pickling.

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
    fn the_stream_is_pinned() {
        // The first output of Xoshiro256++ after SplitMix64 seeding with 0; if this changes,
        // every published seed changes meaning.
        let mut rng = generator(0);
        assert_eq!(rng.next_u64(), 5_987_356_902_031_041_503);
    }
}
