//! Env-steps per second of the batch kernel (`BatchEnv::step`, no Python), per scenario and
//! batch size, on 1 and 2 threads: `cargo run --release -p env-core --example kernel_speed
//! [--quick] [--n N] [--scenario NAME] [--one-thread]` (`--n`: that batch size only). Each figure is the median of 5 interleaved repeats
//! of about 0.2 s. (`--one-thread` skips the 2-thread runs: with `perf stat -e task-clock` it gives
//! the CPU time of a fixed amount of 1-thread work, which background load disturbs less than the
//! wall time.)
use std::sync::Arc;

use env_core::batch::AutoresetMode;
use env_core::bench::kernel_throughput;
use env_core::config::EnvConfig;

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let args: Vec<String> = std::env::args().collect();
    let only_n: Option<usize> =
        args.iter().position(|a| a == "--n").and_then(|i| args.get(i + 1)).map(|v| v.parse().expect("--n N"));
    let sizes: Vec<usize> = match only_n {
        Some(n) => vec![n],
        None if quick => vec![1024],
        None => vec![1, 16, 256, 1024, 4096, 16384],
    };
    let repeats = if quick { 3 } else { 5 };
    let one_thread = args.iter().any(|a| a == "--one-thread");
    let only = args.iter().position(|a| a == "--scenario").and_then(|i| args.get(i + 1)).cloned();
    let thread_counts: &[usize] = if one_thread { &[1] } else { &[1, 2] };
    println!("scenario   N      1 thread (env-steps/s)   2 threads   ns/env-step (1t)");
    for scenario in ["uncertain", "nominal", "stress"] {
        if only.as_deref().is_some_and(|o| o != scenario) {
            continue;
        }
        let config = Arc::new(EnvConfig::preset(scenario).expect("a preset"));
        for &n in &sizes {
            let steps = (200_000 / n).clamp(20, 20_000);
            let mut samples = [Vec::new(), Vec::new()];
            for _ in 0..repeats {
                for (t, &threads) in thread_counts.iter().enumerate() {
                    let rate = kernel_throughput(
                        Arc::clone(&config),
                        n,
                        steps,
                        threads,
                        7,
                        AutoresetMode::NextStep,
                        400,
                        1.0,
                    )
                    .expect("valid arguments");
                    samples[t].push(rate);
                }
            }
            let median = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let one = median(&mut samples[0]);
            let two = if one_thread { f64::NAN } else { median(&mut samples[1]) };
            println!("{scenario:<10} {n:<6} {one:>14.0}  {two:>20.0}   {:>8.0}", 1e9 / one);
        }
    }
}
