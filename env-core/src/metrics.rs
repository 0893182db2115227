//! Per-episode metrics (docs/design.md#metrics), accumulated step by step without allocation, so
//! every policy is scored by the same code.
//!
//! Over K control steps of period dt, with e the true tracking error (wrapped) and τ = τ_sat the
//! saturated torque command the actuator receives (not the torque the lagged, gain-scaled current
//! loop delivers: a controller is scored on its demand, whatever actuator the episode drew; see
//! docs/physics.md, "Which torque each quantity uses"):
//!
//! | metric | definition |
//! |---|---|
//! | `rmse_deg` | √(mean over steps and axes of e²), degrees |
//! | `max_err_deg` | max over steps and axes of abs(e), degrees |
//! | `iae` | Σₖ Σᵢ abs(eₖᵢ)·dt, rad·s |
//! | `chattering` | (1/(K·dt))·Σₖ₌₁ Σᵢ abs(τₖᵢ − τₖ₋₁ᵢ)/τ_maxᵢ, 1/s |
//! | `hf_power` | Σ y² / Σ (τ − τ̄)², y = τ through a 2nd-order Butterworth high-pass at `hf_cutoff_hz`; capped at 1, 0 for a constant τ |
//! | `energy_j` | Σₖ Σᵢ (R_m·τₖᵢ² + max(0, τₖᵢ·q̇ₖᵢ))·dt, J, R_m = `copper_loss_w_per_nm2` |
//! | `saturation` | share of steps with any axis at its torque limit |
//! | `failed` | the episode terminated early |
//!
//! `hf_power` approximates the spectral share of the torque power above the cut-off with a
//! streaming filter (no stored signal): the filter starts in steady state at the first sample.

use serde::{Deserialize, Serialize};

use crate::error::{check_positive, check_range, ConfigError};
use crate::Vec3;

/// Constants of the metrics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsConfig {
    /// Cut-off frequency of the high-pass filter of `hf_power`, Hz.
    pub hf_cutoff_hz: f64,
    /// Copper-loss coefficient R_m = R/k_t², W/(N·m)².
    pub copper_loss_w_per_nm2: f64,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self { hf_cutoff_hz: 50.0, copper_loss_w_per_nm2: 4.0 }
    }
}

impl MetricsConfig {
    /// Checks the constants; the cut-off must lie below the Nyquist frequency 1/(2·dt).
    pub fn validate(&self, dt_s: f64) -> Result<(), ConfigError> {
        let nyquist = 0.5 / dt_s;
        if !(self.hf_cutoff_hz.is_finite() && self.hf_cutoff_hz > 0.0 && self.hf_cutoff_hz < nyquist) {
            return Err(ConfigError::new(
                "hf_cutoff_hz",
                self.hf_cutoff_hz,
                format!("in (0, {nyquist}) Hz (below Nyquist)"),
            ));
        }
        check_range("copper_loss_w_per_nm2", self.copper_loss_w_per_nm2, 0.0, 1e6, "W/(N·m)²")?;
        check_positive("dt_s", dt_s, 1.0, "s")
    }
}

/// Metrics of one finished (or running) episode.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Root-mean-square tracking error, degrees.
    pub rmse_deg: f64,
    /// Largest absolute tracking error, degrees.
    pub max_err_deg: f64,
    /// Integral of the absolute error, rad·s.
    pub iae: f64,
    /// Normalized total variation of the torque per second, 1/s.
    pub chattering: f64,
    /// Share of the torque power above the cut-off.
    pub hf_power: f64,
    /// Copper loss plus positive mechanical work, J.
    pub energy_j: f64,
    /// Share of steps with an axis at its torque limit.
    pub saturation: f64,
    /// The episode terminated early.
    pub failed: bool,
    /// Number of control steps.
    pub steps: u32,
}

impl EpisodeMetrics {
    /// Names of the numeric fields, in the order of [`EpisodeMetrics::to_array`].
    pub const NAMES: [&'static str; 9] = [
        "rmse_deg",
        "max_err_deg",
        "iae",
        "chattering",
        "hf_power",
        "energy_j",
        "saturation",
        "failed",
        "steps",
    ];

