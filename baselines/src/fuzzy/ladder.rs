//! Sparse fuzzification of a *ladder* of terms: at most two neighbouring terms are non-zero at any
//! input, and comparisons with the peaks tell which.
//!
//! A linguistic variable is a ladder when its `n ≥ 2` terms are triangles `(a_k, b_k, c_k)` whose
//! peaks strictly increase, `b_0 < b_1 < … < b_{n−1}`, and whose supports stay between the
//! neighbours' peaks,
//!
//! ```text
//! a_k ≥ b_{k−1}  (k ≥ 1),        c_k ≤ b_{k+1}  (k ≤ n − 2),
//! ```
//!
//! with shoulders only outwards (a left shoulder on term 0, a right shoulder on term `n − 1`).
//! The evenly spaced terms of [`LinguisticVariable::evenly_spaced`] (the paper's seven terms) are
//! ladders, with `a_k = b_{k−1}` and `c_k = b_{k+1}` exactly.
//!
//! **Which terms can fire.** With `i = #{k ∈ 1 ..= n−2 : b_k ≤ x}` (so `b_k ≤ x` for
//! `1 ≤ k ≤ i` and `x < b_k` for `i < k ≤ n − 2`, the peaks being sorted), every term other
//! than `i` and `i + 1` has a degree that is not positive at `x`:
//!
//! * `k ≥ i + 2`: `x < b_{i+1} ≤ b_{k−1} ≤ a_k`, so `x < a_k` and the degree is the literal 0
//!   (no shoulder: a left one sits on term 0 only);
//! * `k ≤ i − 1`: `x ≥ b_i ≥ b_{k+1} ≥ c_k`; for `x > c_k` the degree is the literal 0, and
//!   `x = c_k` gives `(c_k − x)/(c_k − b_k)`, a zero (of either sign): `c_k ≥ b_{k+1} > b_k`, so
//!   the right edge is not vertical (no shoulder: a right one sits on term `n − 1` only).
//!
//! For `x < b_1`, `i = 0`; for `x ≥ b_{n−2}`, `i = n − 2`; ±∞ fall into these, and a NaN input
//! gives `i = 0` (every degree at NaN is NaN, not positive either). The two candidates are
//! evaluated with [`MembershipFunction::degree`] itself, so a consumer that, like the engine's
//! rules, uses only the positive degrees sees exactly what the general fuzzification gives it.

use super::membership::{MembershipFunction, Shoulder};
use super::variable::LinguisticVariable;
use super::MAX_TERMS;

/// The terms of a ladder variable, for [`fuzzify_pair`](Self::fuzzify_pair).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TermLadder {
    /// Number of terms `n`, 2 to [`MAX_TERMS`].
    len: usize,
    /// The interior peaks `b_1 … b_{n−2}` in slots `0 … n−3` (the rest unused).
    rungs: [f64; MAX_TERMS],
    /// The terms' membership functions (slots `n …` repeat the last, unused).
    mfs: [MembershipFunction; MAX_TERMS],
}

impl TermLadder {
    /// The ladder of `var`, or `None` when its terms are not a ladder (see the module docs).
    pub fn of(var: &LinguisticVariable) -> Option<Self> {
        let terms = var.terms();
        let n = terms.len();
        if !(2..=MAX_TERMS).contains(&n) {
            return None;
        }
        let mut abc = [(0.0, 0.0, 0.0); MAX_TERMS];
        for (k, term) in terms.iter().enumerate() {
            let MembershipFunction::Triangle { a, b, c, shoulder } = term.mf else {
                return None;
            };
            let outward = match shoulder {
                Shoulder::None => true,
                Shoulder::Left => k == 0,
                Shoulder::Right => k == n - 1,
            };
            if !outward {
                return None;
            }
            abc[k] = (a, b, c);
        }
        // Rising peaks, each support between the neighbours' peaks.
        let fits = abc[..n].windows(2).all(|w| {
            let ((_, b0, c0), (a1, b1, _)) = (w[0], w[1]);
            b1 > b0 && c0 <= b1 && a1 >= b0
        });
        if !fits {
            return None;
        }
        let rungs = std::array::from_fn(|k| abc[(k + 1).min(n - 1)].1);
        let mfs = std::array::from_fn(|k| terms[k.min(n - 1)].mf);
        Some(Self { len: n, rungs, mfs })
    }

