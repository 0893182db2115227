//! Defuzzification of a fuzzy set sampled on a discretized output universe.
//!
//! Given points `u_0 < u_1 < … < u_{n−1}` and aggregated degrees `μ_i = μ(u_i) ≥ 0`:
//!
//! * **Centroid (COG)**, paper eqs. 48/49: `u* = Σ_i u_i μ_i / Σ_i μ_i`. The paper writes the
//!   same weighted mean twice: eq. 49 on the aggregated set, eq. 48 with the rules' clipped sets
//!   summed inside (`Σ_j μ_j(u_i)`), which is this centroid applied to the sum-min aggregate.
//! * **Centre of area (COA), the bisector of area**: the `u*` that splits the area under the set
//!   into two equal halves, `∫_{u_0}^{u*} μ = ∫_{u*}^{u_{n−1}} μ`, with `μ` interpolated linearly
//!   between the points (trapezoidal areas; the split point inside a segment solves the
//!   quadratic exactly). It is computed from both ends and averaged, so that mirrored sets give
//!   exactly mirrored results; where the set vanishes on a gap holding the half-area mark, the
//!   result lies inside that gap.
//!
//! An empty set (all `μ_i = 0`) defuzzifies to 0.0 by convention. The centroid sums the points in
//! mirrored pairs `(i, n−1−i)`, so on a universe symmetric about 0 it is *exactly* odd:
//! a mirrored set gives the bitwise-negated result, and a symmetric set gives exactly 0.

use serde::{Deserialize, Serialize};

/// Defuzzification method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Defuzzifier {
    /// Centre of gravity (COG): `Σ u_i μ_i / Σ μ_i` (paper eqs. 48/49).
    #[default]
    #[serde(alias = "cog")]
    Centroid,
    /// Centre of area (COA) as the bisector of area of the piecewise-linear set.
    #[serde(alias = "coa", alias = "bisector")]
    CenterOfArea,
}

impl Defuzzifier {
    /// Crisp value of the set `membership` sampled at the ascending `points`; 0.0 for an empty
    /// set. Panics if the slices differ in length.
    pub fn apply(self, points: &[f64], membership: &[f64]) -> f64 {
        assert_eq!(points.len(), membership.len(), "one degree per universe point");
        match self {
            Defuzzifier::Centroid => centroid(points, membership),
            Defuzzifier::CenterOfArea => bisector(points, membership),
        }
    }
}

