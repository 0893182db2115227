//! Closed-loop throughput of the reference controllers, the closed-loop section of
//! `spherical-gym bench` alone: `baselines::closed_loop::evaluate` of 16 episodes (seeds 0..16)
//! of 5 s at 1 kHz on `uncertain`, per controller and thread count, the cases interleaved, and the
//! median episodes/s over the repeats (what `spherical_gym.bench.bench_evaluation` measures
//! through the binding).
//!
//! ```text
//! cargo run -p baselines --release --example closed_loop_speed -- [REPEATS] [CONTROLLER ...]
//! ```
//!
//! REPEATS defaults to 5, the controllers to `smc aflsmc pid ctc`; threads are 1 and 2.
//!
//! For `perf record` / `perf stat` (CPU time instead of wall time on a loaded machine):
//!
//! ```text
//! cargo run -p baselines --release --example closed_loop_speed -- run CONTROLLER THREADS CALLS
//! ```
//!
//! runs CALLS `evaluate` calls of CONTROLLER on THREADS threads and prints nothing else.

use std::sync::Arc;
use std::time::Instant;

use baselines::closed_loop::evaluate;
use baselines::ControllerSpec;
use env_core::config::EnvConfig;

/// The scenario the bench measures on.
const SCENARIO: &str = "uncertain";
/// Episodes per `evaluate` call (the bench's `eval_episodes`).
const EPISODES: u64 = 16;
/// Thread counts measured.
const THREADS: [usize; 2] = [1, 2];

fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

fn main() {
    let mut args = std::env::args().skip(1).peekable();
    if args.peek().map(String::as_str) == Some("run") {
        let rest: Vec<String> = args.skip(1).collect();
        let [name, threads, calls] = rest.as_slice() else {
            panic!("usage: run CONTROLLER THREADS CALLS");
        };
        let config = Arc::new(EnvConfig::preset(SCENARIO).expect("a scenario preset"));
        let spec = ControllerSpec::preset(name).expect("a controller preset");
        let threads: usize = threads.parse().expect("THREADS: an integer");
        let seeds: Vec<u64> = (0..EPISODES).collect();
        for _ in 0..calls.parse::<usize>().expect("CALLS: an integer") {
            std::hint::black_box(evaluate(&config, &spec, &seeds, threads).expect("a valid spec"));
        }
        return;
    }
    let repeats: usize = args.next().map_or(5, |r| r.parse().expect("REPEATS: a positive integer"));
    assert!(repeats > 0, "REPEATS: a positive integer");
    let mut names: Vec<String> = args.collect();
    if names.is_empty() {
        names = ["smc", "aflsmc", "pid", "ctc"].map(String::from).to_vec();
    }
    let config = Arc::new(EnvConfig::preset(SCENARIO).expect("a scenario preset"));
    let specs: Vec<ControllerSpec> =
        names.iter().map(|n| ControllerSpec::preset(n).expect("a controller preset")).collect();
    let seeds: Vec<u64> = (0..EPISODES).collect();
    // Warm-up (page faults, the CPU's clock), as the bench does.
    evaluate(&config, &specs[0], &seeds[..1], 1).expect("a valid spec");
    let mut samples = vec![vec![Vec::with_capacity(repeats); THREADS.len()]; specs.len()];
    for _ in 0..repeats {
        for (c, spec) in specs.iter().enumerate() {
            for (t, &threads) in THREADS.iter().enumerate() {
                let start = Instant::now();
                let results = evaluate(&config, spec, &seeds, threads).expect("a valid spec");
                let elapsed = start.elapsed().as_secs_f64();
                std::hint::black_box(results);
                samples[c][t].push(seeds.len() as f64 / elapsed);
            }
        }
    }
    println!("{SCENARIO}, {EPISODES} episodes of {} s per call, median of {repeats}", config.horizon_s());
    println!(
        "{:<10} {:>10} {:>10} {:>6}   samples (1t | 2t)",
        "controller", "1 thread", "2 threads", "2t/1t"
    );
    for (c, name) in names.iter().enumerate() {
        let raw: Vec<String> = samples[c]
            .iter()
            .map(|s| s.iter().map(|x| format!("{x:.0}")).collect::<Vec<_>>().join(" "))
            .collect();
        let m: Vec<f64> = samples[c].iter_mut().map(|s| median(s)).collect();
        println!("{name:<10} {:>10.1} {:>10.1} {:>6.2}   {}", m[0], m[1], m[1] / m[0], raw.join(" | "));
    }
}
