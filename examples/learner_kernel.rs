//! Runs one learner kernel on the benchmark's configuration (dt = 0.03, gamma = 0.9, rates
//! 0.3, explore_prob 0.5) and prints ns per system-update (best of 5). Meant for profiling
//! the kernels in isolation, e.g. with `valgrind --tool=callgrind` for instruction counts
//! (valgrind hides AVX-512, so that measures the AVX2 build) or `perf record`.
//!
//! cargo run --release --example learner_kernel -- [au|q][-linear] [n_systems] [steps] [chunk]
//!
//! `au-linear` and `q-linear` run the linear reading of the greedy action, `au` and `q` the
//! box reading.
//!
//! `chunk` (default: all steps at once) splits the steps into `learn` calls of that many,
//! as the Python binding does (2^22 system-updates per call).

use std::time::Instant;

use _core::learners::{
    AdvantageConfig, AdvantageUpdating, PaperLearner, QLearning, QLearningConfig, Reading,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("au", String::as_str).to_owned();
    let n: usize = args
        .get(2)
        .map_or(100_000, |s| s.parse().expect("n_systems"));
    let steps: u64 = args.get(3).map_or(100, |s| s.parse().expect("steps"));
    let chunk: u64 = args.get(4).map_or(steps, |s| s.parse().expect("chunk"));
    let (dt, gamma, rate, p) = (0.03, 0.9, 0.3, 0.5);
    let (learner, maximizer) = match which.strip_suffix("-linear") {
        Some(l) => (l, Reading::Linear),
        None => (which.as_str(), Reading::Box),
    };
    let mut run: Box<dyn FnMut(u64)> = match learner {
        "au" => {
            let mut l = AdvantageUpdating::new(AdvantageConfig {
                n_systems: n,
                dt,
                gamma,
                alpha: rate,
                beta: rate,
                omega: rate,
                reward_noise_std: 0.0,
                explore_prob: p,
                normalizations_per_step: 1,
                seed: 0,
                maximizer,
                divergence_bound: None,
            })
            .expect("config");
            Box::new(move |s| {
                for lo in (0..s).step_by(chunk as usize) {
                    l.learn(chunk.min(s - lo), None);
                }
                std::hint::black_box(l.w3());
            })
        }
        "q" => {
            let mut l = QLearning::new(QLearningConfig {
                n_systems: n,
                dt,
                gamma,
                alpha: rate,
                reward_noise_std: 0.0,
                explore_prob: p,
                seed: 0,
                maximizer,
                divergence_bound: None,
            })
            .expect("config");
            Box::new(move |s| {
                for lo in (0..s).step_by(chunk as usize) {
                    l.learn(chunk.min(s - lo), None);
                }
                std::hint::black_box(l.w3());
            })
        }
        other => panic!("unknown learner {other}: use au, q, au-linear or q-linear"),
    };
    let (mut best, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..5 {
        let (t, c) = (Instant::now(), cpu_ns());
        run(steps);
        best = best.min(t.elapsed().as_secs_f64() * 1e9);
        best_cpu = best_cpu.min(cpu_ns() - c);
    }
    let updates = n as f64 * steps as f64;
    println!(
        "{which} n={n} steps={steps}: {:.3} ns per system-update ({:.3} ns of CPU time)",
        best / updates,
        best_cpu / updates,
    );
}

/// This thread's time on a CPU so far, in ns (Linux; NaN elsewhere): unlike wall time, it
/// does not count the time other jobs on a shared machine hold the CPU.
fn cpu_ns() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}