    /// Number of terms.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always `false` (a ladder has at least two terms).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The lower of the two terms that can be non-zero at `x`:
    /// `i = #{k ∈ 1 ..= n−2 : b_k ≤ x}`, in `0 ..= n − 2`.
    #[inline]
    pub fn locate(&self, x: f64) -> usize {
        self.rungs[..self.len - 2].iter().map(|&b| usize::from(b <= x)).sum()
    }

    /// `(i, [μ_i(x), μ_{i+1}(x)])` with `i` = [`locate`](Self::locate)`(x)`: the only terms whose
    /// degree at `x` can be positive, by [`MembershipFunction::degree`].
    #[inline]
    pub fn fuzzify_pair(&self, x: f64) -> (usize, [f64; 2]) {
        let i = self.locate(x);
        (i, [self.mfs[i].degree(x), self.mfs[i + 1].degree(x)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuzzy::Term;
    use proptest::prelude::*;

    fn var(mfs: &[MembershipFunction]) -> LinguisticVariable {
        let terms = mfs.iter().enumerate().map(|(k, &mf)| Term { name: format!("T{k}"), mf }).collect();
        LinguisticVariable::new("x", -1.0, 1.0, terms).unwrap()
    }

    fn t(a: f64, b: f64, c: f64) -> MembershipFunction {
        MembershipFunction::triangle(a, b, c).unwrap()
    }

    #[test]
    fn evenly_spaced_variables_are_ladders() {
        for n in 2..=MAX_TERMS {
            let names: Vec<String> = (0..n).map(|k| format!("T{k}")).collect();
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            for shoulders in [true, false] {
                let v = LinguisticVariable::evenly_spaced("x", &names, -0.7, 2.3, shoulders).unwrap();
                assert_eq!(TermLadder::of(&v).map(|l| l.len()), Some(n), "n {n}");
            }
        }
    }

    #[test]
    fn other_variables_are_not_ladders() {
        let sh = |a, b, c, s| MembershipFunction::triangle_with_shoulder(a, b, c, s).unwrap();
        assert!(TermLadder::of(&var(&[t(-2.0, -1.0, 0.0), t(-1.0, 0.0, 1.0), t(0.0, 1.0, 2.0)])).is_some());
        // Narrower supports are fine.
        assert!(TermLadder::of(&var(&[t(-2.0, -1.0, -0.5), t(-0.5, 0.0, 0.5), t(0.5, 1.0, 2.0)])).is_some());
        // One defect at a time.
        let not = |mfs: &[MembershipFunction]| assert!(TermLadder::of(&var(mfs)).is_none(), "{mfs:?}");
        not(&[t(-1.0, 0.0, 1.0)]); // one term
        not(&[t(-2.0, -1.0, 0.5), t(-1.0, 0.0, 1.0), t(0.0, 1.0, 2.0)]); // c_0 beyond b_1
        not(&[t(-2.0, -1.0, 0.0), t(-1.0, 0.0, 1.0), t(-0.5, 1.0, 2.0)]); // a_2 before b_1
        not(&[t(-2.0, -1.0, 0.0), t(-1.0, 1.0, 1.5), t(0.0, 1.0, 2.0)]); // equal peaks
        not(&[t(-2.0, -1.0, 0.0), sh(-1.0, 0.0, 1.0, Shoulder::Left), t(0.0, 1.0, 2.0)]); // inward
        not(&[sh(-2.0, -1.0, 0.0, Shoulder::Right), t(-1.0, 0.0, 1.0), t(0.0, 1.0, 2.0)]); // inward
        let g = MembershipFunction::gaussian(0.0, 0.5).unwrap();
        not(&[t(-2.0, -1.0, 0.0), g, t(0.0, 1.0, 2.0)]);
        let trap = MembershipFunction::trapezoid(-1.0, 0.0, 0.0, 1.0).unwrap();
        not(&[t(-2.0, -1.0, 0.0), trap, t(0.0, 1.0, 2.0)]);
    }

    /// The pair holds every positive degree with the general bits; the other terms have none.
    fn check_pair(v: &LinguisticVariable, x: f64) -> Result<(), TestCaseError> {
        let l = TermLadder::of(v).expect("a ladder");
        let (i, pair) = l.fuzzify_pair(x);
        prop_assert!(i + 1 < v.len());
        for k in 0..v.len() {
            let d = v.degree(k, x);
            if k == i || k == i + 1 {
                prop_assert_eq!(d.to_bits(), pair[k - i].to_bits(), "x {} k {}", x, k);
            } else {
                let positive = d > 0.0;
                prop_assert!(!positive, "x {}: term {} has {} outside ({}, {})", x, k, d, i, i + 1);
            }
        }
        Ok(())
    }

    /// Ladders: evenly spaced with and without shoulders (2 to 16 terms, various universes), and
    /// with supports narrower than the neighbours' peaks.
    fn ladders() -> impl Strategy<Value = LinguisticVariable> {
        let names: Vec<String> = (0..MAX_TERMS).map(|k| format!("T{k}")).collect();
        let even =
            (2..=MAX_TERMS, -3.0..1.0f64, 0.1..4.0f64, any::<bool>()).prop_map(move |(n, lo, w, sh)| {
                let names: Vec<&str> = names[..n].iter().map(String::as_str).collect();
                LinguisticVariable::evenly_spaced("x", &names, lo, lo + w, sh).unwrap()
            });
        let narrow = prop::collection::vec((0.0..1.0f64, 0.0..1.0f64), 2..8).prop_map(|shrink| {
            let n = shrink.len();
            let peak = |k: usize| k as f64 - 1.0;
            let mfs: Vec<MembershipFunction> = shrink
                .iter()
                .enumerate()
                .map(|(k, &(l, r))| {
                    let b = peak(k);
                    let a = if k == 0 { b - 1.0 } else { b - 1.0 + 0.9 * l };
                    let c = if k == n - 1 { b + 1.0 } else { b + 1.0 - 0.9 * r };
                    t(a, b, c)
                })
                .collect();
            var(&mfs)
        });
        prop_oneof![even, narrow]
    }

    /// Inputs at and beside the terms' breakpoints, at ±0, ±∞, huge, NaN, and anywhere.
    fn inputs(v: &LinguisticVariable) -> Vec<f64> {
        let mut xs: Vec<f64> = (0..=400).map(|k| -6.0 + 12.0 * k as f64 / 400.0).collect();
        for term in v.terms() {
            if let MembershipFunction::Triangle { a, b, c, .. } = term.mf {
                xs.extend([a, b, c].iter().flat_map(|&p| [p, p.next_down(), p.next_up()]));
            }
        }
        xs.extend([0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, f64::MIN, f64::NAN]);
        xs
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        #[test]
        fn the_pair_holds_every_positive_degree(v in ladders(), extra in -10.0..10.0f64) {
            for x in inputs(&v).into_iter().chain([extra]) {
                check_pair(&v, x)?;
            }
        }
    }

    #[test]
    fn the_paper_terms_pair_at_their_peaks() {
        let v = LinguisticVariable::seven_terms(-1.0, 1.0).unwrap();
        let l = TermLadder::of(&v).unwrap();
        // At a peak b_k (1 ≤ k ≤ 5) the pair is (k, k + 1) with degrees (1, 0).
        for k in 1..6 {
            let b = v.terms()[k].mf.peak();
            assert_eq!(l.fuzzify_pair(b), (k, [1.0, 0.0]), "peak {k}");
        }
        assert_eq!(l.fuzzify_pair(-5.0), (0, [1.0, 0.0]));
        assert_eq!(l.fuzzify_pair(5.0), (5, [0.0, 1.0]));
    }
}
