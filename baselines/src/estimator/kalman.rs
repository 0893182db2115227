//! Steady-state Kalman filter on the nominal rigid-body model, driven by the applied command.
//!
//! Per axis j the filter carries x = (q_j, q̇_j, d_j): the angle, the rate and a lumped
//! disturbance acceleration d_j (every unmodelled torque divided by the inertia: friction error,
//! gain error, lag, unbalance, disturbances). Over one control period, with u the saturated
//! command the actuator received and a = [Ĥ(q̂)⁻¹(u − v̂(q̂, q̂̇) − f̂(q̂̇))]_j the nominal
//! acceleration (the coupled model, [`NominalModel::acceleration`]):
//!
//! ```text
//! predict:  q⁻ = q + dt·q̇ + ½dt²·(a + d),   q̇⁻ = q̇ + dt·(a + d),   d⁻ = d
//! correct:  r = wrap(y − q⁻),   x = x⁻ + K·r
//! ```
//!
//! y is the measured angle. The gain K = (k_q, k_v, k_d) is the steady-state Kalman gain of the
//! linear part, A = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]], C = [1, 0, 0], with
//!
//! ```text
//! R = σ_y²,   Q = σ_a²·g·gᵀ + diag(0, 0, (σ_d·dt)²),   g = (dt²/2, dt, 0)
//! ```
//!
//! σ_y the angle noise (noise and quantization, a count c adds c²/12 to σ_y²), σ_a the white
//! acceleration uncertainty per step and σ_d the drift rate of d. K depends on the ratios σ_a/σ_y
//! and σ_d/σ_y only; it is computed once by iterating the Riccati recursion to its fixed point, so
//! a step costs one nominal forward dynamics and a few flops per axis, no covariance update.
//! σ_d = 0 drops the disturbance state (k_d = 0, d = 0).
//!
//! With a one-step measurement delay (`delay_steps` = 1, y_k = q(t_{k−1})) the corrected
//! estimate is of t_{k−1}; the filter then predicts it over the last period with the command
//! applied in it, so the law still gets an estimate of the present.

use env_core::error::ConfigError;
use env_core::observation::{angle_error, wrap_angle};
use env_core::Vec3;
use serde::{Deserialize, Serialize};

use crate::gains::check_value;
use crate::model::NominalModel;

/// Most doubling steps of the gain computation (2¹⁰⁰ control periods of horizon).
const MAX_DOUBLINGS: usize = 100;

/// Parameters of the Kalman filter ([`KalmanObserver`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KalmanSpec {
    /// Standard deviation σ_y of the angle measurement, rad, in (0, 0.1].
    pub measurement_noise_rad: f64,
    /// Standard deviation σ_a of the white, per-step acceleration uncertainty, rad/s², in
    /// (0, 1e6].
    pub accel_noise_rad_s2: f64,
    /// Drift rate σ_d of the disturbance acceleration, rad/s³, in [0, 1e9] (0: no disturbance
    /// state).
    pub disturbance_drift_rad_s3: f64,
    /// Use the nominal friction f̂(q̇) in the prediction.
    pub friction: bool,
    /// Measurement delay the filter compensates, control steps: 0 or 1.
    pub delay_steps: u32,
}

impl Default for KalmanSpec {
    /// σ_y = 1e-4 rad (a 16-bit encoder with a few 10 µrad of noise), σ_a = 50 rad/s²,
    /// σ_d = 1e4 rad/s³, friction on, no delay.
    fn default() -> Self {
        Self {
            measurement_noise_rad: 1e-4,
            accel_noise_rad_s2: 50.0,
            disturbance_drift_rad_s3: 1e4,
            friction: true,
            delay_steps: 0,
        }
    }
}

