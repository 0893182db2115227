//! Levant's robust exact differentiator (model-free), of order 1 or 2, on each measured angle.
//!
//! With σ = wrap(z₀ − y) (y the measured angle) and L the Lipschitz constant of the highest
//! derivative, the non-recursive form (Levant 2003; the λ of Levant & Livne 2018, λ₀ = 1.1,
//! λ₁ = 1.5 for order 1, λ = (1.1, 2.12, 2) for order 2):
//!
//! ```text
//! order 1:  ż₀ = −1.5·L^{1/2}|σ|^{1/2}sgn σ + z₁,     ż₁ = −1.1·L·sgn σ
//! order 2:  ż₀ = −2·L^{1/3}|σ|^{2/3}sgn σ + z₁,
//!           ż₁ = −2.12·L^{2/3}|σ|^{1/3}sgn σ + z₂,   ż₂ = −1.1·L·sgn σ
//! ```
//!
//! z₀ → q, z₁ → q̇ in finite time without noise, for any signal whose (order + 1)-th derivative
//! is bounded by L; with noise of amplitude ε the rate error is of order L^{1/2}ε^{1/2} (order 1)
//! or L^{1/3}ε^{2/3} (order 2). It knows nothing of the model: L must bound the angle's
//! acceleration (order 1, rad/s²) or jerk (order 2, rad/s³), disturbances included.
//!
//! Discretization: explicit Euler at the control period with the Taylor term of the next
//! derivative in each line (z₀ += dt·ż₀ + ½dt²·z₂ for order 2), the homogeneous discrete
//! differentiator of Livne & Levant (2014) without its higher-order terms.

use env_core::error::ConfigError;
use env_core::observation::{angle_error, wrap_angle};
use env_core::Vec3;
use serde::{Deserialize, Serialize};

use crate::gains::check_value;

/// Parameters of the differentiator ([`LevantDifferentiator`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LevantSpec {
    /// Differentiator order: 1 (bound on q̈) or 2 (bound on the jerk).
    pub order: u32,
    /// Lipschitz constant L of the highest derivative, rad/s² (order 1) or rad/s³ (order 2), in
    /// (0, 1e9].
    pub lipschitz: f64,
}

impl Default for LevantSpec {
    /// Order 2, L = 1e4 rad/s³.
    fn default() -> Self {
        Self { order: 2, lipschitz: 1e4 }
    }
}

impl LevantSpec {
    /// Checks every parameter, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=2).contains(&self.order) {
            return Err(ConfigError::new("order", self.order, "1 or 2"));
        }
        let unit = if self.order == 1 { "rad/s²" } else { "rad/s³" };
        check_value("lipschitz", self.lipschitz, 0.0, 1e9, true, unit)
    }
}

/// The differentiator's state for one controller.
#[derive(Clone, Debug)]
pub struct LevantDifferentiator {
    order: u32,
    dt_s: f64,
    /// The gains of z₀, z₁, z₂: λ·L^{1/(n+1)}, λ·L^{2/(n+1)}, λ·L.
    k: [f64; 3],
    z0: Vec3,
    z1: Vec3,
    z2: Vec3,
    primed: bool,
}

impl LevantDifferentiator {
    /// A differentiator at control period `dt_s` (validated `spec`).
    pub fn new(spec: &LevantSpec, dt_s: f64) -> Result<Self, ConfigError> {
        spec.validate()?;
        let l = spec.lipschitz;
        let k = if spec.order == 1 {
            [1.5 * l.sqrt(), 1.1 * l, 0.0]
        } else {
            [2.0 * l.cbrt(), 2.12 * l.cbrt().powi(2), 1.1 * l]
        };
        Ok(Self {
            order: spec.order,
            dt_s,
            k,
            z0: Vec3::zeros(),
            z1: Vec3::zeros(),
            z2: Vec3::zeros(),
            primed: false,
        })
    }

