//! Membership functions μ(x) ∈ [0, 1] of single fuzzy sets.
//!
//! Three shapes are provided, each with a validated constructor:
//!
//! | shape | parameters | degree |
//! |---|---|---|
//! | triangle | `a ≤ b ≤ c`, `a < c` | `(x−a)/(b−a)` on `[a, b]`, `(c−x)/(c−b)` on `[b, c]`, 0 outside |
//! | trapezoid | `a ≤ b ≤ c ≤ d`, `a < d` | `(x−a)/(b−a)` on `[a, b]`, 1 on `[b, c]`, `(d−x)/(d−c)` on `[c, d]`, 0 outside |
//! | Gaussian | `mean`, `sigma > 0` | `exp(−½((x−mean)/sigma)²)` |
//!
//! A triangle may carry a [`Shoulder`]: a *left* shoulder holds the degree at 1 for every
//! `x ≤ b` (the outer term NB of an input saturates for inputs below its peak), a *right*
//! shoulder holds it at 1 for every `x ≥ b` (PB). A vertical edge (`a = b` or `b = c`) is allowed;
//! the degree at the edge itself is 1.
//!
//! A NaN input gives a NaN degree; ±∞ gives the limit (0, or 1 on a shoulder's saturated side).

use std::fmt;

use env_core::error::ConfigError;
use serde::{Deserialize, Serialize};

/// Saturated side of a triangular membership function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shoulder {
    /// An ordinary triangle.
    #[default]
    None,
    /// Degree 1 for every `x ≤ b` (left foot `a` unused).
    Left,
    /// Degree 1 for every `x ≥ b` (right foot `c` unused).
    Right,
}

impl Shoulder {
    /// `true` for [`Shoulder::None`] (used to keep serialized sets short).
    pub fn is_none(&self) -> bool {
        matches!(self, Shoulder::None)
    }
}

/// A membership function of one fuzzy set.
///
/// Serialized with an internal tag, e.g. `{"type": "triangle", "a": -1, "b": 0, "c": 1}`,
/// `{"type": "triangle", "a": -1.333, "b": -1, "c": -0.667, "shoulder": "left"}`,
/// `{"type": "trapezoid", "a": 0, "b": 1, "c": 2, "d": 3}`,
/// `{"type": "gaussian", "mean": 0, "sigma": 0.2}`. Deserialization validates the parameters.
///
/// The variants are public for pattern matching; build them with the validated constructors
/// ([`triangle`](Self::triangle), [`trapezoid`](Self::trapezoid), [`gaussian`](Self::gaussian), …)
/// or check a hand-built one with [`validate`](Self::validate). [`degree`](Self::degree) never
/// divides by zero, even on an unvalidated value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", try_from = "MembershipFunctionRepr")]
pub enum MembershipFunction {
    /// Triangle with feet `a`, `c` and peak `b`, optionally saturated on one side.
    Triangle {
        /// Left foot (degree 0).
        a: f64,
        /// Peak (degree 1).
        b: f64,
        /// Right foot (degree 0).
        c: f64,
        /// Saturated side, if any.
        #[serde(default, skip_serializing_if = "Shoulder::is_none")]
        shoulder: Shoulder,
    },
    /// Trapezoid with feet `a`, `d` and plateau `[b, c]`.
    Trapezoid {
        /// Left foot (degree 0).
        a: f64,
        /// Start of the plateau (degree 1).
        b: f64,
        /// End of the plateau (degree 1).
        c: f64,
        /// Right foot (degree 0).
        d: f64,
    },
    /// Gaussian bell `exp(−½((x−mean)/sigma)²)`.
    Gaussian {
        /// Centre (degree 1).
        mean: f64,
        /// Standard deviation, `> 0`.
        sigma: f64,
    },
}

impl MembershipFunction {
    /// Triangle with feet `a`, `c` and peak `b`; requires finite `a ≤ b ≤ c`, `a < c`.
    pub fn triangle(a: f64, b: f64, c: f64) -> Result<Self, ConfigError> {
        Self::triangle_with_shoulder(a, b, c, Shoulder::None)
    }

    /// Triangle with an optional saturated side (see [`Shoulder`]).
    pub fn triangle_with_shoulder(a: f64, b: f64, c: f64, shoulder: Shoulder) -> Result<Self, ConfigError> {
        let mf = MembershipFunction::Triangle { a, b, c, shoulder };
        mf.validate()?;
        Ok(mf)
    }