impl KalmanSpec {
    /// Checks every parameter, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_value("measurement_noise_rad", self.measurement_noise_rad, 0.0, 0.1, true, "rad")?;
        check_value("accel_noise_rad_s2", self.accel_noise_rad_s2, 0.0, 1e6, true, "rad/s²")?;
        check_value("disturbance_drift_rad_s3", self.disturbance_drift_rad_s3, 0.0, 1e9, false, "rad/s³")?;
        if self.delay_steps > 1 {
            return Err(ConfigError::new("delay_steps", self.delay_steps, "0 or 1 control steps"));
        }
        Ok(())
    }

    /// The steady-state gain (k_q, k_v, k_d) at control period `dt_s`.
    ///
    /// The prior covariance P solves the filter's discrete algebraic Riccati equation
    /// P = A·P·Aᵀ − A·P·Cᵀ(C·P·Cᵀ + R)⁻¹C·P·Aᵀ + Q, found by the structured doubling algorithm
    /// (Chu, Fan & Lin 2005; each iteration doubles the horizon, so even a disturbance mode of
    /// hours converges in a few dozen iterations), and K = P·Cᵀ/(C·P·Cᵀ + R). Errors (naming
    /// `accel_noise_rad_s2`) when the iteration does not settle within [`MAX_DOUBLINGS`] steps.
    pub fn steady_state_gain(&self, dt_s: f64) -> Result<[f64; 3], ConfigError> {
        use nalgebra::{Matrix3, Vector3};
        let r = self.measurement_noise_rad.powi(2);
        let g = Vector3::new(0.5 * dt_s * dt_s, dt_s, 0.0);
        let mut q = g * g.transpose() * self.accel_noise_rad_s2.powi(2);
        q[(2, 2)] += (self.disturbance_drift_rad_s3 * dt_s).powi(2);
        let a = Matrix3::new(1.0, dt_s, 0.5 * dt_s * dt_s, 0.0, 1.0, dt_s, 0.0, 0.0, 1.0);
        // The dual (filter) form of X = AᵀX(I + GX)⁻¹A + H: A₀ = Aᵀ, G₀ = CᵀR⁻¹C, H₀ = Q.
        let (mut ak, mut gk, mut hk) = (a.transpose(), Matrix3::zeros(), q);
        gk[(0, 0)] = 1.0 / r;
        let not_converged = || {
            ConfigError::new(
                "accel_noise_rad_s2",
                self.accel_noise_rad_s2,
                format!(
                    "a ratio to measurement_noise_rad = {} (and disturbance_drift_rad_s3 = {}) for which the \
                     steady-state gain converges",
                    self.measurement_noise_rad, self.disturbance_drift_rad_s3
                ),
            )
        };
        for _ in 0..MAX_DOUBLINGS {
            let w = (Matrix3::identity() + gk * hk).try_inverse().ok_or_else(not_converged)?;
            let a_next = ak * w * ak;
            let g_next = gk + ak * w * gk * ak.transpose();
            let h_next = hk + ak.transpose() * hk * w * ak;
            let change = (h_next - hk).abs().max();
            let size = h_next.abs().max();
            (ak, gk, hk) = (a_next, g_next, h_next);
            if !size.is_finite() {
                return Err(not_converged());
            }
            if change <= 1e-14 * size {
                let p = hk;
                let s = p[(0, 0)] + r;
                let k = [p[(0, 0)] / s, p[(1, 0)] / s, p[(2, 0)] / s];
                return if k.iter().all(|x| x.is_finite()) { Ok(k) } else { Err(not_converged()) };
            }
        }
        Err(not_converged())
    }
}

/// The filter's state for one controller.
#[derive(Clone, Debug)]
pub struct KalmanObserver {
    spec: KalmanSpec,
    model: NominalModel,
    dt_s: f64,
    gain: [f64; 3],
    /// Angle estimate (α and γ wrapped to (−π, π]), rad.
    q: Vec3,
    /// Rate estimate, rad/s.
    qd: Vec3,
    /// Disturbance acceleration estimate, rad/s².
    d: Vec3,
    /// The saturated command of the previous step, N·m.
    u_prev: Vec3,
    primed: bool,
}