    /// Forgets the estimate (the next measurement primes it).
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// One differentiator step with the measured angles `y` (rad): returns the angle and rate
    /// estimates of the present sample time, (z₀, z₁)(t_k) (predicted by the differentiator from
    /// the samples before), then advances z with y to t_{k+1}. `rate` (the measured rate) primes
    /// z₁ at the first call.
    #[inline]
    pub fn estimate(&mut self, y: &Vec3, rate: &Vec3) -> (Vec3, Vec3) {
        if !self.primed {
            self.z0 = *y;
            self.z1 = *rate;
            self.z2 = Vec3::zeros();
            self.primed = true;
            return (self.z0, self.z1);
        }
        // The estimate of the present is z(t_k), predicted from the samples up to t_{k−1}; y_k
        // then advances the differentiator to t_{k+1}.
        let out = (self.z0, self.z1);
        let dt = self.dt_s;
        let sigma = angle_error(&self.z0, y);
        for j in 0..3 {
            let s = sigma[j];
            let sgn = if s > 0.0 {
                1.0
            } else if s < 0.0 {
                -1.0
            } else {
                0.0
            };
            if self.order == 1 {
                let v0 = -self.k[0] * s.abs().sqrt() * sgn + self.z1[j];
                self.z0[j] += dt * v0;
                self.z1[j] += -dt * self.k[1] * sgn;
            } else {
                let c = s.abs().cbrt();
                let v0 = -self.k[0] * c * c * sgn + self.z1[j];
                let v1 = -self.k[1] * c * sgn + self.z2[j];
                self.z0[j] += dt * v0 + 0.5 * dt * dt * self.z2[j];
                self.z1[j] += dt * v1;
                self.z2[j] += -dt * self.k[2] * sgn;
            }
        }
        self.z0 = Vec3::new(wrap_angle(self.z0.x), self.z0.y, wrap_angle(self.z0.z));
        out
    }

    /// The acceleration estimate z₂ (order 2; 0 for order 1), rad/s².
    pub fn acceleration(&self) -> Vec3 {
        self.z2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Differentiates a sine (bounded derivatives) without noise to high accuracy, with noise
    /// far better than the finite difference.
    #[test]
    fn differentiates_a_sine_and_rejects_noise() {
        let dt = 1e-3;
        let (a, w) = (0.5, 6.0);
        for order in [1, 2] {
            let l = if order == 1 { 1.2 * a * w * w } else { 1.2 * a * w * w * w };
            let mut lev = LevantDifferentiator::new(&LevantSpec { order, lipschitz: l }, dt).unwrap();
            let mut noisy = LevantDifferentiator::new(&LevantSpec { order, lipschitz: l }, dt).unwrap();
            // xorshift64: uniform noise in [−1, 1] without a dependency.
            let mut x = 0x9E37_79B9_7F4A_7C15u64;
            let mut uniform = move || {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
            };
            let (mut worst, mut sq_noisy, mut sq_fd, mut n) = (0.0f64, 0.0, 0.0, 0.0);
            let mut y_prev = 0.0;
            for k in 0..4000 {
                let t = k as f64 * dt;
                let y = Vec3::repeat(a * (w * t).sin());
                let rate = a * w * (w * t).cos();
                let (_, z1) = lev.estimate(&y, &Vec3::repeat(rate));
                let eps = 1e-4 * uniform();
                let (_, z1n) = noisy.estimate(&(y + Vec3::repeat(eps)), &Vec3::repeat(rate));
                if k > 1000 {
                    worst = worst.max((z1.x - rate).abs());
                    sq_noisy += (z1n.x - rate).powi(2);
                    sq_fd += ((y.x + eps - y_prev) / dt - rate).powi(2);
                    n += 1.0;
                }
                y_prev = y.x + eps;
            }
            // Order 1's rate chatters by 1.1·L·dt per step (its last line is a sign).
            let clean = if order == 1 { 0.03 } else { 0.02 };
            assert!(worst < clean * a * w, "order {order}: clean rate error {worst}");
            let (rms, rms_fd) = ((sq_noisy / n).sqrt(), (sq_fd / n).sqrt());
            let ratio = if order == 1 { 0.5 } else { 0.25 };
            assert!(rms < ratio * rms_fd, "order {order}: noisy {rms} vs finite difference {rms_fd}");
        }
    }

    #[test]
    fn validation_names_the_field() {
        assert_eq!(LevantSpec { order: 3, ..LevantSpec::default() }.validate().unwrap_err().field, "order");
        let e = LevantSpec { lipschitz: f64::INFINITY, ..LevantSpec::default() }.validate().unwrap_err();
        assert_eq!(e.field, "lipschitz");
        assert!(e.allowed.contains("rad/s³"), "{e}");
    }
}