/// Centroid `Σ u_i μ_i / Σ μ_i`, summed in mirrored pairs; 0.0 when `Σ μ_i = 0`.
pub fn centroid(points: &[f64], membership: &[f64]) -> f64 {
    let n = points.len().min(membership.len());
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..n / 2 {
        let j = n - 1 - i;
        num += points[i] * membership[i] + points[j] * membership[j];
        den += membership[i] + membership[j];
    }
    if n % 2 == 1 {
        num += points[n / 2] * membership[n / 2];
        den += membership[n / 2];
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// Bisector of area of the piecewise-linear set; 0.0 for an empty set, the only point for a
/// one-point universe.
pub fn bisector(points: &[f64], membership: &[f64]) -> f64 {
    let n = points.len().min(membership.len());
    match n {
        0 => return 0.0,
        1 => return if membership[0] > 0.0 { points[0] } else { 0.0 },
        _ => {}
    }
    let from_left = bisect_forward(n, |i| points[i], |i| membership[i]);
    let from_right = bisect_forward(n, |i| -points[n - 1 - i], |i| membership[n - 1 - i]);
    match (from_left, from_right) {
        (Some(l), Some(r)) => 0.5 * (l - r),
        _ => 0.0,
    }
}

/// Walks the segments in increasing index order and returns the abscissa where the cumulative
/// trapezoidal area first reaches half the total (`None` for a zero total).
fn bisect_forward(n: usize, u: impl Fn(usize) -> f64, m: impl Fn(usize) -> f64) -> Option<f64> {
    let total: f64 = (0..n - 1).map(|s| 0.5 * (u(s + 1) - u(s)) * (m(s) + m(s + 1))).sum();
    if total <= 0.0 {
        return None;
    }
    let half = 0.5 * total;
    let mut cum = 0.0;
    for s in 0..n - 1 {
        let (u0, h, m0, m1) = (u(s), u(s + 1) - u(s), m(s), m(s + 1));
        let area = 0.5 * h * (m0 + m1);
        if cum + area >= half {
            let need = half - cum;
            if need <= 0.0 {
                return Some(u0);
            }
            // Area over [u0, u0 + τ] with μ linear from m0 to m1: m0·τ + (m1 − m0)·τ²/(2h).
            // Stable root of m0·τ + (m1 − m0)·τ²/(2h) = need (no cancellation, no 0/0).
            let tau = 2.0 * need / (m0 + (m0 * m0 + 2.0 * (m1 - m0) * need / h).max(0.0).sqrt());
            return Some(u0 + tau.clamp(0.0, h));
        }
        cum += area;
    }
    Some(u(n - 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f64 = 1e-12;

    fn paper_points() -> Vec<f64> {
        (0..13).map(|i: i32| (2 * i - 12) as f64 / 12.0).collect()
    }

    #[test]
    fn centroid_of_known_sets() {
        assert_eq!(centroid(&[0.0, 1.0, 2.0], &[1.0, 0.0, 1.0]), 1.0);
        assert_eq!(centroid(&[0.0, 1.0, 2.0], &[0.0, 0.0, 0.7]), 2.0);
        assert!((centroid(&[0.0, 1.0, 2.0], &[1.0, 1.0, 0.0]) - 0.5).abs() < EPS);
        assert_eq!(centroid(&[0.0, 1.0, 2.0], &[0.0, 0.0, 0.0]), 0.0);
        // Symmetric set on the paper's 13 levels → exactly 0.
        let u = paper_points();
        let mu = [0.0, 0.1, 0.3, 0.3, 0.5, 0.5, 0.9, 0.5, 0.5, 0.3, 0.3, 0.1, 0.0];
        assert_eq!(centroid(&u, &mu), 0.0);
        // A symmetric triangle around 1/3 (the output term PS fully fired) → its peak.
        let mut ps = [0.0; 13];
        ps[7] = 0.5;
        ps[8] = 1.0;
        ps[9] = 0.5;
        assert!((centroid(&u, &ps) - 1.0 / 3.0).abs() < EPS);
        // Mirroring the set negates the centroid bit for bit.
        let skew = [0.0, 0.0, 0.2, 0.7, 0.1, 0.0, 0.4, 0.9, 0.3, 0.0, 0.0, 0.05, 0.0];
        let mut mirrored = skew;
        mirrored.reverse();
        assert_eq!(centroid(&u, &skew), -centroid(&u, &mirrored));
    }

    #[test]
    fn bisector_of_known_sets() {
        // Rectangle on [0, 2] → 1.
        assert!((bisector(&[0.0, 1.0, 2.0], &[1.0, 1.0, 1.0]) - 1.0).abs() < EPS);
        // Ramp 0 → 1 on [0, 1]: area τ²/2 = 1/4 → τ = 1/√2.
        assert!((bisector(&[0.0, 1.0], &[0.0, 1.0]) - 0.5f64.sqrt()).abs() < EPS);
        // Falling ramp 1 → 0 on [0, 1] → 1 − 1/√2.
        assert!((bisector(&[0.0, 1.0], &[1.0, 0.0]) - (1.0 - 0.5f64.sqrt())).abs() < EPS);
        // Symmetric sets → 0; a symmetric triangle → its peak; empty → 0.
        let u = paper_points();
        let mu = [0.0, 0.1, 0.3, 0.3, 0.5, 0.5, 0.9, 0.5, 0.5, 0.3, 0.3, 0.1, 0.0];
        assert!(bisector(&u, &mu).abs() < EPS);
        let mut ps = [0.0; 13];
        ps[7] = 0.5;
        ps[8] = 1.0;
        ps[9] = 0.5;
        assert!((bisector(&u, &ps) - 1.0 / 3.0).abs() < EPS);
        assert_eq!(bisector(&u, &[0.0; 13]), 0.0);
        // Two equal lumps separated by a gap: the result lies in the gap.
        let two = [1.0, 0.0, 0.0, 0.0, 1.0];
        let b = bisector(&[0.0, 1.0, 2.0, 3.0, 4.0], &two);
        assert!((1.0..=3.0).contains(&b), "{b}");
        // Mirroring negates it exactly.
        let skew = [0.0, 0.0, 0.2, 0.7, 0.1, 0.0, 0.4, 0.9, 0.3, 0.0, 0.0, 0.05, 0.0];
        let mut mirrored = skew;
        mirrored.reverse();
        assert_eq!(bisector(&u, &skew), -bisector(&u, &mirrored));
        // Each half holds half the area (check by integrating the interpolated set).
        let b = bisector(&u, &skew);
        let area_left = integrate(&u, &skew, b);
        let area_total = integrate(&u, &skew, 1.0);
        assert!((area_left - 0.5 * area_total).abs() < 1e-9, "{area_left} {area_total}");
    }

    #[test]
    fn apply_dispatches() {
        let u = [0.0, 1.0];
        let m = [0.0, 1.0];
        assert!((Defuzzifier::Centroid.apply(&u, &m) - 1.0).abs() < EPS);
        assert!((Defuzzifier::CenterOfArea.apply(&u, &m) - 0.5f64.sqrt()).abs() < EPS);
        let d: Defuzzifier = serde_json::from_str("\"coa\"").unwrap();
        assert_eq!(d, Defuzzifier::CenterOfArea);
        assert_eq!(serde_json::to_string(&Defuzzifier::Centroid).unwrap(), "\"centroid\"");
    }

    /// ∫_{u_0}^{x} of the piecewise-linear interpolation, by fine midpoint sums.
    fn integrate(u: &[f64], m: &[f64], x: f64) -> f64 {
        let steps = 200_000;
        let h = (x - u[0]) / steps as f64;
        (0..steps)
            .map(|k| {
                let t = u[0] + (k as f64 + 0.5) * h;
                let s = u.windows(2).position(|w| t <= w[1]).unwrap_or(u.len() - 2);
                let f = (t - u[s]) / (u[s + 1] - u[s]);
                (m[s] + f * (m[s + 1] - m[s])) * h
            })
            .sum()
    }
}