impl KalmanObserver {
    /// A filter for control period `dt_s` on the nominal model `model`.
    pub fn new(spec: &KalmanSpec, model: NominalModel, dt_s: f64) -> Result<Self, ConfigError> {
        spec.validate()?;
        let gain = spec.steady_state_gain(dt_s)?;
        Ok(Self {
            spec: spec.clone(),
            model,
            dt_s,
            gain,
            q: Vec3::zeros(),
            qd: Vec3::zeros(),
            d: Vec3::zeros(),
            u_prev: Vec3::zeros(),
            primed: false,
        })
    }

    /// The steady-state gain (k_q, k_v, k_d).
    pub fn gain(&self) -> [f64; 3] {
        self.gain
    }

    /// The disturbance acceleration estimate d̂, rad/s².
    pub fn disturbance(&self) -> Vec3 {
        self.d
    }

    /// Forgets the estimate (the next measurement primes it).
    pub fn reset(&mut self) {
        self.primed = false;
        self.d = Vec3::zeros();
        self.u_prev = Vec3::zeros();
    }

    /// One prediction over a control period with the applied command `u` (N·m).
    #[inline]
    fn predict(&mut self, u: &Vec3) {
        let a = self.model.acceleration(&self.q, &self.qd, u, self.spec.friction) + self.d;
        let dt = self.dt_s;
        let q = self.q + self.qd * dt + a * (0.5 * dt * dt);
        self.q = Vec3::new(wrap_angle(q.x), q.y, wrap_angle(q.z));
        self.qd += a * dt;
    }

    /// Corrects with the measured angles `y` (rad) and returns the estimate (q̂, q̂̇) the law acts
    /// on; `rate` (the measured rate) primes the rate estimate at the first call.
    #[inline]
    pub fn estimate(&mut self, y: &Vec3, rate: &Vec3) -> (Vec3, Vec3) {
        if !self.primed {
            self.q = *y;
            self.qd = *rate;
            self.primed = true;
            return (self.q, self.qd);
        }
        let r = angle_error(y, &self.q);
        let [kq, kv, kd] = self.gain;
        let q = self.q + r * kq;
        self.q = Vec3::new(wrap_angle(q.x), q.y, wrap_angle(q.z));
        self.qd += r * kv;
        self.d += r * kd;
        if self.spec.delay_steps == 1 {
            // The estimate is of the previous sample time: bring it to the present.
            let u = self.u_prev;
            self.predict(&u);
        }
        (self.q, self.qd)
    }

    /// Records the command `tau` of this step (saturated at the nominal τ_max) and, without a
    /// delay, predicts the state at the next sample with it.
    #[inline]
    pub fn update(&mut self, tau: &Vec3) {
        let u = self.model.saturate(tau);
        if self.spec.delay_steps == 0 {
            self.predict(&u);
        }
        self.u_prev = u;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use env_core::params::PlantParams;

    #[test]
    fn gain_is_a_stable_observer_and_scales_with_the_noise_ratio() {
        let dt = 1e-3;
        let spec = KalmanSpec::default();
        let k = spec.steady_state_gain(dt).unwrap();
        assert!(k.iter().all(|&x| x > 0.0 && x.is_finite()), "{k:?}");
        // The error dynamics (I − KC)A are stable (spectral radius < 1).
        let a = nalgebra::Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
        let kc = nalgebra::Matrix3::new(k[0], 0.0, 0.0, k[1], 0.0, 0.0, k[2], 0.0, 0.0);
        let e = (nalgebra::Matrix3::identity() - kc) * a;
        let radius = e.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max);
        assert!(radius < 1.0, "{radius}");
        // The fixed point of the plain Riccati recursion (iterated to convergence once).
        for (x, r) in k.iter().zip([0.6899796850078119, 392.8619124417071, 55679.467938565846]) {
            assert!((x - r).abs() < 1e-9 * r, "{k:?}");
        }
        // Only the ratios matter.
        let scaled = KalmanSpec {
            measurement_noise_rad: 1e-3,
            accel_noise_rad_s2: 500.0,
            disturbance_drift_rad_s3: 1e5,
            ..spec.clone()
        };
        let k2 = scaled.steady_state_gain(dt).unwrap();
        for i in 0..3 {
            assert!((k[i] - k2[i]).abs() < 1e-9 * k[i], "{k:?} vs {k2:?}");
        }
        // Less measurement noise: a faster filter.
        let fast = KalmanSpec { measurement_noise_rad: 1e-6, ..spec.clone() }.steady_state_gain(dt).unwrap();
        assert!(fast[0] > k[0] && fast[1] > k[1]);
        // A disturbance mode of hours next to a fast rate mode (a tuning trial's choice).
        let slow =
            KalmanSpec { accel_noise_rad_s2: 1202.4, disturbance_drift_rad_s3: 1.0, ..KalmanSpec::default() };
        let k3 = slow.steady_state_gain(dt).unwrap();
        assert!(k3.iter().all(|&x| x > 0.0), "{k3:?}");
        assert!((k3[0] - 0.98391665).abs() < 1e-6, "{k3:?}");
        // No disturbance state.
        let nod = KalmanSpec { disturbance_drift_rad_s3: 0.0, ..spec }.steady_state_gain(dt).unwrap();
        assert_eq!(nod[2], 0.0);
        assert!(nod[0] > 0.0 && nod[1] > 0.0);
    }