    /// Left shoulder: degree 1 for `x ≤ b`, falling linearly to 0 at `c`.
    ///
    /// The (unused) left foot is placed symmetrically at `2b − c`, so that removing the shoulder
    /// gives a symmetric triangle.
    pub fn left_shoulder(b: f64, c: f64) -> Result<Self, ConfigError> {
        Self::triangle_with_shoulder(2.0 * b - c, b, c, Shoulder::Left)
    }

    /// Right shoulder: degree 0 at `a`, rising linearly to 1 at `b` and staying at 1 beyond.
    ///
    /// The (unused) right foot is placed symmetrically at `2b − a`.
    pub fn right_shoulder(a: f64, b: f64) -> Result<Self, ConfigError> {
        Self::triangle_with_shoulder(a, b, 2.0 * b - a, Shoulder::Right)
    }

    /// Trapezoid with feet `a`, `d` and plateau `[b, c]`; requires finite `a ≤ b ≤ c ≤ d`, `a < d`.
    pub fn trapezoid(a: f64, b: f64, c: f64, d: f64) -> Result<Self, ConfigError> {
        let mf = MembershipFunction::Trapezoid { a, b, c, d };
        mf.validate()?;
        Ok(mf)
    }

    /// Gaussian bell; requires a finite `mean` and a finite `sigma > 0`.
    pub fn gaussian(mean: f64, sigma: f64) -> Result<Self, ConfigError> {
        let mf = MembershipFunction::Gaussian { mean, sigma };
        mf.validate()?;
        Ok(mf)
    }

    /// Checks the parameters; the error names the offending parameter (`a`, `b`, `sigma`, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
            if v.is_finite() {
                Ok(())
            } else {
                Err(ConfigError::new(field, v, "a finite number"))
            }
        }
        fn ordered(field: &str, v: f64, prev_name: &str, prev: f64) -> Result<(), ConfigError> {
            if v >= prev {
                Ok(())
            } else {
                Err(ConfigError::new(field, v, format!(">= {prev_name} = {prev}")))
            }
        }
        fn wide(field: &str, v: f64, first_name: &str, first: f64) -> Result<(), ConfigError> {
            if v > first {
                Ok(())
            } else {
                Err(ConfigError::new(field, v, format!("> {first_name} = {first} (non-empty support)")))
            }
        }
        match *self {
            MembershipFunction::Triangle { a, b, c, .. } => {
                finite("a", a)?;
                finite("b", b)?;
                finite("c", c)?;
                ordered("b", b, "a", a)?;
                ordered("c", c, "b", b)?;
                wide("c", c, "a", a)
            }
            MembershipFunction::Trapezoid { a, b, c, d } => {
                finite("a", a)?;
                finite("b", b)?;
                finite("c", c)?;
                finite("d", d)?;
                ordered("b", b, "a", a)?;
                ordered("c", c, "b", b)?;
                ordered("d", d, "c", c)?;
                wide("d", d, "a", a)
            }
            MembershipFunction::Gaussian { mean, sigma } => {
                finite("mean", mean)?;
                if sigma.is_finite() && sigma > 0.0 {
                    Ok(())
                } else {
                    Err(ConfigError::new("sigma", sigma, "finite, > 0"))
                }
            }
        }
    }

    /// Membership degree μ(x) ∈ [0, 1] (NaN for a NaN input).
    #[inline]
    pub fn degree(&self, x: f64) -> f64 {
        match *self {
            MembershipFunction::Triangle { a, b, c, shoulder } => match shoulder {
                Shoulder::Left if x <= b => 1.0,
                Shoulder::Right if x >= b => 1.0,
                _ => trapezoid_degree(x, a, b, b, c),
            },
            MembershipFunction::Trapezoid { a, b, c, d } => trapezoid_degree(x, a, b, c, d),
            MembershipFunction::Gaussian { mean, sigma } => {
                let z = (x - mean) / sigma;
                (-0.5 * z * z).exp()
            }
        }
    }

    /// The point of maximal degree (the peak, the plateau's midpoint or the mean); for a
    /// shoulder, its peak `b`.
    pub fn peak(&self) -> f64 {
        match *self {
            MembershipFunction::Triangle { b, .. } => b,
            MembershipFunction::Trapezoid { b, c, .. } => 0.5 * (b + c),
            MembershipFunction::Gaussian { mean, .. } => mean,
        }
    }
}

