//! Optional first-order low-pass filter on the measured rates, in front of any controller.
//!
//! With noisy angles and finite-differenced rates (the `noisy` and `stress` scenarios) the rate
//! error ė carries white noise of standard deviation ≈ √2·σ_q/dt, which every law with a rate
//! feedback amplifies. [`RateFiltered`] replaces ė and q̇ of the observation by
//!
//! ```text
//! x_f[k] = x_f[k−1] + c·(x[k] − x_f[k−1]),   c = ω_c·dt / (1 + ω_c·dt),  ω_c = 2π·f_c
//! ```
//!
//! (backward-Euler discretization of 1/(1 + s/ω_c)), primed with the first sample after a reset.

use env_core::observation::DecodedObservation;
use env_core::Vec3;

use crate::controller::Controller;
use crate::decode::ObservationNeeds;

/// A controller whose rate inputs ė and q̇ are low-pass filtered at `cutoff_hz`.
#[derive(Clone, Debug)]
pub struct RateFiltered<C> {
    inner: C,
    c: f64,
    ed: Vec3,
    qd: Vec3,
    primed: bool,
}

impl<C: Controller> RateFiltered<C> {
    /// Wraps `inner` with a filter of cut-off `cutoff_hz` (> 0) at control period `dt_s`.
    pub fn new(inner: C, cutoff_hz: f64, dt_s: f64) -> Self {
        let w = 2.0 * std::f64::consts::PI * cutoff_hz * dt_s;
        Self { inner, c: w / (1.0 + w), ed: Vec3::zeros(), qd: Vec3::zeros(), primed: false }
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &C {
        &self.inner
    }
}

impl<C: Controller> Controller for RateFiltered<C> {
    fn reset(&mut self) {
        self.primed = false;
        self.inner.reset();
    }

    fn act(&mut self, obs: &DecodedObservation) -> Vec3 {
        if self.primed {
            self.ed += (obs.ed - self.ed) * self.c;
            self.qd += (obs.qd - self.qd) * self.c;
        } else {
            self.ed = obs.ed;
            self.qd = obs.qd;
            self.primed = true;
        }
        self.inner.act(&DecodedObservation { ed: self.ed, qd: self.qd, ..*obs })
    }

    /// The filter reads the rates only: what the wrapped law reads.
    fn needs(&self) -> ObservationNeeds {
        self.inner.needs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Passes its (filtered) rate error through as the torque.
    #[derive(Debug)]
    struct Echo;

    impl Controller for Echo {
        fn reset(&mut self) {}
        fn act(&mut self, obs: &DecodedObservation) -> Vec3 {
            obs.ed
        }
    }

    #[test]
    fn first_order_low_pass_primed_at_reset() {
        let dt = 1e-3;
        let mut f = RateFiltered::new(Echo, 50.0, dt);
        let obs =
            |x: f64| DecodedObservation { ed: Vec3::repeat(x), qd: Vec3::repeat(x), ..Default::default() };
        assert_eq!(f.act(&obs(2.0)), Vec3::repeat(2.0), "primed with the first sample");
        let w = 2.0 * std::f64::consts::PI * 50.0 * dt;
        let c = w / (1.0 + w);
        let y = f.act(&obs(0.0)).x;
        assert!((y - 2.0 * (1.0 - c)).abs() < 1e-15);
        for _ in 0..200 {
            f.act(&obs(1.0));
        }
        assert!((f.act(&obs(1.0)).x - 1.0).abs() < 1e-9, "unit DC gain");
        f.reset();
        assert_eq!(f.act(&obs(-3.0)), Vec3::repeat(-3.0));
    }
}
