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
use crate::lanes::{Real, V3};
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

/// The running sums and filter memory of [`MetricsAccumulator`] in every lane of a group: lane j
/// is the accumulator of the group's j-th environment. [`MetricsAccumulator`] is this with one
/// lane (`f64`), so a lane group's metrics are its environments' own, bit for bit.
///
/// The count of saturated steps is a lane too (a whole number, exact in a double far beyond any
/// horizon); the step count stays with the caller, which marks the lanes at their episode's first
/// step by a mask, so a group's push is branch-free.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetricsLanes<L: Real> {
    sum_sq_err: L,
    max_abs_err: L,
    sum_abs_err: L,
    total_variation: L,
    saturated_steps: L,
    energy_j: L,
    sum_tau: V3<L>,
    sum_sq_tau: V3<L>,
    sum_sq_high: L,
    // Filter memory per axis: x[k−1], x[k−2], y[k−1], y[k−2]; x[k−1] is also the previous
    // torque of the total variation and the environment's applied torque (`last_torque`).
    x1: V3<L>,
    x2: V3<L>,
    y1: V3<L>,
    y2: V3<L>,
}

impl<L: Real> MetricsLanes<L> {
    /// Empty sums in every lane.
    pub fn new() -> Self {
        let zero = L::splat(0.0);
        let axes = [zero; 3];
        MetricsLanes {
            sum_sq_err: zero,
            max_abs_err: zero,
            sum_abs_err: zero,
            total_variation: zero,
            saturated_steps: zero,
            energy_j: zero,
            sum_tau: axes,
            sum_sq_tau: axes,
            sum_sq_high: zero,
            x1: axes,
            x2: axes,
            y1: axes,
            y2: axes,
        }
    }

    /// Adds one control step in every lane: true error `e` (rad), applied torque `tau` (N·m),
    /// true rate `qd` (rad/s), torque limits `tau_max` (N·m, shared by the lanes); `first` marks
    /// the lanes at their episode's first step (their filter starts in steady state at `tau`, and
    /// the total variation has no previous torque to compare with).
    ///
    /// Per lane and axis i, in this order (the sums over axes run x, y, z):
    ///
    /// ```text
    /// Σe² += eᵢ²,  Σ|e| += |eᵢ|,  max|e| = max(max|e|, |eᵢ|),  TV += |τᵢ − τ₋₁ᵢ|/τ_maxᵢ (not first)
    /// saturated |= |τᵢ| ≥ τ_maxᵢ·(1 − 10⁻⁹),  E += (R_m·τᵢ² + max(0, τᵢ·q̇ᵢ))·dt
    /// Στ += τᵢ,  Στ² += τᵢ²,  yᵢ = b₀·(τᵢ − 2x₁ + x₂) − a₁·y₁ − a₂·y₂,  Σy² += yᵢ²
    /// ```
    #[inline(always)]
    pub fn push(
        &mut self,
        c: &MetricsConstants,
        first: L::Mask,
        e: &V3<L>,
        tau: &V3<L>,
        qd: &V3<L>,
        tau_max: &[f64; 3],
    ) {
        let splat = L::splat;
        let (dt_s, copper_loss, f) = (splat(c.dt_s), splat(c.copper_loss_w_per_nm2), &c.filter);
        let mut saturated = splat(0.0).gt(splat(0.0));
        for i in 0..3 {
            // The filter starts in steady state at the first torque.
            self.x1[i] = L::select(first, tau[i], self.x1[i]);
            self.x2[i] = L::select(first, tau[i], self.x2[i]);
            let err = e[i].abs();
            self.sum_sq_err = self.sum_sq_err + err * err;
            self.sum_abs_err = self.sum_abs_err + err;
            self.max_abs_err = self.max_abs_err.max(err);
            let variation = self.total_variation + (tau[i] - self.x1[i]).abs() / splat(tau_max[i]);
            self.total_variation = L::select(first, self.total_variation, variation);
            saturated = L::or(saturated, tau[i].abs().ge(splat(tau_max[i] * (1.0 - 1e-9))));
            let power = copper_loss * tau[i] * tau[i] + (tau[i] * qd[i]).max(splat(0.0));
            self.energy_j = self.energy_j + power * dt_s;
            self.sum_tau[i] = self.sum_tau[i] + tau[i];
            self.sum_sq_tau[i] = self.sum_sq_tau[i] + tau[i] * tau[i];
            let y = splat(f.b0) * (tau[i] - splat(2.0) * self.x1[i] + self.x2[i])
                - splat(f.a1) * self.y1[i]
                - splat(f.a2) * self.y2[i];
            self.sum_sq_high = self.sum_sq_high + y * y;
            self.x2[i] = self.x1[i];
            self.x1[i] = tau[i];
            self.y2[i] = self.y1[i];
            self.y1[i] = y;
        }
        self.saturated_steps = self.saturated_steps + L::select(saturated, splat(1.0), splat(0.0));
    }