    /// All fields as f64, in the order of [`EpisodeMetrics::NAMES`].
    pub fn to_array(&self) -> [f64; 9] {
        [
            self.rmse_deg,
            self.max_err_deg,
            self.iae,
            self.chattering,
            self.hf_power,
            self.energy_j,
            self.saturation,
            f64::from(u8::from(self.failed)),
            f64::from(self.steps),
        ]
    }
}

/// Biquad coefficients of a 2nd-order Butterworth high-pass (bilinear transform).
#[derive(Clone, Copy, Debug, PartialEq)]
struct HighPass {
    b0: f64,
    a1: f64,
    a2: f64,
}

impl HighPass {
    fn butterworth(cutoff_hz: f64, dt_s: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff_hz * dt_s).tan();
        let norm = 1.0 / (1.0 + std::f64::consts::SQRT_2 * k + k * k);
        Self {
            b0: norm,
            a1: 2.0 * (k * k - 1.0) * norm,
            a2: (1.0 - std::f64::consts::SQRT_2 * k + k * k) * norm,
        }
    }
}

/// The constants [`MetricsAccumulator`] works with: the high-pass filter of `hf_power` (from the
/// cut-off and the control period), the copper-loss coefficient and the control period. Made once
/// per configuration ([`MetricsConstants::new`]) and shared by its environments, so that an
/// accumulator is only its sums and filter memory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetricsConstants {
    filter: HighPass,
    copper_loss_w_per_nm2: f64,
    dt_s: f64,
}

impl MetricsConstants {
    /// The constants of `config` at control period `dt_s` (s).
    pub fn new(config: &MetricsConfig, dt_s: f64) -> Self {
        MetricsConstants {
            filter: HighPass::butterworth(config.hf_cutoff_hz, dt_s),
            copper_loss_w_per_nm2: config.copper_loss_w_per_nm2,
            dt_s,
        }
    }
}

/// Streaming accumulator of [`EpisodeMetrics`]: sums and filter memory only, the constants are
/// the caller's ([`MetricsConstants`], the same for every [`push`](Self::push) and
/// [`finish`](Self::finish) of an episode).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct MetricsAccumulator {
    steps: u32,
    sum_sq_err: f64,
    max_abs_err: f64,
    sum_abs_err: f64,
    total_variation: f64,
    saturated_steps: u32,
    energy_j: f64,
    sum_tau: Vec3,
    sum_sq_tau: Vec3,
    sum_sq_high: f64,
    // Filter memory per axis: x[k−1], x[k−2], y[k−1], y[k−2]; x[k−1] is also the previous
    // torque of the total variation and the environment's applied torque (`last_torque`).
    x1: Vec3,
    x2: Vec3,
    y1: Vec3,
    y2: Vec3,
    failed: bool,
}

impl MetricsAccumulator {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Clears the accumulator for a new episode.
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// Adds one control step: true error `e` (rad), applied torque `tau` (N·m), true rate `qd`
    /// (rad/s), torque limits `tau_max` (N·m).
    #[inline(always)]
    pub fn push(&mut self, c: &MetricsConstants, e: &Vec3, tau: &Vec3, qd: &Vec3, tau_max: &[f64; 3]) {
        let dt_s = c.dt_s;
        if self.steps == 0 {
            self.x1 = *tau;
            self.x2 = *tau;
        }
        let copper_loss = c.copper_loss_w_per_nm2;
        let mut saturated = false;
        for i in 0..3 {
            let err = e[i].abs();
            self.sum_sq_err += err * err;
            self.sum_abs_err += err;
            self.max_abs_err = self.max_abs_err.max(err);
            if self.steps > 0 {
                self.total_variation += (tau[i] - self.x1[i]).abs() / tau_max[i];
            }
            saturated |= tau[i].abs() >= tau_max[i] * (1.0 - 1e-9);
            self.energy_j += (copper_loss * tau[i] * tau[i] + (tau[i] * qd[i]).max(0.0)) * dt_s;
            self.sum_tau[i] += tau[i];
            self.sum_sq_tau[i] += tau[i] * tau[i];
            let f = &c.filter;
            let y = f.b0 * (tau[i] - 2.0 * self.x1[i] + self.x2[i]) - f.a1 * self.y1[i] - f.a2 * self.y2[i];
            self.sum_sq_high += y * y;
            self.x2[i] = self.x1[i];
            self.x1[i] = tau[i];
            self.y2[i] = self.y1[i];
            self.y1[i] = y;
        }
        self.saturated_steps += u32::from(saturated);
        self.steps += 1;
    }

