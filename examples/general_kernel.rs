//! Runs the kernel of the learners of a linear quadratic system
//! (`linear_quadratic::Learners::learn`) on the benchmark's configuration (double
//! integrator, dt = 0.03, gamma = 0.9, explore_prob 0.5; advantage updating at rates 0.03,
//! Q-learning at 0.3) and prints ns per system-update (best of 5).
//! Absolute times depend on the machine's load: compare runs side by side.
//!
//! cargo run --release --example general_kernel -- [au|q] [n_systems] [steps] [chunk]
//!
//! `chunk` (default: all steps at once) splits the steps into `learn` calls of that many,
//! as the Python binding does.

use std::sync::Arc;
use std::time::Instant;

use _core::learners::Reading;
use _core::learners::linear_quadratic::{Algorithm, Config, Learners, Method};
use _core::systems::Preset;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let algorithm = match args.get(1).map_or("au", String::as_str) {
        "au" => Algorithm::AdvantageUpdating,
        "q" => Algorithm::QLearning,
        other => panic!("au or q, got {other}"),
    };
    let n: usize = args
        .get(2)
        .map_or(100_000, |s| s.parse().expect("n_systems"));
    let steps: u64 = args.get(3).map_or(100, |s| s.parse().expect("steps"));
    let chunk: u64 = args.get(4).map_or(steps, |s| s.parse().expect("chunk"));
    let rate = if algorithm == Algorithm::QLearning {
        0.3
    } else {
        0.03
    };
    let config = Config {
        algorithm,
        n_systems: n,
        system: Arc::new(Preset::DoubleIntegrator.build(0.03, 0.9).unwrap()),
        alpha: rate,
        beta: rate,
        omega: rate,
        reward_noise_std: 0.0,
        explore_prob: 0.5,
        normalizations_per_step: 1,
        seed: 0,
        maximizer: Reading::Linear,
        method: Method::Direct,
        k: 1.0,
    };
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let mut l = Learners::new(config.clone()).unwrap();
        let t = Instant::now();
        let mut done = 0;
        while done < steps {
            let k = chunk.min(steps - done);
            l.learn(k, None).unwrap();
            done += k;
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!(
        "{:.2} ns per system-update ({n} systems, {steps} steps in calls of {chunk})",
        best * 1e9 / (n as f64 * steps as f64)
    );
}