    /// `a`'s sums in the lanes of `mask`, `b`'s in the others.
    #[inline(always)]
    pub fn select(mask: L::Mask, a: &Self, b: &Self) -> Self {
        let one = |x: L, y: L| L::select(mask, x, y);
        let axes = |x: &V3<L>, y: &V3<L>| [one(x[0], y[0]), one(x[1], y[1]), one(x[2], y[2])];
        MetricsLanes {
            sum_sq_err: one(a.sum_sq_err, b.sum_sq_err),
            max_abs_err: one(a.max_abs_err, b.max_abs_err),
            sum_abs_err: one(a.sum_abs_err, b.sum_abs_err),
            total_variation: one(a.total_variation, b.total_variation),
            saturated_steps: one(a.saturated_steps, b.saturated_steps),
            energy_j: one(a.energy_j, b.energy_j),
            sum_tau: axes(&a.sum_tau, &b.sum_tau),
            sum_sq_tau: axes(&a.sum_sq_tau, &b.sum_sq_tau),
            sum_sq_high: one(a.sum_sq_high, b.sum_sq_high),
            x1: axes(&a.x1, &b.x1),
            x2: axes(&a.x2, &b.x2),
            y1: axes(&a.y1, &b.y1),
            y2: axes(&a.y2, &b.y2),
        }
    }

    /// Lane `j`'s sums (plain loops: LLVM leaves closures out of line, outside the `multiversion`
    /// clones).
    #[inline(always)]
    pub fn lane(&self, j: usize) -> MetricsLanes<f64> {
        let mut one = MetricsLanes::<f64> {
            sum_sq_err: self.sum_sq_err.lane(j),
            max_abs_err: self.max_abs_err.lane(j),
            sum_abs_err: self.sum_abs_err.lane(j),
            total_variation: self.total_variation.lane(j),
            saturated_steps: self.saturated_steps.lane(j),
            energy_j: self.energy_j.lane(j),
            sum_sq_high: self.sum_sq_high.lane(j),
            ..MetricsLanes::new()
        };
        for i in 0..3 {
            one.sum_tau[i] = self.sum_tau[i].lane(j);
            one.sum_sq_tau[i] = self.sum_sq_tau[i].lane(j);
            one.x1[i] = self.x1[i].lane(j);
            one.x2[i] = self.x2[i].lane(j);
            one.y1[i] = self.y1[i].lane(j);
            one.y2[i] = self.y2[i].lane(j);
        }
        one
    }

    /// Sets lane `j` to `one`'s sums.
    #[inline(always)]
    pub fn set_lane(&mut self, j: usize, one: &MetricsLanes<f64>) {
        self.sum_sq_err.set_lane(j, one.sum_sq_err);
        self.max_abs_err.set_lane(j, one.max_abs_err);
        self.sum_abs_err.set_lane(j, one.sum_abs_err);
        self.total_variation.set_lane(j, one.total_variation);
        self.saturated_steps.set_lane(j, one.saturated_steps);
        self.energy_j.set_lane(j, one.energy_j);
        self.sum_sq_high.set_lane(j, one.sum_sq_high);
        for i in 0..3 {
            self.sum_tau[i].set_lane(j, one.sum_tau[i]);
            self.sum_sq_tau[i].set_lane(j, one.sum_sq_tau[i]);
            self.x1[i].set_lane(j, one.x1[i]);
            self.x2[i].set_lane(j, one.x2[i]);
            self.y1[i].set_lane(j, one.y1[i]);
            self.y2[i].set_lane(j, one.y2[i]);
        }
    }

    /// Records `tau` (N·m) as lane `j`'s last applied torque without counting a step
    /// ([`MetricsAccumulator::hold_torque`]).
    pub fn hold_torque_lane(&mut self, j: usize, tau: &[f64; 3]) {
        for (x, t) in self.x1.iter_mut().zip(tau) {
            x.set_lane(j, *t);
        }
    }
}

impl<L: Real> Default for MetricsLanes<L> {
    fn default() -> Self {
        Self::new()
    }
}

/// Streaming accumulator of [`EpisodeMetrics`]: the step count, the failure flag and the sums and
/// filter memory of one environment ([`MetricsLanes`] with one lane, so that the batch's lane
/// groups accumulate the same bits). The constants are the caller's ([`MetricsConstants`], the
/// same for every [`push`](Self::push) and [`finish`](Self::finish) of an episode).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct MetricsAccumulator {
    steps: u32,
    failed: bool,
    sums: MetricsLanes<f64>,
}

