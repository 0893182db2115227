//! Linguistic variables: named fuzzy terms over a universe of discourse `[min, max]`.
//!
//! Fuzzification (first step of paper eqs. 41–49) maps a crisp input `x` to the vector of
//! degrees `μ_k(x)`, one per term `k` (e.g. NB … PB).

use std::fmt;

use env_core::error::ConfigError;
use serde::{Deserialize, Serialize};

use super::membership::{MembershipFunction, MembershipFunctionRepr, Shoulder};
use super::{even_point, MAX_TERMS, SEVEN_TERM_NAMES};

/// A named fuzzy set of a linguistic variable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Term {
    /// Label, e.g. `"NB"`; unique within its variable.
    pub name: String,
    /// Its membership function.
    pub mf: MembershipFunction,
}

/// A linguistic variable: an ordered list of named terms (at most [`MAX_TERMS`]) over the
/// universe `[min, max]`.
///
/// The universe is informative for inputs (inputs outside it are *not* clamped; the terms decide,
/// and the outer terms of [`seven_terms`](Self::seven_terms) saturate) and defines the discretized
/// output universe of an output variable. Terms may extend beyond the universe.
///
/// Serialized as `{"name": "e", "min": -1, "max": 1, "terms": [{"name": "NB", "mf": {…}}, …]}`;
/// deserialization validates like [`new`](Self::new), naming e.g. `terms[2].mf.b`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LinguisticVariableRepr")]
pub struct LinguisticVariable {
    name: String,
    min: f64,
    max: f64,
    terms: Vec<Term>,
}

impl LinguisticVariable {
    /// Builds a variable; requires finite `min < max`, 1 to [`MAX_TERMS`] terms with non-empty,
    /// unique names and valid membership functions.
    pub fn new(name: impl Into<String>, min: f64, max: f64, terms: Vec<Term>) -> Result<Self, ConfigError> {
        let v = LinguisticVariable { name: name.into(), min, max, terms };
        v.validate()?;
        Ok(v)
    }

    /// The paper's seven terms NB, NM, NS, Z, PS, PM, PB for an **input**: evenly spaced
    /// triangles with peaks at −1, −2/3, −1/3, 0, 1/3, 2/3, 1 mapped onto `[min, max]`, each
    /// reaching 0 at its neighbours' peaks (so the degrees sum to 1 inside the universe), with a
    /// left shoulder on NB and a right shoulder on PB (degree 1 beyond the universe's ends).
    pub fn seven_terms(min: f64, max: f64) -> Result<Self, ConfigError> {
        Self::evenly_spaced("input", &SEVEN_TERM_NAMES, min, max, true)
    }

    /// The same seven terms for an **output**: plain triangles, NB and PB centred on the
    /// universe's ends (their outer halves fall outside the universe and are cut off by the
    /// discretization).
    pub fn seven_terms_output(min: f64, max: f64) -> Result<Self, ConfigError> {
        Self::evenly_spaced("output", &SEVEN_TERM_NAMES, min, max, false)
    }

    /// `names.len()` (≥ 2) evenly spaced triangles whose peaks divide `[min, max]` into equal
    /// parts, each reaching 0 at its neighbours' peaks; with `shoulders`, the first and last
    /// terms saturate outwards.
    ///
    /// Peaks are computed as `mid + half·(2k − (n−1))/(n−1)`, so a universe symmetric about 0
    /// gives exactly mirrored terms (needed for the engine's exact odd symmetry).
    pub fn evenly_spaced(
        name: impl Into<String>,
        names: &[&str],
        min: f64,
        max: f64,
        shoulders: bool,
    ) -> Result<Self, ConfigError> {
        check_universe(min, max)?;
        let n = names.len();
        if !(2..=MAX_TERMS).contains(&n) {
            return Err(ConfigError::new("terms", n, format!("2 to {MAX_TERMS} terms")));
        }
        let peak = |k: isize| even_point(min, max, n, k);
        let terms = names
            .iter()
            .enumerate()
            .map(|(k, term)| {
                let k = k as isize;
                let shoulder = match (shoulders, k) {
                    (true, 0) => Shoulder::Left,
                    (true, k) if k == n as isize - 1 => Shoulder::Right,
                    _ => Shoulder::None,
                };
                Term {
                    name: (*term).to_string(),
                    mf: MembershipFunction::Triangle { a: peak(k - 1), b: peak(k), c: peak(k + 1), shoulder },
                }
            })
            .collect();
        Self::new(name, min, max, terms)
    }

