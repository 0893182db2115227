//! Prints the closed-loop metrics of the reference controller presets (mean over seeds).
//!
//! ```text
//! cargo run --release -p baselines --example metrics_table -- \
//!     [--scenarios nominal,disturbed] [--presets smc,aflsmc,...] [--seeds 8] [--set '{"phi": 0.1}']
//!     [--horizon STEPS]
//! ```
//!
//! Columns: rmse_deg and max_err_deg over the whole episode, rmse_1s (after the first second,
//! from a trace), chattering (1/s), hf_power, energy_j, saturation, failed episodes.

use std::sync::Arc;

use baselines::closed_loop::run_episode_trace;
use baselines::ControllerSpec;
use env_core::config::EnvConfig;

fn main() {
    let mut scenarios = vec!["nominal".to_string(), "disturbed".to_string()];
    let mut presets: Vec<String> = ControllerSpec::preset_names().iter().map(|s| s.to_string()).collect();
    let mut seeds = 8u64;
    let mut overrides: Option<String> = None;
    let mut horizon: Option<u32> = None;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let value = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--scenarios" => scenarios = value.split(',').map(str::to_string).collect(),
            "--presets" => presets = value.split(',').map(str::to_string).collect(),
            "--seeds" => seeds = value.parse().expect("--seeds N"),
            "--set" => overrides = Some(value),
            "--horizon" => horizon = Some(value.parse().expect("--horizon STEPS")),
            other => panic!("unknown argument {other}"),
        }
        i += 2;
    }
    println!(
        "| scenario | controller | rmse_deg | rmse_1s_deg | max_err_deg | chattering | hf_power | energy_j | saturation | failed |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for scenario in &scenarios {
        let mut config = EnvConfig::preset(scenario).expect("scenario preset");
        if let Some(h) = horizon {
            config.horizon_steps = h;
        }
        let config = Arc::new(config);
        for preset in &presets {
            let mut spec = ControllerSpec::preset(preset).expect("controller preset");
            if let Some(o) = &overrides {
                spec = spec.with_overrides(o).expect("valid overrides");
            }
            let n = seeds as f64;
            let mut sums = [0.0f64; 8];
            let mut failed = 0;
            for seed in 0..seeds {
                let (r, trace) = run_episode_trace(&config, &spec, seed).expect("valid spec");
                let m = r.metrics;
                for (s, v) in sums.iter_mut().zip([
                    m.rmse_deg,
                    trace.rmse_deg_after(1.0),
                    m.max_err_deg,
                    m.chattering,
                    m.hf_power,
                    m.energy_j,
                    m.saturation,
                    0.0,
                ]) {
                    *s += v;
                }
                failed += usize::from(m.failed);
            }
            println!(
                "| {scenario} | {preset} | {:.4} | {:.4} | {:.4} | {:.2} | {:.4} | {:.3} | {:.4} | {failed}/{seeds} |",
                sums[0] / n,
                sums[1] / n,
                sums[2] / n,
                sums[3] / n,
                sums[4] / n,
                sums[5] / n,
                sums[6] / n,
            );
        }
    }
}