/// Piecewise-linear trapezoid; a triangle is `b = c`. Written so that no branch divides by a zero
/// width: `x < b` and `x ≥ a` imply `b > a`, and `x > c` and `x ≤ d` imply `d > c`.
#[inline]
fn trapezoid_degree(x: f64, a: f64, b: f64, c: f64, d: f64) -> f64 {
    if x.is_nan() {
        f64::NAN
    } else if x < a || x > d {
        0.0
    } else if x < b {
        (x - a) / (b - a)
    } else if x <= c {
        1.0
    } else {
        (d - x) / (d - c)
    }
}

impl fmt::Display for MembershipFunction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            MembershipFunction::Triangle { a, b, c, shoulder } => match shoulder {
                Shoulder::None => write!(f, "triangle({a:.4}, {b:.4}, {c:.4})"),
                Shoulder::Left => write!(f, "left_shoulder(≤{b:.4} → 1, {c:.4})"),
                Shoulder::Right => write!(f, "right_shoulder({a:.4}, ≥{b:.4} → 1)"),
            },
            MembershipFunction::Trapezoid { a, b, c, d } => {
                write!(f, "trapezoid({a:.4}, {b:.4}, {c:.4}, {d:.4})")
            }
            MembershipFunction::Gaussian { mean, sigma } => {
                write!(f, "gaussian(mean {mean:.4}, sigma {sigma:.4})")
            }
        }
    }
}

/// Unvalidated mirror of [`MembershipFunction`] used by deserialization (the enclosing
/// linguistic variable validates it with the full field path).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub(crate) enum MembershipFunctionRepr {
    Triangle {
        a: f64,
        b: f64,
        c: f64,
        #[serde(default)]
        shoulder: Shoulder,
    },
    Trapezoid {
        a: f64,
        b: f64,
        c: f64,
        d: f64,
    },
    Gaussian {
        mean: f64,
        sigma: f64,
    },
}

impl MembershipFunctionRepr {
    /// The same set, not yet validated.
    pub(crate) fn unchecked(self) -> MembershipFunction {
        match self {
            MembershipFunctionRepr::Triangle { a, b, c, shoulder } => {
                MembershipFunction::Triangle { a, b, c, shoulder }
            }
            MembershipFunctionRepr::Trapezoid { a, b, c, d } => MembershipFunction::Trapezoid { a, b, c, d },
            MembershipFunctionRepr::Gaussian { mean, sigma } => MembershipFunction::Gaussian { mean, sigma },
        }
    }
}

impl TryFrom<MembershipFunctionRepr> for MembershipFunction {
    type Error = ConfigError;