    /// The same variable with another name.
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// Checks the invariants of [`new`](Self::new); the error's field is relative to the
    /// variable (`min`, `terms[3].name`, `terms[0].mf.sigma`, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_universe(self.min, self.max)?;
        let n = self.terms.len();
        if !(1..=MAX_TERMS).contains(&n) {
            return Err(ConfigError::new("terms", n, format!("1 to {MAX_TERMS} terms")));
        }
        for (k, term) in self.terms.iter().enumerate() {
            if term.name.trim().is_empty() {
                return Err(ConfigError::new(
                    format!("terms[{k}].name"),
                    format!("{:?}", term.name),
                    "a non-empty label",
                ));
            }
            if self.terms[..k].iter().any(|t| t.name == term.name) {
                return Err(ConfigError::new(
                    format!("terms[{k}].name"),
                    format!("{:?}", term.name),
                    "a label not used by another term of the variable",
                ));
            }
            term.mf.validate().map_err(|e| e.within(&format!("terms[{k}].mf")))?;
        }
        Ok(())
    }

    /// Variable name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Lower end of the universe.
    pub fn min(&self) -> f64 {
        self.min
    }

    /// Upper end of the universe.
    pub fn max(&self) -> f64 {
        self.max
    }

    /// The terms, in order.
    pub fn terms(&self) -> &[Term] {
        &self.terms
    }

    /// Number of terms.
    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// Always `false` (a valid variable has at least one term).
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Index of the term labelled `name`.
    pub fn term_index(&self, name: &str) -> Option<usize> {
        self.terms.iter().position(|t| t.name == name)
    }

    /// Degree `μ_k(x)` of term `k` (panics if `k` is out of range).
    pub fn degree(&self, k: usize, x: f64) -> f64 {
        self.terms[k].mf.degree(x)
    }

    /// Fuzzification: writes `μ_k(x)` for every term into `out[..len()]` (no allocation).
    /// Panics if `out` is shorter than [`len`](Self::len).
    #[inline]
    pub fn fuzzify_into(&self, x: f64, out: &mut [f64]) {
        for (o, t) in out[..self.terms.len()].iter_mut().zip(&self.terms) {
            *o = t.mf.degree(x);
        }
    }

    /// Fuzzification as `(label, degree)` pairs, for inspection.
    pub fn fuzzify(&self, x: f64) -> Vec<(&str, f64)> {
        self.terms.iter().map(|t| (t.name.as_str(), t.mf.degree(x))).collect()
    }
}

fn check_universe(min: f64, max: f64) -> Result<(), ConfigError> {
    if !min.is_finite() {
        return Err(ConfigError::new("min", min, "a finite number"));
    }
    if !(max.is_finite() && max > min) {
        return Err(ConfigError::new("max", max, format!("finite, > min = {min}")));
    }
    Ok(())
}

impl fmt::Display for LinguisticVariable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} ∈ [{}, {}]", self.name, self.min, self.max)?;
        for t in &self.terms {
            writeln!(f, "  {:>4}: {}", t.name, t.mf)?;
        }
        Ok(())
    }
}

/// Unvalidated mirror used by deserialization.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LinguisticVariableRepr {
    #[serde(default)]
    name: String,
    min: f64,
    max: f64,
    terms: Vec<TermRepr>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct TermRepr {
    name: String,
    mf: MembershipFunctionRepr,
}

impl TryFrom<LinguisticVariableRepr> for LinguisticVariable {
    type Error = ConfigError;

