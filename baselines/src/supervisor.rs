//! Fuzzy supervisor of the AFLSMC gains (paper eq. 50): λ_new = λ·α, K_new = K·α.
//!
//! A one-input Mamdani system on r = |s|/Φ_s with three input terms
//! (small: shoulder peaking at 0, medium: triangle peaking at 1, big: shoulder from 1 to 2), the
//! rules small → S, medium → M, big → B, and three triangular output terms S, M, B peaking at
//! α_min, (α_min + α_max)/2 and α_max. Max-min aggregation on 21 evenly spaced output points over
//! [α_min, α_max], centroid defuzzification ([`crate::fuzzy::defuzz::centroid`]). The output
//! rises monotonically from ≈ α_min + (α_max − α_min)/6 at r = 0 to the mirror value for r ≥ 2:
//! the gains shrink near the sliding surface (less control activity) and grow away from it
//! (faster reaching).

use env_core::error::ConfigError;

use crate::fuzzy::defuzz::centroid;
use crate::fuzzy::LinguisticVariable;

/// Points of the discretized output universe.
pub const SUPERVISOR_OUTPUT_POINTS: usize = 21;

/// The supervisor's inference system.
#[derive(Clone, Debug, PartialEq)]
pub struct FuzzySupervisor {
    input: LinguisticVariable,
    universe: [f64; SUPERVISOR_OUTPUT_POINTS],
    /// μ_k(u_p) of the three output terms.
    out_mu: [[f64; SUPERVISOR_OUTPUT_POINTS]; 3],
}

impl FuzzySupervisor {
    /// The supervisor with output universe [`alpha_min`, `alpha_max`] (0 < α_min < α_max).
    pub fn new(alpha_min: f64, alpha_max: f64) -> Result<Self, ConfigError> {
        if !(alpha_min.is_finite() && alpha_min > 0.0) {
            return Err(ConfigError::new("alpha_min", alpha_min, "finite, > 0"));
        }
        if !(alpha_max.is_finite() && alpha_max > alpha_min) {
            return Err(ConfigError::new(
                "alpha_max",
                alpha_max,
                format!("finite, > alpha_min = {alpha_min}"),
            ));
        }
        let input = LinguisticVariable::evenly_spaced("abs_s", &["small", "medium", "big"], 0.0, 2.0, true)?;
        let output =
            LinguisticVariable::evenly_spaced("alpha", &["S", "M", "B"], alpha_min, alpha_max, false)?;
        let n = SUPERVISOR_OUTPUT_POINTS;
        let universe: [f64; SUPERVISOR_OUTPUT_POINTS] =
            std::array::from_fn(|p| alpha_min + (alpha_max - alpha_min) * p as f64 / (n - 1) as f64);
        let out_mu = std::array::from_fn(|k| std::array::from_fn(|p| output.degree(k, universe[p])));
        Ok(Self { input, universe, out_mu })
    }

    /// The input variable (for inspection and plots).
    pub fn input(&self) -> &LinguisticVariable {
        &self.input
    }

    /// α(r) for r = |s|/Φ_s ≥ 0 (a NaN input gives the middle of the universe).
    #[inline]
    pub fn alpha(&self, r: f64) -> f64 {
        let r = if r.is_nan() { 1.0 } else { r.abs() };
        let mut w = [0.0; 3];
        self.input.fuzzify_into(r, &mut w);
        let mut agg = [0.0; SUPERVISOR_OUTPUT_POINTS];
        for (k, &wk) in w.iter().enumerate() {
            if wk > 0.0 {
                for (a, &m) in agg.iter_mut().zip(&self.out_mu[k]) {
                    *a = f64::max(*a, wk.min(m));
                }
            }
        }
        centroid(&self.universe, &agg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alpha_is_monotone_and_inside_the_universe() {
        let s = FuzzySupervisor::new(0.5, 1.5).unwrap();
        let mut prev = 0.0;
        for k in 0..=300 {
            let a = s.alpha(k as f64 * 0.01);
            assert!((0.5..=1.5).contains(&a));
            assert!(a >= prev - 1e-12, "not monotone at r = {}", k as f64 * 0.01);
            prev = a;
        }
        assert!((s.alpha(1.0) - 1.0).abs() < 1e-12);
        assert!(s.alpha(0.0) < 0.75 && s.alpha(5.0) > 1.25);
        assert_eq!(FuzzySupervisor::new(1.0, 1.0).unwrap_err().field, "alpha_max");
    }
}
