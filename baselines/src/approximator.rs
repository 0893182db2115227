//! Adaptive fuzzy approximator f̂ = θᵀζ(x) of the lumped uncertainty of one axis (paper eqs.
//! 37, 42–44, 54).
//!
//! The input x = (x₁, x₂) (normalized error and error rate) is fuzzified by n evenly spaced
//! triangular terms per component (peaks at −1, …, 1, shoulders beyond, the
//! [`LinguisticVariable::evenly_spaced`] terms of the fuzzy engine), giving n² rules
//! "IF x₁ is A_a AND x₂ is B_b THEN f = θ_ab". The fuzzy basis functions are the normalized
//! firing strengths with the product AND,
//!
//! ```text
//! ζ_ab(x) = μ_a(x₁)·μ_b(x₂) / Σ_cd μ_c(x₁)·μ_d(x₂)
//! ```
//!
//! (at most four are non-zero; Σ ζ = 1), and the estimate is f̂ = Σ θ_ab ζ_ab. The adaptation law
//! θ̇ = γ·s·ζ − σ·θ is integrated by explicit Euler over one control period and projected onto the
//! box |θ_ab| ≤ θ_max, so θ stays bounded whatever s does.

use env_core::error::ConfigError;

use crate::fuzzy::{LinguisticVariable, MAX_TERMS};

/// Labels of the basis terms (up to [`MAX_TERMS`]).
const TERM_LABELS: [&str; MAX_TERMS] =
    ["T0", "T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8", "T9", "T10", "T11", "T12", "T13", "T14", "T15"];

/// θᵀζ(x) over an n × n grid of triangular terms, with its adaptation.
#[derive(Clone, Debug, PartialEq)]
pub struct FuzzyApproximator {
    terms: LinguisticVariable,
    n: usize,
    theta: Vec<f64>,
}

impl FuzzyApproximator {
    /// An approximator with `n` terms per input (2 to [`MAX_TERMS`], field `basis_terms`) and θ = 0.
    pub fn new(n: usize) -> Result<Self, ConfigError> {
        if !(2..=MAX_TERMS).contains(&n) {
            return Err(ConfigError::new("basis_terms", n, format!("an integer in [2, {MAX_TERMS}]")));
        }
        let terms = LinguisticVariable::evenly_spaced("x", &TERM_LABELS[..n], -1.0, 1.0, true)?;
        Ok(Self { terms, n, theta: vec![0.0; n * n] })
    }

    /// Terms per input.
    pub fn terms_per_input(&self) -> usize {
        self.n
    }

    /// The membership functions of one input (the same for both).
    pub fn terms(&self) -> &LinguisticVariable {
        &self.terms
    }

    /// The consequents θ, row-major (θ_ab at `a·n + b`), N·m.
    pub fn theta(&self) -> &[f64] {
        &self.theta
    }

    /// Largest |θ_ab|, N·m.
    pub fn theta_max_abs(&self) -> f64 {
        self.theta.iter().fold(0.0f64, |m, t| m.max(t.abs()))
    }

    /// Sets θ = 0.
    pub fn reset(&mut self) {
        self.theta.iter_mut().for_each(|t| *t = 0.0);
    }

    /// The basis functions at (x₁, x₂) that can be non-zero: four `(index, ζ)` pairs (the two
    /// neighbouring terms per input; some weights may be 0), returned count 4, or 0 for a
    /// non-finite input.
    ///
    /// For evenly spaced triangles with shoulders the degrees have a closed form: with
    /// f = (clamp(x, −1, 1) + 1)·(n − 1)/2, i = ⌊f⌋, the terms i and i + 1 have degrees 1 − (f − i)
    /// and f − i, all others 0 (checked against the fuzzification of [`terms`](Self::terms)).
    #[inline]
    pub fn basis(&self, x1: f64, x2: f64, out: &mut [(usize, f64); 4]) -> usize {
        if !(x1.is_finite() && x2.is_finite()) {
            return 0;
        }
        let (a, wa) = self.locate(x1);
        let (b, wb) = self.locate(x2);
        let n = self.n;
        *out = [
            (a * n + b, (1.0 - wa) * (1.0 - wb)),
            (a * n + b + 1, (1.0 - wa) * wb),
            ((a + 1) * n + b, wa * (1.0 - wb)),
            ((a + 1) * n + b + 1, wa * wb),
        ];
        4
    }