    fn try_from(repr: MembershipFunctionRepr) -> Result<Self, ConfigError> {
        let mf = repr.unchecked();
        mf.validate()?;
        Ok(mf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f64 = 1e-12;

    #[test]
    fn triangle_degrees_at_known_points() {
        let t = MembershipFunction::triangle(-1.0, 0.0, 2.0).unwrap();
        assert_eq!(t.degree(-2.0), 0.0);
        assert_eq!(t.degree(-1.0), 0.0);
        assert!((t.degree(-0.5) - 0.5).abs() < EPS);
        assert_eq!(t.degree(0.0), 1.0);
        assert!((t.degree(1.0) - 0.5).abs() < EPS);
        assert!((t.degree(1.5) - 0.25).abs() < EPS);
        assert_eq!(t.degree(2.0), 0.0);
        assert_eq!(t.degree(3.0), 0.0);
        assert_eq!(t.degree(f64::INFINITY), 0.0);
        assert!(t.degree(f64::NAN).is_nan());
        assert_eq!(t.peak(), 0.0);
    }

    #[test]
    fn right_angle_triangle_has_degree_one_at_its_vertical_edge() {
        let t = MembershipFunction::triangle(0.0, 0.0, 1.0).unwrap();
        assert_eq!(t.degree(0.0), 1.0);
        assert_eq!(t.degree(-1e-9), 0.0);
        assert!((t.degree(0.25) - 0.75).abs() < EPS);
    }

    #[test]
    fn shoulders_saturate_beyond_the_peak() {
        let nb = MembershipFunction::left_shoulder(-1.0, -2.0 / 3.0).unwrap();
        assert_eq!(nb.degree(-5.0), 1.0);
        assert_eq!(nb.degree(f64::NEG_INFINITY), 1.0);
        assert_eq!(nb.degree(-1.0), 1.0);
        assert!((nb.degree(-5.0 / 6.0) - 0.5).abs() < EPS);
        assert_eq!(nb.degree(-0.5), 0.0);
        match nb {
            MembershipFunction::Triangle { a, b, c, shoulder } => {
                assert!((a + 4.0 / 3.0).abs() < EPS && b == -1.0 && c == -2.0 / 3.0);
                assert_eq!(shoulder, Shoulder::Left);
            }
            other => panic!("{other:?}"),
        }

        let pb = MembershipFunction::right_shoulder(2.0 / 3.0, 1.0).unwrap();
        assert_eq!(pb.degree(5.0), 1.0);
        assert_eq!(pb.degree(1.0), 1.0);
        assert!((pb.degree(5.0 / 6.0) - 0.5).abs() < EPS);
        assert_eq!(pb.degree(0.0), 0.0);
    }

    #[test]
    fn trapezoid_degrees_at_known_points() {
        let t = MembershipFunction::trapezoid(0.0, 1.0, 3.0, 5.0).unwrap();
        assert_eq!(t.degree(-0.1), 0.0);
        assert_eq!(t.degree(0.0), 0.0);
        assert!((t.degree(0.25) - 0.25).abs() < EPS);
        assert_eq!(t.degree(1.0), 1.0);
        assert_eq!(t.degree(2.0), 1.0);
        assert_eq!(t.degree(3.0), 1.0);
        assert!((t.degree(4.5) - 0.25).abs() < EPS);
        assert_eq!(t.degree(5.0), 0.0);
        assert_eq!(t.degree(6.0), 0.0);
        assert_eq!(t.peak(), 2.0);
        // A trapezoid with vertical edges is a rectangle.
        let r = MembershipFunction::trapezoid(0.0, 0.0, 1.0, 1.0).unwrap();
        assert_eq!(r.degree(0.0), 1.0);
        assert_eq!(r.degree(1.0), 1.0);
        assert_eq!(r.degree(1.0 + 1e-12), 0.0);
    }

    #[test]
    fn gaussian_degrees_at_known_points() {
        let g = MembershipFunction::gaussian(1.0, 0.5).unwrap();
        assert_eq!(g.degree(1.0), 1.0);
        assert!((g.degree(1.5) - (-0.5f64).exp()).abs() < EPS);
        assert!((g.degree(0.0) - (-2.0f64).exp()).abs() < EPS);
        assert!((g.degree(0.5) - g.degree(1.5)).abs() < EPS);
        assert_eq!(g.degree(f64::INFINITY), 0.0);
    }

    #[test]
    fn validation_names_the_parameter() {
        assert_eq!(MembershipFunction::triangle(0.0, -1.0, 1.0).unwrap_err().field, "b");
        assert_eq!(MembershipFunction::triangle(0.0, 1.0, 0.5).unwrap_err().field, "c");
        assert_eq!(MembershipFunction::triangle(0.0, 0.0, 0.0).unwrap_err().field, "c");
        assert_eq!(MembershipFunction::triangle(f64::NAN, 0.0, 1.0).unwrap_err().field, "a");
        assert_eq!(MembershipFunction::trapezoid(0.0, 1.0, 3.0, 2.0).unwrap_err().field, "d");
        assert_eq!(MembershipFunction::trapezoid(0.0, 2.0, 1.0, 3.0).unwrap_err().field, "c");
        assert_eq!(MembershipFunction::gaussian(0.0, 0.0).unwrap_err().field, "sigma");
        assert_eq!(MembershipFunction::gaussian(f64::INFINITY, 1.0).unwrap_err().field, "mean");
    }

    #[test]
    fn serde_round_trip_and_validation() {
        let nb = MembershipFunction::left_shoulder(-1.0, -0.5).unwrap();
        let json = serde_json::to_string(&nb).unwrap();
        assert!(json.contains("\"type\":\"triangle\"") && json.contains("\"shoulder\":\"left\""));
        let back: MembershipFunction = serde_json::from_str(&json).unwrap();
        assert_eq!(back, nb);
        let plain = MembershipFunction::triangle(-1.0, 0.0, 1.0).unwrap();
        assert!(!serde_json::to_string(&plain).unwrap().contains("shoulder"));
        let g: MembershipFunction =
            serde_json::from_str(r#"{"type":"gaussian","mean":0.0,"sigma":0.2}"#).unwrap();
        assert_eq!(g, MembershipFunction::Gaussian { mean: 0.0, sigma: 0.2 });
        let err =
            serde_json::from_str::<MembershipFunction>(r#"{"type":"trapezoid","a":0,"b":2,"c":1,"d":3}"#)
                .unwrap_err();
        assert!(err.to_string().contains("`c`"), "{err}");
    }
}