    #[test]
    fn validation_names_the_field() {
        let bad = KalmanSpec { measurement_noise_rad: 0.0, ..KalmanSpec::default() };
        assert_eq!(bad.validate().unwrap_err().field, "measurement_noise_rad");
        let bad = KalmanSpec { accel_noise_rad_s2: f64::NAN, ..KalmanSpec::default() };
        assert_eq!(bad.validate().unwrap_err().field, "accel_noise_rad_s2");
        let bad = KalmanSpec { disturbance_drift_rad_s3: -1.0, ..KalmanSpec::default() };
        assert_eq!(bad.validate().unwrap_err().field, "disturbance_drift_rad_s3");
        let bad = KalmanSpec { delay_steps: 2, ..KalmanSpec::default() };
        assert_eq!(bad.validate().unwrap_err().field, "delay_steps");
    }

    /// On the exact nominal model (no noise, no disturbance) the filter reproduces the true
    /// trajectory driven by the same commands, and a constant disturbance torque is estimated.
    #[test]
    fn tracks_the_nominal_plant_and_estimates_a_constant_disturbance() {
        use env_core::plant::{advance, PlantState};
        let p = PlantParams::NOMINAL;
        let dt = 1e-3;
        let model = NominalModel::new(&p);
        let mut kf = KalmanObserver::new(&KalmanSpec::default(), model, dt).unwrap();
        let mut state = PlantState::at(Vec3::new(0.1, -0.2, 0.3), Vec3::new(0.5, -0.3, 1.0));
        let d_torque = Vec3::new(0.05, -0.03, 0.02);
        let mut worst_rate: f64 = 0.0;
        for k in 0..3000 {
            let t = k as f64 * dt;
            let (_, qd_hat) = kf.estimate(&state.q, &state.qd);
            if k > 1000 {
                worst_rate = worst_rate.max((qd_hat - state.qd).amax());
            }
            // A PD on the true state towards a slow sine keeps the motion bounded.
            let target = Vec3::new(0.3 * (3.0 * t).sin(), 0.2 * (2.0 * t).cos(), 0.5 * t);
            let rate = Vec3::new(0.9 * (3.0 * t).cos(), -0.4 * (2.0 * t).sin(), 0.5);
            let tau = (env_core::observation::angle_error(&target, &state.q) * 1.0
                + (rate - state.qd) * 0.05)
                .map(|x| x.clamp(-1.5, 1.5));
            kf.update(&tau);
            advance(&mut state, &tau, &d_torque, &p, dt, 1);
        }
        assert!(worst_rate < 1e-3, "rate error {worst_rate} rad/s");
        // d̂ ≈ H⁻¹·d at the final state (the disturbance acceleration).
        let expected = env_core::dynamics::forward_dynamics(&state.q, &state.qd, &d_torque, &p.inertia);
        let d = kf.disturbance();
        assert!((d - expected).amax() < 0.05 * expected.amax(), "{d} vs {expected}");
    }
}
