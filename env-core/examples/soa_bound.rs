//! The structure-of-arrays bound ([`env_core::soa_bound`]) beside the batch kernel, interleaved, on
//! one thread: `cargo run --release -p env-core --example soa_bound [--n N] [--scenario NAME]`
//! (defaults 1024 and `uncertain`). Each figure is the median of 7 interleaved repeats of the
//! kernel bench's workload (400 warm-up steps, then 200 000 / N timed ones).
use std::sync::Arc;

use env_core::batch::AutoresetMode;
use env_core::bench::kernel_throughput;
use env_core::config::EnvConfig;
use env_core::soa_bound::soa_step_ns;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let n: usize = value("--n").map_or(1024, |v| v.parse().expect("--n N"));
    let scenario = value("--scenario").unwrap_or_else(|| "uncertain".into());
    let config = Arc::new(EnvConfig::preset(&scenario).expect("a preset"));
    let steps = (200_000 / n).clamp(20, 20_000);
    let (mut kernel, mut bound) = (Vec::new(), Vec::new());
    for _ in 0..7 {
        let rate = kernel_throughput(Arc::clone(&config), n, steps, 1, 7, AutoresetMode::NextStep, 400, 1.0)
            .expect("valid arguments");
        kernel.push(1e9 / rate);
        bound.push(soa_step_ns(Arc::clone(&config), n, steps, 400, 7).expect("valid arguments"));
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (k, b) = (median(&mut kernel), median(&mut bound));
    println!(
        "{scenario} N = {n}: kernel {k:.0} ns per env-step, lane math over columns {b:.0} ns ({:.2}x)",
        k / b
    );
}