    fn try_from(r: LinguisticVariableRepr) -> Result<Self, ConfigError> {
        let terms = r.terms.into_iter().map(|t| Term { name: t.name, mf: t.mf.unchecked() }).collect();
        LinguisticVariable::new(r.name, r.min, r.max, terms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f64 = 1e-12;

    #[test]
    fn seven_terms_are_evenly_spaced_with_shoulders() {
        let v = LinguisticVariable::seven_terms(-2.0, 2.0).unwrap();
        let names: Vec<&str> = v.terms().iter().map(|t| t.name.as_str()).collect();
        assert_eq!(names, SEVEN_TERM_NAMES);
        let peaks: Vec<f64> = v.terms().iter().map(|t| t.mf.peak()).collect();
        let expected = [-2.0, -4.0 / 3.0, -2.0 / 3.0, 0.0, 2.0 / 3.0, 4.0 / 3.0, 2.0];
        for (p, e) in peaks.iter().zip(expected) {
            assert!((p - e).abs() < EPS, "{peaks:?}");
        }
        // Shoulders saturate outside the universe; inner terms vanish there.
        assert_eq!(v.degree(0, -10.0), 1.0);
        assert_eq!(v.degree(6, 10.0), 1.0);
        assert_eq!(v.degree(1, -10.0), 0.0);
        // Partition of unity inside the universe.
        let mut mu = [0.0; 7];
        for k in 0..=400 {
            let x = -2.0 + 4.0 * k as f64 / 400.0;
            v.fuzzify_into(x, &mut mu);
            assert!((mu.iter().sum::<f64>() - 1.0).abs() < 1e-12, "x = {x}");
        }
        // Between NS and Z: x = −1/3 of the half width → 0.5 each.
        let f = v.fuzzify(-1.0 / 3.0);
        assert!((f[2].1 - 0.5).abs() < EPS && (f[3].1 - 0.5).abs() < EPS, "{f:?}");
        assert_eq!(v.term_index("PS"), Some(4));
        assert_eq!(v.term_index("XX"), None);
    }

    #[test]
    fn seven_terms_on_a_symmetric_universe_are_exactly_mirrored() {
        let v = LinguisticVariable::seven_terms(-1.0, 1.0).unwrap();
        for k in 0..7 {
            for i in 0..=600 {
                let x = -1.5 + 3.0 * i as f64 / 600.0;
                assert_eq!(v.degree(k, x), v.degree(6 - k, -x), "k {k} x {x}");
            }
        }
    }

    #[test]
    fn output_terms_have_no_shoulders() {
        let v = LinguisticVariable::seven_terms_output(-1.0, 1.0).unwrap();
        assert_eq!(v.degree(0, -1.0), 1.0);
        assert!((v.degree(0, -7.0 / 6.0) - 0.5).abs() < EPS);
        assert_eq!(v.degree(6, 2.0), 0.0);
    }

    #[test]
    fn validation_names_the_field() {
        assert_eq!(LinguisticVariable::seven_terms(1.0, 1.0).unwrap_err().field, "max");
        assert_eq!(LinguisticVariable::seven_terms(f64::NAN, 1.0).unwrap_err().field, "min");
        let mf = MembershipFunction::triangle(-1.0, 0.0, 1.0).unwrap();
        let t = |n: &str| Term { name: n.to_string(), mf };
        let dup = LinguisticVariable::new("e", -1.0, 1.0, vec![t("A"), t("A")]);
        assert_eq!(dup.unwrap_err().field, "terms[1].name");
        let empty = LinguisticVariable::new("e", -1.0, 1.0, vec![t(" ")]);
        assert_eq!(empty.unwrap_err().field, "terms[0].name");
        assert_eq!(LinguisticVariable::new("e", -1.0, 1.0, vec![]).unwrap_err().field, "terms");
        let bad = Term { name: "B".into(), mf: MembershipFunction::Gaussian { mean: 0.0, sigma: -1.0 } };
        let err = LinguisticVariable::new("e", -1.0, 1.0, vec![t("A"), bad]).unwrap_err();
        assert_eq!(err.field, "terms[1].mf.sigma");
        let many: Vec<&str> = vec!["T"; MAX_TERMS + 1];
        let err = LinguisticVariable::evenly_spaced("e", &many, -1.0, 1.0, false).unwrap_err();
        assert_eq!(err.field, "terms");
    }

    #[test]
    fn serde_round_trip_and_validated_deserialization() {
        let v = LinguisticVariable::seven_terms(-1.0, 1.0).unwrap().with_name("e");
        let json = serde_json::to_string(&v).unwrap();
        let back: LinguisticVariable = serde_json::from_str(&json).unwrap();
        assert_eq!(back, v);
        let bad = r#"{"name":"e","min":-1,"max":1,"terms":[
            {"name":"N","mf":{"type":"triangle","a":-2,"b":-1,"c":0}},
            {"name":"P","mf":{"type":"triangle","a":0,"b":2,"c":1}}]}"#;
        let err = serde_json::from_str::<LinguisticVariable>(bad).unwrap_err();
        assert!(err.to_string().contains("`terms[1].mf.c`"), "{err}");
    }
}