    /// Records `tau` (N·m) as the last applied torque without counting a step: the step that ends
    /// an episode with a non-finite state (no later step of the episode reads the filter memory
    /// it overwrites).
    pub fn hold_torque(&mut self, tau: &Vec3) {
        self.x1 = *tau;
    }

    /// The torque of the last step pushed or held, N·m; zero before the first.
    pub fn last_torque(&self) -> Vec3 {
        self.x1
    }

    /// Marks the episode as failed (terminated early).
    pub fn mark_failed(&mut self) {
        self.failed = true;
    }

    /// Number of steps pushed so far.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The metrics of the steps pushed so far with the constants `c`.
    pub fn finish(&self, c: &MetricsConstants) -> EpisodeMetrics {
        let dt_s = c.dt_s;
        let k = f64::from(self.steps.max(1));
        let variance: f64 = (0..3).map(|i| self.sum_sq_tau[i] - self.sum_tau[i] * self.sum_tau[i] / k).sum();
        let deg = 180.0 / std::f64::consts::PI;
        EpisodeMetrics {
            rmse_deg: (self.sum_sq_err / (3.0 * k)).sqrt() * deg,
            max_err_deg: self.max_abs_err * deg,
            iae: self.sum_abs_err * dt_s,
            chattering: self.total_variation / (k * dt_s),
            hf_power: if variance > 1e-18 { (self.sum_sq_high / variance).min(1.0) } else { 0.0 },
            energy_j: self.energy_j,
            saturation: f64::from(self.saturated_steps) / k,
            failed: self.failed,
            steps: self.steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(signal: impl Fn(f64) -> f64, n: usize) -> EpisodeMetrics {
        let dt = 1e-3;
        let c = MetricsConstants::new(&MetricsConfig::default(), dt);
        let mut acc = MetricsAccumulator::new();
        for k in 0..n {
            let t = k as f64 * dt;
            acc.push(&c, &Vec3::new(0.01, -0.01, 0.0), &Vec3::repeat(signal(t)), &Vec3::zeros(), &[1.5; 3]);
        }
        acc.finish(&c)
    }

    #[test]
    fn error_metrics_by_hand() {
        let m = run(|_| 0.0, 1000);
        let deg = 180.0 / std::f64::consts::PI;
        assert!((m.rmse_deg - (2.0f64 / 3.0).sqrt() * 0.01 * deg).abs() < 1e-12);
        assert!((m.max_err_deg - 0.01 * deg).abs() < 1e-12);
        assert!((m.iae - 0.02).abs() < 1e-12);
        assert_eq!((m.chattering, m.energy_j, m.saturation, m.hf_power), (0.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn sign_switching_chatters_and_is_high_frequency() {
        let bang = run(|t| if ((t * 1000.0).round() as i64) % 2 == 0 { 1.5 } else { -1.5 }, 5000);
        assert!((bang.chattering - 3.0 * 2.0 * 1000.0 * 4999.0 / 5000.0).abs() < 1e-6);
        assert!(bang.hf_power > 0.99, "{}", bang.hf_power);
        assert_eq!(bang.saturation, 1.0);
        let smooth = run(|t| (2.0 * std::f64::consts::PI * 1.0 * t).sin(), 5000);
        assert!(smooth.hf_power < 1e-3, "{}", smooth.hf_power);
        assert!((smooth.energy_j - 3.0 * 4.0 * 0.5 * 5.0).abs() < 0.05);
    }
}
