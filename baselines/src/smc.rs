//! Sliding mode control (paper eqs. 14–26, read as the standard model-based robot SMC).
//!
//! With e = q − q_d, ė = q̇ − q̇_d, Λ = diag(λ):
//!
//! ```text
//! s = ė + Λe                               (eq. 14)
//! τ = Ĥ(q)(q̈_d − Λė) + v̂(q, q̇) − K ⊙ sw(s)   (eqs. 17, 18, 23–26)
//! ```
//!
//! or, with the integral surface (eq. 21 read as (d/dt + λ)² ∫e):
//!
//! ```text
//! s = ė + 2Λe + Λ²∫e
//! τ = Ĥ(q)(q̈_d − 2Λė − Λ²e) + v̂(q, q̇) − K ⊙ sw(s)
//! ```
//!
//! sw is the sign (the paper's pure SMC, which chatters), the boundary-layer saturation
//! sat(s/φ), or tanh(s/φ). With the nominal model exact and K = 0, Hṡ = 0: s keeps its initial
//! value (0 on the surface) and the error decays as ė = −Λe.

use env_core::error::ConfigError;
use env_core::observation::DecodedObservation;
use env_core::params::PlantParams;
use env_core::Vec3;
use serde::{Deserialize, Serialize};

use crate::controller::Controller;
use crate::decode::ObservationNeeds;
use crate::estimator::EstimatorSpec;
use crate::gains::{axes, check_model, check_sliding_gains};
use crate::model::NominalModel;

/// The switching function sw(s) of the corrective term.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Switching {
    /// sign(s) (sign(0) = 0): the paper's discontinuous law (eq. 19).
    #[default]
    Sign,
    /// sat(s/φ) = clamp(s/φ, −1, 1): the boundary layer of width φ.
    Saturation,
    /// tanh(s/φ).
    Tanh,
}

impl Switching {
    /// sw(s) for boundary-layer width `phi`.
    #[inline]
    pub fn apply(self, s: f64, phi: f64) -> f64 {
        match self {
            Switching::Sign => {
                if s > 0.0 {
                    1.0
                } else if s < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
            Switching::Saturation => (s / phi).clamp(-1.0, 1.0),
            Switching::Tanh => (s / phi).tanh(),
        }
    }
}

/// Gains of [`Smc`]. Arrays are per axis (α, β, γ); in JSON a single number sets all three.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmcGains {
    /// Surface slope λ, 1/s, in (0, 1000].
    #[serde(deserialize_with = "axes")]
    pub lambda: [f64; 3],
    /// Switching gain K, N·m, in [0, 100].
    #[serde(deserialize_with = "axes")]
    pub k: [f64; 3],
    /// Switching function.
    pub switching: Switching,
    /// Boundary-layer width φ, rad/s, in (0, 1000] (unused by `sign`).
    #[serde(deserialize_with = "axes")]
    pub phi: [f64; 3],
    /// Use the integral surface s = ė + 2Λe + Λ²∫e.
    pub integral: bool,
    /// Cut-off of the low-pass filter on the measured rates ė, q̇, Hz, in [0, 1000] (0: off; see
    /// [`crate::filter`]).
    pub rate_filter_hz: f64,
    /// The state estimator in front of the law ([`crate::estimator`]; default `none`).
    pub estimator: EstimatorSpec,
}

impl Default for SmcGains {
    /// The `smc` preset: λ = 30 1/s, K = 0.3 N·m, sign switching.
    fn default() -> Self {
        Self {
            lambda: [30.0; 3],
            k: [0.3; 3],
            switching: Switching::Sign,
            phi: [0.14; 3],
            integral: false,
            rate_filter_hz: 0.0,
            estimator: EstimatorSpec::None,
        }
    }
}

impl SmcGains {
    /// Checks every gain, naming the offending field (`lambda[1]`, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_sliding_gains(&self.lambda, self.rate_filter_hz, &self.k, &self.phi)?;
        self.estimator.validate().map_err(|e| e.within("estimator"))
    }
}

/// The sliding mode controller.
#[derive(Clone, Debug)]
pub struct Smc {
    gains: SmcGains,
    model: NominalModel,
    dt_s: f64,
    /// ∫e dt (integral surface only), rad·s.
    integral_e: Vec3,
    last_s: Vec3,
}

impl Smc {
    /// A controller for control period `dt_s` with the nominal model of `nominal`.
    pub fn new(gains: &SmcGains, nominal: &PlantParams, dt_s: f64) -> Result<Self, ConfigError> {
        gains.validate()?;
        check_model(nominal, dt_s)?;
        Ok(Self {
            gains: gains.clone(),
            model: NominalModel::new(nominal),
            dt_s,
            integral_e: Vec3::zeros(),
            last_s: Vec3::zeros(),
        })
    }

    /// The sliding variable s of the last `act` call, rad/s.
    pub fn last_surface(&self) -> Vec3 {
        self.last_s
    }

    /// The gains.
    pub fn gains(&self) -> &SmcGains {
        &self.gains
    }
}

impl Controller for Smc {
    /// The nominal model reads the measured angles q; the reference enters through e, ė, q̈_d.
    fn needs(&self) -> ObservationNeeds {
        ObservationNeeds::NO_REFERENCE_ANGLES
    }

    fn reset(&mut self) {
        self.integral_e = Vec3::zeros();
        self.last_s = Vec3::zeros();
    }

