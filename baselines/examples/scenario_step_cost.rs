//! ns per closed-loop env-step (PID, one thread) per scenario preset, the figure of
//! docs/performance.md "Physics v2 cost":
//! `cargo run --release -p baselines --example scenario_step_cost [repeats]`.
//!
//! Prints one line per (repeat, scenario) so that two builds can be run interleaved and compared
//! by median; the controller's own cost (≈ 20 ns) is included in every figure alike.

use std::sync::Arc;
use std::time::Instant;

use baselines::closed_loop::evaluate;
use baselines::ControllerSpec;
use env_core::config::EnvConfig;

fn main() {
    let repeats: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(3);
    let seeds: Vec<u64> = (0..16).collect();
    let spec = ControllerSpec::preset("pid").unwrap();
    for repeat in 0..repeats {
        for scenario in ["nominal", "uncertain", "disturbed", "noisy", "stress"] {
            let config = Arc::new(EnvConfig::preset(scenario).unwrap());
            let start = Instant::now();
            let results = evaluate(&config, &spec, &seeds, 1).unwrap();
            let seconds = start.elapsed().as_secs_f64();
            let steps: f64 = results.iter().map(|r| f64::from(r.metrics.steps)).sum();
            println!("{repeat} {scenario} {:.1}", 1e9 * seconds / steps);
        }
    }
}