impl MetricsAccumulator {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// The accumulator of `steps` pushed steps, failed or not, with the sums `sums` (a lane of a
    /// group's [`MetricsLanes`]).
    pub fn from_parts(steps: u32, failed: bool, sums: MetricsLanes<f64>) -> Self {
        MetricsAccumulator { steps, failed, sums }
    }

    /// Clears the accumulator for a new episode.
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// Adds one control step: true error `e` (rad), applied torque `tau` (N·m), true rate `qd`
    /// (rad/s), torque limits `tau_max` (N·m); the arithmetic of [`MetricsLanes::push`].
    #[inline(always)]
    pub fn push(&mut self, c: &MetricsConstants, e: &Vec3, tau: &Vec3, qd: &Vec3, tau_max: &[f64; 3]) {
        let axes = |v: &Vec3| [v[0], v[1], v[2]];
        self.sums.push(c, self.steps == 0, &axes(e), &axes(tau), &axes(qd), tau_max);
        self.steps += 1;
    }

    /// Records `tau` (N·m) as the last applied torque without counting a step: the step that ends
    /// an episode with a non-finite state (no later step of the episode reads the filter memory
    /// it overwrites).
    pub fn hold_torque(&mut self, tau: &Vec3) {
        self.sums.x1 = [tau[0], tau[1], tau[2]];
    }