    fn act(&mut self, obs: &DecodedObservation) -> Vec3 {
        let accel = self.commanded_acceleration(obs);
        let tau = self.model.inverse_dynamics(&obs.q, &obs.qd, &accel);
        self.finish_act(tau)
    }
}

impl Smc {
    /// The first half of [`Controller::act`]: the sliding variable s (kept, and the integral of e
    /// advanced) and the returned acceleration a = q̈_d − Λė (…), rad/s², whose nominal inverse
    /// dynamics Ĥ(q)·a + v̂ [`finish_act`](Self::finish_act) takes (the closed loop evaluates it
    /// for a lane group at once).
    #[inline]
    pub fn commanded_acceleration(&mut self, obs: &DecodedObservation) -> Vec3 {
        let g = &self.gains;
        let lam = Vec3::from(g.lambda);
        let (e, ed) = (obs.e, obs.ed);
        let (s, accel) = if g.integral {
            let lam2 = lam.component_mul(&lam);
            let s = ed + 2.0 * lam.component_mul(&e) + lam2.component_mul(&self.integral_e);
            self.integral_e += e * self.dt_s;
            (s, obs.qdd_ref - 2.0 * lam.component_mul(&ed) - lam2.component_mul(&e))
        } else {
            (ed + lam.component_mul(&e), obs.qdd_ref - lam.component_mul(&ed))
        };
        self.last_s = s;
        accel
    }

    /// The second half of [`Controller::act`]: τ = `tau` − K⊙switch(s), with `tau` = Ĥ(q)·a + v̂
    /// (N·m) at the acceleration the preceding
    /// [`commanded_acceleration`](Self::commanded_acceleration) returned.
    #[inline]
    pub fn finish_act(&self, tau: Vec3) -> Vec3 {
        let g = &self.gains;
        let s = self.last_s;
        let corrective = Vec3::from_fn(|i, _| g.k[i] * g.switching.apply(s[i], g.phi[i]));
        tau - corrective
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use env_core::observation::{decode, encode, ObservationScales, OBS_DIM};
    use env_core::plant::{advance, saturate, PlantState};
    use env_core::trajectory::Reference;

    fn reference(t: f64) -> Reference {
        let (a, w) = (Vec3::new(0.3, 0.2, 0.5), Vec3::new(2.0, 3.0, 1.5));
        Reference {
            q: Vec3::from_fn(|i, _| a[i] * (w[i] * t).sin()),
            qd: Vec3::from_fn(|i, _| a[i] * w[i] * (w[i] * t).cos()),
            qdd: Vec3::from_fn(|i, _| -a[i] * w[i] * w[i] * (w[i] * t).sin()),
        }
    }

    /// With K = 0 on the exact (friction-free) nominal plant, the equivalent control cancels the
    /// dynamics: starting on the surface, s stays at 0 and e decays as ė = −Λe. (The zero-order
    /// hold makes s drift by O(dt·λ·|ė₀|) in total; dt = 0.1 ms keeps that below 1 % of |ė₀|.)
    #[test]
    fn equivalent_control_cancels_the_nominal_dynamics() {
        let plant =
            PlantParams { viscous_nms_per_rad: [0.0; 3], coulomb_nm: [0.0; 3], ..PlantParams::NOMINAL };
        let lambda = [30.0, 20.0, 40.0];
        let gains = SmcGains { lambda, k: [0.0; 3], ..SmcGains::default() };
        let dt = 1e-4;
        let mut smc = Smc::new(&gains, &plant, dt).unwrap();
        let scales = ObservationScales::default();
        let e0 = Vec3::new(0.01, -0.02, 0.015);
        let r0 = reference(0.0);
        let lam = Vec3::from(lambda);
        let mut state = PlantState::at(r0.q + e0, r0.qd - lam.component_mul(&e0));
        let mut obs = [0.0f32; OBS_DIM];
        let s_bound = 2.0 * dt * 40.0 * (lam.component_mul(&e0)).amax();
        for k in 0..3000 {
            let t = k as f64 * dt;
            let r = reference(t);
            encode(&mut obs, &scales, &state.q, &state.qd, &r, &Vec3::zeros());
            let tau = smc.act(&decode(&obs, &scales));
            let e = state.q - r.q;
            let s = (state.qd - r.qd) + lam.component_mul(&e);
            assert!(s.amax() < s_bound, "step {k}: |s| = {} > {s_bound}", s.amax());
            for i in 0..3 {
                let expected = e0[i] * (-lambda[i] * t).exp();
                assert!(
                    (e[i] - expected).abs() < 5e-3 * e0[i].abs(),
                    "step {k} axis {i}: {} vs {expected}",
                    e[i]
                );
            }
            advance(&mut state, &saturate(&tau, &plant), &Vec3::zeros(), &plant, dt, 1);
        }
        assert!(smc.last_surface().amax() < s_bound);
        // The error has decayed by exp(−λ·0.3 s) ≥ 400×.
        assert!((state.q - reference(0.3).q).amax() < 1e-4);
    }

    #[test]
    fn switching_functions() {
        assert_eq!(Switching::Sign.apply(-0.1, 1.0), -1.0);
        assert_eq!(Switching::Sign.apply(0.0, 1.0), 0.0);
        assert_eq!(Switching::Saturation.apply(0.05, 0.1), 0.5);
        assert_eq!(Switching::Saturation.apply(-3.0, 0.1), -1.0);
        assert!((Switching::Tanh.apply(0.1, 0.1) - 1f64.tanh()).abs() < 1e-15);
    }
}
