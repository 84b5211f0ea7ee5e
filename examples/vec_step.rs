//! The batch step's kernel alone, for instruction counts (`valgrind --tool=callgrind`) and
//! quick timings: `cargo run --release --example vec_step [num_envs] [steps] [mode]`.

use std::time::Instant;

use _core::envs::{AutoresetMode, EpisodeConfig, PaperVectorEnv, StepOutput};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map_or(4096, |s| s.parse().unwrap());
    let steps: usize = args.get(2).map_or(2000, |s| s.parse().unwrap());
    let mode = AutoresetMode::from_name(args.get(3).map_or("NextStep", String::as_str)).unwrap();
    let config = EpisodeConfig::paper(0.03, 0.9, 0.1, -1.0, 1.0, Some(10.0), None, None).unwrap();
    let mut env = PaperVectorEnv::new(config, n, mode, 0).unwrap();
    let (mut x, mut reward) = (vec![0.0; n], vec![0.0; n]);
    let (mut terminated, mut truncated) = (vec![false; n], vec![false; n]);
    let mut final_x = vec![0.0; n];
    let (mut obs, mut final_obs) = (vec![0.0f32; n], vec![0.0f32; n]);
    env.reset(None, None, &mut x).unwrap();
    // Actions as an agent sends them: float32, varying per env and step.
    let actions: Vec<Vec<f32>> = (0..16)
        .map(|t| {
            (0..n)
                .map(|i| ((i * 7 + t * 13) % 23) as f32 / 11.0 - 1.0)
                .collect()
        })
        .collect();
    let start = Instant::now();
    let mut check = 0.0;
    for t in 0..steps {
        env.step(
            &actions[t % actions.len()],
            StepOutput {
                obs: &mut obs,
                x: &mut x,
                reward: &mut reward,
                terminated: &mut terminated,
                truncated: &mut truncated,
                final_x: Some(&mut final_x),
                final_obs: Some(&mut final_obs),
            },
        )
        .unwrap();
        check += reward[t % n];
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{n} envs x {steps} steps ({}): {:.2} ns per env-step (checksum {check})",
        mode.name(),
        secs * 1e9 / (n * steps) as f64
    );
}