    /// The torque of the last step pushed or held, N·m; zero before the first.
    pub fn last_torque(&self) -> Vec3 {
        Vec3::from(self.sums.x1)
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
        let s = &self.sums;
        let dt_s = c.dt_s;
        let k = f64::from(self.steps.max(1));
        let variance: f64 = (0..3).map(|i| s.sum_sq_tau[i] - s.sum_tau[i] * s.sum_tau[i] / k).sum();
        let deg = 180.0 / std::f64::consts::PI;
        EpisodeMetrics {
            rmse_deg: (s.sum_sq_err / (3.0 * k)).sqrt() * deg,
            max_err_deg: s.max_abs_err * deg,
            iae: s.sum_abs_err * dt_s,
            chattering: s.total_variation / (k * dt_s),
            hf_power: if variance > 1e-18 { (s.sum_sq_high / variance).min(1.0) } else { 0.0 },
            energy_j: s.energy_j,
            saturation: s.saturated_steps / k,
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

    /// The accumulator as written before the lanes (a reference formulation with branches): the
    /// sums after each push, in the order of [`MetricsLanes`]' fields.
    #[derive(Default)]
    struct Reference {
        steps: u32,
        sums: [f64; 7],
        sum_tau: [f64; 3],
        sum_sq_tau: [f64; 3],
        x1: [f64; 3],
        x2: [f64; 3],
        y1: [f64; 3],
        y2: [f64; 3],
    }

    impl Reference {
        fn push(
            &mut self,
            c: &MetricsConstants,
            e: &[f64; 3],
            tau: &[f64; 3],
            qd: &[f64; 3],
            tau_max: &[f64; 3],
        ) {
            let [sum_sq_err, max_abs_err, sum_abs_err, total_variation, saturated_steps, energy_j, sum_sq_high] =
                &mut self.sums;
            if self.steps == 0 {
                self.x1 = *tau;
                self.x2 = *tau;
            }
            let mut saturated = false;
            for i in 0..3 {
                let err = e[i].abs();
                *sum_sq_err += err * err;
                *sum_abs_err += err;
                *max_abs_err = max_abs_err.max(err);
                if self.steps > 0 {
                    *total_variation += (tau[i] - self.x1[i]).abs() / tau_max[i];
                }
                saturated |= tau[i].abs() >= tau_max[i] * (1.0 - 1e-9);
                *energy_j += (c.copper_loss_w_per_nm2 * tau[i] * tau[i] + (tau[i] * qd[i]).max(0.0)) * c.dt_s;
                self.sum_tau[i] += tau[i];
                self.sum_sq_tau[i] += tau[i] * tau[i];
                let f = &c.filter;
                let y =
                    f.b0 * (tau[i] - 2.0 * self.x1[i] + self.x2[i]) - f.a1 * self.y1[i] - f.a2 * self.y2[i];
                *sum_sq_high += y * y;
                self.x2[i] = self.x1[i];
                self.x1[i] = tau[i];
                self.y2[i] = self.y1[i];
                self.y1[i] = y;
            }
            *saturated_steps += f64::from(u8::from(saturated));
            self.steps += 1;
        }
    }

    /// Every value of `m` (lane 0), NaNs as one canonical NaN (Rust leaves their payloads
    /// unspecified).
    fn values(m: &MetricsLanes<f64>) -> Vec<u64> {
        let mut v = vec![
            m.sum_sq_err,
            m.max_abs_err,
            m.sum_abs_err,
            m.total_variation,
            m.saturated_steps,
            m.energy_j,
            m.sum_sq_high,
        ];
        for axes in [m.sum_tau, m.sum_sq_tau, m.x1, m.x2, m.y1, m.y2] {
            v.extend(axes);
        }
        v.into_iter().map(|x| if x.is_nan() { f64::NAN.to_bits() } else { x.to_bits() }).collect()
    }

    fn reference_values(r: &Reference) -> Vec<u64> {
        let mut v = r.sums.to_vec();
        for axes in [r.sum_tau, r.sum_sq_tau, r.x1, r.x2, r.y1, r.y2] {
            v.extend(axes);
        }
        v.into_iter().map(|x| if x.is_nan() { f64::NAN.to_bits() } else { x.to_bits() }).collect()
    }

    /// Groups of 8 and of 4 lanes accumulate each lane's episode as a lone accumulator does, and
    /// the lone accumulator as the reference formulation: episodes restarting at different steps
    /// per lane, torques at, past and below the limits, signed zeros, NaN and infinities.
    #[test]
    fn lanes_accumulate_as_lone_episodes_and_as_the_reference() {
        use crate::lanes::{F64x4, F64x8};
        use rand::{RngExt, SeedableRng};
        let c = MetricsConstants::new(&MetricsConfig::default(), 1e-3);
        let tau_max = [1.5, 1.2, 0.8];
        let specials = [
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            -0.0,
            0.0,
            1.5,
            -1.2,
            0.8 * (1.0 - 1e-9),
            0.8 * (1.0 - 2e-9),
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut eight, mut four) = (MetricsLanes::<F64x8>::new(), MetricsLanes::<F64x4>::new());
        let mut lone = [MetricsAccumulator::new(); 8];
        let mut reference: [Reference; 8] = Default::default();
        let value = |scale: f64, rng: &mut rand_chacha::ChaCha8Rng| {
            if rng.random_range(0..40) == 0 {
                specials[rng.random_range(0..specials.len())]
            } else {
                scale * rng.random_range(-1.0..1.0)
            }
        };
        for step in 0..3000 {
            for j in 0..8 {
                if rng.random_range(0..300) == 0 {
                    lone[j].reset();
                    reference[j] = Reference::default();
                    eight.set_lane(j, &MetricsLanes::new());
                    if j >= 4 {
                        four.set_lane(j - 4, &MetricsLanes::new());
                    }
                }
            }
            let rows: Vec<[[f64; 3]; 3]> = (0..8)
                .map(|_| {
                    let mut axes =
                        |scale| [value(scale, &mut rng), value(scale, &mut rng), value(scale, &mut rng)];
                    [axes(0.3), axes(1.6), axes(20.0)]
                })
                .collect();
            fn group<L: Real>(rows: &[[[f64; 3]; 3]], part: usize) -> V3<L> {
                crate::each_axis!(|i| L::from_fn(|j| rows[j][part][i]))
            }
            let first = |j: usize| lone[j].steps() == 0;
            let first8 = F64x8::from_fn(|j| if first(j) { 1.0 } else { 0.0 }).gt(F64x8::splat(0.5));
            let first4 = F64x4::from_fn(|j| if first(j + 4) { 1.0 } else { 0.0 }).gt(F64x4::splat(0.5));
            eight.push(&c, first8, &group(&rows, 0), &group(&rows, 1), &group(&rows, 2), &tau_max);
            four.push(
                &c,
                first4,
                &group(&rows[4..], 0),
                &group(&rows[4..], 1),
                &group(&rows[4..], 2),
                &tau_max,
            );
            for (j, [e, tau, qd]) in rows.iter().enumerate() {
                lone[j].push(&c, &Vec3::from(*e), &Vec3::from(*tau), &Vec3::from(*qd), &tau_max);
                reference[j].push(&c, e, tau, qd, &tau_max);
                let expected = values(&lone[j].sums);
                assert_eq!(expected, reference_values(&reference[j]), "step {step}, lane {j}: {rows:?}");
                assert_eq!(values(&eight.lane(j)), expected, "step {step}, lane {j} of 8");
                if j >= 4 {
                    assert_eq!(values(&four.lane(j - 4)), expected, "step {step}, lane {} of 4", j - 4);
                }
            }
        }
        // The torque limits were met: some steps saturated.
        assert!(lone.iter().any(|m| m.sums.saturated_steps > 0.0));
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
