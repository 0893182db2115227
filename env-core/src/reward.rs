//! The reward: a weighted sum of tracking, rate, effort and smoothness costs.
//!
//! r_k = −w_e·Σᵢ(eᵢ/s_e)² − w_ė·Σᵢ(ėᵢ/s_ė)² − w_u·‖a_k‖² − w_Δ·‖a_k − a_{k−1}‖² − P·1\[terminated\],
//! with e, ė the true (not measured) errors after the step, s_e, s_ė the observation scales and
//! P the termination penalty.

use serde::{Deserialize, Serialize};

use crate::error::{check_range, ConfigError};
use crate::lanes::Real;
use crate::observation::ObservationScales;
use crate::Vec3;

/// Weights of the reward terms.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardWeights {
    /// w_e, weight of the squared scaled tracking error.
    pub tracking: f64,
    /// w_ė, weight of the squared scaled rate error.
    pub rate: f64,
    /// w_u, weight of the squared action (effort).
    pub effort: f64,
    /// w_Δ, weight of the squared action change (the chattering penalty).
    pub smoothness: f64,
    /// P, subtracted once when the episode terminates early.
    pub termination_penalty: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self { tracking: 1.0, rate: 0.01, effort: 0.01, smoothness: 0.1, termination_penalty: 100.0 }
    }
}

impl RewardWeights {
    /// Checks every weight is finite and non-negative.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_range("tracking", self.tracking, 0.0, 1e6, "")?;
        check_range("rate", self.rate, 0.0, 1e6, "")?;
        check_range("effort", self.effort, 0.0, 1e6, "")?;
        check_range("smoothness", self.smoothness, 0.0, 1e6, "")?;
        check_range("termination_penalty", self.termination_penalty, 0.0, 1e9, "")
    }

    /// The signed reward terms of one step (each ≤ 0): [`RewardWeights::terms_lanes`] with one
    /// lane.
    pub fn terms(
        &self,
        scales: &ObservationScales,
        e: &Vec3,
        ed: &Vec3,
        action: &Vec3,
        prev_action: &Vec3,
        terminated: bool,
    ) -> RewardTerms {
        let axes = |v: &Vec3| [v.x, v.y, v.z];
        let [tracking, rate, effort, smoothness, termination] = self.terms_lanes::<f64>(
            scales,
            &axes(e),
            &axes(ed),
            &axes(action),
            &axes(prev_action),
            terminated,
        );
        RewardTerms { tracking, rate, effort, smoothness, termination }
    }

    /// The reward terms of every lane's step, in the order of [`RewardTerms::NAMES`]: the module's
    /// formula, each squared norm summed over the axes in order (α, β, γ). The batch computes a
    /// lane group's at once; a lane's terms are the one-lane call's, bit for bit.
    #[inline(always)]
    pub fn terms_lanes<L: Real>(
        &self,
        scales: &ObservationScales,
        e: &[L; 3],
        ed: &[L; 3],
        action: &[L; 3],
        prev_action: &[L; 3],
        terminated: L::Mask,
    ) -> [L; 5] {
        let squared_norm = |v: [L; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        let scaled = |v: &[L; 3], scale: f64| v.map(|x| x / L::splat(scale));
        [
            L::splat(-self.tracking) * squared_norm(scaled(e, scales.angle_error_rad)),
            L::splat(-self.rate) * squared_norm(scaled(ed, scales.rate_error_rad_s)),
            L::splat(-self.effort) * squared_norm(*action),
            L::splat(-self.smoothness) * squared_norm(crate::each_axis!(|i| action[i] - prev_action[i])),
            L::select(terminated, L::splat(-self.termination_penalty), L::splat(0.0)),
        ]
    }
}

/// The per-term values of one step's reward (reported in `info`).
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize)]
pub struct RewardTerms {
    /// −w_e·‖e/s_e‖².
    pub tracking: f64,
    /// −w_ė·‖ė/s_ė‖².
    pub rate: f64,
    /// −w_u·‖a‖².
    pub effort: f64,
    /// −w_Δ·‖a − a_prev‖².
    pub smoothness: f64,
    /// −P on early termination, else 0.
    pub termination: f64,
}

impl RewardTerms {
    /// Names of the terms, in the order of [`RewardTerms::to_array`].
    pub const NAMES: [&'static str; 5] = ["tracking", "rate", "effort", "smoothness", "termination"];

    /// The total reward.
    pub fn total(&self) -> f64 {
        self.tracking + self.rate + self.effort + self.smoothness + self.termination
    }

    /// The terms as an array, in the order of [`RewardTerms::NAMES`].
    pub fn to_array(&self) -> [f64; 5] {
        [self.tracking, self.rate, self.effort, self.smoothness, self.termination]
    }
}
