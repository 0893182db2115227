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
use env_core::lanes::{F64x4, Real};
use multiversion::multiversion;

use crate::fuzzy::defuzz::centroid;
use crate::fuzzy::lanes::{positive_part, MaxMinOutput, TriangleLanes, LANES};
use crate::fuzzy::{LinguisticVariable, MAX_TERMS};

/// Points of the discretized output universe.
pub const SUPERVISOR_OUTPUT_POINTS: usize = 21;

/// The supervisor's inference system.
#[derive(Clone, Debug, PartialEq)]
pub struct FuzzySupervisor {
    input: LinguisticVariable,
    /// The input's three triangles, each in all lanes, for [`alpha_lanes`](Self::alpha_lanes).
    input_lanes: [TriangleLanes; OUTPUT_TERMS],
    universe: [f64; SUPERVISOR_OUTPUT_POINTS],
    /// μ_k(u_p) of the three output terms.
    out_mu: [[f64; SUPERVISOR_OUTPUT_POINTS]; OUTPUT_TERMS],
    /// The output side prepared for [`alpha_lanes`](Self::alpha_lanes).
    output_lanes: MaxMinOutput,
}

/// The input and output terms of the supervisor.
const OUTPUT_TERMS: usize = 3;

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
        // The degrees on the positive universe are +0.0 or positive, which `alpha_lanes` needs.
        let output_lanes = MaxMinOutput::new(&universe, OUTPUT_TERMS, |k, p| out_mu[k][p])
            .expect("output degrees are +0.0 or positive");
        let input_lanes = std::array::from_fn(|k| {
            TriangleLanes::splat(&input.terms()[k].mf).expect("evenly spaced terms are triangles")
        });
        Ok(Self { input, input_lanes, universe, out_mu, output_lanes })
    }

    /// The input variable (for inspection and plots).
    pub fn input(&self) -> &LinguisticVariable {
        &self.input
    }

    /// α(r) for r = |s|/Φ_s ≥ 0 (a NaN input gives the middle of the universe); see
    /// [`alpha_lanes`](Self::alpha_lanes).
    #[inline]
    pub fn alpha(&self, r: f64) -> f64 {
        self.alpha_lanes([r])[0]
    }

    /// α(r_l) for `L` inputs (the controller's three axes), each with the bits of
    /// [`alpha_general`](Self::alpha_general), four at a time in the lanes of a vector.
    ///
    /// The three input terms' degrees come with the general degree's bits
    /// ([`TriangleLanes::degree`]), +0.0 where not positive (the general path skips those),
    /// and are the output terms' strengths W_k; [`MaxMinOutput::centroid`] then forms the
    /// max-min aggregate inside the centroid's sums, which is the general path's aggregate and
    /// centroid because every operand is +0.0 or positive (the output degrees on the positive
    /// universe are, checked at construction).
    #[inline]
    pub fn alpha_lanes<const L: usize>(&self, r: [f64; L]) -> [f64; L] {
        let mut out = [0.0; L];
        for start in (0..L).step_by(LANES) {
            let lane = |l: usize| r.get(start + l).map_or(0.0, |&r| input_of(r));
            let alpha = alpha_kernel(self, F64x4::from_fn(lane));
            for (l, o) in out.iter_mut().enumerate().skip(start).take(LANES) {
                *o = alpha.0[l - start];
            }
        }
        out
    }

    /// [`alpha`](Self::alpha) by the general path (the reference of the lanes): the three input
    /// terms fuzzified, the fired output terms clipped into a buffer, its centroid.
    pub fn alpha_general(&self, r: f64) -> f64 {
        let r = input_of(r);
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

/// The input the terms see for r: |r|, and 1 (the middle term's peak, so the middle of the
/// output universe) for NaN.
#[inline]
fn input_of(r: f64) -> f64 {
    if r.is_nan() {
        1.0
    } else {
        r.abs()
    }
}

/// [`FuzzySupervisor::alpha_lanes`] on one vector of inputs (not NaN, ≥ 0), compiled for the
/// CPU's widest instruction set.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.1"))]
fn alpha_kernel(s: &FuzzySupervisor, r: F64x4) -> F64x4 {
    let mut w = [F64x4::splat(0.0); MAX_TERMS];
    for (w, t) in w.iter_mut().zip(&s.input_lanes) {
        *w = positive_part(t.degree(r));
    }
    s.output_lanes.centroid(&w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Inputs at and beside the input terms' breakpoints 0, 1, 2 (and midpoints), at ±0, ±∞,
    /// huge, NaN, tiny.
    fn edges() -> Vec<f64> {
        let mut r =
            vec![f64::INFINITY, f64::NEG_INFINITY, f64::MAX, f64::MIN, f64::NAN, 1e-300, -1e-300, -0.0];
        for p in [0.0, 0.5, 1.0, 1.5, 2.0, 3.0, -1.0, -2.0] {
            r.extend([p, f64::next_down(p), f64::next_up(p)]);
        }
        r
    }

    fn supervisors() -> Vec<FuzzySupervisor> {
        [(0.5, 1.5), (0.1, 10.0), (1.0, 1.0 + 1e-9), (2.0, 3.0)]
            .iter()
            .map(|&(lo, hi)| FuzzySupervisor::new(lo, hi).unwrap())
            .collect()
    }

    #[test]
    fn lanes_give_the_general_bits_at_the_edges() {
        for s in supervisors() {
            for r in edges() {
                assert_eq!(s.alpha(r).to_bits(), s.alpha_general(r).to_bits(), "r {r:e}");
            }
            let rs: [f64; 7] = std::array::from_fn(|k| edges()[3 * k + 1]);
            for (a, &r) in s.alpha_lanes(rs).iter().zip(&rs) {
                assert_eq!(a.to_bits(), s.alpha_general(r).to_bits(), "r {r:e}");
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]

        #[test]
        fn lanes_give_the_general_bits(
            r in prop::array::uniform3(prop_oneof![-3.0..3.0f64, prop::sample::select(edges())]),
            which in 0usize..4,
        ) {
            let s = &supervisors()[which];
            let alpha = s.alpha_lanes(r);
            for (a, &r) in alpha.iter().zip(&r) {
                prop_assert_eq!(a.to_bits(), s.alpha_general(r).to_bits(), "r {:e}", r);
            }
        }
    }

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