    /// Lower term index and the degree of the upper one for input x.
    #[inline]
    fn locate(&self, x: f64) -> (usize, f64) {
        let f = (x.clamp(-1.0, 1.0) + 1.0) * 0.5 * (self.n - 1) as f64;
        let i = (f as usize).min(self.n - 2);
        (i, f - i as f64)
    }

    /// The basis by the general definition ζ_ab = μ_a(x₁)μ_b(x₂)/ΣΣ μμ over all terms (reference
    /// for [`basis`](Self::basis); allocates).
    pub fn basis_reference(&self, x1: f64, x2: f64) -> Vec<f64> {
        let m1: Vec<f64> = (0..self.n).map(|k| self.terms.degree(k, x1)).collect();
        let m2: Vec<f64> = (0..self.n).map(|k| self.terms.degree(k, x2)).collect();
        let total: f64 = m1.iter().sum::<f64>() * m2.iter().sum::<f64>();
        m1.iter().flat_map(|a| m2.iter().map(move |b| a * b / total)).collect()
    }

    /// f̂ = θᵀζ for the basis `zeta` (from [`basis`](Self::basis)).
    #[inline]
    pub fn estimate(&self, zeta: &[(usize, f64)]) -> f64 {
        zeta.iter().map(|&(k, z)| self.theta[k] * z).sum()
    }

    /// One explicit-Euler step of θ̇ = γ·s·ζ − σ·θ over `dt_s`, then the projection |θ| ≤ θ_max.
    #[inline]
    pub fn adapt(
        &mut self,
        zeta: &[(usize, f64)],
        s: f64,
        gamma: f64,
        leakage: f64,
        theta_max: f64,
        dt_s: f64,
    ) {
        if !s.is_finite() {
            return;
        }
        if leakage > 0.0 {
            let keep = 1.0 - leakage * dt_s;
            self.theta.iter_mut().for_each(|t| *t *= keep);
        }
        for &(k, z) in zeta {
            self.theta[k] = (self.theta[k] + gamma * s * z * dt_s).clamp(-theta_max, theta_max);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_is_a_partition_of_unity() {
        let f = FuzzyApproximator::new(7).unwrap();
        let mut z = [(0, 0.0); 4];
        for n_terms in [2, 5, 7, 16] {
            let f = FuzzyApproximator::new(n_terms).unwrap();
            for k in 0..=400 {
                let x1 = -1.3 + 2.6 * k as f64 / 400.0;
                let x2 = 0.77 * x1 * x1 - 0.9 + 0.1 * (k % 7) as f64;
                let n = f.basis(x1, x2, &mut z);
                let sum: f64 = z[..n].iter().map(|p| p.1).sum();
                assert!((sum - 1.0).abs() < 1e-12, "{x1},{x2}: {sum}");
                let mut dense = vec![0.0; n_terms * n_terms];
                for &(i, w) in &z[..n] {
                    dense[i] += w;
                }
                let reference = f.basis_reference(x1, x2);
                for (d, r) in dense.iter().zip(&reference) {
                    assert!((d - r).abs() < 1e-12, "n = {n_terms} at ({x1}, {x2}): {d} vs {r}");
                }
            }
        }
        // At the origin only the centre rule fires.
        f.basis(0.0, 0.0, &mut z);
        assert!(z.contains(&(3 * 7 + 3, 1.0)));
        assert_eq!(f.basis(f64::NAN, 0.0, &mut z), 0);
    }

    #[test]
    fn adaptation_moves_towards_s_and_is_projected() {
        let mut f = FuzzyApproximator::new(5).unwrap();
        let mut z = [(0, 0.0); 4];
        let n = f.basis(0.3, -0.2, &mut z);
        for _ in 0..1000 {
            f.adapt(&z[..n], 1.0, 100.0, 0.0, 0.5, 1e-3);
        }
        assert!(f.estimate(&z[..n]) > 0.0);
        assert!(f.theta_max_abs() <= 0.5);
        f.reset();
        assert_eq!(f.theta_max_abs(), 0.0);
        assert!(FuzzyApproximator::new(1).is_err());
        assert_eq!(FuzzyApproximator::new(17).unwrap_err().field, "basis_terms");
    }
}
